"""Figures 8-25 of Sec. 6 from :func:`pilc.studies.robot.run`."""

__all__ = ["write_figures"]


def write_figures(runs, sweep, out_dir):
    """Write the equivalents of Figures 8-25 as ``figureNN.png`` into ``out_dir``; return the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ...plots import plot_error_norms, plot_inputs, plot_trials, save_numbered_figures

    by_label = {run.label: run.result for run in runs if run.result is not None}
    if not by_label:
        return []
    last = next(iter(by_label.values())).n_trials
    shown = sorted({1, min(2, last), last})
    figures = {}

    def error_norms(label, title):
        ax = plot_error_norms([by_label[label]])
        ax.set_title(title)
        return ax.figure

    # (figure of trials, figure of E_k) per predictive run; a diverged run has none.
    predictive = (
        ("predictive", 8, 10, "Table 1"),
        ("predictive_N6", 11, 12, "N = 6"),
        ("predictive_R10", 13, 14, "R = 10 I"),
        ("predictive_Np400", 15, 16, "Np = 400"),
    )
    for label, trials_figure, norms_figure, title in predictive:
        if label in by_label:
            figures[trials_figure] = plot_trials(by_label[label], trials=shown)
            figures[norms_figure] = error_norms(label, f"predictive ILC, {title}")
    if "predictive" in by_label:
        figures[9] = plot_inputs(by_label["predictive"], trials=shown).figure
    for first, label, title in ((17, "norm_optimal_Q1", "Q = C^T C"), (21, "norm_optimal_Q100", "Q = 100 C^T C")):
        if label not in by_label:
            continue
        figures[first] = error_norms(label, f"norm-optimal ILC, {title}, R = I")
        figures[first + 1] = plot_inputs(by_label[label], trials=shown).figure
        figures[first + 2] = plot_trials(by_label[label], trials=shown, channels=[0])
        figures[first + 3] = plot_trials(by_label[label], trials=shown, channels=[1])

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for row in sweep:
        if row["E"] is not None:
            ax.plot(range(1, len(row["E"]) + 1), row["E"], marker="o", label=f"gain {row['gain']:g}")
    ax.set(yscale="log", xlabel="trial k", ylabel="E_k", title="phase-lead ILC (40), lead 3")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", ncol=2)
    figures[25] = fig

    return save_numbered_figures(figures, out_dir)
