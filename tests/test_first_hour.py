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


# ---- tables and flags ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def flagged():
    """A law that settles near its noise floor (feeding the noise back) and one whose E climbs back up."""
    laws = {"norm_optimal_settles_at_floor": pilc.LawSpec("norm_optimal", {"Q": 1.0, "R": 0.01}),
            "phase_lead_g1": pilc.LawSpec("phase_lead", {"gain": 1.0, "lead": 1})}
    model = (np.array(A), np.array(B), np.array(C), DT)
    reference = np.sin(np.linspace(0.0, np.pi, 60)) ** 2
    experiment = pilc.Experiment("flags", model, model, reference, laws, n_trials=12, seeds=(0,), noise_std=1e-2)
    return pilc.run_experiment(experiment)


def test_tables_head_columns_with_the_labels_and_keep_codes_for_labels_no_line_can_hold(flagged):
    from pilc.viz.tables import column_headers

    table = flagged.table()
    header = next(line for line in table.splitlines() if line.startswith("trial"))
    assert header.split() == ["trial", "norm_optimal_settles_at_floor", "phase_lead_g1"]
    assert "L1" not in table and "L2" not in table
    # The rule: only a label longer than the width beside the first column gets a code.
    long = "x" * 120
    assert column_headers(["a", long]) == (["a", "L2"], [f"L2 = {long}"])


# E of the robot study's runs, `pilc reproduce robot --trials 10 --json` on 12f1901 (noise floor 4.420e-4).
ROBUST_AT_FLOOR = [0.002938, 4.251e-04, 4.766e-04, 5.023e-04, 4.809e-04, 4.626e-04, 4.712e-04, 4.928e-04,
                   4.397e-04, 4.775e-04]
SERIAL = [0.08721, 0.09762, 0.1736, 0.3655, 0.6452, 0.8336, 1.142, 1.402, 1.639, 2.209]


def test_the_robust_law_at_its_noise_floor_is_not_flagged_and_the_serial_law_is():
    from pilc.studies.reports import robot_noise_floor
    from pilc.viz.tables import grows

    floor, scatter = robot_noise_floor(1e-3, 221)
    assert floor == pytest.approx(4.42e-4, rel=1e-12)
    assert not grows(ROBUST_AT_FLOOR, floor, scatter)
    assert grows(SERIAL, floor, scatter) and grows(SERIAL[:5], floor, scatter)


def test_a_loop_at_its_noise_floor_is_flagged_in_well_under_one_run_in_a_hundred():
    """E of a perfect tracker is sigma^2 chi^2_n: 2000 such runs of 10 trials at the robot's n = 442."""
    from pilc.viz.tables import grows, noise_floor

    floor, scatter = noise_floor([1e-3, 1e-3], 221)
    E = 1e-6 * np.random.default_rng(26).chisquare(442, size=(2000, 10))
    false_flags = sum(grows(run, floor, scatter) for run in E)
    assert false_flags < 20  # 3-sigma one-sided on the last trial: about 0.2 % expected, 1 % allowed


