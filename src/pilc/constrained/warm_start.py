"""Predictive warm start under input constraints (beyond the paper).

``ConstrainedWarmStartILC(law, c)`` (or ``constrain(law, c)``,
:func:`pilc.constrained.constrain`) puts a :class:`pilc.PredictiveWarmStartILC`
under the bounds ``c``: trial 1 runs its feedback design as the constrained
predictive law (:mod:`pilc.constrained.predictive`), and from its applied,
feasible input on, its norm-optimal learning constrained
(:mod:`pilc.constrained.norm_optimal`) chooses every next input inside the
bounds. Trial 1 is not linear, so the law runs through the step protocol.
"""

import numpy as np

from pilc.constrained.norm_optimal import ConstrainedNormOptimalILC
from pilc.constrained.predictive import ConstrainedPredictiveILC
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw
from pilc.laws.warm_start import PredictiveWarmStartILC
from pilc.lti.limits import as_constraints

__all__ = ["ConstrainedWarmStartILC"]


class ConstrainedWarmStartILC(ILCLaw):
    """A :class:`pilc.PredictiveWarmStartILC` with hard input constraints (module docstring).

    Parameters
    ----------
    law : PredictiveWarmStartILC
        The unconstrained law: its feedback design, norm-optimal learning,
        watchdog (``error_limit``, ``fallback``) and ``cutoff`` are used.
    constraints : InputConstraints
    feedback : ConstrainedPredictiveILC, optional
        The trial-1 law: ``law.feedback`` under the same ``constraints``
        (default: ``ConstrainedPredictiveILC(law.feedback, constraints)``, its
        default options).
    tolerance : float, default 1e-10
        Of the constrained learning (:class:`~pilc.constrained.norm_optimal.ConstrainedNormOptimalILC`).

    Attributes
    ----------
    unconstrained : PredictiveWarmStartILC
        ``law``.
    feedback : ConstrainedPredictiveILC
    learning : ConstrainedNormOptimalILC
    qp_stats : QPStats
        The learning's per-update statistics (the feedback has its own).
    watchdog_fired : bool
    """

    _described = ("unconstrained", "constraints", "feedback")
    _learned = ("_input", "watchdog_fired")

    def __init__(self, law, constraints, *, feedback=None, tolerance=1e-10):
        if not isinstance(law, PredictiveWarmStartILC):
            raise PilcTypeError(f"law must be a pilc.PredictiveWarmStartILC, got {type(law).__name__}")
        super().__init__(law.n_inputs, law.n_outputs)
        self.unconstrained = law
        self.constraints = as_constraints(constraints, self.n_inputs)
        if self.constraints is None:
            raise PilcValueError("constraints must be a pilc.InputConstraints, got None")
        if feedback is None:
            feedback = ConstrainedPredictiveILC(law.feedback, self.constraints)
        elif not isinstance(feedback, ConstrainedPredictiveILC) or feedback.unconstrained is not law.feedback:
            raise PilcTypeError("feedback must be a ConstrainedPredictiveILC of law.feedback")
        elif feedback.constraints.describe() != self.constraints.describe():
            raise PilcValueError(
                f"constraints={constraints} differ from the constraints of the feedback law ({feedback.constraints}); "
                "trial 1 and the learning must keep the same bounds"
            )
        self.feedback = feedback
        self.learning = ConstrainedNormOptimalILC(law.learning, self.constraints, tolerance=tolerance)
        self._reset()

    @property
    def qp_stats(self):
        return self.learning.qp_stats

    @property
    def next_input(self):
        """The feedforward input of the next trial, or ``None`` before trial 1 has ended."""
        return None if self._input is None else self._input.copy()

    def _reset(self):
        self._input = None
        self.watchdog_fired = False
        self.feedback.reset()
        self.learning.reset()

    def _start_trial(self):
        self._outputs, self._references, self._applied = [], [], []
        self._tripped_at = -1
        self._trial_watchdog = self.unconstrained._watchdog()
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
            fallback = references if self.unconstrained.fallback == "reference" else np.zeros_like(applied)
            self._input = self.constraints.clip_signal(fallback)
            return
        self.feedback.end_trial()
        self._input = self.learning.update(
            *self.unconstrained.first_trial_data(applied, errors, self.constraints.clip_signal))
