"""State-space realisation and balanced reduction of transfer-function matrices.

The robot model of Sec. 6, eq. (39), is a 2x2 matrix of transfer functions
whose 10th- and 12th-order denominators have coefficients spanning about 13
orders of magnitude (docs/notes.md, note 18). Realising the whole matrix at once (for
example by a common-denominator companion form) gives a state matrix with
condition number near 1e13. :func:`from_transfer_matrix` instead

1. realises every SISO entry separately in controllable companion form,
   rescales it by a diagonal similarity (``scipy.linalg.matrix_balance``) and
   then brings it to balanced form by the square-root method, dropping only
   states whose Hankel singular value is numerically zero (exact pole-zero
   cancellations);
2. stacks the entries (block-diagonal ``A``; ``B`` and ``C`` route entry
   ``(i, j)`` from input ``j`` to output ``i``) into the *full* realisation;
3. balances the stack, which gives its Hankel singular values and a minimal
   realisation (states with ``sigma_k <= minimal_tol * sigma_1`` removed);
4. reduces by balanced truncation to the requested order and, unless
   ``match_dc=False``, restores the DC gain exactly with the output-matrix
   correction of least H2 norm (the model stays strictly proper, which pilc's
   laws need, whereas singular perturbation would add a feedthrough ``D``);
5. discretises the full and the reduced models with a zero-order hold.

All entries must be asymptotically stable and strictly proper.

Why pilc balances by itself rather than with slycot (``control.hsvd``,
``control.balred``): the truncation alone is the same (without the DC match
the reduced models agree with ``control.balred`` to 1e-10 in frequency
response, ``tests/test_realisation.py``), but deciding the minimal order needs
the smallest Hankel singular values, and slycot's lose accuracy: on the robot
model (39) they agree with pilc's to 1e-14 at the top, 2e-3 relative at the
36th and are complex at the 40th, so the minimal-order count would be 43
instead of 44. pilc's square-root balancing of well-scaled per-entry
realisations keeps all 44 real and decreasing (``tests/test_realisation.py``).
"""

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg

from pilc._validation import as_float, as_int
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.models import DiscreteModel, spectral_radius, zoh

__all__ = ["Realisation", "from_transfer_matrix", "step_responses"]


