"""``pilc export LAW --c DIR [--float] [--name PREFIX] [--law LABEL] [--seed S] [--input-limits LO HI] [--json]``: a law's controller as C.

``LAW`` is a case as ``pilc machine run`` takes it (:mod:`pilc.machine.cases`):
``chemical``, ``robot`` or an experiment file (``.toml``), with ``--law`` one
of its law labels (default: its main law). A stored robust design is a law of
the case (``robot --law robust``, or an experiment file's ``kind = "robust"``
law with ``design = "design.json"``). ``DIR/PREFIX.h`` and ``DIR/PREFIX.c``
hold the law's controller for its first trial (:func:`pilc.export.to_c`),
``DIR/PREFIX_feedforward.csv`` what ``PREFIX_start_trial`` takes for that
trial (:func:`pilc.export.feedforward`, ``T`` rows of ``NFF`` values). A law
that does not describe its trial as data is refused in one line.
"""

from pathlib import Path

from pilc.cli._args import finite, json_flag, seed

__all__ = ["add_commands", "run_export"]


def add_commands(commands):
    """Add ``export`` to the ``pilc`` sub-command parsers ``commands``."""
    parser = commands.add_parser("export", help="write a law's along-trial controller as C99 (docs/realtime.md)",
                                 description="A law's controller along the trial as a C99 header and source "
                                             "for a real-time target; the learning stays in pilc.")
    parser.add_argument("law", help="chemical, robot or an experiment file (.toml); --law picks its law")
    parser.add_argument("--c", type=Path, required=True, metavar="DIR", help="folder of PREFIX.h and PREFIX.c (created)")
    parser.add_argument("--float", action="store_true", help="float instead of double throughout")
    parser.add_argument("--name", default="pilc", metavar="PREFIX", help="prefix of the C names and files (default pilc)")
    parser.add_argument("--law", dest="label", default=None, metavar="LABEL", help="the case's law (default: its main law)")
    parser.add_argument("--seed", type=seed, default=0, help="seed the case's law is built for (default 0)")
    parser.add_argument("--input-limits", type=finite, nargs=2, default=None, metavar=("LOWER", "UPPER"),
                        help="clip every input to [LOWER, UPPER] on the target, as a saturating actuator does")
    json_flag(parser, "print one JSON object (what was written) and nothing else")
    parser.set_defaults(handler=run_export)


def run_export(args):
    """Run ``pilc export`` with parsed ``args``; returns the exit status 0 (errors raise a PilcError)."""
    import json

    import numpy as np

    from pilc.cli._args import prepare_folder
    from pilc.export.c_code import _as_c_name, feedforward, to_c
    from pilc.machine.cases import load_case
    from pilc.results.atomic import atomic_write

    from pilc.lti.limits import as_input_limits

    name = _as_c_name(args.name)
    case = load_case(args.law, args.seed)
    label = args.label or case.main_law
    law = case.law(label)
    limits = None if args.input_limits is None else as_input_limits(tuple(args.input_limits), law.n_inputs,
                                                                      "--input-limits")
    T = case.reference.shape[0]
    folder = prepare_folder(args.c)
    export = to_c(law, folder, name=name, precision="float" if args.float else "double", n_samples=T,
                  input_limits=limits)
    f = feedforward(law, export)
    rows = "\n".join(",".join(repr(float(value)) for value in row) for row in f)
    csv = atomic_write(folder / f"{name}_feedforward.csv", rows + "\n" if rows else "")
    written = {"case": case.name, "law": label, "kind": type(law).__name__, "header": str(export.header),
               "source": str(export.source), "feedforward": str(csv), "precision": export.precision,
               "NU": export.n_inputs, "NY": export.n_outputs, "NFF": export.n_feedforward, "T": export.n_samples,
               "NS": export.n_signals, "NZ": export.n_states, "nonzeros": export.nonzeros,
               "feedforward_nonzero": bool(np.any(f))}
    if args.json:
        print(json.dumps(written))
    else:
        print(f"{case.name}, law {label} ({type(law).__name__}): {export.header} and {export.source} "
              f"({export.precision}, NU {export.n_inputs}, NY {export.n_outputs}, NFF {export.n_feedforward}, "
              f"T {export.n_samples}, {export.n_states} states, {export.nonzeros} nonzeros); first trial's "
              f"feedforward in {csv}")
    return 0
