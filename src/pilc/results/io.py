"""Saving and loading results: ``.npz`` always, netCDF with the ``netcdf`` extra.

A :class:`~pilc.TrialResult` is written with every array and its metadata
(label, ``dt``, divergence flag, the law's description, the seed, the pilc
version) and read back equal (:func:`load`):

* ``.npz`` (``numpy.savez``): no dependency beyond numpy; the metadata is a
  JSON string in the archive.
* ``.nc`` (netCDF-4 through ``xarray`` and ``h5netcdf``, ``pip install
  "pilc[netcdf]"``): named dimensions ``trial``, ``time``, ``output``,
  ``input`` (:func:`to_xarray`); readable by any netCDF tool. The metadata is
  a JSON string attribute.

Format version 1: variables ``reference (time, output)``, ``outputs``,
``true_outputs (trial, time, output)``, ``inputs (trial, time, input)``,
``E``, ``E_true (trial)``; attributes ``label``, ``dt`` (NaN when unknown),
``diverged`` (empty when not), ``metadata`` (JSON), ``pilc_version``,
``format_version``.
"""

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from pilc.errors import PilcError, PilcFileError, PilcTypeError, PilcValueError
from pilc.results.atomic import atomic_write

__all__ = ["save", "result_bytes", "load", "load_extra", "to_xarray", "from_xarray", "FORMAT_VERSION"]

FORMAT_VERSION = 1

_ARRAYS = ("reference", "outputs", "true_outputs", "inputs")


def _attributes(result):
    from pilc._version import __version__

    dt = float(result.dt) if isinstance(result.dt, (int, float)) and not isinstance(result.dt, bool) else float("nan")
    return {
        "label": result.label,
        "dt": dt,
        "diverged": result.diverged or "",
        "metadata": json.dumps(result.metadata),
        "pilc_version": __version__,
        "format_version": FORMAT_VERSION,
    }


def _result(arrays, attributes):
    from pilc.results.trial_result import TrialResult

    version = int(attributes.get("format_version", -1))
    if version != FORMAT_VERSION:
        raise PilcValueError(f"unsupported result format version {version}; this pilc reads version {FORMAT_VERSION}")
    dt = float(attributes["dt"])
    return TrialResult(
        reference=arrays["reference"], outputs=arrays["outputs"], true_outputs=arrays["true_outputs"],
        inputs=arrays["inputs"], dt=None if np.isnan(dt) else dt, label=str(attributes["label"]),
        diverged=str(attributes["diverged"]) or None, metadata=json.loads(str(attributes["metadata"])),
    )


def _suffix(path):
    if not isinstance(path, (str, os.PathLike)):
        raise PilcTypeError(f"path must be a str or os.PathLike ending in .npz or .nc, got {path!r}")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".npz", ".nc"):
        raise PilcValueError(f"path must end in .npz or .nc, got {str(path)!r}")
    return path, suffix


def save(result, path, extra=None):
    """Write ``result`` (a TrialResult) to ``path`` (``.npz`` or ``.nc``), atomically.

    The file is made in memory (:func:`result_bytes`) and replaced whole
    (:func:`pilc.results.atomic.atomic_write`): a crash while writing leaves
    the previous file, if any, intact, and a full disk is one ``OSError`` of
    a plain write, never a failure inside the HDF5 library.

    Parameters
    ----------
    result : TrialResult
    path : str or pathlib.Path
    extra : dict, optional
        More arrays to store beside the result, ``name -> (dimension names,
        array)`` (the names of the netCDF dimensions; ``.npz`` keeps the
        array under ``name``). :func:`load` ignores them; :func:`load_extra`
        reads them.

    Raises
    ------
    PilcFileError
        The file cannot be written (its folder is missing, the disk is full,
        the folder is read-only); the message says which and why.
    """
    path, suffix = _suffix(path)
    folder = path.parent
    if not folder.is_dir():
        raise PilcFileError(f"path {str(path)!r} cannot be written: the folder {str(folder)!r} does not exist or is "
                            "not a folder")
    data = result_bytes(result, suffix, extra)
    try:
        atomic_write(path, data)
    except OSError as exc:
        raise PilcFileError(f"path {str(path)!r} cannot be written: {exc.strerror or exc}") from exc


