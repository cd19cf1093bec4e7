"""Input constraints (docs/constraints.md): the constrained laws, their QPs, the physical limit, bad input.

Checks, each against an independent computation:

* inactive bounds reproduce the unconstrained laws to 1e-8 (robot and chemical studies);
* active bounds are never violated by more than 1e-9;
* every QP the laws solve matches quadprog (Goldfarb-Idnani, an exact dual active-set
  solver) to 1e-8, and the long-trial method matches the lifted QP;
* the preview gain matches a brute-force least-squares solution of the window cost with
  the reference in the simulated prediction;
* the physical limit matches scipy (BVLS for a box, SLSQP with a rate limit);
* every new constructor and option rejects bad input with a PilcError naming it.
"""

import copy
import inspect
import warnings

import numpy as np
import pytest
import quadprog
import scipy.linalg
import scipy.optimize

import pilc
from pilc import InputConstraints
from pilc.errors import PilcTypeError, PilcValueError
from pilc.constrained.box_lq import BoxLQ, rate_form
from pilc.constrained import constrain
from pilc.constrained.bounds import ClippedILC, LimitedActuator
from pilc.errors import InfeasibleError
from pilc.constrained.predictive import ConstrainedPredictiveILC, preview_gain
from pilc.lti.models import lifted_matrix
from pilc.constrained.qp import ProjectionQP
from pilc.studies import chemical, robot

VIOLATION = 1e-9


@pytest.fixture(scope="module")
def study():
    return robot.build(noise_std=1e-3)


@pytest.fixture(scope="module")
def design(study):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        return robot.design(study)


def _run(study, law, n_trials=2, noise=1e-3, plant=None):
    return pilc.simulate_trials(study.plant if plant is None else plant, law, study.reference, n_trials,
                                noise_std=noise, seed=3)


# --------------------------------------------------------------------------
# InputConstraints
# --------------------------------------------------------------------------
def test_clip_signal_applies_amplitude_then_rate_from_rest():
    c = InputConstraints(-1.0, 0.5, rate=0.2)
    u = np.array([[1.0], [1.0], [1.0], [1.0], [-2.0]])
    assert np.allclose(c.clip_signal(u).ravel(), [0.2, 0.4, 0.5, 0.5, 0.3])
    assert c.violation(c.clip_signal(u)) == 0.0
    assert c.violation(u) == pytest.approx(2.8)  # |-2 - 1| - rate
    assert c.active(c.clip_signal(u)).tolist() == [True, True, True, True, True]


def test_per_channel_bounds_and_broadcast_to_the_law():
    c = InputConstraints([-1.0, -2.0], [1.0, 2.0])
    assert c.n_channels == 2 and not c.has_rate and c.has_amplitude
    wide = InputConstraints.symmetric(0.5, rate=0.1).for_inputs(3)
    assert wide.lower.tolist() == [-0.5] * 3 and wide.rate.tolist() == [0.1] * 3
    assert InputConstraints(rate=0.3).describe() == {"lower": [None], "upper": [None], "rate": [0.3]}
    assert str(InputConstraints([-1.0, -2.0], 1.0, rate=0.1)) == "[-1, -2] <= u <= 1, |du| <= 0.1"


@pytest.mark.parametrize("kwargs, message", [
    (dict(lower=1.0, upper=0.5), r"lower must be below upper"),
    (dict(lower=np.nan), r"lower must not be NaN"),
    (dict(lower=[-1, -1], upper=[1, 1, 1]), r"same number of channels"),
    (dict(rate=0.0), r"rate must be positive"),
    (dict(rate=[0.1, -0.1]), r"rate must be positive"),
    (dict(lower=0.5, upper=1.0, rate=0.1), r"trial starts at rest"),
    (dict(lower=np.inf), r"lower must be below \+inf"),
    (dict(upper=[[1.0]]), r"upper must be a number or one number per input channel"),
])
def test_input_constraints_reject_bad_bounds(kwargs, message):
    with pytest.raises(PilcValueError, match=message):
        InputConstraints(**kwargs)


