"""pilc.robust on a small SISO plant: the set, the loop, the learning gain, the law, the analysis against simulation.

The plant ``1 / ((2s + 1)(0.5s + 1))`` at dt = 0.1 s, a 15 s raised-cosine
reference over 150 samples, and a set with +-30% gain, 0-2 samples of delay
and a small multiplicative bound. Each formula is checked against an
independent computation (simulation, the definition, a closed form).
"""

import control
import numpy as np
import pytest
import scipy.signal

import pilc
from pilc.lti.filters import ZeroPhaseLowPass
from pilc.robust import (
    DecreasingGain, FeedbackParameters, RobustPredictiveILC, StructuredEstimator, Uncertainty, analyse, closed_loop,
    lifted_low_pass, model_feedforward, relative_error,
)
from pilc.robust.analysis import residual_plants
from pilc.robust.design import design_robust, feedback_metrics
from pilc.robust.law import EVIDENCE_MIN
from pilc.robust.loops import frequency_response_matrix

DT = 0.1
MODEL = pilc.zoh(control.tf([1.0], [1.0, 2.5, 1.0]), DT)
T = 150
REFERENCE = 0.5 * (1 - np.cos(2 * np.pi * np.arange(T) * DT / 15.0))[:, None]
SET = Uncertainty(gain=(0.7, 1.3), delay=(0, 2), weight=lambda w: np.maximum(0.02, 0.3 * w / np.pi), noise_std=1e-3)
BASE = FeedbackParameters(a=0.6, N=8, Np=60)
GENTLE = BASE.replace(pole_radius=0.95, R=(1.0,), q_rate=1.0, obs_input=1e-2, obs_state=1e-4)
HARSH = BASE.replace(pole_radius=0.5, R=(1e-3,), q_rate=0.0, obs_input=10.0, obs_state=1.0)


@pytest.fixture(scope="module")
def gentle():
    return GENTLE.build(MODEL)


def _law(first=None, feedback=None, uncertainty=SET, **options):
    return RobustPredictiveILC(first or GENTLE.build(MODEL), feedback or GENTLE.build(MODEL), REFERENCE, uncertainty,
                               **{"cutoff": 0.3, "cutoff_fallback": 0.2, **options})


def _plant(plant):
    return pilc.PerturbedPlant(MODEL, gain_error=list(plant[0]), delay=plant[1])


# ---------------------------------------------------------------------------------------------
# The set
# ---------------------------------------------------------------------------------------------
def test_grid_has_the_corners_the_nominal_and_every_delay():
    unc = Uncertainty(gain=(0.7, 1.3), delay=(0, 2))
    corners = unc.grid(n_inputs=2, points=2)
    assert len(corners) == 15 and corners[0] == ((0.0, 0.0), 0)
    gains = sorted({g for g, _ in corners})
    np.testing.assert_allclose(gains, [(-0.3, -0.3), (-0.3, 0.3), (0.0, 0.0), (0.3, -0.3), (0.3, 0.3)], atol=1e-12)
    assert sorted({d for _, d in corners}) == [0, 1, 2]
    assert len(unc.grid(2, 3)) == 27  # the middle point is the nominal: not added twice
    assert unc.contains((0.3, -0.3), 2, 2) and not unc.contains((0.31, 0.0), 0, 2) and not unc.contains(0.0, 3, 2)
    assert unc.centre(2) == ((0.0, 0.0), 1)


def test_relative_error_of_a_scaled_model_is_the_scale():
    """G_ref = diag(1.1, 0.95) G: Delta = diag(0.1, -0.05) at every frequency, sigma_max = 0.1."""
    A = np.array([[0.9, 0.1], [0.0, 0.7]])
    B, C = np.eye(2), np.array([[1.0, 0.2], [0.0, 1.0]])
    scaled = pilc.DiscreteModel(A, B, np.diag([1.1, 0.95]) @ C, 1.0)
    omega = np.linspace(0.01, 3.0, 17)
    np.testing.assert_allclose(relative_error((A, B, C, 1.0), scaled, omega), 0.1, rtol=1e-10)
    unc = Uncertainty.from_models((A, B, C, 1.0), scaled, omega=omega, factor=2.0, floor=0.3)
    np.testing.assert_allclose(unc.weight, 0.3)  # 2 x 0.1 is below the floor


