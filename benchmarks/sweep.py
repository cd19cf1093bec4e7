"""Sweep benchmarks (issue 15): overhead per cell, 1,000 robot cells, kills, Dask, scale, the grid.

Usage::

    python benchmarks/sweep.py overhead|robot|dask|kill|scale|grid|parts|all [--json] [options]

* ``overhead`` - per-cell cost of the sweep beyond the cell's own compute:
  the same runs as a plain loop of ``simulate_trials`` calls (what a user
  writes without pilc's sweep; the law designed once), as a
  ``ProcessPoolExecutor.map`` over the cells with chunks and no store (the
  user's parallel version), and through ``pilc.sweep`` in this process
  (``executor="serial"``) and on the pool, both with a store. Overhead per
  cell = ``workers * wall / cells - loop time per cell``.
* ``robot`` - 1,000 cells x 10 robot trials (``examples/robot.toml``): wall
  time on the pool with a store, and how busy the cores were (CPU seconds of
  the workers / (wall x cores)).
* ``dask`` - the same sweep on ``dask_executor("local")`` (a LocalCluster with
  one single-threaded worker per core) and on the pool: times, and the
  largest difference between the two stores.
* ``kill`` - the 1,000-cell sweep in a child process, SIGKILLed at random
  moments and resumed each time, then finished: runs lost per kill (<= one
  batch), runs redone (0), and the final store against an uninterrupted run.
* ``scale`` - a 10^4-cell robot sweep: wall time, store size, peak memory of
  the parent, times of the store operations; the basis of the 10^6 plan.
* ``grid`` - ``pilc reproduce robot --mismatch-grid``: the sweep (this
  code) as the command runs, and, with ``--before``, the loop it replaced
  (``studies.robot.run`` per cell) as it ran (default BLAS threads), and
  with ``--before-one-thread`` also with one BLAS thread.
* ``parts`` - the store's write of one batch: a ``.npz`` part (what the
  store writes) against the same arrays as a small netCDF file.
"""

import argparse
import json
import os
import random
import resource
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ROBOT_FILE = ROOT / "examples" / "robot.toml"
ROBOT_AXES = {"law": ["predictive", "norm_optimal_Q100"], "gain_error": [0.0, 0.05, 0.1, 0.2, 0.3], "delay": [0, 1]}
ROBOT_COMMAND = ("pilc sweep examples/robot.toml --axis law=predictive,norm_optimal_Q100 "
                 "--axis gain_error=0,0.05,0.1,0.2,0.3 --axis delay=0,1 --seeds 0-49 --trials 10 --store OUT.nc")


def _load():
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy (benchmarks/_single_thread_blas.py)
    import pilc

    return pilc


def _uptime():
    try:
        return Path("/proc/loadavg").read_text().split()[:3]
    except OSError:
        return None


def _children_cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _tiny_experiment(pilc, samples=30, trials=1):
    A = np.array([[0.8, 0.2], [0.0, 0.6]])
    model = (A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), 0.1)
    laws = {"phase_lead": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})}
    reference = np.sin(np.linspace(0.0, np.pi, samples)) ** 2
    return pilc.Experiment("tiny", model, model, reference, laws, n_trials=trials, noise_std=1e-3)


_USER_CELLS = None


