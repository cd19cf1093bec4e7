"""Hard limits on the plant input: amplitude per channel and rate per sample.

:class:`InputConstraints` is what a constrained law is given
(``PredictiveILC(..., constraints=c)``, ``NormOptimalILC(..., constraints=c)``,
``PredictiveWarmStartILC(..., constraints=c)``) and what
:func:`pilc.physical_limit` optimises under. Every trial starts at rest, so
the input before the first sample is ``u(-1) = 0`` and the rate limit also
bounds ``u(0)``.

:class:`LimitedActuator` wraps a plant with an actuator that saturates in
amplitude and rate (what :class:`pilc.PerturbedPlant` does for amplitude
alone, ``input_limits=``): a law that does not know the limits winds up on
it.
"""

import numpy as np

from pilc._validation import as_real_array, as_signal
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw
from pilc._content import read_only
from pilc.lti.plants import FrozenPlant, as_plant

__all__ = ["InputConstraints", "LimitedActuator", "ClippedILC", "as_constraints", "reject_constraints"]


def _bound(value, name, default):
    """A bound as a 1-D float array (``None`` means ``default``, i.e. no bound)."""
    if value is None:
        return np.array([default])
    array = np.atleast_1d(as_real_array(value, name))
    if array.ndim != 1 or array.size == 0:
        raise PilcValueError(f"{name} must be a number or one number per input channel, got shape {array.shape}")
    if np.any(np.isnan(array)):
        raise PilcValueError(f"{name} must not be NaN, got {value!r}")
    return array