def test_input_constraints_reject_bad_types_and_channel_counts(chem):
    with pytest.raises(PilcTypeError, match="upper must be a real array"):
        InputConstraints(upper="big")
    with pytest.raises(PilcValueError, match="limit must be positive"):
        InputConstraints.symmetric(-1.0)
    with pytest.raises(PilcValueError, match="constraints has bounds for 2 input channels but the law has 1"):
        constrain(pilc.NormOptimalILC(chem.model), InputConstraints([-1, -1], [1, 1]))
    with pytest.raises(PilcTypeError, match="constraints must be a pilc.InputConstraints or None, got tuple"):
        constrain(pilc.NormOptimalILC(chem.model), (-1, 1))
    with pytest.raises(PilcTypeError, match="constraints must be a pilc.InputConstraints, got None"):
        LimitedActuator(chem.plant, None)


def test_limited_actuator_saturates_what_the_law_sends(chem):
    c = InputConstraints.symmetric(1.0, rate=0.1)
    plant = LimitedActuator(chem.plant, c)
    law = pilc.PhaseLeadILC(1.0, lead=7)
    result = pilc.simulate_trials(plant, law, chem.reference, 3)
    assert result.metadata["engine"] == "steps"
    assert c.violation(result.inputs[-1]) > 0.5  # the law's own input winds up past the bounds ...
    expected = lifted_matrix(chem.plant, chem.reference.shape[0]) @ c.clip_signal(result.inputs[-1]).ravel()
    assert np.allclose(result.outputs[-1].ravel(), expected, atol=1e-12)  # ... the plant gets it clipped


def test_a_saturating_plant_takes_the_same_input_constraints(chem):
    """PerturbedPlant(input_limits=) is an InputConstraints (or its (lower, upper)), checked by it."""
    c = InputConstraints(-0.2, 0.9)
    by_constraints = pilc.PerturbedPlant(chem.plant, input_limits=c)
    by_pair = pilc.PerturbedPlant(chem.plant, input_limits=(-0.2, 0.9))
    open_top = pilc.PerturbedPlant(chem.plant, input_limits=(-0.2, None))
    assert np.array_equal(by_constraints.lower, by_pair.lower) and np.array_equal(by_constraints.upper, by_pair.upper)
    assert by_pair.input_limits[0].tolist() == [-0.2] and open_top.input_limits[1].tolist() == [np.inf]
    law = pilc.PhaseLeadILC(1.0, lead=7)
    result = pilc.simulate_trials(by_constraints, law, chem.reference, 3)
    expected = lifted_matrix(chem.plant, chem.reference.shape[0]) @ c.clip_signal(result.inputs[-1]).ravel()
    assert c.violation(result.inputs[-1]) > 0.1  # the law does not know ...
    assert np.allclose(result.outputs[-1].ravel(), expected, atol=1e-12)  # ... the plant saturates to c
    with pytest.raises(PilcValueError, match=r"input_limits \(lower, upper\): lower must be below upper"):
        pilc.PerturbedPlant(chem.plant, input_limits=(1.0, -1.0))
    with pytest.raises(PilcTypeError, match=r"input_limits must be a pilc.InputConstraints or a pair"):
        pilc.PerturbedPlant(chem.plant, input_limits=(1.0, 2.0, 3.0))
    with pytest.raises(PilcValueError, match=r"input_limits saturates the amplitude only.*LimitedActuator"):
        pilc.PerturbedPlant(chem.plant, input_limits=InputConstraints.symmetric(1.0, rate=0.1))
    with pytest.raises(PilcValueError, match=r"input_limits has bounds for 2 input channels but the plant has 1"):
        pilc.PerturbedPlant(chem.plant, input_limits=([-1, -1], [1, 1]))


# --------------------------------------------------------------------------
# Constrained predictive ILC
# --------------------------------------------------------------------------
@pytest.mark.parametrize("options", [dict(), dict(anti_windup="applied"), dict(enforce="clip"),
                                     dict(anti_windup="applied", constraint_horizon=3)])
def test_inactive_bounds_reproduce_the_unconstrained_predictive_law(study, design, options):
    reference = _run(study, design, 3)
    loose = InputConstraints.symmetric(1e3, rate=1e3)
    law = constrain(design, loose, **options)
    result = _run(study, law, 3)
    assert result.metadata["engine"] == "steps"
    assert np.abs(result.inputs - reference.inputs).max() < 1e-8
    assert law.qp_stats.solved.sum() == 0 and len(law.qp_stats) == 3 * study.reference.shape[0]


