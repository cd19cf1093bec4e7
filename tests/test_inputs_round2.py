"""Bad input on the new surfaces (issue 22): no lost result, no hang, nothing silent, no raw traceback.

One test (or one parametrised case) per example of the issue, each asserting
the exception class and a message naming the parameter, or that the input
now runs correctly.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pilc
from pilc import _validation
from pilc.cli import _args
from pilc.cli.main import INTERNAL_ERROR, main
from pilc.errors import PilcError, PilcFileError, PilcTypeError, PilcValueError

SRC = str(Path(pilc.__file__).resolve().parents[1])

GOOD = textwrap.dedent(
    """
    name = "{name}"
    dt = 0.1
    trials = 2
    [model]
    tf = {{num = [1], den = [1, 1]}}
    [reference]
    kind = "sine"
    duration = 1.5
    frequency = 0.5
    [laws.{label}]
    kind = "{kind}"
    gain = 0.5
    lead = 1
    """
)


def _write(folder, stem, name="good", label="pl", kind="phase_lead", extra=""):
    path = Path(folder) / f"{stem}.toml"
    path.write_text(GOOD.format(name=name, label=label, kind=kind) + extra)
    return path


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*") if p.is_file())


def _one_line_error(capsys, argv):
    status = main([str(a) for a in argv])
    captured = capsys.readouterr()
    assert status == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pilc: error: "), captured.err
    return lines[0]


# ------------------------------------------------------------------ file names
@pytest.mark.parametrize("bad, problem", [
    ("../good/pl", "path separator"), ("a\\b", "path separator"), ("/abs", "path separator"),
    ("..", "starts with '.'"), (".hidden", "starts with '.'"), ("", "empty"), ("nul\x00", "control"),
    ("tab\tname", "control"), (" padded", "space"), ("x" * 101, "bytes long"), ("é" * 51, "bytes long"),
])
def test_file_names_are_checked_in_one_place(bad, problem):
    with pytest.raises(PilcValueError, match="law label") as info:
        _validation.as_file_name(bad, "law label")
    assert problem in str(info.value)


@pytest.mark.parametrize("good", ["pl", "predictive (a=0.5)", "x" * 100, "é" * 50, "a..b", "norm-optimal_2"])
def test_ordinary_names_pass_unchanged(good):
    assert _validation.as_file_name(good, "law label") == good


def test_a_name_that_is_not_a_string_is_a_type_error():
    with pytest.raises(PilcTypeError, match="experiment name must be a string"):
        _validation.as_file_name(3, "experiment name")


def _model():
    return (np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), 0.1)


def test_an_experiment_refuses_labels_and_names_that_leave_the_folder():
    spec = pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})
    with pytest.raises(PilcValueError, match="law label '../good/pl'"):
        pilc.Experiment("x", _model(), _model(), np.ones(10), {"../good/pl": spec})
    with pytest.raises(PilcValueError, match="experiment name '../../escaped'"):
        pilc.Experiment("../../escaped", _model(), _model(), np.ones(10), {"pl": spec})


def test_a_label_with_a_separator_in_a_file_writes_nothing(tmp_path, capsys):
    path = _write(tmp_path, "over", label='"../good/pl"')
    (tmp_path / "good").mkdir()
    before = _files(tmp_path)
    line = _one_line_error(capsys, ["run", path, "--out", tmp_path / "runs" / "other"])
    assert "law label '../good/pl'" in line and "over.toml" in line
    assert _files(tmp_path) == before


def test_an_escaping_experiment_name_is_refused(tmp_path, capsys):
    path = _write(tmp_path, "esc", name="../../escaped")
    line = _one_line_error(capsys, ["run", path, _write(tmp_path, "other", name="other"), "--out", tmp_path / "out"])
    assert "experiment name '../../escaped'" in line
    assert not (tmp_path / "out").exists() and not (tmp_path.parent / "escaped").exists()


def test_an_existing_result_is_replaced_only_with_overwrite(tmp_path, capsys):
    path = _write(tmp_path, "good")
    out = tmp_path / "runs"
    assert main(["run", str(path), "--out", str(out)]) == 0
    capsys.readouterr()
    written = {name: (out / name).read_bytes() for name in ("pl_seed0.npz", "summary.json")}
    path.write_text(path.read_text().replace("gain = 0.5", "gain = 0.25"))
    line = _one_line_error(capsys, ["run", path, "--out", out])
    assert "pl_seed0.npz" in line and "--overwrite" in line
    assert {name: (out / name).read_bytes() for name in written} == written
    assert main(["run", str(path), "--out", str(out), "--overwrite"]) == 0
    assert (out / "pl_seed0.npz").read_bytes() != written["pl_seed0.npz"]  # the new gain's run replaced it


def test_several_files_are_all_built_before_the_first_run(tmp_path, capsys):
    good = _write(tmp_path, "good")
    bad = _write(tmp_path, "bad", name="bad", kind="no_such_kind")
    line = _one_line_error(capsys, ["run", good, bad, "--out", tmp_path / "out"])
    assert "bad.toml [laws.pl]" in line and "no_such_kind" in line
    assert not (tmp_path / "out").exists() or _files(tmp_path / "out") == []


def test_two_files_that_would_write_the_same_file_are_refused(tmp_path, capsys):
    extra = '\n[output]\nfolder = "shared"\n'
    first = _write(tmp_path, "x", name="x", extra=extra)
    second = _write(tmp_path, "y", name="y", extra=extra)
    line = _one_line_error(capsys, ["run", first, second])
    assert "would be written by both" in line and "pl_seed0.npz" in line
    assert not (tmp_path / "shared").exists()


# ------------------------------------------------------------------ hangs
def test_nan_in_a_transfer_function_is_refused_before_slycot():
    """``zoh(tf([nan], [1, 1]))`` hung inside slycot; run in a child so a regression fails instead of hanging."""
    code = ("import control, numpy as np, pilc\n"
            "for system in (control.tf([np.nan], [1, 1]), control.tf([1], [1, np.inf]),\n"
            "               control.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]])):\n"
            "    try:\n        pilc.zoh(system, 0.1)\n    except pilc.errors.PilcValueError as exc:\n"
            "        print(exc)\n")
    env = {**os.environ, "PYTHONPATH": SRC}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    lines = done.stdout.strip().splitlines()
    assert lines == ["system num must be finite (no NaN or inf), got [nan]",
                     "system den must be finite (no NaN or inf), got [1.0, inf]",
                     "system.A must be finite (no NaN or inf)"], done.stderr


def test_a_nan_in_a_file_model_names_the_key_not_dt(tmp_path):
    path = _write(tmp_path, "nan")
    path.write_text(path.read_text().replace("num = [1]", "num = [nan]"))
    with pytest.raises(PilcValueError, match=r"\[model\] tf.num must be finite"):
        pilc.load_experiment(path)
    path.write_text(GOOD.format(name="n", label="pl", kind="phase_lead").replace(
        "tf = {num = [1], den = [1, 1]}", "ss = {A = [[nan]], B = [[1]], C = [[1]]}"))
    with pytest.raises(PilcValueError, match=r"ss.A must be finite"):
        pilc.load_experiment(path)


@pytest.mark.parametrize("text, message", [
    ("delay=0:1:100000000", "COUNT is 100000000, above pilc's limit of 10000"),
    ("delay=[" + ",".join(str(i) for i in range(10001)) + "]", None),
])
def test_sweep_axis_sizes_are_limited_before_work(text, message):
    from pilc.sweeps.axes import make_axes, parse_axis

    if message is not None:
        with pytest.raises(PilcValueError, match=message):
            parse_axis(text)
        return
    name, values = parse_axis(text)
    experiment = pilc.Experiment("x", _model(), _model(), np.ones(10),
                                 {"pl": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})})
    with pytest.raises(PilcValueError, match="sweep axis 'delay': the number of values is 10001"):
        make_axes(experiment, {name: values})


def test_a_grid_beyond_the_cell_limit_is_refused_before_any_value_is_tried(monkeypatch):
    from pilc.sweeps import axes as axes_module

    def no_work(*args, **kwargs):
        raise AssertionError("a value was tried before the grid size was checked")

    monkeypatch.setattr(axes_module, "_check_values", no_work)
    experiment = pilc.Experiment("x", _model(), _model(), np.ones(10),
                                 {"pl": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})})
    axes = {"delay": list(range(3000)), "gain_error": [i / 3000 for i in range(3000)]}
    with pytest.raises(PilcValueError, match="has 9000000 cells.*above pilc's limit of 1000000"):
        axes_module.make_axes(experiment, axes)


def test_uncertainty_delay_ranges_are_limited():
    from pilc.robust import Uncertainty

    with pytest.raises(PilcValueError, match="largest delay .* is 1000000000000, above pilc's limit of 10000"):
        Uncertainty(delay=(0, 10**12))
    with pytest.raises(PilcValueError, match="the number of delays is 5001, above pilc's limit of 1000"):
        Uncertainty(delay=(0, 5000))
    assert Uncertainty(delay=(3, 1002)).delays[-1] == 1002


def test_seed_counts_are_limited_in_files_and_on_the_command_line(tmp_path, capsys):
    path = _write(tmp_path, "s", extra="")
    path.write_text(path.read_text().replace("trials = 2", 'trials = 2\nseeds = "0-99999999999"'))
    with pytest.raises(PilcValueError, match="number of seeds is 100000000000, above pilc's limit of 100000"):
        pilc.load_experiment(path)
    line = _one_line_error(capsys, ["run", _write(tmp_path, "g"), "--seeds", "0-999999999"])
    assert "at most 100000 seeds" in line
    assert _args.MAX_SEEDS == _validation.MAX_SEEDS


# ------------------------------------------------------------------ silent
def test_a_string_boolean_is_refused(tmp_path):
    path = _write(tmp_path, "d")
    path.write_text(path.read_text().replace("[model]\n", '[model]\ndiscrete = "no"\n'))
    with pytest.raises(PilcTypeError, match=r"\[model\] discrete must be true or false, got 'no'"):
        pilc.load_experiment(path)


def test_duplicate_seeds_are_refused_by_run_as_by_sweep(tmp_path):
    path = _write(tmp_path, "dup")
    path.write_text(path.read_text().replace("trials = 2", "trials = 2\nseeds = [1, 1]"))
    with pytest.raises(PilcValueError, match=r"seeds must be distinct.*\[1\]"):
        pilc.load_experiment(path)


@pytest.mark.parametrize("suffix", [".npy", ".csv"])
def test_a_complex_or_broken_signal_file_is_refused(tmp_path, suffix):
    data = tmp_path / f"r{suffix}"
    if suffix == ".npy":
        np.save(data, np.exp(1j * np.linspace(0, 1, 16)))
        match = "must be real, got complex values"
    else:
        data.write_text("1,2\n3\n")
        match = "cannot be read as a signal"
    path = _write(tmp_path, "f")
    text = path.read_text().replace('kind = "sine"\nduration = 1.5\nfrequency = 0.5', f'kind = "file"\npath = "{data.name}"')
    path.write_text(text)
    with pytest.raises(PilcError, match=match):
        pilc.load_experiment(path)


def _tampered(tmp_path, change):
    """A saved result with one array replaced (``change(arrays) -> arrays``), attributes kept."""
    from pilc.results.io import _ARRAYS

    result = pilc.simulate_trials(pilc.DiscreteModel(*_model()), pilc.PhaseLeadILC(0.5, 1, channels=1),
                                  np.ones(8), 2)
    path = tmp_path / "r.npz"
    result.save(path)
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays.update(change({name: arrays[name] for name in _ARRAYS}))
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("change, message", [
    (lambda a: {"outputs": np.where(np.arange(a["outputs"].size).reshape(a["outputs"].shape) == 3, np.inf, a["outputs"])},
     "'outputs' holds inf, but the run is not flagged"),
    (lambda a: {"inputs": np.full_like(a["inputs"], -np.inf)}, "'inputs' holds inf"),
    (lambda a: {"reference": np.full_like(a["reference"], np.nan)}, "'reference' holds NaN or inf"),
    (lambda a: {"reference": a["reference"] + 1j}, "must be real, got complex"),
    (lambda a: {"true_outputs": a["true_outputs"][:, :-1]}, "mismatched shapes"),
    (lambda a: {"reference": a["reference"][:, 0]}, "reference \\(time, output\\)"),
])
def test_load_refuses_non_finite_complex_and_mismatched_arrays(tmp_path, change, message):
    path = _tampered(tmp_path, change)
    with pytest.raises(PilcValueError, match=message):
        pilc.load(path)


def test_load_keeps_nan_as_a_missing_sample(tmp_path):
    """A machine's log stores NaN where it has no sample (no noise-free output, an aborted trial)."""
    path = _tampered(tmp_path, lambda a: {"true_outputs": np.full_like(a["true_outputs"], np.nan)})
    assert np.all(np.isnan(pilc.load(path).true_outputs))


