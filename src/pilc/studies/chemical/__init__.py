"""The chemical-process simulation study of Sec. 5.

Plant ``G_p(s) = 0.8 / ((5s+1)(3s+1))``, design model
``G_m(s) = 1.2 / ((6s+1)(3s+1))``, both sampled with a zero-order hold at
``dt = 0.25`` s. Predictive ILC with ``a = 0.35``, ``N = 10``, ``Q = C^T C``,
``R = 1`` and pole radius ``lambda = 0.4``, designed with ``D = (1 - z^-1)^2``
and, for comparison, ``D = 1 - z^-1``.

The paper shows the reference and disturbance only as Figure 1; pilc's
readings of them are :mod:`pilc.studies.chemical.figure1` (compared in
``docs/reproduction.md``):

* reference: piecewise linear through the knots :data:`REFERENCE_KNOTS`
  (ramps and constants), 100 s long, scaled by the reading;
* disturbance: a square wave through a first-order low-pass with white
  noise of variance 0.005. The default reading, ``"output-fitted"``
  (:data:`DEFAULT_READING`), adds it to the plant output with the noise
  passed through the filter, acting before trial 1 and between trials; its
  amplitude, filter time constant and the reference's scale are fitted to
  the paper's six seed-0 E values (a reconstruction). ``"output"`` is the
  same reading unfitted, ``"input"`` pilc's first reading (on the input,
  noise after the filter, the same disturbance on every trial).

Unstated in Sec. 5 and taken from Table 1 (docs/notes.md, note 14): ``alpha = 1.1``
and ``Np = 100`` (``K_mpc`` is then within 2e-5 of the Riccati gain).
"""

from dataclasses import dataclass

import control
import numpy as np

from pilc.design.internal_model import InternalModel
from pilc.errors import PilcValueError
from pilc.harness import registry
from pilc.harness.experiment import Experiment, run_experiment
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.phase_lead import PhaseLeadILC
from pilc.laws.predictive import PredictiveILC
from pilc.laws.qfilter import QFilterILC
from pilc.laws.serial import SerialPredictiveILC
from pilc.laws.warm_start import PredictiveWarmStartILC
from pilc.lti.models import DiscreteModel, zoh
from pilc.studies.chemical.figure1 import (
    DEFAULT_READING,
    DT,
    DURATION,
    FILTER_TIME_CONSTANT,
    NOISE_VARIANCE,
    READINGS,
    REFERENCE_KNOTS,
    SQUARE_AMPLITUDE,
    SQUARE_PERIOD,
    DisturbanceReading,
    as_reading,
)

__all__ = [
    "DT",
    "REFERENCE_KNOTS",
    "READINGS",
    "DEFAULT_READING",
    "DisturbanceReading",
    "ChemicalStudy",
    "plant_transfer_function",
    "model_transfer_function",
    "reference",
    "disturbance",
    "build",
    "design",
    "run",
    "DESIGNS",
    "experiment",
    "comparison_laws",
    "beyond_laws",
]

DESIGN_PARAMETERS = dict(a=0.35, N=10, Np=100, R=1.0, pole_radius=0.4, alpha=1.1)
"""Sec. 5 parameters, with alpha and Np from Table 1."""

DESIGNS = (("double_integrator", 2), ("single_integrator", 1))
"""(label, integrators) of the two designs compared in Sec. 5 / Figure 6."""


def plant_transfer_function():
    """``G_p(s) = 0.8 / ((5s + 1)(3s + 1))``."""
    return control.tf([0.8], np.polymul([5.0, 1.0], [3.0, 1.0]))


def model_transfer_function():
    """``G_m(s) = 1.2 / ((6s + 1)(3s + 1))``."""
    return control.tf([1.2], np.polymul([6.0, 1.0], [3.0, 1.0]))


def reference(dt=DT, duration=DURATION, disturbance=DEFAULT_READING):
    """Ramp-and-constant reference of a reading, shape ``(n_samples, 1)``.

    Parameters
    ----------
    dt, duration : float
        Seconds.
    disturbance : str or DisturbanceReading
        The reading (its ``reference_scale`` scales :data:`REFERENCE_KNOTS`).
    """
    return as_reading(disturbance).reference(dt, duration)


