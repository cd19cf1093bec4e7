"""pilc benchmark suite: pilc and what a competent user would write instead, side by side, in one process.

Usage::

    python benchmarks/run.py [--quick] [--json]

Every benchmark times pilc and its reference in the same run, repeats each
to report a median (and p99 where a distribution matters), and prints the
ratio reference / pilc (these machines are shared and noisy: the ratios are
the figures that matter). ``--json`` prints one object
``{"benchmarks": [{"name", "pilc_s", "reference_s", "ratio", "unit", ...}], ...}``.

Benchmarks (targets of the engine issue):

* ``step`` - one predictive ILC step of the robot study (``law.step``) vs a
  numpy step with the precomputed ``K_mpc`` of (23), the observer (25) and
  the internal-model recursion ``u = u^s / D``. Target >= 2x, median <= 5 us
  (p99 reported).
* ``trial_sim_robot`` - ``simulate_trials`` of one call of 10 robot trials,
  learning between them included, per sample, vs ``control.forced_response``
  and ``scipy.signal.dlsim`` of one trial of the same closed loop (plant and
  the law's first-trial controller, built with python-control, inputs
  reference and measurement noise), per sample. Target >= 20x. Timed
  interleaved (pilc, forced_response, dlsim, limit, repeated), which leaves
  each call cold caches, and also back to back (``back_to_back_ratio``), as a
  loop of calls runs. Beside them the **limit**: a hand-written numba loop of
  the same closed loop and the same learning update (dense matrices, what an
  expert writes for one case; ``limit_ratio`` = limit / pilc, target >= 1/1.5;
  its inputs are checked against pilc's, ``limit_max_input_difference``).
  ``flops_per_sample`` is what the kernel multiplies per sample (the
  realisation it runs), ``kernel_share_of_peak`` its GFLOP/s against a tight
  numba dense matrix-vector loop of the closed loop's size (target >= 0.5).
* ``trial_sim_mimo_n`` - the same on random stable 2x2 plants of order 10, 20
  and 50 with a predictive law, the issue's case: T = 2000, N = 8, Np = 100. Targets >= 20x, 20x, 10x.
* ``monte_carlo`` - 256 seeds x 5 robot trials: ``simulate_seeds`` (all seeds
  in one kernel call) vs sequential ``simulate_trials`` calls, one process;
  and ``simulate_seeds`` on two processes. Target >= 3x on one core.
* ``norm_optimal`` - the Riccati update vs the lifted solve at T = 4000, and
  the Riccati update alone at T = 100,000 (< 5 s).
* ``design`` - the robot design with Np = 400 vs the literal sums and
  normal equations of the paper (< 50 ms).
* ``compile`` - first-call compile time of the engine with an empty numba
  cache (a fresh process), and the first call with the cache filled.
"""

import _single_thread_blas  # noqa: F401  (before numpy)

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
import warnings

import control
import numba
import numpy as np
import scipy.signal

import pilc
from pilc.engine import kernels
from pilc.engine import simulate as simulate_module
from pilc.studies import robot


def timed(function, repeats):
    """Median and spread (max - min) of ``repeats`` calls, in seconds."""
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples), max(samples) - min(samples)


def row(name, pilc_s, reference_s, unit, **extra):
    return {"name": name, "pilc_s": pilc_s, "reference_s": reference_s, "ratio": reference_s / pilc_s,
            "unit": unit, **extra}


