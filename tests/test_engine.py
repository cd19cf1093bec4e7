"""The engine: compiled closed-loop trials equal the step protocol; batched seeds equal single runs.

The compiled path (the law's TrialPlan and the plant's engine form in one
kernel) and the step path (``law.step`` and ``plant.advance`` sample by
sample) compute the same trials in a different order of operations, so they
agree to rounding: 1e-10 relative to the signals' size. The robot study's
loops amplify rounding themselves (Table 1's feedback turns 1e-3 rad of noise
into inputs of 1 rad): there the two paths differ by up to about 1e-10, as
much as one path differs from itself when its input changes by 1e-12
relative, so the bound there is ten times that sensitivity.
"""

import inspect
import warnings

import numpy as np
import pytest

import pilc
from pilc.engine import kernels
from pilc.laws.description import LTIController, TrialPlan
from pilc.engine.packing import pack, structure
from pilc.studies import chemical, robot

from _models import random_stable

needs_numba = pytest.mark.skipif(not kernels.FAST, reason="numba is disabled (PILC_DISABLE_NUMBA)")
TOLERANCE = 1e-10


def _assert_same(a, b, tolerance=TOLERANCE, label=""):
    for name in ("inputs", "outputs", "true_outputs"):
        x, y = getattr(a, name), getattr(b, name)
        scale = max(1.0, np.nanmax(np.abs(y)))
        assert np.nanmax(np.abs(x - y)) <= tolerance * scale, (label, name, np.nanmax(np.abs(x - y)))


def _both(plant, make_law, reference, n_trials, **options):
    return tuple(
        pilc.simulate_trials(plant, make_law(), reference, n_trials, engine=engine, **options)
        for engine in ("compiled", "steps")
    )


