"""The step protocol start_trial / step / end_trial, and predictive ILC driven through it.

Also checks the first trial against an independent plain-numpy
re-implementation of the paper: the augmented model (4), Laguerre functions
from their z-transforms (10), the gains (19), (23) with the prescribed
degree of stability (36)-(38), u^s = -K_mpc x with eta_{-1} = 0 (28), the
reduced-order observer (25) and u = u^s / D(q^-1); later trials of the
"stored" reading against eqs. (20)-(22) (second trial: eq. 32).
"""

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import pilc
from pilc import InternalModel, PredictiveILC
from pilc.design import PolePlacementObserver
from pilc.errors import PilcUsageError, PilcValueError

DT = 0.25
GM = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), DT)
GP = pilc.zoh(control.tf([0.8], [15.0, 8.0, 1.0]), DT)
DESIGN = dict(a=0.35, N=10, Np=100, pole_radius=0.4, alpha=1.1)
T = 60
R_RAMP = 0.2 + 0.01 * np.arange(T)


def _law(**changes):
    kwargs = dict(DESIGN)
    kwargs.update(changes)
    internal_model = kwargs.pop("internal_model", InternalModel.ramp())
    return PredictiveILC(GM, internal_model, **kwargs)


def _run_by_hand(law, plant, r, n_trials, d_in=None, d_out=None):
    """Drive a law sample by sample, exactly as documented in pilc.engine.simulate."""
    A, B, C = plant.A, plant.B, plant.C
    n_samples = r.shape[0]
    d_in = np.zeros((n_samples, B.shape[1])) if d_in is None else d_in
    d_out = np.zeros((n_samples, C.shape[0])) if d_out is None else d_out
    inputs = np.empty((n_trials, n_samples, B.shape[1]))
    outputs = np.empty((n_trials, n_samples, C.shape[0]))
    for k in range(n_trials):
        x = np.zeros(A.shape[0])
        law.start_trial()
        for p in range(n_samples):
            y = C @ x + d_out[p]
            u = np.asarray(law.step(y, r[p]), dtype=float)
            x = A @ x + B @ (u + d_in[p])
            inputs[k, p] = u
            outputs[k, p] = y
        law.end_trial()
    return inputs, outputs


# --------------------------------------------------------------------------
# Call order
# --------------------------------------------------------------------------
def test_step_outside_a_trial_raises_usage_error():
    """step before start_trial, and after end_trial, is a PilcUsageError (also RuntimeError)."""
    law = _law()
    with pytest.raises(PilcUsageError, match=r"step\(\) called outside a trial; call start_trial\(\) first") as info:
        law.step(0.0, 0.0)
    assert isinstance(info.value, RuntimeError)
    assert isinstance(info.value, pilc.PilcError)
    law.start_trial()
    law.step(0.0, 0.1)
    law.end_trial()
    with pytest.raises(PilcUsageError, match=r"step\(\) called outside a trial"):
        law.step(0.0, 0.1)
    assert law.trials_completed == 1


def test_end_trial_before_any_step_raises():
    """An empty trial cannot be ended; end_trial outside a trial neither."""
    law = _law()
    with pytest.raises(PilcUsageError, match=r"end_trial\(\) called outside a trial"):
        law.end_trial()
    law.start_trial()
    with pytest.raises(PilcUsageError, match=r"end_trial\(\) called before any step\(\)"):
        law.end_trial()
    assert law.trials_completed == 0
    assert law.trial_length is None
    # still inside the trial: it can go on normally
    law.step(0.0, 0.1)
    law.end_trial()
    assert law.trials_completed == 1
    assert law.trial_length == 1


def test_start_trial_twice_raises():
    """start_trial inside a trial is refused."""
    law = _law()
    law.start_trial()
    with pytest.raises(PilcUsageError, match=r"start_trial\(\) called inside a trial; call end_trial\(\) first"):
        law.start_trial()


