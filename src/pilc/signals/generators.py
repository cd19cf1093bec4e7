"""Reference and disturbance generators: the signals an experiment names in its file.

Every generator returns a ``(time, channel)`` array sampled at ``dt`` over
``duration`` seconds (``round(duration / dt)`` samples, or ``+ 1`` with
``include_end``). Per-channel parameters may be given as one value or one per
channel.

* :func:`sine` - ``offset + amplitude sin(2 pi frequency t + phase)``.
* :func:`piecewise_linear` - straight lines through ``(time, value)`` knots
  (ramps and constants, as the chemical study's reference).
* :func:`step` - ``size`` from ``time`` on.
* :func:`filtered_square` - a square wave through a first-order low-pass,
  with white noise added after the filter or passed through it (the chemical
  study's disturbance), seeded.
* :func:`per_trial_from_rest` - the disturbance of every trial when it keeps
  acting between trials and each trial after the first starts at rest.
"""

import numbers

import numpy as np

from pilc._validation import as_choice, as_finite_array, as_float, as_int, as_per_item, as_positive
from pilc.errors import PilcTypeError, PilcValueError

__all__ = ["sample_times", "sine", "piecewise_linear", "step", "filtered_square", "first_order_filter",
           "per_trial_from_rest", "NOISE_PLACES"]

NOISE_PLACES = ("after", "filtered")
"""Where :func:`filtered_square` adds its white noise: after the filter, or before it (filtered with the wave)."""


MAX_SAMPLES = 100_000_000
"""Most samples a generated trial may have."""

MAX_CHANNELS = 10_000
"""Most channels a generated signal may have."""


def sample_times(dt, duration, include_end=False):
    """``0, dt, 2 dt, ...``: ``round(duration / dt)`` samples, one more with ``include_end``.

    Parameters
    ----------
    dt, duration : float
        Seconds, positive.
    include_end : bool
        Also sample ``t = duration``.
    """
    dt = as_positive(dt, "dt")
    duration = as_positive(duration, "duration")
    ratio = duration / dt
    if not ratio <= MAX_SAMPLES:
        raise PilcValueError(
            f"duration {duration:g} s at dt = {dt:g} s gives {ratio:.3g} samples, more than pilc's limit of "
            f"{MAX_SAMPLES:.0e} per trial"
        )
    n_samples = int(round(ratio)) + (1 if include_end else 0)
    if n_samples < 2:
        raise PilcValueError(f"duration {duration:g} s at dt = {dt:g} s gives fewer than 2 samples")
    return np.arange(n_samples) * dt


def _channels(values, name, n_channels):
    return as_per_item(values, name, n_channels)


def sine(dt, duration, frequency, amplitude=1.0, phase=0.0, offset=0.0, channels=1, include_end=False):
    """``offset + amplitude sin(2 pi frequency t + phase)`` per channel.

    Parameters
    ----------
    dt, duration : float
        Sampling interval and length, seconds.
    frequency : float or sequence
        Hz, positive.
    amplitude, phase, offset : float or sequence
        Amplitude, phase (rad) and offset per channel.
    channels : int
        Number of channels when every parameter is a scalar.
    include_end : bool
        Also sample ``t = duration``.

    Returns
    -------
    ndarray, shape (time, channels)

    Examples
    --------
    >>> sine(0.25, 1.0, frequency=1.0).ravel().round(12).tolist()
    [0.0, 1.0, 0.0, -1.0]
    """
    n_channels = max(as_int(channels, "channels", 1, maximum=MAX_CHANNELS), *(np.size(v) for v in (frequency, amplitude, phase, offset)))
    t = sample_times(dt, duration, include_end)[:, None]
    frequency = _channels(frequency, "frequency", n_channels)
    if np.any(frequency <= 0) or not np.all(np.isfinite(frequency)):
        raise PilcValueError(f"frequency must be positive (Hz), got {frequency.tolist()}")
    values = [_channels(v, name, n_channels) for v, name in ((amplitude, "amplitude"), (phase, "phase"),
                                                             (offset, "offset"))]
    for value, name in zip(values, ("amplitude", "phase", "offset")):
        if not np.all(np.isfinite(value)):
            raise PilcValueError(f"{name} must be finite")
    amplitude, phase, offset = values
    return offset + amplitude * np.sin(2.0 * np.pi * frequency * t + phase)


