"""The command line: every failure is one line on stderr with exit status 2, before any work (issue 11, kind 4)."""

import json
import textwrap

import pytest

import pilc.harness.experiment
from pilc.cli.main import main

WARNING_EXPERIMENT = textwrap.dedent(
    """
    name = "warns"
    dt = 0.25
    trials = 2
    [model]
    tf = { num = [1.2], den = [18.0, 9.0, 1.0] }
    [reference]
    kind = "sine"
    frequency = 0.02
    duration = 25.0
    [laws.short]
    kind = "predictive"
    internal_model = { integrators = 1 }
    a = 0.35
    N = 2
    Np = 6
    pole_radius = 0.2
    alpha = 1.1
    """
)


def _one_line_error(capsys, argv):
    status = main(argv)
    captured = capsys.readouterr()
    assert status == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pilc: error: "), captured.err
    assert captured.out == ""
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Fail loudly if an experiment or a study starts running."""

    def forbidden(*args, **kwargs):
        raise AssertionError("work started before the arguments were checked")

    monkeypatch.setattr(pilc.harness.experiment, "run_experiment", forbidden)
    monkeypatch.setattr("pilc.cli.main.run_experiment", forbidden, raising=False)
    monkeypatch.setattr("pilc.studies.chemical.run", forbidden)


def test_json_output_stays_one_object_when_the_run_warns(tmp_path, capsys):
    """With --json the warning (a PoleRadiusWarning here) goes to stderr and stdout is exactly one JSON object."""
    path = tmp_path / "warns.toml"
    path.write_text(WARNING_EXPERIMENT)
    assert main(["run", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    assert payload["case"] == "warns" and len(payload["laws"][0]["E"]) == 2
    assert "PoleRadiusWarning" in captured.err


@pytest.mark.parametrize("argv, pattern", [
    (["reproduce", "chemical", "--seed", "-1"], "argument --seed: must be an integer >= 0, got -1"),
    (["reproduce", "chemical", "--seed", "x"], "argument --seed: must be an integer >= 0, got 'x'"),
    (["compare", "robot", "--seeds", "1.5"], "argument --seeds: must be an integer >= 0, got '1.5'"),
    (["compare", "chemical", "--seeds", "5-1"], "argument --seeds: a seed range A-B needs A <= B"),
])
def test_bad_seeds_are_one_line(capsys, no_work, argv, pattern):
    assert pattern in _one_line_error(capsys, argv)


@pytest.mark.parametrize("argv, pattern", [
    (["reproduce", "chemical", "--mismatch-grid"], "unrecognized arguments: --mismatch-grid"),
    (["reproduce", "chemical", "--tables"], "unrecognized arguments: --tables"),
])
def test_options_of_another_case_are_rejected(capsys, no_work, argv, pattern):
    assert pattern in _one_line_error(capsys, argv)


@pytest.mark.parametrize("where", ["under_a_file", "is_a_file"])
def test_output_folder_is_checked_before_any_work(tmp_path, capsys, no_work, where):
    """An --out that cannot be a folder is an OSError turned into one line, before the study runs."""
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    out = blocker / "results" if where == "under_a_file" else blocker
    for argv in (["reproduce", "chemical", "--out", str(out)], ["reproduce", "chemical", "--json", "--out", str(out)]):
        line = _one_line_error(capsys, argv)
        assert "a_file" in line


@pytest.mark.parametrize("content, pattern", [
    ('name = "x"\ndt = 0.1\n[model]\ntf = { num = [1.0], den = [1.0, 1.0] }\n[reference]\nkind = "sine"\n'
     'frequency = 1.0\nduration = 2.0\n[laws.a]\nkind = "phase_lead"\ngain = "abc"\n', "gain"),
    ('name = "x"\ndt = "fast"\n', "dt"),
])
def test_pilc_errors_from_experiment_files_are_one_line(tmp_path, capsys, content, pattern):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    assert pattern in _one_line_error(capsys, ["run", str(path)])


def test_a_missing_file_is_one_line(tmp_path, capsys):
    assert "no such experiment file" in _one_line_error(capsys, ["run", str(tmp_path / "missing.toml")])


@pytest.mark.parametrize("argv, pattern", [
    (["reproduce", "robot", "--tables", "--json"], "--tables prints text tables; it does not combine with --json"),
    (["reproduce", "robot", "--mismatch-grid", "--tables"], "--mismatch-grid runs its own grid"),
])
def test_options_that_do_not_combine_are_rejected(capsys, no_work, argv, pattern):
    assert pattern in _one_line_error(capsys, argv)


def test_the_grid_refuses_out_before_creating_it(tmp_path, capsys, no_work):
    out = tmp_path / "grid_out"
    assert "--mismatch-grid runs its own grid" in _one_line_error(
        capsys, ["reproduce", "robot", "--mismatch-grid", "--out", str(out)])
    assert not out.exists()


def test_an_experiment_file_that_is_not_text_is_one_line(tmp_path, capsys):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\x00\x01\xff")
    assert "binary.toml: not a TOML file (not UTF-8 text" in _one_line_error(capsys, ["run", str(path)])


@pytest.mark.parametrize("options, pattern", [
    (["--on-watchdog", "abort"], "--on-watchdog acts when the tracking error passes --error-limit"),
    (["--fallback", "reference"], "--fallback is the input of a 'fallback' action, and no action here is one"),
])
def test_machine_fault_options_that_cannot_act_are_refused_before_the_plant_is_contacted(capsys, options, pattern):
    argv = ["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "1", *options]
    assert pattern in _one_line_error(capsys, argv)
