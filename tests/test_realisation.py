"""Tests of pilc.lti.realisation: realising, reducing and discretising eq. (39).

Every check compares with a computation that does not go through the code
under test: transfer functions evaluated with ``np.polyval``, DC gains
``num[-1] / den[-1]``, discrete poles ``exp(dt * roots(den))``,
``control.step_response`` of each SISO transfer function, and python-control's
own balanced truncation (slycot).
"""

import control
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import pilc
from pilc.lti.models import as_discrete_model
from pilc.lti.realisation import Realisation, from_transfer_matrix, step_responses
from pilc.studies.robot.data import robot_transfer_matrix

DT = 0.05
STEP_SAMPLES = 400  # 20 s: the slowest mode (Re p = -0.76) has decayed by 2e-7
ORDERS = (8, 12, 18, 24)

SMALL_NUM = [[[2.0], [1.0, 3.0]], [[1.0], [0.5, 0.0]]]
SMALL_DEN = [[[1.0, 1.0], [1.0, 2.0, 5.0]], [[1.0, 3.0, 5.0], [1.0, 7.0, 12.0]]]


def tf_response(num, den, omega):
    """Transfer matrix evaluated directly from the coefficients at s = j omega."""
    s = 1j * omega
    return np.array([[np.polyval(n, s) / np.polyval(d, s) for n, d in zip(nr, dr)] for nr, dr in zip(num, den)])


def ss_response(system, omega):
    A, B, C = (np.asarray(system.A), np.asarray(system.B), np.asarray(system.C))
    return C @ np.linalg.solve(1j * omega * np.eye(A.shape[0]) - A, B)


def hinf_on_grid(sys_a, sys_b, omegas):
    return max(np.linalg.norm(ss_response(sys_a, w) - ss_response(sys_b, w), 2) for w in omegas)


@pytest.fixture(scope="module")
def robot():
    num, den = robot_transfer_matrix()
    return num, den


@pytest.fixture(scope="module")
def robot_minimal(robot):
    return from_transfer_matrix(*robot, DT)


@pytest.fixture(scope="module")
def robot_reduced(robot):
    return {order: from_transfer_matrix(*robot, DT, order=order) for order in ORDERS}


# --- small example -------------------------------------------------------------


@pytest.mark.parametrize("order", [None, 7])
def test_small_matrix_frequency_response_equals_polyval(order):
    result = from_transfer_matrix(SMALL_NUM, SMALL_DEN, DT, order=order)
    assert isinstance(result, Realisation)
    assert result.full_order == 1 + 2 + 2 + 2
    assert result.minimal_order == 7
    systems = [result.continuous_full, result.continuous]
    for omega in [0.0, 0.1, 0.7, 1.0, 3.7, 10.0, 100.0]:
        expected = tf_response(SMALL_NUM, SMALL_DEN, omega)
        for system in systems:
            got = ss_response(system, omega)
            # atol only matters for G22(0) = 0 (its numerator is 0.5 s).
            np.testing.assert_allclose(got, expected, rtol=1e-8, atol=1e-15)


def test_small_matrix_reduced_below_minimal_is_not_exact():
    result = from_transfer_matrix(SMALL_NUM, SMALL_DEN, DT, order=3)
    err = max(np.abs(ss_response(result.continuous, w) - tf_response(SMALL_NUM, SMALL_DEN, w)).max() for w in [0.3, 3.0])
    assert err > 1e-6  # a 3-state model cannot reproduce a 7-state one


def test_shared_poles_are_removed_by_the_minimal_realisation():
    # Column 1 is [1; 2] / (s + 1), column 2 is [1; 1] / (s + 2): McMillan degree 2.
    num = [[[1.0], [1.0]], [[2.0], [1.0]]]
    den = [[[1.0, 1.0], [1.0, 2.0]], [[1.0, 1.0], [1.0, 2.0]]]
    result = from_transfer_matrix(num, den, DT)
    assert result.full_order == 4
    assert result.minimal_order == 2
    assert result.order == 2
    assert result.error_bound < 1e-12
    for omega in [0.0, 0.5, 2.0, 20.0]:
        np.testing.assert_allclose(ss_response(result.continuous, omega), tf_response(num, den, omega), rtol=1e-10)
    with pytest.raises(pilc.errors.PilcValueError, match="order"):
        from_transfer_matrix(num, den, DT, order=3)