def _user_cell(index):
    experiment, law, plants, n_seeds = _USER_CELLS
    from pilc import simulate_trials

    plant, seed = plants[index // n_seeds], index % n_seeds
    return float(simulate_trials(plant, law, experiment.reference, experiment.n_trials, seed=seed,
                                 noise_std=experiment.noise_std).E[-1])


def _measured(function):
    """``(wall, CPU seconds of this process and of its finished children)`` of one call."""
    self_before, children_before = resource.getrusage(resource.RUSAGE_SELF), _children_cpu()
    start = time.perf_counter()
    function()
    wall = time.perf_counter() - start
    self_after = resource.getrusage(resource.RUSAGE_SELF)
    own = (self_after.ru_utime + self_after.ru_stime) - (self_before.ru_utime + self_before.ru_stime)
    return wall, own + _children_cpu() - children_before


def overhead(args):
    """Per-cell overhead (module docstring), in CPU time and in wall time."""
    global _USER_CELLS
    pilc = _load()
    from pilc.sweeps import sweep

    experiment = _tiny_experiment(pilc)
    n_gains, n_seeds = args.cells // 10, 10
    gains = [float(g) for g in np.linspace(0.0, 0.5, n_gains)]
    law = experiment.build("phase_lead", 0)
    cells = n_gains * n_seeds
    workers = os.cpu_count() or 1

    def loop():  # what a user writes: one plant per point, the law designed once, one run per seed
        global _USER_CELLS
        plants = [pilc.PerturbedPlant(experiment.plant.model, gain_error=gain) for gain in gains]
        _USER_CELLS = (experiment, law, plants, n_seeds)
        for index in range(cells):
            _user_cell(index)

    def user_pool():
        global _USER_CELLS
        plants = [pilc.PerturbedPlant(experiment.plant.model, gain_error=gain) for gain in gains]
        _USER_CELLS = (experiment, law, plants, n_seeds)
        with ProcessPoolExecutor(workers) as pool:
            list(pool.map(_user_cell, range(cells), chunksize=max(1, cells // (8 * workers))))

    def swept(executor, group):
        def run():
            with tempfile.TemporaryDirectory() as folder:
                sweep(experiment, axes={"gain_error": gains}, seeds=range(n_seeds), store=Path(folder) / "s.nc",
                      executor=executor, seed_group=group, progress=False)
        return run

    variants = {"loop": loop, "user_pool (no store)": user_pool, "sweep_serial (store)": swept("serial", 1),
                "sweep_pool (store)": swept(None, 1), "sweep_pool_seed_group8 (store)": swept(None, 8)}
    swept("serial", 1)()  # compile and load everything once
    best = {}
    for _ in range(args.repeats):
        for name, function in variants.items():
            wall, cpu = _measured(function)
            previous = best.get(name, (np.inf, np.inf))
            best[name] = (min(previous[0], wall), min(previous[1], cpu))
    loop_wall, loop_cpu = best["loop"]
    return {
        "cells": cells, "workers": workers, "load": _uptime(),
        "loop_ms_per_cell": {"wall": 1e3 * loop_wall / cells, "cpu": 1e3 * loop_cpu / cells},
        "wall_s": {name: value[0] for name, value in best.items()},
        "cpu_s": {name: value[1] for name, value in best.items()},
        "overhead_cpu_ms_per_cell": {name: 1e3 * (value[1] - loop_cpu) / cells
                                     for name, value in best.items() if name != "loop"},
        "overhead_wall_ms_per_cell": {name: 1e3 * ((workers if "pool" in name else 1) * value[0] - loop_wall) / cells
                                      for name, value in best.items() if name != "loop"},
    }


def _robot_experiment(pilc, trials=10):
    return pilc.load_experiment(ROBOT_FILE, trials=trials)


def robot(args, executor=None, store=None):
    """1,000 cells x 10 robot trials on the pool (module docstring)."""
    pilc = _load()
    from pilc.sweeps import sweep

    experiment = _robot_experiment(pilc)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(store) if store else Path(folder) / "robot.nc"
        cpu = _children_cpu()
        start = time.perf_counter()
        result = sweep(experiment, axes=ROBOT_AXES, seeds=range(50), store=path, executor=executor, progress=False)
        wall = time.perf_counter() - start
        workers_cpu = _children_cpu() - cpu
        size = path.stat().st_size
    cells = int(result["done"].size)
    return {
        "command": ROBOT_COMMAND, "cells": cells, "trials": 10, "wall_s": wall, "runs_per_s": cells / wall,
        "executor": result.attrs["last_session_executor"], "store_bytes": size,
        "cores_busy": workers_cpu / (wall * (os.cpu_count() or 1)) if executor is None else None,
        # time the workers spent inside tasks (running or waiting for a core) / (workers x wall): how
        # much of the time the pool had work, whatever share of the machine it was given
        "workers_had_work": float(result["seconds"].sum()) / (wall * int(result.attrs["last_session_workers"])),
        "diverged": int(result["diverged"].sum()), "load": _uptime(), "dataset": result,
    }


def dask(args):
    """The 1,000-cell sweep on a LocalCluster and on the pool (module docstring)."""
    pilc = _load()
    from pilc.sweeps import dask_executor

    pools = [robot(args) for _ in range(args.repeats)]
    start = time.perf_counter()
    with dask_executor("local") as executor:
        up = time.perf_counter() - start
        runs = [robot(args, executor=executor) for _ in range(args.repeats)]  # the first also imports pilc there
    pool, on_dask = pools[-1], runs[-1]
    a, b = pool.pop("dataset"), on_dask.pop("dataset")
    differences = {}
    for name in ("E", "E_true"):
        x, y = a[name].values, b[name].values
        same_nan = bool(np.array_equal(np.isnan(x), np.isnan(y)))
        finite = np.isfinite(x) & np.isfinite(y)
        relative = np.abs(x[finite] - y[finite]) / np.maximum(np.abs(y[finite]), 1e-300)
        differences[name] = {"same_nan": same_nan, "max_relative": float(relative.max(initial=0.0))}
    flags = all(np.array_equal(a[n].values, b[n].values) for n in ("diverged", "failed", "reason"))
    return {"pool_wall_s": [p["wall_s"] for p in pools], "dask_wall_s": [r["wall_s"] for r in runs],
            "dask_cluster_start_s": up,
            "differences": differences, "flags_equal": flags, "load": _uptime(), "pilc": pilc.__version__}


_KILL_CHILD = """
import os, sys
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import pilc
from pilc.sweeps import sweep
axes = {axes!r}
def report(done, total, diverged):
    print(done, total, flush=True)
sweep(pilc.load_experiment({file!r}, trials=10), axes=axes, seeds=range(50), store={store!r}, batch={batch},
      progress=report)
print("finished", flush=True)
"""


def _session(script, kill_after=None, extra=0.0):
    """Run the child sweep; SIGKILL it once it reports ``kill_after`` finished runs (plus ``extra`` s).

    Returns ``(session_total, finished runs reported, finished normally)``.
    """
    child = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             text=True)
    session_total, reported, finished = None, 0, False
    for line in child.stdout:
        words = line.split()
        if words == ["finished"]:
            finished = True
            break
        reported, session_total = int(words[0]), int(words[1])
        if kill_after is not None and reported >= kill_after:
            time.sleep(extra)
            child.send_signal(signal.SIGKILL)
            break
    for line in child.stdout.read().splitlines():  # what it printed before it died
        words = line.split()
        if words == ["finished"]:
            finished = True
        elif words:
            reported = max(reported, int(words[0]))
    child.wait()
    return session_total, reported, finished


def kill(args):
    """SIGKILL at random moments, resume, finish; compare with an uninterrupted run (module docstring)."""
    pilc = _load()
    from pilc.sweeps import open_sweep

    rng = random.Random(args.seed)
    clean = robot(args).pop("dataset")
    total = int(clean["done"].size)
    kills = []
    with tempfile.TemporaryDirectory() as folder:
        store = Path(folder) / "killed.nc"
        script = Path(folder) / "child.py"
        script.write_text(_KILL_CHILD.format(axes=ROBOT_AXES, file=str(ROBOT_FILE), store=str(store), batch=args.batch))

        def stored():
            return int(open_sweep(store)["done"].sum()) if store.exists() else 0

        for _ in range(args.kills):
            before = stored()
            remaining = total - before
            if remaining < 2 * args.batch:
                break
            target, extra = rng.randrange(1, max(2, remaining // 4)), rng.uniform(0.0, 0.2)
            session_total, reported, finished = _session(script, target, extra)
            after = stored()
            kills.append({"killed_after_runs": target, "extra_s": round(extra, 3), "stored_before": before,
                          "session_runs": session_total, "redone": session_total - remaining,
                          "finished_in_session": reported, "stored_in_session": after - before,
                          "lost": reported - (after - before), "finished_anyway": finished})
        before = stored()
        session_total, reported, finished = _session(script)
        final = open_sweep(store)
        worst = 0.0
        for name in ("E", "E_true"):
            x, y = final[name].values, clean[name].values
            finite = np.isfinite(y)
            assert np.array_equal(np.isnan(x), np.isnan(y))
            worst = max(worst, float((np.abs(x[finite] - y[finite]) / np.abs(y[finite])).max(initial=0.0)))
        flags = all(np.array_equal(final[n].values, clean[n].values) for n in ("diverged", "failed", "done", "reason"))
    return {"batch": args.batch, "kills": kills, "final_session": {"stored_before": before, "runs": session_total,
                                                                   "redone": (session_total or 0) - (total - before),
                                                                   "finished": finished},
            "max_lost": max(k["lost"] for k in kills), "max_redone": max(k["redone"] for k in kills),
            "final_max_relative_difference": worst, "flags_equal": flags, "load": _uptime(), "pilc": pilc.__version__}


def scale(args):
    """A 10^4-cell robot sweep: time, size, memory, store operations (module docstring)."""
    pilc = _load()
    from pilc.sweeps import open_sweep, sweep
    from pilc.sweeps import store as store_module

    experiment = _robot_experiment(pilc)
    axes = {"law": ["predictive", "norm_optimal_Q100"], "gain_error": [float(g) for g in np.linspace(0, 0.3, 10)],
            "delay": [0, 1]}
    seeds = range(args.cells // 40)
    timings = {"part_write_s": [], "consolidate_s": []}
    write, consolidate = store_module.SweepStore.write, store_module.SweepStore.consolidate

    def timed_write(self, arrays):
        start = time.perf_counter()
        write(self, arrays)
        timings["part_write_s"].append(time.perf_counter() - start)

    def timed_consolidate(self):
        start = time.perf_counter()
        consolidate(self)
        timings["consolidate_s"].append(time.perf_counter() - start)

    store_module.SweepStore.write, store_module.SweepStore.consolidate = timed_write, timed_consolidate
    try:
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "scale.nc"
            start = time.perf_counter()
            result = sweep(experiment, axes=axes, seeds=seeds, store=path, progress=False)
            wall = time.perf_counter() - start
            start = time.perf_counter()
            open_sweep(path)
            read = time.perf_counter() - start
            size = path.stat().st_size
    finally:
        store_module.SweepStore.write, store_module.SweepStore.consolidate = write, consolidate
    cells = int(result["done"].size)
    return {
        "cells": cells, "trials": 10, "wall_s": wall, "runs_per_s": cells / wall, "store_bytes": size,
        "bytes_per_cell": size / cells, "parent_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "parts": len(timings["part_write_s"]), "part_write_ms_median": 1e3 * float(np.median(timings["part_write_s"])),
        "runs_per_part": cells / max(1, len(timings["part_write_s"])),
        "consolidations": len(timings["consolidate_s"]), "final_consolidate_s": timings["consolidate_s"][-1],
        "open_sweep_s": read, "diverged": int(result["diverged"].sum()), "load": _uptime(),
        "command": ("pilc sweep examples/robot.toml --axis law=predictive,norm_optimal_Q100 "
                    "--axis gain_error=0:0.3:10 --axis delay=0,1 --seeds 0-249 --trials 10 --store OUT.nc"),
    }


def parts(args):
    """One batch (256 cells x 10 trials) written as a ``.npz`` part and as a small netCDF file (module docstring)."""
    _load()
    import xarray

    rng = np.random.default_rng(args.seed)
    n, trials = 256, 10
    arrays = {"E": rng.random((n, trials)), "E_true": rng.random((n, trials)), "seconds": rng.random(n),
              "diverged": np.zeros(n, np.int8), "failed": np.zeros(n, np.int8), "done": np.ones(n, np.int8),
              "reason": np.array([""] * n), "warning": np.array([""] * n)}

    def as_npz(path):
        with open(path, "wb") as handle:
            np.savez(handle, cell=np.arange(n), **arrays)

    def as_netcdf(path):
        variables = {name: (("cell", "trial")[:value.ndim], value) for name, value in arrays.items()}
        xarray.Dataset(variables, coords={"cell": np.arange(n)}).to_netcdf(path, engine="h5netcdf")

    best = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, write in (("npz", as_npz), ("netcdf", as_netcdf)):
            for repeat in range(max(5, args.repeats)):
                start = time.perf_counter()
                write(Path(folder) / f"{name}-{repeat}")
                best[name] = min(best.get(name, np.inf), time.perf_counter() - start)
    return {"cells_per_part": n, "trials": trials, "ms_per_part": {k: 1e3 * v for k, v in best.items()},
            "netcdf_over_npz": best["netcdf"] / best["npz"], "load": _uptime()}


def _old_grid(n_trials=5, seed=0):
    """The grid as it was computed before it became a sweep: ``studies.robot.run`` per cell."""
    from pilc.studies import robot

    rows = []
    for gain in (0.0, 0.05, 0.3):
        for delay in (0, 1, 2):
            for noise_std in (0.0, robot.NOISE_STD):
                study = robot.build(gain_error=(gain, -gain), delay=delay, noise_std=noise_std)
                runs, _ = robot.run(n_trials, seed, study)
                rows.append({"gain_error": gain, "delay": delay, "noise": bool(noise_std > 0),
                             "runs": [{"label": r.label, "E": None if r.E is None else [float(e) for e in r.E],
                                       "diverged": r.diverged} for r in runs]})
    return rows


def _grid_command(trials):
    command = [sys.executable, "-m", "pilc.cli.main", "reproduce", "robot", "--mismatch-grid", "--json"]
    if trials:
        command += ["--trials", str(trials)]
    start = time.perf_counter()
    out = subprocess.run(command, capture_output=True, text=True, check=True, env={
        k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}).stdout
    return time.perf_counter() - start, json.loads(out)


def grid(args):
    """The mismatch grid: the sweep as the command runs it; with --before, the old loop (module docstring)."""
    walls, rows = [], None
    for _ in range(args.repeats):
        wall, payload = _grid_command(args.trials)
        walls.append(wall)
        rows = payload["grid"]
    result = {"command": "pilc reproduce robot --mismatch-grid --json", "trials": args.trials or 5,
              "after_wall_s": walls, "load": _uptime()}
    if args.before:
        script = ("import json, sys, time; sys.path.insert(0, {!r}); import sweep as b; t = time.perf_counter(); "
                  "rows = b._old_grid({}); print(json.dumps({{'s': time.perf_counter() - t, 'rows': rows}}))"
                  ).format(str(Path(__file__).parent), args.trials or 5)
        variants = [("before_loop_default_blas_s", {})]
        if args.before_one_thread:
            variants.append(("before_loop_one_blas_thread_s", {"OPENBLAS_NUM_THREADS": "1"}))
        for name, env in variants:
            environment = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
            out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                                 env={**environment, **env}).stdout
            payload = json.loads(out.splitlines()[-1])
            result[name] = payload["s"]
            worst = 0.0
            for old, new in zip(payload["rows"], rows):
                for a, b in zip(old["runs"], new["runs"]):
                    assert a["label"] == b["label"] and (a["E"] is None) == (b["E"] is None), (a, b)
                    if a["E"] is not None:
                        scale = max(abs(e) for e in a["E"])
                        worst = max(worst, max(abs(x - y) for x, y in zip(a["E"], b["E"])) / scale)
            result[name.replace("_s", "_max_difference_relative_to_max_E")] = worst
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", choices=["overhead", "robot", "dask", "kill", "scale", "grid", "parts", "all"])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--cells", type=int, default=None, help="overhead: 4000; scale: 10000")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--kills", type=int, default=8)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=None)
    parser.add_argument("--before", action="store_true", help="grid: also time the loop it replaced (slow)")
    parser.add_argument("--before-one-thread", action="store_true",
                        help="grid, with --before: also time that loop with one BLAS thread (slow)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    names = ["overhead", "robot", "dask", "kill", "scale", "grid", "parts"] if args.which == "all" else [args.which]
    results = {}
    for name in names:
        args.cells = args.cells or {"overhead": 4000, "scale": 10000}.get(name)
        outcome = globals()[name](args)
        outcome.pop("dataset", None)
        results[name] = outcome
        args.cells = None
        if not args.json:
            print(json.dumps({name: outcome}, indent=1, default=str))
    if args.json:
        print(json.dumps(results, default=str))


if __name__ == "__main__":
    main()
