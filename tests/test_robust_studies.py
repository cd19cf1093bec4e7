"""The robust law on pilc's studies: stored designs keep what they claim, identification, scenarios, targets.

The stored designs are not regenerated here (differential evolution takes
minutes: ``python -m pilc.studies.regenerate``; the tuner's chemical record
is, in tests/test_tune.py); what each claims is checked on the stored
parameters instead: design_robust's records (the robot's) by
:func:`_claims_hold`, pilc.tune's records (the chemical study's, the robot's
``robot-tuned``, the 2x2 example's) by :func:`_tune_claims_hold`.
"""

from pathlib import Path

import control
import numpy as np
import pytest

import pilc
from pilc.signals.disturbances import non_repeating, random_steps
from pilc.robust import IdentificationTrial, analyse, identify
from pilc.robust.analysis import learning_conditions, loop_conditions, residual_plants
from pilc.robust.design import CONSTRAINT_TOLERANCE, achieved, feedback_metrics
from pilc.robust.learning import lifted_low_pass
from pilc.robust.loops import closed_loop
from pilc.robust.tune import LAW_OPTIONS, TuneRecord
from pilc.studies import chemical, robot
from pilc.studies.chemical import robust as chemical_robust
from pilc.studies.robot import robust as robot_robust

FLOOR = 442 * 1e-6  # robot: T m_y sigma^2
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def arm():
    return robot.build(gain_error=(0.0, 0.0), delay=0)


def _claims_hold(design, model, reference):
    """Every constraint the design states it met holds on the set it states, and every one it states it missed fails.

    Vertices (radius, small gain), noise amplification and contraction; the search's penalties allow
    CONSTRAINT_TOLERANCE; the worst cases recorded in the design's log are recomputed too.
    """
    unc, limits = design.uncertainty, design.constraints
    reached = achieved(design.first, design.learning, model, unc, reference)
    bounds = {"radius": limits["radius_max"], "small_gain": limits["small_gain_max"], "h2": limits["noise_excess"] / 3}
    met = limits["met"]
    noisy = unc.noise_std is not None and bool(np.any(np.asarray(unc.noise_std) > 0))
    assert ("learning.h2" in met) == noisy  # no noise-amplification bound for a set without noise
    for role in ("first", "learning"):
        for key, value in design.log["achieved"][role].items():
            assert value == pytest.approx(reached[role][key], rel=1e-9), (role, key)
            if f"{role}.{key}" in met:
                assert (reached[role][key] <= bounds[key] + CONSTRAINT_TOLERANCE) == met[f"{role}.{key}"], (role, key)
    refined, fallback = _contractions(design, model, reference)
    # A learning that missed contraction_max kept the lowest cutoff: every cutoff tried missed it, that one too.
    for kind, conditions, tried in (("refined", refined, "cutoffs_tried"), ("fallback", fallback, "fallback_cutoffs_tried")):
        for condition in conditions:
            assert (condition.value <= limits["contraction_max"]) == met[f"{kind}.contraction"], str(condition)
            if not met[f"{kind}.contraction"]:
                assert all(value > limits["contraction_max"] for value in design.log[tried].values())
    return met


def _contractions(design, model, reference):
    """The refined and the fallback learning's conditions (lifted, exact for the trial) at the design's cutoffs."""
    unc = design.uncertainty
    n_samples, m_y = reference.shape
    vertices = unc.grid(model.n_inputs, 2)
    controller = design.learning.build(model).controller
    refined = learning_conditions("refined", controller, model, unc, n_samples, design.rho,
                                  lifted_low_pass(design.cutoff, n_samples, m_y), design.cutoff,
                                  unc.grid(model.n_inputs, 3), residual_plants(design.residual_gain), spectral=False)
    fallback = learning_conditions("fallback", controller, model, unc, n_samples, design.rho,
                                   lifted_low_pass(design.cutoff_fallback, n_samples, m_y), design.cutoff_fallback,
                                   [unc.centre(model.n_inputs)], lambda h: vertices, beta=design.beta_fallback,
                                   spectral=False)
    return refined, fallback