def piecewise_linear(dt, duration, knots, include_end=False):
    """Straight lines through ``(time, value)`` knots, constant beyond the first and last.

    Parameters
    ----------
    dt, duration : float
        Seconds.
    knots : array_like, shape (n, 2) or (channels, n, 2), or a list of (n_i, 2) per channel
        ``(time in s, value)`` pairs with increasing times.
    include_end : bool
        Also sample ``t = duration``.

    Returns
    -------
    ndarray, shape (time, channels)

    Examples
    --------
    >>> piecewise_linear(1.0, 4.0, [[0, 0], [2, 1], [4, 1]]).ravel().tolist()
    [0.0, 0.5, 1.0, 1.0]
    """
    if knots is None or isinstance(knots, (str, bytes, numbers.Number)) or (
            isinstance(knots, np.ndarray) and knots.ndim == 0):
        raise PilcTypeError(f"knots must be (time, value) pairs shaped (n, 2), or one such list per channel, "
                            f"got {knots!r}")
    try:
        array = as_finite_array(knots, "knots")
        channels = [array] if array.ndim == 2 else list(array)
    except PilcTypeError:  # ragged: one list of pairs per channel
        channels = [as_finite_array(channel, f"knots[{i}]") for i, channel in enumerate(knots)]
    for channel in channels:
        if channel.ndim != 2 or channel.shape[1] != 2 or channel.shape[0] < 1:
            raise PilcValueError(
                f"knots must be (time, value) pairs, shaped (n, 2) or one such list per channel, got {channel.shape}")
        if np.any(np.diff(channel[:, 0]) <= 0):
            raise PilcValueError("knots: the times (first column) must increase")
    knots = channels
    t = sample_times(dt, duration, include_end)
    return np.column_stack([np.interp(t, channel[:, 0], channel[:, 1]) for channel in knots])


def step(dt, duration, size=1.0, time=0.0, channels=1, include_end=False):
    """``size`` per channel from ``time`` (s) on, zero before.

    Parameters
    ----------
    dt, duration : float
        Seconds.
    size, time : float or sequence
        Step size and instant per channel.
    channels : int
        Number of channels when both are scalars.
    include_end : bool
        Also sample ``t = duration``.

    Returns
    -------
    ndarray, shape (time, channels)
    """
    n_channels = max(as_int(channels, "channels", 1, maximum=MAX_CHANNELS), np.size(size), np.size(time))
    t = sample_times(dt, duration, include_end)[:, None]
    size, time = _channels(size, "size", n_channels), _channels(time, "time", n_channels)
    if not (np.all(np.isfinite(size)) and np.all(np.isfinite(time))):
        raise PilcValueError("step size and time must be finite")
    return np.where(t >= time - 1e-12, size, 0.0)


def first_order_filter(signal, dt, time_constant, initial=0.0):
    """The zero-order-hold discretisation of ``1 / (time_constant s + 1)`` applied along time.

    ``x(p+1) = a x(p) + (1 - a) w(p)`` with ``a = exp(-dt / time_constant)``
    and output ``x(p)``, starting at ``initial``.

    Parameters
    ----------
    signal : ndarray, shape (time, channel)
    dt, time_constant : float
        Seconds.
    initial : float or sequence
        The filter's value at the first sample.
    """
    signal = as_finite_array(signal, "signal")
    if signal.ndim == 0:
        raise PilcValueError("signal must be shaped (time,) or (time, channel), got a scalar")
    pole = np.exp(-as_positive(dt, "dt") / as_positive(time_constant, "time_constant"))
    initial = as_finite_array(initial, "initial")
    try:
        state = np.broadcast_to(initial, signal.shape[1:]).copy()
    except ValueError as exc:
        raise PilcValueError(f"initial must be a number or one value per channel {signal.shape[1:]}, "
                             f"got shape {initial.shape}") from exc
    out = np.empty_like(signal)
    for p in range(signal.shape[0]):
        out[p] = state
        state = pole * state + (1.0 - pole) * signal[p]
    return out


