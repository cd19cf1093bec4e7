"""Sweep axes: which experiment field an axis changes, its values, and how a point is applied.

An axis is named after the field it changes:

* ``"law"`` - the law labels to run (a subset of the experiment's, in this
  order; default: all of them);
* a plant field, :data:`PLANT_FIELDS` (``gain_error``, ``delay``,
  ``quantisation``, ``input_limits``): the experiment's plant, a
  :class:`~pilc.LinearPlant` or :class:`~pilc.PerturbedPlant`, becomes a
  ``PerturbedPlant`` with that field set (its other fields kept);
* an experiment field, :data:`EXPERIMENT_FIELDS` (``noise_std``);
* ``"LABEL.PARAMETER"`` - a parameter of the law ``LABEL`` given as a
  :class:`~pilc.LawSpec` (``predictive.pole_radius``, ``predictive.R``,
  ``norm_optimal.Q``); a dotted tail reaches into a table parameter
  (``predictive.observer.process_noise``). Only that law depends on the
  axis: the other laws are run once per value of the axes they depend on.

Values are a sequence (``[0.0, 0.05, 0.3]``), each value stored as the
axis's coordinate, or a dict ``{coordinate: value}`` when the value itself is
not a good label (``{0.05: (0.05, -0.05)}`` for a gain error per joint).
"""

import copy
import json
import math
import numbers
from dataclasses import dataclass

import numpy as np

from pilc._validation import MAX_AXIS_VALUES, MAX_CELLS, require_count, require_memory
from pilc.errors import NotStabilisableError, PilcError, PilcTypeError, PilcValueError

__all__ = ["Axis", "PLANT_FIELDS", "EXPERIMENT_FIELDS", "LAW_AXIS", "make_axes", "parse_axis", "allowed_axes"]

LAW_AXIS = "law"
"""The axis of law labels."""

PLANT_FIELDS = ("gain_error", "delay", "quantisation", "input_limits")
"""Plant fields an axis can change (:class:`pilc.PerturbedPlant`'s parameters)."""

EXPERIMENT_FIELDS = ("noise_std",)
"""Experiment fields an axis can change."""


@dataclass(frozen=True)
class Axis:
    """One sweep axis.

    Attributes
    ----------
    name : str
        The field it changes (module docstring).
    coords : ndarray
        The coordinate of each value (numbers, or strings).
    values : tuple
        What is applied at each coordinate.
    kind : {"plant", "experiment", "law_parameter"}
    label : str or None
        The law of a ``"law_parameter"`` axis.
    path : tuple of str
        The parameter (and keys inside it) of a ``"law_parameter"`` axis.
    """

    name: str
    coords: np.ndarray
    values: tuple
    kind: str
    label: object = None
    path: tuple = ()

    def __len__(self):
        return len(self.values)

    def describe(self):
        """The axis as JSON types."""
        return {"name": self.name, "kind": self.kind, "coords": _jsonable(self.coords.tolist()),
                "values": _jsonable(list(self.values))}


def _jsonable(value):
    from pilc.laws.base import jsonable

    return jsonable(value)


def allowed_axes(experiment):
    """A sentence listing the axis names ``experiment`` accepts (for error messages)."""
    from pilc.harness.experiment import LawSpec

    specs = [label for label, law in experiment.laws.items() if isinstance(law, LawSpec)]
    law_part = (f"'LABEL.PARAMETER' for a law given as a LawSpec (here {', '.join(repr(s + '.*') for s in specs)})"
                if specs else "'LABEL.PARAMETER' for a law given as a LawSpec (this experiment has none)")
    fields = ", ".join(repr(name) for name in (LAW_AXIS, *PLANT_FIELDS, *EXPERIMENT_FIELDS))
    return f"{fields}, or {law_part}"


def _law_parameter(name, experiment):
    """``(label, path)`` of an axis ``LABEL.PARAMETER[.KEY...]``; the longest matching label wins."""
    matches = [label for label in experiment.laws if name.startswith(label + ".") and len(name) > len(label) + 1]
    if not matches:
        return None
    label = max(matches, key=len)
    return label, tuple(name[len(label) + 1:].split("."))


def _coords(name, values, given):
    """Coordinates as a 1-D array: numbers stay numbers; anything else becomes its JSON text."""
    coords = list(given)
    if all(isinstance(c, numbers.Real) and not isinstance(c, bool) for c in coords):
        if all(isinstance(c, numbers.Integral) for c in coords):
            array = np.array(coords, dtype=np.int64)
        else:
            array = np.array(coords, dtype=float)
            if not np.all(np.isfinite(array)):
                raise PilcValueError(f"axis {name!r} coordinates must be finite, got {coords}")
    elif all(isinstance(c, str) for c in coords):
        array = np.array(coords, dtype=str)
    else:
        array = np.array([c if isinstance(c, str) else json.dumps(_jsonable(c)) for c in coords], dtype=str)
    if len(set(array.tolist())) != len(array):
        raise PilcValueError(f"axis {name!r} has repeated values {array.tolist()}; each value must appear once")
    return array


