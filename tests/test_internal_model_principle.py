"""Internal model principle (Sec. 2, eq. 1; Sec. 5): embedded reference modes are tracked exactly.

With plant-model mismatch (the Sec. 5 pair: design model
G_m = 1.2/((6s+1)(3s+1)), plant G_p = 0.8/((5s+1)(3s+1)), ZOH at 0.25 s) the
predictive ILC law (22) with the observer (25) and u = u^s / D(q^-1) drives the
steady-state error to zero for every reference annihilated by D(z), on every
trial, as long as the along-the-trial loop is stable. A D(z) that misses a
mode (1 - z^-1 for a ramp, Sec. 5's comparison) leaves a constant error, which
is predicted here from an independent closed-loop steady-state calculation.
"""

import control
import numpy as np
import pytest

import pilc
from pilc import InternalModel, PredictiveILC

DT = 0.25
GM = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), DT)  # (6s+1)(3s+1) = 18s^2 + 9s + 1
GP = pilc.zoh(control.tf([0.8], [15.0, 8.0, 1.0]), DT)  # (5s+1)(3s+1) = 15s^2 + 8s + 1
DESIGN = dict(a=0.35, N=10, Np=100, pole_radius=0.4, alpha=1.1)
TAIL = 50  # samples at the end of the trial where the steady state is checked
TOL = 1e-8


def _closed_loop(law, plant):
    """Independent closed loop of plant + law on its first trial (eta_{-1} = 0, eq. 28).

    State z = [x_plant; x^s_hat; y(p-1..p-gamma); r(p-1..p-gamma); u(p-1..p-gamma)],
    z(p+1) = M z(p) + N r(p), and the error r(p) - y(p) = Ce z(p) + De r(p).
    Built from eq. (7) (gamma copies of e = y - r), u^s = -K_mpc x (28), the
    observer (25) with y^s = D(q^-1) y, and u = u^s / D(q^-1).
    """
    aug = law.augmented
    Am, Bm, Cm = aug.model.A, aug.model.B, aug.model.C
    n1, g, m_y, m_u = aug.n1, aug.gamma, aug.m_y, aug.m_u
    d = law.internal_model.coefficients[1:]
    K, K_ob = law.K_mpc, law.K_ob
    Ap, Bp, Cp = plant.A, plant.B, plant.C
    n_p = Ap.shape[0]
    sizes = [n_p, n1, g * m_y, g * m_y, g * m_u]
    edges = np.cumsum([0] + sizes)
    n_z = edges[-1]

    def step(z, r):
        xp, xs = z[edges[0] : edges[1]], z[edges[1] : edges[2]]
        y_past = z[edges[2] : edges[3]].reshape(g, m_y)
        r_past = z[edges[3] : edges[4]].reshape(g, m_y)
        u_past = z[edges[4] : edges[5]].reshape(g, m_u)
        y = Cp @ xp
        e = y - r
        e_past = y_past - r_past
        x_aug = np.concatenate([xs, e, e_past[: g - 1].ravel()])
        us = -K @ x_aug
        u = us - d @ u_past
        ys = y + d @ y_past
        xs_next = Am @ xs + Bm @ us + K_ob @ (ys - Cm @ xs)
        z_next = np.concatenate(
            [
                Ap @ xp + Bp @ u,
                xs_next,
                np.vstack([y, y_past[:-1]]).ravel(),
                np.vstack([r, r_past[:-1]]).ravel(),
                np.vstack([u, u_past[:-1]]).ravel(),
            ]
        )
        return z_next, r - y

    M = np.zeros((n_z, n_z))
    Ce = np.zeros((m_y, n_z))
    for j in range(n_z):
        unit = np.zeros(n_z)
        unit[j] = 1.0
        M[:, j], Ce[:, j] = step(unit, np.zeros(m_y))
    N = np.zeros((n_z, m_y))
    De = np.zeros((m_y, m_y))
    for j in range(m_y):
        unit = np.zeros(m_y)
        unit[j] = 1.0
        N[:, j], De[:, j] = step(np.zeros(n_z), unit)
    return M, N, Ce, De


def _tail_error(result):
    """max |r - y| over the last TAIL samples of each trial."""
    return np.abs(result.errors[:, -TAIL:, :]).max(axis=(1, 2))


@pytest.mark.parametrize("previous_trial", ["stored", "projected"])
@pytest.mark.parametrize("input_disturbance", [None, 0.05], ids=["no-disturbance", "constant-disturbance"])
def test_ramp_tracked_exactly_with_double_integrator(previous_trial, input_disturbance):
    """D = (1 - z^-1)^2 (Sec. 5): ramp + offset tracked with zero steady-state error on every trial."""
    T = 400
    r = 0.2 + 0.01 * np.arange(T)
    law = PredictiveILC(GM, InternalModel.ramp(), previous_trial=previous_trial, **DESIGN)
    d_in = None if input_disturbance is None else np.full(T, input_disturbance)
    res = pilc.simulate_trials(GP, law, r, 3, input_disturbance=d_in)
    assert np.all(np.abs(res.errors[:, :5, 0]).max(axis=1) > 0.1)  # a real transient at the start
    assert np.all(_tail_error(res) < TOL), _tail_error(res)


