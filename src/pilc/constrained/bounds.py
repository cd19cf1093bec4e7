"""Actuators that saturate, and the clipped version of a trial-domain law.

The limits themselves are :class:`pilc.lti.limits.InputConstraints`, the one
type of an input limit in pilc.

:class:`LimitedActuator` wraps a plant with an actuator that saturates in
amplitude and rate (what :class:`pilc.PerturbedPlant` does for amplitude
alone, ``input_limits=``): a law that does not know the limits winds up on
it. :class:`ClippedILC` is a trial-domain law that clips its own input.
"""

import numpy as np

from pilc._validation import as_signal
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw
from pilc._content import read_only
from pilc.laws.feedforward import TrialInputILC
from pilc.lti.limits import as_constraints
from pilc.lti.plants import FrozenPlant, as_plant

__all__ = ["LimitedActuator", "ClippedILC", "StoredInputSteps"]


class LimitedActuator(FrozenPlant):
    """A plant behind an actuator that saturates in amplitude and rate.

    ``advance(u)`` applies ``constraints.clip(u, previous)`` (plus
    ``input_disturbance`` after the actuator, when given); the law is not
    told. For amplitude limits alone :class:`pilc.PerturbedPlant`
    (``input_limits=``) does the same and runs in the compiled engine; this
    wrapper adds the rate limit and runs sample by sample. Frozen
    (:class:`~pilc.lti.plants.FrozenPlant`): ``actuator.replace(constraints=...)``
    for other limits.

    Parameters
    ----------
    plant : Plant or LTI model
    constraints : InputConstraints
    input_disturbance : array_like, shape (T, m_u), optional
        Added to the plant input after the actuator on every trial (a load
        disturbance; :func:`pilc.simulate_trials`' ``input_disturbance`` is
        added before it).

    Attributes
    ----------
    saturated : int
        Samples of the current trial at which the actuator changed its input.
    """

    _PARAMETERS = ("plant", "constraints", "input_disturbance")
    _STATE = ("_previous", "_sample", "_saturated")

    def __init__(self, plant, constraints, input_disturbance=None):
        self.plant = as_plant(plant)
        self.constraints = as_constraints(constraints, self.plant.n_inputs)
        if self.constraints is None:
            raise PilcTypeError("constraints must be a pilc.InputConstraints, got None")
        self.n_inputs, self.n_outputs = self.plant.n_inputs, self.plant.n_outputs
        self.dt = getattr(self.plant, "dt", None)
        self.input_disturbance = None
        if input_disturbance is not None:
            self.input_disturbance = read_only(as_signal(input_disturbance, "input_disturbance", self.n_inputs))
        self.reset()

    def parameters(self):
        return {"plant": self.plant, "constraints": self.constraints, "input_disturbance": self.input_disturbance}

    @property
    def saturated(self):
        return self._saturated

    def reset(self):
        self.plant.reset()
        self._previous = np.zeros(self.n_inputs)
        self._sample = 0
        self._saturated = 0

    def output(self):
        return self.plant.output()

    def advance(self, u):
        applied = self.constraints.clip(np.asarray(u, dtype=float), self._previous)
        self._saturated += int(np.any(applied != u))
        self._previous = applied
        if self.input_disturbance is not None:
            if self._sample >= self.input_disturbance.shape[0]:
                raise PilcValueError(f"the trial is longer than the {self.input_disturbance.shape[0]} samples of "
                                     "the actuator's input_disturbance")
            applied = applied + self.input_disturbance[self._sample]
        self._sample += 1
        self.plant.advance(applied)

    def __repr__(self):
        return f"LimitedActuator({self.plant!r}, {self.constraints!r})"


class StoredInputSteps:
    """Step protocol of a law that applies a stored, feasible input on every trial and learns between trials.

    Until the first update there is no stored input: the first trial applies
    the reference made feasible sample by sample (``first_input ==
    "reference"``) or zeros. The class using it sets ``constraints``,
    ``_input`` (``(T, m_u)`` or ``None``) and ``_first_input`` (the law's
    ``first_input``), and learns from ``_applied_and_errors()`` at the end
    of the trial.
    """

    def _start_trial(self):
        self._outputs, self._references, self._applied = [], [], []
        self._previous = np.zeros(self.n_inputs)

    def _step(self, p, y, r):
        if self._input is not None:
            if p >= self._input.shape[0]:
                raise PilcValueError(f"the trial is longer than the {self._input.shape[0]} samples of the stored input")
            u = self._input[p].copy()
        else:  # the reference or zeros, made feasible (a box may exclude 0)
            target = r if self._first_input == "reference" else np.zeros(self.n_inputs)
            u = self.constraints.clip(target, self._previous)
        self._previous = u
        self._outputs.append(y)
        self._references.append(r)
        self._applied.append(u)
        return u

    def _applied_and_errors(self):
        """The inputs applied this trial and the errors ``r - y``, both ``(T, channel)``."""
        return np.asarray(self._applied), np.asarray(self._references) - np.asarray(self._outputs)


class ClippedILC(StoredInputSteps, ILCLaw):
    """The clipped version of a law that updates its whole input between trials.

    Trial ``k+1`` applies ``constraints.clip_signal(law.update(u_k, e_k))``: the
    law's own update from the input actually applied, then saturated. So the
    stored input never leaves the bounds (no windup across trials), but the
    update does not know the bounds (compare the constrained norm-optimal law,
    :class:`~pilc.constrained.norm_optimal.ConstrainedNormOptimalILC`, which
    optimises over them). ``constrain(law, constraints, enforce="clip")``
    (:func:`pilc.constrained.constrain`) builds it.

    Parameters
    ----------
    law : TrialInputILC
        E.g. :class:`pilc.NormOptimalILC`, :class:`pilc.PhaseLeadILC`.
    constraints : InputConstraints

    Attributes
    ----------
    unconstrained : TrialInputILC
        ``law``, whose update this law clips (it learns through it).
    """

    _described = ("unconstrained", "constraints")
    _learned = ("_input",)

    def __init__(self, law, constraints):
        if not isinstance(law, TrialInputILC):
            raise PilcTypeError(
                f"law must be an unconstrained pilc TrialInputILC (a law with update(u, e)), got {type(law).__name__}"
            )
        super().__init__(law.n_inputs, law.n_outputs)
        self.unconstrained = law
        self.constraints = as_constraints(constraints, law.n_inputs)
        if self.constraints is None:
            raise PilcTypeError("constraints must be a pilc.InputConstraints, got None")
        self._reset()

    def _reset(self):
        self.unconstrained.reset()
        first = self.unconstrained.first_input
        self._input = None if isinstance(first, str) else self.constraints.clip_signal(first)

    @property
    def _first_input(self):
        return self.unconstrained.first_input

    def _end_trial(self, n_samples):
        self._input = self.constraints.clip_signal(self.unconstrained.update(*self._applied_and_errors()))
