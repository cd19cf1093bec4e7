"""``pilc reproduce robot|chemical --input-limit U [--rate-limit DU]`` (docs/constraints.md)."""

import json

from pilc.cli.main import main


def test_robot_under_an_input_limit_prints_one_json_object_with_every_version(capsys):
    assert main(["reproduce", "robot", "--input-limit", "0.7", "--trials", "2", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["case"] == "robot" and payload["constraints"]["upper"] == [0.7]
    runs = {(r["label"], r["version"]): r for r in payload["runs"]}
    assert {("predictive", v) for v in ("saturated", "clipped", "constrained")} <= set(runs)
    assert ("predictive_serial", "saturated") in runs and ("predictive_serial", "constrained") not in runs
    for (label, version), run in runs.items():
        if version != "saturated":
            assert run["violation"] <= 1e-9, (label, version)
    assert runs[("predictive", "saturated")]["violation"] > 1.0  # the unaware law winds up
    assert payload["physical_limit"] > 0 and payload["physical_limit_active"] >= 0.2
    assert runs[("predictive", "constrained")]["qp"]["per"] == "step"


def test_chemical_under_a_rate_limit_prints_a_table_within_100_columns(capsys):
    assert main(["reproduce", "chemical", "--rate-limit", "0.2", "--trials", "2"]) == 0
    out = capsys.readouterr().out
    assert "physical limit E*" in out and "norm_optimal_R001" in out and "constrained" in out
    assert max(len(line) for line in out.splitlines()) <= 100


def test_limit_options_are_checked(capsys):
    assert main(["reproduce", "robot", "--input-limit", "-1"]) == 2
    assert "--input-limit: must be > 0" in capsys.readouterr().err
    assert main(["reproduce", "chemical", "--rate-limit", "nan"]) == 2
    assert "--rate-limit: must be finite" in capsys.readouterr().err
    assert main(["reproduce", "robot", "--input-limit", "0.7", "--tables"]) == 2
    assert "do not take --tables" in capsys.readouterr().err
    assert main(["reproduce", "chemical", "--input-limit", "1.3", "--out", "somewhere"]) == 2
    assert "do not take --out" in capsys.readouterr().err