def _quiet(make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        return make()


def test_engine_equals_the_step_loop_on_the_chemical_study(chem):
    makers = {
        f"{label}_{reading}": (lambda i=integrators, r=reading: chemical.design(chem, i, previous_trial=r))
        for label, integrators in chemical.DESIGNS
        for reading in ("stored", "projected")
    }
    # Built on chem (the robust law is built for a reference: the input reading's, which chem runs).
    makers.update({label: (lambda label=label: chemical.comparison_laws_for(chem)[label])
                   for label in chemical.COMPARISON_LABELS})
    for label, make in makers.items():
        compiled, steps = _both(chem.plant, make, chem.reference, 3, input_disturbance=chem.disturbance)
        _assert_same(compiled, steps, label=label)


def _assert_within_sensitivity(compiled, steps, nudged, label=""):
    """compiled vs steps within 1e-10 relative or within 10x the steps run's change under a 1e-12 nudge."""
    for name in ("inputs", "outputs"):
        x, y, z = getattr(compiled, name), getattr(steps, name), getattr(nudged, name)
        difference, sensitivity = np.max(np.abs(x - y)), np.max(np.abs(z - y))
        assert sensitivity > 0, (label, name)
        assert difference <= max(TOLERANCE * max(1.0, np.max(np.abs(y))), 10 * sensitivity), (
            label, name, difference, sensitivity)


def test_engine_equals_the_step_loop_on_the_robot_study(arm):
    makers = {
        "predictive": lambda: _quiet(lambda: robot.design(arm)),
        "projected": lambda: _quiet(lambda: robot.design(arm, previous_trial="projected")),
        "norm_optimal": lambda: pilc.NormOptimalILC(arm.model, Q=100.0, R=1.0, first_input="reference"),
        "phase_lead": lambda: pilc.PhaseLeadILC([0.5, 0.5], lead=3, first_input="reference"),
        "warm_start": lambda: _quiet(lambda: robot.beyond_laws(arm)["predictive_warm_start"]),
        "serial": lambda: _quiet(lambda: robot.beyond_laws(arm)["predictive_serial"]),
    }
    for label, make in makers.items():
        compiled, steps = _both(arm.plant, make, arm.reference, 3, noise_std=arm.noise_std, seed=1)
        if label in ("norm_optimal", "phase_lead"):  # no feedback along the trial: nothing amplifies rounding
            _assert_same(compiled, steps, label=label)
            continue
        nudged = pilc.simulate_trials(arm.plant, make(), arm.reference, 3, noise_std=arm.noise_std * (1 + 1e-12),
                                      seed=1, engine="steps")
        _assert_within_sensitivity(compiled, steps, nudged, label)


def test_engine_equals_the_step_loop_on_a_random_mimo_case():
    model = random_stable(10, 2, seed=4)
    perturbed = pilc.PerturbedPlant(model, gain_error=[0.05, -0.05])
    rng = np.random.default_rng(5)
    reference = np.cumsum(rng.standard_normal((120, 2)), axis=0) * 0.01
    makers = {
        "predictive": lambda: pilc.PredictiveILC(model, pilc.InternalModel.constant(), a=0.5, N=6, Np=40,
                                                 pole_radius=0.8),
        "norm_optimal": lambda: pilc.NormOptimalILC(model, Q=1.0, R=0.1),
    }
    for label, make in makers.items():
        compiled, steps = _both(perturbed, make, reference, 4, noise_std=1e-3, seed=2)
        _assert_same(compiled, steps, label=label)


def test_engine_equals_the_step_loop_on_plants_with_delay_saturation_and_quantisation(chem):
    plants = {
        "gain": pilc.PerturbedPlant(chem.plant, gain_error=0.1),
        "delay": pilc.PerturbedPlant(chem.plant, gain_error=0.1, delay=2),
        "saturation": pilc.PerturbedPlant(chem.plant, input_limits=(-0.2, 0.9)),
        "quantised": pilc.PerturbedPlant(chem.plant, quantisation=1e-3),
    }
    for label, plant in plants.items():
        make = (lambda: pilc.NormOptimalILC(chem.model, Q=1.0, R=0.01)) if label == "delay" else (
            lambda: chemical.design(chem, 2))
        compiled, steps = _both(plant, make, chem.reference, 3, input_disturbance=chem.disturbance,
                                output_disturbance=0.3 * chem.disturbance, noise_std=1e-3, seed=3)
        _assert_same(compiled, steps, label=label)
    quantised = pilc.simulate_trials(plants["quantised"], chemical.design(chem, 2), chem.reference, 1)
    np.testing.assert_allclose(quantised.true_outputs / 1e-3, np.round(quantised.true_outputs / 1e-3), atol=1e-9)
    saturated = pilc.simulate_trials(plants["saturation"], chemical.design(chem, 2), chem.reference, 1)
    assert saturated.inputs.max() > 0.9  # the law asks for more than the actuator gives: it does not know


def test_the_watchdog_fires_at_the_same_sample_on_both_paths():
    delayed = robot.build(delay=1)
    make = lambda: _quiet(lambda: robot.beyond_laws(delayed)["predictive_warm_start"])  # noqa: E731
    compiled, steps = _both(delayed.plant, make, delayed.reference, 3, noise_std=delayed.noise_std, seed=0)
    _assert_same(compiled, steps)
    law = make()
    pilc.simulate_trials(delayed.plant, law, delayed.reference, 1, noise_std=delayed.noise_std, seed=0)
    assert law.watchdog_fired
    np.testing.assert_array_equal(law.next_input, delayed.reference)


def test_divergence_is_the_same_error_at_the_same_sample_on_both_paths():
    delayed = robot.build(delay=1)
    messages = []
    for engine in ("compiled", "steps"):
        with pytest.raises(pilc.errors.DivergenceError) as caught:
            pilc.simulate_trials(delayed.plant, _quiet(lambda: robot.design(delayed)), delayed.reference, 2,
                                 noise_std=1e-3, seed=0, engine=engine)
        messages.append(str(caught.value))
    assert messages[0] == messages[1] and "trial 1, sample" in messages[0]


class _NaNFeedforward(pilc.laws.LinearILCLaw):
    """u = f with a NaN at sample 3 of trial 2."""

    def __init__(self):
        super().__init__(1, 1)
        self._controller = LTIController.static([[0.0, 0.0, 1.0]], 1)
        self._reset()

    def _reset(self):
        self._feedforward = None

    def _plan(self, n_samples):
        return TrialPlan(self._controller, self._feedforward)

    def _learn(self, record):
        feedforward = np.zeros_like(record.inputs)
        feedforward[3] = np.nan
        self._feedforward = feedforward


def test_a_non_finite_input_stops_both_paths_with_the_same_error(chem):
    messages = []
    for engine in ("compiled", "steps"):
        law = _NaNFeedforward()
        with pytest.raises(pilc.errors.DivergenceError, match="non-finite input at trial 2, sample 3") as caught:
            pilc.simulate_trials(chem.plant, law, chem.reference, 3, engine=engine)
        assert law.trials_completed == 1
        messages.append(str(caught.value))
    assert messages[0] == messages[1]
    flagged = pilc.simulate_trials(chem.plant, _NaNFeedforward(), chem.reference, 3, on_divergence="flag")
    assert "non-finite input at trial 2" in flagged.diverged
    assert np.isfinite(flagged.E[0]) and np.all(np.isnan(flagged.E[1:]))
    assert np.all(np.isfinite(flagged.inputs[1, :3])) and np.all(np.isnan(flagged.inputs[1, 3:]))


@needs_numba
def test_compiled_kernels_equal_their_plain_python_form(chem, arm, monkeypatch):
    law = lambda: _quiet(lambda: robot.design(arm))  # noqa: E731
    compiled = [
        pilc.simulate_trials(chem.plant, chemical.design(chem, 2), chem.reference, 2, input_disturbance=chem.disturbance),
        pilc.simulate_trials(arm.plant, law(), arm.reference, 1, noise_std=arm.noise_std, seed=1),
        pilc.simulate_trials(chem.plant, pilc.NormOptimalILC(chem.model, R=0.01), chem.reference, 2),
    ]
    for name in ("closed_loop_trial", "_trial_one", "_mv_set", "_mv", "_mv_one", "_mv_batch", "riccati_sweep",
                 "_dense_mv", "campaign", "learning_update", "_product", "_filter_pass", "_triangular_solve",
                 "upper_solve", "_riccati_op"):
        monkeypatch.setattr(kernels, name, getattr(kernels, name).py_func)
    plain = [
        pilc.simulate_trials(chem.plant, chemical.design(chem, 2), chem.reference, 2, input_disturbance=chem.disturbance,
                             engine="compiled"),
        pilc.simulate_trials(arm.plant, law(), arm.reference, 1, noise_std=arm.noise_std, seed=1, engine="compiled"),
        pilc.simulate_trials(chem.plant, pilc.NormOptimalILC(chem.model, R=0.01), chem.reference, 2, engine="compiled"),
    ]
    for a, b in zip(compiled, plain):
        _assert_same(a, b)


def _kernel_call(plant, law, reference, noise, error_limit, limit, rng):
    """Arguments of ``kernels.closed_loop_trial`` for ``noise`` ``(S, T, m_y)``, with outputs to fill."""
    from pilc.engine import simulate

    form = plant.engine_form()
    key, structure_ = simulate._form_structure(form)
    controller = law.trial_plan(reference.shape[0]).controller
    ints, floats = simulate._packed(controller, key, structure_)
    S, T, m_y = noise.shape
    m_u, m_f = plant.n_inputs, controller.n_feedforward
    feedforward = rng.standard_normal((1, T, m_f)) * 0.05
    d_in, d_out = rng.standard_normal((1, T, m_u)) * 0.02, rng.standard_normal((1, T, m_y)) * 0.01
    fallback = rng.standard_normal((1, T, m_u))
    outputs = (np.full((S, 1, T, m_u), 7.0), np.full((S, 1, T, m_y), 7.0), np.full((S, 1, T, m_y), 7.0),
               np.full((S, T, controller.n_signals), 7.0), np.zeros((S, 3), dtype=np.int64))
    args = (ints, floats, form.delay, form.lower, form.upper, form.quantum, limit, reference, feedforward, d_in,
            d_out, noise, error_limit, fallback, 0) + outputs
    return args, outputs


@pytest.mark.parametrize("case", ["plain", "watchdog", "diverges"])
def test_the_single_seed_kernel_equals_the_batched_loop(chem, case):
    """``closed_loop_trial`` of one seed (its own loop) equals seed 0 of a batch of two, sample for sample.

    Delay, saturation, quantisation, disturbances, a feedforward, the watchdog and a stop: every branch
    of the sample. Both loops compute the same products in the same order (1e-12 relative).
    """
    plant = pilc.PerturbedPlant(chem.plant, gain_error=0.1, delay=2, input_limits=(-0.2, 0.9), quantisation=1e-4)
    law = chemical.design(chem, 2)
    reference = np.ascontiguousarray(chem.reference)
    noise = np.random.default_rng(1).standard_normal((2,) + reference.shape) * 1e-3
    error_limit, limit = np.inf, 1e300
    if case == "watchdog":  # half the largest error of the plain trial: the watchdog fires inside the trial
        free, (_, _, measured, _, _) = _kernel_call(plant, law, reference, noise[:1], error_limit, limit,
                                                    np.random.default_rng(2))
        kernels.closed_loop_trial(*free)
        error_limit = 0.5 * float(np.max(np.abs(reference - measured[0, 0])))
    elif case == "diverges":
        limit = 0.5 * float(np.max(np.abs(reference)))
    one, (u1, y1, m1, s1, status1) = _kernel_call(plant, law, reference, noise[:1], error_limit, limit,
                                                  np.random.default_rng(2))
    two, (u2, y2, m2, s2, status2) = _kernel_call(plant, law, reference, noise, error_limit, limit,
                                                  np.random.default_rng(2))
    kernels.closed_loop_trial(*one)
    kernels.closed_loop_trial(*two)
    np.testing.assert_array_equal(status1[0], status2[0])
    stop = status1[0, 0]
    if case == "diverges":
        assert stop > 0 and status1[0, 1] == kernels.STOP_OUTPUT
    else:
        assert stop == -1
    if case == "watchdog":
        assert status1[0, 2] > 0
    end = reference.shape[0] if stop < 0 else stop
    for a, b in ((u1, u2), (y1, y2), (m1, m2)):
        scale = max(1.0, np.max(np.abs(b[0, 0, :end])))
        np.testing.assert_allclose(a[0, 0, :end], b[0, 0, :end], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(s1[0, :end], s2[0, :end], rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(s2[0, :end]))))


