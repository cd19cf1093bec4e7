"""Simulated plants: the interface, linear plants, and plants that differ from a model.

* :class:`Plant` - what :func:`pilc.simulate_trials` needs of a plant:
  ``reset``, ``output``, ``advance``. Subclass it for nonlinear or
  time-varying plants; they run sample by sample.
* :class:`LinearPlant` - a discrete LTI plant.
* :class:`PerturbedPlant` - an LTI plant with what a real machine adds and a
  design model lacks: a gain error per input channel, an extra input delay
  of whole samples, saturation of the input it receives (an actuator's
  limits), and quantisation of the measured output (an encoder's
  resolution). Measurement noise is added by :func:`pilc.simulate_trials`
  (``noise_std``), so a noise seed changes the noise and nothing else.

Plants of the last two kinds describe themselves to the engine
(:meth:`Plant.engine_form`), which then runs whole trials in one compiled
kernel.

pilc's plants are frozen (:class:`FrozenPlant`): what a plant *is* (its
model, gain error, delay, ...) is fixed when it is made, and
``plant.replace(delay=3)`` returns a new, validated plant with a change.
Only the state of the running trial changes (``reset``, ``advance``). So a
plant the engine has prepared (:mod:`pilc.engine.cache`) cannot change under
the prepared form.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pilc._content import content_key, read_only
from pilc._validation import as_float, as_int, as_real_array
from pilc.errors import PilcTypeError, PilcUsageError, PilcValueError
from pilc.lti.limits import as_input_limits
from pilc.lti.models import DiscreteModel, as_discrete_model

__all__ = ["Plant", "FrozenPlant", "FrozenPlantError", "LinearPlant", "PerturbedPlant", "PlantForm", "as_plant"]


def _read_only_model(model):
    """``model`` with read-only copies of its matrices."""
    frozen = DiscreteModel(model.A, model.B, model.C, model.dt)  # DiscreteModel copies the matrices
    for matrix in (frozen.A, frozen.B, frozen.C):
        matrix.setflags(write=False)
    return frozen


@dataclass(frozen=True)
class PlantForm:
    """A plant as the engine runs it.

    ``x(p+1) = A x(p) + B sat(w(p - delay))``, ``y(p) = Q(C x(p))`` where ``w``
    is what the plant receives (the law's input plus any input disturbance),
    ``sat`` clips it to ``[lower, upper]`` and ``Q`` rounds to multiples of
    ``quantum`` (0: no rounding).

    Attributes
    ----------
    model : DiscreteModel
        ``(A, B, C)``; ``B`` already holds any gain error.
    delay : int
    lower, upper : ndarray, shape (m_u,)
        ``-inf`` / ``inf`` where unlimited.
    quantum : float
    """

    model: DiscreteModel
    delay: int = 0
    lower: object = None
    upper: object = None
    quantum: float = 0.0

    def __post_init__(self):
        m_u = self.model.n_inputs
        object.__setattr__(self, "model", _read_only_model(self.model))
        object.__setattr__(self, "lower", read_only(np.full(m_u, -np.inf) if self.lower is None else self.lower))
        object.__setattr__(self, "upper", read_only(np.full(m_u, np.inf) if self.upper is None else self.upper))

    @cached_property
    def structure_key(self):
        """Content key of ``(A, B, C)``, what the engine prepares the plant from (:mod:`pilc.engine.cache`)."""
        return content_key("plant", self.model.A, self.model.B, self.model.C)


class Plant:
    """Interface of a simulated plant: ``reset``, ``output``, ``advance``.

    A plant is strictly proper: ``output()`` depends on the state only, so a
    law can choose ``u(p)`` after seeing ``y(p)``. Subclass it for nonlinear
    or time-varying plants.
    """

    n_inputs: int
    n_outputs: int
    dt: object = None

    def reset(self):
        """Return the state to its initial (zero) value."""
        raise NotImplementedError

    def output(self):
        """Current output ``y(p)``, shape ``(m_y,)``."""
        raise NotImplementedError

    def advance(self, u):
        """Apply ``u(p)`` and move to sample ``p + 1``."""
        raise NotImplementedError

    def engine_form(self):
        """The plant as a :class:`PlantForm` if the engine can run it, else ``None``.

        Linear plants (with the delay, saturation and quantisation of
        :class:`PerturbedPlant`) let :func:`pilc.simulate_trials` run whole
        trials in one compiled kernel.
        """
        return None


class FrozenPlantError(PilcUsageError, AttributeError):
    """A frozen plant's description was assigned to; make a changed copy with ``plant.replace(...)``."""


class _FrozenAfterInit(type):
    """Freezes an instance when its construction has finished, so a subclass's ``__init__`` may still set."""

    def __call__(cls, *args, **kwargs):
        plant = super().__call__(*args, **kwargs)
        object.__setattr__(plant, "_frozen", True)
        return plant


class FrozenPlant(Plant, metaclass=_FrozenAfterInit):
    """A plant whose description is fixed once it is made; only the running trial's state changes.

    A subclass lists its constructor parameters in ``_PARAMETERS`` (returned
    by :meth:`parameters`) and the attributes of the per-trial state, which
    ``reset`` and ``advance`` assign, in ``_STATE``. Once the constructor
    has returned, assigning or deleting any other attribute raises
    :class:`FrozenPlantError`; :meth:`replace` makes a changed plant through
    the constructor, so the change is validated.
    """

    _PARAMETERS = ()
    _STATE = ()

    def __setattr__(self, name, value):
        if name not in self._STATE and self.__dict__.get("_frozen", False):
            raise FrozenPlantError(self._frozen_message(name))
        object.__setattr__(self, name, value)

    def __delattr__(self, name):
        if name not in self._STATE and self.__dict__.get("_frozen", False):
            raise FrozenPlantError(self._frozen_message(name))
        object.__delattr__(self, name)

    def _frozen_message(self, name):
        kind = type(self).__name__
        if name in self._PARAMETERS:
            hint = f"plant.replace({name}=...)"
        else:
            hint = f"plant.replace(...) with any of {', '.join(self._PARAMETERS)}"
        return (f"{kind} is frozen: its {name!r} cannot be assigned after it is made (a prepared plant would "
                f"go on running its old self); make a changed plant with {hint}")

    def parameters(self):
        """The constructor arguments that make this plant again, ``{name: value}``."""
        raise NotImplementedError

    def replace(self, **changes):
        """A new plant equal to this one except for ``changes`` (constructor parameters), validated anew.

        Like ``dataclasses.replace``: ``plant.replace(delay=3)``.

        Raises
        ------
        PilcTypeError
            For a name that is not a constructor parameter.
        """
        unknown = sorted(set(changes) - set(self._PARAMETERS))
        if unknown:
            raise PilcTypeError(f"{type(self).__name__}.replace() takes the constructor parameters "
                                f"{', '.join(self._PARAMETERS)}; got {', '.join(unknown)}")
        return type(self)(**{**self.parameters(), **changes})


class LinearPlant(FrozenPlant):
    """A discrete LTI plant ``x(p+1) = A x + B u``, ``y = C x``, reset to zero.

    Frozen (:class:`FrozenPlant`): ``plant.replace(model=...)`` for another model.

    Parameters
    ----------
    model : control.StateSpace or (A, B, C[, dt])
        Discrete, strictly proper model. It may differ from the model a law
        was designed with (model mismatch). The plant keeps a read-only copy.
    """

    _PARAMETERS = ("model",)
    _STATE = ("_state",)

    def __init__(self, model):
        self.model = _read_only_model(as_discrete_model(model, name="plant"))
        self.n_inputs = self.model.n_inputs
        self.n_outputs = self.model.n_outputs
        self.dt = self.model.dt
        self._form = PlantForm(self.model)
        self._state = np.zeros(self.model.n_states)

    def parameters(self):
        return {"model": self.model}

    def reset(self):
        self._state = np.zeros(self.model.n_states)

    def output(self):
        return self.model.C @ self._state

    def advance(self, u):
        self._state = self.model.A @ self._state + self.model.B @ u

    def engine_form(self):
        return self._form

    def __repr__(self):
        return f"LinearPlant(n={self.model.n_states}, inputs={self.n_inputs}, outputs={self.n_outputs})"


def as_plant(plant):
    """A :class:`Plant` from a plant or a discrete LTI model."""
    if isinstance(plant, Plant):
        return plant
    try:
        return LinearPlant(plant)
    except PilcTypeError as exc:
        raise PilcTypeError(f"plant must be a pilc Plant or a discrete LTI model: {exc}") from exc


def _per_input(value, n_inputs, name, default):
    if value is None:
        return np.full(n_inputs, default)
    array = np.array(as_real_array(value, name, f"a number or {n_inputs} numbers"))
    if array.ndim == 0:
        array = np.full(n_inputs, float(array))
    if array.shape != (n_inputs,) or np.any(np.isnan(array)):
        raise PilcValueError(f"{name} must be one value or {n_inputs} values (one per input), got {value!r}")
    return array


MAX_DELAY = 1_000_000
"""Longest input delay (samples) a :class:`PerturbedPlant` accepts."""


class PerturbedPlant(FrozenPlant):
    """An LTI plant with per-input gain error, input delay, input limits and output quantisation.

    ``x(p+1) = A x(p) + B diag(1 + gain_error) sat(w(p - delay))``,
    ``y(p) = Q_q(C x(p))`` where ``w`` is what the plant receives, ``sat``
    clips each channel to ``input_limits`` and ``Q_q`` rounds to multiples of
    ``quantisation``.

    Frozen (:class:`FrozenPlant`): ``plant.replace(delay=3)`` makes the plant
    with another delay; assigning ``plant.delay = 3`` raises.

    Parameters
    ----------
    model : control.StateSpace or (A, B, C[, dt])
        Discrete strictly proper true dynamics.
    gain_error : float or sequence of float, default 0
        Relative gain error per input channel (0.05 is +5%); each above -1.
    delay : int, default 0
        Extra delay of the input in samples (unmodelled transport delay).
    quantisation : float, default 0
        Output resolution (0: none).
    input_limits : InputConstraints or (lower, upper), optional
        Actuator limits on what the plant receives: a
        :class:`pilc.InputConstraints` without a rate limit, or its
        ``(lower, upper)``, each a number or one per input (``None`` for no
        limit on that side). The plant saturates; the law does not know.
        For a rate limit, :class:`pilc.constrained.bounds.LimitedActuator`.
    """

    _PARAMETERS = ("model", "gain_error", "delay", "quantisation", "input_limits")
    _STATE = ("_state", "_pending")

    def __init__(self, model, gain_error=0.0, delay=0, quantisation=0.0, input_limits=None):
        self.model = _read_only_model(as_discrete_model(model, name="model"))
        self.n_inputs = self.model.n_inputs
        self.n_outputs = self.model.n_outputs
        self.dt = self.model.dt
        gains = _per_input(gain_error, self.n_inputs, "gain_error", 0.0)
        if not np.all(np.isfinite(gains)) or np.any(gains <= -1.0):
            raise PilcValueError(
                f"gain_error must be one value or {self.n_inputs} values (one per input), each above -1, "
                f"got {gain_error!r}"
            )
        self.gain_error = read_only(gains)
        self.delay = as_int(delay, "delay", 0, maximum=MAX_DELAY)
        self.quantisation = as_float(quantisation, "quantisation")
        if self.quantisation < 0 or 0 < self.quantisation < 1e-150:  # y / q must stay far inside float64
            raise PilcValueError(f"quantisation must be 0 (none) or a step of at least 1e-150, got {self.quantisation:g}")
        limits = as_input_limits(input_limits, self.n_inputs)
        self.lower = read_only(np.full(self.n_inputs, -np.inf) if limits is None else limits.lower)
        self.upper = read_only(np.full(self.n_inputs, np.inf) if limits is None else limits.upper)
        self._input_matrix = read_only(self.model.B * (1.0 + self.gain_error))
        model = DiscreteModel(self.model.A, self._input_matrix, self.model.C, self.dt)
        self._form = PlantForm(model, self.delay, self.lower, self.upper, self.quantisation)
        self.reset()

    def parameters(self):
        limits = (self.lower, self.upper) if self._saturates else None
        return {"model": self.model, "gain_error": self.gain_error, "delay": self.delay,
                "quantisation": self.quantisation, "input_limits": limits}

    @property
    def input_limits(self):
        """``(lower, upper)`` per input (``-inf``/``inf`` where unlimited)."""
        return self.lower.copy(), self.upper.copy()

    def reset(self):
        self._state = np.zeros(self.model.n_states)
        self._pending = [np.zeros(self.n_inputs) for _ in range(self.delay)]

    def output(self):
        y = self.model.C @ self._state
        if self.quantisation > 0:
            y = self.quantisation * np.rint(y / self.quantisation)
        return y

    def advance(self, u):
        u = np.clip(np.asarray(u, dtype=float), self.lower, self.upper)
        if self.delay:
            self._pending.append(u)
            u = self._pending.pop(0)
        self._state = self.model.A @ self._state + self._input_matrix @ u

    def engine_form(self):
        return self._form

    @property
    def _saturates(self):
        return bool(np.any(np.isfinite(self.lower)) or np.any(np.isfinite(self.upper)))

    def as_linear(self):
        """The equivalent LTI model (delay as extra states), for lifted analysis.

        Raises ``PilcValueError`` when ``quantisation`` or ``input_limits`` are
        set (not linear).
        """
        if self.quantisation > 0 or self._saturates:
            raise PilcValueError(
                "a quantised or saturating plant is not linear; set quantisation=0 and input_limits=None "
                "for the lifted analysis"
            )
        A, C = self.model.A, self.model.C
        n, m_u, d = A.shape[0], self.n_inputs, self.delay
        if d == 0:
            return DiscreteModel(A, self._input_matrix, C, self.dt)
        size = n + d * m_u
        A_big = np.zeros((size, size))
        A_big[:n, :n] = A
        A_big[:n, n + (d - 1) * m_u :] = self._input_matrix
        for i in range(1, d):
            A_big[n + i * m_u : n + (i + 1) * m_u, n + (i - 1) * m_u : n + i * m_u] = np.eye(m_u)
        B_big = np.zeros((size, m_u))
        B_big[n : n + m_u] = np.eye(m_u)
        C_big = np.hstack([C, np.zeros((C.shape[0], d * m_u))])
        return DiscreteModel(A_big, B_big, C_big, self.dt)

    def __repr__(self):
        return (
            f"PerturbedPlant(n={self.model.n_states}, gain_error={self.gain_error.tolist()}, "
            f"delay={self.delay}, quantisation={self.quantisation})"
        )
