"""Issue 26, the first hour: one test per thing a newcomer tripped on (each fails on 12f1901)."""

import json
from pathlib import Path

import matplotlib
import numpy as np
import pytest

import pilc
from pilc.cli.main import main

matplotlib.use("Agg")
ROOT = Path(__file__).resolve().parents[1]

A = [[0.8, 0.2], [0.0, 0.6]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0]]
DT = 0.1


def _tiny_experiment():
    laws = {
        "norm_optimal": pilc.LawSpec("norm_optimal", {"Q": 1.0, "R": 0.01}),
        "phase_lead": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1}),
    }
    model = (np.array(A), np.array(B), np.array(C), DT)
    reference = np.sin(np.linspace(0.0, np.pi, 30)) ** 2
    return pilc.Experiment("tiny", model, model, reference, laws, n_trials=3, seeds=(0,), noise_std=1e-3)


@pytest.fixture(scope="module")
def one_axis_store(tmp_path_factory):
    pytest.importorskip("xarray")
    store = tmp_path_factory.mktemp("sweep") / "one_axis.nc"
    pilc.sweep(_tiny_experiment(), axes={"gain_error": [0.0, 0.2, 0.4]}, store=store, executor="serial",
               progress=False)
    return store


# ---- plot-sweep -------------------------------------------------------------------------------

def test_a_one_axis_heat_map_has_a_row_per_law_each_the_median_E(one_axis_store):
    from pilc.sweeps.maps import heat_maps

    dataset = pilc.open_sweep(one_axis_store)
    figure = heat_maps(dataset)
    drawn = figure.axes[0].images[0].get_array()
    expected = dataset["E"].sel(trial=3).median("seed").transpose("law", "gain_error").values
    assert drawn.shape == expected.shape == (2, 3)
    assert not np.ma.is_masked(drawn) or not drawn.mask.any()
    np.testing.assert_allclose(np.asarray(drawn), expected, rtol=1e-12)
    figure.clear()


def test_plot_sweep_creates_out_and_accepts_law_as_an_axis(one_axis_store, tmp_path, capsys):
    out = tmp_path / "new" / "figures"
    assert main(["plot-sweep", str(one_axis_store), "--out", str(out), "--x", "law", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)["figures"]
    assert figures and all(Path(f).parent == out and Path(f).stat().st_size > 0 for f in figures)

    from pilc.sweeps.maps import heat_maps

    figure = heat_maps(pilc.open_sweep(one_axis_store), x="law")
    drawn = np.asarray(figure.axes[0].images[0].get_array())
    assert drawn.shape == (3, 2)  # gain_error along y, the two laws along x
    assert [t.get_text() for t in figure.axes[0].get_xticklabels()] == ["norm_optimal", "phase_lead"]
    figure.clear()
