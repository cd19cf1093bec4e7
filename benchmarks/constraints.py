"""Constrained ILC benchmarks: pilc's QPs and what a competent user would write instead, side by side, in one process.

Usage::

    python benchmarks/constraints.py [--quick] [--json]

* ``step_qp`` - the per-sample QP of constrained predictive ILC in the step API
  (robot study, Table 1 design, |u| <= 0.7, measurement noise 1e-3; the
  default law and one with amplitude + rate and 3 constrained samples):
  ``law.qp_stats`` gives the time of the constrained part of every step.
  Every QP solved is recorded and solved again by daqp hot-started (pilc),
  daqp cold and quadprog (the reference), timed one by one; accuracy against
  quadprog. The seeded run and each replay are repeated three times and every
  sample's time is the minimum over the repeats (preemption on a shared machine
  otherwise sets the p99). Targets: median <= 50 us, p99 <= 500 us in the step API.
* ``norm_optimal_221`` - one constrained norm-optimal update at T = 221
  (robot, Q = 100, |u| <= 0.7, four successive trials): the lifted QP by daqp,
  the long-trial method, and the lifted QP by quadprog.
* ``norm_optimal_10000`` - the same at T = 10,000 (the robot reference
  repeated): the long-trial method (first update and the next three), and
  scipy's L-BFGS-B with the same O(T n^2) gradient; the lifted QP would need
  a 20,000 x 20,000 dense Hessian (3.2 GB) and is not run. Target <= 1 s.

The machine is shared: times are the minimum over repeats where stated,
with ``uptime`` printed beside them.
"""

import _single_thread_blas  # noqa: F401  (before numpy)

import argparse
import json
import os
import time
import warnings

import numpy as np
import quadprog
import scipy.optimize

import pilc
from pilc.lti.models import forced_response
from pilc.constrained import constrain
from pilc.constrained.qp import ProjectionQP
from pilc.studies import robot


def _load():
    return os.getloadavg()[0]


def _quadprog_projection(A, target, lower, upper):
    lo, hi = lower > -1e29, upper < 1e29
    C = np.hstack([A[lo].T, -A[hi].T])
    return quadprog.solve_qp(np.eye(A.shape[1]), target, C, np.concatenate([lower[lo], -upper[hi]]), 0)[0]


def step_qp(quick):
    repeats = 1 if quick else 3
    study = robot.build()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pilc.errors.PoleRadiusWarning)
        design = robot.design(study)
    rows = []
    cases = {
        "default (|u| <= 0.7, H = 1, model recovery)": (pilc.InputConstraints.symmetric(0.7), {}),
        "|u| <= 0.7, |du| <= 0.05, H = 3, applied": (pilc.InputConstraints.symmetric(0.7, rate=0.05),
                                                     dict(anti_windup="applied", constraint_horizon=3)),
    }
    unconstrained = design
    for name, (c, options) in cases.items():
        recorded = []
        original = ProjectionQP.solve

        def recording(self, target, lower, upper, original=original):
            recorded.append((self.A, target.copy(), lower.copy(), upper.copy()))
            return original(self, target, lower, upper)

        ProjectionQP.solve = recording
        try:
            law = constrain(design, c, **options)
            pilc.simulate_trials(study.plant, law, study.reference, 2 if quick else 5, noise_std=study.noise_std, seed=0)
        finally:
            ProjectionQP.solve = original
        stats = law.qp_stats
        solved = stats.solved
        # the same seeded run again: every sample's time is the minimum over the runs, which
        # removes the preemptions of a shared machine (the trajectory is identical)
        times = stats.times * 1e6
        for _ in range(repeats - 1):
            again = constrain(design, c, **options)
            pilc.simulate_trials(study.plant, again, study.reference, 2 if quick else 5, noise_std=study.noise_std, seed=0)
            assert np.array_equal(again.qp_stats.solved, solved)
            times = np.minimum(times, again.qp_stats.times * 1e6)
        # each solver replays the whole sequence ``repeats`` times (the hot start follows the
        # sequence, as in the law); per QP the minimum over the passes
        replay = {name: np.full(len(recorded), np.inf) for name in ("daqp (hot start, pilc)", "daqp (cold)", "quadprog")}
        errors = []
        for _ in range(repeats):
            hot = ProjectionQP(recorded[0][0])
            errors = []
            for i, (A, target, lower, upper) in enumerate(recorded):
                start = time.perf_counter()
                x_hot = hot.solve(target, lower, upper).x
                replay["daqp (hot start, pilc)"][i] = min(replay["daqp (hot start, pilc)"][i], time.perf_counter() - start)
                cold = ProjectionQP(A)
                start = time.perf_counter()
                cold.solve(target, lower, upper)
                replay["daqp (cold)"][i] = min(replay["daqp (cold)"][i], time.perf_counter() - start)
                start = time.perf_counter()
                x_ref = _quadprog_projection(A, target, lower, upper)
                replay["quadprog"][i] = min(replay["quadprog"][i], time.perf_counter() - start)
                errors.append(np.abs(x_hot - x_ref).max())
        row = {
            "name": f"step_qp: {name}", "samples": len(times), "qp_fraction": float(solved.mean()),
            "rows": int(recorded[0][0].shape[0]), "step_median_us": float(np.median(times)),
            "step_p99_us": float(np.percentile(times, 99)),
            "step_with_qp_median_us": float(np.median(times[solved])),
            "step_with_qp_p99_us": float(np.percentile(times[solved], 99)),
            "iterations_max": int(stats.iterations.max()), "active_max": int(stats.active.max()),
            "max_error_vs_quadprog": float(max(errors)), "load": _load(),
        }
        for solver, seconds in replay.items():
            seconds = np.array(seconds) * 1e6
            row[f"{solver} median_us"] = float(np.median(seconds))
            row[f"{solver} p99_us"] = float(np.percentile(seconds, 99))
        row["ratio_quadprog_over_daqp_median"] = row["quadprog median_us"] / row["daqp (hot start, pilc) median_us"]
        rows.append(row)
    # the unconstrained step for scale
    y = np.zeros(2)
    seconds = np.full(study.reference.shape[0], np.inf)
    for _ in range(repeats):
        unconstrained.reset()
        unconstrained.start_trial()
        for p in range(study.reference.shape[0]):
            start = time.perf_counter()
            unconstrained.step(y, study.reference[p])
            seconds[p] = min(seconds[p], time.perf_counter() - start)
        unconstrained.end_trial()
    rows.append({"name": "step_qp: unconstrained PredictiveILC.step (scale)",
                 "step_median_us": float(np.median(seconds) * 1e6), "step_p99_us": float(np.percentile(seconds, 99) * 1e6)})
    return rows


