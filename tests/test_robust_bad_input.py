"""Bad input to pilc.robust and pilc.signals.disturbances: a PilcError naming the parameter, before any work."""

import control
import numpy as np
import pytest

import pilc
import pilc.robust.design as design_module
import pilc.robust.identification as identification_module
import pilc.robust.law as law_module
from pilc import PilcError
from pilc.errors import PilcTypeError, PilcValueError
from pilc.signals.disturbances import non_repeating, random_steps
from pilc.robust import (
    DecreasingGain, FeedbackParameters, IdentificationTrial, RobustDesign, RobustPredictiveILC, StructuredEstimator,
    Uncertainty, analyse, closed_loop, design_robust, era_model, identify, learning_matrix, lifted_low_pass,
    markov_estimate, relative_error,
)

MODEL = pilc.zoh(control.tf([1.0], [1.0, 2.5, 1.0]), 0.1)
MIMO = (np.diag([0.9, 0.8]), np.eye(2), np.eye(2), 1.0)
REFERENCE = np.linspace(0.0, 1.0, 40)[:, None]
FEEDBACK = FeedbackParameters(a=0.5, N=4, Np=20, pole_radius=0.9, obs_input=0.01, obs_state=1e-4)


@pytest.fixture(scope="module")
def feedback():
    return FEEDBACK.build(MODEL)


def _raises(error, pattern, call):
    with pytest.raises(error, match=pattern) as info:
        call()
    assert isinstance(info.value, PilcError)
    assert isinstance(info.value, ValueError if issubclass(error, PilcValueError) else TypeError)


UNCERTAINTY_CASES = [
    (dict(gain="wide"), PilcTypeError, r"^gain must be a pair \(low, high\) or one pair per input, got 'wide'"),
    (dict(gain=(1.3, 0.7)), PilcValueError, r"^gain ranges must be relative factors with 0 < low <= high"),
    (dict(gain=(0.0, 1.3)), PilcValueError, r"^gain ranges must be relative factors"),
    (dict(gain=(0.7, 1.0, 1.3)), PilcValueError, r"^gain must be a pair \(low, high\)"),
    (dict(delay=-1), PilcValueError, r"^delay must be an integer >= 0, got -1"),
    (dict(delay=(2, 0)), PilcValueError, r"^delay must be \(min, max\) with min <= max, got \(2, 0\)"),
    (dict(delay=1.5), PilcTypeError, r"^delay must be an integer >= 0, got 1\.5"),
    (dict(delay=(0, 1, 2)), PilcValueError, r"^delay must be a number of samples or a pair"),
    (dict(weight=-0.1), PilcValueError, r"^weight must be non-negative \(a bound on \|Delta_m\|\), got minimum -0\.1"),
    (dict(weight=[0.1, 0.2]), PilcValueError, r"^weight must be 200 samples, one per frequency of omega"),
    (dict(weight=float("nan")), PilcValueError, r"^weight must be finite"),
    (dict(omega=[0.1]), PilcValueError, r"^omega must be at least 2 increasing frequencies in \[0, pi\]"),
    (dict(omega=[0.5, 0.1]), PilcValueError, r"^omega must be at least 2 increasing"),
    (dict(omega=[0.1, 4.0]), PilcValueError, r"^omega must be at least 2 increasing frequencies in \[0, pi\]"),
    (dict(noise_std=-1e-3), PilcValueError, r"^noise_std must be a non-negative number or one per output"),
    (dict(noise_std="small"), PilcTypeError, r"^noise_std must be a real array"),
]


@pytest.mark.parametrize("kwargs, error, pattern", UNCERTAINTY_CASES, ids=[repr(c[0])[:30] for c in UNCERTAINTY_CASES])
def test_uncertainty_rejects(kwargs, error, pattern):
    _raises(error, pattern, lambda: Uncertainty(**kwargs))