def _tune_claims_hold(record, model, reference):
    """Every margin a pilc.tune record says it reached holds, recomputed, and every one it says it missed fails.

    Spectral radii (exact eigenvalues) and small gain on the set's 3-point grid and the radii on the enlarged set
    (``Uncertainty.scaled`` with the record's factors) by ``loop_conditions``; the sensitivity peak
    ``max sigma_max(I + T_n)`` on the set's vertices at the tuner's 60 frequencies from each loop's own frequency
    response; the noise amplification ``||T_n||_F^2 / (T m_y)`` from the lifted loop (``feedback_metrics``, where
    the tuner convolves Markov parameters); the contractions by ``learning_conditions``. The record's bounds are
    the constraints it logs, and its design's ``constraints["met"]`` says the same. Returns ``{name: met}``.
    """
    design, limits = record.design, record.log["constraints"]
    unc = design.uncertainty
    enlarged = unc.scaled(limits["enlarged_gain"], limits["enlarged_delay"])
    vertices = unc.grid(model.n_inputs, 2)
    omega = np.linspace(1e-3, np.pi, 60)
    noisy = unc.noise_std is not None and bool(np.any(np.asarray(unc.noise_std) > 0))
    computed = {}
    for role, parameters in (("trial-1 loop", design.first), ("learning loop", design.learning)):
        feedback = parameters.build(model)
        radius, small_gain = loop_conditions(role, feedback.controller, model, unc, 3)[:2]
        computed[f"{role}: spectral radius (set)"] = (radius.value, limits["radius_max"])
        computed[f"{role}: small gain (set)"] = (small_gain.value, limits["small_gain_max"])
        computed[f"{role}: spectral radius (enlarged set)"] = (
            loop_conditions(role, feedback.controller, model, enlarged, 3)[0].value, limits["enlarged_radius_max"])
        peaks = []
        for gain, delay in vertices:
            response = closed_loop(feedback.controller, unc.plant(model, list(gain), delay)).frequency_response("n", omega)
            peaks.append(np.max(np.linalg.norm(np.eye(response.shape[1])[None] + response, ord=2, axis=(1, 2))))
        computed[f"{role}: sensitivity peak (set vertices)"] = (max(peaks), limits["sensitivity_max"])
        if role == "learning loop" and noisy:
            metrics = feedback_metrics(feedback, model, unc, reference, vertices, need=("h2",), stop_if_unstable=False)
            computed["learning loop: noise amplification"] = (max(v["h2"] for v in metrics["vertices"].values()),
                                                              limits["noise_excess"] / 3)
    refined, fallback = _contractions(design, model, reference)
    computed["refined learning: contraction"] = (refined[0].value, limits["contraction_max"])
    computed["fallback learning: contraction"] = (fallback[0].value, limits["contraction_max"])
    assert set(computed) == set(record.margins)
    for name, (value, bound) in computed.items():
        margin = record.margins[name]
        assert margin["bound"] == pytest.approx(bound, rel=1e-15), name
        # The same quantities by other routes (frequency responses, lifted vs convolved): rounding only.
        assert margin["value"] == pytest.approx(value, rel=1e-9, abs=1e-14), (name, margin["value"], value)
        assert (value <= bound) == margin["met"], (name, value, bound)
    assert design.constraints["met"] == {name: m["met"] for name, m in record.margins.items()}
    return {name: m["met"] for name, m in record.margins.items()}


def test_the_stored_robot_design_keeps_its_claims(arm):
    design = robot_robust.stored_design()
    assert design.uncertainty.delay == robot_robust.DELAY_RANGE
    np.testing.assert_array_equal(design.uncertainty.gain, [robot_robust.GAIN_RANGE])
    # The set it was designed for is the one the study defines (from the reduction error).
    np.testing.assert_allclose(design.uncertainty.weight, robot_robust.uncertainty(arm).weight, rtol=1e-9)
    assert all(_claims_hold(design, arm.model, arm.reference).values())  # the robot's design meets every bound


