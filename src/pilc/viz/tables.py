"""Text tables that fit in 100 columns: E_k per trial and law, with flags and ties.

Every table pilc prints goes through :func:`text_table`: the first column is
left-aligned, the others right-aligned, each as wide as its widest cell;
columns that do not fit beside each other in :data:`WIDTH` characters are
wrapped into further blocks, each repeating the first column. Numbers come
from :func:`format_number`: four significant digits in every cell (trailing
zeros kept), so a column has one precision.

:func:`experiment_table` is the table of an experiment: columns are laws,
rows are trials; the laws' labels head the columns (a label gets a short
code and a legend line only when no line could hold it,
:func:`column_headers`). A law whose loop diverged shows ``diverged`` from
the stopped trial on; a law whose E grows at the end of the run
(:func:`grows`, against the noise floor and the run's own scatter) is
flagged ``GROWS`` in a row of its own. "Best at trial k" names every law within a relative 1e-9 of the
best (ties are ties, and say so).
"""

import math

import numpy as np

__all__ = ["WIDTH", "DIGITS", "GROWS_RULE", "DIVERGED_RULE", "experiment_table", "format_number", "format_column",
           "noise_floor", "grows", "trend", "flag_legend", "column_headers", "text_table", "wrap", "columns_to_rows"]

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


GROWS_RULE = ("GROWS = E rose on the last trial to more than twice its best E (or the noise floor, if higher), "
              "or by more than 10% and 3 times its scatter")
"""What the ``GROWS`` flag means, in the words every table, figure and JSON summary uses (:func:`grows`)."""

DIVERGED_RULE = ("DIVERGED = the loop blew up (stopped, or E above 100x sum r^2 or 10x the previous trial)")
"""What the ``DIVERGED`` flag means."""

_RISE = 0.1
_SCATTERS = 3.0
_DOUBLED = 2.0


def noise_floor(noise_std, n_samples, n_seeds=1):
    """The E of a perfect tracker under measurement noise, and the scatter of that E from trial to trial.

    With white noise of standard deviation ``sigma_j`` on output ``j``, the
    measured E of a loop that tracks perfectly is ``sum_j sigma_j^2 chi^2_T``:
    mean ``T sum_j sigma_j^2`` (docs/notes.md, note 25) and standard deviation
    ``sqrt(2 T sum_j sigma_j^4)``, divided by ``sqrt(n_seeds)`` for a mean
    over seeds.

    Parameters
    ----------
    noise_std : float, sequence of float or None
        Standard deviation per output (``None``: no noise).
    n_samples : int
        Samples ``T`` of a trial.
    n_seeds : int
        Seeds the E is averaged over.

    Returns
    -------
    floor, scatter : float

    Examples
    --------
    The robot study: two joints, 221 samples, 1e-3 rad of noise on each:

    >>> floor, scatter = noise_floor([1e-3, 1e-3], 221)
    >>> f"{floor:.3e} {scatter:.3e}"  # scatter: floor * sqrt(2 / (T m_y))
    '4.420e-04 2.973e-05'
    """
    std = np.zeros(1) if noise_std is None else np.atleast_1d(np.asarray(noise_std, dtype=float))
    T = int(n_samples)
    floor = float(T * np.sum(std**2))
    scatter = float(np.sqrt(2.0 * T * np.sum(std**4)) / np.sqrt(max(int(n_seeds), 1)))
    return floor, scatter


def grows(E, noise_floor=0.0, floor_scatter=0.0):
    """Whether E grows at the end of a run (:data:`GROWS_RULE`): the one rule of every flag pilc prints.

    With ``E_best`` the lowest E and ``base = max(E_best, noise_floor)``, the
    run grows when it rose on the last trial (``E_last > E_{last-1}``) and

    * ``E_last > 2 base`` (it more than doubled: no noise does that), or
    * ``E_last > 1.1 base`` and ``E_last > base + 3 s``: by at least 10 %
      (a rise worth a flag) and by more than three times the run's scatter
      ``s``, the larger of the noise floor's own scatter ``floor_scatter``
      (:func:`noise_floor`) and the standard deviation of E over the trials
      from the best one to the one before the last (a loop that feeds the
      noise back scatters more than the floor).

    A loop that settled at its noise floor therefore is not flagged for the
    random ups and downs of its measured E (with the floor given, a false
    flag needs a 3-sigma excursion on the last trial: about 0.2 % of runs),
    while a loop whose E climbs is: a steady climb of any slope puts the last
    trial more than ``sqrt(12) > 3`` standard deviations of the earlier
    trials above the best.

    Parameters
    ----------
    E : array_like
        E_k per trial.
    noise_floor : float
        E of a perfect tracker under the run's measurement noise (0: none or unknown).
    floor_scatter : float
        Standard deviation of that E from trial to trial.

    Examples
    --------
    >>> grows([2.87, 0.0873, 0.0976, 0.174, 0.366, 0.645])
    True
    >>> grows([2.9e-3, 4.25e-4, 4.77e-4, 5.02e-4, 4.81e-4, 4.63e-4, 4.71e-4, 4.93e-4, 4.40e-4, 4.77e-4],
    ...       noise_floor=4.42e-4, floor_scatter=2.97e-5)
    False
    """
    E = np.asarray(E, dtype=float)
    if E.size < 3 or not np.all(np.isfinite(E)):
        return False
    best = int(np.argmin(E))
    base = max(float(E[best]), float(noise_floor))
    settled = E[best:-1]
    own = float(np.std(settled)) if settled.size > 1 else 0.0
    scatter = max(float(floor_scatter), own)
    last = float(E[-1])
    if not last > E[-2]:
        return False
    return bool(last > _DOUBLED * base or (last > (1.0 + _RISE) * base and last > base + _SCATTERS * scatter))


