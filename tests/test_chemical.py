"""The chemical-process study of Sec. 5: the set-up, the readings of Figure 1 and the published numbers."""

import numpy as np
import pytest

import pilc
from pilc.signals.generators import per_trial_from_rest
from pilc.studies import chemical
from pilc.studies.chemical import reconstruction
from pilc.studies.chemical.reconstruction import PAPER_E, PAPER_RATIO


@pytest.fixture(scope="module")
def results():
    return chemical.run(n_trials=6, seed=0)


@pytest.fixture(scope="module")
def input_results():
    return chemical.run(n_trials=6, seed=0, disturbance="input")


@pytest.fixture(scope="module")
def fitted():
    return reconstruction.reading_numbers("output-fitted")


def test_plant_and_model_are_the_zoh_of_the_printed_transfer_functions():
    """G_p and G_m sampled at 0.25 s: poles exp(-dt/tau) and DC gains 0.8, 1.2 (Sec. 5)."""
    study = chemical.build(0)
    dt = chemical.DT
    plant_poles = np.sort(np.linalg.eigvals(study.plant.A).real)
    model_poles = np.sort(np.linalg.eigvals(study.model.A).real)
    np.testing.assert_allclose(plant_poles, np.sort(np.exp(-dt / np.array([5.0, 3.0]))), rtol=1e-12)
    np.testing.assert_allclose(model_poles, np.sort(np.exp(-dt / np.array([6.0, 3.0]))), rtol=1e-12)
    np.testing.assert_allclose(study.plant.dc_gain(), [[0.8]], rtol=1e-10)
    np.testing.assert_allclose(study.model.dc_gain(), [[1.2]], rtol=1e-10)


@pytest.mark.parametrize("name", list(chemical.READINGS))
def test_reference_is_ramps_and_constants_through_the_scaled_knots(name):
    """Figure 1(b) reconstruction: piecewise linear through REFERENCE_KNOTS, values times the reading's scale."""
    reading = chemical.READINGS[name]
    r = chemical.reference(disturbance=name)[:, 0]
    times = np.arange(r.size) * chemical.DT
    for t, value in chemical.REFERENCE_KNOTS[:-1]:
        assert r[np.argmin(np.abs(times - t))] == pytest.approx(reading.reference_scale * value, abs=1e-12)
    second_difference = np.diff(r, 2)
    assert np.count_nonzero(np.abs(second_difference) > 1e-12) == len(chemical.REFERENCE_KNOTS) - 2


def test_noise_after_the_filter_has_the_paper_variance_and_depends_on_the_seed():
    """Input reading: white noise of variance 0.005 added to the filtered square wave (Sec. 5)."""
    d0, d6 = (chemical.disturbance(seed, reading="input", duration=2500.0) for seed in (0, 6))
    assert np.var((d0 - d6)[:, 0]) == pytest.approx(2 * chemical.NOISE_VARIANCE, rel=0.05)
    np.testing.assert_array_equal(chemical.disturbance(0, reading="input"), chemical.disturbance(0, reading="input"))


@pytest.mark.parametrize("name", ["output-fitted", "output"])
def test_noise_through_the_filter_has_the_first_order_variance(name):
    """Noise passed through x(p+1) = a x(p) + (1-a) w(p): variance 0.005 (1 - a) / (1 + a) (closed form)."""
    reading = chemical.READINGS[name]
    d0, d6 = (chemical.disturbance(seed, reading=name, duration=10000.0) for seed in (0, 6))
    a = np.exp(-chemical.DT / reading.time_constant)
    expected = 2 * chemical.NOISE_VARIANCE * (1 - a) / (1 + a)
    assert np.var((d0 - d6)[100:, 0]) == pytest.approx(expected, rel=0.05)


