"""Rejected inputs: every one raises a PilcError subclass naming the parameter, before any work.

Covers the constructor of :class:`pilc.PredictiveILC` (Sec. 3-4: Laguerre
``a``/``N`` of eqs. 9-12, ``Np`` of (15), the pole radius ``lambda`` and the
scaling ``alpha`` of (36)-(38), the weights ``Q``/``R`` of (15)), the model
conversion (eq. 2 must be discrete and strictly proper), ``InternalModel``
(eq. 1), :func:`pilc.simulate_trials` and ``ILCLaw.step``.
"""

import control
import numpy as np
import pytest

import pilc
import pilc.laws.predictive as predictive_module
from pilc import InternalModel, PilcError, PredictiveILC
from pilc.errors import PilcTypeError, PilcUsageError, PilcValueError

DT = 0.25
GM = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), DT)  # design model of Sec. 5
GP = pilc.zoh(control.tf([0.8], [15.0, 8.0, 1.0]), DT)  # "true" plant of Sec. 5
GOOD = dict(a=0.35, N=10, Np=100, pole_radius=0.4, alpha=1.1)

# A 2-input, 2-output discrete model for the per-input and MIMO weight checks.
A2 = np.array([[0.9, 0.05], [0.0, 0.8]])
B2 = np.array([[1.0, 0.3], [0.2, 1.0]])
C2 = np.eye(2)
MIMO = (A2, B2, C2, 1.0)
GOOD2 = dict(a=0.3, N=6, Np=60, pole_radius=0.5, alpha=1.1)


def _kwargs(**changes):
    kwargs = dict(GOOD)
    kwargs.update(changes)
    return kwargs


@pytest.fixture
def no_design_work(monkeypatch):
    """Make the expensive design steps fail loudly: validation must come first."""

    def forbidden(*args, **kwargs):
        raise AssertionError("design work started before the inputs were validated")

    monkeypatch.setattr(predictive_module, "predictive_gains", forbidden)
    monkeypatch.setattr(predictive_module, "observer_gain", forbidden)
    monkeypatch.setattr(predictive_module, "lqr_equivalent_gain", forbidden)


def test_no_design_work_fixture_really_blocks_the_design(no_design_work):
    """Guard for the fixture: a valid construction does reach the design step."""
    with pytest.raises(AssertionError, match="design work started"):
        PredictiveILC(GM, InternalModel.ramp(), **GOOD)


