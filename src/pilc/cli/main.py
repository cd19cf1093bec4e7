"""Command line: the ``pilc`` parser and its dispatch.

* ``pilc reproduce chemical|robot ...`` (:mod:`pilc.cli.reproduce`)
* ``pilc compare chemical|robot ...`` and ``pilc run EXPERIMENT.toml ...`` (:mod:`pilc.cli.experiments`)
* ``pilc tune EXPERIMENT.toml [--out design.json]`` (:mod:`pilc.cli.tune`)
* ``pilc sweep EXPERIMENT.toml --axis NAME=V1,V2,... --store OUT.nc ...`` and ``pilc plot-sweep OUT.nc ...``
  (:mod:`pilc.cli.sweeps`)
* ``pilc serve-plant CASE --port P ...`` and ``pilc machine run CASE --plant udp://HOST:PORT --trials K ...``
  (:mod:`pilc.cli.machine`)

Every failure is one line on standard error and exit status 2 (argparse's
own errors included); output folders are created and checked before any
work; with ``--json`` standard output is exactly one JSON object (warnings go
to standard error). Building the parser imports no numerical package: each
command imports its implementation when it runs (``pilc.cli._args``).
"""

import sys
import warnings

from pilc.cli import experiments, machine, reproduce, sweeps, tune
from pilc.cli._args import Parser, fail, warn_on_stderr
from pilc.errors import PilcError

__all__ = ["main"]

COMMAND_FAMILIES = (reproduce, experiments, tune, sweeps, machine)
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
    return status or 0


if __name__ == "__main__":
    sys.exit(main())