def test_exact_pole_zero_cancellation_in_an_entry_is_dropped():
    # (s + 1) / ((s + 1)(s + 2)) = 1 / (s + 2)
    result = from_transfer_matrix([[[1.0, 1.0]]], [[[1.0, 3.0, 2.0]]], DT)
    assert result.full_order == 1
    np.testing.assert_allclose(result.continuous.A, [[-2.0]], rtol=1e-12)
    np.testing.assert_allclose(result.full.A, [[np.exp(-2.0 * DT)]], rtol=1e-12)


def test_zero_entry_has_no_states():
    num = [[[1.0], [0.0]]]
    den = [[[1.0, 1.0], [1.0, 5.0]]]
    result = from_transfer_matrix(num, den, DT)
    assert result.full_order == 1
    np.testing.assert_allclose(ss_response(result.continuous_full, 1.0), tf_response(num, den, 1.0), rtol=1e-12)


# --- eq. (39) as printed ---------------------------------------------------------------


def test_robot_coefficients_as_printed(robot):
    num, den = robot
    degrees = [[(len(n) - 1, len(d) - 1) for n, d in zip(nr, dr)] for nr, dr in zip(num, den)]
    assert degrees == [[(9, 12), (7, 10)], [(7, 10), (9, 12)]]
    for row in den:
        for d in row:
            assert d[0] == 5.25e-5
    assert num[0][0][-1] == 7.6e8 and den[0][0][-1] == 7.6e8
    assert num[1][1][-1] == 7.6e8 and den[1][1][-1] == 7.6e8
    assert num[0][1][-3:] == [-4.52e4, 0.0, 0.0] and num[1][0][-3:] == [-6.64e4, 0.0, 0.0]
    assert den[0][1][7] == 2.9e5 and den[0][1][-1] == 6.323e6 and den[1][0][-1] == 5.3e6
    assert den[0][0][1] == 0.01463 and den[1][1][6] == 1.48e5 and num[1][1][0] == 0.027


def test_robot_full_order_is_sum_of_entry_degrees(robot_minimal):
    assert robot_minimal.full_order == 12 + 10 + 10 + 12 == 44
    assert robot_minimal.minimal_order == 44
    assert robot_minimal.order == 44
    assert len(robot_minimal.hankel_singular_values) == 44


def test_robot_dc_gain_is_identity(robot, robot_minimal):
    num, den = robot
    tf_dc = np.array([[n[-1] / d[-1] for n, d in zip(nr, dr)] for nr, dr in zip(num, den)])
    np.testing.assert_array_equal(tf_dc, np.eye(2))  # G11(0) = 7.6e8 / 7.6e8, G12(0) = G21(0) = 0
    continuous = robot_minimal.continuous_full
    continuous_dc = -np.asarray(continuous.C) @ np.linalg.solve(np.asarray(continuous.A), np.asarray(continuous.B))
    np.testing.assert_allclose(continuous_dc, tf_dc, rtol=0, atol=1e-9)
    np.testing.assert_allclose(robot_minimal.full.dc_gain(), tf_dc, rtol=0, atol=1e-9)
    np.testing.assert_allclose(robot_minimal.model.dc_gain(), tf_dc, rtol=0, atol=1e-9)


def test_robot_frequency_response_equals_polyval(robot, robot_minimal):
    num, den = robot
    for omega in [0.05, 1.0, 7.85, 16.5, 100.0, 1000.0]:
        expected = tf_response(num, den, omega)
        np.testing.assert_allclose(ss_response(robot_minimal.continuous_full, omega), expected, rtol=1e-8)
        np.testing.assert_allclose(ss_response(robot_minimal.continuous, omega), expected, rtol=1e-8)


def test_robot_discrete_poles_are_exp_of_the_continuous_poles(robot, robot_minimal):
    num, den = robot
    expected = np.exp(DT * np.concatenate([np.roots(d) for row in den for d in row]))
    got = np.linalg.eigvals(robot_minimal.full.A)
    distance = np.abs(expected[:, None] - got[None, :])
    rows, cols = linear_sum_assignment(distance)
    assert np.max(distance[rows, cols]) < 1e-9
    assert np.max(np.abs(got)) < 1.0
    assert robot_minimal.report()["pole_modulus_full"] == pytest.approx(np.max(np.abs(expected)), abs=1e-9)


