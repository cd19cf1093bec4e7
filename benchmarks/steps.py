"""The step protocol's trial loop: time per sample of the simulator's step path and of the machine runner.

Usage::

    python benchmarks/steps.py [--samples 2000] [--trials 5] [--repeats 5] [--json]

Both run the same loop (:func:`pilc.engine.steps.run_trial`): the simulator
with ``engine="steps"``, the runner free-running (``dt = 0``) on a
:class:`pilc.machine.SimulatedPlantIO` with the same noise. A SISO
second-order plant (the chemical study's Sec. 5 plant) and a norm-optimal law;
prints the best of ``repeats`` runs in microseconds per sample, and checks
that both give the same E.
"""

import argparse
import json
import time

import control
import numpy as np

import pilc
from pilc import machine


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    dt = 0.25
    model = pilc.zoh(control.tf([1.2], [18.0, 9.0, 1.0]), dt)
    plant = pilc.zoh(control.tf([0.8], [15.0, 8.0, 1.0]), dt)
    T, K = args.samples, args.trials
    reference = np.minimum(np.arange(T) * dt / 5.0, 1.0)[:, None]
    noise = 1e-3

    def law():
        return pilc.NormOptimalILC(model, Q=1.0, R=0.1)

    def simulator():
        return pilc.simulate_trials(plant, law(), reference, K, noise_std=noise, seed=3, engine="steps").E

    def runner():
        io = machine.SimulatedPlantIO(plant, T, noise_std=noise, seed=3)
        return machine.run_trials(io, law(), reference, K, 0.0).E

    report = {"samples": T, "trials": K}
    results = {}
    for name, run in (("simulate_trials_steps", simulator), ("machine_run_trials", runner)):
        run()  # warm: design caches, first-call imports
        best = np.inf
        for _ in range(args.repeats):
            start = time.perf_counter()
            results[name] = run()
            best = min(best, time.perf_counter() - start)
        report[f"{name}_us_per_sample"] = round(best / (T * K) * 1e6, 2)
    report["same_E"] = bool(np.array_equal(results["simulate_trials_steps"], results["machine_run_trials"]))
    if args.json:
        print(json.dumps(report))
    else:
        for key, value in report.items():
            print(f"{key:36s} {value}")


if __name__ == "__main__":
    main()
