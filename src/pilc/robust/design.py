"""Robust design of the whole law from a design model, the reference and an uncertainty set.

:func:`design_robust` chooses the free parameters of the two predictive
feedbacks of :class:`~pilc.robust.RobustPredictiveILC`
(:class:`~pilc.robust.FeedbackParameters`: ``R`` per input, ``pole_radius``,
the observer weights ``obs_input`` and ``obs_state``, the rate weight
``q_rate``; the internal model, Laguerre basis and horizon are fixed by
``base``) and then the robustness filters of its learning:

1. ``K_1`` (trial 1) minimises the worst case over the set's vertices of the
   first-trial error the design model predicts - model feedforward ``w_1``
   on the nominal loop, then the loop closed around each perturbed design
   model ``G diag(k) z^-d`` - plus the noise the loop adds to the error,
   ``sigma^2 ||T_n||_F^2``;
2. ``K_2`` (learning trials) minimises the worst-case error energy after a
   unit step disturbance on each input (the non-repeating disturbance the
   feedback is for), with its noise amplification
   ``||T_n||_F^2 / (T m_y)`` at most a third of ``noise_excess`` (when
   the set expects noise: the bound protects the noise floor);

   both subject to, on every vertex, closed-loop spectral radius
   ``<= radius_max`` (exact eigenvalues) and small gain
   ``sup_w sigma(T_o) W <= small_gain_max``. The constraints enter as
   penalties, so a design may exceed a bound by up to
   :data:`CONSTRAINT_TOLERANCE` (the robot's ``K_1`` reaches 0.9900002 for
   0.99; what it reaches is in ``log["achieved"]``); the objective is the
   logarithm of an 8-norm over the vertices (a smooth maximum). The search is scipy's differential evolution (Storn
   and Price 1997) over a box of the parameters (Sobol initial population,
   fixed seed) followed by a bounded Nelder-Mead polish;
3. the cutoff of the refined learning's filter ``Q``: the largest of
   ``cutoffs`` whose trial-to-trial contraction
   (:func:`pilc.robust.analysis.learning_conditions`) is at most
   ``contraction_max`` for every hypothesis on the grid and every plant
   within ``residual_gain`` of it;
4. the fallback's cutoff: the largest of ``fallback_cutoffs`` whose
   contraction, learning on the set's centre with gain ``beta_fallback``, is
   at most ``contraction_max`` on every vertex.

Where no candidate cutoff meets ``contraction_max`` the lowest is kept; that,
and any bound the penalised search left exceeded, the design records as
not met (``constraints["met"]``).

A design takes long (the robot: more than 25 CPU-minutes), so pilc stores
the designs of its studies as JSON (:meth:`RobustDesign.save`, package data)
with the command that regenerates them (``python -m pilc.studies.regenerate``).

References
----------
R. Storn and K. Price, "Differential evolution - a simple and efficient
heuristic for global optimization over continuous spaces", J. Global
Optimization 11, 1997.
"""

import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import scipy.optimize

from pilc._validation import as_float, as_int, as_signal
from pilc.errors import NotStabilisableError, PilcFileError, PilcTypeError, PilcValueError
from pilc.lti.models import as_discrete_model
from pilc.results.atomic import atomic_write
from pilc.robust.analysis import learning_conditions, residual_plants
from pilc.robust.feedback import FeedbackParameters
from pilc.robust.law import RobustPredictiveILC
from pilc.robust.learning import checked_learning_weights, lifted_low_pass, model_feedforward
from pilc.robust.loops import closed_loop
from pilc.robust.uncertainty import Uncertainty

__all__ = ["RobustDesign", "design_robust", "feedback_metrics", "achieved", "constraints_met", "PARAMETER_BOUNDS",
           "DEFAULT_BASE", "CONSTRAINT_TOLERANCE"]

DEFAULT_BASE = FeedbackParameters(integrators=1, harmonics=0, a=0.7, N=16, Np=200, alpha=1.1)
"""Fixed parameters of both feedbacks: ``D = 1 - z^-1`` (integrator only), Laguerre ``a = 0.7``, ``N = 16``, ``Np = 200``."""

PARAMETER_BOUNDS = {
    "log10_R": (-4.0, 4.0),
    "pole_radius": (0.5, 0.995),
    "log10_obs_input": (-10.0, 2.0),
    "log10_obs_state": (-10.0, 2.0),
    "log10_q_rate": (-6.0, 6.0),
}
"""The search box (``log10_R`` for each input)."""

