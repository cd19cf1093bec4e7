"""Every example experiment file runs, and says what the docs say of it."""

import json
from pathlib import Path

import numpy as np
import pytest

import pilc
from pilc.cli.main import main
from pilc.harness.files import load_experiment
from pilc.studies import chemical, robot

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(capsys, name, *options):
    assert main(["run", str(EXAMPLES / name), "--json", *options]) == 0
    return json.loads(capsys.readouterr().out)


def test_every_example_is_a_valid_experiment():
    files = sorted(EXAMPLES.glob("*.toml"))
    assert {path.name for path in files} >= {"dc_motor.toml", "mimo_2x2.toml", "chemical.toml", "robot.toml"}
    for path in files:
        experiment = load_experiment(path)
        assert experiment.laws and experiment.reference.shape[0] > 10


def test_the_dc_motor_example_reduces_the_error_a_hundredfold_with_both_laws(capsys, tmp_path):
    """Acceptance: predictive ILC (suggested design) and norm-optimal ILC (normalised default weights)
    both bring E below 1% of the error without control (sum r^2) by trial 10."""
    payload = _run(capsys, "dc_motor.toml", "--out", str(tmp_path))
    experiment = load_experiment(EXAMPLES / "dc_motor.toml")
    uncontrolled = float(np.sum(experiment.reference**2))
    laws = {law["label"]: law for law in payload["laws"]}
    assert set(laws) == {"predictive", "norm_optimal"}
    for label in laws:
        assert laws[label]["E"][9] <= uncontrolled / 100, label
    assert laws["norm_optimal"]["law"]["Q"][0][0] > 1e3  # normalised: Q = 1 / g^2 with g the gain at 1 Hz
    assert (tmp_path / "summary.json").exists() and (tmp_path / "dc-motor.png").exists()
    assert pilc.load(tmp_path / "predictive_seed0.npz").E.shape == (10,)


def test_the_mimo_example_runs_every_law_on_both_seeds(capsys):
    payload = _run(capsys, "mimo_2x2.toml", "--trials", "4")
    assert payload["seeds"] == [0, 1]
    laws = {law["label"]: law for law in payload["laws"]}
    assert set(laws) == {"predictive", "norm_optimal", "serial", "tuned"}
    assert laws["tuned"]["diverged"] == [None, None]
    assert laws["tuned"]["E"][3] <= 0.05 * laws["tuned"]["E"][0]  # issue 21's target for this example
    assert laws["norm_optimal"]["E"][3] < laws["norm_optimal"]["E"][0]
    assert all(len(row) == 4 for law in laws.values() for row in law["E_per_seed"])


def test_the_chemical_file_is_the_chemical_study(capsys):
    payload = _run(capsys, "chemical.toml", "--trials", "3")
    study = chemical.run(3)
    for law in payload["laws"]:
        np.testing.assert_array_equal(law["E"], study[law["label"]].E)


def test_the_robot_file_is_the_robot_study(capsys):
    payload = _run(capsys, "robot.toml", "--trials", "2")
    runs, _ = robot.run(2)
    study = {run.label: run for run in runs}
    laws = {law["label"]: law for law in payload["laws"]}
    np.testing.assert_array_equal(laws["predictive"]["E"], study["predictive"].E)
    np.testing.assert_array_equal(laws["norm_optimal_Q100"]["E"], study["norm_optimal_Q100"].E)


def test_a_bad_file_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\ndt = 0.1\n[model]\ntf = { num = [1.0], den = [1.0, 1.0] }\n[reference]\nkind = "sine"\n'
                   'frequency = 1.0\nduration = 1.0\nspeed = 3\n[laws.p]\nkind = "norm_optimal"\n')
    assert main(["run", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "unknown key(s) ['speed']" in err and len(err.strip().splitlines()) == 1


def test_several_files_run_in_one_call_with_one_json_object(capsys, tmp_path):
    files = [str(EXAMPLES / "dc_motor.toml"), str(EXAMPLES / "mimo_2x2.toml")]
    assert main(["run", *files, "--trials", "2", "--json", "--out", str(tmp_path)]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert [run["case"] for run in payload["experiments"]] == ["dc-motor", "mimo-2x2"]
    single = _run(capsys, "mimo_2x2.toml", "--trials", "2")
    assert [law["E_per_seed"] for law in payload["experiments"][1]["laws"]] == [law["E_per_seed"] for law in single["laws"]]
    for name in ("dc-motor", "mimo-2x2"):
        assert (tmp_path / name / "summary.json").exists()


def test_several_files_are_all_read_before_the_first_run(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    assert main(["run", str(EXAMPLES / "dc_motor.toml"), str(bad), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "bad.toml" in captured.err
