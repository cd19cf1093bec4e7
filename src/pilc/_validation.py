"""Input checks shared by pilc's public functions.

Each helper validates one parameter and raises a :class:`~pilc.errors.PilcError`
subclass whose message names the parameter and what is allowed.
"""

import numbers

import numpy as np

from .errors import PilcTypeError, PilcValueError


def as_real_matrix(value, name, shape=None):
    """Return ``value`` as a finite 2-D float array, checking ``shape``.

    ``shape`` entries may be ``None`` to leave a dimension free.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PilcTypeError(f"{name} must be a real matrix, got {type(value).__name__}") from exc
    if array.ndim == 0:
        array = array.reshape(1, 1)
    if array.ndim != 2:
        raise PilcValueError(f"{name} must be 2-D, got an array with {array.ndim} dimensions")
    if shape is not None:
        for axis, (got, want) in enumerate(zip(array.shape, shape)):
            if want is not None and got != want:
                raise PilcValueError(
                    f"{name} must have shape {_shape_text(shape)}, got {array.shape}"
                )
    require_finite(array, name)
    return array


def _shape_text(shape):
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"


def require_finite(array, name):
    """Raise if ``array`` holds NaN or infinity."""
    if not np.all(np.isfinite(array)):
        raise PilcValueError(f"{name} must be finite (no NaN or inf)")


def as_weight(value, size, name, definite):
    """Return a symmetric weighting matrix of order ``size``.

    A scalar means ``value * I``. ``definite`` chooses positive definite
    (``True``) or positive semidefinite (``False``).
    """
    if np.ndim(value) == 0:
        try:
            matrix = float(value) * np.eye(size)
        except (TypeError, ValueError) as exc:
            raise PilcTypeError(f"{name} must be a number or a real matrix, got {value!r}") from exc
    else:
        matrix = as_real_matrix(value, name, (size, size))
    require_finite(matrix, name)
    if not np.allclose(matrix, matrix.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(matrix).max())):
        raise PilcValueError(f"{name} must be symmetric")
    matrix = 0.5 * (matrix + matrix.T)
    smallest = np.linalg.eigvalsh(matrix).min() if size else 0.0
    scale = max(1.0, np.abs(matrix).max())
    if definite and smallest <= 1e-12 * scale:
        raise PilcValueError(
            f"{name} must be symmetric positive definite; its smallest eigenvalue is {smallest:.3g}"
        )
    if not definite and smallest < -1e-10 * scale:
        raise PilcValueError(
            f"{name} must be symmetric positive semidefinite; its smallest eigenvalue is {smallest:.3g}"
        )
    return matrix


def as_int(value, name, minimum):
    """Return ``value`` as an ``int`` no smaller than ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise PilcTypeError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise PilcValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return int(value)


def as_float(value, name):
    """Return ``value`` as a finite ``float``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise PilcTypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise PilcValueError(f"{name} must be finite, got {value}")
    return value


def as_signal(value, name, n_channels=None, n_samples=None):
    """Return a finite ``(time, channel)`` float array.

    A 1-D array is one channel. ``n_channels`` and ``n_samples`` are checked
    when given.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PilcTypeError(f"{name} must be a real array, got {type(value).__name__}") from exc
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2:
        raise PilcValueError(
            f"{name} must be shaped (time,) or (time, channel), got {array.ndim} dimensions"
        )
    if n_channels is not None and array.shape[1] != n_channels:
        raise PilcValueError(f"{name} must have {n_channels} channel(s), got {array.shape[1]}")
    if n_samples is not None and array.shape[0] != n_samples:
        raise PilcValueError(f"{name} must have {n_samples} samples, got {array.shape[0]}")
    if array.shape[0] == 0:
        raise PilcValueError(f"{name} must have at least one sample")
    require_finite(array, name)
    return array


def as_sample(value, name, n_channels):
    """Return one sample of a signal as a finite 1-D array of ``n_channels``."""
    try:
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise PilcTypeError(f"{name} must be {n_channels} real number(s), got {value!r}") from exc
    if array.shape[0] != n_channels:
        raise PilcValueError(f"{name} must have {n_channels} channel(s), got {array.shape[0]}")
    if not np.all(np.isfinite(array)):
        raise PilcValueError(f"{name} must be finite (no NaN or inf), got {array}")
    return array


def as_choice(value, name, allowed):
    """Return ``value`` if it is one of the strings ``allowed``."""
    if not isinstance(value, str):
        raise PilcTypeError(f"{name} must be one of {list(allowed)}, got {value!r}")
    if value not in allowed:
        raise PilcValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


def as_positive(value, name):
    """Return ``value`` as a finite ``float`` above zero."""
    value = as_float(value, name)
    if value <= 0:
        raise PilcValueError(f"{name} must be positive, got {value}")
    return value


def as_real_array(value, name):
    """Return ``value`` as a float array of any shape (finiteness is the caller's check)."""
    if isinstance(value, (str, bytes)):
        raise PilcTypeError(f"{name} must be a real array, got {type(value).__name__}")
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PilcTypeError(f"{name} must be a real array, got {type(value).__name__}") from exc
    if np.iscomplexobj(np.asarray(value)):
        raise PilcTypeError(f"{name} must be real, got complex values")
    return array


def as_finite_array(value, name, shape=None, text=None):
    """Return a finite float array, checking ``shape`` (entries ``None`` are free, ``...`` leads)."""
    array = as_real_array(value, name)
    if shape is not None:
        fixed = [s for s in shape if s is not Ellipsis]
        leading = shape[0] is Ellipsis
        dims_ok = array.ndim >= len(fixed) if leading else array.ndim == len(fixed)
        trailing = array.shape[array.ndim - len(fixed):] if dims_ok else ()
        if not dims_ok or any(want is not None and got != want for got, want in zip(trailing, fixed)):
            described = text or "shaped " + _shape_text(tuple("..." if s is Ellipsis else s for s in shape))
            raise PilcValueError(f"{name} must be {described}, got shape {array.shape}")
    require_finite(array, name)
    return array


def as_per_item(value, name, length):
    """A number or ``length`` numbers as a float array of ``length`` (a scalar is repeated)."""
    array = as_real_array(value, name)
    if array.ndim == 0:
        array = np.full(length, float(array))
    if array.shape != (length,):
        raise PilcValueError(f"{name} must be a number or have {length} entries, got shape {array.shape}")
    return array