# --------------------------------------------------------------------------
# PredictiveILC constructor (SISO, Sec. 5 model, D = (1 - z^-1)^2)
# --------------------------------------------------------------------------
SISO_CASES = [
    # (changes, expected class, message pattern)
    (dict(a=-0.1), PilcValueError, r"^a \(Laguerre scaling factor\) must satisfy 0 <= a < 1, got -0\.1"),
    (dict(a=1.0), PilcValueError, r"^a \(Laguerre scaling factor\) must satisfy 0 <= a < 1, got 1\.0"),
    (dict(a=1.5), PilcValueError, r"^a \(Laguerre"),
    (dict(a="0.3"), PilcTypeError, r"^a must be a real number"),
    (dict(N=0), PilcValueError, r"^N must be an integer >= 1 and <= 500, got 0"),
    (dict(N=-3), PilcValueError, r"^N must be an integer >= 1"),
    (dict(N=2.5), PilcTypeError, r"^N must be an integer >= 1 and <= 500, got 2\.5"),
    (dict(N=10.0), PilcTypeError, r"^N must be an integer"),
    (dict(N=True), PilcTypeError, r"^N must be an integer"),
    (dict(Np=0), PilcValueError, r"^Np must be an integer >= 1 and <= 1000000, got 0"),
    (dict(Np=-1), PilcValueError, r"^Np must be an integer >= 1"),
    (dict(Np=100.5), PilcTypeError, r"^Np must be an integer"),
    (dict(pole_radius=0.0), PilcValueError, r"pole_radius must satisfy 1e-06 <= pole_radius < 1, got 0 "),
    (dict(pole_radius=1.0), PilcValueError, r"pole_radius must satisfy 1e-06 <= pole_radius < 1, got 1 "),
    (dict(pole_radius=1.5), PilcValueError, r"pole_radius must satisfy 1e-06 <= pole_radius < 1, got 1\.5 "),
    (dict(pole_radius=-0.4), PilcValueError, r"pole_radius must satisfy"),
    (dict(pole_radius=float("nan")), PilcValueError, r"pole_radius must be finite"),
    # The double integrator of D puts eigenvalues at 1: alpha must exceed 1 (Sec. 4 step 2).
    (dict(alpha=1.0), PilcValueError, r"^alpha must exceed the spectral radius of the augmented A"),
    (dict(alpha=0.5), PilcValueError, r"^alpha must exceed the spectral radius"),
    (dict(alpha=float("inf")), PilcValueError, r"^alpha must be finite"),
    (dict(state_weight=[[1, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), PilcValueError,
     r"^state_weight must be symmetric;"),
    (dict(state_weight=np.diag([1.0, 1.0, -1.0, 1.0])), PilcValueError,
     r"^state_weight must be symmetric positive semidefinite"),
    (dict(state_weight=np.eye(3)), PilcValueError, r"^state_weight must have shape \(4, 4\), got \(3, 3\)"),
    (dict(state_weight=np.full((4, 4), np.nan)), PilcValueError, r"^state_weight must be finite"),
    (dict(Q=-1.0), PilcValueError, r"^Q must be symmetric positive semidefinite"),
    (dict(Q=np.eye(4)), PilcValueError, r"^Q must have shape \(1, 1\), got \(4, 4\)"),
    (dict(Q=float("nan")), PilcValueError, r"^Q must be finite"),
    (dict(Q=1.0, state_weight=np.eye(4)), PilcValueError, r"^give Q \(the error weight\) or state_weight"),
    (dict(weights="normalized"), PilcValueError, r"^weights must be one of \['absolute', 'normalised'\]"),
    (dict(weights="normalised"), PilcValueError, r"^weights='normalised' needs reference="),
    (dict(R=0.0), PilcValueError, r"^R must be symmetric positive definite"),
    (dict(R=-1.0), PilcValueError, r"^R must be symmetric positive definite"),
    (dict(R=np.eye(2)), PilcValueError, r"^R must have shape \(1, 1\)"),
    (dict(previous_trial="projection"), PilcValueError, r"^previous_trial must be one of \('stored', 'projected'\)"),
    (dict(previous_trial=None), PilcValueError, r"^previous_trial must be one of"),
]


@pytest.mark.parametrize("changes, error, pattern", SISO_CASES, ids=[repr(c[0])[:40] for c in SISO_CASES])
def test_constructor_rejects_before_design(no_design_work, changes, error, pattern):
    """Bad a, N, Np, lambda, alpha, Q, R, previous_trial: named error, no design computed."""
    law = None
    with pytest.raises(error, match=pattern) as info:
        law = PredictiveILC(GM, InternalModel.ramp(), **_kwargs(**changes))
    assert isinstance(info.value, PilcError)
    builtin = ValueError if issubclass(error, PilcValueError) else TypeError
    assert isinstance(info.value, builtin)
    assert law is None


def test_alpha_must_exceed_spectral_radius_of_augmented_A():
    """alpha just above rho(A) is accepted; alpha = rho(A) = 1 is not (Sec. 4 step 2)."""
    law = PredictiveILC(GM, InternalModel.constant(), **_kwargs(alpha=1.01))
    assert law.alpha == pytest.approx(1.01)
    with pytest.raises(PilcValueError, match=r"alpha must exceed the spectral radius of the augmented A \(1"):
        PredictiveILC(GM, InternalModel.constant(), **_kwargs(alpha=1.0))
    # An unstable plant pole (1.2) raises rho(A) above 1: alpha = 1.1 is then too small.
    unstable = (np.array([[1.2]]), np.array([[1.0]]), np.array([[1.0]]), 1.0)
    with pytest.raises(PilcValueError, match=r"spectral radius of the augmented A \(1\.2\)"):
        PredictiveILC(unstable, InternalModel.constant(), a=0.3, N=4, Np=40, pole_radius=0.5, alpha=1.1)


def test_default_alpha_is_checked_too():
    """With pole_radius and no alpha the default 1.1 max(1, rho) is used and is valid."""
    law = PredictiveILC(GM, InternalModel.ramp(), a=0.35, N=10, Np=100, pole_radius=0.4)
    rho = np.max(np.abs(np.linalg.eigvals(law.augmented.A)))
    assert law.alpha == pytest.approx(1.1 * max(1.0, rho))
    assert law.alpha > rho


MIMO_CASES = [
    (dict(a=[0.3, 0.4, 0.5]), PilcValueError, r"^a must be a number or a sequence of 2 \(one per input\), got 3"),
    (dict(a=[0.3]), PilcValueError, r"^a must be a number or a sequence of 2 \(one per input\), got 1"),
    (dict(N=[6, 6, 6]), PilcValueError, r"^N must be a number or a sequence of 2 \(one per input\), got 3"),
    (dict(N=[6]), PilcValueError, r"^N must be a number or a sequence of 2"),
    (dict(a=[0.3, 1.2]), PilcValueError, r"^a \(Laguerre scaling factor\) must satisfy 0 <= a < 1, got 1\.2"),
    (dict(N=[6, 0]), PilcValueError, r"^N must be an integer >= 1 and <= 500, got 0"),
    (dict(R=[[1.0, 0.5], [0.0, 1.0]]), PilcValueError, r"^R must be symmetric;"),
    (dict(R=[[1.0, 2.0], [2.0, 1.0]]), PilcValueError, r"^R must be symmetric positive definite"),
    (dict(R=np.zeros((2, 2))), PilcValueError, r"^R must be symmetric positive definite"),
    (dict(R=np.eye(3)), PilcValueError, r"^R must have shape \(2, 2\)"),
    (dict(Q=np.eye(4)), PilcValueError, r"^Q must have shape \(2, 2\)"),
    (dict(state_weight=np.eye(2)), PilcValueError, r"^state_weight must have shape \(4, 4\)"),
]


@pytest.mark.parametrize("changes, error, pattern", MIMO_CASES, ids=[repr(c[0])[:40] for c in MIMO_CASES])
def test_mimo_constructor_rejects_before_design(no_design_work, changes, error, pattern):
    """Per-input a_j / N_j (eq. 24) of the wrong length, bad MIMO R: named error, no design."""
    kwargs = dict(GOOD2)
    kwargs.update(changes)
    with pytest.raises(error, match=pattern):
        PredictiveILC(MIMO, InternalModel.constant(), **kwargs)


def test_per_input_sequences_of_right_length_are_accepted():
    """The counterpart of the length check: one a_j and N_j per input works."""
    law = PredictiveILC(MIMO, InternalModel.constant(), a=[0.3, 0.5], N=[6, 4], Np=60, pole_radius=0.5, alpha=1.1)
    assert [b.N for b in law.bases] == [6, 4]
    assert law.K_mpc.shape == (2, 2 + 2)


# --------------------------------------------------------------------------
# Models: discrete, strictly proper, consistent dimensions (eq. 2)
# --------------------------------------------------------------------------
MODEL_CASES = [
    (control.tf([1.2], [18.0, 9.0, 1.0]), PilcValueError, r"^model is continuous-time \(dt=0\)"),
    (control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), PilcValueError, r"^model is continuous-time"),
    (control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 0), PilcValueError, r"^model is continuous-time"),
    (control.ss([[0.5]], [[1.0]], [[1.0]], [[0.3]], 0.1), PilcValueError, r"^model must be strictly proper \(D = 0\)"),
    (control.tf([1.0, 0.0], [1.0, -0.5], 0.1), PilcValueError, r"^model must be strictly proper"),
    ((np.eye(2) * 0.5, np.ones((3, 1)), np.ones((1, 2))), PilcValueError, r"^model\.B must have shape \(2, any\), got \(3, 1\)"),
    ((np.eye(2) * 0.5, np.ones((2, 1)), np.ones((1, 3))), PilcValueError, r"^model\.C must have shape \(any, 2\), got \(1, 3\)"),
    ((np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 2))), PilcValueError, r"^model\.A must be square"),
    ((np.eye(2) * 0.5, np.ones((2, 1)), np.ones((1, 2)), -0.1), PilcValueError, r"dt must be a positive sampling interval"),
    ((np.eye(2) * 0.5, np.ones((2, 1))), PilcTypeError, r"^model as a tuple must be \(A, B, C\) or \(A, B, C, dt\), got 2"),
    ("not a model", PilcTypeError, r"^model must be a discrete control\.StateSpace"),
]