def test_shorter_second_trial_raises_and_learning_is_untouched():
    """A trial shorter than the first is refused at end_trial, naming both lengths; nothing is learnt."""
    law = _law()
    _run_by_hand(law, GP, R_RAMP[:, None], 1)
    stored = law.previous_coefficients
    law.start_trial()
    for p in range(T - 10):
        law.step(0.01 * p, R_RAMP[p])
    with pytest.raises(PilcValueError, match=rf"reference has {T - 10} samples but earlier trials had {T}; the trial length must not change"):
        law.end_trial()
    assert law.trials_completed == 1
    assert law.trial_length == T
    np.testing.assert_array_equal(law.previous_coefficients, stored)
    # The law is out of the trial and usable: its next trial equals a second trial of a clean twin.
    twin = _law()
    hand_law, _ = _run_by_hand(law, GP, R_RAMP[:, None], 1)
    twin_inputs, _ = _run_by_hand(twin, GP, R_RAMP[:, None], 2)
    np.testing.assert_array_equal(hand_law[0], twin_inputs[1])


def test_longer_second_trial_raises_at_the_extra_sample():
    """A trial longer than the first is refused at the first extra step, naming the length."""
    law = _law()
    _run_by_hand(law, GP, R_RAMP[:, None], 1)
    law.start_trial()
    for p in range(T):
        law.step(0.0, R_RAMP[p])
    with pytest.raises(PilcValueError, match=rf"reference is longer than the {T} samples of earlier trials"):
        law.step(0.0, 0.0)
    # the refused sample was not consumed: the trial can still be ended with T samples
    law.end_trial()
    assert law.trials_completed == 2
    assert law.trial_length == T


def test_simulate_trials_with_a_different_length_after_reset_false():
    """simulate_trials(reset=False) with another reference length fails on the length."""
    law = _law()
    pilc.simulate_trials(GP, law, R_RAMP, 1)
    with pytest.raises(PilcValueError, match=rf"longer than the {T} samples"):
        pilc.simulate_trials(GP, law, np.r_[R_RAMP, 1.0], 1, reset=False)


# --------------------------------------------------------------------------
# reset, hand-driving, readings of eta_k
# --------------------------------------------------------------------------
def test_reset_forgets_learning():
    """After reset() the next trial equals a first trial bit for bit."""
    law = _law()
    inputs, _ = _run_by_hand(law, GP, R_RAMP[:, None], 3)
    assert np.abs(inputs[2] - inputs[0]).max() > 1e-4  # it did learn
    law.reset()
    assert law.trials_completed == 0
    assert law.trial_length is None
    assert law.previous_coefficients is None
    after, _ = _run_by_hand(law, GP, R_RAMP[:, None], 1)
    np.testing.assert_array_equal(after[0], inputs[0])
    fresh, _ = _run_by_hand(_law(), GP, R_RAMP[:, None], 1)
    np.testing.assert_array_equal(after[0], fresh[0])


def test_reset_inside_a_trial_and_new_length_allowed():
    """reset() mid-trial abandons the trial; a new trial length is then allowed."""
    law = _law()
    _run_by_hand(law, GP, R_RAMP[:, None], 2)
    law.start_trial()
    law.step(0.0, 0.0)
    law.reset()
    with pytest.raises(PilcUsageError):
        law.step(0.0, 0.0)
    shorter = R_RAMP[:40, None]
    after, _ = _run_by_hand(law, GP, shorter, 1)
    fresh, _ = _run_by_hand(_law(), GP, shorter, 1)
    np.testing.assert_array_equal(after, fresh)
    assert law.trial_length == 40


@pytest.mark.parametrize("previous_trial", ["stored", "projected"])
def test_hand_driven_step_api_equals_simulate_trials(previous_trial):
    """Driving the law by hand gives exactly the inputs of simulate_trials' step loop (with disturbances).

    (The fused kernel path is compared with the step loop in tests/test_kernels.py.)
    """
    rng = np.random.default_rng(2024)
    d_in = 0.05 * rng.standard_normal((T, 1))
    d_out = 0.02 * rng.standard_normal((T, 1))
    sim = pilc.simulate_trials(
        GP, _law(previous_trial=previous_trial), R_RAMP, 4, input_disturbance=d_in, output_disturbance=d_out, engine="steps"
    )
    hand_inputs, hand_outputs = _run_by_hand(_law(previous_trial=previous_trial), GP, R_RAMP[:, None], 4, d_in, d_out)
    np.testing.assert_array_equal(hand_inputs, sim.inputs)
    np.testing.assert_array_equal(hand_outputs, sim.true_outputs)


