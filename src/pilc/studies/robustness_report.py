"""The numbers of docs/robustness.md: ``python -m pilc.studies.robustness_report WHAT [--json]``.

* ``margins`` - :func:`pilc.robust.analyse` of the paper's Table 1 design,
  of the serial law on Table 1's feedback and of the robust law, over the
  robot's uncertainty set;
* ``grid [--seeds N]`` - the robust law (the design on the true reduced
  model, the one on the identified model, and :func:`pilc.tune`'s record
  ``robust_tuned``) on every cell of the robot's mismatch grid: E_1, E_2,
  E_5, E_10, and E_10 / floor over N noise seeds;
* ``scenario robot|chemical [--seeds ...]`` - the non-repeating-disturbance
  scenario: E_10 per seed of the paper's law, the two laws beyond the paper
  and the robust law;
* ``identification`` - the robot's identification trial: held-out error per
  order with the TC-regularised and the plain least-squares Markov
  estimate, and the error bound from held-out data beside the model's true
  relative error (against the 44-state plant, which the design never sees).

(``pilc reproduce robot --mismatch-grid`` runs every law of the study over
the grid, the robust one included.) Standard output with ``--json`` is one
JSON object; progress goes to standard error.
"""

import argparse
import json
import sys
import warnings

import numpy as np

from pilc.errors import PoleRadiusWarning
from pilc.harness.experiment import run_experiment
from pilc.engine.runs import run_laws
from pilc.robust.analysis import analyse

GAINS, DELAYS, NOISES = (0.0, 0.05, 0.3), (0, 1, 2), (0.0, 1e-3)


def _quiet(make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PoleRadiusWarning)
        return make()


def margins():
    """Reports of Table 1's design, the serial law on it, and the robust law over the robot's set."""
    from pilc.studies import robot
    from pilc.studies.robot import robust

    study = robot.build(gain_error=(0.0, 0.0), delay=0)
    unc = robust.uncertainty(study)
    table1 = _quiet(lambda: robot.design(study))
    serial = robot.beyond_laws(study)["predictive_serial"]
    law = robust.robust_law(study)
    identified_model, identified_design = robust.stored_identified()
    identified_law = identified_design.law(identified_model, study.reference)
    return {
        "table1": analyse(table1, unc),
        "serial": analyse(serial, unc, n_samples=study.reference.shape[0]),
        "robust": analyse(law),
        "robust_identified (its own set)": analyse(identified_law),
    }


def grid(seeds=1, n_trials=10):
    """Rows of the robust law's grid for the true-model, the identified-model and the tuner's designs."""
    from pilc.studies import robot
    from pilc.studies.robot import robust

    base = robot.build()
    floor_per_std = base.reference.size
    laws = {"robust": robust.robust_law(base), "robust_identified": robust.robust_law(base, identified=True),
            "robust_tuned": robust.robust_law(base, tuned=True)}
    rows = []
    for gain in GAINS:
        for delay in DELAYS:
            for noise in NOISES:
                study = robot.build(gain_error=(gain, -gain), delay=delay, noise_std=noise)
                row = {"gain_error": gain, "delay": delay, "noise": noise > 0, "runs": []}
                by_label, _ = run_laws(study.plant, laws, study.reference, n_trials,
                                       list(range(seeds if noise else 1)), noise_std=noise)
                for label, runs in by_label.items():
                    E = runs[0].E
                    run = {"label": label, "E": None if runs[0].diverged else [float(e) for e in E],
                           "diverged": runs[0].diverged}
                    if noise:
                        ratios = [r.E[-1] / (floor_per_std * noise**2) for r in runs]
                        run.update(floor_ratio_mean=float(np.mean(ratios)), floor_ratio_max=float(np.max(ratios)))
                    row["runs"].append(run)
                rows.append(row)
                print(f"  grid: gain {gain}, delay {delay}, noise {noise}", file=sys.stderr, flush=True)
    return rows


def scenario(case, seeds=(0, 1, 2), n_trials=10):
    """E_10 per seed and law in the non-repeating scenario of ``case`` ("robot" or "chemical")."""
    if case == "robot":
        from pilc.studies import robot
        from pilc.studies.robot import robust

        base = robot.build()
        laws = {
            "paper": lambda ex: _quiet(lambda: robot.design(base)),
            "B_warm_start": lambda ex: robot.beyond_laws(base)["predictive_warm_start"],
            "A_serial": lambda ex: robot.beyond_laws(base)["predictive_serial"],
            "robust": lambda ex: robust.robust_law(base),
        }
        experiments = {f"gain ({g[0]:+g}, {g[1]:+g}), delay {d}": robust.scenario_experiment(
            robot.build(gain_error=g, delay=d), laws, n_trials, seeds) for g, d in robust.SCENARIO_PLANTS}
    elif case == "chemical":
        from pilc.studies import chemical
        from pilc.studies.chemical import robust

        study = chemical.build(0)
        laws = {
            "paper": lambda ex: chemical.design(study, 2),
            "B_warm_start": lambda ex: chemical.beyond_laws(study)["predictive_warm_start"],
            "A_serial": lambda ex: chemical.beyond_laws(study)["predictive_serial"],
            "robust": lambda ex: robust.robust_law(study),
        }
        experiments = {"the study's plant": robust.scenario_experiment(laws, n_trials, seeds)}
    else:
        raise ValueError(f"case must be 'robot' or 'chemical', got {case!r}")
    out = []
    for plant, experiment in experiments.items():
        result = run_experiment(experiment)
        entry = {"plant": plant, "laws": {}}
        for label in result.labels:
            E = result.E_per_seed[label][:, -1]
            entry["laws"][label] = [None if not np.isfinite(e) else float(e) for e in E]
        others = [np.mean(v) if all(e is not None for e in v) else np.inf
                  for k, v in entry["laws"].items() if k != "robust"]
        robust_mean = np.mean(entry["laws"]["robust"]) if all(e is not None for e in entry["laws"]["robust"]) else np.inf
        entry["robust_over_best_other"] = float(robust_mean / min(others))
        out.append(entry)
        print(f"  scenario: {plant}", file=sys.stderr, flush=True)
    return out


