"""A robust learning controller for your own plant, in seconds: :func:`tune`.

:func:`tune` takes a design model, the reference and (optionally) an
:class:`~pilc.robust.Uncertainty`, and returns a ready
:class:`~pilc.robust.RobustPredictiveILC` with a :class:`TuneRecord` that
says which margins it reached. It chooses the same things as
:func:`pilc.robust.design_robust` - the trial-1 feedback ``K_1``, the
learning-trial feedback ``K_2`` and the cutoffs of the learning filters -
but searches few, well-scaled parameters and scores them from closed-loop
Markov parameters and frequency responses instead of rebuilding lifted
matrices for thousands of candidates:

1. **Candidates.** ``K_1`` and ``K_2`` are predictive feedbacks
   (:class:`~pilc.robust.FeedbackParameters` on
   :data:`~pilc.robust.design.DEFAULT_BASE`) with four free parameters:
   ``log10 R`` (every input), ``pole_radius``, ``log10 obs_input`` and
   ``log10 q_rate``. A scrambled Sobol sample of the box
   :data:`SEARCH_BOX` (``seed``), then two smaller samples around the best
   candidate so far; :data:`CANDIDATES` in all.
2. **Margins, exact on a grid.** Every candidate's closed loop with every
   plant of :meth:`Uncertainty.grid` (3 gain values per input, every delay)
   must have spectral radius ``<= radius_max`` (0.97), with every plant of
   the enlarged set :meth:`Uncertainty.scaled` (1.5x the gain range, twice
   the largest delay) ``<= enlarged_radius_max`` (0.995: stable with room
   between grid points), and the small-gain test
   ``sup_w sigma(T_o) W <= small_gain_max`` on the set's vertices.
3. **Scores.** ``K_1``: the worst predicted first-trial error over the
   vertices (model feedforward on the nominal loop, then each perturbed
   loop) plus the noise the loop adds; ``K_2``: the worst error energy after
   a unit step input disturbance, with noise amplification at most a third
   of ``noise_excess`` when noise is expected. Both from the loop's Markov
   parameters (a convolution), not lifted matrices.
4. **Learning filters.** The largest cutoff of
   :data:`TUNE_CUTOFFS` whose trial-to-trial contraction
   (:func:`pilc.robust.analysis.learning_conditions`, lifted, exact for the
   trial) is ``<= contraction_max`` for every grid hypothesis and every plant
   within ``residual_gain`` of it; the fallback's likewise on the centre.
   A frequency-domain estimate orders the cutoffs so that few lifted checks
   are needed.

The returned law estimates the plant beyond the set (``estimate="wide"``:
delays up to twice the set's largest plus two, gains within
:data:`pilc.robust.refinement.PLAUSIBLE_GAINS`) and has the safeguard on
(``safeguard=True``: after two growing trials it returns to the best input
so far and halves its learning gain) and learns on the plant's response
estimated from its own trials where that certifies a higher filter cutoff
(``refine_response=True``, :meth:`~pilc.robust.RobustPredictiveILC.response_learning_model`).
:func:`tune` sees only the model, the reference and the set - never the plant.

Examples
--------
>>> import control, numpy as np, pilc
>>> from pilc.robust.tune import tune
>>> G = pilc.zoh(control.tf([1], [1, 2, 1]), 0.05)
>>> r = np.sin(np.linspace(0, 2 * np.pi, 101))[:, None]
>>> law, record = tune(G, r, pilc.robust.Uncertainty.gain_error(0.1))
>>> record.met
True
"""

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.stats.qmc

from pilc._validation import as_float, as_int, as_signal
from pilc.errors import NotStabilisableError, PilcTypeError, PilcValueError, PilcWarning
from pilc.lti.filters import ZeroPhaseLowPass
from pilc.lti.models import as_discrete_model
from pilc.results.atomic import atomic_write
from pilc.robust.analysis import learning_conditions, loop_conditions, residual_plants
from pilc.robust.design import CUTOFFS, DEFAULT_BASE, FALLBACK_CUTOFFS, RobustDesign, _jsonable, read_json_object
from pilc.robust.learning import checked_learning_weights, lifted_low_pass, model_feedforward
from pilc.robust.loops import closed_loop, frequency_response_matrix
from pilc.robust.uncertainty import Uncertainty

