"""Design mathematics of predictive ILC: D(z), augmentation, Laguerre, gains, observer."""

from pilc.design.gains import PredictiveGains, lqr_equivalent_gain, predictive_gains
from pilc.design.internal_model import AugmentedModel, InternalModel, augment
from pilc.design.laguerre import LaguerreBasis, StackedLaguerre
from pilc.design.observer import (
    DEFAULT_OBSERVER,
    KalmanObserver,
    ObserverDesign,
    PolePlacementObserver,
    PoleRadiusObserver,
)

__all__ = [
    "AugmentedModel",
    "InternalModel",
    "augment",
    "LaguerreBasis",
    "StackedLaguerre",
    "PredictiveGains",
    "lqr_equivalent_gain",
    "predictive_gains",
    "ObserverDesign",
    "KalmanObserver",
    "PoleRadiusObserver",
    "PolePlacementObserver",
    "DEFAULT_OBSERVER",
]
