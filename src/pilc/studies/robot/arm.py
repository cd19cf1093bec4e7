"""The planar two-link arm and the pick-and-place reference of Sec. 6 (docs/notes.md, note 19).

Sec. 6 of the paper tracks joint references for an arm moving in a horizontal
plane: the end effector travels on straight lines from a *pick* location to a
*place* location, stopping at two intermediate points chosen so that the
direction of travel changes at each, with minimum-acceleration profiles; it
then repeats the movement in reverse back to *pick*. The joint references
``r_1, r_2`` (Figure 8) come from the inverse kinematics. The figure is not
available, so this module builds such a reference from its description:

* :class:`TwoLinkArm` -- forward and closed-form inverse kinematics.
* :func:`pick_and_place` -- the pick -> via1 -> via2 -> place (-> back) task,
  returning a :class:`PickAndPlace` with Cartesian and joint references (built
  on :func:`pilc.signals.trajectories.straight_line_path`).
* :func:`paper_pick_and_place` -- the documented defaults below.

Paper-like defaults (:func:`paper_pick_and_place`)
--------------------------------------------------
The paper gives neither the arm's dimensions nor the locations; these values
are our choice, picked to give a task of the paper's kind at its sampling
interval:

* Arm: links ``l1 = l2 = 0.3`` m, base at the origin, elbow ``"down"``
  (``q2 > 0``). Angles in radians, ``q1`` from the x-axis, ``q2`` relative to
  link 1.
* Stops (metres): pick ``(0.45, -0.10)``, via1 ``(0.45, 0.10)``, via2
  ``(0.30, 0.10)``, place ``(0.25, 0.25)``. The path goes +y, then -x, then up
  and to the left, so the direction changes at via1 (by 90 degrees) and at
  via2 (by about 108 degrees). Along the whole path the distance from the base
  stays within 0.316-0.461 m, away from both the fully stretched (0.6 m) and
  the folded (0 m) singular configurations.
* Joint motion: ``q1`` spans about 0.76 rad (-0.91 to -0.16) and ``q2`` about
  0.64 rad (1.39 to 2.03).
* Timing: ``dt = 0.05`` s (20 Hz, as in Sec. 6); every one of the six moving
  segments (three out, three back) lasts 1.25 s (25 samples) with the cubic
  minimum-acceleration profile; the arm dwells 0.5 s (10 samples) at each
  stop: at pick before leaving, at via1 and via2 on each pass, at place, and at
  pick again on return. Total 6 x 1.25 + 7 x 0.5 = 11 s, i.e. 221 samples
  ``p = 0, ..., 220`` including both ends.

The reference starts and ends at rest at the same joint angles (the first and
last 11 samples are the pick configuration), so it repeats cleanly from trial
to trial. Arrays follow pilc's ``(time, channel)`` layout: ``xy`` and
``joint_angles`` are ``(time, 2)``.

Examples
--------
>>> import numpy as np
>>> from pilc.studies.robot.arm import TwoLinkArm, paper_pick_and_place
>>> arm = TwoLinkArm(0.3, 0.3)
>>> np.round(arm.forward([0.0, np.pi / 2]), 12)
array([0.3, 0.3])
>>> task = paper_pick_and_place()
>>> task.joint_angles.shape, float(task.time[-1])
((221, 2), 11.0)
>>> bool(np.all(task.joint_angles[0] == task.joint_angles[-1]))
True
"""

import inspect
from dataclasses import dataclass

import numpy as np

from pilc._validation import as_choice, as_finite_array, as_float, as_per_item, as_positive
from pilc.errors import PilcTypeError, PilcValueError
from pilc.signals.trajectories import PROFILES, _path, sample_durations

__all__ = ["TwoLinkArm", "PickAndPlace", "pick_and_place", "paper_pick_and_place", "pick_and_place_reference"]

_ELBOWS = ("down", "up")
# Relative slack (times the arm's reach) when deciding a point is reachable,
# so that points on the workspace boundary are not rejected for rounding.
_REACH_SLACK = 1e-12


