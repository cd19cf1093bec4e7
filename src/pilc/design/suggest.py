"""Starting values for the predictive design from the model and a closed-loop speed.

The paper's law has five knobs that interact: the Laguerre pole ``a``, the
number of terms ``N``, the horizon ``Np``, the closed-loop pole radius
``lambda`` (``pole_radius``) and the model scaling ``alpha`` (Secs. 3-4).
:func:`suggest_design` chooses them from the design model, the sampling
interval and a settling time in seconds, following Wang (2009):

* ``pole_radius`` from the settling time ``t_s`` (2% criterion) of the
  prescribed closed loop: a pole of radius ``lambda`` decays to 2% in
  ``ln 0.02 / ln lambda`` samples, so ``lambda = 0.02^(dt / t_s)``. By default
  ``t_s`` is the model's dominant open-loop time constant (about four times
  faster than the open-loop settling, which takes about four time constants):
  a moderate loop that amplifies noise and model error far less than the
  paper's aggressive examples.
* ``a`` near the dominant closed-loop pole (Wang 2009, Sec. 3.5): ``a =
  lambda``. (The paper's pairs are close to this: ``a = 0.35`` with
  ``lambda = 0.4`` in Sec. 5, ``a = 0.6`` with ``lambda = 0.7`` in Table 1.)
* ``N`` the smallest number of terms whose design reaches the prescribed
  radius (the Laguerre expansion must be rich enough for ``K_mpc`` to reach
  the Riccati gain of (36); Wang 2009, Sec. 3.4), searched from 2 up to 32.
* ``Np`` long enough that the prediction covers three settling times and the
  Laguerre functions have decayed (``a^Np < 1e-3``), at least 20 samples.
* ``alpha = 1.1 max(1, rho(A))`` (Table 1's 1.1 for the unit-circle roots of D).

References
----------
L. Wang, *Model Predictive Control System Design and Implementation Using
MATLAB*, Springer, 2009, Chapters 3 (discrete-time MPC with Laguerre
functions) and 4 (prescribed degree of stability).
"""

from dataclasses import dataclass, field

import numpy as np

from pilc._validation import as_positive, as_weight
from pilc.errors import NotStabilisableError, PilcValueError
from pilc.lti.models import as_discrete_model, spectral_radius
from pilc.design.gains import predictive_gains
from pilc.design.internal_model import InternalModel, augment
from pilc.design.laguerre import StackedLaguerre, as_bases

__all__ = ["DesignSuggestion", "suggest_design", "dominant_time_constant"]

_MAX_TERMS = 32


@dataclass(frozen=True)
class DesignSuggestion:
    """Suggested predictive-design parameters and why each was chosen.

    Attributes
    ----------
    a, N, Np, pole_radius, alpha : float or int
        The parameters of :class:`pilc.PredictiveILC`.
    settling_time : float
        The closed-loop 2% settling time (s) the pole radius is for.
    dominant_time_constant : float
        The design model's slowest stable time constant (s).
    achieved_pole_radius : float
        Spectral radius of ``A - B K_mpc`` of the suggested design.
    reasons : dict
        One sentence per parameter.
    """

    a: float
    N: int
    Np: int
    pole_radius: float
    alpha: float
    settling_time: float
    dominant_time_constant: float
    achieved_pole_radius: float
    reasons: dict = field(default_factory=dict)

    @property
    def parameters(self):
        """``{"a", "N", "Np", "pole_radius", "alpha"}`` for :class:`pilc.PredictiveILC`."""
        return {"a": self.a, "N": self.N, "Np": self.Np, "pole_radius": self.pole_radius, "alpha": self.alpha}

    def __str__(self):
        """One line per parameter, its value to 4 significant digits (``parameters`` holds the full values)."""
        return "\n".join(f"{name} = {_rounded(value)}: {self.reasons[name]}" for name, value in self.parameters.items())


def _rounded(value):
    """An integer as it is, a float to 4 significant digits (what a reader copies into a file)."""
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{float(value):.4g}"


def dominant_time_constant(model, dt=None):
    """The slowest stable time constant ``-dt / ln |z|`` of a discrete model, in seconds.

    Poles on or outside the unit circle (integrators) are left out; a model
    with no stable pole gets ``10 dt``.

    Parameters
    ----------
    model : control.StateSpace, (A, B, C[, dt]) or DiscreteModel
    dt : float, optional
        Sampling interval, when the model does not carry one.
    """
    model = as_discrete_model(model)
    dt = _sampling_interval(model, dt)
    moduli = np.abs(np.linalg.eigvals(model.A))
    stable = moduli[(moduli < 1.0 - 1e-9) & (moduli > 0.0)]
    if stable.size == 0:
        return 10.0 * dt
    return float(-dt / np.log(stable.max()))


