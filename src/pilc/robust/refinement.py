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

__all__ = ["StructuredEstimator", "StructuredEstimate", "PLAUSIBLE_GAINS", "wide_delays", "ResponseEstimator",
           "ResponseEstimate", "markov_parameters"]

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


# The plant's response from the trials ------------------------------------------------------------------------

RESPONSE_DECAYS = (0.8, 0.85, 0.9, 0.93, 0.95, 0.97, 0.98, 0.99, 0.995)
"""Decays of the TC kernel :class:`ResponseEstimator` chooses from (slow plants need the last)."""

RESPONSE_SCALES = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)
"""Prior variances of the deviation from the prior mean, relative to the prior mean's largest squared Markov
parameter (per entry)."""

RESPONSE_NOISE = (1e-10, 1e-8, 1e-6, 1e-4, 1e-2, 1.0)
"""Noise variances tried without a known noise, relative to the mean square of the prior mean's residual."""

RESPONSE_SIGMAS = 3.0
"""Standard deviations in the frequency-response bound of :meth:`ResponseEstimate.bound`."""


def markov_parameters(model, n_lags):
    """``h_k = C A^(k-1) B``, ``k = 1 .. n_lags``: shape ``(n_lags, m_y, m_u)``."""
    model = as_discrete_model(model, name="model")
    h = np.zeros((n_lags, model.n_outputs, model.n_inputs))
    X = model.B
    for k in range(n_lags):
        h[k] = model.C @ X
        X = model.A @ X
    return h


