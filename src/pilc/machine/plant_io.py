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

A simulated plant is the engine's :class:`~pilc.engine.steps.TrialPlant`
(the plant with its disturbances and noise, made in
:class:`~pilc.engine.steps.TrialSignals`), which the step path of
:func:`pilc.simulate_trials` runs too, so a run through it equals
``simulate_trials`` with the same seed sample for sample.
"""

from dataclasses import dataclass

from pilc._validation import as_float, as_int
from pilc.engine.steps import Reply, TrialPlant, TrialSignals
from pilc.errors import PilcTypeError
from pilc.lti.plants import as_plant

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


class SimulatedPlantIO(TrialPlant, PlantIO):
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
        plant = as_plant(plant)
        n_samples = as_int(n_samples, "n_samples", 1)
        if seed is not None:
            seed = as_int(seed, "seed", 0)
        super().__init__(plant, TrialSignals.checked(n_samples, plant.n_inputs, plant.n_outputs, input_disturbance,
                                                     output_disturbance, noise_std, seed))
        self.seed = seed
        plant_dt = getattr(self.plant, "dt", None)
        self.dt = as_float(dt, "dt") if dt is not None else (plant_dt if isinstance(plant_dt, float) else None)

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

    def __repr__(self):
        return f"SimulatedPlantIO({self.plant!r}, n_samples={self.n_samples}, seed={self.seed})"
