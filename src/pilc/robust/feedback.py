"""The free parameters of a predictive feedback, as data, and the controller they build.

A robust design (:func:`pilc.robust.design_robust`) chooses, for each of its
two along-the-trial controllers, the parameters of the paper's predictive
law (Sec. 3-4) that matter for robustness:

* ``pole_radius`` (``lambda`` of Sec. 4) - how fast the nominal loop is;
* ``R`` per input - the weight on the filtered input (eq. 15);
* ``q_error`` per output and ``q_rate`` - the state weight of (15) is
  ``Q = diag(q_error)`` on the error part of the augmented state (7) plus
  ``q_rate C_m^T C_m`` on its ``x^s`` part. With ``D = 1 - z^-1``,
  ``C_m x^s = D(q^-1) y_m`` is the output's increment, so ``q_rate`` damps
  the loop's response without slowing its integral action;
* ``obs_input``, ``obs_state`` - the observer (25) is the Kalman predictor
  with ``W = obs_input B_m B_m^T + obs_state I`` and ``V = I``: disturbances
  entering with the input (``obs_input``, the loop recovers from them fast)
  against model error spread over the state (``obs_state``); a small ``W``
  makes the observer slow and tolerant of delay;
* the internal model (``integrators``, ``harmonics`` of ``period``) and the
  Laguerre basis (``a``, ``N``), horizon ``Np`` and ``alpha``.
"""

from dataclasses import asdict, dataclass, fields
import warnings

import numpy as np

from pilc._validation import as_float, as_int
from pilc.design.internal_model import InternalModel
from pilc.design.observer import KalmanObserver
from pilc.errors import PilcTypeError, PilcValueError, PoleRadiusWarning
from pilc.laws.predictive import PredictiveILC
from pilc.lti.models import as_discrete_model

__all__ = ["FeedbackParameters"]


def _positive_tuple(value, name, allow_zero=False):
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values)):
        raise PilcValueError(f"{name} must be a number or one finite number per channel, got {value!r}")
    if np.any(values < 0) if allow_zero else np.any(values <= 0):
        bound = "non-negative" if allow_zero else "positive"
        raise PilcValueError(f"{name} must be {bound}, got {value!r}")
    return tuple(float(v) for v in values)


@dataclass(frozen=True)
class FeedbackParameters:
    """Parameters of one predictive feedback (module docstring).

    Attributes
    ----------
    pole_radius : float
        In (0, 1).
    R : tuple of float
        Per input (one value: every input).
    q_error : tuple of float
        Per output (one value: every output).
    q_rate : float
        Weight on ``C_m x^s``, >= 0.
    obs_input, obs_state : float
        Observer weights, >= 0 (not both zero).
    integrators, harmonics : int
        Internal model: ``(1 - z^-1)^integrators`` and ``harmonics`` harmonics of ``period``.
    period : int or None
        Samples; required when ``harmonics > 0``.
    a : float
    N, Np : int
    alpha : float
    """

    pole_radius: float = 0.95
    R: tuple = (1.0,)
    q_error: tuple = (1.0,)
    q_rate: float = 0.0
    obs_input: float = 0.01
    obs_state: float = 1e-6
    integrators: int = 1
    harmonics: int = 0
    period: object = None
    a: float = 0.7
    N: int = 16
    Np: int = 200
    alpha: float = 1.1

    def __post_init__(self):
        radius = as_float(self.pole_radius, "pole_radius")
        if not 0.0 < radius < 1.0:
            raise PilcValueError(f"pole_radius must satisfy 0 < pole_radius < 1, got {radius}")
        object.__setattr__(self, "pole_radius", radius)
        object.__setattr__(self, "R", _positive_tuple(self.R, "R"))
        object.__setattr__(self, "q_error", _positive_tuple(self.q_error, "q_error", allow_zero=True))
        for name in ("q_rate", "obs_input", "obs_state"):
            value = as_float(getattr(self, name), name)
            if value < 0:
                raise PilcValueError(f"{name} must be non-negative, got {value}")
            object.__setattr__(self, name, value)
        if self.obs_input == 0 and self.obs_state == 0:
            raise PilcValueError("obs_input and obs_state must not both be zero (the observer needs W != 0)")
        object.__setattr__(self, "integrators", as_int(self.integrators, "integrators", 0))
        object.__setattr__(self, "harmonics", as_int(self.harmonics, "harmonics", 0))
        if self.harmonics and self.period is None:
            raise PilcValueError("period (samples) is required with harmonics > 0")
        if self.period is not None:
            object.__setattr__(self, "period", as_int(self.period, "period", 2))
        a = as_float(self.a, "a")
        if not 0.0 <= a < 1.0:
            raise PilcValueError(f"a (Laguerre scaling factor) must satisfy 0 <= a < 1, got {a}")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "N", as_int(self.N, "N", 1))
        object.__setattr__(self, "Np", as_int(self.Np, "Np", 1))
        object.__setattr__(self, "alpha", as_float(self.alpha, "alpha"))

    def internal_model(self):
        """D(z) of these parameters."""
        if self.harmonics == 0:
            return InternalModel(integrators=self.integrators)
        return InternalModel.periodic(self.period, self.harmonics, integrators=self.integrators)

    def state_weight(self, model):
        """The augmented-state weight of (15) for ``model`` (module docstring)."""
        model = as_discrete_model(model)
        n1, m_y = model.n_states, model.n_outputs
        gamma = self.internal_model().degree
        q_error = self._per_channel(self.q_error, m_y, "q_error")
        weight = np.zeros((n1 + gamma * m_y,) * 2)
        weight[n1 : n1 + m_y, n1 : n1 + m_y] = np.diag(q_error)
        weight[:n1, :n1] += self.q_rate * model.C.T @ model.C
        return weight

    def observer(self, model):
        """The Kalman predictor design of (25) for ``model``."""
        model = as_discrete_model(model)
        W = self.obs_input * model.B @ model.B.T + self.obs_state * np.eye(model.n_states)
        return KalmanObserver(W, 1.0)

    def build(self, model):
        """The :class:`~pilc.PredictiveILC` of these parameters on ``model``.

        A missed pole radius (finite ``N``, ``Np``) is not an error here: the
        robust analysis looks at the loop actually built.
        """
        model = as_discrete_model(model, name="model")
        R = np.diag(self._per_channel(self.R, model.n_inputs, "R"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PoleRadiusWarning)
            return PredictiveILC(model, self.internal_model(), a=self.a, N=self.N, Np=self.Np,
                                 state_weight=self.state_weight(model), R=R, pole_radius=self.pole_radius,
                                 alpha=self.alpha, observer=self.observer(model))

    @staticmethod
    def _per_channel(values, n, name):
        if len(values) == 1:
            return np.full(n, values[0])
        if len(values) != n:
            raise PilcValueError(f"{name} has {len(values)} values, the model needs 1 or {n}")
        return np.asarray(values)

    def replace(self, **changes):
        """A copy with some parameters changed."""
        return FeedbackParameters(**{**asdict(self), **changes})

    def to_dict(self):
        """JSON types."""
        data = asdict(self)
        data["R"], data["q_error"] = list(self.R), list(self.q_error)
        return data

    @classmethod
    def from_dict(cls, data):
        """Read :meth:`to_dict`'s output."""
        if not isinstance(data, dict):
            raise PilcTypeError(f"FeedbackParameters need a dict, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise PilcValueError(f"unknown FeedbackParameters key(s) {sorted(unknown)}; allowed: {sorted(known)}")
        return cls(**data)

    def describe(self):
        """JSON types (stored with results)."""
        return self.to_dict()
