"""PerturbedPlant (robot-study mismatch) and the harmonic-selection helper (Remark 1)."""

import numpy as np
import pytest
import scipy.signal

import pilc
from pilc.design.internal_model import harmonic_energy_fraction, harmonics_for_energy
from pilc.constrained.bounds import LimitedActuator
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.plants import PerturbedPlant

A = np.array([[0.9, 0.1], [0.0, 0.8]])
B = np.array([[1.0, 0.0], [0.5, 1.0]])
C = np.array([[1.0, 0.0], [0.0, 1.0]])


class OpenLoop(pilc.laws.ILCLaw):
    """Applies a fixed input sequence; learns nothing."""

    def __init__(self, inputs):
        super().__init__(inputs.shape[1], 2)
        self.inputs = inputs

    def _reset(self):
        pass

    def _start_trial(self):
        pass

    def _step(self, p, y, r):
        return self.inputs[p]

    def _end_trial(self, n_samples):
        pass


def simulate(plant, inputs):
    return pilc.simulate_trials(plant, OpenLoop(inputs), np.zeros((len(inputs), 2)), 1).true_outputs[0]


def test_gain_error_and_delay_equal_an_independent_simulation():
    """y = C x, x+ = A x + B diag(1 + g) u(p - d), from zero state."""
    rng = np.random.default_rng(0)
    u = rng.normal(size=(60, 2))
    gain, delay = np.array([0.3, -0.1]), 2
    plant = PerturbedPlant((A, B, C, 0.05), gain_error=gain, delay=delay)
    shifted = np.vstack([np.zeros((delay, 2)), u[:-delay]]) * (1 + gain)
    _, expected, _ = scipy.signal.dlsim((A, B, C, np.zeros((2, 2)), 0.05), shifted)
    np.testing.assert_allclose(simulate(plant, u), expected, atol=1e-12)


def test_quantisation_rounds_the_output_to_the_resolution():
    rng = np.random.default_rng(1)
    u = rng.normal(size=(40, 2))
    exact = simulate(PerturbedPlant((A, B, C, 0.05)), u)
    quantised = simulate(PerturbedPlant((A, B, C, 0.05), quantisation=0.01), u)
    np.testing.assert_allclose(quantised, 0.01 * np.round(exact / 0.01), atol=1e-12)
    assert np.max(np.abs(quantised - exact)) <= 0.005 + 1e-12


def test_reset_clears_the_delay_line():
    plant = PerturbedPlant((A, B, C, 0.05), delay=3)
    u = np.ones((10, 2))
    first = simulate(plant, u)
    second = simulate(plant, u)
    np.testing.assert_array_equal(first, second)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(gain_error=-1.0), "gain_error"),
        (dict(gain_error=[0.1, 0.2, 0.3]), "gain_error"),
        (dict(delay=-1), "delay"),
        (dict(quantisation=-0.1), "quantisation"),
    ],
)
def test_bad_mismatch_parameters_are_rejected(kwargs, match):
    with pytest.raises(pilc.errors.PilcValueError, match=match):
        PerturbedPlant((A, B, C, 0.05), **kwargs)


def test_harmonic_energy_fraction_of_a_known_signal():
    """DC 1, harmonic 1 amplitude 1, harmonic 3 amplitude 0.1: energies 1, 1/2, 0.005 (Parseval)."""
    T = 200
    p = np.arange(T)
    r = 1.0 + np.sin(2 * np.pi * p / T) + 0.1 * np.cos(2 * np.pi * 3 * p / T)
    total = 1.0 + 0.5 + 0.005
    assert harmonic_energy_fraction(r, 0) == pytest.approx(1.0 / total, rel=1e-12)
    assert harmonic_energy_fraction(r, 2) == pytest.approx(1.5 / total, rel=1e-12)
    assert harmonic_energy_fraction(r, 3) == pytest.approx(1.0, rel=1e-12)
    assert harmonics_for_energy(r, 0.99) == 1
    assert harmonics_for_energy(r, 0.999) == 3
    model = pilc.InternalModel.from_reference(r, energy_fraction=0.999)
    np.testing.assert_allclose([w for w, _ in model.frequencies], 2 * np.pi * np.arange(1, 4) / T)


