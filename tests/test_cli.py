"""The command line (`pilc reproduce chemical`)."""

import json

import pytest

from pilc.cli.main import main


def test_reproduce_chemical_json_prints_exactly_one_object(capsys):
    main(["reproduce", "chemical", "--trials", "3", "--json"])
    out = capsys.readouterr().out
    payload = json.loads(out)
    assert payload["case"] == "chemical"
    labels = {run["label"]: run for run in payload["runs"]}
    assert set(labels) == {"double_integrator", "single_integrator"}
    assert labels["double_integrator"]["integrators"] == 2
    assert labels["single_integrator"]["integrators"] == 1
    for run in payload["runs"]:
        assert len(run["E"]) == 3 and all(e > 0 for e in run["E"])


def test_reproduce_chemical_table_and_figures(tmp_path, capsys):
    main(["reproduce", "chemical", "--trials", "2", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "D2 pilc" in out and "D2 paper" in out and "ratio" in out and "RECONSTRUCTION" in out
    expected = sorted(f"figure{i}.{suffix}" for i in range(1, 7) for suffix in ("png", "svg"))
    assert sorted(p.name for p in tmp_path.iterdir()) == expected


@pytest.mark.parametrize("command", [["reproduce", "chemical"], ["reproduce", "chemical", "--disturbance", "input"],
                                     ["compare", "chemical"]])
def test_tables_fit_in_100_columns(command, capsys):
    """Acceptance: no line of `pilc reproduce chemical` or `pilc compare chemical` is longer than 100."""
    assert main(command) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) > 8
    assert max(len(line) for line in lines) <= 100


def test_compare_chemical_names_the_three_way_tie_at_trial_one(capsys):
    """Trial 1 of the warm-start and serial laws is the paper's law: a tie, reported as one."""
    main(["compare", "chemical", "--trials", "3"])
    out = capsys.readouterr().out
    tie = out[out.index("best at trial 1"):].split("best at trial 3")[0]
    assert "3-way tie" in tie
    for label in ("predictive_double_integrator", "predictive_warm_start", "predictive_serial"):
        assert label in tie


def test_reproduce_chemical_json_names_the_reading(capsys):
    main(["reproduce", "chemical", "--trials", "2", "--json", "--disturbance", "output"])
    payload = json.loads(capsys.readouterr().out)
    assert payload["disturbance"] == "output" and payload["fitted"] == []


def test_disturbance_is_rejected_for_the_robot_comparison(capsys, tmp_path):
    out = tmp_path / "never"
    assert main(["compare", "robot", "--disturbance", "input", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "chemical study only" in err and "'robot'" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # rejected before any work


def test_bad_trial_count_is_rejected(capsys):
    assert main(["reproduce", "chemical", "--trials", "0"]) == 2
    err = capsys.readouterr().err
    assert "--trials" in err and len(err.strip().splitlines()) == 1
