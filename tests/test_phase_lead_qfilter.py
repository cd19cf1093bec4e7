"""Phase-lead / P-type / D-type ILC (paper eq. 40, docs/notes.md, notes 1, 17) and Q-filter ILC.

With ``e = r - y`` the phase-lead law is ``u_{k+1}(p) = u_k(p) + Gamma e_k(p + lead)``;
the Q-filter law is ``u_{k+1} = Q(q)[u_k + Gamma e_k(. + lead)]`` with a zero-phase
``Q = H^T H`` (Bristow, Tharayil & Alleyne 2006, eq. (5)), which converges where
``|Q (1 - L G)| < 1`` (Bristow et al. 2006, eq. (14)). References are computed by
hand in the tests.
"""

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import pilc
from pilc import DTypeILC, PhaseLeadILC, QFilterILC, simulate_trials
from pilc.errors import PilcValueError
from pilc.analysis import convergence_report, frequency_condition, trial_operator

# y(p+1) = 0.5 y(p) + u(p): G(z) = 1 / (z - 0.5)
FIRST_ORDER = (np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), 1.0)
# relative degree 2: G(z) = 0.5 / (z (z - 0.5)); lead 1 is one sample short
SECOND_ORDER_DELAY = (np.array([[0.5, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[0.5, 0.0]]), 1.0)


def _bump(n):
    return np.sin(np.pi * np.arange(n) / n) ** 2  # r(0) = 0


def _one_update(law, u, y, r):
    """One trial through the step protocol with u_k = u (first_input), returns u_{k+1}."""
    law.start_trial()
    for p in range(u.shape[0]):
        np.testing.assert_array_equal(law.step(y[p], r[p]), u[p])
    law.end_trial()
    return law.next_input


def _random_trial(n, m_u, m_y, seed):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, m_u)), rng.standard_normal((n, m_y)), rng.standard_normal((n, m_y))


def _by_hand(u, e, gain, lead):
    """u(p) + Gamma e(p + lead), zero past the end, written as a plain loop."""
    out = u.copy()
    n = u.shape[0]
    for p in range(n):
        if p + lead < n:
            out[p] = out[p] + gain @ e[p + lead]
    return out


@pytest.mark.parametrize("lead", [0, 1, 3, 7])
def test_scalar_phase_lead_update(lead):
    u, y, r = _random_trial(30, 1, 1, seed=lead)
    law = PhaseLeadILC(0.7, lead=lead, first_input=u)
    expected = _by_hand(u, r - y, np.array([[0.7]]), lead)
    np.testing.assert_allclose(_one_update(law, u, y, r), expected, rtol=0, atol=1e-14)


def test_per_channel_and_matrix_gains():
    u, y, r = _random_trial(25, 2, 2, seed=1)
    per_channel = PhaseLeadILC([0.5, 0.8], lead=2, first_input=u)
    np.testing.assert_allclose(
        _one_update(per_channel, u, y, r), _by_hand(u, r - y, np.diag([0.5, 0.8]), 2), rtol=0, atol=1e-14
    )
    gain = np.array([[1.0, 0.3], [-0.2, 0.7]])
    matrix = PhaseLeadILC(gain, lead=1, first_input=u)
    np.testing.assert_allclose(_one_update(matrix, u, y, r), _by_hand(u, r - y, gain, 1), rtol=0, atol=1e-14)


@pytest.mark.parametrize("lead", [1, 2])
def test_d_type_update(lead):
    """Arimoto D-type: u(p) + Gamma (e(p+lead) - e(p+lead-1)), zero past the end."""
    u, y, r = _random_trial(20, 1, 1, seed=7)
    e = (r - y)[:, 0]
    law = DTypeILC(0.4, lead=lead, first_input=u)
    expected = u[:, 0].copy()
    n = len(e)
    for p in range(n):
        ahead = e[p + lead] if p + lead < n else 0.0
        here = e[p + lead - 1] if p + lead - 1 < n else 0.0
        expected[p] += 0.4 * (ahead - here)
    np.testing.assert_allclose(_one_update(law, u, y, r)[:, 0], expected, rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    "make",
    [
        lambda u: PhaseLeadILC(np.array([[1.0, 0.3], [-0.2, 0.7]]), lead=2, first_input=u),
        lambda u: DTypeILC([0.3, 0.6], lead=1, first_input=u),
        lambda u: QFilterILC([0.5, 0.9], lead=3, cutoff=0.3, first_input=u),
    ],
    ids=["phase_lead", "d_type", "q_filter"],
)
def test_lifted_update_matches_the_actual_update(make):
    """(M_u, M_e) of lifted_update reproduce the law's u_{k+1} on random data."""
    u, y, r = _random_trial(40, 2, 2, seed=3)
    law = make(u)
    actual = _one_update(law, u, y, r)
    M_u, M_e = law.lifted_update(40)
    np.testing.assert_allclose(actual.reshape(-1), M_u @ u.reshape(-1) + M_e @ (r - y).reshape(-1), atol=1e-12)