def result_bytes(result, suffix, extra=None):
    """The bytes of the file :func:`save` writes for ``result`` (``suffix`` ``".npz"`` or ``".nc"``).

    Parameters
    ----------
    result : TrialResult
    suffix : {".npz", ".nc"}
    extra : dict, optional
        As for :func:`save`.
    """
    from pilc.results.trial_result import TrialResult

    if not isinstance(result, TrialResult):
        raise PilcTypeError(f"result must be a pilc.TrialResult, got {type(result).__name__}")
    if suffix not in (".npz", ".nc"):
        raise PilcValueError(f"suffix must be '.npz' or '.nc', got {suffix!r}")
    extra = {} if extra is None else dict(extra)
    taken = set(_ARRAYS) | {"E", "E_true", "attributes"}
    if taken & set(extra):
        raise PilcValueError(f"extra array names must not be any of {sorted(taken)}, got {sorted(taken & set(extra))}")
    if suffix == ".npz":
        buffer = io.BytesIO()
        np.savez(buffer, **{name: getattr(result, name) for name in _ARRAYS},
                 attributes=np.array(json.dumps(_attributes(result))),
                 **{name: np.asarray(array) for name, (_, array) in extra.items()})
        return buffer.getvalue()
    dataset = to_xarray(result)
    for name, (dims, array) in extra.items():
        dataset[name] = (tuple(dims), np.asarray(array))
    return bytes(dataset.to_netcdf(engine="h5netcdf"))


def load_extra(path, names):
    """The arrays ``names`` that :func:`save` stored beside a result (``extra``), as ``{name: ndarray}``.

    Parameters
    ----------
    path : str or pathlib.Path
    names : iterable of str
    """
    path, suffix = _suffix(path)
    if not path.is_file():
        raise PilcFileError(f"no such file: {str(path)!r}")
    names = list(names)
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as archive:
            missing = [name for name in names if name not in archive.files]
            arrays = {name: archive[name] for name in names if name in archive.files}
    else:
        with _xarray().open_dataset(path, engine="h5netcdf") as dataset:
            missing = [name for name in names if name not in dataset.variables]
            arrays = {name: np.asarray(dataset[name].values) for name in names if name in dataset.variables}
    if missing:
        raise PilcValueError(f"{str(path)!r} has no array(s) {missing}")
    return arrays


def load(path):
    """Read a result written by :func:`~pilc.results.io.save` (or :meth:`pilc.TrialResult.save`).

    Parameters
    ----------
    path : str or pathlib.Path

    Returns
    -------
    TrialResult
    """
    path, suffix = _suffix(path)
    if not path.is_file():
        raise PilcFileError(f"no such file: {str(path)!r}" + (" (it is a folder)" if path.is_dir() else ""))
    not_ours = f"{str(path)!r} is not a result written by pilc"
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as archive:
                arrays = {name: archive[name] for name in _ARRAYS}
                attributes = json.loads(str(archive["attributes"]))
        except OSError as exc:
            raise PilcFileError(f"cannot read {str(path)!r}: {exc.strerror or exc}") from exc
        except (ValueError, KeyError, zipfile.BadZipFile) as exc:
            raise PilcValueError(f"{not_ours}: {exc}") from exc
        try:
            return _result(arrays, attributes)
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            if isinstance(exc, PilcError):
                raise
            raise PilcValueError(f"{not_ours}: its attributes are incomplete or malformed ({exc})") from exc
    xarray = _xarray()
    try:
        with xarray.open_dataset(path, engine="h5netcdf") as dataset:
            return from_xarray(dataset.load())
    except (OSError, ValueError, KeyError) as exc:
        if isinstance(exc, PilcError):
            raise
        raise PilcValueError(f"{not_ours} (netCDF): {exc}") from exc


def _xarray():
    try:
        import xarray
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise PilcValueError('netCDF needs the netcdf extra: pip install "pilc[netcdf]"') from exc
    return xarray


def to_xarray(result):
    """``result`` as an ``xarray.Dataset`` (module docstring: variables and attributes).

    Parameters
    ----------
    result : TrialResult

    Returns
    -------
    xarray.Dataset
    """
    xarray = _xarray()
    n_trials, n_samples, m_y = result.outputs.shape
    step = result.dt if isinstance(result.dt, float) else 1.0
    coords = {
        "trial": np.arange(1, n_trials + 1),
        "time": np.arange(n_samples) * step,
        "output": np.arange(m_y),
        "input": np.arange(result.inputs.shape[2]),
    }
    variables = {
        "reference": (("time", "output"), result.reference),
        "outputs": (("trial", "time", "output"), result.outputs),
        "true_outputs": (("trial", "time", "output"), result.true_outputs),
        "inputs": (("trial", "time", "input"), result.inputs),
        "E": (("trial",), result.E),
        "E_true": (("trial",), result.E_true),
    }
    return xarray.Dataset(variables, coords=coords, attrs=_attributes(result))


def from_xarray(dataset):
    """The TrialResult stored in a dataset made by :func:`to_xarray`.

    Parameters
    ----------
    dataset : xarray.Dataset

    Returns
    -------
    TrialResult
    """
    return _result({name: np.asarray(dataset[name].values) for name in _ARRAYS}, dict(dataset.attrs))