def robot_law(study, **overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        return robot.design(study, **overrides)


class NumpyStep:
    """Eqs. (22)-(25) as a competent numpy user writes them: precomputed K_mpc, observer, 1/D recursion."""

    def __init__(self, law):
        aug = law.augmented
        self.K, self.K_ob = law.K_mpc, law.K_ob
        self.A, self.B, self.C = aug.model.A, aug.model.B, aug.model.C
        self.d = law.internal_model.coefficients[1:]
        gamma, m_y, m_u = aug.gamma, aug.m_y, aug.m_u
        self.xs = np.zeros(aug.n1)
        self.y_past = np.zeros((gamma, m_y))
        self.e_past = np.zeros((gamma, m_y))
        self.u_past = np.zeros((gamma, m_u))
        self.x = np.zeros(aug.n_states)
        self.n1, self.m_y = aug.n1, m_y

    def step(self, y, r):
        e = y - r
        x = self.x
        x[: self.n1] = self.xs
        x[self.n1 : self.n1 + self.m_y] = e
        x[self.n1 + self.m_y :] = self.e_past[:-1].ravel()
        us = -self.K @ x
        u = us - self.d @ self.u_past
        ys = y + self.d @ self.y_past
        self.xs = self.A @ self.xs + self.B @ us + self.K_ob @ (ys - self.C @ self.xs)
        self.y_past[1:] = self.y_past[:-1]
        self.y_past[0] = y
        self.e_past[1:] = self.e_past[:-1]
        self.e_past[0] = e
        self.u_past[1:] = self.u_past[:-1]
        self.u_past[0] = u
        return u


def _per_step_times(step, y, r, rounds):
    times = []
    for _ in range(rounds):
        for p in range(r.shape[0]):
            start = time.perf_counter_ns()
            step(y[p], r[p])
            times.append(time.perf_counter_ns() - start)
    return np.array(times) * 1e-9


def bench_step(study, quick):
    law = robot_law(study)
    r = study.reference
    y = r + 1e-3 * np.random.default_rng(0).standard_normal(r.shape)
    rounds = 3 if quick else 20
    law.start_trial()
    law.step(y[0], r[0])  # warm up
    law.reset()

    def pilc_trial_steps():
        law.reset()
        law.start_trial()
        return law.step

    pilc_times, numpy_times = [], []
    for _ in range(rounds):  # interleaved, so that both see the same machine
        pilc_times.append(_per_step_times(pilc_trial_steps(), y, r, 1))
        law.end_trial()
        numpy_times.append(_per_step_times(NumpyStep(law).step, y, r, 1))
    pilc_times, numpy_times = np.concatenate(pilc_times), np.concatenate(numpy_times)
    p50, n50 = np.median(pilc_times), np.median(numpy_times)
    return row("step", p50, n50, "s per step (median)", pilc_p99=float(np.percentile(pilc_times, 99)),
               reference_p99=float(np.percentile(numpy_times, 99)),
               reference_note="numpy step with precomputed K_mpc, observer and 1/D recursion",
               target="ratio >= 2, median <= 5e-06 s")


def python_control_loop(law, plant_model):
    """The first-trial closed loop of ``law`` and ``plant_model`` built with python-control.

    Inputs ``[r; n]`` (reference, measurement noise), outputs ``[y; u]``; the
    controller is the law's LTI realisation (feedforward zero) as a
    ``control.ss`` from ``[y_measured; r]`` to ``u``.
    """
    c = law.controller
    m_y = c.n_outputs
    dt = plant_model.dt
    controller = control.ss(
        c.A + c.B_u @ c.C, (c.B + c.B_u @ c.D)[:, : 2 * m_y], c.C, c.D[:, : 2 * m_y], dt,
        inputs=[f"ym{i}" for i in range(m_y)] + [f"r{i}" for i in range(m_y)],
        outputs=[f"u{i}" for i in range(c.n_inputs)], name="controller",
    )
    plant = control.ss(plant_model.A, plant_model.B, plant_model.C, np.zeros((m_y, c.n_inputs)), dt,
                       inputs=[f"u{i}" for i in range(c.n_inputs)], outputs=[f"y{i}" for i in range(m_y)],
                       name="plant")
    sensor = control.ss(np.zeros((0, 0)), np.zeros((0, 2 * m_y)), np.zeros((m_y, 0)),
                        np.hstack([np.eye(m_y), np.eye(m_y)]), dt,
                        inputs=[f"y{i}" for i in range(m_y)] + [f"n{i}" for i in range(m_y)],
                        outputs=[f"ym{i}" for i in range(m_y)], name="sensor")
    return control.interconnect(
        [plant, controller, sensor],
        inplist=[f"r{i}" for i in range(m_y)] + [f"n{i}" for i in range(m_y)],
        outlist=[f"y{i}" for i in range(m_y)] + [f"u{i}" for i in range(c.n_inputs)],
    )


def _kernel_seconds(plant, law, reference, noise_std, repeats):
    """Median time of the kernel call alone for one trial (the engine's inner loop)."""
    form = plant.engine_form()
    key, structure = simulate_module._form_structure(form)
    ints, floats = simulate_module._packed(law.controller, key, structure)
    T, m_y = reference.shape
    m_u, m_f = law.n_inputs, law.controller.n_feedforward
    noise = np.random.default_rng(0).standard_normal((1, T, m_y)) * noise_std
    zeros_u, zeros_y = np.zeros((1, T, m_u)), np.zeros((1, T, m_y))
    out_u, out_y, out_m = np.empty((1, 1, T, m_u)), np.empty((1, 1, T, m_y)), np.empty((1, 1, T, m_y))
    signals, status = np.empty((1, T, law.controller.n_signals)), np.empty((1, 3), dtype=np.int64)
    args = (ints, floats, form.delay, form.lower, form.upper, form.quantum, 1e300, reference,
            np.zeros((1, T, m_f)), zeros_u, zeros_y, noise, np.inf, zeros_u, 0, out_u, out_y, out_m, signals, status)
    kernels.closed_loop_trial(*args)
    return timed(lambda: kernels.closed_loop_trial(*args), repeats)[0]


TRIALS_PER_CALL = 10
"""Trials of one ``simulate_trials`` call in the trial_sim rows (learning between them included)."""


@numba.njit(cache=True, fastmath={"reassoc", "contract", "nsz", "arcp"})
def _limit_campaign(A, B, C, delay, quantum, M, n_c, m_u, n_x, K_eta, learn, L0, reference, noise, inputs, outputs):
    """The expert's loop for one case: plant, the law's step matrix and the stored-reading update, dense.

    ``M`` is the controller's step matrix ``[u; s; z'] = M [z; y; r; f]``;
    the update is eqs. (20)-(22): ``eta = -K_eta x + c``, ``c = learn eta``,
    ``f = L0^T c``. Returns nothing; writes ``inputs`` and ``outputs``.
    """
    K, T, m_y = noise.shape
    n = A.shape[0]
    n_eta = learn.shape[0]
    n_v = 2 * m_y + m_u
    n_out = M.shape[0]
    f = np.zeros((T, m_u))
    c = np.zeros((T, n_eta))
    states = np.zeros((T, n_x))
    x = np.zeros(n)
    x_next = np.zeros(n)
    w = np.zeros(n_c + n_v)
    out = np.zeros(n_out)
    for k in range(K):
        x[:] = 0.0
        w[:] = 0.0
        for p in range(T):
            for i in range(m_y):
                total = 0.0
                for j in range(n):
                    total += C[i, j] * x[j]
                if quantum > 0.0:
                    total = quantum * np.rint(total / quantum)
                outputs[k, p, i] = total
                w[n_c + i] = total + noise[k, p, i]
                w[n_c + m_y + i] = reference[p, i]
            for i in range(m_u):
                w[n_c + 2 * m_y + i] = f[p, i]
            for i in range(n_out):
                total = 0.0
                for j in range(n_c + n_v):
                    total += M[i, j] * w[j]
                out[i] = total
            for i in range(m_u):
                inputs[k, p, i] = out[i]
            for i in range(n_x):
                states[p, i] = out[m_u + i]
            for i in range(n_c):
                w[i] = out[n_out - n_c + i]
            source = p - delay
            for i in range(n):
                total = 0.0
                for j in range(n):
                    total += A[i, j] * x[j]
                if source >= 0:
                    for j in range(m_u):
                        total += B[i, j] * inputs[k, source, j]
                x_next[i] = total
            for i in range(n):
                x[i] = x_next[i]
        for p in range(T):
            eta = np.zeros(n_eta)
            for i in range(n_eta):
                total = c[p, i]
                for j in range(n_x):
                    total -= K_eta[i, j] * states[p, j]
                eta[i] = total
            for i in range(n_eta):
                total = 0.0
                for j in range(n_eta):
                    total += learn[i, j] * eta[j]
                c[p, i] = total
            for i in range(m_u):
                total = 0.0
                for j in range(n_eta):
                    total += L0[j, i] * c[p, j]
                f[p, i] = total


def limit_loop(plant, law, reference, noise):
    """The hand-written loop of ``plant`` and ``law`` (stored reading) as a function of nothing; checked against pilc."""
    form = plant.engine_form()
    model = form.model
    controller = law.controller
    M = controller.step_matrix
    n_x = law._K_eta_modal.shape[1]
    K, T, m_y = noise.shape
    m_u = law.n_inputs
    inputs, outputs = np.empty((K, T, m_u)), np.empty((K, T, m_y))
    args = (np.ascontiguousarray(model.A), np.ascontiguousarray(model.B), np.ascontiguousarray(model.C), form.delay,
            float(form.quantum), M, controller.n_states, m_u, n_x, np.ascontiguousarray(law._K_eta_modal),
            np.ascontiguousarray(law.gains.learn), np.ascontiguousarray(law.laguerre.L0), reference, noise, inputs,
            outputs)
    return lambda: _limit_campaign(*args), inputs, outputs


def trial_sim_row(name, plant, make_law, reference, noise_std, quick, target, limit=False):
    """``simulate_trials`` of one call of TRIALS_PER_CALL trials (learning included), per sample, vs forced_response
    and dlsim of one trial of the same closed loop (per sample), and the hand-written limit loop (``limit``)."""
    T = reference.shape[0]
    K = TRIALS_PER_CALL
    law = make_law()
    simulate = lambda: pilc.simulate_trials(plant, law, reference, K, noise_std=noise_std, seed=0)  # noqa: E731
    result = simulate()
    loop = python_control_loop(law, plant.as_linear() if hasattr(plant, "as_linear") else plant.model)
    noise = np.random.default_rng(0).standard_normal((K, T, reference.shape[1])) * noise_std
    U = np.vstack([reference.T, noise[0].T])
    A, B, C, D = (np.asarray(loop.A), np.asarray(loop.B), np.asarray(loop.C), np.asarray(loop.D))
    repeats = 5 if quick else 30
    extra = {}
    if limit:
        run_limit, limit_inputs, _ = limit_loop(plant, law, np.ascontiguousarray(reference), noise)
        run_limit()
        # The same campaign: pilc's inputs and the limit loop's agree to the loop's rounding.
        extra["limit_max_input_difference"] = float(np.max(np.abs(limit_inputs - result.inputs)))
    pilc_s, forced_s, dlsim_s, limit_s = [], [], [], []
    for _ in range(repeats):  # interleaved
        pilc_s.append(timed(simulate, 1)[0] / (K * T))
        forced_s.append(timed(lambda: control.forced_response(loop, U=U), 1)[0] / T)
        dlsim_s.append(timed(lambda: scipy.signal.dlsim((A, B, C, D, loop.dt), U.T), 1)[0] / T)
        if limit:
            limit_s.append(timed(run_limit, 1)[0] / (K * T))
    pilc_s, forced_s, dlsim_s = (statistics.median(x) for x in (pilc_s, forced_s, dlsim_s))
    # Interleaved with forced_response, every pilc call starts with cold caches; a loop of
    # simulate_trials calls (what a user runs) does not, so that is reported beside it.
    back_to_back_s = timed(simulate, repeats)[0] / (K * T)
    forced_back_to_back_s = timed(lambda: control.forced_response(loop, U=U), repeats)[0] / T
    if limit:
        limit_b2b = timed(run_limit, repeats)[0] / (K * T)
        extra.update(limit_s=statistics.median(limit_s), limit_ratio=statistics.median(limit_s) / pilc_s,
                     limit_back_to_back_s=limit_b2b, limit_back_to_back_ratio=limit_b2b / back_to_back_s)
    kernel_s = _kernel_seconds(plant, law, reference, noise_std, repeats) / T
    flops = simulate_module.engine_flops(plant, law.controller)
    peak = dense_peak_gflops(loop.nstates, quick)
    return row(name, pilc_s, forced_s, "s per sample", dlsim_s=dlsim_s, dlsim_ratio=dlsim_s / pilc_s,
               back_to_back_s=back_to_back_s, forced_back_to_back_s=forced_back_to_back_s,
               back_to_back_ratio=forced_back_to_back_s / back_to_back_s, trials_per_call=K,
               kernel_s=kernel_s, overhead_s_per_call=(pilc_s - kernel_s) * K * T, flops_per_sample=flops,
               dense_flops_per_sample=2 * loop.nstates * (loop.nstates + loop.ninputs) + 2 * loop.noutputs * (
                   loop.nstates + loop.ninputs),
               kernel_gflops=flops / kernel_s / 1e9, closed_loop_states=loop.nstates, peak_gflops=peak,
               kernel_share_of_peak=flops / kernel_s / 1e9 / peak,
               reference_note="control.forced_response of the interconnected closed loop (inputs r, noise), one "
                              "trial; pilc: one call of 10 trials with the learning between them",
               target=target, **extra)


MIMO_SAMPLES, MIMO_N, MIMO_NP = 2000, 8, 100
"""The issue's random MIMO case: T = 2000 samples, N = 8 Laguerre terms per input, Np = 100."""

MIMO_SEED = 2
"""Seed of the random plants: the first whose plants of order 10, 20 and 50 all keep the trial-1 loop stable over
2000 samples under the 5% gain error (seed 0's order 20 and seed 1's order 50 diverge within trial 1; a speed
benchmark of a diverging loop measures nothing)."""


def random_mimo_case(order, seed=MIMO_SEED, n_samples=MIMO_SAMPLES):
    """A random stable 2x2 plant of ``order`` (spectral radius 0.95), +-5% gain error, predictive law (N = 8, Np = 100)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((order, order))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((order, 2))
    C = rng.standard_normal((2, order))
    dt = 0.01
    model = pilc.DiscreteModel(A, B, C, dt)
    plant = pilc.PerturbedPlant(model, gain_error=[0.05, -0.05])
    law = pilc.PredictiveILC(model, pilc.InternalModel.constant(), a=0.5, N=MIMO_N, Np=MIMO_NP, pole_radius=0.9)
    phase = 2 * np.pi * np.arange(n_samples) / n_samples
    reference = np.column_stack([np.sin(phase), np.cos(2 * phase) - 1]) * 0.1
    return plant, law, reference


def bench_trial_sim(study, quick):
    rows = [trial_sim_row("trial_sim_robot", study.plant, lambda: robot_law(study), study.reference, study.noise_std,
                          quick, "ratio >= 20, within 1.5x of the limit loop", limit=True)]
    for order, target in ((10, 20), (20, 20), (50, 10)):
        plant, law, reference = random_mimo_case(order)
        rows.append(trial_sim_row(f"trial_sim_mimo_n{order}", plant, lambda law=law: law, reference, 1e-3, quick,
                                  f"ratio >= {target}", limit=True))
    return rows


@numba.njit(cache=True, fastmath={"reassoc", "contract", "nsz", "arcp"})
def _dense_loop(A, x, y, reps):
    n = A.shape[0]
    for _ in range(reps):
        for i in range(n):
            total = 0.0
            for j in range(n):
                total += A[i, j] * x[j]
            y[i] = total
        for i in range(n):
            x[i] = 0.5 * y[i] / (1.0 + abs(y[i]))


def dense_peak_gflops(n, quick):
    """GFLOP/s of :func:`_dense_loop` at size ``n`` (a tight numba dense matrix-vector loop)."""
    rng = np.random.default_rng(0)
    A, x, y = rng.standard_normal((n, n)) / n, rng.standard_normal(n), np.zeros(n)
    reps = max(1000, (2_000_000 if quick else 20_000_000) // (n * n))
    _dense_loop(A, x, y, 10)
    seconds = timed(lambda: _dense_loop(A, x, y, reps), 3)[0]
    return 2 * n * n * reps / seconds / 1e9


def bench_kernel_peak(study, quick):
    """A tight numba dense matrix-vector loop of the closed loop's size (the machine's reachable GFLOP/s)."""
    n = study.plant.model.n_states + robot_law(study).controller.n_states
    rng = np.random.default_rng(0)
    A, x, y = rng.standard_normal((n, n)) / n, rng.standard_normal(n), np.zeros(n)
    reps = 20_000 if quick else 200_000
    _dense_loop(A, x, y, 10)
    seconds = timed(lambda: _dense_loop(A, x, y, reps), 3)[0]
    gflops = 2 * n * n * reps / seconds / 1e9
    return row("kernel_peak", seconds / reps, seconds / reps, "s per dense matrix-vector product", size=n,
               gflops=gflops, target="report (the engine's kernel_gflops is compared with this)")


def bench_monte_carlo(study, quick):
    law = robot_law(study)
    n_seeds, trials = (64, 5) if quick else (256, 5)
    seeds = list(range(n_seeds))
    options = dict(noise_std=study.noise_std)
    pilc.simulate_seeds(study.plant, law, study.reference, 1, seeds=[0, 1], processes=1, **options)

    def sequential():
        return [pilc.simulate_trials(study.plant, law, study.reference, trials, seed=s, **options) for s in seeds]

    batched_one = lambda: pilc.simulate_seeds(study.plant, law, study.reference, trials, seeds=seeds,  # noqa: E731
                                              processes=1, **options)
    batched_two = lambda: pilc.simulate_seeds(study.plant, law, study.reference, trials, seeds=seeds,  # noqa: E731
                                              processes=2, **options)
    repeats = 1 if quick else 3
    one, seq, two = [], [], []
    for _ in range(repeats):
        one.append(timed(batched_one, 1)[0])
        seq.append(timed(sequential, 1)[0])
        two.append(timed(batched_two, 1)[0])
    one, seq, two = statistics.median(one), statistics.median(seq), statistics.median(two)
    runs = n_seeds * trials
    return [
        row("monte_carlo_one_process", one / runs, seq / runs, "s per trial", seeds=n_seeds, trials=trials,
            trials_per_second=runs / one, reference_note="sequential simulate_trials calls, one per seed",
            target="ratio >= 3"),
        row("monte_carlo_two_processes", two / runs, seq / runs, "s per trial", seeds=n_seeds, trials=trials,
            trials_per_second=runs / two, processes=2, reference_note="sequential simulate_trials calls",
            target="report"),
    ]


def norm_optimal_plant(n=6, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    return (A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)), 0.01)


def first_update(method, T, model):
    law = pilc.NormOptimalILC(model, Q=1.0, R=0.1, method=method)
    rng = np.random.default_rng(1)
    u, e = rng.standard_normal((T, 2)), rng.standard_normal((T, 2))
    return lambda: law.update(u, e)


def bench_norm_optimal(quick):
    model = norm_optimal_plant()
    T = 1000 if quick else 4000
    first_update("riccati", 50, model)()  # compile
    riccati, riccati_spread = timed(lambda: first_update("riccati", T, model)(), 3 if quick else 7)
    lifted, lifted_spread = timed(lambda: first_update("lifted", T, model)(), 1 if quick else 3)
    rows = [row(f"norm_optimal_T{T}", riccati, lifted, "s per first update", pilc_spread=riccati_spread,
                reference_spread=lifted_spread, target="ratio >= 100 at T = 4000")]
    long_T = 20_000 if quick else 100_000
    update = first_update("riccati", long_T, model)
    long_s, long_spread = timed(update, 1 if quick else 3)
    tracemalloc.start()
    update()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rows.append(row(f"norm_optimal_riccati_T{long_T}", long_s, lifted * (long_T / T) ** 3, "s per first update",
                    pilc_spread=long_spread, peak_bytes_per_sample=peak / long_T,
                    reference_note="lifted time extrapolated as T^3", target="< 5 s at T = 100000"))
    return rows


def literal_design(law, Np=400):
    """K_mpc from (36)-(38) computed literally: the DARE, the sums of (19), the normal equations."""
    aug, bases = law.augmented, law.laguerre
    A, B = aug.A, aug.B
    _, P = pilc.design.lqr_equivalent_gain(A, B, law.state_weight, law.R, law.pole_radius)
    ratio = law.pole_radius / law.alpha
    Q_a, R_a = ratio**2 * law.state_weight + (1 - ratio**2) * P, ratio**2 * law.R
    A_a, B_a = A / law.alpha, B / law.alpha
    columns = bases.columns(Np + 1)
    n = A.shape[0]
    Omega = sum(columns[m] @ R_a @ columns[m].T for m in range(Np + 1))
    Psi = np.zeros((bases.n_coefficients, n))
    phi = np.zeros((n, bases.n_coefficients))
    power = np.eye(n)
    for m in range(1, Np + 1):
        phi = A_a @ phi + B_a @ columns[m - 1].T
        power = A_a @ power
        Omega = Omega + phi.T @ Q_a @ phi
        Psi = Psi + phi.T @ Q_a @ power
    return bases.L0.T @ np.linalg.solve(Omega, Psi)


def bench_design(study, quick):
    law = robot_law(study, Np=400)
    repeats = 3 if quick else 9
    pilc_s, pilc_spread = timed(lambda: robot_law(study, Np=400), repeats)
    reference_s, reference_spread = timed(lambda: literal_design(law), repeats)
    return row("design", pilc_s, reference_s, "s per design (Np = 400)", pilc_spread=pilc_spread,
               reference_spread=reference_spread,
               reference_note="gain only, from the paper's sums and normal equations (pilc also designs the "
                              "observer and the controller realisation)",
               target="< 0.05 s")


_COMPILE_SCRIPT = """
import time, warnings
start = time.perf_counter()
import pilc
from pilc.studies import robot
study = robot.build()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    law = robot.design(study)
ready = time.perf_counter()
pilc.simulate_trials(study.plant, law, study.reference, 2, noise_std=1e-3, seed=0)
first = time.perf_counter()
pilc.simulate_trials(study.plant, law, study.reference, 2, noise_std=1e-3, seed=0)
second = time.perf_counter()
print(ready - start, first - ready, second - first)
"""


def bench_compile():
    """First two-trial robot run in a fresh process: empty numba cache, then filled cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        timings = []
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", _COMPILE_SCRIPT], env=env, capture_output=True, text=True,
                                 check=True)
            timings.append([float(v) for v in out.stdout.split()])
    (_, cold, warm_second), (_, cached, _) = timings
    return row("compile", cold, cached, "s for the first two-trial robot run of a process", cold_cache_s=cold,
               filled_cache_s=cached, second_run_s=warm_second,
               reference_note="reference column: the same first run with the on-disk cache filled",
               target="report")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and shorter trials")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    study = robot.build()
    rows = [bench_step(study, args.quick)]
    rows += bench_trial_sim(study, args.quick)
    rows += [bench_kernel_peak(study, args.quick)]
    rows += bench_monte_carlo(study, args.quick)
    rows += bench_norm_optimal(args.quick)
    rows += [bench_design(study, args.quick), bench_compile()]
    meta = {"compiled": kernels.FAST, "python": sys.version.split()[0], "numpy": np.__version__,
            "numba": numba.__version__, "cores": os.cpu_count(), "load_average": os.getloadavg()}
    if args.json:
        print(json.dumps({"benchmarks": rows, **meta}))
        return
    print(text_report(rows, meta))


