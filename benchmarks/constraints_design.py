"""The design measurements behind docs/constraints.md: horizon, anti-windup, preview, and the plan's error.

Usage::

    python benchmarks/constraints_design.py [plan|variants|recovery|rate] [--json]

* ``plan`` - how well the window plans the plant input: rms of
  ``u(p+m|p) - u(p+m)`` over a trial of the unconstrained Table 1 law on the
  robot (noise-free), with and without the reference in the prediction, and
  the impulse response of ``1 / D(z)``.
* ``variants`` - E_1 of constrained predictive ILC on the robot (noise-free and
  with 1e-3 rad of noise) and the chemical study, for the constrained horizon,
  the two anti-windup modes, QP or clipping, with and without preview.
* ``recovery`` - E_1 against ``recovery_weight`` (model-recovery anti-windup).
* ``rate`` - constrained norm-optimal ILC on the robot under ``|du| <= 0.04``
  (noise-free): E_k / E* over 100 trials for Q = 100 and 1000, with the
  plant's 5% gain error and without it (is the trial-10 gap slow convergence
  or a wrong fixed point?).

These are first-trial errors of single runs (seed 0): the engine is
deterministic, so they are exact, not timings.
"""

import _single_thread_blas  # noqa: F401  (before numpy)

import argparse
import json
import warnings

import numpy as np

import pilc
from pilc.constrained import constrain
from pilc.constrained.predictive import window_matrices
from pilc.studies import chemical, robot

warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)


def plan():
    study = robot.build(noise_std=0.0)
    design = robot.design(study)
    d = design.internal_model.coefficients
    h = np.zeros(11)
    h[0] = 1.0
    for m in range(1, 11):
        h[m] = -sum(d[j] * h[m - j] for j in range(1, min(m, d.size - 1) + 1))
    rows = {"impulse response of 1/D(z), m = 0..10": np.round(h, 1).tolist()}
    loose = pilc.InputConstraints.symmetric(1e6)
    M = 11
    F, Phi = window_matrices(design, M)
    gamma = d.size - 1
    for label, options in (("paper's prediction", {}), ("with the reference (preview)", dict(preview=True))):
        law = constrain(design, loose, reference=study.reference, **options)
        etas = []
        original = law._enforce

        def recording(p, eta, memory, original=original):
            etas.append(eta.copy())
            return original(p, eta, memory)

        law._enforce = recording
        result = pilc.simulate_trials(study.plant, law, study.reference, 1)
        u = result.inputs[0]
        T = u.shape[0]
        padded = np.vstack([np.zeros((gamma, 2)), u])
        errors = np.full((T, M, 2), np.nan)
        for p in range(T):
            past = padded[p : p + gamma][::-1].ravel()
            planned = np.einsum("mij,j->mi", F, etas[p]) + np.einsum("mij,j->mi", Phi, past)
            n = min(M, T - p)
            errors[p, :n] = planned[:n] - u[p : p + n]
        rows[label] = {"E_1": float(result.E[0]), "rms_u": float(np.sqrt(np.mean(u**2))),
                       "rms_plan_error_m0..10": [float(f"{x:.3g}") for x in np.sqrt(np.nanmean(errors**2, axis=(0, 2)))]}
    return rows


def _robot_variants(noise):
    study = robot.build(noise_std=noise)
    design = robot.design(study)
    out = {}
    for name, c in (("|u| <= 0.7", pilc.InputConstraints.symmetric(0.7)),
                    ("|du| <= 0.04", pilc.InputConstraints(rate=0.04))):
        row = {}
        row["unconstrained (violates)"] = pilc.simulate_trials(study.plant, design, study.reference, 1,
                                                               noise_std=noise, seed=0).E[0]
        variants = {
            "clip, applied": dict(enforce="clip", anti_windup="applied"),
            "QP H=1, applied": dict(anti_windup="applied"),
            "QP H=3, applied": dict(anti_windup="applied", constraint_horizon=3),
            "QP H=5, applied": dict(anti_windup="applied", constraint_horizon=5),
            "preview, clip, applied": dict(enforce="clip", anti_windup="applied", preview=True),
            "preview, QP H=1, applied": dict(anti_windup="applied", preview=True),
            "preview, QP H=5, applied": dict(anti_windup="applied", constraint_horizon=5, preview=True),
            "clip, model (default recovery)": dict(enforce="clip"),
            "QP H=1, model (the default)": dict(),
            "QP H=1, model, recovery 0": dict(recovery_weight=0.0),
            "preview, QP H=1, model": dict(preview=True),
        }
        for label, options in variants.items():
            law = constrain(design, c, reference=study.reference, **options)
            result = pilc.simulate_trials(study.plant, law, study.reference, 1, noise_std=noise, seed=0,
                                          on_divergence="flag")
            row[label] = None if result.diverged else float(result.E[0])
        out[name] = row
    return out


