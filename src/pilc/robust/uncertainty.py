"""The set of plants a robust design must cope with, as data.

A plant of the set is the design model ``G`` with three kinds of error::

    G_true(z) = (I + Delta_m(z)) G(z) diag(k) z^-d

* ``k_i`` in ``gain[i]`` - a relative gain factor per input channel (an
  actuator or drive whose gain is known to, say, +-30%: ``(0.7, 1.3)``);
* ``d`` in ``delay`` - an unmodelled input delay of a whole number of samples
  (communication, computation, a sample-and-hold the model lacks);
* ``Delta_m`` - stable, unstructured, output multiplicative, bounded in size
  by a weight: ``sigma_max(Delta_m(e^{jw})) <= W(w)``. It covers what a
  reduced or identified model leaves out (:meth:`Uncertainty.from_models`
  or :func:`pilc.robust.identify`).

The structured part (``k``, ``d``) is analysed exactly on a grid of its
values (:meth:`Uncertainty.grid`), the unstructured part by the small-gain
theorem (Zhou, Doyle and Glover 1996, Thm. 9.1) - see :mod:`pilc.robust.analysis`.
``noise_std`` is the measurement noise the designer expects; the law uses it
only as the prior of its noise floor (:class:`pilc.robust.DecreasingGain`).

References
----------
K. Zhou, J. C. Doyle and K. Glover, *Robust and Optimal Control*,
Prentice Hall, 1996, chapters 8-9 (uncertainty models, small-gain theorem).
"""

import itertools
import math

import numpy as np

from pilc._validation import as_finite_array, as_float, as_int, as_real_array
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.models import as_discrete_model, frequency_response
from pilc.lti.plants import PerturbedPlant

__all__ = ["Uncertainty", "DEFAULT_FREQUENCIES", "relative_error", "DEFAULT_GAIN", "DEFAULT_DELAY",
           "default_weight"]

DEFAULT_FREQUENCIES = 200
"""Number of frequencies (rad/sample, from 1e-3 to pi) on which a weight is stored by default."""


DEFAULT_GAIN = (0.7, 1.3)
"""Gain range of :meth:`Uncertainty.default`: the model's gain may be off by 30% on every input."""

DEFAULT_DELAY = (0, 1)
"""Delay range of :meth:`Uncertainty.default`: up to one sample the model does not have."""


def default_weight(omega, low=0.1, crossing=0.3, high=2.0):
    """The unstructured bound of :meth:`Uncertainty.default`: ``min(high, low sqrt(1 + (w / w_0)^2))``.

    ``low`` (10%) relative error at low frequencies, growing at 20 dB per
    decade (one unmodelled pole) through 100% at ``crossing`` (a fraction of
    Nyquist; ``w_0`` is chosen so), capped at ``high``. A model sampled with
    a few samples per rise time is rarely trusted above a third of Nyquist.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/sample.
    low, crossing, high : float

    Returns
    -------
    ndarray
    """
    omega = np.asarray(omega, dtype=float)
    w0 = crossing * np.pi / math.sqrt(1.0 / low**2 - 1.0)
    return np.minimum(high, low * np.sqrt(1.0 + (omega / w0) ** 2))


def _frequencies(omega):
    if omega is None:
        return np.linspace(1e-3, np.pi, DEFAULT_FREQUENCIES)
    omega = as_finite_array(omega, "omega", (None,), text="a 1-D array of frequencies in rad/sample")
    if omega.size < 2 or np.any(np.diff(omega) <= 0) or omega[0] < 0 or omega[-1] > np.pi + 1e-12:
        raise PilcValueError(
            f"omega must be at least 2 increasing frequencies in [0, pi] rad/sample, got {omega.size} "
            f"from {omega.min():.4g} to {omega.max():.4g}"
        )
    return omega


def _gain_ranges(gain):
    """``gain`` as an array of ``(low, high)`` rows (one row: common to every input)."""
    if isinstance(gain, (str, bytes)):
        raise PilcTypeError(f"gain must be a pair (low, high) or one pair per input, got {gain!r}")
    try:
        array = np.array(gain, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PilcTypeError(f"gain must be a pair (low, high) or one pair per input, got {gain!r}") from exc
    if array.ndim == 0:
        array = np.array([[array, array]])
    elif array.ndim == 1:
        if array.shape != (2,):
            raise PilcValueError(f"gain must be a pair (low, high) or one pair per input, got {gain!r}")
        array = array[None]
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] == 0:
        raise PilcValueError(f"gain must be a pair (low, high) or one pair per input, got {gain!r}")
    if not np.all(np.isfinite(array)) or np.any(array[:, 0] <= 0) or np.any(array[:, 0] > array[:, 1]):
        raise PilcValueError(
            f"gain ranges must be relative factors with 0 < low <= high (e.g. (0.7, 1.3)), got {array.tolist()}"
        )
    return array