def test_uncertainty_methods_reject():
    unc = Uncertainty(gain=[(0.8, 1.2), (0.9, 1.1)])
    _raises(PilcValueError, r"^the uncertainty has gain ranges for 2 inputs, the model 3", lambda: unc.grid(3))
    _raises(PilcValueError, r"^points must be an integer >= 1, got 0", lambda: unc.grid(2, 0))
    _raises(PilcValueError, r"^factor must be positive and floor non-negative, got -1\.0, 0\.0",
            lambda: Uncertainty.from_models(MODEL, MODEL, factor=-1.0))
    _raises(PilcValueError, r"^unknown Uncertainty key\(s\) \['gains'\]", lambda: Uncertainty.from_dict({"gains": 1}))
    _raises(PilcTypeError, r"^an Uncertainty dict is needed, got list", lambda: Uncertainty.from_dict([]))
    _raises(PilcValueError, r"^model has 1 input\(s\) / 1 output\(s\), reference_model 2 / 2",
            lambda: relative_error(MODEL, MIMO, [0.1, 0.2]))


FEEDBACK_CASES = [
    (dict(pole_radius=1.0), PilcValueError, r"^pole_radius must satisfy 0 < pole_radius < 1, got 1\.0"),
    (dict(R=(0.0,)), PilcValueError, r"^R must be positive, got \(0\.0,\)"),
    (dict(R=float("inf")), PilcValueError, r"^R must be a number or one finite number per channel"),
    (dict(q_error=-1.0), PilcValueError, r"^q_error must be non-negative, got -1\.0"),
    (dict(q_rate=-1.0), PilcValueError, r"^q_rate must be non-negative, got -1\.0"),
    (dict(obs_input=0.0, obs_state=0.0), PilcValueError, r"^obs_input and obs_state must not both be zero"),
    (dict(harmonics=2), PilcValueError, r"^period \(samples\) is required with harmonics > 0"),
    (dict(a=1.0), PilcValueError, r"^a \(Laguerre scaling factor\) must satisfy 0 <= a < 1, got 1\.0"),
    (dict(N=0), PilcValueError, r"^N must be an integer >= 1, got 0"),
    (dict(Np=2.5), PilcTypeError, r"^Np must be an integer >= 1, got 2\.5"),
    (dict(integrators=-1), PilcValueError, r"^integrators must be an integer >= 0, got -1"),
]


@pytest.mark.parametrize("kwargs, error, pattern", FEEDBACK_CASES, ids=[repr(c[0])[:30] for c in FEEDBACK_CASES])
def test_feedback_parameters_reject(kwargs, error, pattern):
    _raises(error, pattern, lambda: FeedbackParameters(**kwargs))


def test_feedback_parameters_reject_a_model_of_other_size_and_unknown_keys():
    _raises(PilcValueError, r"^R has 3 values, the model needs 1 or 2", lambda: FEEDBACK.replace(R=(1, 1, 1)).build(MIMO))
    _raises(PilcValueError, r"^unknown FeedbackParameters key\(s\) \['radius'\]",
            lambda: FeedbackParameters.from_dict({"radius": 0.9}))


LAW_CASES = [
    (dict(cutoff=1.0), PilcValueError, r"^cutoff must be a fraction of Nyquist in \(0, 1\) or None, got 1\.0"),
    (dict(cutoff_fallback=0.0), PilcValueError, r"^cutoff_fallback must be a fraction of Nyquist"),
    (dict(beta_fallback=1.5), PilcValueError, r"^beta_fallback must lie in \(0, 1\], got 1\.5"),
    (dict(rho=0.0), PilcValueError, r"^rho must be positive, got 0\.0"),
    (dict(rho0=-1.0), PilcValueError, r"^rho0 must be positive, got -1\.0"),
    (dict(residual_gain=0.0), PilcValueError, r"^residual_gain must be positive"),
    (dict(refine_tol=-0.1), PilcValueError, r"^refine_tol must be non-negative, got -0\.1"),
    (dict(refine="yes"), PilcTypeError, r"^refine must be True or False, got 'yes'"),
    (dict(learning_gain="kalman"), PilcValueError, r"^learning_gain must be one of \['decreasing'\], got 'kalman'"),
    (dict(learning_gain=2.0), PilcValueError, r"^learning_gain must be 'decreasing' or a number in \(0, 1\], got 2\.0"),
    (dict(evidence_min="high"), PilcTypeError, r"^evidence_min must be a real number"),
    (dict(refine_response=1), PilcTypeError, r"^refine_response must be True or False, got 1"),
    (dict(response_contraction=1.0), PilcValueError, r"^response_contraction must lie in \(0, 1\), got 1\.0"),
]