def trend(E, diverged=False, noise_floor=0.0, floor_scatter=0.0):
    """The flag of a run in every table, figure and JSON summary: ``DIVERGED``, ``GROWS`` or ``""``.

    Parameters
    ----------
    E : array_like or None
        E_k per trial (``None`` or non-finite entries: the run stopped).
    diverged : bool
        The run was stopped by divergence.
    noise_floor, floor_scatter : float
        As in :func:`grows`.
    """
    if diverged or E is None or not np.all(np.isfinite(np.asarray(E, dtype=float))):
        return "DIVERGED"
    return "GROWS" if grows(E, noise_floor, floor_scatter) else ""


def flag_legend(flags):
    """The legend line of the flags that occur in ``flags`` (``""`` when none does)."""
    rules = [rule for name, rule in (("GROWS", GROWS_RULE), ("DIVERGED", DIVERGED_RULE)) if name in flags]
    return "flag: " + "; ".join(rules) if rules else ""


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


def column_headers(labels, first=len("trial"), width=WIDTH, gap=_GAP):
    """Column headers for ``labels``: each label itself, unless it cannot fit on a line beside the first column.

    A table wider than ``width`` wraps into blocks (:func:`text_table`), so a
    label only needs a short code when it is longer than ``width - first -
    gap`` characters, which no line could hold; such a label becomes
    ``L<its position>`` and gets a legend line ``L3 = label``.

    Parameters
    ----------
    labels : sequence of str
    first : int
        Width of the first column.
    width, gap : int

    Returns
    -------
    headers, legend : list of str

    Examples
    --------
    >>> column_headers(["predictive", "norm_optimal_Q100"])
    (['predictive', 'norm_optimal_Q100'], [])
    """
    room = width - first - gap
    headers, legend = [], []
    for index, label in enumerate(labels, start=1):
        if len(label) <= room:
            headers.append(label)
        else:
            headers.append(f"L{index}")
            legend.append(f"L{index} = {label}")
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
    headers, legend = column_headers(labels)
    n_trials = result.experiment.n_trials
    E_mean = result.E
    values = [E_mean[label] for label in labels]
    columns = [format_column(E) for E in values]
    rows = [[str(k + 1)] + row for k, row in enumerate(columns_to_rows(columns))]
    within = [result.trials_to_within(label) for label in labels]
    rows.append(["2%"] + ["-" if t is None else str(t) for t in within])
    rows.append(["effort"] + format_column([result.input_effort(label) for label in labels]))
    diverged = result.diverged
    flags = result.flags
    if any(flags):
        rows.append(["flag"] + flags)
    lines = [wrap(f"{result.name}: E_k = sum_p ||r(p) - y_k(p)||^2, mean over seeds {list(result.seeds)}"), ""]
    lines += text_table(["trial"] + headers, rows)
    lines.append("")
    lines.append("2%: trials to within 2% of the law's own best E; effort: sum ||u||^2 on the last trial")
    if any(flags):
        lines.append(flag_legend(flags))
    lines += legend
    for trial in sorted({1, min(3, n_trials), n_trials}):
        best = result.best_at(trial)
        if best:
            value = format_number(E_mean[best[0]][trial - 1])
            tie = f" ({len(best)}-way tie)" if len(best) > 1 else ""
            lines.append(f"best at trial {trial}{tie}: {', '.join(best)} (E = {value})")
    return "\n".join(wrap(line) for line in lines)
