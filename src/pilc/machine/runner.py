"""The real-time trial runner: a law's step API against a plant, paced to a deadline.

One sample ``p`` of a trial (the loop is the simulator's,
:func:`pilc.engine.steps.run_trial`; the runner adds pacing, timing and its
fault policy)::

    wait until t_0 + p dt                      (monotonic clock, no drift)
    check y(p)                                 (NaN, range, late: pilc.machine.faults)
    u(p) = law.step(y(p), r(p))                (or the fallback input)
    y(p+1) = plant_io.exchange(p, u(p))        (timeouts and resends in the plant I/O)
    record y(p), u(p), latency, slack, resends, faults

``t_0`` is the moment the plant's reply to the trial's RESET arrives, and the
deadlines ``t_0 + p dt`` are computed from it, not from the previous sample,
so a late sample does not shift the ones after it. ``dt = 0`` runs free (no
pacing; the plant sets the pace). The slack of sample ``p`` is
``t_0 + (p + 1) dt`` minus the time its exchange finished: negative is a
missed deadline.

With a :class:`~pilc.machine.plant_io.SimulatedPlantIO` the runner computes
exactly what :func:`pilc.simulate_trials` computes with the step engine (the
same law calls, the same plant calls, the same noise); over UDP the numbers
only cross a socket (float64, unchanged).
"""

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from pilc._validation import as_float, as_int, as_signal
from pilc.engine.steps import run_trial
from pilc.errors import PilcFileError, PilcTypeError, PilcValueError, PlantNotAnsweringError, PlantProtocolError
from pilc.laws.base import ILCLaw
from pilc.machine.faults import FAULT_BITS, Fault, FaultPolicy
from pilc.machine.plant_io import PlantIO
from pilc.machine.result import MachineResult, MachineTrial
from pilc.machine.trial_log import TrialLog, _file_format, read_log

__all__ = ["run_trials"]


def _wait_until(deadline):
    remaining = deadline - time.monotonic()
    if remaining > 0:
        time.sleep(remaining)


class _Trial:
    """The runner's monitor of one trial for :func:`pilc.engine.steps.run_trial`: pacing, timing, faults."""

    def __init__(self, index, reference, n_inputs, dt, policy):
        n_samples, n_outputs = reference.shape
        self.record = MachineTrial.empty(index, n_samples, n_inputs, n_outputs)
        self.reference, self.n_inputs, self.dt, self.policy = reference, n_inputs, dt, policy
        self.fallback = False
        self.tainted = False
        self.watchdog_fired = False
        self.last_good = np.zeros(n_outputs)
        self.latency = None
        self.failed = None  # the plant fault kind that ended the trial, if one did

    def fault(self, sample, kind, action, detail):
        """Record a fault; returns whether the trial stops here."""
        self.record.fault_codes[sample] |= FAULT_BITS[kind]
        self.record.faults.append(Fault(self.record.index + 1, sample, kind, action, detail))
        if action != "ignore":
            self.tainted = True
        if action == "fallback":
            self.fallback = True
        if action == "abort":
            self.record.aborted = True
        return action == "abort"

    def begin(self, reply):
        self.record.reset_resends = reply.resends
        self.start = time.monotonic()

    def measurement(self, p, reply):
        policy, record = self.policy, self.record
        if self.dt > 0:
            _wait_until(self.start + p * self.dt)
        y = np.asarray(reply.output, dtype=float)
        record.outputs[p] = y
        if reply.true_output is not None:
            record.true_outputs[p] = reply.true_output
        problem = policy.measurement_fault(y, self.latency)
        if problem is not None:
            kind, detail = problem
            if self.fault(p, kind, policy.on_measurement, detail):
                return None
            return self.last_good
        self.last_good = y
        watchdog = policy.watchdog
        if watchdog is not None and not self.watchdog_fired and watchdog.tripped(y, self.reference[p]):
            self.watchdog_fired = True
            detail = f"max |r - y| = {np.max(np.abs(self.reference[p] - y)):.4g} > {watchdog.error_limit:g}"
            if self.fault(p, "watchdog", policy.on_watchdog, detail):
                return None
        return y

    def input(self, p, u):
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n_inputs,) or not np.all(np.isfinite(u)):
            self.fault(p, "input", "abort", f"the law returned {np.array2string(u, precision=4)}")
            return None
        if self.fallback:
            u = self.policy.fallback_input(p, self.reference, self.n_inputs)
        return u

    def exchange(self, plant_io, p, u):
        record = self.record
        sent = time.monotonic()
        try:
            reply = plant_io.exchange(p, u)
        except (PlantNotAnsweringError, PlantProtocolError) as exc:
            record.inputs[p] = u
            self.failed = _plant_fault(exc)
            self.fault(p, self.failed, "abort", str(exc))
            return None
        finished = time.monotonic()
        record.inputs[p] = u
        record.latency[p] = self.latency = finished - sent
        record.resends[p] = reply.resends
        if self.dt > 0:
            record.slack[p] = slack = self.start + (p + 1) * self.dt - finished
            if slack < 0 and self.policy.on_deadline != "ignore":
                detail = f"finished {-slack * 1e3:.3g} ms after the next deadline"
                if self.fault(p, "deadline", self.policy.on_deadline, detail):
                    return None
        return reply

    def learn(self):
        return not (self.record.aborted or (self.tainted and not self.policy.learn_from_faulty))


