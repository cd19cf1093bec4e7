"""Trial-level runs: a target runs each whole trial at its own clock; pilc learns between trials.

The target (a PLC, a real-time PC, the reference target of examples/target/)
holds the law's controller as generated C (:func:`pilc.export.to_c`) and
runs a trial on its own deadline clock with the feedforward pilc uploads; it
returns the recorded trial. :class:`UDPTargetIO` speaks the trial-level
requests of :mod:`pilc.machine.protocol` (``TARGET``, ``LOAD``, ``RUN``,
``FETCH``) over the sessions, sequence numbers, keys and resends of
:class:`~pilc.machine.udp.UDPPlantIO`. :func:`pilc.machine.runner.run_trials`
takes it in place of a sample-level plant (``pilc machine run --mode
trial``): the same log, resume and fault policy; per trial::

    f = pilc.export.feedforward(law, target's controller key)
    LOAD r and f, RUN, FETCH the record  (y, u, s, lateness, slack per sample)
    law.complete_trial(TrialRecord(y, r, u, s, tripped_at))

Inside a trial only the target acts (its clock, the law's watchdog in the
generated code): the policy's measurement checks and its watchdog are
applied to the fetched record, and a fault found there taints the trial (not
learned from unless ``learn_from_faulty``; its action is recorded as
``"ignore"``, since the trial had already run); a deadline the target missed
is counted in its slack, and taints the trial unless ``on_deadline`` is
``"ignore"``.
"""

from dataclasses import dataclass

import numpy as np

from pilc.errors import PilcValueError, PlantNotAnsweringError, PlantProtocolError
from pilc.machine import protocol
from pilc.machine.result import MachineTrial
from pilc.machine.udp import UDPPlantIO

__all__ = ["TargetInfo", "TargetTrial", "UDPTargetIO", "run_target_trial"]

CHUNK = 1024
"""float64 values per LOAD request (the target's FETCH replies carry at most as many)."""


@dataclass(frozen=True)
class TargetInfo:
    """A target's ``TARGET`` reply: ``n_feedforward`` (NFF), ``n_signals`` (NS) and the ``controller_key`` (hex)."""

    n_feedforward: int
    n_signals: int
    controller_key: str


@dataclass(frozen=True)
class TargetTrial:
    """A trial as the target recorded it: arrays ``(T, channel)``; ``lateness`` and ``slack`` in seconds."""

    outputs: np.ndarray
    inputs: np.ndarray
    signals: np.ndarray
    lateness: np.ndarray
    slack: np.ndarray
    tripped_at: int
    deadline_misses: int
    resends: int


