"""Property-based checks of the public constructors and simulate_trials (hypothesis, derandomised).

For random values of every argument (numbers of any size and sign, NaN and
infinities, strings, None, complex numbers, lists and arrays of random shape
and dtype), each call either raises a :class:`pilc.PilcError` whose message
names the argument that was randomised, or returns a result whose numbers
are all finite. A :class:`pilc.errors.DivergenceError` from a run is also allowed
(an unstable closed loop is a result, and it says where it diverged).
"""

import re
import warnings

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import pilc
from pilc import PilcError
from pilc.errors import DivergenceError

DT = 0.25
GM = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), DT)
REFERENCE = np.sin(np.linspace(0.0, 2.0 * np.pi, 30))

SETTINGS = settings(max_examples=120, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])

SPECIAL_NUMBERS = [0, 1, -1, 2, 0.5, -0.5, 1e-300, 1e300, -1e300, 2**70, -(2**70), np.nan, np.inf, -np.inf, 1e-13]
scalars = st.one_of(
    st.sampled_from(SPECIAL_NUMBERS),
    st.integers(min_value=-10, max_value=40),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.complex_numbers(max_magnitude=10.0),
    st.text(max_size=4),
    st.none(),
    st.booleans(),
)
arrays = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.int64, np.complex128, np.bool_, np.float32]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4),
)
values = st.one_of(scalars, arrays, st.lists(scalars, max_size=4))


def _finite(obj):
    """Whether a result's signals and E are finite, or an object's float arrays hold no NaN.

    Objects may hold infinities on purpose (an unlimited input bound is
    ``-inf``/``inf``), so only NaN counts against them.
    """
    if isinstance(obj, pilc.TrialResult):
        return all(np.all(np.isfinite(getattr(obj, name))) for name in ("outputs", "inputs", "E"))
    for item in vars(obj).values() if hasattr(obj, "__dict__") else ():
        if isinstance(item, np.ndarray) and item.dtype.kind in "fc" and np.any(np.isnan(item)):
            return False
    return True


def _check(call, name):
    """Run ``call``: a PilcError naming ``name``, a DivergenceError, or a finite result."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = call()
    except DivergenceError:
        return
    except PilcError as exc:
        assert re.search(r"(?<![A-Za-z0-9_])" + re.escape(name), str(exc)), (name, str(exc))
        return
    assert _finite(result), f"{name}: accepted and returned non-finite numbers"


PREDICTIVE = dict(a=0.35, N=4, Np=30, pole_radius=0.6, alpha=1.1, R=1.0, Q=1.0)


@SETTINGS
@given(name=st.sampled_from(sorted(PREDICTIVE)), value=values)
def test_predictive_constructor(name, value):
    _check(lambda: pilc.PredictiveILC(GM, pilc.InternalModel.constant(), **{**PREDICTIVE, name: value}), name)


@SETTINGS
@given(name=st.sampled_from(["gain", "lead"]), value=values)
def test_phase_lead_constructor(name, value):
    _check(lambda: pilc.PhaseLeadILC(**{"gain": 0.5, "lead": 1, name: value}), name)


@SETTINGS
@given(name=st.sampled_from(["Q", "R", "input_weight"]), value=values)
def test_norm_optimal_constructor(name, value):
    _check(lambda: pilc.NormOptimalILC(GM, **{"Q": 1.0, "R": 1.0, name: value}), name)


@SETTINGS
@given(name=st.sampled_from(["integrators", "frequencies"]), value=values)
def test_internal_model(name, value):
    _check(lambda: pilc.InternalModel(**{"integrators": 1, "frequencies": (), name: value}), name)


@SETTINGS
@given(name=st.sampled_from(["gain_error", "delay", "quantisation"]), value=values)
def test_perturbed_plant(name, value):
    _check(lambda: pilc.PerturbedPlant(GM, **{name: value}), name)


@SETTINGS
@given(value=values)
def test_zoh_sampling_interval(value):
    _check(lambda: pilc.zoh(control.tf([1.0], [1.0, 1.0]), value), "dt")


@SETTINGS
@given(name=st.sampled_from(["a", "N"]), value=values)
def test_laguerre_basis(name, value):
    _check(lambda: pilc.design.LaguerreBasis(**{"a": 0.5, "N": 4, name: value}), name)


SIMULATE = dict(n_trials=2, noise_std=0.01, seed=0, divergence_limit=1e6, input_disturbance=None,
                output_disturbance=None)


@SETTINGS
@given(name=st.sampled_from(sorted(SIMULATE) + ["reference"]), value=values)
def test_simulate_trials(name, value):
    options = {**SIMULATE, "reference": REFERENCE, name: value}
    _check(lambda: pilc.simulate_trials(GM, pilc.PhaseLeadILC(0.5), **options), name)


@SETTINGS
@given(reference=hnp.arrays(np.float64, st.tuples(st.integers(1, 40), st.just(1)),
                            elements=st.floats(-1e200, 1e200, allow_nan=False)))
def test_simulate_trials_any_finite_reference(reference):
    """Any finite reference: a finite result, a divergence, or a named refusal (too large for float64)."""
    _check(lambda: pilc.simulate_trials(GM, pilc.PhaseLeadILC(0.5), reference, 3), "reference")


@pytest.mark.parametrize("engine", ["auto", "steps"])
def test_property_checker_rejects_what_it_should(engine):
    """Guard for the checker itself: a PilcError not naming the parameter, or a non-finite result, fails it."""
    with pytest.raises(AssertionError):
        _check(lambda: (_ for _ in ()).throw(pilc.errors.PilcValueError("something else is wrong")), "gain")
    bad = pilc.simulate_trials(GM, pilc.PhaseLeadILC(0.5), REFERENCE, 1, engine=engine)
    bad.outputs[0, 0, 0] = np.nan
    with pytest.raises(AssertionError):
        _check(lambda: bad, "reference")
