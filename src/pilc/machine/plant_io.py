"""How the runner talks to a plant: reset it for a trial, exchange one sample.

:class:`PlantIO` is the small protocol :func:`pilc.machine.run_trials` needs:

* ``info()`` - numbers of inputs and outputs, trial length, sampling interval;
* ``reset(trial_index)`` - put the plant in its initial state for that trial
  (0-based; a simulated plant draws that trial's disturbance and noise) and
  return the first measurement ``y(0)``;
* ``exchange(sample, u)`` - apply ``u(p)``, move to sample ``p + 1``, return
  ``y(p + 1)``.

Two implementations: :class:`SimulatedPlantIO`, any :class:`pilc.lti.plants.Plant` as a
Python object (so a simulation and a machine run share one code path, and
:class:`pilc.machine.PlantServer` serves it over UDP), and
:class:`pilc.machine.UDPPlantIO`, a plant at the other end of a UDP socket.

A simulated plant follows :func:`pilc.simulate_trials` sample for sample::

    y(p)   = plant.output() + output_disturbance(p) + noise_k(p)
    plant.advance(u(p) + input_disturbance(p))

with the same noise stream (``numpy.random.default_rng(seed)``, trial after
trial), so a run through it equals ``simulate_trials`` with the same seed.
"""

from dataclasses import dataclass

import numpy as np

from pilc._validation import as_float, as_int, as_signal
from pilc.errors import PilcTypeError, PilcUsageError, PilcValueError
from pilc.lti.plants import as_plant
from pilc.engine.simulate import _noise_std

__all__ = ["PlantIO", "PlantInfo", "Reply", "SimulatedPlantIO"]


@dataclass(frozen=True)
class PlantInfo:
    """What a plant says about itself.

    Attributes
    ----------
    n_inputs, n_outputs : int
    n_samples : int or None
        Trial length the plant has data for (``None``: any).
    dt : float or None
        Its sampling interval in seconds, when known.
    """

    n_inputs: int
    n_outputs: int
    n_samples: object = None
    dt: object = None


@dataclass(frozen=True)
class Reply:
    """A plant's answer to ``reset`` or ``exchange``.

    Attributes
    ----------
    output : ndarray, shape (m_y,)
        The measurement (may be NaN or out of range: the runner checks it).
    resends : int
        Requests sent again before this reply came (0 for a Python object).
    true_output : ndarray or None
        The noise-free output, where the plant knows it (a simulation).
    """

    output: np.ndarray
    resends: int = 0
    true_output: object = None


class PlantIO:
    """The plant interface of :func:`pilc.machine.run_trials` (module docstring)."""

    def info(self):
        """A :class:`PlantInfo`."""
        raise NotImplementedError

    def reset(self, trial_index):
        """Initial state for trial ``trial_index`` (0-based); returns the :class:`Reply` with ``y(0)``."""
        raise NotImplementedError

    def exchange(self, sample, u):
        """Apply ``u(sample)`` and move on one sample; returns the :class:`Reply` with ``y(sample + 1)``."""
        raise NotImplementedError

    def close(self):
        """Release what the plant holds (a socket); the default does nothing."""

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


def _trial_signal(value, name, n_samples, n_channels):
    """A disturbance as ``(trial, time, channel)``: one realisation, or one per trial."""
    if value is None:
        return np.zeros((1, n_samples, n_channels))
    if np.ndim(value) == 3:
        return np.stack([as_signal(a, name, n_channels, n_samples) for a in np.asarray(value, dtype=float)])
    return as_signal(value, name, n_channels, n_samples)[None]


