"""Discrete Laguerre functions (eqs. 9-13) and their per-input stacking (eq. 24).

The filtered future control over the prediction window is parameterised as
``u^s(m) = L(m)^T eta`` with ``L(m+1) = A_L L(m)``. For ``a = 0`` the functions
are unit pulses and the design reduces to standard MPC (docs/notes.md, note 10).
"""

import numpy as np
from scipy.linalg import block_diag

from pilc._validation import as_float, as_int, require_memory
from pilc.errors import PilcTypeError, PilcValueError

__all__ = ["LaguerreBasis", "StackedLaguerre", "as_bases"]


MAX_FUNCTIONS = 500
"""Most Laguerre functions per input (the paper uses 8-16; the design costs grow as N^2 Np)."""


class LaguerreBasis:
    r"""N discrete Laguerre functions with scaling factor ``a`` (eqs. 10-12).

    The h-th function has the z-transform (10)

    .. math::
        \Gamma_h(z) = \frac{\sqrt{1-a^2}}{1 - a z^{-1}}
                      \left(\frac{z^{-1} - a}{1 - a z^{-1}}\right)^{h-1}

    and the vector ``L(m) = [l_1(m) ... l_N(m)]^T`` obeys ``L(m+1) = A_L L(m)``
    (11) with ``A_L`` lower-triangular Toeplitz: ``a`` on the diagonal and
    ``(-a)^(i-j-1) (1-a^2)`` below it (docs/notes.md, note 7 corrects the signs printed
    in (12)), and ``L(0) = sqrt(1-a^2) [1, -a, a^2, ..., (-a)^(N-1)]^T``.

    Parameters
    ----------
    a : float
        Scaling factor (pole), ``0 <= a < 1``.
    N : int
        Number of functions, at least 1.
    """

    def __init__(self, a, N):
        a = as_float(a, "a")
        if not 0.0 <= a < 1.0:
            raise PilcValueError(f"a (Laguerre scaling factor) must satisfy 0 <= a < 1, got {a}")
        self.a = a
        self.N = as_int(N, "N", 1, maximum=MAX_FUNCTIONS)
        beta = 1.0 - a * a
        powers = (-a) ** np.arange(self.N)
        A_L = np.diag(np.full(self.N, a))
        for i in range(1, self.N):
            A_L[i, :i] = beta * powers[:i][::-1]
        self._A_L = A_L
        self._L0 = np.sqrt(beta) * powers

    @property
    def A_L(self):
        """The ``N x N`` matrix of the difference equation (11)."""
        return self._A_L.copy()

    @property
    def L0(self):
        """``L(0)``, shape ``(N,)``."""
        return self._L0.copy()

    def matrix(self, n_samples):
        """Return ``[L(0), L(1), ..., L(n_samples-1)]^T``, shape ``(n_samples, N)``."""
        n_samples = as_int(n_samples, "n_samples", 0)
        require_memory(8.0 * n_samples * self.N, f"the Laguerre functions over n_samples={n_samples}",
                       "ask for fewer samples")
        out = np.empty((n_samples, self.N))
        vector = self._L0
        for m in range(n_samples):
            out[m] = vector
            vector = self._A_L @ vector
        return out

    def describe(self):
        """``{"a": a, "N": N}``."""
        return {"a": self.a, "N": self.N}

    def __repr__(self):
        return f"LaguerreBasis(a={self.a}, N={self.N})"


class StackedLaguerre:
    """Block-diagonal stacking of one Laguerre basis per input (eq. 24).

    With ``eta = [eta_1; ...; eta_mu]`` the filtered input is
    ``u^s(m) = L_blk(m)^T eta`` where ``L_blk(m)^T = (A_blk^m L0_blk)^T`` and
    ``A_blk = diag(A_L1, ..., A_Lmu)``, ``L0_blk = diag(L_1(0), ..., L_mu(0))``.
    """

    def __init__(self, bases):
        self.bases = tuple(bases)
        self.A = block_diag(*[b._A_L for b in self.bases])
        self.L0 = block_diag(*[b._L0[:, None] for b in self.bases])

    @property
    def n_coefficients(self):
        """Total number of coefficients ``sum_j N_j``."""
        return self.A.shape[0]

    @property
    def n_inputs(self):
        """Number of inputs ``m_u``."""
        return len(self.bases)

    def columns(self, n_samples):
        """Return ``L_blk(m)`` for ``m = 0..n_samples-1``, shape ``(n_samples, sum N_j, m_u)``."""
        out = np.empty((n_samples, self.n_coefficients, self.n_inputs))
        block = self.L0
        for m in range(n_samples):
            out[m] = block
            block = self.A @ block
        return out


def as_bases(a, N, n_inputs):
    """Return one :class:`LaguerreBasis` per input from scalars or sequences.

    Parameters
    ----------
    a : float, sequence of float, LaguerreBasis or sequence of LaguerreBasis
        Scaling factor(s); a sequence gives ``a_j`` per input. Bases given
        directly make ``N`` unused (it must then be ``None``).
    N : int or sequence of int
        Number of terms, common or per input.
    n_inputs : int
        Number of plant inputs ``m_u``.
    """
    if a is None:
        raise PilcValueError("a (Laguerre scaling factor) is required: a number in [0, 1) or one per input")
    if isinstance(a, LaguerreBasis):
        if n_inputs != 1:
            raise PilcValueError(f"give one LaguerreBasis per input ({n_inputs} inputs)")
        a = [a]
    if np.ndim(a) == 0 and not isinstance(a, list):
        a = a.item() if isinstance(a, np.ndarray) else a
    if isinstance(a, (list, tuple)) and a and all(isinstance(item, LaguerreBasis) for item in a):
        bases = list(a)
        if N is not None:
            raise PilcValueError("N must be None when a is given as LaguerreBasis objects")
    else:
        a_list = _per_input(a, n_inputs, "a")
        N_list = _per_input(N, n_inputs, "N")
        bases = [LaguerreBasis(a_j, N_j) for a_j, N_j in zip(a_list, N_list)]
    if len(bases) != n_inputs:
        raise PilcValueError(f"expected {n_inputs} Laguerre bases (one per input), got {len(bases)}")
    return bases


def _per_input(value, n_inputs, name):
    if value is None:
        raise PilcValueError(f"{name} is required")
    if np.ndim(value) == 0:
        return [value.item() if isinstance(value, np.ndarray) else value] * n_inputs
    try:
        values = list(value)
    except TypeError as exc:
        raise PilcTypeError(f"{name} must be a number or a sequence of {n_inputs} numbers") from exc
    if len(values) != n_inputs:
        raise PilcValueError(f"{name} must be a number or a sequence of {n_inputs} (one per input), got {len(values)}")
    return values
