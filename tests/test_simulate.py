"""simulate_trials: trial loop, signal timing, disturbances, noise, E_k and divergence.

The simulator resets the plant state to zero before every trial (the
assumption under eq. 7) and reports ``E_k = sum_p ||r(p) - y_k(p)||^2``
(Sec. 5) on the measured output, and on the noise-free output (``E_true``).
Outputs are compared with an independent simulation by ``scipy.signal.dlsim``.
"""

import control
import numpy as np
import pytest
import scipy.signal

import pilc
from pilc import InternalModel, PredictiveILC
from pilc.errors import DivergenceError
from pilc.lti.models import as_discrete_model

DT = 0.25
GM = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), DT)
GP = pilc.zoh(control.tf([0.8], [15.0, 8.0, 1.0]), DT)

# A coupled, strictly proper 2x2 plant (3 states).
A2 = np.array([[0.7, 0.2, 0.0], [-0.1, 0.8, 0.1], [0.0, 0.3, 0.5]])
B2 = np.array([[1.0, 0.0], [0.5, 0.2], [0.0, 1.0]])
C2 = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -0.3]])
PLANT2 = (A2, B2, C2, 0.1)


class OpenLoopLaw(pilc.laws.ILCLaw):
    """Applies a fixed input per trial, ignoring the measurement (records what it saw)."""

    def __init__(self, inputs):
        inputs = np.asarray(inputs, dtype=float)
        if inputs.ndim == 2:
            inputs = inputs[None]
        super().__init__(inputs.shape[2], inputs.shape[2])  # square plants only
        self.inputs = inputs
        self.seen_y = []
        self.seen_r = []

    def _reset(self):
        self.seen_y = []
        self.seen_r = []

    def _start_trial(self):
        self.seen_y.append([])
        self.seen_r.append([])

    def _step(self, p, y, r):
        self.seen_y[-1].append(y.copy())
        self.seen_r[-1].append(r.copy())
        trial = min(self.trials_completed, self.inputs.shape[0] - 1)
        return self.inputs[trial, p].copy()

    def _end_trial(self, n_samples):
        pass


class ProportionalLaw(pilc.laws.ILCLaw):
    """u(p) = gain (r(p) - y(p)): a same-sample feedback law to check the timing."""

    def __init__(self, gain):
        super().__init__(1, 1)
        self.gain = gain

    def _reset(self):
        pass

    def _start_trial(self):
        pass

    def _step(self, p, y, r):
        return self.gain * (r - y)

    def _end_trial(self, n_samples):
        pass


class NaNLaw(pilc.laws.ILCLaw):
    """Returns ``bad`` at a given (trial, sample), else zero."""

    def __init__(self, trial, sample, bad=np.nan):
        super().__init__(1, 1)
        self.trial, self.sample, self.bad = trial, sample, bad

    def _reset(self):
        pass

    def _start_trial(self):
        pass

    def _step(self, p, y, r):
        if self.trials_completed == self.trial - 1 and p == self.sample:
            return np.array([self.bad])
        return np.zeros(1)

    def _end_trial(self, n_samples):
        pass


def _dlsim(model, u):
    """Independent simulation from x(0) = 0: y(p) = C x(p), x(p+1) = A x(p) + B u(p)."""
    model = as_discrete_model(model)
    D = np.zeros((model.n_outputs, model.n_inputs))
    dt = model.dt if isinstance(model.dt, float) else 1.0
    _, y, _ = scipy.signal.dlsim((model.A, model.B, model.C, D, dt), u, x0=np.zeros(model.n_states))
    return np.asarray(y).reshape(u.shape[0], model.n_outputs)


def _inputs(n_trials, T, m_u, seed):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_trials, T, m_u))


