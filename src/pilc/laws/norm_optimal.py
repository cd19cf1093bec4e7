"""Norm-optimal ILC (Amann, Owens and Rogers 1996), lifted and Riccati forms.

Trial ``k+1`` minimises (docs/notes.md, note 16: the standard input-change penalty)

    J(u) = sum_t ||e(t)||_Q^2 + sum_t ||u(t) - u_k(t)||_R^2 + sum_t ||u(t)||_S^2

with the model's prediction ``e = e_k - G (u - u_k)`` (``e = r - y``). Its
minimiser is

    u_{k+1} = u_k + (G^T Q G + R + S)^{-1} (G^T Q e_k - S u_k)

(``Q, R, S`` block-diagonal over time). ``method="lifted"`` solves these normal
equations with the lifted matrix ``G`` (``O(T^3)``, the reference for short
trials); ``method="riccati"`` solves the same problem as a finite-horizon LQ
tracking problem for ``z(t+1) = A z + B v``, ``v = u - u_k``: a backward
Riccati recursion for the feedback gains (computed once, and only until they
reach the steady state, so memory does not grow with ``T``), a backward
adjoint recursion for the feedforward driven by ``e_k``, and a forward pass.
Time ``O(T n^2)`` per trial after an ``O(n_conv n^3)`` set-up.
"""

import numpy as np
import scipy.linalg

from pilc._content import content_key
from pilc._validation import as_weight, require_memory
from pilc.engine import kernels
from pilc.errors import PilcValueError
from pilc.lti.models import as_discrete_model, lifted_matrix
from pilc.laws.description import Product, RiccatiSweep
from pilc.laws.feedforward import TrialInputILC
from pilc.laws.weights import normalisation

__all__ = ["NormOptimalILC", "riccati_norm_optimal_step"]

METHODS = ("riccati", "lifted")
_CACHE_ENTRIES = 4  # gains or factors per law: one per trial length and weights in use


