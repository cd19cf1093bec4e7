"""Input checks shared by pilc's public functions.

Each helper validates one parameter and raises a :class:`~pilc.errors.PilcError`
subclass whose message names the parameter, what was given and what is
allowed, before any work is done. Array inputs pass through one conversion
point (:func:`as_real_array`) that rejects strings, booleans' look-alikes of
numbers, objects and complex values instead of letting numpy coerce them.
Tolerances are relative to the scale of the value being checked, so a
badly scaled but valid problem is accepted.
"""

import numbers

import numpy as np

from pilc.errors import PilcTypeError, PilcValueError

RELATIVE_TOLERANCE = 1e-12
"""Relative size below which a definite matrix's smallest eigenvalue counts as zero."""


def _describe(value):
    """A short description of a given value for messages (type and, when small, the value)."""
    if isinstance(value, np.ndarray):
        return f"an array shaped {value.shape} of {value.dtype}"
    text = repr(value)
    return text if len(text) <= 40 else f"a {type(value).__name__}"


def as_real_matrix(value, name, shape=None):
    """Return ``value`` as a finite 2-D float array, checking ``shape``.

    ``shape`` entries may be ``None`` to leave a dimension free.
    """
    array = np.array(as_real_array(value, name, "a real matrix"))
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


def as_square_matrix(value, name):
    """Return a finite square float matrix (a scalar is 1 x 1; an empty matrix is 0 x 0)."""
    array = as_real_array(value, name, "a real square matrix")
    if array.size == 0:
        return np.zeros((0, 0))
    matrix = as_real_matrix(array, name)
    if matrix.shape[0] != matrix.shape[1]:
        raise PilcValueError(f"{name} must be square, got shape {matrix.shape}")
    return matrix


MEMORY_LIMIT = 8 * 1024**3
"""Bytes above which pilc refuses a computation before starting it (e.g. lifted matrices, which grow as T^2)."""

MEMORY_WARNING = 512 * 1024**2
"""Bytes above which pilc warns (:class:`~pilc.errors.LiftedMemoryWarning`) and goes on."""


def require_memory(n_bytes, what, alternative, growth=None):
    """Refuse (above :data:`MEMORY_LIMIT`) or warn about (above :data:`MEMORY_WARNING`) ``n_bytes``.

    Parameters
    ----------
    n_bytes : float
        Estimated peak memory of the computation.
    what : str
        What needs it, e.g. ``"method='lifted' at T = 100000"``.
    alternative : str
        What to do instead, added to the message.
    growth : str, optional
        How the memory grows (``"T^2"``), said in the message; a warning is
        only given for such super-linear growth.
    """
    grows = "" if growth is None else f" (it grows as {growth})"
    needed = f"{what} needs about {n_bytes / 1024**3:.3g} GiB{grows}"
    if n_bytes > MEMORY_LIMIT:
        raise PilcValueError(f"{needed}, above pilc's budget of {MEMORY_LIMIT / 1024**3:.3g} GiB; {alternative}")
    if growth is not None and n_bytes > MEMORY_WARNING:
        import warnings

        from pilc.errors import LiftedMemoryWarning

        warnings.warn(f"{needed}; {alternative}", LiftedMemoryWarning, stacklevel=3)


def _shape_text(shape):
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"


def require_finite(array, name):
    """Raise if ``array`` holds NaN or infinity."""
    if not np.isfinite(array).all():
        raise PilcValueError(f"{name} must be finite (no NaN or inf)")


def as_weight(value, size, name, definite):
    """Return a symmetric weighting matrix of order ``size``.

    A scalar means ``value * I``. ``definite`` chooses positive definite
    (``True``) or positive semidefinite (``False``). Symmetry and
    definiteness are judged relative to the matrix's own norm, so ``1e-13 I``
    is as definite as ``I``.
    """
    array = as_real_array(value, name, "a number or a real matrix")
    if array.ndim == 0:
        require_finite(array, name)
        matrix = float(array) * np.eye(size)
    else:
        matrix = as_real_matrix(array, name, (size, size))
    require_finite(matrix, name)
    scale = float(np.abs(matrix).max()) if size else 0.0
    if not np.allclose(matrix, matrix.T, rtol=0.0, atol=1e-10 * scale):
        raise PilcValueError(f"{name} must be symmetric; |{name} - {name}^T| is up to "
                             f"{np.abs(matrix - matrix.T).max():.3g}")
    matrix = 0.5 * (matrix + matrix.T)
    smallest = float(np.linalg.eigvalsh(matrix).min()) if size else 0.0
    if definite and (scale == 0.0 or smallest <= RELATIVE_TOLERANCE * size * scale):
        raise PilcValueError(
            f"{name} must be symmetric positive definite; its smallest eigenvalue is {smallest:.3g}"
            + (f" against a largest entry of {scale:.3g}" if scale else "")
        )
    if not definite and smallest < -1e-10 * size * scale:
        raise PilcValueError(
            f"{name} must be symmetric positive semidefinite; its smallest eigenvalue is {smallest:.3g}"
        )
    return matrix


