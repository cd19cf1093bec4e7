"""Robust stability of a designed law over an uncertainty set: margins, the worst plant, what failed.

:func:`analyse` checks two things for every part of a law (Bristow, Tharayil
and Alleyne 2006 separate them the same way: the feedback must be stable
along the trial, the learning must converge from trial to trial):

Along the trial (each feedback loop)
    * **exact, on a grid** - the spectral radius of the closed loop of the
      feedback with every structured plant ``G diag(k) z^-d`` of
      :meth:`pilc.robust.Uncertainty.grid` (gains ``points`` per input, every
      delay). Above 1 on a grid plant the loop diverges on it within a long
      enough trial (``kind = "eigenvalue"``: the report names the plant).
    * **small gain** - with the unstructured output multiplicative error
      ``|Delta_m| <= W``, the loop on a grid plant stays stable if
      ``sup_w sigma_max(T_o(e^{jw})) W(w) < 1`` (Zhou, Doyle and Glover 1996,
      Thm. 9.1), ``T_o`` the loop's complementary sensitivity there. A
      sufficient condition: failing it does not prove divergence.

From trial to trial (the learning)
    With ``v_{k+1} = Q (v_k + L e_k)`` learnt on a hypothesis ``h`` of the
    plant and run on a true plant ``p`` the trial-to-trial operator is
    ``M = Q (I - L T_p)`` (lifted, exact for the finite trial). It is checked
    for every hypothesis the law may learn on and every true plant that
    hypothesis may face:

    * **exact** - the spectral radius of ``M`` (``kind = "eigenvalue"``:
      above 1 the learning diverges over the trials on the named plant);
    * **contraction** - ``||M||_2`` plus a bound of what ``Delta_m`` adds,
      ``sup_w |Q| ||L|| ||S|| W ||T_r|| / (1 - W ||T_o||)`` (from
      ``T_r,Delta - T_r = S (I + Delta T_o)^-1 Delta T_r``, evaluated in the
      frequency domain, i.e. for long trials), below a bound (default 1):
      monotone convergence of ``v`` in the 2-norm, with every learning gain in
      (0, 1] (:mod:`pilc.robust.learning`).

Gridding: between grid points nothing is proven; refine ``points`` to
tighten. The report's :meth:`RobustnessReport.plot` shows the margins and
the small-gain curves.

References
----------
K. Zhou, J. C. Doyle and K. Glover, *Robust and Optimal Control*,
Prentice Hall, 1996.

D. A. Bristow, M. Tharayil and A. G. Alleyne, "A survey of iterative
learning control", IEEE Control Systems Magazine 26(3), 2006.
"""

import itertools
from dataclasses import dataclass, field

import numpy as np

from pilc._validation import as_float, as_int
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.filters import ZeroPhaseLowPass
from pilc.laws.predictive import PredictiveILC
from pilc.laws.serial import SerialPredictiveILC
from pilc.robust.law import RobustPredictiveILC
from pilc.robust.learning import learning_matrix
from pilc.robust.loops import closed_loop, frequency_response_matrix
from pilc.robust.uncertainty import Uncertainty

__all__ = ["Condition", "RobustnessReport", "analyse", "loop_conditions", "learning_conditions", "residual_plants"]

LEARNING_FREQUENCIES = 80
"""Frequencies (0 to pi) of the unstructured term of the learning conditions."""


def _plant_text(plant):
    gains, delay = plant
    return "gain error (" + ", ".join(f"{g:+.3g}" for g in gains) + f"), delay {delay}"


