"""Figures 1-6 of Sec. 5 from a run of :func:`pilc.studies.chemical.run`."""

__all__ = ["write_figures"]


def write_figures(results, study, out_dir):
    """Write ``figure1.png`` ... ``figure6.png`` into ``out_dir``; return the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ...plots import plot_error_norms, plot_inputs, plot_trials, save_numbered_figures

    double, single = results["double_integrator"], results["single_integrator"]
    time = double.time
    figures = []

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    left.plot(time, study.disturbance[:, 0])
    left.set(title="disturbance (input)", xlabel="time (s)")
    right.plot(time, study.reference[:, 0])
    right.set(title="reference", xlabel="time (s)")
    figures.append(fig)

    figures.append(plot_trials(double, trials=[1]))
    figures.append(plot_inputs(double, trials=[1, double.n_trials]).figure)
    figures.append(plot_trials(single, trials=[1]))
    figures.append(plot_inputs(single, trials=[1, single.n_trials]).figure)
    figures.append(
        plot_error_norms([double, single], labels=["D = (1 - z^-1)^2", "D = 1 - z^-1"]).figure
    )
    return save_numbered_figures(dict(enumerate(figures, start=1)), out_dir)
