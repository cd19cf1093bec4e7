"""Rest-to-rest motions and straight-line paths: generic reference trajectories.

* :func:`rest_to_rest` -- the normalised path parameter ``s(tau)`` from 0 to 1
  with zero velocity at both ends (cubic minimum-acceleration or quintic
  minimum-jerk).
* :func:`straight_line_path` -- straight Cartesian segments between waypoints,
  each with a rest-to-rest profile, with dwells at the waypoints.

The robot study's pick-and-place task (Sec. 6) is built from these in
:mod:`pilc.studies.robot.arm`.

Conventions
-----------
A path is sampled at ``t = 0, dt, ..., T`` *including both ends*, so a task of
duration ``T`` has ``T / dt + 1`` samples; every segment and dwell duration
must therefore be a whole number of samples. Arrays follow pilc's
``(time, channel)`` layout.
"""

import numpy as np

from pilc._validation import as_choice, as_finite_array, as_int, as_per_item, as_positive
from pilc.errors import PilcValueError

__all__ = ["PROFILES", "rest_to_rest", "straight_line_path", "sample_durations"]

#: Names accepted by the ``profile`` parameters.
PROFILES = ("min_acceleration", "min_jerk")

# Relative tolerance for "this duration is a whole number of samples".
_SAMPLE_SLACK = 1e-9


# --------------------------------------------------------------------------
# Rest-to-rest profile
# --------------------------------------------------------------------------
def rest_to_rest(n_samples, profile="min_acceleration", derivative=0):
    """Normalised rest-to-rest path parameter ``s(tau)`` on ``tau = 0 ... 1``.

    ``s(0) = 0``, ``s(1) = 1`` and ``s'(0) = s'(1) = 0``:

    * ``"min_acceleration"``: ``s = 3 tau^2 - 2 tau^3``, the cubic that
      minimises ``integral_0^1 s''(tau)^2 dtau`` among rest-to-rest motions
      (the value is 12). Applied along a straight line it minimises the
      integral of the squared end-effector acceleration (Sec. 6).
    * ``"min_jerk"``: ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, which minimises
      the integral of the squared jerk and also has ``s'' = 0`` at both ends.

    Both satisfy ``s(1 - tau) = 1 - s(tau)``, so a reversed segment retraces
    the forward one mirrored in time.

    Parameters
    ----------
    n_samples : int
        Number of equally spaced samples of ``tau``, both ends included (>= 2).
    profile : {"min_acceleration", "min_jerk"}
        The profile.
    derivative : {0, 1, 2}
        Return ``s``, ``ds/dtau`` or ``d^2 s/dtau^2`` (exact, from the
        polynomial). Divide by ``T`` or ``T^2`` for a segment of duration ``T``.

    Returns
    -------
    ndarray, shape (n_samples,)

    Raises
    ------
    PilcValueError
        If ``n_samples < 2``, ``profile`` is unknown or ``derivative`` is not
        0, 1 or 2.

    Examples
    --------
    >>> rest_to_rest(5)
    array([0.     , 0.15625, 0.5    , 0.84375, 1.     ])
    """
    n_samples = as_int(n_samples, "n_samples", 2)
    tau = np.linspace(0.0, 1.0, n_samples)
    return _profile(tau, as_choice(profile, "profile", PROFILES), _derivative_order(derivative))


def _derivative_order(derivative):
    if isinstance(derivative, bool) or derivative not in (0, 1, 2):
        raise PilcValueError(f"derivative must be 0, 1 or 2, got {derivative!r}")
    return int(derivative)


def _profile(tau, profile, derivative=0):
    """Evaluate a checked profile at ``tau`` (no validation)."""
    if profile == "min_acceleration":
        coefficients = (
            lambda t: t * t * (3.0 - 2.0 * t),
            lambda t: 6.0 * t * (1.0 - t),
            lambda t: 6.0 - 12.0 * t,
        )
    else:
        coefficients = (
            lambda t: t**3 * (10.0 - 15.0 * t + 6.0 * t * t),
            lambda t: 30.0 * t * t * (1.0 - t) ** 2,
            lambda t: 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t),
        )
    return coefficients[derivative](tau)


