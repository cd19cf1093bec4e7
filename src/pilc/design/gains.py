"""Gains of the predictive ILC law (eqs. 14-23) and the Riccati design (eqs. 26-27, 36-38).

:func:`predictive_gains` computes ``Omega``, ``Psi`` and ``R_L`` of (19), the
state-feedback gain ``K_mpc`` (23) and the learning gains of (20)-(22) for the
plain cost (15) or the prescribed-degree-of-stability cost (38).
:func:`lqr_equivalent_gain` gives the infinite-horizon gain (26)-(27) these
converge to as ``N`` and ``Np`` grow.
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from pilc._validation import as_float, as_real_matrix, as_weight
from pilc.errors import NotStabilisableError, PilcValueError
from pilc.lti.models import spectral_radius
from pilc.design.laguerre import StackedLaguerre

__all__ = ["lqr_equivalent_gain", "predictive_gains", "PredictiveGains", "check_scaling"]


def _psd_root(matrix):
    """``S`` with ``S^T S = matrix`` for a symmetric positive semidefinite matrix."""
    values, vectors = np.linalg.eigh(0.5 * (matrix + matrix.T))
    return np.sqrt(np.clip(values, 0.0, None))[:, None] * vectors.T


SMALLEST_RADIUS = 1e-6
"""Smallest prescribed pole radius accepted (below it ``A / lambda`` of eq. (36) loses all accuracy)."""


def _check_pole_radius(pole_radius):
    pole_radius = as_float(pole_radius, "pole_radius")
    if not SMALLEST_RADIUS <= pole_radius < 1.0:
        raise PilcValueError(f"pole_radius must satisfy {SMALLEST_RADIUS:g} <= pole_radius < 1, got {pole_radius:g} "
                             "(the design divides A by it, eq. 36)")
    return pole_radius


def check_scaling(A, pole_radius, alpha):
    """Validate ``pole_radius`` and ``alpha`` of Sec. 4 for the augmented ``A``; return them as floats.

    ``pole_radius`` must lie in (0, 1); ``alpha`` must exceed the spectral
    radius of ``A`` (so ``A / alpha`` is stable, step 2) and ``pole_radius``
    (so ``Q_alpha`` of (37) is positive semidefinite). ``alpha`` is required
    with ``pole_radius``.
    """
    if pole_radius is not None:
        pole_radius = _check_pole_radius(pole_radius)
        if alpha is None:
            raise PilcValueError("alpha is required with pole_radius (Sec. 4 step 2; Table 1 uses 1.1)")
    if alpha is not None:
        alpha = as_float(alpha, "alpha")
        rho = spectral_radius(A)
        if alpha <= rho:
            raise PilcValueError(
                f"alpha must exceed the spectral radius of the augmented A ({rho:.6g}) so that "
                f"A/alpha is stable (Sec. 4 step 2), got {alpha}"
            )
        if pole_radius is not None and alpha < pole_radius:
            raise PilcValueError(f"alpha must be at least pole_radius ({pole_radius}) for Q_alpha of (37), got {alpha}")
    return pole_radius, alpha


def lqr_equivalent_gain(A, B, Q, R, pole_radius=None):
    r"""Infinite-horizon Riccati gain of eqs. (26)-(27), or (36) for a pole radius.

    Solves the DARE for ``(A/lambda, B/lambda, Q, R)`` (``lambda = 1`` when
    ``pole_radius`` is ``None``) and returns
    ``K = (R + B_s^T P B_s)^{-1} B_s^T P A_s`` with ``A_s = A/lambda``,
    ``B_s = B/lambda``. The eigenvalues of ``A - B K`` then lie inside radius
    ``lambda``. ``K_mpc`` of eq. (23) tends to this gain as ``N`` and ``Np``
    grow (Sec. 4).

    Parameters
    ----------
    A, B : array_like
        State and input matrices (the augmented model of eq. 4).
    Q, R : array_like
        State weight (symmetric positive semidefinite) and input weight
        (symmetric positive definite).
    pole_radius : float, optional
        Prescribed closed-loop pole radius ``lambda`` in (0, 1).

    Returns
    -------
    K : ndarray, shape (m_u, n)
    P : ndarray, shape (n, n)
        Stabilising solution of (27) or (36).

    Raises
    ------
    NotStabilisableError
        If ``(A/lambda, B/lambda)`` is not stabilisable, or a mode on the unit
        circle of ``A/lambda`` is not seen by ``Q``: the Riccati equation then
        has no stabilising solution. The message names the mode.
    """
    A = as_real_matrix(A, "A")
    n = A.shape[0]
    if A.shape != (n, n):
        raise PilcValueError(f"A must be square, got shape {A.shape}")
    B = as_real_matrix(B, f"B (with A {n} x {n})", (n, None))
    Q = as_weight(Q, n, "Q", definite=False)
    R = as_weight(R, B.shape[1], "R", definite=True)
    radius = 1.0 if pole_radius is None else _check_pole_radius(pole_radius)
    pair = "(A, B)" if pole_radius is None else f"(A/{radius:g}, B/{radius:g})"
    S = _state_scaling(A, B)
    A_s = (A / S[:, None]) * S[None, :] / radius
    B_s = B / S[:, None] / radius
    Q_s = Q * S[:, None] * S[None, :]
    _require_stabilisable(A_s, B_s, Q_s, pair)
    try:
        P_s = scipy.linalg.solve_discrete_are(A_s, B_s, Q_s, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NotStabilisableError(
            f"the Riccati equation for {pair} with the given Q, R has no stabilising solution "
            f"(solver: {exc}); the pair is numerically close to not stabilisable: lower the "
            "number of embedded frequencies or raise pole_radius" + weight_scale_hint(A_s, B_s, Q_s, R)
        ) from exc
    if not np.all(np.isfinite(P_s)):
        raise NotStabilisableError(f"the Riccati equation for {pair} gave a non-finite solution"
                                   + weight_scale_hint(A_s, B_s, Q_s, R))
    P_s = 0.5 * (P_s + P_s.T)
    K = np.linalg.solve(R + B_s.T @ P_s @ B_s, B_s.T @ P_s @ A_s) / S[None, :]
    with np.errstate(over="ignore", under="ignore"):
        P = P_s / S[:, None] / S[None, :]
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(P))):
        raise PilcValueError(
            f"the states of {pair} differ in scale by a factor of {S.max() / S.min():.1e}, too much for the "
            "Riccati solution to be held in float64: express the model's outputs (C) or inputs (B) in other units"
        )
    achieved = spectral_radius(A - B @ K)
    if achieved >= radius * (1.0 + 1e-6):
        raise NotStabilisableError(
            f"the Riccati solution for {pair} does not stabilise it (closed-loop radius {achieved:.6g} "
            f">= {radius:g}); the pair is numerically close to not stabilisable" + weight_scale_hint(A_s, B_s, Q_s, R)
        )
    return K, P


def _state_scaling(A, B):
    """Powers of two ``s`` for the change of coordinates ``x = diag(s) x'`` of states in very different units.

    ``log2 s`` is the least-squares solution of ``log2 s_i - log2 s_j =
    log2 |a_ij|`` over the nonzero off-diagonal entries of ``A`` and
    ``log2 s_i = log2 |b_ik|`` over those of ``B`` (Curtis and Reid's
    logarithmic scaling, applied to a similarity): every entry of the scaled
    pair is as close to one as the structure allows. For the augmented model
    of eq. (4) the internal model's states, which carry output units, are
    scaled by the size of ``C_m``. Problems whose scaling would stay within
    three orders of magnitude are left as they are (``s = 1``), so ordinary
    designs are untouched.

    References
    ----------
    A. R. Curtis and J. K. Reid, "On the automatic scaling of matrices for
    Gaussian elimination", IMA J. Appl. Math. 10 (1972) 118-124.
    """
    n = A.shape[0]
    off_diagonal = A.copy()
    np.fill_diagonal(off_diagonal, 0.0)
    rows, cols = np.nonzero(off_diagonal)
    b_rows, b_cols = np.nonzero(B)
    equations = len(rows) + len(b_rows) + n
    system = np.zeros((equations, n))
    target = np.zeros(equations)
    system[np.arange(len(rows)), rows] = 1.0
    system[np.arange(len(rows)), cols] -= 1.0
    target[: len(rows)] = np.log2(np.abs(off_diagonal[rows, cols]))
    offset = len(rows)
    system[offset + np.arange(len(b_rows)), b_rows] = 1.0
    target[offset : offset + len(b_rows)] = np.log2(np.abs(B[b_rows, b_cols]))
    system[offset + len(b_rows) + np.arange(n), np.arange(n)] = 1e-3  # fixes states the rest leaves free
    exponents = np.round(np.linalg.lstsq(system, target, rcond=None)[0])
    if np.ptp(exponents) <= np.log2(1e3):
        return np.ones(n)
    return np.exp2(exponents)


WEIGHT_SCALE_LIMIT = 1e8
"""How far apart (as a ratio) the state weight seen through the model and ``R`` may be before an error says so."""


def weight_scale_hint(A, B, Q, R):
    """A sentence suggesting to rescale Q/R when they are orders of magnitude apart from the model's gain.

    ``max_m ||(A^m B)^T Q (A^m B)||`` over the first ``n`` steps is ``Q``
    seen through the model's Markov parameters (for the augmented model of
    eq. (4) and ``Q = C^T Q_y C`` its first term is ``g_1^T Q_y g_1``);
    compared with ``||R||`` it says whether the weights are in the model's units.
    """
    seen, power = 0.0, B
    with np.errstate(all="ignore"):
        for _ in range(max(1, A.shape[0])):
            seen = max(seen, np.linalg.norm(np.nan_to_num(power.T @ Q @ power), 2))
            power = A @ power
        ratio = seen / np.linalg.norm(R, 2)
    if ratio == 0.0 or not (1.0 / WEIGHT_SCALE_LIMIT < ratio < WEIGHT_SCALE_LIMIT):
        return (f". The weights are far apart relative to the model's gain (Q seen through the model's Markov "
                f"parameters / R = {ratio:.1e}): rescale Q or R (PredictiveILC: weights='normalised')")
    return ""


def _require_stabilisable(A, B, Q, pair):
    """PBH tests: every mode with |z| >= 1 controllable, none on |z| = 1 unseen by Q.

    Controllability and detectability do not change when ``B`` or ``Q`` is
    scaled, so both are normalised by their norms first and the rank tests
    are relative: a model in badly chosen units passes as it should.
    """
    n = A.shape[0]
    B_unit = B / max(np.linalg.norm(B, 2), np.finfo(float).tiny)
    Q_unit = Q / max(np.linalg.norm(Q, 2), np.finfo(float).tiny)
    scale = max(1.0, np.linalg.norm(A, 2))
    for z in np.linalg.eigvals(A):
        if abs(z) < 1.0 - 1e-9:
            continue
        pencil = np.hstack([(z * np.eye(n) - A) / scale, B_unit])
        if np.linalg.svd(pencil, compute_uv=False)[-1] < 1e-9:
            raise NotStabilisableError(
                f"{pair} is not stabilisable: the mode at z = {z:.6g} (|z| = {abs(z):.6g}) is not "
                "controllable, so no gain can move it inside the prescribed radius"
            )
        if abs(abs(z) - 1.0) < 1e-9:
            column = np.vstack([(z * np.eye(n) - A) / scale, Q_unit])
            if np.linalg.svd(column, compute_uv=False)[-1] < 1e-9:
                raise NotStabilisableError(
                    f"(Q, {pair.split(',')[0].strip('(')}) is not detectable: the mode at z = {z:.6g} on "
                    "the unit circle is not weighted by Q, so the Riccati equation has no stabilising solution"
                )


@dataclass(frozen=True)
class PredictiveGains:
    """Everything the predictive ILC law (22) needs, computed once at design time.

    Attributes
    ----------
    Omega : ndarray, shape (N_tot, N_tot)
        ``sum_m phi(m)^T Q phi(m) + R_L`` of (19) (docs/notes.md, note 9 shapes).
    Psi : ndarray, shape (N_tot, n)
        ``sum_m phi(m)^T Q A^m`` of (19).
    R_L : ndarray, shape (N_tot, N_tot)
        ``sum_{m=0}^{Np} L_blk(m) R L_blk(m)^T`` of (16)-(18): ``R kron I`` up to the
        truncation of the orthonormality sum at ``Np``.
    K_eta : ndarray, shape (N_tot, n)
        ``Omega^-1 Psi``, so that (20) reads ``eta_{k+1} = -K_eta x + learn eta_k``.
    learn : ndarray, shape (N_tot, N_tot)
        ``Omega^-1 R_L``, the trial-to-trial contraction of the coefficients
        (docs/notes.md, note 12).
    K_mpc : ndarray, shape (m_u, n)
        ``L^T(0) Omega^-1 Psi``, eq. (23).
    learning_gain : ndarray, shape (m_u, N_tot)
        ``L^T(0) Omega^-1 R_L``, the coefficient of ``eta_k`` in (22).
    Q_design, R_design : ndarray
        Weights actually used in Omega and Psi (``Q_alpha``, ``R_alpha`` of (37)
        in the prescribed-degree-of-stability design, else ``Q``, ``R``).
    alpha : float
        Model scaling of (38) (1 for the plain cost).
    riccati_P, riccati_K : ndarray or None
        Solution of (36) used to form ``Q_alpha`` and its gain.
    triangular : ndarray
        ``R`` of the QR factorisation ``M = Q R`` with ``Omega = M^T M``.
    projection_weights : ndarray, shape (Np+1, N_tot, m_u)
        ``alpha^-m Q_m^T R_root`` for the projected reading: with them
        ``R^-1 sum_m W_m u^s(p+m)`` is ``Omega^-1 sum_m L_blk(m) R alpha^-m u^s(p+m)``.
    K_disturbance : ndarray, shape (N_tot, Np m_d), or None
        With ``disturbance=`` of :func:`predictive_gains` only.
    """

    Omega: np.ndarray
    Psi: np.ndarray
    R_L: np.ndarray
    K_eta: np.ndarray
    learn: np.ndarray
    K_mpc: np.ndarray
    learning_gain: np.ndarray
    Q_design: np.ndarray
    R_design: np.ndarray
    alpha: float
    riccati_P: object
    riccati_K: object
    triangular: np.ndarray
    projection_weights: np.ndarray
    K_disturbance: object = None

    def solve_triangular(self, rhs):
        """``Omega^-1 M^T b`` given ``Q^T b`` (the QR factors of the design): ``R^-1 rhs``."""
        return scipy.linalg.solve_triangular(self.triangular, rhs, check_finite=False)


def predictive_gains(A, B, Q, R, laguerre, Np, pole_radius=None, alpha=None, disturbance=None):
    """Compute the predictive ILC gains of eqs. (19)-(23), optionally with (36)-(38).

    Parameters
    ----------
    A, B : ndarray
        Augmented model (4).
    Q, R : ndarray
        Validated weights (``Q`` symmetric PSD ``n x n``, ``R`` symmetric PD).
    laguerre : StackedLaguerre
        One basis per input.
    Np : int
        Prediction horizon.
    pole_radius : float, optional
        ``lambda`` of (36). With it the design follows steps 1-3 of Sec. 4.
    alpha : float, optional
        Scaling of (38); must exceed the spectral radius of ``A``. With
        ``alpha`` but no ``pole_radius`` the same procedure is applied with
        ``lambda = 1`` (exponential data weighting for a well-conditioned
        prediction; the target is then the plain DLQR gain).
    disturbance : ndarray, shape (n, m_d), optional
        ``E`` of a known signal in the prediction, ``x(m+1) = A x(m) + B u(m)
        - E w(m+1)`` over the window; with it the result's ``K_disturbance``
        is the gain of ``eta* = -K_eta x - K_disturbance [w(p+1); ...; w(p+Np)]``
        from the same least-squares problem (the preview of
        :mod:`pilc.constrained.predictive`).

    Returns
    -------
    PredictiveGains
    """
    if not isinstance(laguerre, StackedLaguerre):
        raise PilcValueError("laguerre must be a StackedLaguerre")
    pole_radius, alpha = check_scaling(A, pole_radius, alpha)
    riccati_P = riccati_K = None
    if pole_radius is None and alpha is None:
        A_d, B_d, Q_d, R_d, scale = A, B, Q, R, 1.0
    else:
        radius = 1.0 if pole_radius is None else pole_radius
        riccati_K, riccati_P = lqr_equivalent_gain(A, B, Q, R, pole_radius)
        ratio = radius / alpha
        Q_d = ratio**2 * Q + (1.0 - ratio**2) * riccati_P
        R_d = ratio**2 * R
        A_d, B_d, scale = A / alpha, B / alpha, alpha
    n = A.shape[0]
    columns = laguerre.columns(Np + 1)
    n_coef = laguerre.n_coefficients
    # Omega = M^T M and [Psi, R_L] = M^T [N_state, N_input] for the stacked
    # weighted predictions below; solving the least-squares problem with M by
    # QR instead of the normal equations with Omega squares-roots the
    # condition number (Omega reaches 1e14 with harmonics in D(z)).
    Q_root = _psd_root(Q_d)
    R_root = _psd_root(R_d)
    input_rows = np.einsum("ab,mib->mai", R_root, columns).reshape(-1, n_coef)
    state_rows = np.empty((Np, n, n_coef))
    free_rows = np.empty((Np, n, n))
    n_d = 0 if disturbance is None else disturbance.shape[1]
    disturbance_rows = np.empty((Np, n, Np * n_d))
    disturbance_state = np.zeros((n, Np * n_d))  # d (scaled x(m)) / d [w(p+1); ...; w(p+Np)]
    phi = np.zeros((n, n_coef))
    A_power = np.eye(n)
    for m in range(1, Np + 1):
        phi = A_d @ phi + B_d @ columns[m - 1].T
        A_power = A_d @ A_power
        state_rows[m - 1] = Q_root @ phi
        free_rows[m - 1] = Q_root @ A_power
        if n_d:
            disturbance_state = A_d @ disturbance_state
            disturbance_state[:, (m - 1) * n_d : m * n_d] -= scale ** (-m) * disturbance
            disturbance_rows[m - 1] = Q_root @ disturbance_state
    M = np.vstack([state_rows.reshape(-1, n_coef), input_rows])
    targets = np.zeros((M.shape[0], n + n_coef + Np * n_d))
    targets[: Np * n, :n] = free_rows.reshape(-1, n)
    targets[Np * n :, n : n + n_coef] = input_rows
    if n_d:
        targets[: Np * n, n + n_coef :] = disturbance_rows.reshape(-1, Np * n_d)
    orthogonal, triangular = scipy.linalg.qr(M, mode="economic", check_finite=False)
    diagonal = np.abs(np.diag(triangular))
    if diagonal.min() <= 1e-14 * diagonal.max():
        raise PilcValueError(
            "Omega of eq. (19) is numerically singular: the Laguerre coefficients are not determined by "
            "the cost; keep N <= Np + 1 (pulse functions, a = 0 or close to it) or lower N"
        )
    solution = scipy.linalg.solve_triangular(triangular, orthogonal.T @ targets, check_finite=False)
    K_eta, learn = solution[:, :n], solution[:, n : n + n_coef]
    m_u = B.shape[1]
    input_basis = orthogonal[Np * n :].reshape(Np + 1, m_u, n_coef)
    decay = scale ** -np.arange(Np + 1.0)
    projection_weights = np.einsum("m,mai,ab->mib", decay, input_basis, R_root)
    Omega = M.T @ M
    Psi = M.T @ targets[:, :n]
    R_L = input_rows.T @ input_rows
    L0_T = laguerre.L0.T
    return PredictiveGains(
        Omega=Omega,
        Psi=Psi,
        R_L=R_L,
        K_eta=K_eta,
        learn=learn,
        K_mpc=L0_T @ K_eta,
        learning_gain=L0_T @ learn,
        Q_design=Q_d,
        R_design=R_d,
        alpha=scale,
        riccati_P=riccati_P,
        riccati_K=riccati_K,
        triangular=triangular,
        projection_weights=projection_weights,
        K_disturbance=solution[:, n + n_coef :] if n_d else None,
    )
