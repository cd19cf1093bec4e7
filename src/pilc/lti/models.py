"""Linear time-invariant model helpers.

pilc's laws and simulator work on discrete, strictly proper state-space
models. :func:`as_discrete_model` is the single conversion point: it accepts a
python-control ``StateSpace`` (or anything ``control.ss`` accepts) with a
discrete ``dt``, or a tuple ``(A, B, C)`` / ``(A, B, C, dt)`` of arrays.
"""

import numbers
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.sparse.csgraph

from pilc._validation import as_finite_array, as_int, as_positive, as_real_array, as_real_matrix, as_square_matrix, require_finite, require_memory
from pilc.errors import PilcTypeError, PilcValueError

__all__ = [
    "DiscreteModel",
    "as_discrete_model",
    "zoh",
    "forced_response",
    "modal_form",
    "MODAL_CONDITION_LIMIT",
    "spectral_radius",
    "markov_parameters",
    "lifted_matrix",
    "relative_degree",
    "frequency_response",
    "reference_gain",
]


@dataclass(frozen=True)
class DiscreteModel:
    """A discrete strictly proper model ``x(p+1) = A x(p) + B u(p)``, ``y(p) = C x(p)``.

    Attributes
    ----------
    A, B, C : ndarray
        State, input and output matrices, shapes ``(n, n)``, ``(n, m_u)``,
        ``(m_y, n)``.
    dt : float or True
        Sampling interval in seconds; ``True`` when unspecified (python-control's
        convention for a discrete system without a known interval).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: object = True

    def __post_init__(self):
        A = as_square_matrix(self.A, "model.A")
        n = A.shape[0]
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", as_real_matrix(self.B, "model.B", (n, None)))
        object.__setattr__(self, "C", as_real_matrix(self.C, "model.C", (None, n)))
        object.__setattr__(self, "dt", _sampling_time(self.dt, "model"))

    @property
    def n_states(self):
        """Number of states ``n``."""
        return self.A.shape[0]

    @property
    def n_inputs(self):
        """Number of inputs ``m_u``."""
        return self.B.shape[1]

    @property
    def n_outputs(self):
        """Number of outputs ``m_y``."""
        return self.C.shape[0]

    def to_statespace(self):
        """Return the model as a python-control ``StateSpace``."""
        return control.ss(self.A, self.B, self.C, np.zeros((self.n_outputs, self.n_inputs)), self.dt)

    def dc_gain(self):
        """Steady-state gain ``C (I - A)^-1 B``."""
        return self.C @ np.linalg.solve(np.eye(self.n_states) - self.A, self.B)


def as_discrete_model(model, name="model", dt=None):
    """Convert ``model`` to a :class:`DiscreteModel`, rejecting what pilc cannot use.

    Parameters
    ----------
    model : control.StateSpace, control.TransferFunction, DiscreteModel, tuple or list
        A discrete-time LTI system with zero feedthrough, or ``(A, B, C)``
        or ``(A, B, C, dt)`` arrays (a list of them is read the same way).
    name : str
        Parameter name used in error messages.
    dt : float, optional
        Sampling interval for an ``(A, B, C)`` tuple.

    Returns
    -------
    DiscreteModel

    Raises
    ------
    PilcValueError
        If the model is continuous-time, has a nonzero feedthrough ``D``
        (the laws need ``y(p)`` before choosing ``u(p)``), or has
        inconsistent dimensions.
    """
    if isinstance(model, DiscreteModel):
        return model
    if isinstance(model, list) and len(model) in (3, 4) and all(np.ndim(item) == 2 for item in model[:3]):
        model = tuple(model)
    if isinstance(model, tuple):
        if len(model) not in (3, 4):
            raise PilcTypeError(f"{name} as a tuple must be (A, B, C) or (A, B, C, dt), got {len(model)} items")
        A, B, C = model[:3]
        tuple_dt = model[3] if len(model) == 4 else dt
        sampling = True if tuple_dt is None else tuple_dt
        return _checked(A, B, C, sampling, name)
    if isinstance(model, (control.TransferFunction, control.StateSpace)):
        _require_finite_system(model)
    if isinstance(model, control.TransferFunction):
        model = control.tf2ss(model)
    if not isinstance(model, control.StateSpace):
        raise PilcTypeError(
            f"{name} must be a discrete control.StateSpace or an (A, B, C[, dt]) tuple, got {type(model).__name__}"
        )
    if model.dt is None or model.dt == 0 or model.dt is False:
        raise PilcValueError(
            f"{name} is continuous-time (dt={model.dt}); discretise it first, e.g. pilc.lti.models.zoh(model, dt)"
        )
    if np.any(np.asarray(model.D) != 0):
        raise PilcValueError(f"{name} must be strictly proper (D = 0); got D = {np.asarray(model.D).tolist()}")
    return _checked(model.A, model.B, model.C, model.dt, name)


def _checked(A, B, C, dt, name):
    A = as_real_matrix(A, f"{name}.A")
    n = A.shape[0]
    if A.shape != (n, n):
        raise PilcValueError(f"{name}.A must be square, got shape {A.shape}")
    B = as_real_matrix(B, f"{name}.B", (n, None))
    C = as_real_matrix(C, f"{name}.C", (None, n))
    return DiscreteModel(A, B, C, _sampling_time(dt, name))


def _sampling_time(dt, name):
    """``dt`` as a positive float, or ``True`` (python-control's "discrete, interval unspecified")."""
    if dt is True:
        return dt
    allowed = f"{name}: dt must be a positive sampling interval in seconds or True (unspecified), got {dt!r}"
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, numbers.Real):
        raise PilcTypeError(allowed)
    if not 0.0 < float(dt) < np.inf:
        raise PilcValueError(allowed)
    return float(dt)


