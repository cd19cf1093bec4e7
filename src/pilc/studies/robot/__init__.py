"""The two-input two-output robot study of Sec. 6, in simulation.

We have no robot, so the study is the most faithful simulation the paper's
data allow (``docs/reproduction.md``, robot section):

* **Model.** The 2x2 transfer-function matrix (39) realised entry by entry,
  stacked (44 states), balanced and zero-order-hold sampled at
  ``dt = 0.05`` s (:func:`pilc.lti.realisation.from_transfer_matrix`). The design
  model is its balanced truncation to :data:`MODEL_ORDER` = 18 states with the
  DC gain kept: the smallest order whose rigorous error bound is below 1%
  (step-response error 8e-4 against the full model).
* **Plant.** The full 44-state model with what a real arm adds
  (:class:`pilc.lti.plants.PerturbedPlant`): per-joint gain errors
  :data:`GAIN_ERROR` (+5%, -5%), an extra input delay :data:`DELAY` (0
  samples), output quantisation :data:`QUANTISATION` (none), and white
  joint-angle measurement noise of standard deviation :data:`NOISE_STD`
  (1e-3 rad). All are parameters of :func:`build`.
* **Reference.** :func:`pilc.studies.robot.arm.paper_pick_and_place` (straight
  lines pick -> via1 -> via2 -> place and back, minimum-acceleration profiles,
  221 samples), as joint angles relative to the pick pose, where every trial
  starts at rest (the plant's zero state).
* **Internal model.** D(z) with an integrator, the fundamental of the
  trial's period ``T = 220`` samples (the reference's first and last samples
  coincide) and :data:`HARMONICS` = 2 harmonics (eq. 1): the l with the
  lowest E_1 among l = 0..3 (l = 4 has no stabilising Riccati solution for
  lambda = 0.7); see :func:`harmonics_table`.
* **Observer.** The paper's "observer gain of 100" is read as a steady-state
  Kalman predictor with process to measurement noise ratio 100
  (:data:`OBSERVER`).

The runs are Table 1 and its variations, norm-optimal ILC with
``Q = C^T C`` and ``100 C^T C`` (``R = I``, first input ``u_1 = r``: the joints
have inner position loops with DC gain I), and phase-lead ILC with lead 3
over a sweep of gains (:data:`PHASE_LEAD_GAINS`), the two laws beyond the
paper and the robust predictive ILC of :mod:`pilc.studies.robot.robust`.
"""

import warnings
from dataclasses import dataclass

import numpy as np

from pilc.analysis import convergence_report, trial_operator
from pilc.design.internal_model import InternalModel
from pilc.design.observer import KalmanObserver
from pilc.errors import PoleRadiusWarning
from pilc.harness import registry
from pilc.harness.experiment import Experiment, run_experiment
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.laws.phase_lead import PhaseLeadILC
from pilc.laws.predictive import PredictiveILC
from pilc.laws.serial import SerialPredictiveILC
from pilc.laws.warm_start import PredictiveWarmStartILC
from pilc.lti.plants import PerturbedPlant
from pilc.lti.realisation import from_transfer_matrix
from pilc.studies.robot.arm import paper_pick_and_place, pick_and_place_reference
from pilc.studies.robot.data import robot_transfer_matrix

__all__ = [
    "DT",
    "MODEL_ORDER",
    "GAIN_ERROR",
    "DELAY",
    "QUANTISATION",
    "NOISE_STD",
    "HARMONICS",
    "TABLE1",
    "OBSERVER",
    "PREDICTIVE_RUNS",
    "NORM_OPTIMAL_RUNS",
    "PHASE_LEAD_LEAD",
    "PHASE_LEAD_GAINS",
    "RobotStudy",
    "build",
    "internal_model",
    "design",
    "run",
    "RobotRun",
    "experiment",
    "paper_laws",
    "phase_lead_sweep",
    "harmonics_table",
    "pole_radius_table",
    "mismatch_grid",
    "beyond_laws",
]

