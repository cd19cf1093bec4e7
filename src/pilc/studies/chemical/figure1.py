"""Figure 1 of Sec. 5, the disturbance and the reference, as pilc reads them.

The paper describes its two signals in one sentence each and shows them only
as Figure 1: the disturbance is "a filtered square wave signal corrupted with
zero-mean normally distributed white noise with variance 0.005", the
reference "a combination of ramp signals and constants". Neither where the
disturbance acts nor the amplitudes, the period, the filter or the trial
start are stated, so every simulation of Sec. 5 rests on a reading of them.
A :class:`DisturbanceReading` is one reading, as data; :data:`READINGS` holds
the named ones and :data:`DEFAULT_READING` the one the evidence selects
(``docs/reproduction.md``: the six published E values, the ratio 7.5 and
E_2 / E_1 = 0.78).

The reading decides

* the side: the disturbance is added to the plant input or to its output;
* the noise: white noise added after the filter, ``d = F(s) + w``, or
  passed through it with the square wave, ``d = F(s + w)``
  (:func:`pilc.signals.generators.filtered_square`);
* the start of the disturbance's filter: at zero, or already at the
  square wave's level (the disturbance has been acting before ``t = 0``);
* what happens between trials: every trial sees the same disturbance from
  the zero state (``"reset"``), or the disturbance keeps acting and every
  trial after the first starts at rest under it (``"rest"``,
  :func:`pilc.signals.generators.per_trial_from_rest`);
* whether the noise repeats (one realisation per seed, as the paper's E_k
  that settle to four digits imply) or is drawn anew on every trial;
* the wave's amplitude, period and filter time constant, and a scale of the
  reference knots :data:`REFERENCE_KNOTS`.

A reading whose numbers were chosen to match the paper's published E values
names them in ``fitted``: it is a reconstruction, not a prediction.
"""

from dataclasses import dataclass, field, replace

import numpy as np

from pilc._validation import as_choice, as_positive
from pilc.errors import PilcValueError
from pilc.signals.generators import NOISE_PLACES, filtered_square, per_trial_from_rest, piecewise_linear

__all__ = [
    "DT",
    "DURATION",
    "REFERENCE_KNOTS",
    "SQUARE_AMPLITUDE",
    "SQUARE_PERIOD",
    "FILTER_TIME_CONSTANT",
    "NOISE_VARIANCE",
    "DisturbanceReading",
    "READINGS",
    "DEFAULT_READING",
    "as_reading",
]

DT = 0.25
"""Sampling interval (s)."""

DURATION = 100.0
"""Trial length (s); 400 samples."""

REFERENCE_KNOTS = ((0.0, 0.0), (20.0, 1.0), (45.0, 1.0), (65.0, 0.5), (100.0, 0.5))
"""(time in s, value) knots of the piecewise-linear reference: ramp, constant, ramp, constant."""

SQUARE_AMPLITUDE = 0.1
"""Amplitude of the square wave before any fit (not stated in the paper)."""

SQUARE_PERIOD = 40.0
"""Period of the square wave in s (not stated in the paper)."""

FILTER_TIME_CONSTANT = 5.0
"""Time constant in s of the disturbance's low-pass ``1 / (tau s + 1)`` before any fit (not stated)."""

NOISE_VARIANCE = 0.005
"""Variance of the white noise (stated in Sec. 5)."""

SIDES = ("input", "output")
FILTER_STARTS = ("zero", "steady")
BETWEEN_TRIALS = ("reset", "rest")
_FITTABLE = ("amplitude", "period", "time_constant", "reference_scale")


