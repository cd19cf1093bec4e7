"""The one trial loop of the step protocol, and the one place a run's disturbances and noise are made.

:func:`run_trial` runs one trial of a law's step API against a plant seen
through two calls, ``reset(trial) -> Reply`` (``y(0)``) and
``exchange(sample, u) -> Reply`` (``y(p + 1)``)::

    reply = plant.reset(k);  law.start_trial();  monitor.begin(reply)
    for p in range(T):
        y = monitor.measurement(p, reply)          (check, record; None stops)
        u = monitor.input(p, law.step(y, r(p)))    (check, record; None stops)
        reply = monitor.exchange(plant, p, u)      (the plant moves; None stops)
    law.end_trial() if monitor.learn() else law.abort_trial()

The simulator's step path (:func:`pilc.simulate_trials` with a plant the
compiled kernel cannot run) and the machine runner
(:func:`pilc.machine.run_trials`) both call it; they differ only in their
``monitor`` (the simulator records and stops at the divergence limit, the
runner paces, times and applies its fault policy) and in the plant (a
:class:`TrialPlant` here, any :class:`~pilc.machine.plant_io.PlantIO` there).

:class:`TrialSignals` holds a run's input and output disturbances and its
measurement noise; :class:`TrialPlant` is a :class:`~pilc.lti.plants.Plant` with them::

    y(p)   = plant.output() + output_disturbance(p)        (Reply.true_output)
    ym(p)  = y(p) + noise_k(p)                            (Reply.output)
    plant.advance(u(p) + input_disturbance(p))

Noise of trial ``k`` is block ``k`` of
``numpy.random.default_rng(seed).standard_normal((n_trials, T, m_y)) * std``,
whether the blocks are drawn at once (the compiled path) or one trial at a
time (a machine campaign, which may resume at any trial).
"""

import numbers
import threading
from dataclasses import dataclass

import numpy as np

from pilc._validation import as_int, as_real_array, as_signal
from pilc.engine.kernels import STOP_INPUT, STOP_OUTPUT
from pilc.errors import PilcTypeError, PilcUsageError, PilcValueError
from pilc.lti.plants import as_plant

__all__ = ["Reply", "TrialSignals", "TrialPlant", "Recorder", "run_trial", "run_steps", "as_noise_std",
           "trial_signal", "seed_value"]


@dataclass(frozen=True)
class Reply:
    """A plant's answer to ``reset`` or ``exchange``.

    Attributes
    ----------
    output : ndarray, shape (m_y,)
        The measurement (may be NaN or out of range: the caller checks it).
    resends : int
        Requests sent again before this reply came (0 for a Python object).
    true_output : ndarray or None
        The noise-free output, where the plant knows it (a simulation).
    """

    output: np.ndarray
    resends: int = 0
    true_output: object = None


def run_trial(law, plant, reference, trial, monitor):
    """Run trial ``trial`` (0-based) of ``law``'s step API on ``plant``, sample by sample (module docstring).

    Parameters
    ----------
    law : ILCLaw
    plant : object with ``reset(trial) -> Reply`` and ``exchange(sample, u) -> Reply``
    reference : ndarray, shape (T, m_y)
    trial : int
    monitor : object
        ``begin(reply)``, ``measurement(p, reply)``, ``input(p, u)``,
        ``exchange(plant, p, u)`` and ``learn()``; any of the middle three
        returns ``None`` to stop the trial.

    Returns
    -------
    bool
        Whether the law learned from the trial (``end_trial``) or discarded it
        (``abort_trial``). An exception from the law, the plant or the
        monitor discards the trial and propagates.
    """
    reply = plant.reset(trial)
    law.start_trial()
    try:
        monitor.begin(reply)  # after start_trial: a runner's clock starts once the law is ready
        for p in range(reference.shape[0]):
            y = monitor.measurement(p, reply)
            if y is None:
                break
            u = monitor.input(p, law.step(y, reference[p]))
            if u is None:
                break
            reply = monitor.exchange(plant, p, u)
            if reply is None:
                break
        learn = monitor.learn()
    except BaseException:
        law.abort_trial()
        raise
    if learn:
        law.end_trial()
    else:
        law.abort_trial()
    return learn


# Disturbances and noise --------------------------------------------------------------------------
def trial_signal(value, name, n_samples, n_channels, n_trials=None):
    """A disturbance as ``(trial, time, channel)``: ``(1, T, ch)`` repeated on every trial, or one per trial.

    ``n_trials`` (when known) is the number of trials a per-trial
    disturbance must have.
    """
    if value is None:
        return np.zeros((1, n_samples, n_channels))
    array = as_real_array(value, name, "a real array shaped (time, channel) or (trial, time, channel)")
    if array.ndim == 3:
        if n_trials is not None and array.shape[0] != n_trials:
            raise PilcValueError(f"{name} given per trial must have {n_trials} trials, got {array.shape[0]}")
        return np.stack([as_signal(a, name, n_channels, n_samples) for a in array])
    return as_signal(array, name, n_channels, n_samples)[None]


