"""Whole campaigns in one compiled call: trials and the learning update between them.

A law linear along the trial and in its update describes the update as data
(:class:`pilc.laws.description.LearningUpdate`); the engine then runs every
trial and every update in :func:`pilc.engine.kernels.campaign`. The reference
is today's per-trial path, the same law with its description switched off: one
kernel call per trial and the update in numpy. Both compute the same sums in
nearly the same order (products of a few terms, the Riccati sweep and the
triangular solve are the same compiled functions on both paths), so they agree
to 1e-12 relative to the signals' size. Against the step protocol (a different
order of every product along the trial) the engine's 1e-10 holds
(tests/test_engine.py explains that bound).
"""

import warnings

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import pilc
from pilc.engine import kernels
from pilc.engine.packing import HEADER, pack_update
from pilc.errors import PilcValueError
from pilc.laws.description import FilterPass, LearningUpdate, Product, RiccatiSweep, TriangularSolve
from pilc.laws.feedforward import feedforward_controllers
from pilc.studies import chemical, robot

pytestmark = pytest.mark.skipif(not kernels.FAST, reason="numba is disabled (PILC_DISABLE_NUMBA)")

AGREEMENT = 1e-12
STEPS = 1e-10


def _relative(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.nanmax(np.abs(b))))
    return float(np.nanmax(np.abs(a - b))) / scale


def _per_trial(law):
    """The law with its update description off: the engine runs it trial by trial, learning in numpy."""
    law._learning_update = lambda n_samples: None
    return law


def _counting(monkeypatch):
    calls = []
    compiled = kernels.campaign
    monkeypatch.setattr(kernels, "campaign", lambda *args: (calls.append(1), compiled(*args))[1])
    return calls


