"""``pilc export``: a case's law as C from the command line (the generated code itself: tests/test_export.py)."""

import json

import numpy as np
import pytest

from pilc.cli.main import main
from pilc.export.native import c_compiler, compile_c

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler (cc or $CC)")


@needs_cc
def test_export_writes_a_header_source_and_feedforward_that_compile(tmp_path, capsys):
    assert main(["export", "robot", "--law", "robust", "--c", str(tmp_path / "out"), "--name", "arm", "--json"]) == 0
    written = json.loads(capsys.readouterr().out)
    assert (written["NU"], written["NY"], written["T"], written["kind"]) == (2, 2, 221, "RobustPredictiveILC")
    feedforward = np.loadtxt(written["feedforward"], delimiter=",", ndmin=2)
    assert feedforward.shape == (written["T"], written["NFF"]) and written["feedforward_nonzero"]
    compile_c([written["source"]], tmp_path / "arm.o", extra=["-c"])
    header = (tmp_path / "out" / "arm.h").read_text()
    assert "#define arm_T 221\n" in header and "void arm_step(arm_state *s, const double *y" in header


@needs_cc
def test_export_float_from_an_experiment_file(tmp_path, capsys):
    assert main(["export", "examples/machine/first_order.toml", "--c", str(tmp_path), "--float",
                 "--input-limits", "-2", "1.5"]) == 0
    line = capsys.readouterr().out
    assert "first-order, law norm_optimal (NormOptimalILC)" in line and "float" in line
    assert "const float *feedforward" in (tmp_path / "pilc.h").read_text()
    source = (tmp_path / "pilc.c").read_text()
    assert f"u[0] > {float(1.5).hex()}f" in source and f"u[0] < {float(-2).hex()}f" in source
    assert main(["export", "robot", "--c", str(tmp_path / "new"), "--input-limits", "1", "-1"]) == 2
    assert "lower must be below upper" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()  # refused before any work


def test_a_bad_prefix_or_law_label_is_one_line_and_status_2(tmp_path, capsys):
    assert main(["export", "robot", "--c", str(tmp_path), "--name", "static"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "cannot prefix the C identifiers" in error
    assert main(["export", "robot", "--c", str(tmp_path), "--law", "nope"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "law must be one of" in error
    assert not list(tmp_path.iterdir())