def text_report(rows, meta):
    """The text output: aligned columns of at most 100 characters, four significant digits, one table."""
    from pilc.viz.tables import format_number, text_table, wrap

    lines = [f"pilc {pilc.__version__}, compiled: {meta['compiled']}, {meta['cores']} cores, "
             f"load average {meta['load_average'][0]:.2f}",
             wrap("pilc and reference: medians in each row's unit (listed below with its target); "
                  "ratio = reference / pilc"), ""]
    table = [[entry["name"], format_number(entry["pilc_s"]), format_number(entry["reference_s"]),
              format_number(entry["ratio"])] for entry in rows]
    lines += text_table(["benchmark", "pilc", "reference", "ratio"], table)
    lines.append("")
    extras_keys = ("pilc_p99", "kernel_gflops", "gflops", "flops_per_sample", "dlsim_ratio", "back_to_back_ratio",
                   "limit_ratio", "limit_back_to_back_ratio", "limit_max_input_difference", "overhead_s_per_call",
                   "peak_gflops", "kernel_share_of_peak",
                   "trials_per_second")
    for entry in rows:
        lines.append(wrap(f"{entry['name']}: {entry['unit']}; target {entry['target']}"))
        extras = {k: v for k, v in entry.items() if k in extras_keys}
        if extras:
            lines.append(wrap("    " + ", ".join(f"{k} {format_number(v)}" for k, v in extras.items()), indent="    "))
    return "\n".join(lines)


if __name__ == "__main__":
    main()
