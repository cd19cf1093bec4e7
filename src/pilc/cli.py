"""Command line.

* ``pilc reproduce chemical [--trials 6] [--seed 0] [--out DIR] [--json]``
* ``pilc reproduce robot [--trials 5] [--seed 0] [--out DIR] [--json]
  [--gain-error G1 G2] [--delay D] [--noise-std S] [--quantisation Q]``
* ``pilc compare chemical [--trials 10] [--seeds 0 ...] [--out DIR] [--json]``
"""

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main"]


def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def _parser():
    parser = argparse.ArgumentParser(prog="pilc", description="Predictive iterative learning control")
    commands = parser.add_subparsers(dest="command", required=True)
    reproduce = commands.add_parser("reproduce", help="reproduce a case study of the paper")
    reproduce.add_argument("case", choices=["chemical", "robot"], help="which study (Sec. 5 chemical, Sec. 6 robot)")
    reproduce.add_argument("--trials", type=_positive_int, default=None, help="number of trials (chemical 6, robot 5)")
    reproduce.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    reproduce.add_argument("--out", type=Path, default=None, help="directory for the PNG figures")
    reproduce.add_argument("--json", action="store_true", help="print one JSON object and nothing else")
    reproduce.add_argument(
        "--previous-trial",
        choices=["stored", "projected"],
        default="stored",
        help="reading of the previous-trial term eta_k (NOTES item 11; default stored)",
    )
    robot_group = reproduce.add_argument_group("robot plant (defaults in pilc.studies.robot)")
    robot_group.add_argument("--gain-error", type=float, nargs=2, default=None, metavar=("G1", "G2"),
                             help="relative gain error per joint (default 0.05 -0.05)")
    robot_group.add_argument("--delay", type=int, default=None, help="extra input delay in samples (default 0)")
    robot_group.add_argument("--noise-std", type=float, default=None, help="joint-angle noise std in rad (default 1e-3)")
    robot_group.add_argument("--quantisation", type=float, default=None, help="encoder resolution in rad (default 0)")
    robot_group.add_argument("--tables", action="store_true",
                             help="also print E against the number of harmonics l and the pole radius against N, Np")
    robot_group.add_argument("--mismatch-grid", action="store_true",
                             help="instead, print E_1 and E_last of every run over gain error 0/5/30%%, delay 0/1/2, noise off/on")
    comparison = commands.add_parser("compare", help="run every ILC law on one case study")
    comparison.add_argument("case", choices=["chemical"], help="which study")
    comparison.add_argument("--trials", type=_positive_int, default=10, help="number of trials (default 10)")
    comparison.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds to average over (default 0)")
    comparison.add_argument("--out", type=Path, default=None, help="directory for the E_k figure")
    comparison.add_argument("--json", action="store_true", help="print one JSON object and nothing else")
    return parser


def _compare(args):
    from .compare import compare
    from .studies import chemical

    result = compare(chemical.case, chemical.comparison_laws, args.trials, seeds=args.seeds)
    if args.json:
        print(result.to_json())
    else:
        print(f"Comparison on the {result.case} study, seeds {list(result.seeds)}: E_k per trial")
        print(result.table())
    if args.out is not None:
        import matplotlib

        matplotlib.use("Agg")
        args.out.mkdir(parents=True, exist_ok=True)
        axes = result.plot()
        path = args.out / f"compare_{result.case}.png"
        axes.figure.tight_layout()
        axes.figure.savefig(path, dpi=100)
        if not args.json:
            print(f"\nwrote {path}")


def _reproduce_robot(args):
    from .studies import robot

    mismatch = {
        "gain_error": robot.GAIN_ERROR if args.gain_error is None else tuple(args.gain_error),
        "delay": robot.DELAY if args.delay is None else args.delay,
        "noise_std": robot.NOISE_STD if args.noise_std is None else args.noise_std,
        "quantisation": robot.QUANTISATION if args.quantisation is None else args.quantisation,
    }
    if args.mismatch_grid:
        _print_mismatch_grid(robot.mismatch_grid(n_trials=args.trials or 5, seed=args.seed))
        return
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
    if args.tables and not args.json:
        _print_robot_tables(robot, study, args.trials or 5, args.seed)
    if args.out is not None:
        from .studies.robot.figures import write_figures

        paths = write_figures(runs, sweep, args.out)
        if not args.json:
            print(f"\nwrote {len(paths)} figures to {args.out}")


