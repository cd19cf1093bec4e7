"""Tests of the predictive ILC gains (eqs. 14-23) and the Riccati design of Sec. 4
(eqs. 26-27, 36-38; docs/notes.md, notes 8-10, 13-14, 22).

Every reference value is computed here from scratch (augmented matrices built by
hand from eq. (4), DARE solved with scipy / python-control, Laguerre functions from
scipy.signal.lfilter, lifted least-squares matrices), never taken from pilc.
"""

import control
import numpy as np
import pytest
import scipy.linalg
from scipy.signal import lfilter

from pilc import InternalModel, PredictiveILC
from pilc.design import lqr_equivalent_gain
from pilc.errors import NotStabilisableError, PoleRadiusWarning
from pilc.errors import PilcValueError

# ----------------------------------------------------------------------------
# independent helpers
# ----------------------------------------------------------------------------


def _augment(Am, Bm, Cm, d):
    """Eq. (4) by hand: A = [[A_m, 0], [C_hat, A_d]], B = [B_m; C_m B_m; 0], C = [0 I 0]."""
    Am, Bm, Cm = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (Am, Bm, Cm))
    n1, m_u, m_y = Am.shape[0], Bm.shape[1], Cm.shape[0]
    gamma = len(d) - 1
    A_d = np.zeros((gamma * m_y, gamma * m_y))
    for i in range(gamma):
        A_d[:m_y, i * m_y : (i + 1) * m_y] = -d[i + 1] * np.eye(m_y)
    A_d[m_y:, : (gamma - 1) * m_y] = np.eye((gamma - 1) * m_y)
    C_hat = np.vstack([Cm @ Am, np.zeros(((gamma - 1) * m_y, n1))])
    A = np.block([[Am, np.zeros((n1, gamma * m_y))], [C_hat, A_d]])
    B = np.vstack([Bm, Cm @ Bm, np.zeros(((gamma - 1) * m_y, m_u))])
    C = np.hstack([np.zeros((m_y, n1)), np.eye(m_y), np.zeros((m_y, (gamma - 1) * m_y))])
    return A, B, C


def _dlqr(A, B, Q, R, radius=1.0):
    """DLQR gain and DARE solution of (A/radius, B/radius, Q, R) with scipy (eqs. 27, 36)."""
    A_s, B_s = A / radius, B / radius
    P = scipy.linalg.solve_discrete_are(A_s, B_s, Q, R)
    K = np.linalg.solve(R + B_s.T @ P @ B_s, B_s.T @ P @ A_s)
    return K, P


def _laguerre(a, N, n_samples):
    """l_1..l_N of eq. (10) as impulse responses (cascade of lfilter sections), (n_samples, N)."""
    impulse = np.zeros(n_samples)
    impulse[0] = 1.0
    out = np.empty((n_samples, N))
    signal = lfilter([np.sqrt(1 - a * a)], [1.0, -a], impulse)
    for h in range(N):
        out[:, h] = signal
        signal = lfilter([-a, 1.0], [1.0, -a], signal)
    return out


def _lifted_gains(A, B, Q, R, bases, Np):
    """Omega, Psi, R_L of (19) from the lifted least-squares form of cost (15).

    X = [x(1); ...; x(Np)] = Phi x(0) + Gamma U, U = [u^s(0); ...; u^s(Np)] = Lam eta,
    J = X^T Qbar X + U^T Rbar U (eta_k = 0), so Omega = Lam^T (Gamma^T Qbar Gamma + Rbar) Lam,
    Psi = Lam^T Gamma^T Qbar Phi and R_L = Lam^T Rbar Lam.
    """
    n, m_u = B.shape
    N_tot = sum(N for _, N in bases)
    Lam = np.zeros(((Np + 1) * m_u, N_tot))
    col = 0
    for j, (a, N) in enumerate(bases):
        Lam[j :: m_u, col : col + N] = _laguerre(a, N, Np + 1)
        col += N
    Gamma = np.zeros((Np * n, (Np + 1) * m_u))
    Phi = np.zeros((Np * n, n))
    for m in range(1, Np + 1):
        Phi[(m - 1) * n : m * n] = np.linalg.matrix_power(A, m)
        for i in range(m):
            Gamma[(m - 1) * n : m * n, i * m_u : (i + 1) * m_u] = np.linalg.matrix_power(A, m - 1 - i) @ B
    Qbar = np.kron(np.eye(Np), Q)
    Rbar = np.kron(np.eye(Np + 1), R)
    R_L = Lam.T @ Rbar @ Lam
    Omega = Lam.T @ (Gamma.T @ Qbar @ Gamma + Rbar) @ Lam
    Psi = Lam.T @ Gamma.T @ Qbar @ Phi
    L0 = np.zeros((m_u, N_tot))
    col = 0
    for j, (a, N) in enumerate(bases):
        L0[j, col : col + N] = _laguerre(a, N, 1)[0]
        col += N
    return Omega, Psi, R_L, L0


