"""From one recorded trial to a model and an uncertainty set: experiment, Markov parameters, ERA, error bound.

1. **The experiment** - :class:`IdentificationTrial` runs one trial on the
   machine with a safe low-gain integral feedback around ``u = r`` (or
   ``u = 0``) and a random binary excitation of bounded amplitude added to
   the input: ``u = r + k_i sum (r - y) + x``, ``|x| <= amplitude``. It is a
   :class:`~pilc.laws.LinearILCLaw`, so the step API runs it on hardware and the
   engine in simulation; ``inputs`` of the result is the record to identify
   from.
2. **Markov parameters** - the first ``n_lags`` impulse-response matrices
   ``h_1 .. h_m`` by regularised least squares with the tuned/correlated
   ("TC") kernel of Chen, Ohlsson and Ljung (2012): prior covariance
   ``c lambda^max(k, l)`` between lags ``k`` and ``l`` of one input, the
   hyperparameters ``(lambda, c, sigma^2)`` chosen by maximising the marginal
   likelihood on a grid. The plain least-squares estimate
   (``method="least_squares"``, python-control's :func:`control.markov`) is
   kept for comparison: with 160 samples and 60 lags of a 2x2 plant it fits
   240 parameters to 320 numbers and its variance swamps the small late
   Markov parameters (``docs/robustness.md`` has the measured errors).
3. **Realisation** - python-control's ERA (:func:`control.eigensys_realization`,
   Juang and Pappa 1985) for each candidate order on the Markov parameters of
   the first ``fit_fraction`` of the trial; the order with the least
   relative output error on the rest (held out) wins, unstable realisations
   are rejected; the model of that order is then refitted on the whole trial.
4. **The error bound** - the output multiplicative error of the model seen
   on the held-out samples: ``|Y - Y_hat| / |Y_hat|`` per DFT bin (Hann
   window), its largest value over ``smoothing`` neighbouring bins, times
   ``factor``, made non-decreasing in frequency and at least ``floor``: the
   ``weight`` of an :class:`~pilc.robust.Uncertainty` with the given gain and
   delay ranges. It is an estimate from a short window, not a guarantee: on
   the robot (61 held-out samples) it lies below the model's true error at
   1% of the frequencies, by at most 7% (docs/robustness.md; a ratio of
   sums smoothed over 5 bins lay below at 24%, by up to 3.6x). The residual
   includes the measurement noise, so the bound is pessimistic where the
   plant's response is small; ``noise_correction`` subtracts the noise's
   expected spectrum (known ``noise_std``) before dividing.

References
----------
T. Chen, H. Ohlsson and L. Ljung, "On the estimation of transfer functions,
regularizations and Gaussian processes - revisited", Automatica 48(8), 2012.

J.-N. Juang and R. S. Pappa, "An eigensystem realization algorithm for modal
parameter identification and model reduction", J. Guidance, Control and
Dynamics 8(5), 1985.
"""

import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.ndimage

from pilc._validation import as_choice, as_finite_array, as_float, as_int, as_per_item
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import LinearILCLaw
from pilc.laws.description import LTIController, TrialPlan
from pilc.lti.models import DiscreteModel, forced_response, spectral_radius
from pilc.robust.uncertainty import Uncertainty

__all__ = ["IdentificationTrial", "Identification", "identify", "markov_estimate", "tc_posterior", "MarkovPosterior",
           "era_model", "IDENTIFICATION_METHODS"]

IDENTIFICATION_METHODS = ("tc", "least_squares")
"""How :func:`markov_estimate` estimates the Markov parameters."""