def test_load_still_reads_an_untouched_result(tmp_path):
    path = _tampered(tmp_path, lambda arrays: {})
    loaded = pilc.load(path)
    assert loaded.outputs.shape == (2, 8, 1) and np.all(np.isfinite(loaded.E))


def test_identification_refuses_data_without_excitation():
    from pilc.robust import identify

    with pytest.raises(PilcValueError, match="not persistently exciting of order n_lags=60.*rank 1"):
        identify(np.ones((221, 1)), np.ones((221, 1)))
    with pytest.raises(PilcValueError, match="rank 0"):
        identify(np.zeros((221, 1)), np.zeros((221, 1)))
    repeated = np.random.default_rng(0).normal(size=(221, 1))
    with pytest.raises(PilcValueError, match="not persistently exciting"):  # the second input copies the first
        identify(np.hstack([repeated, repeated]), np.hstack([repeated, repeated]), n_lags=20)


def test_identification_accepts_a_random_input():
    from pilc.robust import identify

    rng = np.random.default_rng(1)
    u = rng.normal(size=(300, 1))
    model = pilc.DiscreteModel(np.array([[0.8, 0.1], [0.0, 0.5]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    y = pilc.lti.models.forced_response(model, u)
    found = identify(u, y, n_lags=30, orders=(2, 3))
    assert found.order in (2, 3)


# ------------------------------------------------------------------ misleading
def test_huge_noise_and_disturbance_and_tiny_quantisation_are_named():
    spec = {"pl": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})}
    with pytest.raises(PilcValueError, match="noise_std must be at most .* got 1e\\+308"):
        pilc.Experiment("x", _model(), _model(), np.ones(10), spec, noise_std=1e308)
    with pytest.raises(PilcValueError, match="output_disturbance must be at most .* got 1e\\+300"):
        pilc.Experiment("x", _model(), _model(), np.ones(10), spec, output_disturbance=np.full(10, 1e300))
    with pytest.raises(PilcValueError, match="quantisation must be 0 \\(none\\) or a step of at least 1e-150"):
        pilc.PerturbedPlant(pilc.DiscreteModel(*_model()), quantisation=1e-320)
    pilc.Experiment("x", _model(), _model(), np.ones(10), spec, noise_std=1e100)  # large but representable


def test_a_robust_design_file_is_relative_to_the_experiment_file(tmp_path, monkeypatch):
    folder = tmp_path / "experiments"
    folder.mkdir()
    path = _write(folder, "r")
    path.write_text(path.read_text().replace('kind = "phase_lead"\ngain = 0.5\nlead = 1',
                                             'kind = "robust"\ndesign = "design.json"'))
    monkeypatch.chdir(tmp_path)
    experiment = pilc.load_experiment(path.relative_to(tmp_path))
    assert Path(experiment.laws["pl"].parameters["design"]).resolve() == (folder / "design.json").resolve()
    experiment = pilc.load_experiment(path)
    assert experiment.laws["pl"].parameters["design"] == str(folder / "design.json")


# ------------------------------------------------------------------ raw
@pytest.mark.parametrize("model, message", [
    ('tf = {num = "x", den = [1, 1]}', "tf.num must be a list of real coefficients"),
    ("tf = {num = [1], den = []}", "tf.den must hold at least one coefficient"),
    ("tf = {num = [1], den = [0, 0]}", "tf.den must not be all zeros"),
    ("tf = {num = [1, 2, 3], den = [1, 1]}", "must be proper"),
    ('tf = {num = ["a"], den = [1, 1]}', "tf.num must be a list of real coefficients"),
    ("ss = {A = [[1, 2], [3]], B = [[1], [1]], C = [[1, 0]]}", "ss.A must be a rectangular matrix"),
    ("ss = {A = [[1, 2]], B = [[1]], C = [[1, 0]]}", "A must be n x n"),
    ("ss = {A = [[0.5]], B = [[1], [1]], C = [[1]]}", "A must be n x n"),
    ('npz = "missing.npz"', "no such file"),
    ('npz = "garbage.npz"', "cannot be read as .npz"),
    ('npz = "partial.npz"', "has no array\\(s\\) \\['C'\\]"),
])
def test_model_tables_are_checked_by_pilc_not_python_control(tmp_path, model, message):
    (tmp_path / "garbage.npz").write_bytes(b"not a zip archive at all")
    np.savez(tmp_path / "partial.npz", A=np.eye(1), B=np.ones((1, 1)))
    path = _write(tmp_path, "m")
    path.write_text(path.read_text().replace("tf = {num = [1], den = [1, 1]}", model))
    with pytest.raises(PilcError, match=message):
        pilc.load_experiment(path)


def test_deep_nesting_is_a_clear_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("dt = 0.1\nx = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(PilcValueError, match="nested too deeply"):
        pilc.load_experiment(path)


def test_a_bug_prints_a_traceback_and_asks_for_a_report(tmp_path, capsys, monkeypatch):
    import pilc.harness.files

    def broken(*args, **kwargs):
        raise ZeroDivisionError("simulated bug")

    monkeypatch.setattr(pilc.harness.files, "read_experiment", broken)
    assert main(["run", str(_write(tmp_path, "g"))]) == INTERNAL_ERROR
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: simulated bug" in err
    assert err.strip().splitlines()[-1].startswith("pilc: internal error: this is a bug in pilc")


def test_a_multi_line_message_is_one_line(capsys):
    assert _args.fail("first\n  second\n") == 2
    assert capsys.readouterr().err == "pilc: error: first; second\n"


# ------------------------------------------------------------------ resume
def _sweep_file(tmp_path):
    path = _write(tmp_path, "sweep")
    return path


@pytest.fixture
def small_sweep(tmp_path):
    pytest.importorskip("xarray")
    from pilc.sweeps.run import sweep

    path = _sweep_file(tmp_path)
    store = tmp_path / "out.nc"
    sweep(pilc.load_experiment(path), axes={"gain_error": [0, 0.1]}, store=store, executor="serial", progress=False)
    return sweep, path, store


def test_a_sweep_resumes_when_the_path_and_values_are_spelled_differently(small_sweep, tmp_path, monkeypatch):
    sweep, path, store = small_sweep
    monkeypatch.chdir(tmp_path)
    relative = Path(os.path.relpath(path, tmp_path))
    again = sweep(pilc.load_experiment(relative), axes={"gain_error": [0.0, 0.1]}, store=store, executor="serial",
                  progress=False)
    assert again.attrs["last_session_runs"] == 0 and again.attrs["last_session_resumed_runs"] == 2


def test_a_failed_resume_releases_its_lock(small_sweep, tmp_path):
    sweep, path, store = small_sweep
    other = pilc.load_experiment(path).with_changes(n_trials=3)
    with pytest.raises(PilcValueError, match="holds a different sweep"):
        sweep(other, axes={"delay": [0, 1]}, store=store, executor="serial", progress=False)
    assert not (tmp_path / "out.nc.parts").exists()
    store.unlink()
    fresh = sweep(other, axes={"delay": [0, 1]}, store=store, resume=False, executor="serial", progress=False)
    assert int(fresh["done"].sum()) == 2


def test_the_fingerprint_treats_whole_floats_as_integers():
    from pilc.sweeps.plan import _normalised

    assert _normalised({"a": [0, 1.0, 2.5, True], "b": {"c": np.int64(3)}}) == {"a": [0, 1, 2.5, True], "b": {"c": 3}}
    assert json.dumps(_normalised([0.0])) == json.dumps(_normalised([0]))


# ------------------------------------------------------------------ what the survey found
def test_sweep_axes_are_checked_like_the_fields_they_change():
    from pilc.sweeps.axes import make_axes, parse_axis

    with pytest.raises(PilcValueError, match="axis 'delay': a JSON value must be a non-empty list"):
        parse_axis("delay=[]")
    with pytest.raises(PilcValueError, match="axis 'delay': values must be finite, got 'nan'"):
        parse_axis("delay=1,nan")
    experiment = pilc.Experiment("x", _model(), _model(), np.ones(10),
                                 {"pl": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})})
    with pytest.raises(PilcValueError, match="sweep axis 'noise_std', value 1e\\+308: noise_std must be at most"):
        make_axes(experiment, {"noise_std": [0.1, 1e308]})


