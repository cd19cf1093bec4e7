"""pilc benchmark suite: pilc and a reference, side by side, in one process.

Usage::

    python benchmarks/run.py [--quick] [--json]

Every benchmark times pilc and its reference in the same run, repeats each
to report a median and spread, and prints the ratio reference / pilc (these
machines are shared and noisy: the ratios are the figures that matter).
``--json`` prints one object
``{"benchmarks": [{"name", "pilc_s", "reference_s", "ratio", "unit", ...}]}``.

Benchmarks (targets from the performance issue):

* ``step`` - one predictive ILC step of the robot study (``law.step``) vs a
  naive step that solves the Omega system of (20) every sample. Target:
  <= 10 us median, >= 5x.
* ``trial_sim`` - ``simulate_trials`` of one robot trial, per sample, vs
  ``control.forced_response`` of a discrete LTI system with the same total
  state dimension and length. Target: >= 20x.
* ``norm_optimal`` - the Riccati update vs the lifted solve at T = 4000
  (each a first update on a fresh law, set-up included; target >= 100x), and
  the Riccati update alone at T = 100,000 (target < 5 s) with its peak memory.
* ``design`` - the full predictive design of the robot with Np = 400 vs the
  same design computed literally from the paper's sums and normal equations.
  Target: < 50 ms.
* ``monte_carlo`` - robot-study trials per second on all cores
  (``pilc.simulate_seeds``) vs the sample-by-sample loop on one core.
  Target: >= 300 trials per second.
"""

import _single_thread_blas  # noqa: F401  (before numpy)

import argparse
import os
import json
import statistics
import sys
import time
import tracemalloc
import warnings

import control
import numpy as np

import pilc
from pilc import kernels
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
    return {"name": name, "pilc_s": pilc_s, "reference_s": reference_s, "ratio": reference_s / pilc_s, "unit": unit, **extra}


def robot_law(study, **overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.PoleRadiusWarning)
        return robot.design(study, **overrides)


class NaiveStep:
    """Eq. (20)-(22) as printed: solve Omega eta = -(Psi x - R_L eta_k) at every sample."""

    def __init__(self, law):
        self.law = law
        aug = law.augmented
        self.n1, self.m_y, self.gamma = aug.n1, aug.m_y, aug.gamma
        self.d = law.internal_model.coefficients[1:]
        self.xs = np.zeros(aug.n1)
        self.y_past = np.zeros((self.gamma, aug.m_y))
        self.e_past = np.zeros((self.gamma, aug.m_y))
        self.u_past = np.zeros((self.gamma, aug.m_u))
        self.eta_previous = np.zeros(law.laguerre.n_coefficients)

    def step(self, y, r):
        law, plant = self.law, self.law.augmented.model
        error = y - r
        filtered_y = y + self.d @ self.y_past
        x = np.concatenate([self.xs, error, self.e_past[:-1].ravel()])
        eta = np.linalg.solve(law.Omega, -(law.Psi @ x - law.R_L @ self.eta_previous))
        filtered_u = law.laguerre.L0.T @ eta
        u = filtered_u - self.d @ self.u_past
        self.xs = plant.A @ self.xs + plant.B @ filtered_u + law.K_ob @ (filtered_y - plant.C @ self.xs)
        self.y_past = np.vstack([y, self.y_past[:-1]])
        self.e_past = np.vstack([error, self.e_past[:-1]])
        self.u_past = np.vstack([u, self.u_past[:-1]])
        return u


def bench_step(study, quick):
    law = robot_law(study)
    naive = NaiveStep(law)
    r = study.reference
    T = r.shape[0]
    rng = np.random.default_rng(0)
    y = r + 1e-3 * rng.standard_normal(r.shape)
    law.start_trial()
    law.step(y[0], r[0])  # compile / warm up; reset() below ends this trial
    per_sample = []
    rounds = 3 if quick else 10
    for _ in range(rounds):
        law.reset()
        law.start_trial()
        start = time.perf_counter()
        for p in range(T):
            law.step(y[p], r[p])
        per_sample.append((time.perf_counter() - start) / T)
        law.end_trial()
    reference = []
    for _ in range(rounds):
        naive = NaiveStep(law)
        start = time.perf_counter()
        for p in range(T):
            naive.step(y[p], r[p])
        reference.append((time.perf_counter() - start) / T)
    return row(
        "step", statistics.median(per_sample), statistics.median(reference), "s per step",
        pilc_spread=max(per_sample) - min(per_sample), reference_spread=max(reference) - min(reference),
        target="<= 1e-05 s and ratio >= 5",
    )


