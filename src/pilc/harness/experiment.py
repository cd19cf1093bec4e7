"""One experiment harness: an experiment as data, run the same way for every law.

An :class:`Experiment` holds everything a comparison of ILC laws needs: the
design model the laws are built on, the "true" plant the simulator runs, the
reference, disturbances and measurement noise, the number of trials, the
seeds, and the named laws (each a factory, so every seed gets a fresh law).
:func:`run_experiment` runs every law on every seed on equal terms (the same
plant, reference, disturbance and noise realisation) and returns an
:class:`ExperimentResult` with the :class:`~pilc.TrialResult` of every run,
E per trial and seed, divergence flags and timings, and ``table()``,
``plot()``, ``to_json()`` and ``save()``.

Both of the paper's studies are experiments (:func:`pilc.studies.chemical.experiment`,
:func:`pilc.studies.robot.experiment`), and so is any experiment file
(:func:`pilc.load_experiment`, ``pilc run FILE.toml``).

A law is given as

* a :class:`LawSpec` (a kind from :data:`LAW_KINDS` with its parameters,
  what an experiment file holds), or
* a callable ``experiment -> ILCLaw`` (or ``(experiment, seed) -> ILCLaw``
  when it takes two arguments without defaults), or
* an :class:`~pilc.laws.ILCLaw` instance, reset before every run.
"""

import inspect
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pilc._validation import MAX_SEEDS, as_file_name, as_int, as_signal, require_count, require_memory
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws import DTypeILC, PhaseLeadILC, PredictiveWarmStartILC, QFilterILC, SerialPredictiveILC
from pilc.laws.base import ILCLaw
from pilc.lti.models import as_discrete_model
from pilc.lti.plants import as_plant
from pilc.engine.runs import run_laws
from pilc.harness.registry import law_kinds, robust_designs
from pilc.results.atomic import atomic_write

__all__ = ["Experiment", "LawSpec", "ExperimentResult", "run_experiment", "LAW_KINDS", "build_law", "result_files"]


@dataclass(frozen=True)
class LawSpec:
    """A law to build for an experiment: a kind of :data:`~pilc.harness.experiment.LAW_KINDS` and its parameters.

    Attributes
    ----------
    kind : str
    parameters : dict
        Keyword arguments of the kind's builder (module docstring of
        :mod:`pilc.harness.files` lists them).
    """

    kind: str
    parameters: dict = field(default_factory=dict)

    def build(self, experiment):
        """The law for ``experiment``."""
        return build_law(self.kind, experiment, **self.parameters)


