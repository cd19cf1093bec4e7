"""pilc.robust.tune: the tuner's contract checked by the exact analysis, determinism, the record, the safeguard,
the estimator beyond the set, the user's-words uncertainty helpers, the suggest warning and bad input.

The plant ``1 / (s + 1)^2`` at dt = 0.05 s with a (co)sine-plus-ramp reference from rest over 101 samples (short, so
the file stays fast); the set +-10% gain and up to one sample of delay.
"""

import control
import numpy as np
import pytest

import pilc
from pilc.errors import PilcTypeError, PilcValueError, PilcWarning
from pilc.robust import RobustPredictiveILC, StructuredEstimator, Uncertainty, analyse
from pilc.robust.analysis import loop_conditions
from pilc.robust.refinement import PLAUSIBLE_GAINS, wide_delays
from pilc.robust.tune import TUNE_CONSTRAINTS, TuneRecord, tune

DT = 0.05
MODEL = pilc.zoh(control.tf([1.0], [1.0, 2.0, 1.0]), DT)
T = 101
_t = np.arange(T) * DT
REFERENCE = (1.0 - np.cos(2 * np.pi * _t / 2.5) + 0.2 * _t)[:, None]  # from rest: delays leave little unreachable
SET = Uncertainty(gain=(0.9, 1.1), delay=(0, 1))


@pytest.fixture(scope="module")
def tuned():
    return tune(MODEL, REFERENCE, SET, seed=0)


def _without_timing(data):
    data = dict(data)
    data["log"] = {k: v for k, v in data["log"].items() if k not in ("cpu_seconds", "wall_seconds")}
    data["design"] = dict(data["design"], log={})
    return data


# ---------------------------------------------------------------------------------------------
# The contract
# ---------------------------------------------------------------------------------------------
def test_the_margins_it_claims_are_the_exact_analysis(tuned):
    """Trial-1 radius <= 0.97 on every grid plant of the set, stable on 1.5x the gains and twice the delays,
    each number as pilc.robust.analysis computes it, and the whole law robust by analyse()."""
    law, record = tuned
    assert record.met, str(record)
    for where, unc, bound in (("set", SET, 0.97), ("enlarged set", SET.scaled(1.5, 2), 0.995)):
        exact = loop_conditions("trial-1 loop", law.first_feedback.controller, MODEL, unc, 3)[0]
        claimed = record.margins[f"trial-1 loop: spectral radius ({where})"]
        assert exact.value == pytest.approx(claimed["value"], rel=1e-12)
        assert exact.value <= bound
    assert SET.scaled(1.5, 2).delay == (0, 2)
    report = analyse(law, points=3)
    assert report.robust, str(report)
    assert report.condition("trial-1 loop: spectral radius").value <= TUNE_CONSTRAINTS["radius_max"]


def test_the_tuned_law_learns_on_plants_of_the_set_and_beyond(tuned):
    law, _ = tuned
    for gain, delay in ((0.1, 0), (-0.1, 1), (0.15, 2)):
        result = pilc.simulate_trials(pilc.PerturbedPlant(MODEL, gain_error=gain, delay=delay), law, REFERENCE, 10)
        assert result.diverged is None
        assert result.E[9] <= 0.05 * result.E[0], (gain, delay, result.E)


def test_default_uncertainty_is_used_and_recorded():
    law, record = tune(MODEL, REFERENCE)
    assert law.uncertainty.delay == (0, 1)
    np.testing.assert_allclose(law.uncertainty.gain, [[0.7, 1.3]])
    assert record.met, str(record)


def test_tune_is_deterministic_and_the_record_round_trips(tuned, tmp_path):
    law, record = tuned
    again_law, again = tune(MODEL, REFERENCE, SET, seed=0)
    assert _without_timing(again.to_dict()) == _without_timing(record.to_dict())
    np.testing.assert_array_equal(again_law.first_feedforward, law.first_feedforward)
    loaded = TuneRecord.load(record.save(tmp_path / "design.json"))
    assert _without_timing(loaded.to_dict()) == _without_timing(record.to_dict())
    rebuilt = loaded.law(MODEL, REFERENCE)
    assert rebuilt.estimate == "wide" and rebuilt.safeguard
    np.testing.assert_allclose(rebuilt.first_feedforward, law.first_feedforward, rtol=0, atol=1e-12)


