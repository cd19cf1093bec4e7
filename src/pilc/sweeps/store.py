"""The sweep store: a netCDF file that survives a kill, resumes, and can be read while it grows.

Layout of ``OUT.nc`` (netCDF-4 through xarray and h5netcdf): dimensions
``(law, *axes, seed, trial)``; variables

* ``E``, ``E_true`` ``(law, *axes, seed, trial)``: E_k on the measured and on
  the noise-free output (NaN from a divergence on, and for a cell not run);
* ``diverged``, ``failed``, ``done`` ``(law, *axes, seed)``, int8 0/1: the
  run diverged (a result, not an error); the law could not be built or run
  (``reason`` says why); the cell is stored;
* ``reason`` (text: the divergence or failure, empty otherwise), ``warning``
  (warnings the run emitted), ``seconds`` (run time of the cell: its task's
  wall time shared among the task's seeds, a design included when the task
  built one);

attributes ``sweep`` (JSON: the experiment's full description, the axes with
their values, the laws, the seeds), ``fingerprint``, ``pilc_version``,
``format_version``.

How a kill is survived. While a sweep runs, each batch of results goes to a
small file of its own in ``OUT.nc.parts/`` (``part-N.npz``, written under a
temporary name, flushed to disk and renamed when closed, so a part is either
complete or absent). ``OUT.nc`` itself is only ever replaced whole (written
to a temporary file, then renamed; both by :func:`pilc.results.atomic.atomic_write`), at the start, every few minutes and at the
end, when the parts it absorbed are deleted. A SIGKILL at any moment leaves
``OUT.nc`` and the parts readable; resuming absorbs the parts and runs only
the cells not stored. Parts are ``.npz`` rather than netCDF because a small
netCDF file costs hundreds of times more to write
(``docs/sweeps.md``, ``python benchmarks/sweep.py parts``).

Reading while a sweep runs: :func:`open_sweep` (``OUT.nc`` plus the parts, at
any moment), or ``xarray.open_dataset("OUT.nc")`` for the state of the last
consolidation. The writer never opens ``OUT.nc`` for writing, so a reader
holding it open (HDF5 locks open files) never blocks the sweep.
"""

import json
import os
import time
from pathlib import Path

import numpy as np

from pilc.errors import PilcValueError
from pilc.results.atomic import atomic_write, remove_temporaries

__all__ = ["SweepState", "SweepStore", "open_sweep", "FORMAT_VERSION", "check_store_path"]

FORMAT_VERSION = 1

_CELL_FLAGS = ("diverged", "failed", "done")
_TEXTS = ("reason", "warning")


def _xarray():
    try:
        import h5netcdf  # noqa: F401
        import xarray
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise PilcValueError('a sweep store needs the sweep extra: pip install "pilc[sweep]"') from exc
    return xarray