def zoh(system, dt):
    """Discretise a continuous LTI system with a zero-order hold.

    Parameters
    ----------
    system : control.TransferFunction or control.StateSpace
        Continuous-time, strictly proper system.
    dt : float
        Sampling interval in seconds.

    Returns
    -------
    DiscreteModel

    Examples
    --------
    A model, and the "true" plant with 10 % more gain and one sample of
    input delay that a simulation runs instead: ``pilc.PerturbedPlant``
    takes a gain error per input, an input delay in samples, input limits
    and output quantisation.

    >>> import control, pilc
    >>> model = pilc.zoh(control.tf([1.0], [1.0, 2.0, 1.0]), 0.1)
    >>> plant = pilc.PerturbedPlant(model, gain_error=0.1, delay=1)
    >>> plant
    PerturbedPlant(n=2, gain_error=[0.1], delay=1, quantisation=0.0)
    """
    dt = as_positive(dt, "dt")
    if not isinstance(system, (control.TransferFunction, control.StateSpace)):
        raise PilcTypeError(f"system must be a continuous control.TransferFunction or control.StateSpace, "
                            f"got {type(system).__name__}")
    _require_finite_system(system)
    if isinstance(system, control.TransferFunction):
        try:
            system = control.tf2ss(system)
        except ValueError as exc:
            raise PilcValueError(f"system must be a proper transfer function: {exc}") from exc
    if not control.isctime(system, strict=True):
        raise PilcValueError("system must be continuous-time to be discretised")
    with np.errstate(over="ignore", invalid="ignore"):
        discrete = control.c2d(system, dt, method="zoh")
    if not all(np.all(np.isfinite(np.asarray(matrix))) for matrix in (discrete.A, discrete.B, discrete.C)):
        raise PilcValueError(f"dt={dt:g} is too long for this system: exp(A dt) of the hold overflows float64")
    return as_discrete_model(discrete, name="system")