def test_uncertainty_round_trips_through_its_dict():
    back = Uncertainty.from_dict(SET.to_dict())
    np.testing.assert_array_equal(back.weight, SET.weight)
    assert back.delay == SET.delay and back.noise_std == SET.noise_std
    np.testing.assert_array_equal(back.gain, SET.gain)


# ---------------------------------------------------------------------------------------------
# The closed loop
# ---------------------------------------------------------------------------------------------
def test_closed_loop_channels_reproduce_a_simulated_trial(gentle):
    """y_true = T_r r + T_d d + T_n n: the lifted channels against simulate_trials on a perturbed plant."""
    plant = ((0.2,), 1)
    rng = np.random.default_rng(3)
    disturbance = 0.05 * rng.standard_normal((T, 1))
    result = pilc.simulate_trials(_plant(plant), gentle, REFERENCE, 1, input_disturbance=disturbance, noise_std=1e-2,
                                  seed=7)
    noise = np.random.default_rng(7).standard_normal((1, T, 1))[0] * 1e-2
    loop = closed_loop(gentle.controller, SET.plant(MODEL, [0.2], 1))
    predicted = (loop.lifted("r", T) @ REFERENCE.ravel() + loop.lifted("d", T) @ disturbance.ravel()
                 + loop.lifted("n", T) @ noise.ravel())
    np.testing.assert_allclose(result.true_outputs[0].ravel(), predicted, atol=1e-10)
    # The r channel is LTIController.closed_loop's map, computed independently.
    other = gentle.controller.closed_loop(SET.plant(MODEL, [0.2], 1))
    np.testing.assert_allclose(loop.lifted("r", T), pilc.analysis.lifted_matrix(other, T), atol=1e-12)


