"""One look for every pilc figure: line styles, units, legends, trial ticks and file formats.

Every figure of :mod:`pilc.viz.plots` and of the studies goes through this
module, so that they read the same way:

* curves that may coincide differ in colour *and* line style *and* marker
  (:func:`trial_style`, :func:`series_style`): a trial or a law hidden under
  another still shows;
* every axis names its quantity and unit (:class:`Units`, :func:`axis_label`);
* trial axes have integer ticks (:func:`integer_trials`), E_k axes are
  logarithmic with readable ticks (:func:`log_axis`);
* legends sit outside the data (:func:`legend_outside`);
* figures are written as PNG and SVG side by side (:func:`save_figure`).
"""

from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "Units",
    "COLOURS",
    "LINE_STYLES",
    "MARKERS",
    "FIGURE_FORMATS",
    "trial_style",
    "series_style",
    "axis_label",
    "integer_trials",
    "log_axis",
    "legend_outside",
    "save_figure",
    "close",
]

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f",
           "#bcbd22")
"""Ten distinct colours (matplotlib's tab10, reordered so the first three differ most)."""

LINE_STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", "h")

FIGURE_FORMATS = ("png", "svg")
"""Formats :func:`save_figure` writes, side by side."""

_MARKS_PER_CURVE = 12


@dataclass(frozen=True)
class Units:
    """Units of the signals of a study, for axis labels.

    Attributes
    ----------
    output, input : str
        Units of the plant output (and so of the reference and the error) and
        of the plant input; ``""`` for none stated.
    time : str
        Unit of time (``"s"``; ``"samples"`` for a model without ``dt``).
    """

    output: str = ""
    input: str = ""
    time: str = "s"

    @property
    def error_norm(self):
        """The unit of E_k: the output unit squared (``""`` if none)."""
        return f"{self.output}$^2$" if self.output and self.output != "a.u." else self.output


def axis_label(quantity, unit):
    """``"quantity (unit)"``, or the quantity alone when ``unit`` is empty.

    Parameters
    ----------
    quantity, unit : str

    Examples
    --------
    >>> axis_label("time", "s"), axis_label("E_k", "")
    ('time (s)', 'E_k')
    """
    return f"{quantity} ({unit})" if unit else quantity


def trial_style(index, n_samples=None):
    """Keyword arguments for ``Axes.plot`` of the ``index``-th trial shown (0-based).

    Colour, line style and (when ``n_samples`` is given) sparse markers all
    change with ``index``, so that trials whose curves coincide stay visible.

    Parameters
    ----------
    index : int
    n_samples : int, optional
        Length of the curve; markers are spaced along it, offset per trial.
    """
    style = {"color": COLOURS[index % len(COLOURS)], "linestyle": LINE_STYLES[index % len(LINE_STYLES)],
             "linewidth": 1.6 if index == 0 else 1.3}
    if n_samples:
        every = max(1, n_samples // _MARKS_PER_CURVE)
        style.update(marker=MARKERS[index % len(MARKERS)], markersize=4,
                     markevery=(int(index * every / 3) % every, every))
    return style


def series_style(index):
    """Keyword arguments for ``Axes.plot`` of the ``index``-th law or series of an E_k plot.

    Parameters
    ----------
    index : int
    """
    return {"color": COLOURS[index % len(COLOURS)], "linestyle": LINE_STYLES[index % len(LINE_STYLES)],
            "marker": MARKERS[index % len(MARKERS)], "markersize": 6 - (index % 3), "linewidth": 1.4,
            "markerfacecolor": "none" if index % 2 else COLOURS[index % len(COLOURS)]}


def integer_trials(ax):
    """Integer ticks on the x axis of ``ax`` (a trial axis).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    """
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    return ax


def log_axis(ax):
    """A logarithmic y axis whose ticks are labelled in plain numbers even over less than a decade.

    Call after plotting (the tick choice depends on the data's range).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    """
    import math

    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_yscale("log")
    low, high = ax.get_ylim()
    decades = math.log10(high / low) if low > 0 and high > low else 10.0
    if decades < 1.2:
        subs = (1.0, 1.2, 1.5, 2.0, 3.0, 4.0, 5.0, 7.0)
    elif decades < 3.0:
        subs = (1.0, 2.0, 5.0)
    else:
        return ax
    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=subs))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:.3g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    return ax


def legend_outside(ax, **kwargs):
    """A legend to the right of ``ax``, outside the data; ``None`` if nothing is labelled.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    **kwargs
        Passed to ``Axes.legend``.
    """
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    options = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0.0, "fontsize": "small",
               "frameon": False, **kwargs}
    return ax.legend(handles, labels, **options)


def save_figure(figure, path, dpi=110):
    """Write ``figure`` as ``path`` with each suffix of :data:`FIGURE_FORMATS` and close it.

    Parameters
    ----------
    figure : matplotlib.figure.Figure
    path : str or pathlib.Path
        The file name; its suffix, if any, is replaced.
    dpi : int
        Resolution of the PNG.

    Returns
    -------
    list of pathlib.Path
        The files written, PNG first.
    """
    import matplotlib

    path = Path(path)
    written = []
    # A fixed hash salt and no date keep the SVG identical between runs.
    with matplotlib.rc_context({"svg.hashsalt": "pilc"}):
        for suffix in FIGURE_FORMATS:
            target = path.with_suffix(f".{suffix}")
            metadata = {"Date": None} if suffix == "svg" else None
            figure.savefig(target, dpi=dpi, bbox_inches="tight", metadata=metadata)
            written.append(target)
    close(figure)
    return written


def close(figure):
    """Release ``figure`` (pyplot keeps every open figure until it is closed).

    Parameters
    ----------
    figure : matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    plt.close(figure)