class IdentificationTrial(LinearILCLaw):
    """One identification trial: a safe integral loop around ``u = r`` with a bounded random binary excitation.

    ``u(p) = base(p) + k_i sum_{q < p} (r(q) - y(q)) + x(p)`` with ``base = r``
    (a plant with inner loops of DC gain I, like the robot's joints) or 0,
    and ``x`` a random binary sequence of levels ``+-amplitude`` held for
    ``hold`` samples (seeded). The same excitation is applied on every trial.

    Parameters
    ----------
    n_channels : int
        Inputs = outputs.
    n_samples : int
        Trial length.
    amplitude : float or sequence of float
        Excitation amplitude per input, > 0 (the input limit it respects
        beyond ``base`` and the integral term).
    hold : int
        Samples each excitation level is held (1: white; larger: more
        low-frequency power).
    integral_gain : float
        ``k_i >= 0`` per sample; keep it far below the plant's bandwidth.
    base : {"reference", "zeros"}
    seed : int

    Attributes
    ----------
    excitation : ndarray, shape (n_samples, n_channels)
    """

    _described = ("amplitude", "hold", "integral_gain", "base", "seed")

    def __init__(self, n_channels, n_samples, amplitude=0.05, hold=1, integral_gain=0.02, base="reference", seed=0):
        n_channels = as_int(n_channels, "n_channels", 1)
        self.n_samples = as_int(n_samples, "n_samples", 2)
        self.amplitude = as_per_item(amplitude, "amplitude", n_channels)
        if not np.all(np.isfinite(self.amplitude)) or np.any(self.amplitude <= 0):
            raise PilcValueError(f"amplitude must be positive and finite, got {amplitude!r}")
        self.hold = as_int(hold, "hold", 1)
        self.integral_gain = as_float(integral_gain, "integral_gain")
        if self.integral_gain < 0:
            raise PilcValueError(f"integral_gain must be non-negative, got {self.integral_gain}")
        self.base = as_choice(base, "base", ("reference", "zeros"))
        self.seed = as_int(seed, "seed", 0)
        rng = np.random.default_rng(self.seed)
        levels = rng.choice([-1.0, 1.0], size=(-(-self.n_samples // self.hold), n_channels))
        self.excitation = np.repeat(levels, self.hold, axis=0)[: self.n_samples] * self.amplitude
        super().__init__(n_channels, n_channels)
        m = n_channels
        eye, zero = np.eye(m), np.zeros((m, m))
        D = np.hstack([zero, eye if self.base == "reference" else zero, eye])
        self._controller = LTIController(eye.copy(), np.hstack([-eye, eye, zero]), np.zeros((m, m)),
                                         self.integral_gain * eye, D, np.zeros((0, m)), np.zeros((0, 3 * m)), m)

    def _reset(self):
        pass

    def _plan(self, n_samples):
        if n_samples is not None and n_samples != self.n_samples:
            raise PilcValueError(f"the excitation has {self.n_samples} samples, the trial {n_samples}")
        return TrialPlan(self._controller, self.excitation)

    def _learn(self, record):
        pass


def require_excitation(inputs, n_lags):
    """Refuse an input that is not persistently exciting of order ``n_lags`` (every channel).

    An input is persistently exciting of order ``n`` when the matrix of its
    windows ``[u(t-1), ..., u(t-n)]`` over the whole windows of the record
    (``t >= n``, so the start from rest does not count) has full rank: full
    column rank ``n m_u`` when there are that many windows, otherwise full
    row rank (a short record whose lags the regularised estimate still
    resolves). Rank is numerical rank (singular values above ``max(shape)
    eps`` times the largest), so a constant, a zero or a repeated channel is
    refused while any input with random or broadband content passes.

    Parameters
    ----------
    inputs : ndarray, shape (time, m_u)
    n_lags : int
    """
    n_samples, m_u = inputs.shape
    rows = n_samples - n_lags
    if rows < 1:
        raise PilcValueError(f"inputs: {n_samples} samples hold no whole window of n_lags={n_lags} lags")
    windows = np.hstack([inputs[n_lags - k : n_samples - k] for k in range(1, n_lags + 1)])
    needed = min(rows, n_lags * m_u)
    rank = int(np.linalg.matrix_rank(windows))
    if rank < needed:
        raise PilcValueError(
            f"inputs are not persistently exciting of order n_lags={n_lags}: their {rows} windows have rank {rank}, "
            f"need {needed} (a constant, zero or repeated input identifies nothing); excite the plant with a "
            "varying input, e.g. pilc.robust.IdentificationExcitation, or use fewer lags"
        )


def _regressor(inputs, n_lags):
    """Rows ``t``: ``[u(t-1), ..., u(t-n_lags)]`` (zero before the trial), shape ``(T, n_lags m_u)``."""
    n_samples, m_u = inputs.shape
    Phi = np.zeros((n_samples, n_lags * m_u))
    for k in range(1, min(n_lags, n_samples - 1) + 1):
        Phi[k:, (k - 1) * m_u : k * m_u] = inputs[: n_samples - k]
    return Phi


def markov_estimate(inputs, outputs, n_lags, method="tc", noise_std=None, decays=(0.8, 0.85, 0.9, 0.93, 0.95, 0.97, 0.98),
                    scales=(1e-3, 1e-2, 1e-1, 1.0)):
    """Markov parameters ``h_1 .. h_n_lags`` from one record (module docstring, step 2).

    Parameters
    ----------
    inputs : ndarray, shape (time, m_u)
    outputs : ndarray, shape (time, m_y)
    n_lags : int
    method : {"tc", "least_squares"}
    noise_std : float, optional
        Known measurement noise: the candidate noise variances are
        ``sigma^2 (1, 4, 16)``; otherwise the least-squares residual variance
        times ``(1/4, 1, 4)``.
    decays, scales : sequence of float
        Grids of the TC kernel's ``lambda`` (in (0, 1)) and ``c`` (> 0).

    Returns
    -------
    h : ndarray, shape (n_lags, m_y, m_u)
    info : dict
        The chosen hyperparameters (``tc``).
    """
    inputs = as_finite_array(inputs, "inputs", (None, None), text="shaped (time, m_u)")
    outputs = as_finite_array(outputs, "outputs", (inputs.shape[0], None), text=f"shaped ({inputs.shape[0]}, m_y)")
    n_lags = as_int(n_lags, "n_lags", 1)
    method = as_choice(method, "method", IDENTIFICATION_METHODS)
    n_samples, m_u = inputs.shape
    m_y = outputs.shape[1]
    if method == "least_squares":
        H = np.asarray(control.markov(outputs.T, inputs.T, n_lags + 1))
        H = H.reshape(m_y, m_u, n_lags + 1)
        return np.moveaxis(H, 2, 0)[1:].copy(), {"method": "least_squares"}
    Phi = _regressor(inputs, n_lags)
    if noise_std is not None:
        variances = [float(noise_std) ** 2 * f for f in (1.0, 4.0, 16.0)]
    else:
        theta, *_ = np.linalg.lstsq(Phi, outputs, rcond=None)
        residual = float(np.mean((outputs - Phi @ theta) ** 2)) * n_samples / max(n_samples - Phi.shape[1], 1)
        variances = [max(residual, 1e-300) * f for f in (0.25, 1.0, 4.0)]
    posterior = tc_posterior(Phi.T @ Phi, Phi.T @ outputs, float(np.sum(outputs**2)), n_samples, m_u, decays,
                             scales, variances)
    h = posterior.markov
    return h, {"method": "tc", "decay": posterior.decay, "scale": posterior.scale,
               "noise_variance": posterior.noise_variance}


def _tc_factor(decay, n_lags, m_u):
    """``F`` with ``F F^T = P``, the TC kernel ``P[(k, i), (l, j)] = decay^max(k, l) [i = j]`` (lag-major order).

    ``decay^max(k, l)`` is the covariance of ``x_k = sum_{q >= k} w_q`` with independent ``w_q`` of variance
    ``decay^q - decay^(q + 1)`` (the last: ``decay^n``), so ``F = U diag(sqrt(var w))`` with ``U`` the upper
    triangle of ones - exact, with no eigenvalue problem of a nearly singular kernel.
    """
    powers = decay ** np.arange(1, n_lags + 1, dtype=float)
    variances = powers - np.append(powers[1:], 0.0)
    F = np.triu(np.ones((n_lags, n_lags))) * np.sqrt(variances)[None, :]
    return np.kron(F, np.eye(m_u))


@dataclass(frozen=True)
class MarkovPosterior:
    """The TC estimate of :func:`tc_posterior`: mean and covariance of the Markov parameters.

    Attributes
    ----------
    markov : ndarray, shape (n_lags, m_y, m_u)
        Posterior mean ``h_1 .. h_n``.
    covariance : ndarray, shape (n_lags m_u, n_lags m_u)
        Posterior covariance of one output's parameters (the same for every
        output: they share the regressor and the prior), lag-major like
        :func:`markov_estimate`'s regressor.
    decay, scale, noise_variance : float
        The hyperparameters of the largest marginal likelihood.
    rows : int
        Data rows the estimate rests on.
    nll : float
        ``-2 log`` marginal likelihood (without the constant) at the chosen hyperparameters.
    kernel : str
        The chosen kernel (``"tc"`` or ``"di"``).
    """

    markov: np.ndarray
    covariance: np.ndarray
    decay: float
    scale: float
    noise_variance: float
    rows: int
    nll: float = float("nan")
    kernel: str = "tc"


def tc_posterior(gram, cross, energy, n_rows, m_u, decays, scales, noise_variances, prior_mean=None, kernels=("tc",)):
    """Regularised least squares of Markov parameters with the TC kernel, from sufficient statistics.

    The model is ``Y = Phi theta + E`` with ``E`` white of variance ``s^2``
    and the prior ``theta ~ N(theta_0, c P_lambda)`` (TC kernel, Chen, Ohlsson
    and Ljung 2012); ``(lambda, c, s^2)`` maximise the marginal likelihood
    on the grid. Only ``Phi^T Phi``, ``Phi^T Y`` and ``||Y||^2`` are needed,
    so records (trials) are pooled by adding them, and the work is a
    ``p x p`` eigenvalue problem per decay (``p = n_lags m_u``) whatever the
    number of rows: with ``F F^T = P`` and ``F^T Phi^T Phi F = V diag(s) V^T``
    the residual of the prior mean ``R = Y - Phi theta_0`` gives

        -2 log p(Y) = sum_i [log(c s_i + s^2) ...] + (||R||^2 - sum_i g_i^2 / (s_i + s^2 / c)) / s^2

    (``g = V^T F^T Phi^T R``, per output), the posterior mean
    ``theta_0 + F V diag(1 / (s_i + s^2 / c)) g`` and covariance
    ``s^2 F V diag(1 / (s_i + s^2 / c)) V^T F^T``.

    Parameters
    ----------
    gram : ndarray, shape (p, p)
        ``Phi^T Phi`` (regressor of :func:`markov_estimate`, lag-major).
    cross : ndarray, shape (p, m_y)
        ``Phi^T Y``.
    energy : float
        ``||Y||_F^2``.
    n_rows : int
        Rows of ``Phi`` (samples of all records).
    m_u : int
    decays, scales, noise_variances : sequence of float
        The hyperparameter grid (``scales`` multiply the kernel).
    prior_mean : ndarray, shape (n_lags, m_y, m_u), optional
        ``theta_0`` (default 0).
    kernels : sequence of {"tc", "di"}
        Kernels the marginal likelihood chooses from: ``"tc"`` (above: a
        smooth, decaying impulse response) and ``"di"``, the diagonal kernel
        ``decay^k [k = l]`` (decaying, with no smoothness: an oscillation such
        as a resonance the prior mean misplaces).

    Returns
    -------
    MarkovPosterior
    """
    p, m_y = cross.shape
    n_lags = p // m_u
    theta0 = (np.zeros((p, m_y)) if prior_mean is None
              else np.asarray(prior_mean, dtype=float).transpose(0, 2, 1).reshape(p, m_y))
    rhs = cross - gram @ theta0
    residual_energy = max(float(energy - 2.0 * np.sum(theta0 * cross) + np.sum(theta0 * (gram @ theta0))), 0.0)
    best = None
    for kernel, decay in ((k, d) for k in kernels for d in decays):
        if kernel == "tc":
            F = _tc_factor(decay, n_lags, m_u)
        elif kernel == "di":
            F = np.diag(np.repeat(decay ** (0.5 * np.arange(1, n_lags + 1, dtype=float)), m_u))
        else:
            raise PilcValueError(f"kernels must name 'tc' or 'di', got {kernel!r}")
        s, V = np.linalg.eigh(F.T @ gram @ F)
        s = np.maximum(s, 0.0)
        g = V.T @ (F.T @ rhs)
        for scale in scales:
            for variance in noise_variances:
                shrink = 1.0 / (s + variance / scale)
                log_det = n_rows * math.log(variance) + float(np.sum(np.log1p(scale * s / variance)))
                quadratic = (residual_energy - float(np.sum(g**2 * shrink[:, None]))) / variance
                nll = quadratic + m_y * log_det
                if best is None or nll < best[0]:
                    best = (nll, decay, scale, variance, F, V, shrink, g, kernel)
    nll, decay, scale, variance, F, V, shrink, g, kernel = best
    FV = F @ V
    theta = theta0 + FV @ (shrink[:, None] * g)
    covariance = variance * (FV * shrink[None, :]) @ FV.T
    markov = theta.reshape(n_lags, m_u, m_y).transpose(0, 2, 1)
    return MarkovPosterior(markov, covariance, float(decay), float(scale), float(variance), int(n_rows), float(nll),
                           kernel)


def era_model(h, order, dt=True):
    """ERA realisation (python-control) of order ``order`` from Markov parameters ``h`` (``(m, m_y, m_u)``)."""
    order = as_int(order, "order", 1)
    m, m_y, m_u = h.shape
    rows = (m + 1) // 2 - 1
    if order > min(rows * m_y, rows * m_u):
        raise PilcValueError(f"order must be at most {min(rows * m_y, rows * m_u)} with {m} Markov parameters, got {order}")
    data = np.concatenate([np.zeros((1, m_y, m_u)), h], axis=0).transpose(1, 2, 0)
    system, _ = control.eigensys_realization(data, order, m=rows, n=rows, dt=True)
    return DiscreteModel(np.asarray(system.A), np.asarray(system.B), np.asarray(system.C), dt)


def _error_bound(model, inputs, outputs, held_out, omega, factor, floor, smoothing, noise_std):
    predicted = forced_response(model, inputs)
    residual, reference = (outputs - predicted)[held_out], predicted[held_out]
    n = residual.shape[0]
    window = np.hanning(n)[:, None]
    numerator = np.sum(np.abs(np.fft.rfft(residual * window, axis=0)) ** 2, axis=1)
    if noise_std is not None:
        noise_power = float(noise_std) ** 2 * np.sum(window**2) * residual.shape[1]
        numerator = np.maximum(numerator - noise_power, 0.0)
    denominator = np.sum(np.abs(np.fft.rfft(reference * window, axis=0)) ** 2, axis=1)
    # The ratio per bin, then its maximum over neighbouring bins: a ratio of sums over several bins lets
    # the output's large low-frequency bins hide the error next to them.
    relative = scipy.ndimage.maximum_filter1d(np.sqrt(numerator / np.maximum(denominator, 1e-300)), smoothing)
    bins = 2.0 * np.pi * np.fft.rfftfreq(n)  # rad/sample; the last bin is below pi when n is odd
    bound = factor * np.maximum.accumulate(np.interp(omega, bins, relative))
    return np.maximum(bound, floor)


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    model : DiscreteModel
    uncertainty : Uncertainty
    order : int
    held_out_error : dict
        ``order -> relative output error on the held-out samples`` (``None``: unstable).
    markov : dict
        The Markov estimate's hyperparameters.
    """

    model: DiscreteModel
    uncertainty: Uncertainty
    order: int
    held_out_error: dict
    markov: dict = field(default_factory=dict)

    def to_dict(self):
        """JSON types: the model matrices, the uncertainty and the selection."""
        return {"model": {"A": self.model.A.tolist(), "B": self.model.B.tolist(), "C": self.model.C.tolist(),
                          "dt": self.model.dt},
                "uncertainty": self.uncertainty.to_dict(), "order": self.order,
                "held_out_error": {str(k): v for k, v in self.held_out_error.items()}, "markov": self.markov}


def identify(inputs, outputs, dt=True, *, fit_fraction=0.724, n_lags=60, orders=(8, 10, 12, 14, 16, 18), method="tc",
             gain=(0.7, 1.3), delay=(0, 2), noise_std=None, omega=None, factor=2.0, floor=0.01, smoothing=3,
             noise_correction=False):
    """A model and an :class:`~pilc.robust.Uncertainty` from one recorded trial (module docstring).

    Parameters
    ----------
    inputs : array_like, shape (time, m_u)
        The applied input of the identification trial.
    outputs : array_like, shape (time, m_y)
        The measured output.
    dt : float or True
        Sampling interval of the model.
    fit_fraction : float
        Share of the trial fitted (the rest is held out), in (0, 1); the
        default is the robot's first 160 of 221 samples.
    n_lags : int
        Markov parameters estimated.
    orders : sequence of int
        Candidate model orders.
    method : {"tc", "least_squares"}
        Markov estimate (:func:`markov_estimate`).
    gain, delay : optional
        The structured part of the returned set (not identified here: the
        robust law estimates it from its own trials).
    noise_std : float, optional
        Known measurement noise (hyperparameter grid, the set's ``noise_std``,
        the noise correction).
    omega : array_like, optional
        Frequencies of the bound.
    factor, floor : float
        Safety factor (> 0) and smallest value (>= 0) of the bound.
    smoothing : int
        The bound at a DFT bin is the largest ratio over this many neighbouring bins.
    noise_correction : bool
        Subtract the expected noise spectrum from the residual's (needs ``noise_std``).

    Returns
    -------
    Identification
    """
    inputs = as_finite_array(inputs, "inputs", (None, None), text="shaped (time, m_u)")
    outputs = as_finite_array(outputs, "outputs", (inputs.shape[0], None), text=f"shaped ({inputs.shape[0]}, m_y)")
    fit_fraction = as_float(fit_fraction, "fit_fraction")
    if not 0.0 < fit_fraction < 1.0:
        raise PilcValueError(f"fit_fraction must lie in (0, 1), got {fit_fraction}")
    n_lags = as_int(n_lags, "n_lags", 2)
    if isinstance(orders, (str, bytes)) or np.ndim(orders) != 1:
        raise PilcTypeError(f"orders must be a sequence of model orders, got {orders!r}")
    orders = [as_int(order, "orders", 1) for order in orders]
    if not orders:
        raise PilcValueError("orders must name at least one model order")
    factor, floor = as_float(factor, "factor"), as_float(floor, "floor")
    if factor <= 0 or floor < 0:
        raise PilcValueError(f"factor must be positive and floor non-negative, got {factor}, {floor}")
    smoothing = as_int(smoothing, "smoothing", 1)
    if noise_std is not None:
        noise_std = as_float(noise_std, "noise_std", minimum=0.0)
    Uncertainty(gain=gain, delay=delay, noise_std=noise_std, omega=omega)  # checked now; the weight comes last
    if noise_correction and noise_std is None:
        raise PilcValueError("noise_correction needs noise_std")
    n_samples = inputs.shape[0]
    n_fit = int(round(fit_fraction * n_samples))
    if n_fit <= n_lags or n_samples - n_fit < 8:
        raise PilcValueError(
            f"fit_fraction {fit_fraction} leaves {n_fit} samples to fit {n_lags} lags and {n_samples - n_fit} to "
            "validate; need more than n_lags to fit and at least 8 held out"
        )
    fit, held_out = slice(0, n_fit), slice(n_fit, n_samples)
    require_excitation(inputs[fit], n_lags)
    if not np.any(outputs[held_out]):
        raise PilcValueError("outputs are zero over the held-out part of the trial: there is no response to "
                             "validate a model on")
    h_fit, _ = markov_estimate(inputs[fit], outputs[fit], n_lags, method, noise_std)
    errors, best = {}, None
    for order in orders:
        candidate = era_model(h_fit, order, dt)
        if spectral_radius(candidate.A) >= 1.0:
            errors[order] = None
            continue
        predicted = forced_response(candidate, inputs)
        errors[order] = float(np.linalg.norm((outputs - predicted)[held_out]) / np.linalg.norm(outputs[held_out]))
        if best is None or errors[order] < best[0]:
            best = (errors[order], order, candidate)
    if best is None:
        raise PilcValueError(f"every candidate order {orders} gave an unstable model; try other orders or more lags")
    _, order, fitted = best
    omega = np.linspace(1e-3, np.pi, 200) if omega is None else np.asarray(omega, dtype=float)
    weight = _error_bound(fitted, inputs, outputs, held_out, omega, factor, floor, smoothing,
                          noise_std if noise_correction else None)
    h_all, info = markov_estimate(inputs, outputs, n_lags, method, noise_std)
    model = era_model(h_all, order, dt)
    if spectral_radius(model.A) >= 1.0:
        model = fitted
    uncertainty = Uncertainty(gain=gain, delay=delay, weight=weight, omega=omega, noise_std=noise_std)
    return Identification(model, uncertainty, order, errors, info)