@pytest.mark.parametrize("model, error, pattern", MODEL_CASES, ids=[str(i) for i in range(len(MODEL_CASES))])
def test_model_rejected(no_design_work, model, error, pattern):
    """Continuous-time, non-strictly-proper or inconsistent models are refused (eq. 2)."""
    with pytest.raises(error, match=pattern):
        PredictiveILC(model, InternalModel.constant(), a=0.3, N=4, Np=40, pole_radius=0.5, alpha=1.1)


def test_plant_rejected_by_simulate_trials():
    """The simulator names the plant when its model is continuous-time or improper."""
    law = PredictiveILC(GM, InternalModel.ramp(), **GOOD)
    with pytest.raises(PilcValueError, match=r"^plant is continuous-time"):
        pilc.simulate_trials(control.tf([0.8], [15.0, 8.0, 1.0]), law, np.ones(20), 1)
    with pytest.raises(PilcValueError, match=r"^plant must be strictly proper"):
        pilc.simulate_trials(control.ss([[0.5]], [[1.0]], [[1.0]], [[1.0]], DT), law, np.ones(20), 1)


def test_zoh_rejects_nonpositive_dt_and_discrete_input():
    """pilc.zoh needs a positive interval and a continuous system."""
    with pytest.raises(PilcValueError, match=r"^dt must be positive"):
        pilc.zoh(control.tf([1.0], [1.0, 1.0]), 0.0)
    with pytest.raises(PilcValueError, match=r"continuous-time"):
        pilc.zoh(control.tf([1.0], [1.0, -0.5], 0.1), 0.1)