def as_noise_std(value, n_outputs):
    """``noise_std`` as one non-negative standard deviation per output (zeros for ``None``)."""
    if value is None:
        return np.zeros(n_outputs)
    if type(value) is float and value >= 0.0 and value != np.inf:
        return np.full(n_outputs, value)
    message = f"noise_std must be a non-negative scalar or {n_outputs} values (one per output), got {value!r}"
    std = np.array(as_real_array(value, "noise_std", f"a non-negative scalar or {n_outputs} values"))
    if std.ndim == 0:
        std = np.full(n_outputs, float(std))
    if std.shape != (n_outputs,) or not np.all(np.isfinite(std)) or np.any(std < 0):
        raise PilcValueError(message)
    return std


def seed_value(value):
    """``seed``: ``None``, an integer >= 0 or a ``numpy.random.Generator``."""
    if value is None or isinstance(value, np.random.Generator):
        return value
    allowed = "None, an integer >= 0 or a numpy.random.Generator"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise PilcTypeError(f"seed must be {allowed}, got {value!r}")
    if value < 0:
        raise PilcValueError(f"seed must be {allowed}, got {value!r}")
    return int(value)


_SEEDED = threading.local()
_SEEDED_STATES = {}
"""``PCG64`` states of ``numpy.random.default_rng(seed)`` for the integer seeds seen (at most 4096)."""


def _generator(seed):
    """``numpy.random.default_rng(seed)``, without hashing the seed again for an integer seen before.

    Setting a cached bit-generator state gives the same stream as
    ``default_rng(seed)`` (checked in the tests) at a tenth of its cost. The
    generator is shared by the thread: draw from it at once, do not keep it.
    """
    if not isinstance(seed, int):
        return np.random.default_rng(seed)
    state = _SEEDED_STATES.get(seed)
    if state is None:
        generator = np.random.default_rng(seed)
        if len(_SEEDED_STATES) < 4096:
            _SEEDED_STATES[seed] = generator.bit_generator.state
        return generator
    generator = getattr(_SEEDED, "generator", None)
    if generator is None:
        generator = _SEEDED.generator = np.random.Generator(np.random.PCG64(0))
    generator.bit_generator.state = state
    return generator


class TrialSignals:
    """A run's disturbances and measurement noise, trial by trial (module docstring).

    Parameters
    ----------
    input_disturbance, output_disturbance : ndarray, shape (trials or 1, T, channel)
        As :func:`trial_signal` returns them.
    std : ndarray, shape (m_y,)
        As :func:`as_noise_std` returns it.
    seed : None, int or numpy.random.Generator
        As :func:`seed_value` returns it.

    Use :meth:`checked` for arguments as a user gives them.
    """

    def __init__(self, input_disturbance, output_disturbance, std, seed=None):
        self.input_disturbance, self.output_disturbance = input_disturbance, output_disturbance
        self.n_samples = input_disturbance.shape[1]
        self.std = std
        self.seed = seed
        self._drawn = np.zeros((0, self.n_samples, std.size))
        self._rng = None

    @classmethod
    def checked(cls, n_samples, n_inputs, n_outputs, input_disturbance=None, output_disturbance=None,
                noise_std=None, seed=None, n_trials=None):
        """Validated signals of trials of ``n_samples`` (``n_trials``, when known, for per-trial disturbances)."""
        d_in = trial_signal(input_disturbance, "input_disturbance", n_samples, n_inputs, n_trials)
        d_out = trial_signal(output_disturbance, "output_disturbance", n_samples, n_outputs, n_trials)
        return cls(d_in, d_out, as_noise_std(noise_std, n_outputs), seed_value(seed))

    def disturbances(self, trial):
        """``(input_disturbance, output_disturbance)`` of trial ``trial``, each ``(T, channel)``."""
        return (self._of_trial(self.input_disturbance, trial, "input_disturbance"),
                self._of_trial(self.output_disturbance, trial, "output_disturbance"))

    @staticmethod
    def _of_trial(signal, trial, name):
        if signal.shape[0] == 1:
            return signal[0]
        if trial >= signal.shape[0]:
            raise PilcValueError(f"the plant's {name} is given for {signal.shape[0]} trials; trial index "
                                 f"{trial} has none")
        return signal[trial]

    def noise(self, n_trials):
        """The noise of trials ``0 .. n_trials - 1``, ``(trial, time, m_y)`` (drawn at once when it can be)."""
        if not self.std.any():
            return np.zeros((n_trials, self.n_samples, self.std.size))
        if len(self._drawn) == 0 and self._rng is None:
            noise = _generator(self.seed).standard_normal((n_trials, self.n_samples, self.std.size))
            noise *= self.std
            self._drawn = noise
            return noise
        self._draw(n_trials)
        return self._drawn[:n_trials]

    def trial_noise(self, trial):
        """The noise of trial ``trial``, ``(time, m_y)``; earlier trials' blocks are drawn first."""
        if not self.std.any():
            return np.zeros((self.n_samples, self.std.size))
        self._draw(trial + 1)
        return self._drawn[trial]

    def _draw(self, n_trials):
        missing = n_trials - len(self._drawn)
        if missing <= 0:
            return
        if self._rng is None:
            # A generator of our own (the shared one of _generator may be moved by another run); an integer
            # seed's stream is replayed past the blocks already drawn at once.
            self._rng = np.random.default_rng(self.seed)
            if isinstance(self.seed, int) and len(self._drawn):
                self._rng.standard_normal((len(self._drawn), self.n_samples, self.std.size))
        blocks = self._rng.standard_normal((missing, self.n_samples, self.std.size)) * self.std
        self._drawn = np.concatenate([self._drawn, blocks])


