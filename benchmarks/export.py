"""The step of the generated C controller against the law's Python step, side by side (issue 25).

Usage::

    nice python benchmarks/export.py [--case robot] [--law predictive] [--trials 200] [--json]

Exports the case's law (:func:`pilc.export.to_c`, double), builds it with a
small driver at ``-O2`` and times every ``PREFIX_step`` call with
``clock_gettime(CLOCK_MONOTONIC)`` over ``--trials`` trials of the case's
measured outputs (a closed-loop run of the engine, so the values are the
real ones); the timer's own cost (an empty pair of reads) is measured the
same way and reported beside it. Then the law's Python ``step`` on the same
samples, each call timed with ``time.perf_counter_ns``: what a user of the
step API pays per sample today. Median and p99 per step, in microseconds.
Targets: C <= 0.5 us median, <= 2 us p99.

With ``--target SECONDS`` (30 for the issue's figure) it also runs the
reference target (examples/target/target.c, built from the chemical study's
controller and plant) at 1 kHz for that many seconds of trials, learning
between trials, and beside it today's Python pacing for as long: pilc's
runner (:func:`pilc.machine.run_trials`, ``time.sleep`` to absolute
deadlines) on the same plant simulated in process, and the same loop with
each sample's wake-up lateness recorded. Reported: deadline misses (a sample
whose work ended after the next deadline) and the wake-up lateness
p50 / p99 / max.
"""

import argparse
import copy
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import pilc
from pilc.export import feedforward, to_c
from pilc.export.native import compile_c
from pilc.machine.cases import load_case

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "bench.h"

static long long now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

