"""Norm-optimal ILC (Amann, Owens & Rogers 1996; paper Sec. 6, docs/notes.md, note 16).

The update minimises ``J(u) = ||e_k - G (u - u_k)||_Q^2 + ||u - u_k||_R^2 + ||u||_S^2``
(input-change penalty, docs/notes.md, note 16), so

    u_{k+1} = u_k + (G^T Q G + R + S)^{-1} (G^T Q e_k - S u_k),  e = r - y.

Every reference value below is built in the test from Markov parameters
obtained by simulating impulse responses with ``scipy.signal.dlsim`` (not with
:func:`pilc.analysis.lifted_matrix`). Agreement is measured as
``max|difference| / max|u_ref|``.
"""

import numpy as np
import pytest
import scipy.signal

import pilc
from pilc import NormOptimalILC, simulate_trials
from pilc.errors import PilcValueError
from pilc.analysis import lifted_matrix
from pilc.laws.norm_optimal import riccati_norm_optimal_step

T = 220
RTOL = 1e-8


def _siso_plant():
    """4th-order SISO plant: two lightly damped pole pairs, relative degree 1."""
    poles = [0.9 * np.exp(0.3j), 0.9 * np.exp(-0.3j), 0.7 * np.exp(1.0j), 0.7 * np.exp(-1.0j)]
    den = np.real(np.poly(poles))
    A = np.diag(np.ones(3), -1)
    A[0, :] = -den[1:]  # controllable canonical form of 1 / den
    B = np.zeros((4, 1))
    B[0, 0] = 1.0
    C = np.array([[0.2, 0.1, 0.05, 0.0]])
    return A, B, C


def _mimo_plant():
    """Random 4th-order 2x2 plant, spectral radius 0.9 (seeded)."""
    rng = np.random.default_rng(1)
    M = rng.standard_normal((4, 4))
    A = 0.9 * M / np.max(np.abs(np.linalg.eigvals(M)))
    return A, rng.standard_normal((4, 2)), rng.standard_normal((2, 4))


SISO = _siso_plant()
MIMO = _mimo_plant()
WEIGHTS = {
    "siso": dict(Q=2.0, R=0.05, S=0.01),
    "mimo": dict(
        Q=np.array([[2.0, 0.5], [0.5, 1.0]]),
        R=np.array([[0.1, 0.03], [0.03, 0.2]]),
        S=np.array([[0.02, 0.01], [0.01, 0.03]]),
    ),
}
PLANTS = {"siso": SISO, "mimo": MIMO}


def _markov(A, B, C, n):
    """h[t] = C A^(t-1) B, from impulse responses simulated with scipy.signal.dlsim."""
    m_u = B.shape[1]
    h = np.zeros((n, C.shape[0], m_u))
    system = (A, B, C, np.zeros((C.shape[0], m_u)), 1.0)
    for j in range(m_u):
        impulse = np.zeros((n, m_u))
        impulse[0, j] = 1.0
        _, y, _ = scipy.signal.dlsim(system, impulse)
        h[:, :, j] = y.reshape(n, -1)
    return h


def _lifted(A, B, C, n):
    """Block lower-triangular Toeplitz G from the simulated Markov parameters."""
    h = _markov(A, B, C, n)
    m_y, m_u = h.shape[1:]
    G = np.zeros((n * m_y, n * m_u))
    for t in range(n):
        for tau in range(t + 1):
            G[t * m_y:(t + 1) * m_y, tau * m_u:(tau + 1) * m_u] = h[t - tau]
    return G


def _blocks(W, n):
    W = np.atleast_2d(W)
    return np.kron(np.eye(n), W)


def _normal_equations(G, u, e, Q, R, S):
    n = u.shape[0]
    Qb, Rb, Sb = _blocks(Q, n), _blocks(R, n), _blocks(S, n)
    H = G.T @ Qb @ G + Rb + Sb
    v = np.linalg.solve(H, G.T @ Qb @ e.reshape(-1) - Sb @ u.reshape(-1))
    return u + v.reshape(u.shape)


def _cost(G, u_new, u, e, Q, R, S):
    n = u.shape[0]
    pred = e.reshape(-1) - G @ (u_new - u).reshape(-1)
    du = (u_new - u).reshape(-1)
    uu = u_new.reshape(-1)
    return pred @ _blocks(Q, n) @ pred + du @ _blocks(R, n) @ du + uu @ _blocks(S, n) @ uu


def _data(name, seed=3):
    A, B, C = PLANTS[name]
    rng = np.random.default_rng(seed)
    return rng.standard_normal((T, B.shape[1])), rng.standard_normal((T, C.shape[0]))


def _one_update(law, u, e):
    """Drive the law through one trial with u_k = u and errors e (r = e, y = 0)."""
    law.start_trial()
    for p in range(u.shape[0]):
        law.step(np.zeros(law.n_outputs), e[p])
    law.end_trial()
    return law.next_input