def test_the_flag_is_one_rule_in_the_table_the_json_summary_and_the_figure(flagged, tmp_path):
    from pilc.viz.tables import GROWS_RULE, flag_legend

    assert flagged.flags == ["", "GROWS"]
    table = flagged.table()
    flag_row = next(line for line in table.splitlines() if line.startswith("flag "))
    assert flag_row.split() == ["flag", "GROWS"]
    assert " ".join(table.split()).count(" ".join(GROWS_RULE.split())) == 1

    flagged.save(tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert [law["flag"] for law in summary["laws"]] == ["", "GROWS"]
    assert summary["flag_rule"]["GROWS"] == GROWS_RULE
    floor, _ = flagged.noise_floor
    assert summary["noise_floor"] == pytest.approx(60 * 1e-4, rel=1e-12) == floor

    figure = flagged.plot()
    legend = [text.get_text() for text in figure.axes[0].get_legend().get_texts()]
    assert legend == ["norm_optimal_settles_at_floor", "phase_lead_g1 (GROWS)"]
    notes = " ".join(" ".join(text.get_text().split()) for text in figure.axes[0].texts)
    assert " ".join(flag_legend(["GROWS"]).split()) in notes
    figure.clear()


# ---- PoleRadiusWarning: pilc run and pilc reproduce robot say the same ----------------------------

def test_the_robot_design_misses_its_pole_radius_and_both_commands_say_so():
    from types import SimpleNamespace

    from pilc.errors import PoleRadiusWarning
    from pilc.studies.reports import robot_report

    experiment = pilc.load_experiment(ROOT / "examples" / "robot.toml")
    with pytest.warns(PoleRadiusWarning, match=r"closed-loop pole radius 0\.8726 exceeds pole_radius=0\.7"):
        law = experiment.laws["predictive"].build(experiment)  # what `pilc run examples/robot.toml` prints
    # `pilc reproduce robot` designs the same law with the warning silenced; its report says it instead.
    result = SimpleNamespace(E=np.array([0.09, 0.08, 0.085]), metadata={"law": law.describe()})
    run = SimpleNamespace(label="predictive", result=result, E=result.E, pole_radius=law.achieved_pole_radius,
                          diverged=None)
    study = SimpleNamespace(noise_std=1e-3, reference=np.zeros((221, 2)), noise_floor=4.42e-4)
    mismatch = {"gain_error": (0.05, -0.05), "delay": 0, "noise_std": 1e-3, "quantisation": 0.0}
    sweep = [{"gain": 0.5, "E": [2.87, 0.89, 0.30], "diverged": False, "spectral_radius": 1.02}]
    report = " ".join(robot_report([run], sweep, study, mismatch, 0).split())
    assert "PoleRadiusWarning: closed-loop pole radius above the pole_radius asked for: predictive 0.8726 > 0.7" \
        in report


# ---- examples/mimo_2x2.toml: why two laws diverge at trial 1 -------------------------------------

def test_the_mimo_example_diverges_at_trial_1_for_the_delay_alone():
    experiment = pilc.load_experiment(ROOT / "examples" / "mimo_2x2.toml")
    laws = ["predictive", "serial"]
    as_given = pilc.run_experiment(experiment, laws=laws, n_trials=2, seeds=[0])
    for label in laws:
        (reason,) = as_given.diverged[label]
        assert "at trial 1" in reason and "unstable" in reason
    without_delay = experiment.with_changes(plant=experiment.plant.replace(delay=0))
    assert without_delay.plant.gain_error.tolist() == [0.1, -0.1]  # the gain error stays
    result = pilc.run_experiment(without_delay, laws=laws, n_trials=2, seeds=[0])
    assert result.diverged == {label: [None] for label in laws}
    text = (ROOT / "examples" / "mimo_2x2.toml").read_text()
    assert "diverge at trial 1" in text and "one sample of delay, not the gain error" in text


# ---- InternalModel.from_reference: trend first, then the period -----------------------------------

def test_from_reference_removes_a_ramp_before_it_looks_for_the_period():
    t = np.arange(400)
    model = pilc.InternalModel.from_reference(np.sin(2 * np.pi * t / 40) + 0.01 * t)
    selection = model.selection
    # The period is refined by least squares within one sample of the autocorrelation peak; what is left of
    # the ramp after its removal shifts it by far less than a twentieth of a sample.
    assert abs(selection.period - 40.0) < 0.05 and selection.period_from == "autocorrelation"
    assert (selection.harmonics, selection.trend_order, selection.integrators) == (1, 1, 2)
    assert model.integrators == 2 and len(model.frequencies) == 1
    np.testing.assert_allclose(model.frequencies[0][0], 2 * np.pi / 40, rtol=0.05 / 40)
    text = str(selection)
    assert "period 40" in text and "a linear trend removed, 2 integrator(s)" in text
    assert "repeats only once a polynomial of order 1 is removed" in selection.why
    # D(z) annihilates the reference: the filtered reference vanishes after the filter's start-up.
    filtered = model.filter(np.sin(2 * np.pi * t / 40) + 0.01 * t)[model.degree:]
    assert np.max(np.abs(filtered)) < 1e-2  # the period is 40 within 0.05 samples: the residual stays small


def test_from_reference_says_when_a_trend_alone_holds_the_reference_and_when_integrators_fall_short():
    ramp = pilc.InternalModel.from_reference(0.01 * np.arange(100))
    assert ramp.selection.period_from == "trend" and ramp.integrators == 2 and len(ramp.frequencies) == 0
    t = np.arange(400)
    short = pilc.InternalModel.from_reference(np.sin(2 * np.pi * t / 40) + 0.01 * t, integrators=1)
    assert short.integrators == 1 and "cannot track a trend of order 1" in str(short.selection)


# ---- the API page, suggest, pilc.analysis, zoh's plant, the examples from any folder --------------

def test_the_package_page_lists_the_top_level_names_generated_from_all():
    """docs/api.md's list is kept in sync by tests/test_startup.py; the generated page of ``pilc`` lists them too."""
    import re

    # The package's page is generated from pilc.__all__ (docs/conf.py -> the autosummary template).
    import jinja2

    namespace = {"__file__": str(ROOT / "docs" / "conf.py")}
    exec(compile((ROOT / "docs" / "conf.py").read_text(), "docs/conf.py", "exec"), namespace)
    environment = jinja2.Environment()
    environment.filters["underline"] = lambda text, line="=": f"{text}\n{line * len(text)}"  # Sphinx's filters
    environment.filters["escape"] = str
    template = environment.from_string((ROOT / "docs" / "_templates" / "autosummary" / "module.rst").read_text())
    page = template.render(fullname="pilc", modules=[], **namespace["autosummary_context"])
    modules = {name for name in pilc.__all__ if isinstance(getattr(pilc, name), type(pilc))}
    rendered = re.findall(r"^   ([A-Za-z_]+)$", page, flags=re.M)
    assert rendered == [name for name in pilc.__all__ if name not in modules]


def test_suggest_prints_four_significant_digits():
    import control
    import re

    G = control.c2d(control.tf2ss(control.tf([1.2], [18, 9, 1])), 0.25)
    suggestion = pilc.PredictiveILC.suggest(G, pilc.InternalModel.constant(), settling_time=3.0)
    printed = dict(re.findall(r"^(\w+) = ([^:]+):", str(suggestion), flags=re.M))
    assert set(printed) == set(suggestion.parameters)
    for name, value in suggestion.parameters.items():
        digits = printed[name].replace(".", "").replace("-", "").lstrip("0")
        assert len(digits) <= 4, (name, printed[name])
        assert float(printed[name]) == pytest.approx(value, rel=5e-4)  # half a unit in the 4th digit
    assert printed["pole_radius"] != repr(suggestion.pole_radius)


def test_pilc_analysis_shows_its_public_names_not_its_imports():
    import pilc.analysis as analysis

    assert "np" not in dir(analysis) and "dataclass" not in dir(analysis)
    assert sorted(dir(analysis)) == sorted(analysis.__all__)


def test_zoh_shows_the_plant_with_a_gain_error_and_a_delay():
    assert "PerturbedPlant(model, gain_error=0.1, delay=1)" in pilc.zoh.__doc__
    assert "PerturbedPlant(model," in (ROOT / "docs" / "api.md").read_text()


def test_the_examples_are_found_from_any_folder(tmp_path, monkeypatch):
    from pilc.harness.files import examples_folder

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("PILC_EXAMPLES", raising=False)
    assert examples_folder() == ROOT / "examples"
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "dc_motor.toml").write_text((ROOT / "examples" / "dc_motor.toml").read_text())
    monkeypatch.setenv("PILC_EXAMPLES", str(tmp_path / "mine"))
    assert examples_folder() == tmp_path / "mine"


