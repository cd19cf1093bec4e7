"""Laws beyond the paper: predictive warm start and serial predictive ILC (docs/beyond_the_paper.md)."""

import warnings

import numpy as np
import pytest
import scipy.signal

import pilc
from pilc.analysis import convergence_report
from pilc.studies import chemical, robot


def _chemical_run(study, law, n_trials=10, plant=None):
    return pilc.simulate_trials(
        study.plant if plant is None else plant, law, study.reference, n_trials, **study.simulation_inputs(n_trials)
    )


@pytest.fixture(scope="module")
def robot_runs(arm):
    runs, _ = robot.run(n_trials=10, study=arm)
    return {run.label: run for run in runs}


def test_closed_loop_realisation_reproduces_the_first_trial(chem):
    """PredictiveILC.closed_loop is the exact LTI form of the first-trial loop (eq. 28 with (25))."""
    law = chemical.design(chem, 2)
    loop = law.closed_loop(chem.plant)
    first = pilc.simulate_trials(chem.plant, law, chem.reference, 1, engine="steps")
    _, y, _ = scipy.signal.dlsim((loop.A, loop.B, loop.C, np.zeros((1, 1)), chemical.DT), chem.reference)
    np.testing.assert_allclose(y, first.outputs[0], atol=1e-12)


def test_warm_start_nominal_trial_operator_has_spectral_radius_below_one_on_the_chemical_study(chem):
    """From trial 2 on the law is norm-optimal ILC on the design model: rho(T) < 1 on the nominal model."""
    law = chemical.beyond_laws(chem)["predictive_warm_start"]
    report = convergence_report(pilc.analysis.trial_operator(law, chem.model, chemical.reference().shape[0]))
    assert report.spectral_radius < 1.0
    assert report.norm < 1.0


def test_warm_start_nominal_trial_operator_on_the_robot_is_non_expansive(arm):
    """Robot: the eigenvalues are 1 / (1 + q sigma_i^2 / r), and sigma_min(G) = 7e-20 makes rho = 1 in doubles.

    The lifted design model has a direction it barely responds to (docs/beyond_the_paper.md), so that
    direction is learnt infinitely slowly; the operator is still non-expansive (norm 1). The eigenvalues
    are checked against the singular values of the lifted model (Q = 100 I, R = I), computed apart.
    """
    law = robot.beyond_laws(arm)["predictive_warm_start"]
    T = arm.reference.shape[0]
    operator = pilc.analysis.trial_operator(law, arm.model, T)
    report = convergence_report(operator)
    assert report.spectral_radius <= 1.0 + 1e-12 and report.norm <= 1.0 + 1e-12
    G = pilc.analysis.lifted_matrix(arm.model, T)[2:, :-2]
    sigma = np.linalg.svd(G, compute_uv=False)
    expected = np.sort(1.0 / (1.0 + 100.0 * sigma**2))
    eigenvalues = np.sort(np.linalg.eigvals(operator).real)
    np.testing.assert_allclose(eigenvalues, expected, atol=1e-9)


def test_serial_nominal_trial_operator_has_spectral_radius_below_one(chem):
    law = chemical.beyond_laws(chem)["predictive_serial"]
    report = convergence_report(pilc.analysis.trial_operator(law, chem.model, chem.reference.shape[0]))
    assert report.spectral_radius < 1.0


def test_warm_start_error_norm_is_non_increasing_on_the_chemical_study(chem):
    """On the study as defined (plant mismatch, repeating disturbance) and with plant = model."""
    for plant in (chem.plant, chem.model):
        law = chemical.beyond_laws(chem)["predictive_warm_start"]
        E = _chemical_run(chem, law, 10, plant).E
        assert np.all(np.diff(E) <= 1e-12 * E[0])


def test_first_trial_target_holds_on_both_studies(chem, robot_runs):
    """Target: E_1 no more than 1.05x the paper's predictive ILC E_1 (here equal: trial 1 is that law)."""
    paper = _chemical_run(chem, chemical.design(chem, 2), 1).E[0]
    for label in ("predictive_warm_start", "predictive_serial"):
        law = chemical.beyond_laws(chem)[label]
        assert _chemical_run(chem, law, 1).E[0] <= 1.05 * paper
        assert robot_runs[label].E[0] <= 1.05 * robot_runs["predictive"].E[0]


def test_robot_trial_three_and_noise_floor_targets(robot_runs, arm):
    """Targets: E_3 <= 2x the best baseline E_3; E_10 <= 1.5x the measurement-noise floor."""
    baselines = ["predictive", "predictive_N6", "predictive_R10", "predictive_Np400",
                 "norm_optimal_Q1", "norm_optimal_Q100", "phase_lead_best"]
    best_third = min(robot_runs[label].E[2] for label in baselines)
    E = robot_runs["predictive_warm_start"].E
    assert E[2] <= 2.0 * best_third
    assert E[9] <= 1.5 * arm.noise_floor


def test_chemical_trial_three_target(chem):
    comparison = pilc.run_experiment(chemical.experiment("compare", n_trials=3, disturbance="input"))
    baselines = [label for label in comparison.labels if label not in ("predictive_warm_start", "predictive_serial")]
    best_third = min(comparison.E[label][2] for label in baselines)
    assert comparison.E["predictive_warm_start"][2] <= 2.0 * best_third


def test_watchdog_falls_back_and_learning_recovers_under_an_unmodelled_delay():
    """With a 1-sample delay the predictive loop diverges; the watchdog stops it and learning converges."""
    delayed = robot.build(delay=1)
    law = robot.beyond_laws(delayed)["predictive_warm_start"]
    E = pilc.simulate_trials(delayed.plant, law, delayed.reference, 8, noise_std=delayed.noise_std, seed=0).E
    assert law.watchdog_fired
    assert E[-1] < 0.01 * E[0]


def test_serial_law_learns_far_below_the_paper_law_on_the_chemical_study(chem):
    law = chemical.beyond_laws(chem)["predictive_serial"]
    E = _chemical_run(chem, law, 6).E
    paper = _chemical_run(chem, chemical.design(chem, 2), 6).E
    assert E[0] == pytest.approx(paper[0], rel=1e-12)
    assert E[-1] < 1e-2 * paper[-1]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fallback="hold"), "fallback"),
        (dict(error_limit=-1.0), "error_limit"),
        (dict(cutoff=1.5), "cutoff"),
        (dict(R=0.0), "R"),
    ],
)
def test_warm_start_rejects_bad_parameters(chem, kwargs, match):
    with pytest.raises(pilc.errors.PilcValueError, match=match):
        pilc.PredictiveWarmStartILC(chemical.design(chem, 2), **kwargs)


def test_both_laws_need_a_predictive_feedback():
    with pytest.raises(pilc.errors.PilcTypeError, match="feedback"):
        pilc.PredictiveWarmStartILC(pilc.PhaseLeadILC(0.5))
    with pytest.raises(pilc.errors.PilcTypeError, match="feedback"):
        pilc.SerialPredictiveILC(pilc.PhaseLeadILC(0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        with pytest.raises(pilc.errors.PilcValueError, match="injection"):
            pilc.SerialPredictiveILC(chemical.design(chemical.build(0), 2), injection="output")