class TrialPlant:
    """A :class:`~pilc.lti.plants.Plant` with a run's :class:`TrialSignals`, one trial at a time (module docstring).

    Parameters
    ----------
    plant : Plant, control.StateSpace or (A, B, C[, dt])
    signals : TrialSignals

    Notes
    -----
    The reply to the last sample's exchange holds ``y(T)``, after the trial,
    without disturbance or noise (no trial data exist for it).
    """

    def __init__(self, plant, signals):
        self.plant = as_plant(plant)
        if not isinstance(signals, TrialSignals):
            raise PilcTypeError(f"signals must be a TrialSignals, got {type(signals).__name__}")
        self.signals = signals
        self.n_samples = signals.n_samples
        self._trial = None
        self._sample = 0

    def reset(self, trial_index):
        """The plant at rest for trial ``trial_index`` (0-based); the :class:`Reply` with ``y(0)``."""
        trial_index = as_int(trial_index, "trial_index", 0)
        d_in, d_out = self.signals.disturbances(trial_index)
        self._trial, self._sample = trial_index, 0
        self._current = (d_in, d_out, self.signals.trial_noise(trial_index))
        self.plant.reset()
        return self._measure(0)

    def _measure(self, p):
        y = np.asarray(self.plant.output(), dtype=float)
        if p < self.n_samples:
            _, d_out, noise = self._current
            y = y + d_out[p]
            return Reply(y + noise[p], 0, y)
        return Reply(y, 0, y)

    def exchange(self, sample, u):
        """Apply ``u(sample)``, move on one sample; the :class:`Reply` with ``y(sample + 1)``."""
        if self._trial is None:
            raise PilcUsageError("exchange() before reset(): reset the plant for a trial first")
        if sample != self._sample:
            raise PilcUsageError(f"exchange() for sample {sample}, but the plant is at sample {self._sample}")
        if sample >= self.n_samples:
            raise PilcValueError(f"sample {sample} is past the trial's {self.n_samples} samples")
        self.plant.advance(np.asarray(u, dtype=float) + self._current[0][sample])
        self._sample += 1
        return self._measure(self._sample)

    @property
    def position(self):
        """``(trial_index, sample)`` the plant is at (``trial_index`` ``None`` before the first reset)."""
        return self._trial, self._sample


# The simulator's monitor ----------------------------------------------------------------------------
class Recorder:
    """The simulator's monitor: records every sample into ``(trial, time, channel)`` arrays, stops on divergence.

    Parameters
    ----------
    n_trials, n_samples, n_inputs, n_outputs : int
    limit : float
        Largest ``|y|`` of the true output before the trial stops.

    Attributes
    ----------
    inputs, true_outputs, outputs : ndarray
        NaN where nothing ran.
    stop : tuple or None
        ``(trial, sample, reason)`` of the stop.
    """

    def __init__(self, n_trials, n_samples, n_inputs, n_outputs, limit):
        self.outputs = np.full((n_trials, n_samples, n_outputs), np.nan)
        self.true_outputs = np.full_like(self.outputs, np.nan)
        self.inputs = np.full((n_trials, n_samples, n_inputs), np.nan)
        self.limit = limit
        self.n_inputs = n_inputs
        self.trial = 0
        self.stop = None

    def begin(self, reply):
        pass

    def measurement(self, p, reply):
        y = reply.true_output
        if not (np.abs(y) <= self.limit).all():  # NaN included
            self.stop = (self.trial, p, STOP_OUTPUT)
            return None
        self.true_outputs[self.trial, p] = y
        self.outputs[self.trial, p] = reply.output
        return reply.output

    def input(self, p, u):
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n_inputs,):
            raise PilcValueError(f"the law returned an input of shape {u.shape} at trial {self.trial + 1}, "
                                 f"sample {p}; expected ({self.n_inputs},)")
        if not np.isfinite(u).all():
            self.stop = (self.trial, p, STOP_INPUT)
            return None
        self.inputs[self.trial, p] = u
        return u

    def exchange(self, plant, p, u):
        return plant.exchange(p, u)

    def learn(self):
        return self.stop is None


def run_steps(law, plant, reference, n_trials, signals, limit):
    """All trials of a simulation through :func:`run_trial`: a :class:`Recorder` (stopped at a divergence)."""
    trial_plant = TrialPlant(plant, signals)
    T, m_y = reference.shape
    recorder = Recorder(n_trials, T, trial_plant.plant.n_inputs, m_y, limit)
    for k in range(n_trials):
        recorder.trial = k
        if not run_trial(law, trial_plant, reference, k, recorder):
            break
    return recorder