def test_stored_and_projected_share_first_trial_and_differ_afterwards():
    """The readings of eta_k (docs/notes.md, note 11) only matter from trial 2 on."""
    stored = pilc.simulate_trials(GP, _law(previous_trial="stored"), R_RAMP, 3)
    projected = pilc.simulate_trials(GP, _law(previous_trial="projected"), R_RAMP, 3)
    np.testing.assert_array_equal(stored.inputs[0], projected.inputs[0])
    np.testing.assert_array_equal(stored.outputs[0], projected.outputs[0])
    for k in (1, 2):
        assert np.abs(stored.inputs[k] - projected.inputs[k]).max() > 1e-3
    # both learn: trial 2 differs from trial 1
    for res in (stored, projected):
        assert np.abs(res.inputs[1] - res.inputs[0]).max() > 1e-3


# --------------------------------------------------------------------------
# Independent re-implementation of eqs. (4), (10), (19)-(25), (36)-(38)
# --------------------------------------------------------------------------
OBSERVER_POLES = (0.3, 0.5)


def _augmented_siso(Am, Bm, Cm, d):
    """Eq. (4) for one output: A = [[Am, 0], [Cm Am, A_d]], B = [Bm; Cm Bm; 0], C = [0, 1, 0...]."""
    n1, g = Am.shape[0], d.size - 1
    A = np.zeros((n1 + g, n1 + g))
    A[:n1, :n1] = Am
    A[n1, :n1] = (Cm @ Am).ravel()
    A[n1, n1:] = -d[1:]
    for i in range(1, g):
        A[n1 + i, n1 + i - 1] = 1.0
    B = np.concatenate([Bm.ravel(), (Cm @ Bm).ravel(), np.zeros(g - 1)])[:, None]
    C = np.zeros((1, n1 + g))
    C[0, n1] = 1.0
    return A, B, C


def _laguerre_functions(a, N, n_samples):
    """L(m) = [l_1(m) ... l_N(m)] as impulse responses of the transfer functions (10)."""
    impulse = np.zeros(n_samples)
    impulse[0] = 1.0
    columns = [scipy.signal.lfilter([np.sqrt(1.0 - a * a)], [1.0, -a], impulse)]
    for _ in range(1, N):
        columns.append(scipy.signal.lfilter([-a, 1.0], [1.0, -a], columns[-1]))
    return np.column_stack(columns)  # (n_samples, N)


def _gains(A, B, Q, R, a, N, Np, lam, alpha):
    """Omega, Psi, R_L of (19) for the scaled design (36)-(38); K_mpc of (23)."""
    P = scipy.linalg.solve_discrete_are(A / lam, B / lam, Q, R)
    gam = lam / alpha
    Q_a = gam**2 * Q + (1.0 - gam**2) * P
    R_a = gam**2 * R
    A_d, B_d = A / alpha, B / alpha
    L = _laguerre_functions(a, N, Np + 1)
    R_L = sum(np.outer(L[m], L[m]) * R_a[0, 0] for m in range(Np + 1))
    n = A.shape[0]
    powers = [np.eye(n)]
    for _ in range(Np):
        powers.append(A_d @ powers[-1])
    Omega = R_L.copy()
    Psi = np.zeros((N, n))
    for m in range(1, Np + 1):
        phi = sum(powers[m - i - 1] @ B_d @ L[i][None, :] for i in range(m))  # (n, N), eq. (14) corrected
        Omega += phi.T @ Q_a @ phi
        Psi += phi.T @ Q_a @ powers[m]
    K_mpc = L[0] @ np.linalg.solve(Omega, Psi)
    return Omega, Psi, R_L, K_mpc[None, :], L[0]


def _ackermann_observer(Am, Cm, poles):
    """K_ob with eig(Am - K_ob Cm) = poles (second-order model), by Ackermann's formula."""
    n1 = Am.shape[0]
    coefficients = np.poly(poles)
    char = sum(c * np.linalg.matrix_power(Am, n1 - i) for i, c in enumerate(coefficients))
    O = np.vstack([Cm @ np.linalg.matrix_power(Am, i) for i in range(n1)])
    unit = np.zeros((n1, 1))
    unit[-1, 0] = 1.0
    return char @ np.linalg.solve(O, unit)


