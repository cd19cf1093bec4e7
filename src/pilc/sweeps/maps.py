"""Figures of a sweep: heat maps of E over two axes per law, and convergence bands over seeds.

* :func:`heat_maps` - E at one trial, the median over seeds, on a log colour
  scale shared by every law's panel (or one panel with a row or column per
  law, when the sweep has one axis or ``law`` is asked for as ``x`` or ``y``); a cell where a seed diverged is marked
  ``x`` (with the fraction of seeds when there are several), one where the
  law could not be built a hollow square, and a cell with no finite E is grey.
* :func:`convergence_bands` - E against trial at one point of the axes: the
  median over seeds and the band from the 10th to the 90th percentile.

Axes not drawn are held at a value (``at``, default each axis's first).
"""

import math
import warnings
from pathlib import Path

import numpy as np

from pilc.errors import PilcValueError

__all__ = ["heat_maps", "convergence_bands", "write_maps", "sweep_axes"]

_NOT_AXES = ("law", "seed", "trial")


def sweep_axes(dataset):
    """The names of a sweep's axes (its dimensions other than law, seed and trial)."""
    return [name for name in dataset["E"].dims if name not in _NOT_AXES]


def _select(dataset, at, keep):
    """``dataset`` at ``at`` (default: the first value) on every axis not in ``keep``; returns it and the text."""
    at = dict(at or {})
    unknown = [name for name in at if name not in sweep_axes(dataset)]
    if unknown:
        raise PilcValueError(f"--at names unknown axes {unknown}; the sweep's axes are {sweep_axes(dataset)}")
    chosen, text = {}, []
    for name in sweep_axes(dataset):
        if name in keep:
            continue
        coords = dataset[name].values
        value = at.get(name, coords[0])
        matches = [i for i, c in enumerate(coords) if c == value or (isinstance(value, (int, float)) and
                   np.issubdtype(coords.dtype, np.number) and math.isclose(float(c), float(value), rel_tol=1e-9))]
        if not matches:
            raise PilcValueError(f"axis {name!r} has no value {value!r}; its values are {coords.tolist()}")
        chosen[name] = matches[0]
        text.append(f"{name}={coords[matches[0]]}")
    return dataset.isel(chosen), ", ".join(text)


def _labels(values):
    return [f"{v:g}" if isinstance(v, (float, np.floating)) else str(v) for v in values]


def _pyplot():
    import matplotlib.pyplot as plt

    return plt