def _rel(K, K_ref):
    return np.max(np.abs(K - K_ref)) / np.max(np.abs(K_ref))


# ----------------------------------------------------------------------------
# models
# ----------------------------------------------------------------------------

RAMP = [1.0, -2.0, 1.0]
CONSTANT = [1.0, -1.0]


def _sec5_zoh():
    """G_m(s) = 1.2/((6s+1)(3s+1)) sampled at 0.25 s (Sec. 5), via python-control directly."""
    sys_d = control.c2d(control.tf2ss(control.tf([1.2], [18.0, 9.0, 1.0])), 0.25, method="zoh")
    return np.asarray(sys_d.A), np.asarray(sys_d.B), np.asarray(sys_d.C)


def _sec5_printed():
    """The printed A_m, B_m, C_m of Sec. 5 (docs/notes.md, note 6)."""
    return np.array([[1.8417, -0.8465], [1.0, 0.0]]), np.array([[1.0], [0.0]]), np.array([[0.003, 0.0027]])


def _mimo():
    """A seeded stable 2x2 plant of order 4 (spectral radius 0.8)."""
    rng = np.random.default_rng(1)
    Am = rng.standard_normal((4, 4))
    Am *= 0.8 / np.max(np.abs(np.linalg.eigvals(Am)))
    return Am, rng.standard_normal((4, 2)), rng.standard_normal((2, 4))


SEC5_MODELS = {"zoh": _sec5_zoh, "printed": _sec5_printed}


# ----------------------------------------------------------------------------
# lqr_equivalent_gain, eqs. (26)-(27) and (36)
# ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "case, radius",
    [("zoh", 0.4), ("printed", 0.4), ("zoh", None), ("mimo", 0.5), ("mimo", None)],
)
def test_lqr_equivalent_gain_matches_dlqr(case, radius):
    """K, P of (A/lambda, B/lambda, Q, R) equal control.dlqr and scipy's DARE; P solves (36);
    eig(A - B K) lie inside lambda."""
    if case == "mimo":
        Am, Bm, Cm = _mimo()
        A, B, C = _augment(Am, Bm, Cm, CONSTANT)
        R = np.diag([1.0, 2.0])
    else:
        A, B, C = _augment(*SEC5_MODELS[case](), RAMP)
        R = np.eye(1)
    Q = C.T @ C
    lam = 1.0 if radius is None else radius
    K, P = lqr_equivalent_gain(A, B, Q, R, pole_radius=radius)
    K_ctrl, P_ctrl, _ = control.dlqr(A / lam, B / lam, Q, R)
    K_sp, P_sp = _dlqr(A, B, Q, R, lam)
    assert K.shape == (B.shape[1], A.shape[0]) and P.shape == A.shape
    np.testing.assert_allclose(K, K_ctrl, rtol=1e-7, atol=1e-9 * np.max(np.abs(K_ctrl)))
    np.testing.assert_allclose(K, K_sp, rtol=1e-9, atol=1e-11 * np.max(np.abs(K_sp)))
    np.testing.assert_allclose(P, P_sp, rtol=1e-9, atol=1e-11 * np.max(np.abs(P_sp)))
    # residual of the modified Riccati equation (36)
    A_s, B_s = A / lam, B / lam
    residual = (
        A_s.T @ P @ A_s
        - A_s.T @ P @ B_s @ np.linalg.solve(R + B_s.T @ P @ B_s, B_s.T @ P @ A_s)
        + Q
        - P
    )
    assert np.max(np.abs(residual)) < 1e-8 * max(1.0, np.max(np.abs(P)))
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < lam