def _reference_trials(plant, Am, Bm, Cm, d, K_ob, K_eta, learn, L0, r, n_trials):
    """Trials of eq. (22) with the stored eta_k (20), eta_{-1} = 0, observer (25), u = u^s / D.

    ``K_eta = Omega^-1 Psi`` and ``learn = Omega^-1 R_L``, so that
    ``K_mpc = L0^T K_eta`` (23) and ``L0^T learn`` is the gain on eta_k in (22).
    """
    g = d.size - 1
    n_samples = r.size
    K = L0 @ K_eta
    eta_prev = np.zeros((n_samples, L0.size))
    inputs = np.zeros((n_trials, n_samples))
    filtered = np.zeros((n_trials, n_samples))
    for k in range(n_trials):
        x = np.zeros(plant.A.shape[0])
        xs_hat = np.zeros(Am.shape[0])
        y_hist = np.zeros(g)  # y(p-1), ..., y(p-g)
        e_hist = np.zeros(g)
        u_hist = np.zeros(g)
        eta_now = np.zeros_like(eta_prev)
        for p in range(n_samples):
            y = (plant.C @ x)[0]
            e = y - r[p]  # eq. (5)
            x_hat = np.concatenate([xs_hat, [e], e_hist[: g - 1]])  # eq. (7), gamma copies
            us = -K @ x_hat + L0 @ learn @ eta_prev[p]  # eq. (22)
            eta_now[p] = -K_eta @ x_hat + learn @ eta_prev[p]  # eq. (20), stored for the next trial
            u = us - d[1:] @ u_hist  # u = u^s / D(q^-1)
            ys = y + d[1:] @ y_hist  # y^s = D(q^-1) y
            xs_hat = Am @ xs_hat + Bm[:, 0] * us + K_ob[:, 0] * (ys - (Cm @ xs_hat)[0])  # eq. (25)
            x = plant.A @ x + plant.B[:, 0] * u
            y_hist = np.r_[y, y_hist[:-1]]
            e_hist = np.r_[e, e_hist[:-1]]
            u_hist = np.r_[u, u_hist[:-1]]
            inputs[k, p] = u
            filtered[k, p] = us
        eta_prev = eta_now
    return inputs, filtered


@pytest.mark.parametrize("internal_model", [InternalModel.ramp(), InternalModel.constant()], ids=["ramp", "constant"])
def test_trials_match_independent_reimplementation(internal_model):
    """First trial: u^s = -K_mpc x (28) with observer (25); trials 2-3: stored eta_k of (20)-(22)."""
    n_trials = 3
    law = _law(internal_model=internal_model, observer=PolePlacementObserver(OBSERVER_POLES))
    Am, Bm, Cm = GM.A, GM.B, GM.C
    d = internal_model.coefficients
    A, B, C = _augmented_siso(Am, Bm, Cm, d)
    np.testing.assert_allclose(law.augmented.A, A, rtol=0, atol=1e-14)
    np.testing.assert_allclose(law.augmented.B, B, rtol=0, atol=1e-14)
    Q, R = C.T @ C, np.eye(1)
    Omega, Psi, R_L, K, L0 = _gains(A, B, Q, R, DESIGN["a"], DESIGN["N"], DESIGN["Np"], DESIGN["pole_radius"], DESIGN["alpha"])
    # The reference solves the normal equations with Omega, whose own rounding
    # error is about cond(Omega) * eps relative; pilc solves the equivalent
    # least-squares problem by QR. Allow 10x that bound.
    tolerance = 10 * np.linalg.cond(Omega) * np.finfo(float).eps
    np.testing.assert_allclose(law.K_mpc, K, rtol=tolerance, atol=0)
    np.testing.assert_allclose(L0, law.laguerre.L0[:, 0], rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(R_L, np.eye(DESIGN["N"]) * (DESIGN["pole_radius"] / DESIGN["alpha"]) ** 2, atol=1e-12)
    K_ob = _ackermann_observer(Am, Cm, OBSERVER_POLES)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(Am - K_ob @ Cm).real), OBSERVER_POLES, atol=1e-10)
    np.testing.assert_allclose(law.K_ob, K_ob, rtol=1e-8, atol=1e-12)
    assert np.all(np.abs(np.linalg.eigvals(A - B @ K)) < DESIGN["pole_radius"])

    # The re-implementation with pilc's own gains reproduces the law to rounding (structure check).
    res = pilc.simulate_trials(GP, law, R_RAMP, n_trials)
    same_gains_u, _ = _reference_trials(
        GP, Am, Bm, Cm, d, law.K_ob, law.gains.K_eta, law.contraction, law.laguerre.L0[:, 0], R_RAMP, n_trials
    )
    scale = np.abs(same_gains_u).max()
    np.testing.assert_allclose(res.inputs[:, :, 0], same_gains_u, rtol=0, atol=1e-12 * scale)

    # With the independently computed gains. Omega is ill-conditioned, so the gains solved
    # from it are only defined to about cond(Omega) * eps relative: equally valid solves (LU
    # here, QR in pilc, on any CPU's BLAS) differ by that much. The tolerance carries that
    # precision through the trajectory: the trajectory's sensitivity to a relative gain
    # perturbation is measured by perturbing the gains along a few random sign patterns, and
    # the bound is 10x (precision x sensitivity), as for K_mpc above.
    K_eta = np.linalg.solve(Omega, Psi)
    learn = np.linalg.solve(Omega, R_L)
    expected_u, expected_us = _reference_trials(GP, Am, Bm, Cm, d, K_ob, K_eta, learn, L0, R_RAMP, n_trials)
    gain_precision = np.linalg.cond(Omega) * np.finfo(float).eps
    rng = np.random.default_rng(0)
    step = 1e-7  # well above rounding, well inside the linear range
    sensitivity = 1.0
    for _ in range(3):
        perturbed_u, _ = _reference_trials(
            GP, Am, Bm, Cm, d, K_ob,
            K_eta * (1 + step * rng.choice([-1.0, 1.0], K_eta.shape)),
            learn * (1 + step * rng.choice([-1.0, 1.0], learn.shape)),
            L0, R_RAMP, n_trials,
        )
        sensitivity = max(sensitivity, np.abs(perturbed_u - expected_u).max() / (step * scale))
    tol = dict(rtol=0, atol=10 * gain_precision * sensitivity * scale)
    assert tol["atol"] < 1e-3 * np.abs(expected_u[1] - expected_u[0]).max()  # still far below the learning term
    np.testing.assert_allclose(res.inputs[0, :, 0], expected_u[0], **tol)
    # u^s = D(q^-1) u is the filtered input of the first trial, eq. (28)
    np.testing.assert_allclose(internal_model.filter(res.inputs[0, :, 0]), expected_us[0], **tol)
    # later trials, stored reading: eq. (32) on trial 2, (20)-(22) in general
    for k in range(1, n_trials):
        np.testing.assert_allclose(res.inputs[k, :, 0], expected_u[k], **tol)


