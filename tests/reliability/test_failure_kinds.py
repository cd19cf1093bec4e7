"""Every kind of bad input issue 11 lists: a PilcError subclass that names the parameter, before any work.

One test function per kind, each parametrised with at least two cases. Each
case asserts the exception class and a regular expression that names the
parameter (and, where it matters, what is allowed).
"""

import warnings

import control
import numpy as np
import pytest

import pilc
from pilc import InternalModel, NormOptimalILC, PhaseLeadILC, PredictiveILC
from pilc.errors import DivergenceError, PilcFileError, PilcTypeError, PilcValueError
from pilc.design.gains import lqr_equivalent_gain
from pilc.laws.norm_optimal import riccati_norm_optimal_step
from pilc.lti.models import zoh
from pilc.studies import chemical

DT = 0.25
TF = control.tf([1.2], [18.0, 9.0, 1.0])  # G_m of Sec. 5
GM = zoh(TF, DT)
REFERENCE = np.sin(np.linspace(0.0, 2.0 * np.pi, 40))


def predictive(**changes):
    parameters = dict(a=0.35, N=6, Np=60, pole_radius=0.4, alpha=1.1)
    parameters.update(changes)
    return PredictiveILC(GM, InternalModel.constant(), **parameters)


def simulate(**changes):
    options = dict(plant=GM, law=PhaseLeadILC(0.5), reference=REFERENCE, n_trials=2)
    options.update(changes)
    return pilc.simulate_trials(**options)


def _raises(build, error, pattern):
    with pytest.raises(error, match=pattern):
        build()


RAW_ERRORS_BEFORE = [
    (lambda: zoh(TF, "0.1"), PilcTypeError, r"^dt must be a real number, got '0\.1'"),
    (lambda: zoh(TF, None), PilcTypeError, r"^dt must be a real number, got None"),
    (lambda: zoh("G", 0.1), PilcTypeError, r"^system must be a continuous control\.TransferFunction"),
    (lambda: PhaseLeadILC(gain="abc"), PilcTypeError, r"^gain must be a positive number.*got 'abc'"),
    (lambda: PhaseLeadILC(GM), PilcTypeError, r"^gain must be .* got a model; the design model goes in model="),
    (lambda: simulate(seed="abc"), PilcTypeError, r"^seed must be None, an integer >= 0"),
    (lambda: simulate(seed=1.5), PilcTypeError, r"^seed must be None, an integer >= 0.*got 1\.5"),
    (lambda: simulate(seed=-1), PilcValueError, r"^seed must be .*got -1"),
    (lambda: simulate(divergence_limit="x"), PilcTypeError, r"^divergence_limit must be a positive number, or None"),
    (lambda: riccati_norm_optimal_step(GM, np.zeros((10, 1)), np.zeros((9, 1)), 1.0, 1.0), PilcValueError,
     r"^e must be shaped \(10, 1\) to match u, got \(9, 1\)"),
    (lambda: riccati_norm_optimal_step(GM, "u", np.zeros((10, 1)), 1.0, 1.0), PilcTypeError, r"^u must be a real"),
    (lambda: lqr_equivalent_gain(np.eye(2) * 0.9, np.ones((3, 1)), 1.0, 1.0), PilcValueError,
     r"^B \(with A 2 x 2\) must have shape \(2, any\), got \(3, 1\)"),
    (lambda: lqr_equivalent_gain(np.eye(1) * 0.9, np.ones((1, 1)), 1.0, -1.0), PilcValueError,
     r"^R must be symmetric positive definite"),
    (lambda: lqr_equivalent_gain(np.eye(1) * 0.9, np.ones((1, 1)), np.nan, 1.0), PilcValueError,
     r"^Q must be finite"),
    (lambda: pilc.load(3), PilcTypeError, r"^path must be a str or os\.PathLike"),
    (lambda: pilc.signals.generators.piecewise_linear(0.1, 1.0, None), PilcTypeError, r"^knots must be \(time, value\) pairs"),
    (lambda: pilc.design.KalmanObserver(process_noise="abc"), PilcTypeError, r"^process_noise must be a number"),
    (lambda: pilc.laws.Watchdog("x"), PilcTypeError, r"^error_limit must be a real number"),
]


@pytest.mark.parametrize("build, error, pattern", RAW_ERRORS_BEFORE)
def test_raw_errors_are_now_named_pilc_errors(build, error, pattern):
    """Kind 1: what used to end in a float()/numpy/scipy exception names the parameter."""
    _raises(build, error, pattern)


MISLEADING_BEFORE = [
    (lambda: zoh(TF, float("nan")), PilcValueError, r"^dt must be finite, got nan"),
    (lambda: zoh(TF, 1e300), PilcValueError, r"^dt=1e\+300 is too long for this system"),
    (lambda: simulate(divergence_limit=0), PilcValueError, r"^divergence_limit must be a positive number.*got 0"),
    (lambda: simulate(divergence_limit=-1), PilcValueError, r"^divergence_limit must be a positive number.*got -1"),
    (lambda: InternalModel.from_reference([1.0]), PilcValueError,
     r"^reference must have at least 4 samples to find its period"),
    (lambda: InternalModel.from_reference(REFERENCE, period=1e300), PilcValueError,
     r"^period must be at most the reference's 40 samples"),
    (lambda: InternalModel.periodic(10, 6), PilcValueError, r"^harmonics \(below the Nyquist frequency"),
]


