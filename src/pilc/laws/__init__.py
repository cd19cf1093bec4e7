"""ILC laws behind one step protocol (:class:`~pilc.laws.base.ILCLaw`)."""

from .base import ILCLaw, LinearILCLaw
from .description import LTIController, TrialPlan, TrialRecord, Watchdog
from .feedforward import TrialInputILC
from .norm_optimal import NormOptimalILC
from .phase_lead import DTypeILC, PhaseLeadILC
from .predictive import PredictiveILC
from .qfilter import QFilterILC
from .serial import SerialPredictiveILC
from .warm_start import PredictiveWarmStartILC

__all__ = [
    "ILCLaw",
    "LinearILCLaw",
    "LTIController",
    "TrialPlan",
    "TrialRecord",
    "Watchdog",
    "TrialInputILC",
    "NormOptimalILC",
    "PhaseLeadILC",
    "DTypeILC",
    "PredictiveILC",
    "QFilterILC",
    "SerialPredictiveILC",
    "PredictiveWarmStartILC",
]
