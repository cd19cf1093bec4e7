"""Figures of trial results (matplotlib), in the shared style of :mod:`pilc.viz.style`.

Every function takes the signals' :class:`~pilc.viz.style.Units` (default: none
stated), labels every axis with its quantity and unit, gives trial axes
integer ticks, draws curves that may coincide in distinct colours, line
styles and markers, and puts legends outside the data.

Every plot function, and every ``.plot*()`` method of a result
(:class:`~pilc.TrialResult`, :class:`~pilc.harness.experiment.ExperimentResult`,
:class:`~pilc.machine.MachineResult`, :class:`~pilc.robust.RobustnessReport`),
returns the :class:`matplotlib.figure.Figure` it drew on, whether it made the
figure or was given axes to draw on: its axes are ``figure.axes``.
"""

import textwrap

import numpy as np

from pilc.viz.style import (Units, axis_label, integer_trials, legend_outside, log_axis, save_figure, series_style,
                    trial_style)

__all__ = ["plot_error_norms", "plot_trials", "plot_inputs", "plot_experiment", "save_numbered_figures"]


def _pyplot():
    # Imported lazily so that importing pilc does not import matplotlib;
    # matplotlib falls back to Agg by itself on a machine without a display.
    import matplotlib.pyplot as plt

    return plt


def _default_trials(result, trials):
    if trials is None:
        return sorted({1, min(2, result.n_trials), result.n_trials})
    return list(trials)


def _time_label(result, units):
    if result.dt in (None, True):
        return "sample p"
    return axis_label("time", units.time)


def _e_label(units):
    return axis_label(r"$E_k = \sum_p \|r(p) - y_k(p)\|^2$", units.error_norm)


def plot_error_norms(results, ax=None, log=True, labels=None, units=None, title=None):
    """Plot E_k against trial number for one or more results on one axes.

    Parameters
    ----------
    results : sequence of TrialResult
    ax : matplotlib.axes.Axes, optional
    log : bool
        Logarithmic E axis.
    labels : sequence of str, optional
        Legend entries (default: the results' labels).
    units : Units, optional
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        The figure of ``ax`` (or a new one).
    """
    plt = _pyplot()
    units = units or Units()
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4), layout="constrained")
    for index, result in enumerate(results):
        label = labels[index] if labels is not None else (result.label or None)
        ax.plot(np.arange(1, result.n_trials + 1), result.E, label=label, **series_style(index))
    ax.set_xlabel("trial k")
    ax.set_ylabel(_e_label(units))
    if log:
        log_axis(ax)
    integer_trials(ax)
    ax.grid(True, which="major", alpha=0.3)
    ax.grid(True, which="minor", alpha=0.08)
    if title:
        ax.set_title(title, fontsize="medium")
    if len(results) > 1 or labels is not None:
        legend_outside(ax)
    return ax.figure


