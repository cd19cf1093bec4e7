"""``pilc compare`` (every law on one case study) and ``pilc run`` (experiment files, TOML).

* ``pilc compare chemical|robot [--trials K] [--seeds S ...] [--out DIR] [--json] [--disturbance NAME]``
* ``pilc run EXPERIMENT.toml [--trials K] [--seeds S ...] [--out DIR] [--format npz|nc] [--json]``
"""

import json
from pathlib import Path

from pilc.cli._args import check_files, common, disturbance_option, figure_backend, prepare_folder, seed_range, seeds
from pilc.errors import PilcError

__all__ = ["add_commands"]


def add_commands(commands):
    """Add ``compare`` and ``run`` to the ``pilc`` sub-command parsers ``commands``."""
    comparison = commands.add_parser("compare", help="run every ILC law on one case study")
    comparison.add_argument("case", choices=["chemical", "robot"], help="which study")
    common(comparison, "number of trials (default 10)")
    comparison.add_argument("--seeds", nargs="+", type=seed_range, default=[[0]], help="seeds (e.g. 0 1 2, or 0-9; default 0)")
    disturbance_option(comparison, "chemical only: ")
    comparison.set_defaults(handler=_compare)

    run = commands.add_parser("run", help="run experiment files (TOML)")
    run.add_argument("files", type=Path, nargs="+", metavar="file",
                     help="experiment files (several: each file's results in --out/NAME, one JSON object)")
    common(run, "number of trials (default: the file's)")
    run.add_argument("--seeds", nargs="+", type=seed_range, default=None, help="seeds (e.g. 0 1 2, or 0-9; default: the file's)")
    run.add_argument("--format", choices=["npz", "nc"], default=None, help="result files (default: the file's, npz)")
    run.set_defaults(handler=_run)


def _compare(args):
    from pilc.harness.experiment import run_experiment
    from pilc.studies import chemical, robot

    if args.case != "chemical" and args.disturbance is not None:
        raise PilcError(f"--disturbance applies to the chemical study only, got --disturbance "
                        f"{args.disturbance} with case {args.case!r} (allowed: omit it)")
    seed_list = seeds(args.seeds)
    folder = prepare_folder(args.out)
    trials = args.trials or 10
    if args.case == "chemical":
        experiment = chemical.experiment("compare", n_trials=trials, seeds=seed_list,
                                         disturbance=args.disturbance or chemical.DEFAULT_READING)
    else:
        experiment = robot.experiment(n_trials=trials, seeds=seed_list)
    result = run_experiment(experiment)
    if args.json:
        print(result.to_json())
    else:
        print(result.table())
    if folder is not None:
        figure_backend()
        from pilc.viz.plots import plot_experiment
        from pilc.viz.style import save_figure

        if args.case == "chemical":
            from pilc.studies.chemical import figures as case
        else:
            from pilc.studies.robot import figures as case
        reading = f", reading '{experiment.settings['disturbance']}'" if args.case == "chemical" else ""
        axes = plot_experiment(result, units=case.UNITS,
                               title=f"{case.CASE}: E_k per law (seeds {seed_list}{reading})")
        path = save_figure(axes.figure, folder / f"compare_{result.name}.png")[0]
        if not args.json:
            print(f"\nwrote {path} (and .svg)")


def _run(args):
    """``pilc run FILE [FILE ...]``: every file is read and every folder checked before the first run."""
    check_files(args.files)
    from pilc.harness.experiment import run_experiment
    from pilc.harness.files import read_experiment

    seed_list = seeds(args.seeds)
    several = len(args.files) > 1
    jobs = []
    for path in args.files:
        experiment, output = read_experiment(path, trials=args.trials, seeds=seed_list)
        suffix = "." + (args.format or output.get("format", "npz"))
        if suffix not in (".npz", ".nc"):
            raise PilcError(f"{path} [output] format must be 'npz' or 'nc', got {suffix[1:]!r}")
        folder = output.get("folder") if args.out is None else (Path(args.out) / experiment.name if several else args.out)
        jobs.append((experiment, prepare_folder(folder), suffix))
    names = [experiment.name for experiment, _, _ in jobs]
    if several and args.out is not None and len(set(names)) < len(names):
        raise PilcError(f"--out with several files needs distinct experiment names, got {names}")
    payloads = []
    for experiment, folder, suffix in jobs:
        result = run_experiment(experiment)
        if folder is not None:
            result.save(folder, suffix=suffix)
            figure_backend()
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