@pytest.mark.parametrize("name", ["siso", "mimo"])
@pytest.mark.parametrize("weighted", [False, True], ids=["no_S", "with_S"])
def test_riccati_lifted_and_normal_equations_agree(name, weighted):
    """Riccati (causal LQ) and lifted forms give the same u_{k+1} (docs/notes.md, note 16), to 1e-8 relative."""
    A, B, C = PLANTS[name]
    w = WEIGHTS[name]
    S = w["S"] if weighted else 0.0 * np.atleast_2d(w["S"])
    u, e = _data(name)
    G = _lifted(A, B, C, T)
    expected = _normal_equations(G, u, e, w["Q"], w["R"], S)
    scale = np.max(np.abs(expected))
    results = {}
    for method in ("riccati", "lifted"):
        law = NormOptimalILC(
            (A, B, C, 1.0), w["Q"], w["R"], method=method, input_weight=w["S"] if weighted else None, first_input=u
        )
        results[method] = _one_update(law, u, e)
        assert np.max(np.abs(results[method] - expected)) <= RTOL * scale, method
    assert np.max(np.abs(results["riccati"] - results["lifted"])) <= RTOL * scale
    functional = riccati_norm_optimal_step((A, B, C, 1.0), u, e, w["Q"], w["R"], w["S"] if weighted else None)
    assert np.max(np.abs(functional - expected)) <= RTOL * scale


@pytest.mark.parametrize("name", ["siso", "mimo"])
@pytest.mark.parametrize("method", ["riccati", "lifted"])
def test_update_minimises_the_cost(name, method):
    """The update is the minimiser of J: zero gradient, and random perturbations increase J."""
    A, B, C = PLANTS[name]
    w = WEIGHTS[name]
    u, e = _data(name, seed=5)
    law = NormOptimalILC((A, B, C, 1.0), w["Q"], w["R"], method=method, input_weight=w["S"], first_input=u)
    u_new = _one_update(law, u, e)
    G = _lifted(A, B, C, T)
    n = T
    Qb, Rb, Sb = _blocks(w["Q"], n), _blocks(w["R"], n), _blocks(w["S"], n)
    pred = e.reshape(-1) - G @ (u_new - u).reshape(-1)
    gradient = -2 * G.T @ Qb @ pred + 2 * Rb @ (u_new - u).reshape(-1) + 2 * Sb @ u_new.reshape(-1)
    scale = np.max(np.abs(2 * G.T @ Qb @ e.reshape(-1)))
    assert np.max(np.abs(gradient)) <= 1e-8 * scale
    J0 = _cost(G, u_new, u, e, w["Q"], w["R"], w["S"])
    rng = np.random.default_rng(11)
    for _ in range(5):
        delta = 1e-3 * rng.standard_normal(u.shape)
        assert _cost(G, u_new + delta, u, e, w["Q"], w["R"], w["S"]) > J0
    # the previous input is not optimal
    assert _cost(G, u, u, e, w["Q"], w["R"], w["S"]) > J0


def _reference(name):
    t = np.arange(200)
    bump = np.sin(np.pi * t / 200) ** 2  # r(0) = 0: e(0) is unreachable for a strictly proper plant
    if name == "siso":
        return bump[:, None]
    return np.column_stack([bump, np.sin(2 * np.pi * t / 200) * np.sin(np.pi * t / 200)])


@pytest.mark.parametrize("name", ["siso", "mimo"])
@pytest.mark.parametrize("method", ["riccati", "lifted"])
def test_nominal_convergence_is_monotone_and_tends_to_zero(name, method):
    """Plant == model: ||e_{k+1}||_Q^2 + ||du||_R^2 <= ||e_k||_Q^2 (Amann et al. 1996) and E -> 0.

    Monotonicity is checked in the Q-norm (the theorem) and for E itself,
    allowing 1e-12 E_1 of rounding once E reaches the floating-point floor.
    """
    A, B, C = PLANTS[name]
    w = WEIGHTS[name]
    plant = (A, B, C, 1.0)
    r = _reference(name)
    law = NormOptimalILC(plant, w["Q"], w["R"], method=method)
    result = simulate_trials(plant, law, r, 15)
    E = result.E
    Q = np.atleast_2d(w["Q"])
    errors = result.errors
    EQ = np.einsum("kti,ij,ktj->k", errors, Q, errors)
    dU = np.diff(result.inputs, axis=0)
    Rm = np.atleast_2d(w["R"])
    dR = np.einsum("kti,ij,ktj->k", dU, Rm, dU)
    assert np.all(EQ[1:] + dR <= EQ[:-1] * (1 + 1e-9) + 1e-12 * EQ[0])
    assert np.all(np.diff(E) <= 1e-12 * E[0])
    assert E[-1] < 1e-3 * E[0]