@pytest.mark.parametrize("previous_trial", ["stored", "projected"])
@pytest.mark.parametrize("omega, T", [(1.0, 400), (0.7, 500)])
def test_sinusoid_plus_offset_tracked_exactly(previous_trial, omega, T):
    """D = (1 - z^-1)(1 - 2 cos(w) z^-1 + z^-2), eq. (1): r = c + A sin(w p) tracked exactly."""
    p = np.arange(T)
    r = 0.5 + 0.3 * np.sin(omega * p)
    law = PredictiveILC(GM, InternalModel(integrators=1, frequencies=[omega]), previous_trial=previous_trial, **DESIGN)
    res = pilc.simulate_trials(GP, law, r, 3)
    assert np.all(_tail_error(res) < TOL), _tail_error(res)


def test_sinusoid_not_tracked_without_its_frequency():
    """The counterpart: with only 1 - z^-1 the same sinusoid leaves a persistent error."""
    T, omega = 400, 1.0
    r = 0.5 + 0.3 * np.sin(omega * np.arange(T))
    law = PredictiveILC(GM, InternalModel.constant(), **DESIGN)
    res = pilc.simulate_trials(GP, law, r, 2)
    assert np.all(_tail_error(res) > 1e-2)


def test_single_integrator_leaves_predicted_constant_ramp_error():
    """D = 1 - z^-1 on a ramp (Sec. 5 comparison): constant error, equal to the predicted steady state.

    For r(p) = c0 + s p the stable closed loop settles to z(p) = z0 + z1 p with
    z1 = (I - M)^-1 N s and z0 = (I - M)^-1 (N c0 - z1); the error is then
    Ce z0 + De c0 + (Ce z1 + De s) p, whose slope must vanish (one integrator).
    """
    T, c0, s = 400, 0.2, 0.01
    r = c0 + s * np.arange(T)
    law = PredictiveILC(GM, InternalModel.constant(), **DESIGN)
    M, N, Ce, De = _closed_loop(law, GP)
    assert np.max(np.abs(np.linalg.eigvals(M))) < 0.95  # the mismatched loop is stable
    I = np.eye(M.shape[0])
    z1 = np.linalg.solve(I - M, N[:, 0] * s)
    z0 = np.linalg.solve(I - M, N[:, 0] * c0 - z1)
    slope = Ce @ z1 + De[:, 0] * s
    predicted = (Ce @ z0 + De[:, 0] * c0)[0]
    assert abs(slope[0]) < 1e-12
    assert predicted > 1e-3  # clearly nonzero: the output lags the ramp

    res = pilc.simulate_trials(GP, law, r, 3)
    tail = res.errors[:, -TAIL:, 0]
    assert tail[0] == pytest.approx(np.full(TAIL, predicted), rel=1e-8, abs=1e-12)
    # every trial: a constant, clearly nonzero steady-state error (learning does not remove it)
    assert np.all(np.abs(tail).min(axis=1) > 1e-4)
    assert np.all(np.ptp(tail, axis=1) < 1e-9)
    # and the double integrator does far better on the same ramp (Sec. 5: E_k 7.5x smaller there)
    law2 = PredictiveILC(GM, InternalModel.ramp(), **DESIGN)
    res2 = pilc.simulate_trials(GP, law2, r, 3)
    assert np.all(res2.E < res.E)


def test_closed_loop_model_reproduces_the_law():
    """Guard for the helper above: its first-trial error equals pilc's simulation."""
    T = 120
    r = 0.2 + 0.01 * np.arange(T)
    law = PredictiveILC(GM, InternalModel.constant(), **DESIGN)
    M, N, Ce, De = _closed_loop(law, GP)
    z = np.zeros(M.shape[0])
    errors = []
    for p in range(T):
        errors.append(Ce @ z + De[:, 0] * r[p])
        z = M @ z + N[:, 0] * r[p]
    res = pilc.simulate_trials(GP, law, r, 1)
    np.testing.assert_allclose(res.errors[0], np.array(errors), rtol=1e-9, atol=1e-11)


def _two_by_two(tau1, tau2, k1, k2, coupling=(0.3, 0.2), dt=0.5):
    """Coupled 2x2 plant: x' = diag(-1/tau) x + B u, y = x, with input coupling; ZOH."""
    A = np.diag([-1.0 / tau1, -1.0 / tau2])
    B = np.array([[k1 / tau1, coupling[0] * k1 / tau1], [coupling[1] * k2 / tau2, k2 / tau2]])
    return pilc.zoh(control.ss(A, B, np.eye(2), np.zeros((2, 2))), dt)


@pytest.mark.parametrize("previous_trial", ["stored", "projected"])
def test_mimo_constant_reference_with_gain_mismatch(previous_trial):
    """2x2, D = 1 - z^-1, gains -20%/+25% and time constants off: zero error on both channels."""
    T = 150
    model = _two_by_two(5.0, 6.0, 1.0, 1.0)
    plant = _two_by_two(4.0, 7.0, 0.8, 1.25, coupling=(0.35, 0.15))
    law = PredictiveILC(
        model, InternalModel.constant(), a=[0.3, 0.4], N=[6, 5], Np=60, pole_radius=0.5, alpha=1.1,
        previous_trial=previous_trial,
    )
    r = np.tile([1.0, -0.5], (T, 1))
    d_in = np.tile([0.1, -0.2], (T, 1))  # constant load disturbance, also annihilated by D
    res = pilc.simulate_trials(plant, law, r, 3, input_disturbance=d_in)
    # open loop the mismatch would matter: the plant's DC gain differs from the model's
    assert np.abs(plant.dc_gain() - model.dc_gain()).max() > 0.1
    for channel in range(2):
        assert np.abs(res.errors[:, :3, channel]).max() > 0.1
        assert np.all(np.abs(res.errors[:, -30:, channel]).max(axis=1) < TOL)