CUTOFFS = (0.6, 0.5, 0.45, 0.4, 0.35, 0.3, 0.25, 0.2, 0.15, 0.1)
FALLBACK_CUTOFFS = (0.3, 0.25, 0.2, 0.15, 0.1, 0.07, 0.05)


def _bounds(n_inputs):
    names = [f"log10_R{j + 1}" for j in range(n_inputs)] + ["pole_radius", "log10_obs_input", "log10_obs_state",
                                                              "log10_q_rate"]
    low = [PARAMETER_BOUNDS["log10_R"][0]] * n_inputs + [PARAMETER_BOUNDS[n][0] for n in names[n_inputs:]]
    high = [PARAMETER_BOUNDS["log10_R"][1]] * n_inputs + [PARAMETER_BOUNDS[n][1] for n in names[n_inputs:]]
    return names, np.array(low), np.array(high)


def _unpack(x, base, n_inputs):
    _, low, high = _bounds(n_inputs)
    x = np.clip(np.asarray(x, dtype=float), low, high)
    return base.replace(R=tuple(10.0 ** x[:n_inputs]), pole_radius=float(x[n_inputs]),
                        obs_input=10.0 ** x[n_inputs + 1], obs_state=10.0 ** x[n_inputs + 2],
                        q_rate=10.0 ** x[n_inputs + 3])


def _step_energy(loop, n_samples):
    """Energy of ``y`` after a unit step input disturbance on each input, summed over the inputs."""
    T_d = loop.lifted("d", n_samples)
    m = loop.B["d"].shape[1]
    total = 0.0
    for j in range(m):
        step = np.zeros((n_samples, m))
        step[:, j] = 1.0
        y = T_d @ step.reshape(-1)
        total += float(y @ y)
    return total


def feedback_metrics(feedback, model, uncertainty, reference, vertices, rho0=1e-8, need=("E1", "h2", "sg"),
                     stop_if_unstable=True, small_gain_omega=None):
    """What the design scores for one feedback on each vertex of the set (module docstring, steps 1-2).

    Parameters
    ----------
    feedback : PredictiveILC
    model : DiscreteModel
        The design model.
    uncertainty : Uncertainty
    reference : ndarray, shape (time, m_y)
    vertices : list of (gain_error, delay)
    rho0 : float
        Regularisation of the model feedforward.
    need : tuple of str
        Any of ``"E1"`` (predicted first-trial error with the model
        feedforward), ``"h2"`` (noise amplification ``||T_n||_F^2 / (T m_y)``),
        ``"noise"`` (``||I + T_n||_F^2``, the noise-to-error energy gain),
        ``"step"`` (step-disturbance energy), ``"sg"`` (small gain).
    stop_if_unstable : bool
        Stop at the first unstable vertex.
    small_gain_omega : array_like, optional
        Frequencies of the small-gain test (default the set's).

    Returns
    -------
    dict
        ``"stable"``, ``"vertices"`` (``vertex -> {"radius", ...}``), and
        ``"failed"`` ``(vertex, radius)`` when a loop is unstable.
    """
    n_samples = reference.shape[0]
    r = reference.reshape(-1)
    controller = feedback.controller
    nominal = closed_loop(controller, model)
    out = {"vertices": {}, "stable": True}
    if nominal.radius >= 1.0:
        out.update(stable=False, failed=("nominal", nominal.radius))
        return out
    if "E1" in need:
        w1 = model_feedforward(nominal.lifted("r", n_samples), reference, rho0).reshape(-1)
    omega = uncertainty.omega if small_gain_omega is None else np.asarray(small_gain_omega, dtype=float)
    weight = uncertainty.weight_at(omega)
    for vertex in vertices:
        loop = closed_loop(controller, uncertainty.plant(model, list(vertex[0]), vertex[1]))
        metrics = {"radius": loop.radius}
        out["vertices"][vertex] = metrics
        if metrics["radius"] >= 1.0:
            out.update(stable=False, failed=(vertex, metrics["radius"]))
            if stop_if_unstable:
                return out
            continue
        if "E1" in need:
            error = r - loop.lifted("r", n_samples) @ (r + w1)
            metrics["E1"] = float(error @ error)
        if "h2" in need or "noise" in need:
            T_n = loop.lifted("n", n_samples)
            metrics["h2"] = float(np.sum(T_n**2) / (n_samples * loop.C_y.shape[0]))
            metrics["noise"] = float(np.sum((np.eye(T_n.shape[0]) + T_n) ** 2))
        if "step" in need:
            metrics["step"] = _step_energy(loop, n_samples)
        if "sg" in need:
            if np.any(weight > 0):
                response = loop.frequency_response("n", omega)
                metrics["sg"] = float(np.max(np.linalg.norm(response, ord=2, axis=(1, 2)) * weight))
            else:
                metrics["sg"] = 0.0
    return out


