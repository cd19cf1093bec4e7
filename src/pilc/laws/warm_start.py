"""Predictive ILC's first trial, then norm-optimal learning from it (beyond the paper).

The paper's law tracks well on trial 1 but barely learns afterwards: its
previous-trial term feeds back the previous trial's Laguerre coefficients,
not its error, so under model mismatch it cannot remove the repeating error
(docs/beyond_the_paper.md). Norm-optimal ILC (Amann, Owens and Rogers 1996)
removes it, down to the measurement-noise floor, but its first trial is open
loop. :class:`PredictiveWarmStartILC` takes the first trial from the one and
everything after from the other:

* trial 1 runs the paper's predictive controller (internal model, Laguerre
  functions, pole radius, observer), so E_1 is the paper's E_1;
* its plant input ``u_1`` and error ``e_1 = r - y_1`` are recorded, and from
  then on the input is learnt between trials by the norm-optimal step on the
  design model ``G``:

      u_{k+1} = u_k + (G^T Q G + R + S)^{-1} (G^T Q e_k - S u_k),

  the minimiser of ``||e_{k+1}||_Q^2 + ||u_{k+1} - u_k||_R^2 + ||u_{k+1}||_S^2``
  with the model's prediction ``e_{k+1} = e_k - G (u_{k+1} - u_k)``;
* trials 2, 3, ... apply ``u_k`` as feedforward: no feedback, so no
  amplification of measurement noise and no loop that an unmodelled delay can
  destabilise.

An optional watchdog guards trial 1: once an error exceeds ``error_limit`` (in
output units), the feedback is switched off for the rest of the trial and the
fallback input (zeros or the reference) is applied, as a supervisor on a real
machine would. Trial 1 then says nothing useful about a repeatable input, so
trial 2 applies the fallback input over the whole trial and norm-optimal
learning starts from there: the law becomes norm-optimal ILC one trial late. The trade-off: after trial 1 there is no along-the-trial rejection
of disturbances that do not repeat.
"""

import numpy as np

from pilc._validation import as_float
from pilc.lti.filters import ZeroPhaseLowPass
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.models import forced_response
from pilc.laws.base import LinearILCLaw
from pilc.laws.description import LearningUpdate, TrialPlan, Watchdog
from pilc.laws.feedforward import feedforward_controllers
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.predictive import PredictiveILC

__all__ = ["PredictiveWarmStartILC", "FALLBACKS"]

FALLBACKS = ("zeros", "reference")
"""Inputs the watchdog can fall back to during trial 1."""


