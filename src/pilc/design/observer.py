"""Reduced-order observer of the filtered plant state (eq. 25).

The augmented state (7) holds ``x^s`` and past errors; the errors are measured,
so only ``x^s = D(q^-1) x_m`` is estimated, from the filtered output
``y^s = D(q^-1) y`` and the filtered input ``u^s``:

    x^s_hat(p+1) = A_m x^s_hat(p) + B_m u^s(p) + K_ob (y^s(p) - C_m x^s_hat(p)).

The paper does not define its "observer gain of 100" (docs/notes.md, note 15), so pilc
offers three documented ways to choose ``K_ob``:

* :class:`KalmanObserver` - steady-state Kalman predictor gain for process
  noise covariance ``W`` and measurement noise covariance ``V``;
* :class:`PoleRadiusObserver` - the dual of the Sec. 4 trick: a Kalman design
  on ``(A_m / rho, C_m)``, which puts every eigenvalue of ``A_m - K_ob C_m``
  inside radius ``rho`` (works for any order and for repeated poles);
* :class:`PolePlacementObserver` - explicit observer poles
  (``scipy.signal.place_poles``).

The default used by :class:`~pilc.PredictiveILC` is the steady-state Kalman
predictor with ``W = I`` and ``V = I`` (see :data:`DEFAULT_OBSERVER`). A fast
pole-placement observer is fragile under model mismatch: on the robot study
(18-state design model, 44-state plant with +-5% gain errors)
``PoleRadiusObserver(0.5)`` or ``(0.8)`` makes the loop diverge while the
Kalman predictors converge.
"""

import numpy as np
import scipy.linalg
import scipy.signal

from pilc._validation import as_float, as_real_array, as_weight, require_finite
from pilc.errors import NotStabilisableError, PilcTypeError, PilcValueError
from pilc.lti.models import spectral_radius

__all__ = [
    "ObserverDesign",
    "KalmanObserver",
    "PoleRadiusObserver",
    "PolePlacementObserver",
    "DEFAULT_OBSERVER",
    "as_observer",
]


class ObserverDesign:
    """How the observer gain ``K_ob`` of eq. (25) is chosen.

    Subclasses implement :meth:`gain`.
    """

    def gain(self, A_m, C_m):
        """Return ``K_ob`` of shape ``(n1, m_y)`` for the pair ``(A_m, C_m)``."""
        raise NotImplementedError


def _kalman_predictor_gain(A, C, W, V, what):
    ratio = np.linalg.norm(W, 2) / np.linalg.norm(V, 2)
    apart = (f"; process_noise and measurement_noise are {ratio:.1e} apart: rescale them"
             if not 1e-12 < ratio < 1e12 else "")
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, W, V)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NotStabilisableError(
            f"{what}: the observer Riccati equation has no stabilising solution; "
            f"(C_m, A_m) is not detectable or the noise weights are badly scaled ({exc}){apart}"
        ) from exc
    gain = A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + V)
    if not np.all(np.isfinite(gain)):
        raise NotStabilisableError(f"{what}: the observer gain is not finite{apart}")
    return gain


class KalmanObserver(ObserverDesign):
    """Steady-state Kalman predictor gain for eq. (25).

    Parameters
    ----------
    process_noise : float or array_like, default 1.0
        Covariance ``W`` of the process noise on ``x^s`` (scalar means ``W I``),
        symmetric positive semidefinite.
    measurement_noise : float or array_like, default 1.0
        Covariance ``V`` of the noise on ``y^s``, symmetric positive definite.
        Only the ratio ``W / V`` matters; a larger ratio gives a faster,
        noisier observer.
    """

    def __init__(self, process_noise=1.0, measurement_noise=1.0):
        self.process_noise = process_noise
        self.measurement_noise = measurement_noise
        _check_covariance(process_noise, "process_noise", definite=False)
        _check_covariance(measurement_noise, "measurement_noise", definite=True)

    def gain(self, A_m, C_m):
        W = as_weight(self.process_noise, A_m.shape[0], "process_noise", definite=False)
        V = as_weight(self.measurement_noise, C_m.shape[0], "measurement_noise", definite=True)
        return _kalman_predictor_gain(A_m, C_m, W, V, "KalmanObserver")

    def __repr__(self):
        return f"KalmanObserver(process_noise={self.process_noise!r}, measurement_noise={self.measurement_noise!r})"