@dataclass(frozen=True)
class Experiment:
    """An ILC experiment as data (module docstring).

    Attributes
    ----------
    name : str
    model : DiscreteModel
        The design model every law is built on.
    plant : Plant or model
        The "true" plant the simulator runs (may differ from ``model``).
    reference : ndarray, shape (time, m_y)
    laws : dict
        ``label -> LawSpec | callable | ILCLaw``, in the order they run.
    n_trials : int
    seeds : tuple of int
        Seeds of the measurement noise and of any seeded disturbance.
    noise_std : float, sequence or None
        Measurement noise standard deviation per output.
    input_disturbance, output_disturbance : array, callable or None
        As in :func:`pilc.simulate_trials`, or ``seed -> array``, or
        ``(seed, n_trials) -> array`` (a disturbance that differs per trial).
    description : str
    settings : dict
        Free-form, JSON types: what built the experiment (stored with the
        result).
    """

    name: str
    model: object
    plant: object
    reference: np.ndarray
    laws: dict
    n_trials: int = 10
    seeds: tuple = (0,)
    noise_std: object = None
    input_disturbance: object = None
    output_disturbance: object = None
    description: str = ""
    settings: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "model", as_discrete_model(self.model, name="model"))
        object.__setattr__(self, "plant", as_plant(self.plant))
        object.__setattr__(self, "reference", as_signal(self.reference, "reference", self.plant.n_outputs))
        object.__setattr__(self, "n_trials", as_int(self.n_trials, "n_trials", 1))
        as_file_name(self.name, "experiment name")
        given = np.atleast_1d(np.asarray(self.seeds, dtype=object))
        require_count(given.size, "the number of seeds", MAX_SEEDS, "every seed is a full run of every law")
        seeds = tuple(as_int(seed, "seed", 0) for seed in given)
        if not seeds:
            raise PilcValueError("seeds must hold at least one seed")
        if len(set(seeds)) != len(seeds):
            repeated = sorted({seed for seed in seeds if seeds.count(seed) > 1})
            raise PilcValueError(f"seeds must be distinct (a repeated seed repeats its runs), got {repeated} "
                                 "more than once")
        object.__setattr__(self, "seeds", seeds)
        if not isinstance(self.laws, dict) or not self.laws:
            raise PilcTypeError("laws must be a non-empty dict label -> LawSpec, factory or ILCLaw")
        for label, law in self.laws.items():
            if not isinstance(label, str):
                raise PilcTypeError(f"law labels must be strings, got {label!r}")
            as_file_name(label, "law label")  # it names the label's result files
            if not (isinstance(law, (LawSpec, ILCLaw)) or callable(law)):
                raise PilcTypeError(f"law {label!r} must be a LawSpec, a factory or an ILCLaw, got {type(law).__name__}")
        if (self.model.n_inputs, self.model.n_outputs) != (self.plant.n_inputs, self.plant.n_outputs):
            raise PilcValueError(
                f"the model has {self.model.n_inputs} input(s) / {self.model.n_outputs} output(s) but the plant "
                f"{self.plant.n_inputs} / {self.plant.n_outputs}"
            )
        n_samples, m_y = self.reference.shape
        self._check_magnitudes(n_samples, m_y)
        per_run = 8.0 * self.n_trials * n_samples * (2 * m_y + self.plant.n_inputs)
        require_memory(per_run * len(self.seeds) * len(self.laws),
                       f"{len(self.laws)} law(s) x {len(self.seeds)} seed(s) x {self.n_trials} trial(s) x "
                       f"{n_samples} samples of results", "run fewer trials, seeds or laws at a time")

    def _check_magnitudes(self, n_samples, m_y):
        """Refuse noise or a disturbance array so large that a trial's squared error overflows float64.

        Such a run would stop as "diverged" or "non-finite input", blaming the
        loop for the size of the input; the limit is the engine's, the largest
        peak whose squared errors over a trial stay below 1e300.
        """
        from pilc.engine.simulate import _safe_peak
        from pilc.engine.steps import as_noise_std

        peak = _safe_peak(n_samples * m_y)
        std = as_noise_std(self.noise_std, self.plant.n_outputs)
        if np.any(std > peak / 8.0):  # noise samples reach about 8 standard deviations in a long run
            raise PilcValueError(f"noise_std must be at most {peak / 8:.3g} for a trial of {n_samples} samples x "
                                 f"{m_y} output(s) (its squared errors would overflow float64), got {std.max():.3g}")
        for name in ("input_disturbance", "output_disturbance"):
            value = getattr(self, name)
            if value is None or callable(value):
                continue
            array = np.asarray(value)
            if array.dtype.kind in "fiu" and array.size and np.all(np.isfinite(array)) and np.abs(array).max() > peak:
                raise PilcValueError(f"{name} must be at most {peak:.3g} in size for a trial of {n_samples} samples "
                                     f"(its squared errors would overflow float64), got {np.abs(array).max():.3g}")

    @property
    def dt(self):
        """Sampling interval in seconds (the model's), or ``None``."""
        return self.model.dt if isinstance(self.model.dt, float) else None

    def with_changes(self, **changes):
        """A copy with some fields replaced (e.g. ``n_trials``, ``seeds``, ``laws``).

        Parameters
        ----------
        **changes
            Field values.
        """
        return replace(self, **changes)

    def build(self, label, seed):
        """A fresh law ``label`` for the run with ``seed``.

        Parameters
        ----------
        label : str
        seed : int
        """
        law = self.laws[label]
        if isinstance(law, LawSpec):
            law = law.build(self)
        elif isinstance(law, ILCLaw):
            law.reset()
        else:
            positional = [p for p in inspect.signature(law).parameters.values()
                          if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
            law = law(self, seed) if len(positional) >= 2 else law(self)
        if not isinstance(law, ILCLaw):
            raise PilcTypeError(f"law {label!r} did not build an ILCLaw, got {type(law).__name__}")
        return law

    def disturbances(self, seed):
        """``(input_disturbance, output_disturbance)`` for the run with ``seed``.

        Parameters
        ----------
        seed : int
        """
        return tuple(_disturbance(value, seed, self.n_trials)
                     for value in (self.input_disturbance, self.output_disturbance))

    def disturbances_per_seed(self):
        """``(input_disturbance, output_disturbance)``, each an array, ``None`` or ``seed -> array``.

        What :func:`pilc.engine.runs.run_laws` takes: a disturbance of the
        experiment given as ``(seed, n_trials) -> array`` is bound to its
        number of trials.
        """
        return tuple((lambda seed, value=value: _disturbance(value, seed, self.n_trials)) if callable(value) else value
                     for value in (self.input_disturbance, self.output_disturbance))


def _required_positional(function):
    return [p for p in inspect.signature(function).parameters.values()
            if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]


def _disturbance(value, seed, n_trials):
    """A disturbance of an experiment for one run: an array, ``seed -> array`` or ``(seed, n_trials) -> array``."""
    if not callable(value):
        return value
    return value(seed, n_trials) if len(_required_positional(value)) >= 2 else value(seed)


@dataclass
class ExperimentResult:
    """Every run of an experiment.

    Attributes
    ----------
    experiment : Experiment
    runs : dict
        ``label -> [TrialResult, ...]`` (one per seed, in the experiment's order).
    seconds : dict
        ``label -> wall-clock seconds`` for all its runs.
    """

    experiment: Experiment
    runs: dict
    seconds: dict

    @property
    def name(self):
        """The experiment's name."""
        return self.experiment.name

    @property
    def labels(self):
        """Law labels in the order they ran."""
        return list(self.runs)

    @property
    def seeds(self):
        """The seeds."""
        return self.experiment.seeds

    @property
    def E_per_seed(self):
        """``label -> E_k`` of every seed, shape ``(seed, trial)`` (NaN after a divergence).

        ``E`` is a property here as on :class:`~pilc.TrialResult`: each row
        is the ``E`` of one of the law's TrialResults (``runs``).
        """
        return {label: np.array([result.E for result in results]) for label, results in self.runs.items()}

    @property
    def E(self):
        """``label -> E_k`` averaged over the seeds, shape ``(trial,)`` (NaN where any seed diverged)."""
        return {label: E.mean(axis=0) for label, E in self.E_per_seed.items()}

    @property
    def noise_floor(self):
        """``(floor, scatter)``: E of a perfect tracker under the experiment's measurement noise, mean over the
        seeds, and its trial-to-trial standard deviation (:func:`pilc.viz.tables.noise_floor`)."""
        from pilc.engine.steps import as_noise_std
        from pilc.viz.tables import noise_floor

        experiment = self.experiment
        std = as_noise_std(experiment.noise_std, experiment.plant.n_outputs)
        return noise_floor(std, experiment.reference.shape[0], len(experiment.seeds))

    @property
    def flags(self):
        """The flag of every law, in label order: ``"DIVERGED"``, ``"GROWS"`` or ``""``
        (:func:`pilc.viz.tables.trend`, the rule the table, the figure and ``summary.json`` share)."""
        from pilc.viz.tables import trend

        floor, scatter = self.noise_floor
        E, diverged = self.E, self.diverged
        return [trend(E[label], any(diverged[label]), floor, scatter) for label in self.labels]

    @property
    def diverged(self):
        """``label ->`` divergence message per seed: ``None`` for a run that completed within the divergence rule
        (:attr:`pilc.TrialResult.divergence`: stopped, or E above 100x ``sum r^2`` or 10x the previous trial)."""
        return {label: [result.divergence for result in results] for label, results in self.runs.items()}

    def trials_to_within(self, label, fraction=0.02):
        """First trial (1-based) with E_k within ``fraction`` of the law's own best E (``None`` if diverged)."""
        E = self.E[label]
        if not np.all(np.isfinite(E)):
            return None
        return int(np.argmax(E <= (1.0 + fraction) * E.min())) + 1

    def input_effort(self, label):
        """``sum_p ||u_k(p)||^2`` of the last trial, averaged over the seeds (NaN if diverged)."""
        return float(np.mean([np.sum(result.inputs[-1] ** 2) for result in self.runs[label]]))

    def best_at(self, trial, rtol=1e-9):
        """The labels with the lowest E at the 1-based ``trial``, all of those within ``rtol`` of it (ties).

        Parameters
        ----------
        trial : int
        rtol : float
            Relative tolerance of a tie: laws that run the same trial by
            different arithmetic agree to about 1e-12, not exactly.
        """
        values = {label: E[trial - 1] for label, E in self.E.items()}
        finite = {label: value for label, value in values.items() if np.isfinite(value)}
        if not finite:
            return []
        best = min(finite.values())
        return [label for label, value in finite.items() if value <= best * (1 + rtol) + 1e-300]

    def table(self):
        """A text table: E_k per trial per law, then the summary rows."""
        from pilc.viz.tables import experiment_table

        return experiment_table(self)

    def to_dict(self):
        """``{"case", "seeds", "n_trials", "settings", "noise_floor", "flag_rule", "laws": [...]}``.

        Each law: ``{"label", "law", "E", "E_per_seed", "diverged", "flag", "seconds"}``. ``E`` is the mean
        over seeds (``null`` for a trial where a seed diverged); ``flag`` is the table's (:attr:`flags`),
        ``flag_rule`` says what it means, ``noise_floor`` is :attr:`noise_floor`'s floor.
        """
        from pilc.viz.tables import DIVERGED_RULE, GROWS_RULE

        laws = []
        E_mean, E_per_seed, diverged, flags = self.E, self.E_per_seed, self.diverged, self.flags
        for label, flag in zip(self.labels, flags):
            laws.append({
                "label": label,
                "law": self.runs[label][0].metadata.get("law"),
                "E": [None if not np.isfinite(e) else float(e) for e in E_mean[label]],
                "E_per_seed": [[None if not np.isfinite(e) else float(e) for e in row] for row in E_per_seed[label]],
                "diverged": diverged[label],
                "flag": flag,
                "seconds": self.seconds[label],
            })
        return {"case": self.name, "seeds": list(self.seeds), "n_trials": self.experiment.n_trials,
                "settings": self.experiment.settings, "noise_floor": self.noise_floor[0],
                "flag_rule": {"GROWS": GROWS_RULE, "DIVERGED": DIVERGED_RULE}, "laws": laws}

    def to_json(self):
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict())

    def plot(self, ax=None, **kwargs):
        """E_k against trial for every law on one axes (log scale, :func:`pilc.viz.plots.plot_experiment`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
        **kwargs
            ``units``, ``title``.

        Returns
        -------
        matplotlib.figure.Figure
            As every result's ``.plot()``.
        """
        from pilc.viz.plots import plot_experiment

        return plot_experiment(self, ax=ax, **kwargs)

    def save(self, folder, suffix=".npz"):
        """Write every run (``LABEL_seedS.npz`` or ``.nc``) and ``summary.json`` into ``folder``.

        Parameters
        ----------
        folder : str or pathlib.Path
            Created if missing.
        suffix : {".npz", ".nc"}

        Returns
        -------
        list of pathlib.Path
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        files = result_files(self.experiment, folder, suffix, self.labels)
        paths = []
        for label in self.labels:
            for seed, result in zip(self.seeds, self.runs[label]):
                path = files[(label, seed)]
                result.save(path)
                paths.append(path)
        summary = files["summary"]
        atomic_write(summary, self.to_json())
        return paths + [summary]


def result_files(experiment, folder, suffix=".npz", labels=None):
    """The files :meth:`ExperimentResult.save` (and ``pilc run``) write for ``experiment`` into ``folder``.

    The one place run files are named: ``LABEL_seedS{suffix}`` per law and
    seed, ``summary.json``, and the figure ``NAME.png`` / ``NAME.svg``. Labels
    and the name are file names already (``pilc._validation.as_file_name``,
    checked when the experiment is made), so every path lies in ``folder``.

    Parameters
    ----------
    experiment : Experiment
    folder : pathlib.Path
    suffix : {".npz", ".nc"}
    labels : sequence of str, optional
        Default: every law of the experiment.

    Returns
    -------
    dict
        ``(label, seed) -> Path``, and ``"summary"``, ``"figure"`` (the
        ``.png``) and ``"figure_svg"``.
    """
    folder = Path(folder)
    labels = list(experiment.laws) if labels is None else labels
    files = {(label, seed): folder / f"{label}_seed{seed}{suffix}" for label in labels for seed in experiment.seeds}
    files.update(summary=folder / "summary.json", figure=folder / f"{experiment.name}.png",
                 figure_svg=folder / f"{experiment.name}.svg")
    return files


def run_experiment(experiment, laws=None, n_trials=None, seeds=None, on_divergence="flag"):
    """Run every law of ``experiment`` on every seed, on equal terms.

    The runs go through :func:`pilc.engine.runs.run_laws`: a law that is the
    same for every seed (a :class:`LawSpec`, an :class:`~pilc.laws.ILCLaw`, a
    factory of the experiment alone) is built once and its seeds batched
    through :func:`pilc.simulate_seeds` where the law and the plant allow it;
    a factory ``(experiment, seed)`` or a disturbance drawn per seed runs seed
    by seed.

    Parameters
    ----------
    experiment : Experiment
    laws : sequence of str, optional
        A subset of the labels, in this order (default: all).
    n_trials : int, optional
        Override the experiment's number of trials.
    seeds : sequence of int, optional
        Override the experiment's seeds.
    on_divergence : {"flag", "raise"}
        A run whose loop diverges is flagged in its result (default) or
        raises :class:`~pilc.errors.DivergenceError`.

    Returns
    -------
    ExperimentResult
    """
    if not isinstance(experiment, Experiment):
        raise PilcTypeError(f"experiment must be a pilc.Experiment, got {type(experiment).__name__}")
    changes = {}
    if n_trials is not None:
        changes["n_trials"] = n_trials
    if seeds is not None:
        changes["seeds"] = tuple(seeds)
    experiment = experiment.with_changes(**changes) if changes else experiment
    labels = list(experiment.laws) if laws is None else list(laws)
    unknown = [label for label in labels if label not in experiment.laws]
    if unknown:
        raise PilcValueError(f"unknown law label(s) {unknown}; the experiment has {list(experiment.laws)}")
    built, seconds = {}, {}
    for label in labels:
        start = time.perf_counter()
        given = experiment.laws[label]
        if isinstance(given, (LawSpec, ILCLaw)) or len(_required_positional(given)) < 2:
            built[label] = experiment.build(label, experiment.seeds[0])  # the same law for every seed
        else:
            built[label] = lambda seed, label=label: experiment.build(label, seed)
        seconds[label] = time.perf_counter() - start
    input_disturbance, output_disturbance = experiment.disturbances_per_seed()
    runs, run_seconds = run_laws(experiment.plant, built, experiment.reference, experiment.n_trials,
                                 experiment.seeds, input_disturbance=input_disturbance,
                                 output_disturbance=output_disturbance, noise_std=experiment.noise_std,
                                 on_divergence=on_divergence)
    seconds = {label: seconds[label] + run_seconds[label] for label in labels}
    return ExperimentResult(experiment, runs, seconds)


# --------------------------------------------------------------------------
# Law kinds
# --------------------------------------------------------------------------
def _internal_model(experiment, internal_model):
    """An InternalModel from a spec: an InternalModel, or a dict for the file format."""
    from pilc.design.internal_model import InternalModel

    if internal_model is None:
        return InternalModel.constant()
    if isinstance(internal_model, InternalModel):
        return internal_model
    if not isinstance(internal_model, dict):
        raise PilcTypeError(f"internal_model must be an InternalModel or a table, got {type(internal_model).__name__}")
    spec = dict(internal_model)
    integrators = spec.pop("integrators", None)  # from_reference: its trend order + 1 unless given
    if spec.pop("from_reference", False):
        return InternalModel.from_reference(experiment.reference, dt=experiment.dt, integrators=integrators, **spec)
    integrators = 1 if integrators is None else integrators
    if "period" in spec or "harmonics" in spec:
        if experiment.dt is not None and spec.pop("period_in_seconds", False):
            spec["period"] = spec["period"] / experiment.dt
        return InternalModel.periodic(spec.pop("period"), spec.pop("harmonics", 1), integrators=integrators, **spec)
    return InternalModel(integrators=integrators, **spec)


def _observer(observer):
    from pilc.design.observer import KalmanObserver, PolePlacementObserver, PoleRadiusObserver

    if not isinstance(observer, dict):
        return observer
    spec = dict(observer)
    kind = spec.pop("kind", "kalman")
    builders = {"kalman": KalmanObserver, "pole_radius": PoleRadiusObserver, "poles": PolePlacementObserver}
    if kind not in builders:
        raise PilcValueError(f"observer kind must be one of {sorted(builders)}, got {kind!r}")
    return builders[kind](**spec)


def _predictive(experiment, internal_model=None, settling_time=None, observer=None, **parameters):
    from pilc.laws.predictive import PredictiveILC

    im = _internal_model(experiment, internal_model)
    if settling_time is not None:
        suggestion = PredictiveILC.suggest(experiment.model, im, settling_time=settling_time)
        parameters = {**suggestion.parameters, **parameters}
    if parameters.get("weights") == "normalised":
        parameters.setdefault("reference", experiment.reference)
    return PredictiveILC(experiment.model, im, observer=_observer(observer), **parameters)


def _with_reference(parameters, experiment):
    if parameters.get("weights") == "normalised":
        parameters = {**parameters, "reference": parameters.get("reference", experiment.reference)}
    return parameters


def _norm_optimal(experiment, **parameters):
    from pilc.laws.norm_optimal import NormOptimalILC

    return NormOptimalILC(experiment.model, **_with_reference(parameters, experiment))


def _phase_lead_kind(cls):
    def build(experiment, **parameters):
        model, n_samples = experiment.model, experiment.reference.shape[0]
        gain = parameters.get("gain", 1.0)
        if np.ndim(gain) == 2 and np.shape(gain) != (model.n_inputs, model.n_outputs):
            raise PilcValueError(f"gain as a matrix must be m_u x m_y = {model.n_inputs} x {model.n_outputs} for "
                                 f"the experiment's model, got shape {np.shape(gain)}")
        lead = parameters.get("lead")
        if isinstance(lead, int) and not isinstance(lead, bool) and lead >= n_samples:
            raise PilcValueError(f"lead must be less than the trial's {n_samples} samples (a lead past the end "
                                 f"never sees an error, so the law would not learn), got {lead}")
        parameters = _with_reference(parameters, experiment)
        if parameters.get("weights") == "normalised":
            parameters.setdefault("model", experiment.model)
        if np.ndim(parameters.get("gain", 1.0)) == 0 and "channels" not in parameters:
            parameters["channels"] = experiment.model.n_outputs
        return cls(**parameters)

    return build


def _composite(cls):
    def build(experiment, feedback=None, **parameters):
        feedback = _predictive(experiment, **(feedback or {}))
        return cls(feedback, **_with_reference(parameters, experiment))

    return build


def _robust(experiment, design, **overrides):
    """A RobustPredictiveILC from a stored design: a JSON file (a design or a tune record), or a name of
    :data:`pilc.harness.registry.robust_designs`."""
    from pilc.robust.tune import TuneRecord

    if not isinstance(design, str):
        raise PilcTypeError(f"robust: design must be a file name or one of {list(robust_designs)}, got {design!r}")
    # A file read by pilc.harness.files holds the design's path resolved against the file's folder.
    loaded = robust_designs.lookup(design)() if design in robust_designs else TuneRecord.load_stored(design)
    return loaded.law(experiment.model, experiment.reference, **overrides)


def _tuned(experiment, uncertainty=None, seed=0, constraints=None):
    """:func:`pilc.robust.tune.tune` on the experiment's model and reference; ``uncertainty`` an
    :class:`~pilc.robust.Uncertainty`, a table in the user's words (:meth:`~pilc.robust.Uncertainty.from_words`)
    or ``None`` (the default set); the experiment's ``noise_std`` is the expected noise."""
    from pilc.robust.tune import tune
    from pilc.robust.uncertainty import Uncertainty

    if uncertainty is None or isinstance(uncertainty, dict):
        from pathlib import Path

        from pilc.harness.files import read_uncertainty

        file = experiment.settings.get("file") if isinstance(experiment.settings, dict) else None
        folder = Path(file).parent if file else Path.cwd()
        uncertainty = read_uncertainty(uncertainty or {}, experiment.model, experiment.dt, folder,
                                       "tuned: uncertainty")
    elif not isinstance(uncertainty, Uncertainty):
        raise PilcTypeError(f"tuned: uncertainty must be a pilc.robust.Uncertainty, a table or None, "
                            f"got {type(uncertainty).__name__}")
    noise = 0.0 if experiment.noise_std is None else experiment.noise_std
    law, _ = tune(experiment.model, experiment.reference, uncertainty, noise_std=noise, constraints=constraints,
                  seed=seed)
    return law


