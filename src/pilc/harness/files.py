"""Experiments as files: a TOML description of an :class:`~pilc.Experiment`.

``pilc run FILE.toml`` and :func:`load_experiment` read this format (Python's
``tomllib``); every path in the file is relative to the file's folder.

Top level
---------
``name`` (str), ``description`` (str), ``dt`` (s; required), ``trials``
(int, default 10), ``seeds`` (list of int, or ``"A-B"``; default ``[0]``),
``noise_std`` (number or one per output; default none).

``[model]`` - the design model; ``[plant]`` - the "true" plant (default: the model)
------------------------------------------------------------------------------------
One of

* ``tf = {num = [...], den = [...]}``: a transfer function, continuous unless
  ``discrete = true`` (then ``dt``), discretised by a zero-order hold at
  ``dt``; ``num`` and ``den`` nested ``p x m`` for a transfer matrix, realised
  by :func:`pilc.lti.realisation.from_transfer_matrix` (entry by entry, stacked;
  ``order = n`` reduces it by balanced truncation with the DC gain kept);
* ``ss = {A = [[...]], B = [[...]], C = [[...]]}``: state space, continuous
  unless ``discrete = true``;
* ``npz = "file.npz"``: arrays ``A``, ``B``, ``C`` of a discrete model.

``[plant]`` also takes :class:`~pilc.PerturbedPlant`'s ``gain_error``,
``delay``, ``quantisation`` and ``input_limits = [lower, upper]``.

``[reference]`` and ``[disturbance.input]``, ``[disturbance.output]``
----------------------------------------------------------------------
``kind`` and its parameters (``duration`` in seconds; ``include_end = true``
samples ``t = duration`` too):

* ``"sine"``: ``frequency`` (Hz), ``amplitude``, ``phase``, ``offset`` (:func:`pilc.signals.generators.sine`);
* ``"piecewise_linear"``: ``knots = [[t, value], ...]`` (:func:`pilc.signals.generators.piecewise_linear`);
* ``"step"``: ``size``, ``time`` (:func:`pilc.signals.generators.step`);
* ``"filtered_square"``: ``amplitude``, ``period``, ``time_constant``,
  ``noise_variance``, ``noise = "after" | "filtered"``, ``start``
  (:func:`pilc.signals.generators.filtered_square`); its noise is drawn from each run's
  seed;
* ``"file"``: ``path`` to a ``.csv`` (comma-separated, one column per channel,
  optional header row) or ``.npy`` file;
* any other kind of :data:`pilc.harness.registry.signal_kinds`, with the
  parameters of its generator; the robot study registers ``"pick_and_place"``
  (:func:`pilc.studies.robot.arm.pick_and_place_reference`: ``arm = [l1, l2]``,
  ``pick``, ``via1``, ``via2``, ``place``, ``segment_duration``, ``dwell``,
  ``profile``, ``elbow``, as joint angles relative to the start).

A disturbance table also takes ``between_trials = "reset" | "rest"``:
every trial sees the same disturbance from the zero state (``"reset"``, the
default), or the disturbance keeps acting between trials and every trial
after the first starts at rest under it (``"rest"``,
:func:`pilc.signals.generators.per_trial_from_rest`).

``[laws.LABEL]`` - one table per law
------------------------------------
``kind`` (one of :data:`pilc.harness.experiment.LAW_KINDS`) and the parameters of
:func:`pilc.harness.experiment.build_law`, e.g. ``weights = "normalised"``,
``Q``, ``R``, ``settling_time``, ``internal_model = {integrators = 1,
from_reference = true}``.

``[uncertainty]`` - what you know about the model's error (optional)
-------------------------------------------------------------------
The set a ``"tuned"`` law and ``pilc tune`` design for, in your own words
(:meth:`pilc.robust.Uncertainty.from_words`): ``gain_error = 0.2`` or
``gain = [0.8, 1.2]``, ``delay_up_to = 2`` or ``delay = [0, 2]``,
``weight = 0.05``, ``noise_std``, ``second_model = {tf = {...}}`` (as
``[model]``: "the load may be 50% heavier") with ``second_model_factor``,
``default = true``. Without it the default set is used
(:meth:`pilc.robust.Uncertainty.default`). A ``"tuned"`` law's own
``uncertainty = {...}`` replaces it.

``[output]``
------------
``folder`` (where ``pilc run`` writes the runs, ``summary.json`` and the
figure), ``format = "npz" | "nc"``.
"""

import inspect
import tomllib
from pathlib import Path

import control
import numpy as np

from pilc.signals import generators as signals
from pilc._validation import as_choice, as_int
from pilc.errors import PilcTypeError, PilcValueError
from pilc.harness.experiment import Experiment, LawSpec
from pilc.harness.registry import signal_kinds
from pilc.lti.models import as_discrete_model, zoh
from pilc.lti.plants import PerturbedPlant

__all__ = ["load_experiment", "read_experiment", "read_uncertainty", "SIGNAL_KINDS"]

