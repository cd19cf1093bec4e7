"""The generated C controller (pilc.export.to_c) against the law's Python step and the engine.

Two comparisons, each on whole trials with learning between them:

* step level: the C steps and the law's ``start_trial`` / ``step`` are given
  the same measured outputs ``y`` and reference ``r``. Both compute
  ``o = M w`` once per sample, in another order of the products, so each
  result is within ``gamma_n |M| |w|`` of the exact product (``gamma_n = n
  eps / (1 - n eps)``, ``n`` the row length; Higham, *Accuracy and Stability
  of Numerical Algorithms*, 2nd ed., sec. 3.1). The two differ by at most
  twice that per sample plus what the controller's own state carries over,
  which :func:`_rounding_bound` propagates with ``|M_zz|``: the tolerance is
  that bound, computed from the problem, at every sample. With ``float`` the
  stored entries and the signals are rounded to float too (``eps_float`` each).
* closed loop: the C controller on the plant (stepped in Python) against
  :func:`pilc.simulate_trials`, whose compiled kernel runs another
  realisation of the plant. The loop amplifies rounding (tests/test_engine.py):
  the bound is the engine test's, 1e-10 relative or ten times the step
  loop's change when the reference moves by 1e-12 relative.

The relative errors are printed (``pytest -s``) for the report.
"""

import copy
import subprocess

import numpy as np
import pytest

import pilc
from pilc.errors import PilcTypeError, PilcValueError
from pilc.export import CExport, feedforward, to_c
from pilc.export.native import C_FLAGS, CController, c_compiler
from pilc.laws import TrialRecord
from pilc.machine.cases import load_case

from _models import random_stable

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler (cc or $CC)")
ENGINE_TOLERANCE = 1e-10
"""tests/test_engine.py's bound between the compiled kernel and the step loop."""


def _mimo_case():
    model = random_stable(8, 2, seed=11)
    rng = np.random.default_rng(12)
    reference = np.cumsum(rng.standard_normal((150, 2)), axis=0) * 0.01
    law = pilc.PredictiveILC(model, pilc.InternalModel.constant(), a=0.5, N=6, Np=40, pole_radius=0.8)
    return pilc.PerturbedPlant(model, gain_error=[0.05, -0.05]), law, reference


def _study(name, label=None):
    case = load_case(name)
    return case.experiment.plant, case.law(label), case.reference


def _per_sample_bound(M, work, eps, stored_eps):
    """``|o_C - o_python|`` allowed at one sample: both products within ``gamma_n |M| |w|`` (module docstring).

    ``eps`` is the unit roundoff of the C type; ``stored_eps`` that of rounding
    the entries and the sample's ``w`` to it (0 in double).
    """
    n = M.shape[1]
    gamma = lambda u: n * u / (1 - n * u)  # noqa: E731
    return 1.01 * (gamma(eps) + gamma(np.finfo(float).eps / 2) + 2 * stored_eps) * (np.abs(M) @ np.abs(work))


def _step_level(law, reference, measured, ctrl, precision):
    """Both step paths on the same ``y`` for every trial of ``measured``, the C state set to the Python one at
    every sample (so each sample is checked on its own: the controller need not be stable by itself), the C law
    learning from the C steps. Returns the worst relative error of ``u`` and its bound."""
    python_law, c_law = copy.deepcopy(law), copy.deepcopy(law)
    T, m_y = reference.shape
    m_u = law.n_inputs
    worst, worst_bound = 0.0, 0.0
    eps = np.finfo(np.float64 if precision == "double" else np.float32).eps / 2
    stored = 0.0 if precision == "double" else eps
    for y_trial in measured:
        plan = c_law.trial_plan(T)
        M = plan.controller.step_matrix
        n_c, n_s = plan.controller.n_states, plan.controller.n_signals
        f = feedforward(c_law, ctrl.export)
        np.testing.assert_array_equal(f, np.zeros_like(f) if plan.feedforward is None else plan.feedforward)
        ctrl.start_trial(f)
        python_law.start_trial()
        u_c, u_py, signals = np.empty((T, m_u)), np.empty((T, m_u)), np.empty((T, n_s))
        difference, allowed = np.empty(T), np.empty(T)
        for p in range(T):
            z = python_law._work[:n_c].copy()
            ctrl.state = z
            work = np.concatenate([z, y_trial[p], reference[p], f[p]])
            u_c[p] = ctrl.step(y_trial[p], reference[p])
            signals[p] = ctrl.signals
            u_py[p] = python_law.step(y_trial[p], reference[p])
            bound = _per_sample_bound(M, work, eps, stored)
            got = np.concatenate([u_c[p], signals[p], ctrl.state])
            expected = np.concatenate([u_py[p], python_law._log_outputs[p, m_u:], python_law._work[:n_c]])
            if python_law._tripped_at >= 0:  # the fallback replaces u exactly (up to its rounding to the C type)
                expected[:m_u] = np.asarray(u_py[p], dtype=np.float32 if stored else float)
                bound[:m_u] = stored * np.abs(u_py[p])
            assert np.all(np.abs(got - expected) <= bound), (p, np.max(np.abs(got - expected) - bound))
            difference[p], allowed[p] = np.max(np.abs(got[:m_u] - expected[:m_u])), np.max(bound[:m_u])
        scale = np.max(np.abs(u_py))
        worst, worst_bound = max(worst, difference.max() / scale), max(worst_bound, allowed.max() / scale)
        python_law.end_trial()
        assert ctrl.tripped_at == python_law._tripped_at
        c_law.complete_trial(TrialRecord(y_trial, reference, u_c, signals, ctrl.tripped_at))
    return worst, worst_bound


