"""The robot study's mismatch grid as a sweep: every law over gain error x delay x noise.

:data:`GRID_LAWS` is the one list of what the grid runs: each entry is a
label and a builder ``study -> ILCLaw``, or a :class:`BestOf` (a family of
laws of which each cell reports the member with the lowest E, as the paper's
phase-lead sweep does; that choice is scored on the simulated plant). To add
a law to the grid, add an entry.

Every law is designed once, on the design model, before the grid runs (the
design does not depend on the plant); the sweep (:func:`pilc.sweep`) then
runs each law at every cell, on all cores or a Dask cluster, into an optional
resumable store.
"""

import warnings
from dataclasses import dataclass

import numpy as np

from pilc.errors import PoleRadiusWarning
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.phase_lead import PhaseLeadILC
from pilc.studies.robot import (NOISE_STD, NORM_OPTIMAL_RUNS, PHASE_LEAD_GAINS, PHASE_LEAD_LEAD, PREDICTIVE_RUNS, _quiet_design,
               _robust_law, beyond_laws, build, experiment)

__all__ = ["GRID_LAWS", "GAIN_ERRORS", "DELAYS", "NOISE", "BestOf", "grid_laws", "grid_sweep", "grid_rows"]

GAIN_ERRORS = (0.0, 0.05, 0.3)
"""Relative gain errors of the grid, applied as ``(+g, -g)`` to the two joints."""

DELAYS = (0, 1, 2)
"""Extra input delays of the grid (samples)."""

NOISE = (0.0, NOISE_STD)
"""Measurement-noise standard deviations of the grid (off, on)."""


@dataclass(frozen=True)
class BestOf:
    """A family of laws; a grid cell reports the member with the lowest E over its trials.

    Attributes
    ----------
    members : dict
        ``label -> builder(study) -> ILCLaw``.
    """

    members: dict


def _predictive(overrides):
    return lambda study: _quiet_design(study, **overrides)


def _norm_optimal(weight):
    return lambda study: NormOptimalILC(study.model, Q=weight, R=1.0, first_input="reference")


def _phase_lead(gain):
    return lambda study: PhaseLeadILC([gain, gain], lead=PHASE_LEAD_LEAD, first_input="reference")


def _beyond(label):
    return lambda study: beyond_laws(study)[label]




GRID_LAWS = {
    **{label: _predictive(overrides) for label, overrides in PREDICTIVE_RUNS.items()},
    **{label: _norm_optimal(weight) for label, weight in NORM_OPTIMAL_RUNS.items()},
    "phase_lead_best": BestOf({f"phase_lead_{gain:g}": _phase_lead(gain) for gain in PHASE_LEAD_GAINS}),
    "predictive_warm_start": _beyond("predictive_warm_start"),
    "predictive_serial": _beyond("predictive_serial"),
    "robust": _robust_law,
}
"""``label -> builder(study) | BestOf``: the laws of the grid, in the order the grid reports them.

Table 1 and its variations (``PREDICTIVE_RUNS``), norm-optimal ILC
(``NORM_OPTIMAL_RUNS``), the best phase-lead gain of ``PHASE_LEAD_GAINS`` per
cell, the two laws beyond the paper, and the robust predictive ILC of
:mod:`pilc.studies.robot.robust` (one stored design for the whole grid). Add an
entry to run another law."""



def grid_laws(study, laws=None):
    """Every law the grid runs, designed for ``study``: ``{run label: ILCLaw}`` (families expanded)."""
    from pilc.sweeps.processes import single_threaded_blas

    laws = GRID_LAWS if laws is None else laws
    built = {}
    with single_threaded_blas(), warnings.catch_warnings():
        warnings.simplefilter("ignore", PoleRadiusWarning)
        for label, entry in laws.items():
            members = entry.members if isinstance(entry, BestOf) else {label: entry}
            for member, build in members.items():
                built[member] = build(study)
    return built


def grid_sweep(gain_errors=GAIN_ERRORS, delays=DELAYS, noise=NOISE, n_trials=5, seed=0, store=None, resume=True,
               executor=None, progress=True, laws=None, **options):
    """Run the grid (:func:`pilc.sweep`); returns the sweep's dataset.

    Parameters
    ----------
    gain_errors, delays, noise : sequences
        Gain errors ``g`` (applied as ``(+g, -g)``), delays in samples, noise
        standard deviations.
    n_trials : int
    seed : int
        The measurement-noise seed.
    store, resume, executor, progress, **options
        As for :func:`pilc.sweep`.
    laws : dict, optional
        Default :data:`GRID_LAWS`.
    """
    from pilc.sweeps import sweep

    study = build()
    runs = grid_laws(study, laws)
    axes = {
        "gain_error": {float(g): (float(g), -float(g)) for g in gain_errors},
        "delay": [int(d) for d in delays],
        "noise_std": [float(s) for s in noise],
    }
    grid = experiment(study, runs, n_trials=n_trials, seeds=(seed,))
    return sweep(grid, axes=axes, seeds=(seed,), store=store, resume=resume, executor=executor,
                 progress=progress, **options)


def _best_member(E_rows, diverged):
    """Index of the member with the lowest min E among those that did not diverge (the first if all did)."""
    finished = [i for i, flag in enumerate(diverged) if not flag]
    if not finished:
        return 0
    return min(finished, key=lambda i: np.min(E_rows[i]))


def grid_rows(dataset, laws=None):
    """The grid as ``[{"gain_error", "delay", "noise", "noise_std", "runs": [{"label", "E", "diverged"}]}]``.

    ``E`` is ``None`` for a run that diverged (or could not be built);
    ``diverged`` is ``None`` or the reason.
    """
    laws = GRID_LAWS if laws is None else laws
    data = dataset.isel(seed=0)
    rows = []
    for g in dataset["gain_error"].values:
        for d in dataset["delay"].values:
            for s in dataset["noise_std"].values:
                cell = data.sel(gain_error=g, delay=d, noise_std=s)
                runs = []
                for label, entry in laws.items():
                    members = list(entry.members) if isinstance(entry, BestOf) else [label]
                    E = [np.asarray(cell["E"].sel(law=m).values) for m in members]
                    broke = [bool(cell["diverged"].sel(law=m)) or bool(cell["failed"].sel(law=m)) for m in members]
                    pick = _best_member(E, broke) if len(members) > 1 else 0
                    member = members[pick]
                    reason = str(cell["reason"].sel(law=member).values)
                    runs.append({"label": label, "E": None if broke[pick] else [float(e) for e in E[pick]],
                                 "diverged": (reason or "failed") if broke[pick] else None})
                rows.append({"gain_error": float(g), "delay": int(d), "noise": bool(s > 0),
                             "noise_std": float(s), "runs": runs})
    return rows