def test_a_margin_it_cannot_reach_is_recorded_and_warned():
    with pytest.warns(PilcWarning, match="margins not reached"):
        _, record = tune(MODEL, REFERENCE, SET, constraints={"radius_max": 0.3, "enlarged_radius_max": 0.35})
    assert not record.met and "trial-1 loop: spectral radius (set)" in record.missed


# ---------------------------------------------------------------------------------------------
# The safeguard and the estimator
# ---------------------------------------------------------------------------------------------
def _divergent_learning(**options):
    """Unfiltered, full-gain learning on the centre of a +-30%, 0-2 delay set: diverges on 2 samples of delay."""
    from pilc.robust import FeedbackParameters

    gentle = FeedbackParameters(a=0.6, N=8, Np=60, pole_radius=0.95, R=(1.0,), q_rate=1.0, obs_input=1e-2,
                                obs_state=1e-4).build(MODEL)
    unc = Uncertainty(gain=(0.7, 1.3), delay=(0, 2))
    return RobustPredictiveILC(gentle, gentle, REFERENCE, unc, refine=False, cutoff_fallback=None, beta_fallback=1.0,
                               rho=1e-6, learning_gain=1.0, **options)


def test_the_safeguard_returns_to_the_best_input_and_halves_the_gain():
    plant = pilc.PerturbedPlant(MODEL, gain_error=0.3, delay=2)
    without = pilc.simulate_trials(plant, _divergent_learning(), REFERENCE, 30, on_divergence="flag")
    law = _divergent_learning(safeguard=True)
    with_guard = pilc.simulate_trials(plant, law, REFERENCE, 30, on_divergence="flag")
    E_without = without.E[np.isfinite(without.E)]
    assert without.diverged is not None or E_without[-1] > 1e3 * E_without.min()
    assert with_guard.diverged is None
    assert with_guard.E.max() <= 1.5 * with_guard.E[0]
    reverts = [entry for entry in law.log if entry.get("safeguard")]
    assert reverts and reverts[0]["scale"] == 0.5
    # right after a return the trial runs the best input so far: its E is (up to noise-free identity) that best E
    k = law.log.index(reverts[0])  # log entry k is written after trial k + 1
    assert with_guard.E[k + 1] == pytest.approx(min(with_guard.E[1:k]), rel=1e-9)


def test_the_safeguard_and_the_response_refinement_are_off_for_the_stored_designs():
    import inspect

    defaults = {name: p.default for name, p in inspect.signature(RobustPredictiveILC).parameters.items()}
    assert (defaults["estimate"], defaults["safeguard"], defaults["refine_response"]) == ("set", False, False)


def test_the_wide_estimate_follows_a_plant_that_left_the_set():
    """Data from G (1.8) z^-3; the set says +-10% and at most one sample. Bound to the set the estimate
    cannot get there; the wide estimate finds gain 1.8 and delay 3."""
    rng = np.random.default_rng(3)
    u = rng.standard_normal((T, 1))
    y = pilc.lti.models.forced_response(Uncertainty.plant(MODEL, [0.8], 3), u) + 1e-3 * rng.standard_normal((T, 1))
    bound = StructuredEstimator(MODEL, SET).update(u, y)
    assert bound.delay <= 1 and bound.gain_error[0] <= 0.1 + 1e-12
    wide = StructuredEstimator(MODEL, SET, bounds="wide").update(u, y)
    assert wide.delay == 3 and abs(wide.gain_error[0] - 0.8) < 0.02
    assert wide_delays(SET) == [0, 1, 2, 3, 4] and PLAUSIBLE_GAINS == (0.1, 10.0)


def test_the_tuned_law_learns_on_the_estimate_beyond_the_set(tuned):
    law, _ = tuned
    law = law.__class__(law.first_feedback, law.feedback, REFERENCE, law.uncertainty, cutoff=law.cutoff,
                        cutoff_fallback=law.cutoff_fallback, estimate="wide", safeguard=True)
    pilc.simulate_trials(pilc.PerturbedPlant(MODEL, gain_error=0.4, delay=3), law, REFERENCE, 4, noise_std=1e-3)
    gains, delay = law.log[-1]["hypothesis"]
    assert delay == 3 and abs(gains[0] - 0.4) < 0.05 and not law.log[-1]["fallback"]