def test_a_disturbance_acting_between_trials_is_offset_free_after_trial_one():
    """per_trial_from_rest: d on trial 1, d - d(0) on the later trials; the filter starts settled."""
    reading = chemical.READINGS["output-fitted"]
    d = reading.disturbance(0, 4)
    assert d.shape == (4, 400, 1)
    assert d[0, 0, 0] == pytest.approx(reading.amplitude, abs=1e-15)  # square wave starts high, filter settled
    np.testing.assert_array_equal(d[1], d[0] - d[0, 0])
    np.testing.assert_array_equal(d[3], d[1])
    np.testing.assert_array_equal(per_trial_from_rest(d[0], 2)[1], d[1])


def test_trial_two_from_rest_equals_a_zero_state_trial_with_the_offset_removed():
    """The rest reading, simulated directly: a first trial preceded by 600 samples under r = 0 and the
    constant disturbance d(0), in one run of the step protocol (the loop settles at rest with y = r(0)),
    gives the same error over the trial as a zero-state trial with d - d(0) (the linearity argument)."""
    study = chemical.build(0)
    d = study.disturbance
    prefix = 600
    reference = np.vstack([np.zeros((prefix, 1)), study.reference])
    disturbance = np.vstack([np.full((prefix, 1), d[0, 0]), d])
    settled = pilc.simulate_trials(study.plant, chemical.design(study, 2), reference, 1,
                                   output_disturbance=disturbance, engine="steps")
    zero_state = pilc.simulate_trials(study.plant, chemical.design(study, 2), study.reference, 1,
                                      output_disturbance=d - d[0])
    np.testing.assert_allclose(settled.errors[0, prefix:], zero_state.errors[0], atol=1e-10)


def test_designs_reach_the_prescribed_pole_radius():
    """lambda = 0.4 with a = 0.35, N = 10, Np = 100 (Sec. 5): no PoleRadiusWarning, poles inside."""
    study = chemical.build(0)
    for _, integrators in chemical.DESIGNS:
        law = chemical.design(study, integrators)
        assert np.max(np.abs(law.closed_loop_poles())) < 0.4


def test_the_default_reading_is_the_fitted_output_reading_and_says_so():
    reading = chemical.READINGS[chemical.DEFAULT_READING]
    assert chemical.DEFAULT_READING == "output-fitted" and reading.side == "output"
    assert set(reading.fitted) == {"amplitude", "time_constant", "reference_scale"}
    assert not chemical.READINGS["output"].is_fitted and not chemical.READINGS["input"].is_fitted
    assert "fitted" in reading.summary() and "nothing fitted" in chemical.READINGS["output"].summary()


def test_the_fitted_reading_matches_the_six_published_seed_zero_values(fitted):
    """A reconstruction (its numbers were fitted to these values): each within 0.5% of Sec. 5."""
    np.testing.assert_allclose(fitted.double[:3], PAPER_E["double_integrator"], rtol=5e-3)
    np.testing.assert_allclose(fitted.single[:3], PAPER_E["single_integrator"], rtol=5e-3)
    assert fitted.worst_relative_error() < 5e-3


def test_the_fitted_reading_reproduces_the_ratio_and_the_second_trial_drop(fitted):
    """Paper: D1 / D2 = 7.5 (within 1%); E_2 / E_1 = 0.777 (D2) and 0.941 (D1), within 0.01."""
    assert fitted.ratio == pytest.approx(PAPER_RATIO, rel=0.01)
    double, _, single = fitted.drops
    assert double == pytest.approx(0.1186 / 0.1526, abs=0.01)
    assert single == pytest.approx(0.8965 / 0.953, abs=0.01)


def test_the_papers_seed_six_lies_within_the_seed_spread_of_the_fitted_reading():
    """Seed 6 was not fitted, and pilc's noise stream is not the paper's: the paper's seed-6 E_1 and E_3
    must lie within two standard deviations of pilc's over seeds 0-9."""
    rows = np.array([reconstruction._E("output-fitted", 2, seed, 3) for seed in range(10)])
    mean, std = rows.mean(axis=0), rows.std(axis=0)
    for k in (0, 2):
        assert abs(PAPER_E["double_integrator_seed6"][k] - mean[k]) < 2 * std[k]