def test_robot_full_step_response_matches_transfer_functions(robot, robot_minimal):
    num, den = robot
    times = np.arange(STEP_SAMPLES) * DT
    ours = step_responses(robot_minimal.full, STEP_SAMPLES)
    for i in range(2):
        for j in range(2):
            reference = control.step_response(control.tf(num[i][j], den[i][j]), T=times).outputs
            np.testing.assert_allclose(ours[:, i, j], np.ravel(reference), rtol=0, atol=1e-9)
    # The diagonal settles at the unit DC gain, the off-diagonal returns to zero.
    np.testing.assert_allclose(ours[-1], np.eye(2), atol=1e-5)


def test_robot_hankel_singular_values_match_slycot(robot_minimal):
    pytest.importorskip("slycot")
    reference = control.hsvd(robot_minimal.continuous_full)
    hsv = robot_minimal.hankel_singular_values
    assert np.all(np.diff(hsv) <= 0)
    # slycot's smallest values lose accuracy (they span 11 decades); compare the top 20.
    np.testing.assert_allclose(hsv[:20], reference[:20], rtol=1e-8)


def test_robot_report_is_well_conditioned(robot_minimal):
    report = robot_minimal.report()
    assert report["full_order"] == 44
    # A companion form of the 12th-order denominators has cond(A) ~ 2.5e13.
    assert report["cond_A_continuous"] < 1e4
    assert report["cond_balancing_transform"] < 1e4
    assert report["cond_entry_transform_max"] < 1e4
    assert report["step_horizon"] > 300
    assert report["max_step_difference"] < 1e-12  # minimal == full here


# --- balanced reduction ----------------------------------------------------------------


def test_reduced_models_keep_dc_gain_and_stability(robot_reduced):
    for order, result in robot_reduced.items():
        assert result.order == result.model.n_states == order
        np.testing.assert_allclose(result.model.dc_gain(), np.eye(2), rtol=0, atol=1e-9)
        assert np.max(np.abs(np.linalg.eigvals(result.model.A))) < 1.0
        assert np.max(np.linalg.eigvals(result.continuous.A).real) < 0.0


