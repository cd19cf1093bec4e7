"""Hard limits on a plant input, as data: amplitude per channel and rate per sample.

:class:`InputConstraints` is the one way pilc spells an input limit: what a
constrained law is built around (:func:`pilc.constrained.constrain`), what an
actuator saturates to (:class:`pilc.PerturbedPlant` ``input_limits=``,
:class:`pilc.constrained.bounds.LimitedActuator`) and what :func:`pilc.physical_limit` optimises
under. Every trial starts at rest, so the input before the first sample is
``u(-1) = 0`` and the rate limit also bounds ``u(0)``.

It lives in the lowest layer that needs it (plants saturate to it), so that
``constrained/`` above the laws and ``lti/plants.py`` below them share it
without an import pointing up.
"""

import numpy as np

from pilc._validation import as_real_array
from pilc.errors import PilcTypeError, PilcValueError

__all__ = ["InputConstraints", "as_constraints", "as_input_limits"]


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

    def for_inputs(self, n_inputs, name="constraints", owner="the law"):
        """The same constraints with every bound given per channel, for ``n_inputs`` channels.

        Parameters
        ----------
        n_inputs : int
            The number of inputs of the law (or plant) they bound.
        name : str
            How the caller's parameter is named in the error message.
        owner : str
            What has the ``n_inputs`` inputs, for the error message.
        """
        if self.n_channels not in (1, n_inputs):
            raise PilcValueError(
                f"{name} has bounds for {self.n_channels} input channels but {owner} has {n_inputs} inputs"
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
        """Largest violation of any bound over a trial ``(time, channel)`` (0 when feasible, inf for NaN or inf)."""
        u = as_real_array(u, "u", "an input signal (time, channel)")
        if not np.all(np.isfinite(u)):  # NaN compares false with every bound; it satisfies none
            return float("inf")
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


def as_input_limits(value, n_inputs, name="input_limits"):
    """An actuator's amplitude limits as :class:`InputConstraints` for ``n_inputs`` channels.

    Parameters
    ----------
    value : InputConstraints, (lower, upper) or None
        The limits, or the pair ``(lower, upper)`` they are made of (each a
        number, one number per input, or ``None`` for no limit on that side;
        the form experiment files and sweep axes give). ``None``: no limits.
    n_inputs : int
        The plant's number of inputs.
    name : str
        How the caller's parameter is named in error messages.

    Returns
    -------
    InputConstraints or None
        Without a rate limit: an actuator that saturates in amplitude only.
    """
    if value is None:
        return None
    if not isinstance(value, InputConstraints):
        if not isinstance(value, (tuple, list)) or len(value) != 2:
            raise PilcTypeError(f"{name} must be a pilc.InputConstraints or a pair (lower, upper), got {value!r}")
        try:
            value = InputConstraints(*value)
        except (PilcValueError, PilcTypeError) as error:
            raise type(error)(f"{name} (lower, upper): {error}") from None
    if value.has_rate:
        raise PilcValueError(
            f"{name} saturates the amplitude only, got a rate limit ({value}); for a rate limit wrap the plant in "
            "pilc.constrained.bounds.LimitedActuator(plant, constraints)"
        )
    return value.for_inputs(n_inputs, name, "the plant")