def test_fitting_from_the_unfitted_reading_gives_the_stored_numbers():
    """fit_reading recomputes output-fitted's numbers from 'output' (least squares on the six log E)."""
    refit = reconstruction.fit_reading("output")
    stored = chemical.READINGS["output-fitted"]
    for name in ("amplitude", "time_constant", "reference_scale"):
        assert getattr(refit, name) == pytest.approx(getattr(stored, name), rel=2e-3), name


def test_the_unfitted_output_reading_gets_the_ratio_within_fifteen_percent_and_the_input_reading_does_not():
    output = reconstruction.reading_numbers("output", 4)
    assert PAPER_RATIO < output.ratio < 1.15 * PAPER_RATIO
    assert reconstruction.reading_numbers("input", 4).ratio > 40


def test_the_second_trial_drop_comes_from_the_disturbance_start_not_from_learning():
    """E_2 / E_1 = 0.78: a fresh law (no learning) meeting trial 2's disturbance gets E_2 within 1%;
    with the same disturbance on every trial from the zero state the drop is gone (E_2 / E_1 > 0.98)."""
    reading = chemical.READINGS["output-fitted"]
    numbers = reconstruction.reading_numbers(reading, 2)
    assert reconstruction._without_learning(reading, 2) == pytest.approx(numbers.double[1], rel=0.01)
    reset = reconstruction.reading_numbers(reading.with_changes(filter_start="zero", between_trials="reset"), 2)
    assert reset.drops[0] > 0.98


@pytest.mark.parametrize("which", ["results", "input_results"])
def test_error_norm_settles_by_the_third_trial(which, request):
    """Paper: E_k converges after the second/third trial; acceptance |E_3 - E_6| <= 1% of E_6."""
    for result in request.getfixturevalue(which).values():
        E = result.E
        assert abs(E[2] - E[5]) <= 0.01 * E[5]
        assert np.all(np.isfinite(E))


def test_single_integrator_error_is_several_times_the_double_integrator_error_on_the_input_reading(input_results):
    """The input reading: the ratio is larger than the paper's 7.5 (48, docs/reproduction.md), still several."""
    ratio = input_results["single_integrator"].E[-1] / input_results["double_integrator"].E[-1]
    assert ratio > 3.0


@pytest.mark.parametrize("which", ["results", "input_results"])
def test_single_integrator_leaves_a_steady_error_on_the_ramp(which, request):
    """A type-1 loop tracks a ramp with a constant error; the type-2 loop does not."""
    runs = request.getfixturevalue(which)
    reference = runs["double_integrator"].reference
    ramp = slice(int(12 / chemical.DT), int(20 / chemical.DT))
    single = runs["single_integrator"].true_outputs[-1, ramp, 0] - reference[ramp, 0]
    double = runs["double_integrator"].true_outputs[-1, ramp, 0] - reference[ramp, 0]
    assert np.mean(np.abs(single)) > 5 * np.mean(np.abs(double))


def test_an_unknown_reading_is_rejected_with_its_name():
    with pytest.raises(pilc.PilcError, match="disturbance must be one of"):
        chemical.build(0, "sideways")
    with pytest.raises(pilc.PilcError, match="side must be one of"):
        chemical.DisturbanceReading("x", side="top")


def test_an_experiment_file_takes_between_trials_rest_and_rejects_other_values(tmp_path):
    """examples/chemical.toml's disturbance table: between_trials = "rest" gives d, d - d(0), ...;
    anything but "reset" or "rest" is refused with the key's name."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "examples" / "chemical.toml").read_text()
    experiment = pilc.load_experiment(Path(__file__).resolve().parents[1] / "examples" / "chemical.toml")
    d_in, d_out = experiment.disturbances(0)
    assert d_in is None and d_out.shape == (6, 400, 1)
    np.testing.assert_array_equal(d_out, chemical.READINGS["output-fitted"].disturbance(0, 6))
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('between_trials = "rest"', 'between_trials = "sometimes"'))
    with pytest.raises(pilc.PilcError, match="between_trials"):
        pilc.load_experiment(bad)