@pytest.fixture
def no_law_work(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("the law started its design work before validating its inputs")

    monkeypatch.setattr(law_module, "closed_loop", forbidden)


@pytest.mark.parametrize("kwargs, error, pattern", LAW_CASES, ids=[repr(c[0])[:30] for c in LAW_CASES])
def test_robust_law_rejects_before_any_work(feedback, no_law_work, kwargs, error, pattern):
    _raises(error, pattern, lambda: RobustPredictiveILC(feedback, feedback, REFERENCE, Uncertainty(), **kwargs))


def test_robust_law_rejects_bad_parts(feedback, no_law_work):
    unc = Uncertainty()
    _raises(PilcTypeError, r"^first_feedback must be a pilc.PredictiveILC, got str",
            lambda: RobustPredictiveILC("K", feedback, REFERENCE, unc))
    other = FEEDBACK.build(pilc.zoh(control.tf([2.0], [1.0, 2.5, 1.0]), 0.1))
    _raises(PilcValueError, r"^first_feedback and feedback must be designed on the same model",
            lambda: RobustPredictiveILC(other, feedback, REFERENCE, unc))
    _raises(PilcTypeError, r"^uncertainty must be a pilc.robust.Uncertainty, got dict",
            lambda: RobustPredictiveILC(feedback, feedback, REFERENCE, {}))
    _raises(PilcValueError, r"^the uncertainty has gain ranges for 2 inputs, the model 1",
            lambda: RobustPredictiveILC(feedback, feedback, REFERENCE, Uncertainty(gain=[(0.9, 1.1), (0.9, 1.1)])))
    _raises(PilcValueError, r"^reference must have 1 channel\(s\), got 2",
            lambda: RobustPredictiveILC(feedback, feedback, np.zeros((40, 2)), unc))


def test_robust_law_rejects_another_reference_or_length(feedback):
    law = RobustPredictiveILC(feedback, feedback, REFERENCE, Uncertainty())
    _raises(PilcValueError, r"^the law was built for a reference of 40 samples, the trial has 41",
            lambda: pilc.simulate_trials(MODEL, law, np.zeros((41, 1)), 1))
    _raises(PilcValueError, r"^the trial's reference differs from the reference the law was built for",
            lambda: pilc.simulate_trials(MODEL, law, 2 * REFERENCE, 1))


def test_learning_pieces_reject():
    _raises(PilcValueError, r"^prior_floor must be non-negative, got -1\.0", lambda: DecreasingGain(prior_floor=-1.0))
    _raises(PilcValueError, r"^dof must be at least 1, got 0\.5", lambda: DecreasingGain(dof=0.5))
    _raises(PilcValueError, r"^n_sigma must be non-negative", lambda: DecreasingGain(n_sigma=-1.0))
    _raises(PilcValueError, r"^cutoff must be a fraction of the Nyquist frequency in \(0, 1\), got 1\.2",
            lambda: lifted_low_pass(1.2, 10, 1))
    _raises(PilcValueError, r"^n_samples must be an integer >= 1, got 0", lambda: lifted_low_pass(0.3, 0, 1))
    _raises(PilcValueError, r"^rho must be positive, got 0\.0", lambda: learning_matrix(np.eye(3), 0.0))


def test_estimator_and_loop_reject(feedback):
    _raises(PilcTypeError, r"^uncertainty must be a pilc.robust.Uncertainty, got tuple",
            lambda: StructuredEstimator(MODEL, (0.7, 1.3)))
    _raises(PilcValueError, r"^max_correlation must lie in \[0, 1\), got 1\.0",
            lambda: StructuredEstimator(MODEL, Uncertainty(), max_correlation=1.0))
    _raises(PilcValueError, r"^inputs must be \(time, 1\) and outputs \(time, 1\) of the same length, got \(10, 1\) and \(9, 1\)",
            lambda: StructuredEstimator(MODEL, Uncertainty()).update(np.zeros((10, 1)), np.zeros((9, 1))))
    _raises(PilcTypeError, r"^controller must be a pilc.laws.LTIController, got PredictiveILC", lambda: closed_loop(feedback, MODEL))
    _raises(PilcValueError, r"^model has 2 input\(s\) / 2 output\(s\), the controller 1 / 1",
            lambda: closed_loop(feedback.controller, MIMO))


def test_analyse_rejects(feedback):
    _raises(PilcTypeError, r"^uncertainty is required unless law is a RobustPredictiveILC", lambda: analyse(feedback))
    _raises(PilcTypeError, r"^uncertainty must be a pilc.robust.Uncertainty, got float", lambda: analyse(feedback, 0.3))
    _raises(PilcTypeError, r"^law must be a RobustPredictiveILC, SerialPredictiveILC or PredictiveILC, got NormOptimalILC",
            lambda: analyse(pilc.NormOptimalILC(MODEL), Uncertainty()))
    _raises(PilcValueError, r"^points must be an integer >= 1, got 0", lambda: analyse(feedback, Uncertainty(), points=0))
    _raises(PilcValueError, r"^n_samples \(the trial length\) is required to analyse a SerialPredictiveILC",
            lambda: analyse(pilc.SerialPredictiveILC(feedback), Uncertainty()))


DESIGN_CASES = [
    (dict(radius_max=1.2), PilcValueError, r"^radius_max must lie in \(0, 1\], got 1\.2"),
    (dict(small_gain_max=0.0), PilcValueError, r"^small_gain_max must lie in \(0, 1\], got 0\.0"),
    (dict(contraction_max=-0.5), PilcValueError, r"^contraction_max must lie in \(0, 1\]"),
    (dict(noise_excess=0.0), PilcValueError, r"^noise_excess must be positive, got 0\.0"),
    (dict(rho=-1.0), PilcValueError, r"^rho must be positive, got -1\.0"),
    (dict(beta_fallback=0.0), PilcValueError, r"^beta_fallback must lie in \(0, 1\], got 0\.0"),
    (dict(cutoffs=()), PilcValueError, r"^cutoffs must be a non-empty list of fractions of Nyquist in \(0, 1\), got \[\]"),
    (dict(fallback_cutoffs=(0.3, 1.0)), PilcValueError, r"^fallback_cutoffs must be a non-empty list of fractions"),
    (dict(popsize=0), PilcValueError, r"^popsize must be an integer >= 1, got 0"),
    (dict(seed=-1), PilcValueError, r"^seed must be an integer >= 0, got -1"),
    (dict(base={"N": 4}), PilcTypeError, r"^base must be pilc.robust.FeedbackParameters, got dict"),
]


@pytest.fixture
def no_search(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("the search started before the inputs were validated")

    monkeypatch.setattr(design_module, "_optimise", forbidden)


@pytest.mark.parametrize("kwargs, error, pattern", DESIGN_CASES, ids=[repr(c[0])[:30] for c in DESIGN_CASES])
def test_design_rejects_before_searching(no_search, kwargs, error, pattern):
    _raises(error, pattern, lambda: design_robust(MODEL, REFERENCE, Uncertainty(), **kwargs))


def test_design_rejects_bad_model_reference_set(no_search):
    _raises(PilcTypeError, r"^uncertainty must be a pilc.robust.Uncertainty, got tuple",
            lambda: design_robust(MODEL, REFERENCE, (0.7, 1.3)))
    _raises(PilcValueError, r"^reference must have 1 channel\(s\), got 2", lambda: design_robust(MODEL, np.zeros((9, 2)), Uncertainty()))
    _raises(PilcTypeError, r"^a RobustDesign dict is needed, got str", lambda: RobustDesign.from_dict("robot"))
    _raises(PilcValueError, r"^a RobustDesign dict needs \['learning', 'uncertainty'\]",
            lambda: RobustDesign.from_dict({"first": {}}))


@pytest.fixture
def no_identification_work(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("identification started before the inputs were validated")

    monkeypatch.setattr(identification_module, "markov_estimate", forbidden)


def test_identification_rejects(no_identification_work):
    u, y = np.zeros((100, 1)), np.zeros((100, 1))
    _raises(PilcValueError, r"^fit_fraction must lie in \(0, 1\), got 1\.0", lambda: identify(u, y, fit_fraction=1.0))
    _raises(PilcValueError, r"^outputs must be shaped \(100, m_y\), got shape \(99, 1\)", lambda: identify(u, y[:99]))
    _raises(PilcValueError, r"^fit_fraction 0\.5 leaves 50 samples to fit 60 lags", lambda: identify(u, y, fit_fraction=0.5))
    _raises(PilcValueError, r"^orders must name at least one model order", lambda: identify(u, y, orders=()))
    _raises(PilcValueError, r"^noise_correction needs noise_std", lambda: identify(u, y, noise_correction=True))
    _raises(PilcValueError, r"^factor must be positive and floor non-negative", lambda: identify(u, y, factor=0.0))
    _raises(PilcTypeError, r"^orders must be a sequence of model orders, got 4", lambda: identify(u, y, orders=4))
    _raises(PilcTypeError, r"^noise_std must be a real number, got \[0\.01\]", lambda: identify(u, y, noise_std=[0.01]))
    _raises(PilcTypeError, r"^noise_std must be a real number, got 'a'", lambda: identify(u, y, noise_std="a"))
    _raises(PilcValueError, r"^gain ranges must be relative factors", lambda: identify(u, y, gain=(2, 1)))
    _raises(PilcValueError, r"^omega must be at least 2 increasing frequencies", lambda: identify(u, y, omega=[2, 4]))


def test_uncertainty_parts_take_what_the_constructor_takes_and_name_the_rest(tmp_path):
    assert Uncertainty.from_dict({"delay": 2}).delay == (2, 2)
    unc = Uncertainty(gain=(0.7, 1.3), noise_std=[0.1, 0.2, 0.3])
    _raises(PilcValueError, r"^gain_error must be one number or 2 \(one per input\), got 3",
            lambda: unc.contains((0.1, 0.2, 0.3), 0, 2))
    _raises(PilcValueError, r"^noise_std must be one number or 1 \(one per output of the model\), got 3",
            lambda: unc.noise_for(1))
    with pytest.raises(pilc.errors.PilcFileError, match=r"^design '.*nope\.json' cannot be read"):
        RobustDesign.load(tmp_path / "nope.json")
    (tmp_path / "text.json").write_text("not json")
    _raises(PilcValueError, r"^design '.*text\.json' is not a stored design",
            lambda: RobustDesign.load(tmp_path / "text.json"))


def test_identification_pieces_reject():
    _raises(PilcValueError, r"^method must be one of \['tc', 'least_squares'\], got 'n4sid'",
            lambda: markov_estimate(np.zeros((50, 1)), np.zeros((50, 1)), 10, "n4sid"))
    _raises(PilcValueError, r"^n_lags must be an integer >= 1, got 0", lambda: markov_estimate(np.zeros((50, 1)), np.zeros((50, 1)), 0))
    _raises(PilcValueError, r"^order must be at most 4 with 10 Markov parameters, got 5",
            lambda: era_model(np.zeros((10, 1, 1)), 5))
    _raises(PilcValueError, r"^amplitude must be positive and finite", lambda: IdentificationTrial(1, 50, amplitude=0.0))
    _raises(PilcValueError, r"^amplitude must be a number or have 2 entries", lambda: IdentificationTrial(2, 50, amplitude=[1, 2, 3]))
    _raises(PilcValueError, r"^integral_gain must be non-negative, got -0\.1", lambda: IdentificationTrial(1, 50, integral_gain=-0.1))
    _raises(PilcValueError, r"^base must be one of \['reference', 'zeros'\], got 'r'", lambda: IdentificationTrial(1, 50, base="r"))
    _raises(PilcValueError, r"^hold must be an integer >= 1, got 0", lambda: IdentificationTrial(1, 50, hold=0))
    trial = IdentificationTrial(1, 50)
    _raises(PilcValueError, r"^the excitation has 50 samples, the trial 60", lambda: pilc.simulate_trials(MODEL, trial, np.zeros(60), 1))


def test_disturbances_reject():
    _raises(PilcValueError, r"^std must be non-negative and finite, got \[-0\.1\]", lambda: random_steps(2, 10, 1, -0.1))
    _raises(PilcValueError, r"^time_constant must be non-negative \(samples\), got -1\.0", lambda: random_steps(2, 10, 1, 0.1, -1.0))
    _raises(PilcValueError, r"^n_trials must be an integer >= 1, got 0", lambda: random_steps(0, 10, 1, 0.1))
    _raises(PilcValueError, r"^std must be a number or have 2 entries", lambda: random_steps(2, 10, 2, [0.1, 0.1, 0.1]))
    _raises(PilcValueError, r"^repeating must be shaped \(time, channel\), got shape \(2, 3, 4\)",
            lambda: non_repeating(np.zeros((2, 3, 4)), 2, 0.1))