@pytest.mark.parametrize("previous_trial", ["stored", "projected"])
def test_inactive_bounds_reproduce_the_chemical_design_with_its_input_disturbance(chem, previous_trial):
    for integrators in (1, 2):
        plain = chemical.design(chem, integrators, previous_trial=previous_trial)
        constrained = constrain(chemical.design(chem, integrators, previous_trial=previous_trial),
                                InputConstraints.symmetric(100.0, rate=100.0))
        a = pilc.simulate_trials(chem.plant, plain, chem.reference, 3, input_disturbance=chem.disturbance)
        b = pilc.simulate_trials(chem.plant, constrained, chem.reference, 3, input_disturbance=chem.disturbance)
        assert np.abs(a.inputs - b.inputs).max() < 1e-8


@pytest.mark.parametrize("constraints", [InputConstraints.symmetric(0.7), InputConstraints(rate=0.04),
                                         InputConstraints([-0.6, -0.7], [0.7, 0.65], rate=0.05)])
@pytest.mark.parametrize("options", [dict(), dict(anti_windup="applied", constraint_horizon=3),
                                     dict(preview=True, recovery_weight=0.0), dict(enforce="clip")])
def test_active_bounds_are_never_violated(study, design, constraints, options):
    law = constrain(design, constraints, reference=study.reference, **options)
    result = _run(study, law, 2)
    c = constraints.for_inputs(2)
    assert max(c.violation(u) for u in result.inputs) <= VIOLATION
    if options.get("constraint_horizon", 1) == 1:  # (with 3 samples the law keeps far inside: docs/constraints.md)
        assert max(c.active_fraction(u) for u in result.inputs) > 0.05  # the bounds were really active


@pytest.mark.parametrize("enforce", ["qp", "clip"])
def test_applied_anti_windup_drives_the_designs_internal_model_by_the_applied_input(study, design, enforce):
    """anti_windup="applied": the design's controller, corrected each sample, filters what the plant got.

    Its recorded filtered input is ``u^s = D(q^-1) u_applied`` (Sec. 2), exactly when the correction of
    the controller's state by ``u_applied - u_d`` is right; a sum of three terms of size 1 per sample.
    """
    c = InputConstraints.symmetric(0.7, rate=0.05)
    law = constrain(design, c, anti_windup="applied", enforce=enforce)
    result = _run(study, law, 1)
    applied = result.inputs[0]
    assert c.for_inputs(2).active_fraction(applied) > 0.2  # the correction was exercised
    filtered = np.asarray(law._filtered)
    assert np.abs(filtered - design.internal_model.filter(applied)).max() < 1e-12 * 4 * applied.shape[0]


def test_the_projection_qps_match_quadprog(study, design, monkeypatch):
    """Every QP solved in a noisy run (amplitude + rate, 3 constrained samples), re-solved by quadprog."""
    recorded = []
    original = ProjectionQP.solve

    def recording(self, target, lower, upper):
        solution = original(self, target, lower, upper)
        recorded.append((self.A.copy(), target.copy(), lower.copy(), upper.copy(), solution.x.copy()))
        return solution

    monkeypatch.setattr(ProjectionQP, "solve", recording)
    for options in (dict(anti_windup="applied", constraint_horizon=3), dict()):
        law = constrain(design, InputConstraints.symmetric(0.7, rate=0.05), **options)
        _run(study, law, 1)
    assert len(recorded) > 100
    worst = 0.0
    for A, target, lower, upper, x in recorded[::3]:
        finite_lo, finite_hi = np.isfinite(lower) & (lower > -1e29), np.isfinite(upper) & (upper < 1e29)
        C = np.hstack([A[finite_lo].T, -A[finite_hi].T])
        b = np.concatenate([lower[finite_lo], -upper[finite_hi]])
        reference = quadprog.solve_qp(np.eye(A.shape[1]), target, C, b, 0)[0]
        worst = max(worst, np.abs(reference - x).max() / max(1.0, np.abs(reference).max()))
    assert worst < 1e-8


def test_the_scaled_variable_has_the_identity_hessian(design):
    """``||T eta - T eta*||^2`` is the window cost (19) up to a constant: ``T^T T = Omega``."""
    T = design.gains.triangular
    assert np.allclose(T.T @ T, design.Omega, rtol=1e-9, atol=1e-9 * np.abs(design.Omega).max())


