"""Tests of the internal model D(z) (eq. 1), the augmented model (eqs. 2-4) and the ZOH
model of Sec. 5 (docs/notes.md, notes 3-6)."""

import control
import numpy as np
import pytest
import scipy.signal

import pilc
from pilc import InternalModel
from pilc.design import augment
from pilc.errors import PilcValueError


def _poly_from_roots(roots):
    """[1, d_1, ..., d_gamma] of prod (1 - z_i z^-1), from the roots z_i of z^gamma D(z)."""
    coefficients = np.poly(np.asarray(roots, dtype=complex))
    assert np.allclose(coefficients.imag, 0.0, atol=1e-12)
    return coefficients.real


def _unit_circle_roots(omega, multiplicity=1):
    return [np.exp(1j * omega), np.exp(-1j * omega)] * multiplicity


# ----------------------------------------------------------------------------
# D(z) coefficients, eq. (1)
# ----------------------------------------------------------------------------


def test_two_integrators_coefficients():
    """D = (1 - z^-1)^2 = 1 - 2 z^-1 + z^-2 (Sec. 5)."""
    D = InternalModel(integrators=2)
    np.testing.assert_array_equal(D.coefficients, [1.0, -2.0, 1.0])
    assert D.degree == 2
    np.testing.assert_array_equal(InternalModel.ramp().coefficients, [1.0, -2.0, 1.0])
    np.testing.assert_array_equal(InternalModel.constant().coefficients, [1.0, -1.0])


@pytest.mark.parametrize("omega", [0.1, 0.7, 2.0, 3.0])
def test_sinusoid_factor(omega):
    """A frequency w contributes 1 - 2 cos(w) z^-1 + z^-2 (eq. 1)."""
    D = InternalModel(integrators=0, frequencies=[omega])
    np.testing.assert_allclose(D.coefficients, [1.0, -2.0 * np.cos(omega), 1.0], rtol=0, atol=1e-15)
    assert D.degree == 2


def test_sinusoid_classmethod_with_integrator():
    """InternalModel.sinusoid(period) = (1 - z^-1)(1 - 2 cos(2 pi/period) z^-1 + z^-2)."""
    period = 16.0
    w = 2 * np.pi / period
    expected = _poly_from_roots([1.0] + _unit_circle_roots(w))
    np.testing.assert_allclose(InternalModel.sinusoid(period).coefficients, expected, rtol=0, atol=1e-14)


def test_multiplicities():
    """Integrator multiplicity n_0 and frequency multiplicity n_i (docs/notes.md, note 3)."""
    np.testing.assert_array_equal(InternalModel(integrators=3).coefficients, [1.0, -3.0, 3.0, -1.0])
    w1, w2 = 0.4, 1.3
    D = InternalModel(integrators=2, frequencies=[(w1, 2), w2])
    roots = [1.0, 1.0] + _unit_circle_roots(w1, 2) + _unit_circle_roots(w2)
    assert D.degree == 8
    np.testing.assert_allclose(D.coefficients, _poly_from_roots(roots), rtol=0, atol=1e-12)


def test_periodic_embeds_harmonics():
    """periodic(period, l) embeds 0 and 2 pi i / period, i = 1..l (eq. 1)."""
    period, harmonics = 50, 3
    D = InternalModel.periodic(period, harmonics)
    roots = [1.0]
    for i in range(1, harmonics + 1):
        roots += _unit_circle_roots(2 * np.pi * i / period)
    assert D.degree == 1 + 2 * harmonics
    np.testing.assert_allclose(D.coefficients, _poly_from_roots(roots), rtol=0, atol=1e-12)
    # the roots of z^gamma D(z) are exactly those frequencies
    found = np.sort_complex(np.roots(D.coefficients))
    np.testing.assert_allclose(found, np.sort_complex(np.array(roots, dtype=complex)), atol=1e-7)


def test_periodic_rejects_harmonics_above_nyquist():
    """Harmonics i * 2 pi / period >= pi cannot be embedded."""
    with pytest.raises(PilcValueError, match=r"harmonics \(below the Nyquist frequency for period 10\) must be .* <= 4, got 6"):
        InternalModel.periodic(10, 6)


