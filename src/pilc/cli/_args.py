"""What every ``pilc`` command shares: the parser class, argument types, common options, output folders.

This module imports only the standard library, so building the whole parser
(``pilc --help``, an argument error) loads no numerical package; each command
imports its implementation when it runs.
"""

import argparse
import sys
import tempfile
from pathlib import Path

__all__ = [
    "Parser", "fail", "warn_on_stderr", "integer", "positive_int", "seed", "port", "finite", "non_negative",
    "positive", "seed_range", "seeds", "common", "json_flag", "sweep_options", "prepare_folder", "check_files",
    "disturbance_option", "figure_backend", "CHEMICAL_READINGS", "CHEMICAL_DEFAULT_READING",
]


def fail(message):
    """Print ``pilc: error: MESSAGE`` on stderr; returns the exit status 2."""
    print(f"pilc: error: {message}", file=sys.stderr)
    return 2


class Parser(argparse.ArgumentParser):
    """argparse with exit status 2 and one line on stderr (its usage line dropped)."""

    def error(self, message):
        raise SystemExit(fail(f"{message} (see: {self.prog} --help)"))


def warn_on_stderr(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line on stderr (never stdout, so ``--json`` output stays one object)."""
    print(f"pilc: warning: {category.__name__}: {message}", file=sys.stderr)


def integer(minimum):
    """An argparse type: an integer of at least ``minimum``."""

    def convert(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text}")
        return value

    return convert


CHEMICAL_READINGS = ("output-fitted", "output", "input")
"""The names of :data:`pilc.studies.chemical.READINGS`, here so that building the parser imports no study
(a test keeps them equal)."""
CHEMICAL_DEFAULT_READING = "output-fitted"
""":data:`pilc.studies.chemical.DEFAULT_READING`, likewise."""

positive_int = integer(1)
"""An argparse type: an integer >= 1 (trials, workers, batch sizes)."""
seed = integer(0)
"""An argparse type: an integer >= 0 (seeds, delays, resends)."""
port = integer(0)
"""An argparse type: a UDP port number (0: any free port)."""


def finite(text):
    """An argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def non_negative(text):
    """An argparse type: a finite number >= 0."""
    value = finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def positive(text):
    """An argparse type: a finite number > 0."""
    value = finite(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def seed_range(text):
    """argparse type of one ``--seeds`` item: ``"3"`` -> [3], ``"0-9"`` -> [0, ..., 9]."""
    if "-" in text.strip("-"):
        first, last = (seed(part) for part in text.split("-", 1))
        if last < first:
            raise argparse.ArgumentTypeError(f"a seed range A-B needs A <= B, got {text}")
        return list(range(first, last + 1))
    return [seed(text)]


def seeds(ranges):
    """The ``--seeds`` items (lists from :func:`seed_range`) as one list of int; ``None`` stays ``None``."""
    return None if ranges is None else [value for items in ranges for value in items]


def json_flag(parser, help="print one JSON object and nothing else"):
    """``--json``: standard output is exactly one JSON object."""
    parser.add_argument("--json", action="store_true", help=help)


def common(parser, trials_help, json_help="print one JSON object and nothing else"):
    """``--trials``, ``--out`` and ``--json``."""
    parser.add_argument("--trials", type=positive_int, default=None, help=trials_help)
    parser.add_argument("--out", type=Path, default=None, help="folder for figures and results (created)")
    json_flag(parser, json_help)


def sweep_options(parser, prefix, store_required=False):
    """``--store``, ``--resume``, ``--scheduler``, ``--workers``, ``--batch`` of a sweep."""
    parser.add_argument("--store", type=Path, required=store_required, default=None,
                        help=prefix + "netCDF store of every run (OUT.nc), written as it goes")
    parser.add_argument("--resume", action="store_true", help=prefix + "continue the store: run only missing cells")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS|local",
                        help=prefix + "run on a Dask cluster (an address, or 'local' for a LocalCluster here)")
    parser.add_argument("--workers", type=positive_int, default=None,
                        help=prefix + "worker processes (default: all cores)")
    parser.add_argument("--batch", type=positive_int, default=None,
                        help=prefix + "runs between submission and the store: what a kill can lose")


def prepare_folder(folder):
    """Create ``folder`` and check it is writable, before any work (``None`` stays ``None``)."""
    if folder is None:
        return None
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(f"--out {folder} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=folder):
        pass
    return folder


def check_files(paths):
    """Raise the error of :func:`pilc.harness.files.read_experiment` for a missing file, before loading it.

    The same message, found without importing the numerical packages, so a
    mistyped file name fails at once.
    """
    from pilc.errors import PilcValueError

    for path in paths:
        if not Path(path).is_file():
            raise PilcValueError(f"no such experiment file: {str(path)!r}")


def disturbance_option(parser, prefix=""):
    """``--disturbance NAME``: a reading of Figure 1 of the chemical study (docs/reproduction.md)."""
    parser.add_argument("--disturbance", choices=list(CHEMICAL_READINGS), default=None,
                        help=f"{prefix}reading of Figure 1's disturbance and reference (docs/reproduction.md; "
                             f"default {CHEMICAL_DEFAULT_READING}: fitted to the paper's E values)")


def figure_backend():
    """Draw figures off screen (matplotlib's Agg backend), imported only by a command that draws."""
    import matplotlib

    matplotlib.use("Agg")
