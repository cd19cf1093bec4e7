"""Regenerate the stored robust designs of pilc's studies: ``python -m pilc.studies.regenerate CASE``.

Cases:

* ``robot`` - :func:`pilc.robust.design_robust` on the robot's reduced
  design model with the set of :func:`pilc.studies.robot.robust.uncertainty`
  -> ``src/pilc/studies/robot/robust_design.json``;
* ``robot-identified`` - one identification trial on the simulated robot,
  :func:`pilc.robust.identify`, and the design on the identified model ->
  ``robust_design_identified.json`` (with the model);
* ``chemical`` - the design on the chemical study's model with the set of
  :func:`pilc.studies.chemical.robust.uncertainty` ->
  ``src/pilc/studies/chemical/robust_design.json``.

Each takes minutes (differential evolution); progress goes to standard
error. ``--tuner`` designs with :func:`pilc.tune` instead (seconds; a
``TuneRecord`` (:mod:`pilc.robust.tune`) with its margins, ``--seed`` its seed) -
write it with ``--out``: the studies' stored designs are
:class:`~pilc.robust.RobustDesign` files whose claims ``docs/robustness.md``
and the tests check. ``--out`` writes elsewhere; ``--popsize``, ``--maxiter`` and
``--maxfev`` shorten (or lengthen) the search; the design's log records
the command.
Set ``OPENBLAS_NUM_THREADS=1`` on a shared machine: the work is many small
matrix problems, which threads slow down.
"""

import argparse
import sys
import time

from pilc.robust.design import design_robust

CASES = ("robot", "robot-identified", "chemical")


def _robot(identified):
    from pilc.studies import robot
    from pilc.studies.robot import robust

    study = robot.build(gain_error=(0.0, 0.0), delay=0, noise_std=robot.NOISE_STD)
    if not identified:
        return study.model, study.reference, robust.uncertainty(study), robust.DESIGN_FILE, None
    identification = robust.identified()
    return (identification.model, study.reference, identification.uncertainty, robust.IDENTIFIED_DESIGN_FILE,
            {"identification": identification.to_dict()})


def _chemical():
    from pilc.studies import chemical
    from pilc.studies.chemical import robust

    study = chemical.build(0)
    return study.model, study.reference, robust.uncertainty(), robust.DESIGN_FILE, None, robust.DESIGN_OPTIONS


def main(argv=None):
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m pilc.studies.regenerate", description=__doc__.splitlines()[0])
    parser.add_argument("case", choices=CASES)
    parser.add_argument("--out", help="where to write the design (default: the package's file)")
    for name in ("popsize", "maxiter", "maxfev"):
        parser.add_argument(f"--{name}", type=int, help=f"{name} of the search (default: design_robust's)")
    parser.add_argument("--tuner", action="store_true", help="design with pilc.tune (a TuneRecord; needs --out)")
    parser.add_argument("--seed", type=int, default=0, help="with --tuner: the tuner's seed (default 0)")
    args = parser.parse_args(argv)
    if args.tuner and not args.out:
        parser.error("--tuner needs --out: the stored designs are design_robust's (docs/robustness.md checks them)")
    options = {}
    if args.case == "chemical":
        model, reference, uncertainty, path, extra, options = _chemical()
    else:
        model, reference, uncertainty, path, extra = _robot(args.case == "robot-identified")
    search = {name: getattr(args, name) for name in ("popsize", "maxiter", "maxfev") if getattr(args, name) is not None}
    options = {**options, **search}
    start = time.perf_counter()
    if args.tuner:
        from pilc.robust.tune import tune

        _, record = tune(model, reference, uncertainty, seed=args.seed)
        record.log["command"] = f"python -m pilc.studies.regenerate {args.case} --tuner --seed {args.seed}"
        print(record, file=sys.stderr)
        target = record.save(args.out)
        print(f"wrote {target} after {time.perf_counter() - start:.0f} s", file=sys.stderr)
        return 0
    design = design_robust(model, reference, uncertainty, verbose=True, **options)
    design.log["command"] = " ".join([f"python -m pilc.studies.regenerate {args.case}"]
                                     + [f"--{name} {value}" for name, value in search.items()])
    target = design.save(args.out or path, extra)
    print(f"wrote {target} after {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
