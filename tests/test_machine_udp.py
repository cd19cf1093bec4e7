"""The runner against a real ``pilc serve-plant`` process over UDP on 127.0.0.1.

Two server processes are started once for the module (a clean one and one
with dropped packets, jitter and an injected NaN), on ports the system picks
(``--port 0``; the server prints its address). Short trials (the chemical
study's 400 samples), free-running or at dt = 1-2 ms.
"""

import json
import multiprocessing
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from pilc import machine
from pilc.cli.main import main
from pilc.errors import PlantNotAnsweringError
from pilc.machine import UDPPlantIO, run_trials

SEED = 2
FAULTY = ("--drop", "0.03", "--jitter-ms", "1", "--inject", "nan@2:40", "--fault-seed", "5")


class Server:
    """A ``pilc serve-plant`` process; ``url`` once it listens, ``counts`` once it has stopped."""

    def __init__(self, *options):
        command = [sys.executable, "-m", "pilc.cli.main", "serve-plant", "chemical", "--port", "0", "--seed", str(SEED),
                   *options]
        self.process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
        self.url = None
        self.counts = None

    def wait_listening(self):
        line = self.process.stderr.readline()
        match = re.search(r"listening on (udp://[0-9.]+:\d+)", line)
        assert match, f"the server did not start: {line!r}"
        self.url = match[1]
        return self

    def stop(self):
        if self.counts is None:
            self.process.send_signal(signal.SIGTERM)
            rest = self.process.communicate(timeout=30)[1]
            found = re.search(r"stopped; (.*)", rest)
            self.counts = {} if found is None else {
                key.strip(): int(value) for key, value in (item.rsplit(" ", 1) for item in found[1].split(", "))}
        return self.counts


@pytest.fixture(scope="module")
def servers():
    started = {"clean": Server(), "faulty": Server(*FAULTY)}
    try:
        yield {name: server.wait_listening() for name, server in started.items()}
    finally:
        for server in started.values():
            if server.process.poll() is None:
                server.process.kill()
                server.process.wait()


@pytest.fixture(scope="module")
def case():
    return machine.load_case("chemical", SEED)


@pytest.fixture(scope="module")
def uninterrupted(case):
    """Four trials of the case's law on the case's plant in this process (no network)."""
    return run_trials(case.plant(), case.law(), case.reference, 4, 0.0)


def test_loopback_run_equals_the_simulation_and_the_study(servers, case, uninterrupted, capsys):
    with UDPPlantIO.from_url(servers["clean"].url) as plant:
        result = run_trials(plant, case.law(), case.reference, 3, 0.001)
    np.testing.assert_array_equal(result.E, uninterrupted.E[:3])
    np.testing.assert_array_equal(result.inputs, uninterrupted.inputs[:3])
    assert result.learned.all() and not result.faults
    assert np.all(np.isnan(result.true_outputs))              # a machine reports measurements only
    assert np.all(np.isfinite(result.latency)) and np.all(np.isfinite(result.slack))
    assert main(["reproduce", "chemical", "--seed", str(SEED), "--trials", "3", "--json"]) == 0
    study = json.loads(capsys.readouterr().out)
    E = next(run["E"] for run in study["runs"] if run["label"] == case.main_law)
    # The study runs the compiled engine (modal plant, sparse controller): the same sums rounded in another
    # order. Measured: |dE| <= 3.2e-15 on E ~ 1.8e-3 (relative 1.8e-12); the step engine is bit-identical.
    np.testing.assert_allclose(result.E, E, rtol=1e-11, atol=0)