def _noise_energy(uncertainty, n_samples, n_outputs):
    """``sum_i sigma_i^2 T``: the noise floor of the set's noise."""
    return float(np.sum(uncertainty.noise_for(n_outputs) ** 2) * n_samples)


def _optimise(model, uncertainty, reference, role, base, constraints, search, log):
    """Steps 1 or 2 of the module docstring: DE + Nelder-Mead polish. Returns ``(parameters, cost, evaluations)``."""
    m_u = model.n_inputs
    names, low, high = _bounds(m_u)
    vertices = uncertainty.grid(m_u, 2)
    objective = "E1" if role == "first" else "step"
    need = (objective, "h2", "sg")
    omega = uncertainty.omega[:: max(1, len(uncertainty.omega) // 60)]
    noise_energy = _noise_energy(uncertainty, reference.shape[0], model.n_outputs)
    # The noise-amplification bound protects the noise floor; a set that expects no noise has none to protect.
    h2_max = constraints["noise_excess"] / 3.0 if role == "learning" and noise_energy > 0 else None

    def cost(x):
        try:
            feedback = _unpack(x, base, m_u).build(model)
        except (NotStabilisableError, np.linalg.LinAlgError, PilcValueError):
            return 1e3
        met = feedback_metrics(feedback, model, uncertainty, reference, vertices, search["rho0"], need=need,
                               small_gain_omega=omega)
        if not met["stable"]:
            return 100.0 + 100.0 * min(met["failed"][1], 10.0)
        values = list(met["vertices"].values())
        scores = np.array([v[objective] for v in values])
        if role == "first":
            # Expected first-trial error above the floor: the repeating part plus the noise the loop adds,
            # sigma^2 ||T_n||_F^2 (= sigma^2 (||I + T_n||_F^2 - T m_y): T_n is strictly lower triangular).
            scores = scores + noise_energy * np.array([v["h2"] for v in values])
        worst = float(np.sum(scores ** 8) ** (1 / 8))
        penalty = 1e3 * max(0.0, max(v["radius"] for v in values) - constraints["radius_max"])
        penalty += 1e2 * max(0.0, max(v["sg"] for v in values) - constraints["small_gain_max"])
        if h2_max is not None:
            penalty += 1e2 * max(0.0, max(v["h2"] for v in values) - h2_max)
        return math.log(max(worst, 1e-300)) + penalty

    start = time.perf_counter()
    evolution = scipy.optimize.differential_evolution(
        cost, list(zip(low, high)), seed=search["seed"], popsize=search["popsize"], maxiter=search["maxiter"],
        tol=1e-4, init="sobol", polish=False)
    polish = scipy.optimize.minimize(cost, evolution.x, method="Nelder-Mead", bounds=list(zip(low, high)),
                                     options={"maxfev": search["maxfev"], "xatol": 1e-3, "fatol": 1e-4})
    best = polish if polish.fun < evolution.fun else evolution
    log[role] = {"cost": float(best.fun), "evaluations": int(evolution.nfev + polish.nfev),
                 "seconds": time.perf_counter() - start, "x": dict(zip(names, map(float, best.x)))}
    if search["verbose"]:
        print(f"  {role} feedback: DE {evolution.fun:.4f} ({evolution.nfev} evaluations), polish {polish.fun:.4f}",
              file=sys.stderr, flush=True)
    return _unpack(best.x, base, m_u)


def read_json_object(path, name, what):
    """The JSON object in the file ``path``, or one error naming ``name`` and the file.

    Parameters
    ----------
    path : str or pathlib.Path
    name : str
        The parameter the path came in (for the messages), e.g. ``"design"``.
    what : str
        What the file should be, e.g. ``"a stored design"``.
    """
    if not isinstance(path, (str, Path)):
        raise PilcTypeError(f"{name} must be a path to {what} (.json), got {type(path).__name__}")
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise PilcFileError(f"{name} {str(path)!r} cannot be read: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PilcValueError(f"{name} {str(path)!r} is not {what} (not JSON: {exc})") from exc
    if not isinstance(data, dict):
        raise PilcValueError(f"{name} {str(path)!r} is not {what} (a JSON object is needed)")
    return data


@dataclass(frozen=True)
class RobustDesign:
    """A robust design: everything :class:`~pilc.robust.RobustPredictiveILC` needs besides the model and reference.

    Attributes
    ----------
    first, learning : FeedbackParameters
        ``K_1`` and ``K_2``.
    uncertainty : Uncertainty
        The set it was designed for.
    cutoff, cutoff_fallback : float or None
    beta_fallback, rho, rho0, residual_gain : float
    constraints : dict
        ``radius_max``, ``small_gain_max``, ``contraction_max``,
        ``noise_excess``: the bounds the design aimed for on the set's
        vertices, and ``met`` (:func:`constraints_met`): which of them it
        reached (``"first.radius"``, ..., ``"refined.contraction"``,
        ``"fallback.contraction"``); a design claims only those.
    log : dict
        How it was found (costs, evaluations, cutoffs tried, seconds, command).
    """

    first: FeedbackParameters
    learning: FeedbackParameters
    uncertainty: Uncertainty
    cutoff: object = 0.35
    cutoff_fallback: object = 0.3
    beta_fallback: float = 0.5
    rho: float = 1e-2
    rho0: float = 1e-8
    residual_gain: float = 0.05
    constraints: dict = field(default_factory=dict)
    log: dict = field(default_factory=dict)

    def feedbacks(self, model):
        """``(K_1, K_2)`` built on ``model``."""
        return self.first.build(model), self.learning.build(model)

    def law(self, model, reference, **overrides):
        """The :class:`~pilc.robust.RobustPredictiveILC` of this design on ``model`` for ``reference``.

        Parameters
        ----------
        model : DiscreteModel or model
            The design model the design was made for.
        reference : array_like
        **overrides
            Keyword arguments of the law (e.g. ``refine=False``).
        """
        model = as_discrete_model(model, name="model")
        first, learning = self.feedbacks(model)
        options = dict(cutoff=self.cutoff, cutoff_fallback=self.cutoff_fallback, beta_fallback=self.beta_fallback,
                       rho=self.rho, rho0=self.rho0, residual_gain=self.residual_gain)
        options.update(overrides)
        return RobustPredictiveILC(first, learning, reference, self.uncertainty, **options)

    def to_dict(self):
        """JSON types (:meth:`from_dict` reads it back)."""
        return {"first": self.first.to_dict(), "learning": self.learning.to_dict(),
                "uncertainty": self.uncertainty.to_dict(), "cutoff": self.cutoff,
                "cutoff_fallback": self.cutoff_fallback, "beta_fallback": self.beta_fallback, "rho": self.rho,
                "rho0": self.rho0, "residual_gain": self.residual_gain, "constraints": dict(self.constraints),
                "log": _jsonable(self.log)}

    @classmethod
    def from_dict(cls, data):
        """The design stored by :meth:`to_dict`."""
        if not isinstance(data, dict):
            raise PilcTypeError(f"a RobustDesign dict is needed, got {type(data).__name__}")
        missing = {"first", "learning", "uncertainty"} - set(data)
        if missing:
            raise PilcValueError(f"a RobustDesign dict needs {sorted(missing)}")
        return cls(FeedbackParameters.from_dict(data["first"]), FeedbackParameters.from_dict(data["learning"]),
                   Uncertainty.from_dict(data["uncertainty"]), data.get("cutoff", 0.35),
                   data.get("cutoff_fallback", 0.3), data.get("beta_fallback", 0.5), data.get("rho", 1e-2),
                   data.get("rho0", 1e-8), data.get("residual_gain", 0.05), dict(data.get("constraints", {})),
                   dict(data.get("log", {})))

    def save(self, path, extra=None):
        """Write the design as JSON (``extra``: more top-level entries, e.g. the model it was designed on)."""
        data = self.to_dict()
        if extra:
            data.update(_jsonable(extra))
        atomic_write(path, json.dumps(data, indent=1) + "\n")
        return Path(path)

    @classmethod
    def load(cls, path):
        """Read a design written by :meth:`save` (extra entries are ignored)."""
        data = read_json_object(path, "design", "a stored design")
        known = {"first", "learning", "uncertainty", "cutoff", "cutoff_fallback", "beta_fallback", "rho", "rho0",
                 "residual_gain", "constraints", "log"}
        return cls.from_dict({k: v for k, v in data.items() if k in known})

    def with_changes(self, **changes):
        """A copy with some fields replaced."""
        return replace(self, **changes)


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


CONSTRAINT_TOLERANCE = 1e-6
"""The constraints enter the search as penalties, so a design may exceed a bound by this much."""


def achieved(first, learning, model, uncertainty, reference):
    """The worst cases a design reaches on the set's vertices: what its constraints are checked against.

    Returns
    -------
    dict
        ``{"first": {"radius", "small_gain"}, "learning": {"radius", "small_gain", "h2"}}``.
    """
    vertices = uncertainty.grid(model.n_inputs, 2)
    out = {}
    for role, parameters in (("first", first), ("learning", learning)):
        metrics = feedback_metrics(parameters.build(model), model, uncertainty, reference, vertices, need=("h2", "sg"),
                                   stop_if_unstable=False)
        values = list(metrics["vertices"].values())
        out[role] = {"radius": max(v["radius"] for v in values),
                     "small_gain": max(v.get("sg", np.inf) for v in values)}
        if role == "learning":
            out[role]["h2"] = max(v.get("h2", np.inf) for v in values)
    return out


def constraints_met(reached, constraints, refined_met, fallback_met, noise=True):
    """Which of a design's constraints it met: ``{"first.radius": bool, ..., "fallback.contraction": bool}``.

    ``reached`` is :func:`achieved`'s result; a bound counts as met within
    :data:`CONSTRAINT_TOLERANCE`. Without expected noise (``noise=False``)
    there is no noise-amplification bound (``"learning.h2"``).
    """
    bounds = {"radius": constraints["radius_max"], "small_gain": constraints["small_gain_max"],
              "h2": constraints["noise_excess"] / 3.0}
    met = {f"{role}.{key}": bool(value <= bounds[key] + CONSTRAINT_TOLERANCE)
           for role, values in reached.items() for key, value in values.items() if noise or key != "h2"}
    met.update({"refined.contraction": bool(refined_met), "fallback.contraction": bool(fallback_met)})
    return met


def _choose_cutoff(candidates, conditions_for, contraction_max, tried):
    for cutoff in candidates:
        contraction = conditions_for(cutoff)
        tried[str(cutoff)] = contraction
        if contraction <= contraction_max:
            return cutoff
    return None


def design_robust(model, reference, uncertainty, *, base=DEFAULT_BASE, radius_max=0.99, small_gain_max=0.9,
                  contraction_max=0.9, noise_excess=0.3, rho=1e-2, rho0=1e-8, residual_gain=0.05,
                  beta_fallback=0.5, cutoffs=CUTOFFS, fallback_cutoffs=FALLBACK_CUTOFFS, seed=0, popsize=8,
                  maxiter=20, maxfev=300, verbose=False):
    """The robust design of the module docstring.

    Parameters
    ----------
    model : DiscreteModel or model
        The design model.
    reference : array_like, shape (time, m_y)
    uncertainty : Uncertainty
        Must contain the plant; its ``noise_std`` is the expected noise.
    base : FeedbackParameters
        The fixed parameters of both feedbacks (internal model, Laguerre
        basis, horizon, ``alpha``, ``q_error``).
    radius_max, small_gain_max : float
        Constraints on every vertex, each in (0, 1].
    contraction_max : float
        Bound of the learning's trial-to-trial contraction, in (0, 1].
    noise_excess : float
        Allowed excess of ``E`` over the noise floor from the learning
        loop's noise amplification (a third of it is given to the loop), > 0.
    rho, rho0, residual_gain, beta_fallback : float
        As :class:`~pilc.robust.RobustPredictiveILC`.
    cutoffs, fallback_cutoffs : sequence of float
        Candidate filter cutoffs, tried from the first (the highest).
    seed, popsize, maxiter, maxfev : int
        The search: DE seed, population per parameter, generations, and the
        polish's evaluations.
    verbose : bool
        Progress on standard error.

    Returns
    -------
    RobustDesign
    """
    model = as_discrete_model(model, name="model")
    reference = as_signal(reference, "reference", model.n_outputs)
    if not isinstance(uncertainty, Uncertainty):
        raise PilcTypeError(f"uncertainty must be a pilc.robust.Uncertainty, got {type(uncertainty).__name__}")
    uncertainty.gain_ranges(model.n_inputs)
    if not isinstance(base, FeedbackParameters):
        raise PilcTypeError(f"base must be pilc.robust.FeedbackParameters, got {type(base).__name__}")
    constraints = {}
    for name, value in (("radius_max", radius_max), ("small_gain_max", small_gain_max),
                        ("contraction_max", contraction_max)):
        value = as_float(value, name)
        if not 0.0 < value <= 1.0:
            raise PilcValueError(f"{name} must lie in (0, 1], got {value}")
        constraints[name] = value
    constraints["noise_excess"] = as_float(noise_excess, "noise_excess")
    if constraints["noise_excess"] <= 0:
        raise PilcValueError(f"noise_excess must be positive, got {noise_excess}")
    rho, rho0, residual_gain, beta_fallback = checked_learning_weights(rho, rho0, residual_gain, beta_fallback)
    for name, values in (("cutoffs", cutoffs), ("fallback_cutoffs", fallback_cutoffs)):
        values = list(values)
        if not values or any(not 0.0 < as_float(c, name) < 1.0 for c in values):
            raise PilcValueError(f"{name} must be a non-empty list of fractions of Nyquist in (0, 1), got {values}")
    search = {"seed": as_int(seed, "seed", 0), "popsize": as_int(popsize, "popsize", 1),
              "maxiter": as_int(maxiter, "maxiter", 1), "maxfev": as_int(maxfev, "maxfev", 1), "rho0": float(rho0),
              "verbose": bool(verbose)}
    log = {"search": {k: v for k, v in search.items() if k != "verbose"}}
    start = time.perf_counter()
    first = _optimise(model, uncertainty, reference, "first", base, constraints, search, log)
    learning = _optimise(model, uncertainty, reference, "learning", base, constraints, search, log)
    feedback = learning.build(model)
    n_samples, m_y = reference.shape
    grid = uncertainty.grid(model.n_inputs, 3)
    tried, tried_fallback = {}, {}

    def refined(cutoff):
        condition = learning_conditions("refined", feedback.controller, model, uncertainty, n_samples, rho,
                                        lifted_low_pass(cutoff, n_samples, m_y), cutoff, grid,
                                        residual_plants(residual_gain), spectral=False)[0]
        if verbose:
            print(f"  cutoff {cutoff}: contraction {condition.value:.4f}", file=sys.stderr, flush=True)
        return condition.value

    corners = uncertainty.grid(model.n_inputs, 2)

    def fallback(cutoff):
        condition = learning_conditions("fallback", feedback.controller, model, uncertainty, n_samples, rho,
                                        lifted_low_pass(cutoff, n_samples, m_y), cutoff,
                                        [uncertainty.centre(model.n_inputs)], lambda h: corners, beta=beta_fallback,
                                        spectral=False)[0]
        if verbose:
            print(f"  fallback cutoff {cutoff}: contraction {condition.value:.4f}", file=sys.stderr, flush=True)
        return condition.value

    cutoff = _choose_cutoff(cutoffs, refined, constraints["contraction_max"], tried)
    cutoff_fallback = _choose_cutoff(fallback_cutoffs, fallback, constraints["contraction_max"], tried_fallback)
    log.update(cutoffs_tried=tried, fallback_cutoffs_tried=tried_fallback, seconds=time.perf_counter() - start,
               achieved=achieved(first, learning, model, uncertainty, reference))
    # A design claims only what it met: the penalties may leave a bound exceeded, and where no candidate
    # cutoff reaches contraction_max the lowest is kept; pilc.robust.analyse then reports the failure.
    constraints["met"] = constraints_met(log["achieved"], constraints, cutoff is not None, cutoff_fallback is not None,
                                         noise=_noise_energy(uncertainty, n_samples, m_y) > 0)
    missed = sorted(name for name, met in constraints["met"].items() if not met)
    if missed:
        log["warning"] = f"not met: {', '.join(missed)}" + (
            "; no candidate cutoff met contraction_max, the lowest was kept" if cutoff is None or cutoff_fallback is None
            else "")
    return RobustDesign(first, learning, uncertainty, min(cutoffs) if cutoff is None else cutoff,
                        min(fallback_cutoffs) if cutoff_fallback is None else cutoff_fallback, beta_fallback,
                        float(rho), float(rho0), float(residual_gain), constraints, log)
