"""The machine runner in one process: simulation equivalence, fault policies, trial logs, law state.

The plant runs as a Python object (:class:`pilc.machine.SimulatedPlantIO`) or
behind a wrapper that injects faults, so every policy of
:mod:`pilc.machine.faults` is checked against a closed-form consequence: a trial
that is not learned from leaves the law's state unchanged, so on a plant whose
disturbance repeats the next trial repeats the faulty trial's clean
counterpart sample for sample.
"""

import json
import time

import control
import numpy as np
import pytest

import pilc
from pilc import machine
from pilc.errors import PilcTypeError, PilcUsageError, PilcValueError, PlantNotAnsweringError, PlantProtocolError
from pilc.machine import FaultPolicy, SimulatedPlantIO, run_trials
from pilc.machine.plant_io import PlantIO, Reply

DT = 0.25
MODEL = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), DT)   # Sec. 5 design model
PLANT = pilc.zoh(control.tf([0.8], [15.0, 8.0, 1.0]), DT)   # Sec. 5 plant
T = 60
REFERENCE = np.minimum(np.arange(T) * DT / 5.0, 1.0)[:, None]
DISTURBANCE = 0.05 * np.sin(np.arange(T) / 4.0)[:, None]

MIMO_A = np.array([[0.9, 0.05, 0.0], [0.0, 0.8, 0.1], [0.0, 0.0, 0.7]])
MIMO_B = np.array([[1.0, 0.2], [0.1, 0.5], [0.0, 1.0]])
MIMO_C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
MIMO = (MIMO_A, MIMO_B, MIMO_C, 0.1)
MIMO_REFERENCE = np.column_stack([np.sin(np.arange(40) / 6.0), np.cos(np.arange(40) / 9.0) - 1.0])


def predictive(**overrides):
    parameters = {**dict(a=0.35, N=6, Np=40, R=1.0, pole_radius=0.5, alpha=1.1), **overrides}
    return pilc.PredictiveILC(MODEL, pilc.InternalModel.ramp(), **parameters)


LAWS = {
    "predictive_stored": lambda: predictive(),
    "predictive_projected": lambda: predictive(previous_trial="projected"),
    "norm_optimal_riccati": lambda: pilc.NormOptimalILC(MODEL, Q=1.0, R=0.1),
    "norm_optimal_lifted": lambda: pilc.NormOptimalILC(MODEL, Q=1.0, R=0.1, method="lifted", input_weight=0.01),
    "phase_lead": lambda: pilc.PhaseLeadILC(0.5, lead=3),
    "d_type": lambda: pilc.DTypeILC(0.5, lead=2, first_input="reference"),
    "q_filter": lambda: pilc.QFilterILC(0.5, lead=3, cutoff=0.4),
    "serial": lambda: pilc.SerialPredictiveILC(predictive(), Q=1.0, R=0.1),
    "warm_start": lambda: pilc.PredictiveWarmStartILC(predictive(), Q=1.0, R=0.1, error_limit=0.05,
                                                      fallback="reference"),
}


def chemical_like(seed=None, noise_std=None):
    return SimulatedPlantIO(PLANT, T, input_disturbance=DISTURBANCE, noise_std=noise_std, seed=seed)


# --------------------------------------------------------------------------
# The runner with a Python plant is simulate_trials
# --------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["predictive_stored", "norm_optimal_riccati", "serial", "warm_start"])
def test_runner_on_a_python_plant_equals_simulate_trials(name):
    result = run_trials(chemical_like(seed=4, noise_std=1e-3), LAWS[name](), REFERENCE, 4, 0.0)
    steps = pilc.simulate_trials(PLANT, LAWS[name](), REFERENCE, 4, input_disturbance=DISTURBANCE, noise_std=1e-3,
                                 seed=4, engine="steps")
    np.testing.assert_array_equal(result.outputs, steps.outputs)
    np.testing.assert_array_equal(result.inputs, steps.inputs)
    np.testing.assert_array_equal(result.true_outputs, steps.true_outputs)
    compiled = pilc.simulate_trials(PLANT, LAWS[name](), REFERENCE, 4, input_disturbance=DISTURBANCE,
                                    noise_std=1e-3, seed=4)
    np.testing.assert_allclose(result.E, compiled.E, rtol=1e-12, atol=0)
    assert result.learned.all() and result.total_resends == 0 and not result.faults