# --------------------------------------------------------------------------
# InternalModel (eq. 1)
# --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "frequencies",
    [[0.0], [np.pi], [-0.5], [4.0], [(0.0, 2)], [0.3, np.pi], [(-0.5, 1)]],
    ids=["zero", "pi", "negative", "above-pi", "zero-pair", "second-pi", "negative-pair"],
)
def test_internal_model_rejects_frequency_outside_open_interval(frequencies):
    """Harmonics of (1) must satisfy 0 < omega < pi; 0 goes through integrators."""
    im = None
    with pytest.raises(PilcValueError, match=r"^frequencies must each lie strictly between 0 and pi rad/sample"):
        im = InternalModel(integrators=1, frequencies=frequencies)
    assert im is None


def test_internal_model_rejects_empty_polynomial():
    """D(z) = 1 embeds nothing: integrators=0 with no frequency is refused."""
    with pytest.raises(PilcValueError, match=r"integrators >= 1 or at least one frequency"):
        InternalModel(integrators=0, frequencies=())


@pytest.mark.parametrize(
    "kwargs, error, pattern",
    [
        (dict(integrators=-1), PilcValueError, r"^integrators must be an integer >= 0 and <= 1000, got -1"),
        (dict(integrators=1.5), PilcTypeError, r"^integrators must be an integer"),
        (dict(frequencies=0.3), PilcTypeError, r"^frequencies must be a sequence"),
        (dict(frequencies=[(0.3, 0)]), PilcValueError, r"^frequencies multiplicity must be an integer >= 1"),
        (dict(frequencies=[(0.3, 1, 2)]), PilcTypeError, r"^frequencies: a frequency with multiplicity must be \(omega, n\)"),
        (dict(frequencies=[float("nan")]), PilcValueError, r"^frequencies entry must be finite"),
    ],
)
def test_internal_model_rejects_bad_arguments(kwargs, error, pattern):
    """Integrator count and frequency multiplicities of (1) are validated."""
    with pytest.raises(error, match=pattern):
        InternalModel(**kwargs)


def test_internal_model_valid_counterparts():
    """Frequencies just inside (0, pi) are accepted and give the factor of (1)."""
    im = InternalModel(integrators=0, frequencies=[0.5])
    np.testing.assert_allclose(im.coefficients, [1.0, -2.0 * np.cos(0.5), 1.0], rtol=0, atol=1e-15)
    assert InternalModel(integrators=0, frequencies=[np.pi - 1e-6]).degree == 2


def test_constructor_rejects_non_internal_model():
    """internal_model must be an InternalModel, not raw coefficients."""
    with pytest.raises(PilcTypeError, match=r"^internal_model must be a pilc\.InternalModel, got list"):
        PredictiveILC(GM, [1.0, -1.0], **GOOD)


