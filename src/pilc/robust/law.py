"""Robust predictive ILC: feedback on in every trial, a model feedforward on trial 1, learning to the noise floor.

Built for a plant known only to lie in an :class:`~pilc.robust.Uncertainty`
set (issue 12). Along every trial a predictive feedback runs (the paper's
law as on its first trial, Sec. 3-4) with the learned signal ``w_k`` added
to the reference it tracks (the serial architecture):

* **trial 1** - the feedback ``K_1`` (designed for a small worst-case first
  trial error over the set, :func:`pilc.robust.design_robust`) and the model
  feedforward ``w_1 = argmin ||r - T_1 (r + w)||^2 + rho_0 ||w||^2`` on the
  nominal closed loop ``T_1``: the reference is known before trial 1, so the
  feedback only has to remove what the model got wrong;
* **after each trial** - the plant's place in the set, ``(k_hat, d_hat)``,
  is estimated from the trial's input and output
  (:class:`~pilc.robust.StructuredEstimator`). When the delay is identified
  and the gains are known to within ``residual_gain`` (three standard
  deviations), the learning model is the design model with those gains and
  delay; otherwise the centre of the set with a smaller gain
  ``beta_fallback`` and filter ``cutoff_fallback`` (the fallback);
* **trials 2, 3, ...** - the feedback ``K_2`` (designed for disturbance
  rejection at low noise amplification) and
  ``w_k = w_base + v_k``, where ``w_base`` is the model feedforward on the
  ``K_2`` loop of the learning model and

      v_{k+1} = Q (v_k + gamma_k L e_k),    L = (T^T T + rho I)^{-1} T^T,

  the norm-optimal step on that loop in a zero-phase filter ``Q`` of cutoff
  ``cutoff``, with the decreasing gain ``gamma_k`` of
  :class:`~pilc.robust.DecreasingGain` (:mod:`pilc.robust.learning`).

The law is linear along the trial (:class:`~pilc.laws.LinearILCLaw`): each trial
is its feedback controller and the feedforward ``w_k``, so the compiled
engine runs it; the estimate and the learning happen between trials and use
only the design model, the reference, the applied inputs and the measured
outputs. :func:`pilc.robust.analyse` says whether a law of this kind is
robust over a set, and where it is not.
"""

import math

import numpy as np

from pilc._validation import as_choice, as_float, as_signal
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import LinearILCLaw
from pilc.laws.description import TrialPlan, TrialRecord
from pilc.laws.predictive import PredictiveILC
from pilc.robust.learning import (DecreasingGain, checked_learning_weights, learning_matrix, lifted_low_pass,
                                  model_feedforward)
from pilc.lti.filters import ZeroPhaseLowPass
from pilc.lti.models import spectral_radius
from pilc.robust.loops import closed_loop, frequency_response_matrix
from pilc.robust.refinement import ResponseEstimator, StructuredEstimator, markov_parameters
from pilc.robust.uncertainty import Uncertainty

__all__ = ["RobustPredictiveILC", "LearningModel", "EVIDENCE_MIN"]

EVIDENCE_MIN = 2.0 * math.log(100.0)
"""Default log-likelihood ratio the best delay needs over the runner-up (odds of 100:1, squared)."""

GAIN_QUANTUM = 1e-4
"""Estimated gain errors are rounded to this before a learning model is built on them: far below their
own uncertainty, and the model then does not change with the rounding of the data (the feedforward on
it solves a problem regularised by only ``rho0``)."""


def _reference_feedforward(controller):
    """The controller with its feedforward columns replaced by the reference's: ``f`` is added to ``r``."""
    m_y = controller.n_outputs
    return controller.with_feedforward(controller.B[:, m_y : 2 * m_y], controller.D[:, m_y : 2 * m_y])