def plot_trials(result, trials=None, axes=None, channels=None, units=None, title=None):
    """Reference and outputs (top row) and errors (bottom row), one column per output.

    Parameters
    ----------
    result : TrialResult
    trials : sequence of int, optional
        1-based (default: first, second and last).
    axes : array of matplotlib.axes.Axes, optional
        ``2 x len(channels)``.
    channels : sequence of int, optional
        0-based output indices (default: all).
    units : Units, optional
    title : str, optional
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = _pyplot()
    units = units or Units()
    trials = _default_trials(result, trials)
    channels = list(range(result.reference.shape[1])) if channels is None else list(channels)
    m_y = len(channels)
    if axes is None:
        fig, axes = plt.subplots(2, m_y, figsize=(5.6 * m_y + 1.6, 5.8), sharex=True, squeeze=False,
                                 layout="constrained")
    else:
        axes = np.asarray(axes).reshape(2, m_y)
        fig = axes[0, 0].figure
    time = result.time
    n_samples = time.size
    for column, channel in enumerate(channels):
        top, bottom = axes[0, column], axes[1, column]
        top.plot(time, result.reference[:, channel], color="0.35", linestyle=(0, (6, 3)), linewidth=2.2,
                 label="r (reference)", zorder=1)
        for index, k in enumerate(trials):
            style = trial_style(index, n_samples)
            top.plot(time, result.outputs[k - 1, :, channel], label=f"y, trial {k}", **style)
            bottom.plot(time, result.errors[k - 1, :, channel], label=f"e = r - y, trial {k}", **style)
        number = f"_{channel + 1}" if result.reference.shape[1] > 1 else ""
        top.set_ylabel(axis_label(f"output y{number}", units.output))
        bottom.set_ylabel(axis_label(f"error e{number}", units.output))
        bottom.set_xlabel(_time_label(result, units))
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
        if m_y > 1:
            top.set_title(f"output {channel + 1}", fontsize="medium")
    legend_outside(axes[0, -1])
    legend_outside(axes[1, -1])
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


def plot_inputs(result, trials=None, ax=None, units=None, title=None):
    """Plant inputs of the given trials: one axes per input channel (or all on ``ax`` if given).

    Parameters
    ----------
    result : TrialResult
    trials : sequence of int, optional
        1-based (default: first, second and last).
    ax : matplotlib.axes.Axes, optional
        Draw every channel on this axes instead.
    units : Units, optional
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        The figure of the axes drawn on; ``figure.axes`` holds one per input
        (or the given ``ax``).
    """
    plt = _pyplot()
    units = units or Units()
    trials = _default_trials(result, trials)
    m_u = result.inputs.shape[2]
    if ax is None:
        fig, axes = plt.subplots(m_u, 1, figsize=(7.6, 2.2 + 2.0 * m_u), sharex=True, squeeze=False,
                                 layout="constrained")
        axes = list(axes[:, 0])
    else:
        fig, axes = ax.figure, [ax] * m_u
    shared = m_u > 1 and axes[0] is axes[-1]
    n_samples = result.time.size
    for channel in range(m_u):
        target = axes[channel]
        name = f"u_{channel + 1}" if m_u > 1 else "u"
        for index, k in enumerate(trials):
            # On a shared axes every (channel, trial) pair gets its own style.
            style = trial_style(index + len(trials) * channel if shared else index, n_samples)
            label = f"{name}, trial {k}" if shared else f"trial {k}"
            target.plot(result.time, result.inputs[k - 1, :, channel], label=label, **style)
        target.set_ylabel(axis_label("input" if shared else f"input {name}", units.input))
        target.grid(alpha=0.3)
    axes[-1].set_xlabel(_time_label(result, units))
    legend_outside(axes[0])
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


def plot_experiment(result, ax=None, units=None, title=None):
    """E_k against trial for every law of an experiment (log scale, mean over seeds).

    A law's legend entry carries its flag (``GROWS``, ``DIVERGED``), the
    table's (:attr:`pilc.ExperimentResult.flags`).

    Parameters
    ----------
    result : ExperimentResult
    ax : matplotlib.axes.Axes, optional
    units : Units, optional
    title : str, optional
        Default: the experiment's name and seeds.

    Returns
    -------
    matplotlib.figure.Figure
        The figure of ``ax`` (or a new one).
    """
    plt = _pyplot()
    units = units or Units()
    if ax is None:
        _, ax = plt.subplots(figsize=(8.4, 4.6), layout="constrained")
    from pilc.viz.tables import flag_legend

    flags = result.flags
    for index, (label, flag) in enumerate(zip(result.labels, flags)):
        E = result.E[label]
        ax.plot(np.arange(1, len(E) + 1), E, label=f"{label} ({flag})" if flag else label, **series_style(index))
    log_axis(ax)
    ax.set_xlabel("trial k")
    ax.set_ylabel(_e_label(units))
    integer_trials(ax)
    seeds = list(result.seeds)
    ax.set_title(title or f"{result.name}: E_k per law (mean over seeds {seeds})", fontsize="medium")
    ax.grid(True, which="major", alpha=0.3)
    ax.grid(True, which="minor", alpha=0.08)
    legend_outside(ax)
    if any(flags):
        ax.annotate(textwrap.fill(flag_legend(flags), 110), (0.0, -0.14), xycoords="axes fraction", va="top",
                    fontsize="x-small")
    return ax.figure


def save_numbered_figures(figures, out_dir):
    """Save ``{number: figure}`` as ``out_dir/figure<number>.png`` and ``.svg`` (closing them).

    Parameters
    ----------
    figures : dict
        ``number -> matplotlib.figure.Figure``.
    out_dir : str or pathlib.Path
        Created if missing.

    Returns
    -------
    list of pathlib.Path
        The PNG files (an SVG lies beside each).
    """
    from pathlib import Path

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [save_figure(figure, out_dir / f"figure{number}.png")[0] for number, figure in sorted(figures.items())]