def test_invalid_internal_models():
    """D(z) needs at least one factor; frequencies lie in (0, pi)."""
    with pytest.raises(PilcValueError, match="integrators >= 1 or at least one frequency"):
        InternalModel(integrators=0)
    with pytest.raises(PilcValueError, match="strictly between 0 and pi"):
        InternalModel(frequencies=[0.0])
    with pytest.raises(PilcValueError, match="period must exceed 2"):
        InternalModel.sinusoid(2.0)


# ----------------------------------------------------------------------------
# filtering: D(q^-1) annihilates the embedded signals, 1/D(q^-1) inverts it
# ----------------------------------------------------------------------------


def test_filter_annihilates_constant():
    """D = 1 - z^-1: D(q^-1) c = 0 for p >= gamma = 1."""
    x = np.full(60, 3.7)
    out = InternalModel.constant().filter(x)
    assert out[0] == pytest.approx(3.7)  # zero initial conditions: transient at p = 0
    np.testing.assert_allclose(out[1:], 0.0, atol=1e-10)


def test_filter_annihilates_ramp():
    """D = (1 - z^-1)^2: D(q^-1) (c0 + c1 p) = 0 for p >= 2 (Sec. 5)."""
    p = np.arange(80)
    x = 0.5 + 0.13 * p
    out = InternalModel.ramp().filter(x)
    np.testing.assert_allclose(out[2:], 0.0, atol=1e-10)
    assert abs(out[0]) > 0.1
    # one integrator is not enough for a ramp
    assert np.all(np.abs(InternalModel.constant().filter(x)[1:] - 0.13) < 1e-12)


@pytest.mark.parametrize("omega, phase", [(0.3, 0.0), (1.1, 0.8), (2.5, -2.0)])
def test_filter_annihilates_sinusoid_plus_offset(omega, phase):
    """D = (1 - z^-1)(1 - 2 cos(w) z^-1 + z^-2): sin(w p + phi) + c -> 0 after gamma = 3 samples."""
    p = np.arange(400)
    x = 1.7 * np.sin(omega * p + phase) - 0.4
    D = InternalModel(integrators=1, frequencies=[omega])
    assert D.degree == 3
    out = D.filter(x)
    np.testing.assert_allclose(out[3:], 0.0, atol=1e-10)
    # a different frequency is not annihilated
    other = D.filter(np.sin(1.3 * omega * p))
    assert np.max(np.abs(other[3:])) > 1e-2


def test_filter_annihilates_periodic_signal():
    """periodic(period, 2) annihilates offset + fundamental + 2nd harmonic (eq. 1)."""
    period = 40
    p = np.arange(300)
    w = 2 * np.pi / period
    x = 0.3 + np.cos(w * p + 0.2) - 0.5 * np.sin(2 * w * p)
    D = InternalModel.periodic(period, 2)
    out = D.filter(x)
    np.testing.assert_allclose(out[D.degree :], 0.0, atol=1e-10)


def test_filter_matches_difference_equation_and_shapes():
    """u^s(p) = u(p) + d_1 u(p-1) + ... + d_gamma u(p-gamma), zero initial conditions;
    (time,) and (time, channel) inputs keep their shapes."""
    rng = np.random.default_rng(3)
    D = InternalModel(integrators=1, frequencies=[0.9])
    d = D.coefficients
    u = rng.standard_normal((50, 2))
    expected = np.zeros_like(u)
    for k in range(50):
        for i, di in enumerate(d):
            if k - i >= 0:
                expected[k] += di * u[k - i]
    out = D.filter(u)
    assert out.shape == (50, 2)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-13)
    out1 = D.filter(u[:, 1])
    assert out1.shape == (50,)
    np.testing.assert_allclose(out1, expected[:, 1], rtol=0, atol=1e-13)