def disturbance(seed=0, dt=DT, duration=DURATION, reading=DEFAULT_READING):
    """The disturbance of trial 1 under a reading, shape ``(n_samples, 1)``.

    Parameters
    ----------
    seed : int
        Seed of the white noise (the paper reports seeds 0 and 6).
    dt, duration : float
        Seconds.
    reading : str or DisturbanceReading
        A name of :data:`READINGS` or a reading.
    """
    return as_reading(reading).trial_disturbance(seed, dt, duration)


@dataclass(frozen=True)
class ChemicalStudy:
    """Plant, design model, reference and disturbance of Sec. 5 under one reading.

    Attributes
    ----------
    plant, model : DiscreteModel
        ``G_p`` and ``G_m`` sampled at :data:`DT`.
    reference : ndarray, shape (400, 1)
    disturbance : ndarray, shape (400, 1)
        The disturbance of trial 1 (on ``reading.side``).
    seed : int
    reading : DisturbanceReading
    dt : float
    """

    plant: DiscreteModel
    model: DiscreteModel
    reference: np.ndarray
    disturbance: np.ndarray
    seed: int
    reading: DisturbanceReading = READINGS[DEFAULT_READING]
    dt: float = DT

    def simulation_inputs(self, n_trials):
        """The disturbance keyword of :func:`pilc.simulate_trials` for ``n_trials`` trials.

        Parameters
        ----------
        n_trials : int
        """
        return self.reading.simulation_inputs(self.seed, n_trials)


def build(seed=0, disturbance=DEFAULT_READING):
    """Assemble the study with the disturbance noise drawn from ``seed``.

    Parameters
    ----------
    seed : int
        Seed of the disturbance's white noise.
    disturbance : str or DisturbanceReading
        The reading of Figure 1 (:data:`READINGS`).
    """
    reading = as_reading(disturbance)
    return ChemicalStudy(
        plant=zoh(plant_transfer_function(), DT),
        model=zoh(model_transfer_function(), DT),
        reference=reading.reference(),
        disturbance=reading.trial_disturbance(seed),
        seed=seed,
        reading=reading,
    )


def design(study, integrators, **overrides):
    """Predictive ILC of Sec. 5 with ``D = (1 - z^-1)^integrators``.

    Parameters
    ----------
    study : ChemicalStudy or Experiment
        Anything with the design ``model``.
    integrators : int
        1 or 2 in the paper.
    **overrides
        Replace entries of :data:`DESIGN_PARAMETERS` or add ``observer`` /
        ``previous_trial``.
    """
    parameters = {**DESIGN_PARAMETERS, **overrides}
    return PredictiveILC(study.model, InternalModel(integrators=integrators), **parameters)


def experiment(laws="paper", n_trials=6, seeds=(0,), disturbance=DEFAULT_READING, **overrides):
    """The study as a :class:`pilc.Experiment`: the disturbance's noise is drawn from each seed.

    Parameters
    ----------
    laws : {"paper", "compare"}
        The paper's two designs (:data:`DESIGNS`), or every law of the
        comparison (:func:`comparison_laws`).
    n_trials : int
    seeds : sequence of int
        Seeds of the disturbance noise (the paper reports 0 and 6).
    disturbance : str or DisturbanceReading
        The reading of Figure 1 (:data:`READINGS`).
    **overrides
        Passed to :func:`design` for the paper's designs (e.g. ``previous_trial``).
    """
    reading = as_reading(disturbance)
    study = build(0, reading)
    if laws == "paper":
        named = {label: (lambda ex, i=integrators: design(ex, i, **overrides)) for label, integrators in DESIGNS}
    elif laws == "compare":
        named = {label: (lambda ex, label=label: comparison_laws_for(ex)[label]) for label in COMPARISON_LABELS}
    else:
        raise PilcValueError(f"laws must be 'paper' or 'compare', got {laws!r}")

    def trial_disturbances(seed, n_trials):
        return reading.disturbance(seed, n_trials)

    side = {f"{reading.side}_disturbance": trial_disturbances}
    settings = {"study": "chemical", "disturbance": reading.name, "side": reading.side,
                "fitted": list(reading.fitted),
                **{k: v for k, v in overrides.items() if isinstance(v, (str, int, float))}}
    return Experiment(
        "chemical", study.model, study.plant, study.reference, named, n_trials=n_trials, seeds=tuple(seeds),
        description=f"Sec. 5: chemical process, disturbance reading {reading.name!r} ({reading.side} side)",
        settings=settings, **side,
    )