# --------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class TwoLinkArm:
    """A planar arm of two revolute joints, base at the origin.

    ``q1`` is the angle of link 1 from the x-axis, ``q2`` the angle of link 2
    relative to link 1 (radians, counter-clockwise positive), so the end
    effector is at ``(l1 cos q1 + l2 cos(q1 + q2), l1 sin q1 + l2 sin(q1 + q2))``.

    Parameters
    ----------
    l1, l2 : float
        Link lengths (positive, e.g. metres).

    Attributes
    ----------
    l1, l2 : float
        Link lengths.

    Raises
    ------
    PilcValueError
        If a link length is not positive and finite.

    Examples
    --------
    >>> import numpy as np
    >>> arm = TwoLinkArm(0.3, 0.2)
    >>> q = arm.inverse([[0.4, 0.1], [0.2, -0.3]], elbow="up")
    >>> np.allclose(arm.forward(q), [[0.4, 0.1], [0.2, -0.3]])
    True
    """

    l1: float
    l2: float

    def __post_init__(self):
        for name in ("l1", "l2"):
            value = as_float(getattr(self, name), name)
            if value <= 0:
                raise PilcValueError(f"{name} (link length) must be positive, got {value}")
            object.__setattr__(self, name, value)

    @property
    def reach(self):
        """``(inner, outer)`` radii of the reachable annulus, ``(|l1 - l2|, l1 + l2)``."""
        return abs(self.l1 - self.l2), self.l1 + self.l2

    def forward(self, q):
        """End-effector position for joint angles ``q``.

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles ``(q1, q2)`` in radians; leading dimensions (e.g.
            time) are kept.

        Returns
        -------
        ndarray, shape (..., 2)
            End-effector ``(x, y)``.

        Raises
        ------
        PilcValueError
            If ``q`` does not end in a dimension of 2 or is not finite.
        """
        q = as_finite_array(q, "q", (..., 2))
        q1, q2 = q[..., 0], q[..., 1]
        x = self.l1 * np.cos(q1) + self.l2 * np.cos(q1 + q2)
        y = self.l1 * np.sin(q1) + self.l2 * np.sin(q1 + q2)
        return np.stack([x, y], axis=-1)

    def inverse(self, xy, elbow="down"):
        """Joint angles placing the end effector at ``xy`` (closed form).

        With ``c2 = (x^2 + y^2 - l1^2 - l2^2) / (2 l1 l2)`` and
        ``s2 = +-sqrt(1 - c2^2)``: ``q2 = atan2(s2, c2)`` and
        ``q1 = atan2(y, x) - atan2(l2 s2, l1 + l2 c2)``, wrapped to (-pi, pi].

        Parameters
        ----------
        xy : array_like, shape (..., 2)
            End-effector positions; leading dimensions are kept.
        elbow : {"down", "up"}
            Which of the two solutions: ``"down"`` has ``0 <= q2 <= pi``
            (elbow on the clockwise side of the line from the base to the end
            effector, i.e. below it when reaching along +x), ``"up"`` has
            ``-pi <= q2 <= 0``. The arm moves in a horizontal plane; the names
            are the usual convention only.

        Returns
        -------
        ndarray, shape (..., 2)
            Joint angles ``(q1, q2)``.

        Raises
        ------
        PilcValueError
            If a point lies outside the reachable annulus
            ``|l1 - l2| <= |xy| <= l1 + l2`` (the message gives the first such
            point), if ``elbow`` is unknown, or if ``xy`` has the wrong shape.
        """
        elbow = as_choice(elbow, "elbow", _ELBOWS)
        xy = as_finite_array(xy, "xy", (..., 2))
        x, y = xy[..., 0], xy[..., 1]
        radius = np.hypot(x, y)
        inner, outer = self.reach
        slack = _REACH_SLACK * outer
        bad = (radius > outer + slack) | (radius < inner - slack)
        if np.any(bad):
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            where = f" at index {index}" if index else ""
            raise PilcValueError(
                f"xy must lie in the arm's reachable annulus {inner:.6g} <= |xy| <= {outer:.6g}; "
                f"the point {xy[index].tolist()}{where} is at distance {radius[index]:.6g} from the base"
            )
        c2 = (x * x + y * y - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        c2 = np.clip(c2, -1.0, 1.0)
        s2 = np.sqrt(1.0 - c2 * c2)
        if elbow == "up":
            s2 = -s2
        q2 = np.arctan2(s2, c2)
        q1 = np.arctan2(y, x) - np.arctan2(self.l2 * s2, self.l1 + self.l2 * c2)
        q1 = np.pi - np.mod(np.pi - q1, 2.0 * np.pi)  # wrap to (-pi, pi]
        return np.stack([q1, q2], axis=-1)


# --------------------------------------------------------------------------
# Pick and place
# --------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PickAndPlace:
    """A sampled pick-and-place task: Cartesian path and joint references.

    Returned by :func:`pick_and_place`; the arrays are read-only.

    Attributes
    ----------
    time : ndarray, shape (time,)
        Sample times ``0, dt, ..., T`` (both ends included).
    xy : ndarray, shape (time, 2)
        End-effector reference.
    joint_angles : ndarray, shape (time, 2)
        Joint references ``(r_1, r_2)`` in radians, from the inverse
        kinematics and unwrapped in time (continuous); the ILC reference.
    dt : float
        Sampling interval in seconds.
    arm : TwoLinkArm
        The arm.
    waypoints : ndarray, shape (n_stops, 2)
        Every stop in order: pick, via1, via2, place and, when reversed,
        via2, via1, pick again.
    segment_durations : ndarray, shape (n_stops - 1,)
        Duration of each move in seconds.
    dwell_durations : ndarray, shape (n_stops,)
        Time at rest at each stop in seconds.
    moves : tuple of (int, int)
        For each move, the sample indices ``(start, end)`` at which it leaves
        ``waypoints[k]`` and reaches ``waypoints[k + 1]``.
    profile : str
        Rest-to-rest profile of every move.
    elbow : str
        Inverse-kinematics branch, ``"down"`` or ``"up"``.
    """

    time: np.ndarray
    xy: np.ndarray
    joint_angles: np.ndarray
    dt: float
    arm: TwoLinkArm
    waypoints: np.ndarray
    segment_durations: np.ndarray
    dwell_durations: np.ndarray
    moves: tuple
    profile: str
    elbow: str

    @property
    def n_samples(self):
        """Number of samples (the trial length)."""
        return self.time.shape[0]

    @property
    def duration(self):
        """Total duration ``T`` in seconds (``(n_samples - 1) * dt``)."""
        return float(self.time[-1])


def pick_and_place(
    arm,
    pick,
    via1,
    via2,
    place,
    dt=0.05,
    segment_duration=1.25,
    dwell=0.5,
    profile="min_acceleration",
    reverse=True,
    elbow="down",
):
    """Pick -> via1 -> via2 -> place on straight lines, then back (Sec. 6).

    The end effector moves on a straight line between consecutive stops with
    a rest-to-rest profile, stopping at each; with ``reverse`` it then
    retraces the path place -> via2 -> via1 -> pick with the same timing, so
    the task is symmetric in time and starts and ends at rest at ``pick``.
    The joint references come from :meth:`TwoLinkArm.inverse` on every sample.

    Parameters
    ----------
    arm : TwoLinkArm
        The arm.
    pick, via1, via2, place : array_like, shape (2,)
        Cartesian stops. Consecutive stops must differ, and the two segments
        meeting at ``via1`` (and at ``via2``) must not be collinear, so the
        direction of travel changes there.
    dt : float
        Sampling interval in seconds (the paper's is 0.05 s).
    segment_duration : float or array_like, shape (3,)
        Duration of each forward move pick->via1, via1->via2, via2->place; the
        reverse moves reuse them mirrored. Multiples of ``dt``, positive.
    dwell : float or array_like, shape (4,)
        Rest at pick, via1, via2, place (each pass); multiples of ``dt``,
        >= 0. The dwell at pick is used both at the start and at the end.
    profile : {"min_acceleration", "min_jerk"}
        Rest-to-rest profile of every move.
    reverse : bool
        Append the reverse path back to ``pick`` (default), making the joint
        reference start and end at the same angles.
    elbow : {"down", "up"}
        Inverse-kinematics branch, the same along the whole task.

    Returns
    -------
    PickAndPlace

    Raises
    ------
    PilcValueError
        If a stop is unreachable, two consecutive stops coincide, the path
        does not turn at ``via1`` or ``via2``, a straight move leaves the
        reachable workspace, or a timing parameter, ``profile`` or ``elbow``
        is invalid. The message names the parameter.
    PilcTypeError
        If ``arm`` is not a :class:`TwoLinkArm` or ``reverse`` not a bool.
    """
    if not isinstance(arm, TwoLinkArm):
        raise PilcTypeError(f"arm must be a TwoLinkArm, got {type(arm).__name__}")
    if not isinstance(reverse, (bool, np.bool_)):
        raise PilcTypeError(f"reverse must be True or False, got {reverse!r}")
    elbow = as_choice(elbow, "elbow", _ELBOWS)
    stop_names = ("pick", "via1", "via2", "place")
    stops = [_point(value, name) for value, name in zip((pick, via1, via2, place), stop_names)]
    for point, name in zip(stops, stop_names):
        try:
            arm.inverse(point, elbow)
        except PilcValueError as exc:
            raise PilcValueError(f"{name} is not reachable: {exc}") from None
    scale = max(arm.reach[1], max(float(np.abs(p).max()) for p in stops))
    for k in range(3):
        if np.linalg.norm(stops[k + 1] - stops[k]) <= 1e-12 * scale:
            raise PilcValueError(f"{stop_names[k + 1]} must differ from {stop_names[k]}, both are {stops[k].tolist()}")
    for k in (1, 2):
        before, after = stops[k] - stops[k - 1], stops[k + 1] - stops[k]
        sine = _cross(before, after) / (np.linalg.norm(before) * np.linalg.norm(after))
        if abs(sine) <= 1e-9:
            raise PilcValueError(
                f"{stop_names[k]} must change the direction of travel: {stop_names[k - 1]} -> "
                f"{stop_names[k]} -> {stop_names[k + 1]} lie on one straight line"
            )

    dt = as_positive(dt, "dt")
    profile = as_choice(profile, "profile", PROFILES)
    segments = as_per_item(segment_duration, "segment_duration", 3)
    dwells = as_per_item(dwell, "dwell", 4)
    sample_durations(segments, "segment_duration", 3, dt, positive=True)  # checked here, so that the
    sample_durations(dwells, "dwell", 4, dt, positive=False)  # messages index the caller's entries
    waypoints = np.array(stops)
    if reverse:
        waypoints = np.concatenate([waypoints, waypoints[-2::-1]], axis=0)
        segments = np.concatenate([segments, segments[::-1]])
        dwells = np.concatenate([dwells, dwells[-2::-1]])
    time, xy, moves = _path(waypoints, segments, dwells, dt, profile)
    try:
        joints = arm.inverse(xy, elbow)
    except PilcValueError:
        inside = arm.inverse  # find the offending move for the message
        for k, (start, end) in enumerate(moves):
            try:
                inside(xy[start : end + 1], elbow)
            except PilcValueError:
                order = stop_names + stop_names[-2::-1]
                raise PilcValueError(
                    f"the straight move {order[k]} -> {order[k + 1]} leaves the arm's reachable workspace "
                    f"{arm.reach[0]:.6g} <= |xy| <= {arm.reach[1]:.6g}; move {order[k]} or {order[k + 1]}"
                ) from None
        raise
    # Continuous in time: add whole turns to the wrapped solution (an integer
    # number of 2 pi per sample, so equal positions keep bit-equal angles).
    turns = np.round((np.unwrap(joints, axis=0) - joints) / (2.0 * np.pi))
    joints = joints + 2.0 * np.pi * turns
    for array in (time, xy, joints, waypoints, segments, dwells):
        array.setflags(write=False)
    return PickAndPlace(
        time=time,
        xy=xy,
        joint_angles=joints,
        dt=dt,
        arm=arm,
        waypoints=waypoints,
        segment_durations=segments,
        dwell_durations=dwells,
        moves=moves,
        profile=profile,
        elbow=elbow,
    )


def paper_pick_and_place(profile="min_acceleration"):
    """The pick-and-place task with this module's paper-like defaults (Sec. 6).

    Arm ``l1 = l2 = 0.3`` m, elbow down; pick ``(0.45, -0.10)``, via1
    ``(0.45, 0.10)``, via2 ``(0.30, 0.10)``, place ``(0.25, 0.25)`` m;
    ``dt = 0.05`` s; 1.25 s per move, 0.5 s dwell at every stop; forward then
    reverse: 11 s, 221 samples, starting and ending at rest at pick. See the
    module docstring for why these values.

    Parameters
    ----------
    profile : {"min_acceleration", "min_jerk"}
        Rest-to-rest profile; the paper's is minimum acceleration.

    Returns
    -------
    PickAndPlace
    """
    return pick_and_place(
        TwoLinkArm(0.3, 0.3),
        pick=(0.45, -0.10),
        via1=(0.45, 0.10),
        via2=(0.30, 0.10),
        place=(0.25, 0.25),
        dt=0.05,
        segment_duration=1.25,
        dwell=0.5,
        profile=profile,
        reverse=True,
        elbow="down",
    )


def pick_and_place_reference(dt, arm, **task):
    """The joint angles of :func:`pick_and_place` relative to the start, ``(time, 2)``.

    The ``"pick_and_place"`` signal kind of experiment files
    (:data:`pilc.harness.registry.signal_kinds`): the task starts at rest at
    ``pick``, the plant's zero state.

    Parameters
    ----------
    dt : float
        Sampling interval in seconds.
    arm : TwoLinkArm or sequence of two floats
        The arm, or its link lengths ``[l1, l2]``.
    **task
        The other parameters of :func:`pick_and_place` (``pick``, ``via1``,
        ``via2``, ``place`` and the options).

    Returns
    -------
    numpy.ndarray
    """
    arm = arm if isinstance(arm, TwoLinkArm) else TwoLinkArm(*arm)
    angles = pick_and_place(arm, dt=dt, **task).joint_angles
    return np.asarray(angles - angles[0])


# Experiment files read a generator's parameters from its signature: dt first, then pick_and_place's.
pick_and_place_reference.__signature__ = inspect.signature(pick_and_place).replace(parameters=[
    inspect.Parameter("dt", inspect.Parameter.POSITIONAL_OR_KEYWORD),
    *(p for p in inspect.signature(pick_and_place).parameters.values() if p.name != "dt"),
])


def _point(value, name):
    return as_finite_array(value, name, (2,), "a point (x, y) of shape (2,)")


def _cross(a, b):
    return float(a[0] * b[1] - a[1] * b[0])