def test_the_readme_does_not_say_the_serial_law_learns_to_the_noise_floor():
    import re

    text = " ".join((ROOT / "README.md").read_text().split())
    serial = text[text.index("`pilc.SerialPredictiveILC` learns"):][:400]
    assert "grows from 0.087 to 2.21" in serial  # the run quoted in SERIAL above (trial 1 and trial 10)
    assert float(re.search(r"from (\S+) to", serial).group(1)) == pytest.approx(SERIAL[0], abs=5e-4)
    assert float(re.search(r"to (\d+\.\d+) in ten trials", serial).group(1)) == pytest.approx(SERIAL[-1], abs=5e-3)


def test_the_robot_phase_lead_figure_flags_by_the_same_rule():
    from pilc.studies.robot.figures import _phase_lead_figure
    from pilc.studies.reports import robot_noise_floor

    sweep = [{"gain": 0.5, "E": ROBUST_AT_FLOOR, "diverged": False, "spectral_radius": 1.02},
             {"gain": 2.0, "E": SERIAL, "diverged": False, "spectral_radius": 1.15}]
    figure = _phase_lead_figure(sweep, robot_noise_floor(1e-3, 221))
    legend = [text.get_text() for text in figure.axes[0].get_legend().get_texts()]
    assert legend == ["gain 0.5", "gain 2 (GROWS)"]
    figure.clear()


@pytest.mark.parametrize("record, expected", [
    ('{"url": "file:///home/me/pilc%20checkout", "dir_info": {}}', "/home/me/pilc checkout"),
    ('{"url": "https://example.org/pilc.tar.gz", "archive_info": {}}', None),  # not a local folder
    ('{"url": "file:///tmp/pilc-1.0.tar.gz", "archive_info": {}}', None),       # an archive, not a checkout
    ("not json", None),
])
def test_a_plain_install_finds_the_checkout_it_was_installed_from(monkeypatch, record, expected):
    """``pip install .`` records the folder (PEP 610 direct_url.json); examples_folder looks there."""
    from importlib import metadata

    from pilc.harness import files

    class Distribution:
        def read_text(self, name):
            assert name == "direct_url.json"
            return record

    monkeypatch.setattr(metadata, "distribution", lambda name: Distribution())
    found = files._installed_from()
    assert (None if found is None else str(found)) == expected
