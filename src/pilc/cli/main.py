"""Command line: the ``pilc`` parser and its dispatch.

* ``pilc reproduce chemical|robot ...`` (:mod:`pilc.cli.reproduce`)
* ``pilc compare chemical|robot ...`` and ``pilc run EXPERIMENT.toml ...`` (:mod:`pilc.cli.experiments`)
* ``pilc tune EXPERIMENT.toml [--out design.json]`` (:mod:`pilc.cli.tune`)
* ``pilc sweep EXPERIMENT.toml --axis NAME=V1,V2,... --store OUT.nc ...`` and ``pilc plot-sweep OUT.nc ...``
  (:mod:`pilc.cli.sweeps`)
* ``pilc serve-plant CASE --port P ...`` and ``pilc machine run CASE --plant udp://HOST:PORT --trials K ...``
  (:mod:`pilc.cli.machine`)
* ``pilc export LAW --c DIR [--float] [--name PREFIX]`` (:mod:`pilc.cli.export`)

Every refused input is one line on standard error and exit status 2
(argparse's own errors included); an unexpected exception, a bug in pilc,
prints its traceback and a line asking for a report, with exit status
70; output folders are created and checked before any work; with
``--json`` standard output is exactly one JSON object (warnings go to
standard error). Building the parser imports no numerical package: each
command imports its implementation when it runs (``pilc.cli._args``).
"""

import sys
import traceback
import warnings

from pilc.cli import experiments, export, machine, reproduce, sweeps, tune
from pilc.cli._args import Parser, fail, warn_on_stderr
from pilc.errors import PilcError

__all__ = ["main"]

INTERNAL_ERROR = 70
"""Exit status of a bug in pilc (``EX_SOFTWARE``); bad input and refused options exit with 2."""

COMMAND_FAMILIES = (reproduce, experiments, tune, sweeps, machine, export)
"""The modules that add sub-commands, in the order ``pilc --help`` lists them; each has ``add_commands``."""


def _parser():
    parser = Parser(prog="pilc", description="Predictive iterative learning control")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for family in COMMAND_FAMILIES:
        family.add_commands(commands)
    return parser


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
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = warn_on_stderr
            status = args.handler(args)
    except (PilcError, OSError) as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        print("pilc: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        return fail("out of memory: the command needs more memory than this machine has (docs/errors.md lists "
                    "pilc's size limits)")
    except RecursionError:
        return fail("input nested too deeply to process")
    except Exception:  # anything else is a bug in pilc, not bad input: show where, and ask for a report
        traceback.print_exc()
        print("pilc: internal error: this is a bug in pilc, not in your input; please report it with the "
              "command line and the traceback above", file=sys.stderr)
        return INTERNAL_ERROR
    return status or 0


if __name__ == "__main__":
    sys.exit(main())
