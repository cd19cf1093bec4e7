"""Every trial on disk as it runs: a crash-safe log that a stopped campaign resumes from.

A log is a folder::

    campaign.json        what runs: the law's description, trial length, dt, policy, format (written once)
    checksums.json       the SHA-256 of campaign.json and of every trial file
    pilc.lock            held (flock) by the one runner writing the folder
    result.json          how the campaign ended: status, reason, trials, completed, E, faults (every exit)
    trial_0001.nc        trial 1: a one-trial pilc result file, closed before the next trial starts
    trial_0002.nc        ...

Each trial file is made in memory (:func:`pilc.results.io.result_bytes`), its
SHA-256 added to ``checksums.json``, and then written under a temporary name
(``.tmp-<pid>-trial_0001.nc``), flushed to disk (``fsync``) and renamed to its
final name (:func:`pilc.results.atomic.atomic_write`, as every pilc results
writer), which is atomic: a reader sees a trial file whole or not at all,
never waits for the writer, and a run killed at any moment loses at most the
trial in progress. Reading a log (:func:`read_log`, and so every resume)
checks every file against its checksum first and names a file that does not
match; a checksum whose file never arrived (a kill between the two writes) is
dropped.

Safety of the folder:

* **One writer**: ``pilc.lock`` is locked (``flock``, released by the system
  when the process ends, even killed) by the runner writing the log; a second
  runner on the folder is refused before it does any work.
* **Only pilc's files are removed**: opening a log removes the temporary
  files a killed pilc writer left (``.tmp-<pid>-`` + a log file's name), and
  nothing else.
* **No links followed**: a log folder that is a symbolic link, or a log file
  name that is one, is refused.
* **A full disk or a read-only folder** is one :class:`~pilc.errors.PilcFileError`
  naming the file, the reason and the trials kept; every trial written before
  stays, whole and checked.

Each trial file is a :meth:`pilc.TrialResult.save` file of one trial, so
:func:`pilc.load` reads it, with more arrays beside the result:

* ``latency``, ``slack`` (``(trial, time)``, s), ``resends``, ``fault_codes``
  (``(trial, time)``, int), ``reset_resends``, ``learned`` (``(trial,)``);
* ``state_<attribute>``: the arrays of the law's state after the trial
  (:meth:`pilc.laws.ILCLaw.state`); its other entries are JSON in the metadata
  (``metadata["law_state"]``), beside ``metadata["faults"]`` and
  ``metadata["trial"]`` (1-based).

Format: netCDF-4 (``.nc``, via xarray and h5netcdf, the ``netcdf`` extra) when
it is installed, else ``.npz`` (numpy only), chosen when the log is created
and kept by ``resume``; the content is the same.
"""

import errno
import hashlib
import importlib.util
import json
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pilc.errors import PilcFileError, PilcTypeError, PilcValueError, PilcWarning
from pilc.results.atomic import TEMPORARY_PREFIX, atomic_write
from pilc.results.io import load, load_extra, result_bytes
from pilc.laws.base import _same_description
from pilc.results.trial_result import TrialResult
from pilc.machine.result import MachineResult, MachineTrial, faults_from_dicts

__all__ = ["TrialLog", "LoggedRun", "read_log", "LOG_FORMATS", "LOG_FORMAT_VERSION"]

LOG_FORMAT_VERSION = 2
"""Version 2: checksums.json and pilc.lock (version 1 logs have neither and are refused)."""
LOG_FORMATS = ("auto", "nc", "npz")
"""``file_format`` choices: netCDF when installed (auto), netCDF, or npz."""

CAMPAIGN_FILE = "campaign.json"
CHECKSUM_FILE = "checksums.json"
LOCK_FILE = "pilc.lock"
RESULT_FILE = "result.json"
_TRIAL_FILE = re.compile(r"^trial_(\d{4,})\.(nc|npz)$")
_OUR_TEMPORARY = re.compile(r"^(" + re.escape(TEMPORARY_PREFIX) + r"\d+-)+(trial_\d{4,}\.(nc|npz)|campaign\.json"
                            r"|checksums\.json|result\.json)$")
"""Names of the temporary files a pilc log writer makes (atomic_write's prefix and a log file's name)."""
_PER_SAMPLE = ("latency", "slack", "resends", "fault_codes")
_PER_TRIAL = ("reset_resends", "learned")


def netcdf_available():
    """Whether xarray and h5netcdf are installed (the ``netcdf`` extra)."""
    return all(importlib.util.find_spec(name) is not None for name in ("xarray", "h5netcdf"))