def test_mimo_plant_with_noise_and_per_trial_disturbance_equals_simulate_trials():
    """The noise stream (one block per trial) and per-trial disturbances follow simulate_trials."""
    rng = np.random.default_rng(11)
    d_out = 0.01 * rng.standard_normal((5, 40, 2))
    plant = pilc.PerturbedPlant(MIMO, gain_error=(0.1, -0.05), delay=1)
    io = SimulatedPlantIO(plant, 40, output_disturbance=d_out, noise_std=[1e-3, 2e-3], seed=9)
    law = pilc.NormOptimalILC(MIMO, Q=1.0, R=0.5)
    result = run_trials(io, law, MIMO_REFERENCE, 5, 0.0)
    expected = pilc.simulate_trials(plant, pilc.NormOptimalILC(MIMO, Q=1.0, R=0.5), MIMO_REFERENCE, 5,
                                    output_disturbance=d_out, noise_std=[1e-3, 2e-3], seed=9, engine="steps")
    np.testing.assert_array_equal(result.outputs, expected.outputs)
    np.testing.assert_array_equal(result.inputs, expected.inputs)
    with pytest.raises(PilcValueError, match="given for 5 trials; trial index 5 has none"):
        io.reset(5)


class _SimulatedClock:
    """Stands in for the runner's ``time``: ``monotonic`` reads simulated seconds, ``sleep`` advances them."""

    def __init__(self):
        self.now = 100.0

    def monotonic(self):
        return self.now

    def sleep(self, seconds):
        assert seconds >= 0
        self.now += seconds


def test_pacing_holds_the_deadlines_without_drift(monkeypatch):
    """Sample p is taken at t0 + p dt exactly: never before, and the work of earlier samples does not add up.

    Each exchange takes 2 ms of a 4 ms period on a simulated clock (so the
    check does not depend on this machine's load). A loop that slept dt after
    each sample would take sample p at t0 + p (dt + 2 ms), 58 ms late at the
    last of 30.
    """
    from pilc.machine import runner

    clock = _SimulatedClock()
    monkeypatch.setattr(runner, "time", clock)
    taken = []

    class Clocked(SimulatedPlantIO):
        def exchange(self, sample, u):
            reply = super().exchange(sample, u)
            clock.sleep(0.002)
            return reply

    class Recording(pilc.PhaseLeadILC):
        def step(self, y, r):
            taken.append(clock.monotonic())
            return super().step(y, r)

    dt = 0.004
    io = Clocked(PLANT, 30, input_disturbance=DISTURBANCE[:30])
    result = run_trials(io, Recording(0.5), REFERENCE[:30], 1, dt)
    lateness = np.array(taken) - taken[0] - np.arange(30) * dt
    np.testing.assert_allclose(lateness, 0.0, rtol=0, atol=1e-9)  # float sums of dt
    np.testing.assert_allclose(result.latency, 0.002, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.slack, 0.002, rtol=0, atol=1e-9)  # t0 + (p + 1) dt - (t0 + p dt + 2 ms)


# --------------------------------------------------------------------------
# Faults
# --------------------------------------------------------------------------
class Faulty(PlantIO):
    """A SimulatedPlantIO with measurements replaced, slowed or missing at chosen (trial index, sample)."""

    def __init__(self, inner, values=None, slow=None, dead=None, slow_seconds=0.01):
        self.inner, self.values, self.slow, self.dead = inner, values or {}, slow or set(), dead or set()
        self.slow_seconds = slow_seconds
        self.trial = None

    def info(self):
        return self.inner.info()

    def _replace(self, reply, sample):
        value = self.values.get((self.trial, sample))
        if value is None:
            return reply
        return Reply(np.full_like(reply.output, value), reply.resends, reply.true_output)

    def reset(self, trial_index):
        self.trial = trial_index
        return self._replace(self.inner.reset(trial_index), 0)

    def exchange(self, sample, u):
        if (self.trial, sample + 1) in self.dead:
            raise PlantNotAnsweringError("the plant did not answer (test)")
        if (self.trial, sample + 1) in self.slow:
            time.sleep(self.slow_seconds)
        return self._replace(self.inner.exchange(sample, u), sample + 1)


def clean_run(n_trials=4, law="predictive_stored"):
    return run_trials(chemical_like(), LAWS[law](), REFERENCE, n_trials, 0.0)


def test_nan_with_hold_is_logged_not_learned_and_the_next_trial_repeats_the_plan():
    clean = clean_run()
    io = Faulty(chemical_like(), values={(1, 20): np.nan})
    result = run_trials(io, LAWS["predictive_stored"](), REFERENCE, 4, 0.0)
    assert [f.to_dict() for f in result.faults] == [
        {"trial": 2, "sample": 20, "kind": "nan", "action": "hold", "detail": "measurement [nan]"}]
    assert result.learned.tolist() == [True, False, True, True]
    assert np.isnan(result.outputs[1, 20, 0]) and np.isnan(result.E[1])
    assert result.fault_codes[1, 20] == machine.FAULT_BITS["nan"] and result.fault_codes.sum() == 1
    np.testing.assert_array_equal(result.inputs[1, :20], clean.inputs[1, :20])   # the same plan until the fault
    np.testing.assert_array_equal(result.outputs[2:], clean.outputs[1:3])          # trial 2 not learned from
    np.testing.assert_array_equal(result.inputs[2:], clean.inputs[1:3])