class InputConstraints:
    """``lower <= u(p) <= upper`` and, with ``rate``, ``|u(p) - u(p-1)| <= rate``.

    Parameters
    ----------
    lower, upper : float or array_like, optional
        Amplitude bounds, one number for every channel or one per channel
        (``-inf`` / ``inf`` or ``None``: no bound on that side). Each
        ``lower < upper``.
    rate : float or array_like, optional
        Largest change of the input from one sample to the next, per channel
        (positive; ``inf`` for none). ``u(-1) = 0``: the trial starts at rest,
        so the bounds must admit an input within ``rate`` of zero.

    Attributes
    ----------
    lower, upper : ndarray, shape (m,)
    rate : ndarray, shape (m,) or None
    n_channels : int
        1 when every bound was given as a number (it then applies to every
        channel of the law, see :meth:`for_inputs`).

    Examples
    --------
    >>> import pilc
    >>> c = pilc.InputConstraints(-0.7, 0.7, rate=0.05)
    >>> c.clip_signal([[1.0], [1.0], [-1.0]]).ravel().tolist()
    [0.05, 0.1, 0.05]
    """

    def __init__(self, lower=None, upper=None, rate=None):
        lower = _bound(lower, "lower", -np.inf)
        upper = _bound(upper, "upper", np.inf)
        arrays = {"lower": lower, "upper": upper}
        if rate is not None:
            arrays["rate"] = _bound(rate, "rate", np.inf)
        sizes = {array.size for array in arrays.values()} - {1}
        if len(sizes) > 1:
            shapes = ", ".join(f"{name} has {array.size}" for name, array in arrays.items())
            raise PilcValueError(f"lower, upper and rate must have one value or the same number of channels; {shapes}")
        size = sizes.pop() if sizes else 1
        arrays = {name: np.broadcast_to(array, (size,)).astype(float) for name, array in arrays.items()}
        if np.any(arrays["lower"] == np.inf) or np.any(arrays["upper"] == -np.inf):
            raise PilcValueError(f"lower must be below +inf and upper above -inf, got lower={lower}, upper={upper}")
        if np.any(arrays["lower"] >= arrays["upper"]):
            raise PilcValueError(
                f"lower must be below upper on every channel, got lower={arrays['lower'].tolist()}, "
                f"upper={arrays['upper'].tolist()}"
            )
        self.lower, self.upper = arrays["lower"], arrays["upper"]
        self.rate = arrays.get("rate")
        if self.rate is not None:
            if np.any(self.rate <= 0):
                raise PilcValueError(f"rate must be positive on every channel, got {self.rate.tolist()}")
            if np.any(self.lower > self.rate) or np.any(self.upper < -self.rate):
                raise PilcValueError(
                    "the trial starts at rest (u(-1) = 0), so [lower, upper] must meet [-rate, rate]; got "
                    f"lower={self.lower.tolist()}, upper={self.upper.tolist()}, rate={self.rate.tolist()}"
                )
            if np.all(np.isinf(self.rate)):
                self.rate = None
        for array in (self.lower, self.upper) + (() if self.rate is None else (self.rate,)):
            array.setflags(write=False)
        self.n_channels = size

    @classmethod
    def symmetric(cls, limit, rate=None):
        """``-limit <= u <= limit`` (and the rate limit), ``limit`` positive."""
        limit = _bound(limit, "limit", np.inf)
        if np.any(limit <= 0):
            raise PilcValueError(f"limit must be positive, got {limit.tolist()}")
        return cls(-limit, limit, rate)

    # Properties -------------------------------------------------------------
    @property
    def has_amplitude(self):
        """Whether any amplitude bound is finite."""
        return bool(np.any(np.isfinite(self.lower)) or np.any(np.isfinite(self.upper)))

    @property
    def has_rate(self):
        """Whether a rate bound is set."""
        return self.rate is not None

    def for_inputs(self, n_inputs, name="constraints"):
        """The same constraints with every bound given per channel, for ``n_inputs`` channels.

        Parameters
        ----------
        n_inputs : int
            The law's number of inputs.
        name : str
            How the caller's parameter is named in the error message.
        """
        if self.n_channels not in (1, n_inputs):
            raise PilcValueError(
                f"{name} has bounds for {self.n_channels} input channels but the law has {n_inputs} inputs"
            )
        if self.n_channels == n_inputs:
            return self
        widen = lambda array: None if array is None else np.full(n_inputs, array[0])  # noqa: E731
        return InputConstraints(widen(self.lower), widen(self.upper), widen(self.rate))

    # Operations on signals ----------------------------------------------------
    def clip(self, u, previous=None):
        """Saturate one sample: amplitude, then rate about ``previous`` (no rate step when ``None``)."""
        lower, upper = self.lower, self.upper
        if self.rate is not None and previous is not None:
            lower = np.maximum(lower, previous - self.rate)
            upper = np.minimum(upper, previous + self.rate)
        return np.minimum(np.maximum(u, lower), upper)

    def clip_signal(self, u):
        """Saturate a whole trial ``(time, channel)`` sample by sample from rest (``u(-1) = 0``)."""
        u = as_real_array(u, "u", "an input signal (time, channel)")
        if self.rate is None:
            return np.minimum(np.maximum(u, self.lower), self.upper)
        out = np.empty_like(u)
        previous = np.zeros(u.shape[-1])
        for p in range(u.shape[-2]):
            out[..., p, :] = previous = self.clip(u[..., p, :], previous)
        return out

    def _changes(self, u):
        rest = np.zeros(u.shape[:-2] + (1, u.shape[-1]))
        return np.diff(np.concatenate([rest, u], axis=-2), axis=-2)

    def violation(self, u):
        """Largest violation of any bound over a trial ``(time, channel)`` (0 when feasible)."""
        u = as_real_array(u, "u", "an input signal (time, channel)")
        worst = max(0.0, float(np.max(u - self.upper)), float(np.max(self.lower - u)))
        if self.rate is not None:
            worst = max(worst, float(np.max(np.abs(self._changes(u)) - self.rate)))
        return worst

    def active(self, u, tolerance=1e-7):
        """Boolean ``(time,)``: whether any channel is at (within ``tolerance`` of) a bound."""
        u = as_real_array(u, "u", "an input signal (time, channel)")
        at = (u >= self.upper - tolerance) | (u <= self.lower + tolerance)
        if self.rate is not None:
            at |= np.abs(self._changes(u)) >= self.rate - tolerance
        return np.any(at, axis=-1)

    def active_fraction(self, u, tolerance=1e-7):
        """Fraction of the samples of a trial at which some bound is active (:meth:`active`)."""
        return float(np.mean(self.active(u, tolerance)))

    def describe(self):
        """``{"lower", "upper", "rate"}`` as JSON types (``None`` for an infinite bound)."""
        finite = lambda array: None if array is None else [None if np.isinf(v) else float(v) for v in array]  # noqa: E731
        return {"lower": finite(self.lower), "upper": finite(self.upper), "rate": finite(self.rate)}

    def __repr__(self):
        rate = "" if self.rate is None else f", rate={self.rate.tolist()}"
        return f"InputConstraints(lower={self.lower.tolist()}, upper={self.upper.tolist()}{rate})"

    def __str__(self):
        """Compact: ``-0.7 <= u <= 0.7, |du| <= 0.04`` (one value when the channels agree)."""
        def value(array):
            return f"{array[0]:g}" if np.all(array == array[0]) else "[" + ", ".join(f"{v:g}" for v in array) + "]"

        parts = []
        if self.has_amplitude:
            parts.append(f"{value(self.lower)} <= u <= {value(self.upper)}")
        if self.rate is not None:
            parts.append(f"|du| <= {value(self.rate)}")
        return ", ".join(parts) or "no bounds"