def test_preview_gain_matches_a_brute_force_window_cost(chem):
    """K_r from pilc against the window cost (38) evaluated by simulating the augmented model with eps."""
    law = chemical.design(chem, 2)
    K_r = preview_gain(law)
    aug, g = law.augmented, law.gains
    n, n1, Np = aug.n_states, aug.n1, law.Np
    columns = law.laguerre.columns(Np + 1)
    rng = np.random.default_rng(0)
    eps = rng.standard_normal(Np)
    root = np.real(scipy.linalg.sqrtm(g.Q_design))  # symmetric: root^T root = Q_design

    def residuals(eta):
        x = np.zeros(n)  # x(p) = 0, eta_k = 0: only the reference drives the window
        rows = [np.sqrt(g.R_design[0, 0]) * (columns[0].T @ eta)]
        for m in range(Np):
            u = g.alpha**m * (columns[m].T @ eta)
            x = aug.A @ x + aug.B @ u
            x[n1] -= eps[m]  # e(p+m+1) gains -eps(p+m+1): eq. (6) with D(q^-1) r != 0
            scaled = g.alpha ** -(m + 1) * x
            rows.append(root @ scaled)
            rows.append(np.sqrt(g.R_design[0, 0]) * (columns[m + 1].T @ eta))
        return np.concatenate([np.atleast_1d(r) for r in rows])

    n_coef = columns.shape[1]
    offset = residuals(np.zeros(n_coef))
    M = np.column_stack([residuals(np.eye(n_coef)[i]) - offset for i in range(n_coef)])
    eta, *_ = np.linalg.lstsq(M, -offset, rcond=None)
    assert np.allclose(eta, -K_r @ eps, rtol=1e-6, atol=1e-9 * np.abs(eta).max())


def test_qp_statistics_and_the_engine(study, design):
    law = constrain(design, InputConstraints.symmetric(0.7))
    result = _run(study, law, 1)
    stats = law.qp_stats.summary()
    assert result.metadata["engine"] == "steps" and result.metadata["law"]["law"] == "ConstrainedPredictiveILC"
    assert stats["entries"] == study.reference.shape[0] and stats["per"] == "step" and 0 < stats["qp_fraction"] < 1
    assert stats["active_max"] >= 1 and stats["infeasible"] == 0
    with pytest.raises(PilcValueError, match="engine='compiled' needs a law linear along the trial"):
        pilc.simulate_trials(study.plant, law, study.reference, 1, engine="compiled")
    assert not isinstance(law, pilc.laws.LinearILCLaw) and not hasattr(law, "trial_plan")  # no TrialPlan: not linear
    many = pilc.simulate_seeds(study.plant, law, study.reference, 1, seeds=[0, 1], noise_std=1e-3, processes=1)
    assert all(np.isfinite(r.E).all() for r in many)


def test_an_infeasible_qp_raises_or_is_clipped_and_counted(study, design, monkeypatch):
    from pilc.constrained.qp import QPSolution

    monkeypatch.setattr(ProjectionQP, "solve", lambda self, t, lo, hi: QPSolution(t, False, 3, 0, "primal infeasible"))
    c = InputConstraints.symmetric(0.7)
    with pytest.raises(InfeasibleError, match=r"the constraint QP at sample \d+ has no solution \(primal infeasible\)"):
        _run(study, constrain(design, c), 1)
    law = constrain(design, c, on_infeasible="clip")
    result = _run(study, law, 1)
    assert law.qp_stats.infeasible > 0 and c.for_inputs(2).violation(result.inputs[0]) <= VIOLATION