@pytest.mark.parametrize("build, error, pattern", MISLEADING_BEFORE)
def test_misleading_messages_now_name_the_cause(build, error, pattern):
    """Kind 2: the message blames the parameter actually at fault."""
    _raises(build, error, pattern)


# The unscaled reference of the 'input' reading: the thresholds below were set for it
# (the default reading scales the reference by 3.034, so E by 9.2).
_READING = "input"


def _chemical_with_output_scale(scale, **weights):
    study = chemical.build(disturbance=_READING)
    model = study.model
    scaled = pilc.DiscreteModel(model.A, model.B, model.C * scale, model.dt)
    law = PredictiveILC(scaled, InternalModel(integrators=2), **{**chemical.DESIGN_PARAMETERS, **weights})
    return pilc.simulate_trials(scaled, law, study.reference * scale, 3).E / scale**2


@pytest.mark.parametrize("scale", [1e-5, 1e5])
def test_badly_scaled_but_valid_models_design_with_normalised_weights(scale):
    """Kind 2: C scaled by 1e+-5 is no longer "not stabilisable"; with normalised weights E scales exactly."""
    weights = dict(weights="normalised", reference=chemical.reference(disturbance=_READING))
    E_unscaled = _chemical_with_output_scale(1.0, **weights)
    np.testing.assert_allclose(_chemical_with_output_scale(scale, **weights), E_unscaled, rtol=1e-3)


def test_badly_scaled_model_with_absolute_weights_still_designs():
    """Kind 2: C x 1e-5 with Q = R = 1 (absolute) designs, as the Riccati equation has a solution."""
    E = _chemical_with_output_scale(1e-5)
    assert np.all(np.isfinite(E)) and E[-1] < 0.01


@pytest.mark.parametrize("scale, pattern", [
    (1e-200, r"normalised weights \(1/gain\^2\) would leave float64's range; express the outputs \(C\)"),
    (1e200, r"normalised weights \(1/gain\^2\) would leave float64's range; express the outputs \(C\)"),
])
def test_models_beyond_float64_range_say_so(scale, pattern):
    """Kind 2: C x 1e+-200 cannot be designed in float64; the error says to change the units, not 'not stabilisable'."""
    with pytest.raises(PilcValueError, match=pattern):
        _chemical_with_output_scale(scale, weights="normalised", reference=chemical.reference(disturbance=_READING))


@pytest.mark.parametrize("R", [1e-13, 1e-13 * np.eye(1)])
def test_tiny_but_definite_weights_are_definite(R):
    """Kind 2: definiteness is relative to the matrix's own size (R = 1e-13 is positive definite)."""
    assert np.allclose(predictive(R=R).R, 1e-13)


SILENT_BEFORE = [
    (lambda: InternalModel(integrators=1030), PilcValueError, r"^integrators must be an integer >= 0 and <= 1000"),
    (lambda: InternalModel(integrators=300), PilcValueError, r"integrators=300.*coefficients up to 9\.38e\+88"),
    (lambda: simulate(reference=REFERENCE * 1e160), PilcValueError, r"^reference is too large for float64"),
    (lambda: simulate(divergence_limit=np.inf), PilcValueError, r"^divergence_limit must be a positive number.*inf"),
    (lambda: simulate(reference=REFERENCE * (1 + 1j)), PilcTypeError, r"^reference must be real, got complex"),
    (lambda: simulate(noise_std=[1j]), PilcTypeError, r"^noise_std must be real, got complex"),
    (lambda: predictive(R="1"), PilcTypeError, r"^R must be a number or a real matrix, got '1'"),
    (lambda: predictive(Np="100"), PilcTypeError, r"^Np must be an integer >= 1"),
    (lambda: pilc.PerturbedPlant(GM, gain_error="0.1"), PilcTypeError, r"^gain_error must be a number"),
    (lambda: simulate(label=3), PilcTypeError, r"^label must be a str"),
]


@pytest.mark.parametrize("build, error, pattern", SILENT_BEFORE)
def test_silently_accepted_inputs_are_refused(build, error, pattern):
    """Kind 3: what used to give garbage (inf coefficients, E = inf, lost imaginary parts, coercion) is refused."""
    _raises(build, error, pattern)


def _unstable_run(engine, **options):
    unstable = pilc.DiscreteModel(np.array([[1.5]]), np.array([[1.0]]), np.array([[1.0]]), DT)
    return pilc.simulate_trials(unstable, NormOptimalILC(GM), np.ones(3000), 2, engine=engine, **options)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the point of the run
