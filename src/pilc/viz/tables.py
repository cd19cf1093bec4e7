"""Text tables that fit in 100 columns: E_k per trial and law, with flags and ties.

Every table pilc prints goes through :func:`text_table`: the first column is
left-aligned, the others right-aligned, each as wide as its widest cell;
columns that do not fit beside each other in :data:`WIDTH` characters are
wrapped into further blocks, each repeating the first column. Numbers come
from :func:`format_number`: four significant digits in every cell (trailing
zeros kept), so a column has one precision.

:func:`experiment_table` is the table of an experiment: columns are laws,
rows are trials. Labels longer than a column get a short code and a legend
line. A law whose loop diverged shows ``diverged`` from the stopped trial
on; a law whose E grows over its last trials is flagged ``GROWS`` in a row of
its own. "Best at trial k" names every law within a relative 1e-9 of the
best (ties are ties, and say so).
"""

import math

import numpy as np

__all__ = ["WIDTH", "DIGITS", "experiment_table", "format_number", "format_column", "grows", "trend", "text_table",
           "wrap", "columns_to_rows"]

WIDTH = 100
"""Widest line the tables print."""

DIGITS = 4
"""Significant digits of every number in a table."""

_COLUMN = 10
_GAP = 2


def format_number(value, digits=DIGITS):
    """``digits`` significant digits, trailing zeros kept; ``diverged`` for non-finite, ``-`` for ``None``.

    Fixed-point from 1e-3 up to ``10**digits`` (where every shown digit is
    significant), scientific outside.

    Parameters
    ----------
    value : float or None
    digits : int

    Examples
    --------
    >>> [format_number(v) for v in (2.87, 0.0017501, 9.173e-05, 205.2155, 78571143756.4, None, float("nan"))]
    ['2.870', '0.001750', '9.173e-05', '205.2', '7.857e+10', '-', 'diverged']
    """
    if value is None:
        return "-"
    value = float(value)
    if not math.isfinite(value):
        return "diverged"
    if value == 0.0:
        return "0"
    rounded = float(f"{value:.{digits - 1}e}")
    exponent = math.floor(math.log10(abs(rounded)))
    if -3 <= exponent < digits:
        return f"{rounded:.{max(digits - 1 - exponent, 0)}f}"
    return f"{rounded:.{digits - 1}e}"


def _needs_scientific(value):
    if value is None or not math.isfinite(value) or value == 0.0:
        return False
    exponent = math.floor(math.log10(abs(float(f"{value:.{DIGITS - 1}e}"))))
    return not -3 <= exponent < DIGITS


def format_column(values, digits=DIGITS):
    """:func:`format_number` for a column: all fixed-point, or all scientific if any value needs it.

    Parameters
    ----------
    values : sequence of float or None
    digits : int

    Examples
    --------
    >>> format_column([0.08721, 5.555e-04])
    ['8.721e-02', '5.555e-04']
    >>> format_column([2.87, 0.1205])
    ['2.870', '0.1205']
    """
    values = [None if v is None else float(v) for v in values]
    if not any(_needs_scientific(v) for v in values):
        return [format_number(v, digits) for v in values]
    return [format_number(v, digits) if v is None or not math.isfinite(v) or v == 0.0 else f"{v:.{digits - 1}e}"
            for v in values]


def grows(E):
    """Whether E rises over the last trials: the last above the previous and 10% above the best.

    Parameters
    ----------
    E : array_like
        E_k per trial.
    """
    E = np.asarray(E, dtype=float)
    finite = E[np.isfinite(E)]
    if finite.size < 3 or finite.size < E.size:
        return False
    return bool(finite[-1] > finite[-2] and finite[-1] > 1.1 * finite.min())


def trend(E, diverged=False):
    """The flag a table prints for a run: ``DIVERGED``, ``GROWS`` or ``""``.

    Parameters
    ----------
    E : array_like or None
        E_k per trial (``None`` or non-finite entries: the run stopped).
    diverged : bool
        The run was stopped by divergence.
    """
    if diverged or E is None or not np.all(np.isfinite(np.asarray(E, dtype=float))):
        return "DIVERGED"
    return "GROWS" if grows(E) else ""


