"""The plan of a sweep: its grid of cells, the tasks that fill it, and its fingerprint.

A **cell** is one run of ``n_trials`` trials: one law, one value of every
axis, one seed. The grid has dimensions ``(law, *axes, seed)`` and every
cell a flat index in C order.

A **task** is what a worker runs: one law at one value of the axes that law
depends on (the plant and experiment axes and its own parameter axes), for a
group of consecutive seeds (``seed_group`` of :class:`SweepSpec`; the seeds of a group
run together in one compiled kernel call when the law allows it). A task fills
the cells of its seeds at every value of the axes its law does not depend on
(another law's parameters), so no run is computed twice. The partition into
tasks depends only on the sweep, never on the executor, so every executor
computes the same numbers.
"""

import hashlib
import inspect
import json
from dataclasses import dataclass, field

import numpy as np

from pilc.errors import NotStabilisableError, PilcValueError
from pilc.harness.experiment import _disturbance
from pilc.sweeps.axes import apply_point, law_spec_at

__all__ = ["SweepSpec", "describe_experiment", "Task"]


@dataclass(frozen=True)
class Task:
    """One task: law ``label`` with ``settings`` (plant / experiment fields), ``assignments`` (its
    own parameters, ``[(path, value)]``) on ``seeds``; ``point_key`` names its plant point."""

    index: int
    label: str
    settings: dict
    assignments: tuple
    seeds: tuple
    point_key: tuple
    law_key: tuple


def _sha(array):
    array = np.ascontiguousarray(np.asarray(array, dtype=float))
    return hashlib.sha256(array.tobytes() + str(array.shape).encode()).hexdigest()[:16]


def _model(model):
    return {"states": model.n_states, "inputs": model.n_inputs, "outputs": model.n_outputs,
            "dt": model.dt if isinstance(model.dt, float) else None,
            "sha256": {name: _sha(getattr(model, name)) for name in ("A", "B", "C")}}


def _plant(plant):
    from pilc.lti.plants import PerturbedPlant

    entry = {"type": type(plant).__name__, "repr": repr(plant)}
    model = getattr(plant, "model", None)
    if model is not None:
        entry["model"] = _model(model)
    if isinstance(plant, PerturbedPlant):
        entry.update(gain_error=plant.gain_error.tolist(), delay=plant.delay, quantisation=plant.quantisation,
                     input_limits=[[None if not np.isfinite(v) else float(v) for v in side]
                                   for side in (plant.lower, plant.upper)])
    return entry


def _signal(value, seed, n_trials):
    if value is None:
        return None
    if callable(value):
        return {"callable": getattr(value, "__qualname__", type(value).__name__),
                f"sha256_seed{seed}": _sha(_disturbance(value, seed, n_trials))}
    return {"shape": list(np.shape(value)), "sha256": _sha(value)}


def _law(experiment, label, seed):
    import warnings

    from pilc.harness.experiment import LawSpec
    from pilc.laws.base import ILCLaw, jsonable

    law = experiment.laws[label]
    if isinstance(law, ILCLaw):
        return {"given_as": "ILCLaw", "law": jsonable(law.describe())}
    # A spec or a factory is described by the law it builds: a spec's parameters may name a file
    # (a stored robust design) whose contents the parameters alone do not capture. Building it
    # here also refuses a bad parameter before any run; only a design without a stabilising
    # solution is left to the cells (a parameter axis may move it to one that has).
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            built = jsonable(experiment.build(label, seed).describe())
    except NotStabilisableError as exc:
        built = {"not_stabilisable": str(exc)}
    if isinstance(law, LawSpec):
        return {"given_as": "LawSpec", "kind": law.kind, "parameters": jsonable(law.parameters), "law": built}
    return {"given_as": "factory", "factory": getattr(law, "__qualname__", type(law).__name__), "law": built}