def test_frequency_response_matrix_is_the_models():
    omega = np.linspace(0.0, np.pi, 9)
    np.testing.assert_allclose(frequency_response_matrix(MODEL.A, MODEL.B, MODEL.C, omega),
                               pilc.lti.models.frequency_response(MODEL, omega), atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Learning pieces
# ---------------------------------------------------------------------------------------------
def test_lifted_low_pass_is_the_zero_phase_filter():
    x = np.random.default_rng(0).standard_normal((40, 2))
    Q = lifted_low_pass(0.3, 40, 2)
    np.testing.assert_allclose(Q @ x.ravel(), ZeroPhaseLowPass(0.3)(x).ravel(), atol=1e-12)
    np.testing.assert_allclose(Q, Q.T, atol=1e-14)
    assert np.linalg.norm(Q, 2) <= 1.0 + 1e-12
    np.testing.assert_array_equal(lifted_low_pass(None, 5, 2), np.eye(10))


def test_model_feedforward_solves_its_normal_equations(gentle):
    T_r = closed_loop(gentle.controller, MODEL).lifted("r", T)
    w = model_feedforward(T_r, REFERENCE, 1e-6).ravel()
    r = REFERENCE.ravel()
    np.testing.assert_allclose(T_r.T @ (r - T_r @ (r + w)), 1e-6 * w, atol=1e-10)


def test_decreasing_gain_is_the_kalman_gain_of_a_constant():
    """With F known and band = V + F each time: gamma_k = V_k / (V_k + F), V_{k+1} = V_k F / (V_k + F)."""
    gain = DecreasingGain(prior_floor=1.0, estimate_floor=False, n_sigma=100.0)
    V, gammas = 9.0, []
    for _ in range(5):
        gammas.append(gain(V + 1.0) if not gammas else gain(1.0 + 1.0))
    expected, v = [], 9.0
    for _ in range(5):
        expected.append(v / (v + 1.0))
        v = v / (v + 1.0)
    np.testing.assert_allclose(gammas, expected, rtol=1e-12)  # 0.9, 0.47, 0.31, ... ~ 1/k


# ---------------------------------------------------------------------------------------------
# The law
# ---------------------------------------------------------------------------------------------
def test_first_trial_error_is_what_the_model_predicts(gentle):
    """On the design model itself (no noise) E_1 = ||r - T_1 (r + w_1)||^2 to rounding."""
    law = _law()
    T_1 = closed_loop(gentle.controller, MODEL).lifted("r", T)
    predicted = REFERENCE.ravel() - T_1 @ (REFERENCE.ravel() + law.first_feedforward.ravel())
    result = pilc.simulate_trials(MODEL, law, REFERENCE, 1)
    assert result.E[0] == pytest.approx(float(predicted @ predicted), rel=1e-6, abs=1e-18)


def test_engine_equals_the_step_loop_for_the_robust_law():
    plant = _plant(((0.25,), 2))
    runs = [pilc.simulate_trials(plant, _law(), REFERENCE, 5, noise_std=1e-3, seed=4, engine=engine)
            for engine in ("compiled", "steps")]
    for name in ("inputs", "outputs", "true_outputs"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        assert np.max(np.abs(a - b)) <= 1e-10 * max(1.0, np.max(np.abs(b))), name
    assert runs[0].metadata["engine"] == "compiled" or not pilc.engine.kernels.FAST


def test_state_round_trip_gives_identical_later_trials():
    """A law restored from state() after 3 trials continues exactly as the original (the replayed learning)."""
    plant = _plant(((0.25,), 1))
    original = _law()
    pilc.simulate_trials(plant, original, REFERENCE, 3, noise_std=1e-3, seed=2)
    state = original.state()
    assert state["learned"]["_seen_inputs"].shape == (3, T, 1)
    restored = _law()
    restored.load_state(state)
    assert restored.trials_completed == 3 and restored.log == original.log
    after = [pilc.simulate_trials(plant, law, REFERENCE, 2, noise_std=1e-3, seed=5, reset=False)
             for law in (original, restored)]
    np.testing.assert_array_equal(after[0].inputs, after[1].inputs)
    with pytest.raises(pilc.errors.PilcValueError, match="state holds 2 trial"):
        _law().load_state({**state, "learned": {k: v[:2] for k, v in state["learned"].items()}})


def test_seeds_in_one_batch_equal_single_runs():
    plant = _plant(((-0.2,), 1))
    law = _law()
    batch = pilc.simulate_seeds(plant, law, REFERENCE, 4, seeds=[0, 1, 2], noise_std=1e-3, processes=1)
    for seed, result in zip([0, 1, 2], batch):
        single = pilc.simulate_trials(plant, _law(), REFERENCE, 4, noise_std=1e-3, seed=seed)
        np.testing.assert_allclose(result.outputs, single.outputs, atol=1e-10)


@pytest.mark.parametrize("colour", [0.0, 0.8])
def test_the_estimate_finds_the_gain_and_the_delay_and_bounds_its_spread(colour):
    """Open-loop random input through G (1.2) z^-2 with white or AR(1)-coloured noise, 100 realisations:
    d_hat = 2 with strong evidence, k_hat = 1.2 on average, and the reported standard deviation is an
    upper bound of the actual spread, by less than 2.5x (module docstring of pilc.robust.refinement)."""
    rng = np.random.default_rng(1)
    u = rng.standard_normal((T, 1))
    clean = pilc.lti.models.forced_response(SET.plant(MODEL, [0.2], 2), u)
    estimates = []
    for _ in range(100):
        noise = scipy.signal.lfilter([1.0], [1.0, -colour], 3e-3 * rng.standard_normal((T, 1)), axis=0)
        estimates.append(StructuredEstimator(MODEL, SET).update(u, clean + noise))
    assert all(e.delay == 2 and e.evidence > EVIDENCE_MIN for e in estimates)
    gains = np.array([1.0 + e.gain_error[0] for e in estimates])
    assert abs(gains.mean() - 1.2) < 0.01
    reported = np.mean([e.gain_std[0] * (1.0 + e.gain_error[0]) for e in estimates])
    assert 1.0 < reported / gains.std() < 2.5, (reported, gains.std())


def test_the_law_estimates_the_plant_from_its_own_trials():
    plant = ((0.25,), 2)
    law = _law()
    pilc.simulate_trials(_plant(plant), law, REFERENCE, 3, noise_std=1e-3, seed=0)
    gains, delay = law.log[-1]["hypothesis"]
    assert delay == 2 and abs(gains[0] - 0.25) < 0.02 and not law.log[-1]["fallback"]


def test_decreasing_gain_takes_E_to_the_closed_form_noise_floor():
    """Plant = model, no filter: the floor is sigma^2 ||I + T_n||_F^2, the error of a perfect repeating input.

    Averaging the trials (gamma ~ 1/k) puts the mean E_12 over 24 seeds within 1.1x of it. With a
    constant gain 1 the noise-driven error x_k = c - T w_k obeys x_{k+1} = (I - P) x_k + P S n_k
    (P = T L, S = I + T_n): its covariance follows a Lyapunov recursion, and the mean E_12 must match
    trace(X_12) + floor (within three standard errors of the seeds' mean) and exceed the decreasing
    gain's.
    """
    sigma = 1e-3
    trivial = Uncertainty(noise_std=sigma)
    T_n = closed_loop(GENTLE.build(MODEL).controller, MODEL).lifted("n", T)
    S = np.eye(T) + T_n
    floor = sigma**2 * float(np.sum(S**2))
    seeds = list(range(24))
    E_last = {}
    for gain in ("decreasing", 1.0):
        law = _law(uncertainty=trivial, cutoff=None, learning_gain=gain)
        results = pilc.simulate_seeds(MODEL, law, REFERENCE, 12, seeds=seeds, noise_std=sigma, processes=1)
        E_last[gain] = np.array([r.E[-1] for r in results])
    quiet = pilc.simulate_trials(MODEL, _law(uncertainty=trivial, cutoff=None), REFERENCE, 12)
    assert quiet.E[-1] < 1e-3 * floor  # the repeating error is gone: what is left is noise
    assert 0.95 * floor <= E_last["decreasing"].mean() <= 1.1 * floor, E_last["decreasing"].mean() / floor
    learning = law.learning_model(((0.0,), 0))
    P = learning.T @ learning.L
    injected = sigma**2 * P @ S @ S.T @ P.T
    X = injected.copy()  # after the update from trial 2 (trial 1 only sets the model feedforward)
    for _ in range(3, 12):
        X = (np.eye(T) - P) @ X @ (np.eye(T) - P).T + injected
    predicted = float(np.trace(X)) + floor
    standard_error = E_last[1.0].std() / np.sqrt(len(seeds))
    assert abs(E_last[1.0].mean() - predicted) <= 3 * standard_error, (E_last[1.0].mean() / floor, predicted / floor)
    assert E_last[1.0].mean() > E_last["decreasing"].mean() + 3 * standard_error


# ---------------------------------------------------------------------------------------------
# The analysis against simulation on the exact grid
# ---------------------------------------------------------------------------------------------
def test_a_law_called_robust_does_not_diverge_on_any_grid_plant():
    law = _law()
    report = analyse(law, points=3)
    assert report.robust and report.divergent_plant is None, str(report)
    plants = SET.grid(1, 3) + [((0.17,), 1), ((-0.22,), 2)]
    for plant in plants:
        result = pilc.simulate_trials(_plant(plant), law, REFERENCE, 8, noise_std=1e-3, seed=1, on_divergence="flag")
        assert result.diverged is None, plant
        assert result.E[-1] < 0.05 * result.E[0] + 2 * T * 1e-6, plant


def test_a_law_called_not_robust_diverges_on_the_plant_it_names():
    law = _law(first=HARSH.build(MODEL))
    report = analyse(law, points=3)
    assert not report.robust
    named = report.divergent_plant
    assert named is not None and report.failed[0].kind == "eigenvalue"
    result = pilc.simulate_trials(_plant(named), law, REFERENCE, 1, on_divergence="flag")
    assert result.diverged is not None
    nominal = pilc.simulate_trials(MODEL, law, REFERENCE, 1, on_divergence="flag")
    assert nominal.diverged is None  # it is the plant, not the law, that makes it diverge


def test_a_learning_called_divergent_grows_on_the_plant_it_names():
    """Unfiltered, full-gain learning on the set's centre: the analysis names (hypothesis, plant) with radius > 1."""
    law = _law(refine=False, cutoff_fallback=None, beta_fallback=1.0, rho=1e-6, learning_gain=1.0)
    report = analyse(law, points=3)
    condition = report.condition("fallback learning: trial-to-trial spectral radius")
    assert not condition.passed
    result = pilc.simulate_trials(_plant(condition.plant), law, REFERENCE, 40, on_divergence="flag")
    E = result.E[np.isfinite(result.E)]
    assert result.diverged is not None or E[-1] > 1e3 * E.min()


def test_report_is_data_and_plots():
    import json

    import matplotlib

    matplotlib.use("Agg")
    report = analyse(_law(first=HARSH.build(MODEL)), points=2)
    data = json.loads(json.dumps(report.to_dict()))
    assert data["robust"] is False and data["conditions"][0]["passed"] is False
    assert "FAIL" in str(report) and "delay" in str(report)
    bars, curves = report.plot().axes
    assert len(bars.patches) == len(report.conditions) and curves.lines


def test_residual_plants_scale_each_gain_both_ways():
    plants = residual_plants(0.05)(((0.1, -0.2), 1))
    expected = sorted((1.1 * a - 1, 0.8 * b - 1) for a in (0.95, 1.05) for b in (0.95, 1.05))
    np.testing.assert_allclose(sorted(p[0] for p in plants), expected, atol=1e-12)
    assert all(p[1] == 1 for p in plants)


# ---------------------------------------------------------------------------------------------
# The design procedure on a small case
# ---------------------------------------------------------------------------------------------
def test_a_short_design_meets_the_constraints_it_claims():
    n = 60
    reference = REFERENCE[::2][:n]
    unc = Uncertainty(gain=(0.8, 1.2), delay=(0, 1), weight=0.02, noise_std=1e-3)
    design = design_robust(MODEL, reference, unc, base=BASE.replace(Np=30), popsize=3, maxiter=3, maxfev=20,
                           cutoffs=(0.5, 0.3, 0.2), fallback_cutoffs=(0.3, 0.2, 0.1))
    vertices = unc.grid(1, 2)
    for parameters in (design.first, design.learning):
        metrics = feedback_metrics(parameters.build(MODEL), MODEL, unc, reference, vertices)
        assert metrics["stable"]
        assert max(v["radius"] for v in metrics["vertices"].values()) <= design.constraints["radius_max"] + 1e-6
        assert max(v["sg"] for v in metrics["vertices"].values()) <= design.constraints["small_gain_max"] + 1e-6
    assert design.cutoff in (0.5, 0.3, 0.2) and design.log["cutoffs_tried"][str(design.cutoff)] <= 0.9
    law = design.law(MODEL, reference)
    assert analyse(law, points=2).robust


def test_the_identification_bound_puts_each_dft_bin_at_its_frequency_for_an_odd_window():
    """A residual sinusoid at bin k of a 61-sample window raises the bound from 2 pi k / 61, not pi k / 30."""
    from pilc.robust.identification import _error_bound

    n_fit, n_held = 100, 61
    inputs = np.zeros((n_fit + n_held, 1))
    inputs[n_fit + 29] = 1.0  # the prediction y(p) = u(p - 1) is an impulse mid-window: a flat spectrum
    delay = pilc.DiscreteModel([[0.0]], [[1.0]], [[1.0]], 1.0)
    predicted = np.vstack([[0.0], inputs[:-1]])
    k = 20
    outputs = predicted + 0.5 * np.cos(2 * np.pi * k * np.arange(n_fit + n_held) / n_held)[:, None]
    omega = np.linspace(0.0, np.pi, 2001)
    bound = _error_bound(delay, inputs, outputs, slice(n_fit, None), omega, 1.0, 0.0, 1, None)
    just_above = np.searchsorted(omega, 2 * np.pi * k / n_held + 0.01)
    assert bound[just_above] >= 0.999 * bound[-1]  # the peak is reached by its own frequency (read as pi k / 30: not)