def as_constraints(value, n_inputs, name="constraints"):
    """``None`` or :class:`InputConstraints` for ``n_inputs`` channels; anything else is an error."""
    if value is None:
        return None
    if not isinstance(value, InputConstraints):
        raise PilcTypeError(f"{name} must be a pilc.InputConstraints or None, got {type(value).__name__}")
    return value.for_inputs(n_inputs, name)


def reject_constraints(law, constraints, why):
    """Raise for ``constraints=`` given to a law that does not support them (``None`` passes)."""
    if constraints is not None:
        raise PilcValueError(
            f"{law} does not support constraints= ({why}); constrained laws: PredictiveILC, NormOptimalILC, "
            "PredictiveWarmStartILC. To see it on a saturating actuator, run it on "
            "PerturbedPlant(input_limits=...) or LimitedActuator(plant, constraints)"
        )


class LimitedActuator(FrozenPlant):
    """A plant behind an actuator that saturates in amplitude and rate.

    ``advance(u)`` applies ``constraints.clip(u, previous)`` (plus
    ``input_disturbance`` after the actuator, when given); the law is not
    told. For amplitude limits alone :class:`pilc.PerturbedPlant`
    (``input_limits=``) does the same and runs in the compiled engine; this
    wrapper adds the rate limit and runs sample by sample. Frozen
    (:class:`~pilc.lti.plants.FrozenPlant`): ``actuator.replace(constraints=...)``
    for other limits.

    Parameters
    ----------
    plant : Plant or LTI model
    constraints : InputConstraints
    input_disturbance : array_like, shape (T, m_u), optional
        Added to the plant input after the actuator on every trial (a load
        disturbance; :func:`pilc.simulate_trials`' ``input_disturbance`` is
        added before it).

    Attributes
    ----------
    saturated : int
        Samples of the current trial at which the actuator changed its input.
    """

    _PARAMETERS = ("plant", "constraints", "input_disturbance")
    _STATE = ("_previous", "_sample", "_saturated")

    def __init__(self, plant, constraints, input_disturbance=None):
        self.plant = as_plant(plant)
        self.constraints = as_constraints(constraints, self.plant.n_inputs)
        if self.constraints is None:
            raise PilcTypeError("constraints must be a pilc.InputConstraints, got None")
        self.n_inputs, self.n_outputs = self.plant.n_inputs, self.plant.n_outputs
        self.dt = getattr(self.plant, "dt", None)
        self.input_disturbance = None
        if input_disturbance is not None:
            self.input_disturbance = read_only(as_signal(input_disturbance, "input_disturbance", self.n_inputs))
        self.reset()

    def parameters(self):
        return {"plant": self.plant, "constraints": self.constraints, "input_disturbance": self.input_disturbance}

    @property
    def saturated(self):
        return self._saturated

    def reset(self):
        self.plant.reset()
        self._previous = np.zeros(self.n_inputs)
        self._sample = 0
        self._saturated = 0

    def output(self):
        return self.plant.output()

    def advance(self, u):
        applied = self.constraints.clip(np.asarray(u, dtype=float), self._previous)
        self._saturated += int(np.any(applied != u))
        self._previous = applied
        if self.input_disturbance is not None:
            if self._sample >= self.input_disturbance.shape[0]:
                raise PilcValueError(f"the trial is longer than the {self.input_disturbance.shape[0]} samples of "
                                     "the actuator's input_disturbance")
            applied = applied + self.input_disturbance[self._sample]
        self._sample += 1
        self.plant.advance(applied)

    def __repr__(self):
        return f"LimitedActuator({self.plant!r}, {self.constraints!r})"


