"""Input constraints above the laws: a finished law put under hard input bounds, by composition.

:func:`constrain` is the one public way to build a constrained law. It takes
a finished unconstrained law and an :class:`~pilc.lti.limits.InputConstraints`
and returns a new law that holds the given one (its ``unconstrained``
attribute) and uses its design as it is:

* :class:`pilc.PredictiveILC`: ``enforce="qp"`` solves a QP at every
  sample (:class:`~pilc.constrained.predictive.ConstrainedPredictiveILC`),
  ``enforce="clip"`` clips each channel of the same law;
* :class:`pilc.NormOptimalILC`: a QP every trial
  (:class:`~pilc.constrained.norm_optimal.ConstrainedNormOptimalILC`), or
  clipped by :class:`~pilc.constrained.bounds.ClippedILC`;
* :class:`pilc.PredictiveWarmStartILC`: both of the above
  (:class:`~pilc.constrained.warm_start.ConstrainedWarmStartILC`; no
  clipped version);
* other trial-domain laws (:class:`pilc.PhaseLeadILC`, ...): no model to plan
  a feasible input with, only ``enforce="clip"``
  (:class:`~pilc.constrained.bounds.ClippedILC`).

A constrained law is not linear along the trial: it is an :class:`pilc.laws.ILCLaw`
(not a :class:`pilc.laws.LinearILCLaw`) and runs through the step protocol.
"""

import inspect

from pilc.constrained.bounds import ClippedILC
from pilc.constrained.norm_optimal import ConstrainedNormOptimalILC
from pilc.constrained.predictive import ENFORCE, ConstrainedPredictiveILC
from pilc.constrained.warm_start import ConstrainedWarmStartILC
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw
from pilc.laws.feedforward import TrialInputILC
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.predictive import PredictiveILC
from pilc.laws.serial import SerialPredictiveILC
from pilc.laws.warm_start import PredictiveWarmStartILC

__all__ = ["constrain", "ConstrainedPredictiveILC", "ConstrainedNormOptimalILC", "ConstrainedWarmStartILC",
           "ClippedILC", "ENFORCE"]

_CONSTRAINED = ((PredictiveWarmStartILC, ConstrainedWarmStartILC), (PredictiveILC, ConstrainedPredictiveILC),
                (NormOptimalILC, ConstrainedNormOptimalILC))


def _options_of(cls):
    return [name for name, parameter in inspect.signature(cls).parameters.items()
            if parameter.kind is inspect.Parameter.KEYWORD_ONLY]


def _unsupported(law, why):
    return PilcValueError(
        f"law: a {type(law).__name__} cannot be put under input constraints ({why}); pilc.constrain takes a "
        "PredictiveILC, NormOptimalILC or PredictiveWarmStartILC. To see it on a saturating actuator, run it on "
        "PerturbedPlant(input_limits=...) or pilc.constrained.bounds.LimitedActuator(plant, constraints)"
    )


def constrain(law, constraints, enforce="qp", **options):
    """``law`` under hard input constraints: a new law holding ``law`` (module docstring).

    Parameters
    ----------
    law : ILCLaw
        A finished unconstrained law: :class:`pilc.PredictiveILC`,
        :class:`pilc.NormOptimalILC`, :class:`pilc.PredictiveWarmStartILC`,
        or (``enforce="clip"``) any :class:`pilc.laws.TrialInputILC`. It is not
        changed; the new law shares its design.
    constraints : InputConstraints
        Amplitude and rate bounds on the plant input.
    enforce : {"qp", "clip"}
        ``"qp"``: the constrained law, which optimises over the bounds.
        ``"clip"``: the clipped version of the same law (for comparison):
        predictive ILC with each channel clipped, a trial-domain law by
        :class:`~pilc.constrained.bounds.ClippedILC`.
    **options
        Keyword options of the constrained class: for predictive ILC
        ``reference``, ``constraint_horizon``, ``anti_windup``,
        ``recovery_weight``, ``preview``, ``on_infeasible``
        (:class:`~pilc.constrained.predictive.ConstrainedPredictiveILC`); for
        norm-optimal ILC ``tolerance``; for the warm start ``feedback``,
        ``tolerance``.

    Returns
    -------
    ConstrainedPredictiveILC, ConstrainedNormOptimalILC, ConstrainedWarmStartILC or ClippedILC
        Its ``unconstrained`` attribute is ``law``.

    Examples
    --------
    >>> import pilc
    >>> from pilc.constrained import constrain
    >>> law = constrain(pilc.NormOptimalILC(([[0.9]], [[1.0]], [[1.0]], 1.0)), pilc.InputConstraints(-1, 1))
    >>> type(law).__name__, isinstance(law, pilc.laws.LinearILCLaw)
    ('ConstrainedNormOptimalILC', False)
    """
    if enforce not in ENFORCE:
        raise PilcValueError(f"enforce must be one of {list(ENFORCE)}, got {enforce!r}")
    if not isinstance(law, ILCLaw):
        raise PilcTypeError(f"law must be a pilc ILC law, got {type(law).__name__}")
    if isinstance(law, SerialPredictiveILC):
        raise _unsupported(law, "its learned signal is learnt on the linear closed loop, which saturation breaks")
    for plain, constrained in _CONSTRAINED:
        if isinstance(law, plain):
            break
    else:
        constrained = None
    if isinstance(law, PredictiveILC):
        options["enforce"] = enforce
    elif enforce == "clip":
        if not isinstance(law, TrialInputILC):
            raise PilcValueError(f"enforce='clip' needs a law that updates its whole input between trials "
                                 f"(a pilc.laws.TrialInputILC), got {type(law).__name__}")
        constrained = ClippedILC
    elif constrained is None:
        why = ("its update has no model to plan a feasible input with; enforce='clip' gives its clipped version"
               if isinstance(law, TrialInputILC) else "pilc has no constrained version of it")
        raise _unsupported(law, why)
    allowed = _options_of(constrained)
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise PilcTypeError(f"constrain got unexpected options {unknown} for a {type(law).__name__}; allowed: "
                            f"{sorted(set(allowed) - {'enforce'})}")
    return constrained(law, constraints, **options)