def test_out_of_range_with_fallback_applies_the_fallback_to_the_end_of_the_trial():
    clean = clean_run(3)
    io = Faulty(chemical_like(), values={(0, 30): 5.0})
    policy = FaultPolicy(on_measurement="fallback", fallback="reference", output_range=(-2.0, 2.0))
    result = run_trials(io, LAWS["predictive_stored"](), REFERENCE, 3, 0.0, policy=policy)
    assert [(f.trial, f.sample, f.kind, f.action) for f in result.faults] == [(1, 30, "range", "fallback")]
    np.testing.assert_array_equal(result.inputs[0, 30:], REFERENCE[30:])
    np.testing.assert_array_equal(result.inputs[0, :30], clean.inputs[0, :30])
    assert result.learned.tolist() == [False, True, True]
    np.testing.assert_array_equal(result.outputs[1:], clean.outputs[:2])    # trial 2 is a first trial again


def test_abort_stops_the_trial_and_learn_from_faulty_lets_a_completed_trial_count():
    clean = clean_run(3)
    aborted = run_trials(Faulty(chemical_like(), values={(0, 10): np.inf}), LAWS["predictive_stored"](), REFERENCE, 3,
                         0.0, policy=FaultPolicy(on_measurement="abort"))
    assert aborted.learned.tolist() == [False, True, True]
    assert np.all(np.isnan(aborted.inputs[0, 10:])) and np.all(np.isnan(aborted.outputs[0, 11:]))
    np.testing.assert_array_equal(aborted.outputs[1:], clean.outputs[:2])
    learning = run_trials(Faulty(chemical_like(), values={(0, 10): 0.5}), LAWS["predictive_stored"](), REFERENCE, 2,
                          0.0, policy=FaultPolicy(output_range=(-0.4, 0.45), learn_from_faulty=True))
    assert learning.learned.tolist() == [True, True] and learning.faults[0].kind == "range"


class Refusing(Faulty):
    """Refuses the STEP of the given (trial, sample) pairs once each with an ERROR reply, or RESETs of trials."""

    def __init__(self, inner, steps=(), resets=()):
        super().__init__(inner)
        self.steps, self.resets = set(steps), set(resets)

    def reset(self, trial_index):
        if trial_index in self.resets:
            self.resets.discard(trial_index)
            error = PlantProtocolError("refused RESET (test): BUSY")
            error.code, error.name = 8, "BUSY"
            raise error
        return super().reset(trial_index)

    def exchange(self, sample, u):
        if (self.trial, sample) in self.steps:
            self.steps.discard((self.trial, sample))
            raise PlantProtocolError("refused STEP (test): INTERNAL")
        return super().exchange(sample, u)


@pytest.mark.parametrize("action", ["retry", "abort", "stop"])
def test_a_refused_request_is_handled_by_the_on_error_policy(action):
    clean = clean_run(4)
    io = Refusing(chemical_like(), steps={(1, 12)}, resets={3})
    result = run_trials(io, LAWS["predictive_stored"](), REFERENCE, 4, 0.0, policy=FaultPolicy(on_error=action))
    faults = [(f.trial, f.sample, f.kind, f.action) for f in result.faults]
    if action == "retry":        # each refusal happens once: the second attempt of trials 2 and 4 is clean
        assert faults == [(2, 12, "error", "retry"), (4, 0, "error", "retry")]
        np.testing.assert_array_equal(result.E, clean.E)
        assert result.completed == 4 and result.learned.all()
        assert result.fault_codes[1, 12] == result.fault_codes[3, 0] == machine.FAULT_BITS["error"]
    elif action == "abort":
        assert faults == [(2, 12, "error", "abort"), (4, 0, "error", "abort")]
        assert result.learned.tolist() == [True, False, True, False] and result.completed == 2
        np.testing.assert_array_equal(result.outputs[2], clean.outputs[1])   # trial 2 not learned from
        assert np.all(np.isnan(result.outputs[3])) and result.status == "completed"
    else:
        assert faults == [(2, 12, "error", "stop")] and result.n_trials == 2
        assert result.status == "stopped" and result.reason.startswith("trial 2: error at sample 12 (on_error = stop)")


