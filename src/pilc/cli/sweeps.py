"""The sweep commands of the command line: ``pilc sweep``, ``pilc plot-sweep``, the robot grid.

``pilc sweep EXPERIMENT.toml --axis NAME=V1,V2,... [--axis ...] [--seeds 0-99]
[--trials K] --store OUT.nc [--resume] [--scheduler ADDRESS|local]
[--workers N] [--batch N] [--json]``

``pilc plot-sweep OUT.nc [--trial K] [--x AXIS] [--y AXIS] [--at NAME=VALUE ...]
[--out DIR] [--json]``

Progress goes to standard error (a bar on a terminal); with ``--json``
standard output is one JSON object at the end. A SIGTERM or Ctrl-C stops the
sweep after storing what finished; ``--resume`` continues it.
"""

import contextlib
import json
import signal
import sys
import time
from pathlib import Path

from pilc.cli._args import figure_backend, json_flag, positive_int, seed_range, seeds, sweep_options
from pilc.errors import PilcValueError

__all__ = ["add_commands", "run_sweep", "run_plot_sweep", "run_mismatch_grid", "summary"]


def add_commands(commands):
    """Add ``sweep`` and ``plot-sweep`` to the ``pilc`` sub-command parsers ``commands``."""
    sweep = commands.add_parser("sweep", help="run an experiment file over a grid of axes and seeds, into a store")
    sweep.add_argument("file", type=Path, help="the experiment file")
    sweep.add_argument("--axis", action="append", default=[], metavar="NAME=V1,V2,...",
                       help="an axis: law, gain_error, delay, quantisation, input_limits, noise_std or LABEL.PARAMETER; "
                            "values V1,V2,..., START:STOP:COUNT[:log] or a JSON list (repeat for more axes)")
    sweep.add_argument("--seeds", nargs="+", type=seed_range, default=None,
                       help="seeds (e.g. 0-99; default: the file's)")
    sweep.add_argument("--trials", type=positive_int, default=None, help="trials per run (default: the file's)")
    sweep_options(sweep, "", store_required=True)
    json_flag(sweep, "print one JSON object at the end and nothing else")
    sweep.set_defaults(handler=lambda args: run_sweep(args, seeds(args.seeds)))

    plot = commands.add_parser("plot-sweep", help="heat maps and convergence bands of a sweep store (PNG, SVG)")
    plot.add_argument("store", type=Path, help="the sweep's .nc store")
    plot.add_argument("--trial", type=positive_int, default=None, help="trial of the heat maps (default: the last)")
    plot.add_argument("--x", default=None, help="axis along x, or law (default: the first with several values)")
    plot.add_argument("--y", default=None, help="axis along y, or law (default: the next; law when there is one)")
    plot.add_argument("--at", action="append", default=[], metavar="NAME=VALUE",
                      help="value of an axis not drawn (default: its first)")
    plot.add_argument("--out", type=Path, default=None,
                      help="folder for the figures, created if missing (default: the store's)")
    json_flag(plot)
    plot.set_defaults(handler=run_plot_sweep)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def _stoppable():
    """SIGTERM acts as Ctrl-C while a sweep runs (finished results are stored first)."""
    try:
        previous = signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _executor(args):
    from pilc.sweeps.executors import dask_executor

    if args.scheduler is None:
        return contextlib.nullcontext(None)
    if getattr(args, "workers", None) is not None and args.scheduler != "local":
        raise PilcValueError("--workers sizes the local pool or a local Dask cluster, not a remote scheduler")
    return dask_executor(args.scheduler, getattr(args, "workers", None))


def summary(dataset, store=None):
    """A sweep's result as JSON types: sizes, counts and E at the last trial per law."""
    import numpy as np

    n_trials = dataset.sizes["trial"]
    laws = []
    for label in dataset["law"].values:
        cell = dataset.sel(law=label)
        last = np.asarray(cell["E"].sel(trial=n_trials).values, dtype=float)
        finite = last[np.isfinite(last)]
        laws.append({
            "label": str(label),
            "diverged": int(cell["diverged"].sum()),
            "failed": int(cell["failed"].sum()),
            "E_last_median": float(np.median(finite)) if finite.size else None,
            "E_last_min": float(finite.min()) if finite.size else None,
            "E_last_max": float(finite.max()) if finite.size else None,
        })
    attrs = dataset.attrs
    return {
        "store": None if store is None else str(store),
        "experiment": attrs.get("experiment_name"),
        "dims": {name: int(size) for name, size in dataset["done"].sizes.items()},
        "n_trials": int(n_trials),
        "cells": int(dataset["done"].size),
        "done": int(dataset["done"].sum()),
        "diverged": int(dataset["diverged"].sum()),
        "failed": int(dataset["failed"].sum()),
        "runs_this_session": int(attrs.get("last_session_runs", 0)),
        "runs_resumed": int(attrs.get("last_session_resumed_runs", 0)),
        "seconds": float(attrs.get("last_session_seconds", 0.0)),
        "executor": attrs.get("last_session_executor"),
        "laws": laws,
    }