def _sampling_interval(model, dt):
    if dt is not None:
        return as_positive(dt, "dt")
    if isinstance(model.dt, float):
        return model.dt
    raise PilcValueError("the model has no sampling interval: give dt (seconds)")


_MAX_SUGGESTED_HORIZON = 100_000
"""Longest horizon ``Np`` :func:`suggest_design` will propose."""


def suggest_design(model, internal_model, settling_time=None, dt=None, Q=None, R=1.0):
    """Suggest ``a``, ``N``, ``Np``, ``pole_radius`` and ``alpha`` (module docstring).

    Parameters
    ----------
    model : control.StateSpace, (A, B, C[, dt]) or DiscreteModel
        Discrete design model.
    internal_model : InternalModel
        D(z) to embed.
    settling_time : float, optional
        Desired 2% settling time of the along-the-trial closed loop, in
        seconds; default the model's dominant time constant.
    dt : float, optional
        Sampling interval (seconds) when the model does not carry one.
    Q, R : optional
        The weights the design will use (output weight, input-change weight),
        for the search of ``N``.

    Returns
    -------
    DesignSuggestion

    Examples
    --------
    >>> import control, pilc
    >>> G = pilc.zoh(control.tf([1.2], [18, 9, 1]), 0.25)
    >>> s = pilc.PredictiveILC.suggest(G, pilc.InternalModel.ramp(), settling_time=2.0)
    >>> round(s.pole_radius, 3), s.a
    (0.613, 0.61)
    """
    if not isinstance(internal_model, InternalModel):
        raise PilcValueError(f"internal_model must be a pilc.InternalModel, got {type(internal_model).__name__}")
    model = as_discrete_model(model)
    dt = _sampling_interval(model, dt)
    tau = dominant_time_constant(model, dt)
    t_s = tau if settling_time is None else as_positive(settling_time, "settling_time")
    if 3 * t_s / dt > _MAX_SUGGESTED_HORIZON:
        raise PilcValueError(
            f"settling_time {t_s:.4g} s is {t_s / dt:.3g} samples at dt = {dt:g} s; the suggested horizon "
            f"(three settling times) would exceed {_MAX_SUGGESTED_HORIZON} samples: ask for a shorter settling_time"
        )
    radius = float(np.clip(0.02 ** (dt / t_s), 0.05, 0.995))
    a = float(np.floor(radius * 100) / 100)
    aug = augment(model, internal_model)
    alpha = 1.1 * max(1.0, spectral_radius(aug.A))
    Np = int(max(20, np.ceil(3 * t_s / dt), np.ceil(np.log(1e-3) / np.log(max(a, 1e-3)))))
    Q = as_weight(1.0 if Q is None else Q, aug.m_y, "Q", definite=False)
    Q_aug = aug.C.T @ Q @ aug.C
    R = as_weight(R, aug.m_u, "R", definite=True)
    chosen, achieved, failure = None, np.inf, ""
    for N in range(2, _MAX_TERMS + 1, 2):
        laguerre = StackedLaguerre(as_bases(a, N, aug.m_u))
        try:
            gains = predictive_gains(aug.A, aug.B, Q_aug, R, laguerre, Np, radius, alpha)
        except (NotStabilisableError, PilcValueError) as exc:
            failure = f" (last failure: {exc})"
            continue
        achieved = spectral_radius(aug.A - aug.B @ gains.K_mpc)
        chosen = N
        if achieved <= radius:
            break
    if chosen is None:
        raise NotStabilisableError(
            f"no predictive design reaches pole_radius {radius:.4g} (settling time {t_s:.4g} s) with up to "
            f"{_MAX_TERMS} Laguerre terms: the Riccati equation (36) has no stabilising solution; ask for a "
            "longer settling_time or embed fewer frequencies in the internal model" + failure
        )
    met = "reaches it" if achieved <= radius else f"the best found, radius {achieved:.4g}"
    reasons = {
        "pole_radius": f"a 2% settling time of {t_s:.4g} s at dt = {dt:g} s: 0.02^(dt / t_s)"
        + (" (default: the dominant time constant)" if settling_time is None else ""),
        "a": "the Laguerre pole near the dominant closed-loop pole (Wang 2009)",
        "N": f"the fewest terms whose design reaches the pole radius ({met})",
        "Np": f"three settling times, and long enough for a^Np < 1e-3 (dominant time constant {tau:.4g} s)",
        "alpha": "1.1 times the spectral radius of the augmented A (at least 1: D(z) has unit-circle roots)",
    }
    return DesignSuggestion(a, chosen, Np, radius, alpha, t_s, tau, float(achieved), reasons)