def test_modest_gain_converges_and_high_gain_diverges():
    """G = 1/(z-0.5), lead 1: 1 - L G = ((1-g) z - 0.5) / (z - 0.5).

    g = 0.5: sup_w |1 - LG| = 2/3 (at w = pi), so with e(0) = 0 the error
    contracts at least by (2/3)^2 in E each trial. g = 4: |1 - LG(1)| = 7 and
    the lifted operator is triangular with diagonal 1 - g = -3.
    """
    n = 60
    r = _bump(n)
    modest = PhaseLeadILC(0.5, lead=1)
    E = simulate_trials(FIRST_ORDER, modest, r, 10).E
    assert np.all(E[1:] <= (2.0 / 3.0) ** 2 * E[:-1] * (1 + 1e-9))
    assert E[-1] < 1e-8 * E[0]
    high = PhaseLeadILC(4.0, lead=1)
    E_high = simulate_trials(FIRST_ORDER, high, r, 6).E  # grows ~9x per trial
    assert E_high[-1] > 10 * E_high[0]
    with pytest.raises(pilc.errors.DivergenceError, match="divergence limit"):
        simulate_trials(FIRST_ORDER, high, r, 12)  # the output passes 1e6 x max|r|

    _, magnitude = frequency_condition(FIRST_ORDER, modest.learning_response, n_points=2049)
    assert magnitude.max() < 1 and magnitude.max() == pytest.approx(2.0 / 3.0, rel=1e-9)
    _, magnitude = frequency_condition(FIRST_ORDER, high.learning_response, n_points=2049)
    assert magnitude.max() > 1 and magnitude.max() == pytest.approx(7.0, rel=1e-9)

    assert convergence_report(trial_operator(modest, FIRST_ORDER, n)).spectral_radius == pytest.approx(0.5, abs=1e-6)
    assert convergence_report(trial_operator(high, FIRST_ORDER, n)).spectral_radius == pytest.approx(3.0, abs=1e-6)