@dataclass(frozen=True)
class Condition:
    """One robustness condition, evaluated at its worst case over the set.

    Attributes
    ----------
    name : str
    kind : {"eigenvalue", "small-gain", "contraction"}
        ``"eigenvalue"`` conditions are exact (failing one means divergence
        on ``worst``); the others are sufficient conditions.
    value : float
        The worst case of the quantity.
    bound : float
        It must stay below this.
    worst : object
        Where the worst case occurs: a plant ``(gain_error, delay)``, or for
        learning conditions ``{"hypothesis": plant, "plant": plant}``.
    detail : dict
        Per-plant values and curves (for the plot).
    """

    name: str
    kind: str
    value: float
    bound: float
    worst: object
    detail: dict = field(default_factory=dict, repr=False)

    @property
    def passed(self):
        """``value < bound``."""
        return bool(self.value < self.bound)

    @property
    def margin(self):
        """``bound - value`` (negative: failed)."""
        return float(self.bound - self.value)

    @property
    def plant(self):
        """The true plant ``(gain_error, delay)`` of the worst case."""
        return self.worst["plant"] if isinstance(self.worst, dict) else self.worst

    def to_dict(self):
        """JSON types (without the curves)."""
        def plant(p):
            return None if p is None else {"gain_error": list(p[0]), "delay": p[1]}

        worst = ({key: plant(value) for key, value in self.worst.items()} if isinstance(self.worst, dict)
                 else plant(self.worst))
        return {"name": self.name, "kind": self.kind, "value": float(self.value), "bound": float(self.bound),
                "margin": self.margin, "passed": self.passed, "worst": worst}

    def __str__(self):
        where = self.worst
        if isinstance(where, dict):
            where = f"learnt on {_plant_text(where['hypothesis'])}, run on {_plant_text(where['plant'])}"
        elif where is not None:
            where = _plant_text(where)
        status = "ok  " if self.passed else "FAIL"
        return f"[{status}] {self.name}: {self.value:.4g} (bound {self.bound:.4g}, margin {self.margin:+.3g}) at {where}"


@dataclass(frozen=True)
class RobustnessReport:
    """The result of :func:`analyse`.

    Attributes
    ----------
    conditions : list of Condition
    uncertainty : Uncertainty
    points : int
        Gain grid points per input.
    """

    conditions: list
    uncertainty: Uncertainty
    points: int

    @property
    def robust(self):
        """Whether every condition holds."""
        return all(c.passed for c in self.conditions)

    @property
    def failed(self):
        """The conditions that do not hold."""
        return [c for c in self.conditions if not c.passed]

    @property
    def divergent_plant(self):
        """A plant ``(gain_error, delay)`` on which the law diverges (a failed exact condition), or ``None``."""
        for condition in self.conditions:
            if condition.kind == "eigenvalue" and not condition.passed:
                return condition.plant
        return None

    def condition(self, name):
        """The condition called ``name``."""
        for condition in self.conditions:
            if condition.name == name:
                return condition
        raise KeyError(name)

    def to_dict(self):
        """JSON types."""
        return {"robust": self.robust, "points": self.points, "uncertainty": self.uncertainty.describe(),
                "conditions": [c.to_dict() for c in self.conditions]}

    def __str__(self):
        lines = [f"robust: {self.robust} ({self.points} gain points per input, delays {self.uncertainty.delays})"]
        lines += [f"  {c}" for c in self.conditions]
        return "\n".join(lines)

    def plot(self, axes=None):
        """Margins (worst case / bound per condition) and the small-gain curves at each loop's worst plant.

        Parameters
        ----------
        axes : sequence of two matplotlib axes, optional

        Returns
        -------
        matplotlib.figure.Figure
            As every result's ``.plot()``; ``figure.axes`` holds the bars and the curves.
        """
        import matplotlib.pyplot as plt

        if axes is None:
            _, axes = plt.subplots(1, 2, figsize=(12, 0.45 * len(self.conditions) + 2.5))
        bars, curves = axes
        names = [c.name for c in self.conditions]
        ratios = [min(c.value / c.bound, 10.0) if c.bound else c.value for c in self.conditions]
        bars.barh(names, ratios, color=["tab:green" if c.passed else "tab:red" for c in self.conditions])
        bars.axvline(1.0, color="k", linestyle="--", linewidth=1)
        bars.invert_yaxis()
        bars.set_xlabel("worst case / bound (capped at 10)")
        for c in self.conditions:
            curve = c.detail.get("curve")
            if c.kind == "small-gain" and curve is not None:
                curves.plot(curve[0], curve[1], label=c.name)
        curves.axhline(1.0, color="k", linestyle="--", linewidth=1)
        curves.set_xlabel("frequency (rad/sample)")
        curves.set_ylabel(r"$\sigma_{max}(T_o) W$ at the worst plant")
        curves.grid(alpha=0.3)
        if curves.get_legend_handles_labels()[0]:
            curves.legend(fontsize=8)
        return bars.figure