def test_dropped_packets_and_jitter_change_nothing_but_the_resends_and_a_nan_is_held(servers, case, uninterrupted):
    faulty = servers["faulty"]
    with UDPPlantIO.from_url(faulty.url, timeout=0.02, resends=8) as plant:
        result = run_trials(plant, case.law(), case.reference, 3, 0.0)
        resends = plant.resends_total
    counts = faulty.stop()
    n_samples = case.reference.shape[0]
    distinct = 1 + 3 * (1 + n_samples) + 1                   # HELLO, per trial a RESET and a STEP per sample, RELEASE
    assert resends == result.total_resends == counts["requests"] - distinct
    assert counts["dropped requests"] + counts["dropped replies"] > 0
    assert resends >= counts["dropped requests"] + counts["dropped replies"]
    assert [(f.trial, f.sample, f.kind, f.action) for f in result.faults] == [(2, 40, "nan", "hold")]
    assert result.learned.tolist() == [True, False, True]
    np.testing.assert_array_equal(result.E[0], uninterrupted.E[0])
    np.testing.assert_array_equal(result.outputs[1, :40], uninterrupted.outputs[1, :40])
    np.testing.assert_array_equal(result.E[2], uninterrupted.E[1])   # trial 2 was not learned from
    assert counts["cached"] > 0                                       # resends answered from the cache


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_a_dead_plant_is_a_clean_error_within_the_timeout(case, capsys):
    url = f"udp://127.0.0.1:{_free_port()}"
    start = time.monotonic()
    with pytest.raises(PlantNotAnsweringError, match=rf"{url} did not answer HELLO .* 3 attempt\(s\) of 20 ms"):
        run_trials(UDPPlantIO.from_url(url, timeout=0.02, resends=2), case.law(), case.reference, 1, 0.0)
    assert time.monotonic() - start < 1.0
    assert main(["machine", "run", "chemical", "--plant", url, "--trials", "1", "--timeout-ms", "10",
                 "--resends", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not answer HELLO" in err[0] and err[0].startswith("pilc: error:")


class _Dying(machine.PlantServer):
    """A served plant that stops answering at sample 150 of trial 2 (trial index 1) and for good after it."""

    def _step(self, request, peer):
        return None if request.trial >= 1 and request.sample >= 150 else super()._step(request, peer)

    def _reset(self, request, peer):
        return None if request.trial >= 2 else super()._reset(request, peer)


def _dying_server(case):
    server = _Dying(case.plant())
    thread = threading.Thread(target=server.serve, kwargs=dict(duration=60), daemon=True)
    thread.start()
    return server, thread


@pytest.mark.parametrize("action", ["abort", "stop"])
def test_a_plant_that_dies_mid_trial_aborts_it_and_the_policy_decides_the_rest(case, action):
    server, thread = _dying_server(case)
    try:
        with UDPPlantIO.from_url(server.url, timeout=0.1, resends=1) as plant:
            result = run_trials(plant, case.law(), case.reference, 3, 0.0,
                                policy=machine.FaultPolicy(on_no_reply=action))
    finally:
        server.stop()
        thread.join(timeout=10)
        server.close()
    expected = [(2, 150, "no_reply", action)] + ([(3, 0, "no_reply", "abort")] if action == "abort" else [])
    assert [(f.trial, f.sample, f.kind, f.action) for f in result.faults] == expected
    assert "did not answer STEP (trial index 1, sample 150)" in result.faults[0].detail
    assert result.learned.tolist() == [True, False, False][: result.n_trials]
    assert result.completed == 1 and result.aborted.tolist() == [False, True, True][: result.n_trials]
    if action == "stop":
        assert result.status == "stopped" and "trial 2: no_reply at sample 150 (on_no_reply = stop)" in result.reason
    else:
        assert result.status == "completed" and result.reason == ""
        assert "did not answer RESET (trial index 2" in result.faults[1].detail


def test_retry_runs_a_failed_trial_again_and_keeps_its_faults(case, uninterrupted):
    """A plant that refuses one STEP (an injected ERROR reply): retry runs the trial again, E unchanged."""

    class Refusing(machine.PlantServer):
        refused = False

        def _step(self, request, peer):
            if request.trial == 1 and request.sample == 7 and not Refusing.refused:
                Refusing.refused = True
                return self._error(request, "INTERNAL", "the drive tripped once")
            return super()._step(request, peer)

    server = Refusing(case.plant())
    thread = threading.Thread(target=server.serve, kwargs=dict(max_requests=1 + 3 * 401 + 9))
    thread.start()
    try:
        with UDPPlantIO.from_url(server.url, timeout=0.5) as plant:
            result = run_trials(plant, case.law(), case.reference, 3, 0.0,
                                policy=machine.FaultPolicy(on_error="retry", retries=1))
    finally:
        thread.join(timeout=30)
        server.close()
    np.testing.assert_array_equal(result.E, uninterrupted.E[:3])
    assert [(f.trial, f.sample, f.kind, f.action) for f in result.faults] == [(2, 7, "error", "retry")]
    assert "attempt 1 of 2" in result.faults[0].detail and "INTERNAL: the drive tripped once" in result.faults[0].detail
    assert result.completed == 3 and result.status == "completed"


def _quiet_cli(argv):
    """``pilc ARGV`` in a forked process (pilc already imported), output discarded."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os._exit(main(argv))


def test_one_connection_runs_two_campaigns(case, uninterrupted):
    """A second campaign on the same UDPPlantIO starts from a reset plant (each RESET is a new session)."""
    server = machine.PlantServer(case.plant())
    thread = threading.Thread(target=server.serve, kwargs=dict(max_requests=1 + 2 * (1 + 400)))
    thread.start()
    try:
        with UDPPlantIO.from_url(server.url) as plant:
            first = run_trials(plant, case.law(), case.reference, 1, 0.0)
            second = run_trials(plant, case.law(), case.reference, 1, 0.0)
    finally:
        thread.join()
        server.close()
    np.testing.assert_array_equal(first.E, uninterrupted.E[:1])
    np.testing.assert_array_equal(second.E, uninterrupted.E[:1])


def test_killed_mid_campaign_then_resumed_gives_the_uninterrupted_run(servers, uninterrupted, tmp_path, capsys):
    log = tmp_path / "log"
    argv = ["machine", "run", "chemical", "--plant", servers["clean"].url, "--trials", "4", "--dt", "0.002",
            "--log", str(log), "--json"]
    client = multiprocessing.get_context("fork").Process(target=_quiet_cli, args=(argv,))
    client.start()
    try:
        deadline = time.monotonic() + 120
        while not list(log.glob("trial_0002.*")) and time.monotonic() < deadline and client.is_alive():
            time.sleep(0.02)
        os.kill(client.pid, signal.SIGKILL)
    finally:
        client.join()
    assert client.exitcode == -signal.SIGKILL
    logged = machine.read_log(log)
    assert 2 <= len(logged.trials) < 4, "the kill did not land mid-campaign"
    np.testing.assert_array_equal(logged.result.E, uninterrupted.E[: len(logged.trials)])
    assert main(["machine", "run", "chemical", "--plant", servers["clean"].url, "--trials", "4", "--dt", "0",
                 "--log", str(log), "--resume", "--json"]) == 0
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    assert payload["E"] == uninterrupted.E.tolist()
    assert payload["resends"] == 0 and payload["faults"] == []
    assert payload["deadline_misses"] == logged.result.deadline_misses   # the resumed trials run free (--dt 0)
    np.testing.assert_array_equal(machine.read_log(log).result.inputs, uninterrupted.inputs)
    assert "trial 4/4" in captured.err


@pytest.mark.parametrize("arguments, pattern", [
    (["serve-plant", "chemical"], "the following arguments are required: --port"),
    (["serve-plant", "chemical", "--port", "0", "--drop", "1.5"], r"--drop must be a probability in \[0, 1\)"),
    (["serve-plant", "chemical", "--port", "0", "--inject", "nan"], "an injection must be VALUE@TRIAL:SAMPLE"),
    (["serve-plant", "chemical", "--port", "0", "--delay-ms", "-1"], "argument --delay-ms: must be >= 0"),
    (["serve-plant", "chemical", "--port", "70000"], "port must be an integer 0-65535"),
    (["serve-plant", "pendulum", "--port", "0"], r"case must be one of \['chemical', 'robot'\]"),
    (["machine", "run", "chemical", "--plant", "http://127.0.0.1:9", "--trials", "1"], "--plant must be udp://HOST"),
    (["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "0"], "argument --trials"),
    (["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "1", "--resume"],
     "--resume needs --log DIR"),
    (["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "1", "--on-measurement", "skip"],
     "argument --on-measurement: invalid choice"),
    (["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "1", "--timeout-ms", "0"],
     "argument --timeout-ms: must be > 0"),
    (["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "1", "--output-range", "1", "0"],
     "output_range needs lower < upper"),
    (["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "1", "--law", "pid"],
     r"law must be one of \['double_integrator', 'single_integrator'\]"),
    (["machine", "run", "chemical", "--trials", "1"], "the following arguments are required: --plant"),
    (["serve-plant", "chemical", "--port", "0", "--jitter-ms", "x"], "argument --jitter-ms: must be a number"),
    (["serve-plant", "chemical", "--port", "0", "--fault-seed", "-1"], "argument --fault-seed: must be an integer"),
    (["serve-plant", "chemical", "--port", "0", "--duration", "0"], "argument --duration: must be > 0"),
    (["serve-plant", "chemical", "--port", "0", "--host", "256.1.1.1"], "cannot serve on udp://256.1.1.1:0"),
    (["serve-plant", "chemical", "--port", "0", "--seed", "-3"], "argument --seed: must be an integer >= 0"),
] + [(["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "1", *extra], pattern)
     for extra, pattern in [
    (["--dt", "-0.1"], "argument --dt: must be >= 0"),
    (["--resends", "-1"], "argument --resends: must be an integer >= 0"),
    (["--on-deadline", "retry"], "argument --on-deadline: invalid choice"),
    (["--on-watchdog", "ignore"], "argument --on-watchdog: invalid choice"),
    (["--fallback", "ones"], "argument --fallback: invalid choice"),
    (["--late-ms", "-5"], "argument --late-ms: must be > 0"),
    (["--error-limit", "nan"], "argument --error-limit: must be finite"),
    (["--log-format", "hdf5"], "argument --log-format: invalid choice"),
    (["--seed", "x"], "argument --seed: must be an integer"),
    (["--log", __file__], "exists and is not a folder"),
    (["--output-range", "1"], "argument --output-range: expected 2 arguments"),
]])
def test_cli_rejects_bad_options_in_one_line(arguments, pattern, capsys):
    assert main(arguments) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(pattern, err[0]), err


def test_the_c_plant_of_the_docs_speaks_the_protocol(tmp_path):
    """examples/machine/udp_plant.c, written from docs/machine.md alone, serves the file's plant to pilc."""
    import shutil
    from pathlib import Path

    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    examples = Path(__file__).resolve().parents[1] / "examples" / "machine"
    binary = tmp_path / "udp_plant"
    subprocess.run([compiler, "-O2", "-ffp-contract=off", "-o", str(binary), str(examples / "udp_plant.c"), "-lm"],
                   check=True, capture_output=True)
    plant = subprocess.Popen([str(binary), "0"], stderr=subprocess.PIPE, text=True)
    try:
        url = re.search(r"udp://[0-9.]+:\d+", plant.stderr.readline())[0]
        case = machine.load_case(examples / "first_order.toml")
        with UDPPlantIO.from_url(url) as io:
            result = run_trials(io, case.law(), case.reference, 5, 0.0)
    finally:
        plant.kill()
        plant.wait()
    expected = run_trials(case.plant(), case.law(), case.reference, 5, 0.0)
    np.testing.assert_allclose(result.E, expected.E, rtol=1e-12, atol=0)
    assert result.learned.all() and result.total_resends == 0
    assert expected.E[-1] < 1e-6 * expected.E[0]


def test_no_completed_trial_is_a_non_zero_exit_with_the_json_result(capsys):
    """30% drops and no resends: every trial aborts; the run says so and exits 1 (it exited 0)."""
    # Fault seed 1: its first two draws (0.51, 0.95) pass the HELLO and its reply, so the campaign starts.
    lossy = Server("--drop", "0.3", "--fault-seed", "1").wait_listening()
    try:
        status = main(["machine", "run", "chemical", "--plant", lossy.url, "--trials", "2", "--dt", "0",
                       "--seed", str(SEED), "--resends", "0", "--timeout-ms", "20", "--json"])
    finally:
        lossy.stop()
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    assert status == 1 and payload["completed"] == 0 and payload["trials"] == 2
    assert payload["status"] == "completed" and {f["kind"] for f in payload["faults"]} == {"no_reply"}
    assert "pilc: no trial completed" in captured.err


def test_a_terminated_run_prints_its_json_result(servers, tmp_path):
    """SIGTERM mid-campaign: the trials so far as JSON (status interrupted), exit 1, the log intact."""
    command = [sys.executable, "-m", "pilc.cli.main", "machine", "run", "chemical", "--plant", servers["clean"].url,
               "--trials", "50", "--dt", "0.002", "--seed", str(SEED), "--json", "--log", str(tmp_path / "log")]
    client = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list((tmp_path / "log").glob("trial_0002.*")) and time.monotonic() < deadline:
            time.sleep(0.02)
        client.send_signal(signal.SIGTERM)
        out, err = client.communicate(timeout=60)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    payload = json.loads(out)
    assert client.returncode == 1 and payload["status"] == "interrupted" and "SIGTERM" in payload["reason"]
    logged = machine.read_log(tmp_path / "log")
    assert 2 <= len(logged.trials) == payload["trials"] < 50
    summary = json.loads((tmp_path / "log" / "result.json").read_text())
    assert summary["status"] == "interrupted" and summary["E"] == payload["E"]
    assert logged.result.E.tolist() == payload["E"]
    assert err.strip().splitlines()[-1].startswith("pilc: error: SIGTERM") or "SIGTERM" in err


def test_the_default_timeout_is_derived_from_dt(case):
    server = machine.PlantServer(case.plant())
    thread = threading.Thread(target=server.serve, kwargs=dict(max_requests=1))
    thread.start()
    try:
        with UDPPlantIO.from_url(server.url) as plant:
            assert plant.timeout is None
            plant.info()
            assert plant.timeout == machine.udp.default_timeout(case.dt) == max(case.dt, 0.02)
    finally:
        thread.join(timeout=10)
        server.close()
    assert machine.udp.default_timeout(None) == machine.udp.default_timeout(0) == 0.02