def heat_maps(dataset, trial=None, x=None, y=None, at=None):
    """E at ``trial`` over axes ``x`` and ``y``, one panel per law (module docstring). Returns the figure.

    Parameters
    ----------
    dataset : xarray.Dataset
        A sweep (:func:`pilc.open_sweep`).
    trial : int, optional
        1-based (default: the last).
    x, y : str, optional
        Axes to draw, or ``"law"`` (default: the first two with more than
        one value; with one axis, the laws form the rows of a single panel).
        With ``"law"`` as one of them every law is a row (or column) of a
        single panel; otherwise each law has its own panel.
    at : dict, optional
        Values of the other axes.
    """
    from matplotlib.colors import LogNorm

    plt = _pyplot()
    n_trials = dataset.sizes["trial"]
    trial = n_trials if trial is None else int(trial)
    if not 1 <= trial <= n_trials:
        raise PilcValueError(f"trial must be between 1 and {n_trials}, got {trial}")
    axes = sweep_axes(dataset)
    if not axes:
        raise PilcValueError("the sweep has no axes to map (only laws and seeds); see the convergence bands")
    allowed = axes + ["law"]
    for option, name in (("x", x), ("y", y)):
        if name is not None and name not in allowed:
            raise PilcValueError(f"{option}: axis {name!r} is not in the sweep; its axes are {allowed}")
    wide = [name for name in axes if dataset.sizes[name] > 1] or axes
    if x is None:
        x = next((name for name in wide if name != y), "law")
    if y is None:
        y = wide[0] if x == "law" else next((name for name in wide if name != x), "law")
    if x == y:
        raise PilcValueError(f"x and y must be different axes, got {x!r} twice")
    data, held = _select(dataset, at, {x, y})
    data = data.sel(trial=trial)
    # One panel when the laws are one of the two drawn axes, else one panel per law.
    one_panel = "law" in (x, y)
    laws = list(data["law"].values)
    panels = [None] if one_panel else laws
    order = [y, x, "seed"] if one_panel else ["law", y, x, "seed"]
    E = np.asarray(data["E"].transpose(*order).values, dtype=float)
    diverged = np.asarray(data["diverged"].transpose(*order).values, dtype=bool)
    failed = np.asarray(data["failed"].transpose(*order).values, dtype=bool)
    if one_panel:
        E, diverged, failed = E[None], diverged[None], failed[None]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN cells stay NaN (grey)
        median = np.nanmedian(np.where(diverged | failed, np.nan, E), axis=-1)
    share = diverged.mean(axis=-1)
    broken = failed.any(axis=-1)
    positive = median[np.isfinite(median) & (median > 0)]
    norm = LogNorm(vmin=positive.min(), vmax=max(positive.max(), positive.min() * 1.0001)) if positive.size else None
    columns = min(3, len(panels))
    rows = math.ceil(len(panels) / columns)
    fig, grid = plt.subplots(rows, columns, figsize=(4.2 * columns + 1.0, 3.4 * rows + 0.6), squeeze=False)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
    image = None
    for index, law in enumerate(panels):
        ax = grid.flat[index]
        values, shares, broken_cells = median[index], share[index], broken[index]
        masked = np.ma.masked_invalid(np.where(values > 0, values, np.nan))
        image = ax.imshow(masked, origin="lower", aspect="auto", cmap=cmap, norm=norm, interpolation="nearest")
        rows_at, cols_at = np.nonzero(shares > 0)
        for r, c in zip(rows_at, cols_at):
            ax.plot(c, r, marker="x", color="red", markersize=9, markeredgewidth=2)
            if dataset.sizes["seed"] > 1 and shares[r, c] < 1:
                ax.annotate(f"{shares[r, c]:.0%}", (c, r), textcoords="offset points", xytext=(6, 6), fontsize=7,
                            color="red")
        rows_at, cols_at = np.nonzero(broken_cells)
        ax.plot(cols_at, rows_at, linestyle="none", marker="s", markerfacecolor="none", markeredgecolor="black",
                markersize=11)
        ax.set_xticks(range(data.sizes[x]), _labels(data[x].values), rotation=45, fontsize=8)
        ax.set_yticks(range(data.sizes[y]), _labels(data[y].values), fontsize=8)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(f"E_{trial}" if one_panel else f"{law}: E_{trial}", fontsize=10)
    for ax in list(grid.flat)[len(panels):]:
        ax.set_visible(False)
    if image is not None and norm is not None:
        fig.colorbar(image, ax=list(grid.flat)[: len(panels)], label=f"E_{trial} (median over seeds)", shrink=0.9)
    seeds = dataset.sizes["seed"]
    note = f"{seeds} seed{'s' if seeds > 1 else ''}; x: a seed diverged; square: no design; grey: no finite E"
    fig.suptitle(f"{dataset.attrs.get('experiment_name', 'sweep')}  ({held + '; ' if held else ''}{note})",
                 fontsize=9)
    return fig


def convergence_bands(dataset, at=None):
    """E against trial per law at one point: median over seeds, 10-90 % band. Returns the figure."""
    from matplotlib.ticker import MaxNLocator

    plt = _pyplot()
    data, held = _select(dataset, at, set())
    fig, ax = plt.subplots(figsize=(7, 4.5))
    trials = data["trial"].values
    for label in data["law"].values:
        E = np.asarray(data["E"].sel(law=label).transpose("seed", "trial").values, dtype=float)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            median = np.nanmedian(E, axis=0)
            low, high = np.nanquantile(E, 0.1, axis=0), np.nanquantile(E, 0.9, axis=0)
        diverged = int(data["diverged"].sel(law=label).sum())
        text = f"{label}" + (f" ({diverged} diverged)" if diverged else "")
        (line,) = ax.plot(trials, median, marker="o", markersize=3, label=text)
        if E.shape[0] > 1:
            ax.fill_between(trials, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial k")
    ax.set_ylabel("E_k (median over seeds, 10-90 % band)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{dataset.attrs.get('experiment_name', 'sweep')}: {held or 'every cell'} "
                 f"({dataset.sizes['seed']} seeds)", fontsize=9)
    fig.tight_layout()
    return fig


def write_maps(dataset, folder, stem="sweep", trial=None, x=None, y=None, at=None, formats=("png", "svg")):
    """Write the heat maps (when the sweep has axes) and the bands as PNG and SVG; returns the paths."""
    plt = _pyplot()
    folder = Path(folder)
    paths = []
    n_trials = dataset.sizes["trial"]
    figures = []
    if sweep_axes(dataset):
        figures.append((f"{stem}_E{trial or n_trials}", heat_maps(dataset, trial, x, y, at)))
    figures.append((f"{stem}_bands", convergence_bands(dataset, at)))
    for name, figure in figures:
        for suffix in formats:
            path = folder / f"{name}.{suffix}"
            figure.savefig(path, dpi=110, bbox_inches="tight")
            paths.append(path)
        plt.close(figure)
    return paths