def as_int(value, name, minimum, maximum=None):
    """Return ``value`` as an ``int`` in ``[minimum, maximum]`` (no bools, strings or floats)."""
    if type(value) is int and value >= minimum and (maximum is None or value <= maximum):
        return value  # the common case, without the abstract-class checks below
    allowed = f"an integer >= {minimum}" + ("" if maximum is None else f" and <= {maximum}")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise PilcTypeError(f"{name} must be {allowed}, got {_describe(value)}")
    if value < minimum or (maximum is not None and value > maximum):
        raise PilcValueError(f"{name} must be {allowed}, got {value}")
    return int(value)


def as_float(value, name, minimum=None, maximum=None):
    """Return ``value`` as a finite ``float`` in ``[minimum, maximum]`` (no bools, strings or complex)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise PilcTypeError(f"{name} must be a real number, got {_describe(value)}")
    value = float(value)
    if not np.isfinite(value):
        raise PilcValueError(f"{name} must be finite, got {value}")
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        low = "-inf" if minimum is None else f"{minimum:g}"
        high = "inf" if maximum is None else f"{maximum:g}"
        raise PilcValueError(f"{name} must be in [{low}, {high}], got {value:g}")
    return value


def as_seed(value, name="seed"):
    """Return ``value`` as a random seed: ``None`` or an integer >= 0."""
    if value is None:
        return None
    return as_int(value, name, 0)


def as_signal(value, name, n_channels=None, n_samples=None):
    """Return a finite ``(time, channel)`` float array.

    A 1-D array is one channel. ``n_channels`` and ``n_samples`` are checked
    when given.
    """
    array = np.array(as_real_array(value, name))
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
    array = as_real_array(value, name, f"{n_channels} real number(s)").reshape(-1)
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


def as_real_array(value, name, what="a real array"):
    """Return ``value`` as a float array of any shape (finiteness is the caller's check).

    The one conversion point for array inputs: strings, bytes, ``None``,
    objects that are not numbers and complex values are rejected with a
    :class:`~pilc.errors.PilcTypeError` instead of being coerced.
    """
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
        return value.astype(float, copy=False)
    if value is None or isinstance(value, (str, bytes)):
        raise PilcTypeError(f"{name} must be {what}, got {_describe(value)}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise PilcTypeError(f"{name} must be {what}, got {_describe(value)}") from exc
    if raw.dtype.kind == "c":
        raise PilcTypeError(f"{name} must be real, got complex values")
    if raw.dtype.kind not in "fiu":
        raise PilcTypeError(f"{name} must be {what}, got {_describe(value)}")
    return raw.astype(float)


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


# --------------------------------------------------------------------------
# Names that become file names, booleans, and the documented size limits
# --------------------------------------------------------------------------
FILE_NAME_BYTES = 100
"""Longest name (UTF-8 bytes) pilc turns into a file name: room for ``_seedS.npz`` within 255 bytes."""


def as_file_name(value, name):
    """Return ``value`` if it can be used as one file name inside an output folder.

    The one check for every name pilc turns into a path (law labels, an
    experiment's name under ``--out``): a non-empty string of at most
    :data:`FILE_NAME_BYTES` bytes, without ``/`` or ``\\``, NUL or other
    control characters, not starting with ``.`` (so never ``..``, a hidden
    file or a relative step) and without surrounding spaces. A name that
    passes cannot reach outside its folder.
    """
    if not isinstance(value, str):
        raise PilcTypeError(f"{name} must be a string, got {_describe(value)}")
    problem = None
    if not value:
        problem = "it is empty"
    elif any(c in value for c in "/\\"):
        problem = "it holds a path separator ('/' or '\\')"
    elif any(ord(c) < 32 or ord(c) == 127 for c in value):
        problem = "it holds a NUL or another control character"
    elif value.startswith("."):
        problem = "it starts with '.'"
    elif value != value.strip():
        problem = "it starts or ends with a space"
    elif len(value.encode("utf-8")) > FILE_NAME_BYTES:
        problem = f"it is {len(value.encode('utf-8'))} bytes long"
    if problem is not None:
        shown = value if len(value) <= 60 else value[:57] + "..."
        raise PilcValueError(
            f"{name} {shown!r} cannot be a file name: {problem}; allowed: a name of at most {FILE_NAME_BYTES} "
            "bytes without '/', '\\', control characters or a leading '.'"
        )
    return value


def as_bool(value, name):
    """Return ``value`` if it is ``True`` or ``False`` (no strings, numbers or ``None``)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise PilcTypeError(f"{name} must be true or false, got {_describe(value)}")


MAX_SEEDS = 100_000
"""Most seeds of one experiment or sweep: every seed is a full run of every law."""

MAX_AXIS_VALUES = 10_000
"""Most values of one sweep axis: each value is at least one run per law and seed."""

MAX_CELLS = 1_000_000
"""Most cells (runs) of one sweep grid: its store keeps every cell's E per trial in memory."""

MAX_DELAYS = 1_000
"""Most delays in an :class:`~pilc.robust.Uncertainty` range: the analysis checks one plant per delay."""

MAX_UNCERTAIN_DELAY = 10_000
"""Largest delay (samples) of an :class:`~pilc.robust.Uncertainty`: each analysed plant holds it as states."""


def require_count(count, what, limit, reason):
    """Refuse ``count`` above ``limit`` before any work, saying ``reason`` (docs/errors.md, limits table)."""
    if count > limit:
        raise PilcValueError(f"{what} is {count}, above pilc's limit of {limit}: {reason}")
    return count