def test_reduced_step_error_decreases_with_order(robot_reduced, robot_minimal):
    full_step = step_responses(robot_minimal.full, STEP_SAMPLES)
    errors = []
    for order in ORDERS:
        result = robot_reduced[order]
        error = np.max(np.abs(step_responses(result.model, STEP_SAMPLES) - full_step))
        assert result.report(horizon=STEP_SAMPLES)["max_step_difference"] == pytest.approx(error, rel=1e-12)
        errors.append(error)
    assert all(later < earlier for earlier, later in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-3
    bounds = [robot_reduced[order].error_bound for order in ORDERS]
    assert all(later < earlier for earlier, later in zip(bounds, bounds[1:]))


def test_error_bound_is_twice_the_discarded_hankel_tail(robot_reduced, robot_minimal):
    hsv = robot_minimal.hankel_singular_values
    for order, result in robot_reduced.items():
        assert result.error_bound == pytest.approx(2 * hsv[order:].sum(), rel=1e-12)
        np.testing.assert_allclose(result.hankel_singular_values, hsv, rtol=1e-10)


def test_reduction_error_respects_the_bounds(robot_reduced, robot_minimal, robot):
    omegas = np.logspace(-2, 3, 1200)
    full = robot_minimal.continuous_full
    for order in (8, 18):
        corrected = robot_reduced[order]
        assert hinf_on_grid(corrected.continuous, full, omegas) <= corrected.total_error_bound
        plain = from_transfer_matrix(*robot, DT, order=order, match_dc=False)
        assert plain.dc_correction_bound == 0.0
        plain_error = hinf_on_grid(plain.continuous, full, omegas)
        # Glover: sigma_{r+1} <= ||G - G_r||_inf <= 2 * sum(sigma_{r+1..n}).
        assert plain.hankel_singular_values[order] <= plain_error <= plain.error_bound
        # The DC correction is the only difference between the two reduced models.
        correction = hinf_on_grid(corrected.continuous, plain.continuous, omegas)
        assert 0.0 < correction <= corrected.dc_correction_bound


def test_truncation_without_dc_matching_equals_python_control_balred(robot, robot_minimal):
    pytest.importorskip("slycot")
    omegas = [0.0, 0.3, 3.0, 8.0, 30.0, 300.0]
    for order in (8, 18):
        ours = from_transfer_matrix(*robot, DT, order=order, match_dc=False).continuous
        theirs = control.balred(robot_minimal.continuous_full, order, method="truncate")
        for omega in omegas:
            np.testing.assert_allclose(ss_response(ours, omega), ss_response(theirs, omega), rtol=0, atol=1e-10)


def test_error_bound_selects_smallest_sufficient_order(robot, robot_minimal):
    hsv = robot_minimal.hankel_singular_values
    for target in (0.1, 1e-2, 1e-4):
        result = from_transfer_matrix(*robot, DT, error_bound=target)
        order = result.order
        assert 2 * hsv[order:].sum() < target <= 2 * hsv[order - 1 :].sum()
        assert result.error_bound < target


def test_report_dc_and_poles(robot_reduced):
    report = robot_reduced[18].report()
    assert report["order"] == 18
    np.testing.assert_allclose(report["dc_gain_full"], np.eye(2), atol=1e-9)
    np.testing.assert_allclose(report["dc_gain_reduced"], np.eye(2), atol=1e-9)
    assert report["dc_gain_difference"] < 1e-9
    assert 0.9 < report["pole_modulus_reduced"] < 1.0
    assert report["pole_modulus_full"] == pytest.approx(
        np.max(np.abs(np.linalg.eigvals(robot_reduced[18].full.A))), rel=1e-12
    )


def test_models_plug_into_pilc(robot_reduced):
    model = as_discrete_model(robot_reduced[18].model)
    assert model.dt == DT and model.n_inputs == 2 and model.n_outputs == 2


# --- input validation ------------------------------------------------------------------


@pytest.mark.parametrize(
    "num, den, kwargs, match",
    [
        ([[[1.0], [1.0]], [[1.0]]], [[[1.0, 1.0], [1.0, 1.0]], [[1.0, 1.0]]], {}, "num is ragged"),
        ([[[1.0]]], [[[1.0, 1.0], [1.0, 2.0]]], {}, "same shape"),
        ([[[1.0, 0.0, 0.0]]], [[[1.0, 1.0]]], {}, "not proper"),
        ([[[1.0, 0.0]]], [[[1.0, 1.0]]], {}, "strictly proper"),
        ([[[1.0]]], [[[1.0, -1.0]]], {}, "nonnegative real part"),
        ([[[1.0]]], [[[0.0, 0.0]]], {}, "zero polynomial"),
        ([[[1.0]]], [[[1.0, np.nan]]], {}, "finite"),
        ([[[1.0]]], [[[1.0, 1.0]]], {"dt": 0.0}, "dt"),
        ([[[1.0]]], [[[1.0, 1.0]]], {"dt": -0.1}, "dt"),
        ([[[1.0]]], [[[1.0, 1.0]]], {"order": 0}, "order"),
        ([[[1.0]]], [[[1.0, 1.0]]], {"order": 2}, "order"),
        ([[[1.0]]], [[[1.0, 1.0]]], {"order": 1, "error_bound": 0.1}, "not both"),
        ([[[1.0]]], [[[1.0, 1.0]]], {"error_bound": -1.0}, "error_bound"),
        ([], [], {}, "num"),
    ],
)
def test_bad_input_raises_value_error(num, den, kwargs, match):
    kwargs = {"dt": DT, **kwargs}
    with pytest.raises(pilc.errors.PilcValueError, match=match):
        from_transfer_matrix(num, den, **kwargs)


def test_order_above_full_order_of_robot_is_rejected(robot):
    with pytest.raises(pilc.errors.PilcValueError, match="order must be <= the minimal order 44"):
        from_transfer_matrix(*robot, DT, order=45)


@pytest.mark.parametrize(
    "num, kwargs, match",
    [
        (1.0, {}, "num"),
        ([[["a"]]], {}, r"num\[0\]\[0\]"),
        ([[[1.0]]], {"order": 1.5}, "order"),
        ([[[1.0]]], {"dt": "0.05"}, "dt"),
    ],
)
def test_bad_types_raise_type_error(num, kwargs, match):
    kwargs = {"dt": DT, **kwargs}
    with pytest.raises(pilc.errors.PilcTypeError, match=match):
        from_transfer_matrix(num, [[[1.0, 1.0]]], **kwargs)


def test_dc_matching_needs_enough_states():
    # One state cannot hold the DC gains of two independent inputs.
    num = [[[1.0], [1.0]], [[1.0], [-1.0]]]
    den = [[[1.0, 1.0], [1.0, 3.0]], [[1.0, 1.0], [1.0, 3.0]]]
    with pytest.raises(pilc.errors.PilcValueError, match="cannot match the DC gain"):
        from_transfer_matrix(num, den, DT, order=1)
    assert from_transfer_matrix(num, den, DT, order=1, match_dc=False).order == 1
