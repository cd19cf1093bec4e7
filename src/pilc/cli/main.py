"""Command line.

* ``pilc reproduce chemical [--trials 6] [--seed 0] [--out DIR] [--json] [--previous-trial R]
  [--disturbance output-fitted|output|input]``
* ``pilc reproduce robot [--trials 5] [--seed 0] [--out DIR] [--json] [--tables]
  [--gain-error G1 G2] [--delay D] [--noise-std S] [--quantisation Q] [--mismatch-grid]``
* ``pilc compare chemical|robot [--trials K] [--seeds S ...] [--out DIR] [--json] [--disturbance NAME]``
* ``pilc run EXPERIMENT.toml [--trials K] [--seeds S ...] [--out DIR] [--format npz|nc] [--json]``
* ``pilc sweep EXPERIMENT.toml --axis NAME=V1,V2,... [--seeds 0-99] [--trials K] --store OUT.nc
  [--resume] [--scheduler ADDRESS|local] [--workers N] [--batch N] [--json]``
* ``pilc plot-sweep OUT.nc [--trial K] [--x AXIS] [--y AXIS] [--at NAME=VALUE ...] [--out DIR] [--json]``
* ``pilc serve-plant CASE --port P ...`` and ``pilc machine run CASE --plant udp://HOST:PORT --trials K ...``
  (:mod:`pilc.cli.machine`)

Every failure is one line on standard error and exit status 2 (argparse's
own errors included); output folders are created and checked before any
work; with ``--json`` standard output is exactly one JSON object (warnings go
to standard error).
"""

import argparse
import json
import sys
import tempfile
import warnings
from pathlib import Path

from pilc.errors import PilcError

__all__ = ["main"]


def _integer(minimum):
    """An argparse type: an integer of at least ``minimum``."""

    def convert(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text}")
        return value

    return convert


_positive_int, _seed = _integer(1), _integer(0)


