"""Tables that fit in 100 columns and figures a reviewer accepts (units, ticks, legends, styles, files)."""

import numpy as np
import pytest

import pilc
from pilc.viz.plots import plot_error_norms, plot_experiment, plot_inputs, plot_trials
from pilc.viz.style import Units, save_figure, series_style, trial_style
from pilc.viz.tables import WIDTH, experiment_table, format_column, format_number, text_table, trend


def test_numbers_keep_four_significant_digits_and_columns_one_notation():
    assert [format_number(v) for v in (2.87, 1.0, 0.0873, 12345.0, 1234567.0)] == [
        "2.870", "1.000", "0.08730", "1.234e+04", "1.235e+06"]
    assert format_number(0.099996) == "0.1000"  # rounding up does not add a digit
    assert format_column([1.0, 2.5e-4]) == ["1.000e+00", "2.500e-04"]
    assert format_column([1.0, None, float("inf")]) == ["1.000", "-", "diverged"]


def test_a_wide_table_wraps_into_blocks_that_repeat_the_first_column():
    header = ["law"] + [f"E_{k}" for k in range(1, 21)]
    rows = [["a_long_label_here"] + [format_number(0.1234 * k) for k in range(1, 21)]]
    lines = text_table(header, rows)
    assert max(len(line) for line in lines) <= WIDTH
    blocks = [line for line in lines if line.startswith("law")]
    assert len(blocks) >= 2
    assert sum(line.count("E_") for line in blocks) == 20


def test_growing_and_diverged_runs_are_flagged():
    assert trend([1.0, 0.5, 0.6]) == "GROWS"
    assert trend([1.0, 0.5, 0.4]) == ""
    assert trend([1.0, float("nan")]) == "DIVERGED"
    assert trend(None) == "DIVERGED"


@pytest.fixture(scope="module")
def growing_experiment():
    plant = pilc.zoh(__import__("control").tf([1.0], [1.0, 1.0]), 0.1)
    reference = np.sin(np.linspace(0, 2 * np.pi, 60))
    laws = {"steady": pilc.PhaseLeadILC(0.3, lead=1), "too_fast_to_converge_well": pilc.PhaseLeadILC(40.0, lead=0)}
    experiment = pilc.Experiment("grows", plant, plant, reference, laws, n_trials=8)
    return pilc.run_experiment(experiment)


def test_the_experiment_table_flags_a_law_that_blows_up_and_fits_the_width(growing_experiment):
    table = experiment_table(growing_experiment)
    assert max(len(line) for line in table.splitlines()) <= WIDTH
    flag_row = next(line for line in table.splitlines() if line.startswith("flag "))
    E = growing_experiment.E["too_fast_to_converge_well"]
    assert trend(E, any(growing_experiment.diverged["too_fast_to_converge_well"])) in flag_row.split()


@pytest.fixture(scope="module")
def result():
    from pilc.studies import chemical

    study = chemical.build(0)
    return pilc.simulate_trials(study.plant, chemical.design(study, 2), study.reference, 4,
                                **study.simulation_inputs(4))


def test_every_axis_names_its_unit_and_trial_axes_have_integer_ticks(result):
    units = Units(output="rad", input="V")
    fig = plot_trials(result, trials=[1, 4], units=units)
    top, bottom = fig.axes[:2]
    assert top.get_ylabel().endswith("(rad)") and bottom.get_ylabel().endswith("(rad)")
    assert bottom.get_xlabel() == "time (s)"
    ax = plot_inputs(result, units=units).axes[0]
    assert ax.get_ylabel().endswith("(V)")
    ax = plot_error_norms([result], units=units).axes[0]
    assert "rad$^2$" in ax.get_ylabel()
    ax.figure.canvas.draw()
    ticks = [t for t in ax.get_xticks() if 1 <= t <= 4]
    assert ticks and all(float(t).is_integer() for t in ticks)


def test_legends_sit_outside_the_data(result):
    fig = plot_error_norms([result, result], labels=["a", "b"])
    ax = fig.axes[0]
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1


def test_coinciding_curves_differ_in_colour_line_style_and_marker():
    for first, second in ((trial_style(0, 400), trial_style(1, 400)), (series_style(0), series_style(9))):
        assert first["color"] != second["color"]
        assert first["linestyle"] != second["linestyle"] or first["marker"] != second["marker"]
    styles = {(s["color"], str(s["linestyle"]), s["marker"]) for s in map(series_style, range(10))}
    assert len(styles) == 10


def test_figures_are_written_as_png_and_svg_and_closed(result, tmp_path):
    import matplotlib.pyplot as plt

    before = len(plt.get_fignums())
    fig = plot_trials(result)
    paths = save_figure(fig, tmp_path / "trials.png")
    assert [p.name for p in paths] == ["trials.png", "trials.svg"]
    assert all(p.stat().st_size > 1000 for p in paths)
    assert len(plt.get_fignums()) == before


def test_the_comparison_figure_has_one_style_per_law(growing_experiment):
    ax = plot_experiment(growing_experiment).axes[0]
    lines = ax.get_lines()
    assert len({(line.get_color(), line.get_marker()) for line in lines}) == len(lines) == 2
    assert ax.get_legend() is not None


def test_the_benchmark_text_report_keeps_its_columns_apart(monkeypatch):
    """benchmarks/run.py's text output: one aligned table, no two numbers run together, <= 100 columns."""
    import importlib.util
    import sys
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "benchmarks"
    for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.setenv(variable, "1")  # what the script sets; restored after the test
    monkeypatch.syspath_prepend(str(folder))
    spec = importlib.util.spec_from_file_location("pilc_benchmarks_run", folder / "run.py")
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)
    rows = [dict(name="norm_optimal_riccati_T20000", pilc_s=0.006869, reference_s=78571143756.4, ratio=1.1e13,
                 unit="s per update", target="< 5 s " + "and a long target text " * 5, gflops=1.234),
            dict(name="step", pilc_s=2.1e-6, reference_s=1.05e-5, ratio=5.0, unit="s per step",
                 target=">= 2x", pilc_p99=3.3e-6)]
    lines = module.text_report(rows, {"compiled": True, "cores": 2, "load_average": (3.0, 2.0, 1.0)}).splitlines()
    assert max(len(line) for line in lines) <= WIDTH
    header = next(i for i, line in enumerate(lines) if line.startswith("benchmark"))
    table = lines[header:header + 3]
    assert table[1].split() == ["norm_optimal_riccati_T20000", "0.006869", "7.857e+10", "1.100e+13"]
    assert table[2].split() == ["step", "2.100e-06", "1.050e-05", "5.000"]
    for column in ("pilc", "reference", "ratio"):  # right-aligned under its header
        end = table[0].index(column) + len(column)
        assert all(line[end - 1] != " " and (len(line) == end or line[end] == " ") for line in table)