def _file_format(file_format):
    if file_format not in LOG_FORMATS:
        raise PilcValueError(f"file_format must be one of {list(LOG_FORMATS)}, got {file_format!r}")
    if file_format == "auto":
        return "nc" if netcdf_available() else "npz"
    if file_format == "nc" and not netcdf_available():
        raise PilcValueError('file_format="nc" needs the netcdf extra: pip install "pilc[netcdf]"')
    return file_format


def _trial_files(folder):
    """``{trial number: path}`` of the complete trial files in ``folder``."""
    found = {}
    for path in folder.iterdir():
        match = _TRIAL_FILE.match(path.name)
        if match:
            _refuse_link(folder, path)
            number = int(match[1])
            if number in found:
                raise PilcValueError(f"log {str(folder)!r} holds trial {number} twice ({found[number].name}, {path.name})")
            found[number] = path
    numbers = sorted(found)
    if numbers != list(range(1, len(numbers) + 1)):
        raise PilcValueError(f"log {str(folder)!r} has trials {numbers}: not 1..n without gaps")
    return found


def _encode_state(state):
    """``(JSON part, {variable: (dims, array)})`` of a law state."""
    learned, arrays = {}, {}
    for name, value in state["learned"].items():
        if isinstance(value, np.ndarray):
            variable = f"state_{name}"
            arrays[variable] = (tuple(f"{variable}_{axis}" for axis in range(value.ndim)), value)
            learned[name] = {"array": variable}
        else:
            learned[name] = value
    return {**state, "learned": learned}, arrays


def _decode_state(encoded, arrays):
    learned = {name: arrays[value["array"]] if isinstance(value, dict) else value
               for name, value in encoded["learned"].items()}
    return {**encoded, "learned": learned}


def _state_arrays(encoded):
    return [value["array"] for value in encoded["learned"].values() if isinstance(value, dict)]


def _refuse_campaign(folder):
    existing = _trial_files(folder)
    if existing or (folder / CAMPAIGN_FILE).exists():
        raise PilcValueError(f"log {str(folder)!r} already holds a campaign ({len(existing)} trial(s)); "
                             "resume it (resume=True, --resume) or give an empty folder")


def _refuse_link(folder, path):
    if path.is_symlink():
        raise PilcValueError(f"log {str(folder)!r}: {path.name} is a symbolic link; pilc does not follow links in a "
                             "log (put the real file there, or give another folder)")


def _sha256(data):
    return hashlib.sha256(data).hexdigest()