def test_the_constructor_route_and_its_options(study, design):
    c = InputConstraints.symmetric(0.7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        law = constrain(robot.design(study), c, anti_windup="applied")
    assert isinstance(law, ConstrainedPredictiveILC) and not isinstance(law, pilc.PredictiveILC)
    assert law.describe()["anti_windup"] == "applied" and law.describe()["constraints"]["upper"] == [0.7, 0.7]
    assert np.allclose(law.unconstrained.K_mpc, design.K_mpc)
    clone = copy.deepcopy(law)
    assert isinstance(clone, ConstrainedPredictiveILC)


@pytest.mark.parametrize("options, error, message", [
    (dict(constraint_horizon=0), PilcValueError, r"constraint_horizon must be an integer >= 1, got 0"),
    (dict(constraint_horizon=2.5), PilcTypeError, r"constraint_horizon must be an integer >= 1"),
    (dict(anti_windup="none"), PilcValueError, r"anti_windup must be one of \['model', 'applied'\]"),
    (dict(recovery_weight=-1.0), PilcValueError, r"recovery_weight must be >= 0"),
    (dict(preview=True), PilcValueError, r"preview=True needs reference="),
    (dict(preview="yes"), PilcValueError, r"preview must be True or False"),
    (dict(enforce="project"), PilcValueError, r"enforce must be one of \['qp', 'clip'\]"),
    (dict(on_infeasible="ignore"), PilcValueError, r"on_infeasible must be one of \['raise', 'clip'\]"),
    (dict(constraint_horizon=3), PilcValueError, r"constraint_horizon=3 plans inputs .* anti_windup='applied'"),
    (dict(horizon=3), PilcTypeError, r"unexpected options \['horizon'\]"),
])
def test_constrained_predictive_rejects_bad_options(design, options, error, message):
    with pytest.raises(error, match=message):
        constrain(design, InputConstraints.symmetric(0.7), **options)


def test_constraint_options_need_constraints_and_model_recovery_needs_a_stable_model():
    model = (np.array([[1.05]]), np.array([[1.0]]), np.array([[1.0]]), 1.0)
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'anti_windup'"):
        pilc.PredictiveILC(model, pilc.InternalModel(), a=0.3, N=4, Np=20, anti_windup="applied")
    design = pilc.PredictiveILC(model, pilc.InternalModel(), a=0.3, N=4, Np=20)
    with pytest.raises(PilcValueError, match=r"anti_windup='model' needs a stable design model"):
        constrain(design, InputConstraints.symmetric(1))
    law = constrain(design, InputConstraints.symmetric(1), anti_windup="applied")
    assert law.anti_windup == "applied"


# --------------------------------------------------------------------------
# Constrained norm-optimal ILC and the long-trial solver
# --------------------------------------------------------------------------
def _random_problem(seed=0, n=5, m=2, p=2, T=60):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    return pilc.DiscreteModel(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), 1.0), rng


def _quadprog_update(model, u, e, Q, R, S, c):
    T, m = u.shape
    G = lifted_matrix(model, T)
    Qb = np.kron(np.eye(T), Q * np.eye(model.n_outputs))
    H = G.T @ Qb @ G + np.kron(np.eye(T), (R + S) * np.eye(m))
    f = G.T @ Qb @ e.ravel() - S * u.ravel()
    rows, bounds = [], []
    if c.has_amplitude:
        rows += [np.eye(T * m), -np.eye(T * m)]
        bounds += [np.tile(c.lower, T) - u.ravel(), u.ravel() - np.tile(c.upper, T)]
    if c.has_rate:
        D = np.eye(T * m)
        D[np.arange(m, T * m), np.arange(0, (T - 1) * m)] = -1
        change = D @ u.ravel()
        rows += [D, -D]
        bounds += [np.tile(-c.rate, T) - change, change - np.tile(c.rate, T)]
    v = quadprog.solve_qp(H, f, np.vstack(rows).T, np.concatenate(bounds), 0)[0]
    return u + v.reshape(T, m)


@pytest.mark.parametrize("constraints, methods", [
    (InputConstraints.symmetric(0.5), ("lifted", "riccati")),
    (InputConstraints(rate=0.05), ("lifted", "riccati")),
    (InputConstraints([-0.5, -0.4], [0.3, 0.5], rate=0.1), ("lifted",)),
])
def test_constrained_norm_optimal_update_matches_quadprog(constraints, methods):
    model, rng = _random_problem()
    T = 60
    u = constraints.for_inputs(2).clip_signal(0.3 * rng.standard_normal((T, 2)))
    e = rng.standard_normal((T, 2))
    expected = _quadprog_update(model, u, e, 10.0, 1.0, 0.1, constraints.for_inputs(2))
    for method in methods:
        law = constrain(pilc.NormOptimalILC(model, Q=10.0, R=1.0, input_weight=0.1, method=method), constraints)
        assert np.abs(law.update(u, e) - expected).max() < 1e-8, method


