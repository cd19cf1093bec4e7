"""Where in the uncertainty set is the plant? The gain and delay estimate from a law's own trials.

After each trial the robust law knows the input it applied ``u`` and the
output it measured ``y``; the design model ``G`` predicts the response of
every input channel. For each delay ``d`` of the set the gains are the least
squares fit of

    D(q) y = sum_j k_j D(q) (G e_j u_j)(. - d),      D(q) = 1 - q^-1,

(the difference turns steps of a slowly varying disturbance into impulses,
which hardly bias the fit), clipped into the set's gain box; the normal
equations of all trials so far are pooled. The delay with the least residual
wins; how clearly it wins is the log-likelihood ratio against the runner-up,

    evidence = n_eff log(RSS_2 / RSS_1),

with an effective sample size ``n_eff = N (1 - rho_1) / (1 + rho_1)``
corrected for the residual's lag-1 correlation ``rho_1`` (clipped to
``[0, max_correlation]``). The gains' relative standard deviation comes from
the residual variance over ``n_eff``: for a regression with AR(1) errors the
variance factor is ``(1 + rho_e rho_phi) / (1 - rho_e rho_phi)``, at most
``(1 + rho_e) / (1 - rho_e)`` (a regressor as smooth as can be), so this is
an upper bound - 1.2x the actual spread with AR(1) noise of 0.8, 2.2x with
white noise (whose difference is negatively correlated; clipped to 0) in
``tests/test_robust.py``. A pessimistic spread only makes the law fall back
to its cautious learning more often. The law uses the estimate only when
the delay is identified (evidence above a threshold) and the gains are
known to within what the analysis certified (:class:`pilc.robust.RobustPredictiveILC`).
It uses only the design model, the applied input and the measured output.

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice
Hall, 1999, ch. 7 (prediction-error estimation) and ch. 16 (model
structure selection by likelihood ratios).
"""

import numpy as np

from pilc._validation import as_float
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.models import as_discrete_model, forced_response
from pilc.robust.uncertainty import Uncertainty

__all__ = ["StructuredEstimator", "StructuredEstimate", "PLAUSIBLE_GAINS", "wide_delays"]

PLAUSIBLE_GAINS = (0.1, 10.0)
"""Gain factors a wide estimate (``bounds="wide"``) may take: a plant up to ten times weaker or stronger
than its model on each input. Beyond it a gain estimate says more about the data than about the plant."""


def wide_delays(uncertainty):
    """The delays a wide estimate considers: 0 to twice the set's largest delay plus two samples."""
    return list(range(0, 2 * uncertainty.delay[1] + 3))


class StructuredEstimate:
    """One estimate: ``gain_error`` per input, ``delay``, ``evidence``, relative ``gain_std``, ``residuals`` per delay."""

    __slots__ = ("gain_error", "delay", "evidence", "gain_std", "residuals", "correlation")

    def __init__(self, gain_error, delay, evidence, gain_std, residuals, correlation):
        self.gain_error = gain_error
        self.delay = delay
        self.evidence = evidence
        self.gain_std = gain_std
        self.residuals = residuals
        self.correlation = correlation

    @property
    def hypothesis(self):
        """``(gain_error, delay)`` as the uncertainty grid writes plants."""
        return self.gain_error, self.delay

    def to_dict(self):
        """JSON types."""
        return {"gain_error": list(self.gain_error), "delay": self.delay, "evidence": self.evidence,
                "gain_std": self.gain_std.tolist(), "residuals": {str(d): v for d, v in self.residuals.items()},
                "correlation": self.correlation}