def test_a_late_measurement_is_a_fault_and_a_dead_plant_aborts_the_trial():
    io = Faulty(chemical_like(), slow={(0, 5)}, dead={(1, 7)}, slow_seconds=0.03)
    result = run_trials(io, LAWS["phase_lead"](), REFERENCE, 3, 0.0, policy=FaultPolicy(late_limit=0.02))
    kinds = [(f.trial, f.sample, f.kind, f.action) for f in result.faults]
    assert kinds == [(1, 5, "late", "hold"), (2, 6, "no_reply", "abort")]
    assert result.latency[0, 4] >= 0.03
    assert result.learned.tolist() == [False, False, True]
    assert np.all(np.isnan(result.outputs[1, 7:]))


def test_watchdog_falls_back_and_missed_deadlines_are_counted_or_abort():
    law = pilc.PhaseLeadILC(0.5, first_input="reference")
    result = run_trials(chemical_like(), law, REFERENCE, 2, 0.0,
                        policy=FaultPolicy(error_limit=0.1, on_watchdog="fallback"))
    first = result.faults[0]
    assert (first.kind, first.action) == ("watchdog", "fallback")
    assert np.all(result.inputs[0, first.sample:] == 0.0)
    assert np.max(np.abs(REFERENCE[first.sample] - result.outputs[0, first.sample])) > 0.1
    slow = Faulty(chemical_like(), slow={(0, 3)}, slow_seconds=0.02)
    counted = run_trials(slow, pilc.PhaseLeadILC(0.5), REFERENCE, 1, 0.005)
    assert counted.deadline_misses >= 1 and not counted.faults and counted.learned.all()
    slow = Faulty(chemical_like(), slow={(0, 3)}, slow_seconds=0.02)
    stopped = run_trials(slow, pilc.PhaseLeadILC(0.5), REFERENCE, 1, 0.005, policy=FaultPolicy(on_deadline="abort"))
    # The slow exchange of sample 2 misses for sure; a loaded machine may miss earlier.
    [fault] = stopped.faults
    assert fault.kind == "deadline" and fault.action == "abort" and fault.sample <= 2
    assert not stopped.learned[0] and np.all(np.isnan(stopped.inputs[0, fault.sample + 1:]))


def test_a_non_finite_input_aborts_the_trial():
    class Broken(pilc.PhaseLeadILC):
        def _step(self, p, y, r):
            u = super()._step(p, y, r)
            return u * np.nan if p == 4 else u

    result = run_trials(chemical_like(), Broken(0.5), REFERENCE, 1, 0.0)
    assert [(f.kind, f.action, f.sample) for f in result.faults] == [("input", "abort", 4)]
    assert np.all(np.isnan(result.inputs[0, 4:]))


# --------------------------------------------------------------------------
# Law state
# --------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(LAWS))
def test_state_round_trip_gives_identical_later_trials(name):
    run = dict(input_disturbance=DISTURBANCE)
    original = LAWS[name]()
    pilc.simulate_trials(PLANT, original, REFERENCE, 2, **run)
    state = original.state()
    restored = LAWS[name]()
    restored.load_state(state)
    assert restored.trials_completed == 2 and restored.trial_length == T
    after_original = pilc.simulate_trials(PLANT, original, REFERENCE, 2, reset=False, **run)
    after_restored = pilc.simulate_trials(PLANT, restored, REFERENCE, 2, reset=False, **run)
    np.testing.assert_array_equal(after_original.inputs, after_restored.inputs)
    fresh = pilc.simulate_trials(PLANT, LAWS[name](), REFERENCE, 2, **run)
    assert not np.array_equal(fresh.inputs, after_restored.inputs)   # the state is what made the difference


@pytest.mark.parametrize("file_format, names", [("npz", list(LAWS)), ("nc", ["predictive_stored", "warm_start"])])
def test_state_round_trip_through_a_trial_log(tmp_path, file_format, names):
    """Every law's state goes through a trial file and back unchanged (netCDF: arrays, None and a bool)."""
    for name in names:
        build = LAWS[name]
        law = build()
        run_trials(chemical_like(), law, REFERENCE, 2, 0.0, log=tmp_path / name, log_format=file_format)
        logged = machine.read_log(tmp_path / name).law_state
        state = law.state()
        assert set(logged["learned"]) == set(state["learned"])
        for key, value in state["learned"].items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(logged["learned"][key], value)
            else:
                assert logged["learned"][key] == value, (name, key)
        build().load_state(logged)


