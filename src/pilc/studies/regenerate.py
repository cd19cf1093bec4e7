"""Regenerate the stored robust designs of pilc's studies: ``python -m pilc.studies.regenerate CASE [--tuner]``.

Each case is designed either by :func:`pilc.tune` (``--tuner``: seconds, a
``TuneRecord`` (:mod:`pilc.robust.tune`) with its margins, ``--seed`` its
seed) or by :func:`pilc.robust.design_robust` (minutes of differential
evolution; a :class:`~pilc.robust.RobustDesign`; ``--popsize``,
``--maxiter`` and ``--maxfev`` shorten or lengthen the search). Without
``--out`` the result replaces the package's stored file of that case and
designer (:func:`stored_files`):

* ``robot --tuner`` -> ``src/pilc/studies/robot/robust_design_tuned.json``
  (design name ``"robot-tuned"``), and ``robot`` (design_robust) ->
  ``robust_design.json`` (``"robot"``): the robot keeps both, because the
  tuned law misses one documented claim of the stored design (E_1 <= 0.3 at
  30% gain error, no delay) and the stored design misses the tuner's margins
  (docs/robustness.md, docs/tuning.md);
* ``robot-identified`` - one identification trial on the simulated robot,
  :func:`pilc.robust.identify`, and design_robust on the identified model ->
  ``robust_design_identified.json`` (with the model);
* ``chemical --tuner`` -> ``src/pilc/studies/chemical/robust_design.json``
  (``"chemical"``): the chemical study's stored design is the tuner's.

A designer without a stored file for the case (``chemical`` without
``--tuner``, ``robot-identified --tuner``) needs ``--out``. The design's log
records the command; progress goes to standard error. Set
``OPENBLAS_NUM_THREADS=1`` on a shared machine: the work is many small
matrix problems, which threads slow down.
"""

import argparse
import sys
import time

from pilc.robust.design import design_robust

CASES = ("robot", "robot-identified", "chemical")


def stored_files():
    """``(case, designer) -> path`` (designer ``"tuner"`` or ``"design_robust"``): what a run without ``--out``
    replaces."""
    from pilc.studies.chemical import robust as chemical_robust
    from pilc.studies.robot import robust as robot_robust

    return {("robot", "design_robust"): robot_robust.DESIGN_FILE,
            ("robot", "tuner"): robot_robust.TUNED_DESIGN_FILE,
            ("robot-identified", "design_robust"): robot_robust.IDENTIFIED_DESIGN_FILE,
            ("chemical", "tuner"): chemical_robust.DESIGN_FILE}


def _robot(identified):
    from pilc.studies import robot
    from pilc.studies.robot import robust

    study = robot.build(gain_error=(0.0, 0.0), delay=0, noise_std=robot.NOISE_STD)
    if not identified:
        return study.model, study.reference, robust.uncertainty(study), None, {}
    identification = robust.identified()
    return (identification.model, study.reference, identification.uncertainty,
            {"identification": identification.to_dict()}, {})


def _chemical():
    from pilc.studies import chemical
    from pilc.studies.chemical import robust

    study = chemical.build(0)
    return study.model, study.reference, robust.uncertainty(), None, robust.DESIGN_OPTIONS


def main(argv=None):
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m pilc.studies.regenerate", description=__doc__.splitlines()[0])
    parser.add_argument("case", choices=CASES)
    parser.add_argument("--out", help="where to write the design (default: the package's file of the case and "
                                      "designer, where it has one)")
    for name in ("popsize", "maxiter", "maxfev"):
        parser.add_argument(f"--{name}", type=int, help=f"{name} of design_robust's search (default: its own)")
    parser.add_argument("--tuner", action="store_true", help="design with pilc.tune (a TuneRecord)")
    parser.add_argument("--seed", type=int, default=0, help="with --tuner: the tuner's seed (default 0)")
    args = parser.parse_args(argv)
    designer = "tuner" if args.tuner else "design_robust"
    files = stored_files()
    if args.out is None and (args.case, designer) not in files:
        stored = [f"{case}{' --tuner' if who == 'tuner' else ''}" for case, who in files]
        parser.error(f"{args.case}{' --tuner' if args.tuner else ''} has no stored file: give --out "
                     f"(the stored designs are {', '.join(stored)})")
    search = {name: getattr(args, name) for name in ("popsize", "maxiter", "maxfev") if getattr(args, name) is not None}
    if args.tuner and search:
        parser.error(f"--{next(iter(search))} is design_robust's: pilc.tune's search takes only --seed")
    path = args.out or files[(args.case, designer)]
    if args.case == "chemical":
        model, reference, uncertainty, extra, options = _chemical()
    else:
        model, reference, uncertainty, extra, options = _robot(args.case == "robot-identified")
    start = time.perf_counter()
    if args.tuner:
        from pilc.robust.tune import tune

        _, record = tune(model, reference, uncertainty, seed=args.seed)
        record.log["command"] = f"python -m pilc.studies.regenerate {args.case} --tuner --seed {args.seed}"
        print(record, file=sys.stderr)
        target = record.save(path)
        print(f"wrote {target} after {time.perf_counter() - start:.0f} s", file=sys.stderr)
        return 0
    design = design_robust(model, reference, uncertainty, verbose=True, **{**options, **search})
    design.log["command"] = " ".join([f"python -m pilc.studies.regenerate {args.case}"]
                                     + [f"--{name} {value}" for name, value in search.items()])
    target = design.save(path, extra)
    print(f"wrote {target} after {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