class NormOptimalILC(TrialInputILC):
    """Norm-optimal ILC with an input-change penalty and an optional input penalty.

    Parameters
    ----------
    model : control.StateSpace or (A, B, C[, dt])
        Discrete strictly proper design model.
    Q : float or array_like, default 1.0
        Weight on the output error, ``m_y x m_y`` symmetric positive
        semidefinite (a scalar means ``Q I``). The paper's ``Q = C^T C`` on the
        state is ``Q = I`` here.
    R : float or array_like, default 1.0
        Weight on the trial-to-trial input change, symmetric positive definite.
    method : {"riccati", "lifted"}
        Implementation (same result; see the module docstring).
    input_weight : float or array_like, optional
        Weight ``S`` on the input itself (symmetric positive semidefinite).
    first_input : {"zeros", "reference"} or array_like
        Input of the first trial (docs/notes.md, note 24).
    weights : {"absolute", "normalised"}
        ``"normalised"``: ``Q`` is relative to the model's gain ``g`` at the
        reference's frequencies (:mod:`pilc.laws.weights`): the law uses
        ``Q / g^2``, so that ``Q = R`` removes about half of the error per
        trial at those frequencies on any plant. Needs ``reference``.
    reference : array_like, optional
        One trial of the reference, only for ``weights="normalised"``.
    """

    _described = ("Q", "R", "S", "method")

    def __init__(self, model, Q=1.0, R=1.0, method="riccati", input_weight=None, first_input="zeros",
                 weights="absolute", reference=None):
        model = as_discrete_model(model)
        if method not in METHODS:
            raise PilcValueError(f"method must be one of {METHODS}, got {method!r}")
        self.model = model
        self.Q = as_weight(Q, model.n_outputs, "Q", definite=False) / normalisation(weights, model, reference) ** 2
        self.R = as_weight(R, model.n_inputs, "R", definite=True)
        self.S = (
            np.zeros((model.n_inputs, model.n_inputs))
            if input_weight is None
            else as_weight(input_weight, model.n_inputs, "input_weight", definite=False)
        )
        self.method = method
        self._cache = {}
        super().__init__(model.n_inputs, model.n_outputs, first_input)

    def _update(self, u, e):
        if self.method == "lifted":
            return u + self._lifted_change(u, e)
        n_samples = u.shape[-2]
        return u + self._riccati_gains(n_samples).solve(e, u @ self.S.T)

    def _riccati_gains(self, n_samples):
        key = self._cache_key("riccati", n_samples)
        gains = self._cache.get(key)
        if gains is None:
            gains = _RiccatiGains(self.model, self.Q, self.R + self.S, n_samples)
            self._remember(key, gains)
        return gains

    def update_operations(self, inputs, errors, out, n_samples):
        """The Riccati update (``method="riccati"``; ``None`` for the lifted one): ``out = u + v``.

        ``v`` from the backward and forward passes of
        :func:`pilc.engine.kernels.riccati_sweep` on ``e C^T Q`` and ``u S``.
        """
        if self.method != "riccati":
            return None
        gains = self._riccati_gains(n_samples)
        drive, step, change = out + ".drive", out + ".step", out + ".change"
        n, m_u = self.model.n_states, self.n_inputs
        operations = [
            Product(drive, errors, gains.CtQ),
            Product(step, inputs, self.S),
            RiccatiSweep(change, drive, step, (gains.model.A, gains.model.B, gains.K, gains.M_inv, gains.closed_T,
                                               gains.K_T)),
            Product(out, inputs, np.eye(m_u)),
            Product(out, change, np.eye(m_u), accumulate=True),
        ]
        return ((drive, n), (step, m_u), (change, m_u)), operations

    def _cache_key(self, method, n_samples):
        # By content: a law whose Q, R, S or model is replaced after a trial never reuses the old gains.
        model = self.model
        return content_key(method, n_samples, model.A, model.B, model.C, np.asarray(self.Q, dtype=float),
                           np.asarray(self.R, dtype=float), np.asarray(self.S, dtype=float))

    def _remember(self, key, entry):
        if len(self._cache) >= _CACHE_ENTRIES:
            self._cache.pop(next(iter(self._cache)))  # the oldest
        self._cache[key] = entry

    def _lifted_change(self, u, e):
        T = u.shape[-2]
        batch = u.shape[:-2]
        factor, GtQ = self._lifted_factor(T)
        rhs = e.reshape(-1, T * self.n_outputs) @ GtQ.T - (u @ self.S.T).reshape(-1, T * self.n_inputs)
        return scipy.linalg.cho_solve(factor, rhs.T).T.reshape(batch + (T, self.n_inputs))

    def _plan(self, n_samples):
        if n_samples is not None and self.method == "lifted":
            self._require_lifted_memory(n_samples)
        return super()._plan(n_samples)

    def lifted_memory(self, n_samples):
        """Peak bytes of ``method="lifted"`` at trial length ``n_samples``: ``G``, ``G^T Q``, ``H`` and its factor."""
        m_u, m_y = self.n_inputs, self.n_outputs
        return 8.0 * n_samples**2 * (2 * m_u * m_y + 2 * m_u * m_u)

    def _require_lifted_memory(self, n_samples):
        require_memory(self.lifted_memory(n_samples), f"NormOptimalILC(method='lifted') at n_samples={n_samples}",
                       "use method='riccati' (the same result with memory independent of T)", growth="T^2")

    def lifted_problem(self, n_samples):
        """``(H, G^T Q)`` of the lifted cost over one trial of ``n_samples`` samples (a new ``H`` on every call).

        The update minimises ``v^T H v - 2 v^T (G^T Q e_k - S u_k)`` over the
        change ``v = u_{k+1} - u_k``, with ``G`` the lifted model (time-major
        stacking), ``H = G^T (I kron Q) G + I kron (R + S)``.

        Parameters
        ----------
        n_samples : int
            Trial length ``T``.

        Returns
        -------
        H : ndarray, shape (T m_u, T m_u)
        GtQ : ndarray, shape (T m_u, T m_y)
        """
        T = n_samples
        self._require_lifted_memory(T)
        m_u, m_y = self.n_inputs, self.n_outputs
        G = lifted_matrix(self.model, T)
        GtQ = (G.T.reshape(T * m_u, T, m_y) @ self.Q).reshape(T * m_u, T * m_y)  # G^T (I kron Q)
        H = GtQ @ G
        blocks = H.reshape(T, m_u, T, m_u)
        blocks[np.arange(T), :, np.arange(T), :] += self.R + self.S  # + I kron (R + S)
        return H, GtQ

    def _lifted_factor(self, T):
        key = self._cache_key("lifted", T)
        if key not in self._cache:
            H, GtQ = self.lifted_problem(T)
            self._remember(key, (scipy.linalg.cho_factor(H, overwrite_a=True), GtQ))
        return self._cache[key]

    def lifted_update(self, n_samples):
        """``(M_u, M_e)`` of ``u_{k+1} = M_u u_k + M_e e_k`` (lifted normal equations)."""
        factor, GtQ = self._lifted_factor(n_samples)
        S_block = np.kron(np.eye(n_samples), self.S)
        M_e = scipy.linalg.cho_solve(factor, GtQ)
        M_u = np.eye(n_samples * self.n_inputs) - scipy.linalg.cho_solve(factor, S_block)
        return M_u, M_e


