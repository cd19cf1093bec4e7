"""Design mathematics of predictive ILC: D(z), augmentation, Laguerre, gains, observer."""

from .gains import PredictiveGains, lqr_equivalent_gain, predictive_gains
from .internal_model import AugmentedModel, InternalModel, augment
from .laguerre import LaguerreBasis, StackedLaguerre
from .observer import (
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