@needs_numba
def test_the_first_compilation_notice_leaves_functions_without_a_module_alone():
    """pilc's listener on numba's compile events must not fail on a function whose ``__module__`` is None."""
    import numba

    namespace = {}
    exec("def plus_one(x):\n    return x + 1\n", namespace)
    assert namespace["plus_one"].__module__ is None
    assert numba.njit(namespace["plus_one"])(1) == 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_structured_storage_is_exact_and_the_kernel_product_equals_the_dense_one(seed):
    """Band + blocks + single entries reproduce the matrix; the kernel's product equals M @ x for 1 and 3 seeds."""
    rng = np.random.default_rng(seed)
    shapes = [(7, 7), (5, 9), (9, 4), (12, 30)]
    matrices = []
    for rows, cols in shapes:
        M = rng.standard_normal((rows, cols)) * (rng.random((rows, cols)) < 0.3)
        M[np.arange(min(rows, cols)), np.arange(min(rows, cols))] = rng.standard_normal(min(rows, cols))
        M[: rows // 2, : cols // 2] = rng.standard_normal((rows // 2, cols // 2))
        matrices.append(M)
    structured = [structure(M) for M in matrices]
    for M, S in zip(matrices, structured):
        np.testing.assert_array_equal(S.to_dense(), M)
    ints, floats = pack(structured)
    for which, M in enumerate(matrices):
        for S in (1, 3):
            x = rng.standard_normal((M.shape[1] + 2, S))
            expected = M @ x[2:]
            for mv in (kernels._mv, kernels._mv.py_func):
                out = np.zeros(M.shape[0] * S)
                mv(out, ints, floats, which, np.ascontiguousarray(x).ravel(), 2, S)
                np.testing.assert_allclose(out.reshape(-1, S), expected, rtol=1e-12, atol=1e-12)


def test_the_plant_runs_in_modal_form_and_the_controller_is_sparse(arm):
    law = _quiet(lambda: robot.design(arm))
    from pilc.engine import simulate

    assert simulate._plant_structure(arm.plant).modal
    dense = 2 * (arm.plant.model.n_states * (arm.plant.model.n_states + 4) + law.controller.step_matrix.size)
    assert simulate.engine_flops(arm.plant, law.controller) < dense / 3


def test_simulate_seeds_batched_equals_single_runs_for_every_law(chem):
    laws = {f"predictive_{r}": chemical.design(chem, 2, previous_trial=r) for r in ("stored", "projected")}
    laws.update(chemical.comparison_laws_for(chem))
    seeds = [0, 1, 2]
    for label, law in laws.items():
        batch = pilc.simulate_seeds(chem.plant, law, chem.reference, 3, seeds=seeds, processes=1, noise_std=1e-3,
                                    input_disturbance=chem.disturbance)
        for seed, result in zip(seeds, batch):
            single = pilc.simulate_trials(chem.plant, law, chem.reference, 3, seed=seed, noise_std=1e-3,
                                          input_disturbance=chem.disturbance)
            _assert_same(result, single, label=(label, seed))
        assert law.trials_completed == 3  # the single runs; the batch ran on a copy


def test_simulate_seeds_on_two_processes_equals_one_process(chem):
    law = chemical.design(chem, 2)
    one = pilc.simulate_seeds(chem.plant, law, chem.reference, 2, seeds=range(5), processes=1, noise_std=0.01)
    two = pilc.simulate_seeds(chem.plant, law, chem.reference, 2, seeds=range(5), processes=2, noise_std=0.01)
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a.E, b.E)
    assert not np.array_equal(one[0].E, one[1].E)
    factory = pilc.simulate_seeds(chem.plant, lambda seed: chemical.design(chem, 2), chem.reference, 2,
                                  seeds=range(3), processes=2, noise_std=0.01)
    for a, b in zip(one, factory):
        _assert_same(a, b)