class _RiccatiGains:
    """Time-varying LQ tracking gains for ``min sum ||e_k - C z||_Q^2 + ||v||_W^2 + 2 v^T s``.

    Backward from ``P_T = 0``: ``M_t = W + B^T P_{t+1} B``,
    ``K_t = M_t^-1 B^T P_{t+1} A``, ``P_t = C^T Q C + A^T P_{t+1} (A - B K_t)``.
    The gains depend on the model and weights only, so they are computed once
    per trial length. Only those of the last samples differ from the steady
    state (to ``rtol``); those are stored and the last one stands for all
    earlier samples, so memory is independent of ``T``.
    """

    def __init__(self, model, Q, W, n_samples, rtol=1e-15):
        A, B, C = model.A, model.B, model.C
        CtQC = C.T @ Q @ C
        P = np.zeros_like(A)
        gains, inverses = [], []
        for _ in range(n_samples):
            M_inv = np.linalg.inv(W + B.T @ P @ B)
            K = M_inv @ B.T @ P @ A
            P_next = CtQC + A.T @ P @ (A - B @ K)
            P_next = 0.5 * (P_next + P_next.T)
            gains.append(K)
            inverses.append(M_inv)
            converged = np.max(np.abs(P_next - P)) <= rtol * max(1.0, np.max(np.abs(P_next)))
            P = P_next
            if converged:
                break
        # Entry j belongs to sample t = T - 1 - j; the last entry holds for all earlier t.
        self.K = np.array(gains)
        self.M_inv = np.array(inverses)
        self.closed_T = np.array([(A - B @ K).T for K in gains])
        self.K_T = np.ascontiguousarray(np.transpose(self.K, (0, 2, 1)))
        self.model = model
        self.CtQ = C.T @ Q
        self.n_samples = n_samples

    @property
    def n_stored(self):
        """Number of distinct gains kept (memory is ``O(n_stored n^2)``)."""
        return self.K.shape[0]

    def solve(self, e, s):
        """Optimal change ``v = u_{k+1} - u_k`` for error ``e`` ``(..., T, m_y)`` and ``s = S u_k``."""
        batch, T = e.shape[:-2], e.shape[-2]
        drive = np.ascontiguousarray((e @ self.CtQ.T).reshape(-1, T, self.CtQ.shape[0]))
        s = np.ascontiguousarray(np.broadcast_to(s, e.shape[:-1] + (s.shape[-1],)).reshape(-1, T, s.shape[-1]))
        change = kernels.riccati_sweep(self.model.A, self.model.B, self.K, self.M_inv, self.closed_T, self.K_T, drive, s)
        return change.reshape(batch + (T, s.shape[-1]))


def riccati_norm_optimal_step(model, u, e, Q, R, input_weight=None):
    """One norm-optimal update ``u_{k+1}`` by the Riccati method (functional form).

    Parameters
    ----------
    model : control.StateSpace or (A, B, C[, dt])
        Design model.
    u, e : array_like, shape (T, m_u) and (T, m_y)
        Input and error ``r - y`` of trial k.
    Q, R, input_weight : float or array_like
        Weights as in :class:`NormOptimalILC`.

    Returns
    -------
    ndarray, shape (T, m_u)
    """
    law = NormOptimalILC(model, Q, R, method="riccati", input_weight=input_weight)
    return law.update(u, e)
