"""Experiments as files: a TOML description of an :class:`~pilc.Experiment`.

``pilc run FILE.toml`` and :func:`load_experiment` read this format (Python's
``tomllib``); every path in the file is relative to the file's folder.

Top level
---------
``name`` (str, default the file's stem; it names the result folder under
``pilc run --out`` with several files, so it must be a file name: no ``/``,
a backslash, a leading ``.`` or control characters), ``description`` (str), ``dt``
(s; required), ``trials`` (int, default 10), ``seeds`` (list of distinct
int, or ``"A-B"``; default ``[0]``), ``noise_std`` (number or one per
output; default none).

Every value is checked before anything runs and a bad one is a
:class:`~pilc.errors.PilcError` naming the file, the table and the key:
booleans must be ``true`` / ``false``, numbers must be finite and real
(complex data in a signal file is refused), matrices rectangular, and
python-control or numpy never see a value pilc has not checked.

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
``LABEL`` names the law's result files (``LABEL_seedS.npz``), so it must be
a file name like ``name``.
``kind`` (one of :data:`pilc.harness.experiment.LAW_KINDS`) and the parameters of
:func:`pilc.harness.experiment.build_law`, e.g. ``weights = "normalised"``,
``Q``, ``R``, ``settling_time``, ``internal_model = {integrators = 1,
from_reference = true}``. A ``robust`` law's ``design`` file is relative to
the experiment file's folder, like every other path.

``[uncertainty]`` - what you know about the model's error (optional)
--------------------------------------------------------------------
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
import zipfile
from pathlib import Path

import control
import numpy as np

from pilc.signals import generators as signals
from pilc._validation import (MAX_SEEDS, as_bool, as_choice, as_int, as_positive, as_real_array, as_real_matrix,
                              require_count, require_finite)
from pilc.errors import PilcError, PilcFileError, PilcTypeError, PilcValueError
from pilc.harness.experiment import Experiment, LawSpec
from pilc.harness.registry import robust_designs, signal_kinds
from pilc.lti.models import as_discrete_model, zoh
from pilc.lti.plants import PerturbedPlant

__all__ = ["load_experiment", "read_experiment", "read_uncertainty", "examples_folder", "SIGNAL_KINDS"]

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


def examples_folder():
    """The folder of pilc's example files (``dc_motor.toml``, ``mimo_2x2.toml``, ...), from any working folder.

    The examples live in the repository's ``examples/``, not in the
    installed package. They are looked for, in this order, in the folder
    named by the environment variable ``PILC_EXAMPLES``, beside the source
    of the pilc that is imported (a checkout installed with ``pip install
    -e .`` or run with ``PYTHONPATH=src``), in the checkout pip installed
    pilc from (``pip install .``: the local folder its install record,
    ``direct_url.json`` of PEP 610, names), and in ``./examples``.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    PilcFileError
        None of those holds ``dc_motor.toml``; the message says where to
        get them.

    Examples
    --------
    >>> (examples_folder() / "dc_motor.toml").is_file()
    True
    """
    import os

    candidates = []
    if os.environ.get("PILC_EXAMPLES"):
        candidates.append(Path(os.environ["PILC_EXAMPLES"]))
    candidates.append(Path(__file__).resolve().parents[3] / "examples")  # src/pilc/harness/files.py -> checkout
    installed_from = _installed_from()
    if installed_from is not None:
        candidates.append(installed_from / "examples")
    candidates.append(Path.cwd() / "examples")
    for folder in candidates:
        if (folder / "dc_motor.toml").is_file():
            return folder
    raise PilcFileError("pilc's example files were not found in " + ", ".join(str(c) for c in candidates)
                        + ": they are in the repository's examples/ folder; set PILC_EXAMPLES to that folder")


def _installed_from():
    """The local folder pip installed pilc from (PEP 610's ``direct_url.json``), or ``None``."""
    import json
    from importlib import metadata
    from urllib.parse import unquote, urlparse

    try:
        record = json.loads(metadata.distribution("pilc").read_text("direct_url.json") or "null")
    except (metadata.PackageNotFoundError, ValueError, OSError):
        return None
    if not isinstance(record, dict) or "dir_info" not in record:
        return None
    url = urlparse(str(record.get("url", "")))
    return Path(unquote(url.path)) if url.scheme == "file" else None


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
    path, top, name, dt, model = _read_head(path, overrides)
    folder = path.parent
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
    if not laws_table.table:
        raise PilcValueError(f"{path} [laws] needs at least one law table")
    for label, table in laws_table.table.items():
        laws_table.get(label)
        law = _Section(table, f"{path} [laws.{label}]")
        kind = law.require("kind")
        if not isinstance(kind, str):
            raise PilcTypeError(f"{law.where} kind must be a string, got {kind!r}")
        parameters = law.rest()
        if kind == "tuned" and "uncertainty" not in parameters and uncertainty is not None:
            parameters["uncertainty"] = uncertainty
        if kind == "robust" and isinstance(parameters.get("design"), str) and parameters["design"] not in robust_designs:
            parameters["design"] = str(folder / parameters["design"])  # relative to the file, not the working folder
        laws[label] = LawSpec(kind, parameters)
    output = _Section(top.get("output", {}), f"{path} [output]")
    result = {}
    if "folder" in output.table:
        given = output.get("folder")
        if not isinstance(given, str) or not given:
            raise PilcTypeError(f"{output.where} folder must be a non-empty string, got {given!r}")
        result["folder"] = folder / given
    if "format" in output.table:
        result["format"] = as_choice(output.get("format"), f"{output.where} format", ("npz", "nc"))
    output.finish()
    description = top.get("description", "")
    if not isinstance(description, str):
        raise PilcTypeError(f"{path}: description must be a string, got {description!r}")
    trials = top.get("trials", 10)
    if isinstance(trials, float) and trials.is_integer():
        raise PilcTypeError(f"{path}: trials must be an integer, got {trials!r}")
    try:
        experiment = Experiment(
            name, model, plant, reference(0), laws, n_trials=as_int(trials, "trials", 1),
            seeds=_seeds(top.get("seeds", [0])), noise_std=top.get("noise_std"),
            input_disturbance=input_d, output_disturbance=output_d, description=description,
            settings={"file": str(path.resolve())},
        )
    except PilcError as exc:
        raise type(exc)(f"{path}: {exc}") from exc
    top.finish()
    return experiment, result


def _read_head(path, overrides=None):
    """The parsed file and what every reader of it needs: ``(path, top section, name, dt, model)``."""
    path = Path(path)
    if not path.is_file():
        raise PilcValueError(f"no such experiment file: {str(path)!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise PilcValueError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise PilcValueError(f"{path}: not a TOML file (not UTF-8 text: {exc.reason} at byte {exc.start})") from exc
    except RecursionError:
        raise PilcValueError(f"{path}: arrays or tables nested too deeply to read") from None
    data.update({key: value for key, value in (overrides or {}).items() if value is not None})
    top = _Section(data, str(path))
    name = top.get("name", path.stem)
    if not isinstance(name, str):
        raise PilcTypeError(f"{path}: name must be a string, got {name!r}")
    dt = top.require("dt")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)):
        raise PilcTypeError(f"{path}: dt must be a positive number of seconds, got {dt!r}")
    dt = as_positive(dt, f"{path}: dt")
    model = _model(_Section(top.require("model"), f"{path} [model]"), dt, path.parent)
    return path, top, name, dt, model