class LearningModel:
    """The learning operators on one hypothesis of the plant (``K_2`` closed around it).

    Attributes
    ----------
    hypothesis : (tuple, int)
        ``(gain_error, delay)`` of the learning model.
    fallback : bool
        Whether this is the fallback (centre of the set, reduced gain).
    T : ndarray
        Lifted closed loop ``w -> y`` on the hypothesis.
    L : ndarray
        Learning matrix (times ``beta_fallback`` for the fallback).
    Q : ndarray
        Lifted robustness filter.
    band : ndarray
        ``P_B = T Q L``: the part of an error the learning removes.
    floor : float
        Expected in-band energy of the measurement noise (the prior of ``F``).
    dof : float
        Degrees of freedom of the in-band energy.
    cutoff : float or None
        Cutoff of ``Q`` (``None``: no filter).
    response : dict or None
        For a learning model on the plant's response estimated from the
        trials (:meth:`RobustPredictiveILC.response_learning_model`): its
        order, the contraction estimate and the estimate's hyperparameters;
        ``None`` for a model of the set.
    """

    def __init__(self, hypothesis, fallback, T, L, Q, band, floor, dof, cutoff=None, response=None):
        self.hypothesis = hypothesis
        self.fallback = fallback
        self.T, self.L, self.Q, self.band = T, L, Q, band
        self.floor, self.dof = floor, dof
        self.cutoff, self.response = cutoff, response


class _Learner:
    """What one run (one noise seed) has learnt: estimate, learning model, ``v``, gain."""

    def __init__(self, law):
        self.law = law
        self.estimator = (StructuredEstimator(law.model, law.uncertainty, bounds=law.estimate) if law.refine
                          else None)
        self.response = (ResponseEstimator(law.model.n_inputs, law.model.n_outputs, law.n_samples,
                                           law.uncertainty.noise_std) if law.refine_response else None)
        self.response_model = None
        self.response_energy = 0.0
        self.gain = None
        self.learning = None
        self.structured = None
        self.base = None
        self.v = None
        self.previous = None
        self.log = []
        # The safeguard's memory: E of every trial, the best learning trial's v, the learning gain's factor.
        self.energies = []
        self.best = None
        self.scale = 1.0
        self.since_revert = 0

    def learn(self, inputs, outputs, first):
        law = self.law
        errors = (law.reference - outputs).reshape(-1)
        entry = {"trial": len(self.log) + 1}
        hypothesis, fallback = law.centre, True
        if self.estimator is not None:
            estimate = self.estimator.update(inputs, outputs)
            entry["estimate"] = estimate.to_dict()
            if estimate.evidence >= law.evidence_min and 3.0 * float(np.max(estimate.gain_std)) <= law.residual_gain:
                # Quantised: the learning model must not depend on the rounding of the data (engine vs steps).
                gains = tuple(round(g / GAIN_QUANTUM) * GAIN_QUANTUM for g in estimate.gain_error)
                hypothesis, fallback = (gains, estimate.delay), False
        self.energies.append(float(errors @ errors))
        self.since_revert += 1
        new_difference = 0.0 if self.response is None else self.response.update(inputs, outputs)
        if first:
            self.learning = self.structured = law.learning_model(hypothesis, fallback)
            self.base = law.base_feedforward(self.learning).reshape(-1)
            self.v = np.zeros_like(self.base)
            self.gain = law.new_gain(self.learning)
            self.previous = None
        else:
            applied = self.v
            energy = float(errors @ errors)
            if self.best is None or energy < self.best[0]:
                self.best = (energy, applied.copy())
            if law.safeguard and self._growing(energy):
                # E grew on two trials in a row: back to the best input so far, with half the learning gain.
                self.scale *= 0.5
                self.v = self.best[1].copy()
                self.previous = None
                self.since_revert = 0
                if isinstance(self.gain, DecreasingGain):
                    self.gain.reset()
                    self.gain.prior_floor = self.learning.floor
                entry.update(safeguard=True, scale=self.scale, energy=energy)
                entry.update(hypothesis=[list(self.learning.hypothesis[0]), self.learning.hypothesis[1]],
                             fallback=self.learning.fallback)
                self.log.append(entry)
                return (self.base + self.v).reshape(law.reference.shape)
            changed = self._changed(hypothesis, fallback)
            if changed:
                self.structured = law.learning_model(hypothesis, fallback)
            if self.response is not None and self.response.differences and (
                    changed or new_difference > 0.01 * self.response_energy):
                # New information (a difference with at least 1% of the input energy seen so far) or a new prior.
                self.response_model = law.response_learning_model(self.response, self.structured)
                entry["response"] = None if self.response_model is None else self.response_model.response
            self.response_energy += new_difference
            chosen = self.response_model if self.response_model is not None else self.structured
            if chosen is not self.learning:
                self.learning = chosen
                if isinstance(self.gain, DecreasingGain):
                    self.gain.prior_floor = self.learning.floor
            model = self.learning
            prediction_error = None
            if self.previous is not None:
                previous_errors, change = self.previous
                predicted = previous_errors - model.T @ change
                prediction_error = float(np.sum((model.band @ (errors - predicted)) ** 2))
            band = float(np.sum((model.band @ errors) ** 2))
            gamma = self.gain(band, prediction_error) if callable(self.gain) else self.gain
            gamma *= self.scale
            v_next = model.Q @ (self.v + gamma * (model.L @ errors))
            self.previous = (errors, v_next - self.v)
            self.v = v_next
            entry.update(gamma=gamma, band=band, prediction_error=prediction_error)
        entry.update(hypothesis=[list(self.learning.hypothesis[0]), self.learning.hypothesis[1]],
                     fallback=self.learning.fallback, from_response=self.learning.response is not None)
        self.log.append(entry)
        return (self.base + self.v).reshape(law.reference.shape)

    def _growing(self, energy):
        """Whether ``E`` grew on the last two trials since the last return to the best input.

        Grew: by more than the law's ``growth_tolerance`` (a noisy ``E`` at its floor fluctuates).
        """
        e, factor = self.energies, 1.0 + self.law.growth_tolerance
        return self.since_revert >= 3 and e[-1] > factor * e[-2] and e[-2] > factor * e[-3]

    def _changed(self, hypothesis, fallback):
        old_gains, old_delay = self.structured.hypothesis
        if fallback != self.structured.fallback or hypothesis[1] != old_delay:
            return True
        return float(np.max(np.abs(np.subtract(hypothesis[0], old_gains)))) > self.law.refine_tol


