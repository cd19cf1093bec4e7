"""The result of trials run on a machine: a :class:`pilc.TrialResult` with timing and faults."""

from dataclasses import dataclass

import numpy as np

from pilc.results.trial_result import TrialResult
from pilc.machine.faults import Fault

__all__ = ["MachineResult", "MachineTrial"]


@dataclass
class MachineTrial:
    """One trial as the runner recorded it (arrays ``(time, channel)`` or ``(time,)``).

    Attributes
    ----------
    index : int
        0-based trial index.
    outputs, true_outputs, inputs : ndarray
        Measurements as they arrived (NaN where none), noise-free outputs
        where the plant reports them (else NaN), inputs sent to the plant
        (NaN where none was sent).
    latency : ndarray
        Seconds from sending ``u(p)`` to receiving ``y(p+1)``, resends included.
    slack : ndarray
        Seconds from the end of sample ``p`` to the next sample's deadline
        (negative: a missed deadline; NaN when free-running).
    resends : ndarray of int
        Resends of the request of sample ``p``.
    fault_codes : ndarray of int
        Bits of :data:`pilc.machine.faults.FAULT_BITS` per sample.
    reset_resends : int
        Resends of the trial's RESET.
    learned : bool
        Whether the law learned from the trial.
    aborted : bool
    faults : list of Fault
    """

    index: int
    outputs: np.ndarray
    true_outputs: np.ndarray
    inputs: np.ndarray
    latency: np.ndarray
    slack: np.ndarray
    resends: np.ndarray
    fault_codes: np.ndarray
    reset_resends: int = 0
    learned: bool = False
    aborted: bool = False
    faults: list = None

    @classmethod
    def empty(cls, index, n_samples, n_inputs, n_outputs):
        """A trial with nothing recorded yet."""
        nan = np.full(n_samples, np.nan)
        return cls(index, np.full((n_samples, n_outputs), np.nan), np.full((n_samples, n_outputs), np.nan),
                   np.full((n_samples, n_inputs), np.nan), nan.copy(), nan.copy(),
                   np.zeros(n_samples, dtype=np.int64), np.zeros(n_samples, dtype=np.int64), faults=[])

    def error_energy(self, reference):
        """``sum_p ||r(p) - y(p)||^2`` of this trial (NaN if a measurement is missing or NaN).

        A method of the reference, which a trial record does not hold; a
        result's ``E`` (:attr:`pilc.TrialResult.E`) is a property.
        """
        return float(np.sum((reference - self.outputs) ** 2))

    @property
    def deadline_misses(self):
        """Samples whose slack was negative."""
        return int(np.sum(self.slack < 0))

    @property
    def total_resends(self):
        """Resends in the trial, its RESET included."""
        return int(self.resends.sum()) + int(self.reset_resends)


@dataclass(frozen=True)
class MachineResult(TrialResult):
    """A :class:`pilc.TrialResult` of trials run by :func:`pilc.machine.run_trials`, with timing and faults.

    ``outputs`` are the measurements as they arrived (NaN where a trial was
    aborted, and where the plant sent NaN); ``true_outputs`` the noise-free
    outputs where the plant reports them (a :class:`SimulatedPlantIO`), NaN
    otherwise (a machine measures, it does not know its true output).

    Attributes
    ----------
    latency, slack : ndarray, shape (trial, time)
        Round trip of each sample's exchange and slack to the next deadline,
        seconds (:class:`MachineTrial`).
    resends, fault_codes : ndarray of int, shape (trial, time)
    reset_resends : ndarray of int, shape (trial,)
    learned : ndarray of bool, shape (trial,)
        Whether the law learned from each trial.
    faults : tuple of Fault
    aborted : ndarray of bool, shape (trial,)
        Whether each trial was aborted (stopped before its end).
    status : str
        How the campaign ended: ``"completed"`` (every trial ran; some may
        have been aborted), ``"stopped"`` (a fault policy ended it: ``"stop"``),
        ``"failed"`` (an error ended it: the log could not be written, the
        law failed) or ``"interrupted"`` (the process was asked to stop).
    reason : str
        Why it ended early (empty when completed).
    """

    latency: np.ndarray = None
    slack: np.ndarray = None
    resends: np.ndarray = None
    fault_codes: np.ndarray = None
    reset_resends: np.ndarray = None
    learned: np.ndarray = None
    faults: tuple = ()
    aborted: np.ndarray = None
    status: str = "completed"
    reason: str = ""

    @classmethod
    def from_trials(cls, reference, trials, dt=None, label="", metadata=None, status="completed", reason=""):
        """A result from :class:`MachineTrial` records in trial order."""
        def stack(name, dtype=None):
            return np.stack([np.asarray(getattr(trial, name), dtype=dtype) for trial in trials])

        faults = tuple(fault for trial in trials for fault in trial.faults)
        return cls(reference, stack("outputs"), stack("true_outputs"), stack("inputs"), dt=dt, label=label,
                   metadata=dict(metadata or {}), latency=stack("latency"), slack=stack("slack"),
                   resends=stack("resends", np.int64), fault_codes=stack("fault_codes", np.int64),
                   reset_resends=stack("reset_resends", np.int64), learned=stack("learned", bool), faults=faults,
                   aborted=stack("aborted", bool), status=status, reason=reason)

    @property
    def completed(self):
        """Trials that ran to their end (not aborted)."""
        return int(np.sum(~self.aborted))

    @property
    def total_resends(self):
        """Every resend of the run (STEP and RESET requests)."""
        return int(self.resends.sum() + self.reset_resends.sum())

    @property
    def deadline_misses(self):
        """Samples that finished after the next sample's deadline."""
        return int(np.sum(self.slack < 0))

    def latency_summary(self):
        """Round-trip statistics over every exchange, ms: ``{"median", "p99", "max", "count"}``."""
        values = self.latency[np.isfinite(self.latency)] * 1e3
        if values.size == 0:
            return {"median": None, "p99": None, "max": None, "count": 0}
        return {"median": float(np.median(values)), "p99": float(np.percentile(values, 99)),
                "max": float(values.max()), "count": int(values.size)}

    def to_dict(self):
        """``{"status", "reason", "trials", "completed", "E", "resends", "deadline_misses", "faults", "learned",
        "latency_ms"}`` as JSON types (E null where NaN)."""
        return {
            "status": self.status,
            "reason": self.reason,
            "trials": int(self.outputs.shape[0]),
            "completed": self.completed,
            "E": [float(e) if np.isfinite(e) else None for e in self.E],
            "resends": self.total_resends,
            "deadline_misses": self.deadline_misses,
            "faults": [fault.to_dict() for fault in self.faults],
            "learned": [bool(value) for value in self.learned],
            "latency_ms": self.latency_summary(),
        }


def faults_from_dicts(items):
    """:class:`Fault` objects from their :meth:`Fault.to_dict` forms."""
    return [Fault(int(item["trial"]), int(item["sample"]), str(item["kind"]), str(item["action"]),
                  str(item.get("detail", ""))) for item in items]