int main(int argc, char **argv)
{
    /* argv: data file (T x (2 NY) doubles: y then r per sample, then T x NFF feedforward), trials, output file */
    static double data[bench_T][2 * bench_NY];
    static double ff[bench_T * bench_NFF + 1];
    static bench_state s;
    double u[bench_NU], check = 0;
    long trials, k, p, n = 0;
    long long *step_ns, *empty_ns;
    FILE *in, *out;
    if (argc != 4) return 2;
    trials = atol(argv[2]);
    in = fopen(argv[1], "rb");
    if (!in || fread(data, sizeof data, 1, in) != 1) return 3;
    if (bench_NFF > 0 && fread(ff, sizeof(double), bench_T * bench_NFF, in) != (size_t)(bench_T * bench_NFF)) return 3;
    fclose(in);
    step_ns = malloc(sizeof *step_ns * trials * bench_T);
    empty_ns = malloc(sizeof *empty_ns * trials * bench_T);
    if (!step_ns || !empty_ns) return 4;
    bench_init(&s);
    for (k = 0; k < trials; k++) {
        bench_start_trial(&s, ff);
        for (p = 0; p < bench_T; p++) {
            long long t0 = now_ns(), t1, t2;
            bench_step(&s, data[p], data[p] + bench_NY, u);
            t1 = now_ns();
            t2 = now_ns();
            step_ns[n] = t1 - t0;
            empty_ns[n] = t2 - t1;
            n++;
            check += u[0];
        }
    }
    out = fopen(argv[3], "wb");
    if (!out) return 5;
    fwrite(step_ns, sizeof *step_ns, n, out);
    fwrite(empty_ns, sizeof *empty_ns, n, out);
    fclose(out);
    printf("%.17g\n", check);
    return 0;
}
"""


def quantiles(ns):
    ns = np.asarray(ns, dtype=float) / 1e3
    return {"median_us": float(np.median(ns)), "p99_us": float(np.quantile(ns, 0.99)), "max_us": float(ns.max())}


def target_timing(seconds, dt=0.001):
    """Deadline misses and wake-up lateness of the C target and of the Python pacing, ``seconds`` each."""
    import math
    import re
    import subprocess

    from pilc.export.plant_c import plant_to_c
    from pilc.laws import TrialRecord
    from pilc.machine.plant_io import SimulatedPlantIO
    from pilc.machine.runner import _wait_until, run_trials
    from pilc.machine.trial_mode import UDPTargetIO

    case = load_case("chemical")
    reference = case.reference
    T = reference.shape[0]
    n_trials = max(1, math.ceil(seconds / (T * dt)))
    out = {"case": "chemical", "dt": dt, "trials": n_trials, "samples": n_trials * T}
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        law = case.law()
        export = to_c(law, folder, n_samples=T)
        plant_to_c(case.experiment.plant, folder)
        target_c = Path(__file__).resolve().parents[1] / "examples" / "target" / "target.c"
        program = compile_c([target_c, export.source], folder / "target", extra=[f"-I{folder}", "-lm"])
        for mode in ("default", "rt"):
            law = case.law()
            process = subprocess.Popen([str(program), "0", repr(dt)] + (["rt"] if mode == "rt" else []),
                                       stderr=subprocess.PIPE, text=True)
            try:
                lines = [process.stderr.readline().strip()]
                if mode == "rt":
                    lines.append(process.stderr.readline().strip())
                port = int(re.search(r":(\d+)$", lines[-1])[1])
                lateness, slack = [], []
                with UDPTargetIO("127.0.0.1", port, timeout=0.5) as io:
                    for k in range(n_trials):
                        trial = io.run(k, reference, feedforward(law, export))
                        law.complete_trial(TrialRecord(trial.outputs, reference, trial.inputs, trial.signals,
                                                       trial.tripped_at))
                        lateness.append(trial.lateness)
                        slack.append(trial.slack)
            finally:
                process.kill()
                process.wait()
            lateness, slack = np.concatenate(lateness), np.concatenate(slack)
            out[f"c_target_{mode}"] = {"deadline_misses": int(np.sum(slack < 0)),
                                       "lateness": quantiles(lateness * 1e9), "started": lines[0]}

    # Today's Python pacing: the runner itself (misses), then its loop with the wake-up recorded.
    io = SimulatedPlantIO(case.experiment.plant, T)
    result = run_trials(io, case.law(), reference, n_trials, dt)
    runner_misses = int(result.to_dict()["deadline_misses"])
    law = case.law()
    lateness, misses = [], 0
    for k in range(n_trials):
        reply = io.reset(k)
        law.start_trial()
        start = time.monotonic()
        for p in range(T):
            deadline = start + p * dt
            _wait_until(deadline)
            lateness.append(time.monotonic() - deadline)
            u = law.step(np.asarray(reply.output, dtype=float), reference[p])
            reply = io.exchange(p, u)
            misses += time.monotonic() > start + (p + 1) * dt
        law.end_trial()
    out["python_runner"] = {"deadline_misses": runner_misses}
    out["python_loop"] = {"deadline_misses": int(misses), "lateness": quantiles(np.array(lateness) * 1e9)}
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="robot")
    parser.add_argument("--law", default=None)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--target", type=float, default=0.0, metavar="SECONDS",
                        help="also time the reference target and the Python pacing at 1 kHz for this long each")
    args = parser.parse_args(argv)
    case = load_case(args.case)
    law = case.law(args.law)
    reference = case.reference
    T = reference.shape[0]
    measured = pilc.simulate_trials(case.experiment.plant, copy.deepcopy(law), reference, 1).outputs[0]
    import subprocess

    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        export = to_c(law, folder, name="bench", n_samples=T)
        (folder / "driver.c").write_text(DRIVER)
        program = compile_c([folder / "driver.c", export.source], folder / "driver", extra=[f"-I{folder}"])
        f = feedforward(law, export)
        data = np.ascontiguousarray(np.hstack([measured, reference]))
        (folder / "data.bin").write_bytes(data.tobytes() + np.ascontiguousarray(f).tobytes())
        done = subprocess.run([str(program), str(folder / "data.bin"), str(args.trials), str(folder / "t.bin")],
                              capture_output=True, text=True, check=True)
        times = np.fromfile(folder / "t.bin", dtype=np.int64).reshape(2, -1)
    c_step, c_timer = quantiles(times[0]), quantiles(times[1])

    python_law = copy.deepcopy(law)
    python_ns = []
    python_trials = max(1, args.trials // 10)
    for _ in range(python_trials):
        python_law.start_trial()
        for p in range(T):
            y, r = measured[p].copy(), reference[p].copy()
            t0 = time.perf_counter_ns()
            python_law.step(y, r)
            python_ns.append(time.perf_counter_ns() - t0)
        python_law.abort_trial()
    python_step = quantiles(python_ns)
    result = {
        "case": case.name, "law": args.law or case.main_law, "states": export.n_states,
        "nonzeros": export.nonzeros, "samples_timed_c": int(times.shape[1]), "samples_timed_python": len(python_ns),
        "c_step": c_step, "c_timer_overhead": c_timer, "python_step": python_step,
        "ratio_median": python_step["median_us"] / c_step["median_us"],
        "targets": {"c_median_us": 0.5, "c_p99_us": 2.0},
        "met": c_step["median_us"] <= 0.5 and c_step["p99_us"] <= 2.0,
        "checksum": float(done.stdout),
    }
    if args.target > 0:
        result["target"] = timing = target_timing(args.target)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{case.name} law {result['law']}: {export.n_states} controller states, {export.nonzeros} nonzeros")
        for label, q in (("C step (-O2)", c_step), ("timer pair alone", c_timer), ("Python step", python_step)):
            print(f"  {label:18s} median {q['median_us']:.3f} us  p99 {q['p99_us']:.3f} us  max {q['max_us']:.1f} us")
        print(f"  Python / C (median): {result['ratio_median']:.1f}x; target C <= 0.5 us / <= 2 us: "
              f"{'met' if result['met'] else 'NOT met'}")
        if args.target > 0:
            n = timing["samples"]
            print(f"chemical at 1 kHz, {timing['trials']} trials, {n} samples each side:")
            print(f"  (rt: {timing['c_target_rt']['started']})")
            for label, key in (("C target (clock_nanosleep)", "c_target_default"),
                               ("C target, rt", "c_target_rt"), ("Python loop (time.sleep)", "python_loop")):
                q, misses = timing[key]["lateness"], timing[key]["deadline_misses"]
                print(f"  {label:27s} misses {misses} ({100 * misses / n:.2f} %)  wake-up lateness p50 "
                      f"{q['median_us']:.1f} us  p99 {q['p99_us']:.1f} us  max {q['max_us']:.1f} us")
            misses = timing["python_runner"]["deadline_misses"]
            print(f"  {'pilc runner (run_trials)':27s} misses {misses} ({100 * misses / n:.2f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