def _require_finite_system(system):
    """Refuse NaN or inf in a python-control system before any python-control or slycot call on it.

    slycot's realisation of a transfer function with a NaN coefficient never
    returns, so this check must come first.
    """
    if isinstance(system, control.TransferFunction):
        for kind in ("num", "den"):
            coefficients = getattr(system, kind)
            for row in coefficients:
                for entry in row:
                    if not np.all(np.isfinite(np.asarray(entry, dtype=complex))):
                        raise PilcValueError(f"system {kind} must be finite (no NaN or inf), got {np.asarray(entry).tolist()}")
        return
    for matrix in ("A", "B", "C", "D"):
        value = np.asarray(getattr(system, matrix))
        if not np.all(np.isfinite(value)):
            raise PilcValueError(f"system.{matrix} must be finite (no NaN or inf)")


def spectral_radius(matrix):
    """Largest eigenvalue modulus of a square matrix (0 for an empty one)."""
    matrix = as_square_matrix(matrix, "matrix")
    if matrix.size == 0:
        return 0.0
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def markov_parameters(model, n_samples):
    """``C A^(t-1) B`` for ``t = 1..n_samples-1`` (index 0 is the zero feedthrough).

    Parameters
    ----------
    model : control.StateSpace, (A, B, C[, dt]) or DiscreteModel
        Discrete strictly proper model.
    n_samples : int
        Number of samples ``T``.

    Returns
    -------
    ndarray, shape (n_samples, m_y, m_u)
    """
    model = as_discrete_model(model)
    n_samples = as_int(n_samples, "n_samples", 1)
    require_memory(8.0 * n_samples * model.n_outputs * model.n_inputs, f"n_samples={n_samples} Markov parameters",
                   "ask for fewer samples")
    out = np.zeros((n_samples, model.n_outputs, model.n_inputs))
    column = model.B
    for t in range(1, n_samples):
        out[t] = model.C @ column
        column = model.A @ column
    return out


def lifted_matrix(model, n_samples):
    """Lifted plant ``G`` with ``vec(y) = G vec(u)``, shape ``(T m_y, T m_u)``.

    Block ``(t, tau)`` is ``C A^(t-tau-1) B`` for ``t > tau`` and 0 otherwise
    (zero initial state, ``y(t) = C x(t)``).

    Parameters
    ----------
    model : control.StateSpace, (A, B, C[, dt]) or DiscreteModel
        Discrete strictly proper model.
    n_samples : int
        Trial length ``T``.
    """
    model = as_discrete_model(model)
    n_samples = as_int(n_samples, "n_samples", 1)
    require_memory(8.0 * n_samples**2 * model.n_outputs * model.n_inputs,
                   f"the lifted matrix at n_samples={n_samples}", "analyse a shorter trial", growth="T^2")
    h = markov_parameters(model, n_samples)
    T, m_y, m_u = h.shape
    G = np.zeros((T, m_y, T, m_u))
    for lag in range(1, T):
        rows = np.arange(lag, T)
        G[rows, :, rows - lag, :] = h[lag]
    return G.reshape(T * m_y, T * m_u)


def relative_degree(model, n_samples):
    """Index of the first nonzero Markov parameter (samples of delay from u to y)."""
    h = markov_parameters(model, n_samples)
    nonzero = [t for t in range(1, n_samples) if np.any(h[t] != 0)]
    if not nonzero:
        raise PilcValueError(f"the model's output does not respond to its input within {n_samples} samples")
    return nonzero[0]


def frequency_response(model, omega):
    """``G(e^{j omega}) = C (e^{j omega} I - A)^-1 B`` on an array of frequencies (rad/sample).

    Returns an array shaped ``(len(omega), m_y, m_u)``.
    """
    model = as_discrete_model(model)
    omega = as_real_array(omega, "omega", "frequencies in rad/sample")
    if omega.ndim > 1:
        raise PilcValueError(f"omega must be a number or a 1-D array of frequencies, got shape {omega.shape}")
    omega = np.atleast_1d(omega)
    require_finite(omega, "omega")
    eye = np.eye(model.n_states)
    return np.array([model.C @ np.linalg.solve(np.exp(1j * w) * eye - model.A, model.B) for w in omega])