# ---------------------------------------------------------------------------------------------
# The set in the user's words
# ---------------------------------------------------------------------------------------------
def test_uncertainty_helpers_say_what_they_are_called():
    assert Uncertainty.gain_error(0.2).gain.tolist() == [[0.8, 1.2]]
    assert Uncertainty.gain_error([0.1, 0.3]).gain.tolist() == [[0.9, 1.1], [0.7, 1.3]]
    assert Uncertainty.delay_up_to(3).delay == (0, 3)
    joined = Uncertainty.gain_error(0.2).union(Uncertainty.delay_up_to(2), Uncertainty(weight=0.05, noise_std=1e-3))
    assert joined.gain.tolist() == [[0.8, 1.2]] and joined.delay == (0, 2) and joined.noise_std == 1e-3
    np.testing.assert_allclose(joined.weight, 0.05)
    wider = Uncertainty(gain=(0.7, 1.3), delay=(0, 2)).scaled(1.5, 2)
    np.testing.assert_allclose(wider.gain, [[0.55, 1.45]])
    assert wider.delay == (0, 4)
    default = Uncertainty.default()
    np.testing.assert_allclose(default.weight_at([1e-3, 0.3 * np.pi, np.pi]), [0.1, 1.0, 2.0], atol=1e-3)


def test_a_heavier_load_as_a_second_model_and_a_bound_from_data():
    """"The load may be 50% heavier": the second model's relative error is the bound; from data of that plant
    the bound from data covers the same error where the input excites it."""
    heavy = pilc.zoh(control.tf([1.0], [1.5, 2.0, 1.0]), DT)
    second = Uncertainty.from_models(MODEL, heavy, monotone=True)
    assert second.weight.max() > 0.3
    u = np.random.default_rng(0).standard_normal((400, 1))
    y = pilc.lti.models.forced_response(heavy, u)
    from_data = Uncertainty.from_data(MODEL, u, y, factor=1.0, smoothing=1)
    low = second.omega < 0.5
    assert np.all(from_data.weight_at(second.omega[low]) >= 0.5 * second.weight[low])