def test_the_stored_chemical_design_is_the_tuners_and_keeps_its_claims():
    study = chemical.build(0)
    record = chemical_robust.stored_design()
    assert isinstance(record, TuneRecord) and record.law_options == LAW_OPTIONS
    assert record.log["command"] == "python -m pilc.studies.regenerate chemical --tuner --seed 0"
    design = record.design
    np.testing.assert_allclose(design.uncertainty.weight, chemical_robust.uncertainty().weight, rtol=1e-12)
    assert design.uncertainty.delay == chemical_robust.DELAY_RANGE
    np.testing.assert_array_equal(design.uncertainty.gain, [chemical_robust.GAIN_RANGE])
    assert all(_tune_claims_hold(record, study.model, study.reference).values())  # every margin met
    # The study's plant lies in the set: its gain ratio and time constant.
    ratio = float(study.plant.dc_gain()[0, 0] / study.model.dc_gain()[0, 0])
    low, high = chemical_robust.GAIN_RANGE
    assert low <= ratio <= high
    # The plant divided by its gain factor is (1 + Delta) G_m with |Delta| within the weight.
    exact = pilc.robust.relative_error(study.model, pilc.zoh(control.tf([1.2], np.polymul([5.0, 1.0], [3.0, 1.0])), 0.25),
                                       design.uncertainty.omega)
    assert np.all(exact <= design.uncertainty.weight)


def test_the_tuners_robot_record_keeps_its_claims(arm):
    """robust_design_tuned.json ("robot-tuned"): regenerated by the tuner on the study's set, every margin met."""
    record = robot_robust.stored_tuned()
    assert record.law_options == LAW_OPTIONS
    assert record.log["command"] == "python -m pilc.studies.regenerate robot --tuner --seed 0"
    np.testing.assert_allclose(record.design.uncertainty.weight, robot_robust.uncertainty(arm).weight, rtol=1e-9)
    assert record.design.uncertainty.delay == robot_robust.DELAY_RANGE
    assert all(_tune_claims_hold(record, arm.model, arm.reference).values())


def test_why_the_robot_keeps_both_designs(arm):
    """docs/robustness.md: the stored design (design_robust) misses the tuner's margins - trial-1 radius 0.99 > 0.97
    on the set, unstable on 1.5x its gains and twice its delays - and the tuned law misses the stored design's
    documented E_1 <= 0.3 at gain error (+0.3, -0.3) without delay, which the stored design meets (trial 1 only,
    noise off)."""
    stored, tuned = robot_robust.stored_design(), robot_robust.stored_tuned()
    limits = tuned.log["constraints"]
    enlarged = stored.uncertainty.scaled(limits["enlarged_gain"], limits["enlarged_delay"])
    controller = stored.first.build(arm.model).controller
    assert loop_conditions("trial-1", controller, arm.model, stored.uncertainty, 3)[0].value > limits["radius_max"]
    assert loop_conditions("trial-1", controller, arm.model, enlarged, 3)[0].value > 1.0
    cell = robot.build(gain_error=(0.3, -0.3), delay=0, noise_std=0.0)
    E_stored = pilc.simulate_trials(cell.plant, robot_robust.robust_law(arm), cell.reference, 1).E[0]
    E_tuned = pilc.simulate_trials(cell.plant, robot_robust.robust_law(arm, tuned=True), cell.reference, 1).E[0]
    assert E_stored <= 0.3 < E_tuned, (E_stored, E_tuned)


def test_the_2x2_examples_tuned_law_is_the_tuners_record_for_its_file():
    """examples/mimo_2x2.toml's [laws.tuned] loads what ``pilc tune`` writes for that file: the file's set and noise,
    the tuner's current law options, every margin met by the exact analysis, and the law built from the file is
    the record's law on the file's model and reference."""
    from pilc.harness.files import read_tune_inputs

    path = ROOT / "examples" / "mimo_2x2.toml"
    _, model, reference, uncertainty, noise_std = read_tune_inputs(path)
    record = TuneRecord.load(ROOT / "examples" / "mimo_2x2_design.json")
    assert record.law_options == LAW_OPTIONS
    stored = record.design.uncertainty
    assert stored.delay == uncertainty.delay
    np.testing.assert_array_equal(stored.gain, uncertainty.gain)
    np.testing.assert_array_equal(stored.weight, uncertainty.weight)
    np.testing.assert_array_equal(stored.noise_for(2), np.asarray(noise_std, dtype=float))
    assert all(_tune_claims_hold(record, model, reference).values())
    experiment = pilc.load_experiment(path)
    assert experiment.laws["tuned"].kind == "robust"
    law = experiment.build("tuned", 0)
    assert (law.estimate, law.safeguard, law.refine_response) == ("wide", True, True)
    np.testing.assert_array_equal(law.first_feedforward, record.law(model, reference).first_feedforward)