for _kind in ("sine", "piecewise_linear", "step", "filtered_square"):
    signal_kinds.register(_kind, getattr(signals, _kind))

SIGNAL_KINDS = signal_kinds
"""``kind`` values of the reference and disturbance tables besides ``"file"``
(:data:`pilc.harness.registry.signal_kinds`)."""

_PLANT_OPTIONS = ("gain_error", "delay", "quantisation", "input_limits")


class _Section:
    """A table of the file with the keys read so far, so that unknown keys are reported."""

    def __init__(self, table, where):
        if not isinstance(table, dict):
            raise PilcTypeError(f"{where} must be a table, got {type(table).__name__}")
        self.table, self.where, self.used = table, where, set()

    def get(self, key, default=None):
        self.used.add(key)
        return self.table.get(key, default)

    def require(self, key):
        if key not in self.table:
            raise PilcValueError(f"{self.where} needs {key!r}")
        return self.get(key)

    def rest(self, exclude=()):
        """The keys not read yet (as a dict), minus ``exclude``."""
        return {k: v for k, v in self.table.items() if k not in self.used and k not in exclude}

    def finish(self):
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise PilcValueError(f"{self.where} has unknown key(s) {unknown}")


def load_experiment(path, **overrides):
    """Read an experiment file (module docstring).

    Parameters
    ----------
    path : str or pathlib.Path
        A ``.toml`` file.
    **overrides
        Replace top-level settings (``trials``, ``seeds``, ``noise_std``).

    Returns
    -------
    Experiment
    """
    experiment, _ = read_experiment(path, **overrides)
    return experiment


def read_experiment(path, **overrides):
    """:func:`load_experiment` and the file's ``[output]`` table: ``(experiment, output)``.

    Parameters
    ----------
    path : str or pathlib.Path
    **overrides
        As for :func:`load_experiment`.
    """
    path = Path(path)
    if not path.is_file():
        raise PilcValueError(f"no such experiment file: {str(path)!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise PilcValueError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise PilcValueError(f"{path}: not a TOML file (not UTF-8 text: {exc.reason} at byte {exc.start})") from exc
    data.update({key: value for key, value in overrides.items() if value is not None})
    top = _Section(data, str(path))
    folder = path.parent
    name = str(top.get("name", path.stem))
    dt = top.require("dt")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0:
        raise PilcValueError(f"{path}: dt must be a positive number of seconds, got {dt!r}")
    dt = float(dt)
    model = _model(_Section(top.require("model"), f"{path} [model]"), dt, folder)
    plant = _plant(top.get("plant"), model, dt, folder, path)
    reference, _ = _signal(_Section(top.require("reference"), f"{path} [reference]"), dt, folder, seeded=False)
    disturbance = _Section(top.get("disturbance", {}), f"{path} [disturbance]")
    input_d = _disturbance(disturbance.get("input"), dt, folder, f"{path} [disturbance.input]")
    output_d = _disturbance(disturbance.get("output"), dt, folder, f"{path} [disturbance.output]")
    disturbance.finish()
    uncertainty = top.get("uncertainty")
    if uncertainty is not None:
        # checked here, so that a wrong key is reported before any law is built
        read_uncertainty(uncertainty, model, dt, folder, f"{path} [uncertainty]")
    laws_table = _Section(top.require("laws"), f"{path} [laws]")
    laws = {}
    for label, table in laws_table.table.items():
        laws_table.get(label)
        law = _Section(table, f"{path} [laws.{label}]")
        kind = law.require("kind")
        parameters = law.rest()
        if kind == "tuned" and "uncertainty" not in parameters and uncertainty is not None:
            parameters["uncertainty"] = uncertainty
        laws[label] = LawSpec(kind, parameters)
    output = top.get("output", {})
    if not isinstance(output, dict):
        raise PilcTypeError(f"{path} [output] must be a table")
    output = {key: (folder / value if key == "folder" else value) for key, value in output.items()}
    experiment = Experiment(
        name, model, plant, reference(0), laws, n_trials=as_int(top.get("trials", 10), "trials", 1),
        seeds=_seeds(top.get("seeds", [0])), noise_std=top.get("noise_std"),
        input_disturbance=input_d, output_disturbance=output_d, description=str(top.get("description", "")),
        settings={"file": str(path)},
    )
    top.finish()
    return experiment, output


def read_uncertainty(table, model, dt, folder, where="[uncertainty]"):
    """An :class:`~pilc.robust.Uncertainty` from a file's table in the user's words
    (:meth:`pilc.robust.Uncertainty.from_words`; ``second_model`` is a table like ``[model]``)."""
    from pilc.robust.uncertainty import Uncertainty

    return Uncertainty.from_words(table, model, build_model=lambda spec, name: _model(_Section(spec, name), dt, folder),
                                  where=where)


def _seeds(value):
    if isinstance(value, str):
        try:
            first, last = (int(part) for part in value.split("-"))
        except ValueError as exc:
            raise PilcValueError(f"seeds as a string must be 'A-B', got {value!r}") from exc
        if last < first:
            raise PilcValueError(f"seeds 'A-B' needs A <= B, got {value!r}")
        return tuple(range(first, last + 1))
    if isinstance(value, int) and not isinstance(value, bool):
        return (value,)
    if not isinstance(value, list):
        raise PilcTypeError(f"seeds must be a list of integers or 'A-B', got {value!r}")
    return tuple(value)


def _model(section, dt, folder):
    discrete = bool(section.get("discrete", False))
    kinds = [key for key in ("tf", "ss", "npz") if key in section.table]
    if len(kinds) != 1:
        raise PilcValueError(f"{section.where} needs exactly one of 'tf', 'ss', 'npz', got {kinds or 'none'}")
    kind = kinds[0]
    spec = section.get(kind)
    if kind == "npz":
        with np.load(folder / spec) as archive:
            model = as_discrete_model((archive["A"], archive["B"], archive["C"], dt), name=section.where)
    elif kind == "ss":
        table = _Section(spec, f"{section.where} ss")
        A, B, C = (np.array(table.require(key), dtype=float) for key in ("A", "B", "C"))
        table.finish()
        if discrete:
            model = as_discrete_model((A, B, C, dt), name=section.where)
        else:
            model = zoh(control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1]))), dt)
    else:
        table = _Section(spec, f"{section.where} tf")
        num, den = table.require("num"), table.require("den")
        table.finish()
        order = section.get("order")
        if _depth(num) >= 3:
            from pilc.lti.realisation import from_transfer_matrix

            if discrete:
                raise PilcValueError(f"{section.where}: a transfer matrix must be continuous (it is realised, then ZOH)")
            realised = from_transfer_matrix(num, den, dt, order=order)
            model = realised.full if order is None else realised.model
        else:
            if order is not None:
                raise PilcValueError(f"{section.where}: order applies to transfer matrices only")
            system = control.tf(num, den, dt if discrete else 0)
            model = as_discrete_model(system, name=section.where) if discrete else zoh(system, dt)
    section.finish()
    return model


