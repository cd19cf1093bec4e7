"""Learning through a closed loop: the lifted operators and a learning gain that decreases to the noise floor.

With the feedback ``K`` closed around a model of the plant, the lifted map
from the learned signal ``w`` (added to the reference) to the output is
``T`` (:meth:`pilc.robust.ClosedLoop.lifted`). The robust law learns

    w_{k+1} = Q (w_k + gamma_k L e_k),     L = (T^T T + rho I)^{-1} T^T,

the norm-optimal step (Amann, Owens and Rogers 1996) on the closed loop,
inside a zero-phase robustness filter ``Q`` (Bristow, Tharayil and Alleyne
2006, eq. 5), with a gain ``gamma_k`` in (0, 1] from :class:`DecreasingGain`.
Because ``||Q||_2 <= 1``, ``Q (I - gamma L T)`` is a convex combination of
``Q`` and ``Q (I - L T)``: if the latter is a contraction on every plant of
the set, so is every step with ``gamma <= 1``.

Why a decreasing gain
---------------------
Measured errors carry noise that does not repeat. A learning step of gain
``gamma`` removes a fraction ``gamma`` of the repeating in-band error and
injects ``gamma`` times the trial's noise (propagated through ``T L``) into
the next trial's input. With ``V_k`` the expected energy of the repeating
in-band error left and ``F`` the in-band energy of the noise, the next
trial's expected in-band energy is ``(1 - gamma)^2 V_k + gamma^2 F``, least
for

    gamma_k = V_k / (V_k + F),      V_{k+1} = (1 - gamma_k) V_k,

the Kalman filter of a constant (the repeating error) observed in noise:
``gamma ~ 1`` while the error is far above the noise, ``gamma_k ~ 1/k``
(averaging the trials) once it is at the noise floor, so ``E_k`` tends to
the floor itself, not to ``(1 + ||T L||^2)`` times it as with a constant
gain. This is the optimal learning gain sequence of stochastic ILC (Saab
2001; Butcher, Karimi and Longchamp 2008) and the iteration-domain Kalman
filter of Ahn, Moore and Chen (2006), reduced to one scalar per trial.
:class:`DecreasingGain` estimates ``V`` from the measured in-band energy,
restarts it when the error stops following its prediction (a plant that
differs from the learning model), and estimates ``F`` from the trial-to-trial
prediction errors (prior: the noise the designer expects).

References
----------
N. Amann, D. H. Owens and E. Rogers, "Iterative learning control for
discrete-time systems with exponential rate of convergence", IEE Proc.
Control Theory Appl. 143(2), 1996.

D. A. Bristow, M. Tharayil and A. G. Alleyne, "A survey of iterative
learning control", IEEE Control Systems Magazine 26(3), 2006.

S. S. Saab, "A discrete-time stochastic learning control algorithm", IEEE
Trans. Automatic Control 46(6), 2001.

M. Butcher, A. Karimi and R. Longchamp, "A statistical analysis of certain
iterative learning control algorithms", Int. J. Control 81(1), 2008.

H.-S. Ahn, K. L. Moore and Y. Chen, "Kalman filter-augmented iterative
learning control on the iteration domain", Proc. American Control
Conference, 2006.
"""

import math

import numpy as np

from pilc._validation import as_float, as_int
from pilc.errors import PilcValueError
from pilc.lti.filters import ZeroPhaseLowPass

__all__ = ["lifted_low_pass", "learning_matrix", "model_feedforward", "DecreasingGain", "checked_learning_weights"]


def checked_learning_weights(rho, rho0, residual_gain, beta_fallback):
    """``(rho, rho0, residual_gain, beta_fallback)`` as floats, or one error naming the bad one.

    ``rho``, ``rho0`` and ``residual_gain`` must be positive, ``beta_fallback``
    in ``(0, 1]`` (the robust law, its design and :func:`pilc.tune` take them alike).
    """
    for name, value in (("rho", rho), ("rho0", rho0), ("residual_gain", residual_gain)):
        if as_float(value, name) <= 0:
            raise PilcValueError(f"{name} must be positive, got {value}")
    beta_fallback = as_float(beta_fallback, "beta_fallback")
    if not 0.0 < beta_fallback <= 1.0:
        raise PilcValueError(f"beta_fallback must lie in (0, 1], got {beta_fallback}")
    return float(rho), float(rho0), float(residual_gain), beta_fallback