def test_the_robust_law_meets_the_targets_on_the_hardest_robot_cell(arm):
    """30% gain error and 2 samples of delay: E_1 <= 1.0; with noise E_10 <= 1.3 x the floor; without, <= 4.4e-4."""
    law = robot_robust.robust_law(arm)
    noisy = robot.build(gain_error=(0.3, -0.3), delay=2, noise_std=1e-3)
    result = pilc.simulate_trials(noisy.plant, law, noisy.reference, 10, noise_std=1e-3, seed=0)
    assert result.E[0] <= 1.0 and result.E[-1] <= 1.3 * FLOOR, (result.E[0], result.E[-1] / FLOOR)
    quiet = pilc.simulate_trials(noisy.plant, law, noisy.reference, 10)
    assert quiet.E[-1] <= 4.4e-4, quiet.E[-1]
    assert law.log[-1]["hypothesis"][1] == 2 and not law.log[-1]["fallback"]


def test_the_robust_law_is_in_the_robot_and_chemical_comparisons(arm):
    assert "robust" in robot.paper_laws(arm) and "robust" in chemical.COMPARISON_LABELS
    assert isinstance(chemical.comparison_laws(0)["robust"], pilc.RobustPredictiveILC)


def test_experiment_files_can_name_a_stored_robust_design(arm):
    experiment = pilc.Experiment("x", arm.model, arm.plant, arm.reference, {"r": pilc.LawSpec("robust", {"design": "robot"})})
    law = experiment.build("r", 0)
    assert isinstance(law, pilc.RobustPredictiveILC) and law.cutoff == robot_robust.stored_design().cutoff
    assert not law.refine_response  # design_robust's design: the law's defaults
    study = chemical.build(0)
    for name, record, on in (("robot-tuned", robot_robust.stored_tuned(), arm),
                             ("chemical", chemical_robust.stored_design(), study)):
        spec = pilc.Experiment("x", on.model, on.plant, on.reference, {"r": pilc.LawSpec("robust", {"design": name})})
        law = spec.build("r", 0)
        assert law.cutoff == record.design.cutoff and (law.estimate, law.safeguard, law.refine_response) == (
            "wide", True, True), name
    with pytest.raises(pilc.errors.PilcTypeError, match=r"^robust: design must be a file name"):
        pilc.harness.experiment.build_law("robust", experiment, design=3)


# ---------------------------------------------------------------------------------------------
# Identification
# ---------------------------------------------------------------------------------------------
def test_the_identification_trial_applies_its_stated_input():
    """u = r + k_i sum_{q<p} (r - y) + x with |x| = amplitude, read back from the recorded trial."""
    model = pilc.zoh(control.tf([1.0], [1.0, 1.0]), 0.1)
    r = np.linspace(0.0, 1.0, 80)[:, None]
    trial = IdentificationTrial(1, 80, amplitude=0.2, hold=4, integral_gain=0.05, seed=3)
    result = pilc.simulate_trials(model, trial, r, 1)
    u, y = result.inputs[0], result.outputs[0]
    integral = np.vstack([np.zeros((1, 1)), np.cumsum(r - y, axis=0)[:-1]])
    np.testing.assert_allclose(u, r + 0.05 * integral + trial.excitation, atol=1e-12)
    np.testing.assert_allclose(np.abs(trial.excitation), 0.2)
    assert np.all(trial.excitation[:4] == trial.excitation[0])


def test_identify_recovers_an_exact_low_order_system():
    """Noise-free data from a 3-state SISO system: held-out error ~0 and the same frequency response."""
    true = pilc.zoh(control.tf([1.0, 0.5], [1.0, 1.6, 1.4, 0.4]), 0.2)
    u = np.random.default_rng(0).choice([-1.0, 1.0], size=(200, 1))
    y = pilc.lti.models.forced_response(true, u)
    result = identify(u, y, 0.2, n_lags=80, orders=(2, 3, 4), fit_fraction=0.7, gain=(0.9, 1.1), delay=0,
                      noise_std=1e-6)
    assert result.order == 3 and result.held_out_error[3] < 1e-4 < result.held_out_error[2]
    omega = np.linspace(0.01, np.pi, 50)
    G, G_hat = (pilc.lti.models.frequency_response(m, omega) for m in (true, result.model))
    assert np.max(np.abs(G_hat - G) / np.abs(G)) < 1e-3
    assert result.uncertainty.delay == (0, 0) and np.all(result.uncertainty.weight >= 0.01)