def test_a_seed_that_diverges_is_flagged_and_the_others_complete(chem):
    law = chemical.design(chem, 2)
    options = dict(noise_std=0.2, output_disturbance=chem.disturbance)
    runs = pilc.simulate_seeds(chem.plant, law, chem.reference, 2, seeds=range(6), processes=1, **options)
    peaks = np.array([np.max(np.abs(run.true_outputs)) for run in runs])
    assert np.unique(peaks).size == peaks.size
    threshold = np.sort(peaks)[3] * 0.999  # seeds with the three largest peaks cross it
    limited = pilc.simulate_seeds(chem.plant, law, chem.reference, 2, seeds=range(6), processes=1,
                                  divergence_limit=threshold / np.max(np.abs(chem.reference)), **options)
    crossed = peaks > threshold
    assert [run.diverged is not None for run in limited] == crossed.tolist()
    for run, reference in zip(limited, runs):
        if run.diverged is None:
            _assert_same(run, reference)


def test_a_refused_trial_length_leaves_the_law_usable(chem):
    law = chemical.design(chem, 2)
    pilc.simulate_trials(chem.plant, law, chem.reference, 1)
    with pytest.raises(pilc.errors.PilcValueError, match="trial length"):
        pilc.simulate_trials(chem.plant, law, chem.reference[:-5], 1, reset=False)
    again = pilc.simulate_trials(chem.plant, law, chem.reference, 1, reset=False)
    assert again.n_trials == 1 and law.trials_completed == 2