def _finite(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def _non_negative(text):
    value = _finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _seed_range(text):
    """argparse type of one ``--seeds`` item: ``"3"`` -> [3], ``"0-9"`` -> [0, ..., 9]."""
    if "-" in text.strip("-"):
        first, last = (_seed(part) for part in text.split("-", 1))
        if last < first:
            raise argparse.ArgumentTypeError(f"a seed range A-B needs A <= B, got {text}")
        return list(range(first, last + 1))
    return [_seed(text)]


def _seeds(ranges):
    """The ``--seeds`` items (lists from :func:`_seed_range`) as one list of int."""
    return [seed for items in ranges for seed in items]


class _Parser(argparse.ArgumentParser):
    """argparse with exit status 2 and one line on stderr (its usage line dropped)."""

    def error(self, message):
        raise SystemExit(_fail(f"{message} (see: {self.prog} --help)"))


def _warn_on_stderr(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line on stderr (never stdout, so ``--json`` output stays one object)."""
    print(f"pilc: warning: {category.__name__}: {message}", file=sys.stderr)


def _fail(message):
    print(f"pilc: error: {message}", file=sys.stderr)
    return 2


def _common(parser, trials_help, json_help="print one JSON object and nothing else"):
    parser.add_argument("--trials", type=_positive_int, default=None, help=trials_help)
    parser.add_argument("--out", type=Path, default=None, help="folder for figures and results (created)")
    parser.add_argument("--json", action="store_true", help=json_help)


def _positive(text):
    value = _finite(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _limit_options(parser):
    """Input constraints (docs/constraints.md): every law saturated, clipped and constrained."""
    parser.add_argument("--input-limit", type=_positive, default=None, metavar="U",
                        help="instead, bound the input to [-U, U]: every law saturated, clipped and constrained")
    parser.add_argument("--rate-limit", type=_positive, default=None, metavar="DU",
                        help="bound the input change per sample to DU (with or without --input-limit)")


def _disturbance_option(parser, prefix=""):
    from pilc.studies.chemical.figure1 import DEFAULT_READING, READINGS

    parser.add_argument("--disturbance", choices=list(READINGS), default=None,
                        help=f"{prefix}reading of Figure 1's disturbance and reference (docs/reproduction.md; "
                             f"default {DEFAULT_READING}: fitted to the paper's E values)")


def _parser():
    parser = _Parser(prog="pilc", description="Predictive iterative learning control")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    reproduce = commands.add_parser("reproduce", help="reproduce a case study of the paper")
    cases = reproduce.add_subparsers(dest="case", required=True, parser_class=_Parser)

    chemical = cases.add_parser("chemical", help="Sec. 5: the chemical-process simulation")
    _common(chemical, "number of trials (default 6; 10 with --input-limit or --rate-limit)")
    chemical.add_argument("--seed", type=_seed, default=0, help="disturbance noise seed (default 0)")
    chemical.add_argument("--previous-trial", choices=["stored", "projected"], default="stored",
                          help="reading of the previous-trial term eta_k (NOTES item 11; default stored)")
    _limit_options(chemical)
    _disturbance_option(chemical)

    robot = cases.add_parser("robot", help="Sec. 6: the two-joint robot, simulated")
    _common(robot, "number of trials (default 5; 10 with --input-limit or --rate-limit)")
    robot.add_argument("--seed", type=_seed, default=0, help="measurement noise seed (default 0)")
    robot.add_argument("--gain-error", type=_finite, nargs=2, default=None, metavar=("G1", "G2"),
                       help="relative gain error per joint (default 0.05 -0.05)")
    robot.add_argument("--delay", type=_seed, default=None, help="extra input delay in samples (default 0)")
    robot.add_argument("--noise-std", type=_non_negative, default=None,
                       help="joint-angle noise std in rad (default 1e-3)")
    robot.add_argument("--quantisation", type=_non_negative, default=None,
                       help="encoder resolution in rad (default 0)")
    robot.add_argument("--tables", action="store_true",
                       help="also print E against the number of harmonics l and the pole radius against N, Np")
    robot.add_argument("--mismatch-grid", action="store_true",
                       help="instead, run every law over gain error 0/5/30%%, delay 0/1/2, noise off/on (a sweep)")
    _sweep_options(robot, "with --mismatch-grid: ")
    _limit_options(robot)

    comparison = commands.add_parser("compare", help="run every ILC law on one case study")
    comparison.add_argument("case", choices=["chemical", "robot"], help="which study")
    _common(comparison, "number of trials (default 10)")
    comparison.add_argument("--seeds", nargs="+", type=_seed_range, default=[[0]], help="seeds (e.g. 0 1 2, or 0-9; default 0)")
    _disturbance_option(comparison, "chemical only: ")

    run = commands.add_parser("run", help="run experiment files (TOML)")
    run.add_argument("files", type=Path, nargs="+", metavar="file",
                     help="experiment files (several: each file's results in --out/NAME, one JSON object)")
    _common(run, "number of trials (default: the file's)")
    run.add_argument("--seeds", nargs="+", type=_seed_range, default=None, help="seeds (e.g. 0 1 2, or 0-9; default: the file's)")
    run.add_argument("--format", choices=["npz", "nc"], default=None, help="result files (default: the file's, npz)")

    sweep = commands.add_parser("sweep", help="run an experiment file over a grid of axes and seeds, into a store")
    sweep.add_argument("file", type=Path, help="the experiment file")
    sweep.add_argument("--axis", action="append", default=[], metavar="NAME=V1,V2,...",
                       help="an axis: law, gain_error, delay, quantisation, input_limits, noise_std or LABEL.PARAMETER; "
                            "values V1,V2,..., START:STOP:COUNT[:log] or a JSON list (repeat for more axes)")
    sweep.add_argument("--seeds", nargs="+", type=_seed_range, default=None,
                       help="seeds (e.g. 0-99; default: the file's)")
    sweep.add_argument("--trials", type=_positive_int, default=None, help="trials per run (default: the file's)")
    _sweep_options(sweep, "", store_required=True)
    sweep.add_argument("--json", action="store_true", help="print one JSON object at the end and nothing else")

    plot = commands.add_parser("plot-sweep", help="heat maps and convergence bands of a sweep store (PNG, SVG)")
    plot.add_argument("store", type=Path, help="the sweep's .nc store")
    plot.add_argument("--trial", type=_positive_int, default=None, help="trial of the heat maps (default: the last)")
    plot.add_argument("--x", default=None, help="axis along x (default: the first with several values)")
    plot.add_argument("--y", default=None, help="axis along y (default: the next)")
    plot.add_argument("--at", action="append", default=[], metavar="NAME=VALUE",
                      help="value of an axis not drawn (default: its first)")
    plot.add_argument("--out", type=Path, default=None, help="folder for the figures (default: the store's)")
    plot.add_argument("--json", action="store_true", help="print one JSON object and nothing else")

    from pilc.cli.machine import add_commands

    add_commands(commands)
    return parser


def _sweep_options(parser, prefix, store_required=False):
    parser.add_argument("--store", type=Path, required=store_required, default=None,
                        help=prefix + "netCDF store of every run (OUT.nc), written as it goes")
    parser.add_argument("--resume", action="store_true", help=prefix + "continue the store: run only missing cells")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS|local",
                        help=prefix + "run on a Dask cluster (an address, or 'local' for a LocalCluster here)")
    parser.add_argument("--workers", type=_positive_int, default=None,
                        help=prefix + "worker processes (default: all cores)")
    parser.add_argument("--batch", type=_positive_int, default=None,
                        help=prefix + "runs between submission and the store: what a kill can lose")


def _prepare_folder(folder):
    """Create ``folder`` and check it is writable, before any work."""
    if folder is None:
        return None
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(f"--out {folder} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=folder):
        pass
    return folder


def _figure_backend():
    import matplotlib

    matplotlib.use("Agg")


def _compare(args):
    from pilc.harness.experiment import run_experiment
    from pilc.studies import chemical, robot

    if args.case != "chemical" and args.disturbance is not None:
        raise PilcError(f"--disturbance applies to the chemical study only, got --disturbance "
                        f"{args.disturbance} with case {args.case!r} (allowed: omit it)")
    seeds = _seeds(args.seeds)
    folder = _prepare_folder(args.out)
    trials = args.trials or 10
    if args.case == "chemical":
        experiment = chemical.experiment("compare", n_trials=trials, seeds=seeds,
                                         disturbance=args.disturbance or chemical.DEFAULT_READING)
    else:
        experiment = robot.experiment(n_trials=trials, seeds=seeds)
    result = run_experiment(experiment)
    if args.json:
        print(result.to_json())
    else:
        print(result.table())
    if folder is not None:
        _figure_backend()
        from pilc.viz.plots import plot_experiment
        from pilc.viz.style import save_figure

        if args.case == "chemical":
            from pilc.studies.chemical import figures as case
        else:
            from pilc.studies.robot import figures as case
        reading = f", reading '{experiment.settings['disturbance']}'" if args.case == "chemical" else ""
        axes = plot_experiment(result, units=case.UNITS,
                               title=f"{case.CASE}: E_k per law (seeds {seeds}{reading})")
        path = save_figure(axes.figure, folder / f"compare_{result.name}.png")[0]
        if not args.json:
            print(f"\nwrote {path} (and .svg)")


def _run(args):
    """``pilc run FILE [FILE ...]``: every file is read and every folder checked before the first run."""
    from pilc.harness.experiment import run_experiment
    from pilc.harness.files import read_experiment

    seeds = None if args.seeds is None else _seeds(args.seeds)
    several = len(args.files) > 1
    jobs = []
    for path in args.files:
        experiment, output = read_experiment(path, trials=args.trials, seeds=seeds)
        suffix = "." + (args.format or output.get("format", "npz"))
        if suffix not in (".npz", ".nc"):
            raise PilcError(f"{path} [output] format must be 'npz' or 'nc', got {suffix[1:]!r}")
        folder = output.get("folder") if args.out is None else (Path(args.out) / experiment.name if several else args.out)
        jobs.append((experiment, _prepare_folder(folder), suffix))
    names = [experiment.name for experiment, _, _ in jobs]
    if several and args.out is not None and len(set(names)) < len(names):
        raise PilcError(f"--out with several files needs distinct experiment names, got {names}")
    payloads = []
    for experiment, folder, suffix in jobs:
        result = run_experiment(experiment)
        if folder is not None:
            result.save(folder, suffix=suffix)
            _figure_backend()
            from pilc.viz.style import save_figure

            save_figure(result.plot().figure, folder / f"{result.name}.png")
        if args.json:
            payloads.append(result.to_dict())
            continue
        print(("\n" if payloads else "") + result.table())
        payloads.append(None)
        if folder is not None:
            print(f"\nwrote the runs, summary.json and {result.name}.png (and .svg) to {folder}")
    if args.json:
        print(json.dumps({"experiments": payloads} if several else payloads[0]))


def _reproduce_robot(args):
    from pilc.studies import robot

    if args.input_limit is not None or args.rate_limit is not None:
        return _reproduce_constrained(args)
    mismatch = {
        "gain_error": robot.GAIN_ERROR if args.gain_error is None else tuple(args.gain_error),
        "delay": robot.DELAY if args.delay is None else args.delay,
        "noise_std": robot.NOISE_STD if args.noise_std is None else args.noise_std,
        "quantisation": robot.QUANTISATION if args.quantisation is None else args.quantisation,
    }
    sweep_options = [f"--{name}" for name in ("store", "resume", "scheduler", "workers", "batch") if getattr(args, name)]
    if args.mismatch_grid:
        given = [name for name in ("gain_error", "delay", "noise_std", "quantisation") if getattr(args, name) is not None]
        if given or args.tables or args.out is not None:
            raise PilcError("--mismatch-grid runs its own grid; it takes only --trials, --seed, --store, --resume, "
                            "--scheduler, --workers, --batch and --json")
        from pilc.cli.sweeps import run_mismatch_grid

        return run_mismatch_grid(args, _print_mismatch_grid)
    if sweep_options:
        raise PilcError(f"{', '.join(sweep_options)} apply to --mismatch-grid only")
    if args.tables and args.json:
        raise PilcError("--tables prints text tables; it does not combine with --json")
    folder = _prepare_folder(args.out)
    study = robot.build(**mismatch)
    runs, sweep = robot.run(n_trials=args.trials or 5, seed=args.seed, study=study)
    if args.json:
        payload = {
            "case": "robot",
            "runs": [
                {
                    "label": run.label,
                    "E": None if run.E is None else [float(e) for e in run.E],
                    "pole_radius": run.pole_radius,
                    **({"diverged": run.diverged} if run.diverged else {}),
                }
                for run in runs
            ],
            "phase_lead_sweep": sweep,
        }
        print(json.dumps(payload))
    else:
        _print_robot(runs, sweep, study, mismatch, args.seed)
    if args.tables:
        _print_robot_tables(robot, study, args.trials or 5, args.seed)
    if folder is not None:
        from pilc.studies.robot.figures import write_figures

        paths = write_figures(runs, sweep, folder)
        if not args.json:
            print(f"\nwrote {len(paths)} figures to {folder}")


def _print_robot(runs, sweep, study, mismatch, seed):
    from pilc.studies.reports import robot_report

    print(robot_report(runs, sweep, study, mismatch, seed))


def _print_robot_tables(robot, study, n_trials, seed):
    from pilc.studies.reports import robot_tables_report

    print(robot_tables_report(robot.harmonics_table(study, n_trials=n_trials, seed=seed),
                              robot.pole_radius_table(study)))


def _print_mismatch_grid(rows):
    from pilc.studies.reports import mismatch_grid_report

    print(mismatch_grid_report(rows))


def _reproduce_chemical(args):
    from pilc.studies import chemical

    if args.input_limit is not None or args.rate_limit is not None:
        return _reproduce_constrained(args)
    folder = _prepare_folder(args.out)
    reading = chemical.READINGS[args.disturbance or chemical.DEFAULT_READING]
    results = chemical.run(n_trials=args.trials or 6, seed=args.seed, disturbance=reading,
                           previous_trial=args.previous_trial)
    integrators = dict(chemical.DESIGNS)
    if args.json:
        runs = [
            {"label": label, "integrators": integrators[label], "E": [float(e) for e in result.E]}
            for label, result in results.items()
        ]
        print(json.dumps({"case": "chemical", "disturbance": reading.name, "fitted": list(reading.fitted),
                          "runs": runs}))
    else:
        from pilc.studies.reports import chemical_report

        print(chemical_report(results, reading, args.seed, integrators))
    if folder is not None:
        from pilc.studies.chemical.figures import write_figures

        paths = write_figures(results, chemical.build(args.seed, reading), folder)
        if not args.json:
            print(f"\nwrote {len(paths)} figures to {folder}")


def _reproduce_constrained(args):
    """``pilc reproduce robot|chemical --input-limit U [--rate-limit DU]``: one table (docs/constraints.md)."""
    from pilc.constrained.bounds import InputConstraints
    from pilc.studies import chemical, constrained, robot

    others = [flag for flag, given in (("--out", args.out is not None),
                                       ("--tables", getattr(args, "tables", False)),
                                       ("--mismatch-grid", getattr(args, "mismatch_grid", False)),
                                       ("--store", getattr(args, "store", None) is not None),
                                       ("--resume", getattr(args, "resume", False)),
                                       ("--scheduler", getattr(args, "scheduler", None) is not None),
                                       ("--workers", getattr(args, "workers", None) is not None),
                                       ("--batch", getattr(args, "batch", None) is not None),
                                       ("--previous-trial", getattr(args, "previous_trial", "stored") != "stored"))
              if given]
    if others:
        raise PilcError(f"--input-limit / --rate-limit print one table; they do not take {', '.join(others)}")
    limit = args.input_limit
    c = InputConstraints(None if limit is None else -limit, limit, args.rate_limit)
    if args.case == "robot":
        mismatch = {name: getattr(args, name) for name in ("delay", "noise_std", "quantisation")
                    if getattr(args, name) is not None}
        if args.gain_error is not None:
            mismatch["gain_error"] = tuple(args.gain_error)
        study = robot.build(**mismatch)
        case, floor = constrained.robot_case(study, c), study.noise_floor
        header = (f"Robot study (Sec. 6), {c}: gain error {study.plant.gain_error.tolist()}, delay "
                  f"{study.plant.delay}, noise std {study.noise_std:g}, seed {args.seed}")
    else:
        if args.disturbance not in (None, "input"):
            raise PilcError(f"--input-limit / --rate-limit on chemical use the input-side reading of Figure 1 "
                            f"(the disturbance enters after the actuator); got --disturbance {args.disturbance} "
                            f"(allowed: input, or omit it)")
        study = chemical.build(args.seed, "input")
        case, floor = constrained.chemical_case(study, c), 0.0
        header = f"Chemical study (Sec. 5), {c}: disturbance seed {args.seed}, added after the actuator"
    runs, limit_result = constrained.run(case, n_trials=args.trials or 10, seed=args.seed)
    if args.json:
        print(json.dumps({"case": args.case, "constraints": c.describe(), "physical_limit": limit_result.E,
                          "noise_floor": floor, "physical_limit_active": limit_result.active_fraction,
                          "runs": [r.as_json() for r in runs]}))
    else:
        print(constrained.table(runs, limit_result, floor, header))


def main(argv=None):
    """Entry point of the ``pilc`` console script; returns the exit status.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).
    """
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exit_:
        return exit_.code if isinstance(exit_.code, int) else 2
    commands = {
        ("reproduce", "chemical"): _reproduce_chemical,
        ("reproduce", "robot"): _reproduce_robot,
    }
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = _warn_on_stderr
            if args.command == "reproduce":
                status = commands[(args.command, args.case)](args)
            elif args.command == "compare":
                status = _compare(args)
            elif args.command == "sweep":
                from pilc.cli.sweeps import run_sweep

                status = run_sweep(args, None if args.seeds is None else _seeds(args.seeds))
            elif args.command == "plot-sweep":
                from pilc.cli.sweeps import run_plot_sweep

                _figure_backend()
                status = run_plot_sweep(args)
            elif hasattr(args, "handler"):
                args.handler(args)
                status = 0
            else:
                status = _run(args)
    except (PilcError, OSError) as exc:
        return _fail(str(exc))
    return status or 0


if __name__ == "__main__":
    sys.exit(main())