def wrap(line, width=WIDTH, indent="    "):
    """A line of at most ``width`` characters, broken at spaces (continuations indented).

    Parameters
    ----------
    line : str
    width : int
    indent : str
    """
    if len(line) <= width:
        return line
    pieces, current = [], ""
    for word in line.split(" "):
        if current and len(current) + len(word) + 1 > width:
            pieces.append(current)
            current = indent + word
        else:
            current = f"{current} {word}" if current else word
    pieces.append(current)
    return "\n".join(pieces)


def text_table(header, rows, width=WIDTH, gap=_GAP):
    """Align ``header`` and ``rows`` into lines of at most ``width`` characters.

    The first column is left-aligned and repeated in every block; the others
    are right-aligned, as wide as their widest cell, and wrapped into further
    blocks (separated by an empty line) when they do not fit.

    Parameters
    ----------
    header : sequence of str
    rows : sequence of sequences of str
        Cells, already formatted (see :func:`format_number`).
    width : int
    gap : int
        Spaces between columns.

    Returns
    -------
    list of str

    Examples
    --------
    >>> print("\\n".join(text_table(["law", "E_1"], [["a", "1.000"], ["longer", "0.1000"]])))
    law        E_1
    a        1.000
    longer  0.1000
    """
    rows = [[str(cell) for cell in row] for row in rows]
    n_columns = len(header)
    widths = [max(len(str(header[c])), *(len(row[c]) for row in rows)) for c in range(n_columns)]
    first = widths[0]
    blocks, current, used = [], [], first
    for column in range(1, n_columns):
        if current and used + gap + widths[column] > width:
            blocks.append(current)
            current, used = [], first
        current.append(column)
        used += gap + widths[column]
    blocks.append(current)
    lines = []
    for number, block in enumerate(blocks):
        if number:
            lines.append("")
        for cells in [list(header)] + rows:
            text = f"{cells[0]:<{first}}" + "".join(" " * gap + f"{cells[c]:>{widths[c]}}" for c in block)
            lines.append(text.rstrip())
    return lines


def columns_to_rows(columns):
    """Cells by row from cells by column.

    Parameters
    ----------
    columns : sequence of sequences of str
    """
    return [list(row) for row in zip(*columns)]


def _codes(labels, column=_COLUMN):
    """Column headers: the label if it fits, else ``L1``, ``L2``... with a legend."""
    headers, legend = [], []
    for index, label in enumerate(labels, start=1):
        if len(label) <= column:
            headers.append(label)
        else:
            code = f"L{index}"
            headers.append(code)
            legend.append(f"{code} = {label}")
    return headers, legend


def experiment_table(result):
    """The table of an :class:`~pilc.harness.experiment.ExperimentResult` (module docstring).

    Parameters
    ----------
    result : ExperimentResult

    Returns
    -------
    str
    """
    labels = result.labels
    headers, legend = _codes(labels)
    n_trials = result.experiment.n_trials
    E_mean = result.E
    values = [E_mean[label] for label in labels]
    columns = [format_column(E) for E in values]
    rows = [[str(k + 1)] + row for k, row in enumerate(columns_to_rows(columns))]
    within = [result.trials_to_within(label) for label in labels]
    rows.append(["2%"] + ["-" if t is None else str(t) for t in within])
    rows.append(["effort"] + format_column([result.input_effort(label) for label in labels]))
    diverged = result.diverged
    flags = [trend(E, any(diverged[label])) for E, label in zip(values, labels)]
    if any(flags):
        rows.append(["flag"] + flags)
    lines = [wrap(f"{result.name}: E_k = sum_p ||r(p) - y_k(p)||^2, mean over seeds {list(result.seeds)}"), ""]
    lines += text_table(["trial"] + headers, rows)
    lines.append("")
    lines.append("2%: trials to within 2% of the law's own best E; effort: sum ||u||^2 on the last trial")
    if any(flags):
        lines.append("flag: GROWS = E rises over the last trials; DIVERGED = the loop blew up (stopped, or E above 100x sum r^2 or 10x the previous trial)")
    lines += legend
    for trial in sorted({1, min(3, n_trials), n_trials}):
        best = result.best_at(trial)
        if best:
            value = format_number(E_mean[best[0]][trial - 1])
            tie = f" ({len(best)}-way tie)" if len(best) > 1 else ""
            lines.append(f"best at trial {trial}{tie}: {', '.join(best)} (E = {value})")
    return "\n".join(wrap(line) for line in lines)
