"""The result of a run of trials: :class:`TrialResult`, the one result type.

Array layout, used everywhere in pilc: a run's signals are ``(trial, time,
channel)`` arrays; one trial's are ``(time, channel)``. Trial ``k`` of the
paper (1-based) is index ``k - 1``.

Every run of trials is a TrialResult: :func:`pilc.simulate_trials` and
:func:`pilc.simulate_seeds` return them, a run on a machine is a
:class:`~pilc.machine.MachineResult` (a TrialResult with timing and faults),
and collections hold them (:class:`~pilc.harness.experiment.ExperimentResult`
``runs[label][seed_index]``). Two conventions hold for all of them: ``E`` is
a property (on a collection, ``label -> array``), and every ``.plot*()``
method returns a :class:`matplotlib.figure.Figure`. Files: :mod:`pilc.results.io`,
written by :func:`pilc.results.atomic.atomic_write`.
"""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["TrialResult", "divergence", "DIVERGENCE_ENERGY", "DIVERGENCE_GROWTH", "DIVERGENCE_FLOOR"]

DIVERGENCE_ENERGY = 100.0
"""A trial whose ``E`` is above this many times the uncontrolled error ``sum_p ||r(p)||^2`` counts as diverged."""
DIVERGENCE_GROWTH = 10.0
"""So does a trial whose ``E`` is this many times the previous trial's ..."""
DIVERGENCE_FLOOR = 0.01
"""... once that ``E`` is above this fraction of ``sum_p ||r(p)||^2`` (growth among rounding-level errors of a
converged loop, 1e-28 to 1e-26, is not divergence)."""


def divergence(E, reference):
    """The divergence rule on a run's ``E_k``: ``None``, or why the run counts as diverged.

    A trial diverges when its ``E_k`` is above :data:`DIVERGENCE_ENERGY` times
    the uncontrolled error ``sum_p ||r(p)||^2`` (what ``u = 0`` leaves on a
    plant at rest), or :data:`DIVERGENCE_GROWTH` times ``E_(k-1)`` while above
    :data:`DIVERGENCE_FLOOR` of it, or is not finite (a stopped run).

    Parameters
    ----------
    E : array_like, shape (trial,)
    reference : array_like, shape (time, m_y)

    Returns
    -------
    str or None
    """
    E = np.asarray(E, dtype=float)
    with np.errstate(over="ignore"):
        scale = float(np.sum(np.asarray(reference, dtype=float) ** 2))
    for k, value in enumerate(E):
        if not np.isfinite(value):
            return f"E_{k + 1} is not finite"
        if value > DIVERGENCE_ENERGY * scale:
            return (f"E_{k + 1} = {value:.3g} is above {DIVERGENCE_ENERGY:g}x the uncontrolled error "
                    f"sum r^2 = {scale:.3g}")
        if k and value > DIVERGENCE_GROWTH * E[k - 1] and value > DIVERGENCE_FLOOR * scale:
            return f"E_{k + 1} = {value:.3g} is {value / E[k - 1]:.3g}x E_{k} = {E[k - 1]:.3g}"
    return None


