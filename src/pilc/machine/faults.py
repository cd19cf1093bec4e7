"""What can go wrong in a trial on a machine, and what the runner then does.

Fault kinds (:data:`FAULT_KINDS`) and their bit in the per-sample
``fault_codes`` of a :class:`~pilc.machine.runner.MachineResult`:

==============  ====  ==========================================================
kind            bit   detected when
==============  ====  ==========================================================
``nan``         1     a measurement is NaN or infinite
``range``       2     a measurement leaves the declared ``output_range``
``late``        4     a measurement came more than ``late_limit`` s after its request
``no_reply``    8     the plant did not answer, resends included
``deadline``    16    a sample finished after the next sample's deadline
``watchdog``    32    ``max |r(p) - y(p)|`` exceeded ``error_limit`` (:class:`~pilc.laws.description.Watchdog`)
``input``       64    the law returned a non-finite input
``error``       128   the plant refused a request (an ERROR reply, or a malformed reply)
==============  ====  ==========================================================

Actions (:data:`ACTIONS`), chosen per run and per group of faults:

* ``"hold"`` - carry on: a bad measurement is replaced, for the law, by the
  last good one (zeros before the first); the plant gets the law's input;
* ``"fallback"`` - from this sample to the end of the trial the plant gets
  the fallback input (zeros, the reference, or an array) instead of the law's;
* ``"abort"`` - stop the trial at once: nothing more is sent to the plant,
  the rest of the trial is NaN in the record;
* ``"ignore"`` - only for missed deadlines: count them (``deadline_misses``)
  and record the slack, without making the trial faulty.

The law is stepped on every sample until the trial ends or is aborted, so
its state stays consistent. A trial with any fault is **not learned from**
(the law's ``abort_trial``: the next trial runs the same plan again) unless
``learn_from_faulty=True``; an aborted trial never is (it is incomplete).
A non-finite input always aborts the trial (it cannot be applied).

A plant that does not answer (``no_reply``: a RESET or STEP unanswered after
every resend) or refuses a request (``error``) ends the trial, since the
protocol cannot go on without the plant's state; what happens next is
``on_no_reply`` and ``on_error`` (:data:`PLANT_ACTIONS`):

* ``"retry"`` - run the trial again from its RESET (the law's plan
  unchanged), at most ``retries`` times; a trial that still fails is aborted
  and the campaign goes on. The failed attempts' faults are kept in the
  trial's record (action ``"retry"``);
* ``"abort"`` - the trial is aborted (recorded, not learned from) and the
  campaign goes on with the next trial;
* ``"stop"`` - the trial is aborted and the campaign ends: the result (status
  ``"stopped"``, the reason) holds every trial so far.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pilc._validation import as_finite_array, as_float, as_int, as_signal
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.description import Watchdog, fallback_input

__all__ = ["FAULT_KINDS", "FAULT_BITS", "ACTIONS", "PLANT_ACTIONS", "Fault", "FaultPolicy"]

FAULT_KINDS = ("nan", "range", "late", "no_reply", "deadline", "watchdog", "input", "error")
"""Fault kinds, in the order of their bits."""

FAULT_BITS = {kind: 1 << i for i, kind in enumerate(FAULT_KINDS)}
"""Bit of each fault kind in ``fault_codes``."""

ACTIONS = ("hold", "fallback", "abort", "ignore", "retry", "stop")
"""What the runner does about a fault (module docstring)."""

PLANT_ACTIONS = ("retry", "abort", "stop")
"""What the runner does when the plant does not answer or refuses a request (module docstring)."""

_MEASUREMENT_ACTIONS = ("hold", "fallback", "abort")
_DEADLINE_ACTIONS = ("ignore", "hold", "fallback", "abort")


@dataclass(frozen=True)
class Fault:
    """One fault in a run.

    Attributes
    ----------
    trial : int
        1-based trial number.
    sample : int
        0-based sample index.
    kind : str
        One of :data:`FAULT_KINDS`.
    action : str
        What the runner did (:data:`ACTIONS`).
    detail : str
    """

    trial: int
    sample: int
    kind: str
    action: str
    detail: str = ""

    def to_dict(self):
        """The fault as JSON types."""
        return {"trial": self.trial, "sample": self.sample, "kind": self.kind, "action": self.action,
                "detail": self.detail}


def _action(value, name, allowed):
    if not isinstance(value, str) or value not in allowed:
        raise PilcValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


@dataclass(frozen=True)
class FaultPolicy:
    """The fault limits and actions of a run (module docstring).

    Parameters
    ----------
    on_measurement : {"hold", "fallback", "abort"}, default "hold"
        For a NaN, out-of-range or late measurement.
    on_deadline : {"ignore", "hold", "fallback", "abort"}, default "ignore"
        For a missed deadline.
    on_watchdog : {"hold", "fallback", "abort"}, default "fallback"
        For a tracking error beyond ``error_limit``.
    fallback : None, "reference" or array_like
        The fallback input: zeros (``None``), the reference itself
        (``"reference"``, needs ``m_u == m_y``) or a ``(time, m_u)`` array.
    output_range : (lower, upper), optional
        Declared range of the measurement, each a number or one per output.
    late_limit : float, optional
        Seconds after its request beyond which a measurement is late.
    error_limit : float, optional
        Watchdog bound on ``max |r(p) - y(p)|`` (output units).
    learn_from_faulty : bool, default False
        Let the law learn from a completed trial that had faults.
    on_no_reply : {"retry", "abort", "stop"}, default "abort"
        For a RESET or STEP the plant did not answer (:data:`PLANT_ACTIONS`).
    on_error : {"retry", "abort", "stop"}, default "abort"
        For a request the plant refused (an ERROR reply).
    retries : int, default 1
        Times a trial is run again under ``"retry"``.
    """

    on_measurement: str = "hold"
    on_deadline: str = "ignore"
    on_watchdog: str = "fallback"
    fallback: object = None
    output_range: object = None
    late_limit: object = None
    error_limit: object = None
    learn_from_faulty: bool = False
    on_no_reply: str = "abort"
    on_error: str = "abort"
    retries: int = 1

    def __post_init__(self):
        _action(self.on_no_reply, "on_no_reply", PLANT_ACTIONS)
        _action(self.on_error, "on_error", PLANT_ACTIONS)
        object.__setattr__(self, "retries", as_int(self.retries, "retries", 0))
        _action(self.on_measurement, "on_measurement", _MEASUREMENT_ACTIONS)
        _action(self.on_deadline, "on_deadline", _DEADLINE_ACTIONS)
        _action(self.on_watchdog, "on_watchdog", _MEASUREMENT_ACTIONS)
        if self.output_range is not None:
            if not isinstance(self.output_range, (tuple, list)) or len(self.output_range) != 2:
                raise PilcTypeError(f"output_range must be a pair (lower, upper), got {self.output_range!r}")
            lower, upper = (as_finite_array(v, f"output_range {side}")
                            for v, side in zip(self.output_range, ("lower", "upper")))
            if lower.ndim > 1 or upper.ndim > 1 or np.any(lower >= upper):
                raise PilcValueError(f"output_range needs lower < upper (numbers or one per output), "
                                     f"got {self.output_range!r}")
            object.__setattr__(self, "output_range", (lower, upper))
        for name in ("late_limit", "error_limit"):
            value = getattr(self, name)
            if value is not None:
                value = as_float(value, name)
                if value <= 0:
                    raise PilcValueError(f"{name} must be positive, got {value}")
                object.__setattr__(self, name, value)
        if not isinstance(self.learn_from_faulty, bool):
            raise PilcTypeError(f"learn_from_faulty must be True or False, got {self.learn_from_faulty!r}")
        fallback = self.fallback
        if fallback is not None and not (isinstance(fallback, str) and fallback == "reference"):
            if isinstance(fallback, str):
                raise PilcValueError(f"fallback must be None, 'reference' or a (time, m_u) array, got {fallback!r}")
            object.__setattr__(self, "fallback", as_signal(fallback, "fallback"))

    def check(self, n_inputs, n_outputs, n_samples):
        """Raise if the policy does not fit a law of ``n_inputs`` / ``n_outputs`` and trials of ``n_samples``."""
        if self.fallback is not None:
            if isinstance(self.fallback, str):
                if n_inputs != n_outputs:
                    raise PilcValueError("fallback='reference' needs as many inputs as outputs, got "
                                         f"{n_inputs} and {n_outputs}")
            elif self.fallback.shape != (n_samples, n_inputs):
                raise PilcValueError(f"fallback must have shape ({n_samples}, {n_inputs}), got {self.fallback.shape}")
        if self.output_range is not None:
            for bound in self.output_range:
                if bound.ndim == 1 and bound.size != n_outputs:
                    raise PilcValueError(f"output_range bounds must be numbers or {n_outputs} values (one per "
                                         f"output), got {bound.size}")

    @cached_property
    def watchdog(self):
        """The policy's :class:`~pilc.laws.description.Watchdog` (``error_limit`` and ``fallback``), or ``None`` without ``error_limit``.

        The runner trips it as a law's plan trips its own; what then happens is
        ``on_watchdog``.
        """
        return None if self.error_limit is None else Watchdog(self.error_limit, self.fallback)

    def fallback_input(self, p, reference, n_inputs):
        """The fallback input at sample ``p`` (``reference``: the whole trial's)."""
        return fallback_input(self.fallback, p, reference[p], n_inputs)

    def measurement_fault(self, y, latency):
        """``(kind, detail)`` of what is wrong with a measurement, or ``None``."""
        if not np.all(np.isfinite(y)):
            return "nan", f"measurement {np.array2string(y, precision=4)}"
        if self.output_range is not None:
            lower, upper = self.output_range
            if np.any(y < lower) or np.any(y > upper):
                return "range", f"measurement {np.array2string(y, precision=4)} outside the declared range"
        if self.late_limit is not None and latency is not None and latency > self.late_limit:
            return "late", f"measurement {latency * 1e3:.3g} ms after its request (limit {self.late_limit * 1e3:g} ms)"
        return None

    def describe(self):
        """The policy as JSON types."""
        fallback = self.fallback if self.fallback is None or isinstance(self.fallback, str) else "array"
        output_range = None if self.output_range is None else [np.asarray(b).tolist() for b in self.output_range]
        return {"on_measurement": self.on_measurement, "on_deadline": self.on_deadline,
                "on_watchdog": self.on_watchdog, "fallback": fallback, "output_range": output_range,
                "late_limit": self.late_limit, "error_limit": self.error_limit,
                "learn_from_faulty": self.learn_from_faulty, "on_no_reply": self.on_no_reply,
                "on_error": self.on_error, "retries": self.retries}