def read_tune_inputs(path):
    """What ``pilc tune`` designs from: ``(name, model, reference, uncertainty, noise_std)`` of an
    experiment file (its ``[model]``, ``[reference]``, optional ``[uncertainty]`` and ``noise_std``;
    the other tables are not read)."""
    path, top, name, dt, model = _read_head(path)
    reference, _ = _signal(_Section(top.require("reference"), f"{path} [reference]"), dt, path.parent, seeded=False)
    uncertainty = read_uncertainty(top.get("uncertainty", {}), model, dt, path.parent, f"{path} [uncertainty]")
    return name, model, reference(0), uncertainty, top.get("noise_std")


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
            raise PilcValueError(f"seeds as a string must be 'A-B' with integers A, B >= 0, got {value!r}") from exc
        if last < first:
            raise PilcValueError(f"seeds 'A-B' needs A <= B, got {value!r}")
        require_count(last - first + 1, f"seeds {value!r}: the number of seeds", MAX_SEEDS,
                      "every seed is a full run of every law")
        return tuple(range(first, last + 1))
    if isinstance(value, int) and not isinstance(value, bool):
        return (value,)
    if not isinstance(value, list):
        raise PilcTypeError(f"seeds must be a list of integers or 'A-B', got {value!r}")
    return tuple(value)