def _updates(make, r, plant, c, n_updates, repeats):
    """Times of ``n_updates`` successive updates from u_1 = clip(r), min over ``repeats`` fresh laws."""
    best = None
    law = None
    for _ in range(repeats):
        law = make()
        u = c.clip_signal(r)
        times = []
        for _ in range(n_updates):
            e = r - forced_response(plant, u)
            start = time.perf_counter()
            u = law.update(u, e)
            times.append(time.perf_counter() - start)
        best = times if best is None else [min(a, b) for a, b in zip(best, times)]
    return best, u, law


def _quadprog_update(model, Q, u, e, c):
    T, m = u.shape
    G = pilc.lti.models.lifted_matrix(model, T)
    H = Q * G.T @ G + np.eye(T * m)
    f = Q * G.T @ e.ravel()
    C = np.hstack([np.eye(T * m), -np.eye(T * m)])
    b = np.concatenate([np.tile(c.lower, T) - u.ravel(), u.ravel() - np.tile(c.upper, T)])
    return u + quadprog.solve_qp(H, f, C, b, 0)[0].reshape(T, m)


def norm_optimal(T, quick):
    study = robot.build(noise_std=0.0)
    period = study.reference[:-1]
    r = np.tile(period, (T // period.shape[0] + 1, 1))[:T] if T > study.reference.shape[0] else study.reference
    plant = study.plant.as_linear()
    c = pilc.InputConstraints.symmetric(0.7).for_inputs(2)
    warm = constrain(pilc.NormOptimalILC(study.model, Q=100.0), c)  # compile / load the kernels first
    warm.update(c.clip_signal(r[:50]), r[:50])
    repeats = 1 if quick else 3
    rows = []
    methods = ["riccati"] + (["lifted"] if T <= 1000 else [])
    results = {}
    for method in methods:
        times, u, law = _updates(lambda: constrain(pilc.NormOptimalILC(study.model, Q=100.0, method=method), c),
                                 r, plant, c, 4, repeats)
        results[method] = u
        rows.append({"name": f"norm_optimal_{T}: {method}", "update_ms": [round(t * 1e3, 2) for t in times],
                     "iterations": law.qp_stats.iterations.tolist()[-4:], "active_fraction": c.active_fraction(u),
                     "load": _load()})
    u1 = c.clip_signal(r)
    e1 = r - forced_response(plant, u1)
    if T <= 1000:
        start = time.perf_counter()
        reference = _quadprog_update(study.model, 100.0, u1, e1, c)
        seconds = time.perf_counter() - start
        ours = constrain(pilc.NormOptimalILC(study.model, Q=100.0, method="riccati"), c).update(u1, e1)
        rows.append({"name": f"norm_optimal_{T}: lifted QP by quadprog (reference)", "update_ms": [round(seconds * 1e3, 2)],
                     "max_difference_to_riccati": float(np.abs(reference - ours).max()), "load": _load()})
    else:
        law = constrain(pilc.NormOptimalILC(study.model, Q=100.0, method="riccati"), c)
        start = time.perf_counter()
        ours = law.update(u1, e1)
        ours_seconds = time.perf_counter() - start
        problem = law._box_problem(False)
        q = e1 @ (study.model.C.T @ law.unconstrained.Q).T
        s = np.zeros_like(u1)
        lower, upper = (c.lower - u1), (c.upper - u1)

        def fun(x):
            cost, gradient = problem.cost_gradient(q, s, x.reshape(T, 2))
            return cost, gradient.ravel()

        start = time.perf_counter()
        solution = scipy.optimize.minimize(fun, np.zeros(2 * T), jac=True, method="L-BFGS-B",
                                           bounds=list(zip(lower.ravel(), upper.ravel())),
                                           options=dict(maxiter=20000, maxfun=40000, ftol=1e-15, gtol=1e-10))
        seconds = time.perf_counter() - start
        rows.append({"name": f"norm_optimal_{T}: scipy L-BFGS-B, same gradient (reference)",
                     "update_ms": [round(seconds * 1e3, 1)], "riccati_ms": round(ours_seconds * 1e3, 1),
                     "iterations": int(solution.nit),
                     "max_difference_to_riccati": float(np.abs(u1 + solution.x.reshape(T, 2) - ours).max()),
                     "load": _load()})
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = step_qp(args.quick) + norm_optimal(221, args.quick) + norm_optimal(10000, args.quick)
    if args.json:
        print(json.dumps({"benchmarks": rows, "uptime_load": _load()}))
        return
    for row in rows:
        name = row.pop("name")
        print(name)
        for key, value in row.items():
            print(f"    {key}: {value:.4g}" if isinstance(value, float) else f"    {key}: {value}")


if __name__ == "__main__":
    main()