def test_state_is_refused_when_it_does_not_fit():
    law = predictive()
    pilc.simulate_trials(PLANT, law, REFERENCE, 1)
    state = law.state()
    with pytest.raises(PilcValueError, match="state is of a 'PredictiveILC' law, not of this NormOptimalILC"):
        pilc.NormOptimalILC(MODEL).load_state(state)
    with pytest.raises(PilcValueError, match="other parameters"):
        predictive(R=2.0).load_state(state)
    with pytest.raises(PilcValueError, match="state_version 99"):
        predictive().load_state({**state, "state_version": 99})
    with pytest.raises(PilcValueError, match=r"must hold exactly \['_coefficient_feedforward'"):
        predictive().load_state({**state, "learned": {"_feedforward": None}})
    with pytest.raises(PilcValueError, match=r"state lacks \['learned'\]"):
        predictive().load_state({k: v for k, v in state.items() if k != "learned"})
    with pytest.raises(PilcTypeError, match="state must be a dict"):
        predictive().load_state([1, 2])
    with pytest.raises(PilcTypeError, match=r"state\['trials_completed'\] must be an integer"):
        predictive().load_state({**state, "trials_completed": "two"})
    law.start_trial()
    with pytest.raises(PilcUsageError, match="state\\(\\) called inside a trial"):
        law.state()
    with pytest.raises(PilcUsageError, match="load_state\\(\\) called inside a trial"):
        law.load_state(state)


# --------------------------------------------------------------------------
# Trial log
# --------------------------------------------------------------------------
def test_resume_gives_the_uninterrupted_campaign(tmp_path):
    full = run_trials(chemical_like(seed=1, noise_std=1e-3), predictive(), REFERENCE, 5, 0.0)
    run_trials(chemical_like(seed=1, noise_std=1e-3), predictive(), REFERENCE, 2, 0.0, log=tmp_path,
               log_format="npz")
    (tmp_path / ".tmp-4242-trial_0003.npz").write_bytes(b"half a trial")     # a killed run's trial in progress
    (tmp_path / ".tmp-notes.txt").write_text("not pilc's")                     # someone else's file: kept
    resumed = run_trials(chemical_like(seed=1, noise_std=1e-3), predictive(), REFERENCE, 5, 0.0, log=tmp_path,
                         resume=True)
    np.testing.assert_array_equal(resumed.E, full.E)
    np.testing.assert_array_equal(resumed.inputs, full.inputs)
    assert [path.name for path in tmp_path.glob(".tmp-*")] == [".tmp-notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".tmp-notes.txt", "campaign.json", "checksums.json",
                                                          "pilc.lock", "result.json"] + [f"trial_000{k}.npz"
                                                                                         for k in range(1, 6)]
    summary = json.loads((tmp_path / "result.json").read_text())
    assert (summary["status"], summary["trials"], summary["completed"]) == ("completed", 5, 5)
    assert summary["E"] == full.E.tolist()
    assert pilc.load(tmp_path / "trial_0004.npz").E[0] == full.E[3]
    again = run_trials(chemical_like(seed=1, noise_std=1e-3), predictive(), REFERENCE, 5, 0.0, log=tmp_path,
                       resume=True)
    np.testing.assert_array_equal(again.E, full.E)


def test_log_refuses_a_second_campaign_another_law_and_gaps(tmp_path):
    run_trials(chemical_like(), predictive(), REFERENCE, 2, 0.0, log=tmp_path / "a", log_format="npz")
    with pytest.raises(PilcValueError, match="already holds a campaign \\(2 trial\\(s\\)\\); resume it"):
        run_trials(chemical_like(), predictive(), REFERENCE, 2, 0.0, log=tmp_path / "a")
    with pytest.raises(PilcValueError, match="written by another law"):
        run_trials(chemical_like(), predictive(R=3.0), REFERENCE, 3, 0.0, log=tmp_path / "a", resume=True)
    with pytest.raises(PilcValueError, match="another reference"):
        run_trials(chemical_like(), predictive(), REFERENCE * 0.5, 3, 0.0, log=tmp_path / "a", resume=True)
    with pytest.raises(PilcValueError, match="more than n_trials=1"):
        run_trials(chemical_like(), predictive(), REFERENCE, 1, 0.0, log=tmp_path / "a", resume=True)
    (tmp_path / "a" / "trial_0001.npz").unlink()
    with pytest.raises(PilcValueError, match=r"has trials \[2\]: not 1..n without gaps"):
        machine.read_log(tmp_path / "a")
    with pytest.raises(PilcValueError, match="is not a trial log"):
        machine.read_log(tmp_path)


