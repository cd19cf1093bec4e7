"""pilc: predictive iterative learning control.

An implementation of "Predictive Iterative Learning Control with Experimental
Validation": an internal model D(z) of the reference embedded in an augmented
state-space model, Laguerre parameterisation of the filtered control, a
receding-horizon ILC law with a prescribed closed-loop pole radius, a
reduced-order observer, and the paper's case studies.
"""

from pilc.design import (
    AugmentedModel,
    InternalModel,
    KalmanObserver,
    LaguerreBasis,
    PolePlacementObserver,
    PoleRadiusObserver,
    augment,
    lqr_equivalent_gain,
)
from pilc.errors import (
    DivergenceError,
    InfeasibleError,
    PilcFileError,
    NotStabilisableError,
    PilcError,
    PilcTypeError,
    PilcUsageError,
    PilcValueError,
    PilcWarning,
    PoleRadiusWarning,
    LiftedMemoryWarning,
)
from pilc.laws import (
    DTypeILC,
    ILCLaw,
    LinearILCLaw,
    LTIController,
    TrialPlan,
    TrialRecord,
    Watchdog,
    NormOptimalILC,
    PhaseLeadILC,
    PredictiveILC,
    PredictiveWarmStartILC,
    QFilterILC,
    SerialPredictiveILC,
    TrialInputILC,
)
from pilc.constrained.bounds import ClippedILC, InputConstraints, LimitedActuator
from pilc.harness.experiment import Experiment, LawSpec, run_experiment
from pilc.harness.files import load_experiment
from pilc.results.io import load
from pilc.lti.models import DiscreteModel, as_discrete_model, zoh
from pilc.results.trial_result import TrialResult
from pilc.lti.plants import LinearPlant, PerturbedPlant, Plant
from pilc.engine.simulate import simulate_seeds, simulate_trials
from pilc.sweeps import open_sweep, sweep
from pilc.constrained.physical_limit import PhysicalLimit, physical_limit
from pilc import analysis, machine, robust, studies  # noqa: E402  (after the names they use)
from pilc.robust import RobustPredictiveILC, Uncertainty  # noqa: E402
from pilc.harness.registry import add_provider as _add_provider

# The composition root: the studies register their cases, signal kinds and stored designs when a lookup
# first needs them (pilc.harness.registry); nothing below this package's root imports them.
_add_provider("pilc.studies")

__version__ = "0.2.0"

__all__ = [
    "AugmentedModel",
    "InternalModel",
    "KalmanObserver",
    "LaguerreBasis",
    "PolePlacementObserver",
    "PoleRadiusObserver",
    "augment",
    "lqr_equivalent_gain",
    "DivergenceError",
    "InfeasibleError",
    "PilcFileError",
    "NotStabilisableError",
    "PilcError",
    "PilcTypeError",
    "PilcUsageError",
    "PilcValueError",
    "PilcWarning",
    "PoleRadiusWarning",
    "LiftedMemoryWarning",
    "ILCLaw",
    "LinearILCLaw",
    "LTIController",
    "TrialPlan",
    "TrialRecord",
    "Watchdog",
    "TrialInputILC",
    "PredictiveILC",
    "NormOptimalILC",
    "PhaseLeadILC",
    "DTypeILC",
    "QFilterILC",
    "PredictiveWarmStartILC",
    "SerialPredictiveILC",
    "DiscreteModel",
    "as_discrete_model",
    "zoh",
    "TrialResult",
    "load",
    "Experiment",
    "LawSpec",
    "run_experiment",
    "load_experiment",
    "LinearPlant",
    "PerturbedPlant",
    "Plant",
    "InputConstraints",
    "LimitedActuator",
    "ClippedILC",
    "physical_limit",
    "PhysicalLimit",
    "simulate_trials",
    "simulate_seeds",
    "sweep",
    "open_sweep",
    "analysis",
    "machine",
    "studies",
    "robust",
    "RobustPredictiveILC",
    "Uncertainty",
]