@dataclass(frozen=True)
class TrialResult:
    """Signals of every trial of a run, and the performance measure E_k.

    Attributes
    ----------
    reference : ndarray, shape (time, m_y)
        ``r(p)``, the same on every trial.
    outputs : ndarray, shape (trial, time, m_y)
        Measured outputs ``y_k(p)`` (true output plus measurement noise): what
        the law saw and what an experiment records.
    true_outputs : ndarray, shape (trial, time, m_y)
        Noise-free plant outputs (including any output disturbance).
    inputs : ndarray, shape (trial, time, m_u)
        Plant inputs ``u_k(p)`` produced by the law (before input disturbances).
    dt : float or None
        Sampling interval in seconds, when known.
    label : str
        Name of the run, e.g. the law.
    diverged : str or None
        Why the run stopped early (``simulate_trials(..., on_divergence="flag")``);
        the stopped trial's samples from the stop on, and every later trial,
        are then NaN, and so is their ``E``.
    metadata : dict
        JSON types describing the run: the law (:meth:`pilc.laws.ILCLaw.describe`),
        the noise seed and level, the engine, the pilc version.
    """

    reference: np.ndarray
    outputs: np.ndarray
    true_outputs: np.ndarray
    inputs: np.ndarray
    dt: object = None
    label: str = ""
    diverged: object = None
    metadata: dict = field(default_factory=dict)

    @property
    def n_trials(self):
        """Number of trials."""
        return self.outputs.shape[0]

    @property
    def errors(self):
        """``r(p) - y_k(p)`` on the measured output, shape ``(trial, time, m_y)``."""
        return self.reference[None] - self.outputs

    @property
    def E(self):
        """``E_k = sum_p ||r(p) - y_k(p)||^2`` on the measured output, shape ``(trial,)``."""
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged trial's E is inf or NaN, flagged by diverged
            return np.sum(self.errors**2, axis=(1, 2))

    @property
    def divergence(self):
        """``None``, or why the run counts as diverged: it was stopped (``diverged``), or its ``E`` broke
        the divergence rule (:func:`divergence`: above 100x ``sum r^2``, or 10x the previous trial)."""
        return self.diverged if self.diverged is not None else divergence(self.E, self.reference)

    @property
    def E_true(self):
        """E_k on the noise-free output (docs/notes.md, note 25), shape ``(trial,)``."""
        with np.errstate(over="ignore", invalid="ignore"):
            return np.sum((self.reference[None] - self.true_outputs) ** 2, axis=(1, 2))

    @property
    def time(self):
        """Sample times ``p * dt`` (or sample indices when ``dt`` is unknown)."""
        step = self.dt if isinstance(self.dt, float) else 1.0
        return np.arange(self.reference.shape[0]) * step

    def save(self, path):
        """Write the result to ``path``: ``.npz`` (numpy, no extra needed) or ``.nc`` (netCDF).

        Every array and the metadata round-trip through :func:`pilc.load`.
        netCDF needs the ``netcdf`` extra (xarray and h5netcdf); see
        :mod:`pilc.results.io`.

        Parameters
        ----------
        path : str or pathlib.Path
        """
        from pilc.results.io import save

        save(self, path)

    def to_xarray(self):
        """The result as an ``xarray.Dataset`` with named dimensions ``(trial, time, output | input)``."""
        from pilc.results.io import to_xarray

        return to_xarray(self)

    # Every plot method returns a matplotlib Figure (pilc.viz.plots); matplotlib is imported on first use.
    def plot(self, trials=None, axes=None, channels=None, **kwargs):
        """Reference, outputs and errors of the given 1-based trials (:func:`pilc.viz.plots.plot_trials`).

        Parameters
        ----------
        trials : sequence of int, optional
            1-based (default: first, second and last).
        axes : array of matplotlib.axes.Axes, optional
            ``2 x len(channels)``.
        channels : sequence of int, optional
        **kwargs
            ``units``, ``title``.

        Returns
        -------
        matplotlib.figure.Figure
            As every result's ``.plot*()`` method.
        """
        from pilc.viz.plots import plot_trials

        return plot_trials(self, trials=trials, axes=axes, channels=channels, **kwargs)

    plot_trials = plot

    def plot_error_norms(self, ax=None, **kwargs):
        """E_k against trial (as the paper's Figure 6, :func:`pilc.viz.plots.plot_error_norms`); a Figure."""
        from pilc.viz.plots import plot_error_norms

        return plot_error_norms([self], ax=ax, **kwargs)

    def plot_inputs(self, trials=None, ax=None, **kwargs):
        """The plant inputs of the given 1-based trials (:func:`pilc.viz.plots.plot_inputs`); a Figure."""
        from pilc.viz.plots import plot_inputs

        return plot_inputs(self, trials=trials, ax=ax, **kwargs)