def test_result_arrays_are_trial_time_channel():
    """Every signal is (trial, time, channel); E_k is (trial,)."""
    n_trials, T = 3, 25
    law = OpenLoopLaw(_inputs(n_trials, T, 2, seed=1))
    r = np.column_stack([np.ones(T), np.linspace(0, 1, T)])
    res = pilc.simulate_trials(PLANT2, law, r, n_trials, noise_std=0.01, seed=3)
    assert res.reference.shape == (T, 2)
    assert res.outputs.shape == (n_trials, T, 2)
    assert res.true_outputs.shape == (n_trials, T, 2)
    assert res.inputs.shape == (n_trials, T, 2)
    assert res.errors.shape == (n_trials, T, 2)
    assert res.E.shape == (n_trials,)
    assert res.E_true.shape == (n_trials,)
    assert res.n_trials == n_trials
    np.testing.assert_array_equal(res.reference, r)


def test_siso_one_dimensional_reference_gets_a_channel_axis():
    """A 1-D reference is one channel: shapes (T, 1) and (trial, T, 1)."""
    T = 30
    law = OpenLoopLaw(np.ones((T, 1)))
    res = pilc.simulate_trials(GP, law, np.zeros(T), 2)
    assert res.reference.shape == (T, 1)
    assert res.outputs.shape == (2, T, 1)
    assert res.inputs.shape == (2, T, 1)
    assert res.dt == DT
    np.testing.assert_allclose(res.time, DT * np.arange(T), rtol=0, atol=1e-15)


def test_E_and_E_true_by_hand():
    """E_k sums (r - y_measured)^2 over time and channel; E_true uses the noise-free output."""
    n_trials, T = 3, 40
    law = OpenLoopLaw(_inputs(n_trials, T, 2, seed=2))
    r = np.column_stack([np.sin(0.2 * np.arange(T)), 0.5 * np.ones(T)])
    res = pilc.simulate_trials(
        PLANT2, law, r, n_trials, noise_std=[0.05, 0.2], seed=11, output_disturbance=0.1 * np.ones((T, 2))
    )
    for k in range(n_trials):
        by_hand = 0.0
        by_hand_true = 0.0
        for p in range(T):
            for j in range(2):
                by_hand += (r[p, j] - res.outputs[k, p, j]) ** 2
                by_hand_true += (r[p, j] - res.true_outputs[k, p, j]) ** 2
        assert res.E[k] == pytest.approx(by_hand, rel=1e-12)
        assert res.E_true[k] == pytest.approx(by_hand_true, rel=1e-12)
        np.testing.assert_allclose(res.errors[k], r - res.outputs[k], rtol=0, atol=1e-15)
    # With noise the two measures differ, and the noise-free one ignores the noise.
    assert np.all(np.abs(res.E - res.E_true) > 1e-3)
    noiseless = pilc.simulate_trials(PLANT2, law, r, n_trials, output_disturbance=0.1 * np.ones((T, 2)))
    np.testing.assert_allclose(res.E_true, noiseless.E, rtol=1e-12)
    np.testing.assert_array_equal(noiseless.E, noiseless.E_true)