def _print_summary(payload):
    print(f"sweep {payload['experiment']}: {payload['cells']} cells {payload['dims']}, "
          f"{payload['runs_this_session']} runs in {payload['seconds']:.1f} s "
          f"({payload['runs_resumed']} stored before), on {payload['executor']}")
    print(f"diverged {payload['diverged']}, failed {payload['failed']}; store: {payload['store']}")
    print(f"{'law':<24}{'diverged':>9}{'failed':>8}{'E_last median':>15}{'min':>11}{'max':>11}")
    for law in payload["laws"]:
        values = [law[key] for key in ("E_last_median", "E_last_min", "E_last_max")]
        text = "".join(f"{'-':>11}" if v is None else f"{v:>11.4g}" for v in values)
        print(f"{law['label']:<24}{law['diverged']:>9}{law['failed']:>8}    {text}")


def _interrupted(store):
    where = f" in {store}" if store is not None else ""
    print(f"pilc: interrupted; finished runs are stored{where} (continue with --resume)", file=sys.stderr)
    return 130


def run_sweep(args, seeds):
    """``pilc sweep`` (module docstring); returns the exit status."""
    from pilc.harness.files import read_experiment
    from pilc.sweeps.axes import parse_axis
    from pilc.sweeps.run import sweep

    if not args.axis:
        raise PilcValueError("pilc sweep needs at least one --axis NAME=V1,V2,...")
    axes = {}
    for text in args.axis:
        name, values = parse_axis(text)
        if name in axes:
            raise PilcValueError(f"--axis {name} is given twice")
        axes[name] = values
    experiment, _ = read_experiment(args.file, trials=args.trials)
    options = {} if args.workers is None or args.scheduler is not None else {"workers": args.workers}
    if args.batch is not None:
        options["batch"] = args.batch
    try:
        with _stoppable(), _executor(args) as executor:
            dataset = sweep(experiment, axes=axes, seeds=seeds, store=args.store, resume=args.resume,
                            executor=executor, **options)
    except KeyboardInterrupt:
        return _interrupted(args.store)
    payload = summary(dataset, args.store)
    if args.json:
        print(json.dumps(payload))
    else:
        _print_summary(payload)
    return 0


def run_mismatch_grid(args, print_table):
    """``pilc reproduce robot --mismatch-grid`` as a sweep; returns the exit status."""
    from pilc.studies.robot.grid import grid_rows, grid_sweep

    start = time.perf_counter()
    options = {} if args.workers is None or args.scheduler is not None else {"workers": args.workers}
    if args.batch is not None:
        options["batch"] = args.batch
    try:
        with _stoppable(), _executor(args) as executor:
            dataset = grid_sweep(n_trials=args.trials or 5, seed=args.seed, store=args.store, resume=args.resume,
                                 executor=executor, **options)
    except KeyboardInterrupt:
        return _interrupted(args.store)
    rows = grid_rows(dataset)
    if args.json:
        print(json.dumps({"case": "robot", "grid": rows}))
    else:
        print_table(rows)
        print(f"\n{len(rows)} cells in {time.perf_counter() - start:.1f} s"
              + (f"; store: {args.store}" if args.store is not None else ""))
    return 0


def run_plot_sweep(args):
    """``pilc plot-sweep`` (module docstring); returns the exit status."""
    figure_backend()
    from pilc.sweeps.axes import parse_axis
    from pilc.sweeps.maps import write_maps
    from pilc.sweeps.store import open_sweep

    at = {}
    for text in args.at or []:
        try:
            name, values = parse_axis(text)
        except PilcValueError as exc:
            raise PilcValueError(f"--at {text!r}: {exc} (give NAME=VALUE)") from exc
        if len(values) != 1:
            raise PilcValueError(f"--at {text!r} needs one value (NAME=VALUE)")
        at[name] = values[0]
    folder = args.out or args.store.parent
    if folder.exists() and not folder.is_dir():
        raise PilcValueError(f"--out {str(folder)!r} is a file, not a folder")
    dataset = open_sweep(args.store)
    folder.mkdir(parents=True, exist_ok=True)  # as pilc run and pilc compare do
    paths = write_maps(dataset, folder, stem=args.store.stem, trial=args.trial, x=args.x, y=args.y, at=at)
    if args.json:
        print(json.dumps({"figures": [str(p) for p in paths]}))
    else:
        for path in paths:
            print(f"wrote {path}")
    return 0