for _kind, _build in {"predictive": _predictive, "norm_optimal": _norm_optimal,
                      "phase_lead": _phase_lead_kind(PhaseLeadILC), "d_type": _phase_lead_kind(DTypeILC),
                      "q_filter": _phase_lead_kind(QFilterILC), "warm_start": _composite(PredictiveWarmStartILC),
                      "serial": _composite(SerialPredictiveILC), "robust": _robust, "tuned": _tuned}.items():
    law_kinds.register(_kind, _build)

LAW_KINDS = law_kinds
"""Law kinds :class:`LawSpec` and experiment files name (:data:`pilc.harness.registry.law_kinds`)."""


def build_law(kind, experiment, **parameters):
    """Build a law of ``kind`` on the experiment's design model.

    ``"predictive"`` takes :class:`pilc.PredictiveILC`'s parameters, with
    ``internal_model`` an :class:`~pilc.InternalModel` or a table
    (``integrators``, ``frequencies``, or ``period`` and ``harmonics``, or
    ``from_reference = true``), ``observer`` a table (``kind`` = ``"kalman"``,
    ``"pole_radius"`` or ``"poles"`` and its parameters) and an optional
    ``settling_time`` (s) that fills ``a``, ``N``, ``Np`` and ``pole_radius``
    from :meth:`pilc.PredictiveILC.suggest`. ``"warm_start"`` and ``"serial"``
    take a ``feedback`` table of predictive parameters. ``"robust"`` takes
    ``design`` (a design JSON written by :meth:`pilc.robust.RobustDesign.save`
    or a tune record of ``pilc tune --out``, relative to the file, or a name of :data:`pilc.harness.registry.robust_designs`, e.g.
    ``"robot"`` / ``"robot-tuned"`` / ``"chemical"`` for a study's stored
    design, made for that study's design model) and keyword arguments of
    :class:`pilc.robust.RobustPredictiveILC`. ``"tuned"`` runs
    :func:`pilc.robust.tune.tune` on the experiment's model and reference:
    ``uncertainty`` (a table in the user's words, see
    :meth:`pilc.robust.Uncertainty.from_words`; default: the file's
    ``[uncertainty]``, else the default set), ``seed``, ``constraints``. The others take their
    class's parameters. With ``weights = "normalised"`` the experiment's
    reference (and model) are passed on.

    Parameters
    ----------
    kind : str
        One of :data:`LAW_KINDS`.
    experiment : Experiment
    **parameters
        The kind's parameters.

    Returns
    -------
    ILCLaw
    """
    build = law_kinds.lookup(kind)
    try:
        return build(experiment, **parameters)
    except TypeError as exc:
        if "unexpected keyword" in str(exc) or "got multiple values" in str(exc):
            raise PilcTypeError(f"law kind {kind!r}: {exc}") from exc
        raise