def test_no_law_method_receives_the_plant():
    """A law gets its design model at construction and then only the reference and measured outputs."""
    for name in dir(pilc.laws):
        cls = getattr(pilc.laws, name)
        if not (inspect.isclass(cls) and issubclass(cls, pilc.laws.ILCLaw)):
            continue
        for method_name, method in inspect.getmembers(cls, inspect.isfunction):
            assert "plant" not in inspect.signature(method).parameters, f"{name}.{method_name}"


def test_the_step_api_of_a_users_linear_law_equals_the_engine(chem):
    """A law written by a user as a TrialPlan (a PI controller plus a P-type update) runs on both paths."""

    class PIWithLearning(pilc.laws.LinearILCLaw):
        def __init__(self):
            super().__init__(1, 1)
            # z' = z + (r - y); u = 0.5 (r - y) + 0.05 z + f
            self._controller = LTIController(
                A=np.eye(1), B=np.array([[-1.0, 1.0, 0.0]]), B_u=np.zeros((1, 1)), C=np.array([[0.05]]),
                D=np.array([[-0.5, 0.5, 1.0]]), C_s=np.zeros((0, 1)), D_s=np.zeros((0, 3)), n_outputs=1,
            )
            self._reset()

        def _reset(self):
            self._feedforward = None

        def _plan(self, n_samples):
            return TrialPlan(self._controller, self._feedforward)

        def _learn(self, record):
            previous = 0.0 if self._feedforward is None else self._feedforward
            self._feedforward = previous + 0.5 * record.errors

    compiled, steps = _both(chem.plant, PIWithLearning, chem.reference, 4, input_disturbance=chem.disturbance)
    _assert_same(compiled, steps)
    assert compiled.E[-1] < compiled.E[0]


