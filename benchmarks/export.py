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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="robot")
    parser.add_argument("--law", default=None)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--json", action="store_true")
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
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{case.name} law {result['law']}: {export.n_states} controller states, {export.nonzeros} nonzeros")
        for label, q in (("C step (-O2)", c_step), ("timer pair alone", c_timer), ("Python step", python_step)):
            print(f"  {label:18s} median {q['median_us']:.3f} us  p99 {q['p99_us']:.3f} us  max {q['max_us']:.1f} us")
        print(f"  Python / C (median): {result['ratio_median']:.1f}x; target C <= 0.5 us / <= 2 us: "
              f"{'met' if result['met'] else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