__all__ = ["tune", "Tuned", "TuneRecord", "TUNE_CONSTRAINTS", "SEARCH_BOX", "CANDIDATES", "LAW_OPTIONS"]

TUNE_CONSTRAINTS = {
    "radius_max": 0.97,
    "enlarged_gain": 1.5,
    "enlarged_delay": 2,
    "enlarged_radius_max": 0.995,
    "small_gain_max": 0.9,
    "sensitivity_max": 2.0,
    "contraction_max": 0.9,
    "noise_excess": 0.3,
}
"""The margins :func:`tune` aims for (its ``constraints`` argument replaces any of them).

``radius_max``: trial-1 and learning loops' spectral radius on every grid
plant of the set; ``enlarged_gain``, ``enlarged_delay``: the enlarged set
(:meth:`Uncertainty.scaled`) on which both loops must stay below
``enlarged_radius_max``; ``small_gain_max``: small-gain bound on the set's
vertices; ``sensitivity_max``: peak of ``sigma_max(S)`` on the vertices
(2: gain margin 2, phase margin 29 degrees; a loop without a resonant
peak also tolerates what the set leaves out); ``contraction_max``: the learning's trial-to-trial contraction;
``noise_excess``: allowed excess over the noise floor (a third to ``K_2``'s
noise amplification)."""

SEARCH_BOX = {"log10_R": (-5.0, 5.0), "pole_radius": (0.5, 0.99), "log10_obs_input": (-6.0, 6.0),
              "log10_q_rate": (-4.0, 4.0)}
"""The four searched parameters and their ranges (``obs_state`` stays at 1e-6, the rest as ``DEFAULT_BASE``).

``R`` and ``obs_input`` are relative to the model's own scale, the energy of its impulse response over the
trial per input, ``g2 = sum_k ||C A^k B||_F^2 / m_u``: ``R = 10^log10_R g2`` weighs the input by what it
does to the output, and ``obs_input = 10^log10_obs_input / g2`` is the observer's signal-to-noise ratio.
So the same box fits a DC motor (``g2 = 1e-4``) and a robot (``g2 = 0.18``)."""

CANDIDATES = (64, 32, 32)
"""Sobol sample sizes: the whole box, then boxes of 1/4 and 1/16 of its width around the best ``K_1`` and the
best ``K_2`` so far (half of the sample around each)."""

LAW_OPTIONS = {"estimate": "wide", "safeguard": True, "refine_response": True}
"""Options of the tuned law beyond a :class:`~pilc.robust.RobustDesign` (see :class:`~pilc.robust.RobustPredictiveILC`)."""

TUNE_CUTOFFS = tuple(sorted(set(CUTOFFS) | {0.07, 0.05}, reverse=True))
"""Candidate cutoffs of the refined learning's filter (fraction of Nyquist): ``design_robust``'s and 0.07, 0.05."""

_FREQUENCIES = 60


class Tuned(NamedTuple):
    """What :func:`tune` returns: the ready ``law`` and its ``record`` (unpacks as ``law, record``)."""

    law: object
    record: "TuneRecord"