def _file_sha256(path):
    # O_NOFOLLOW: a file swapped for a link is refused, not read through
    descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    digest = hashlib.sha256()
    with open(descriptor, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_failed(folder, name, exc, n_logged):
    reason = getattr(exc, "strerror", None) or str(exc)
    kept = f"trials 1-{n_logged} are in the log, whole" if n_logged else "no trial was logged yet"
    hint = {errno.ENOSPC: "free some space", errno.EDQUOT: "free some space",
            errno.EROFS: "make the folder writable", errno.EACCES: "make the folder writable",
            errno.EPERM: "make the folder writable"}.get(getattr(exc, "errno", None), "fix the cause")
    return PilcFileError(f"log {str(folder)!r}: cannot write {name}: {reason}; {kept}: {hint}, then continue the "
                         "campaign with resume (--resume)")


class _FolderLock:
    """An exclusive ``flock`` on ``folder/pilc.lock``, released by :meth:`release` or when the process ends."""

    def __init__(self, folder):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock (documented in docs/machine.md, Limits)
            self.descriptor = None
            return
        self.path = folder / LOCK_FILE
        _refuse_link(folder, self.path)
        try:
            self.descriptor = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
        except OSError as exc:
            raise _write_failed(folder, LOCK_FILE, exc, 0) from None
        try:
            fcntl.flock(self.descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(self.descriptor, 64, 0).decode("ascii", "replace").strip() or "another process"
            os.close(self.descriptor)
            raise PilcValueError(f"log {str(folder)!r} is being written by another runner (process {holder} holds "
                                 f"{LOCK_FILE}); wait for it to end, or give another folder") from None
        os.ftruncate(self.descriptor, 0)
        os.pwrite(self.descriptor, str(os.getpid()).encode(), 0)

    def release(self):
        if self.descriptor is not None:
            os.close(self.descriptor)   # closing the descriptor releases the flock
            self.descriptor = None


class TrialLog:
    """A trial log being written (module docstring). Make one with :meth:`create` or :meth:`resume`; it holds
    the folder's lock until :meth:`close` (a ``with`` block closes it).

    Attributes
    ----------
    folder : pathlib.Path
    campaign : dict
        ``campaign.json``.
    n_logged : int
        Trials in the log.
    """

    def __init__(self, folder, campaign, n_logged, checksums, lock):
        self.folder = folder
        self.campaign = campaign
        self.n_logged = n_logged
        self.suffix = "." + campaign["file_format"]
        self._checksums = checksums
        self._lock = lock

    @staticmethod
    def _folder(folder):
        if not isinstance(folder, (str, os.PathLike)):
            raise PilcTypeError(f"log must be a folder path, got {type(folder).__name__}")
        folder = Path(folder)
        if folder.is_symlink():
            raise PilcValueError(f"log {str(folder)!r} is a symbolic link; pilc does not follow links in a log "
                                 "(give the real folder)")
        if folder.exists() and not folder.is_dir():
            raise PilcValueError(f"log {str(folder)!r} exists and is not a folder")
        return folder

    @classmethod
    def check(cls, folder, resume=False):
        """Raise now if ``folder`` cannot take a new log (``resume=False``) or be resumed: before any work.

        Checks the folder (not a link, not a file), that no other runner holds
        its lock, and, to resume, ``campaign.json`` and every file's checksum.

        Parameters
        ----------
        folder : str or pathlib.Path
        resume : bool
        """
        folder = cls._folder(folder)
        if folder.exists():
            if not resume:
                _refuse_campaign(folder)
            if (folder / LOCK_FILE).exists():
                _FolderLock(folder).release()
            if resume and (folder / CAMPAIGN_FILE).exists():
                _read_campaign(folder)
                _verified(folder)
        return folder

    @staticmethod
    def _remove_partial(folder):
        """Remove what a killed pilc writer left: its temporary files, and nothing else."""
        for path in folder.iterdir():
            if _OUR_TEMPORARY.match(path.name) and not path.is_symlink() and path.is_file():
                path.unlink(missing_ok=True)

    @classmethod
    def create(cls, folder, campaign, file_format="auto"):
        """Start a log in ``folder`` (created; it must hold no trials yet).

        Parameters
        ----------
        folder : str or pathlib.Path
        campaign : dict
            JSON types describing the run; must hold ``"law"`` (the law's
            description) and ``"n_samples"``.
        file_format : {"auto", "nc", "npz"}
        """
        folder = cls._folder(folder)
        if not isinstance(campaign, dict) or not {"law", "n_samples"} <= set(campaign):
            raise PilcValueError("campaign must be a dict with at least 'law' and 'n_samples'")
        file_format = _file_format(file_format)
        cls.check(folder)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _write_failed(folder, "the folder", exc, 0) from None
        lock = _FolderLock(folder)
        try:
            _refuse_campaign(folder)    # again, under the lock: nobody started a campaign here meanwhile
            cls._remove_partial(folder)
            from pilc._version import __version__

            campaign = {"format": "pilc trial log", "format_version": LOG_FORMAT_VERSION,
                        "file_format": file_format, "pilc_version": __version__, **campaign}
            text = json.dumps(campaign).encode("utf-8")
            log = cls(folder, campaign, 0, {CAMPAIGN_FILE: _sha256(text)}, lock)
            log._write(CHECKSUM_FILE, json.dumps({"algorithm": "sha256", "files": log._checksums}).encode())
            log._write(CAMPAIGN_FILE, text)
        except BaseException:
            lock.release()
            raise
        return log

    @classmethod
    def resume(cls, folder, campaign):
        """Open the log in ``folder`` to append to it; a new log when there is none.

        Parameters
        ----------
        folder : str or pathlib.Path
        campaign : dict
            As for :meth:`create`; the law's description and the trial length
            must match the log's.

        Raises
        ------
        PilcValueError
            Another law or trial length, a file that does not match its
            checksum (named, with what to do), another runner holding the log.
        """
        folder = cls._folder(folder)
        if not (folder / CAMPAIGN_FILE).exists():
            if folder.exists() and _trial_files(folder):
                raise PilcValueError(f"log {str(folder)!r} has trial files but no {CAMPAIGN_FILE}")
            return cls.create(folder, campaign)
        lock = _FolderLock(folder)
        try:
            logged = _read_campaign(folder)
            if not _same_description(logged.get("law"), campaign.get("law")):
                raise PilcValueError(f"log {str(folder)!r} was written by another law (its description differs); "
                                     "resume it with the same case and law")
            if logged.get("n_samples") != campaign.get("n_samples"):
                raise PilcValueError(f"log {str(folder)!r} has trials of {logged.get('n_samples')} samples, this "
                                     f"run {campaign.get('n_samples')}")
            changed = [f"{name} {logged.get(name)!r} -> {campaign.get(name)!r}" for name in ("dt", "policy")
                       if name in campaign and name in logged and logged[name] != campaign[name]]
            if changed:
                warnings.warn(f"log {str(folder)!r} is resumed with another {'; '.join(changed)} (the logged trials "
                              "keep theirs; each trial file records its own)", PilcWarning, stacklevel=3)
            cls._remove_partial(folder)
            checksums, files = _verified(folder)
            log = cls(folder, logged, len(files), checksums, lock)
        except BaseException:
            lock.release()
            raise
        return log

    def path(self, trial_number):
        """Path of trial ``trial_number`` (1-based)."""
        return self.folder / f"trial_{trial_number:04d}{self.suffix}"

    def _write(self, name, data):
        """``data`` to ``folder/name``, atomically, refusing links; a failure is :func:`_write_failed`'s error."""
        target = self.folder / name
        temporary = self.folder / f"{TEMPORARY_PREFIX}{os.getpid()}-{name}"
        for path in (target, temporary):
            _refuse_link(self.folder, path)
        try:
            atomic_write(target, data)
        except OSError as exc:
            raise _write_failed(self.folder, name, exc, self.n_logged) from None

    def append(self, trial, reference, law_state, dt=None, label="", metadata=None):
        """Write one trial (crash-safe and checked, module docstring); returns its path.

        Parameters
        ----------
        trial : MachineTrial
            Must be the trial after the last logged one.
        reference : ndarray, shape (time, m_y)
        law_state : dict
            :meth:`pilc.laws.ILCLaw.state` after the trial.
        dt : float, optional
        label : str
        metadata : dict, optional
            Run metadata stored with the trial.

        Raises
        ------
        PilcFileError
            The trial cannot be written (full disk, read-only folder): the
            message names the file, the reason and the trials kept.
        """
        if not isinstance(trial, MachineTrial):
            raise PilcTypeError(f"trial must be a MachineTrial, got {type(trial).__name__}")
        if self._lock is None:
            raise PilcValueError(f"log {str(self.folder)!r} is closed")
        if trial.index != self.n_logged:
            raise PilcValueError(f"the log holds {self.n_logged} trial(s); the next must have index {self.n_logged}, "
                                 f"got {trial.index}")
        encoded, state_arrays = _encode_state(law_state)
        meta = {**(metadata or {}), "trial": trial.index + 1, "faults": [f.to_dict() for f in trial.faults],
                "aborted": bool(trial.aborted), "law_state": encoded}
        result = TrialResult(reference, trial.outputs[None], trial.true_outputs[None], trial.inputs[None], dt=dt,
                             label=label, metadata=meta)
        extra = {name: (("trial", "time"), np.asarray(getattr(trial, name))[None]) for name in _PER_SAMPLE}
        extra["reset_resends"] = (("trial",), np.array([trial.reset_resends], dtype=np.int64))
        extra["learned"] = (("trial",), np.array([1 if trial.learned else 0], dtype=np.int8))
        extra.update(state_arrays)
        path = self.path(trial.index + 1)
        data = result_bytes(result, self.suffix, extra)
        # The checksum goes to disk first: a kill between the two writes leaves a checksum without its file
        # (dropped on resume), never a trial file without its checksum.
        checksums = {**self._checksums, path.name: _sha256(data)}
        self._write(CHECKSUM_FILE, json.dumps({"algorithm": "sha256", "files": checksums}).encode())
        self._checksums = checksums
        self._write(path.name, data)
        self.n_logged += 1
        return path

    def write_result(self, summary):
        """Write the campaign's summary (``MachineResult.to_dict()`` and more, JSON types) as ``result.json``.

        Rewritten on every exit of a campaign (the runner calls it, even when
        the campaign failed or was interrupted); not checksummed, since
        nothing is resumed from it.

        Raises
        ------
        PilcFileError
            It cannot be written (full disk, read-only folder).
        """
        if self._lock is None:
            raise PilcValueError(f"log {str(self.folder)!r} is closed")
        self._write(RESULT_FILE, json.dumps(summary).encode("utf-8"))

    def close(self):
        """Release the folder's lock (the log can be resumed by another runner)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


def _read_campaign(folder):
    _refuse_link(folder, folder / CAMPAIGN_FILE)
    try:
        campaign = json.loads((folder / CAMPAIGN_FILE).read_text())
    except (OSError, ValueError) as exc:
        raise PilcValueError(f"log {str(folder)!r}: cannot read {CAMPAIGN_FILE}: {exc}") from exc
    if not isinstance(campaign, dict) or campaign.get("format_version") != LOG_FORMAT_VERSION:
        version = campaign.get("format_version") if isinstance(campaign, dict) else None
        raise PilcValueError(f"log {str(folder)!r} has format version {version!r}; this pilc reads "
                             f"{LOG_FORMAT_VERSION} (a log with checksums)")
    return campaign


def _verified(folder):
    """``(checksums, trial files)`` of the log in ``folder``, campaign.json and every trial file checked first.

    The trial files are listed before the checksums are read: the writer adds a checksum before its file, so
    every file listed has its checksum even while a trial is being written.
    """
    files = _trial_files(folder)
    path = folder / CHECKSUM_FILE
    _refuse_link(folder, path)
    try:
        manifest = json.loads(path.read_text())
        checksums = dict(manifest["files"])
        if manifest.get("algorithm") != "sha256" or not all(isinstance(v, str) for v in checksums.values()):
            raise ValueError("not a sha256 manifest")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PilcValueError(f"log {str(folder)!r}: {CHECKSUM_FILE} cannot be read ({exc}): the log cannot be "
                             "checked; restore the file from a copy, or start a new log") from None
    for name in [CAMPAIGN_FILE] + [files[number].name for number in sorted(files)]:
        expected = checksums.get(name)
        if expected is None:
            raise PilcValueError(f"log {str(folder)!r}: {name} has no checksum in {CHECKSUM_FILE}; pilc did not "
                                 f"write it as it stands: move it out of the folder (with every later trial file) "
                                 "to run those trials again")
        if _file_sha256(folder / name) != expected:
            what = ("restore it from a copy, or start a new log" if name == CAMPAIGN_FILE else
                    "move it out of the folder, with every later trial file, to run those trials again (resume), "
                    "or restore it from a copy")
            raise PilcValueError(f"log {str(folder)!r}: {name} does not match its checksum (changed or corrupted "
                                 f"since pilc wrote it); {what}")
    names = {CAMPAIGN_FILE} | {path.name for path in files.values()}
    return {name: digest for name, digest in checksums.items() if name in names}, files


@dataclass(frozen=True)
class LoggedRun:
    """What a trial log holds.

    Attributes
    ----------
    campaign : dict
    trials : list of MachineTrial
    reference : ndarray or None
    law_state : dict or None
        The law's state after the last logged trial.
    result : MachineResult or None
        The logged trials as one result (``None`` for an empty log).
    paths : list of pathlib.Path
    """

    campaign: dict
    trials: list
    reference: object
    law_state: object
    result: object
    paths: list


def read_log(folder):
    """Read a trial log (complete trials only; a reader never blocks the writer).

    Every file is checked against its checksum first (``_verified``): a
    changed or corrupted file is refused, named, with what to do.

    Parameters
    ----------
    folder : str or pathlib.Path

    Returns
    -------
    LoggedRun
    """
    folder = TrialLog._folder(folder)
    if not (folder / CAMPAIGN_FILE).exists():
        raise PilcValueError(f"{str(folder)!r} is not a trial log (no {CAMPAIGN_FILE})")
    campaign = _read_campaign(folder)
    _, files = _verified(folder)
    trials, reference, state, metadata, dt, label = [], None, None, {}, None, ""
    for number in sorted(files):
        path = files[number]
        single = load(path)
        metadata = dict(single.metadata)
        encoded = metadata.pop("law_state")
        arrays = load_extra(path, _PER_SAMPLE + _PER_TRIAL + tuple(_state_arrays(encoded)))
        if reference is not None and not np.array_equal(reference, single.reference):
            raise PilcValueError(f"log {str(folder)!r}: trial {number} has another reference than trial 1")
        reference, dt, label = single.reference, single.dt, single.label
        state = _decode_state(encoded, arrays)
        trials.append(MachineTrial(
            number - 1, single.outputs[0], single.true_outputs[0], single.inputs[0], arrays["latency"][0],
            arrays["slack"][0], arrays["resends"][0].astype(np.int64), arrays["fault_codes"][0].astype(np.int64),
            int(arrays["reset_resends"][0]), bool(arrays["learned"][0]), bool(metadata.pop("aborted", False)),
            faults_from_dicts(metadata.pop("faults", [])),
        ))
        metadata.pop("trial", None)
    result = None
    if trials:
        result = MachineResult.from_trials(reference, trials, dt=dt, label=label, metadata=metadata)
    return LoggedRun(campaign, trials, reference, state, result, [files[n] for n in sorted(files)])
