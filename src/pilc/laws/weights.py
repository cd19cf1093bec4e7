"""Normalised weights: the same number means the same thing on any plant.

A law's learning speed depends on the product of its weight and the square
of the plant's gain: norm-optimal ILC removes ``q g^2 / (r + q g^2)`` of the
error per trial at a frequency where the model's gain is ``g``. With
``weights="normalised"`` pilc divides the error weight ``Q`` by ``g^2`` (and
a phase-lead gain by ``g``), with ``g`` the model's gain at the reference's
frequencies (:func:`pilc.lti.models.reference_gain`), so that ``Q = R = 1``
would remove half of the error per trial at the reference's frequencies
on the model itself, whatever its units and its sampling interval (on a
motor sampled at 10 ms, absolute weights need ``Q`` about ``1e8`` for the
same). That sets the scale, not the measured rate: on a plant that differs
from the model, and once the error left lies at other frequencies, E falls
faster or slower (docs/tutorial.md measures it on a lag with 10 % more gain).
"""

from pilc._validation import as_choice
from pilc.errors import PilcValueError
from pilc.lti.models import reference_gain

__all__ = ["WEIGHTS", "normalisation"]

WEIGHTS = ("absolute", "normalised")
"""``weights=`` choices of the laws."""


def normalisation(weights, model, reference):
    """The gain ``g`` that normalised weights are divided by (1 for absolute weights).

    Parameters
    ----------
    weights : {"absolute", "normalised"}
    model : DiscreteModel
        The model the law's learning acts on.
    reference : array_like or None
        One trial of the reference (required when normalised).

    Returns
    -------
    float
    """
    weights = as_choice(weights, "weights", WEIGHTS)
    if weights == "absolute":
        return 1.0
    if reference is None:
        raise PilcValueError("weights='normalised' needs reference= (one trial of it) to find the model's gain")
    gain = reference_gain(model, reference)
    if not gain > 0.0:
        raise PilcValueError("the model has no gain at the reference's frequencies: weights cannot be normalised")
    if not 1e-150 < gain < 1e150:
        raise PilcValueError(
            f"the model's gain at the reference's frequencies is {gain:.3g}: normalised weights (1/gain^2) would "
            "leave float64's range; express the outputs (C) in other units"
        )
    return gain