def _matrix(value, name):
    """A TOML array of arrays as a finite float matrix (a ragged or non-numeric one is refused by name)."""
    if isinstance(value, list) and value and all(isinstance(row, list) for row in value):
        lengths = {len(row) for row in value}
        if len(lengths) > 1:
            raise PilcValueError(f"{name} must be a rectangular matrix (rows of equal length), got rows of "
                                 f"lengths {sorted(lengths)}")
    return as_real_matrix(value, name)


def _polynomial(value, name):
    """A TOML list of coefficients (or nested lists of them) as finite floats, checked before python-control."""
    array = as_real_array(value, name, "a list of real coefficients")
    if array.size == 0:
        raise PilcValueError(f"{name} must hold at least one coefficient")
    require_finite(array, name)
    return array


def _model(section, dt, folder):
    discrete = as_bool(section.get("discrete", False), f"{section.where} discrete")
    kinds = [key for key in ("tf", "ss", "npz") if key in section.table]
    if len(kinds) != 1:
        raise PilcValueError(f"{section.where} needs exactly one of 'tf', 'ss', 'npz', got {kinds or 'none'}")
    kind = kinds[0]
    spec = section.get(kind)
    if kind == "npz":
        A, B, C = _npz_model(_data_path(folder, spec, f"{section.where} npz"), section.where)
        model = as_discrete_model((A, B, C, dt), name=section.where)
    elif kind == "ss":
        table = _Section(spec, f"{section.where} ss")
        A, B, C = (_matrix(table.require(key), f"{section.where} ss.{key}") for key in ("A", "B", "C"))
        table.finish()
        n = A.shape[0]
        if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n:
            raise PilcValueError(f"{section.where} ss: A must be n x n, B n x m and C p x n; got A {A.shape}, "
                                 f"B {B.shape}, C {C.shape}")
        if discrete:
            model = as_discrete_model((A, B, C, dt), name=section.where)
        else:
            model = zoh(control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1]))), dt)
    else:
        table = _Section(spec, f"{section.where} tf")
        num, den = table.require("num"), table.require("den")
        table.finish()
        order = section.get("order")
        if _depth(num) >= 3 or _depth(den) >= 3:
            from pilc.lti.realisation import from_transfer_matrix

            if discrete:
                raise PilcValueError(f"{section.where}: a transfer matrix must be continuous, not discrete = true (it is "
                                     "realised, then ZOH)")
            for value, key in ((num, "num"), (den, "den")):
                _polynomial_matrix(value, f"{section.where} tf.{key}")
            if order is not None:
                order = as_int(order, f"{section.where} order", 1)
            realised = from_transfer_matrix(num, den, dt, order=order)
            model = realised.full if order is None else realised.model
        else:
            if order is not None:
                raise PilcValueError(f"{section.where}: order applies to transfer matrices only")
            num, den = _polynomial(num, f"{section.where} tf.num"), _polynomial(den, f"{section.where} tf.den")
            if num.ndim != 1 or den.ndim != 1:
                raise PilcValueError(f"{section.where} tf: num and den must both be lists of coefficients, or both "
                                     "nested p x m lists of them (a transfer matrix)")
            if not np.any(den):
                raise PilcValueError(f"{section.where} tf.den must not be all zeros")
            den = np.trim_zeros(den, "f")
            if np.trim_zeros(num, "f").size > den.size:
                raise PilcValueError(f"{section.where} tf: the transfer function must be proper (num of degree at "
                                     f"most den's, {den.size - 1})")
            try:
                system = control.tf(num, den, dt if discrete else 0)
            except (ValueError, TypeError) as exc:
                raise PilcValueError(f"{section.where} tf: python-control refused num / den: {exc}") from exc
            model = as_discrete_model(system, name=section.where) if discrete else zoh(system, dt)
    section.finish()
    return model


def _polynomial_matrix(value, name):
    """Check a nested ``p x m`` list of coefficient lists (a transfer matrix's num or den)."""
    if not isinstance(value, list) or not value or not all(isinstance(row, list) and row for row in value):
        raise PilcValueError(f"{name} of a transfer matrix must be p x m nested lists of coefficients")
    widths = {len(row) for row in value}
    if len(widths) > 1:
        raise PilcValueError(f"{name} must have rows of equal length, got lengths {sorted(widths)}")
    for row in value:
        for entry in row:
            _polynomial(entry, name)


