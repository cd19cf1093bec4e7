"""Robust predictive ILC: a law for a plant known only to lie in a set (issue 12, docs/robustness.md).

* :class:`Uncertainty` - the set as data: gain range per input, input-delay
  range, an unstructured multiplicative bound over frequency, the expected
  noise; from the user, from a higher-fidelity model
  (:meth:`Uncertainty.from_models`) or from data (:func:`identify`).
* :func:`analyse` - robust stability of a designed law over the set: exact
  spectral radii on a grid of gains x delays, small-gain tests with the
  multiplicative bound, the trial-to-trial learning operator; a
  :class:`RobustnessReport` with margins, the worst plant, what failed and
  ``.plot()``.
* :func:`design_robust` - chooses the two predictive feedbacks and the
  learning filters for the smallest predicted first-trial error subject to
  robust stability; a :class:`RobustDesign` (JSON) builds the law.
* :class:`RobustPredictiveILC` - feedback on in every trial, a model
  feedforward on trial 1, a gain/delay estimate from its own data, serial
  norm-optimal learning through the robust loop with a learning gain that
  decreases to the noise floor (:class:`DecreasingGain`).
* :class:`IdentificationTrial` and :func:`identify` - from one recorded
  trial to a model and an :class:`Uncertainty`.
"""

from pilc.robust.analysis import Condition, RobustnessReport, analyse
from pilc.robust.design import RobustDesign, design_robust
from pilc.robust.feedback import FeedbackParameters
from pilc.robust.identification import Identification, IdentificationTrial, era_model, identify, markov_estimate
from pilc.robust.law import RobustPredictiveILC
from pilc.robust.learning import DecreasingGain, learning_matrix, lifted_low_pass, model_feedforward
from pilc.robust.loops import ClosedLoop, closed_loop
from pilc.robust.refinement import StructuredEstimator
from pilc.robust.uncertainty import Uncertainty, relative_error

__all__ = [
    "Uncertainty",
    "relative_error",
    "FeedbackParameters",
    "RobustPredictiveILC",
    "DecreasingGain",
    "learning_matrix",
    "lifted_low_pass",
    "model_feedforward",
    "ClosedLoop",
    "closed_loop",
    "StructuredEstimator",
    "analyse",
    "Condition",
    "RobustnessReport",
    "design_robust",
    "RobustDesign",
    "IdentificationTrial",
    "Identification",
    "identify",
    "markov_estimate",
    "era_model",
]