@pytest.mark.parametrize(
    "D",
    [InternalModel.constant(), InternalModel.ramp(), InternalModel(1, [0.5, (1.7, 2)]), InternalModel.periodic(30, 2)],
    ids=["constant", "ramp", "mixed", "periodic"],
)
def test_inverse_filter_inverts_filter(D):
    """u = u^s / D(q^-1), i.e. u(p) = u^s(p) - d_1 u(p-1) - ... (docs/notes.md, note 5)."""
    rng = np.random.default_rng(7)
    x = rng.standard_normal((120, 2))
    np.testing.assert_allclose(D.inverse_filter(D.filter(x)), x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(D.filter(D.inverse_filter(x)), x, rtol=0, atol=1e-9)
    # the recursion of docs/notes.md, note 5, written out
    d = D.coefficients
    us = rng.standard_normal(60)
    u = np.zeros(60)
    for k in range(60):
        u[k] = us[k] - sum(d[i] * u[k - i] for i in range(1, d.size) if k - i >= 0)
    # 1/D has unit-circle poles, so u grows and rounding in the two summation orders
    # accumulates: compare relative to the size of u
    np.testing.assert_allclose(D.inverse_filter(us), u, rtol=0, atol=1e-10 * np.max(np.abs(u)))


# ----------------------------------------------------------------------------
# augmented model, eq. (4), and the Sec. 5 model
# ----------------------------------------------------------------------------

PRINTED_AM = np.array([[1.8417, -0.8465], [1.0, 0.0]])
PRINTED_BM = np.array([[1.0], [0.0]])
PRINTED_CM = np.array([[0.003, 0.0027]])


def test_augment_reproduces_printed_section5_matrices():
    """Sec. 5: A_m, B_m, C_m with D = (1 - z^-1)^2 give the printed 4-state A, B, C (docs/notes.md, note 6)."""
    aug = augment((PRINTED_AM, PRINTED_BM, PRINTED_CM), InternalModel.ramp())
    A_printed = np.array(
        [[1.8417, -0.8465, 0, 0], [1, 0, 0, 0], [0.0082, -0.0025, 2, -1], [0, 0, 1, 0]]
    )
    B_printed = np.array([[1.0], [0.0], [0.003], [0.0]])
    C_printed = np.array([[0.0, 0.0, 1.0, 0.0]])
    np.testing.assert_allclose(aug.A, A_printed, rtol=0, atol=5e-5)
    np.testing.assert_allclose(aug.B, B_printed, rtol=0, atol=5e-5)
    np.testing.assert_array_equal(aug.C, C_printed)
    np.testing.assert_array_equal(np.round(aug.A, 4), A_printed)
    assert (aug.n1, aug.gamma, aug.m_u, aug.m_y, aug.n_states) == (2, 2, 1, 1, 4)


def test_zoh_of_section5_model():
    """G_m(s) = 1.2/((6s+1)(3s+1)) at dt = 0.25: poles exp(-dt/6), exp(-dt/3), DC gain 1.2,
    characteristic polynomial z^2 - 1.8792 z + 0.8825 (docs/notes.md, note 6), and samples of the
    analytic step response 1.2 - 2.4 e^(-t/6) + 1.2 e^(-t/3)."""
    dt = 0.25
    model = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), dt)
    assert isinstance(model, pilc.DiscreteModel)
    assert model.dt == dt
    poles = np.sort(np.linalg.eigvals(model.A).real)
    np.testing.assert_allclose(poles, np.sort([np.exp(-dt / 6), np.exp(-dt / 3)]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.eigvals(model.A).imag, 0.0, atol=1e-12)
    dc = model.C @ np.linalg.solve(np.eye(2) - model.A, model.B)
    np.testing.assert_allclose(dc, [[1.2]], rtol=1e-12)
    np.testing.assert_allclose(np.poly(model.A), [1.0, -1.8792, 0.8825], rtol=0, atol=5e-5)
    # step response at the samples
    n = 100
    x = np.zeros(2)
    y = np.empty(n)
    for k in range(n):
        y[k] = (model.C @ x)[0]
        x = model.A @ x + model.B[:, 0]
    t = dt * np.arange(n)
    np.testing.assert_allclose(y, 1.2 - 2.4 * np.exp(-t / 6) + 1.2 * np.exp(-t / 3), rtol=0, atol=1e-12)


def _mimo_plant(seed=5):
    rng = np.random.default_rng(seed)
    Am = rng.standard_normal((3, 3))
    Am *= 0.7 / np.max(np.abs(np.linalg.eigvals(Am)))
    Bm = rng.standard_normal((3, 2))
    Cm = rng.standard_normal((2, 3))
    return Am, Bm, Cm


def test_mimo_augmentation_block_structure():
    """Eq. (4): A = [[A_m, 0], [C_hat, A_d]], B = [B_m; C_m B_m; 0], C = [0 I 0 ... 0]
    for m_u = m_y = 2 and D with an integrator and two frequencies (gamma = 5)."""
    Am, Bm, Cm = _mimo_plant()
    D = InternalModel(integrators=1, frequencies=[0.4, 1.2])
    d = _poly_from_roots([1.0] + _unit_circle_roots(0.4) + _unit_circle_roots(1.2))
    gamma, m, n1 = 5, 2, 3
    aug = augment((Am, Bm, Cm, 0.1), D)
    n = n1 + gamma * m
    assert aug.A.shape == (n, n) and aug.B.shape == (n, 2) and aug.C.shape == (2, n)
    assert (aug.n1, aug.gamma, aug.m_u, aug.m_y) == (3, 5, 2, 2)
    I = np.eye(m)
    A_d = np.zeros((gamma * m, gamma * m))
    A_d[:m] = np.hstack([-d[i] * I for i in range(1, gamma + 1)])
    A_d[m:, : (gamma - 1) * m] = np.eye((gamma - 1) * m)
    C_hat = np.vstack([Cm @ Am, np.zeros(((gamma - 1) * m, n1))])
    A_expected = np.block([[Am, np.zeros((n1, gamma * m))], [C_hat, A_d]])
    B_expected = np.vstack([Bm, Cm @ Bm, np.zeros(((gamma - 1) * m, 2))])
    C_expected = np.hstack([np.zeros((m, n1)), I, np.zeros((m, (gamma - 1) * m))])
    np.testing.assert_allclose(aug.A, A_expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(aug.B, B_expected, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(aug.C, C_expected)
    # the poles of (4) are those of the plant and the roots of D (text after eq. 4)
    expected_poles = np.concatenate([np.linalg.eigvals(Am), np.roots(d)])
    got = np.linalg.eigvals(aug.A)
    for z in expected_poles:
        assert np.min(np.abs(got - z)) < 1e-6


def test_mimo_augmented_model_reproduces_plant_by_simulation():
    """Simulate the plant (2) with u, and the augmented model (4) with u^s = D(q^-1) u:
    the augmented output C x equals the plant output y, the output block of x holds
    y(p), ..., y(p-gamma+1), and C_m x^s = D(q^-1) y (eq. 3)."""
    Am, Bm, Cm = _mimo_plant()
    D = InternalModel(integrators=1, frequencies=[0.4, 1.2])
    gamma = D.degree
    aug = augment((Am, Bm, Cm), D)
    rng = np.random.default_rng(11)
    T = 150
    u = rng.standard_normal((T, 2))
    # plant (2), zero initial state (mu = 0)
    xm = np.zeros((T, 3))
    for k in range(T - 1):
        xm[k + 1] = Am @ xm[k] + Bm @ u[k]
    y = xm @ Cm.T
    # independent D(q^-1) filtering with scipy (zero initial conditions)
    d = D.coefficients
    us = scipy.signal.lfilter(d, [1.0], u, axis=0)
    ys = scipy.signal.lfilter(d, [1.0], y, axis=0)
    xs = scipy.signal.lfilter(d, [1.0], xm, axis=0)
    # augmented model (4), x(0) = 0 because x_m and y vanish for p <= 0
    x = np.zeros(aug.n_states)
    y_aug = np.empty((T, 2))
    for k in range(T):
        y_aug[k] = aug.C @ x
        np.testing.assert_allclose(x[:3], xs[k], rtol=0, atol=1e-9)
        for i in range(gamma):
            expected = y[k - i] if k - i >= 0 else np.zeros(2)
            np.testing.assert_allclose(x[3 + 2 * i : 5 + 2 * i], expected, rtol=0, atol=1e-9)
        x = aug.A @ x + aug.B @ us[k]
    np.testing.assert_allclose(y_aug, y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(xs @ Cm.T, ys, rtol=0, atol=1e-9)
    assert np.max(np.abs(y)) > 0.1


def test_augment_accepts_statespace_and_rejects_continuous():
    """augment takes a discrete control.StateSpace; a continuous model must be discretised first."""
    sys_d = control.ss(PRINTED_AM, PRINTED_BM, PRINTED_CM, 0, 0.25)
    aug = augment(sys_d, InternalModel.ramp())
    assert aug.A.shape == (4, 4)
    sys_c = control.ss(-np.eye(2), PRINTED_BM, PRINTED_CM, 0)
    with pytest.raises(PilcValueError, match="continuous-time"):
        augment(sys_c, InternalModel.ramp())
    with pytest.raises(pilc.errors.PilcTypeError, match="InternalModel"):
        augment(sys_d, [1, -1])