# --------------------------------------------------------------------------
# "Nothing half-built" for the constructor
# --------------------------------------------------------------------------
def test_failed_constructions_leave_no_trace():
    """Failed constructors leave no object and do not alter the shared inputs or later designs."""
    reference_law = PredictiveILC(GM, InternalModel.ramp(), **GOOD)
    im = InternalModel.ramp()
    coefficients = im.coefficients
    A_before, B_before, C_before = GM.A.copy(), GM.B.copy(), GM.C.copy()
    Q = np.eye(4)
    Q_before = Q.copy()
    for changes in (dict(a=1.0), dict(Np=0), dict(alpha=1.0), dict(R=0.0), dict(state_weight=-Q),
                    dict(pole_radius=1.0)):
        law = None
        with pytest.raises(PilcValueError):
            law = PredictiveILC(GM, im, **_kwargs(state_weight=changes.pop("state_weight", Q), **changes))
        assert law is None
    np.testing.assert_array_equal(im.coefficients, coefficients)
    np.testing.assert_array_equal(GM.A, A_before)
    np.testing.assert_array_equal(GM.B, B_before)
    np.testing.assert_array_equal(GM.C, C_before)
    np.testing.assert_array_equal(Q, Q_before)
    again = PredictiveILC(GM, im, **GOOD)
    np.testing.assert_array_equal(again.K_mpc, reference_law.K_mpc)
    np.testing.assert_array_equal(again.K_ob, reference_law.K_ob)


# --------------------------------------------------------------------------
# simulate_trials
# --------------------------------------------------------------------------
class SpyLaw(pilc.laws.ILCLaw):
    """An open-loop law that records every call, to prove nothing ran."""

    def __init__(self, n_inputs=1, n_outputs=1):
        super().__init__(n_inputs, n_outputs)
        self.calls = []

    def reset(self):
        self.calls.append("reset")
        super().reset()

    def _reset(self):
        pass

    def _start_trial(self):
        self.calls.append("start")

    def _step(self, p, y, r):
        self.calls.append("step")
        return np.zeros(self.n_inputs)

    def _end_trial(self, n_samples):
        self.calls.append("end")


class SpyPlant(pilc.LinearPlant):
    """A linear plant that records every call."""

    def __init__(self, model):
        super().__init__(model)
        self.calls = []

    def reset(self):
        self.calls.append("reset")
        super().reset()

    def output(self):
        self.calls.append("output")
        return super().output()

    def advance(self, u):
        self.calls.append("advance")
        super().advance(u)


T_SIM = 30

SIM_CASES = [
    (dict(reference=np.ones((T_SIM, 2))), PilcValueError, r"^reference must have 1 channel\(s\), got 2"),
    (dict(reference=np.r_[np.ones(T_SIM - 1), np.nan]), PilcValueError, r"^reference must be finite"),
    (dict(reference=np.r_[np.inf, np.ones(T_SIM - 1)]), PilcValueError, r"^reference must be finite"),
    (dict(reference=np.r_[np.ones(5), -np.inf, np.ones(5)]), PilcValueError, r"^reference must be finite"),
    (dict(reference=np.ones((2, T_SIM, 1))), PilcValueError, r"^reference must be shaped"),
    (dict(reference=np.ones(0)), PilcValueError, r"^reference must have at least one sample"),
    (dict(n_trials=0), PilcValueError, r"^n_trials must be an integer >= 1, got 0"),
    (dict(n_trials=-2), PilcValueError, r"^n_trials must be an integer >= 1"),
    (dict(n_trials=2.0), PilcTypeError, r"^n_trials must be an integer"),
    (dict(input_disturbance=np.ones(T_SIM - 1)), PilcValueError, r"^input_disturbance must have 30 samples, got 29"),
    (dict(output_disturbance=np.ones(T_SIM + 1)), PilcValueError, r"^output_disturbance must have 30 samples, got 31"),
    (dict(input_disturbance=np.ones((T_SIM, 2))), PilcValueError, r"^input_disturbance must have 1 channel\(s\), got 2"),
    (dict(output_disturbance=np.ones((3, T_SIM, 1))), PilcValueError, r"^output_disturbance given per trial must have 2 trials, got 3"),
    (dict(input_disturbance=np.ones((2, T_SIM - 1, 1))), PilcValueError, r"^input_disturbance must have 30 samples"),
    (dict(input_disturbance=np.r_[np.ones(T_SIM - 1), np.nan]), PilcValueError, r"^input_disturbance must be finite"),
    (dict(noise_std=-0.1), PilcValueError, r"^noise_std must be a non-negative scalar"),
    (dict(noise_std=[0.1, 0.1]), PilcValueError, r"^noise_std must be a non-negative scalar or 1 values"),
    (dict(noise_std=np.nan), PilcValueError, r"^noise_std must be"),
]