_PLANT_FAULTS = {PlantNotAnsweringError: "no_reply", PlantProtocolError: "error"}
"""What a failed request of the plant I/O is, as a fault kind (its action: the policy's on_no_reply / on_error)."""


def _plant_fault(exc):
    return next(kind for error, kind in _PLANT_FAULTS.items() if isinstance(exc, error))


def _run_trial(index, law, plant_io, reference, dt, policy):
    """One trial; returns ``(record, kind)``, ``kind`` the plant fault that ended it (``None``: none did).

    A trial-level target (:mod:`pilc.machine.trial_mode`) runs the whole trial at its own clock.
    """
    if getattr(plant_io, "trial_level", False):
        from pilc.machine.trial_mode import run_target_trial

        return run_target_trial(index, law, plant_io, reference, policy)
    trial = _Trial(index, reference, law.n_inputs, dt, policy)
    try:
        trial.record.learned = run_trial(law, plant_io, reference, index, trial)
    except (PlantNotAnsweringError, PlantProtocolError) as exc:  # from the RESET: the law's trial never started
        kind = _plant_fault(exc)
        trial.fault(0, kind, "abort", str(exc))
        return trial.record, kind
    return trial.record, trial.failed


def _run_with_policy(index, law, plant_io, reference, dt, policy):
    """Trial ``index`` under the policy for plant faults (:mod:`pilc.machine.faults`).

    Returns ``(record, stop)``: ``stop`` is the reason the campaign ends here, or ``None``.
    """
    earlier, stop = [], None
    for attempt in range(policy.retries + 1):
        record, kind = _run_trial(index, law, plant_io, reference, dt, policy)
        if kind is None:
            break
        action = policy.on_no_reply if kind == "no_reply" else policy.on_error
        last = record.faults[-1]
        if action == "retry" and attempt < policy.retries:
            earlier.append(replace(last, action="retry",
                                   detail=f"attempt {attempt + 1} of {policy.retries + 1}: {last.detail}"))
            continue
        if action == "stop":
            record.faults[-1] = replace(last, action="stop")
            stop = f"trial {index + 1}: {kind} at sample {last.sample} (on_{kind} = stop): {last.detail}"
        break   # "abort", or retries used up: the trial stays aborted
    record.faults[:0] = earlier
    for fault in earlier:
        record.fault_codes[fault.sample] |= FAULT_BITS[fault.kind]
    return record, stop


def _campaign(law, reference, n_trials, dt, policy, plant_io, label):
    return {"law": law.describe(), "n_samples": int(reference.shape[0]), "n_inputs": law.n_inputs,
            "n_outputs": law.n_outputs, "n_trials": n_trials, "dt": dt, "plant": repr(plant_io),
            "policy": policy.describe(), "label": label}