def _depth(value):
    depth = 0
    while isinstance(value, list) and value:
        depth += 1
        value = value[0]
    return depth


def _plant(table, design, dt, folder, path):
    if table is None:
        return design
    section = _Section(table, f"{path} [plant]")
    options = {key: section.get(key) for key in _PLANT_OPTIONS if key in section.table}
    if any(key in section.table for key in ("tf", "ss", "npz")):
        dynamics = _model(section, dt, folder)
    else:
        section.finish()
        dynamics = design
    if "input_limits" in options:
        limits = options["input_limits"]
        if not isinstance(limits, list) or len(limits) != 2:
            raise PilcValueError(f"{path} [plant] input_limits must be [lower, upper]")
        options["input_limits"] = tuple(limits)
    return PerturbedPlant(dynamics, **options) if options else dynamics


def _file_signal(path):
    if path.suffix == ".npy":
        return np.load(path)
    if path.suffix == ".csv":
        text = path.read_text().splitlines()
        skip = 0
        if text and any(c.isalpha() for c in text[0]):
            skip = 1
        return np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2)
    raise PilcValueError(f"signal file must be .csv or .npy, got {str(path)!r}")


def _signal(section, dt, folder, seeded):
    """A function ``seed -> (time, channel) array`` for a reference or disturbance table, and whether it is seeded.

    A generator's parameters without a default are required; a generator with
    a ``seed`` parameter draws a disturbance (``seeded``) from each run's seed.
    """
    kind = section.require("kind")
    if kind == "file":
        array = np.asarray(_file_signal(folder / section.require("path")), dtype=float)
        section.finish()
        array = array[:, None] if array.ndim == 1 else array
        return (lambda seed: array), False
    if not isinstance(kind, str) or kind not in signal_kinds:
        raise PilcValueError(f"{section.where} kind must be one of {['file', *signal_kinds]}, got {kind!r}")
    generator = signal_kinds.lookup(kind)
    accepted = {name: p for name, p in inspect.signature(generator).parameters.items()
                if name not in ("dt", "seed") and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    parameters = {name: (section.require(name) if p.default is p.empty else section.get(name))
                  for name, p in accepted.items() if p.default is p.empty or name in section.table}
    section.finish()
    if seeded and "seed" in inspect.signature(generator).parameters:
        return (lambda seed: generator(dt, **parameters, seed=seed)), True
    array = generator(dt, **parameters)
    return (lambda seed: array), False


def _disturbance(table, dt, folder, where):
    if table is None:
        return None
    if not isinstance(table, dict):
        raise PilcTypeError(f"{where} must be a table, got {type(table).__name__}")
    table = dict(table)
    between = as_choice(table.pop("between_trials", "reset"), f"{where} between_trials", ("reset", "rest"))
    make, per_seed = _signal(_Section(table, where), dt, folder, seeded=True)
    if between == "rest":
        return lambda seed, n_trials: signals.per_trial_from_rest(make(seed), n_trials)
    if per_seed:
        return make
    return make(0)
