"""pilc: predictive iterative learning control.

An implementation of "Predictive Iterative Learning Control with Experimental
Validation": an internal model D(z) of the reference embedded in an augmented
state-space model, Laguerre parameterisation of the filtered control, a
receding-horizon ILC law with a prescribed closed-loop pole radius, a
reduced-order observer, and the paper's case studies.

The top level holds what a first script needs (``__all__``); everything else
lives in its module: exceptions other than :class:`PilcError` in
:mod:`pilc.errors`, the step protocol and law base classes in :mod:`pilc.laws`,
the design pieces (augmented model, Laguerre basis, observers) in
:mod:`pilc.design`. Names are imported on first use (PEP 562), so
``import pilc`` is quick and loads neither matplotlib, the case studies nor
the command line.
"""

import importlib
import importlib.util

from pilc._version import __version__
from pilc.harness.registry import add_provider as _add_provider

# The composition root: the studies register their cases, signal kinds and stored designs when a
# lookup first needs them (pilc.harness.registry); nothing below this package's root imports them.
_add_provider("pilc.studies")

# name -> the module that defines it, or for a submodule of pilc, the submodule itself.
_NAMES = {
    # laws
    "PredictiveILC": "pilc.laws",
    "NormOptimalILC": "pilc.laws",
    "PhaseLeadILC": "pilc.laws",
    "QFilterILC": "pilc.laws",
    "DTypeILC": "pilc.laws",
    "SerialPredictiveILC": "pilc.laws",
    "PredictiveWarmStartILC": "pilc.laws",
    # models and plants
    "InternalModel": "pilc.design.internal_model",
    "DiscreteModel": "pilc.lti.models",
    "zoh": "pilc.lti.models",
    "LinearPlant": "pilc.lti.plants",
    "PerturbedPlant": "pilc.lti.plants",
    # simulation and results
    "simulate_trials": "pilc.engine.simulate",
    "simulate_seeds": "pilc.engine.simulate",
    "TrialResult": "pilc.results.trial_result",
    "load": "pilc.results.io",
    # experiments
    "Experiment": "pilc.harness.experiment",
    "LawSpec": "pilc.harness.experiment",
    "ExperimentResult": "pilc.harness.experiment",
    "run_experiment": "pilc.harness.experiment",
    "load_experiment": "pilc.harness.files",
    # input constraints
    "InputConstraints": "pilc.lti.limits",
    "constrain": "pilc.constrained",
    "physical_limit": "pilc.constrained.physical_limit",
    # sweeps
    "sweep": "pilc.sweeps.run",
    "open_sweep": "pilc.sweeps.store",
    # robust design
    "RobustPredictiveILC": "pilc.robust.law",
    "Uncertainty": "pilc.robust.uncertainty",
    "tune": "pilc.robust.tune",
    # errors
    "PilcError": "pilc.errors",
    # submodules
    "analysis": "pilc.analysis",
    "design": "pilc.design",
    "errors": "pilc.errors",
    "laws": "pilc.laws",
    "machine": "pilc.machine",
    "robust": "pilc.robust",
    "studies": "pilc.studies",
}

__all__ = list(_NAMES)


def __getattr__(name):
    module_name = _NAMES.get(name)
    if module_name is None:
        # Any other subpackage (``pilc.lti``, ``pilc.sweeps``...) is imported on first use too.
        if name.startswith("__") or importlib.util.find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module 'pilc' has no attribute {name!r}")
        module_name = f"{__name__}.{name}"
    module = importlib.import_module(module_name)
    # A submodule is itself the value (``pilc.analysis``); otherwise the name is defined in its module
    # (``pilc.physical_limit`` is the function of the module ``pilc.constrained.physical_limit``).
    value = module if module_name == f"{__name__}.{name}" else getattr(module, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_NAMES))