def run_trials(plant_io, law, reference, n_trials, dt, *, policy=None, log=None, resume=False, reset=True,
               label="", log_format="auto", progress=None):
    """Run ``n_trials`` trials of ``law`` on a plant in real time (module docstring).

    The arguments come in the order of :func:`pilc.simulate_trials`: plant,
    law, reference, trials.

    Parameters
    ----------
    plant_io : PlantIO
        The plant: :class:`~pilc.machine.plant_io.SimulatedPlantIO`,
        :class:`~pilc.machine.udp.UDPPlantIO` or your own; or a trial-level
        target (:class:`~pilc.machine.trial_mode.UDPTargetIO`), which runs
        each trial at its own clock with the law's exported controller (``dt``
        is then the target's).
    law : ILCLaw
        Any law of the step protocol.
    reference : array_like, shape (time,) or (time, m_y)
        ``r(p)``, the same on every trial.
    n_trials : int
        Trials of the campaign (with ``resume``, the total, logged ones included).
    dt : float
        Sample period in seconds the loop is paced to; 0 runs free.
    policy : FaultPolicy, optional
        Fault limits and actions (:mod:`pilc.machine.faults`; default
        ``FaultPolicy()``).
    log : str or pathlib.Path, optional
        Folder of the crash-safe trial log (:mod:`pilc.machine.trial_log`);
        every trial is written as it ends, with the law's state.
    resume : bool, default False
        Continue the campaign in ``log``: the law takes the state logged after
        the last complete trial (:meth:`pilc.laws.ILCLaw.load_state`) and the run
        goes on with the next trial; the result holds every trial.
    reset : bool, default True
        Call ``law.reset()`` before a campaign that does not resume.
    label : str
    log_format : {"auto", "nc", "npz"}
        File format of a new log.
    progress : callable, optional
        Called after every trial with ``(trial, result_so_far)``
        (:class:`~pilc.machine.result.MachineTrial`, :class:`MachineResult`).

    Returns
    -------
    MachineResult

    Raises
    ------
    PlantNotAnsweringError, PlantProtocolError
        The plant did not answer its HELLO, or refused it: no trial can start.
        (A RESET or STEP that fails is a fault: ``policy.on_no_reply`` and
        ``policy.on_error`` decide.)
    PilcFileError
        The log could not be written (full disk, read-only folder); every
        trial before is in it.

    Any exception raised once the campaign has started carries the result so
    far as its ``result`` attribute (a :class:`MachineResult` with status
    ``"failed"`` or ``"interrupted"`` and the reason; ``None`` before the
    first trial ends); a campaign a policy stops returns its result with
    status ``"stopped"``.
    """
    if isinstance(plant_io, ILCLaw) and isinstance(law, PlantIO):
        raise PilcTypeError("run_trials takes the plant first, then the law, as simulate_trials does: "
                            "run_trials(plant_io, law, reference, n_trials, dt)")
    if not isinstance(law, ILCLaw):
        raise PilcTypeError(f"law must be a pilc ILCLaw (the step protocol), got {type(law).__name__}")
    if not isinstance(plant_io, PlantIO):
        raise PilcTypeError(f"plant_io must be a pilc.machine.PlantIO (SimulatedPlantIO, UDPPlantIO), "
                            f"got {type(plant_io).__name__}")
    reference = np.ascontiguousarray(as_signal(reference, "reference", law.n_outputs))
    n_trials = as_int(n_trials, "n_trials", 1)
    dt = as_float(dt, "dt")
    if dt < 0:
        raise PilcValueError(f"dt must be >= 0 seconds (0: free-running), got {dt}")
    policy = FaultPolicy() if policy is None else policy
    if not isinstance(policy, FaultPolicy):
        raise PilcTypeError(f"policy must be a pilc.machine.FaultPolicy, got {type(policy).__name__}")
    policy.check(law.n_inputs, law.n_outputs, reference.shape[0])
    if not isinstance(resume, bool):
        raise PilcTypeError(f"resume must be True or False, got {resume!r}")
    if resume and log is None:
        raise PilcValueError("resume=True needs log= (the folder of the campaign to resume)")
    if log is not None and not isinstance(log, (str, Path)):
        raise PilcTypeError(f"log must be a folder path, got {type(log).__name__}")
    if progress is not None and not callable(progress):
        raise PilcTypeError(f"progress must be callable, got {type(progress).__name__}")

    if log is not None:
        TrialLog.check(log, resume)
        if not resume:
            _file_format(log_format)
    if getattr(plant_io, "trial_level", False):
        from pilc.export.c_code import plan_of

        plan_of(law, reference.shape[0])  # a law the target can run: linear along the trial (else one line)
    info = plant_io.info()
    if (info.n_inputs, info.n_outputs) != (law.n_inputs, law.n_outputs):
        raise PilcValueError(f"the law is for {law.n_inputs} input(s) / {law.n_outputs} output(s) but the plant has "
                             f"{info.n_inputs} / {info.n_outputs}")
    if info.n_samples is not None and info.n_samples != reference.shape[0]:
        raise PilcValueError(f"the reference has {reference.shape[0]} samples but the plant's trials have "
                             f"{info.n_samples}")
    campaign = _campaign(law, reference, n_trials, dt, policy, plant_io, label)
    trials, trial_log = [], None
    if log is not None:
        trial_log = TrialLog.resume(log, campaign) if resume else TrialLog.create(log, campaign, log_format)
    result = None
    try:
        result = _campaign_loop(law, plant_io, reference, n_trials, dt, policy, trial_log, trials, reset, label,
                                progress, info)
        return result
    except BaseException as exc:
        result = getattr(exc, "result", None)
        raise
    finally:
        if trial_log is not None:
            _write_result(trial_log, result)
            trial_log.close()


