"""Pick-and-place reference of Sec. 6 (docs/notes.md, note 19): kinematics, profiles, paths.

The paper's Figure 8 reference is not available, so :mod:`pilc.studies.robot.arm`
(on the generic paths of :mod:`pilc.signals.trajectories`) builds it from the description: straight end-effector lines pick -> via1 ->
via2 -> place with minimum-acceleration rest-to-rest profiles, stops at the
via points (direction changes there), the reverse path back, and joint
references from the inverse kinematics of a planar two-link arm.
"""

import numpy as np
import pytest

from pilc.errors import PilcTypeError, PilcValueError
from pilc.studies.robot.arm import PickAndPlace, TwoLinkArm, paper_pick_and_place, pick_and_place
from pilc.signals.trajectories import PROFILES, rest_to_rest, straight_line_path

RNG_SEED = 20240611
PAPER_STOPS = dict(pick=(0.45, -0.10), via1=(0.45, 0.10), via2=(0.30, 0.10), place=(0.25, 0.25))
# Documented paper timing: 10-sample dwells, 25-sample moves, 7 stops, 6 moves.
PAPER_DWELL_STEPS = 10
PAPER_MOVE_STEPS = 25


def _expected_moves(dwell_steps, move_steps):
    """(start, end) sample indices of each move, from the dwell/move sample counts."""
    moves, index = [], 0
    for dwell, move in zip(dwell_steps, move_steps):
        index += dwell
        moves.append((index, index + move))
        index += move
    return moves


PAPER_MOVES = _expected_moves([PAPER_DWELL_STEPS] * 6, [PAPER_MOVE_STEPS] * 6)


def _random_reachable(arm, n, rng):
    inner, outer = arm.reach
    radius = np.sqrt(rng.uniform(inner**2, outer**2, n))
    angle = rng.uniform(-np.pi, np.pi, n)
    return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)


def _distance_to_line(points, a, b):
    direction = (b - a) / np.linalg.norm(b - a)
    rel = points - a
    return np.abs(rel[:, 0] * direction[1] - rel[:, 1] * direction[0])


def _trapezoid_velocity(tau, accel_fraction=1.0 / 3.0):
    """Rest-to-rest s(tau) with constant acceleration, cruise, constant deceleration."""
    ta = accel_fraction
    v = 1.0 / (1.0 - ta)  # cruise speed so that s(1) = 1
    a = v / ta
    return np.where(
        tau < ta,
        0.5 * a * tau**2,
        np.where(tau <= 1.0 - ta, 0.5 * a * ta**2 + v * (tau - ta), 1.0 - 0.5 * a * (1.0 - tau) ** 2),
    )


def _squared_acceleration_integral(s, h):
    """integral of s''^2 from samples of s on a grid of spacing h (second differences)."""
    second = np.diff(s, 2) / h**2
    return float(np.sum(second**2) * h)


# --------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------
@pytest.mark.parametrize("lengths", [(0.3, 0.3), (0.3, 0.22), (0.17, 0.4)])
@pytest.mark.parametrize("elbow", ["down", "up"])
def test_forward_of_inverse_is_identity(lengths, elbow):
    arm = TwoLinkArm(*lengths)
    rng = np.random.default_rng(RNG_SEED)
    xy = _random_reachable(arm, 500, rng)
    inner, outer = arm.reach
    # Include points exactly on both workspace boundaries.
    xy = np.concatenate([xy, [[outer, 0.0], [0.0, -outer], [inner, 0.0] if inner else [1e-3, 0.0]]])
    q = arm.inverse(xy, elbow=elbow)
    assert q.shape == xy.shape
    np.testing.assert_allclose(arm.forward(q), xy, rtol=0, atol=1e-12)
    # The branch chosen is the documented one.
    if elbow == "down":
        assert np.all(q[:, 1] >= 0)
    else:
        assert np.all(q[:, 1] <= 0)
    assert np.all(np.abs(q[:, 0]) <= np.pi)


def test_elbow_choices_are_distinct_solutions():
    arm = TwoLinkArm(0.3, 0.25)
    xy = _random_reachable(arm, 50, np.random.default_rng(RNG_SEED + 1))
    down, up = arm.inverse(xy, "down"), arm.inverse(xy, "up")
    np.testing.assert_allclose(down[:, 1], -up[:, 1], atol=1e-12)
    assert np.all(np.abs(down[:, 1] - up[:, 1]) > 1e-6)