@pytest.mark.parametrize("engine", ["auto", "steps"])
@pytest.mark.parametrize("limit, pattern", [(1e6, r"divergence limit 1e\+06"), (None, r"stopped being finite")])
def test_overflow_is_the_same_divergence_error_on_every_path(engine, limit, pattern):
    """Kind 3: non-finite outputs raise DivergenceError on the compiled and the step path, with or without a limit."""
    with pytest.raises(DivergenceError, match=pattern):
        _unstable_run(engine, divergence_limit=limit)
    flagged = _unstable_run(engine, divergence_limit=limit, on_divergence="flag")
    assert flagged.diverged is not None and np.all(np.isnan(flagged.E[-1:]))


def test_error_energy_overflow_counts_as_divergence():
    """Kind 3: a run whose samples are finite but whose E overflows is flagged, never returned as inf."""
    huge = REFERENCE * 1e140
    with pytest.raises(DivergenceError, match=r"error energy E of trial 2 overflowed"):
        simulate(reference=huge, divergence_limit=None, law=PhaseLeadILC(1e30))
    result = simulate(reference=huge, divergence_limit=None, law=PhaseLeadILC(1e30), on_divergence="flag")
    assert "overflowed" in result.diverged


def test_no_limit_is_documented_none():
    """divergence_limit=None is accepted (no limit) and gives the same E as a large limit on a stable loop."""
    np.testing.assert_allclose(simulate(divergence_limit=None).E, simulate(divergence_limit=1e12).E)


@pytest.mark.parametrize("n_samples, pattern", [
    (100_000, r"^NormOptimalILC\(method='lifted'\) at n_samples=100000 needs about 298 GiB .*method='riccati'"),
    (40_000, r"^NormOptimalILC\(method='lifted'\) at n_samples=40000 needs about 47\.7 GiB"),
])
def test_lifted_memory_is_refused_before_the_first_trial(n_samples, pattern, monkeypatch):
    """Kind 5: T^2 memory above the budget is an error before any trial runs (the kernel is never called)."""
    from pilc.engine import kernels

    monkeypatch.setattr(kernels, "closed_loop_trial", lambda *a: pytest.fail("a trial ran"))
    law = NormOptimalILC(GM, method="lifted")
    with pytest.raises(PilcValueError, match=pattern):
        pilc.simulate_trials(GM, law, np.ones(n_samples), 1, engine="compiled")


def test_lifted_memory_warns_below_the_budget():
    """Kind 5: between the warning and the refusal the estimate is a LiftedMemoryWarning naming the way out."""
    law = NormOptimalILC(GM, method="lifted")
    with pytest.warns(pilc.errors.LiftedMemoryWarning, match=r"n_samples=10000 needs about 2\.98 GiB.*method='riccati'"):
        law.trial_plan(10_000)


@pytest.mark.parametrize("build, pattern", [
    (lambda: pilc.lti.models.lifted_matrix(GM, 2**40), r"^the lifted matrix at n_samples=1099511627776 needs about"),
    (lambda: pilc.design.LaguerreBasis(0.5, 4).matrix(2**50), r"^the Laguerre functions over n_samples=\d+ needs about"),
])
def test_other_large_arrays_are_refused_before_allocation(build, pattern):
    """Kind 5: lifted matrices and Laguerre tables also estimate their size first."""
    _raises(build, PilcValueError, pattern)


@pytest.mark.parametrize("target, pattern", [("under_a_file", r"^path .* cannot be written: the folder"),
                                             ("missing_folder", r"^path .* cannot be written: the folder")])
def test_saving_into_a_bad_folder_is_a_named_file_error(tmp_path, target, pattern):
    """Files: a folder that is a file, or missing, is a PilcFileError (also an OSError) naming the path."""
    (tmp_path / "a_file").write_text("x")
    path = tmp_path / ("a_file" if target == "under_a_file" else "missing") / "run.npz"
    with pytest.raises(PilcFileError, match=pattern):
        simulate().save(path)


@pytest.mark.parametrize("content, pattern", [("not a zip", r"is not a result written by pilc"),
                                              (None, r"is not a result written by pilc")])
def test_loading_a_foreign_file_is_a_named_error(tmp_path, content, pattern):
    """Files: a .npz that pilc did not write is a PilcValueError, not a KeyError or a pickle complaint."""
    path = tmp_path / "foreign.npz"
    if content is None:
        np.savez(path, a=np.ones(3))
    else:
        path.write_text(content)
    with pytest.raises(PilcValueError, match=pattern):
        pilc.load(path)


def test_warnings_do_not_count_as_failures_of_valid_designs():
    """Guard: the valid counterparts of the cases above run without a pilc warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", pilc.errors.PilcWarning)
        predictive()
        simulate(seed=3, divergence_limit=None)


def test_cached_seed_streams_equal_default_rng():
    """The engine's cached generator states give exactly numpy.random.default_rng(seed)'s stream."""
    from pilc.engine.simulate import _generator

    for seed in (0, 7, 0, 7, 2**40):
        expected = np.random.default_rng(seed).standard_normal(50)
        np.testing.assert_array_equal(_generator(seed).standard_normal(50), expected)
