"""ILC laws behind one step protocol (:class:`~pilc.laws.base.ILCLaw`)."""

from pilc.laws.base import ILCLaw, LinearILCLaw
from pilc.laws.description import LTIController, TrialPlan, TrialRecord, Watchdog
from pilc.laws.feedforward import TrialInputILC
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.phase_lead import DTypeILC, PhaseLeadILC
from pilc.laws.predictive import PredictiveILC
from pilc.laws.qfilter import QFilterILC
from pilc.laws.serial import SerialPredictiveILC
from pilc.laws.warm_start import PredictiveWarmStartILC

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