class ResponseEstimate:
    """The plant's Markov parameters over one trial, estimated from the law's trials, with their uncertainty.

    Attributes
    ----------
    posterior : pilc.robust.identification.MarkovPosterior
        Mean ``markov`` (``(T, m_y, m_u)``) and covariance.
    prior_mean : ndarray
        The Markov parameters the estimate shrinks towards (the learning
        model's hypothesis).
    differences : int
        Trial-to-trial differences pooled.
    prefilter : {"none", "difference"}
        The noise model that won (:meth:`ResponseEstimator.estimate`).
    """

    def __init__(self, posterior, prior_mean, differences, prefilter="none"):
        self.posterior = posterior
        self.prior_mean = prior_mean
        self.differences = differences
        self.prefilter = prefilter

    @property
    def markov(self):
        """The estimated ``h_1 .. h_T``, shape ``(T, m_y, m_u)``."""
        return self.posterior.markov

    def response(self, omega):
        """``G_hat(e^{jw}) = sum_k h_k e^{-jwk}``, shape ``(len(omega), m_y, m_u)``."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        lags = np.arange(1, self.markov.shape[0] + 1)
        return np.einsum("wk,kij->wij", np.exp(-1j * np.outer(omega, lags)), self.markov)

    def bound(self, omega, sigmas=RESPONSE_SIGMAS):
        """``sigmas`` posterior standard deviations of ``||G(e^{jw}) - G_hat(e^{jw})||_F`` (the trial's ``T`` lags).

        ``G`` is the plant's response truncated to the trial, the part a
        trial of ``T`` samples can see. The variance of every entry is the
        quadratic form of the posterior covariance with ``e^{-jwk}``; the
        Frobenius norm bounds the largest singular value.
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        n_lags, m_y, m_u = self.markov.shape
        covariance = self.posterior.covariance
        total = np.zeros(omega.size)
        phases = np.exp(-1j * np.outer(omega, np.arange(1, n_lags + 1)))
        for j in range(m_u):
            block = covariance[j::m_u, j::m_u]
            total += np.real(np.einsum("wk,kl,wl->w", np.conj(phases), block, phases))
        return sigmas * np.sqrt(np.maximum(total, 0.0) * m_y)

    def to_dict(self):
        """JSON types: the hyperparameters and the number of differences (not the parameters)."""
        p = self.posterior
        return {"differences": self.differences, "prefilter": self.prefilter, "kernel": p.kernel, "decay": p.decay, "scale": p.scale, "noise_variance": p.noise_variance,
                "rows": p.rows}


class ResponseEstimator:
    """The plant's Markov parameters over the trial from the law's own trials (issue 21: the model may be wrong).

    The plant starts every trial from the same state and meets the same
    repeating disturbance, so the difference of two trials is the plant's
    response to the difference of their inputs, exactly,

        y_k - y_{k-1} = sum_{l=1}^{T} h_l (u_k - u_{k-1})(. - l) + (n_k - n_{k-1}),

    whatever the initial state and the repeating disturbance. Every
    difference so far is pooled into the normal equations of the ``T``
    Markov parameters; :func:`pilc.robust.identification.tc_posterior`
    shrinks them towards a prior mean (the learning model's hypothesis: with
    little data the estimate stays there) with the TC kernel and gives their
    posterior covariance. The feedback makes the input depend on earlier
    noise only (the plant is strictly proper), so with white noise the
    regressors are uncorrelated with the current noise; coloured noise
    biases the estimate. It uses only the applied inputs and the measured
    outputs.

    Parameters
    ----------
    n_inputs, n_outputs : int
    n_samples : int
        Trial length ``T`` (the Markov parameters estimated).
    noise_std : float or array_like, optional
        Expected measurement noise (the difference has twice its variance);
        ``None`` or 0: the noise variance is chosen from a grid relative to the
        residual (:data:`RESPONSE_NOISE`).

    References
    ----------
    T. Chen, H. Ohlsson and L. Ljung, "On the estimation of transfer
    functions, regularizations and Gaussian processes - revisited",
    Automatica 48(8), 2012.
    """

    def __init__(self, n_inputs, n_outputs, n_samples, noise_std=None):
        self.n_inputs, self.n_outputs, self.n_samples = int(n_inputs), int(n_outputs), int(n_samples)
        noise = 0.0 if noise_std is None else float(np.max(np.atleast_1d(np.asarray(noise_std, dtype=float))))
        self.noise_variance = 2.0 * noise**2  # the difference of two trials
        self.reset()

    def reset(self):
        """Forget every trial."""
        p = self.n_samples * self.n_inputs
        # Two noise models, two sets of normal equations: the trial differences as they are, and differenced
        # once more along the trial.
        self._statistics = {prefilter: [np.zeros((p, p)), np.zeros((p, self.n_outputs)), 0.0]
                            for prefilter in ("none", "difference")}
        self._rows = 0
        self._previous = None
        self.differences = 0

    def update(self, inputs, outputs):
        """Add one trial (``(T, m_u)`` applied inputs, ``(T, m_y)`` measured outputs).

        Returns the energy ``||u_k - u_{k-1}||^2`` of the input difference it added (0 on the first trial).
        """
        from pilc.robust.identification import _regressor

        inputs = np.asarray(inputs, dtype=float)
        outputs = np.asarray(outputs, dtype=float)
        if inputs.shape != (self.n_samples, self.n_inputs) or outputs.shape != (self.n_samples, self.n_outputs):
            raise PilcValueError(f"inputs must be ({self.n_samples}, {self.n_inputs}) and outputs ({self.n_samples}, "
                                 f"{self.n_outputs}), got {inputs.shape} and {outputs.shape}")
        added = 0.0
        if self._previous is not None:
            du, dy = inputs - self._previous[0], outputs - self._previous[1]
            added = float(np.sum(du**2))
            for prefilter, acc in self._statistics.items():
                if prefilter == "difference":
                    du, dy = StructuredEstimator._difference(du), StructuredEstimator._difference(dy)
                Phi = _regressor(du, self.n_samples)
                acc[0] += Phi.T @ Phi
                acc[1] += Phi.T @ dy
                acc[2] += float(np.sum(dy**2))
            self._rows += self.n_samples
            self.differences += 1
        self._previous = (inputs.copy(), outputs.copy())
        return added

    def estimate(self, prior_mean):
        """The :class:`ResponseEstimate` shrunk towards ``prior_mean`` (``(T, m_y, m_u)`` Markov parameters), or
        ``None`` before two trials.

        Two noise models compete: white noise on the trial difference
        (measurement noise), or on its difference along the trial as well
        (a disturbance that drifts from trial to trial, whose difference is
        far from white); ``D(q) = 1 - q^-1`` on both sides keeps ``h``, and
        its lifted matrix has determinant 1, so the two marginal likelihoods
        compare directly and the larger wins.
        """
        from pilc.robust.identification import tc_posterior

        if self.differences == 0:
            return None
        prior_mean = np.asarray(prior_mean, dtype=float)
        theta0 = prior_mean.transpose(0, 2, 1).reshape(-1, self.n_outputs)
        level = max(float(np.max(prior_mean**2)), 1e-300)
        best = None
        for prefilter, (gram, cross, energy) in self._statistics.items():
            residual = float(energy - 2.0 * np.sum(theta0 * cross) + np.sum(theta0 * (gram @ theta0)))
            mean_square = max(residual / (self._rows * self.n_outputs), 1e-30 * energy / self._rows, 1e-300)
            # Relative to the residual, and around the expected noise when one is stated (differenced once more,
            # white noise of variance s^2 has 2 s^2 at lag 0: the upper end of that grid).
            variances = [mean_square * f for f in RESPONSE_NOISE]
            if self.noise_variance > 0:
                variances += [self.noise_variance * f for f in (1.0, 2.0, 4.0, 8.0)]
            posterior = tc_posterior(gram, cross, energy, self._rows, self.n_inputs, RESPONSE_DECAYS,
                                     [level * s for s in RESPONSE_SCALES], variances, prior_mean, ("tc", "di"))
            if best is None or posterior.nll < best[0].nll:
                best = (posterior, prefilter)
        return ResponseEstimate(best[0], prior_mean, self.differences, best[1])