@pytest.mark.parametrize("changes, error, pattern", SIM_CASES, ids=[str(i) for i in range(len(SIM_CASES))])
def test_simulate_trials_rejects_before_running(changes, error, pattern):
    """Bad reference / n_trials / disturbances / noise: named error, law and plant untouched."""
    law = SpyLaw()
    plant = SpyPlant(GP)
    args = dict(reference=np.ones(T_SIM), n_trials=2)
    args.update(changes)
    reference, n_trials = args.pop("reference"), args.pop("n_trials")
    with pytest.raises(error, match=pattern):
        pilc.simulate_trials(plant, law, reference, n_trials, **args)
    assert law.calls == []
    assert plant.calls == []
    assert law.trials_completed == 0


def test_simulate_trials_rejects_law_plant_mismatch():
    """A 2x2 law on a SISO plant is refused before the run."""
    law = SpyLaw(2, 2)
    with pytest.raises(PilcValueError, match=r"^law is for 2 input\(s\) / 2 output\(s\) but the plant has 1 / 1"):
        pilc.simulate_trials(GP, law, np.ones(T_SIM), 1)
    assert law.calls == []


def test_simulate_trials_rejects_bad_reference_for_a_learnt_law():
    """A learnt PredictiveILC keeps its learning when simulate_trials refuses a NaN reference."""
    law = PredictiveILC(GM, InternalModel.ramp(), **GOOD)
    r = 0.01 * np.arange(60)
    pilc.simulate_trials(GP, law, r, 2)
    feedforward = law.previous_coefficients
    bad = r.copy()
    bad[10] = np.nan
    with pytest.raises(PilcValueError, match=r"^reference must be finite"):
        pilc.simulate_trials(GP, law, bad, 2, reset=False)
    assert law.trials_completed == 2
    np.testing.assert_array_equal(law.previous_coefficients, feedforward)


# --------------------------------------------------------------------------
# law.step
# --------------------------------------------------------------------------
def _measurements(T=40):
    """A deterministic measured output and reference for hand-driven trials."""
    rng = np.random.default_rng(1234)
    return 0.01 * np.arange(T) + 0.01 * rng.standard_normal(T), 0.01 * np.arange(T)


@pytest.mark.parametrize(
    "bad, pattern",
    [
        (np.nan, r"^y \(measured output\) must be finite \(no NaN or inf\)"),
        (np.inf, r"^y \(measured output\) must be finite"),
        (-np.inf, r"^y \(measured output\) must be finite"),
        ([0.1, 0.2], r"^y \(measured output\) must have 1 channel\(s\), got 2"),
        (np.zeros(0), r"^y \(measured output\) must have 1 channel\(s\), got 0"),
    ],
    ids=["nan", "inf", "-inf", "two-channels", "empty"],
)
def test_step_rejects_bad_measurement_and_law_stays_usable(bad, pattern):
    """A rejected sample of (25)/(22) changes nothing: the trial continues as if it never came."""
    y, r = _measurements()
    clean = PredictiveILC(GM, InternalModel.ramp(), **GOOD)
    faulty = PredictiveILC(GM, InternalModel.ramp(), **GOOD)
    for law in (clean, faulty):
        law.start_trial()
    u_clean, u_faulty = [], []
    for p in range(y.size):
        u_clean.append(clean.step(y[p], r[p]))
        if p == 7:
            with pytest.raises(PilcValueError, match=pattern):
                faulty.step(bad, r[p])
        u_faulty.append(faulty.step(y[p], r[p]))
    clean.end_trial()
    faulty.end_trial()
    np.testing.assert_array_equal(np.array(u_faulty), np.array(u_clean))
    assert faulty.trial_length == clean.trial_length == y.size
    # The learnt feedforward (eq. 20) is identical too: the next trial matches bit for bit.
    np.testing.assert_array_equal(faulty.previous_coefficients, clean.previous_coefficients)
    for law in (clean, faulty):
        law.start_trial()
    for p in range(y.size):
        np.testing.assert_array_equal(faulty.step(y[p], r[p]), clean.step(y[p], r[p]))