def identification():
    """The identification of the robot from one trial, with both Markov estimates."""
    from pilc.studies import robot
    from pilc.studies.robot import robust
    from pilc.robust.identification import identify
    from pilc.robust.uncertainty import relative_error

    inputs, outputs = robust.identification_record()
    study = robot.build(gain_error=(0.0, 0.0), delay=0)
    out = {"excitation": dict(robust.IDENTIFICATION), "methods": {}}
    fractions = (0.02, 0.1, 0.2, 0.3, 0.5, 1.0)
    for method in ("tc", "least_squares"):
        result = identify(inputs, outputs, robot.DT, method=method, gain=robust.GAIN_RANGE, delay=robust.DELAY_RANGE,
                          noise_std=robot.NOISE_STD)
        omega = np.array([f * np.pi for f in fractions])
        true_error = relative_error(result.model, study.realisation.full, omega)
        out["methods"][method] = {
            "order": result.order, "held_out_error": {str(k): v for k, v in result.held_out_error.items()},
            "markov": result.markov,
            "bound_vs_true": [{"fraction_of_nyquist": f, "bound": float(result.uncertainty.weight_at(w)),
                               "true_relative_error": float(e)} for f, w, e in zip(fractions, omega, true_error)],
        }
    return out


def _print_identification(data):
    print(f"identification trial: {data['excitation']}")
    for method, entry in data["methods"].items():
        errors = ", ".join(f"{k}: {'unstable' if v is None else f'{v:.4f}'}" for k, v in entry["held_out_error"].items())
        print(f"\n{method}: chosen order {entry['order']}; held-out relative output error by order: {errors}")
        print("| fraction of Nyquist | bound W (held-out data) | true relative error (not seen by the design) |")
        print("|---|---|---|")
        for row in entry["bound_vs_true"]:
            print(f"| {row['fraction_of_nyquist']} | {row['bound']:.3g} | {row['true_relative_error']:.3g} |")


def _print_margins(reports):
    for name, report in reports.items():
        print(f"\n{name}\n{report}")


def _print_grid(rows):
    labels = [run["label"] for run in rows[0]["runs"]]
    for label in labels:
        print(f"\n{label}\n| gain | delay | noise | E_1 | E_2 | E_5 | E_10 | E_10/floor (mean, max over seeds) |")
        print("|---|---|---|---|---|---|---|---|")
        for row in rows:
            run = next(r for r in row["runs"] if r["label"] == label)
            if run["E"] is None:
                print(f"| {row['gain_error']} | {row['delay']} | {'on' if row['noise'] else 'off'} | diverged |||||")
                continue
            E = run["E"]
            ratio = f"{run['floor_ratio_mean']:.3f}, {run['floor_ratio_max']:.3f}" if row["noise"] else "-"
            print(f"| {row['gain_error']} | {row['delay']} | {'on' if row['noise'] else 'off'} | {E[0]:.4g} | "
                  f"{E[1]:.3g} | {E[4]:.3g} | {E[-1]:.3g} | {ratio} |")


def _print_scenario(entries):
    print("| plant | law | E_10 per seed | mean |")
    print("|---|---|---|---|")
    for entry in entries:
        for label, values in entry["laws"].items():
            shown = " ".join("diverged" if v is None else f"{v:.4g}" for v in values)
            mean = "-" if any(v is None for v in values) else f"{np.mean(values):.4g}"
            print(f"| {entry['plant']} | {label} | {shown} | {mean} |")
        print(f"| {entry['plant']} | robust / best other | | {entry['robust_over_best_other']:.3g} |")


def main(argv=None):
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m pilc.studies.robustness_report", description="numbers of docs/robustness.md")
    sub = parser.add_subparsers(dest="what", required=True)
    for name in ("margins", "grid", "scenario", "identification"):
        command = sub.add_parser(name)
        command.add_argument("--json", action="store_true")
        command.add_argument("--trials", type=int, default=10)
        if name == "scenario":
            command.add_argument("case", choices=("robot", "chemical"))
            command.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
        if name == "grid":
            command.add_argument("--seeds", type=int, default=5, help="noise seeds per noisy cell")
    args = parser.parse_args(argv)
    if args.what == "margins":
        reports = margins()
        if args.json:
            print(json.dumps({name: report.to_dict() for name, report in reports.items()}))
        else:
            _print_margins(reports)
    elif args.what == "identification":
        data = identification()
        print(json.dumps(data)) if args.json else _print_identification(data)
    elif args.what == "grid":
        rows = grid(args.seeds, args.trials)
        print(json.dumps({"case": "robot", "grid": rows})) if args.json else _print_grid(rows)
    else:
        entries = scenario(args.case, tuple(args.seeds), args.trials)
        print(json.dumps({"case": args.case, "scenario": entries})) if args.json else _print_scenario(entries)
    return 0


if __name__ == "__main__":
    sys.exit(main())