# --------------------------------------------------------------------------
# Straight-line paths
# --------------------------------------------------------------------------
def straight_line_path(waypoints, segment_durations, dwell_durations, dt, profile="min_acceleration"):
    """Sample a Cartesian path of straight segments with stops at the waypoints.

    The point dwells (stays still) at waypoint 0 for ``dwell_durations[0]``,
    moves on the straight line to waypoint 1 in ``segment_durations[0]`` with
    the rest-to-rest ``profile`` (:func:`rest_to_rest`), dwells there for
    ``dwell_durations[1]``, and so on to the last waypoint, where it dwells
    for ``dwell_durations[-1]``. It is at rest at every waypoint.

    Parameters
    ----------
    waypoints : array_like, shape (n_waypoints, 2)
        Cartesian waypoints in order (at least 2).
    segment_durations : float or array_like, shape (n_waypoints - 1,)
        Duration of each move in seconds; a scalar is used for every segment.
        Each must be positive and a whole number of samples (multiple of
        ``dt``).
    dwell_durations : float or array_like, shape (n_waypoints,)
        Time spent at rest at each waypoint (first and last included); a
        scalar is used for every waypoint. Each must be >= 0 and a multiple of
        ``dt``.
    dt : float
        Sampling interval in seconds (positive).
    profile : {"min_acceleration", "min_jerk"}
        Rest-to-rest profile of every segment.

    Returns
    -------
    time : ndarray, shape (time,)
        ``0, dt, ..., T`` with ``T`` the total duration (both ends included,
        ``T / dt + 1`` samples).
    xy : ndarray, shape (time, 2)
        The sampled path. Each waypoint is hit exactly, and dwell samples
        equal the waypoint exactly.

    Raises
    ------
    PilcValueError
        If ``waypoints`` is not ``(n, 2)`` with ``n >= 2`` or not finite, a
        duration array has the wrong length, a duration is negative (or zero
        for a segment) or not a multiple of ``dt``, ``dt <= 0``, or
        ``profile`` is unknown. The message names the parameter.

    Examples
    --------
    >>> time, xy = straight_line_path([[0, 0], [1, 0]], 0.4, 0.0, dt=0.1)
    >>> time.round(12).tolist()
    [0.0, 0.1, 0.2, 0.3, 0.4]
    >>> xy[:, 0].round(6).tolist()
    [0.0, 0.15625, 0.5, 0.84375, 1.0]
    """
    time, xy, _ = _path(waypoints, segment_durations, dwell_durations, dt, profile)
    return time, xy


def _path(waypoints, segment_durations, dwell_durations, dt, profile):
    """Validate and sample; also return each move's ``(start, end)`` sample indices."""
    dt = as_positive(dt, "dt")
    profile = as_choice(profile, "profile", PROFILES)
    waypoints = _waypoints(waypoints)
    n_points = waypoints.shape[0]
    segment_steps = sample_durations(segment_durations, "segment_durations", n_points - 1, dt, positive=True)
    dwell_steps = sample_durations(dwell_durations, "dwell_durations", n_points, dt, positive=False)

    pieces = [waypoints[:1]]
    moves = []
    index = 0  # sample index of the current (last written) sample
    for k in range(n_points):
        if dwell_steps[k]:
            pieces.append(np.repeat(waypoints[k : k + 1], dwell_steps[k], axis=0))
            index += dwell_steps[k]
        if k == n_points - 1:
            break
        steps = segment_steps[k]
        start, end = waypoints[k], waypoints[k + 1]
        s = _profile(np.arange(1, steps + 1) / steps, profile)
        move = start + s[:, None] * (end - start)
        move[-1] = end  # land exactly on the waypoint
        pieces.append(move)
        moves.append((index, index + steps))
        index += steps
    xy = np.concatenate(pieces, axis=0)
    time = dt * np.arange(xy.shape[0])
    return time, xy, tuple(moves)


def _waypoints(value):
    array = as_finite_array(value, "waypoints", (None, 2), "shaped (n_waypoints, 2) with n_waypoints >= 2")
    if array.shape[0] < 2:
        raise PilcValueError(f"waypoints must be shaped (n_waypoints, 2) with n_waypoints >= 2, got shape {array.shape}")
    return array


def sample_durations(value, name, length, dt, positive):
    """Durations in seconds as whole numbers of samples, naming the offending entry.

    Parameters
    ----------
    value : float or array_like
        One duration for all ``length`` items, or one per item.
    name : str
        Parameter name for messages.
    length : int
        Number of items.
    dt : float
        Sampling interval.
    positive : bool
        Whether zero is refused.

    Returns
    -------
    list of int
    """
    array = as_per_item(value, name, length)
    steps = []
    for k, duration in enumerate(array):
        label = f"{name}[{k}]"
        if not np.isfinite(duration):
            raise PilcValueError(f"{label} must be finite, got {duration}")
        if duration < 0 or (positive and duration == 0):
            bound = "positive" if positive else ">= 0"
            raise PilcValueError(f"{label} must be {bound} (seconds), got {duration}")
        count = duration / dt
        whole = round(count)
        if abs(count - whole) > _SAMPLE_SLACK * max(1.0, count) or (positive and whole == 0):
            raise PilcValueError(
                f"{label} must be a whole number of samples (a multiple of dt = {dt:g} s), got {duration:g} s"
            )
        steps.append(int(whole))
    return steps
