"""Figures 8-25 of Sec. 6 from :func:`pilc.studies.robot.run`.

Joint angles (outputs, reference, errors) are in rad; the plant's inputs are
the joints' position demands to their inner position loops (DC gain I), also
in rad. Each title names the case, the law, its parameters and D(z).
"""

from pilc.viz.tables import noise_floor, trend
from pilc.viz.style import Units, axis_label, integer_trials, legend_outside, log_axis, series_style

__all__ = ["UNITS", "CASE", "D_LABEL", "write_figures"]

UNITS = Units(output="rad", input="rad", time="s")
"""Joint angles and position demands in rad, time in s."""

CASE = "Sec. 6 robot (simulated)"

D_LABEL = r"$D(z)$: integrator + fundamental + 2 harmonics"


def _phase_lead_figure(sweep, floor):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.4, 4.6), layout="constrained")
    for index, row in enumerate(sweep):
        if row["E"] is None:
            continue
        E = row["E"]
        flag = trend(E, False, *floor)
        ax.plot(range(1, len(E) + 1), E, label=f"gain {row['gain']:g}" + (f" ({flag})" if flag else ""),
                **series_style(index))
    log_axis(ax)
    ax.set(xlabel="trial k", ylabel=axis_label(r"$E_k$", UNITS.error_norm))
    ax.set_title(f"{CASE}: phase-lead ILC (40), lead 3, u_1 = r, gains on both joints", fontsize="medium")
    integer_trials(ax)
    ax.grid(True, which="major", alpha=0.3)
    ax.grid(True, which="minor", alpha=0.08)
    legend_outside(ax)
    return fig


def write_figures(runs, sweep, out_dir):
    """Write the equivalents of Figures 8-25 as ``figureNN.png`` (and ``.svg``) into ``out_dir``.

    Parameters
    ----------
    runs : list of RobotRun
    sweep : list of dict
        :func:`pilc.studies.robot.phase_lead_sweep`.
    out_dir : str or pathlib.Path

    Returns
    -------
    list of pathlib.Path
        The PNG files (none if every run diverged).
    """
    import matplotlib

    matplotlib.use("Agg")

    from pilc.viz.plots import plot_error_norms, plot_inputs, plot_trials, save_numbered_figures

    by_label = {run.label: run.result for run in runs if run.result is not None}
    if not by_label:
        return []
    last = next(iter(by_label.values())).n_trials
    shown = sorted({1, min(2, last), last})
    # Each figure is drawn only when it is saved, so that at most one is open at a time.
    figures = {}

    def error_norms(label, title):
        return lambda: plot_error_norms([by_label[label]], units=UNITS, title=title).figure

    # (figure of trials, figure of E_k) per predictive run; a diverged run has none.
    predictive = (
        ("predictive", 8, 10, "Table 1 (N = 8, R = I, Np = 100)"),
        ("predictive_N6", 11, 12, "N = 6"),
        ("predictive_R10", 13, 14, "R = 10 I"),
        ("predictive_Np400", 15, 16, "Np = 400"),
    )
    for label, trials_figure, norms_figure, variant in predictive:
        if label in by_label:
            title = f"{CASE}, predictive ILC, {variant}, {D_LABEL}"
            figures[trials_figure] = lambda label=label, title=title: plot_trials(
                by_label[label], trials=shown, units=UNITS, title=title)
            figures[norms_figure] = error_norms(label, f"{CASE}, predictive ILC, {variant}")
    if "predictive" in by_label:
        figures[9] = lambda: plot_inputs(by_label["predictive"], trials=shown, units=UNITS,
                                         title=f"{CASE}, predictive ILC, Table 1: inputs").figure
    norm_optimal = ((17, "norm_optimal_Q1", r"$Q = C^T C$"), (21, "norm_optimal_Q100", r"$Q = 100\,C^T C$"))
    for first, label, weight in norm_optimal:
        if label not in by_label:
            continue
        law = f"norm-optimal ILC, {weight}, $R = I$"
        figures[first] = error_norms(label, f"{CASE}, {law}")
        figures[first + 1] = lambda label=label, law=law: plot_inputs(
            by_label[label], trials=shown, units=UNITS, title=f"{CASE}, {law}: inputs").figure
        for offset, channel in ((2, 0), (3, 1)):
            figures[first + offset] = lambda label=label, law=law, channel=channel: plot_trials(
                by_label[label], trials=shown, channels=[channel], units=UNITS,
                title=f"{CASE}, {law}: joint {channel + 1}")
    any_run = next(iter(by_label.values()))
    floor = noise_floor(any_run.metadata.get("noise_std"), any_run.reference.shape[0])
    figures[25] = lambda: _phase_lead_figure(sweep, floor)
    return [save_numbered_figures({number: draw()}, out_dir)[0] for number, draw in sorted(figures.items())]
