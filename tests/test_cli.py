"""The command line (`pilc reproduce chemical`)."""

import json

import pytest

from pilc.cli import main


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
    assert "double_integrator" in out and "ratio" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"figure{i}.png" for i in range(1, 7)]


def test_bad_trial_count_is_rejected(capsys):
    assert main(["reproduce", "chemical", "--trials", "0"]) == 2
    err = capsys.readouterr().err
    assert "--trials" in err and len(err.strip().splitlines()) == 1
