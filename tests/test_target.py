"""The reference target (examples/target/target.c) and ``pilc machine run --mode trial`` against it.

The target is built with the system's C compiler from the chemical study's
generated controller and its plant (pilc.export.plant_to_c); it runs every
trial at its own clock. The campaign's E must equal pilc.simulate_trials on
the same plant: the two compute the same loop in another order of the
products (C sums vs the engine's modal kernel), well inside 1e-9 relative
(tests/test_export.py measures the controller's share: 3e-13).
"""

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

import pilc
from pilc.export import to_c
from pilc.export.native import c_compiler, compile_c
from pilc.export.plant_c import plant_to_c
from pilc.machine.cases import load_case

TARGET = Path(__file__).resolve().parents[1] / "examples" / "target" / "target.c"
needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler (cc or $CC)")


def build_target(case, folder):
    """The target program for ``case``'s main law and plant, built in ``folder``."""
    reference = case.reference
    to_c(case.law(), folder, n_samples=reference.shape[0])
    plant_to_c(case.experiment.plant, folder)
    return compile_c([TARGET, folder / "pilc.c"], folder / "target", extra=[f"-I{folder}", f"-I{TARGET.parent}", "-lm"])


class running:
    """The target as a subprocess on a free loopback port; stopped (by its pid) on exit."""

    def __init__(self, program, dt, *options):
        self.process = subprocess.Popen([str(program), "0", repr(dt), *options], stderr=subprocess.PIPE, text=True)
        line = self.process.stderr.readline()
        match = re.search(r"udp://127\.0\.0\.1:(\d+)", line)
        if not match:
            self.process.kill()
            raise RuntimeError(f"the target did not start: {line!r}")
        self.port = int(match[1])

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.process.kill()
        self.process.wait()


@pytest.fixture(scope="module")
def chemical_target(tmp_path_factory):
    if c_compiler() is None:
        pytest.skip("no C compiler (cc or $CC)")
    case = load_case("chemical")
    return case, build_target(case, tmp_path_factory.mktemp("target"))


@needs_cc
def test_a_trial_level_campaign_on_the_target_equals_simulate_trials(chemical_target, tmp_path):
    from pilc.machine.runner import run_trials
    from pilc.machine.trial_mode import UDPTargetIO

    case, program = chemical_target
    n_trials = 4
    expected = pilc.simulate_trials(case.experiment.plant, case.law(), case.reference, n_trials)
    with running(program, 0.0005) as target, UDPTargetIO("127.0.0.1", target.port, timeout=0.5) as io:
        assert io.target().n_feedforward == 1
        result = run_trials(io, case.law(), case.reference, n_trials, 0.0, log=tmp_path / "log")
    assert result.status == "completed" and result.completed == n_trials
    relative = np.max(np.abs(result.E - expected.E) / expected.E)
    print(f"\ntrial-level target vs simulate_trials: E relative {relative:.3g} over {n_trials} trials")
    assert relative <= 1e-9
    assert expected.E[-1] < expected.E[0]  # it learned: the comparison covers the learning between trials


@needs_cc
def test_a_fault_found_in_the_targets_record_is_not_learned_from(chemical_target):
    from pilc.machine.faults import FaultPolicy
    from pilc.machine.runner import run_trials
    from pilc.machine.trial_mode import UDPTargetIO

    case, program = chemical_target
    bound = 0.5 * np.max(np.abs(case.reference))  # the first trial's output passes it (it tracks r)
    policy = FaultPolicy(output_range=(-bound, bound), learn_from_faulty=False)
    with running(program, 0.0002) as target, UDPTargetIO("127.0.0.1", target.port, timeout=0.5) as io:
        result = run_trials(io, case.law(), case.reference, 2, 0.0, policy=policy)
    assert result.to_dict()["learned"] == [False, False]
    assert all(fault.kind == "range" for fault in result.faults)
    assert result.E[0] == result.E[1]  # nothing learned: the second trial is the first again, bit for bit


@needs_cc
def test_machine_run_mode_trial_resumes_and_refuses_another_controller(chemical_target, tmp_path, capsys):
    import json

    from pilc.cli.main import main

    case, program = chemical_target
    expected = pilc.simulate_trials(case.experiment.plant, case.law(), case.reference, 3).E
    with running(program, 0.0005) as target:
        url = f"udp://127.0.0.1:{target.port}"
        assert main(["machine", "run", "chemical", "--plant", url, "--mode", "trial", "--trials", "2",
                     "--log", str(tmp_path / "log"), "--json"]) == 0
        first = json.loads(capsys.readouterr().out)
        assert main(["machine", "run", "chemical", "--plant", url, "--mode", "trial", "--trials", "3",
                     "--log", str(tmp_path / "log"), "--resume", "--json"]) == 0
        resumed = json.loads(capsys.readouterr().out)
        np.testing.assert_allclose(resumed["E"], expected, rtol=1e-9)
        assert resumed["E"][:2] == first["E"]
        # The target holds the double integrator's controller; the single integrator's is another one.
        assert main(["machine", "run", "chemical", "--law", "single_integrator", "--plant", url, "--mode",
                     "trial", "--trials", "1"]) != 0
        assert "is not the exported one" in capsys.readouterr().err


@needs_cc
def test_with_a_key_every_datagram_is_tagged_and_a_wrong_key_gets_nothing(chemical_target, tmp_path):
    import os
    import secrets

    from pilc.errors import PlantNotAnsweringError, PlantProtocolError
    from pilc.machine import protocol
    from pilc.machine.runner import run_trials
    from pilc.machine.trial_mode import UDPTargetIO

    case, program = chemical_target
    key_file = tmp_path / "target.key"
    key_file.write_text(secrets.token_hex(32) + "\n")
    os.chmod(key_file, 0o600)
    key = protocol.load_key(key_file)
    expected = pilc.simulate_trials(case.experiment.plant, case.law(), case.reference, 2).E
    with running(program, 0.0002, f"key={key_file}") as target:
        with UDPTargetIO("127.0.0.1", target.port, timeout=0.5, key=key) as io:
            result = run_trials(io, case.law(), case.reference, 2, 0.0)
        np.testing.assert_allclose(result.E, expected, rtol=1e-9)
        for wrong in (None, b"0" * 32):  # untagged: refused; another key: the replies fail its check
            with UDPTargetIO("127.0.0.1", target.port, timeout=0.1, resends=1, key=wrong) as io:
                with pytest.raises((PlantProtocolError, PlantNotAnsweringError), match="AUTH_FAILED|did not answer"):
                    io.target()


def test_mode_trial_refuses_dt_and_a_law_the_target_cannot_run(capsys, tmp_path):
    from pilc.cli.main import main
    from pilc.machine.runner import run_trials
    from pilc.machine.trial_mode import UDPTargetIO

    assert main(["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--mode", "trial", "--trials", "1",
                 "--dt", "0.1"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "the target keeps the clock" in error
    model = ([[0.5]], [[1.0]], [[1.0]], 0.1)
    law = pilc.constrain(pilc.NormOptimalILC(model), pilc.InputConstraints(-1.0, 1.0))
    with UDPTargetIO("127.0.0.1", 9, timeout=0.05, resends=0) as io:  # refused before any datagram
        with pytest.raises(pilc.errors.PilcValueError, match="cannot be exported to C"):
            run_trials(io, law, np.ones((10, 1)), 1, 0.0)