def bench_trial_sim(study, quick):
    law = robot_law(study)
    r = study.reference
    T = r.shape[0]
    simulate = lambda: pilc.simulate_trials(study.plant, law, r, 1, noise_std=study.noise_std, seed=0)  # noqa: E731
    simulate()  # compile / warm up
    repeats = 5 if quick else 20
    pilc_s, pilc_spread = timed(simulate, repeats)
    aug = law.augmented
    n_total = study.plant.as_linear().n_states + aug.n1 + 3 * aug.gamma * aug.m_y
    rng = np.random.default_rng(0)
    A = rng.standard_normal((n_total, n_total))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    system = control.ss(A, rng.standard_normal((n_total, 2)), rng.standard_normal((2, n_total)), np.zeros((2, 2)), robot.DT)
    U = rng.standard_normal((2, T))
    reference_s, reference_spread = timed(lambda: control.forced_response(system, U=U), repeats)
    return row(
        "trial_sim", pilc_s / T, reference_s / T, "s per sample", pilc_spread=pilc_spread / T,
        reference_spread=reference_spread / T, state_dimension=n_total, target="ratio >= 20",
    )


def norm_optimal_plant(n=6, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    return (A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)), 0.01)


def first_update(method, T, model):
    law = pilc.NormOptimalILC(model, Q=1.0, R=0.1, method=method)
    rng = np.random.default_rng(1)
    u, e = rng.standard_normal((T, 2)), rng.standard_normal((T, 2))
    return lambda: law._next_input(u, e, None)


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
    # Reference for the long trial: the lifted cost extrapolated as T^3 from the measured T.
    rows.append(row(f"norm_optimal_riccati_T{long_T}", long_s, lifted * (long_T / T) ** 3, "s per first update",
                    pilc_spread=long_spread, peak_bytes_per_sample=peak / long_T,
                    reference_note="lifted time extrapolated as T^3", target="< 5 s at T = 100000"))
    return rows


def literal_design(law, Np=400):
    """K_mpc from (36)-(38) computed literally: the DARE, the sums of (19), the normal equations."""
    aug, bases = law.augmented, law.laguerre
    A, B = aug.A, aug.B
    _, P = pilc.lqr_equivalent_gain(A, B, law.Q, law.R, law.pole_radius)
    ratio = law.pole_radius / law.alpha
    Q_a, R_a = ratio**2 * law.Q + (1 - ratio**2) * P, ratio**2 * law.R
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
               reference_note="gain only, from the paper's sums and normal equations (pilc also designs the observer)",
               target="< 0.05 s")


def bench_monte_carlo(study, quick):
    law = robot_law(study)  # designed once; every run resets it
    make = lambda seed: law  # noqa: E731
    n_runs = 100 if quick else 1000
    trials = 5
    pilc.simulate_seeds(study.plant, make, study.reference, 1, seeds=[0], processes=1, noise_std=study.noise_std)
    start = time.perf_counter()
    pilc.simulate_seeds(study.plant, make, study.reference, trials, seeds=range(n_runs), noise_std=study.noise_std)
    pilc_s = (time.perf_counter() - start) / (n_runs * trials)
    n_reference = 4 if quick else 10
    start = time.perf_counter()
    for seed in range(n_reference):
        pilc.simulate_trials(study.plant, make(seed), study.reference, trials, noise_std=study.noise_std, seed=seed, fused=False)
    reference_s = (time.perf_counter() - start) / (n_reference * trials)
    return row("monte_carlo", pilc_s, reference_s, "s per trial", trials_per_second=1.0 / pilc_s,
               processes=os.cpu_count(), reference_note="sample-by-sample loop, one core",
               target=">= 300 trials per second")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and shorter trials (under 3 minutes)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    study = robot.build()
    rows = [bench_step(study, args.quick), bench_trial_sim(study, args.quick)]
    rows += bench_norm_optimal(args.quick)
    rows += [bench_design(study, args.quick), bench_monte_carlo(study, args.quick)]
    if args.json:
        print(json.dumps({"benchmarks": rows, "fast_kernels": kernels.FAST, "python": sys.version.split()[0]}))
        return
    print(f"pilc {pilc.__version__}, compiled kernels: {kernels.FAST}, {os.cpu_count()} cores")
    print(f"{'benchmark':<30}{'pilc':>12}{'reference':>12}{'ratio':>9}  unit / target")
    for entry in rows:
        print(f"{entry['name']:<30}{entry['pilc_s']:>12.4g}{entry['reference_s']:>12.4g}{entry['ratio']:>9.1f}  "
              f"{entry['unit']}; target {entry['target']}")


if __name__ == "__main__":
    main()