def test_box_lq_solver_matches_the_lifted_solution_from_a_cycling_start():
    model, rng = _random_problem(seed=1, T=80)
    T = 80
    Qz = model.C.T @ model.C * 10.0
    W = np.eye(2) + 0.3 * np.ones((2, 2))
    problem = BoxLQ(model.A, model.B, Qz, np.zeros((5, 2)), W)
    q = rng.standard_normal((T, 5))
    s = rng.standard_normal((T, 2))
    lower, upper = np.full((T, 2), -0.2), np.full((T, 2), 0.3)
    v, info = problem.solve(q, s, lower, upper, active=np.ones((T, 2), dtype=int))  # a poor warm start
    G = lifted_matrix(pilc.DiscreteModel(model.A, model.B, np.eye(5), 1.0), T)
    H = G.T @ np.kron(np.eye(T), Qz) @ G + np.kron(np.eye(T), W)
    f = G.T @ q.ravel() + s.ravel()
    C = np.hstack([np.eye(2 * T), -np.eye(2 * T)])
    expected = quadprog.solve_qp(H, f, C, np.concatenate([lower.ravel(), -upper.ravel()]), 0)[0]
    assert info["converged"] and np.abs(v.ravel() - expected).max() < 1e-8
    A_a, B_a, Qz_a, N_a = rate_form(model.A, model.B, Qz, W)
    assert A_a.shape == (7, 7) and np.allclose(N_a[-2:], W)


def test_constrained_norm_optimal_on_the_robot(study):
    c = InputConstraints.symmetric(0.7)
    results = {}
    for method in ("lifted", "riccati"):
        law = constrain(pilc.NormOptimalILC(study.model, Q=100.0, first_input="reference", method=method), c)
        results[method] = _run(study, law, 4)
        assert results[method].metadata["engine"] == "steps"
        assert max(c.for_inputs(2).violation(u) for u in results[method].inputs) <= VIOLATION
        assert len(law.qp_stats) == 4
    assert np.abs(results["lifted"].inputs - results["riccati"].inputs).max() < 1e-8
    loose = constrain(pilc.NormOptimalILC(study.model, Q=100.0, first_input="reference"), InputConstraints.symmetric(1e3))
    plain = pilc.NormOptimalILC(study.model, Q=100.0, first_input="reference")
    assert np.abs(_run(study, loose, 4).inputs - _run(study, plain, 4).inputs).max() < 1e-8


def test_constrained_norm_optimal_rejects_bad_options(chem):
    with pytest.raises(PilcValueError, match=r"method='riccati' handles an amplitude box or a rate box, not both"):
        constrain(pilc.NormOptimalILC(chem.model), InputConstraints.symmetric(1.0, rate=0.1))
    with pytest.raises(PilcValueError, match=r"tolerance must lie in \(0, 1\)"):
        constrain(pilc.NormOptimalILC(chem.model), InputConstraints.symmetric(1.0), tolerance=0.0)
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'tolerance'"):
        pilc.NormOptimalILC(chem.model, tolerance=1e-9)
    with pytest.raises(PilcTypeError, match=r"unexpected options \['horizon'\] for a NormOptimalILC"):
        constrain(pilc.NormOptimalILC(chem.model), InputConstraints.symmetric(1.0), horizon=3)
    # a constrained update is not linear: no lifted matrices, and not a LinearILCLaw
    constrained = constrain(pilc.NormOptimalILC(chem.model), InputConstraints.symmetric(1.0))
    assert not hasattr(constrained, "lifted_update") and not isinstance(constrained, pilc.laws.LinearILCLaw)


# --------------------------------------------------------------------------
# Laws beyond the paper, and laws without constraints
# --------------------------------------------------------------------------
def test_constrained_warm_start_stays_feasible_and_learns(study, design):
    c = InputConstraints.symmetric(0.7)
    law = constrain(pilc.PredictiveWarmStartILC(design, **robot.BEYOND_TUNING, **robot.WARM_START), c)
    assert type(law).__name__ == "ConstrainedWarmStartILC" and law.feedback.constraints is law.constraints
    result = _run(study, law, 4)
    assert max(c.for_inputs(2).violation(u) for u in result.inputs) <= VIOLATION
    assert result.E[-1] < 0.1 * result.E[0]
    same = constrain(pilc.PredictiveWarmStartILC(design, **robot.BEYOND_TUNING), c, feedback=constrain(design, c))
    assert same.constraints is not None


@pytest.mark.parametrize("make", [
    lambda st, c: constrain(chemical.design(st, 2), c),
    lambda st, c: constrain(pilc.NormOptimalILC(st.model, Q=1.0, R=0.01, first_input="reference"), c),
    lambda st, c: constrain(pilc.PredictiveWarmStartILC(chemical.design(st, 2), Q=1.0, R=0.01), c),
    lambda st, c: ClippedILC(pilc.NormOptimalILC(st.model, Q=1.0, R=0.01, first_input="reference"), c),
], ids=["predictive", "norm_optimal", "warm_start", "clipped"])
def test_a_saved_state_continues_exactly_where_the_law_stopped(chem, make):
    c = InputConstraints.symmetric(1.3)
    run = lambda law, reset=True: pilc.simulate_trials(chem.plant, law, chem.reference, 2, reset=reset,  # noqa: E731
                                                       input_disturbance=chem.disturbance)
    law = make(chem, c)
    run(law)
    restored = make(chem, c)
    restored.load_state(law.state())
    continued, resumed, fresh = run(law, False), run(restored, False), run(make(chem, c))
    assert np.abs(resumed.inputs - continued.inputs).max() == 0.0
    assert np.abs(fresh.inputs - continued.inputs).max() > 1e-2  # the state carries what was learnt