# --------------------------------------------------------------------------
# Protocol and server logic (no socket traffic)
# --------------------------------------------------------------------------
def test_protocol_round_trip_and_header_layout():
    from pilc.machine import protocol

    data = protocol.encode(protocol.STEP, 0xDEADBEEF, 3, 17, [1.5, -2.0], seq=2**40 + 5)
    assert len(data) == 32 + 16 and data[:4] == b"PILC" and data[4] == 2 and data[5] == 3
    assert data[8:12] == (0xDEADBEEF).to_bytes(4, "little") and data[16:20] == (17).to_bytes(4, "little")
    assert data[20:22] == (2).to_bytes(2, "little") and data[22:24] == bytes(2)
    assert data[24:32] == (2**40 + 5).to_bytes(8, "little") and data[32:40] == np.float64(1.5).tobytes()
    message = protocol.decode(data)
    assert (message.kind, message.session, message.trial, message.sample, message.seq) == (3, 0xDEADBEEF, 3, 17,
                                                                                          2**40 + 5)
    np.testing.assert_array_equal(message.values, [1.5, -2.0])
    error = protocol.decode(protocol.encode(protocol.ERROR, 1, 2, 3, status=5, text="late"))
    assert (error.status, error.text, protocol.error_name(error.status)) == (5, "late", "OUT_OF_ORDER")


def test_server_answers_repeats_from_its_cache_and_never_advances_twice():
    from pilc.machine import protocol
    from pilc.machine.server import PlantServer

    io = chemical_like()
    with PlantServer(io) as server:
        hello = protocol.decode(server.handle(protocol.encode(protocol.HELLO, 7, 0, 0)))
        seq = iter(range(protocol.parse_hello(hello.values).next_seq, 2**64))

        def request(kind, session, trial, sample, values=(), **options):
            return protocol.encode(kind, session, trial, sample, values, seq=next(seq), **options)

        def same_values(a, b):
            a, b = protocol.decode(a), protocol.decode(b)
            return (a.kind, a.values.tolist()) == (b.kind, b.values.tolist())

        first = server.handle(request(protocol.RESET, 7, 0, 0))
        assert same_values(server.handle(request(protocol.RESET, 7, 0, 0)), first)
        reply = server.handle(request(protocol.STEP, 7, 0, 0, [0.3]))
        assert same_values(server.handle(request(protocol.STEP, 7, 0, 0, [0.3])), reply) and io.position == (0, 1)
        assert same_values(server.handle(request(protocol.RESET, 7, 0, 0)), first) and io.position == (0, 1)
        expected = chemical_like()
        expected.reset(0)
        np.testing.assert_array_equal(protocol.decode(reply).values, expected.exchange(0, [0.3]).output)
        codes = {
            "OUT_OF_ORDER": request(protocol.STEP, 7, 0, 5, [0.1]),
            "WRONG_SIZE": request(protocol.STEP, 7, 0, 1, [0.1, 0.2]),
            "NOT_FINITE": request(protocol.STEP, 7, 0, 1, [np.nan]),
            "UNKNOWN_TYPE": request(9, 7, 0, 0),
            "BAD_MESSAGE": request(protocol.STEP, 7, 0, 1, [0.1])[:-4],
        }
        for name, datagram in codes.items():
            answer = protocol.decode(server.handle(datagram))
            assert (answer.kind, protocol.error_name(answer.status)) == (protocol.ERROR, name), name
        old = server.handle(protocol.encode(protocol.HELLO, 7, 0, 0, version=1))
        assert (old[4], old[5], int.from_bytes(old[6:8], "little")) == (2, protocol.ERROR, 2)
        other_session = protocol.decode(server.handle(request(protocol.STEP, 8, 0, 1, [0.1])))
        assert protocol.error_name(other_session.status) == "BUSY"
        assert server.handle(b"not a pilc datagram at all....") is None
        hello = protocol.decode(server.handle(protocol.encode(protocol.HELLO, 7, 0, 0)))
        np.testing.assert_array_equal(hello.values[:7], [2, 1, 1, T, DT, 1000, 5.0])
        server.handle(request(protocol.RESET, 7, 1, 1))
        assert io.position == (1, 0)


def test_injection_parsing():
    from pilc.machine import parse_injection

    nan = parse_injection("nan@2:40")
    assert (nan.trial, nan.sample) == (2, 40) and np.isnan(nan.value)
    assert parse_injection(" -1e3@1:0 ").value == -1000.0
    for text, pattern in [("nan@0:4", "1-based"), ("nan@2", "VALUE@TRIAL:SAMPLE"), ("big@1:2", "a number or nan"),
                          (3, "VALUE@TRIAL:SAMPLE")]:
        with pytest.raises(PilcValueError, match=pattern):
            parse_injection(text)