@dataclass(frozen=True)
class DisturbanceReading:
    """One reading of Figure 1: where and how the disturbance acts, and the reference's scale.

    Attributes
    ----------
    name : str
        Label (the key in :data:`READINGS` for a named reading).
    side : {"input", "output"}
        The disturbance is added to the plant input or to the plant output.
    noise : {"after", "filtered"}
        White noise added after the low-pass, or passed through it.
    filter_start : {"zero", "steady"}
        The low-pass starts at zero, or at the square wave's first level.
    between_trials : {"reset", "rest"}
        Every trial sees the same disturbance (``"reset"``), or the
        disturbance keeps acting and trials after the first start at rest
        under it (``"rest"``).
    new_noise_each_trial : bool
        Draw the white noise anew on every trial (from ``(seed, trial)``)
        instead of repeating the seed's realisation.
    amplitude, period, time_constant : float
        The square wave's amplitude and period (s), the low-pass time constant (s).
    noise_variance : float
        Variance of the white noise.
    reference_scale : float
        Factor on the values of :data:`REFERENCE_KNOTS`.
    fitted : tuple of str
        The attributes whose values were fitted to the paper's E values
        (empty: nothing fitted).
    description : str
    """

    name: str
    side: str = "output"
    noise: str = "filtered"
    filter_start: str = "steady"
    between_trials: str = "rest"
    new_noise_each_trial: bool = False
    amplitude: float = SQUARE_AMPLITUDE
    period: float = SQUARE_PERIOD
    time_constant: float = FILTER_TIME_CONSTANT
    noise_variance: float = NOISE_VARIANCE
    reference_scale: float = 1.0
    fitted: tuple = ()
    description: str = field(default="", compare=False)

    def __post_init__(self):
        as_choice(self.side, "side", SIDES)
        as_choice(self.noise, "noise", NOISE_PLACES)
        as_choice(self.filter_start, "filter_start", FILTER_STARTS)
        as_choice(self.between_trials, "between_trials", BETWEEN_TRIALS)
        for name in ("period", "time_constant", "reference_scale"):
            as_positive(getattr(self, name), name)
        unknown = [name for name in self.fitted if name not in _FITTABLE]
        if unknown:
            raise PilcValueError(f"fitted must name attributes among {list(_FITTABLE)}, got {unknown}")

    @property
    def is_fitted(self):
        """Whether any value of the reading was fitted to the paper's numbers."""
        return bool(self.fitted)

    def with_changes(self, **changes):
        """A copy with some attributes replaced (validated again).

        Parameters
        ----------
        **changes
            Attribute values.
        """
        return replace(self, **changes)

    def reference_knots(self):
        """:data:`REFERENCE_KNOTS` with the values scaled by ``reference_scale``."""
        return tuple((t, self.reference_scale * value) for t, value in REFERENCE_KNOTS)

    def reference(self, dt=DT, duration=DURATION):
        """The reference, shape ``(n_samples, 1)``.

        Parameters
        ----------
        dt, duration : float
            Seconds.
        """
        return piecewise_linear(dt, duration, self.reference_knots())

    def trial_disturbance(self, seed=0, dt=DT, duration=DURATION, trial=1):
        """The disturbance that trial ``trial`` would meet from the zero state, shape ``(n_samples, 1)``.

        Parameters
        ----------
        seed : int
            Seed of the white noise.
        dt, duration : float
            Seconds.
        trial : int
            1-based; matters only with ``new_noise_each_trial``.
        """
        noise_seed = (seed, trial) if self.new_noise_each_trial else seed
        return filtered_square(dt, duration, self.amplitude, self.period, self.time_constant,
                               self.noise_variance, noise=self.noise, seed=noise_seed, start=self.filter_start)

    def disturbance(self, seed, n_trials, dt=DT, duration=DURATION):
        """The disturbance of every trial, as :func:`pilc.simulate_trials` takes it.

        Parameters
        ----------
        seed : int
        n_trials : int
        dt, duration : float
            Seconds.

        Returns
        -------
        ndarray
            ``(time, 1)`` when every trial sees the same disturbance, else
            ``(trial, time, 1)``.
        """
        if not self.new_noise_each_trial:
            first = self.trial_disturbance(seed, dt, duration)
            return first if self.between_trials == "reset" else per_trial_from_rest(first, n_trials)
        trials = np.stack([self.trial_disturbance(seed, dt, duration, k) for k in range(1, n_trials + 1)])
        if self.between_trials == "rest":
            trials[1:] -= trials[1:, :1]
        return trials

    def simulation_inputs(self, seed, n_trials, dt=DT, duration=DURATION):
        """``{"input_disturbance": d}`` or ``{"output_disturbance": d}`` for :func:`pilc.simulate_trials`.

        Parameters
        ----------
        seed : int
        n_trials : int
        dt, duration : float
            Seconds.
        """
        return {f"{self.side}_disturbance": self.disturbance(seed, n_trials, dt, duration)}

    def summary(self):
        """One line: side, noise, start, between trials, the numbers, and what was fitted."""
        noise = "noise through the filter" if self.noise == "filtered" else "noise added after the filter"
        fresh = " (new noise every trial)" if self.new_noise_each_trial else ""
        start = "filter settled at t = 0" if self.filter_start == "steady" else "filter from zero at t = 0"
        between = ("acting between trials (trials 2, 3, ... start at rest under it)"
                   if self.between_trials == "rest" else "the same disturbance on every trial")
        numbers = (f"A = {self.amplitude:g}, period {self.period:g} s, tau = {self.time_constant:g} s, "
                   f"reference x {self.reference_scale:g}")
        fitted = f"; fitted to the paper's E: {', '.join(self.fitted)}" if self.fitted else "; nothing fitted"
        return f"{self.side} side, {noise}{fresh}, {start}, {between}; {numbers}{fitted}"


READINGS = {
    "output-fitted": DisturbanceReading(
        "output-fitted", amplitude=0.1153, time_constant=1.538, reference_scale=3.034,
        fitted=("amplitude", "time_constant", "reference_scale"),
        description="output side, noise through the filter, acting before trial 1 and between trials; "
                    "amplitude, filter time constant and reference scale fitted to the paper's six seed-0 "
                    "E values (a reconstruction)",
    ),
    "output": DisturbanceReading(
        "output",
        description="the structure of output-fitted with the unfitted numbers (amplitude 0.1, "
                    "tau = 5 s, reference as REFERENCE_KNOTS)",
    ),
    "input": DisturbanceReading(
        "input", side="input", noise="after", filter_start="zero", between_trials="reset",
        description="pilc's first reading: input side, noise after the filter, the same disturbance "
                    "on every trial from the zero state",
    ),
}
"""The named readings (``pilc reproduce chemical --disturbance NAME``); docs/reproduction.md compares them."""

DEFAULT_READING = "output-fitted"
"""The reading that reproduces the paper's numbers (docs/reproduction.md)."""


def as_reading(reading):
    """A :class:`DisturbanceReading` from a name of :data:`READINGS` or a reading.

    Parameters
    ----------
    reading : str or DisturbanceReading
    """
    if isinstance(reading, DisturbanceReading):
        return reading
    return READINGS[as_choice(reading, "disturbance", tuple(READINGS))]