def test_projected_reading_matches_the_normal_equations_where_they_are_accurate(chem):
    """Reading (b): Omega^-1 sum_m L(m) R alpha^-m u^s(p+m), here with cond(Omega) ~ 1e8."""
    law = chemical.design(chem, 2, previous_trial="projected")
    rng = np.random.default_rng(0)
    filtered = rng.normal(size=(80, 1))
    columns = law.laguerre.columns(law.Np + 1)
    direct = np.zeros((80, law.laguerre.n_coefficients))
    for p in range(80):
        for m in range(min(law.Np + 1, 80 - p)):
            direct[p] += columns[m] @ law.gains.R_design @ filtered[p + m] * law.gains.alpha ** (-m)
    expected = np.linalg.solve(law.Omega, direct.T).T
    got = law._projected_feedforward(filtered)
    tolerance = 10 * np.linalg.cond(law.Omega) * np.finfo(float).eps
    np.testing.assert_allclose(got, expected, rtol=0, atol=tolerance * np.abs(expected).max())


def test_a_model_given_as_the_plant_is_prepared_once_and_a_changed_model_is_prepared_again():
    from pilc.engine import simulate

    model = random_stable(6, 1, seed=7)
    law = pilc.NormOptimalILC(model, Q=1.0, R=0.1)
    reference = np.sin(np.linspace(0.0, 3.0, 50))[:, None]
    first = pilc.simulate_trials(model, law, reference, 2)
    copy = pilc.DiscreteModel(model.A.copy(), model.B.copy(), model.C.copy(), model.dt)
    assert simulate._plant_structure(pilc.LinearPlant(copy)) is simulate._plant_structure(pilc.LinearPlant(model))
    changed = pilc.DiscreteModel(model.A.copy(), model.B.copy(), model.C.copy(), model.dt)
    changed.A[0, 0] += 0.05
    assert simulate._plant_structure(pilc.LinearPlant(changed)) is not simulate._plant_structure(pilc.LinearPlant(model))
    _assert_same(pilc.simulate_trials(changed, law, reference, 2),
                 pilc.simulate_trials(pilc.PerturbedPlant(changed), law, reference, 2, engine="steps"))
    np.testing.assert_array_equal(pilc.simulate_trials(model, law, reference, 2).E, first.E)


def test_a_controller_is_immutable_so_law_copies_can_share_it(chem):
    import copy

    law = chemical.design(chem, 2)
    controller = law.controller
    assert copy.deepcopy(law).controller is controller
    with pytest.raises(ValueError):
        controller.A[0, 0] = 1.0


def _small_case():
    A = np.array([[0.9, 0.2], [0.0, 0.7]])
    model = (A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.5]]), 0.1)
    reference = np.sin(np.linspace(0.0, 2.0 * np.pi, 60))[:, None]
    return model, reference