# --------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------
def test_run_trials_rejects_bad_input_before_any_work(tmp_path):
    law, io = pilc.PhaseLeadILC(0.5), chemical_like()
    cases = [
        (dict(law="law"), PilcTypeError, "law must be a pilc ILCLaw"),
        (dict(plant_io=PLANT), PilcTypeError, "plant_io must be a pilc.machine.PlantIO"),
        (dict(reference=np.ones((T, 2))), PilcValueError, "reference must have 1 channel"),
        (dict(reference=REFERENCE[:10]), PilcValueError, "reference has 10 samples but the plant's trials have 60"),
        (dict(n_trials=0), PilcValueError, "n_trials must be an integer >= 1"),
        (dict(dt=-0.1), PilcValueError, "dt must be >= 0 seconds"),
        (dict(dt="fast"), PilcTypeError, "dt must be a real number"),
        (dict(policy="hold"), PilcTypeError, "policy must be a pilc.machine.FaultPolicy"),
        (dict(policy=FaultPolicy(fallback=np.zeros((5, 1)))), PilcValueError, r"fallback must have shape \(60, 1\)"),
        (dict(policy=FaultPolicy(output_range=([0, 0], [1, 1]))), PilcValueError, "numbers or 1 values"),
        (dict(resume=True), PilcValueError, "resume=True needs log="),
        (dict(resume="yes"), PilcTypeError, "resume must be True or False"),
        (dict(log=3), PilcTypeError, "log must be a folder path"),
        (dict(progress=5), PilcTypeError, "progress must be callable"),
        (dict(law=pilc.NormOptimalILC(MIMO)), PilcValueError, "reference must have 2 channel"),
        (dict(log=tmp_path, log_format="hdf"), PilcValueError, "file_format must be one of"),
    ]
    for changes, error, pattern in cases:
        arguments = dict(law=law, plant_io=io, reference=REFERENCE, n_trials=2, dt=0.0)
        arguments.update(changes)
        options = {key: arguments.pop(key) for key in ("policy", "resume", "log", "progress", "log_format")
                   if key in arguments}
        with pytest.raises(error, match=pattern):
            run_trials(arguments["plant_io"], arguments["law"], arguments["reference"], arguments["n_trials"],
                       arguments["dt"], **options)
    assert io.position == (None, 0)
    with pytest.raises(PilcTypeError, match=r"takes the plant first, then the law"):
        run_trials(pilc.PhaseLeadILC(0.5), io, REFERENCE, 2, 0.0)
    mimo_law = pilc.NormOptimalILC(MIMO)
    with pytest.raises(PilcValueError, match=r"law is for 2 input\(s\) / 2 output\(s\) but the plant has 1 / 1"):
        run_trials(io, mimo_law, MIMO_REFERENCE, 1, 0.0)


def test_fault_policy_rejects_bad_input():
    cases = [
        (dict(on_measurement="ignore"), PilcValueError, r"on_measurement must be one of \['hold', 'fallback', 'abort'\]"),
        (dict(on_deadline="skip"), PilcValueError, "on_deadline must be one of"),
        (dict(on_watchdog=1), PilcValueError, "on_watchdog must be one of"),
        (dict(fallback="ones"), PilcValueError, "fallback must be None, 'reference' or a"),
        (dict(fallback=[[np.nan]]), PilcValueError, "fallback must be finite"),
        (dict(output_range=3.0), PilcTypeError, r"output_range must be a pair"),
        (dict(output_range=(1.0, 0.0)), PilcValueError, "output_range needs lower < upper"),
        (dict(output_range=(0.0, np.inf)), PilcValueError, "output_range upper must be finite"),
        (dict(late_limit=0.0), PilcValueError, "late_limit must be positive"),
        (dict(error_limit="big"), PilcTypeError, "error_limit must be a real number"),
        (dict(learn_from_faulty=1), PilcTypeError, "learn_from_faulty must be True or False"),
        (dict(on_no_reply="hold"), PilcValueError, r"on_no_reply must be one of \['retry', 'abort', 'stop'\]"),
        (dict(on_error="ignore"), PilcValueError, r"on_error must be one of \['retry', 'abort', 'stop'\]"),
        (dict(retries=-1), PilcValueError, "retries must be an integer >= 0"),
        (dict(retries=1.5), PilcTypeError, "retries must be an integer"),
    ]
    for changes, error, pattern in cases:
        with pytest.raises(error, match=pattern):
            FaultPolicy(**changes)
    with pytest.raises(PilcValueError, match="fallback='reference' needs as many inputs as outputs"):
        FaultPolicy(fallback="reference").check(2, 1, 10)