def _write_result(trial_log, result):
    """``result.json`` in the log on every exit (best effort: a full disk already raised its own error)."""
    if result is None:
        return
    try:
        trial_log.write_result(result.to_dict())
    except PilcFileError:
        pass


def _campaign_loop(law, plant_io, reference, n_trials, dt, policy, trial_log, trials, reset, label, progress, info):
    if trial_log is not None and trial_log.n_logged:
        logged = read_log(trial_log.folder)
        if not np.array_equal(logged.reference, reference):
            raise PilcValueError(f"log {str(trial_log.folder)!r} was run with another reference")
        if trial_log.n_logged > n_trials:
            raise PilcValueError(f"log {str(trial_log.folder)!r} holds {trial_log.n_logged} trials, more than "
                                 f"n_trials={n_trials}")
        law.load_state(logged.law_state)
        trials = list(logged.trials)
    elif reset:
        law.reset()
    metadata = {"law": law.describe(), "dt": dt, "plant": repr(plant_io), "policy": policy.describe(),
                "engine": "machine"}
    sample_interval = dt if dt > 0 else info.dt

    def result_so_far(status="completed", reason=""):
        if not trials:
            return None
        return MachineResult.from_trials(reference, trials, dt=sample_interval, label=label, metadata=metadata,
                                         status=status, reason=reason)

    status, reason = "completed", ""
    try:
        for index in range(len(trials), n_trials):
            # An error discards the trial in progress (run_trial), so the law is never left inside one.
            record, stop = _run_with_policy(index, law, plant_io, reference, dt, policy)
            trials.append(record)
            if trial_log is not None:
                trial_log.append(record, reference, law.state(), dt=sample_interval, label=label, metadata=metadata)
            if progress is not None:
                progress(record, result_so_far())
            if stop is not None:
                status, reason = "stopped", stop
                break
    except BaseException as exc:
        # Every exit path has its result: the trials so far ride on the exception (None before the first).
        exc.result = result_so_far("interrupted" if isinstance(exc, KeyboardInterrupt) else "failed",
                                   f"{type(exc).__name__}: {exc}" if isinstance(exc, KeyboardInterrupt) else str(exc))
        raise
    return result_so_far(status, reason)