def test_second_trial_is_eq_32():
    """u_2^s = -K_mpc x_2 - K_1 x_1 with K_1 = L(0)^T Omega^-1 R_L Omega^-1 Psi (eq. 32)."""
    law = _law(observer=PolePlacementObserver(OBSERVER_POLES))
    res = pilc.simulate_trials(GP, law, R_RAMP, 2)
    states = []  # rebuild x_1(p), x_2(p) of (7) from the observer (25) and the measured errors
    d = law.internal_model.coefficients
    Am, Bm, Cm = GM.A, GM.B, GM.C
    for k in range(2):
        us = law.internal_model.filter(res.inputs[k, :, 0])
        ys = law.internal_model.filter(res.outputs[k, :, 0])
        e = res.outputs[k, :, 0] - R_RAMP
        xs_hat = np.zeros(2)
        trial = []
        for p in range(T):
            e_prev = e[p - 1] if p >= 1 else 0.0
            trial.append(np.r_[xs_hat, e[p], e_prev])
            xs_hat = Am @ xs_hat + Bm[:, 0] * us[p] + law.K_ob[:, 0] * (ys[p] - (Cm @ xs_hat)[0])
        states.append(np.array(trial))
    assert d.size == 3
    K1 = law.laguerre.L0.T @ np.linalg.solve(law.Omega, law.R_L) @ np.linalg.solve(law.Omega, law.Psi)
    expected_us2 = -states[1] @ law.K_mpc[0] - states[0] @ K1[0]
    us2 = law.internal_model.filter(res.inputs[1, :, 0])
    np.testing.assert_allclose(us2, expected_us2, rtol=1e-8, atol=1e-10 * np.abs(us2).max())
    expected_us1 = -states[0] @ law.K_mpc[0]
    np.testing.assert_allclose(law.internal_model.filter(res.inputs[0, :, 0]), expected_us1, rtol=1e-8, atol=1e-10 * np.abs(us2).max())
