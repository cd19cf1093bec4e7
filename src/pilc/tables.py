"""Text tables that fit in 100 columns: E_k per trial and law, with flags and ties.

Columns are laws, rows are trials. Labels longer than a column get a short
code and a legend line; more laws than fit beside each other are wrapped
into further blocks, each repeating the trial column. Every number has four
significant digits. A law whose loop diverged shows ``diverged`` from the
stopped trial on; a law whose E grows over its last trials is marked
``(grows)`` under its column. "Best at trial k" names every law within
1e-12 of the best (ties are ties).
"""

import numpy as np

__all__ = ["WIDTH", "experiment_table", "format_number", "grows"]

WIDTH = 100
"""Widest line the tables print."""

_COLUMN = 11
_FIRST = 7


def format_number(value):
    """Four significant digits in a fixed width of 10, or ``diverged`` / ``-``."""
    if value is None:
        return "-"
    if not np.isfinite(value):
        return "diverged"
    return f"{value:.4g}"


def grows(E):
    """Whether E rises over the last trials: the last above the previous and 10% above the best."""
    E = np.asarray(E, dtype=float)
    finite = E[np.isfinite(E)]
    if finite.size < 3 or finite.size < E.size:
        return False
    return bool(finite[-1] > finite[-2] and finite[-1] > 1.1 * finite.min())


def _codes(labels):
    """Column headers: the label if it fits, else ``L1``, ``L2``... with a legend."""
    headers, legend = [], []
    for index, label in enumerate(labels, start=1):
        if len(label) <= _COLUMN - 1:
            headers.append(label)
        else:
            code = f"L{index}"
            headers.append(code)
            legend.append(f"{code} = {label}")
    return headers, legend


def _blocks(items, per_block):
    return [items[i : i + per_block] for i in range(0, len(items), per_block)]


def experiment_table(result):
    """The table of an :class:`~pilc.experiment.ExperimentResult` (module docstring).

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
    per_block = max(1, (WIDTH - _FIRST) // _COLUMN)
    lines = [f"{result.name}: E_k = sum_p ||r(p) - y_k(p)||^2, mean over seeds {list(result.seeds)}"]
    for block in _blocks(list(range(len(labels))), per_block):
        lines.append("")
        lines.append(f"{'trial':>{_FIRST - 1}} " + "".join(f"{headers[i]:>{_COLUMN}}" for i in block))
        values = {i: result.E(labels[i]) for i in block}
        for k in range(n_trials):
            lines.append(f"{k + 1:>{_FIRST - 1}} " + "".join(f"{format_number(values[i][k]):>{_COLUMN}}" for i in block))
        within = [result.trials_to_within(labels[i]) for i in block]
        lines.append(f"{'2%':>{_FIRST - 1}} " + "".join(f"{'-' if t is None else t:>{_COLUMN}}" for t in within))
        effort = [format_number(result.input_effort(labels[i])) for i in block]
        lines.append(f"{'effort':>{_FIRST - 1}} " + "".join(f"{e:>{_COLUMN}}" for e in effort))
        flags = ["(grows)" if grows(values[i]) else "" for i in block]
        if any(flags):
            lines.append(f"{'':>{_FIRST - 1}} " + "".join(f"{f:>{_COLUMN}}" for f in flags))
    lines.append("")
    lines.append("2%: trials to within 2% of the law's own best E; effort: sum ||u||^2 on the last trial")
    lines += legend
    for trial in sorted({1, min(3, n_trials), n_trials}):
        best = result.best_at(trial)
        if best:
            value = format_number(result.E(best[0])[trial - 1])
            lines.append(f"best at trial {trial}: {', '.join(best)} (E = {value})" + (" (tie)" if len(best) > 1 else ""))
    return "\n".join(_wrap(line) for line in lines)


def _wrap(line):
    """A line of at most :data:`WIDTH` characters, broken at commas or spaces when longer."""
    if len(line) <= WIDTH:
        return line
    pieces, current = [], ""
    for word in line.split(" "):
        if len(current) + len(word) + 1 > WIDTH and current:
            pieces.append(current)
            current = "    " + word
        else:
            current = f"{current} {word}" if current else word
    pieces.append(current)
    return "\n".join(pieces)
