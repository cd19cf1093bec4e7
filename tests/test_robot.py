"""The robot study of Sec. 6 (simulated): model, reference, experiments and the paper's claims.

Claims the simulation reproduces are tested as inequalities on E_k; claims it
does not reproduce are documented in docs/reproduction.md instead.
"""

import json
import warnings

import numpy as np
import pytest

import pilc
from pilc.cli.main import main
from pilc.studies import robot

LABELS = [
    "predictive",
    "predictive_N6",
    "predictive_R10",
    "predictive_Np400",
    "norm_optimal_Q1",
    "norm_optimal_Q100",
    "phase_lead_best",
]


@pytest.fixture(scope="module")
def study():
    return robot.build()


@pytest.fixture(scope="module")
def runs_and_sweep(study):
    return robot.run(study=study)


@pytest.fixture(scope="module")
def experiments(runs_and_sweep):
    runs, sweep = runs_and_sweep
    return {run.label: run for run in runs}, sweep


@pytest.fixture(scope="module")
def noise_free(study):
    quiet = robot.build(noise_std=0.0)
    runs, _ = robot.run(study=quiet)
    return {run.label: run for run in runs}


def test_model_dc_gain_poles_and_reduction_error(study):
    """Full 44-state model: DC gain I to 1e-9; all poles inside the unit circle; reduced within 1e-3 in step response."""
    full, reduced = study.realisation.full, study.model
    assert full.n_states == 44 and reduced.n_states == robot.MODEL_ORDER
    np.testing.assert_allclose(full.dc_gain(), np.eye(2), atol=1e-9)
    np.testing.assert_allclose(reduced.dc_gain(), np.eye(2), atol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(full.A))) < 1 and np.max(np.abs(np.linalg.eigvals(reduced.A))) < 1
    steps = [pilc.lti.realisation.step_responses(model, 400) for model in (full, reduced)]
    assert np.max(np.abs(steps[0] - steps[1])) < 1e-3