DT = 0.05
"""Sampling interval (s): the 20 Hz control loop of Sec. 6."""

MODEL_ORDER = 18
"""Order of the design model (balanced truncation of the 44-state realisation)."""

GAIN_ERROR = (0.05, -0.05)
"""Default relative gain error of joint 1 and joint 2 in the plant."""

DELAY = 0
"""Default extra input delay of the plant (samples)."""

QUANTISATION = 0.0
"""Default encoder resolution of the plant output (rad; 0 = none)."""

NOISE_STD = 1e-3
"""Default standard deviation of the joint-angle measurement noise (rad)."""

HARMONICS = 2
"""Harmonics l of the trial-period fundamental embedded in D(z)."""

TABLE1 = dict(a=0.6, N=8, Np=100, R=1.0, pole_radius=0.7, alpha=1.1)
"""Table 1 of the paper (Q = C^T C is the default of PredictiveILC)."""

OBSERVER = KalmanObserver(process_noise=100.0, measurement_noise=1.0)
"""Reduced-order observer (25): Kalman predictor with W / V = 100 (our reading of "gain of 100")."""

PREDICTIVE_RUNS = {
    "predictive": {},
    "predictive_N6": {"N": 6},
    "predictive_R10": {"R": 10.0},
    "predictive_Np400": {"Np": 400},
}
"""Table 1 and the three variations of Figures 11-16."""

NORM_OPTIMAL_RUNS = {"norm_optimal_Q1": 1.0, "norm_optimal_Q100": 100.0}
"""Error weight Q (the paper's Q = C^T C on the state is Q = I on the output), R = I."""

PHASE_LEAD_LEAD = 3
"""The phase lead that gave the paper's best results (Figure 25)."""

PHASE_LEAD_GAINS = (0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0, 1.2, 1.5, 2.0)
"""Gains of the phase-lead sweep (the same gain on both joints)."""

BEYOND_TUNING = dict(Q=100.0, R=1.0)
"""Learning weights of the laws beyond the paper: those of the better norm-optimal baseline."""

WARM_START = dict(fallback="reference", error_limit=0.2, cutoff=0.1)
"""Warm-start options: fall back to u = r if ``|e|`` passes 0.2 rad on trial 1 (five times the largest
error of a normal first trial); smooth the trial-1 input at 0.1 of Nyquist (measurement noise)."""


@dataclass(frozen=True)
class RobotStudy:
    """The robot study's model, plant, reference and noise.

    Attributes
    ----------
    realisation : pilc.lti.realisation.Realisation
        The realised and reduced model (39); ``.model`` is the design model,
        ``.full`` the 44-state model.
    plant : PerturbedPlant
        The simulated arm.
    reference : ndarray, shape (221, 2)
        Joint-angle reference relative to the pick pose (rad).
    task : pilc.studies.robot.arm.PickAndPlace
        Geometry and timing of the reference.
    noise_std : float
        Measurement noise standard deviation (rad).
    """

    realisation: object
    plant: PerturbedPlant
    reference: np.ndarray
    task: object
    noise_std: float

    @property
    def model(self):
        """The design model (reduced, discrete)."""
        return self.realisation.model

    @property
    def period(self):
        """Period of the repeating reference in samples (trial length minus the repeated end sample)."""
        return self.reference.shape[0] - 1

    @property
    def noise_floor(self):
        """E a perfect tracker shows with this measurement noise: ``T m_y sigma^2`` (docs/notes.md, note 25)."""
        return self.reference.size * self.noise_std**2


