"""Tests of the discrete Laguerre functions (paper eqs. 9-13 and 24, docs/notes.md, notes 7, 8, 10)."""

import numpy as np
import pytest
from scipy.signal import lfilter

from pilc.design.laguerre import LaguerreBasis, StackedLaguerre, as_bases
from pilc.errors import PilcValueError

A_VALUES = [0.0, 0.35, 0.6, 0.9]


def _horizon(a, N):
    """A horizon after which every l_h(m) (h <= N) is below machine precision."""
    if a == 0.0:
        return N + 5
    # l_h(m) ~ m^(h-1) a^m; 0.9^2000 ~ 1e-92 swamps any polynomial factor.
    return 2000


def _impulse_responses(a, N, n_samples, cascade=True):
    """Impulse responses of Gamma_h(z), h = 1..N, of eq. (10), via scipy.signal.lfilter.

    Gamma_h(z) = sqrt(1-a^2)/(1 - a z^-1) * ((z^-1 - a)/(1 - a z^-1))^(h-1).
    With ``cascade`` the factors are applied one after the other (first-order
    numerator/denominator pairs); otherwise the expanded polynomials
    sqrt(1-a^2) (z^-1 - a)^(h-1) / (1 - a z^-1)^h are used in one lfilter call.
    The expanded direct form has an h-fold pole at a and loses accuracy for a
    near 1 (about 6e-10 for a = 0.9, h = 7, checked against exact rational
    arithmetic), so it is only used for moderate a.
    """
    impulse = np.zeros(n_samples)
    impulse[0] = 1.0
    out = np.empty((n_samples, N))
    if cascade:
        signal = lfilter([np.sqrt(1.0 - a * a)], [1.0, -a], impulse)
        for h in range(N):
            out[:, h] = signal
            signal = lfilter([-a, 1.0], [1.0, -a], signal)
        return out
    numerator = np.array([np.sqrt(1.0 - a * a)])
    denominator = np.array([1.0, -a])
    for h in range(N):
        out[:, h] = lfilter(numerator, denominator, impulse)
        numerator = np.convolve(numerator, [-a, 1.0])
        denominator = np.convolve(denominator, [1.0, -a])
    return out


@pytest.mark.parametrize("a", A_VALUES)
def test_orthonormality(a):
    """sum_m L(m) L(m)^T = I over a long horizon (docs/notes.md, note 7; used in eqs. 16-18)."""
    N = 8
    L = LaguerreBasis(a, N).matrix(_horizon(a, N))
    np.testing.assert_allclose(L.T @ L, np.eye(N), rtol=0, atol=1e-12)


@pytest.mark.parametrize("a", A_VALUES)
def test_matrix_rows_are_impulse_responses_of_eq10(a):
    """Row m of .matrix() is L(m)^T = [l_1(m) ... l_N(m)], l_h the impulse response of (10)."""
    N, n_samples = 7, 300
    expected = _impulse_responses(a, N, n_samples, cascade=True)
    got = LaguerreBasis(a, N).matrix(n_samples)
    assert got.shape == (n_samples, N)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("a", [0.0, 0.35, 0.6])
def test_matrix_rows_match_expanded_polynomials_of_eq10(a):
    """Same as above with the expanded numerator/denominator polynomials of (10) in z^-1."""
    N, n_samples = 7, 300
    expected = _impulse_responses(a, N, n_samples, cascade=False)
    np.testing.assert_allclose(LaguerreBasis(a, N).matrix(n_samples), expected, rtol=0, atol=1e-12)


def test_a_zero_gives_unit_pulses():
    """a = 0: l_h(m) = delta(m - h + 1), standard MPC (text after eq. 12, docs/notes.md, note 10)."""
    N, n_samples = 6, 15
    basis = LaguerreBasis(0.0, N)
    np.testing.assert_array_equal(basis.matrix(n_samples), np.eye(n_samples, N))
    np.testing.assert_array_equal(basis.L0, np.eye(N)[0])


@pytest.mark.parametrize("a", [0.0, 0.35, 0.6, 0.9])
def test_A_L_closed_form(a):
    """A_L of eq. (12) as corrected in docs/notes.md, note 7: lower-triangular Toeplitz,
    a on the diagonal and (-a)^(i-j-1) (1-a^2) at (i, j), i > j."""
    N = 6
    beta = 1.0 - a * a
    expected = np.zeros((N, N))
    for i in range(N):
        for j in range(N):
            if i == j:
                expected[i, j] = a
            elif i > j:
                expected[i, j] = (-a) ** (i - j - 1) * beta
    got = LaguerreBasis(a, N).A_L
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)
    assert np.allclose(np.triu(got, 1), 0.0)