def test_step_rejects_bad_reference_sample():
    """The reference sample is validated like the measurement."""
    law = PredictiveILC(GM, InternalModel.ramp(), **GOOD)
    law.start_trial()
    with pytest.raises(PilcValueError, match=r"^r \(reference\) must be finite"):
        law.step(0.0, np.nan)
    with pytest.raises(PilcValueError, match=r"^r \(reference\) must have 1 channel\(s\), got 3"):
        law.step(0.0, [0.0, 0.0, 0.0])
    # Nothing was consumed: end_trial still sees an empty trial.
    with pytest.raises(PilcUsageError, match=r"end_trial\(\) called before any step\(\)"):
        law.end_trial()


def test_mimo_step_rejects_wrong_size_y():
    """A 2-output law wants two measured channels."""
    law = PredictiveILC(MIMO, InternalModel.constant(), **GOOD2)
    law.start_trial()
    with pytest.raises(PilcValueError, match=r"^y \(measured output\) must have 2 channel\(s\), got 1"):
        law.step([0.1], [0.0, 0.0])
    with pytest.raises(PilcValueError, match=r"^y \(measured output\) must be finite"):
        law.step([0.1, np.nan], [0.0, 0.0])
    u = law.step([0.1, 0.2], [0.0, 0.0])
    assert u.shape == (2,)
    assert np.all(np.isfinite(u))


# --------------------------------------------------------------------------
# Malformed values (wrong type altogether) must also surface as PilcError
# --------------------------------------------------------------------------
def _law_with(**changes):
    return lambda: PredictiveILC(GM, InternalModel.ramp(), **_kwargs(**changes))


MALFORMED_LAW_CASES = [
    ("a=str", _law_with(a="abc"), r"\ba\b"),
    ("R=str", _law_with(R="abc"), r"^R\b"),
    ("Q=str", _law_with(Q="abc"), r"^Q\b"),
    ("frequencies=None", lambda: InternalModel(integrators=1, frequencies=None), r"frequencies"),
]


@pytest.mark.parametrize("build, pattern", [c[1:] for c in MALFORMED_LAW_CASES], ids=[c[0] for c in MALFORMED_LAW_CASES])
def test_malformed_constructor_arguments_raise_pilc_error(build, pattern):
    """A value of the wrong kind is a PilcError naming the parameter, not a bare TypeError/ValueError."""
    with pytest.raises(PilcError, match=pattern):
        build()


def test_zero_dimensional_array_a_is_a_scalar():
    """np.array(0.35) is a scalar a: accepted like 0.35, or refused as a PilcError (not a bare TypeError)."""
    try:
        law = PredictiveILC(GM, InternalModel.ramp(), **_kwargs(a=np.array(0.35)))
    except PilcError:
        return
    np.testing.assert_array_equal(law.K_mpc, PredictiveILC(GM, InternalModel.ramp(), **GOOD).K_mpc)


MALFORMED_SIM_CASES = [
    ("ragged-disturbance", dict(input_disturbance=[[1.0, 2.0], [3.0]]), r"input_disturbance"),
    ("string-disturbance", dict(output_disturbance="abc"), r"output_disturbance"),
    ("string-noise", dict(noise_std="abc"), r"noise_std"),
]


@pytest.mark.parametrize("changes, pattern", [c[1:] for c in MALFORMED_SIM_CASES], ids=[c[0] for c in MALFORMED_SIM_CASES])
def test_malformed_simulate_arguments_raise_pilc_error(changes, pattern):
    """simulate_trials wraps conversion failures of its signals in a PilcError naming them."""
    law = SpyLaw()
    with pytest.raises(PilcError, match=pattern):
        pilc.simulate_trials(GP, law, np.ones(T_SIM), 1, **changes)
    assert law.calls == []


def test_simulate_rejects_non_law_controller():
    """A law that is not an ILCLaw is a PilcTypeError naming the law parameter."""
    with pytest.raises(PilcTypeError, match=r"^law must be"):
        pilc.simulate_trials(GP, object(), np.ones(T_SIM), 1)


@pytest.mark.parametrize("bad", ["abc", object()], ids=["string", "object"])
def test_step_rejects_non_numeric_measurement(bad):
    """law.step with a non-numeric y is a PilcError naming y; the trial is not advanced."""
    law = PredictiveILC(GM, InternalModel.ramp(), **GOOD)
    law.start_trial()
    with pytest.raises(PilcError, match=r"^y \(measured output\)"):
        law.step(bad, 0.0)
    with pytest.raises(PilcUsageError, match=r"before any step"):
        law.end_trial()
