"""Disturbances that change from trial to trial, beside a part that repeats.

ILC learns what repeats; along-the-trial feedback is for what does not. A
scenario that tells the two apart needs both: :func:`non_repeating` adds to
a repeating disturbance (the same on every trial) a new realisation per
trial of a step of random size at a random time, through a first-order
low-pass (a load that changes, a part of another weight). The result is a
``(trial, time, channel)`` array, the per-trial form
:func:`pilc.simulate_trials` and :class:`pilc.Experiment` take.
"""

import numpy as np
import scipy.signal

from pilc._validation import as_finite_array, as_float, as_int, as_per_item
from pilc.errors import PilcValueError

__all__ = ["random_steps", "non_repeating"]


def _low_pass(signal, time_constant):
    """First-order low-pass of unit DC gain with ``time_constant`` in samples (0: none), along axis -2."""
    if time_constant == 0:
        return signal
    pole = np.exp(-1.0 / time_constant)
    return scipy.signal.lfilter([1.0 - pole], [1.0, -pole], signal, axis=-2)


def random_steps(n_trials, n_samples, n_channels, std, time_constant=0.0, seed=0):
    """One step per trial and channel, of size ``N(0, std^2)`` at a uniformly random sample, low-pass filtered.

    Parameters
    ----------
    n_trials, n_samples, n_channels : int
    std : float or sequence of float
        Standard deviation of the step size, per channel, >= 0.
    time_constant : float
        Of the first-order low-pass, in samples (0: a sharp step).
    seed : int

    Returns
    -------
    ndarray, shape (n_trials, n_samples, n_channels)
    """
    n_trials = as_int(n_trials, "n_trials", 1)
    n_samples = as_int(n_samples, "n_samples", 1)
    n_channels = as_int(n_channels, "n_channels", 1)
    std = as_per_item(std, "std", n_channels)
    if not np.all(np.isfinite(std)) or np.any(std < 0):
        raise PilcValueError(f"std must be non-negative and finite, got {std.tolist()}")
    time_constant = as_float(time_constant, "time_constant")
    if time_constant < 0:
        raise PilcValueError(f"time_constant must be non-negative (samples), got {time_constant}")
    rng = np.random.default_rng(as_int(seed, "seed", 0))
    steps = np.zeros((n_trials, n_samples, n_channels))
    for k in range(n_trials):
        for j in range(n_channels):
            start = rng.integers(0, n_samples)
            steps[k, start:, j] = rng.normal(0.0, std[j])
    return _low_pass(steps, time_constant)


def non_repeating(repeating, n_trials, step_std, time_constant=0.0, seed=0):
    """``repeating`` on every trial plus :func:`random_steps` (a new realisation per trial).

    Parameters
    ----------
    repeating : array_like, shape (time, channel)
        The part that repeats (zeros for none).
    n_trials : int
    step_std : float or sequence of float
        Step size standard deviation per channel.
    time_constant : float
        Low-pass of the steps, in samples.
    seed : int
        Seed of the steps.

    Returns
    -------
    ndarray, shape (n_trials, time, channel)
    """
    repeating = as_finite_array(repeating, "repeating")
    if repeating.ndim == 1:
        repeating = repeating[:, None]
    if repeating.ndim != 2:
        raise PilcValueError(f"repeating must be shaped (time, channel), got shape {repeating.shape}")
    n_samples, n_channels = repeating.shape
    return repeating[None] + random_steps(n_trials, n_samples, n_channels, step_std, time_constant, seed)