class StructuredEstimator:
    """Least-squares gain and delay of the plant within an :class:`~pilc.robust.Uncertainty` (module docstring).

    Parameters
    ----------
    model : DiscreteModel or model
        The design model.
    uncertainty : Uncertainty
        Its gain box and delay range bound the estimate.
    max_correlation : float
        Cap on the residual's lag-1 correlation used for ``n_eff``, in [0, 1).
    bounds : {"set", "wide"}
        ``"set"`` (default): gains clipped into the set's box, delays of the
        set only. ``"wide"``: gains clipped into :data:`PLAUSIBLE_GAINS`,
        delays :func:`wide_delays` - the estimate can follow a plant that
        left the set.
    """

    def __init__(self, model, uncertainty, max_correlation=0.95, bounds="set"):
        self.model = as_discrete_model(model, name="model")
        if not isinstance(uncertainty, Uncertainty):
            raise PilcTypeError(f"uncertainty must be a pilc.robust.Uncertainty, got {type(uncertainty).__name__}")
        self.uncertainty = uncertainty
        if bounds not in ("set", "wide"):
            raise PilcValueError(f"bounds must be 'set' or 'wide', got {bounds!r}")
        self.bounds = bounds
        self._ranges = uncertainty.gain_ranges(self.model.n_inputs)
        self._delays = uncertainty.delays
        if bounds == "wide":
            self._ranges = np.tile(np.array(PLAUSIBLE_GAINS, dtype=float), (self.model.n_inputs, 1))
            self._delays = wide_delays(uncertainty)
        max_correlation = as_float(max_correlation, "max_correlation")
        if not 0.0 <= max_correlation < 1.0:
            raise PilcValueError(f"max_correlation must lie in [0, 1), got {max_correlation}")
        self.max_correlation = max_correlation
        self.reset()

    def reset(self):
        """Forget every trial."""
        m = self.model.n_inputs
        self._normal = {d: [np.zeros((m, m)), np.zeros(m), 0.0, 0] for d in self._delays}
        self.estimate = None

    @staticmethod
    def _difference(signal):
        return np.vstack([signal[:1], np.diff(signal, axis=0)])

    def update(self, inputs, outputs):
        """Add one trial (``(time, m_u)`` inputs applied, ``(time, m_y)`` outputs measured); return the estimate."""
        inputs = np.asarray(inputs, dtype=float)
        outputs = np.asarray(outputs, dtype=float)
        m_u, m_y = self.model.n_inputs, self.model.n_outputs
        if inputs.ndim != 2 or inputs.shape[1] != m_u or outputs.shape != (inputs.shape[0], m_y):
            raise PilcValueError(
                f"inputs must be (time, {m_u}) and outputs (time, {m_y}) of the same length, got "
                f"{inputs.shape} and {outputs.shape}"
            )
        n_samples = inputs.shape[0]
        per_input = []
        for j in range(m_u):
            single = np.zeros_like(inputs)
            single[:, j] = inputs[:, j]
            per_input.append(forced_response(self.model, single))
        target = self._difference(outputs).reshape(-1)
        regressors = {}
        for d, acc in self._normal.items():
            Phi = np.zeros((n_samples * m_y, m_u))
            for j in range(m_u):
                shifted = np.zeros_like(per_input[j])
                shifted[d:] = per_input[j][: n_samples - d]
                Phi[:, j] = self._difference(shifted).reshape(-1)
            regressors[d] = Phi
            acc[0] += Phi.T @ Phi
            acc[1] += Phi.T @ target
            acc[2] += target @ target
            acc[3] += target.size
        fits = {}
        for d, (normal, rhs, energy, _) in self._normal.items():
            k = np.linalg.solve(normal + 1e-12 * np.eye(m_u), rhs)
            k = np.clip(k, self._ranges[:, 0], self._ranges[:, 1])
            fits[d] = (float(energy - 2.0 * k @ rhs + k @ normal @ k), k)
        best = min(fits, key=lambda d: fits[d][0])
        ranked = sorted(value for value, _ in fits.values())
        k_best = fits[best][1]
        residual = (target - regressors[best] @ k_best).reshape(-1, m_y)
        lag1 = np.sum(residual[1:] * residual[:-1]) / max(np.sum(residual * residual), 1e-300)
        correlation = float(np.clip(lag1, 0.0, self.max_correlation))
        n_total = self._normal[best][3]
        n_eff = max(n_total * (1.0 - correlation) / (1.0 + correlation), 1.0)
        rss_best = max(ranked[0], 1e-300)
        evidence = float(n_eff * np.log(max(ranked[1], 1e-300) / rss_best)) if len(ranked) > 1 else np.inf
        covariance = rss_best / n_eff * np.linalg.inv(self._normal[best][0] + 1e-12 * np.eye(m_u))
        gain_std = np.sqrt(np.diag(covariance)) / np.maximum(k_best, 1e-12)
        self.estimate = StructuredEstimate(tuple(float(v) - 1.0 for v in k_best), int(best), evidence, gain_std,
                                           {d: value for d, (value, _) in fits.items()}, correlation)
        return self.estimate
