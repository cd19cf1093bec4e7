"""``pilc reproduce chemical`` and ``pilc reproduce robot``: the paper's case studies (docs/reproduction.md).

* ``pilc reproduce chemical [--trials 6] [--seed 0] [--out DIR] [--json] [--previous-trial R]
  [--disturbance output-fitted|output|input]``
* ``pilc reproduce robot [--trials 5] [--seed 0] [--out DIR] [--json] [--tables]
  [--gain-error G1 G2] [--delay D] [--noise-std S] [--quantisation Q] [--mismatch-grid]``
* either with ``--input-limit U [--rate-limit DU]``: one table of the constrained laws (docs/constraints.md).
"""

import json

from pilc.cli._args import (
    Parser, common, disturbance_option, finite, non_negative, positive, prepare_folder, seed, sweep_options,
)
from pilc.errors import PilcError

__all__ = ["add_commands"]


def _limit_options(parser):
    """Input constraints (docs/constraints.md): every law saturated, clipped and constrained."""
    parser.add_argument("--input-limit", type=positive, default=None, metavar="U",
                        help="instead, bound the input to [-U, U]: every law saturated, clipped and constrained")
    parser.add_argument("--rate-limit", type=positive, default=None, metavar="DU",
                        help="bound the input change per sample to DU (with or without --input-limit)")


def add_commands(commands):
    """Add ``reproduce chemical|robot`` to the ``pilc`` sub-command parsers ``commands``."""
    reproduce = commands.add_parser("reproduce", help="reproduce a case study of the paper")
    cases = reproduce.add_subparsers(dest="case", required=True, parser_class=Parser)

    chemical = cases.add_parser("chemical", help="Sec. 5: the chemical-process simulation")
    common(chemical, "number of trials (default 6; 10 with --input-limit or --rate-limit)")
    chemical.add_argument("--seed", type=seed, default=0, help="disturbance noise seed (default 0)")
    chemical.add_argument("--previous-trial", choices=["stored", "projected"], default="stored",
                          help="reading of the previous-trial term eta_k (docs/notes.md, note 11; default stored)")
    _limit_options(chemical)
    disturbance_option(chemical)
    chemical.set_defaults(handler=_reproduce_chemical)

    robot = cases.add_parser("robot", help="Sec. 6: the two-joint robot, simulated")
    common(robot, "number of trials (default 5; 10 with --input-limit or --rate-limit)")
    robot.add_argument("--seed", type=seed, default=0, help="measurement noise seed (default 0)")
    robot.add_argument("--gain-error", type=finite, nargs=2, default=None, metavar=("G1", "G2"),
                       help="relative gain error per joint (default 0.05 -0.05)")
    robot.add_argument("--delay", type=seed, default=None, help="extra input delay in samples (default 0)")
    robot.add_argument("--noise-std", type=non_negative, default=None,
                       help="joint-angle noise std in rad (default 1e-3)")
    robot.add_argument("--quantisation", type=non_negative, default=None,
                       help="encoder resolution in rad (default 0)")
    robot.add_argument("--tables", action="store_true",
                       help="also print E against the number of harmonics l and the pole radius against N, Np")
    robot.add_argument("--mismatch-grid", action="store_true",
                       help="instead, run every law over gain error 0/5/30%%, delay 0/1/2, noise off/on (a sweep)")
    sweep_options(robot, "with --mismatch-grid: ")
    _limit_options(robot)
    robot.set_defaults(handler=_reproduce_robot)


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
    folder = prepare_folder(args.out)
    study = robot.build(**mismatch)
    runs, sweep = robot.run(n_trials=args.trials or 5, seed=args.seed, study=study)
    if args.json:
        from pilc.studies.reports import robot_flag
        from pilc.viz.tables import DIVERGED_RULE, GROWS_RULE

        payload = {
            "case": "robot",
            "noise_floor": study.noise_floor,
            "flag_rule": {"GROWS": GROWS_RULE, "DIVERGED": DIVERGED_RULE},
            "runs": [
                {
                    "label": run.label,
                    "E": None if run.E is None else [float(e) for e in run.E],
                    "pole_radius": run.pole_radius,
                    "flag": robot_flag(run.E, study),
                    **({"diverged": run.diverged} if run.diverged else {}),
                }
                for run in runs
            ],
            "phase_lead_sweep": [{**row, "flag": robot_flag(row["E"], study)} for row in sweep],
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
    folder = prepare_folder(args.out)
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
    from pilc.lti.limits import InputConstraints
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