def test_reference_starts_at_rest_at_the_zero_state_and_repeats(study):
    """Joint angles relative to the pick pose: r(0) = r(T) = 0 with zero velocity at both ends."""
    r = study.reference
    assert r.shape == (221, 2)
    np.testing.assert_array_equal(r[0], [0.0, 0.0])
    np.testing.assert_allclose(r[-1], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(r[1] - r[0], 0.0, atol=1e-12)
    assert study.period == 220


def test_table1_design_misses_the_pole_radius_and_warns(study):
    """Table 1 (N = 8, Np = 100) with two harmonics embedded misses lambda = 0.7 and says so."""
    with pytest.warns(pilc.errors.PoleRadiusWarning, match="increase N or Np"):
        law = robot.design(study)
    assert law.achieved_pole_radius > 0.7
    assert (law.bases[0].a, law.bases[0].N, law.Np, law.pole_radius, law.alpha) == (0.6, 8, 100, 0.7, 1.1)


def test_more_laguerre_terms_restore_the_pole_radius(study):
    """N = 16 reaches radius 0.7 with Np = 100 or 400; N <= 12 does not (docs/reproduction.md)."""
    table = robot.pole_radius_table(study, Ns=(12, 16), Nps=(100, 400))
    assert table[(16, 100)] < 0.7 and table[(16, 400)] < 0.7
    assert table[(12, 100)] > 0.7 and table[(12, 400)] > 0.7


def test_k_mpc_reaches_the_riccati_gain_on_the_ill_conditioned_robot_design(study):
    """With harmonics, Omega has condition ~1e13; the QR solution still tends to the gain of (36)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        law = robot.design(study, N=24, Np=100)
    K = law.riccati_gain()
    assert np.max(np.abs(law.K_mpc - K)) / np.max(np.abs(K)) < 1e-4
    assert law.achieved_pole_radius < 0.7


def test_json_has_all_seven_runs_with_five_finite_error_norms(capsys):
    main(["reproduce", "robot", "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert payload["case"] == "robot"
    assert [run["label"] for run in payload["runs"]][: len(LABELS)] == LABELS
    assert [run["label"] for run in payload["runs"]][len(LABELS) :] == ["predictive_warm_start", "predictive_serial",
                                                                        "robust"]
    for run in payload["runs"]:
        assert len(run["E"]) == 5 and all(np.isfinite(run["E"]))
        if run["label"].startswith("predictive") or run["label"] == "robust":
            assert 0 < run["pole_radius"] < 1
        else:
            assert run["pole_radius"] is None
    # The table's flags (issue 26): the serial law's E grows, the robust law's stays at its noise floor.
    from pilc.viz.tables import GROWS_RULE

    flags = {run["label"]: run["flag"] for run in payload["runs"]}
    assert flags["predictive_serial"] == "GROWS" and flags["robust"] == ""
    assert payload["flag_rule"]["GROWS"] == GROWS_RULE and payload["noise_floor"] == pytest.approx(4.42e-4)


def test_fewer_laguerre_terms_increase_the_error(experiments, noise_free):
    """Paper (Figures 11-12): N = 6 increases oscillation and the error norms."""
    runs, _ = experiments
    assert np.all(runs["predictive_N6"].E > runs["predictive"].E)
    assert np.all(noise_free["predictive_N6"].E > noise_free["predictive"].E)


def test_a_larger_input_change_weight_reduces_the_error(experiments, noise_free):
    """Paper (Figures 13-14): R = 10 I reduces the error norms."""
    runs, _ = experiments
    assert np.all(runs["predictive_R10"].E < runs["predictive"].E)
    assert np.all(noise_free["predictive_R10"].E < noise_free["predictive"].E)


def test_a_longer_horizon_slightly_reduces_the_error_with_noise(experiments):
    """Paper (Figures 15-16): Np = 400 slightly reduces the error (here under 2%, with measurement noise)."""
    runs, _ = experiments
    ratio = runs["predictive_Np400"].E / runs["predictive"].E
    assert np.all(ratio < 1.0) and np.all(ratio > 0.98)


def test_predictive_ilc_is_far_ahead_on_the_first_trial(experiments):
    """Predictive ILC tracks on trial 1 (its feedback); the classic laws start from u_1 = r."""
    runs, _ = experiments
    for label in ("norm_optimal_Q1", "norm_optimal_Q100", "phase_lead_best"):
        assert runs["predictive"].E[0] < 0.1 * runs[label].E[0]


def test_larger_norm_optimal_error_weight_speeds_up_convergence(experiments):
    """Paper (Figures 17, 21): Q = 100 C^T C converges faster than Q = C^T C."""
    runs, _ = experiments
    assert np.all(runs["norm_optimal_Q100"].E[1:] < runs["norm_optimal_Q1"].E[1:])


def test_phase_lead_has_a_floor_and_goes_unstable_at_higher_gains(experiments, study):
    """Paper (Figure 25): a lowest reachable error, and instability at higher gains.

    Over 5 trials no gain brings E below 100x the noise floor; E grows on the
    last trial for every gain from 0.7 up; the lifted trial-to-trial operator
    on the plant has spectral radius above 1 for every gain of the sweep
    (asymptotic divergence).
    """
    _, sweep = experiments
    lowest = min(min(row["E"]) for row in sweep if row["E"] is not None)
    assert lowest > 100 * study.noise_floor
    for row in sweep:
        if row["gain"] >= 0.7:
            assert row["E"] is None or row["E"][-1] > row["E"][-2]
        assert row["spectral_radius"] > 1.0
    high = next(row for row in sweep if row["gain"] == 2.0)
    assert high["E"] is None or high["E"][-1] > 5 * high["E"][0]


def test_the_same_seed_is_bit_identical_and_a_new_seed_changes_only_the_noise(study):
    """Noise is drawn before the first trial; the seed changes the noise and nothing else."""
    def go(seed):
        law = pilc.NormOptimalILC(study.model, Q=100.0, R=1.0, first_input="reference")
        return pilc.simulate_trials(study.plant, law, study.reference, 3, noise_std=study.noise_std, seed=seed)

    first, again, other = go(0), go(0), go(1)
    np.testing.assert_array_equal(first.E, again.E)
    assert not np.array_equal(first.E, other.E)
    # Trial 1 applies u_1 = r whatever the noise: identical plant inputs and true outputs.
    np.testing.assert_array_equal(first.inputs[0], other.inputs[0])
    np.testing.assert_array_equal(first.true_outputs[0], other.true_outputs[0])
    assert not np.array_equal(first.outputs[0], other.outputs[0])


def test_an_unmodelled_delay_makes_predictive_ilc_diverge_but_not_norm_optimal():
    """A 1-sample input delay destabilises the predictive loop (reported, not hidden)."""
    delayed = robot.build(delay=1)
    runs, _ = robot.run(n_trials=3, study=delayed)
    by_label = {run.label: run for run in runs}
    assert by_label["predictive"].E is None and "divergence limit" in by_label["predictive"].diverged
    E = by_label["norm_optimal_Q100"].E
    assert E is not None and E[-1] < E[0]


def test_the_text_report_fits_in_100_columns_flags_growth_and_writes_every_figure(
        runs_and_sweep, monkeypatch, capsys, tmp_path):
    """`pilc reproduce robot --out DIR`: no line over 100 characters, the growing serial run flagged in
    its row, Figures 8-25 as PNG and SVG (the study itself is the module's run, the same defaults)."""

    def cached_run(n_trials, seed, study):
        assert (n_trials, seed) == (5, 0) and study.plant.gain_error.tolist() == [0.05, -0.05]
        return runs_and_sweep

    monkeypatch.setattr(robot, "run", cached_run)
    assert main(["reproduce", "robot", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert max(len(line) for line in out.splitlines()) <= 100
    serial = next(line for line in out.splitlines() if line.startswith("predictive_serial "))
    assert "GROWS" in serial
    figures = {8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25}
    expected = sorted(f"figure{n}.{suffix}" for n in figures for suffix in ("png", "svg"))
    assert sorted(p.name for p in tmp_path.iterdir()) == expected
