"""Every trial on disk as it runs: a crash-safe log that a stopped campaign resumes from.

A log is a folder::

    campaign.json        what runs: the law's description, trial length, format (written once)
    trial_0001.nc        trial 1: a one-trial pilc result file, closed before the next trial starts
    trial_0002.nc        ...

Each trial file is written complete under a temporary name (``.tmp-...``),
closed, flushed to disk (``fsync``) and then renamed to its final name
(:func:`pilc.results.atomic.atomic_write`, as every pilc results writer), which
is atomic: a reader sees a trial file whole or not at all, never waits for
the writer (no file is open for writing under a name a reader uses), and a
run killed at any moment loses at most the trial in progress (its temporary
file is removed when the log is opened again).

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

import importlib.util
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pilc.errors import PilcTypeError, PilcValueError
from pilc.results.atomic import atomic_write, remove_temporaries
from pilc.results.io import load, load_extra, save
from pilc.laws.base import _same_description
from pilc.results.trial_result import TrialResult
from pilc.machine.result import MachineResult, MachineTrial, faults_from_dicts

__all__ = ["TrialLog", "LoggedRun", "read_log", "LOG_FORMATS", "LOG_FORMAT_VERSION"]

LOG_FORMAT_VERSION = 1
LOG_FORMATS = ("auto", "nc", "npz")
"""``file_format`` choices: netCDF when installed (auto), netCDF, or npz."""

CAMPAIGN_FILE = "campaign.json"
_TRIAL_FILE = re.compile(r"^trial_(\d{4,})\.(nc|npz)$")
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


class TrialLog:
    """A trial log being written (module docstring). Make one with :meth:`create` or :meth:`resume`.

    Attributes
    ----------
    folder : pathlib.Path
    campaign : dict
        ``campaign.json``.
    n_logged : int
        Trials in the log.
    """

    def __init__(self, folder, campaign, n_logged):
        self.folder = folder
        self.campaign = campaign
        self.n_logged = n_logged
        self.suffix = "." + campaign["file_format"]

    @staticmethod
    def _folder(folder):
        if not isinstance(folder, (str, os.PathLike)):
            raise PilcTypeError(f"log must be a folder path, got {type(folder).__name__}")
        folder = Path(folder)
        if folder.exists() and not folder.is_dir():
            raise PilcValueError(f"log {str(folder)!r} exists and is not a folder")
        return folder

    @classmethod
    def check(cls, folder, resume=False):
        """Raise now if ``folder`` cannot take a new log (``resume=False``) or be resumed: before any work.

        Parameters
        ----------
        folder : str or pathlib.Path
        resume : bool
        """
        folder = cls._folder(folder)
        if folder.exists():
            existing = _trial_files(folder)
            if not resume and (existing or (folder / CAMPAIGN_FILE).exists()):
                raise PilcValueError(f"log {str(folder)!r} already holds a campaign ({len(existing)} trial(s)); "
                                     "resume it (resume=True, --resume) or give an empty folder")
            if resume and (folder / CAMPAIGN_FILE).exists():
                _read_campaign(folder)
        return folder

    @staticmethod
    def _remove_partial(folder):
        remove_temporaries(folder)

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
        folder.mkdir(parents=True, exist_ok=True)
        cls._remove_partial(folder)
        from pilc._version import __version__

        campaign = {"format": "pilc trial log", "format_version": LOG_FORMAT_VERSION, "file_format": file_format,
                    "pilc_version": __version__, **campaign}
        text = json.dumps(campaign)
        atomic_write(folder / CAMPAIGN_FILE, text)
        return cls(folder, campaign, 0)

    @classmethod
    def resume(cls, folder, campaign):
        """Open the log in ``folder`` to append to it; a new log when there is none.

        Parameters
        ----------
        folder : str or pathlib.Path
        campaign : dict
            As for :meth:`create`; the law's description and the trial length
            must match the log's.
        """
        folder = cls._folder(folder)
        if not (folder / CAMPAIGN_FILE).exists():
            if folder.exists() and _trial_files(folder):
                raise PilcValueError(f"log {str(folder)!r} has trial files but no {CAMPAIGN_FILE}")
            return cls.create(folder, campaign)
        logged = _read_campaign(folder)
        if not _same_description(logged.get("law"), campaign.get("law")):
            raise PilcValueError(f"log {str(folder)!r} was written by another law (its description differs); "
                                 "resume it with the same case and law")
        if logged.get("n_samples") != campaign.get("n_samples"):
            raise PilcValueError(f"log {str(folder)!r} has trials of {logged.get('n_samples')} samples, this run "
                                 f"{campaign.get('n_samples')}")
        cls._remove_partial(folder)
        return cls(folder, logged, len(_trial_files(folder)))

    def path(self, trial_number):
        """Path of trial ``trial_number`` (1-based)."""
        return self.folder / f"trial_{trial_number:04d}{self.suffix}"

    def append(self, trial, reference, law_state, dt=None, label="", metadata=None):
        """Write one trial (crash-safe, module docstring); returns its path.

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
        """
        if not isinstance(trial, MachineTrial):
            raise PilcTypeError(f"trial must be a MachineTrial, got {type(trial).__name__}")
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
        save(result, path, extra)  # atomic (pilc.results.atomic)
        self.n_logged += 1
        return path


def _read_campaign(folder):
    try:
        campaign = json.loads((folder / CAMPAIGN_FILE).read_text())
    except (OSError, ValueError) as exc:
        raise PilcValueError(f"log {str(folder)!r}: cannot read {CAMPAIGN_FILE}: {exc}") from exc
    if campaign.get("format_version") != LOG_FORMAT_VERSION:
        raise PilcValueError(f"log {str(folder)!r} has format version {campaign.get('format_version')!r}; this pilc "
                             f"reads {LOG_FORMAT_VERSION}")
    return campaign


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
    files = _trial_files(folder)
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