def _quiet(make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        return make()


def _random_mimo(order, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((order, order))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    model = pilc.DiscreteModel(A, rng.standard_normal((order, 2)), rng.standard_normal((2, order)), 0.01)
    plant = pilc.PerturbedPlant(model, gain_error=[0.05, -0.05])
    times = np.arange(200)
    reference = 0.1 * np.column_stack([np.sin(2 * np.pi * times / 200), np.cos(2 * np.pi * times / 100) - 1])
    return model, plant, reference


def _assert_campaign_equals_per_trial(plant, make_law, reference, n_trials, calls, **options):
    law = make_law()
    one_call = pilc.simulate_trials(plant, law, reference, n_trials, **options)
    assert len(calls) == 1, "the campaign did not run in one compiled call"
    reference_law = _per_trial(make_law())
    per_trial = pilc.simulate_trials(plant, reference_law, reference, n_trials, **options)
    assert len(calls) == 1
    for name in ("inputs", "outputs", "true_outputs"):
        assert _relative(getattr(one_call, name), getattr(per_trial, name)) <= AGREEMENT, name
    # The law is left where the per-trial path leaves it: the same learned state and count.
    assert law.trials_completed == reference_law.trials_completed == n_trials
    learned, expected = law.state()["learned"], reference_law.state()["learned"]
    assert set(learned) == set(expected)
    for key, value in expected.items():
        assert _relative(np.asarray(learned[key]), np.asarray(value)) <= AGREEMENT, key
    calls.clear()
    return one_call


@pytest.mark.parametrize("previous_trial", ["stored", "projected"])
def test_robot_campaign_equals_the_per_trial_path(arm, previous_trial, monkeypatch):
    calls = _counting(monkeypatch)
    make = lambda: _quiet(lambda: robot.design(arm, previous_trial=previous_trial))  # noqa: E731
    _assert_campaign_equals_per_trial(arm.plant, make, arm.reference, 6, calls, noise_std=arm.noise_std, seed=3)


def test_chemical_campaign_equals_the_per_trial_path_for_every_linear_law(chem, monkeypatch):
    calls = _counting(monkeypatch)
    model, r = chem.model, chem.reference
    feedback = chemical.design(chem, 2)
    laws = [
        lambda: chemical.design(chem, 2),
        lambda: chemical.design(chem, 2, previous_trial="projected"),
        lambda: pilc.PhaseLeadILC(0.5, lead=1),
        lambda: pilc.PhaseLeadILC(0.3, lead=2, first_input="reference"),
        lambda: pilc.DTypeILC(0.5, lead=1),
        lambda: pilc.QFilterILC(0.5, lead=1, cutoff=0.3),
        lambda: pilc.NormOptimalILC(model, R=0.01),
        lambda: pilc.NormOptimalILC(model, R=0.01, input_weight=1e-3),
        lambda: pilc.SerialPredictiveILC(feedback, R=0.1),
        lambda: pilc.SerialPredictiveILC(feedback, R=0.1, injection="input"),
    ]
    for make in laws:
        _assert_campaign_equals_per_trial(chem.plant, make, r, 5, calls, input_disturbance=chem.disturbance)


@pytest.mark.parametrize("order", [4, 10])
def test_random_mimo_campaigns_equal_the_per_trial_path(order, monkeypatch):
    calls = _counting(monkeypatch)
    model, plant, reference = _random_mimo(order, seed=order)
    laws = [
        lambda: pilc.PredictiveILC(model, pilc.InternalModel.constant(), a=0.5, N=4, Np=40, pole_radius=0.9),
        lambda: pilc.PredictiveILC(model, pilc.InternalModel.constant(), a=0.5, N=4, Np=40, pole_radius=0.9,
                                   previous_trial="projected"),
        lambda: pilc.NormOptimalILC(model, R=0.1),
        lambda: pilc.PhaseLeadILC(np.array([[0.2, 0.0], [0.0, -0.1]]), lead=1, allow_negative=True),
        lambda: pilc.QFilterILC([0.2, 0.1], lead=1, cutoff=0.4, order=3),
    ]
    for make in laws:
        _assert_campaign_equals_per_trial(plant, _quiet_factory(make), reference, 4, calls, noise_std=1e-3, seed=5)


def _quiet_factory(make):
    return lambda: _quiet(make)


def test_the_warm_start_runs_trial_one_in_python_and_the_rest_in_one_call(chem, monkeypatch):
    calls = _counting(monkeypatch)
    feedback = chemical.design(chem, 2)
    make = lambda: pilc.PredictiveWarmStartILC(feedback, R=0.01, cutoff=0.3)  # noqa: E731
    _assert_campaign_equals_per_trial(chem.plant, make, chem.reference, 5, calls, input_disturbance=chem.disturbance)


def test_the_campaign_equals_the_step_protocol(arm, chem):
    cases = [
        (arm.plant, lambda: _quiet(lambda: robot.design(arm)), arm.reference, dict(noise_std=arm.noise_std, seed=1)),
        (chem.plant, lambda: pilc.QFilterILC(0.5, lead=1, cutoff=0.3), chem.reference, {}),
        (chem.plant, lambda: pilc.NormOptimalILC(chem.model, R=0.01), chem.reference, {}),
    ]
    for plant, make, reference, options in cases:
        compiled = pilc.simulate_trials(plant, make(), reference, 4, engine="compiled", **options)
        steps = pilc.simulate_trials(plant, make(), reference, 4, engine="steps", **options)
        for name in ("inputs", "outputs", "true_outputs"):
            assert _relative(getattr(compiled, name), getattr(steps, name)) <= STEPS, name


def test_monte_carlo_runs_every_seed_and_its_learning_in_one_call(arm, monkeypatch):
    calls = _counting(monkeypatch)
    law = _quiet(lambda: robot.design(arm))
    seeds = [0, 7, 11]
    options = dict(seeds=seeds, processes=1, noise_std=arm.noise_std)
    batch = pilc.simulate_seeds(arm.plant, law, arm.reference, 3, **options)
    assert len(calls) == 1
    per_trial = pilc.simulate_seeds(arm.plant, _per_trial(_quiet(lambda: robot.design(arm))), arm.reference, 3,
                                    **options)
    assert len(calls) == 1
    for seed, result, expected in zip(seeds, batch, per_trial):
        assert _relative(result.inputs, expected.inputs) <= AGREEMENT
        # A seed alone runs the one-seed products (another order of the sums): the engine's bound.
        single = pilc.simulate_trials(arm.plant, _quiet(lambda: robot.design(arm)), arm.reference, 3,
                                      noise_std=arm.noise_std, seed=seed)
        assert _relative(result.inputs, single.inputs) <= STEPS


def test_a_diverging_campaign_stops_where_the_per_trial_path_does(chem):
    make = lambda: pilc.PhaseLeadILC(40.0, lead=0)  # noqa: E731  (far too high a gain: the inputs blow up)
    one_call = pilc.simulate_trials(chem.plant, make(), chem.reference, 40, on_divergence="flag")
    per_trial = pilc.simulate_trials(chem.plant, _per_trial(make()), chem.reference, 40, on_divergence="flag")
    assert one_call.diverged is not None and one_call.diverged == per_trial.diverged
    np.testing.assert_array_equal(np.isnan(one_call.inputs), np.isnan(per_trial.inputs))


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_non_finite_update_raises_the_laws_error_on_both_paths(chem):
    # A gain of 1e300 makes the second update overflow before any output leaves the limit.
    for law in (pilc.PhaseLeadILC(1e300, lead=0), _per_trial(pilc.PhaseLeadILC(1e300, lead=0))):
        with pytest.raises(PilcValueError, match="non-finite input"):
            pilc.simulate_trials(chem.plant, law, chem.reference, 3, divergence_limit=None)


def test_a_law_that_refits_keeps_the_per_trial_path():
    assert pilc.PredictiveILC.learning_update is pilc.laws.base.LinearILCLaw.learning_update
    assert pilc.laws.base.LinearILCLaw._learning_update(None, 10) is None


# The operations, each against an independent computation ----------------------------------------------
def _store(update, values, T=30, m_y=2, m_u=2, n_s=3):
    reference = np.zeros((T, m_y))
    program, floats, store, columns, layout = pack_update(update, 1, reference, m_u, n_s)
    for name, value in values.items():
        first, size = layout[name]
        store[0, :, first : first + size] = value
    kernels.learning_update(program, floats, store)
    return lambda name: store[0, :, layout[name][0] : layout[name][0] + layout[name][1]]


def feedforward_controllers_for_tests(channels=2):
    return feedforward_controllers(channels, channels)["feedforward"]


def _update(operations, scratch, state=(("out", 2, None),)):
    controller = feedforward_controllers_for_tests()
    return LearningUpdate(controller, None, "out", state, scratch, tuple(operations))


def test_product_with_shifts_is_the_lifted_block_shift_product():
    rng = np.random.default_rng(0)
    e, M, N = rng.standard_normal((30, 2)), rng.standard_normal((2, 2)), rng.standard_normal((2, 3))
    s = rng.standard_normal((30, 3))
    update = _update([Product("out", "errors", M, shift=2), Product("out", "signals", N, shift=-1, accumulate=True)],
                     ())
    got = _store(update, {"errors": e, "signals": s})("out")
    lifted = np.kron(np.eye(30, k=2), M) @ e.ravel() + np.kron(np.eye(30, k=-1), N) @ s.ravel()
    np.testing.assert_allclose(got.ravel(), lifted, rtol=0, atol=1e-14)


def test_filter_passes_are_scipys_lfilter_forwards_and_backwards():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((30, 2))
    b, a = scipy.signal.butter(3, 0.3)
    update = _update([FilterPass("mid", "errors", b, a), FilterPass("out", "mid", b, a, reverse=True)], (("mid", 2),))
    got = _store(update, {"errors": x})("out")
    forward = scipy.signal.lfilter(b, a, x, axis=0)
    expected = np.flip(scipy.signal.lfilter(b, a, np.flip(forward, 0), axis=0), 0)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13)


def test_triangular_solve_inverts_the_matrix():
    rng = np.random.default_rng(2)
    U = np.triu(rng.standard_normal((3, 3))) + 3 * np.eye(3)
    update = _update([TriangularSolve("out", "signals", U)], (), (("out", 3, None),))
    s = rng.standard_normal((30, 3))
    got = _store(update, {"signals": s})("out")
    cond = np.linalg.cond(U)
    np.testing.assert_allclose(U @ got.T, s.T, rtol=0, atol=10 * cond * np.finfo(float).eps * np.abs(s).max())
    np.testing.assert_allclose(got, scipy.linalg.solve_triangular(U, s.T).T, rtol=0,
                               atol=10 * cond * np.finfo(float).eps * np.abs(got).max())


def test_riccati_operation_is_the_norm_optimal_update(chem):
    law = pilc.NormOptimalILC(chem.model, R=0.01)
    T = chem.reference.shape[0]
    rng = np.random.default_rng(3)
    u, e = rng.standard_normal((T, 1)), rng.standard_normal((T, 1))
    scratch, operations = law.update_operations("inputs", "errors", "out", T)
    assert any(isinstance(op, RiccatiSweep) for op in operations)
    update = LearningUpdate(feedforward_controllers_for_tests(1), None, "out", (("out", 1, None),), scratch,
                            tuple(operations))
    got = _store(update, {"inputs": u, "errors": e}, T=T, m_y=1, m_u=1, n_s=0)("out")
    np.testing.assert_allclose(got, law.update(u, e), rtol=0, atol=1e-12 * np.abs(got).max())
    # And the lifted normal equations, an independent computation of the same optimum.
    M_u, M_e = pilc.NormOptimalILC(chem.model, R=0.01, method="lifted").lifted_update(T)
    lifted = M_u @ u.ravel() + M_e @ e.ravel()
    np.testing.assert_allclose(got.ravel(), lifted, rtol=0, atol=1e-8 * np.abs(lifted).max())


def test_bad_descriptions_are_refused():
    with pytest.raises(PilcValueError, match="reading it"):
        Product("x", "x", np.eye(2))
    with pytest.raises(PilcValueError, match="upper triangular"):
        TriangularSolve("x", "y", np.ones((2, 2)))
    with pytest.raises(PilcValueError, match="distinct"):
        _update([], (("errors", 2),))
    with pytest.raises(PilcValueError, match="state buffer"):
        LearningUpdate(feedforward_controllers_for_tests(), None, "nowhere", (("out", 2, None),), (), ())


# Seeds in blocks ----------------------------------------------------------------------------------------
def _captured_campaign(monkeypatch, run):
    """The arguments of the one campaign call ``run()`` makes, copied before the call."""
    captured = []
    compiled = kernels.campaign

    def capture(*args):
        captured.append([a.copy() if isinstance(a, np.ndarray) else a for a in args])
        return compiled(*args)

    monkeypatch.setattr(kernels, "campaign", capture)
    run()
    monkeypatch.setattr(kernels, "campaign", compiled)
    assert len(captured) == 1
    return captured[0]


def _run_campaign(arguments, seeds_per_block):
    """``kernels.campaign`` on fresh copies of ``arguments``; the arrays it writes, by name."""
    args = [a.copy() if isinstance(a, np.ndarray) else a for a in arguments]
    kernels.campaign(*args, seeds_per_block)
    names = {14: "inputs", 15: "true_outputs", 16: "measured", 17: "status", 20: "store", 22: "dead", 23: "updates"}
    return {name: args[i] for i, name in names.items()}


def _robot_block_cap(arm):
    """The packed robot matrices and the most seeds of a block their working set allows."""
    law = _quiet(lambda: robot.design(arm))
    update = law.learning_update(arm.reference.shape[0])
    plant_key, plant_structure = pilc.engine.simulate._form_structure(arm.plant.engine_form())
    ints, _ = pilc.engine.simulate._packed(update.controller, plant_key, plant_structure)
    # Per seed: the four products' outputs (rows) and the work vector [x; drive; z; v; u_c] (the columns of
    # [A_p, B_p] and of [A, B, B_u]), from the sizes of the matrices themselves.
    n_x, n_c = arm.plant.engine_form().model.A.shape[0], update.controller.A.shape[0]
    m_u, n_s = 2, update.controller.n_signals
    n_v = update.controller.B.shape[1]
    per_seed = 8 * ((2 + n_x + (n_s + m_u) + n_c) + (n_x + m_u) + (n_c + n_v + m_u))
    assert per_seed == 8 * (sum(ints[HEADER * w] for w in range(4)) + ints[HEADER + 1] + ints[3 * HEADER + 1])
    return ints, kernels._SEED_BLOCK_BYTES // per_seed


def test_seed_blocks_are_balanced_and_follow_the_cache_budget(arm):
    ints, cap = _robot_block_cap(arm)
    assert 16 <= cap <= 128  # 1,920 bytes per robot seed
    for n_seeds in (1, cap, cap + 1, 4 * cap, 4 * cap + 3):
        assert kernels.seed_blocks(ints, n_seeds) == -(-n_seeds // cap)
    assert kernels.seed_blocks(ints, 10, 4) == 3 and kernels.seed_blocks(ints, 12, 4) == 3
    assert kernels.seed_blocks(ints, 1, 4) == 1
    assert kernels.seed_blocks(ints, 10, 1) == 5  # two seeds a block at least: one alone sums in another order


def test_seed_blocks_give_every_seed_the_numbers_of_one_block(arm, monkeypatch):
    """Blocks of 3, 3 and 4 of 10 seeds (not a multiple), block boundaries inside, equal one block bit for bit;
    a seed that diverges inside a block, and a block whose seeds all diverge, stop where they do in one block."""
    law = _quiet(lambda: robot.design(arm))
    seeds = list(range(10))
    arguments = _captured_campaign(monkeypatch, lambda: pilc.simulate_seeds(
        arm.plant, law, arm.reference, 3, seeds=seeds, processes=1, noise_std=arm.noise_std))
    one = _run_campaign(arguments, 10)
    for per_block in (4, 3, 2, 1):  # 1: blocks of two, the least
        blocks = _run_campaign(arguments, per_block)
        for name, value in one.items():
            np.testing.assert_array_equal(blocks[name], value, err_msg=f"{name}, blocks of at most {per_block}")
    # Seed 4 (inside the block of seeds 3-5) and seeds 0-2 (a whole block) diverge on trial 2: huge noise.
    noise = arguments[10]
    noise[1, [0, 1, 2, 4], 50:] = 1e12
    one, blocks = _run_campaign(arguments, 10), _run_campaign(arguments, 4)
    stopped = [0, 1, 2, 4]
    assert np.all(one["status"][1, stopped, 0] >= 0) and np.all(one["status"][1, stopped, 1] == kernels.STOP_OUTPUT)
    np.testing.assert_array_equal(blocks["status"][:2], one["status"][:2])
    np.testing.assert_array_equal(blocks["dead"], one["dead"])
    assert blocks["updates"][0] == one["updates"][0] == 3
    live = [3, 5, 6, 7, 8, 9]
    for name in ("inputs", "true_outputs", "measured", "store"):
        np.testing.assert_array_equal(blocks[name][live], one[name][live], err_msg=name)
    np.testing.assert_array_equal(blocks["status"][2, live], one["status"][2, live])
    # The seed that stopped inside a live block ran on as in one block (its later trials are discarded).
    np.testing.assert_array_equal(blocks["inputs"][4, 2], one["inputs"][4, 2])
    for s in stopped:  # the stopped trial up to its stop is the same
        stop = one["status"][1, s, 0]
        np.testing.assert_array_equal(blocks["inputs"][s, :1], one["inputs"][s, :1])
        np.testing.assert_array_equal(blocks["inputs"][s, 1, :stop], one["inputs"][s, 1, :stop])
    # The block of seeds 0-2 stopped: its last trial was not run.
    assert np.all(blocks["status"][2, :3, 0] == -2)


def test_a_non_finite_update_in_blocks_is_reported_as_in_one_block(chem, monkeypatch):
    law = pilc.PhaseLeadILC(1e300, lead=0)
    arguments = _captured_campaign(monkeypatch, lambda: _expect_failure(lambda: pilc.simulate_seeds(
        chem.plant, law, chem.reference, 3, seeds=[0, 1, 2, 3], processes=1, divergence_limit=None)))
    one, blocks = _run_campaign(arguments, 4), _run_campaign(arguments, 2)
    assert one["updates"][0] < 0 and blocks["updates"][0] == one["updates"][0]


def _expect_failure(run):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(PilcValueError, match="non-finite input"):
            run()


def test_many_seeds_in_several_blocks_equal_the_per_trial_path_and_single_runs(arm, monkeypatch):
    calls = _counting(monkeypatch)
    law = _quiet(lambda: robot.design(arm))
    ints, cap = _robot_block_cap(arm)
    seeds = list(range(cap + 3))  # two blocks, of (cap + 3) // 2 and the rest
    assert kernels.seed_blocks(ints, len(seeds)) == 2
    options = dict(seeds=seeds, processes=1, noise_std=arm.noise_std)
    batch = pilc.simulate_seeds(arm.plant, law, arm.reference, 2, **options)
    assert len(calls) == 1
    per_trial = pilc.simulate_seeds(arm.plant, _per_trial(_quiet(lambda: robot.design(arm))), arm.reference, 2,
                                    **options)
    boundary = len(seeds) // 2
    for s in (0, boundary - 1, boundary, len(seeds) - 1):
        assert _relative(batch[s].inputs, per_trial[s].inputs) <= AGREEMENT
        single = pilc.simulate_trials(arm.plant, _quiet(lambda: robot.design(arm)), arm.reference, 2,
                                      noise_std=arm.noise_std, seed=seeds[s])
        assert _relative(batch[s].inputs, single.inputs) <= STEPS


def test_seed_batches_flag_an_overflowing_error_energy():
    """A run whose outputs stay finite but whose E overflows is flagged in simulate_seeds as in simulate_trials."""
    plant = (np.array([[1.9]]), np.array([[1.0]]), np.array([[1.0]]), 1.0)  # unstable: 1.9^p
    make = lambda: pilc.PhaseLeadILC(0.5, lead=1, first_input="reference")  # noqa: E731
    reference = np.ones(1000)
    with np.errstate(over="ignore"):
        batch = pilc.simulate_seeds(plant, make(), reference, 2, seeds=[0, 1], processes=1, divergence_limit=None,
                                    noise_std=1e-3)
        single = pilc.simulate_trials(plant, make(), reference, 2, divergence_limit=None, noise_std=1e-3, seed=1,
                                      on_divergence="flag")
    assert np.all(np.isfinite(batch[1].outputs[0]))
    assert single.diverged is not None and "error energy E of trial 1 overflowed" in single.diverged
    assert batch[0].diverged == batch[1].diverged == single.diverged