def _value_list(name, values):
    """``(coords, values)`` from a sequence or a ``{coordinate: value}`` dict."""
    if isinstance(values, dict):
        coords, values = list(values.keys()), list(values.values())
    elif isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise PilcTypeError(f"axis {name!r} values must be a sequence or a dict coordinate -> value, got {values!r}")
    else:
        values = [v.item() if isinstance(v, np.generic) else v for v in values]
        coords = values
    if not values:
        raise PilcValueError(f"axis {name!r} needs at least one value")
    require_count(len(values), f"sweep axis {name!r}: the number of values", MAX_AXIS_VALUES,
                  "each value is at least one run of every law and seed")
    return _coords(name, values, coords), tuple(values)


def _perturbed(plant, settings):
    """``plant`` as a PerturbedPlant with ``settings`` (plant fields) replacing its own."""
    from pilc.lti.plants import LinearPlant, PerturbedPlant

    if isinstance(plant, PerturbedPlant):
        options = {"gain_error": plant.gain_error, "delay": plant.delay, "quantisation": plant.quantisation,
                   "input_limits": (plant.lower, plant.upper)}
    elif isinstance(plant, LinearPlant):
        options = {}
    else:
        raise PilcTypeError(
            f"sweep axes {sorted(settings)} change the plant, which must be a LinearPlant or PerturbedPlant; "
            f"the experiment's plant is a {type(plant).__name__}"
        )
    return PerturbedPlant(plant.model, **{**options, **settings})


def apply_point(experiment, settings):
    """``experiment`` with plant and experiment fields from ``settings`` (name -> value)."""
    changes = {}
    plant_settings = {name: value for name, value in settings.items() if name in PLANT_FIELDS}
    if plant_settings:
        changes["plant"] = _perturbed(experiment.plant, plant_settings)
    if "noise_std" in settings:
        changes["noise_std"] = settings["noise_std"]
    return experiment.with_changes(**changes) if changes else experiment


def law_spec_at(spec, assignments):
    """A LawSpec with ``assignments`` ``[(path, value), ...]`` set in (a copy of) its parameters."""
    from pilc.harness.experiment import LawSpec

    parameters = copy.deepcopy(spec.parameters)
    for path, value in assignments:
        table = parameters
        for key in path[:-1]:
            table = table.setdefault(key, {})
            if not isinstance(table, dict):
                raise PilcTypeError(f"parameter {'.'.join(path)}: {key!r} is not a table in law kind {spec.kind!r}")
        table[path[-1]] = copy.deepcopy(value)
    return LawSpec(spec.kind, parameters)


def _check_values(axis, experiment):
    """Apply every value alone to the experiment; a value the field refuses is an error naming the axis."""
    import warnings

    from pilc.engine.steps import as_noise_std

    for value in axis.values:
        try:
            if axis.kind == "plant":
                _perturbed(experiment.plant, {axis.name: value})
            elif axis.kind == "experiment":
                as_noise_std(value, experiment.plant.n_outputs)
                experiment.with_changes(**{axis.name: value})  # the experiment's own checks (size of the noise)
            else:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    try:
                        law_spec_at(experiment.laws[axis.label], [(axis.path, value)]).build(experiment)
                    except NotStabilisableError:
                        pass  # a design that does not exist at this value is a result of the sweep
        except PilcError as exc:
            raise type(exc)(f"sweep axis {axis.name!r}, value {value!r}: {exc}") from exc