class StoredInputSteps:
    """Step protocol of a law that applies a stored, feasible input on every trial and learns between trials.

    Until the first update there is no stored input: the first trial applies
    the reference made feasible sample by sample (``first_input ==
    "reference"``) or zeros. The class using it sets ``constraints``,
    ``_input`` (``(T, m_u)`` or ``None``) and ``_first_input`` (the law's
    ``first_input``), and learns from ``_applied_and_errors()`` at the end
    of the trial.
    """

    def _start_trial(self):
        self._outputs, self._references, self._applied = [], [], []
        self._previous = np.zeros(self.n_inputs)

    def _step(self, p, y, r):
        if self._input is not None:
            if p >= self._input.shape[0]:
                raise PilcValueError(f"the trial is longer than the {self._input.shape[0]} samples of the stored input")
            u = self._input[p].copy()
        else:  # the reference or zeros, made feasible (a box may exclude 0)
            target = r if self._first_input == "reference" else np.zeros(self.n_inputs)
            u = self.constraints.clip(target, self._previous)
        self._previous = u
        self._outputs.append(y)
        self._references.append(r)
        self._applied.append(u)
        return u

    def _applied_and_errors(self):
        """The inputs applied this trial and the errors ``r - y``, both ``(T, channel)``."""
        return np.asarray(self._applied), np.asarray(self._references) - np.asarray(self._outputs)


class ClippedILC(StoredInputSteps, ILCLaw):
    """The clipped version of a law that updates its whole input between trials.

    Trial ``k+1`` applies ``constraints.clip_signal(law.update(u_k, e_k))``: the
    law's own update from the input actually applied, then saturated. So the
    stored input never leaves the bounds (no windup across trials), but the
    update does not know the bounds (compare the constrained
    ``NormOptimalILC(..., constraints=c)``, which optimises over them).

    Parameters
    ----------
    law : TrialInputILC
        E.g. :class:`pilc.NormOptimalILC`, :class:`pilc.PhaseLeadILC`.
    constraints : InputConstraints
    """

    _described = ("law", "constraints")
    _learned = ("_input",)

    def __init__(self, law, constraints):
        from pilc.laws.feedforward import TrialInputILC

        if not isinstance(law, TrialInputILC) or getattr(law, "constraints", None) is not None:
            raise PilcTypeError(
                f"law must be an unconstrained pilc TrialInputILC (a law with update(u, e)), got {type(law).__name__}"
            )
        super().__init__(law.n_inputs, law.n_outputs)
        self.law = law
        self.constraints = as_constraints(constraints, law.n_inputs)
        if self.constraints is None:
            raise PilcTypeError("constraints must be a pilc.InputConstraints, got None")
        self._reset()

    def _reset(self):
        self.law.reset()
        first = self.law.first_input
        self._input = None if isinstance(first, str) else self.constraints.clip_signal(first)

    @property
    def _first_input(self):
        return self.law.first_input

    def _end_trial(self, n_samples):
        self._input = self.constraints.clip_signal(self.law.update(*self._applied_and_errors()))