def build(gain_error=GAIN_ERROR, delay=DELAY, noise_std=NOISE_STD, quantisation=QUANTISATION, model_order=MODEL_ORDER):
    """Assemble the robot study with the given mismatch parameters.

    Parameters
    ----------
    gain_error : float or (float, float)
        Relative gain error per joint.
    delay : int
        Extra input delay in samples.
    noise_std : float
        Measurement noise standard deviation (rad).
    quantisation : float
        Output resolution (rad), 0 for none.
    model_order : int
        Order of the reduced design model.

    Returns
    -------
    RobotStudy
    """
    num, den = robot_transfer_matrix()
    realisation = from_transfer_matrix(num, den, DT, order=model_order)
    plant = PerturbedPlant(realisation.full, gain_error=gain_error, delay=delay, quantisation=quantisation)
    task = paper_pick_and_place()
    reference = np.asarray(task.joint_angles - task.joint_angles[0])
    return RobotStudy(realisation, plant, reference, task, float(noise_std))


def internal_model(study, harmonics=HARMONICS):
    """D(z): an integrator and ``harmonics`` harmonics of ``2 pi / period`` (none for 0)."""
    if harmonics == 0:
        return InternalModel.constant()
    return InternalModel.periodic(study.period, harmonics)


def design(study, harmonics=HARMONICS, observer=OBSERVER, **overrides):
    """Predictive ILC with Table 1's parameters, updated by ``overrides``."""
    parameters = {**TABLE1, **overrides}
    return PredictiveILC(study.model, internal_model(study, harmonics), observer=observer, **parameters)


@dataclass(frozen=True)
class RobotRun:
    """One named experiment: its result and, for predictive designs, the achieved pole radius.

    Attributes
    ----------
    label : str
    result : TrialResult or None
        ``None`` when the closed loop diverged (see ``diverged``).
    pole_radius : float or None
    parameters : dict
    diverged : str or None
        The :class:`~pilc.errors.DivergenceError` message of a run that blew up.
    """

    label: str
    result: object
    pole_radius: object
    parameters: dict
    diverged: object = None

    @property
    def E(self):
        """E_k of the run, or ``None`` if it diverged."""
        return None if self.result is None else self.result.E


def _quiet_design(study, harmonics=HARMONICS, **overrides):
    with warnings.catch_warnings():
        # Table 1 misses lambda = 0.7 with harmonics embedded; the radius is reported instead.
        warnings.simplefilter("ignore", PoleRadiusWarning)
        return design(study, harmonics, **overrides)


def _phase_lead(gain, lead=PHASE_LEAD_LEAD):
    return lambda experiment: PhaseLeadILC([gain, gain], lead=lead, first_input="reference")


def paper_laws(study, harmonics=HARMONICS, phase_lead_gain=0.5):
    """The runs of Sec. 6 as experiment laws: ``{label: factory}`` in :func:`run`'s order.

    Parameters
    ----------
    study : RobotStudy
    harmonics : int
        Harmonics in D(z).
    phase_lead_gain : float
        Gain of the ``phase_lead_best`` run.
    """
    laws = {label: (lambda ex, o=overrides: _quiet_design(study, harmonics, **o))
            for label, overrides in PREDICTIVE_RUNS.items()}
    for label, weight in NORM_OPTIMAL_RUNS.items():
        laws[label] = lambda ex, w=weight: NormOptimalILC(study.model, Q=w, R=1.0, first_input="reference")
    laws["phase_lead_best"] = _phase_lead(phase_lead_gain)
    for label in ("predictive_warm_start", "predictive_serial"):
        laws[label] = lambda ex, label=label: beyond_laws(study, harmonics)[label]
    laws["robust"] = lambda ex: _robust_law(study)
    return laws


def _robust_law(study):
    from pilc.studies.robot.robust import robust_law

    return robust_law(study)


