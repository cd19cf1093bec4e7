"""The one step-protocol trial loop (pilc.engine.steps) and the one watchdog (pilc.Watchdog).

The simulator's step path and the machine runner share ``run_trial``; the
law's plan, the constrained warm start and the runner's fault policy share
``Watchdog``. Numbers of both are checked elsewhere against independent
computations (tests/test_engine.py, tests/test_machine.py); here the
contracts that tie the copies together.
"""

import control
import numpy as np
import pytest

import pilc
from pilc.engine.steps import Recorder, TrialPlant, TrialSignals, run_trial
from pilc.laws.description import Watchdog
from pilc.machine import FaultPolicy, SimulatedPlantIO, run_trials

DT = 0.25
MODEL = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), DT)
PLANT = pilc.zoh(control.tf([0.8], [15.0, 8.0, 1.0]), DT)
T = 60
REFERENCE = np.minimum(np.arange(T) * DT / 5.0, 1.0)[:, None]


class _Counting:
    """A law of the step protocol that records its calls and may fail at one sample."""

    n_inputs = n_outputs = 1

    def __init__(self, fail_at=None, gain=0.5):
        self.fail_at, self.gain = fail_at, gain
        self.calls = []
        self._p = 0

    def start_trial(self):
        self.calls.append("start")
        self._p = 0

    def step(self, y, r):
        if self._p == self.fail_at:
            raise RuntimeError("the law failed")
        self._p += 1
        return self.gain * (r - y)

    def end_trial(self):
        self.calls.append("end")

    def abort_trial(self):
        self.calls.append("abort")


def _plant(n_samples=T, **signals):
    return TrialPlant(PLANT, TrialSignals.checked(n_samples, 1, 1, **signals))


def test_a_failing_law_has_its_trial_discarded_and_the_error_propagates():
    law = _Counting(fail_at=3)
    recorder = Recorder(1, T, 1, 1, np.inf)
    with pytest.raises(RuntimeError, match="the law failed"):
        run_trial(law, _plant(), REFERENCE, 0, recorder)
    assert law.calls == ["start", "abort"]


def test_the_monitor_decides_whether_the_law_learns():
    law = _Counting()
    assert run_trial(law, _plant(), REFERENCE, 0, Recorder(1, T, 1, 1, np.inf))
    tight = Recorder(1, T, 1, 1, 1e-3)  # the true output leaves 1e-3 within the trial
    assert not run_trial(law, _plant(), REFERENCE, 0, tight)
    assert law.calls == ["start", "end", "start", "abort"]
    trial, sample, _ = tight.stop
    assert trial == 0 and 0 < sample < T
    assert np.all(np.isnan(tight.outputs[0, sample:])) and np.all(np.isfinite(tight.outputs[0, :sample]))