@pytest.mark.parametrize("method", ["riccati", "lifted"])
def test_first_input_options_are_honoured(method):
    """u_1 = 0, u_1 = r or a given array (docs/notes.md, note 24)."""
    A, B, C = SISO
    plant = (A, B, C, 1.0)
    r = _reference("siso")[:60]
    given = np.random.default_rng(2).standard_normal((60, 1))
    for first, expected in (("zeros", np.zeros_like(r)), ("reference", r), (given, given)):
        law = NormOptimalILC(plant, 1.0, 0.1, method=method, first_input=first)
        result = simulate_trials(plant, law, r, 2)
        np.testing.assert_array_equal(result.inputs[0], expected)
        assert not np.array_equal(result.inputs[1], result.inputs[0])


@pytest.mark.parametrize("name", ["siso", "mimo"])
def test_lifted_matrix_matches_simulation(name):
    """vec(y) = G vec(u) from zero state, time-major stacking, against scipy.signal.dlsim."""
    A, B, C = PLANTS[name]
    n = 80
    u = np.random.default_rng(4).standard_normal((n, B.shape[1]))
    _, y, _ = scipy.signal.dlsim((A, B, C, np.zeros((C.shape[0], B.shape[1])), 1.0), u)
    G = lifted_matrix((A, B, C, 1.0), n)
    assert G.shape == (n * C.shape[0], n * B.shape[1])
    np.testing.assert_allclose(G @ u.reshape(-1), y.reshape(-1), rtol=0, atol=1e-10 * np.max(np.abs(y)))


@pytest.mark.parametrize("method", ["riccati", "lifted"])
@pytest.mark.parametrize("weighted", [False, True], ids=["no_S", "with_S"])
def test_lifted_update_matches_the_actual_update(method, weighted):
    """(M_u, M_e) of lifted_update reproduce the law's u_{k+1} on random data."""
    A, B, C = MIMO
    w = WEIGHTS["mimo"]
    n = 60
    rng = np.random.default_rng(9)
    u, e = rng.standard_normal((n, 2)), rng.standard_normal((n, 2))
    law = NormOptimalILC((A, B, C, 1.0), w["Q"], w["R"], method=method,
                         input_weight=w["S"] if weighted else None, first_input=u)
    actual = _one_update(law, u, e)
    M_u, M_e = law.lifted_update(n)
    predicted = M_u @ u.reshape(-1) + M_e @ e.reshape(-1)
    np.testing.assert_allclose(actual.reshape(-1), predicted, rtol=0, atol=1e-9 * np.max(np.abs(actual)))


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("R", [0.0, -1.0, np.array([[1.0, 0.5], [0.0, 1.0]]), np.array([[1.0, 0.0], [0.0, -0.1]])],
                         ids=["zero", "negative", "non_symmetric", "indefinite"])
def test_R_must_be_positive_definite(R):
    with pytest.raises(PilcValueError, match=r"\bR\b"):
        NormOptimalILC((*MIMO, 1.0), 1.0, R)


def test_Q_of_wrong_size_is_rejected():
    with pytest.raises(PilcValueError, match=r"\bQ\b"):
        NormOptimalILC((*SISO, 1.0), np.eye(2), 1.0)


def test_unknown_method_is_rejected():
    with pytest.raises(PilcValueError, match="method"):
        NormOptimalILC((*SISO, 1.0), method="newton")


@pytest.mark.parametrize("method", ["riccati", "lifted"])
@pytest.mark.parametrize("second_length", [40, 60])
def test_reference_length_change_between_trials(method, second_length):
    plant = (*SISO, 1.0)
    law = NormOptimalILC(plant, method=method)
    simulate_trials(plant, law, np.ones(50), 1)
    with pytest.raises(PilcValueError, match="length"):
        simulate_trials(plant, law, np.ones(second_length), 1, reset=False)


def test_first_input_with_wrong_channel_count():
    with pytest.raises(PilcValueError, match="first_input"):
        NormOptimalILC((*MIMO, 1.0), first_input=np.zeros((T, 1)))


def test_first_input_reference_needs_square_plant():
    A, B, C = MIMO
    with pytest.raises(PilcValueError, match="reference"):
        NormOptimalILC((A, B[:, :1], C, 1.0), first_input="reference")
    assert pilc.NormOptimalILC((A, B, C, 1.0), first_input="reference").first_input == "reference"


@pytest.mark.parametrize("method", ["riccati", "lifted"])
def test_changed_weights_after_a_trial_are_used(method):
    """The gains are cached by content: replacing R after a trial gives the update of a law built with the new R."""
    model = (np.array([[0.9, 0.2], [0.0, 0.7]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), 1.0)
    rng = np.random.default_rng(3)
    u, e = rng.standard_normal((40, 1)), rng.standard_normal((40, 1))
    law = NormOptimalILC(model, Q=1.0, R=1.0, method=method)
    law._update(u, e)  # fills the cache for R = 1
    fresh = NormOptimalILC(model, Q=1.0, R=0.01, method=method)
    law.R = fresh.R
    expected = fresh._update(u, e)
    assert not np.allclose(expected, NormOptimalILC(model, Q=1.0, R=1.0, method=method)._update(u, e))
    np.testing.assert_allclose(law._update(u, e), expected, rtol=1e-12, atol=0)