@pytest.mark.parametrize("gain, lead", [(0.7, 3), (1.0, 7), (0.2, 0)])
def test_frequency_condition_against_freqz(gain, lead):
    """|1 - Gamma e^{jw lead} G(e^{jw})| with G from scipy.signal.ss2tf + freqz (Sec. 5 model G_m)."""
    model = pilc.zoh(pilc.studies.chemical.model_transfer_function(), 0.25)
    law = PhaseLeadILC(gain, lead=lead)
    omega, magnitude = frequency_condition(model, law.learning_response, n_points=777)
    np.testing.assert_allclose(omega, np.linspace(0, np.pi, 777))
    num, den = scipy.signal.ss2tf(model.A, model.B, model.C, np.zeros((1, 1)))
    _, G = scipy.signal.freqz(num[0], den, worN=omega)
    expected = np.abs(1 - gain * np.exp(1j * omega * lead) * G)
    np.testing.assert_allclose(magnitude, expected, rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------- Q filter

def _butter_impulse(b, a, n):
    """Impulse response of b(z)/a(z) by the difference equation, as a plain loop."""
    x = np.zeros(n)
    x[0] = 1.0
    h = np.zeros(n)
    for p in range(n):
        acc = sum(b[i] * x[p - i] for i in range(len(b)) if p - i >= 0)
        acc -= sum(a[i] * h[p - i] for i in range(1, len(a)) if p - i >= 0)
        h[p] = acc / a[0]
    return h


def _H(cutoff, order, n):
    b, a = scipy.signal.butter(order, cutoff)
    h = _butter_impulse(b, a, n)
    return scipy.linalg.toeplitz(h, np.zeros(n))


@pytest.mark.parametrize("cutoff, order", [(0.2, 2), (0.5, 2), (0.1, 3)])
def test_q_filter_is_zero_phase_and_contractive(cutoff, order):
    """Lifted Q = H^T H: symmetric, PSD, ||Q||_2 <= 1; q_response = |H|^2 = DTFT of a middle row."""
    n = 300
    law = QFilterILC(1.0, cutoff=cutoff, order=order)
    Q = law.filter_matrix(n)
    np.testing.assert_allclose(Q, Q.T, atol=1e-13)
    H = _H(cutoff, order, n)
    np.testing.assert_allclose(Q, H.T @ H, atol=1e-12)
    assert np.linalg.norm(Q, 2) <= 1 + 1e-12
    assert np.linalg.eigvalsh(Q).min() >= -1e-12

    omega = np.linspace(0, np.pi, 65)
    row = Q[n // 2]
    lags = np.arange(n) - n // 2
    dtft = np.array([np.sum(row * np.exp(-1j * w * lags)) for w in omega])
    np.testing.assert_allclose(dtft.imag, 0, atol=1e-10)
    response = law.q_response(np.exp(1j * omega))
    np.testing.assert_allclose(response, dtft.real, atol=1e-9)
    b, a = scipy.signal.butter(order, cutoff)
    z = np.exp(1j * omega)
    own = np.abs(np.polyval(b, z) / np.polyval(a, z)) ** 2
    np.testing.assert_allclose(response, own, atol=1e-12)
    assert response[0] == pytest.approx(1.0, abs=1e-12)


def test_q_filter_update_by_hand():
    """u_{k+1} = Q (u_k + Gamma e_k(. + lead)) with Q = H^T H built in the test."""
    n = 80
    u, y, r = _random_trial(n, 1, 1, seed=21)
    law = QFilterILC(0.6, lead=4, cutoff=0.3, order=2, first_input=u)
    inner = _by_hand(u, r - y, np.array([[0.6]]), 4)
    H = _H(0.3, 2, n)
    np.testing.assert_allclose(_one_update(law, u, y, r), H.T @ H @ inner, atol=1e-12)


def test_q_filter_rescues_a_law_that_fails_the_frequency_condition():
    """Plant of relative degree 2 with lead 1: |1 - LG(-1)| = 4/3 > 1 and plain phase-lead drifts away;
    with a zero-phase low-pass Q (cutoff 0.2) |Q (1 - L G)| < 1 and the law settles."""
    n = 200
    r = _bump(n)
    plain = PhaseLeadILC(1.0, lead=1)
    filtered = QFilterILC(1.0, lead=1, cutoff=0.2)
    _, plain_mag = frequency_condition(SECOND_ORDER_DELAY, plain.learning_response, n_points=4096)
    _, q_mag = frequency_condition(SECOND_ORDER_DELAY, filtered.learning_response, filtered.q_response, n_points=4096)
    assert plain_mag.max() > 1
    assert q_mag.max() < 1
    assert convergence_report(trial_operator(filtered, SECOND_ORDER_DELAY, n)).spectral_radius < 1

    E_q = simulate_trials(SECOND_ORDER_DELAY, filtered, r, 30).E
    assert np.all(np.isfinite(E_q))
    assert np.all(E_q <= E_q[0])
    assert E_q[-1] <= 1.01 * E_q.min() and E_q[-1] < 1e-4 * E_q[0]

    E_plain = simulate_trials(SECOND_ORDER_DELAY, plain, r, 30).E
    assert E_plain[-1] > 100 * E_plain.min()  # plain phase-lead drifts away from its best error


# ---------------------------------------------------------------- bad input

def test_negative_scalar_gain_rejected_unless_allowed():
    with pytest.raises(PilcValueError, match="gain"):
        PhaseLeadILC(-0.5)
    with pytest.raises(PilcValueError, match="gain"):
        PhaseLeadILC([0.5, -0.1])
    with pytest.raises(PilcValueError, match="gain"):
        QFilterILC(-1.0)
    law = PhaseLeadILC(-0.5, allow_negative=True)
    assert law.gain[0, 0] == -0.5


def test_negative_definite_gain_matrix_rejected():
    with pytest.raises(PilcValueError, match="gain"):
        PhaseLeadILC(-np.eye(2))
    with pytest.raises(PilcValueError, match="gain"):
        PhaseLeadILC(np.array([[-1.0, 0.2], [0.2, -0.5]]))
    assert PhaseLeadILC(-np.eye(2), allow_negative=True).gain.shape == (2, 2)


def test_gain_size_must_match_the_plant():
    with pytest.raises(PilcValueError, match="plant"):
        simulate_trials(FIRST_ORDER, PhaseLeadILC(np.eye(2)), np.ones(10), 1)
    with pytest.raises(PilcValueError):
        simulate_trials(FIRST_ORDER, PhaseLeadILC(0.5, channels=2), np.ones(10), 1)


def test_negative_lead_rejected():
    with pytest.raises(PilcValueError, match="lead"):
        PhaseLeadILC(0.5, lead=-1)
    with pytest.raises(PilcValueError, match="lead"):
        QFilterILC(0.5, lead=-2)
    with pytest.raises(PilcValueError, match="lead"):
        DTypeILC(0.5, lead=0)


@pytest.mark.parametrize("cutoff", [0.0, 1.0, -0.1, 1.5])
def test_cutoff_outside_unit_interval_rejected(cutoff):
    with pytest.raises(PilcValueError, match="cutoff"):
        QFilterILC(0.5, cutoff=cutoff)