@pytest.mark.parametrize("build", [
    lambda s, d, c: constrain(pilc.PhaseLeadILC(0.5, lead=3), c),
    lambda s, d, c: constrain(pilc.DTypeILC(0.5), c),
    lambda s, d, c: constrain(pilc.QFilterILC(0.5), c),
    lambda s, d, c: constrain(pilc.SerialPredictiveILC(d), c),
    lambda s, d, c: constrain(pilc.SerialPredictiveILC(d), c, enforce="clip"),
])
def test_laws_without_constraint_support_reject_them(study, design, build):
    with pytest.raises(PilcValueError, match=r"cannot be put under input constraints \(.+\); pilc.constrain takes"):
        build(study, design, InputConstraints.symmetric(0.7))


def test_constrain_checks_its_arguments_before_any_work(design):
    c = InputConstraints.symmetric(0.7)
    with pytest.raises(PilcValueError, match=r"enforce must be one of \['qp', 'clip'\], got 'soft'"):
        constrain(design, c, enforce="soft")
    with pytest.raises(PilcTypeError, match="law must be a pilc ILC law, got str"):
        constrain("predictive", c)
    with pytest.raises(PilcValueError, match=r"enforce='clip' needs a law that updates its whole input"):
        constrain(pilc.PredictiveWarmStartILC(design), c, enforce="clip")
    with pytest.raises(PilcTypeError, match=r"law must be a pilc.PredictiveILC \(a finished design\), got"):
        ConstrainedPredictiveILC(pilc.NormOptimalILC(design.augmented.model), c)


def test_the_laws_have_their_real_signatures_and_no_constraint_keyword():
    for law in (pilc.PredictiveILC, pilc.NormOptimalILC, pilc.PredictiveWarmStartILC, pilc.PhaseLeadILC,
                pilc.QFilterILC, pilc.DTypeILC, pilc.SerialPredictiveILC):
        parameters = inspect.signature(law).parameters
        assert "constraints" not in parameters, law
        assert all(p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in parameters.values()), law
    assert list(inspect.signature(pilc.PredictiveILC).parameters)[:5] == ["model", "internal_model", "a", "N", "Np"]


def test_a_constrained_law_leaves_its_design_untouched(study, design):
    """Composition: running the constrained law does not change what the design it holds does."""
    before, completed = _run(study, copy.deepcopy(design), 2), design.trials_completed
    law = constrain(design, InputConstraints.symmetric(0.7))
    _run(study, law, 2)
    assert law.unconstrained is design and design.trials_completed == completed and law.trials_completed == 2
    after = _run(study, copy.deepcopy(design), 2)
    np.testing.assert_array_equal(after.inputs, before.inputs)


# --------------------------------------------------------------------------
# The physical limit
# --------------------------------------------------------------------------
def test_physical_limit_matches_scipy_on_a_small_case(chem):
    T = 60
    reference = chem.reference[::4][:T]
    disturbance = chem.disturbance[:T]
    G = lifted_matrix(chem.plant, T)
    target = reference.ravel() - G @ disturbance.ravel()
    box = InputConstraints.symmetric(1.1)
    limit = pilc.physical_limit(chem.plant, reference, box, input_disturbance=disturbance, ridge=1e-12)
    bvls = scipy.optimize.lsq_linear(G, target, bounds=(-1.1, 1.1), method="bvls", tol=1e-15)
    assert limit.E == pytest.approx(float(np.sum((target - G @ bvls.x) ** 2)), rel=1e-8)
    assert limit.active_fraction > 0.2 and box.violation(limit.input) == 0.0
    rate = InputConstraints.symmetric(1.1, rate=0.08)
    limit = pilc.physical_limit(chem.plant, reference, rate, input_disturbance=disturbance, ridge=1e-12)
    D = np.eye(T) - np.eye(T, k=-1)
    slsqp = scipy.optimize.minimize(
        lambda u: np.sum((target - G @ u) ** 2), np.zeros(T), jac=lambda u: -2 * G.T @ (target - G @ u),
        bounds=[(-1.1, 1.1)] * T, method="SLSQP", options=dict(ftol=1e-15, maxiter=2000),
        constraints=[dict(type="ineq", fun=lambda u: 0.08 - D @ u, jac=lambda u: -D),
                     dict(type="ineq", fun=lambda u: 0.08 + D @ u, jac=lambda u: D)])
    assert limit.E == pytest.approx(slsqp.fun, rel=1e-6) and limit.E <= slsqp.fun * (1 + 1e-9)
    assert rate.violation(limit.input) <= VIOLATION and limit.ridge_bound < 1e-9 * limit.E