def test_open_loop_outputs_match_dlsim_with_state_reset_each_trial():
    """y_k = dlsim(u_k + d_in) + d_out from x(0) = 0 on every trial; the law sees exactly y_k."""
    n_trials, T = 3, 60
    u = _inputs(n_trials, T, 1, seed=5)
    rng = np.random.default_rng(6)
    d_in = 0.3 * rng.standard_normal(T)
    d_out = 0.2 * np.sin(0.1 * np.arange(T))
    law = OpenLoopLaw(u)
    r = np.ones(T)
    res = pilc.simulate_trials(GP, law, r, n_trials, input_disturbance=d_in, output_disturbance=d_out)
    for k in range(n_trials):
        expected = _dlsim(GP, u[k] + d_in[:, None]) + d_out[:, None]
        np.testing.assert_allclose(res.true_outputs[k], expected, rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(res.outputs[k], res.true_outputs[k])
        np.testing.assert_array_equal(np.array(law.seen_y[k]), res.outputs[k])
        np.testing.assert_array_equal(np.array(law.seen_r[k])[:, 0], r)
        # inputs are the law's u, before the input disturbance is added
        np.testing.assert_array_equal(res.inputs[k], u[k])
    assert res.true_outputs[0, 0, 0] == pytest.approx(d_out[0])  # x(0) = 0: y(0) = d_out(0)


def test_mimo_open_loop_matches_dlsim_and_control_forced_response():
    """A coupled 2x2 plant: pilc, scipy.signal.dlsim and control.forced_response agree."""
    n_trials, T = 2, 50
    u = _inputs(n_trials, T, 2, seed=7)
    law = OpenLoopLaw(u)
    res = pilc.simulate_trials(PLANT2, law, np.zeros((T, 2)), n_trials)
    sys = control.ss(A2, B2, C2, np.zeros((2, 2)), 0.1)
    for k in range(n_trials):
        np.testing.assert_allclose(res.outputs[k], _dlsim(PLANT2, u[k]), rtol=1e-10, atol=1e-12)
        response = control.forced_response(sys, T=0.1 * np.arange(T), U=u[k].T, X0=np.zeros(3))
        np.testing.assert_allclose(res.outputs[k], np.asarray(response.outputs).T, rtol=1e-10, atol=1e-12)


def test_output_is_read_before_the_input_of_the_same_sample():
    """u(p) may use y(p): a proportional law matches x(p+1) = (A - k B C) x(p) + k B r(p)."""
    T, gain = 80, 0.7
    r = np.ones(T)
    res = pilc.simulate_trials(GP, ProportionalLaw(gain), r, 1)
    A, B, C = GP.A, GP.B, GP.C
    x = np.zeros(A.shape[0])
    for p in range(T):
        y = C @ x
        assert res.outputs[0, p, 0] == pytest.approx(y[0], abs=1e-13)
        u = gain * (r[p] - y)
        assert res.inputs[0, p, 0] == pytest.approx(u[0], abs=1e-13)
        x = A @ x + B @ u


def test_same_disturbance_every_trial_unless_given_per_trial():
    """A (time, channel) disturbance repeats every trial; a (trial, time, channel) one does not."""
    n_trials, T = 3, 40
    u = np.tile(np.linspace(0, 1, T)[:, None], (n_trials, 1, 1))
    rng = np.random.default_rng(8)
    d_in = rng.standard_normal((T, 1))
    d_out = rng.standard_normal(T)
    res = pilc.simulate_trials(GP, OpenLoopLaw(u), np.zeros(T), n_trials, input_disturbance=d_in, output_disturbance=d_out)
    for k in range(1, n_trials):
        np.testing.assert_array_equal(res.true_outputs[k], res.true_outputs[0])
    np.testing.assert_allclose(res.true_outputs[0], _dlsim(GP, u[0] + d_in) + d_out[:, None], rtol=1e-10, atol=1e-12)

    per_trial_in = rng.standard_normal((n_trials, T, 1))
    per_trial_out = rng.standard_normal((n_trials, T, 1))
    res3 = pilc.simulate_trials(
        GP, OpenLoopLaw(u), np.zeros(T), n_trials, input_disturbance=per_trial_in, output_disturbance=per_trial_out
    )
    for k in range(n_trials):
        expected = _dlsim(GP, u[k] + per_trial_in[k]) + per_trial_out[k]
        np.testing.assert_allclose(res3.true_outputs[k], expected, rtol=1e-10, atol=1e-12)
    assert np.abs(res3.true_outputs[1] - res3.true_outputs[0]).max() > 0.1


def test_same_seed_bit_identical_with_feedback_law():
    """Same seed: identical outputs, true outputs and inputs of predictive ILC (eq. 22) over trials."""
    T = 80
    r = 0.01 * np.arange(T)

    def run(seed):
        law = PredictiveILC(GM, InternalModel.ramp(), a=0.35, N=10, Np=100, pole_radius=0.4, alpha=1.1)
        return pilc.simulate_trials(GP, law, r, 3, noise_std=0.01, seed=seed)

    first, second, other = run(42), run(42), run(43)
    for name in ("outputs", "true_outputs", "inputs"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    np.testing.assert_array_equal(first.E, second.E)
    # the feedback law reacts to the noise, so another seed changes its inputs
    assert np.abs(first.inputs - other.inputs).max() > 1e-6


def test_different_seed_changes_only_measured_outputs_of_open_loop_law():
    """The seed changes the noise and nothing else: true outputs and inputs stay identical."""
    n_trials, T = 3, 50
    u = _inputs(n_trials, T, 2, seed=9)
    r = np.zeros((T, 2))
    a = pilc.simulate_trials(PLANT2, OpenLoopLaw(u), r, n_trials, noise_std=0.1, seed=1)
    b = pilc.simulate_trials(PLANT2, OpenLoopLaw(u), r, n_trials, noise_std=0.1, seed=2)
    np.testing.assert_array_equal(a.true_outputs, b.true_outputs)
    np.testing.assert_array_equal(a.inputs, b.inputs)
    np.testing.assert_array_equal(a.E_true, b.E_true)
    assert np.abs(a.outputs - b.outputs).min() > 0.0
    assert not np.array_equal(a.E, b.E)


def test_noise_realisation_depends_only_on_seed_and_has_the_given_std():
    """All noise is drawn up front: two different laws get the same noise; std per output."""
    n_trials, T = 4, 300
    r = np.zeros((T, 2))
    a = pilc.simulate_trials(PLANT2, OpenLoopLaw(_inputs(n_trials, T, 2, 1)), r, n_trials, noise_std=[0.0, 0.1], seed=5)
    b = pilc.simulate_trials(PLANT2, OpenLoopLaw(_inputs(n_trials, T, 2, 2)), r, n_trials, noise_std=[0.0, 0.1], seed=5)
    noise_a = a.outputs - a.true_outputs
    noise_b = b.outputs - b.true_outputs
    np.testing.assert_allclose(noise_a, noise_b, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(noise_a[..., 0], 0.0)  # zero std: that output is noise-free
    assert np.std(noise_a[..., 1]) == pytest.approx(0.1, rel=0.1)
    assert abs(np.mean(noise_a[..., 1])) < 0.02
    # new noise on every trial
    assert np.abs(noise_a[1, :, 1] - noise_a[0, :, 1]).max() > 0.05


def test_generator_as_seed():
    """A numpy Generator is accepted; equal generators give equal noise."""
    T = 30
    u = np.zeros((T, 1))
    a = pilc.simulate_trials(GP, OpenLoopLaw(u), np.zeros(T), 2, noise_std=0.1, seed=np.random.default_rng(3))
    b = pilc.simulate_trials(GP, OpenLoopLaw(u), np.zeros(T), 2, noise_std=0.1, seed=np.random.default_rng(3))
    np.testing.assert_array_equal(a.outputs, b.outputs)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_divergence_error_when_law_returns_non_finite(bad):
    """A non-finite input stops the run with DivergenceError naming trial and sample."""
    law = NaNLaw(trial=2, sample=3, bad=bad)
    with pytest.raises(DivergenceError, match=r"law returned a non-finite input at trial 2, sample 3"):
        pilc.simulate_trials(GP, law, np.ones(10), 3)
    assert issubclass(DivergenceError, pilc.PilcError)
    assert law.trials_completed == 1


def test_divergence_error_when_plant_output_blows_up():
    """An overflowing plant output is caught as DivergenceError, not returned."""
    explosive = (np.array([[1e200]]), np.array([[1.0]]), np.array([[1.0]]), 1.0)
    with np.errstate(over="ignore", invalid="ignore"):
        with pytest.raises(DivergenceError, match=r"left the divergence limit .* at trial 1, sample"):
            pilc.simulate_trials(explosive, OpenLoopLaw(np.ones((10, 1))), np.zeros(10), 1)


def test_reset_flag():
    """reset=True starts from a first trial; reset=False continues learning."""
    T = 20
    law = OpenLoopLaw(_inputs(3, T, 1, seed=4))
    first = pilc.simulate_trials(GP, law, np.zeros(T), 2)
    assert law.trials_completed == 2
    again = pilc.simulate_trials(GP, law, np.zeros(T), 2)
    np.testing.assert_array_equal(again.inputs, first.inputs)
    cont = pilc.simulate_trials(GP, law, np.zeros(T), 1, reset=False)
    assert law.trials_completed == 3
    np.testing.assert_array_equal(cont.inputs[0], law.inputs[2])