def loop_conditions(name, controller, model, uncertainty, points=3):
    """The along-the-trial conditions of one feedback loop (module docstring).

    Parameters
    ----------
    name : str
    controller : LTIController
    model : DiscreteModel
        The design model the set is built around.
    uncertainty : Uncertainty
    points : int

    Returns
    -------
    list of Condition
        ``"<name>: spectral radius"`` and ``"<name>: small gain"``.
    """
    radii, gains = {}, {}
    worst_curve = None
    omega, weight = uncertainty.omega, uncertainty.weight
    active = weight > 0
    for plant in uncertainty.grid(model.n_inputs, points):
        loop = closed_loop(controller, uncertainty.plant(model, list(plant[0]), plant[1]))
        radii[plant] = loop.radius
        if radii[plant] < 1.0 and active.any():
            response = loop.frequency_response("n", omega[active])
            curve = np.linalg.norm(response, ord=2, axis=(1, 2)) * weight[active]
            gains[plant] = float(curve.max())
            if worst_curve is None or gains[plant] > worst_curve[0]:
                worst_curve = (gains[plant], (omega[active], curve))
    worst_radius = max(radii, key=radii.get)
    conditions = [Condition(f"{name}: spectral radius", "eigenvalue", radii[worst_radius], 1.0, worst_radius,
                            {"values": radii})]
    if gains:
        worst_gain = max(gains, key=gains.get)
        conditions.append(Condition(f"{name}: small gain", "small-gain", gains[worst_gain], 1.0, worst_gain,
                                    {"values": gains, "curve": worst_curve[1]}))
    elif active.any():
        conditions.append(Condition(f"{name}: small gain", "small-gain", np.inf, 1.0, worst_radius,
                                    {"note": "no grid loop is stable"}))
    else:
        conditions.append(Condition(f"{name}: small gain", "small-gain", 0.0, 1.0, None, {"note": "W = 0"}))
    return conditions


def residual_plants(residual_gain):
    """``hypothesis -> true plants``: the hypothesis with each gain scaled by ``1 +- residual_gain`` (all sign patterns)."""
    residual_gain = as_float(residual_gain, "residual_gain")

    def plants(hypothesis):
        gains, delay = hypothesis
        return [(tuple((1 + g) * (1 + s * residual_gain) - 1 for g, s in zip(gains, signs)), delay)
                for signs in itertools.product((-1, 1), repeat=len(gains))]

    return plants


def _unstructured_learning_term(loop, L_response, Q_response, weight):
    """``sup_w |Q| ||L|| ||S|| W ||T_r|| / (1 - W ||T_o||)`` on the frequencies of the responses."""
    noise = loop["n"]  # = -T_o
    reference = loop["r"]  # T_r
    m = noise.shape[1]
    T_o = np.linalg.norm(noise, ord=2, axis=(1, 2))
    S = np.linalg.norm(np.eye(m)[None] + noise, ord=2, axis=(1, 2))
    T_r = np.linalg.norm(reference, ord=2, axis=(1, 2))
    L = np.linalg.norm(L_response, ord=2, axis=(1, 2))
    with np.errstate(divide="ignore"):
        term = np.where(weight * T_o < 1.0, Q_response * L * S * weight * T_r / np.maximum(1.0 - weight * T_o, 1e-300),
                        np.inf)
    return float(np.max(term))