# ---------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("call, error, match", [
    (lambda: tune(MODEL, np.zeros((T, 2))), PilcValueError, "reference"),
    (lambda: tune(MODEL, REFERENCE, uncertainty={"gain": (0.9, 1.1)}), PilcTypeError, "uncertainty must be"),
    (lambda: tune(MODEL, REFERENCE, constraints={"radius": 0.9}), PilcValueError, "unknown constraint"),
    (lambda: tune(MODEL, REFERENCE, constraints={"radius_max": 1.2}), PilcValueError, "radius_max must lie"),
    (lambda: tune(MODEL, REFERENCE, noise_std=-1.0), PilcValueError, "noise_std"),
    (lambda: tune(MODEL, REFERENCE, seed=-1), PilcValueError, "seed"),
    (lambda: tune(MODEL, REFERENCE[:3]), PilcValueError, "at least 4 samples"),
    (lambda: Uncertainty.gain_error(1.5), PilcValueError, "fraction"),
    (lambda: StructuredEstimator(MODEL, SET, bounds="any"), PilcValueError, "bounds"),
    (lambda: _divergent_learning(estimate="free"), PilcValueError, "estimate"),
    (lambda: _divergent_learning(safeguard=1), PilcTypeError, "safeguard"),
])
def test_bad_input_is_refused_with_a_clear_message(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_from_words_reads_a_users_table():
    unc = Uncertainty.from_words({"gain_error": 0.2, "delay_up_to": 2, "weight": 0.05, "noise_std": 1e-3})
    assert unc.gain.tolist() == [[0.8, 1.2]] and unc.delay == (0, 2) and unc.noise_std == 1e-3
    np.testing.assert_allclose(unc.weight, 0.05)
    assert Uncertainty.from_words({}).to_dict() == Uncertainty.default().to_dict()
    wider = Uncertainty.from_words({"default": True, "gain": [0.5, 1.2]})
    np.testing.assert_allclose(wider.gain, [[0.5, 1.3]])  # joined with the default's +-30%
    heavy = pilc.zoh(control.tf([1.0], [1.5, 2.0, 1.0]), DT)
    second = Uncertainty.from_words({"second_model": heavy, "second_model_factor": 2.0}, MODEL)
    np.testing.assert_allclose(second.weight, 2.0 * Uncertainty.from_models(MODEL, heavy, monotone=True).weight)
    for words, match in (({"gain_eror": 0.1}, "unknown key"), ({"gain": [0.9, 1.1], "gain_error": 0.1}, "not both"),
                         ({"second_model_factor": 2.0}, "needs second_model"), ({"default": 1}, "true or false")):
        with pytest.raises((PilcValueError, PilcTypeError), match=match):
            Uncertainty.from_words(words)


# ---------------------------------------------------------------------------------------------
# The command, the law kind, the top level
# ---------------------------------------------------------------------------------------------
_FILE = """
name = "tiny"
dt = 0.05
[model]
tf = {{ num = [1.0], den = [1.0, 2.0, 1.0] }}
[plant]
tf = {{ num = [1.1], den = [1.0, 2.0, 1.0] }}
delay = 1
[reference]
kind = "sine"
frequency = 0.4
amplitude = 1.0
phase = -1.5707963267948966
offset = 1.0
duration = 5.0
{uncertainty}
[laws.tuned]
kind = "tuned"
"""


def test_pilc_tune_writes_the_record_of_pilc_dot_tune(tmp_path, capsys):
    import json

    from pilc.cli.main import main

    path = tmp_path / "tiny.toml"
    path.write_text(_FILE.format(uncertainty="[uncertainty]\ngain_error = 0.1\ndelay_up_to = 1\n"))
    assert main(["tune", str(path), "--out", str(tmp_path / "design.json"), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["name"] == "tiny" and printed["out"] == str(tmp_path / "design.json")
    experiment = pilc.load_experiment(path)
    law, record = pilc.tune(experiment.model, experiment.reference, Uncertainty(gain=(0.9, 1.1), delay=(0, 1)))
    stored = TuneRecord.load(tmp_path / "design.json")
    assert _without_timing(stored.to_dict()) == _without_timing(record.to_dict())
    path.write_text(_FILE.format(uncertainty="[uncertainty]\ngain_eror = 0.1\n"))
    assert main(["tune", str(path)]) == 2
    assert "unknown key(s) ['gain_eror']" in capsys.readouterr().err


def test_law_kind_tuned_uses_the_files_uncertainty_and_learns(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(_FILE.format(uncertainty="[uncertainty]\ngain_error = 0.15\ndelay_up_to = 1\n"))
    experiment = pilc.load_experiment(path)
    law = experiment.build("tuned", 0)
    assert isinstance(law, RobustPredictiveILC)
    np.testing.assert_allclose(law.uncertainty.gain, [[0.85, 1.15]])
    assert law.uncertainty.delay == (0, 1) and law.safeguard and law.estimate == "wide"
    result = pilc.run_experiment(experiment.with_changes(n_trials=10))
    E = result.E["tuned"]
    assert result.diverged["tuned"] == [None] and E[9] <= 0.05 * E[0]


def test_suggest_says_on_stderr_that_it_will_not_learn_and_it_does_not(capsys, monkeypatch):
    """The note is true on the case it cites: 1/(s+1)^2 with +10% gain, sine + ramp, E_10 > 0.5 E_1;
    it is printed once per process."""
    from pilc.laws import predictive
    from pilc.laws.predictive import SUGGEST_NOTE

    monkeypatch.setattr(predictive, "_suggest_noted", [])  # as in a fresh process
    internal_model = pilc.InternalModel.constant()
    suggestion = pilc.PredictiveILC.suggest(MODEL, internal_model)
    err = capsys.readouterr().err
    assert SUGGEST_NOTE in err and "pilc.tune" in err
    pilc.PredictiveILC.suggest(MODEL, internal_model)
    assert SUGGEST_NOTE not in capsys.readouterr().err
    t = np.arange(201) * DT
    reference = (np.sin(2 * np.pi * t / 5.0) + 0.1 * t)[:, None]
    law = pilc.PredictiveILC(MODEL, internal_model, **suggestion.parameters)
    E = pilc.simulate_trials(pilc.PerturbedPlant(MODEL, gain_error=0.1), law, reference, 10).E
    assert E[9] > 0.5 * E[0]
    assert E[9] / E[0] == pytest.approx(0.99, abs=0.005)  # the number the note states


# ---------------------------------------------------------------------------------------------
# The divergence rule
# ---------------------------------------------------------------------------------------------
def test_the_divergence_rule():
    from pilc.results.trial_result import divergence

    r = np.ones((10, 1))  # sum r^2 = 10
    assert divergence([100.0, 900.0, 999.0], r) is None  # 99.9x sum r^2, growing 9x: not yet
    assert "above 100x" in divergence([100.0, 900.0, 1001.0], r)
    assert "above 100x" in divergence([1001.0], r)
    assert divergence([1.0, 9.9], r) is None  # 9.9x
    assert "is 10.1x E_1" in divergence([1.0, 10.1], r)
    assert divergence([1e-28, 1e-26, 1e-25], r) is None  # rounding-level growth of a converged loop
    assert divergence([1e-3, 0.5], r) is not None  # growth past 1% of sum r^2
    assert "not finite" in divergence([1.0, np.nan], r)


def test_a_run_that_breaks_the_rule_is_flagged_in_results_and_tables():
    """E_2 = 200x sum r^2 with every output finite and far inside the old stop (1e6 max|r|): diverged by the rule."""
    from pilc.results.trial_result import TrialResult

    r = np.ones((10, 1))
    errors = np.sqrt(np.array([0.5, 2000.0]) / 10)[:, None, None] * np.ones((2, 10, 1))
    outputs = r[None] - errors
    result = TrialResult(r, outputs, outputs, np.zeros((2, 10, 1)))
    assert result.diverged is None and "above 100x" in result.divergence
    np.testing.assert_allclose(result.E, [0.5, 2000.0])
    experiment = pilc.Experiment("blows-up", MODEL, MODEL, r, {"x": _divergent_learning()}, n_trials=2)
    outcome = pilc.ExperimentResult(experiment, {"x": [result]}, {"x": 0.0})
    assert "above 100x" in outcome.diverged["x"][0]
    assert "DIVERGED" in outcome.table() and "above 100x" in outcome.to_dict()["laws"][0]["diverged"][0]
    fine = TrialResult(r, r[None] - 0.1 * errors[::-1], r[None] - 0.1 * errors[::-1], np.zeros((2, 10, 1)))
    assert fine.divergence is None


# ---------------------------------------------------------------------------------------------
# Learning from data where the model is wrong: the plant's response from the trials
# ---------------------------------------------------------------------------------------------
def _resonance(omega, damping=0.1):
    return pilc.zoh(control.tf([omega**2], [1.0, 2 * damping * omega, omega**2]), DT)


def _truncated_response(model, omega, n_lags):
    from pilc.robust.refinement import markov_parameters

    phases = np.exp(-1j * np.outer(omega, np.arange(1, n_lags + 1)))
    return np.einsum("wk,kij->wij", phases, markov_parameters(model, n_lags))


@pytest.mark.parametrize("noise_std", [1e-3, 1e-2])
def test_the_response_estimate_lies_within_its_own_bound_on_a_known_plant(noise_std):
    """Four trials of random input on a resonance at 1 rad/s (the model says 1.2), white noise of known size: the
    estimate of the trial's frequency response is within its stated 3-sigma bound at every frequency, the bound
    is far below the model's own error where that is large, and the white-noise model wins."""
    from pilc.lti.models import forced_response
    from pilc.robust.refinement import ResponseEstimator, markov_parameters

    dt, n = 0.2, 120
    plant = pilc.zoh(control.tf([1.0], [1.0, 0.2, 1.0]), dt)
    model = pilc.zoh(control.tf([1.44], [1.0, 0.24, 1.44]), dt)
    rng = np.random.default_rng(0)
    estimator = ResponseEstimator(1, 1, n, noise_std=noise_std)
    for _ in range(4):
        u = rng.standard_normal((n, 1))
        estimator.update(u, forced_response(plant, u) + noise_std * rng.standard_normal((n, 1)))
    estimate = estimator.estimate(markov_parameters(model, n))
    omega = np.linspace(1e-3, np.pi, 200)
    true = _truncated_response(plant, omega, n)
    error = np.abs(estimate.response(omega) - true)[:, 0, 0]
    bound = estimate.bound(omega)
    assert np.all(error <= bound)
    model_error = np.abs(_truncated_response(model, omega, n) - true)[:, 0, 0]
    wrong = model_error > 1.0  # around the two resonances (0.2 and 0.24 rad/sample)
    assert wrong.sum() >= 5 and np.max(bound[wrong] / model_error[wrong]) < 0.2
    assert estimate.prefilter == "none"


def test_a_misplaced_resonance_does_not_stop_learning_with_the_response_refinement():
    """The model puts the resonance at 6 rad/s, the plant has it at 4.5 (damping 0.1): the tuned law's learning
    on the set's models crawls (E_10 above a tenth of E_1), on the response estimated from its trials it learns
    to E_10 below 1e-3 E_1; and the learning it chose contracts on the true plant by no more than it claimed."""
    from pilc.robust.learning import learning_matrix
    from pilc.robust.loops import closed_loop

    model, plant = _resonance(6.0), _resonance(4.5)
    _, record = tune(model, REFERENCE, SET)
    E = {}
    for refine_response in (False, True):
        law = record.law(model, REFERENCE, refine_response=refine_response)
        E[refine_response] = pilc.simulate_trials(pilc.LinearPlant(plant), law, REFERENCE, 10).E
    assert E[False][9] > 0.1 * E[False][0]
    assert E[True][9] < 1e-3 * E[True][0]
    used = [entry for entry in law.log if entry.get("response")]
    assert used and all(entry["from_response"] for entry in law.log[1:])
    learning = law._learners[0].learning
    T_true = closed_loop(law.feedback.controller, plant).lifted("r", T)
    exact = np.linalg.norm(learning.Q - learning.Q @ learning_matrix(learning.T, law.rho) @ T_true, 2)
    assert exact <= learning.response["contraction"] <= law.response_contraction


def test_a_drifting_disturbance_makes_the_response_estimate_difference_along_the_trial():
    """Each trial meets its own random-walk disturbance at the output: white on the trial difference it is not,
    so the marginal likelihood picks the differenced noise model, and the estimate is then within its bound at every
    frequency; with white measurement noise the plain model wins (the test above)."""
    from pilc.lti.models import forced_response
    from pilc.robust.refinement import ResponseEstimator, markov_parameters

    dt, n = 0.2, 120
    plant = pilc.zoh(control.tf([1.0], [1.0, 0.2, 1.0]), dt)
    model = pilc.zoh(control.tf([1.44], [1.0, 0.24, 1.44]), dt)
    rng = np.random.default_rng(1)
    estimator = ResponseEstimator(1, 1, n)
    for _ in range(4):
        u = rng.standard_normal((n, 1))
        drift = np.cumsum(0.01 * rng.standard_normal((n, 1)), axis=0)
        estimator.update(u, forced_response(plant, u) + drift)
    estimate = estimator.estimate(markov_parameters(model, n))
    assert estimate.prefilter == "difference"
    omega = np.linspace(1e-3, np.pi, 200)
    error = np.abs(estimate.response(omega) - _truncated_response(plant, omega, n))[:, 0, 0]
    assert np.all(error <= estimate.bound(omega))


def test_regenerate_needs_an_output_file_only_where_nothing_is_stored():
    """The stored files are the chemical tuner's, the robot's design_robust and tuner's, the identified design_robust's;
    any other case and designer needs --out, and design_robust's search options are refused for the tuner."""
    from pilc.studies import regenerate

    assert set(regenerate.stored_files()) == {("chemical", "tuner"), ("robot", "tuner"), ("robot", "design_robust"),
                                              ("robot-identified", "design_robust")}
    for argv in (["chemical"], ["robot-identified", "--tuner"], ["robot", "--tuner", "--maxfev", "3"]):
        with pytest.raises(SystemExit):
            regenerate.main(argv)


def _same_record(a, b, path="record"):
    """Equal JSON, numbers to 1e-9 relative (the tuner's arithmetic on another CPU), timings aside."""
    if isinstance(a, dict):
        keys = set(a) - {"cpu_seconds", "wall_seconds", "seconds"}
        assert keys == set(b) - {"cpu_seconds", "wall_seconds", "seconds"}, path
        for key in keys:
            _same_record(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same_record(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-300), path
    else:
        assert a == b, path


def test_regenerate_with_the_tuner_writes_the_stored_chemical_record(tmp_path, monkeypatch):
    """``python -m pilc.studies.regenerate chemical --tuner`` (no --out) writes the stored file, and what it writes now
    is the record the package stores: the stored chemical design is the tuner's own, up to timing (about 10 s)."""
    from pilc.studies import regenerate
    from pilc.studies.chemical import robust

    stored = robust.stored_design()
    monkeypatch.setattr(robust, "DESIGN_FILE", tmp_path / "robust_design.json")
    assert regenerate.main(["chemical", "--tuner"]) == 0
    again = TuneRecord.load(tmp_path / "robust_design.json")
    _same_record(again.to_dict(), stored.to_dict())
    assert again.log["command"] == "python -m pilc.studies.regenerate chemical --tuner --seed 0"