def test_the_stored_identified_model_is_what_the_identification_gives():
    model, design = robot_robust.stored_identified()
    again = robot_robust.identified()
    omega = np.linspace(0.01, np.pi, 40)
    G, G_again = (pilc.lti.models.frequency_response(m, omega) for m in (model, again.model))
    assert np.max(np.abs(G - G_again)) < 1e-6 * np.max(np.abs(G))
    np.testing.assert_allclose(design.uncertainty.weight, again.uncertainty.weight, rtol=1e-6)


def test_the_identified_design_is_robust_on_the_true_plant_corners():
    """Designed on the identified model only, on the harshest true plants: E_1 <= 1 (no divergence) and the issue's
    target E_5 <= 2 x that of the design on the true reduced model (same plant, same noise seed)."""
    model, design = robot_robust.stored_identified()
    study = robot.build()
    law = design.law(model, study.reference)
    for gain, delay in ((0.3, 2), (-0.3, 0)):
        plant = pilc.PerturbedPlant(study.realisation.full, gain_error=(gain, -gain), delay=delay)
        result = pilc.simulate_trials(plant, law, study.reference, 5, noise_std=1e-3, seed=0)
        reference = pilc.simulate_trials(plant, robot_robust.robust_law(study), study.reference, 5, noise_std=1e-3,
                                         seed=0)
        assert result.E[0] <= 1.0 and result.E[4] <= 2.0 * reference.E[4], (gain, delay, result.E, reference.E)


# ---------------------------------------------------------------------------------------------
# Non-repeating disturbances
# ---------------------------------------------------------------------------------------------
def test_random_steps_are_filtered_steps_of_random_size_and_time():
    steps = random_steps(3, 50, 2, std=[0.1, 0.0], time_constant=4.0, seed=5)
    rng = np.random.default_rng(5)
    pole = np.exp(-1 / 4.0)
    for k in range(3):
        for j, std in enumerate((0.1, 0.0)):
            start, size = rng.integers(0, 50), rng.normal(0.0, std)
            expected = np.zeros(50)
            expected[start:] = size * (1 - pole ** np.arange(1, 50 - start + 1))
            np.testing.assert_allclose(steps[k, :, j], expected, atol=1e-14)
    assert not np.allclose(steps[0], steps[1])


def test_non_repeating_adds_the_repeating_part_to_every_trial():
    repeating = np.sin(np.arange(30))[:, None]
    d = non_repeating(repeating, 4, 0.05, 2.0, seed=1)
    np.testing.assert_allclose(d - repeating[None], random_steps(4, 30, 1, 0.05, 2.0, seed=1))


def test_both_scenarios_are_experiments_with_a_new_disturbance_per_trial(arm):
    robot_experiment = robot_robust.scenario_experiment(arm, {"r": lambda ex: robot_robust.robust_law(arm)}, 3, (0,))
    chemical_experiment = chemical_robust.scenario_experiment({"r": lambda ex: None}, 3, (0,))
    for experiment, shape in ((robot_experiment, (3, 221, 2)), (chemical_experiment, (3, 400, 1))):
        d, _ = experiment.disturbances(0)
        assert d.shape == shape and not np.allclose(d[0], d[1])


def test_the_mismatch_grid_runs_the_robust_law_in_the_issues_json_contract():
    """The hardest cell (30% gain error, 2 samples of delay, noise): the robust law is in the grid and holds."""
    from pilc.studies import robot

    rows = robot.mismatch_grid(gain_errors=(0.3,), delays=(2,), noise=(robot.NOISE_STD,), n_trials=3, progress=False)
    assert [set(row) >= {"gain_error", "delay", "noise", "runs"} for row in rows] == [True]
    runs = {run["label"]: run for run in rows[0]["runs"]}
    assert {"predictive", "robust"} <= set(runs)
    assert all(set(run) == {"label", "E", "diverged"} for run in runs.values())
    assert runs["predictive"]["E"] is None and runs["predictive"]["diverged"]
    assert runs["robust"]["diverged"] is None and runs["robust"]["E"][0] <= 1.0