def reference_gain(model, reference):
    """The gain of ``model`` at the frequencies of ``reference``: the basis of normalised weights.

    ``g^2 = sum_k w_k sigma_max(G(e^{j 2 pi k / T}))^2`` over the DFT bins
    ``k = 1 .. T // 2`` of one trial, weighted by the reference's power in
    each bin, ``w_k = |R_k|^2 / sum |R_k|^2`` (all channels, the mean
    removed; DC is left out, where an integrator has no finite gain and the
    internal model or the feedback deals with constants). For a sinusoidal
    reference ``g`` is the model's gain at its frequency.

    Parameters
    ----------
    model : control.StateSpace, (A, B, C[, dt]) or DiscreteModel
        Discrete model.
    reference : array_like, shape (time,) or (time, m_y)
        One trial of the reference.

    Returns
    -------
    float

    Examples
    --------
    >>> t = np.arange(200)
    >>> model = DiscreteModel(np.array([[0.9]]), np.array([[1.0]]), np.array([[0.1]]))
    >>> omega = 2 * np.pi * 10 / 200
    >>> g = reference_gain(model, np.sin(omega * t))
    >>> bool(np.isclose(g, abs(0.1 / (np.exp(1j * omega) - 0.9))))
    True
    """
    from pilc._validation import as_signal

    model = as_discrete_model(model)
    r = as_signal(reference, "reference", model.n_outputs)
    r = r / max(float(np.max(np.abs(r))), np.finfo(float).tiny)  # the weights do not depend on r's scale
    spectrum = np.fft.rfft(r - r.mean(axis=0), axis=0)
    power = np.sum(np.abs(spectrum) ** 2, axis=1)[1:]
    if power.size == 0 or power.sum() <= 0:
        raise PilcValueError("reference is constant: it has no frequency at which to measure the model's gain")
    bins = np.arange(1, power.size + 1)
    keep = power > 1e-12 * power.max()
    response = frequency_response(model, 2 * np.pi * bins[keep] / r.shape[0])
    sigma = np.linalg.norm(response, ord=2, axis=(1, 2))
    largest = sigma.max()
    if not largest > 0.0:
        return 0.0
    weights = power[keep] / power[keep].sum()
    return float(largest * np.sqrt(np.sum(weights * (sigma / largest) ** 2)))


def forced_response(model, inputs):
    """Output of ``model`` from zero state driven by ``inputs``: ``y(p) = C x(p)``.

    Parameters
    ----------
    model : DiscreteModel
    inputs : ndarray, shape (..., time, m_u)
        Leading axes are independent runs.

    Returns
    -------
    ndarray, shape (..., time, m_y)
    """
    model = as_discrete_model(model)
    inputs = as_finite_array(inputs, "inputs", (..., None, model.n_inputs),
                             f"shaped (..., time, {model.n_inputs})")
    state = np.zeros(inputs.shape[:-2] + (model.n_states,))
    outputs = np.empty(inputs.shape[:-1] + (model.n_outputs,))
    A_T, B_T, C_T = model.A.T, model.B.T, model.C.T
    for p in range(inputs.shape[-2]):
        outputs[..., p, :] = state @ C_T
        state = state @ A_T + inputs[..., p, :] @ B_T
    return outputs


MODAL_CONDITION_LIMIT = 1e4
"""Largest condition number of a modal transformation :func:`modal_form` accepts.

A trajectory computed in modal coordinates and mapped back differs from the
one computed in the original coordinates by about ``cond(T)`` times the
rounding of one step, so with this bound the two agree to about 1e-12
relative over a trial; above it the original (dense) form is kept.
"""


