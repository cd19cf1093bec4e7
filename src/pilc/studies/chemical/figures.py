"""Figures 1-6 of Sec. 5 from a run of :func:`pilc.studies.chemical.run`.

The paper gives no unit for the chemical process's signals (only time, in
s), so output, input and disturbance are labelled ``a.u.`` (arbitrary units).
Each title names the case, the law, D(z) and the disturbance reading;
Figure 6 marks the paper's published E values beside pilc's.
"""

import numpy as np

from pilc.viz.style import Units, axis_label, integer_trials, legend_outside, log_axis, series_style, trial_style

__all__ = ["UNITS", "CASE", "D_LABELS", "write_figures"]

UNITS = Units(output="a.u.", input="a.u.", time="s")
"""Units of the study's signals: the paper states none but time."""

CASE = "Sec. 5 chemical process"

D_LABELS = {2: r"$D(z) = (1 - z^{-1})^2$", 1: r"$D(z) = 1 - z^{-1}$"}
"""D(z) of each design, by its number of integrators."""


def _figure1(study, n_trials):
    import matplotlib.pyplot as plt

    reading = study.reading
    time = np.arange(study.reference.shape[0]) * study.dt
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4), layout="constrained")
    per_trial = reading.disturbance(study.seed, max(n_trials, 2))
    if per_trial.ndim == 3:
        left.plot(time, per_trial[0, :, 0], label="trial 1", **trial_style(0, time.size))
        left.plot(time, per_trial[1, :, 0], label="trials 2, 3, ... (offset removed)", **trial_style(1, time.size))
        legend_outside(left, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    else:
        left.plot(time, per_trial[:, 0], **trial_style(0))
    left.set(xlabel=axis_label("time", UNITS.time), ylabel=axis_label(f"{reading.side} disturbance d", UNITS.output))
    left.set_title(f"(a) disturbance, reading '{reading.name}', seed {study.seed}", fontsize="medium")
    right.plot(time, study.reference[:, 0], color="0.2")
    right.set(xlabel=axis_label("time", UNITS.time), ylabel=axis_label("reference r", UNITS.output))
    right.set_title(f"(b) reference (knots x {reading.reference_scale:g})", fontsize="medium")
    for ax in (left, right):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{CASE}: Figure 1, the signals as pilc reads them", fontsize="medium")
    return fig


def _figure6(results, labels):
    from pilc.studies.chemical.reconstruction import PAPER_E

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.4, 4.4), layout="constrained")
    published = {"double_integrator": PAPER_E["double_integrator"], "single_integrator": PAPER_E["single_integrator"]}
    for index, (label, result) in enumerate(results.items()):
        trials = np.arange(1, result.n_trials + 1)
        ax.plot(trials, result.E, label=f"pilc, {labels[label]}", **series_style(index))
        if label in published and result.metadata.get("seed", 0) == 0:
            paper = [published[label][min(k, 2)] for k in range(result.n_trials)]
            ax.plot(trials, paper, linestyle="none", marker="x", markersize=9, color=series_style(index)["color"],
                    label=f"paper, {labels[label]}")
    log_axis(ax)
    ax.set_xlabel("trial k")
    ax.set_ylabel(axis_label(r"$E_k = \sum_p (r(p) - y_k(p))^2$", UNITS.error_norm))
    integer_trials(ax)
    ax.grid(True, which="major", alpha=0.3)
    ax.grid(True, which="minor", alpha=0.08)
    ax.set_title(f"{CASE}: Figure 6, E_k of both designs", fontsize="medium")
    legend_outside(ax)
    return fig


def write_figures(results, study, out_dir):
    """Write ``figure1.png`` ... ``figure6.png`` (and ``.svg``) into ``out_dir``.

    Parameters
    ----------
    results : dict
        ``{"double_integrator": TrialResult, "single_integrator": TrialResult}``.
    study : ChemicalStudy
        The study the results were run on (its reading and seed).
    out_dir : str or pathlib.Path

    Returns
    -------
    list of pathlib.Path
        The PNG files.
    """
    import matplotlib

    matplotlib.use("Agg")

    from pilc.viz.plots import plot_inputs, plot_trials, save_numbered_figures

    double, single = results["double_integrator"], results["single_integrator"]
    last = double.n_trials
    shown = sorted({1, last})
    reading = f"reading '{study.reading.name}'"
    law = "predictive ILC"
    figures = {1: _figure1(study, last)}
    for number, result, integrators in ((2, double, 2), (4, single, 1)):
        figures[number] = plot_trials(result, trials=shown, units=UNITS,
                                      title=f"{CASE}, {law}, {D_LABELS[integrators]}: output and error ({reading})")
        figures[number + 1] = plot_inputs(result, trials=shown, units=UNITS,
                                          title=f"{CASE}, {law}, {D_LABELS[integrators]}: control signal "
                                                f"({reading})").figure
    figures[6] = _figure6(results, {"double_integrator": D_LABELS[2], "single_integrator": D_LABELS[1]})
    return save_numbered_figures(figures, out_dir)