class PredictiveWarmStartILC(LinearILCLaw):
    """Trial 1 by predictive ILC feedback, then norm-optimal ILC from its input.

    Parameters
    ----------
    feedback : PredictiveILC
        The designed predictive controller for trial 1.
    Q : float or array_like, default 1.0
        Error weight of the norm-optimal step (``m_y x m_y``, PSD).
    R : float or array_like, default 1.0
        Weight on the trial-to-trial input change (``m_u x m_u``, PD).
    input_weight : float or array_like, optional
        Weight ``S`` on the input itself.
    model : control.StateSpace or (A, B, C[, dt]), optional
        Model for the norm-optimal step (default: the feedback's design model).
    error_limit : float, optional
        Trial-1 feedback is switched off once any ``|e(p)|`` exceeds it
        (``None``: never).
    fallback : {"zeros", "reference"}
        Input applied after the watchdog fires.
    cutoff : float, optional
        Cutoff (fraction of Nyquist) of the zero-phase low-pass applied to
        the trial-1 input before learning starts (``None``: none); the
        ``cutoff`` of :class:`pilc.QFilterILC` and of the robust law.
    method : {"riccati", "lifted"}
        Norm-optimal implementation.
    weights : {"absolute", "normalised"}
        As for :class:`pilc.NormOptimalILC` (relative to the learning model's gain).
    reference : array_like, optional
        One trial of the reference, only for ``weights="normalised"``.

    Attributes
    ----------
    learning : NormOptimalILC
        The norm-optimal update.
    watchdog_fired : bool
        Whether trial 1 of the current run fell back.
    """

    _described = ("feedback", "learning", "error_limit", "fallback", "cutoff")
    _learned = ("_input", "watchdog_fired")

    def __init__(self, feedback, Q=1.0, R=1.0, input_weight=None, model=None, error_limit=None,
                 fallback="zeros", cutoff=None, method="riccati", weights="absolute", reference=None):
        if not isinstance(feedback, PredictiveILC):
            raise PilcTypeError(f"feedback must be a pilc.PredictiveILC, got {type(feedback).__name__}")
        if fallback not in FALLBACKS:
            raise PilcValueError(f"fallback must be one of {FALLBACKS}, got {fallback!r}")
        if fallback == "reference" and feedback.n_inputs != feedback.n_outputs:
            raise PilcValueError("fallback='reference' needs as many inputs as outputs")
        if error_limit is not None:
            error_limit = as_float(error_limit, "error_limit")
            if error_limit <= 0:
                raise PilcValueError(f"error_limit must be positive, got {error_limit}")
        self.lowpass = None if cutoff is None else ZeroPhaseLowPass(cutoff)
        self.cutoff = None if cutoff is None else self.lowpass.cutoff
        self.feedback = feedback
        self.error_limit = np.inf if error_limit is None else error_limit
        self.fallback = fallback
        design_model = feedback.augmented.model if model is None else model
        self.learning = NormOptimalILC(design_model, Q=Q, R=R, method=method, input_weight=input_weight,
                                       weights=weights, reference=reference)
        if (self.learning.n_inputs, self.learning.n_outputs) != (feedback.n_inputs, feedback.n_outputs):
            raise PilcValueError("model must have the feedback's numbers of inputs and outputs")
        super().__init__(feedback.n_inputs, feedback.n_outputs)
        self._feedforward_controller = feedforward_controllers(self.n_inputs, self.n_outputs)["feedforward"]
        self._reset()

    def _reset(self):
        self._input = None
        self.watchdog_fired = False

    @property
    def next_input(self):
        """The feedforward input of the next trial, or ``None`` before trial 1 has ended."""
        return None if self._input is None else self._input.copy()

    def _watchdog(self):
        """The :class:`~pilc.laws.description.Watchdog` guarding trial 1 (``None`` without ``error_limit``)."""
        if not np.isfinite(self.error_limit):
            return None
        return Watchdog(self.error_limit, "reference" if self.fallback == "reference" else None)

    def first_trial_data(self, applied, errors, feasible=None):
        """The input and error of trial 1 that learning starts from.

        Without a ``cutoff`` the trial as it ran. With it, the input low-passed
        (then made ``feasible``, e.g. clipped to input bounds) and the error the
        learning model says it would have given: ``e + G (u - u_smooth)``
        (``e = r - y`` and ``y = G u`` on the model).

        Parameters
        ----------
        applied : ndarray, shape (..., T, m_u)
            Input applied on trial 1.
        errors : ndarray, shape (..., T, m_y)
            Its error ``r - y``.
        feasible : callable, optional
            Maps the smoothed input to the one to learn from.

        Returns
        -------
        applied, errors : ndarray
        """
        if self.lowpass is None:
            return applied, errors
        smooth = self.lowpass(applied, axis=-2)
        if feasible is not None:
            smooth = feasible(smooth)
        return smooth, errors + forced_response(self.learning.model, applied - smooth)

    def _plan(self, n_samples):
        if self._input is not None:
            return TrialPlan(self._feedforward_controller, self._input)
        return TrialPlan(self.feedback.controller, None, self._watchdog())

    def _learning_update(self, n_samples):
        """After trial 1 (run in Python: its plan differs), the norm-optimal update of the input as data."""
        if self._input is None or self._input.shape[-2] != n_samples:
            return None
        described = self.learning.update_operations("inputs", "errors", "_input", n_samples)
        if described is None:
            return None
        scratch, operations = described
        return LearningUpdate(self._feedforward_controller, None, "_input", (("_input", self.n_inputs, self._input),),
                              scratch, operations)

    def _learn(self, record):
        if self._input is not None:
            self._input = self.learning.update(record.inputs, record.errors)
            return
        tripped = np.asarray(record.tripped_at if record.tripped_at is not None else -1) >= 0
        learned = self.learning.update(*self.first_trial_data(record.inputs, record.errors))
        fallback = record.reference if self.fallback == "reference" else np.zeros_like(record.inputs)
        if np.any(tripped):
            self.watchdog_fired = True
            learned = np.where(np.reshape(tripped, tripped.shape + (1, 1)), fallback, learned)
        self._input = learned