def make_axes(experiment, axes, n_seeds=1):
    """Validated axes of a sweep: ``(labels, [Axis, ...])``.

    The number of values per axis and of cells in the grid are checked
    against ``pilc._validation.MAX_AXIS_VALUES`` and ``MAX_CELLS`` before
    any value is tried.

    Parameters
    ----------
    experiment : Experiment
    axes : dict or None
        ``name -> values`` (module docstring).
    n_seeds : int, default 1
        Seeds of the sweep (for the size of its grid).

    Returns
    -------
    labels : list of str
        The laws to run (the ``"law"`` axis, default all).
    axes : list of Axis
        The other axes, in the order given.
    """
    from pilc.harness.experiment import LawSpec

    axes = {} if axes is None else axes
    if not isinstance(axes, dict):
        raise PilcTypeError(f"axes must be a dict name -> values, got {type(axes).__name__}")
    labels = list(experiment.laws)
    made = []
    for name, values in axes.items():
        if not isinstance(name, str):
            raise PilcTypeError(f"axis names must be strings, got {name!r}")
        if name == LAW_AXIS:
            _, labels = _value_list(name, values)
            unknown = [label for label in labels if label not in experiment.laws]
            if unknown:
                raise PilcValueError(f"sweep axis 'law': unknown law label(s) {unknown}; the experiment has "
                                     f"{list(experiment.laws)}")
            labels = list(labels)
            continue
        coords, values = _value_list(name, values)
        if name in PLANT_FIELDS:
            axis = Axis(name, coords, values, "plant")
        elif name in EXPERIMENT_FIELDS:
            axis = Axis(name, coords, values, "experiment")
        else:
            found = _law_parameter(name, experiment)
            if found is None:
                raise PilcValueError(f"unknown sweep axis {name!r}; allowed: {allowed_axes(experiment)}")
            label, path = found
            if not isinstance(experiment.laws[label], LawSpec):
                specs = [lab for lab, law in experiment.laws.items() if isinstance(law, LawSpec)]
                raise PilcValueError(
                    f"sweep axis {name!r}: law {label!r} is given as a {type(experiment.laws[label]).__name__}, "
                    f"not a LawSpec, so its parameters cannot be swept (laws given as a LawSpec: {specs})"
                )
            if "/" in name or any(not key for key in path):
                raise PilcValueError(f"sweep axis {name!r}: a parameter path needs non-empty keys and no '/'")
            axis = Axis(name, coords, values, "law_parameter", label, path)
        made.append(axis)
    cells = len(labels) * n_seeds * math.prod(len(axis) for axis in made)
    sizes = " x ".join(str(n) for n in (len(labels), *(len(axis) for axis in made), n_seeds))
    require_count(cells, f"the sweep grid (law x axes x seed = {sizes}) has {cells} cells; that", MAX_CELLS,
                  "every cell is a run, and the store keeps each cell's E per trial in memory")
    require_memory(16.0 * cells * experiment.n_trials, f"the sweep store of {cells} cells x {experiment.n_trials} trials",
                   "sweep fewer values, seeds or trials")
    for axis in made:
        _check_values(axis, experiment)
    return labels, made


def _scalar(text, name="axis"):
    """A number, a boolean or a string from one token of the command line (``name``: the axis, for messages)."""
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return text.strip()
    if not math.isfinite(value):
        raise PilcValueError(f"axis {name!r}: values must be finite, got {text!r}")
    return value


def _spaced(name, text):
    """``A:B:N`` (N values from A to B) or ``A:B:N:log`` (log-spaced)."""
    parts = text.split(":")
    log = len(parts) == 4 and parts[3].strip() == "log"
    if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
        raise PilcValueError(f"axis {name!r}: a range is START:STOP:COUNT or START:STOP:COUNT:log, got {text!r}")
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise PilcValueError(f"axis {name!r}: a range is START:STOP:COUNT with numbers, got {text!r}") from None
    if count < 1 or not (math.isfinite(start) and math.isfinite(stop)):
        raise PilcValueError(f"axis {name!r}: a range needs finite ends and COUNT >= 1, got {text!r}")
    require_count(count, f"axis {name!r}: the range's COUNT", MAX_AXIS_VALUES,
                  "each value is at least one run of every law and seed")
    if log:
        if start <= 0 or stop <= 0:
            raise PilcValueError(f"axis {name!r}: a log range needs positive ends, got {text!r}")
        values = np.geomspace(start, stop, count)
    else:
        values = np.linspace(start, stop, count)
    integral = not log and all(isinstance(_scalar(part), int) for part in parts[:2])
    if integral and np.allclose(values, np.round(values)):
        return [int(v) for v in np.round(values)]
    return [float(v) for v in values]


def parse_axis(text):
    """``"NAME=V1,V2,..."`` from the command line as ``(name, values)``.

    Values are comma-separated numbers (or words: law labels, ``true``),
    ``START:STOP:COUNT`` (evenly spaced, integers when both ends are),
    ``START:STOP:COUNT:log``, or a JSON list (``gain_error=[[0.05,-0.05],[0.3,-0.3]]``).
    """
    if not isinstance(text, str) or "=" not in text:
        raise PilcValueError(f"an axis is NAME=V1,V2,..., got {text!r}")
    name, _, rest = text.partition("=")
    name, rest = name.strip(), rest.strip()
    if not name:
        raise PilcValueError(f"an axis is NAME=V1,V2,..., got {text!r} (no name)")
    if not rest:
        raise PilcValueError(f"axis {name!r} needs at least one value (NAME=V1,V2,...)")
    if rest.startswith("["):
        try:
            values = json.loads(rest)
        except json.JSONDecodeError as exc:
            raise PilcValueError(f"axis {name!r}: not a valid JSON list: {exc}") from None
        if not isinstance(values, list) or not values:
            raise PilcValueError(f"axis {name!r}: a JSON value must be a non-empty list, got {rest!r}")
        return name, values
    if ":" in rest and "," not in rest:
        return name, _spaced(name, rest)
    tokens = rest.split(",")
    if any(not token.strip() for token in tokens):
        raise PilcValueError(f"axis {name!r}: empty value in {rest!r}")
    return name, [_scalar(token, name) for token in tokens]