class SimulatedPlantIO(PlantIO):
    """A :class:`pilc.lti.plants.Plant` with disturbances and measurement noise, behind :class:`PlantIO`.

    Parameters
    ----------
    plant : Plant, control.StateSpace or (A, B, C[, dt])
        The simulated plant.
    n_samples : int
        Trial length (the disturbances' and the noise's).
    input_disturbance, output_disturbance : array_like, optional
        Added to the plant's input / output: ``(time, channel)`` repeats on
        every trial, ``(trial, time, channel)`` gives trial ``k`` its own
        (then only those trials can run), as in :func:`pilc.simulate_trials`.
    noise_std : float or array_like, optional
        White Gaussian measurement noise, scalar or one per output.
    seed : int, optional
        Seed of the noise; trial ``k`` gets block ``k`` of the stream of
        :func:`pilc.simulate_trials`.
    dt : float, optional
        Sampling interval reported by :meth:`info` (default: the plant's).

    Notes
    -----
    The reply to the last sample's exchange holds ``y(n_samples)``, after the
    trial, without disturbance or noise (no trial data exist for it); the
    runner does not record it.
    """

    def __init__(self, plant, n_samples, *, input_disturbance=None, output_disturbance=None, noise_std=None,
                 seed=None, dt=None):
        self.plant = as_plant(plant)
        self.n_samples = as_int(n_samples, "n_samples", 1)
        self._d_in = _trial_signal(input_disturbance, "input_disturbance", self.n_samples, self.plant.n_inputs)
        self._d_out = _trial_signal(output_disturbance, "output_disturbance", self.n_samples, self.plant.n_outputs)
        self._std = _noise_std(noise_std, self.plant.n_outputs)
        if seed is not None:
            seed = as_int(seed, "seed", 0)
        self.seed = seed
        plant_dt = getattr(self.plant, "dt", None)
        self.dt = as_float(dt, "dt") if dt is not None else (plant_dt if isinstance(plant_dt, float) else None)
        self._rng = np.random.default_rng(seed)
        self._noise_blocks = []
        self._trial = None
        self._sample = 0

    @classmethod
    def from_experiment(cls, experiment, seed=None):
        """The plant of a :class:`pilc.Experiment` with its disturbances and noise for ``seed``.

        Parameters
        ----------
        experiment : Experiment
        seed : int, optional
            Default: the experiment's first seed.
        """
        from pilc.harness.experiment import Experiment

        if not isinstance(experiment, Experiment):
            raise PilcTypeError(f"experiment must be a pilc.Experiment, got {type(experiment).__name__}")
        seed = experiment.seeds[0] if seed is None else as_int(seed, "seed", 0)
        input_disturbance, output_disturbance = experiment.disturbances(seed)
        return cls(experiment.plant, experiment.reference.shape[0], input_disturbance=input_disturbance,
                   output_disturbance=output_disturbance, noise_std=experiment.noise_std, seed=seed,
                   dt=experiment.dt)

    def info(self):
        return PlantInfo(self.plant.n_inputs, self.plant.n_outputs, self.n_samples, self.dt)

    def _noise(self, trial_index):
        if not self._std.any():
            return np.zeros((self.n_samples, self._std.size))
        while len(self._noise_blocks) <= trial_index:
            block = self._rng.standard_normal((1, self.n_samples, self._std.size))[0]
            self._noise_blocks.append(block * self._std)
        return self._noise_blocks[trial_index]

    def _per_trial(self, signal, trial_index, name):
        if signal.shape[0] == 1:
            return signal[0]
        if trial_index >= signal.shape[0]:
            raise PilcValueError(f"the plant's {name} is given for {signal.shape[0]} trials; trial index "
                                 f"{trial_index} has none")
        return signal[trial_index]

    def reset(self, trial_index):
        trial_index = as_int(trial_index, "trial_index", 0)
        d_in = self._per_trial(self._d_in, trial_index, "input_disturbance")
        d_out = self._per_trial(self._d_out, trial_index, "output_disturbance")
        self._trial, self._sample = trial_index, 0
        self._current = (d_in, d_out, self._noise(trial_index))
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
        if self._trial is None:
            raise PilcUsageError("exchange() before reset(): reset the plant for a trial first")
        if sample != self._sample:
            raise PilcUsageError(f"exchange() for sample {sample}, but the plant is at sample {self._sample}")
        if sample >= self.n_samples:
            raise PilcValueError(f"sample {sample} is past the trial's {self.n_samples} samples")
        d_in = self._current[0]
        self.plant.advance(np.asarray(u, dtype=float) + d_in[sample])
        self._sample += 1
        return self._measure(self._sample)

    @property
    def position(self):
        """``(trial_index, sample)`` the plant is at (``trial_index`` ``None`` before the first reset)."""
        return self._trial, self._sample

    def __repr__(self):
        return f"SimulatedPlantIO({self.plant!r}, n_samples={self.n_samples}, seed={self.seed})"