@dataclass(frozen=True)
class TuneRecord:
    """A tuned design and the margins it reached (JSON: :meth:`to_json`, :meth:`save`, :meth:`load`).

    Attributes
    ----------
    design : RobustDesign
        ``K_1``, ``K_2``, cutoffs and the set.
    margins : dict
        ``name -> {"value", "bound", "met", "where"}``: each margin's worst
        case over its grid (exact spectral radii, small gain, lifted
        contraction).
    law_options : dict
        Options of the law beyond the design (:data:`LAW_OPTIONS`).
    log : dict
        Seed, candidates evaluated, CPU seconds, the enlarged set, the chosen parameters.
    """

    design: RobustDesign
    margins: dict
    law_options: dict = field(default_factory=lambda: dict(LAW_OPTIONS))
    log: dict = field(default_factory=dict)

    @property
    def met(self):
        """Whether every margin was reached."""
        return all(m["met"] for m in self.margins.values())

    @property
    def missed(self):
        """Names of the margins not reached."""
        return sorted(name for name, m in self.margins.items() if not m["met"])

    def law(self, model, reference, **overrides):
        """The :class:`~pilc.robust.RobustPredictiveILC` of this record on ``model`` for ``reference``."""
        return self.design.law(model, reference, **{**self.law_options, **overrides})

    def to_dict(self):
        """JSON types (:meth:`from_dict` reads them back)."""
        return {"kind": "pilc.tune", "design": self.design.to_dict(), "margins": _jsonable(self.margins),
                "law_options": dict(self.law_options), "log": _jsonable(self.log)}

    def to_json(self):
        """The record as a JSON string."""
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_dict(cls, data):
        """The record written by :meth:`to_dict`."""
        if not isinstance(data, dict) or data.get("kind") != "pilc.tune":
            raise PilcValueError("a tune record needs a JSON object with kind = 'pilc.tune' (from TuneRecord.save)")
        return cls(RobustDesign.from_dict(data["design"]), dict(data.get("margins", {})),
                   dict(data.get("law_options", LAW_OPTIONS)), dict(data.get("log", {})))

    def save(self, path):
        """Write :meth:`to_json` to ``path`` (atomically); returns the path."""
        path = Path(path)
        atomic_write(path, self.to_json() + "\n")
        return path

    @classmethod
    def load(cls, path):
        """Read a record written by :meth:`save`."""
        return cls.from_dict(read_json_object(path, "tune record", "a tune record"))

    @staticmethod
    def load_stored(path):
        """What a stored design file holds, as something with ``.law(model, reference, **overrides)``:
        a :class:`TuneRecord` (written by ``pilc tune --out``) or a
        :class:`~pilc.robust.RobustDesign` (:meth:`~pilc.robust.RobustDesign.save`)."""
        try:
            kind = json.loads(Path(path).read_text(encoding="utf-8")).get("kind")
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError, TypeError):
            kind = None  # RobustDesign.load names what is wrong with the file
        return TuneRecord.load(path) if kind == "pilc.tune" else RobustDesign.load(path)

    def __str__(self):
        lines = [f"tuned design: every margin met: {self.met} ({self.log.get('candidates', '?')} candidates, "
                 f"{self.log.get('cpu_seconds', float('nan')):.1f} s CPU)"]
        for name, m in self.margins.items():
            status = "ok  " if m["met"] else "MISS"
            lines.append(f"  [{status}] {name}: {m['value']:.4g} (bound {m['bound']:.4g})")
        return "\n".join(lines)


# Candidate scoring ---------------------------------------------------------------------------------------------

def _markov(A, B, C, n_samples):
    """``h[k] = C A^(k-1) B`` for ``k >= 1``, ``h[0] = 0``: shape ``(T, m_y, m)``."""
    h = np.zeros((n_samples, C.shape[0], B.shape[1]))
    X = B
    for k in range(1, n_samples):
        h[k] = C @ X
        X = A @ X
    return h


def _apply(h, x):
    """``y = H x`` for the lower-triangular block-Toeplitz ``H`` of Markov parameters ``h``; ``x`` (T, m)."""
    n_samples = x.shape[0]
    size = 1 << int(math.ceil(math.log2(2 * n_samples)))
    H = np.fft.rfft(h, size, axis=0)
    X = np.fft.rfft(x, size, axis=0)
    return np.fft.irfft(np.einsum("fij,fj->fi", H, X), size, axis=0)[:n_samples]