def experiment(study=None, laws=None, n_trials=5, seeds=(0,), harmonics=HARMONICS, phase_lead_gain=0.5):
    """The robot study as a :class:`pilc.Experiment`.

    Parameters
    ----------
    study : RobotStudy, optional
        Default :func:`build` (the default mismatch).
    laws : dict, optional
        ``label -> factory`` (default :func:`paper_laws`).
    n_trials : int
    seeds : sequence of int
        Seeds of the measurement noise.
    harmonics : int
        Harmonics in D(z) of the predictive designs.
    phase_lead_gain : float
        Gain of the ``phase_lead_best`` run.
    """
    study = build() if study is None else study
    laws = paper_laws(study, harmonics, phase_lead_gain) if laws is None else laws
    plant = study.plant
    settings = {
        "study": "robot", "gain_error": plant.gain_error.tolist(), "delay": plant.delay,
        "quantisation": plant.quantisation, "noise_std": study.noise_std, "harmonics": harmonics,
    }
    return Experiment("robot", study.model, plant, study.reference, laws, n_trials=n_trials, seeds=tuple(seeds),
                      noise_std=study.noise_std, description="Sec. 6: two-joint robot, simulated",
                      settings=settings)


def _robot_run(label, result, pole_radius, parameters):
    if result.diverged is not None:
        return RobotRun(label, None, pole_radius, parameters, diverged=result.diverged)
    return RobotRun(label, result, pole_radius, parameters)


def phase_lead_sweep(study, n_trials=5, seed=0, gains=PHASE_LEAD_GAINS, lead=PHASE_LEAD_LEAD):
    """Phase-lead ILC (40) with ``u_1 = r`` for each gain.

    Returns a list of dicts with ``gain``, ``E`` (``None`` if the run
    diverged), ``diverged`` and the spectral radius of the lifted
    trial-to-trial operator on the plant (when the plant is linear).
    """
    laws = {f"phase_lead_{gain:g}": _phase_lead(gain, lead) for gain in gains}
    result = run_experiment(experiment(study, laws, n_trials, (seed,)))
    linear = study.plant.as_linear() if study.plant.quantisation == 0 else None
    rows = []
    for gain, label in zip(gains, laws):
        run = result.runs[label][0]
        radius = None
        if linear is not None:
            law = PhaseLeadILC([gain, gain], lead=lead, first_input="reference")
            radius = convergence_report(trial_operator(law, linear, study.reference.shape[0])).spectral_radius
        E = None if run.diverged else [float(e) for e in run.E]
        rows.append({"gain": float(gain), "E": E, "diverged": run.diverged is not None, "spectral_radius": radius})
    return rows


def run(n_trials=5, seed=0, study=None, harmonics=HARMONICS):
    """All experiments of Sec. 6 on one plant and one noise seed.

    Returns
    -------
    runs : list of RobotRun
        In the order ``predictive``, ``predictive_N6``, ``predictive_R10``,
        ``predictive_Np400``, ``norm_optimal_Q1``, ``norm_optimal_Q100``,
        ``phase_lead_best`` (the gain of the sweep with the lowest E), then the
        laws beyond the paper ``predictive_warm_start`` and
        ``predictive_serial`` (their ``pole_radius`` is that of the trial-1 feedback)
        and ``robust`` (:mod:`pilc.studies.robot.robust`, one stored design
        for every mismatch; its ``pole_radius`` is that of the learning-trial feedback).
    sweep : list of dict
        The phase-lead sweep (:func:`phase_lead_sweep`).
    """
    study = build() if study is None else study
    sweep = phase_lead_sweep(study, n_trials, seed)
    finished = [row for row in sweep if row["E"] is not None]
    best_gain = min(finished, key=lambda row: min(row["E"]))["gain"] if finished else min(PHASE_LEAD_GAINS)
    result = run_experiment(experiment(study, None, n_trials, (seed,), harmonics, best_gain))
    runs = []
    for label in result.labels:
        trial_result = result.runs[label][0]
        law = trial_result.metadata["law"]
        feedback = law.get("feedback", law)
        radius = feedback.get("achieved_pole_radius")
        if label in PREDICTIVE_RUNS:
            parameters = {**TABLE1, **PREDICTIVE_RUNS[label]}
        elif label in NORM_OPTIMAL_RUNS:
            parameters = {"Q": NORM_OPTIMAL_RUNS[label], "R": 1.0}
        elif label == "phase_lead_best":
            parameters = {"gain": best_gain, "lead": PHASE_LEAD_LEAD}
        else:
            parameters = {}
        runs.append(_robot_run(label, trial_result, radius, parameters))
    return runs, sweep