@pytest.mark.parametrize("a", [0.0, 0.35, 0.9])
def test_L0_closed_form(a):
    """L(0) = sqrt(1-a^2) [1, -a, a^2, ..., (-a)^(N-1)]^T (after eq. 12)."""
    N = 6
    expected = np.sqrt(1.0 - a * a) * np.array([(-a) ** k for k in range(N)])
    np.testing.assert_allclose(LaguerreBasis(a, N).L0, expected, rtol=0, atol=1e-15)


def test_A_L_printed_signs_would_fail():
    """Printed (12) ends its first column with -a^(N-2) beta; the recursion of (10)
    needs alternating signs, so for N = 4 the entry (3, 0) is +a^2 beta (docs/notes.md, note 7)."""
    a = 0.5
    A_L = LaguerreBasis(a, 4).A_L
    assert A_L[2, 0] == pytest.approx(-a * (1 - a * a))
    assert A_L[3, 0] == pytest.approx(a * a * (1 - a * a))
    # and it does satisfy L(m+1) = A_L L(m) for the lfilter impulse responses (eq. 11)
    L = _impulse_responses(a, 4, 50)
    np.testing.assert_allclose(L[1:], L[:-1] @ A_L.T, rtol=0, atol=1e-14)


def test_stacked_laguerre_matches_per_input_products():
    """u^s(m) = L_blk(m)^T eta with one basis per input (eq. 24, docs/notes.md, note 8)."""
    rng = np.random.default_rng(12)
    b1, b2 = LaguerreBasis(0.3, 4), LaguerreBasis(0.7, 6)
    stacked = StackedLaguerre([b1, b2])
    assert stacked.n_coefficients == 10
    assert stacked.n_inputs == 2
    eta = rng.standard_normal(10)
    n_samples = 40
    columns = stacked.columns(n_samples)
    assert columns.shape == (n_samples, 10, 2)
    u = np.einsum("mia,i->ma", columns, eta)
    # independent: impulse responses of (10) per input
    u1 = _impulse_responses(0.3, 4, n_samples) @ eta[:4]
    u2 = _impulse_responses(0.7, 6, n_samples) @ eta[4:]
    np.testing.assert_allclose(u[:, 0], u1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u[:, 1], u2, rtol=0, atol=1e-12)


def test_stacked_laguerre_block_orthonormality():
    """sum_m L_blk(m) R L_blk(m)^T = blkdiag(r_j I_{N_j}) for diagonal R (docs/notes.md, note 8)."""
    stacked = StackedLaguerre([LaguerreBasis(0.3, 4), LaguerreBasis(0.7, 6)])
    columns = stacked.columns(1500)
    R = np.diag([2.0, 5.0])
    R_L = np.einsum("mia,ab,mjb->ij", columns, R, columns)
    expected = np.diag([2.0] * 4 + [5.0] * 6)
    np.testing.assert_allclose(R_L, expected, rtol=0, atol=1e-12)


def test_as_bases_scalar_and_sequences():
    """as_bases expands a common (a, N) or per-input (a_j, N_j) (Sec. 3, MIMO remark)."""
    common = as_bases(0.4, 5, 3)
    assert [(b.a, b.N) for b in common] == [(0.4, 5)] * 3
    per_input = as_bases([0.2, 0.6], [3, 7], 2)
    assert [(b.a, b.N) for b in per_input] == [(0.2, 3), (0.6, 7)]
    given = [LaguerreBasis(0.1, 2), LaguerreBasis(0.5, 4)]
    assert as_bases(given, None, 2) == given
    with pytest.raises(PilcValueError, match="one per input"):
        as_bases([0.2, 0.6, 0.7], 4, 2)


@pytest.mark.parametrize("a", [-0.1, 1.0, 1.5])
def test_invalid_scaling_factor(a):
    """0 <= a < 1 is required by eq. (10)."""
    with pytest.raises(PilcValueError, match="0 <= a < 1"):
        LaguerreBasis(a, 3)