def filtered_square(dt, duration, amplitude, period, time_constant, noise_variance=0.0, noise="after", seed=0,
                    start="zero", channels=1, include_end=False):
    """A square wave through a first-order low-pass, plus seeded white noise.

    ``d = F(square) + n`` with ``noise="after"``, or ``d = F(square + n)`` with
    ``noise="filtered"``; ``F`` is :func:`first_order_filter` and ``n`` white
    Gaussian noise of ``noise_variance``. The square wave is ``+amplitude``
    for the first half of each period, ``-amplitude`` for the second.

    Parameters
    ----------
    dt, duration : float
        Seconds.
    amplitude, period, time_constant : float
        The wave's amplitude and period (s) and the filter's time constant (s).
    noise_variance : float
        Variance of the white noise (0: none).
    noise : {"after", "filtered"}
        Where the noise enters (module docstring).
    seed : int
        Seed of the noise (``numpy.random.default_rng(seed).normal``).
    start : {"zero", "steady"}
        The filter starts at 0 (``"zero"``) or already at the wave's first
        value (``"steady"``: the disturbance has been acting before ``t = 0``).
    channels : int
        Number of channels (each its own noise).
    include_end : bool
        Also sample ``t = duration``.

    Returns
    -------
    ndarray, shape (time, channels)
    """
    noise = as_choice(noise, "noise", NOISE_PLACES)
    start = as_choice(start, "start", ("zero", "steady"))
    amplitude = as_float(amplitude, "amplitude")
    period = as_positive(period, "period")
    variance = as_float(noise_variance, "noise_variance")
    if variance < 0:
        raise PilcValueError(f"noise_variance must be >= 0, got {variance}")
    n_channels = as_int(channels, "channels", 1, maximum=MAX_CHANNELS)
    seed = as_int(seed, "seed", 0)
    t = sample_times(dt, duration, include_end)
    square = amplitude * np.sign(np.sin(2.0 * np.pi * t / period) + 1e-12)
    square = np.repeat(square[:, None], n_channels, axis=1)
    white = np.random.default_rng(seed).normal(0.0, np.sqrt(variance), (t.size, n_channels)) if variance else 0.0
    initial = square[0] if start == "steady" else 0.0
    if noise == "after":
        return first_order_filter(square, dt, time_constant, initial) + white
    return first_order_filter(square + white, dt, time_constant, initial)


def per_trial_from_rest(signal, n_trials):
    """A disturbance that keeps acting across trials, as the zero-state trials see it.

    Every trial starts from the zero state and meets ``d`` on trial 1 and
    ``d - d(0)`` on every later trial: the disturbance's starting offset
    ``d(0)`` is met once, on trial 1, and is compensated before the later
    trials begin. Every law sees the same sequence.

    The physical picture is a loop that stays closed between trials: the
    disturbance acts before, during and after the trials, trial 1 starts
    from the zero state (so it meets the offset ``d(0)``), and after each
    trial the loop brings the plant back to rest at its starting output under
    the disturbance. For a linear plant, a reference with ``r(0) = 0`` and a
    law whose along-the-trial feedback integrates (``D(1) = 0``, so the
    constant input that holds the rest does not enter it), a trial that
    starts at rest equals a zero-state trial with ``d - d(0)``. A law
    without such feedback cannot hold the rest by itself; for it the
    sequence is a disturbance whose offset changes once, after trial 1.

    Parameters
    ----------
    signal : array_like, shape (time, channel)
        The disturbance ``d`` of trial 1.
    n_trials : int

    Returns
    -------
    ndarray, shape (n_trials, time, channel)
        ``d`` for trial 1, ``d - d(0)`` for every later trial.

    Examples
    --------
    >>> per_trial_from_rest([[0.5], [0.75]], 3)[:, :, 0].tolist()
    [[0.5, 0.75], [0.0, 0.25], [0.0, 0.25]]
    """
    signal = as_finite_array(signal, "signal")
    if signal.ndim == 1:
        signal = signal[:, None]
    if signal.ndim != 2 or signal.shape[0] < 1:
        raise PilcValueError(f"signal must be shaped (time, channel), got {signal.shape}")
    n_trials = as_int(n_trials, "n_trials", 1)
    trials = np.repeat((signal - signal[0])[None], n_trials, axis=0)
    trials[0] = signal
    return trials
