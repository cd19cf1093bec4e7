"""Both studies under input constraints: every law saturated, clipped and constrained, against the physical limit.

For a law of a study, three versions where they exist:

* ``saturated`` - the law as it is, on an actuator that saturates
  (:class:`pilc.PerturbedPlant` ``input_limits``, or
  :class:`pilc.constrained.bounds.LimitedActuator` for a rate limit or an input disturbance
  that adds after the actuator): the law does not know, and what it
  learns (or integrates) from its own input winds up;
* ``clipped`` - the law clips its own input and learns from the clipped one,
  ``constrain(law, c, enforce="clip")``: predictive ILC with its internal
  model driven by the applied input, the trial-domain laws by
  :class:`pilc.constrained.bounds.ClippedILC`;
* ``constrained`` - the constrained law, ``constrain(law, c)``
  (:func:`pilc.constrained.constrain`, docs/constraints.md).

:func:`run` returns one :class:`ConstrainedRun` per version and
:func:`table` prints them with ``E_k`` as multiples of the physical limit
(:func:`pilc.physical_limit`, plus the noise floor on the measured output).
"""

import warnings
from dataclasses import dataclass

import numpy as np

from pilc.constrained import constrain
from pilc.constrained.bounds import LimitedActuator
from pilc.errors import PoleRadiusWarning
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.phase_lead import PhaseLeadILC
from pilc.laws.qfilter import QFilterILC
from pilc.laws.serial import SerialPredictiveILC
from pilc.laws.warm_start import PredictiveWarmStartILC
from pilc.constrained.physical_limit import physical_limit
from pilc.lti.plants import PerturbedPlant
from pilc.engine.runs import run_laws
from pilc.viz.tables import wrap

__all__ = ["ConstrainedRun", "Case", "robot_case", "chemical_case", "run", "table", "VERSIONS"]

VERSIONS = ("saturated", "clipped", "constrained")


@dataclass(frozen=True)
class Case:
    """A study under constraints: plant, reference, disturbance, noise, bounds and the laws' versions.

    Attributes
    ----------
    name : str
    plant : Plant
        The true plant (without actuator limits).
    reference : ndarray
    constraints : InputConstraints
    laws : dict
        ``label -> {version: factory}``, factories without arguments.
    noise_std : float
    input_disturbance : ndarray or None
        Added to the plant input after the actuator.
    """

    name: str
    plant: object
    reference: np.ndarray
    constraints: object
    laws: dict
    noise_std: float = 0.0
    input_disturbance: object = None


@dataclass(frozen=True)
class ConstrainedRun:
    """One version of one law.

    Attributes
    ----------
    label, version : str
    E : list of float or None
        Measured ``E_k`` per trial (``None`` if the run diverged).
    violation : float
        Largest violation of the bounds by the input the law sent (the
        actuator clipped it for a ``saturated`` law: there it measures windup).
    active : float
        Fraction of samples of the last trial with a bound active on the applied input.
    qp : dict or None
        ``qp_stats.summary()`` of a constrained law.
    diverged : str or None
    """

    label: str
    version: str
    E: object
    violation: float
    active: float
    qp: object = None
    diverged: object = None

    def as_json(self):
        """The run as JSON types."""
        return {"label": self.label, "version": self.version, "E": self.E, "violation": self.violation,
                "active": self.active, "qp": self.qp, "diverged": self.diverged}


def _saturating_plant(case):
    c = case.constraints
    if c.has_rate or case.input_disturbance is not None or not isinstance(case.plant, PerturbedPlant):
        return LimitedActuator(case.plant, c, case.input_disturbance)
    p = case.plant
    return PerturbedPlant(p.model, p.gain_error, p.delay, p.quantisation, input_limits=c)


def _plant_with_disturbance(case):
    if case.input_disturbance is None:
        return case.plant
    loose = type(case.constraints)()  # no bounds: the disturbance only
    return LimitedActuator(case.plant, loose, case.input_disturbance)


def run(case, n_trials=10, seed=0):
    """Run every law's versions on ``case``; returns ``(runs, limit)``.

    Parameters
    ----------
    case : Case
    n_trials : int
    seed : int
        Measurement-noise seed (the same for every run).

    Returns
    -------
    runs : list of ConstrainedRun
    limit : PhysicalLimit
    """
    c = case.constraints.for_inputs(case.plant.n_inputs)
    limit = physical_limit(case.plant, case.reference, c, input_disturbance=case.input_disturbance)
    runs = []
    for label, versions in case.laws.items():
        for version, factory in versions.items():
            plant = _saturating_plant(case) if version == "saturated" else _plant_with_disturbance(case)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PoleRadiusWarning)
                law = factory()
            result = run_laws(plant, {label: law}, case.reference, n_trials, [seed],
                              noise_std=case.noise_std)[0][label][0]
            applied = c.clip_signal(result.inputs[-1]) if version == "saturated" else result.inputs[-1]
            finished = np.all(np.isfinite(result.inputs), axis=(1, 2))
            violation = max((c.violation(u) for u, ok in zip(result.inputs, finished) if ok), default=float("nan"))
            stats = getattr(law, "qp_stats", None)
            E = None if result.diverged else [float(e) for e in result.E]
            active = c.active_fraction(applied) if np.all(np.isfinite(applied)) else float("nan")
            runs.append(ConstrainedRun(label, version, E, float(violation), float(active),
                                       None if stats is None or version != "constrained" else stats.summary(),
                                       result.diverged))
    return runs, limit