def run(n_trials=6, seed=0, disturbance=DEFAULT_READING, **overrides):
    """Run both designs of Sec. 5; returns ``{label: TrialResult}``.

    Parameters
    ----------
    n_trials : int
    seed : int
        Seed of the disturbance noise.
    disturbance : str or DisturbanceReading
        The reading of Figure 1 (:data:`READINGS`).
    **overrides
        Passed to :func:`design`.
    """
    result = run_experiment(experiment("paper", n_trials, (seed,), disturbance, **overrides))
    return {label: runs[0] for label, runs in result.runs.items()}


CLASSIC_TUNING = dict(
    norm_optimal_R1=dict(Q=1.0, R=1.0),
    norm_optimal_R001=dict(Q=1.0, R=0.01),
    phase_lead=dict(gain=1.0, lead=7),
    q_filter=dict(gain=1.0, lead=7, cutoff=0.5, order=2),
)
"""Tuning of the classic laws for ``pilc compare chemical`` on this study (first input zeros).

Norm-optimal: error weight Q = 1 (the paper's ``Q = C^T C`` on the state) with
the paper's ``R = 1``, and with ``R = 0.01``. Phase-lead: gain 1.0 (so ``1 - L G_m = -0.2`` at DC, as G_m(1) = 1.2);
lead 7 samples gives the smallest peak of ``|1 - L G_m|`` over leads 0-20
(0.5% above 1: no pure lead satisfies the frequency condition on this slow
plant). Q-filter: the same L with a 2nd-order Butterworth Q whose cutoff is the
highest of 0.1, 0.2, 0.3, 0.5, 0.7 (fractions of Nyquist) that meets
``|Q (1 - L G_m)| < 1``: 0.5. All are designed on the model G_m, not the
plant; ``tests/test_compare.py`` checks these statements.
"""


COMPARISON_LABELS = (
    "predictive_double_integrator", "predictive_single_integrator", "norm_optimal_R1", "norm_optimal_R001",
    "phase_lead", "q_filter", "predictive_warm_start", "predictive_serial", "robust",
)
"""Labels of :func:`comparison_laws`, in order."""


def comparison_laws(seed=0):
    """Every law of the comparison, freshly built: ``{label: law}``."""
    return comparison_laws_for(build(seed))


def comparison_laws_for(study):
    """Every law of the comparison on ``study`` (anything with the design ``model``): ``{label: law}``."""
    laws = {f"predictive_{label}": design(study, integrators) for label, integrators in DESIGNS}
    for label in ("norm_optimal_R1", "norm_optimal_R001"):
        laws[label] = NormOptimalILC(study.model, **CLASSIC_TUNING[label])
    laws["phase_lead"] = PhaseLeadILC(**CLASSIC_TUNING["phase_lead"])
    laws["q_filter"] = QFilterILC(**CLASSIC_TUNING["q_filter"])
    laws.update(beyond_laws(study))
    from pilc.studies.chemical.robust import robust_law

    laws["robust"] = robust_law(study)
    return laws


BEYOND_TUNING = dict(Q=1.0, R=0.01)
"""Learning weights of the laws beyond the paper: those of the better norm-optimal baseline."""


def beyond_laws(study):
    """The laws of docs/beyond_the_paper.md on this study (double-integrator feedback).

    ``predictive_warm_start``: :class:`pilc.PredictiveWarmStartILC` (no
    smoothing: the study has no measurement noise); ``predictive_serial``:
    :class:`pilc.SerialPredictiveILC` with the learned signal added to the
    reference.
    """
    return {
        "predictive_warm_start": PredictiveWarmStartILC(design(study, 2), **BEYOND_TUNING),
        "predictive_serial": SerialPredictiveILC(design(study, 2), **BEYOND_TUNING),
    }


def _case(seed):
    """``pilc serve-plant chemical``: the paper's experiment for ``seed`` and its main law, Sec. 5's D = (1 - z^-1)^2."""
    return experiment("paper", seeds=(seed,)), "double_integrator"


def _stored_robust_design():
    from pilc.studies.chemical.robust import stored_design

    return stored_design()


registry.cases.register("chemical", _case)
registry.robust_designs.register("chemical", _stored_robust_design)
