"""Measured cost against trial length, state dimension and number of Laguerre terms.

Usage: python benchmarks/scaling.py [--json]

Medians of repeated runs on this machine, for docs/performance.md:

* predictive ILC trial simulation (fused kernel) against trial length T and
  plant order n (the chemical plant padded with states the loop does not see);
* the predictive design against the number of Laguerre terms N (robot model);
* the Riccati norm-optimal update against T and n.
"""

import _single_thread_blas  # noqa: F401  (before numpy)

import argparse
import json
import statistics
import time
import warnings

import numpy as np

import pilc
from pilc.studies import chemical, robot


def median_time(function, repeats=5):
    function()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def random_plant(n, m=1, seed=0):
    """A random stable plant (spectral radius 0.95) for the norm-optimal timings."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    return (A, rng.standard_normal((n, m)), rng.standard_normal((m, n)), 0.01)


def trial_vs_length():
    study = chemical.build(0)
    law = chemical.design(study, 2)
    rows = []
    for T in (100, 1_000, 10_000, 100_000):
        reference = np.interp(np.arange(T), [0, T // 4, T], [0.0, 1.0, 1.0])
        seconds = median_time(lambda: pilc.simulate_trials(study.plant, law, reference, 1), 3)
        rows.append({"T": T, "seconds": seconds, "per_sample_us": seconds / T * 1e6})
    return rows


def padded_plant(model, n):
    """The chemical plant with ``n - 2`` extra stable states it does not see (same loop, larger state)."""
    extra = n - model.n_states
    A = np.block([[model.A, np.zeros((model.n_states, extra))], [np.zeros((extra, model.n_states)), 0.5 * np.eye(extra)]])
    B = np.vstack([model.B, 0.1 * np.ones((extra, 1))])
    C = np.hstack([model.C, np.zeros((1, extra))])
    return (A, B, C, model.dt)


def trial_vs_plant_order():
    study = chemical.build(0)
    law = chemical.design(study, 2)
    reference = chemical.reference()
    rows = []
    for n in (2, 10, 50, 200):
        plant = padded_plant(study.plant, n)
        seconds = median_time(lambda: pilc.simulate_trials(plant, law, reference, 1), 5)
        rows.append({"plant_order": n, "per_sample_us": seconds / reference.shape[0] * 1e6})
    return rows


def design_vs_terms():
    study = robot.build()
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        for N in (4, 8, 16, 24):
            for Np in (100, 400):
                seconds = median_time(lambda: robot.design(study, N=N, Np=Np), 3)
                rows.append({"N": N, "Np": Np, "seconds": seconds})
    return rows


def riccati_vs_length_and_order():
    rows = []
    for n in (4, 16, 64):
        model = random_plant(n, 2)
        for T in (1_000, 10_000, 100_000):
            rng = np.random.default_rng(1)
            u, e = rng.standard_normal((T, 2)), rng.standard_normal((T, 2))
            law = pilc.NormOptimalILC(model, Q=1.0, R=0.1)
            law.update(u, e)
            seconds = median_time(lambda: law.update(u, e), 3)
            rows.append({"n": n, "T": T, "seconds": seconds, "per_sample_us": seconds / T * 1e6})
    return rows


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = {
        "fast_kernels": pilc.engine.kernels.FAST,
        "trial_vs_length": trial_vs_length(),
        "trial_vs_plant_order": trial_vs_plant_order(),
        "design_vs_terms": design_vs_terms(),
        "riccati_vs_length_and_order": riccati_vs_length_and_order(),
    }
    if args.json:
        print(json.dumps(result))
        return
    for key, rows in result.items():
        print(key)
        if isinstance(rows, list):
            for row in rows:
                print("  " + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in row.items()))
        else:
            print(f"  {rows}")


if __name__ == "__main__":
    main()