def table(runs, limit, floor, header=""):
    """The runs as text, ``E`` as multiples of ``E* + floor`` (at most 100 columns)."""
    reference = limit.E + floor
    lines = [wrap(header)] if header else []
    lines.append(f"physical limit E* = {limit.E:.4g} (its input at a bound on {100 * limit.active_fraction:.0f}% of "
                 f"the samples), noise floor {floor:.3g}")
    lines.append("E_k/E* columns: E_k / (E* + noise floor)")
    lines.append(f"{'law':<22}{'version':<12}{'E_1':>9}{'E_last':>9}{'E_1/E*':>9}{'E_last/E*':>10}"
                 f"{'viol':>9}{'active':>7}{'QP':>11}")
    for r in runs:
        if r.E is None:
            lines.append(f"{r.label:<22}{r.version:<12}{'diverged':>9}")
            continue
        qp = ""
        if r.qp and r.qp["per"] == "update":
            qp = f"{r.qp['median_us'] / 1e3:.1f}ms"
        elif r.qp:
            qp = f"{r.qp['median_us']:.0f}/{r.qp['p99_us']:.0f}us"
        lines.append(f"{r.label:<22}{r.version:<12}{r.E[0]:>9.3g}{r.E[-1]:>9.3g}{r.E[0] / reference:>9.3g}"
                     f"{r.E[-1] / reference:>10.3g}{r.violation:>9.1e}{r.active:>7.2f}{qp:>11}")
    lines.append("viol: largest bound violation of the input the law sent (the actuator clips a saturated law's:")
    lines.append("windup); active: fraction of samples at a bound, last trial; QP: predictive, the constrained part")
    lines.append("of a step, median/p99; norm-optimal, the median update")
    return "\n".join(lines)


def _predictive_versions(design, constraints, reference):
    return {
        "saturated": lambda: design,
        "clipped": lambda: constrain(design, constraints, enforce="clip", anti_windup="applied"),
        "constrained": lambda: constrain(design, constraints),
    }


def _trial_versions(make, constraints, model_based=True):
    versions = {"saturated": make, "clipped": lambda: constrain(make(), constraints, enforce="clip")}
    if model_based:
        versions["constrained"] = lambda: constrain(make(), constraints)
    return versions


def robot_case(study, constraints, harmonics=None):
    """The robot study (Sec. 6) under ``constraints``: Table 1, norm-optimal, phase-lead and the laws beyond."""
    from pilc.studies import robot

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PoleRadiusWarning)
        design = robot.design(study) if harmonics is None else robot.design(study, harmonics)
    c = constraints.for_inputs(2)
    both = c.has_rate and c.has_amplitude
    method = "lifted" if both else "riccati"
    laws = {"predictive": _predictive_versions(design, c, study.reference)}
    laws["predictive_preview"] = {"constrained": lambda: constrain(design, c, reference=study.reference, preview=True)}
    for label, weight in robot.NORM_OPTIMAL_RUNS.items():
        laws[label] = _trial_versions(
            lambda w=weight: NormOptimalILC(study.model, Q=w, R=1.0, first_input="reference", method=method), c)
    laws["phase_lead"] = _trial_versions(lambda: PhaseLeadILC([0.5, 0.5], lead=robot.PHASE_LEAD_LEAD,
                                                              first_input="reference"), c, model_based=False)
    laws["predictive_warm_start"] = {
        "saturated": lambda: PredictiveWarmStartILC(design, **robot.BEYOND_TUNING, **robot.WARM_START),
        "constrained": lambda: constrain(PredictiveWarmStartILC(design, **robot.BEYOND_TUNING, **robot.WARM_START,
                                                                method=method), c),
    }
    laws["predictive_serial"] = {"saturated": lambda: SerialPredictiveILC(design, **robot.BEYOND_TUNING)}
    return Case("robot", study.plant, study.reference, c, laws, study.noise_std)


def chemical_case(study, constraints):
    """The chemical study (Sec. 5) under ``constraints`` (bounds on the law's input; the disturbance adds after)."""
    from pilc.studies import chemical

    c = constraints.for_inputs(1)
    method = "lifted" if (c.has_rate and c.has_amplitude) else "riccati"
    laws = {}
    for label, integrators in chemical.DESIGNS:
        laws[label] = _predictive_versions(chemical.design(study, integrators), c, study.reference)
    for label in ("norm_optimal_R1", "norm_optimal_R001"):
        laws[label] = _trial_versions(lambda label=label: NormOptimalILC(
            study.model, **chemical.CLASSIC_TUNING[label], method=method), c)
    laws["phase_lead"] = _trial_versions(lambda: PhaseLeadILC(**chemical.CLASSIC_TUNING["phase_lead"]), c, False)
    laws["q_filter"] = _trial_versions(lambda: QFilterILC(**chemical.CLASSIC_TUNING["q_filter"]), c, False)
    design = chemical.design(study, 2)
    laws["predictive_warm_start"] = {
        "saturated": lambda: PredictiveWarmStartILC(design, **chemical.BEYOND_TUNING),
        "constrained": lambda: constrain(PredictiveWarmStartILC(design, **chemical.BEYOND_TUNING, method=method), c),
    }
    laws["predictive_serial"] = {"saturated": lambda: SerialPredictiveILC(design, **chemical.BEYOND_TUNING)}
    from pilc.lti.plants import LinearPlant

    return Case("chemical", LinearPlant(study.plant), study.reference, c, laws, 0.0, study.disturbance)
