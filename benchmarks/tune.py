"""CPU time of pilc.robust.tune beside pilc.robust.design_robust on the same SISO case, and tune on the robot.

Usage::

    python benchmarks/tune.py [siso|robot|design_robust|all] [--samples N] [--json]

* ``siso`` - ``tune`` on ``zoh(1/(s^2 + 2s + 1), 0.05)`` with the reference
  ``sin(2 pi t / 5) + 0.1 t`` over ``N`` samples (default 201, the case of
  DESIGN.md's measurement), ``Uncertainty(gain=(0.9, 1.1), delay=(0, 0),
  noise_std=1e-3)``; then the tuned law on the plant with +10% gain, noise
  off, 10 trials.
* ``design_robust`` - today's ``design_robust`` on the same case, once (it
  is slow: run it with a shorter ``--samples`` and say so).
* ``robot`` - ``tune`` on ``pilc.studies.robot.build()`` with the study's
  set (``pilc.studies.robot.robust.uncertainty``).

Times are ``time.process_time()`` of this process with single-threaded BLAS:
CPU seconds on one core.
"""

import _single_thread_blas  # noqa: F401  (before numpy)

import argparse
import json
import time
import warnings

import control
import numpy as np

import pilc
from pilc.errors import PilcWarning
from pilc.robust import Uncertainty, design_robust
from pilc.robust.tune import tune


def siso_case(n_samples):
    model = pilc.zoh(control.tf([1.0], [1.0, 2.0, 1.0]), 0.05)
    t = np.arange(n_samples) * 0.05
    reference = (np.sin(2 * np.pi * t / 5.0) + 0.1 * t)[:, None]
    return model, reference, Uncertainty(gain=(0.9, 1.1), delay=(0, 0), noise_std=1e-3)


def _learning(model, law, reference):
    result = pilc.simulate_trials(pilc.PerturbedPlant(model, gain_error=0.1), law, reference, 10)
    return {"E_1": float(result.E[0]), "E_10": float(result.E[9])}


def run_tune(model, reference, uncertainty):
    start = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("always", PilcWarning)
        law, record = tune(model, reference, uncertainty)
    seconds = time.process_time() - start
    return law, {"cpu_seconds": seconds, "met": record.met, "missed": record.missed,
                 "candidates": record.log["candidates"],
                 "margins": {k: round(v["value"], 4) for k, v in record.margins.items()}}


def siso(n_samples):
    model, reference, uncertainty = siso_case(n_samples)
    law, out = run_tune(model, reference, uncertainty)
    out.update(_learning(model, law, reference), samples=n_samples)
    return out


def robust_design(n_samples):
    model, reference, uncertainty = siso_case(n_samples)
    start = time.process_time()
    design = design_robust(model, reference, uncertainty)
    seconds = time.process_time() - start
    law = design.law(model, reference)
    out = {"cpu_seconds": seconds, "met": all(design.constraints["met"].values()), "samples": n_samples}
    out.update(_learning(model, law, reference))
    return out


def robot():
    from pilc.studies import robot as robot_study
    from pilc.studies.robot import robust

    study = robot_study.build()
    _, out = run_tune(study.model, study.reference, robust.uncertainty(study))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", nargs="?", default="siso", choices=("siso", "robot", "design_robust", "all"))
    parser.add_argument("--samples", type=int, default=201)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    results = {}
    if args.what in ("siso", "all"):
        results["tune (SISO)"] = siso(args.samples)
    if args.what in ("design_robust", "all"):
        results["design_robust (SISO)"] = robust_design(args.samples)
    if args.what in ("robot", "all"):
        results["tune (robot)"] = robot()
    if args.json:
        print(json.dumps(results))
    else:
        for name, out in results.items():
            print(f"{name}: {out['cpu_seconds']:.1f} s CPU, every margin met: {out['met']}"
                  + (f", E_1 {out['E_1']:.4g}, E_10 {out['E_10']:.3g} (+10% gain, noise off)" if "E_1" in out else ""))


if __name__ == "__main__":
    main()