def learning_conditions(name, controller, model, uncertainty, n_samples, rho, Q, cutoff, hypotheses, true_plants,
                        beta=1.0, contraction_bound=1.0, spectral=True):
    """The trial-to-trial conditions of a learning ``v <- Q (v + beta L_h e)`` (module docstring).

    Parameters
    ----------
    name : str
    controller : LTIController
        The feedback of the learning trials.
    model : DiscreteModel
        The design model.
    uncertainty : Uncertainty
    n_samples : int
    rho : float
        Regularisation of ``L``.
    Q : ndarray
        Lifted robustness filter.
    cutoff : float or None
        Its cutoff (for the frequency-domain term; ``None``: no filter).
    hypotheses : list of (gain_error, delay)
        Plants the learning may be built on.
    true_plants : callable
        ``hypothesis -> list of true plants`` it must work on.
    beta : float
        Learning gain factor.
    contraction_bound : float
    spectral : bool
        Compute the spectral radii too (the expensive part: an eigenvalue
        problem of order ``T m`` per pair). Without them only the contraction
        condition is returned; it bounds the spectral radius from above.

    Returns
    -------
    list of Condition
        ``"<name>: trial-to-trial spectral radius"`` (with ``spectral``) and ``"<name>: contraction"``.
    """
    omega = np.linspace(1e-3, np.pi, LEARNING_FREQUENCIES)
    weight = uncertainty.weight_at(omega)
    Q_response = np.ones_like(omega) if cutoff is None else ZeroPhaseLowPass(cutoff).response(np.exp(1j * omega))
    radii, norms = {}, {}
    lifted, responses = {}, {}

    def loop_of(plant):
        if plant not in lifted:
            loop = closed_loop(controller, uncertainty.plant(model, list(plant[0]), plant[1]))
            lifted[plant] = loop.lifted("r", n_samples)
            m = loop.B["r"].shape[1]
            both = frequency_response_matrix(loop.A, np.hstack([loop.B["r"], loop.B["n"]]), loop.C_y, omega)
            responses[plant] = {"r": both[:, :, :m], "n": both[:, :, m:]}
        return lifted[plant], responses[plant]

    for hypothesis in hypotheses:
        T_h, response_h = loop_of(hypothesis)
        QL = beta * Q @ learning_matrix(T_h, rho)
        F = response_h["r"]
        L_response = beta * np.linalg.solve(np.conj(np.swapaxes(F, 1, 2)) @ F + rho * np.eye(F.shape[2])[None],
                                            np.conj(np.swapaxes(F, 1, 2)))
        for plant in true_plants(hypothesis):
            T_p, response_p = loop_of(plant)
            M = Q - QL @ T_p
            key = (hypothesis, plant)
            if spectral:
                radii[key] = float(np.max(np.abs(np.linalg.eigvals(M))))
            norms[key] = float(np.linalg.norm(M, 2)) + _unstructured_learning_term(response_p, L_response, Q_response,
                                                                                     weight)
    worst_norm = max(norms, key=norms.get)
    as_worst = lambda key: {"hypothesis": key[0], "plant": key[1]}  # noqa: E731
    conditions = [Condition(f"{name}: contraction", "contraction", norms[worst_norm], float(contraction_bound),
                            as_worst(worst_norm), {"values": norms})]
    if spectral:
        worst_radius = max(radii, key=radii.get)
        conditions.insert(0, Condition(f"{name}: trial-to-trial spectral radius", "eigenvalue", radii[worst_radius],
                                       1.0, as_worst(worst_radius), {"values": radii}))
    return conditions