class PoleRadiusObserver(ObserverDesign):
    """Observer gain with every eigenvalue of ``A_m - K_ob C_m`` inside ``radius``.

    A Kalman predictor design on ``(A_m / radius, C_m)`` with ``W = I`` and
    ``V = I`` (scaled by ``C_m``'s size); the dual of the prescribed degree of
    stability of eq. (36).

    Parameters
    ----------
    radius : float
        Observer pole radius in (0, 1).
    """

    def __init__(self, radius=0.5):
        radius = as_float(radius, "radius")
        if not 1e-6 <= radius < 1.0:
            raise PilcValueError(f"observer radius must satisfy 1e-6 <= radius < 1, got {radius:g}")
        self.radius = radius

    def gain(self, A_m, C_m):
        A_s = A_m / self.radius
        n1, m_y = A_m.shape[0], C_m.shape[0]
        V = max(np.linalg.norm(C_m, 2), 1e-300) ** 2 * np.eye(m_y)
        K_scaled = _kalman_predictor_gain(A_s, C_m, np.eye(n1), V, f"PoleRadiusObserver(radius={self.radius})")
        return K_scaled * self.radius

    def __repr__(self):
        return f"PoleRadiusObserver(radius={self.radius})"


class PolePlacementObserver(ObserverDesign):
    """Observer gain placing the eigenvalues of ``A_m - K_ob C_m`` at ``poles``.

    Parameters
    ----------
    poles : sequence of complex
        ``n1`` poles strictly inside the unit circle, complex ones in conjugate
        pairs; multiplicity at most ``m_y`` (``scipy.signal.place_poles``).
    """

    def __init__(self, poles):
        if poles is None or isinstance(poles, (str, bytes, dict)):
            raise PilcTypeError(f"poles must be a sequence of (complex) numbers, got {poles!r}")
        raw = np.asarray(poles)
        if raw.dtype.kind not in "iufc":
            raise PilcTypeError(f"poles must be a sequence of (complex) numbers, got {poles!r}")
        poles = np.atleast_1d(raw.astype(complex))
        if poles.ndim != 1 or not np.all(np.isfinite(poles)):
            raise PilcValueError("poles must be a finite 1-D sequence")
        if np.any(np.abs(poles) >= 1.0):
            raise PilcValueError(f"observer poles must lie strictly inside the unit circle, got {poles}")
        self.poles = poles

    def gain(self, A_m, C_m):
        if self.poles.size != A_m.shape[0]:
            raise PilcValueError(
                f"PolePlacementObserver needs {A_m.shape[0]} poles (the model order), got {self.poles.size}"
            )
        try:
            result = scipy.signal.place_poles(A_m.T, C_m.T, self.poles)
        except ValueError as exc:
            raise PilcValueError(f"cannot place observer poles {self.poles}: {exc}") from exc
        return result.gain_matrix.T

    def __repr__(self):
        return f"PolePlacementObserver(poles={self.poles.tolist()})"


def _check_covariance(value, name, definite):
    """A scalar covariance must be finite and >= 0 (> 0 when ``definite``); a matrix is checked at design time."""
    array = as_real_array(value, name, "a number or a symmetric covariance matrix")
    require_finite(array, name)
    if array.ndim == 0:
        if array < 0 or (definite and array == 0):
            allowed = "positive" if definite else "non-negative"
            raise PilcValueError(f"{name} must be {allowed}, got {float(array)}")
    elif array.ndim != 2:
        raise PilcValueError(f"{name} must be a number or a square matrix, got shape {array.shape}")


DEFAULT_OBSERVER = KalmanObserver(process_noise=1.0, measurement_noise=1.0)
"""Observer used when none is given: the Kalman predictor with ``W = I``, ``V = I``."""


def as_observer(observer):
    """Return an :class:`ObserverDesign`, the default for ``None``.

    A float is read as a pole radius, a sequence as explicit poles.
    """
    if observer is None:
        return DEFAULT_OBSERVER
    if isinstance(observer, ObserverDesign):
        return observer
    if np.isscalar(observer) and not isinstance(observer, (str, bool)):
        return PoleRadiusObserver(observer)
    if isinstance(observer, (list, tuple, np.ndarray)):
        return PolePlacementObserver(observer)
    raise PilcTypeError(
        "observer must be None, an ObserverDesign, a pole radius (float) or a sequence of poles, "
        f"got {type(observer).__name__}"
    )


def observer_gain(design, A_m, C_m):
    """Compute ``K_ob`` and check ``A_m - K_ob C_m`` is stable."""
    K_ob = design.gain(A_m, C_m)
    radius = spectral_radius(A_m - K_ob @ C_m)
    if radius >= 1.0:
        raise NotStabilisableError(f"{design!r} gives an unstable observer (radius {radius:.6g})")
    return K_ob
