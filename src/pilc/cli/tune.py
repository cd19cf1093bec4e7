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

__all__ = ["add_commands", "read_tune_file", "run_tune"]


def add_commands(commands):
    """Add ``tune`` to the ``pilc`` sub-command parsers ``commands``."""
    parser = commands.add_parser("tune", help="tune a robust learning controller for an experiment file's model",
                                 description="A robust learning controller for the model of an experiment file, with the margins it reached.")
    parser.add_argument("file", type=Path, help="experiment file (.toml): model, reference, optional [uncertainty]")
    parser.add_argument("--out", type=Path, default=None, help="write the design record (JSON) here")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the candidate sample (default 0)")
    json_flag(parser, "print one JSON object (the record) and nothing else")
    parser.set_defaults(handler=run_tune)


def read_tune_file(path):
    """``(name, model, reference, uncertainty, noise_std)`` of an experiment file (module docstring)."""
    import tomllib

    from pilc.errors import PilcValueError
    from pilc.harness.files import _model, _Section, _signal, read_uncertainty

    path = Path(path)
    if not path.is_file():
        raise PilcValueError(f"no such experiment file: {str(path)!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise PilcValueError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise PilcValueError(f"{path}: not a TOML file (not UTF-8 text)") from exc
    top = _Section(data, str(path))
    dt = top.require("dt")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0:
        raise PilcValueError(f"{path}: dt must be a positive number of seconds, got {dt!r}")
    dt, folder = float(dt), path.parent
    model = _model(_Section(top.require("model"), f"{path} [model]"), dt, folder)
    reference, _ = _signal(_Section(top.require("reference"), f"{path} [reference]"), dt, folder, seeded=False)
    uncertainty = read_uncertainty(top.get("uncertainty", {}), model, dt, folder, f"{path} [uncertainty]")
    return str(top.get("name", path.stem)), model, reference(0), uncertainty, top.get("noise_std")


def run_tune(args):
    """Run ``pilc tune`` with parsed ``args``; returns the exit status 0 (errors raise a PilcError)."""
    import json

    from pilc.cli._args import prepare_folder
    from pilc.robust.tune import tune

    if args.out is not None:
        prepare_folder(args.out.parent if str(args.out.parent) else Path("."))
    name, model, reference, uncertainty, noise_std = read_tune_file(args.file)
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