def test_plant_io_server_and_case_reject_bad_input(tmp_path):
    from pilc.machine import Injection, PlantServer, UDPPlantIO, load_case, parse_udp_url

    cases = [
        (lambda: SimulatedPlantIO(PLANT, 0), PilcValueError, "n_samples must be an integer >= 1"),
        (lambda: SimulatedPlantIO(PLANT, T, input_disturbance=np.ones((T, 2))), PilcValueError,
         "input_disturbance must have 1 channel"),
        (lambda: SimulatedPlantIO(PLANT, T, output_disturbance=np.ones(T - 1)), PilcValueError,
         "output_disturbance must have 60 samples"),
        (lambda: SimulatedPlantIO(PLANT, T, noise_std=-1.0), PilcValueError, "noise_std must be a non-negative"),
        (lambda: SimulatedPlantIO(PLANT, T, seed=-1), PilcValueError, "seed must be an integer >= 0"),
        (lambda: SimulatedPlantIO("plant", T), PilcTypeError, "plant must be a pilc Plant"),
        (lambda: SimulatedPlantIO.from_experiment("chemical"), PilcTypeError, "experiment must be a pilc.Experiment"),
        (lambda: chemical_like().exchange(0, [0.0]), PilcUsageError, r"exchange\(\) before reset\(\)"),
        (lambda: chemical_like().reset(-1), PilcValueError, "trial_index must be an integer >= 0"),
        (lambda: UDPPlantIO("", 5000), PilcTypeError, "host must be a non-empty string"),
        (lambda: UDPPlantIO("127.0.0.1", 70000), PilcValueError, "port must be an integer 1-65535"),
        (lambda: UDPPlantIO("127.0.0.1", 5000, timeout=0), PilcValueError, "timeout must be positive"),
        (lambda: UDPPlantIO("127.0.0.1", 5000, resends=-1), PilcValueError, "resends must be an integer >= 0"),
        (lambda: parse_udp_url("http://127.0.0.1:5"), PilcValueError, "plant must be udp://HOST:PORT"),
        (lambda: parse_udp_url("udp://127.0.0.1"), PilcValueError, "plant must be udp://HOST:PORT"),
        (lambda: parse_udp_url(5), PilcTypeError, "plant must be a string"),
        (lambda: PlantServer(PLANT), PilcTypeError, "plant_io must be a pilc.machine.PlantIO"),
        (lambda: PlantServer(chemical_like(), drop=1.0), PilcValueError, r"drop must be a probability in \[0, 1\)"),
        (lambda: PlantServer(chemical_like(), delay=-1.0), PilcValueError, "delay and jitter must be >= 0"),
        (lambda: PlantServer(chemical_like(), port=-1), PilcValueError, "port must be an integer >= 0"),
        (lambda: PlantServer(chemical_like(), injections=["nan@1:2"]), PilcTypeError, "injections must be"),
        (lambda: Injection(0, 1, np.nan), PilcValueError, "injection trial must be an integer >= 1"),
        (lambda: Injection(1, 1, "x"), PilcTypeError, "injection value must be a number"),
        (lambda: load_case("pendulum"), PilcValueError, r"case must be one of \['chemical', 'robot'\] or an existing"),
        (lambda: load_case(3), PilcTypeError, "case must be"),
        (lambda: load_case("chemical", seed=-2), PilcValueError, "seed must be an integer >= 0"),
        (lambda: load_case("chemical").law("nonexistent"), PilcValueError,
         r"law must be one of \['double_integrator', 'single_integrator'\]"),
        (lambda: machine.TrialLog.create(tmp_path / "x", {"law": {}}), PilcValueError, "campaign must be a dict"),
        (lambda: machine.TrialLog.create(3, {}), PilcTypeError, "log must be a folder path"),
    ]
    for build, error, pattern in cases:
        with pytest.raises(error, match=pattern):
            build()


def test_io_extra_arrays_reject_reserved_names(tmp_path):
    result = pilc.simulate_trials(PLANT, pilc.PhaseLeadILC(0.5), REFERENCE, 1)
    with pytest.raises(PilcValueError, match="extra array names must not be any of"):
        pilc.results.io.save(result, tmp_path / "r.npz", extra={"outputs": (("trial",), np.ones(1))})
    pilc.results.io.save(result, tmp_path / "r.npz", extra={"latency": (("trial",), np.ones(1))})
    with pytest.raises(PilcValueError, match=r"has no array\(s\) \['slack'\]"):
        pilc.results.io.load_extra(tmp_path / "r.npz", ["latency", "slack"])