@dataclass(frozen=True)
class Realisation:
    """Result of :func:`from_transfer_matrix`.

    Attributes
    ----------
    model : DiscreteModel
        The reduced model after a zero-order hold at ``dt``.
    full : DiscreteModel
        The full (stacked, unreduced) realisation after a zero-order hold.
    continuous : control.StateSpace
        The reduced continuous model, in balanced coordinates.
    continuous_full : control.StateSpace
        The full continuous realisation: per-entry balanced blocks stacked.
    hankel_singular_values : ndarray
        Hankel singular values of the full realisation, decreasing.
    error_bound : float
        ``2 * sum(hankel_singular_values[order:])``, the H-infinity bound of
        balanced truncation to ``order`` states.
    dc_correction_bound : float
        Bound on the H-infinity norm of the DC-gain correction added to the
        truncated model (``0.0`` when ``match_dc`` is false or nothing was
        truncated). ``error_bound + dc_correction_bound`` bounds
        ``||G_full - G_reduced||_inf`` of the continuous models.
    order : int
        Number of states of the reduced model.
    minimal_order : int
        Number of states of the minimal realisation.
    dt : float
        Sampling interval of the zero-order hold.
    entry_transform_conditions : ndarray
        Condition number of the balancing similarity applied to each SISO
        entry after its diagonal scaling, shape ``(p, m)`` (``1.0`` for
        entries without states). The diagonal scaling itself uses powers of
        two and so is exact in floating point.
    balancing_condition : float
        Condition number of the transformation that balances the stack.
    """

    model: DiscreteModel
    full: DiscreteModel
    continuous: control.StateSpace
    continuous_full: control.StateSpace
    hankel_singular_values: np.ndarray
    error_bound: float
    dc_correction_bound: float
    order: int
    minimal_order: int
    dt: float
    entry_transform_conditions: np.ndarray
    balancing_condition: float

    @property
    def full_order(self):
        """Number of states of the full realisation."""
        return self.full.n_states

    @property
    def total_error_bound(self):
        """H-infinity bound ``error_bound + dc_correction_bound`` on the reduction error."""
        return self.error_bound + self.dc_correction_bound

    def report(self, horizon=None):
        """Numerical diagnostics of the realisation and the reduction.

        Parameters
        ----------
        horizon : int, optional
            Number of samples of the step responses compared. By default the
            time the slowest pole of the full model needs to decay by 1e-6.

        Returns
        -------
        dict
            ``full_order``, ``minimal_order``, ``order``, ``error_bound``,
            ``dc_correction_bound``; ``cond_A_continuous`` (condition number
            of the full continuous ``A``), ``cond_A_reduced_continuous``,
            ``cond_entry_transform_max`` and ``cond_balancing_transform``;
            ``dc_gain_full`` and ``dc_gain_reduced`` (of the discrete
            models) and ``dc_gain_difference`` (largest absolute entry of
            their difference); ``step_horizon`` (samples) and
            ``max_step_difference``, the largest ``|y_reduced - y_full|``
            over outputs, unit steps on each input and the horizon;
            ``pole_modulus_full`` and ``pole_modulus_reduced``, the largest
            discrete pole moduli.
        """
        if horizon is None:
            slowest = np.min(np.abs(np.log(np.abs(np.linalg.eigvals(self.full.A)))))
            horizon = max(10, int(np.ceil(np.log(1e6) / slowest)))
        else:
            horizon = as_int(horizon, "horizon", 1)
        dc_full = self.full.dc_gain()
        dc_reduced = self.model.dc_gain()
        step_full = step_responses(self.full, horizon)
        step_reduced = step_responses(self.model, horizon)
        return {
            "full_order": self.full_order,
            "minimal_order": self.minimal_order,
            "order": self.order,
            "error_bound": self.error_bound,
            "dc_correction_bound": self.dc_correction_bound,
            "cond_A_continuous": float(np.linalg.cond(self.continuous_full.A)),
            "cond_A_reduced_continuous": float(np.linalg.cond(self.continuous.A)),
            "cond_entry_transform_max": float(np.max(self.entry_transform_conditions)),
            "cond_balancing_transform": self.balancing_condition,
            "dc_gain_full": dc_full,
            "dc_gain_reduced": dc_reduced,
            "dc_gain_difference": float(np.max(np.abs(dc_full - dc_reduced))),
            "step_horizon": horizon,
            "max_step_difference": float(np.max(np.abs(step_full - step_reduced))),
            "pole_modulus_full": spectral_radius(self.full.A),
            "pole_modulus_reduced": spectral_radius(self.model.A),
        }


def step_responses(model, n_samples):
    """Unit-step responses of a :class:`DiscreteModel` from zero state.

    Parameters
    ----------
    model : DiscreteModel
    n_samples : int
        Number of samples ``p = 0, ..., n_samples - 1``.

    Returns
    -------
    ndarray
        Shape ``(n_samples, m_y, m_u)``: entry ``[p, i, j]`` is output ``i`` at
        sample ``p`` for a unit step on input ``j`` applied from ``p = 0``.
    """
    n_samples = as_int(n_samples, "n_samples", 1)
    out = np.empty((n_samples, model.n_outputs, model.n_inputs))
    state = np.zeros((model.n_states, model.n_inputs))
    for p in range(n_samples):
        out[p] = model.C @ state
        state = model.A @ state + model.B
    return out


