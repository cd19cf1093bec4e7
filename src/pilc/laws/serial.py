"""Predictive feedback with a norm-optimal learned feedforward (serial feedback + ILC).

The paper's law tracks well on the first trial (its along-the-trial feedback
and internal model) but its previous-trial term barely learns: the term feeds
back the previous trial's *coefficients* eta_k, never its *error*, so its
fixed point is another feedback law, not the input that removes the repeating
error (docs/beyond_the_paper.md). Norm-optimal ILC learns from the error and
converges to the noise floor, but starts from an open-loop first trial.

:class:`SerialPredictiveILC` keeps the first and adds the second:

* along every trial, the paper's predictive controller (internal model,
  Laguerre functions, prescribed pole radius, observer) runs exactly as on
  its first trial (``eta_{-1} = 0``, eq. 28);
* between trials, a learned signal ``w_k`` is updated by one norm-optimal
  step (Amann, Owens and Rogers 1996) on the *closed-loop* map ``G_cl`` from
  ``w`` to the output ``y``, computed from the design model and the
  controller (:meth:`pilc.PredictiveILC.closed_loop`):

      w_{k+1} = w_k + (G_cl^T Q G_cl + R)^{-1} G_cl^T Q e_k,   e = r - y,

  the minimiser of ``||e_{k+1}||_Q^2 + ||w_{k+1} - w_k||_R^2`` with the model's
  prediction ``e_{k+1} = e_k - G_cl (w_{k+1} - w_k)``.

``injection="reference"`` (the serial architecture; Bristow, Tharayil and
Alleyne 2006, "serial" arrangement) adds ``w`` to the reference the feedback
controller tracks; ``injection="input"`` (the parallel architecture) adds it
to the plant input behind the controller. With the reference injection
``G_cl`` is the complementary sensitivity, close to 1 at the frequencies of
D(z); with the input injection the internal model rejects ``w`` at exactly
those frequencies, so they cannot be learnt there (the feedback tracks them).

Trial 1 (``w_1 = 0``) is the paper's predictive ILC trial 1, sample for sample.
"""

import numpy as np

from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import LinearILCLaw
from pilc.laws.description import INJECTIONS, LearningUpdate, Product, TrialPlan
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.predictive import PredictiveILC

__all__ = ["SerialPredictiveILC", "INJECTIONS"]


class SerialPredictiveILC(LinearILCLaw):
    """Predictive ILC feedback plus a norm-optimal learned feedforward on the closed loop.

    Parameters
    ----------
    feedback : PredictiveILC
        The designed predictive controller used along every trial (its own
        previous-trial term is not used: it runs as on a first trial).
    Q : float or array_like, default 1.0
        Error weight of the norm-optimal step (``m_y x m_y``, PSD).
    R : float or array_like, default 1.0
        Weight on the trial-to-trial change of ``w`` (``m x m``, PD); smaller
        learns faster and trusts the model more.
    input_weight : float or array_like, optional
        Weight ``S`` on ``w`` itself (``+ ||w_{k+1}||_S^2`` in the cost): a
        leak that stops measurement noise from accumulating in directions the
        plant barely responds to, at the price of a small residual error.
    injection : {"reference", "input"}
        Where ``w`` enters (module docstring).
    method : {"riccati", "lifted"}
        Norm-optimal implementation (:class:`pilc.NormOptimalILC`).
    weights : {"absolute", "normalised"}
        As for :class:`pilc.NormOptimalILC`, relative to the gain of the
        closed loop ``G_cl`` at the reference's frequencies.
    reference : array_like, optional
        One trial of the reference, only for ``weights="normalised"``.

    Attributes
    ----------
    closed_loop_model : DiscreteModel
        ``G_cl``: the design model closed by ``feedback``, input ``w``, output ``y``.
    learning : NormOptimalILC
        The norm-optimal update on ``closed_loop_model``.
    """

    _described = ("feedback", "injection", "learning")
    _learned = ("_learned",)

    def __init__(self, feedback, Q=1.0, R=1.0, input_weight=None, injection="reference", method="riccati",
                 weights="absolute", reference=None):
        if not isinstance(feedback, PredictiveILC):
            raise PilcTypeError(f"feedback must be a pilc.PredictiveILC, got {type(feedback).__name__}")
        if injection not in INJECTIONS:
            raise PilcValueError(f"injection must be one of {INJECTIONS}, got {injection!r}")
        self.feedback = feedback
        self.injection = injection
        self.closed_loop_model = feedback.closed_loop(injection=injection)
        self.learning = NormOptimalILC(self.closed_loop_model, Q=Q, R=R, method=method, input_weight=input_weight,
                                       weights=weights, reference=reference)
        super().__init__(feedback.n_inputs, feedback.n_outputs)
        controller = feedback.controller
        m_y = feedback.n_outputs
        if injection == "reference":
            # w is added to r: its columns are the reference's.
            B_w, D_w = controller.B[:, m_y : 2 * m_y], controller.D[:, m_y : 2 * m_y]
        else:
            # w is added to u behind the controller, whose internal model keeps seeing its own output.
            B_w, D_w = -controller.B_u, np.eye(feedback.n_inputs)
        self._controller = controller.with_feedforward(B_w, D_w)
        self._reset()

    def _reset(self):
        self._learned = None

    @property
    def learned_signal(self):
        """``w`` that the next trial applies, ``(time, channel)``, or ``None`` before the first update."""
        return None if self._learned is None else self._learned.copy()

    def _plan(self, n_samples):
        return TrialPlan(self._controller, self._learned)

    def _learning_update(self, n_samples):
        """The norm-optimal update of ``w`` (Riccati form) as data; ``None`` with ``method="lifted"``."""
        described = self.learning.update_operations("_learned.previous", "errors", "_learned", n_samples)
        if described is None:
            return None
        scratch, operations = described
        m = self.learning.n_inputs
        operations = [Product("_learned.previous", "_learned", np.eye(m))] + list(operations)
        return LearningUpdate(self._controller, None, "_learned", (("_learned", m, self._learned),),
                              (("_learned.previous", m),) + tuple(scratch), tuple(operations))

    def _learn(self, record):
        current = self._learned
        if current is None:
            current = np.zeros(record.outputs.shape[:-1] + (self.learning.n_inputs,))
        self._learned = self.learning.update(current, record.errors)