def beyond_laws(study, harmonics=HARMONICS):
    """The laws of docs/beyond_the_paper.md, with Table 1's feedback.

    ``predictive_warm_start``: :class:`pilc.PredictiveWarmStartILC` with
    :data:`BEYOND_TUNING` and :data:`WARM_START`; ``predictive_serial``:
    :class:`pilc.SerialPredictiveILC` with :data:`BEYOND_TUNING`.
    """
    feedback = _quiet_design(study, harmonics)
    return {
        "predictive_warm_start": PredictiveWarmStartILC(feedback, **BEYOND_TUNING, **WARM_START),
        "predictive_serial": SerialPredictiveILC(feedback, **BEYOND_TUNING),
    }


def harmonics_table(study=None, harmonics=(0, 1, 2, 3, 4), n_trials=5, seed=0):
    """E_1, E_last and the achieved pole radius of Table 1's design for each l.

    Rows for an l whose Riccati equation (36) has no stabilising solution
    carry the error message instead.
    """
    from pilc.design.internal_model import harmonic_energy_fraction
    from pilc.errors import NotStabilisableError

    study = build() if study is None else study
    rows = []
    for l in harmonics:
        row = {"harmonics": l, "energy_fraction": harmonic_energy_fraction(study.reference[:-1], l)}
        try:
            law = _quiet_design(study, l)
        except NotStabilisableError as exc:
            row.update(error=str(exc))
            rows.append(row)
            continue
        run = run_experiment(experiment(study, {f"l={l}": law}, n_trials, (seed,))).runs[f"l={l}"][0]
        if run.diverged:
            row.update(error=run.diverged)
        else:
            row.update(E_first=float(run.E[0]), E_last=float(run.E[-1]), pole_radius=float(law.achieved_pole_radius))
        rows.append(row)
    return rows


def pole_radius_table(study=None, Ns=(8, 10, 12, 14, 16), Nps=(100, 400), harmonics=HARMONICS):
    """Achieved closed-loop pole radius of Table 1's design for each (N, Np)."""
    study = build() if study is None else study
    table = {}
    for N in Ns:
        for Np in Nps:
            table[(N, Np)] = float(_quiet_design(study, harmonics, N=N, Np=Np).achieved_pole_radius)
    return table


def mismatch_grid(gain_errors=(0.0, 0.05, 0.3), delays=(0, 1, 2), noise=(0.0, NOISE_STD), n_trials=5, seed=0,
                  **sweep_options):
    """Every law of the grid (:data:`pilc.studies.robot.grid.GRID_LAWS`) over plant mismatch, as a sweep.

    ``gain_errors`` are applied as ``(+g, -g)`` to the two joints.
    ``sweep_options`` (``store``, ``resume``, ``executor``, ``progress``) go
    to :func:`pilc.sweep` (:func:`pilc.studies.robot.grid.grid_sweep`).

    Returns
    -------
    list of dict
        ``gain_error``, ``delay``, ``noise`` (bool), ``noise_std`` and
        ``runs``: ``[{"label", "E": [...] or None, "diverged": None or str}]``.
    """
    from pilc.studies.robot.grid import grid_rows, grid_sweep

    return grid_rows(grid_sweep(gain_errors, delays, noise, n_trials, seed, **sweep_options))


def _case(seed):
    """``pilc serve-plant robot``: the study's experiment for ``seed`` and its main law, Table 1's design."""
    return experiment(seeds=(seed,)), "predictive"


def _stored_robust_design():
    from pilc.studies.robot.robust import stored_design

    return stored_design()


def _stored_tuned_design():
    from pilc.studies.robot.robust import stored_tuned

    return stored_tuned()


registry.cases.register("robot", _case)
registry.signal_kinds.register("pick_and_place", pick_and_place_reference)
registry.robust_designs.register("robot", _stored_robust_design)
registry.robust_designs.register("robot-tuned", _stored_tuned_design)