class _Scorer:
    """Evaluates candidate feedbacks: margins on the grids, then the scores of both roles."""

    def __init__(self, model, reference, uncertainty, enlarged, limits, rho0):
        self.model, self.reference, self.uncertainty = model, reference, uncertainty
        self.limits, self.rho0 = limits, rho0
        m_u = model.n_inputs
        self.set_grid = uncertainty.grid(m_u, 3)
        self.enlarged_grid = [p for p in enlarged.grid(m_u, 3) if p not in set(self.set_grid)]
        self.vertices = uncertainty.grid(m_u, 2)
        self.plants = {p: uncertainty.plant(model, list(p[0]), p[1])
                       for p in set(self.set_grid) | set(self.enlarged_grid) | set(self.vertices)}
        self.omega = np.linspace(1e-3, np.pi, _FREQUENCIES)
        self.weight = uncertainty.weight_at(self.omega)
        n_samples, m_y = reference.shape
        self.noise_energy = float(np.sum(uncertainty.noise_for(m_y) ** 2) * n_samples)
        self.h2_max = limits["noise_excess"] / 3.0 if self.noise_energy > 0 else None
        self.evaluations = 0

    def evaluate(self, parameters):
        """``{"violation", "E1", "step", "h2", ...}`` of one candidate (``violation`` 0: every margin met)."""
        self.evaluations += 1
        try:
            feedback = parameters.build(self.model)
        except (NotStabilisableError, np.linalg.LinAlgError, PilcValueError):
            return {"violation": np.inf}
        controller = feedback.controller
        limits = self.limits
        loops, violation = {}, 0.0
        worst_set = worst_enlarged = 0.0
        for grid, bound in ((self.set_grid, limits["radius_max"]), (self.enlarged_grid, limits["enlarged_radius_max"])):
            for plant in grid:
                loop = closed_loop(controller, self.plants[plant])
                loops[plant] = loop
                radius = loop.radius
                violation = max(violation, radius - bound)
                if grid is self.set_grid:
                    worst_set = max(worst_set, radius)
                else:
                    worst_enlarged = max(worst_enlarged, radius)
        out = {"violation": violation, "radius": worst_set, "enlarged_radius": worst_enlarged, "feedback": feedback}
        if violation > 0:
            return out
        n_samples, m_y = self.reference.shape
        nominal = closed_loop(controller, self.model)
        h_nominal = _markov(nominal.A, nominal.B["r"], nominal.C_y, n_samples)
        lifted_nominal = _toeplitz(h_nominal)
        w1 = model_feedforward(lifted_nominal, self.reference, self.rho0)
        drive = self.reference + w1
        E1, step, h2, sg, peak = [], [], [], [], []
        for plant in self.vertices:
            loop = loops.get(plant) or closed_loop(controller, self.plants[plant])
            B = np.hstack([loop.B["r"], loop.B["d"], loop.B["n"]])
            h = _markov(loop.A, B, loop.C_y, n_samples)
            m = loop.B["r"].shape[1]
            m_d = loop.B["d"].shape[1]
            h_r, h_d, h_n = h[:, :, :m], h[:, :, m:m + m_d], h[:, :, m + m_d:]
            error = self.reference - _apply(h_r, drive)
            # ||T_n||_F^2 of the lifted (Toeplitz) map: lag k appears T - k times.
            tn2 = float(np.sum((n_samples - np.arange(n_samples)) * np.sum(h_n**2, axis=(1, 2))))
            E1.append(float(np.sum(error**2)) + self.noise_energy * tn2 / (n_samples * m_y) * 1.0)
            # unit step on each input: y = cumulative sum of the Markov parameters
            step.append(float(np.sum(np.cumsum(h_d, axis=0) ** 2)))
            h2.append(tn2 / (n_samples * m_y))
            response = frequency_response_matrix(loop.A, loop.B["n"], loop.C_y, self.omega)
            sg.append(float(np.max(np.linalg.norm(response, ord=2, axis=(1, 2)) * self.weight)))
            eye = np.eye(response.shape[1])[None]
            peak.append(float(np.max(np.linalg.norm(eye + response, ord=2, axis=(1, 2)))))
        out.update(E1=max(E1), step=max(step), h2=max(h2), small_gain=max(sg), sensitivity=max(peak))
        out["violation"] = max(0.0, max(sg) - limits["small_gain_max"], max(peak) - limits["sensitivity_max"])
        return out