def from_transfer_matrix(num, den, dt, order=None, error_bound=None, *, match_dc=True, minimal_tol=1e-12):
    """Realise a continuous transfer-function matrix, reduce it and discretise it.

    Parameters
    ----------
    num, den : nested lists
        ``p x m`` lists (``num[i][j]`` is the numerator from input ``j`` to
        output ``i``) of polynomial coefficient lists, highest power first,
        as for ``control.tf``. Every entry must be strictly proper and
        asymptotically stable; an all-zero numerator is a zero entry.
    dt : float
        Sampling interval of the zero-order hold, seconds.
    order : int, optional
        Number of states of the reduced model, ``1 <= order <= minimal
        order``.
    error_bound : float, optional
        Choose the smallest order whose balanced-truncation bound
        ``2 * sum(discarded Hankel singular values)`` is below this value
        (the minimal order if only numerically zero values are discarded
        below it). The DC-gain correction adds ``dc_correction_bound``.
        At most one of ``order`` and ``error_bound`` may be given; with
        neither the minimal realisation is kept.
    match_dc : bool
        Restore the DC gain of the full model after truncation (default).
    minimal_tol : float
        States whose Hankel singular value is at most ``minimal_tol`` times
        the largest are removed as numerically uncontrollable or
        unobservable, per entry and in the stack.

    Returns
    -------
    Realisation

    Raises
    ------
    PilcTypeError
        If ``num`` or ``den`` is not a nested list of numbers.
    PilcValueError
        If ``num`` and ``den`` are ragged or of different shapes, an entry
        is not strictly proper or not asymptotically stable, ``dt <= 0``,
        ``order`` is outside ``[1, minimal order]``, ``error_bound <= 0``,
        or both ``order`` and ``error_bound`` are given.

    Examples
    --------
    >>> import pilc.lti.realisation as real
    >>> num = [[[1.0], [0.5]], [[0.2], [2.0]]]                 # 2 x 2, first-order entries
    >>> den = [[[1.0, 1.0], [1.0, 2.0]], [[1.0, 3.0], [1.0, 1.0]]]
    >>> r = real.from_transfer_matrix(num, den, 0.05, order=2)
    >>> r.full_order, r.order
    (4, 2)
    """
    num_entries = _polynomial_matrix(num, "num")
    den_entries = _polynomial_matrix(den, "den")
    if len(num_entries) != len(den_entries) or len(num_entries[0]) != len(den_entries[0]):
        raise PilcValueError(
            f"num and den must have the same shape, got {len(num_entries)}x{len(num_entries[0])} "
            f"and {len(den_entries)}x{len(den_entries[0])}"
        )
    dt = as_float(dt, "dt")
    if dt <= 0:
        raise PilcValueError(f"dt must be a positive sampling interval, got {dt}")
    if order is not None and error_bound is not None:
        raise PilcValueError("give at most one of order and error_bound, not both")
    if order is not None:
        order = as_int(order, "order", 1)
    if error_bound is not None:
        error_bound = as_float(error_bound, "error_bound")
        if error_bound <= 0:
            raise PilcValueError(f"error_bound must be positive, got {error_bound}")
    minimal_tol = as_float(minimal_tol, "minimal_tol")
    if not 0 <= minimal_tol < 1:
        raise PilcValueError(f"minimal_tol must be in [0, 1), got {minimal_tol}")

    n_out, n_in = len(num_entries), len(num_entries[0])
    blocks = []
    conditions = np.ones((n_out, n_in))
    for i in range(n_out):
        for j in range(n_in):
            A, B, C, cond = _entry_realisation(num_entries[i][j], den_entries[i][j], f"[{i}][{j}]", minimal_tol)
            blocks.append((i, j, A, B, C))
            conditions[i, j] = cond
    A_full, B_full, C_full = _stack(blocks, n_out, n_in)
    n_full = A_full.shape[0]
    if n_full == 0:
        raise PilcValueError("the transfer matrix is zero; there is nothing to realise")

    A_bal, B_bal, C_bal, hsv, bal_cond = _balanced(A_full, B_full, C_full, minimal_tol)
    n_min = A_bal.shape[0]
    if order is None and error_bound is None:
        order = n_min
    elif order is None:
        # Smallest order whose truncation bound is below error_bound; the
        # minimal order when only the numerically zero HSVs are above it.
        order = next(
            (r for r in range(1, n_min) if 2.0 * hsv[r:].sum() < error_bound),
            n_min,
        )
    elif order > n_min:
        raise PilcValueError(
            f"order must be <= the minimal order {n_min} (full realisation has {n_full} states), got {order}"
        )

    A_r, B_r, C_r = A_bal[:order, :order], B_bal[:order], C_bal[:, :order]
    correction_bound = 0.0
    if match_dc and order < n_full:
        C_r, correction_bound = _match_dc(A_full, B_full, C_full, A_r, B_r, C_r)
    bound = float(2.0 * hsv[order:].sum())

    zero_d = np.zeros((n_out, n_in))
    continuous_full = control.ss(A_full, B_full, C_full, zero_d)
    continuous = control.ss(A_r, B_r, C_r, zero_d)
    return Realisation(
        model=zoh(continuous, dt),
        full=zoh(continuous_full, dt),
        continuous=continuous,
        continuous_full=continuous_full,
        hankel_singular_values=hsv,
        error_bound=bound,
        dc_correction_bound=float(correction_bound),
        order=order,
        minimal_order=n_min,
        dt=dt,
        entry_transform_conditions=conditions,
        balancing_condition=bal_cond,
    )