def describe_experiment(experiment, labels, seed):
    """The experiment as JSON types: every field, arrays by shape and SHA-256, laws by description.

    A law given as a factory is built once (for ``seed``) to describe it.
    """
    from pilc.laws.base import jsonable

    return {
        "name": experiment.name,
        "description": experiment.description,
        "settings": jsonable(experiment.settings),
        "n_trials": experiment.n_trials,
        "noise_std": jsonable(experiment.noise_std),
        "model": _model(experiment.model),
        "plant": _plant(experiment.plant),
        "reference": {"shape": list(experiment.reference.shape), "sha256": _sha(experiment.reference)},
        "input_disturbance": _signal(experiment.input_disturbance, seed, experiment.n_trials),
        "output_disturbance": _signal(experiment.output_disturbance, seed, experiment.n_trials),
        "laws": {label: _law(experiment, label, seed) for label in labels},
    }


@dataclass
class SweepSpec:
    """Everything a worker needs to run any task of a sweep (module docstring).

    Attributes
    ----------
    experiment : Experiment
        With the sweep's number of trials.
    labels : list of str
    axes : list of Axis
    seeds : tuple of int
    seed_group : int
    """

    experiment: object
    labels: list
    axes: list
    seeds: tuple
    seed_group: int
    _tables: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        n_seeds = len(self.seeds)
        self.groups = [(start, min(start + self.seed_group, n_seeds)) for start in range(0, n_seeds, self.seed_group)]
        self.shape = (len(self.labels), *(len(axis) for axis in self.axes), n_seeds)
        self.relevant, self.task_shapes, self.offsets = [], [], [0]
        for label in self.labels:
            relevant = [i for i, axis in enumerate(self.axes) if axis.kind != "law_parameter" or axis.label == label]
            self.relevant.append(relevant)
            shape = (*(len(self.axes[i]) for i in relevant), len(self.groups))
            self.task_shapes.append(shape)
            self.offsets.append(self.offsets[-1] + int(np.prod(shape)))

    # ------------------------------------------------------------------ grid
    @property
    def n_cells(self):
        """Cells in the grid."""
        return int(np.prod(self.shape))

    @property
    def n_tasks(self):
        return self.offsets[-1]

    @property
    def n_runs(self):
        """Distinct runs (cells that are not copies of another law's independent axis)."""
        return sum(int(np.prod(shape[:-1])) * len(self.seeds) for shape in self.task_shapes)

    @property
    def dims(self):
        """Dimension names of a cell: ``("law", *axes, "seed")``."""
        return ("law", *(axis.name for axis in self.axes), "seed")

    def _locate(self, index):
        law = int(np.searchsorted(self.offsets, index, side="right") - 1)
        local = np.unravel_index(index - self.offsets[law], self.task_shapes[law])
        return law, [int(i) for i in local[:-1]], int(local[-1])

    def task(self, index):
        """The :class:`Task` with this index."""
        law, point, group = self._locate(index)
        label = self.labels[law]
        settings, assignments, point_key, law_key = {}, [], [], [label]
        for axis_index, value_index in zip(self.relevant[law], point):
            axis = self.axes[axis_index]
            if axis.kind == "law_parameter":
                assignments.append((axis.path, axis.values[value_index]))
                law_key.append((axis.name, value_index))
            else:
                settings[axis.name] = axis.values[value_index]
                point_key.append((axis.name, value_index))
        start, stop = self.groups[group]
        return Task(index, label, settings, tuple(assignments), tuple(self.seeds[start:stop]),
                    tuple(point_key), tuple(law_key))

    def task_runs(self, index):
        """Runs (seeds) of a task."""
        start, stop = self.groups[self._locate(index)[2]]
        return stop - start

    def cells(self, index):
        """Flat cell indices a task fills, shape ``(copies, seeds)``."""
        law, point, group = self._locate(index)
        start, stop = self.groups[group]
        strides = self._strides()
        base = law * strides[0]
        copies = np.zeros(1, dtype=np.int64)
        fixed = dict(zip(self.relevant[law], point))
        for i, axis in enumerate(self.axes):
            if i in fixed:
                base += fixed[i] * strides[i + 1]
            else:  # an axis of another law: the same run fills every value
                copies = (copies[:, None] + np.arange(len(axis)) * strides[i + 1]).ravel()
        return base + copies[:, None] + np.arange(start, stop)

    def _strides(self):
        strides = self._tables.get("strides")
        if strides is None:
            strides = self._tables["strides"] = [int(np.prod(self.shape[i + 1:])) for i in range(len(self.shape))]
        return strides

    def first_cells(self):
        """The first cell of every task (a task's cells are stored together), in task order."""
        firsts = []
        for law, shape in enumerate(self.task_shapes):
            local = np.unravel_index(np.arange(int(np.prod(shape))), shape)
            index = [np.full(local[0].shape if local else (1,), law)]
            fixed = dict(zip(self.relevant[law], local[:-1]))
            for i in range(len(self.axes)):
                index.append(fixed[i] if i in fixed else np.zeros_like(index[0]))
            index.append(np.asarray([self.groups[g][0] for g in range(len(self.groups))])[local[-1]])
            firsts.append(np.ravel_multi_index(index, self.shape))
        return np.concatenate(firsts) if firsts else np.zeros(0, dtype=np.int64)

    # ------------------------------------------------------------- building
    def variant(self, settings):
        """The experiment at a plant / experiment point."""
        return apply_point(self.experiment, settings)

    def law_maker(self, task, variant):
        """``(law, None)`` for a law shared by the task's seeds, or ``(None, seed -> law)``."""
        from pilc.harness.experiment import LawSpec
        from pilc.laws.base import ILCLaw

        law = self.experiment.laws[task.label]
        if isinstance(law, LawSpec):
            spec = law_spec_at(law, task.assignments) if task.assignments else law
            return spec.build(variant), None
        if isinstance(law, ILCLaw):
            return law, None
        if _takes_seed(law):
            return None, lambda seed: variant.build(task.label, seed)
        return variant.build(task.label, task.seeds[0]), None

    # ---------------------------------------------------------- description
    def describe(self):
        """JSON types: the experiment, the axes, the laws and seeds (stored with the results)."""
        return {
            "experiment": describe_experiment(self.experiment, self.labels, self.seeds[0]),
            "axes": [axis.describe() for axis in self.axes],
            "laws": list(self.labels),
            "seeds": list(self.seeds),
            "seed_group": self.seed_group,
        }

    def fingerprint(self, description=None):
        """SHA-256 of :meth:`describe` and the pilc version: a store resumes only the same sweep.

        Numbers are hashed by value (``_normalised``: ``0`` and ``0.0``
        are the same axis value), and the experiment file by its resolved
        path (:func:`pilc.harness.files.read_experiment`), so the same sweep
        typed differently resumes.
        """
        from pilc._version import __version__

        description = self.describe() if description is None else description
        text = json.dumps({"sweep": _normalised(description), "pilc_version": __version__}, sort_keys=True,
                          default=repr)
        return hashlib.sha256(text.encode()).hexdigest()


def _normalised(value):
    """JSON types with every whole number as an int (``1`` and ``1.0`` hash alike; booleans stay booleans)."""
    if isinstance(value, dict):
        return {str(key): _normalised(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_normalised(item) for item in value]
    if isinstance(value, (bool, np.bool_)) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return int(value) if float(value).is_integer() else float(value)
    return value


def _takes_seed(factory):
    parameters = [p for p in inspect.signature(factory).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
    return len(parameters) >= 2


def check_seeds(seeds):
    """Seeds as a tuple of distinct non-negative integers."""
    from pilc._validation import as_int

    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        seeds = [seeds]
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
        raise PilcValueError(f"seeds must be a sequence of integers >= 0, got {seeds!r}")
    if hasattr(seeds, "__len__"):
        from pilc._validation import MAX_SEEDS, require_count

        require_count(len(seeds), "the number of seeds", MAX_SEEDS, "every seed is a full run of every law")
    seeds = tuple(as_int(seed, "seed", 0) for seed in seeds)
    if not seeds:
        raise PilcValueError("seeds must hold at least one seed")
    if len(set(seeds)) != len(seeds):
        raise PilcValueError(f"seeds must be distinct, got {list(seeds)}")
    return seeds