def _closed_loop(plant, law, reference, n_trials, ctrl=None, nudge=0.0):
    """``n_trials`` of ``law`` on ``plant`` stepped in Python, the controller in C (``ctrl``) or the law's step."""
    plant, law = copy.deepcopy(plant), copy.deepcopy(law)
    reference = reference * (1 + nudge)
    T, m_y = reference.shape
    inputs, outputs = np.empty((n_trials, T, law.n_inputs)), np.empty((n_trials, T, m_y))
    for k in range(n_trials):
        plant.reset()
        if ctrl is None:
            law.start_trial()
        else:
            ctrl.start_trial(feedforward(law, ctrl.export))
        signals = []
        for p in range(T):
            y = np.array(plant.output(), dtype=float)
            u = law.step(y, reference[p]) if ctrl is None else ctrl.step(y, reference[p])
            if ctrl is not None:
                signals.append(ctrl.signals)
            inputs[k, p], outputs[k, p] = u, y
            plant.advance(u)
        if ctrl is None:
            law.end_trial()
        else:
            law.complete_trial(TrialRecord(outputs[k], reference, inputs[k], np.array(signals), ctrl.tripped_at))
    return inputs, outputs


CASES = {
    "chemical": lambda: _study("chemical"),
    "robot": lambda: _study("robot"),
    "mimo": _mimo_case,
}


@needs_cc
@pytest.mark.parametrize("case", sorted(CASES))
def test_the_c_steps_equal_the_python_steps_and_the_engine(case, tmp_path):
    plant, law, reference = CASES[case]()
    T = reference.shape[0]
    n_trials = 3
    engine = pilc.simulate_trials(plant, copy.deepcopy(law), reference, n_trials)
    for precision in ("double", "float"):
        export = to_c(law, tmp_path, name=f"c_{case}_{precision}", precision=precision, n_samples=T)
        ctrl = CController(export)
        worst, bound = _step_level(law, reference, engine.outputs, ctrl, precision)
        print(f"\n{case} {precision}: step level, same y: max |u_C - u_py| / max |u| = {worst:.3g} "
              f"(rounding bound {bound:.3g})")
        if precision == "double":
            inputs, outputs = _closed_loop(plant, law, reference, n_trials, ctrl)
            steps_in, steps_out = _closed_loop(plant, law, reference, n_trials)
            nudged_in, _ = _closed_loop(plant, law, reference, n_trials, nudge=1e-12)
            sensitivity = np.max(np.abs(nudged_in - steps_in))
            difference = np.max(np.abs(inputs - engine.inputs))
            scale = max(1.0, np.max(np.abs(engine.inputs)))
            assert difference <= max(ENGINE_TOLERANCE * scale, 10 * sensitivity), (difference, sensitivity)
            E = np.sum((reference - outputs) ** 2, axis=(1, 2))
            print(f"{case} double: closed loop over {n_trials} trials: max |u_C - u_engine| / max |u| = "
                  f"{difference / np.max(np.abs(engine.inputs)):.3g}, vs the Python step loop "
                  f"{np.max(np.abs(inputs - steps_in)) / np.max(np.abs(steps_in)):.3g}, E relative "
                  f"{np.max(np.abs(E - engine.E) / engine.E):.3g} (loop sensitivity to 1e-12: "
                  f"{sensitivity / np.max(np.abs(steps_in)):.3g})")
        else:
            inputs, _ = _closed_loop(plant, law, reference, n_trials, ctrl)
            print(f"{case} float: closed loop over {n_trials} trials: max |u_C - u_engine| / max |u| = "
                  f"{np.max(np.abs(inputs - engine.inputs)) / np.max(np.abs(engine.inputs)):.3g}")