def analyse(law, uncertainty=None, points=3, contraction_bound=1.0, n_samples=None):
    """Robust-stability report of ``law`` over ``uncertainty`` (module docstring).

    Parameters
    ----------
    law : RobustPredictiveILC, SerialPredictiveILC or PredictiveILC
        * :class:`RobustPredictiveILC`: both feedback loops; the refined
          learning (every grid plant as hypothesis, true plants within
          ``residual_gain`` of it) and the fallback learning (the centre as
          hypothesis, every gain corner and delay as true plant);
        * :class:`~pilc.SerialPredictiveILC`: its feedback loop and its
          norm-optimal learning built on the design model, on every grid plant;
        * :class:`~pilc.PredictiveILC`: its feedback loop along the trial
          (the paper's trial-to-trial term is not a lifted learning
          operator and is not analysed).
    uncertainty : Uncertainty, optional
        Default: the robust law's own.
    points : int
        Gain grid points per input (3: low, middle, high).
    contraction_bound : float
        Bound of the contraction conditions.
    n_samples : int, optional
        Trial length for a :class:`~pilc.SerialPredictiveILC` (default: the
        length of the trials it has run).

    Returns
    -------
    RobustnessReport
    """
    points = as_int(points, "points", 1)
    if n_samples is not None:
        n_samples = as_int(n_samples, "n_samples", 2)
    contraction_bound = as_float(contraction_bound, "contraction_bound")
    if uncertainty is None:
        if not isinstance(law, RobustPredictiveILC):
            raise PilcTypeError("uncertainty is required unless law is a RobustPredictiveILC")
        uncertainty = law.uncertainty
    if not isinstance(uncertainty, Uncertainty):
        raise PilcTypeError(f"uncertainty must be a pilc.robust.Uncertainty, got {type(uncertainty).__name__}")
    conditions = []
    if isinstance(law, RobustPredictiveILC):
        model, T = law.model, law.n_samples
        conditions += loop_conditions("trial-1 loop", law.first_feedback.controller, model, uncertainty, points)
        conditions += loop_conditions("learning loop", law.feedback.controller, model, uncertainty, points)
        if law.refine:
            conditions += learning_conditions(
                "refined learning", law.feedback.controller, model, uncertainty, T, law.rho, law.filter_matrix(False),
                law.cutoff, uncertainty.grid(model.n_inputs, points), residual_plants(law.residual_gain),
                contraction_bound=contraction_bound)
        corners = uncertainty.grid(model.n_inputs, 2)
        conditions += learning_conditions(
            "fallback learning", law.feedback.controller, model, uncertainty, T, law.rho, law.filter_matrix(True),
            law.cutoff_fallback, [law.centre], lambda hypothesis: corners, beta=law.beta_fallback,
            contraction_bound=contraction_bound)
    elif isinstance(law, SerialPredictiveILC):
        model = law.feedback.augmented.model
        conditions += loop_conditions("feedback loop", law.feedback.controller, model, uncertainty, points)
        n_samples = law.trial_length if n_samples is None else n_samples
        if n_samples is None:
            raise PilcValueError("n_samples (the trial length) is required to analyse a SerialPredictiveILC's learning")
        conditions += _serial_learning(law, model, uncertainty, points, contraction_bound, n_samples)
    elif isinstance(law, PredictiveILC):
        conditions += loop_conditions("feedback loop", law.controller, law.augmented.model, uncertainty, points)
    else:
        raise PilcTypeError(
            f"law must be a RobustPredictiveILC, SerialPredictiveILC or PredictiveILC, got {type(law).__name__}")
    return RobustnessReport(conditions, uncertainty, points)


def _serial_learning(law, model, uncertainty, points, contraction_bound, n_samples):
    """The serial law's norm-optimal step (built on the design model's closed loop) on every grid plant."""
    if law.injection != "reference":
        return []
    from pilc.analysis import trial_operator

    radii, norms = {}, {}
    for plant in uncertainty.grid(model.n_inputs, points):
        linear = uncertainty.plant(model, list(plant[0]), plant[1])
        M = trial_operator(law, linear, n_samples)
        radii[plant] = float(np.max(np.abs(np.linalg.eigvals(M))))
        norms[plant] = float(np.linalg.norm(M, 2))
    worst_r, worst_n = max(radii, key=radii.get), max(norms, key=norms.get)
    design = (tuple(0.0 for _ in range(model.n_inputs)), 0)
    return [
        Condition("learning: trial-to-trial spectral radius", "eigenvalue", radii[worst_r], 1.0,
                  {"hypothesis": design, "plant": worst_r}, {"values": radii}),
        Condition("learning: contraction (lifted, structured part)", "contraction", norms[worst_n],
                  contraction_bound, {"hypothesis": design, "plant": worst_n}, {"values": norms}),
    ]