def _delay_range(delay):
    if isinstance(delay, (tuple, list, np.ndarray)):
        if len(delay) != 2:
            raise PilcValueError(f"delay must be a number of samples or a pair (min, max), got {delay!r}")
        low, high = (as_int(v, "delay", 0) for v in delay)
    else:
        low = high = as_int(delay, "delay", 0)
    if low > high:
        raise PilcValueError(f"delay must be (min, max) with min <= max, got {delay!r}")
    return low, high


class Uncertainty:
    """An uncertainty set around a design model (module docstring).

    Parameters
    ----------
    gain : (float, float) or sequence of (float, float), default (1, 1)
        Range of the relative gain factor ``k_i``: one pair for every input,
        or one pair per input. ``(1, 1)``: no gain error.
    delay : int or (int, int), default 0
        Range of the unmodelled input delay in samples.
    weight : None, float, array_like or callable, optional
        Bound ``W(w)`` on ``sigma_max(Delta_m(e^{jw}))``: ``None`` (no
        unstructured error), a constant, samples on ``omega``, or a function
        of ``omega`` (rad/sample).
    omega : array_like, optional
        Frequencies (rad/sample, increasing, in ``[0, pi]``) of the weight's
        samples; default 200 points from 1e-3 to pi.
    noise_std : float or array_like, optional
        Expected measurement noise standard deviation, scalar or per output.

    Attributes
    ----------
    gain : ndarray, shape (1 or m_u, 2)
    delay : (int, int)
    omega, weight : ndarray
        The weight's samples.
    noise_std : float, ndarray or None

    Examples
    --------
    >>> unc = Uncertainty(gain=(0.7, 1.3), delay=(0, 2), weight=0.05)
    >>> len(unc.grid(n_inputs=2, points=2))   # 2 x 2 gain corners and the nominal, times 3 delays
    15
    """

    def __init__(self, gain=(1.0, 1.0), delay=0, weight=None, omega=None, noise_std=None):
        self.gain = _gain_ranges(gain)
        self.delay = _delay_range(delay)
        self.omega = _frequencies(omega)
        if weight is None:
            samples = np.zeros_like(self.omega)
        elif callable(weight):
            samples = as_finite_array(weight(self.omega), "weight(omega)", (self.omega.size,))
        elif np.ndim(weight) == 0:
            samples = np.full_like(self.omega, as_float(weight, "weight"))
        else:
            samples = as_finite_array(weight, "weight", (self.omega.size,),
                                      text=f"{self.omega.size} samples, one per frequency of omega")
        if np.any(samples < 0):
            raise PilcValueError(f"weight must be non-negative (a bound on |Delta_m|), got minimum {samples.min():.3g}")
        self.weight = np.asarray(samples, dtype=float)
        if noise_std is not None:
            noise = as_finite_array(noise_std, "noise_std")
            if noise.ndim > 1 or np.any(noise < 0):
                raise PilcValueError(f"noise_std must be a non-negative number or one per output, got {noise_std!r}")
            noise_std = float(noise) if noise.ndim == 0 else noise
        self.noise_std = noise_std

    # The set --------------------------------------------------------------
    @property
    def delays(self):
        """Every delay of the set, in samples."""
        return list(range(self.delay[0], self.delay[1] + 1))

    def gain_ranges(self, n_inputs):
        """``(low, high)`` per input, shape ``(n_inputs, 2)``."""
        n_inputs = as_int(n_inputs, "n_inputs", 1)
        if self.gain.shape[0] == 1:
            return np.repeat(self.gain, n_inputs, axis=0)
        if self.gain.shape[0] != n_inputs:
            raise PilcValueError(f"the uncertainty has gain ranges for {self.gain.shape[0]} inputs, the model {n_inputs}")
        return self.gain.copy()

    def centre(self, n_inputs):
        """The set's centre: ``(gain errors, delay)`` with the mid gains and the (rounded) mid delay."""
        ranges = self.gain_ranges(n_inputs)
        return tuple(float(v) for v in ranges.mean(axis=1) - 1.0), int(round(0.5 * sum(self.delay)))

    def grid(self, n_inputs, points=3, include_nominal=True):
        """Plants of the set on a grid: ``[(gain_errors, delay), ...]``.

        Parameters
        ----------
        n_inputs : int
        points : int
            Gain values per input, evenly spaced from low to high (2: the
            corners). Every delay of the range is included.
        include_nominal : bool
            Add the design model's own gains (``k = 1``, when inside the
            range) if the grid lacks them.

        Returns
        -------
        list of (tuple of float, int)
            Gain errors ``k - 1`` per input (as :class:`pilc.PerturbedPlant`
            takes them) and the delay.
        """
        points = as_int(points, "points", 1)
        ranges = self.gain_ranges(n_inputs)
        axes = [np.linspace(lo, hi, points) if hi > lo else np.array([lo]) for lo, hi in ranges]
        gains = [tuple(float(v) - 1.0 for v in combo) for combo in itertools.product(*axes)]
        nominal = tuple(float(np.clip(0.0, lo - 1.0, hi - 1.0)) for lo, hi in ranges)
        if include_nominal and not any(np.allclose(g, nominal) for g in gains):
            gains = [nominal] + gains
        return [(g, d) for g in gains for d in self.delays]

    def noise_for(self, n_outputs):
        """The expected noise standard deviation per output, shape ``(n_outputs,)`` (zeros without noise)."""
        noise = np.asarray(0.0 if self.noise_std is None else self.noise_std, dtype=float).ravel()
        if noise.size not in (1, n_outputs):
            raise PilcValueError(f"noise_std must be one number or {n_outputs} (one per output of the model), "
                                 f"got {noise.size}")
        return np.broadcast_to(noise, (n_outputs,)).copy()

    def contains(self, gain_error, delay, n_inputs):
        """Whether the structured plant ``(gain_error, delay)`` lies in the set."""
        ranges = self.gain_ranges(n_inputs)
        gain_error = as_real_array(gain_error, "gain_error", "a number or one per input")
        if gain_error.size not in (1, ranges.shape[0]):
            raise PilcValueError(f"gain_error must be one number or {ranges.shape[0]} (one per input), "
                                 f"got {gain_error.size}")
        k = 1.0 + np.broadcast_to(gain_error.ravel(), (ranges.shape[0],))
        return bool(np.all(k >= ranges[:, 0] - 1e-12) and np.all(k <= ranges[:, 1] + 1e-12)
                    and self.delay[0] <= delay <= self.delay[1])

    @staticmethod
    def plant(model, gain_error, delay):
        """``G diag(1 + gain_error) z^-delay`` as a :class:`~pilc.DiscreteModel` (delay as states)."""
        return PerturbedPlant(model, gain_error=gain_error, delay=delay).as_linear()

    def weight_at(self, omega):
        """``W`` at ``omega`` (rad/sample), linear between the stored samples."""
        return np.interp(np.asarray(omega, dtype=float), self.omega, self.weight)

    # Construction from models ---------------------------------------------
    @classmethod
    def from_models(cls, model, reference_model, omega=None, factor=1.0, floor=0.0, monotone=False, **options):
        """The set whose unstructured bound covers ``reference_model`` relative to ``model``.

        ``W(w) = max(floor, factor * sigma_max(Delta(e^{jw})))`` with
        ``Delta = (G_ref - G) G^+`` (:func:`relative_error`), so that
        ``G_ref = (I + Delta) G`` exactly at the sampled frequencies. Use it
        when a higher-fidelity model is known (a reduced model and the full
        one it came from); ``factor`` > 1 leaves room between the samples.

        Parameters
        ----------
        model : DiscreteModel or model
            The design model ``G``.
        reference_model : DiscreteModel or model
            The model the set must contain.
        omega : array_like, optional
        factor : float
            Safety factor on the measured error.
        floor : float
            Smallest bound.
        monotone : bool
            Make the bound non-decreasing in frequency (its running maximum).
        **options
            ``gain``, ``delay``, ``noise_std`` of the constructor.
        """
        factor, floor = as_float(factor, "factor"), as_float(floor, "floor")
        if factor <= 0 or floor < 0:
            raise PilcValueError(f"factor must be positive and floor non-negative, got {factor}, {floor}")
        omega = _frequencies(omega)
        error = relative_error(model, reference_model, omega)
        if monotone:
            error = np.maximum.accumulate(error)
        return cls(weight=np.maximum(factor * error, floor), omega=omega, **options)

    # In the user's own words ----------------------------------------------
    @classmethod
    def default(cls, noise_std=None, omega=None):
        """The set :func:`pilc.robust.tune` uses when none is given: for a model of unknown quality.

        Every input's gain within :data:`DEFAULT_GAIN` (+-30%), up to
        :data:`DEFAULT_DELAY` (one sample) of unmodelled delay, and an
        unstructured bound :func:`default_weight`: 10% at low frequencies,
        100% at 0.3 Nyquist, 200% above 0.6 Nyquist.

        Examples
        --------
        >>> unc = Uncertainty.default()
        >>> unc.delay, [round(float(unc.weight_at(w)), 2) for w in (0.01, 0.3 * np.pi, np.pi)]
        ((0, 1), [0.1, 1.0, 2.0])
        """
        omega = _frequencies(omega)
        return cls(gain=DEFAULT_GAIN, delay=DEFAULT_DELAY, weight=default_weight(omega), omega=omega,
                   noise_std=noise_std)

    @classmethod
    def gain_error(cls, error, **options):
        """"The gain may be off by ``error``" (a fraction, e.g. 0.2 for +-20%): ``gain = (1 - error, 1 + error)``.

        ``error`` may be one number or one per input; ``**options`` go to the constructor.

        Examples
        --------
        >>> Uncertainty.gain_error(0.2).gain.tolist()
        [[0.8, 1.2]]
        """
        errors = np.atleast_1d(as_finite_array(error, "error"))
        if errors.ndim != 1 or np.any(errors < 0) or np.any(errors >= 1):
            raise PilcValueError(f"error must be a fraction in [0, 1) (0.2 for +-20%) or one per input, got {error!r}")
        return cls(gain=[(1.0 - e, 1.0 + e) for e in errors], **options)

    @classmethod
    def delay_up_to(cls, samples, **options):
        """"Up to ``samples`` samples of delay the model does not have": ``delay = (0, samples)``."""
        return cls(delay=(0, as_int(samples, "samples", 0)), **options)

    @classmethod
    def from_data(cls, model, inputs, outputs, factor=2.0, floor=0.01, smoothing=3, omega=None, **options):
        """A bound from recorded data: the model's relative output error per frequency, times ``factor``.

        ``|Y - Y_hat| / |Y_hat|`` per DFT bin of the record (``Y_hat`` the
        model's response to ``inputs``), the largest over ``smoothing``
        neighbouring bins, times ``factor``, non-decreasing, at least
        ``floor`` - the rule of :func:`pilc.robust.identify`. An estimate, not
        a guarantee.

        Parameters
        ----------
        model : model
        inputs : array_like, shape (time, m_u)
        outputs : array_like, shape (time, m_y)
        factor, floor : float
        smoothing : int
        omega : array_like, optional
        **options
            ``gain``, ``delay``, ``noise_std`` of the constructor.
        """
        from pilc.robust.identification import _error_bound

        model = as_discrete_model(model, name="model")
        inputs = as_finite_array(inputs, "inputs", (None, model.n_inputs),
                                 text=f"(time, {model.n_inputs}) inputs applied to the plant")
        outputs = as_finite_array(outputs, "outputs", (inputs.shape[0], model.n_outputs),
                                  text=f"({inputs.shape[0]}, {model.n_outputs}) outputs measured")
        if inputs.shape[0] < 8:
            raise PilcValueError(f"inputs and outputs need at least 8 samples for a bound, got {inputs.shape[0]}")
        factor, floor = as_float(factor, "factor"), as_float(floor, "floor")
        if factor <= 0 or floor < 0:
            raise PilcValueError(f"factor must be positive and floor non-negative, got {factor}, {floor}")
        omega = _frequencies(omega)
        weight = _error_bound(model, inputs, outputs, np.arange(inputs.shape[0]), omega, factor, floor,
                              as_int(smoothing, "smoothing", 1), options.get("noise_std"))
        return cls(weight=weight, omega=omega, **options)

    WORDS = ("default", "gain", "gain_error", "delay", "delay_up_to", "weight", "noise_std", "second_model",
             "second_model_factor")
    """Keys of :meth:`from_words`."""

    @classmethod
    def from_words(cls, words, model=None, build_model=None, where="uncertainty"):
        """The set a table in the user's words describes (experiment files' ``[uncertainty]``, ``pilc tune``).

        Each key adds a set and the result is their :meth:`union`:

        * ``gain = [low, high]`` (or one pair per input), or ``gain_error = 0.2``
          (+-20%, or one per input; :meth:`gain_error`);
        * ``delay = [min, max]``, or ``delay_up_to = 2`` (samples; :meth:`delay_up_to`);
        * ``weight = 0.05``: a constant unstructured bound;
        * ``noise_std``: the measurement noise (number or one per output);
        * ``second_model``: "the load may be 50% heavier" as a second model; the bound covers its
          relative error to ``model`` (:meth:`from_models`, non-decreasing), times
          ``second_model_factor`` (default 1);
        * ``default = true``: start from :meth:`default` and add the rest.

        An empty table is :meth:`default`.

        Parameters
        ----------
        words : dict
            The table.
        model : model, optional
            The design model (needed for ``second_model``).
        build_model : callable, optional
            ``build_model(table, where) -> model`` for a ``second_model`` given as a table (a file's
            ``{tf = ...}``); without it ``second_model`` must be a model.
        where : str
            Names the table in error messages.

        Examples
        --------
        >>> unc = Uncertainty.from_words({"gain_error": 0.2, "delay_up_to": 2})
        >>> unc.gain.tolist(), unc.delay
        ([[0.8, 1.2]], (0, 2))
        """
        if not isinstance(words, dict):
            raise PilcTypeError(f"{where} must be a table (dict) with keys among {list(cls.WORDS)}, "
                                f"got {type(words).__name__}")
        unknown = sorted(set(words) - set(cls.WORDS))
        if unknown:
            raise PilcValueError(f"{where} has unknown key(s) {unknown}; allowed: {list(cls.WORDS)}")
        for one, other in (("gain", "gain_error"), ("delay", "delay_up_to")):
            if one in words and other in words:
                raise PilcValueError(f"{where}: give {one!r} or {other!r}, not both")
        if "second_model_factor" in words and "second_model" not in words:
            raise PilcValueError(f"{where}: second_model_factor needs second_model")
        default = words.get("default", False)
        if not isinstance(default, bool):
            raise PilcTypeError(f"{where}: default must be true or false, got {default!r}")
        if not words or (default and set(words) <= {"default", "noise_std"}):
            return cls.default(noise_std=words.get("noise_std"))
        parts = [cls.default()] if default else []
        if "gain_error" in words:
            parts.append(cls.gain_error(words["gain_error"]))
        if "gain" in words:
            parts.append(cls(gain=words["gain"]))
        if "delay_up_to" in words:
            parts.append(cls.delay_up_to(words["delay_up_to"]))
        if "delay" in words:
            parts.append(cls(delay=words["delay"]))
        if "weight" in words:
            parts.append(cls(weight=words["weight"]))
        if "noise_std" in words:
            parts.append(cls(noise_std=words["noise_std"]))
        if "second_model" in words:
            if model is None:
                raise PilcValueError(f"{where}: second_model needs the design model")
            second = words["second_model"]
            if isinstance(second, dict):
                if build_model is None:
                    raise PilcTypeError(f"{where}: second_model must be a model here, got a table")
                second = build_model(second, f"{where} second_model")
            parts.append(cls.from_models(model, second, factor=words.get("second_model_factor", 1.0),
                                         monotone=True))
        if not parts:
            raise PilcValueError(f"{where} states no set; give at least one of {list(cls.WORDS)}")
        return parts[0].union(*parts[1:])

    def union(self, *others):
        """The smallest set of this form that contains this set and ``others``.

        Gain ranges and delay ranges are joined; the bound is the largest of
        the bounds (on this set's frequencies); the noise is the largest.
        State each thing you know on its own and join them::

            Uncertainty.gain_error(0.2).union(Uncertainty.delay_up_to(2),
                                              Uncertainty.from_models(G, G_heavy_load, factor=1.5))
        """
        sets = (self,) + others
        for other in others:
            if not isinstance(other, Uncertainty):
                raise PilcTypeError(f"union takes pilc.robust.Uncertainty sets, got {type(other).__name__}")
        rows = {s.gain.shape[0] for s in sets}
        if len(rows) > 2 or (len(rows) == 2 and 1 not in rows):
            raise PilcValueError(f"the sets have gain ranges for different numbers of inputs: {sorted(rows)}")
        n = max(rows)
        gains = np.stack([np.repeat(s.gain, n, axis=0) if s.gain.shape[0] == 1 else s.gain for s in sets])
        gain = np.column_stack([gains[:, :, 0].min(axis=0), gains[:, :, 1].max(axis=0)])
        delay = (min(s.delay[0] for s in sets), max(s.delay[1] for s in sets))
        weight = np.max([s.weight_at(self.omega) for s in sets], axis=0)
        noises = [s.noise_std for s in sets if s.noise_std is not None]
        noise = None if not noises else np.max(np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in noises]),
                                                axis=0)
        if noise is not None and noise.ndim == 0:
            noise = float(noise)
        return Uncertainty(gain=gain, delay=delay, weight=weight, omega=self.omega, noise_std=noise)

    def scaled(self, gain_factor=1.0, delay_factor=1):
        """This set with its gain range ``gain_factor`` times as wide about its centre (low end kept above 0.05)
        and its largest delay ``delay_factor`` times as large (the bound and noise kept).

        :func:`pilc.robust.tune` checks that trial 1 stays stable on ``scaled(1.5, 2)``.
        """
        gain_factor = as_float(gain_factor, "gain_factor")
        if gain_factor < 1:
            raise PilcValueError(f"gain_factor must be at least 1, got {gain_factor}")
        delay_factor = as_int(delay_factor, "delay_factor", 1)
        centre = self.gain.mean(axis=1, keepdims=True)
        gain = centre + gain_factor * (self.gain - centre)
        gain[:, 0] = np.maximum(gain[:, 0], 0.05)
        return Uncertainty(gain=gain, delay=(self.delay[0], delay_factor * self.delay[1]), weight=self.weight,
                           omega=self.omega, noise_std=self.noise_std)

    # Data -----------------------------------------------------------------
    def to_dict(self):
        """The set as JSON types (``from_dict`` reads it back)."""
        noise = self.noise_std
        return {
            "gain": self.gain.tolist(),
            "delay": list(self.delay),
            "omega": self.omega.tolist(),
            "weight": self.weight.tolist(),
            "noise_std": noise.tolist() if isinstance(noise, np.ndarray) else noise,
        }

    @classmethod
    def from_dict(cls, data):
        """The set stored by :meth:`to_dict`."""
        if not isinstance(data, dict):
            raise PilcTypeError(f"an Uncertainty dict is needed, got {type(data).__name__}")
        unknown = set(data) - {"gain", "delay", "omega", "weight", "noise_std"}
        if unknown:
            raise PilcValueError(f"unknown Uncertainty key(s) {sorted(unknown)}")
        return cls(gain=data.get("gain", (1.0, 1.0)), delay=data.get("delay", (0, 0)),
                   weight=data.get("weight"), omega=data.get("omega"), noise_std=data.get("noise_std"))

    def describe(self):
        """A short description (stored with results): the ranges and the weight's extremes."""
        return {"gain": self.gain.tolist(), "delay": list(self.delay),
                "weight_min": float(self.weight.min()), "weight_max": float(self.weight.max()),
                "noise_std": self.to_dict()["noise_std"]}

    def __repr__(self):
        return (f"Uncertainty(gain={self.gain.tolist()}, delay={self.delay}, "
                f"weight in [{self.weight.min():.3g}, {self.weight.max():.3g}], noise_std={self.to_dict()['noise_std']})")


def relative_error(model, reference_model, omega):
    """``sigma_max((G_ref - G) G^+)`` at each frequency: the output multiplicative error of ``model``.

    Parameters
    ----------
    model, reference_model : model
        Same numbers of inputs and outputs.
    omega : array_like
        Frequencies in rad/sample.

    Returns
    -------
    ndarray, shape (len(omega),)
    """
    model = as_discrete_model(model, name="model")
    reference_model = as_discrete_model(reference_model, name="reference_model")
    if (model.n_inputs, model.n_outputs) != (reference_model.n_inputs, reference_model.n_outputs):
        raise PilcValueError(
            f"model has {model.n_inputs} input(s) / {model.n_outputs} output(s), reference_model "
            f"{reference_model.n_inputs} / {reference_model.n_outputs}"
        )
    G = frequency_response(model, omega)
    G_ref = frequency_response(reference_model, omega)
    return np.array([np.linalg.norm((G_ref[i] - G[i]) @ np.linalg.pinv(G[i]), 2) for i in range(len(G))])