def _chemical_variants():
    study = chemical.build(0, "input")
    out = {}
    for name, c in (("|u| <= 1.3", pilc.InputConstraints.symmetric(1.3)),
                    ("|du| <= 0.2", pilc.InputConstraints(rate=0.2))):
        design = chemical.design(study, 2)
        row = {}
        for label, options in {"clip, applied": dict(enforce="clip", anti_windup="applied"),
                               "QP H=1, applied": dict(anti_windup="applied"),
                               "clip, model (default recovery)": dict(enforce="clip"),
                               "QP H=1, model (the default)": dict(),
                               "QP H=1, model, recovery 0": dict(recovery_weight=0.0),
                               "preview, QP H=1, model": dict(preview=True)}.items():
            law = constrain(design, c, reference=study.reference, **options)
            result = pilc.simulate_trials(study.plant, law, study.reference, 1, input_disturbance=study.disturbance,
                                          on_divergence="flag")
            row[label] = None if result.diverged else float(result.E[0])
        out[name] = row
    return out


def variants():
    return {"robot, noise-free": _robot_variants(0.0), "robot, noise 1e-3": _robot_variants(1e-3),
            "chemical": _chemical_variants()}


def recovery():
    out = {}
    weights = (0.0, 1.0, 10.0, 100.0, 1000.0)
    for noise in (0.0, 1e-3):
        study = robot.build(noise_std=noise)
        design = robot.design(study)
        c = pilc.InputConstraints.symmetric(0.7)
        out[f"robot |u| <= 0.7, noise {noise:g}"] = {
            w: float(pilc.simulate_trials(study.plant, constrain(design, c, recovery_weight=w), study.reference,
                                          1, noise_std=noise, seed=0).E[0]) for w in weights}
    study = chemical.build(0, "input")
    for name, c in (("|u| <= 1.3", pilc.InputConstraints.symmetric(1.3)), ("|du| <= 0.2", pilc.InputConstraints(rate=0.2))):
        design = chemical.design(study, 2)
        out[f"chemical {name}"] = {
            w: float(pilc.simulate_trials(study.plant, constrain(design, c, recovery_weight=w), study.reference,
                                          1, input_disturbance=study.disturbance).E[0]) for w in weights}
    return out


def rate():
    c = pilc.InputConstraints(rate=0.04)
    trials = (1, 5, 10, 20, 50, 100)
    out = {}
    for label, gain_error in (("plant +-5% gain error", None), ("plant without gain error", (0.0, 0.0))):
        study = robot.build(noise_std=0.0) if gain_error is None else robot.build(noise_std=0.0, gain_error=gain_error)
        E_star = pilc.constrained.physical_limit(study.plant, study.reference, c).E
        rows = {}
        for Q in (100.0, 1000.0):
            law = constrain(pilc.NormOptimalILC(study.model, Q=Q, R=1.0, first_input="reference"), c)
            E = pilc.simulate_trials(study.plant, law, study.reference, trials[-1]).E
            rows[f"Q = {Q:g}"] = {f"E_{k} / E*": float(E[k - 1] / E_star) for k in trials}
        out[label] = rows
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("what", nargs="?", choices=["plan", "variants", "recovery", "rate"], default=None)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    chosen = [args.what] if args.what else ["plan", "variants", "recovery", "rate"]
    results = {name: globals()[name]() for name in chosen}
    if args.json:
        print(json.dumps(results))
        return
    for name, block in results.items():
        print(f"== {name}")
        for key, value in block.items():
            if isinstance(value, dict) and all(isinstance(v, dict) for v in value.values()):
                print(f"  {key}")
                for sub, row in value.items():
                    print(f"    {sub}")
                    for label, E in row.items():
                        print(f"      {label:<34} {'diverged' if E is None else f'{E:.4g}'}")
            else:
                print(f"  {key}: {value}")


if __name__ == "__main__":
    main()