def lifted_low_pass(cutoff, n_samples, n_channels, order=2):
    """The lifted zero-phase Butterworth ``Q = H^T H`` (:class:`pilc.lti.filters.ZeroPhaseLowPass`), time-major.

    Parameters
    ----------
    cutoff : float or None
        Fraction of Nyquist in (0, 1); ``None`` gives the identity (no filter).
    n_samples, n_channels : int
    order : int

    Returns
    -------
    ndarray, shape (n_samples * n_channels, n_samples * n_channels)
    """
    n_samples = as_int(n_samples, "n_samples", 1)
    n_channels = as_int(n_channels, "n_channels", 1)
    if cutoff is None:
        return np.eye(n_samples * n_channels)
    per_channel = ZeroPhaseLowPass(cutoff, order)(np.eye(n_samples), axis=0)
    return np.kron(per_channel, np.eye(n_channels))


def learning_matrix(T, rho):
    """``L = (T^T T + rho I)^{-1} T^T``: the norm-optimal step on the lifted closed loop ``T``."""
    rho = as_float(rho, "rho")
    if rho <= 0:
        raise PilcValueError(f"rho must be positive, got {rho}")
    return np.linalg.solve(T.T @ T + rho * np.eye(T.shape[1]), T.T)


def model_feedforward(T, reference, rho):
    """``w = argmin ||r - T (r + w)||^2 + rho ||w||^2``: the learned signal a model predicts for a known reference.

    Parameters
    ----------
    T : ndarray
        Lifted closed loop from ``w`` (added to the reference) to ``y``.
    reference : ndarray, shape (time, m_y)
    rho : float
        Positive regularisation.

    Returns
    -------
    ndarray, shape (time, m_y)
    """
    r = np.asarray(reference, dtype=float).reshape(-1)
    return (learning_matrix(T, rho) @ (r - T @ r)).reshape(np.shape(reference))


class DecreasingGain:
    """The learning gain ``gamma_k = V_k / (V_k + F)`` of the module docstring.

    Call once per learning update with the in-band energy ``band`` of the
    trial's error (``||P_B e_k||^2``) and, from the second update on, the
    in-band energy of the trial-to-trial prediction error (the measured
    error minus what the model predicted from the previous error and the
    change of ``w``; its expectation is ``2 F``).

    Parameters
    ----------
    prior_floor : float
        ``F`` before any prediction error has been seen (the in-band energy of
        the expected measurement noise), >= 0.
    dof : float
        Degrees of freedom of ``band`` (for the restart test), >= 1.
    n_sigma : float
        A restart happens when ``band`` exceeds its prediction ``V + F`` by
        ``1 + n_sigma sqrt(2 / dof)`` (a chi-square upper bound).
    estimate_floor : bool
        Re-estimate ``F`` from prediction errors (median of ``pe / 2``).

    Attributes
    ----------
    history : list of dict
        ``band``, ``V``, ``F``, ``gamma``, ``restart`` per call.
    """

    def __init__(self, prior_floor=0.0, dof=100.0, n_sigma=3.0, estimate_floor=True):
        self.prior_floor = as_float(prior_floor, "prior_floor")
        if self.prior_floor < 0:
            raise PilcValueError(f"prior_floor must be non-negative, got {self.prior_floor}")
        self.dof = as_float(dof, "dof")
        if self.dof < 1:
            raise PilcValueError(f"dof must be at least 1, got {self.dof}")
        self.n_sigma = as_float(n_sigma, "n_sigma")
        if self.n_sigma < 0:
            raise PilcValueError(f"n_sigma must be non-negative, got {self.n_sigma}")
        self.estimate_floor = bool(estimate_floor)
        self.reset()

    def reset(self):
        """Forget everything: the next call is a first update."""
        self.V = None
        self.F = self.prior_floor
        self._samples = []
        self.history = []

    def __call__(self, band, prediction_error=None):
        """The gain for this update (see the class docstring)."""
        band = float(band)
        if prediction_error is not None and self.estimate_floor:
            self._samples.append(0.5 * float(prediction_error))
            estimate = float(np.median(self._samples))
            # One or two samples may be inflated by model mismatch: until three are in, they may lower F only.
            self.F = estimate if len(self._samples) >= 3 or self.prior_floor == 0 else min(estimate, self.prior_floor)
        tolerance = 1.0 + self.n_sigma * math.sqrt(2.0 / self.dof)
        restart = self.V is None or band > tolerance * (self.V + self.F)
        if restart:
            self.V = max(band - self.F, 0.0)
        total = self.V + self.F
        gamma = 1.0 if total <= 0 else self.V / total
        self.history.append({"band": band, "V": self.V, "F": self.F, "gamma": gamma, "restart": restart})
        self.V = (1.0 - gamma) * self.V
        return gamma

    def describe(self):
        """JSON types."""
        return {"prior_floor": self.prior_floor, "dof": self.dof, "n_sigma": self.n_sigma,
                "estimate_floor": self.estimate_floor}