# --- helpers -----------------------------------------------------------------


def _polynomial_matrix(value, name):
    """Return ``value`` as a p x m list of 1-D finite float arrays."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise PilcTypeError(f"{name} must be a p x m nested list of coefficient lists, got {type(value).__name__}")
    rows = list(value)
    if len(rows) == 0:
        raise PilcValueError(f"{name} must have at least one row")
    entries = []
    for i, row in enumerate(rows):
        if isinstance(row, (str, bytes)) or not hasattr(row, "__len__"):
            raise PilcTypeError(
                f"{name}[{i}] must be a list of coefficient lists (num and den are p x m nested lists), "
                f"got {type(row).__name__}"
            )
        row = list(row)
        if len(row) == 0:
            raise PilcValueError(f"{name}[{i}] must have at least one entry")
        if len(row) != len(rows[0]):
            raise PilcValueError(
                f"{name} is ragged: row 0 has {len(rows[0])} entries but row {i} has {len(row)}"
            )
        converted = []
        for j, coefficients in enumerate(row):
            try:
                array = np.array(coefficients, dtype=float)
            except (TypeError, ValueError) as exc:
                raise PilcTypeError(f"{name}[{i}][{j}] must be a list of real coefficients") from exc
            if array.ndim == 0:
                array = array.reshape(1)
            if array.ndim != 1 or array.size == 0:
                raise PilcValueError(
                    f"{name}[{i}][{j}] must be a non-empty 1-D list of coefficients, got shape {array.shape}"
                )
            if not np.all(np.isfinite(array)):
                raise PilcValueError(f"{name}[{i}][{j}] must be finite (no NaN or inf)")
            converted.append(array)
        entries.append(converted)
    return entries


def _entry_realisation(num, den, where, tol):
    """Balanced realisation ``(A, B, C, cond)`` of one strictly proper stable SISO entry."""
    den = np.trim_zeros(den, "f")
    if den.size == 0:
        raise PilcValueError(f"den{where} is the zero polynomial")
    num = np.trim_zeros(num, "f")
    if num.size == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), 1.0
    n = den.size - 1
    if num.size - 1 > n:
        raise PilcValueError(
            f"entry {where} is not proper: numerator degree {num.size - 1} exceeds denominator degree {n}"
        )
    if num.size - 1 == n:
        raise PilcValueError(
            f"entry {where} must be strictly proper (pilc models have no feedthrough D): "
            f"numerator and denominator both have degree {n}"
        )
    poles = np.roots(den)
    if np.any(poles.real >= 0):
        worst = poles[np.argmax(poles.real)]
        raise PilcValueError(
            f"entry {where} has a pole at {worst:.6g} with nonnegative real part; "
            "balanced realisation needs asymptotically stable entries"
        )
    num = num / den[0]
    den = den / den[0]
    # Controllable companion form.
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, n))
    C[0, n - num.size :] = num
    # Diagonal similarity: A <- S^-1 A S brings row and column norms together.
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    A = A * scale[None, :] / scale[:, None]
    B = B / scale[:, None]
    C = C * scale[None, :]
    # Balanced form; repeated once so that the HSVs come from a well-scaled system.
    cond = 1.0
    for _ in range(2):
        T, T_inv, _ = _balancing_transform(A, B, C, tol)
        A, B, C = T_inv @ A @ T, T_inv @ B, C @ T
        cond *= np.linalg.cond(T)
    return A, B, C, float(cond)


def _stack(blocks, n_out, n_in):
    """Assemble per-entry realisations into one ``(A, B, C)``."""
    n = sum(block[2].shape[0] for block in blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, n_in))
    C = np.zeros((n_out, n))
    start = 0
    for i, j, A_ij, B_ij, C_ij in blocks:
        stop = start + A_ij.shape[0]
        A[start:stop, start:stop] = A_ij
        B[start:stop, j] = B_ij[:, 0]
        C[i, start:stop] = C_ij[0]
        start = stop
    return A, B, C


def _gramian_factor(A, rhs):
    """Return ``L`` with ``L L^T = P``, the solution of ``A P + P A^T + rhs = 0``."""
    P = scipy.linalg.solve_continuous_lyapunov(A, -rhs)
    values, vectors = np.linalg.eigh(0.5 * (P + P.T))
    return vectors * np.sqrt(np.clip(values, 0.0, None))


def _balancing_transform(A, B, C, tol):
    """Square-root balancing: ``(T, T_inv, hsv)`` keeping HSVs above ``tol * hsv[0]``.

    When no state is dropped ``T`` is square and ``T_inv`` is its exact
    inverse, so the realisation is only changed by a similarity.
    """
    L_c = _gramian_factor(A, B @ B.T)
    L_o = _gramian_factor(A.T, C.T @ C)
    U, hsv, Vt = np.linalg.svd(L_o.T @ L_c)
    keep = int(np.sum(hsv > tol * hsv[0])) if hsv.size and hsv[0] > 0 else 0
    root = np.sqrt(hsv[:keep])
    T = L_c @ Vt[:keep].T / root
    if keep == A.shape[0]:
        T_inv = np.linalg.inv(T)
    else:
        T_inv = (U[:, :keep] / root).T @ L_o.T
    return T, T_inv, hsv


def _balanced(A, B, C, tol):
    """Minimal balanced realisation of a stable system: ``(A, B, C, hsv, cond(T))``.

    ``hsv`` has one value per state of ``A`` (the dropped ones included).
    """
    T, T_inv, hsv_first = _balancing_transform(A, B, C, tol)
    A1, B1, C1 = T_inv @ A @ T, T_inv @ B, C @ T
    # A second pass on the (nearly balanced) result refines the HSVs it keeps.
    T2, T2_inv, hsv_kept = _balancing_transform(A1, B1, C1, 0.0)
    A2, B2, C2 = T2_inv @ A1 @ T2, T2_inv @ B1, C1 @ T2
    hsv = np.concatenate([hsv_kept, hsv_first[A2.shape[0] :]])
    singular = np.linalg.svd(T @ T2, compute_uv=False)
    return A2, B2, C2, hsv, float(singular[0] / singular[-1])


def _hankel_singular_values(A, B, C):
    L_c = _gramian_factor(A, B @ B.T)
    L_o = _gramian_factor(A.T, C.T @ C)
    return np.linalg.svd(L_o.T @ L_c, compute_uv=False)


def _match_dc(A_full, B_full, C_full, A_r, B_r, C_r):
    """Correct ``C_r`` so the reduced DC gain equals the full one.

    Solves ``dC M = E`` with ``M = -A_r^-1 B_r`` and ``E`` the DC-gain error,
    choosing the ``dC`` of least H2 norm ``trace(dC P dC^T)`` (``P`` the
    controllability gramian of ``(A_r, B_r)``). Returns the corrected output
    matrix and the H-infinity bound ``2 * sum(HSV)`` of the correction term
    ``dC (sI - A_r)^-1 B_r``.
    """
    dc_full = -C_full @ np.linalg.solve(A_full, B_full)
    M = -np.linalg.solve(A_r, B_r)
    error = dc_full - C_r @ M
    P = scipy.linalg.solve_continuous_lyapunov(A_r, -B_r @ B_r.T)
    P = 0.5 * (P + P.T)
    P_inv_M = np.linalg.solve(P, M)
    gram = M.T @ P_inv_M
    correction = error @ np.linalg.lstsq(gram, P_inv_M.T, rcond=None)[0]
    if np.max(np.abs(correction @ M - error)) > 1e-9 * max(1.0, np.max(np.abs(dc_full))):
        raise PilcValueError(
            "the reduced model cannot match the DC gain (its DC gain map from inputs to states "
            "is rank deficient); use a higher order or match_dc=False"
        )
    return C_r + correction, 2.0 * float(np.sum(_hankel_singular_values(A_r, B_r, correction)))