def test_physical_limit_is_a_floor_of_the_constrained_laws(study):
    c = InputConstraints.symmetric(0.7)
    limit = pilc.physical_limit(study.plant, study.reference, c)
    assert limit.active_fraction >= 0.2
    law = constrain(pilc.NormOptimalILC(study.model, Q=100.0, first_input="reference"), c)
    E_true = _run(study, law, 6, noise=0.0).E_true
    assert np.all(E_true >= limit.E * (1 - 1e-9)) and E_true[-1] < 1.05 * limit.E


def test_physical_limit_rejects_bad_input(chem):
    c = InputConstraints.symmetric(1.0)
    with pytest.raises(PilcTypeError, match="constraints must be a pilc.InputConstraints, got None"):
        pilc.physical_limit(chem.plant, chem.reference, None)
    with pytest.raises(PilcValueError, match="ridge must be positive"):
        pilc.physical_limit(chem.plant, chem.reference, c, ridge=0.0)
    with pytest.raises(PilcValueError, match="quantises its output"):
        pilc.physical_limit(pilc.PerturbedPlant(chem.plant, quantisation=0.01), chem.reference, c)
    with pytest.raises(PilcTypeError, match="needs a LinearPlant, a PerturbedPlant or an LTI model"):
        pilc.physical_limit(LimitedActuator(chem.plant, c), chem.reference, c)
    with pytest.raises(PilcValueError, match="input_disturbance must have 400 samples"):
        pilc.physical_limit(chem.plant, chem.reference, c, input_disturbance=np.zeros(10))
    limited = pilc.PerturbedPlant(chem.plant, input_limits=(-0.5, 0.5))
    assert pilc.physical_limit(limited, chem.reference, c).input.max() <= 0.5


@pytest.mark.parametrize("wrap", ["constrained", "clipped"])
def test_a_first_trial_of_zeros_is_made_feasible_when_the_box_excludes_zero(wrap):
    c = InputConstraints(0.2, 1.0)
    model = ([[0.9]], [[1.0]], [[1.0]], 1.0)
    if wrap == "constrained":
        law = constrain(pilc.NormOptimalILC(model, method="lifted"), c)
    else:
        law = ClippedILC(pilc.NormOptimalILC(model, method="lifted"), c)
    inputs = np.asarray(pilc.simulate_trials(model, law, np.ones(30), 2).inputs)
    assert c.violation(inputs) == 0.0
    np.testing.assert_array_equal(inputs[0], 0.2)  # the point of the box nearest to zero


def test_the_warm_starts_zeros_fallback_ramps_within_the_rate_limit(chem):
    c = InputConstraints(-1.3, 1.3, rate=0.05)
    law = constrain(pilc.PredictiveWarmStartILC(chemical.design(chem, 2), Q=1.0, R=0.01, fallback="zeros",
                                                error_limit=0.05, method="lifted"), c)
    result = pilc.simulate_trials(chem.plant, law, chem.reference, 2, **chem.simulation_inputs(2))
    assert c.violation(np.asarray(result.inputs)) <= 1e-12


def test_the_warm_start_refuses_two_different_constraint_sets(chem):
    feedback = constrain(chemical.design(chem, 2), InputConstraints.symmetric(1.3))
    law = pilc.PredictiveWarmStartILC(feedback.unconstrained, Q=1.0, R=0.01)
    with pytest.raises(PilcValueError, match="constraints=.*differ from the constraints of the feedback"):
        constrain(law, InputConstraints.symmetric(0.5), feedback=feedback)
    constrain(law, InputConstraints.symmetric(1.3), feedback=feedback)
