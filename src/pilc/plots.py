"""Figures of trial results (matplotlib)."""

import numpy as np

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


def plot_error_norms(results, ax=None, log=True, labels=None):
    """Plot E_k against trial number for one or more results on one axes."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    for index, result in enumerate(results):
        label = labels[index] if labels is not None else (result.label or None)
        ax.plot(np.arange(1, result.n_trials + 1), result.E, marker="o", label=label)
    ax.set_xlabel("trial k")
    ax.set_ylabel(r"$E_k = \sum_p \|r(p) - y_k(p)\|^2$")
    if log:
        ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    if any(r.label for r in results) or labels is not None:
        ax.legend()
    return ax


def plot_trials(result, trials=None, axes=None, channels=None):
    """Reference and outputs (top row) and errors (bottom row), one column per output.

    ``trials`` are 1-based (default: first, second and last); ``channels``
    0-based output indices (default: all).
    """
    plt = _pyplot()
    trials = _default_trials(result, trials)
    channels = list(range(result.reference.shape[1])) if channels is None else list(channels)
    m_y = len(channels)
    if axes is None:
        fig, axes = plt.subplots(2, m_y, figsize=(6 * m_y, 6), sharex=True, squeeze=False)
    else:
        axes = np.asarray(axes).reshape(2, m_y)
        fig = axes[0, 0].figure
    time = result.time
    for column, channel in enumerate(channels):
        top, bottom = axes[0, column], axes[1, column]
        top.plot(time, result.reference[:, channel], "k--", label="r")
        for k in trials:
            top.plot(time, result.outputs[k - 1, :, channel], label=f"y, k={k}")
            bottom.plot(time, result.errors[k - 1, :, channel], label=f"e, k={k}")
        top.set_ylabel(f"output {channel + 1}")
        bottom.set_ylabel(f"error {channel + 1}")
        bottom.set_xlabel("time (s)" if result.dt not in (None, True) else "sample")
        top.legend()
        bottom.legend()
        top.grid(alpha=0.3)
        bottom.grid(alpha=0.3)
    return fig


def plot_inputs(result, trials=None, ax=None):
    """Plant inputs of the given trials, all channels on one axes."""
    plt = _pyplot()
    trials = _default_trials(result, trials)
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    for k in trials:
        for channel in range(result.inputs.shape[2]):
            ax.plot(result.time, result.inputs[k - 1, :, channel], label=f"u{channel + 1}, k={k}")
    ax.set_xlabel("time (s)" if result.dt not in (None, True) else "sample")
    ax.set_ylabel("input")
    ax.grid(alpha=0.3)
    ax.legend()
    return ax


def plot_experiment(result, ax=None):
    """E_k against trial for every law of an experiment (log scale, mean over seeds). Returns the axes."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4.5))
    markers = "osd^v<>ph*"
    for index, label in enumerate(result.labels):
        E = result.E(label)
        ax.plot(np.arange(1, len(E) + 1), E, marker=markers[index % len(markers)], label=label)
    ax.set_yscale("log")
    ax.set_xlabel("trial k")
    ax.set_ylabel(r"$E_k$")
    ax.set_title(f"{result.name}: E_k per law")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return ax


def save_numbered_figures(figures, out_dir):
    """Save ``{number: figure}`` as ``out_dir/figure<number>.png`` (closing them); return the paths."""
    from pathlib import Path

    plt = _pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for number, figure in sorted(figures.items()):
        path = out_dir / f"figure{number}.png"
        figure.tight_layout()
        figure.savefig(path, dpi=100)
        plt.close(figure)
        paths.append(path)
    return paths