def test_harmonics_for_energy_rejects_bad_fraction():
    with pytest.raises(pilc.errors.PilcValueError, match="energy_fraction"):
        harmonics_for_energy(np.ones(10), 1.0)


def test_as_linear_reproduces_the_perturbed_plant():
    """The LTI form with delay states gives the same output as the stepping plant."""
    rng = np.random.default_rng(2)
    u = rng.normal(size=(50, 2))
    plant = PerturbedPlant((A, B, C, 0.05), gain_error=[0.2, -0.3], delay=3)
    np.testing.assert_allclose(simulate(plant.as_linear(), u), simulate(plant, u), atol=1e-12)
    assert plant.as_linear().n_states == 2 + 3 * 2
    with pytest.raises(pilc.errors.PilcValueError, match="quantis"):
        PerturbedPlant((A, B, C, 0.05), quantisation=0.1).as_linear()


def test_a_plant_is_frozen_and_replace_makes_a_validated_changed_copy():
    model = (A, B, C, 0.05)
    plant = PerturbedPlant(model, gain_error=[0.1, -0.2], delay=1, quantisation=0.01, input_limits=(-2.0, 3.0))
    for name, value in [("delay", 3), ("gain_error", 0.0), ("model", model), ("lower", -1.0), ("dt", 0.1)]:
        with pytest.raises(pilc.PilcError, match=r"frozen.*replace\(") as caught:
            setattr(plant, name, value)
        assert isinstance(caught.value, AttributeError)
    with pytest.raises(AttributeError, match="frozen"):
        del plant.delay
    for array in (plant.model.A, plant.gain_error, plant.lower, plant.upper):
        with pytest.raises(ValueError):
            array[0] = 1.0
    changed = plant.replace(delay=3)
    assert type(changed) is PerturbedPlant and changed is not plant
    assert (changed.delay, plant.delay) == (3, 1)
    np.testing.assert_array_equal(changed.gain_error, plant.gain_error)
    np.testing.assert_array_equal(changed.input_limits[0], [-2.0, -2.0])
    assert changed.quantisation == 0.01
    assert np.all(np.isinf(plant.replace(input_limits=None).upper))
    with pytest.raises(PilcValueError, match="delay"):
        plant.replace(delay=-1)
    with pytest.raises(PilcTypeError, match=r"replace\(\) takes .*got lag"):
        plant.replace(lag=2)


def test_a_plant_keeps_its_own_copy_of_the_model():
    A_mine = A.copy()
    plant = pilc.LinearPlant((A_mine, B, C, 0.05))
    A_mine[0, 0] = 0.0
    assert plant.model.A[0, 0] == 0.9
    with pytest.raises(AttributeError, match=r"replace\(model="):
        plant.model = (A_mine, B, C, 0.05)
    assert plant.replace(model=(A_mine, B, C, 0.05)).model.A[0, 0] == 0.0


def test_the_limited_actuator_is_frozen_and_keeps_only_its_trial_state():
    actuator = LimitedActuator((A, B, C, 0.05), pilc.InputConstraints(-0.5, 0.5, rate=0.1))
    with pytest.raises(AttributeError, match="frozen"):
        actuator.constraints = pilc.InputConstraints(-1.0, 1.0)
    with pytest.raises(AttributeError, match="frozen"):
        actuator.saturated = 0
    actuator.advance(np.array([1.0, 1.0]))
    assert actuator.saturated == 1
    actuator.reset()
    assert actuator.saturated == 0
    looser = actuator.replace(constraints=pilc.InputConstraints(-1.0, 1.0))
    assert looser.constraints.rate is None and actuator.constraints.rate is not None


def test_a_subclass_may_add_attributes_while_it_is_made():
    class Counting(pilc.LinearPlant):
        def __init__(self, model):
            super().__init__(model)
            self.calls = []

        def advance(self, u):
            self.calls.append(1)
            super().advance(u)

    plant = Counting((A, B, C, 0.05))
    plant.advance(np.zeros(2))
    assert plant.calls == [1]
    with pytest.raises(AttributeError, match="frozen"):
        plant.calls = []