def modal_form(A, max_condition=MODAL_CONDITION_LIMIT):
    """A real block-diagonal (modal) similarity ``A = T A_modal T^-1``, when it is safe.

    The state is first split into the connected components of the sparsity
    pattern of ``A`` (a stacked realisation is block-diagonal already); each
    component is diagonalised and every complex-conjugate pair of eigenvalues
    ``a +- jb`` becomes the real 2x2 block ``[[a, b], [-b, a]]`` on the basis
    ``[Re v, Im v]`` (its phase chosen to make the two columns orthogonal).
    ``A_modal`` then has nonzeros only on the diagonal and in those 2x2
    blocks, so one multiplication costs about ``2 n`` instead of ``n^2``
    multiply-adds.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Real square matrix.
    max_condition : float, default :data:`MODAL_CONDITION_LIMIT`
        Largest accepted 2-norm condition number of ``T``. Defective or nearly
        defective matrices (repeated eigenvalues, delay lines) have
        ill-conditioned eigenvectors and are refused.

    Returns
    -------
    (T, A_modal) or None
        ``None`` when some component's transformation is worse conditioned
        than ``max_condition``; the caller then keeps ``A`` as it is.

    Examples
    --------
    >>> T, Am = modal_form([[0.9, 0.2], [-0.3, 0.8]])
    >>> np.round(Am, 6)
    array([[ 0.85    ,  0.239792],
           [-0.239792,  0.85    ]])
    """
    A = as_square_matrix(A, "A")
    max_condition = as_positive(max_condition, "max_condition")
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 0))
    _, labels = scipy.sparse.csgraph.connected_components((A != 0) | (A.T != 0), directed=False)
    T = np.zeros((n, n))
    blocks = np.zeros((n, n))
    start = 0
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        basis, block = _real_modal_basis(A[np.ix_(members, members)])
        if basis is None or np.linalg.cond(basis) > max_condition:
            return None
        size = members.size
        T[members, start : start + size] = basis
        blocks[start : start + size, start : start + size] = block
        start += size
    return T, blocks


def _real_modal_basis(A):
    """``(V, Lambda)`` with ``A V = V Lambda``, V real and Lambda 1x1 / 2x2 blocks, or ``(None, None)``."""
    n = A.shape[0]
    if n == 1:
        return np.ones((1, 1)), A.copy()
    values, vectors = scipy.linalg.eig(A)
    if not np.all(np.isfinite(values)):
        return None, None
    columns, diagonal = [], []
    used = np.zeros(n, dtype=bool)
    scale = max(1.0, np.max(np.abs(values)))
    for i in np.argsort(-np.abs(values), kind="stable"):
        if used[i]:
            continue
        value = values[i]
        if abs(value.imag) <= 1e-12 * scale:
            vector = vectors[:, i].real
            used[i] = True
            columns.append([vector / np.linalg.norm(vector)])
            diagonal.append(np.array([[value.real]]))
            continue
        partner = np.flatnonzero(~used & (np.abs(values - value.conjugate()) <= 1e-9 * scale))
        partner = [j for j in partner if j != i]
        if not partner:
            return None, None
        used[i] = used[partner[0]] = True
        vector = vectors[:, i] if value.imag > 0 else vectors[:, partner[0]]
        value = value if value.imag > 0 else value.conjugate()
        # Rotate the complex phase so that Re v and Im v are orthogonal (best conditioned pair).
        re, im = vector.real, vector.imag
        angle = 0.5 * np.arctan2(-2.0 * re @ im, re @ re - im @ im)
        vector = vector * np.exp(1j * angle)
        pair = np.column_stack([vector.real, vector.imag])
        pair /= np.linalg.norm(pair[:, 0])
        columns.append(pair.T)
        diagonal.append(np.array([[value.real, value.imag], [-value.imag, value.real]]))
    V = np.vstack(columns).T
    Lambda = scipy.linalg.block_diag(*diagonal)
    residual = np.linalg.norm(A @ V - V @ Lambda) / max(np.linalg.norm(A), 1e-300)
    if not np.isfinite(residual) or residual > 1e-9:
        return None, None
    return V, Lambda