def test_plot_sweep_names_a_bad_at(tmp_path, capsys):
    pytest.importorskip("xarray")
    line = _one_line_error(capsys, ["plot-sweep", tmp_path / "none.nc", "--at", "x"])
    assert line.startswith("pilc: error: --at 'x':")


@pytest.mark.parametrize("attributes, message", [
    ({"dt": "x"}, "stored dt must be a number of seconds"),
    ({"dt": -1.0}, "stored dt must be a positive number"),
    ({"metadata": "{"}, "stored metadata is not JSON"),
    ({"metadata": "[1]"}, "stored metadata must be a JSON object"),
])
def test_load_names_the_attribute_it_cannot_use(tmp_path, attributes, message):
    path = _tampered(tmp_path, lambda arrays: {})
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    stored = json.loads(str(arrays["attributes"]))
    arrays["attributes"] = np.array(json.dumps({**stored, **attributes}))
    np.savez(path, **arrays)
    with pytest.raises(PilcValueError, match=message):
        pilc.load(path)


def test_load_names_an_array_it_cannot_read(tmp_path):
    path = _tampered(tmp_path, lambda arrays: {})
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["outputs"] = np.array([None, {"a": 1}], dtype=object)
    np.savez(path, **arrays)
    with pytest.raises(PilcValueError, match="stored 'outputs' cannot be read"):
        pilc.load(path)
    path.write_bytes(b"")
    with pytest.raises(PilcValueError, match="not a result written by pilc"):
        pilc.load(path)


