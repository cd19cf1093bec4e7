"""Predictive warm start under input constraints (beyond the paper).

``PredictiveWarmStartILC(feedback, ..., constraints=c)`` (or with a
constrained ``feedback``) builds a :class:`ConstrainedWarmStartILC`: trial 1
runs the constrained predictive law (:mod:`pilc.constrained.predictive`),
and from its applied, feasible input on, constrained norm-optimal learning
(:mod:`pilc.constrained.norm_optimal`) chooses every next input inside
the bounds. Trial 1 is not linear, so the law runs through the step protocol.
"""

import numpy as np

from pilc.constrained.bounds import as_constraints
from pilc.errors import PilcValueError
from pilc.lti.models import forced_response
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.warm_start import PredictiveWarmStartILC

__all__ = ["ConstrainedWarmStartILC"]


class ConstrainedWarmStartILC(PredictiveWarmStartILC):
    """:class:`pilc.PredictiveWarmStartILC` with hard input constraints (module docstring).

    Parameters
    ----------
    feedback : PredictiveILC
        The trial-1 controller; an unconstrained design is put under
        ``constraints`` with its defaults (:meth:`pilc.PredictiveILC.with_constraints`).
    Q, R, input_weight, model, error_limit, fallback, smoothing, method, weights, reference
        As for :class:`pilc.PredictiveWarmStartILC`; ``method`` of the
        constrained norm-optimal learning.
    constraints : InputConstraints, optional
        Default: the constrained ``feedback``'s.

    Attributes
    ----------
    qp_stats : QPStats
        The learning's per-update statistics (the feedback has its own).
    """

    linear = False

    _described = ("constraints",)

    def __init__(self, feedback, Q=1.0, R=1.0, input_weight=None, model=None, error_limit=None,
                 fallback="zeros", smoothing=None, method="riccati", weights="absolute", reference=None, *,
                 constraints=None):
        own = getattr(feedback, "constraints", None)
        if own is not None and constraints is not None and (
                as_constraints(constraints, feedback.n_inputs).describe() != own.describe()):
            raise PilcValueError(
                f"constraints={constraints} differ from the constraints of the feedback law ({own}); give them once "
                "(on the feedback or here), so that trial 1 and the learning keep the same bounds"
            )
        constraints = own if constraints is None else constraints
        super().__init__(feedback, Q, R, input_weight, model, error_limit, fallback, smoothing, method, weights,
                         reference)
        self.constraints = as_constraints(constraints, self.n_inputs)
        if own is None:
            self.feedback = feedback.with_constraints(self.constraints, reference=reference)
        self.learning = NormOptimalILC(self.learning.model, Q=Q, R=R, method=method, input_weight=input_weight,
                                       weights=weights, reference=reference, constraints=self.constraints)
        self._reset()

    @property
    def qp_stats(self):
        return self.learning.qp_stats

    def _plan(self, n_samples):
        raise PilcValueError("a constrained PredictiveWarmStartILC runs through the step protocol")

    def trial_plan(self, n_samples=None):
        return self._plan(n_samples)

    def _reset(self):
        super()._reset()
        if "constraints" in self.__dict__:
            self.feedback.reset()
            self.learning.reset()

    def _start_trial(self):
        self._outputs, self._references, self._applied = [], [], []
        self._tripped_at = -1
        self._trial_watchdog = self._watchdog()
        if self._input is None:
            self.feedback.start_trial()

    def _fallback(self, p, r, previous):
        target = self._trial_watchdog.fallback_input(p, r, self.n_inputs)
        return self.constraints.clip(target, previous)  # reached within the rate limit

    def _step(self, p, y, r):
        if self._input is not None:
            if p >= self._input.shape[0]:
                raise PilcValueError(f"the trial is longer than the {self._input.shape[0]} samples of the stored input")
            u = self._input[p].copy()
        else:
            watchdog = self._trial_watchdog
            if self._tripped_at < 0 and watchdog is not None and watchdog.tripped(y, r):
                self._tripped_at = p
                self.feedback.abort_trial()
            if self._tripped_at >= 0:
                u = self._fallback(p, r, self._applied[-1] if self._applied else np.zeros(self.n_inputs))
            else:
                u = self.feedback.step(y, r)
        self._outputs.append(y)
        self._references.append(r)
        self._applied.append(u)
        return u

    def _end_trial(self, n_samples):
        applied = np.asarray(self._applied)
        references = np.asarray(self._references)
        errors = references - np.asarray(self._outputs)
        if self._input is not None:
            self._input = self.learning.update(applied, errors)
            return
        if self._tripped_at >= 0:
            self.watchdog_fired = True
            fallback = references if self.fallback == "reference" else np.zeros_like(applied)
            self._input = self.constraints.clip_signal(fallback)
            return
        self.feedback.end_trial()
        if self.smoothing is not None:
            smooth = self.constraints.clip_signal(self.smoothing(applied, axis=-2))
            applied, errors = smooth, errors + forced_response(self.learning.model, np.asarray(self._applied) - smooth)
        self._input = self.learning.update(applied, errors)