class RobustPredictiveILC(LinearILCLaw):
    """Robust predictive ILC (module docstring).

    Parameters
    ----------
    first_feedback : PredictiveILC
        ``K_1``, the trial-1 feedback (its own learning term is not used).
    feedback : PredictiveILC
        ``K_2``, the feedback of trials 2, 3, ...; the same design model as ``K_1``.
    reference : array_like, shape (time, m_y)
        The reference of every trial (known before trial 1).
    uncertainty : Uncertainty
        The set the plant is assumed to lie in (bounds the estimate; its
        ``noise_std`` is the prior of the noise floor, 0 if not given).
    cutoff : float or None
        Cutoff (fraction of Nyquist) of the robustness filter ``Q`` with a
        refined learning model; ``None``: no filter.
    cutoff_fallback : float or None
        The same for the fallback learning model.
    beta_fallback : float
        Learning gain factor of the fallback, in (0, 1].
    rho : float
        Regularisation of the learning step (``L``), > 0.
    rho0 : float
        Regularisation of the model feedforward, > 0.
    refine : bool
        Estimate the plant's gain and delay after each trial; ``False``
        always uses the fallback.
    residual_gain : float
        Largest relative gain uncertainty (3 sigma) with which a refined
        estimate is used, > 0; the analysis certifies the learning for plants
        within this of the estimate.
    evidence_min : float
        Log-likelihood ratio the estimated delay needs (:data:`EVIDENCE_MIN`).
    refine_tol : float
        A new estimate replaces the learning model when a gain moves by more than this.
    learning_gain : "decreasing" or float
        :class:`DecreasingGain` (default), or a constant gain in (0, 1].
    estimate : {"set", "wide"}
        Where the gain/delay estimate may land (:class:`~pilc.robust.StructuredEstimator`'s
        ``bounds``): inside the set (default, the stored designs), or
        ``"wide"``: gains in :data:`pilc.robust.refinement.PLAUSIBLE_GAINS`
        and delays up to twice the set's largest plus two, so that the
        learning model can follow a plant that left the set.
    safeguard : bool
        When ``E`` grows on two trials in a row, return to the input of the
        best learning trial so far (``v = 0`` if trial 1 was best) and halve
        the learning gain (every later step is scaled by ``0.5`` per return).
        Grew means by more than ``3 sqrt(2 / (T m_y))`` of the previous ``E``
        when the set expects noise (its chi-square spread at the floor), 1%
        without.
        Off by default (the stored designs); :func:`pilc.robust.tune` turns it on.
    refine_response : bool
        Also estimate the plant's response over the trial from the trials
        (:class:`~pilc.robust.refinement.ResponseEstimator`) and learn on a
        realisation of it when that learns more of the spectrum than the
        set's learning model (:meth:`response_learning_model`); off by
        default, :func:`pilc.robust.tune` turns it on.
    response_contraction : float
        The contraction estimate, in (0, 1), the learning on the estimated
        response must reach.

    Attributes
    ----------
    model : DiscreteModel
        The design model.
    first_feedforward : ndarray
        ``w_1``.
    log : list of dict
        Per learning update (single runs): estimate, hypothesis used,
        ``gamma``, in-band energy.
    """

    _described = ("first_feedback", "feedback", "uncertainty", "cutoff", "cutoff_fallback", "beta_fallback", "rho",
                  "rho0", "refine", "residual_gain", "evidence_min", "refine_tol", "learning_gain", "estimate", "safeguard",
                  "refine_response", "response_contraction")
    _learned = ("_seen_inputs", "_seen_outputs")
    """What :meth:`state` saves: the applied inputs and measured outputs of every trial so far,
    ``(trial, [seed,] time, channel)``. The learning (estimate, hypothesis, ``v``, gain) is a deterministic
    function of them, so :meth:`load_state` replays it."""

    def __init__(self, first_feedback, feedback, reference, uncertainty, cutoff=0.35, cutoff_fallback=0.3,
                 beta_fallback=0.5, rho=1e-2, rho0=1e-8, refine=True, residual_gain=0.05,
                 evidence_min=EVIDENCE_MIN, refine_tol=0.01, learning_gain="decreasing", estimate="set",
                 safeguard=False, refine_response=False, response_contraction=0.9):
        for name, value in (("first_feedback", first_feedback), ("feedback", feedback)):
            if not isinstance(value, PredictiveILC):
                raise PilcTypeError(f"{name} must be a pilc.PredictiveILC, got {type(value).__name__}")
        model, other = feedback.augmented.model, first_feedback.augmented.model
        if not (model.A.shape == other.A.shape and np.array_equal(model.A, other.A)
                and np.array_equal(model.B, other.B) and np.array_equal(model.C, other.C)):
            raise PilcValueError("first_feedback and feedback must be designed on the same model")
        if not isinstance(uncertainty, Uncertainty):
            raise PilcTypeError(f"uncertainty must be a pilc.robust.Uncertainty, got {type(uncertainty).__name__}")
        uncertainty.gain_ranges(model.n_inputs)  # raises if the set has gain ranges for other inputs
        self.reference = as_signal(reference, "reference", model.n_outputs)
        self.cutoff = self._cutoff(cutoff, "cutoff")
        self.cutoff_fallback = self._cutoff(cutoff_fallback, "cutoff_fallback")
        self.rho, self.rho0, self.residual_gain, self.beta_fallback = checked_learning_weights(
            rho, rho0, residual_gain, beta_fallback)
        self.evidence_min = as_float(evidence_min, "evidence_min")
        self.refine_tol = as_float(refine_tol, "refine_tol")
        if self.refine_tol < 0:
            raise PilcValueError(f"refine_tol must be non-negative, got {self.refine_tol}")
        if not isinstance(refine, bool):
            raise PilcTypeError(f"refine must be True or False, got {refine!r}")
        self.refine = refine
        if isinstance(learning_gain, str):
            as_choice(learning_gain, "learning_gain", ("decreasing",))
        else:
            gain = as_float(learning_gain, "learning_gain")
            if not 0.0 < gain <= 1.0:
                raise PilcValueError(f"learning_gain must be 'decreasing' or a number in (0, 1], got {learning_gain!r}")
            learning_gain = gain
        self.learning_gain = learning_gain
        self.estimate = as_choice(estimate, "estimate", ("set", "wide"))
        if not isinstance(safeguard, bool):
            raise PilcTypeError(f"safeguard must be True or False, got {safeguard!r}")
        self.safeguard = safeguard
        if not isinstance(refine_response, bool):
            raise PilcTypeError(f"refine_response must be True or False, got {refine_response!r}")
        self.refine_response = refine_response
        self.response_contraction = as_float(response_contraction, "response_contraction")
        if not 0.0 < self.response_contraction < 1.0:
            raise PilcValueError(f"response_contraction must lie in (0, 1), got {self.response_contraction}")
        self.first_feedback, self.feedback, self.uncertainty = first_feedback, feedback, uncertainty
        self.model = model
        super().__init__(model.n_inputs, model.n_outputs)
        n_samples, m_y = self.reference.shape
        self.n_samples = n_samples
        self._noise_std = uncertainty.noise_for(m_y)
        # What "E grew" means for the safeguard: three standard deviations of a chi-square energy of the
        # trial's T m_y noise samples when noise is expected, else 1%.
        self.growth_tolerance = (3.0 * math.sqrt(2.0 / (n_samples * m_y)) if np.any(self._noise_std > 0) else 0.01)
        self._controllers = (_reference_feedforward(first_feedback.controller),
                             _reference_feedforward(feedback.controller))
        nominal = closed_loop(first_feedback.controller, model).lifted("r", n_samples)
        self.first_feedforward = model_feedforward(nominal, self.reference, self.rho0)
        self._filters = {}
        self._models = {}
        self.centre = uncertainty.centre(model.n_inputs)
        self._reset()

    @staticmethod
    def _cutoff(value, name):
        if value is None:
            return None
        value = as_float(value, name)
        if not 0.0 < value < 1.0:
            raise PilcValueError(f"{name} must be a fraction of Nyquist in (0, 1) or None, got {value}")
        return value

    # Learning models -------------------------------------------------------
    def filter_matrix(self, fallback=False):
        """The lifted robustness filter ``Q`` (of ``cutoff_fallback`` for the fallback)."""
        return self._filter(self.cutoff_fallback if fallback else self.cutoff)

    def learning_model(self, hypothesis, fallback=False):
        """The :class:`LearningModel` of the plant ``hypothesis = (gain_error, delay)``."""
        gains, delay = hypothesis
        key = (tuple(round(float(g), 12) for g in gains), int(delay), bool(fallback))
        cached = self._models.get(key)
        if cached is not None:
            return cached
        plant = self.uncertainty.plant(self.model, list(gains), int(delay))
        cutoff = self.cutoff_fallback if fallback else self.cutoff
        model = self._learning_on(plant, (tuple(float(g) for g in gains), int(delay)), bool(fallback), cutoff)
        self._models[key] = model
        return model

    def _filter(self, cutoff):
        if cutoff not in self._filters:
            self._filters[cutoff] = lifted_low_pass(cutoff, self.n_samples, self.n_outputs)
        return self._filters[cutoff]

    def _learning_on(self, plant, hypothesis, fallback, cutoff, response=None, loop=None):
        loop = closed_loop(self.feedback.controller, plant) if loop is None else loop
        T = loop.lifted("r", self.n_samples)
        noise_map = np.eye(T.shape[0]) + loop.lifted("n", self.n_samples)
        L = learning_matrix(T, self.rho)
        if fallback:
            L = self.beta_fallback * L
        Q = self._filter(cutoff)
        band = T @ Q @ L
        scale = np.tile(self._noise_std, self.n_samples)
        floor = float(np.sum((band @ noise_map * scale) ** 2))
        gram = band.T @ band
        dof = float(np.trace(gram) ** 2 / max(np.sum(gram * gram), 1e-300))
        return LearningModel(hypothesis, fallback, T, L, Q, band, floor, dof, cutoff, response)

    def response_learning_model(self, estimator, structured):
        """A :class:`LearningModel` on the plant's response estimated from the trials, or ``None``.

        1. **The estimate** - the Markov parameters of the trial
           (:meth:`ResponseEstimator.estimate <pilc.robust.refinement.ResponseEstimator.estimate>`),
           shrunk towards those of ``structured``'s hypothesis, and their
           bound ``b(w)`` (three posterior standard deviations).
        2. **A realisation** - ERA (:func:`pilc.robust.era_model`) of order
           ``n_h + i m_u``, ``i = 0, 1, 2, 4`` (``n_h``: the hypothesis'
           states): of those stable whose ``K_2`` loop grows less than 1e6-fold along the trial, the one with the least
           relative bound
           ``W(w) = (b(w) + ||G_era - G_hat||_F) / sigma_min(G_era)`` summed
           over frequency (capped at 10 per frequency). ``W`` is the output
           multiplicative error of the realisation that the estimate allows.
        3. **The filter** - the highest cutoff of
           :data:`pilc.robust.tune.TUNE_CUTOFFS` at or above ``structured``'s
           whose contraction (:func:`pilc.robust.analysis.learning_conditions`:
           exact on the realisation, plus the small-gain term of ``W``) is at
           most ``response_contraction``, by bisection (the contraction grows
           with the cutoff). ``W`` counts only where the filter passes
           (``|Q| >= 1e-3``): where it does not, the learning leaves the error
           to the feedback, which ran on the plant in the recorded trials.

        The contraction is an estimate, not a certificate: the bound is a
        posterior one (its prior a TC kernel around the hypothesis), and the
        frequency-domain term assumes a long trial. The safeguard
        (``safeguard=True``) still watches every trial.
        """
        from pilc.robust.analysis import LEARNING_FREQUENCIES, learning_conditions
        from pilc.robust.identification import era_model
        from pilc.robust.tune import TUNE_CUTOFFS

        gains, delay = structured.hypothesis
        prior_plant = self.uncertainty.plant(self.model, list(gains), int(delay))
        estimate = estimator.estimate(markov_parameters(prior_plant, self.n_samples))
        if estimate is None:
            return None
        omega = np.linspace(1e-3, np.pi, LEARNING_FREQUENCIES)
        bound = estimate.bound(omega)
        response = estimate.response(omega)
        m_u = self.model.n_inputs
        limit = min(((self.n_samples + 1) // 2 - 1) * self.model.n_outputs, ((self.n_samples + 1) // 2 - 1) * m_u)
        best = None
        for order in sorted({min(prior_plant.n_states + i * m_u, limit) for i in (0, 1, 2, 4)}):
            try:
                realised = era_model(estimate.markov, order, self.model.dt)
            except (PilcValueError, np.linalg.LinAlgError, ValueError):
                continue
            # Unstable, or growing more than 1e6-fold along the trial in K_2's loop: no learning model (a loop
            # slightly unstable along a finite trial, as the plant's own may be, is a finite lifted map).
            if (spectral_radius(realised.A) >= 1.0
                    or self.n_samples * math.log(closed_loop(self.feedback.controller, realised).radius) > math.log(1e6)):
                continue
            G = frequency_response_matrix(realised.A, realised.B, realised.C, omega)
            gap = np.linalg.norm(G - response, axis=(1, 2))
            smallest = np.linalg.svd(G, compute_uv=False)[:, -1]
            weight = (bound + gap) / np.maximum(smallest, 1e-300)
            score = float(np.sum(np.minimum(weight, 10.0)))
            if best is None or score < best[0]:
                best = (score, order, realised, weight)
        if best is None:
            return None
        _, order, realised, weight = best
        loop = closed_loop(self.feedback.controller, realised)
        nominal = (tuple(0.0 for _ in range(m_u)), 0)
        floor = -1.0 if structured.cutoff is None else structured.cutoff
        candidates = sorted(c for c in TUNE_CUTOFFS if c >= floor)
        values = {}

        def contraction(cutoff):
            if cutoff not in values:
                passband = np.abs(ZeroPhaseLowPass(cutoff).response(np.exp(1j * omega))) >= 1e-3
                unc = Uncertainty(weight=np.where(passband, weight, 0.0), omega=omega)
                try:
                    values[cutoff] = learning_conditions("response learning", self.feedback.controller, realised, unc,
                                                         self.n_samples, self.rho, self._filter(cutoff), cutoff,
                                                         [nominal], lambda h: [h], spectral=False)[0].value
                except np.linalg.LinAlgError:
                    values[cutoff] = np.inf
            return values[cutoff]

        low, high, chosen = 0, len(candidates) - 1, None
        while low <= high:
            middle = (low + high) // 2
            if contraction(candidates[middle]) <= self.response_contraction:
                chosen, low = candidates[middle], middle + 1
            else:
                high = middle - 1
        if chosen is None:
            return None
        info = {"order": order, "cutoff": chosen, "contraction": values[chosen], "estimate": estimate.to_dict(),
                "contractions": {str(c): v for c, v in sorted(values.items())}}
        return self._learning_on(realised, structured.hypothesis, False, chosen, info, loop)

    def base_feedforward(self, learning):
        """``w_base``: the model feedforward on the ``K_2`` loop of ``learning`` (of the design model for the fallback)."""
        if learning.fallback:
            T = closed_loop(self.feedback.controller, self.model).lifted("r", self.n_samples)
        else:
            T = learning.T
        return model_feedforward(T, self.reference, self.rho0)

    def new_gain(self, learning):
        """A fresh learning gain for a run whose learning model is ``learning``."""
        if self.learning_gain == "decreasing":
            return DecreasingGain(prior_floor=learning.floor, dof=max(learning.dof, 1.0))
        return self.learning_gain

    # LinearILCLaw -----------------------------------------------------------
    def _reset(self):
        self._learners = []
        self._feedforward = self.first_feedforward
        self._seen_inputs = self._seen_outputs = None

    def load_state(self, state):
        """Continue from a :meth:`~pilc.laws.base.ILCLaw.state` of a law with the same parameters.

        The saved trials are learnt from again, in order, which rebuilds the
        estimate, the learning model, ``v`` and the learning gain exactly.
        """
        super().load_state(state)
        inputs, outputs, n_trials = self._seen_inputs, self._seen_outputs, self.trials_completed
        stored = 0 if inputs is None else inputs.shape[0]
        if (inputs is None) != (outputs is None) or stored != n_trials or (
                n_trials and inputs.shape[:-1] != outputs.shape[:-1]):
            self.reset()
            raise PilcValueError(f"state holds {stored} trial(s) of inputs and outputs for trials_completed={n_trials}; "
                                 "it must come from RobustPredictiveILC.state()")
        self._reset()
        for k in range(n_trials):
            self.trials_completed = k
            self._learn(TrialRecord(outputs[k], self.reference, inputs[k], np.zeros(outputs[k].shape[:-1] + (0,))))
        self.trials_completed = n_trials

    @property
    def log(self):
        """The learning log of a single run (the first seed of a batched one)."""
        return self._learners[0].log if self._learners else []

    @property
    def learned_signal(self):
        """``w`` of the next trial, ``(time, m_y)`` (``(seed, time, m_y)`` after a batched run)."""
        return np.array(self._feedforward, copy=True)

    def _plan(self, n_samples):
        if n_samples is not None and n_samples != self.n_samples:
            raise PilcValueError(f"the law was built for a reference of {self.n_samples} samples, the trial has {n_samples}")
        controller = self._controllers[0 if self.trials_completed == 0 else 1]
        return TrialPlan(controller, self._feedforward)

    def _learn(self, record):
        reference = np.asarray(record.reference)
        if reference.shape != self.reference.shape or not np.allclose(reference, self.reference, rtol=0, atol=1e-12):
            raise PilcValueError("the trial's reference differs from the reference the law was built for")
        first = self.trials_completed == 0
        outputs, inputs = np.asarray(record.outputs), np.asarray(record.inputs)
        if outputs.ndim == 2:
            outputs, inputs = outputs[None], inputs[None]
            batched = False
        else:
            batched = True
        if first:
            self._learners = [_Learner(self) for _ in range(outputs.shape[0])]
        elif len(self._learners) != outputs.shape[0]:
            raise PilcValueError(f"the law learnt {len(self._learners)} run(s) at once, this record has {outputs.shape[0]}")
        learned = np.stack([learner.learn(inputs[s], outputs[s], first) for s, learner in enumerate(self._learners)])
        self._feedforward = learned if batched else learned[0]
        seen = np.asarray(record.inputs, dtype=float)[None], np.asarray(record.outputs, dtype=float)[None]
        if first:
            self._seen_inputs, self._seen_outputs = seen
        else:
            self._seen_inputs = np.concatenate([self._seen_inputs, seen[0]])
            self._seen_outputs = np.concatenate([self._seen_outputs, seen[1]])