class UDPTargetIO(UDPPlantIO):
    """A trial-level target over UDP (module docstring); options as :class:`~pilc.machine.udp.UDPPlantIO`."""

    trial_level = True

    def target(self):
        """The target's :class:`TargetInfo` (asked once)."""
        if getattr(self, "_target", None) is None:
            reply, _ = self._request(protocol.TARGET, 0, 0)
            values = reply.values
            if values.size != 6 or not np.all(np.isfinite(values)) or np.any(values < 0):
                raise PlantProtocolError(f"the target at {self.url} sent a TARGET reply of {values.size} values; "
                                         "expected [NFF, NS, 4 key words]")
            key = "".join(f"{int(word):08x}" for word in values[2:])
            self._target = TargetInfo(int(values[0]), int(values[1]), key)
        return self._target

    def run(self, trial_index, reference, feedforward):
        """Upload ``reference`` and ``feedforward``, run trial ``trial_index``, fetch it: a :class:`TargetTrial`."""
        info, target = self.info(), self.target()
        T, m_y, m_u = reference.shape[0], info.n_outputs, info.n_inputs
        upload = np.concatenate([np.ravel(reference), np.ravel(feedforward)])
        resends = 0
        self._trial = trial_index  # this session holds the target now: close() releases it
        for offset in range(0, upload.size, CHUNK):
            reply, attempts = self._request(protocol.LOAD, trial_index, offset, upload[offset : offset + CHUNK])
            resends += attempts
            if reply.values.size != 1 or reply.values[0] != min(offset + CHUNK, upload.size):
                raise PlantProtocolError(f"the target at {self.url} acknowledged LOAD at {offset} with "
                                         f"{reply.values.tolist()}")
        self._serial = (getattr(self, "_serial", 0) + 1) & 0xFFFFFFFF
        timeout = self.timeout
        self.timeout = (timeout or 0.05) + T * (info.dt or 0.0) * 1.5 + 1.0  # the trial itself runs in RUN
        try:
            reply, attempts = self._request(protocol.RUN, trial_index, self._serial)
        finally:
            self.timeout = timeout
        resends += attempts
        summary = reply.values
        if summary.size != 3 or int(summary[2]) != T:
            raise PlantProtocolError(f"the target at {self.url} sent a RUN reply {summary.tolist()}; expected "
                                     f"[tripped_at, misses, {T}]")
        width = m_y + m_u + target.n_signals + 2
        record = np.empty(T * width)
        offset = 0
        while offset < record.size:
            reply, attempts = self._request(protocol.FETCH, trial_index, offset)
            resends += attempts
            if reply.values.size == 0 or offset + reply.values.size > record.size:
                raise PlantProtocolError(f"the target at {self.url} sent {reply.values.size} values at {offset} of a "
                                         f"record of {record.size}")
            record[offset : offset + reply.values.size] = reply.values
            offset += reply.values.size
        record = record.reshape(T, width)
        cut = np.cumsum([m_y, m_u, target.n_signals, 1])
        y, u, s, lateness, slack = np.split(record, cut, axis=1)
        return TargetTrial(y, u, s, lateness[:, 0], slack[:, 0], int(summary[0]), int(summary[1]), resends)

    def __repr__(self):
        return f"UDPTargetIO({self.url!r}, timeout={self.timeout}, resends={self.resends})"


def run_target_trial(index, law, target, reference, policy, export_key=None):
    """Trial ``index`` on a trial-level target; returns ``(record, kind)`` as the runner's sample-level trial.

    ``kind`` is the plant fault that ended it (``"no_reply"``, ``"error"``)
    or ``None``.
    """
    from pilc.export import feedforward
    from pilc.laws.description import TrialRecord
    from pilc.machine.faults import FAULT_BITS, Fault

    T, m_y = reference.shape
    record = MachineTrial.empty(index, T, law.n_inputs, m_y)

    def fault(sample, kind, action, detail):
        record.fault_codes[sample] |= FAULT_BITS[kind]
        record.faults.append(Fault(index + 1, sample, kind, action, detail))

    f = feedforward(law, target.target().controller_key, n_samples=T)
    try:
        trial = target.run(index, reference, f)
    except (PlantNotAnsweringError, PlantProtocolError) as exc:
        kind = "no_reply" if isinstance(exc, PlantNotAnsweringError) else "error"
        fault(0, kind, "abort", str(exc))
        record.aborted = True
        return record, kind
    record.outputs[:] = trial.outputs
    record.inputs[:] = trial.inputs
    record.slack[:] = trial.slack
    record.reset_resends = trial.resends
    tainted = False
    for p in range(T):
        problem = policy.measurement_fault(trial.outputs[p], None)
        if problem is not None:
            kind, detail = problem
            fault(p, kind, "ignore", f"{detail} (found in the target's record)")
            tainted = True
    if policy.watchdog is not None:
        for p in range(T):
            if policy.watchdog.tripped(trial.outputs[p], reference[p]):
                error = np.max(np.abs(reference[p] - trial.outputs[p]))
                fault(p, "watchdog", "ignore", f"max |r - y| = {error:.4g} > {policy.watchdog.error_limit:g} "
                                               "(found in the target's record)")
                tainted = True
                break
    if policy.on_deadline != "ignore":
        for p in np.flatnonzero(trial.slack < 0):
            fault(int(p), "deadline", "ignore", f"the target finished {-trial.slack[p] * 1e3:.3g} ms late")
            tainted = True
    if tainted and not policy.learn_from_faulty:
        return record, None
    law.complete_trial(TrialRecord(trial.outputs, reference, trial.inputs, trial.signals, trial.tripped_at))
    record.learned = True
    return record, None