def test_forward_known_values():
    l1, l2 = 0.3, 0.2
    arm = TwoLinkArm(l1, l2)
    q = np.array([[0.0, 0.0], [np.pi / 2, 0.0], [0.0, np.pi / 2], [np.pi / 2, np.pi / 2], [np.pi, np.pi]])
    expected = np.array([[l1 + l2, 0.0], [0.0, l1 + l2], [l1, l2], [-l2, l1], [l2 - l1, 0.0]])
    np.testing.assert_allclose(arm.forward(q), expected, rtol=0, atol=1e-15)
    # A generic angle against the written-out formula.
    q1, q2 = 0.7, -1.1
    np.testing.assert_allclose(
        arm.forward([q1, q2]),
        [l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l1 * np.sin(q1) + l2 * np.sin(q1 + q2)],
        rtol=0,
        atol=1e-15,
    )


def test_inverse_known_values_and_vectorised_shape():
    arm = TwoLinkArm(0.3, 0.2)
    np.testing.assert_allclose(arm.inverse([0.3, 0.2], "down"), [0.0, np.pi / 2], atol=1e-12)
    # Elbow up reaches (l1, l2) with q2 = -pi/2 and q1 = 2 atan2(l2, l1).
    np.testing.assert_allclose(arm.inverse([0.3, 0.2], "up"), [2 * np.arctan2(0.2, 0.3), -np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(arm.inverse([0.5, 0.0]), [0.0, 0.0], atol=1e-12)
    xy = _random_reachable(arm, 12, np.random.default_rng(3)).reshape(3, 4, 2)
    q = arm.inverse(xy)
    assert q.shape == (3, 4, 2)
    np.testing.assert_allclose(q[1, 2], arm.inverse(xy[1, 2]), atol=0)


# --------------------------------------------------------------------------
# Rest-to-rest profiles
# --------------------------------------------------------------------------
@pytest.mark.parametrize("profile", PROFILES)
def test_profile_boundary_conditions(profile):
    n = 20001
    h = 1.0 / (n - 1)
    s = rest_to_rest(n, profile)
    assert s[0] == 0.0 and s[-1] == 1.0
    assert np.all(np.diff(s) >= 0)  # monotone: no overshoot
    # End velocities by one-sided finite differences tend to zero (O(h)).
    assert abs(s[1] - s[0]) / h < 1e-3
    assert abs(s[-1] - s[-2]) / h < 1e-3
    # The exact derivatives the function reports agree with finite differences.
    ds = rest_to_rest(n, profile, derivative=1)
    dds = rest_to_rest(n, profile, derivative=2)
    assert ds[0] == 0.0 and ds[-1] == 0.0
    np.testing.assert_allclose((s[2:] - s[:-2]) / (2 * h), ds[1:-1], atol=1e-7)
    np.testing.assert_allclose((s[2:] - 2 * s[1:-1] + s[:-2]) / h**2, dds[1:-1], atol=1e-4)
    # Time symmetry s(1 - tau) = 1 - s(tau) (used by the mirrored reverse path),
    # to float64 rounding of the polynomial (terms up to ~15, so ~10 ulp of 1).
    np.testing.assert_allclose(s[::-1], 1.0 - s, rtol=0, atol=1e-14)


def test_profile_formulas():
    tau = np.linspace(0, 1, 11)
    np.testing.assert_allclose(rest_to_rest(11), 3 * tau**2 - 2 * tau**3, atol=1e-15)
    np.testing.assert_allclose(rest_to_rest(11, "min_jerk"), 10 * tau**3 - 15 * tau**4 + 6 * tau**5, atol=1e-15)


def test_cubic_has_the_least_integral_of_squared_acceleration():
    n = 4001
    h = 1.0 / (n - 1)
    tau = np.linspace(0.0, 1.0, n)
    cubic = _squared_acceleration_integral(rest_to_rest(n, "min_acceleration"), h)
    quintic = _squared_acceleration_integral(rest_to_rest(n, "min_jerk"), h)
    trapezoid = _squared_acceleration_integral(_trapezoid_velocity(tau), h)
    # Closed-form values: 12, 120/7 and 13.5.
    assert cubic == pytest.approx(12.0, rel=1e-3)
    assert quintic == pytest.approx(120.0 / 7.0, rel=1e-3)
    assert trapezoid == pytest.approx(13.5, rel=1e-2)
    assert cubic < trapezoid < quintic
    # Any other rest-to-rest motion: add c * tau^2 (1 - tau)^2, which keeps
    # s(0), s(1), s'(0) and s'(1).
    bump = tau**2 * (1.0 - tau) ** 2
    for c in (-2.0, -0.3, 0.05, 0.5, 3.0):
        other = _squared_acceleration_integral(rest_to_rest(n) + c * bump, h)
        assert other > cubic + 1e-3


# --------------------------------------------------------------------------
# Straight-line paths
# --------------------------------------------------------------------------
GENERIC_WAYPOINTS = np.array([[0.1, -0.2], [0.4, 0.1], [0.2, 0.35], [-0.1, 0.3]])
GENERIC_SEGMENTS = [0.8, 1.2, 0.6]
GENERIC_DWELLS = [0.2, 0.0, 0.4, 0.1]
GENERIC_DT = 0.02


@pytest.mark.parametrize("profile", PROFILES)
def test_straight_line_path_layout_and_lines(profile):
    time, xy = straight_line_path(GENERIC_WAYPOINTS, GENERIC_SEGMENTS, GENERIC_DWELLS, GENERIC_DT, profile=profile)
    dwell_steps = [10, 0, 20, 5]
    move_steps = [40, 60, 30]
    n = sum(dwell_steps) + sum(move_steps) + 1
    assert time.shape == (n,) and xy.shape == (n, 2)
    np.testing.assert_allclose(time, GENERIC_DT * np.arange(n), atol=1e-15)
    moves = _expected_moves(dwell_steps, move_steps)
    for k, (start, end) in enumerate(moves):
        a, b = GENERIC_WAYPOINTS[k], GENERIC_WAYPOINTS[k + 1]
        assert np.array_equal(xy[start], a) and np.array_equal(xy[end], b)
        segment = xy[start : end + 1]
        assert _distance_to_line(segment, a, b).max() < 1e-12
        # Between the two waypoints and moving forward along the line.
        along = (segment - a) @ (b - a) / np.dot(b - a, b - a)
        assert along.min() >= -1e-12 and along.max() <= 1 + 1e-12
        assert np.all(np.diff(along) > 0)
        # Following the profile: the fraction of the way matches s(tau).
        np.testing.assert_allclose(along, rest_to_rest(move_steps[k] + 1, profile), atol=1e-12)
    # Dwells: exactly at rest at the waypoint.
    dwell_starts = [0] + [end for _, end in moves]
    for k, (start, steps) in enumerate(zip(dwell_starts, dwell_steps)):
        assert np.all(xy[start : start + steps + 1] == GENERIC_WAYPOINTS[k])


def test_velocity_vanishes_at_waypoints():
    """Finite-difference speed at each arrival/departure -> 0 as dt -> 0 (first order)."""

    def boundary_speed_ratio(dt):
        time, xy = straight_line_path(GENERIC_WAYPOINTS, GENERIC_SEGMENTS, 0.0, dt)
        speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) / dt
        boundaries = np.round(np.cumsum([0.0] + GENERIC_SEGMENTS) / dt).astype(int)
        at_waypoints = np.concatenate([speed[boundaries[:-1]], speed[boundaries[1:] - 1]])
        return at_waypoints.max() / speed.max()

    coarse, fine = boundary_speed_ratio(0.02), boundary_speed_ratio(0.005)
    assert coarse < 0.1
    assert fine < 0.025
    assert fine / coarse < 0.3  # halves with dt halved: the continuous speed is zero there


def test_velocity_zero_during_dwells_and_at_paper_waypoints():
    task = paper_pick_and_place()
    velocity = np.diff(task.xy, axis=0) / task.dt
    joint_velocity = np.diff(task.joint_angles, axis=0) / task.dt
    move_steps = np.zeros(task.n_samples - 1, dtype=bool)
    for start, end in PAPER_MOVES:
        move_steps[start:end] = True
    # Every step outside a move is a dwell: exactly zero velocity.
    assert np.all(velocity[~move_steps] == 0.0)
    assert np.all(joint_velocity[~move_steps] == 0.0)
    assert np.count_nonzero(~move_steps) == 7 * PAPER_DWELL_STEPS
    # Within the moves the speed is nonzero, and the first/last step of each
    # move is small compared with the peak (the profile starts and ends at rest).
    speed = np.linalg.norm(velocity, axis=1)
    for start, end in PAPER_MOVES:
        assert np.all(speed[start:end] > 0)
        peak = speed[start:end].max()
        assert speed[start] < 0.15 * peak and speed[end - 1] < 0.15 * peak


# --------------------------------------------------------------------------
# Pick and place
# --------------------------------------------------------------------------
@pytest.mark.parametrize("profile", PROFILES)
def test_reverse_half_mirrors_forward_half(profile):
    task = paper_pick_and_place(profile=profile)
    np.testing.assert_allclose(task.xy[::-1], task.xy, rtol=0, atol=1e-12)
    np.testing.assert_allclose(task.joint_angles[::-1], task.joint_angles, rtol=0, atol=1e-12)
    # The middle sample is at the place location; the forward-only task is
    # exactly the first half.
    middle = task.n_samples // 2
    np.testing.assert_allclose(task.xy[middle], PAPER_STOPS["place"], atol=1e-15)
    forward = pick_and_place(TwoLinkArm(0.3, 0.3), **PAPER_STOPS, reverse=False, profile=profile)
    assert forward.n_samples == middle + 1 + PAPER_DWELL_STEPS // 2
    assert np.array_equal(forward.xy, task.xy[: forward.n_samples])
    np.testing.assert_allclose(forward.xy[-1], PAPER_STOPS["place"], atol=1e-15)


def test_paper_task_moves_on_straight_lines_between_the_stops():
    task = paper_pick_and_place()
    order = ["pick", "via1", "via2", "place", "via2", "via1", "pick"]
    assert list(task.moves) == PAPER_MOVES
    np.testing.assert_array_equal(task.waypoints, [PAPER_STOPS[name] for name in order])
    for k, (start, end) in enumerate(PAPER_MOVES):
        a, b = np.array(PAPER_STOPS[order[k]]), np.array(PAPER_STOPS[order[k + 1]])
        assert np.array_equal(task.xy[start], a) and np.array_equal(task.xy[end], b)
        assert _distance_to_line(task.xy[start : end + 1], a, b).max() < 1e-12


def test_direction_of_travel_changes_at_via_points():
    task = paper_pick_and_place()
    directions = [task.xy[end] - task.xy[start] for start, end in PAPER_MOVES[:3]]
    for before, after in zip(directions[:-1], directions[1:]):
        sine = (before[0] * after[1] - before[1] * after[0]) / (np.linalg.norm(before) * np.linalg.norm(after))
        assert abs(sine) > 0.5  # far from parallel or anti-parallel


def test_joint_reference_matches_inverse_kinematics():
    task = paper_pick_and_place()
    np.testing.assert_allclose(task.arm.forward(task.joint_angles), task.xy, rtol=0, atol=1e-12)
    np.testing.assert_allclose(task.joint_angles, task.arm.inverse(task.xy, "down"), atol=1e-12)
    assert np.abs(np.diff(task.joint_angles, axis=0)).max() < 0.1  # continuous at 20 Hz


def test_joint_reference_is_continuous_across_the_angle_wrap():
    """Paper stops rotated by pi + 0.5 rad about the base: q1 passes +-pi, no 2 pi jump allowed."""
    c, s = np.cos(np.pi + 0.5), np.sin(np.pi + 0.5)
    stops = {name: (c * x - s * y, s * x + c * y) for name, (x, y) in PAPER_STOPS.items()}
    task = pick_and_place(TwoLinkArm(0.3, 0.3), **stops)
    raw = task.arm.inverse(task.xy)
    assert np.abs(np.diff(raw[:, 0])).max() > np.pi  # the wrapped solution does jump
    assert np.abs(np.diff(task.joint_angles, axis=0)).max() < 0.1
    np.testing.assert_allclose(task.arm.forward(task.joint_angles), task.xy, rtol=0, atol=1e-12)
    assert np.array_equal(task.joint_angles[0], task.joint_angles[-1])


def test_paper_default_length_rest_and_periodicity():
    task = paper_pick_and_place()
    assert isinstance(task, PickAndPlace)
    assert task.dt == 0.05
    assert task.n_samples == 221 and task.time.shape == (221,)
    assert task.xy.shape == (221, 2) and task.joint_angles.shape == (221, 2)
    assert task.duration == pytest.approx(11.0, abs=1e-12)
    assert (task.arm.l1, task.arm.l2) == (0.3, 0.3)
    # Starts and ends at rest at the same joint angles, the pick configuration.
    q = task.joint_angles
    assert np.array_equal(q[0], q[-1])
    assert np.all(q[: PAPER_DWELL_STEPS + 1] == q[0])
    assert np.all(q[-PAPER_DWELL_STEPS - 1 :] == q[-1])
    np.testing.assert_allclose(task.xy[0], PAPER_STOPS["pick"], atol=1e-15)
    # Documented joint motions: about 0.76 rad and 0.64 rad.
    span = q.max(axis=0) - q.min(axis=0)
    np.testing.assert_allclose(span, [0.758, 0.642], atol=5e-3)
    assert np.all((0.5 <= span) & (span <= 1.0))
    # Read-only arrays.
    with pytest.raises(ValueError):
        task.joint_angles[0, 0] = 1.0


def test_timing_arguments_per_segment():
    task = pick_and_place(
        TwoLinkArm(0.3, 0.3), **PAPER_STOPS, dt=0.05, segment_duration=[1.0, 0.5, 1.5], dwell=[0.25, 0.1, 0.0, 1.0]
    )
    np.testing.assert_allclose(task.segment_durations, [1.0, 0.5, 1.5, 1.5, 0.5, 1.0])
    np.testing.assert_allclose(task.dwell_durations, [0.25, 0.1, 0.0, 1.0, 0.0, 0.1, 0.25])
    assert list(task.moves) == _expected_moves([5, 2, 0, 20, 0, 2], [20, 10, 30, 30, 10, 20])
    # dwells pick, via1, via2 twice and place once; moves 20 + 10 + 30 twice; both ends.
    assert task.n_samples == 2 * (5 + 2 + 0) + 20 + 2 * 60 + 1
    np.testing.assert_allclose(task.xy[::-1], task.xy, atol=1e-12)


# --------------------------------------------------------------------------
# Rejected inputs: PilcValueError / PilcTypeError naming the parameter
# --------------------------------------------------------------------------
ARM = TwoLinkArm(0.3, 0.3)


@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: ARM.inverse([0.7, 0.0]), r"^xy must lie in the arm's reachable annulus"),
        (lambda: ARM.inverse([[0.1, 0.1], [0.0, 0.61]]), r"^xy .*index \(1,\)"),
        (lambda: TwoLinkArm(0.3, 0.1).inverse([0.1, 0.0]), r"^xy must lie .*0\.2 <= \|xy\| <= 0\.4"),
        (lambda: ARM.inverse([0.3, 0.1], elbow="left"), r"^elbow must be one of \['down', 'up'\]"),
        (lambda: ARM.inverse([0.3, 0.1, 0.0]), r"^xy must be shaped \(\.\.\., 2\)"),
        (lambda: ARM.forward([0.3]), r"^q must be shaped \(\.\.\., 2\)"),
        (lambda: ARM.forward([np.nan, 0.0]), r"^q must be finite"),
        (lambda: TwoLinkArm(0.0, 0.3), r"^l1 \(link length\) must be positive"),
        (lambda: TwoLinkArm(0.3, -1.0), r"^l2 \(link length\) must be positive"),
        (lambda: rest_to_rest(1), r"^n_samples must be an integer >= 2"),
        (lambda: rest_to_rest(10, "bang_bang"), r"^profile must be one of"),
        (lambda: rest_to_rest(10, derivative=3), r"^derivative must be 0, 1 or 2"),
        (lambda: straight_line_path(GENERIC_WAYPOINTS, 1.0, 0.0, dt=0.0), r"^dt must be positive"),
        (lambda: straight_line_path(GENERIC_WAYPOINTS, 1.0, 0.0, dt=-0.05), r"^dt must be positive"),
        (
            lambda: straight_line_path(GENERIC_WAYPOINTS, [1.0, -0.5, 1.0], 0.0, dt=0.05),
            r"^segment_durations\[1\] must be positive",
        ),
        (
            lambda: straight_line_path(GENERIC_WAYPOINTS, [1.0, 0.0, 1.0], 0.0, dt=0.05),
            r"^segment_durations\[1\] must be positive",
        ),
        (
            lambda: straight_line_path(GENERIC_WAYPOINTS, 1.0, [0.0, 0.0, -0.1, 0.0], dt=0.05),
            r"^dwell_durations\[2\] must be >= 0",
        ),
        (
            lambda: straight_line_path(GENERIC_WAYPOINTS, 1.03, 0.0, dt=0.05),
            r"^segment_durations\[0\] must be a whole number of samples",
        ),
        (
            lambda: straight_line_path(GENERIC_WAYPOINTS, [1.0, 1.0], 0.0, dt=0.05),
            r"^segment_durations must be a number or have 3 entries",
        ),
        (
            lambda: straight_line_path(GENERIC_WAYPOINTS, 1.0, [0.0, 0.0], dt=0.05),
            r"^dwell_durations must be a number or have 4 entries",
        ),
        (lambda: straight_line_path([0.1, 0.2], 1.0, 0.0, dt=0.05), r"^waypoints must be shaped \(n_waypoints, 2\)"),
        (lambda: straight_line_path([[0.1, 0.2]], 1.0, 0.0, dt=0.05), r"^waypoints must be shaped \(n_waypoints, 2\)"),
        (
            lambda: straight_line_path(np.zeros((3, 3)), 1.0, 0.0, dt=0.05),
            r"^waypoints must be shaped \(n_waypoints, 2\)",
        ),
        (
            lambda: straight_line_path(GENERIC_WAYPOINTS, 1.0, 0.0, dt=0.05, profile="linear"),
            r"^profile must be one of \['min_acceleration', 'min_jerk'\]",
        ),
        (lambda: pick_and_place(ARM, **PAPER_STOPS, dt=0.0), r"^dt must be positive"),
        (lambda: pick_and_place(ARM, **PAPER_STOPS, dt=-1.0), r"^dt must be positive"),
        (lambda: pick_and_place(ARM, **PAPER_STOPS, segment_duration=-1.0), r"^segment_duration\[0\] must be positive"),
        (lambda: pick_and_place(ARM, **PAPER_STOPS, dwell=[0.5, 0.5, -0.5, 0.5]), r"^dwell\[2\] must be >= 0"),
        (lambda: pick_and_place(ARM, **PAPER_STOPS, dwell=0.33), r"^dwell\[0\] must be a whole number of samples"),
        (lambda: pick_and_place(ARM, **PAPER_STOPS, profile="trapezoid"), r"^profile must be one of"),
        (lambda: pick_and_place(ARM, **PAPER_STOPS, elbow="sideways"), r"^elbow must be one of"),
        (
            lambda: pick_and_place(ARM, **{**PAPER_STOPS, "place": (0.5, 0.4)}),
            r"^place is not reachable: xy must lie",
        ),
        (
            lambda: pick_and_place(ARM, **{**PAPER_STOPS, "via1": (0.45, 0.10, 0.0)}),
            r"^via1 must be a point \(x, y\) of shape \(2,\)",
        ),
        (
            lambda: pick_and_place(ARM, **{**PAPER_STOPS, "via2": PAPER_STOPS["via1"]}),
            r"^via2 must differ from via1",
        ),
        (
            # pick, via1, via2 on the line x = 0.45: no change of direction at via1.
            lambda: pick_and_place(ARM, **{**PAPER_STOPS, "via2": (0.45, 0.3)}),
            r"^via1 must change the direction of travel",
        ),
        (
            # via1, via2, place on the line y = 0.10 (travel reverses): rejected too.
            lambda: pick_and_place(ARM, **{**PAPER_STOPS, "place": (0.40, 0.10)}),
            r"^via2 must change the direction of travel",
        ),
        (
            # Every stop is reachable but the line via1 -> via2 crosses the hole
            # |xy| < 0.15 of an arm with unequal links.
            lambda: pick_and_place(
                TwoLinkArm(0.3, 0.15), pick=(0.3, 0.2), via1=(0.3, 0.05), via2=(-0.3, 0.05), place=(-0.3, 0.2)
            ),
            r"^the straight move via1 -> via2 leaves the arm's reachable workspace",
        ),
    ],
)
def test_rejected_inputs_name_the_parameter(call, pattern):
    with pytest.raises(PilcValueError, match=pattern):
        call()


@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: pick_and_place("arm", **PAPER_STOPS), r"^arm must be a TwoLinkArm"),
        (lambda: pick_and_place(ARM, **PAPER_STOPS, reverse="yes"), r"^reverse must be True or False"),
        (lambda: rest_to_rest(10, profile=3), r"^profile must be one of"),
        (lambda: rest_to_rest(2.5), r"^n_samples must be an integer"),
        (lambda: TwoLinkArm("long", 0.3), r"^l1 must be a real number"),
    ],
)
def test_rejected_types_name_the_parameter(call, pattern):
    with pytest.raises(PilcTypeError, match=pattern):
        call()
