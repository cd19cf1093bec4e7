"""``pilc tune FILE.toml [--out design.json] [--seed N] [--json]``: a robust learning controller for a file's model.

The file is an experiment file (:mod:`pilc.harness.files`): ``dt``,
``[model]``, ``[reference]``, ``noise_std`` and the optional
``[uncertainty]`` table in the user's words
(:meth:`pilc.robust.Uncertainty.from_words`; without it the default set).
``[plant]`` and ``[laws]`` may be there and are not used: the tuner never
sees the plant. The record (:class:`pilc.robust.tune.TuneRecord`: the
design and the margins it reached) is printed, and written to ``--out``; an
experiment file's law ``kind = "robust"`` with ``design = "design.json"``
runs it without tuning again (``kind = "tuned"`` tunes when the file is run).
"""

from pathlib import Path

from pilc.cli._args import json_flag, seed

__all__ = ["add_commands", "run_tune"]


def add_commands(commands):
    """Add ``tune`` to the ``pilc`` sub-command parsers ``commands``."""
    parser = commands.add_parser("tune", help="tune a robust learning controller for an experiment file's model",
                                 description="A robust learning controller for the model of an experiment file, with the margins it reached.")
    parser.add_argument("file", type=Path, help="experiment file (.toml): model, reference, optional [uncertainty]")
    parser.add_argument("--out", type=Path, default=None, help="write the design record (JSON) here")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the candidate sample (default 0)")
    json_flag(parser, "print one JSON object (the record) and nothing else")
    parser.set_defaults(handler=run_tune)


def run_tune(args):
    """Run ``pilc tune`` with parsed ``args``; returns the exit status 0 (errors raise a PilcError)."""
    import json

    from pilc.cli._args import prepare_folder
    from pilc.robust.tune import tune

    if args.out is not None:
        prepare_folder(args.out.parent if str(args.out.parent) else Path("."))
    from pilc.harness.files import read_tune_inputs

    name, model, reference, uncertainty, noise_std = read_tune_inputs(args.file)
    _, record = tune(model, reference, uncertainty, noise_std=0.0 if noise_std is None else noise_std, seed=args.seed)
    if args.out is not None:
        record.save(args.out)
    if args.json:
        print(json.dumps({"name": name, "out": None if args.out is None else str(args.out), **record.to_dict()}))
    else:
        print(f"{name}: {record}")
        if args.out is not None:
            print(f"design record written to {args.out}")
    return 0