class SweepState:
    """Every cell's results in memory, by flat cell index (:mod:`pilc.sweeps.plan`)."""

    def __init__(self, n_cells, n_trials):
        self.E = np.full((n_cells, n_trials), np.nan)
        self.E_true = np.full((n_cells, n_trials), np.nan)
        for name in _CELL_FLAGS:
            setattr(self, name, np.zeros(n_cells, dtype=np.int8))
        for name in _TEXTS:
            setattr(self, name, np.full(n_cells, "", dtype=object))
        self.seconds = np.full(n_cells, np.nan)

    def apply(self, arrays):
        """Store ``arrays`` (``cell`` indices and a value per cell of each variable)."""
        cells = np.asarray(arrays["cell"], dtype=np.int64)
        for name in ("E", "E_true", "seconds", *_CELL_FLAGS):
            getattr(self, name)[cells] = arrays[name]
        for name in _TEXTS:
            getattr(self, name)[cells] = np.asarray(arrays[name]).astype(str).astype(object)

    def to_dataset(self, spec, attrs):
        """An ``xarray.Dataset`` with the store's layout."""
        xarray = _xarray()
        shape, dims = spec.shape, spec.dims
        n_trials = self.E.shape[1]
        coords = {"law": np.array(spec.labels, dtype=str)}
        for axis in spec.axes:
            coords[axis.name] = axis.coords
        coords["seed"] = np.array(spec.seeds, dtype=np.int64)
        coords["trial"] = np.arange(1, n_trials + 1)
        variables = {
            "E": ((*dims, "trial"), self.E.reshape(*shape, n_trials)),
            "E_true": ((*dims, "trial"), self.E_true.reshape(*shape, n_trials)),
            "seconds": (dims, self.seconds.reshape(shape)),
        }
        for name in _CELL_FLAGS:
            variables[name] = (dims, getattr(self, name).reshape(shape))
        for name in _TEXTS:
            variables[name] = (dims, getattr(self, name).astype(str).reshape(shape))
        dataset = xarray.Dataset(variables, coords=coords, attrs=attrs)
        dataset["E"].attrs["long_name"] = "E_k = sum_p ||r(p) - y_k(p)||^2 on the measured output"
        dataset["E_true"].attrs["long_name"] = "E_k on the noise-free output"
        dataset["seconds"].attrs["units"] = "s"
        return dataset

    @classmethod
    def from_dataset(cls, dataset):
        n_trials = dataset.sizes["trial"]
        E = np.asarray(dataset["E"].values)
        state = cls(E.size // n_trials, n_trials)
        state.E[:] = E.reshape(-1, n_trials)
        state.E_true[:] = np.asarray(dataset["E_true"].values).reshape(-1, n_trials)
        state.seconds[:] = np.asarray(dataset["seconds"].values).ravel()
        for name in _CELL_FLAGS:
            getattr(state, name)[:] = np.asarray(dataset[name].values).ravel()
        for name in _TEXTS:
            getattr(state, name)[:] = np.asarray(dataset[name].values).astype(str).ravel()
        return state


def check_store_path(store, resume):
    """``store`` as a Path, checked before any work: ``.nc``, its folder exists, no clash unless resuming."""
    if not isinstance(store, (str, os.PathLike)):
        raise PilcValueError(f"store must be a path ending in .nc, got {store!r}")
    path = Path(store)
    if path.suffix.lower() != ".nc":
        raise PilcValueError(f"store must be a netCDF path ending in .nc, got {str(path)!r}")
    if path.is_dir():
        raise PilcValueError(f"store {str(path)!r} is a folder; give a file path ending in .nc")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise PilcValueError(f"store {str(path)!r}: folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise PilcValueError(f"store {str(path)!r}: folder {str(folder)!r} is not writable")
    parts = _parts_folder(path)
    if not resume and (path.exists() or _part_files(parts)):
        raise PilcValueError(f"store {str(path)!r} already exists; resume it (resume=True, --resume) "
                             "or choose another path")
    return path


def _parts_folder(path):
    return path.with_name(path.name + ".parts")


def _part_files(parts):
    try:
        names = sorted(name for name in os.listdir(parts) if name.startswith("part-") and name.endswith(".npz"))
    except FileNotFoundError:
        return []
    return [parts / name for name in names]


def _read_part(path):
    with np.load(path, allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}


class SweepStore:
    """The files of one sweep (module docstring); ``path=None`` keeps everything in memory.

    Parameters
    ----------
    path : Path or None
    spec : SweepSpec
    attrs : dict
        The dataset's attributes (``fingerprint`` among them).
    consolidate_every : float
        Seconds between rewrites of ``OUT.nc`` while the sweep runs (at least
        20 times the last rewrite's duration).
    """

    def __init__(self, path, spec, attrs, consolidate_every=300.0):
        self.path, self.spec, self.attrs = path, spec, attrs
        self.fingerprint = attrs["fingerprint"]
        self.state = SweepState(spec.n_cells, spec.experiment.n_trials)
        self.consolidate_every = float(consolidate_every)
        self.parts_written, self._next_part, self._lock, self._absorbed = 0, 1, None, []
        self._last_consolidation, self._consolidation_seconds = time.monotonic(), 0.0
        self.parts = None if path is None else _parts_folder(path)

    # ----------------------------------------------------------- opening
    def open(self, consolidate=True):
        """Lock the store, load what it holds (absorbing parts) and write ``OUT.nc``; returns the state.

        ``consolidate=False`` leaves the writing of ``OUT.nc`` to the caller
        (:meth:`consolidate`): a sweep starts its first cells in between, so
        the workers need not wait for the netCDF packages to load and write.
        Opening a new store needs neither package.
        """
        if self.path is None:
            return self.state
        self.parts.mkdir(exist_ok=True)
        self._acquire_lock()
        remove_temporaries(self.parts)
        remove_temporaries(self.path.parent, self.path.name)
        # temporary names of pilc before the one atomic writer (a store written by it resumes too)
        for stale in [*self.parts.glob(".*.tmp"), *self.path.parent.glob(f".{self.path.name}.*.tmp")]:
            stale.unlink(missing_ok=True)
        if self.path.exists():
            xarray = _xarray()
            with xarray.open_dataset(self.path, engine="h5netcdf") as dataset:
                found = dataset.attrs.get("fingerprint")
                if found != self.fingerprint:
                    raise PilcValueError(self._mismatch(found))
                self.state = SweepState.from_dataset(dataset.load())
        for part in _part_files(self.parts):
            arrays = _read_part(part)
            if str(arrays["fingerprint"]) != self.fingerprint:
                raise PilcValueError(self._mismatch(str(arrays["fingerprint"]), part))
            self.state.apply(arrays)
            self._absorbed.append(part)
        if consolidate:
            self.consolidate()
        return self.state

    def _mismatch(self, found, where=None):
        where = where or self.path
        return (f"store {str(self.path)!r} holds a different sweep ({where} has fingerprint {str(found)[:12]}, "
                f"this sweep {self.fingerprint[:12]}: another experiment, axes, seeds or pilc version); "
                "choose another path")

    def _acquire_lock(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return
        handle = open(self.parts / ".lock", "a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            raise PilcValueError(f"store {str(self.path)!r} is in use by another running sweep") from None
        self._lock = handle

    # ----------------------------------------------------------- writing
    def write(self, arrays):
        """Store one batch: into memory, and as a part file (closed and renamed before this returns)."""
        self.state.apply(arrays)
        if self.path is None:
            return
        self.parts_written += 1
        path = self.parts / f"part-{self._next_part:09d}.npz"
        while path.exists():
            self._next_part += 1
            path = self.parts / f"part-{self._next_part:09d}.npz"
        self._next_part += 1

        def write(temporary):
            with open(temporary, "wb") as handle:
                np.savez(handle, fingerprint=np.array(self.fingerprint), **{
                    name: (np.asarray(value, dtype=str) if name in _TEXTS else value)
                    for name, value in arrays.items()})

        atomic_write(path, write)
        self._absorbed.append(path)
        if time.monotonic() - self._last_consolidation > max(self.consolidate_every, 20 * self._consolidation_seconds):
            self.consolidate()

    def dataset(self):
        """The results so far as an ``xarray.Dataset``."""
        return self.state.to_dataset(self.spec, self.attrs)

    def consolidate(self):
        """Rewrite ``OUT.nc`` whole with everything stored, then delete the parts it now holds."""
        if self.path is None:
            return
        start = time.monotonic()
        dataset = self.dataset()
        atomic_write(self.path, lambda temporary: dataset.to_netcdf(temporary, engine="h5netcdf"))
        for part in self._absorbed:
            part.unlink(missing_ok=True)
        self._absorbed = []
        self._last_consolidation = time.monotonic()
        self._consolidation_seconds = self._last_consolidation - start

    def close(self):
        """Consolidate and release the store (the parts folder goes)."""
        if self.path is None:
            return
        self.consolidate()
        if self._lock is not None:
            (self.parts / ".lock").unlink(missing_ok=True)
            self._lock.close()
            self._lock = None
        try:
            self.parts.rmdir()
        except OSError:
            pass

    def release(self):
        """Release the lock without consolidating (after an error while opening): the lock file and an
        empty parts folder go, so a later sweep at this path is not refused for them."""
        if self._lock is not None:
            (self.parts / ".lock").unlink(missing_ok=True)
            self._lock.close()
            self._lock = None
            try:
                self.parts.rmdir()
            except OSError:
                pass


def open_sweep(path):
    """Read a sweep store, also while its sweep is still running (module docstring).

    Parameters
    ----------
    path : str or pathlib.Path
        The ``OUT.nc`` a sweep writes.

    Returns
    -------
    xarray.Dataset
        In memory; the parts not yet consolidated are applied.
    """
    xarray = _xarray()
    path = Path(path)
    parts = []
    for part in _part_files(_parts_folder(path)):  # parts first: one deleted meanwhile is in OUT.nc by then
        try:
            parts.append(_read_part(part))
        except (FileNotFoundError, OSError, ValueError):
            continue
    if not path.exists():
        raise PilcValueError(f"no sweep store at {str(path)!r}")
    try:
        with xarray.open_dataset(path, engine="h5netcdf") as dataset:
            dataset = dataset.load()
    except OSError as exc:  # h5py's "file signature not found" and unreadable files alike
        raise PilcValueError(f"{str(path)!r} is not a sweep store pilc can read (not netCDF/HDF5: {exc})") from exc
    if dataset.attrs.get("format") != "pilc-sweep":
        raise PilcValueError(f"{str(path)!r} is not a pilc sweep store")
    parts = [arrays for arrays in parts if str(arrays["fingerprint"]) == dataset.attrs["fingerprint"]]
    if not parts:
        return dataset
    state = SweepState.from_dataset(dataset)
    for arrays in parts:
        state.apply(arrays)
    shape = dataset["done"].shape
    n_trials = dataset.sizes["trial"]
    for name in ("E", "E_true"):
        dataset[name].values = getattr(state, name).reshape(*shape, n_trials)
    for name in ("seconds", *_CELL_FLAGS):
        dataset[name].values = getattr(state, name).reshape(shape)
    for name in _TEXTS:
        dataset[name].values = getattr(state, name).astype(str).reshape(shape)
    return dataset


def sweep_attrs(spec, description, fingerprint):
    """The store's attributes."""
    from pilc._version import __version__

    return {
        "format": "pilc-sweep",
        "format_version": FORMAT_VERSION,
        "fingerprint": fingerprint,
        "sweep": json.dumps(description, default=repr),
        "experiment_name": spec.experiment.name,
        "n_trials": spec.experiment.n_trials,
        "seed_group": spec.seed_group,
        "pilc_version": __version__,
    }