def test_a_changed_plant_never_runs_its_old_compiled_form():
    """A plant changed after it ran runs as a fresh plant on every path (issue 20).

    The change is made the way the API allows: plants are frozen, so by
    ``replace``; where assignment is accepted (a plant that is not frozen) the
    assigned plant is run. Either way the compiled E must be the step loop's
    and a fresh plant's, which a form cached by object identity is not.
    """
    model, reference = _small_case()

    def E(plant, engine):
        return pilc.simulate_trials(plant, pilc.NormOptimalILC(model, Q=1.0, R=0.1), reference, 3,
                                    engine=engine).E

    plant = pilc.PerturbedPlant(model, gain_error=0.3)
    before = E(plant, "compiled")
    try:
        plant.delay = 3
        changed = plant
    except AttributeError as refused:
        assert "replace(delay=" in str(refused)
        assert plant.delay == 0
        changed = plant.replace(delay=3)
    compiled, steps = E(changed, "compiled"), E(changed, "steps")
    fresh = E(pilc.PerturbedPlant(model, gain_error=0.3, delay=3), "compiled")
    # The paths differ in the order of the products of a stable 2-state loop over 60 samples: the rounding
    # bound T * n * eps * E ~ 60 * 2 * 2.2e-16 * 30 is far below the file's TOLERANCE.
    np.testing.assert_allclose(compiled, steps, rtol=TOLERANCE, atol=TOLERANCE)
    np.testing.assert_allclose(compiled, fresh, rtol=TOLERANCE, atol=TOLERANCE)
    assert abs(compiled[1] - before[1]) > 1.0  # the delay matters: a stale form would be caught
    if changed is not plant:
        np.testing.assert_array_equal(E(plant, "compiled"), before)


def test_equal_plants_and_controllers_share_one_compiled_entry():
    from pilc.engine import simulate
    from pilc.engine.cache import COMPILED

    model, reference = _small_case()
    law = pilc.NormOptimalILC(model, Q=1.0, R=0.1)
    first = pilc.PerturbedPlant(model, gain_error=0.3, delay=2)
    second = pilc.PerturbedPlant(tuple(np.array(m, copy=True) if np.ndim(m) else m for m in model),
                                 gain_error=0.3, delay=2)
    assert first is not second
    assert simulate._plant_structure(first) is simulate._plant_structure(second)
    run = pilc.simulate_trials(first, law, reference, 2, engine="compiled")
    entries = len(COMPILED)
    again = pilc.simulate_trials(second, pilc.NormOptimalILC(model, Q=1.0, R=0.1), reference, 2, engine="compiled")
    assert len(COMPILED) == entries
    np.testing.assert_array_equal(run.E, again.E)
    other = first.replace(gain_error=0.2)
    assert simulate._plant_structure(other) is not simulate._plant_structure(first)
    controller = law.trial_plan(reference.shape[0]).controller
    twin = LTIController(controller.A.copy(), controller.B.copy(), controller.B_u.copy(), controller.C.copy(),
                         controller.D.copy(), controller.C_s.copy(), controller.D_s.copy(), controller.n_outputs)
    assert twin is not controller and twin.content_key == controller.content_key
    nudged = twin.with_feedforward(twin.B[:, 2:], twin.D[:, 2:] * 2.0)
    assert nudged.content_key != controller.content_key


def test_the_content_cache_is_bounded_and_keeps_the_most_recently_used():
    from pilc.engine.cache import ContentCache, content_key

    cache = ContentCache(2)
    made = []
    for name in ("a", "b", "a", "c"):
        cache.get(content_key(name), lambda name=name: made.append(name) or name)
    assert made == ["a", "b", "c"] and len(cache) == 2
    assert content_key("a") in cache and content_key("b") not in cache
    assert content_key(1) != content_key(1.0) != content_key(True)
    assert content_key(np.zeros((2, 3))) != content_key(np.zeros((3, 2)))
    assert content_key(np.zeros(2)) == content_key(np.zeros(2))