def test_a_phase_lead_law_is_checked_against_the_experiment_when_built():
    model = _model()

    def build(**parameters):
        spec = pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1, **parameters})
        return pilc.Experiment("x", model, model, np.ones(10), {"pl": spec}).build("pl", 0)

    with pytest.raises(PilcValueError, match="lead must be less than the trial's 10 samples.*got 100000000"):
        build(lead=100_000_000)
    with pytest.raises(PilcValueError, match="gain as a matrix must be m_u x m_y = 1 x 1.*got shape \\(1, 2\\)"):
        build(gain=[[1.0, 2.0]])
    assert build(lead=9).lead == 9


def _constraints():
    return pilc.InputConstraints(-1, 1)


@pytest.mark.parametrize("u", [[[np.nan], [2.0]], [[np.nan]], [[0.0], [np.nan], [0.0]], [[np.inf]], [[-np.inf]]])
def test_a_non_finite_input_violates_the_constraints(u):
    assert _constraints().violation(u) == np.inf


def test_a_finite_input_keeps_its_violation():
    assert _constraints().violation([[0.5], [1.25], [-3.0]]) == pytest.approx(2.0)


def test_an_input_limit_pair_with_a_wrong_type_names_input_limits():
    import control

    model = pilc.zoh(control.tf([1.0], [1.0, 1.0]), 0.1)
    with pytest.raises(pilc.errors.PilcTypeError, match=r"^input_limits \(lower, upper\): lower must be a real array"):
        pilc.PerturbedPlant(model, input_limits=["a", 1])