# ----------------------------------------------------------------------------
# K_mpc -> DLQR gain (Sec. 4, docs/notes.md, note 13)
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["zoh", "printed"])
def test_K_mpc_converges_to_riccati_gain_sec5(which):
    """Sec. 5 design (a = 0.35, N = 10, Np = 100, lambda = 0.4, alpha = 1.1, D = (1 - z^-1)^2):
    K_mpc of (23) via (36)-(38) is within 1e-3 (relative) of the DLQR gain of
    (A/lambda, B/lambda, C^T C, 1), and every pole of A - B K_mpc is inside lambda."""
    Am, Bm, Cm = SEC5_MODELS[which]()
    law = PredictiveILC((Am, Bm, Cm, 0.25), InternalModel.ramp(), a=0.35, N=10, Np=100, pole_radius=0.4, alpha=1.1)
    A, B, C = _augment(Am, Bm, Cm, RAMP)
    K_ref, _ = _dlqr(A, B, C.T @ C, np.eye(1), 0.4)
    assert law.K_mpc.shape == (1, 4)
    assert _rel(law.K_mpc, K_ref) < 1e-3
    poles = np.linalg.eigvals(A - B @ law.K_mpc)
    assert np.max(np.abs(poles)) < 0.4
    np.testing.assert_allclose(np.sort_complex(law.closed_loop_poles()), np.sort_complex(poles), atol=1e-9)
    assert law.achieved_pole_radius == pytest.approx(np.max(np.abs(poles)), abs=1e-12)
    np.testing.assert_allclose(law.riccati_gain(), K_ref, rtol=1e-9, atol=1e-12)


def test_K_mpc_converges_to_riccati_gain_mimo():
    """2x2 plant, D = 1 - z^-1, a = 0.3, N = 8, Np = 100, lambda = 0.5, alpha = 1.1, R = I:
    K_mpc within 1e-3 of the DLQR gain of (A/lambda, B/lambda, C^T C, I); poles inside lambda."""
    Am, Bm, Cm = _mimo()
    law = PredictiveILC((Am, Bm, Cm), InternalModel.constant(), a=0.3, N=8, Np=100, pole_radius=0.5, alpha=1.1)
    A, B, C = _augment(Am, Bm, Cm, CONSTANT)
    K_ref, _ = _dlqr(A, B, C.T @ C, np.eye(2), 0.5)
    n, N_tot = 6, 16
    assert law.K_mpc.shape == (2, n)
    assert law.Omega.shape == (N_tot, N_tot)
    assert law.Psi.shape == (N_tot, n)
    assert law.R_L.shape == (N_tot, N_tot)
    assert law.learning_gain.shape == (2, N_tot)
    assert _rel(law.K_mpc, K_ref) < 1e-3
    assert np.max(np.abs(np.linalg.eigvals(A - B @ law.K_mpc))) < 0.5
    assert law.achieved_pole_radius < 0.5


def test_K_mpc_mimo_per_input_bases():
    """Per-input (a_j, N_j) (docs/notes.md, note 8): phi has sum_j N_j columns; the gain still tends
    to the DLQR gain of (A/lambda, B/lambda, Q, R)."""
    Am, Bm, Cm = _mimo()
    R = np.diag([1.0, 3.0])
    law = PredictiveILC(
        (Am, Bm, Cm), InternalModel.constant(), a=[0.2, 0.4], N=[8, 10], Np=100, R=R, pole_radius=0.5, alpha=1.1
    )
    A, B, C = _augment(Am, Bm, Cm, CONSTANT)
    K_ref, _ = _dlqr(A, B, C.T @ C, R, 0.5)
    assert law.Omega.shape == (18, 18) and law.Psi.shape == (18, 6)
    assert _rel(law.K_mpc, K_ref) < 1e-3
    assert law.achieved_pole_radius < 0.5


@pytest.mark.parametrize("case", ["sec5", "mimo"])
def test_plain_pulse_design_is_finite_horizon_lqr(case):
    """a = 0, N = Np (pulse functions, docs/notes.md, note 10) without pole_radius/alpha: cost (15) is a
    finite-horizon LQR problem, so K_mpc equals the gain of the backward Riccati recursion
    from P = Q after Np - 1 steps (to 1e-8), and tends to the plain DLQR gain (27)."""
    if case == "sec5":
        Am, Bm, Cm = _sec5_zoh()
        D, d, R = InternalModel.ramp(), RAMP, np.eye(1)
    else:
        Am, Bm, Cm = _mimo()
        D, d, R = InternalModel.constant(), CONSTANT, np.eye(2)
    A, B, C = _augment(Am, Bm, Cm, d)
    Q = C.T @ C
    for Np in (20, 100):
        law = PredictiveILC((Am, Bm, Cm), D, a=0.0, N=Np, Np=Np, R=R)
        P = Q.copy()
        for _ in range(Np - 1):
            P = Q + A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        K_fh = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        assert _rel(law.K_mpc, K_fh) < 1e-8
    K_inf, _ = _dlqr(A, B, Q, R)
    assert _rel(law.K_mpc, K_inf) < 1e-3  # Np = N = 100
    assert np.max(np.abs(np.linalg.eigvals(A - B @ law.K_mpc))) < 1.0