def _toeplitz(h):
    """The lifted lower-triangular block-Toeplitz matrix of Markov parameters ``h`` (T, m_y, m), time-major."""
    n_samples, m_y, m = h.shape
    lag = np.arange(n_samples)[:, None] - np.arange(n_samples)[None, :]
    blocks = np.where((lag >= 0)[:, :, None, None], h[np.clip(lag, 0, None)], 0.0)
    return blocks.transpose(0, 2, 1, 3).reshape(n_samples * m_y, n_samples * m)


def _model_scale(model, n_samples):
    """``g2``: energy of the model's impulse response over the trial, per input (:data:`SEARCH_BOX`)."""
    h = _markov(model.A, model.B, model.C, n_samples)
    return max(float(np.sum(h**2)) / model.n_inputs, 1e-300)


def _unpack(x, n_inputs, scale=1.0):
    log_R, radius, log_obs, log_rate = x
    return DEFAULT_BASE.replace(R=(10.0 ** log_R * scale,) * n_inputs, pole_radius=float(radius),
                                obs_input=10.0 ** log_obs / scale, obs_state=1e-6, q_rate=10.0 ** log_rate)


def _search(scorer, n_inputs, scale, seed, log):
    """Step 1-3 of the module docstring: ``(first, learning)`` parameters and their scores."""
    names = list(SEARCH_BOX)
    low = np.array([SEARCH_BOX[n][0] for n in names])
    high = np.array([SEARCH_BOX[n][1] for n in names])
    rng = np.random.default_rng(seed)
    evaluated = []

    def key_first(r):
        return (r["violation"] > 0, r["violation"], r.get("E1", np.inf))

    def key_learning(r):
        if r["violation"] > 0:
            return (True, r["violation"], np.inf)
        h2_excess = 0.0 if scorer.h2_max is None else max(0.0, r["h2"] - scorer.h2_max)
        return (h2_excess > 0, h2_excess, r["step"])

    centre_first = centre_learning = None
    for stage, count in enumerate(CANDIDATES):
        sampler = scipy.stats.qmc.Sobol(len(names), scramble=True, seed=rng)
        unit = sampler.random(count)
        for centre in ([None] if stage == 0 else [centre_first, centre_learning]):
            if centre is None:
                lo, hi = low, high
            else:
                half = 0.5 * (high - low) / 4.0**stage
                lo, hi = np.maximum(low, centre - half), np.minimum(high, centre + half)
            for u in unit if centre is None else unit[: count // 2]:
                x = lo + u * (hi - lo)
                result = scorer.evaluate(_unpack(x, n_inputs, scale))
                result["x"] = x
                evaluated.append(result)
        centre_first = min(evaluated, key=key_first)["x"]
        centre_learning = min(evaluated, key=key_learning)["x"]
    first = min(evaluated, key=key_first)
    learning = min(evaluated, key=key_learning)
    log["search"] = {"candidates": len(evaluated), "box": SEARCH_BOX, "sobol": list(CANDIDATES), "seed": seed,
                     "first_x": dict(zip(names, map(float, first["x"]))),
                     "learning_x": dict(zip(names, map(float, learning["x"])))}
    return first, learning


def _learning_estimate(controller, model, uncertainty, n_samples, rho, cutoff, hypotheses, true_plants, beta):
    """Frequency-domain (long-trial) estimate of the contraction: orders the cutoffs before the lifted check."""
    omega = np.linspace(1e-3, np.pi, _FREQUENCIES)
    Q = ZeroPhaseLowPass(cutoff).response(np.exp(1j * omega))
    worst = 0.0
    responses = {}

    def response(plant):
        if plant not in responses:
            loop = closed_loop(controller, uncertainty.plant(model, list(plant[0]), plant[1]))
            responses[plant] = frequency_response_matrix(loop.A, loop.B["r"], loop.C_y, omega)
        return responses[plant]

    for hypothesis in hypotheses:
        F = response(hypothesis)
        FH = np.conj(np.swapaxes(F, 1, 2))
        L = beta * np.linalg.solve(FH @ F + rho * np.eye(F.shape[2])[None], FH)
        for plant in true_plants(hypothesis):
            M = np.eye(F.shape[2])[None] - L @ response(plant)
            worst = max(worst, float(np.max(np.abs(Q) * np.linalg.norm(M, ord=2, axis=(1, 2)))))
    return worst


def _choose_cutoff(candidates, estimate, exact, bound, tried):
    """The highest candidate whose exact contraction is within ``bound``; the estimate picks where to start."""
    ordered = sorted(candidates, reverse=True)
    start = next((i for i, c in enumerate(ordered) if estimate(c) <= bound), len(ordered) - 1)
    for i in range(start, len(ordered)):
        value = exact(ordered[i])
        tried[str(ordered[i])] = value
        if value <= bound:
            # one step up, in case the estimate was pessimistic
            if i == start and i > 0:
                above = exact(ordered[i - 1])
                tried[str(ordered[i - 1])] = above
                if above <= bound:
                    return ordered[i - 1], above
            return ordered[i], value
    return None, None


def _validated_constraints(constraints):
    limits = dict(TUNE_CONSTRAINTS)
    if constraints is None:
        return limits
    if not isinstance(constraints, dict):
        raise PilcTypeError(f"constraints must be a dict of margins (keys {sorted(TUNE_CONSTRAINTS)}), "
                            f"got {type(constraints).__name__}")
    unknown = set(constraints) - set(TUNE_CONSTRAINTS)
    if unknown:
        raise PilcValueError(f"unknown constraint(s) {sorted(unknown)}; allowed: {sorted(TUNE_CONSTRAINTS)}")
    for name, value in constraints.items():
        if name == "enlarged_delay":
            limits[name] = as_int(value, name, 1)
            continue
        value = as_float(value, name)
        if name == "enlarged_gain" and value < 1.0:
            raise PilcValueError(f"enlarged_gain must be at least 1, got {value}")
        if name in ("radius_max", "enlarged_radius_max", "small_gain_max", "contraction_max") and not 0 < value < 1:
            raise PilcValueError(f"{name} must lie in (0, 1), got {value}")
        if name == "sensitivity_max" and value <= 1:
            raise PilcValueError(f"sensitivity_max must be above 1, got {value}")
        if name == "noise_excess" and value <= 0:
            raise PilcValueError(f"noise_excess must be positive, got {value}")
        limits[name] = value
    if limits["enlarged_radius_max"] < limits["radius_max"]:
        raise PilcValueError(f"enlarged_radius_max ({limits['enlarged_radius_max']}) must be at least radius_max "
                             f"({limits['radius_max']})")
    return limits


def tune(model, reference, uncertainty=None, *, noise_std=0.0, constraints=None, seed=0, rho=1e-2, rho0=1e-8,
         residual_gain=0.05, beta_fallback=0.5):
    """A robust predictive ILC for ``model`` and ``reference``, with the margins it reached (module docstring).

    Parameters
    ----------
    model : DiscreteModel or model
        The design model (discrete, strictly proper).
    reference : array_like, shape (time, m_y)
        The reference of every trial.
    uncertainty : Uncertainty, optional
        The set the plant lies in; default :meth:`Uncertainty.default`
        (+-30% gain, up to one sample of delay, 10% unstructured error
        growing to 100% at 0.3 Nyquist).
    noise_std : float or array_like
        Expected measurement noise (per output), used when ``uncertainty``
        does not state one.
    constraints : dict, optional
        Margins to aim for instead of :data:`TUNE_CONSTRAINTS`.
    seed : int
        Seed of the candidate sample; the result is a deterministic function of
        the arguments.
    rho, rho0, residual_gain, beta_fallback : float
        As :class:`~pilc.robust.RobustPredictiveILC`.

    Returns
    -------
    Tuned
        ``(law, record)``: the :class:`~pilc.robust.RobustPredictiveILC` and
        its :class:`TuneRecord`. When a margin cannot be reached the record
        says so (``record.met``, ``record.missed``) and a
        :class:`~pilc.errors.PilcWarning` is issued.
    """
    start_cpu, start_wall = time.process_time(), time.perf_counter()
    model = as_discrete_model(model, name="model")
    reference = as_signal(reference, "reference", model.n_outputs)
    if reference.shape[0] < 4:
        raise PilcValueError(f"reference must have at least 4 samples, got {reference.shape[0]}")
    if uncertainty is None:
        uncertainty = Uncertainty.default()
    if not isinstance(uncertainty, Uncertainty):
        raise PilcTypeError(f"uncertainty must be a pilc.robust.Uncertainty or None, got {type(uncertainty).__name__}")
    uncertainty.gain_ranges(model.n_inputs)
    noise = np.asarray(noise_std if noise_std is not None else 0.0, dtype=float)
    if noise.ndim > 1 or not np.all(np.isfinite(noise)) or np.any(noise < 0):
        raise PilcValueError(f"noise_std must be a non-negative number or one per output, got {noise_std!r}")
    if uncertainty.noise_std is None and np.any(noise > 0):
        data = uncertainty.to_dict()
        data["noise_std"] = noise.tolist()
        uncertainty = Uncertainty.from_dict(data)
    uncertainty.noise_for(model.n_outputs)
    limits = _validated_constraints(constraints)
    seed = as_int(seed, "seed", 0)
    rho, rho0, residual_gain, beta_fallback = checked_learning_weights(rho, rho0, residual_gain, beta_fallback)

    enlarged = uncertainty.scaled(limits["enlarged_gain"], limits["enlarged_delay"])
    log = {"seed": seed, "enlarged": enlarged.describe(), "constraints": limits}
    scorer = _Scorer(model, reference, uncertainty, enlarged, limits, float(rho0))
    n_samples, m_y = reference.shape
    scale = _model_scale(model, n_samples)
    log["model_scale"] = scale
    first, learning = _search(scorer, model.n_inputs, scale, seed, log)
    first_parameters = _unpack(first["x"], model.n_inputs, scale)
    learning_parameters = _unpack(learning["x"], model.n_inputs, scale)
    if "feedback" not in learning:
        raise PilcValueError("no candidate feedback could be built for this model (every predictive design failed); "
                             "check that the model is stabilisable and detectable")
    feedback = learning["feedback"]

    grid = uncertainty.grid(model.n_inputs, 3)
    corners = uncertainty.grid(model.n_inputs, 2)
    centre = uncertainty.centre(model.n_inputs)
    residual = residual_plants(residual_gain)
    tried, tried_fallback = {}, {}

    def exact_refined(cutoff):
        return learning_conditions("refined learning", feedback.controller, model, uncertainty, n_samples, rho,
                                   lifted_low_pass(cutoff, n_samples, m_y), cutoff, grid, residual,
                                   spectral=False)[0].value

    def exact_fallback(cutoff):
        return learning_conditions("fallback learning", feedback.controller, model, uncertainty, n_samples, rho,
                                   lifted_low_pass(cutoff, n_samples, m_y), cutoff, [centre], lambda h: corners,
                                   beta=beta_fallback, spectral=False)[0].value

    bound = limits["contraction_max"]
    cutoff, refined_value = _choose_cutoff(
        TUNE_CUTOFFS, lambda c: _learning_estimate(feedback.controller, model, uncertainty, n_samples, rho, c, grid,
                                              residual, 1.0), exact_refined, bound, tried)
    cutoff_fallback, fallback_value = _choose_cutoff(
        FALLBACK_CUTOFFS, lambda c: _learning_estimate(feedback.controller, model, uncertainty, n_samples, rho, c,
                                                       [centre], lambda h: corners, beta_fallback),
        exact_fallback, bound, tried_fallback)
    if cutoff is None:
        cutoff = min(TUNE_CUTOFFS)
        refined_value = tried[str(cutoff)]
    if cutoff_fallback is None:
        cutoff_fallback = min(FALLBACK_CUTOFFS)
        fallback_value = tried_fallback[str(cutoff_fallback)]
    log.update(cutoffs_tried=tried, fallback_cutoffs_tried=tried_fallback)

    # The margins, from the analysis's own functions (exact spectral radii on the grids).
    margins = {}
    for role, parameters in (("trial-1 loop", first_parameters), ("learning loop", learning_parameters)):
        built = parameters.build(model)
        for where, unc, name_bound in (("set", uncertainty, "radius_max"),
                                       ("enlarged set", enlarged, "enlarged_radius_max")):
            conditions = loop_conditions(role, built.controller, model, unc, 3)
            radius = conditions[0]
            margins[f"{role}: spectral radius ({where})"] = {
                "value": radius.value, "bound": limits[name_bound], "met": bool(radius.value <= limits[name_bound]),
                "where": radius.to_dict()["worst"]}
            if where == "set":
                small_gain = conditions[1]
                margins[f"{role}: small gain (set)"] = {
                    "value": small_gain.value, "bound": limits["small_gain_max"],
                    "met": bool(small_gain.value <= limits["small_gain_max"]), "where": small_gain.to_dict()["worst"]}
    for role, result in (("trial-1 loop", first), ("learning loop", learning)):
        if "sensitivity" in result:
            margins[f"{role}: sensitivity peak (set vertices)"] = {
                "value": result["sensitivity"], "bound": limits["sensitivity_max"],
                "met": bool(result["sensitivity"] <= limits["sensitivity_max"]), "where": None}
    margins["refined learning: contraction"] = {"value": refined_value, "bound": bound,
                                                "met": bool(refined_value <= bound), "where": None}
    margins["fallback learning: contraction"] = {"value": fallback_value, "bound": bound,
                                                 "met": bool(fallback_value <= bound), "where": None}
    if scorer.h2_max is not None:
        h2 = learning.get("h2", np.inf)
        margins["learning loop: noise amplification"] = {"value": h2, "bound": scorer.h2_max,
                                                         "met": bool(h2 <= scorer.h2_max), "where": None}
    met = {name: m["met"] for name, m in margins.items()}
    constraints_record = {"radius_max": limits["radius_max"], "small_gain_max": limits["small_gain_max"],
                          "contraction_max": bound, "noise_excess": limits["noise_excess"], "met": met}
    log.update(candidates=scorer.evaluations, cpu_seconds=time.process_time() - start_cpu,
               wall_seconds=time.perf_counter() - start_wall,
               predicted={"first_E1_worst": first.get("E1"), "learning_step_worst": learning.get("step")})
    design = RobustDesign(first_parameters, learning_parameters, uncertainty, cutoff, cutoff_fallback, beta_fallback,
                          float(rho), float(rho0), float(residual_gain), constraints_record,
                          {"tuned": True, "seconds": log["cpu_seconds"]})
    record = TuneRecord(design, margins, dict(LAW_OPTIONS), log)
    if not record.met:
        warnings.warn(f"pilc.tune: margins not reached: {', '.join(record.missed)} (record.margins has the values); "
                      "widen the search with a smaller set or looser constraints", PilcWarning, stacklevel=2)
    return Tuned(record.law(model, reference), record)