@needs_cc
@pytest.mark.parametrize("fallback", ["zeros", "reference"])
def test_the_watchdog_trips_at_the_same_sample_with_the_same_fallback(fallback, tmp_path):
    model = random_stable(6, 2, seed=3)
    reference = np.sin(np.linspace(0, 4, 80))[:, None] * np.array([[1.0, -0.5]])
    feedback = pilc.PredictiveILC(model, pilc.InternalModel.constant(), a=0.5, N=4, Np=30, pole_radius=0.8)
    law = pilc.PredictiveWarmStartILC(feedback, error_limit=0.3, fallback=fallback)
    plan = law.trial_plan(80)
    assert plan.watchdog is not None
    export = to_c(law, tmp_path, name=f"wd_{fallback}", n_samples=80)
    ctrl = CController(export)
    measured = reference[None].copy()
    measured[0, 30:, 0] += 0.31  # the error leaves the bound at sample 30
    worst, bound = _step_level(law, reference, measured, ctrl, "double")
    assert ctrl.tripped_at == 30
    assert worst <= bound


@needs_cc
def test_the_generated_code_compiles_clean_and_keeps_to_string_h(tmp_path):
    plant, law, reference = _study("robot", "predictive_warm_start")
    for precision in ("double", "float"):
        export = to_c(law, tmp_path, name="robot_" + precision, precision=precision, n_samples=reference.shape[0])
        done = subprocess.run([c_compiler(), *C_FLAGS, "-O2", "-c", str(export.source), "-o",
                               str(tmp_path / f"{precision}.o")], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        assert done.stderr == ""
        symbols = subprocess.run(["nm", "-u", str(tmp_path / f"{precision}.o")], capture_output=True, text=True)
        if symbols.returncode == 0:  # binutils present: the only undefined symbols are <string.h>'s
            undefined = {line.split()[-1] for line in symbols.stdout.splitlines() if line.strip()}
            assert undefined <= {"memcpy", "memset"}, undefined
        text = export.source.read_text()
        assert "#include <string.h>" in text and text.count("#include <") == 1
        assert "malloc" not in text
        header = export.header.read_text()
        for define in ("NU 2", "NY 2", "NFF 2", f"T {reference.shape[0]}"):
            assert f"#define robot_{precision}_{define}\n" in header
        for declaration in (f"void robot_{precision}_init(robot_{precision}_state *s);",
                            f"void robot_{precision}_start_trial(robot_{precision}_state *s, const {precision} "
                            "*feedforward);",
                            f"void robot_{precision}_step(robot_{precision}_state *s, const {precision} *y, "
                            f"const {precision} *r, {precision} *u);"):
            assert declaration in header
        assert export.nonzeros == np.count_nonzero(law.trial_plan(reference.shape[0]).controller.step_matrix)
        assert text.count("0x") >= export.nonzeros  # every nonzero stored, as an exact hexadecimal constant


def test_a_law_that_cannot_be_emitted_is_refused_in_one_line(tmp_path):
    model = random_stable(4, 1, seed=1)
    law = pilc.PredictiveILC(model, pilc.InternalModel.constant(), a=0.5, N=4, Np=20, pole_radius=0.8)
    constrained = pilc.constrain(law, pilc.InputConstraints(-1.0, 1.0))
    with pytest.raises(PilcValueError) as refused:
        to_c(constrained, tmp_path)
    message = str(refused.value)
    assert "\n" not in message
    assert "ConstrainedPredictiveILC" in message and "QP" in message
    assert not list(tmp_path.iterdir())  # nothing written
    with pytest.raises(PilcTypeError, match="law must be a pilc ILC law"):
        to_c("law", tmp_path)


@pytest.mark.parametrize("name", ["", "1abc", "a-b", "static", "a" * 20, "_x", "é"])
def test_a_name_that_is_not_a_c_identifier_is_refused_before_any_work(name, tmp_path):
    law = _mimo_case()[1]
    with pytest.raises(PilcValueError, match="name .* cannot prefix the C identifiers"):
        to_c(law, tmp_path / "out", name=name, n_samples=150)
    assert not (tmp_path / "out").exists()


def test_precision_directory_and_trial_length_are_checked(tmp_path):
    law = _mimo_case()[1]
    with pytest.raises(PilcValueError, match="precision"):
        to_c(law, tmp_path, precision="half", n_samples=150)
    (tmp_path / "file").write_text("")
    with pytest.raises(PilcValueError, match="exists and is not a folder"):
        to_c(law, tmp_path / "file", n_samples=150)
    with pytest.raises(PilcValueError, match="n_samples is needed"):
        to_c(law, tmp_path)
    export = to_c(law, tmp_path, n_samples=150)
    assert isinstance(export, CExport) and export.n_samples == 150
    assert feedforward(law, export).shape == (150, export.n_feedforward)


def test_feedforward_refuses_a_law_whose_controller_changed(tmp_path):
    plant, law, reference = _study("robot", "robust")
    export = to_c(law, tmp_path, n_samples=reference.shape[0])
    np.testing.assert_array_equal(feedforward(law, export), law.trial_plan(reference.shape[0]).feedforward)
    result = pilc.simulate_trials(plant, law, reference, 1, reset=False)
    assert result.E.shape == (1,)
    with pytest.raises(PilcValueError, match="is not the exported one"):
        feedforward(law, export)


@needs_cc
def test_a_controller_without_state_or_signals_compiles_and_steps_exactly(tmp_path):
    """A stored-input law: ``u = f`` (no state, no recorded signals), the edge of every loop of the code."""
    model = random_stable(5, 2, seed=8)
    law = pilc.NormOptimalILC(model, Q=1.0, R=0.1)
    reference = np.sin(np.linspace(0, 3, 40))[:, None] * np.array([[1.0, 0.5]])
    pilc.simulate_trials(model, law, reference, 2, reset=True)  # now on its stored input
    plan = law.trial_plan(40)
    assert plan.controller.n_states == 0 and plan.controller.n_signals == 0 and plan.feedforward is not None
    export = to_c(law, tmp_path, name="stored")
    ctrl = CController(export)
    ctrl.start_trial(feedforward(law, export))
    law.start_trial()
    for p in range(40):
        y = np.array([0.1 * p, -0.2])
        np.testing.assert_array_equal(ctrl.step(y, reference[p]), law.step(y, reference[p]))
    law.abort_trial()
    assert ctrl.sample == 40 and ctrl.overruns == 0
    ctrl.step(np.zeros(2), np.zeros(2))  # past T: the feedforward is zero and the step is counted
    assert ctrl.sample == 40 and ctrl.overruns == 1


@needs_cc
@pytest.mark.parametrize("rate", [None, 0.02])
def test_input_limits_clip_on_the_target_as_a_saturating_actuator_does(rate, tmp_path):
    """C with ``input_limits`` on the bare plant == the law on a saturating actuator (the engine's step path)."""
    from pilc.constrained.bounds import LimitedActuator

    plant, law, reference = _study("chemical")
    T = reference.shape[0]
    free = pilc.simulate_trials(plant, copy.deepcopy(law), reference, 1)
    limits = pilc.InputConstraints(-0.8 * np.max(np.abs(free.inputs)), 0.8 * np.max(np.abs(free.inputs)), rate=rate)
    export = to_c(law, tmp_path, name="clipped", n_samples=T, input_limits=limits)
    ctrl = CController(export)
    inputs, outputs = _closed_loop(plant, law, reference, 3, ctrl)
    expected = pilc.simulate_trials(LimitedActuator(plant, limits), copy.deepcopy(law), reference, 3)
    applied = np.stack([limits.clip_signal(u) for u in expected.inputs])  # what the actuator applied
    assert np.any(applied != expected.inputs)  # the limits are active
    scale = np.max(np.abs(applied))
    # The same loop in another order of the products (tests/test_engine.py's bound for the two engine paths)
    assert np.max(np.abs(inputs - applied)) <= ENGINE_TOLERANCE * max(1.0, scale)
    assert np.max(np.abs(outputs - expected.outputs)) <= ENGINE_TOLERANCE * max(1.0, np.max(np.abs(outputs)))
    assert np.all(inputs <= limits.upper + 0) and np.all(inputs >= limits.lower - 0)