# ----------------------------------------------------------------------------
# Omega, Psi, R_L (eqs. 14, 16-19) against a lifted least-squares computation
# ----------------------------------------------------------------------------


def test_Omega_Psi_R_L_plain_design_siso():
    """Eq. (19) with phi^T(m) = sum_{i<m} A^(m-i-1) B L^T(i) (docs/notes.md, notes 8-9): Omega, Psi,
    R_L, K_mpc = L^T(0) Omega^-1 Psi (23) and L^T(0) Omega^-1 R_L (22) match the lifted form."""
    Am, Bm, Cm = _sec5_zoh()
    A, B, C = _augment(Am, Bm, Cm, RAMP)
    Q, R, Np = C.T @ C, np.array([[0.7]]), 30
    law = PredictiveILC((Am, Bm, Cm), InternalModel.ramp(), a=0.5, N=4, Np=Np, R=0.7)
    Omega, Psi, R_L, L0 = _lifted_gains(A, B, Q, R, [(0.5, 4)], Np)
    np.testing.assert_allclose(law.R_L, R_L, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(law.Omega, Omega, rtol=1e-9, atol=1e-10 * np.max(np.abs(Omega)))
    np.testing.assert_allclose(law.Psi, Psi, rtol=1e-9, atol=1e-10 * np.max(np.abs(Psi)))
    K = L0 @ np.linalg.solve(Omega, Psi)
    np.testing.assert_allclose(law.K_mpc, K, rtol=1e-8, atol=1e-10 * np.max(np.abs(K)))
    G = L0 @ np.linalg.solve(Omega, R_L)
    np.testing.assert_allclose(law.learning_gain, G, rtol=1e-8, atol=1e-10 * np.max(np.abs(G)))


def test_Omega_Psi_alpha_design_mimo():
    """Sec. 4 steps 1-3: Omega, Psi are those of (A/alpha, B/alpha, Q_alpha, R_alpha) with
    Q_alpha = g^2 Q + (1 - g^2) P, R_alpha = g^2 R, g = lambda/alpha (37)-(38)."""
    Am, Bm, Cm = _mimo()
    A, B, C = _augment(Am, Bm, Cm, CONSTANT)
    Q, R, lam, alpha, Np = C.T @ C, np.diag([1.0, 2.0]), 0.5, 1.2, 25
    law = PredictiveILC(
        (Am, Bm, Cm), InternalModel.constant(), a=[0.3, 0.6], N=[3, 5], Np=Np, R=R, pole_radius=lam, alpha=alpha
    )
    _, P = _dlqr(A, B, Q, R, lam)
    g = lam / alpha
    Q_a, R_a = g**2 * Q + (1 - g**2) * P, g**2 * R
    Omega, Psi, R_L, L0 = _lifted_gains(A / alpha, B / alpha, Q_a, R_a, [(0.3, 3), (0.6, 5)], Np)
    np.testing.assert_allclose(law.R_L, R_L, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(law.Omega, Omega, rtol=1e-8, atol=1e-10 * np.max(np.abs(Omega)))
    np.testing.assert_allclose(law.Psi, Psi, rtol=1e-8, atol=1e-10 * np.max(np.abs(Psi)))
    K = L0 @ np.linalg.solve(Omega, Psi)
    np.testing.assert_allclose(law.K_mpc, K, rtol=1e-7, atol=1e-9 * np.max(np.abs(K)))


def test_R_L_tends_to_block_diagonal_R():
    """With a long horizon R_L = blkdiag(r_j I_{N_j}) for diagonal R (eqs. 16-18, docs/notes.md, note 8)."""
    Am, Bm, Cm = _mimo()
    law = PredictiveILC(
        (Am, Bm, Cm), InternalModel.constant(), a=[0.3, 0.5], N=[4, 6], Np=400, R=np.diag([2.0, 5.0])
    )
    np.testing.assert_allclose(law.R_L, np.diag([2.0] * 4 + [5.0] * 6), rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------
# failures and warnings
# ----------------------------------------------------------------------------


def test_not_stabilisable_pair_raises():
    """An uncontrollable mode outside lambda: no Riccati solution of (36); pilc raises
    NotStabilisableError (not LinAlgError) naming the pair."""
    A = np.diag([1.2, 0.5])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(NotStabilisableError, match=r"\(A, B\) is not stabilisable") as info:
        lqr_equivalent_gain(A, B, np.eye(2), np.eye(1))
    assert not isinstance(info.value, np.linalg.LinAlgError)
    # mode 0.5 is uncontrollable and lies outside lambda = 0.4
    A = np.diag([0.3, 0.5])
    with pytest.raises(NotStabilisableError, match=r"\(A/0\.4, B/0\.4\) is not stabilisable") as info:
        lqr_equivalent_gain(A, np.array([[1.0], [0.0]]), np.eye(2), np.eye(1), pole_radius=0.4)
    assert not isinstance(info.value, np.linalg.LinAlgError)


def test_undetectable_unit_circle_mode_raises():
    """A unit-circle mode not weighted by Q has no stabilising solution of (27): scipy's DARE
    silently returns a P whose closed loop keeps the pole at |z| = 1; pilc raises
    NotStabilisableError instead."""
    A = np.diag([1.0, 0.5])
    B = np.array([[1.0], [1.0]])
    Q = np.diag([0.0, 1.0])
    P = scipy.linalg.solve_discrete_are(A, B, Q, np.eye(1))
    K = np.linalg.solve(np.eye(1) + B.T @ P @ B, B.T @ P @ A)
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) > 1 - 1e-9
    with pytest.raises(NotStabilisableError, match="not detectable") as info:
        lqr_equivalent_gain(A, B, Q, np.eye(1))
    assert not isinstance(info.value, np.linalg.LinAlgError)


def test_predictive_ilc_with_unstabilisable_plant_raises():
    """PredictiveILC on a plant whose uncontrollable mode (0.6) exceeds lambda = 0.4."""
    Am = np.diag([0.9, 0.6])
    Bm = np.array([[1.0], [0.0]])
    Cm = np.array([[1.0, 1.0]])
    with pytest.raises(NotStabilisableError, match=r"\(A/0\.4, B/0\.4\) is not stabilisable"):
        PredictiveILC((Am, Bm, Cm), InternalModel.constant(), a=0.3, N=4, Np=30, pole_radius=0.4, alpha=1.1)


def test_pole_radius_warning_when_design_misses_radius():
    """N = 1, Np = 10 on the Sec. 5 model is far from the Riccati gain (36): the achieved
    radius (checked independently) exceeds lambda = 0.4, and PoleRadiusWarning is emitted."""
    Am, Bm, Cm = _sec5_zoh()
    with pytest.warns(PoleRadiusWarning, match="exceeds pole_radius=0.4"):
        law = PredictiveILC((Am, Bm, Cm), InternalModel.ramp(), a=0.35, N=1, Np=10, pole_radius=0.4, alpha=1.1)
    A, B, _ = _augment(Am, Bm, Cm, RAMP)
    radius = np.max(np.abs(np.linalg.eigvals(A - B @ law.K_mpc)))
    assert radius > 0.4
    assert law.achieved_pole_radius == pytest.approx(radius, abs=1e-12)


def test_alpha_must_exceed_spectral_radius():
    """Sec. 4 step 2: alpha^-1 A must be stable; D(z) puts poles on |z| = 1 (docs/notes.md, note 13)."""
    Am, Bm, Cm = _sec5_zoh()
    with pytest.raises(PilcValueError, match="alpha must exceed the spectral radius"):
        PredictiveILC((Am, Bm, Cm), InternalModel.ramp(), a=0.35, N=10, Np=100, pole_radius=0.4, alpha=1.0)


@pytest.mark.parametrize("radius", [0.0, 1.0, 1.5])
def test_pole_radius_out_of_range(radius):
    """lambda of (36) must lie in (0, 1)."""
    A, B, C = _augment(*_sec5_zoh(), RAMP)
    with pytest.raises(PilcValueError, match="1e-06 <= pole_radius < 1"):
        lqr_equivalent_gain(A, B, C.T @ C, np.eye(1), pole_radius=radius)