def _print_robot(runs, sweep, study, mismatch, seed):
    print(
        "Robot study (Sec. 6), simulated: gain error {gain_error}, delay {delay}, noise std {noise_std}, "
        "quantisation {quantisation}, seed {seed}".format(seed=seed, **mismatch)
    )
    print(f"E_k = sum_p ||r(p) - y_k(p)||^2 on the measured output; noise floor {study.noise_floor:.3g}")
    n_trials = max(len(run.E) for run in runs if run.E is not None) if any(run.E is not None for run in runs) else 0
    print(f"{'run':<20}{'radius':>8}" + "".join(f"{f'E_{k + 1}':>11}" for k in range(n_trials)))
    for run in runs:
        radius = "-" if run.pole_radius is None else f"{run.pole_radius:.3f}"
        values = "   diverged: " + run.diverged if run.E is None else "".join(f"{e:>11.4g}" for e in run.E)
        print(f"{run.label:<20}{radius:>8}" + values)
    print("\nphase-lead sweep (lead 3, u_1 = r):")
    for row in sweep:
        E = "diverged" if row["E"] is None else " ".join(f"{e:.4g}" for e in row["E"])
        radius = "" if row["spectral_radius"] is None else f"  (trial-operator spectral radius {row['spectral_radius']:.4f})"
        print(f"  gain {row['gain']:<5g} {E}{radius}")
    finished = [row for row in sweep if row["E"] is not None]
    if finished:
        best = min(finished, key=lambda row: min(row["E"]))
        print(f"lowest E {min(best['E']):.4g} at gain {best['gain']:g} (paper, on the robot: 1.72)")
    growing = [row["gain"] for row in sweep if row["E"] is None or (len(row["E"]) > 1 and row["E"][-1] > row["E"][-2])]
    if growing:
        print(f"E grows on the last trial from gain {min(growing):g} on")


def _print_robot_tables(robot, study, n_trials, seed):
    print("\nE against the harmonics l embedded in D(z) (Table 1 design):")
    print(f"{'l':>3}{'energy':>9}{'radius':>9}{'E_1':>11}{'E_last':>11}")
    for row in robot.harmonics_table(study, n_trials=n_trials, seed=seed):
        if "error" in row:
            print(f"{row['harmonics']:>3}{row['energy_fraction']:>9.4f}   no design: {row['error']}")
        else:
            print(
                f"{row['harmonics']:>3}{row['energy_fraction']:>9.4f}{row['pole_radius']:>9.3f}"
                f"{row['E_first']:>11.4g}{row['E_last']:>11.4g}"
            )
    print("\nachieved closed-loop pole radius against N and Np (lambda = 0.7):")
    table = robot.pole_radius_table(study)
    for (N, Np), radius in table.items():
        print(f"  N = {N:>2}, Np = {Np:>3}: {radius:.4f}")


def _print_mismatch_grid(rows):
    labels = list(rows[0]["runs"])
    print("E_1 / E_last per run over the mismatch grid ('div' = diverged)")
    print(f"{'gain':>5}{'delay':>6}{'noise':>7} " + " ".join(f"{label:>21}" for label in labels))
    for row in rows:
        cells = []
        for label in labels:
            value = row["runs"][label]
            cells.append(f"{'div':>21}" if value is None else f"{value[0]:>10.3g}/{value[1]:<10.3g}")
        print(f"{row['gain_error']:>5g}{row['delay']:>6d}{row['noise_std']:>7g} " + " ".join(cells))


def _reproduce_chemical(args):
    from .studies import chemical

    results = chemical.run(n_trials=args.trials or 6, seed=args.seed, previous_trial=args.previous_trial)
    integrators = dict(chemical.DESIGNS)
    if args.json:
        runs = [
            {"label": label, "integrators": integrators[label], "E": [float(e) for e in result.E]}
            for label, result in results.items()
        ]
        print(json.dumps({"case": "chemical", "runs": runs}))
    else:
        _print_table(results, integrators, args.seed)
    if args.out is not None:
        from .studies.chemical.figures import write_figures

        paths = write_figures(results, chemical.build(args.seed), args.out)
        if not args.json:
            print(f"\nwrote {len(paths)} figures to {args.out}")


def _print_table(results, integrators, seed):
    labels = list(results)
    print(f"Chemical-process study (Sec. 5), disturbance seed {seed}: E_k = sum_p (r(p) - y_k(p))^2")
    header = f"{'trial':>5} " + " ".join(f"{f'{label} (D=(1-z^-1)^{integrators[label]})':>34}" for label in labels)
    print(header)
    n_trials = next(iter(results.values())).n_trials
    for k in range(n_trials):
        print(f"{k + 1:>5} " + " ".join(f"{results[label].E[k]:>34.6g}" for label in labels))
    if {"double_integrator", "single_integrator"} <= set(labels):
        ratio = results["single_integrator"].E[-1] / results["double_integrator"].E[-1]
        print(f"\nlast-trial ratio single/double integrator: {ratio:.3g} (paper: 7.5)")


def main(argv=None):
    """Entry point of the ``pilc`` console script."""
    args = _parser().parse_args(argv)
    if args.command == "reproduce" and args.case == "chemical":
        _reproduce_chemical(args)
    elif args.command == "reproduce" and args.case == "robot":
        _reproduce_robot(args)
    elif args.command == "compare":
        _compare(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