def _data_path(folder, given, name):
    """A data file named in the experiment file, relative to its folder, that exists."""
    if not isinstance(given, str) or not given:
        raise PilcTypeError(f"{name} must be a file name (a string), got {given!r}")
    path = folder / given
    if not path.is_file():
        raise PilcValueError(f"{name}: no such file: {str(path)!r}")
    return path


def _npz_model(path, where):
    """Arrays ``A``, ``B``, ``C`` of a discrete model from an ``.npz`` file, every failure by name."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            if not hasattr(archive, "files"):
                raise PilcValueError(f"{where} npz: {str(path)!r} is not an .npz archive")
            missing = [key for key in ("A", "B", "C") if key not in archive.files]
            if missing:
                raise PilcValueError(f"{where} npz: {str(path)!r} has no array(s) {missing} (it needs A, B, C)")
            return tuple(_checked_array(archive[key], f"{where} npz {key}") for key in ("A", "B", "C"))
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        if isinstance(exc, PilcError):
            raise
        raise PilcValueError(f"{where} npz: {str(path)!r} cannot be read as .npz arrays A, B, C: {exc}") from exc


def _checked_array(array, name):
    """A stored array as finite reals (complex, object or non-finite data refused)."""
    array = as_real_array(array, name)
    require_finite(array, name)
    return array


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
    if any(key in section.table for key in ("tf", "ss", "npz")) or "discrete" in section.table:
        dynamics = _model(section, dt, folder)
    else:
        section.finish()
        dynamics = design
    if "input_limits" in options:
        limits = options["input_limits"]
        if not isinstance(limits, list) or len(limits) != 2:
            raise PilcValueError(f"{path} [plant] input_limits must be [lower, upper]")
        options["input_limits"] = tuple(limits)
    if not options:
        return dynamics
    try:
        return PerturbedPlant(dynamics, **options)
    except PilcError as exc:
        raise type(exc)(f"{path} [plant]: {exc}") from exc


def _file_signal(path, where):
    """A signal file's samples as a finite real array; every read or format failure names the file."""
    if path.suffix not in (".npy", ".csv"):
        raise PilcValueError(f"{where} path: a signal file must be .csv or .npy, got {str(path)!r}")
    try:
        if path.suffix == ".npy":
            array = np.load(path, allow_pickle=False)
            if not isinstance(array, np.ndarray):
                raise PilcValueError(f"{where} path: {str(path)!r} is not a .npy array")
        else:
            text = path.read_text(encoding="utf-8").splitlines()
            skip = 1 if text and any(c.isalpha() for c in text[0]) else 0
            array = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2)
    except (OSError, ValueError, UnicodeDecodeError, EOFError) as exc:
        if isinstance(exc, PilcError):
            raise
        raise PilcValueError(f"{where} path: {str(path)!r} cannot be read as a signal: {exc}") from exc
    array = _checked_array(array, f"{where} {path.name}")
    if array.ndim not in (1, 2) or array.shape[0] == 0:
        raise PilcValueError(f"{where} path: {str(path)!r} must hold a (time,) or (time, channel) array, got shape "
                             f"{array.shape}")
    return array


def _signal(section, dt, folder, seeded):
    """A function ``seed -> (time, channel) array`` for a reference or disturbance table, and whether it is seeded.

    A generator's parameters without a default are required; a generator with
    a ``seed`` parameter draws a disturbance (``seeded``) from each run's seed.
    """
    kind = section.require("kind")
    if kind == "file":
        array = _file_signal(_data_path(folder, section.require("path"), f"{section.where} path"), section.where)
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
    for key, value in parameters.items():
        default = accepted[key].default
        if isinstance(value, str) and isinstance(default, (int, float)) and not isinstance(default, bool):
            raise PilcTypeError(f"{section.where} {key} must be a number, got {value!r}")
    if seeded and "seed" in inspect.signature(generator).parameters:
        generator(dt, **parameters, seed=0)  # a bad parameter is refused now, not in the first run
        return (lambda seed: generator(dt, **parameters, seed=seed)), True
    try:
        array = generator(dt, **parameters)
    except PilcError as exc:
        raise type(exc)(f"{section.where}: {exc}") from exc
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