def test_the_trial_plant_is_the_simulators_signal_timing():
    """y(p) = C x(p) + d_out(p), ym = y + noise, x(p+1) = A x(p) + B (u(p) + d_in(p)), written out here."""
    d_in = 0.05 * np.sin(np.arange(T) / 4.0)[:, None]
    d_out = 0.01 * np.cos(np.arange(T) / 3.0)[:, None]
    plant = _plant(input_disturbance=d_in, output_disturbance=d_out, noise_std=1e-3, seed=5)
    noise = np.random.default_rng(5).standard_normal((1, T, 1))[0] * 1e-3
    A, B, C = (np.asarray(m) for m in (PLANT.A, PLANT.B, PLANT.C))
    x = np.zeros(A.shape[0])
    reply = plant.reset(0)
    for p in range(T):
        y = C @ x + d_out[p]
        np.testing.assert_allclose(reply.true_output, y, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(reply.output, y + noise[p], rtol=1e-13, atol=1e-15)
        u = np.array([np.sin(p / 5.0)])
        x = A @ x + B @ (u + d_in[p])
        reply = plant.exchange(p, u)


def test_noise_drawn_trial_by_trial_is_the_stream_drawn_at_once():
    at_once = TrialSignals.checked(T, 1, 2, noise_std=[1e-3, 2e-3], seed=11).noise(4)
    by_trial = TrialSignals.checked(T, 1, 2, noise_std=[1e-3, 2e-3], seed=11)
    np.testing.assert_array_equal(np.stack([by_trial.trial_noise(k) for k in (2, 0, 3, 1)])[[1, 3, 0, 2]], at_once)
    expected = np.random.default_rng(11).standard_normal((4, T, 2)) * [1e-3, 2e-3]
    np.testing.assert_array_equal(at_once, expected)
    mixed = TrialSignals.checked(T, 1, 2, noise_std=[1e-3, 2e-3], seed=11)
    mixed.noise(2)
    np.testing.assert_array_equal(mixed.trial_noise(3), expected[3])


def test_the_watchdog_trips_strictly_beyond_its_limit_on_any_channel():
    watchdog = Watchdog(0.1)
    r = np.array([1.0, 0.0])
    assert not watchdog.tripped(np.array([0.9, 0.1]), r)  # |error| = 0.1 on both: not beyond
    assert watchdog.tripped(np.array([1.0, -0.1001]), r)
    assert watchdog.tripped(np.array([0.8999, 0.0]), r)
    np.testing.assert_array_equal(watchdog.fallback_input(3, r, 2), [0.0, 0.0])
    np.testing.assert_array_equal(Watchdog(0.1, "reference").fallback_input(3, r, 2), r)
    table = np.arange(10.0).reshape(5, 2)
    np.testing.assert_array_equal(Watchdog(0.1, table).fallback_input(3, r, 2), [6.0, 7.0])


def test_the_runners_watchdog_is_the_laws_watchdog():
    """The runner's error_limit trips at the sample, and falls back to the input, of a law's own watchdog."""
    def feedback():
        return pilc.PredictiveILC(MODEL, pilc.InternalModel.ramp(), a=0.35, N=6, Np=40, R=1.0, pole_radius=0.5,
                                  alpha=1.1)

    limit = 0.02
    guarded = pilc.PredictiveWarmStartILC(feedback(), Q=1.0, R=0.1, error_limit=limit, fallback="reference")
    law_run = pilc.simulate_trials(PLANT, guarded, REFERENCE, 1, engine="steps")
    assert guarded.watchdog_fired
    policy = FaultPolicy(error_limit=limit, on_watchdog="fallback", fallback="reference")
    assert policy.watchdog == Watchdog(limit, "reference") and FaultPolicy().watchdog is None
    machine_run = run_trials(SimulatedPlantIO(PLANT, T), feedback(), REFERENCE, 1, 0.0, policy=policy)
    [fault] = machine_run.faults
    assert fault.kind == "watchdog"
    tripped = int(np.flatnonzero(np.max(np.abs(REFERENCE - law_run.outputs[0]), axis=1) > limit)[0])
    assert fault.sample == tripped
    np.testing.assert_array_equal(machine_run.inputs[0], law_run.inputs[0])


class _Breaking(SimulatedPlantIO):
    """A simulated plant whose exchange fails once, at one sample."""

    def __init__(self, *args, at, **kwargs):
        super().__init__(*args, **kwargs)
        self.at = at

    def exchange(self, sample, u):
        if sample == self.at:
            self.at = None
            raise RuntimeError("the plant I/O failed")
        return super().exchange(sample, u)


def test_a_machine_trial_that_raises_is_discarded_and_the_law_can_run_on():
    law = pilc.PhaseLeadILC(0.5, lead=3)
    plant = _Breaking(PLANT, T, at=7)
    with pytest.raises(RuntimeError, match="the plant I/O failed"):
        run_trials(plant, law, REFERENCE, 2, 0.0)
    after = run_trials(plant, law, REFERENCE, 2, 0.0, reset=False)
    fresh = run_trials(SimulatedPlantIO(PLANT, T), pilc.PhaseLeadILC(0.5, lead=3), REFERENCE, 2, 0.0)
    np.testing.assert_array_equal(after.inputs, fresh.inputs)
    assert after.learned.all()
