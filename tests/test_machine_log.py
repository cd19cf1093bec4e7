"""The trial log hardened: checksums, one writer, only pilc's files removed, no links, full disks, every exit.

In-process campaigns on a simulated plant (tests/test_machine.py's fixtures),
and one real ``pilc serve-plant`` / ``pilc machine run`` pair writing to a
64 KiB tmpfs in a private mount namespace (``unshare -m``, skipped where it
is not allowed) for a real full disk.
"""

import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

from pilc import machine
from pilc.cli.main import main
from pilc.errors import PilcFileError, PilcValueError, PilcWarning
from pilc.machine import FaultPolicy, TrialLog, read_log, run_trials

from test_machine import REFERENCE, chemical_like, predictive

NETCDF = machine.trial_log.netcdf_available()


def _campaign(folder, n_trials, **options):
    return run_trials(chemical_like(seed=1, noise_std=1e-3), predictive(), REFERENCE, n_trials, 0.0, log=folder,
                      **options)


@pytest.mark.parametrize("file_format", [pytest.param("nc", marks=pytest.mark.skipif(not NETCDF, reason="netcdf")),
                                         "npz"])
def test_a_flipped_bit_is_refused_on_resume_naming_the_file(tmp_path, file_format):
    _campaign(tmp_path, 3, log_format=file_format)
    path = tmp_path / f"trial_0002.{file_format}"
    data = bytearray(path.read_bytes())
    # A bit in the middle of the file: inside the data of a netCDF variable, which HDF5 does not check.
    data[len(data) // 2] ^= 0x10
    path.write_bytes(bytes(data))
    pattern = rf"trial_0002\.{file_format} does not match its checksum .*move it out of the folder, with every later"
    with pytest.raises(PilcValueError, match=pattern):
        _campaign(tmp_path, 4, resume=True)
    with pytest.raises(PilcValueError, match=pattern):
        read_log(tmp_path)
    assert main(["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "4",
                 "--log", str(tmp_path), "--resume"]) == 2                  # refused before the plant is asked


def test_moving_the_bad_file_out_reruns_from_it_and_a_checksum_without_its_file_is_dropped(tmp_path):
    full = run_trials(chemical_like(seed=1, noise_std=1e-3), predictive(), REFERENCE, 4, 0.0)
    _campaign(tmp_path, 3, log_format="npz")
    (tmp_path / "trial_0003.npz").rename(tmp_path.parent / "trial_0003.npz.bad")   # what the message says to do
    manifest = json.loads((tmp_path / "checksums.json").read_text())
    assert "trial_0003.npz" in manifest["files"]       # as after a kill between the checksum and its file
    resumed = _campaign(tmp_path, 4, resume=True)
    np.testing.assert_array_equal(resumed.E, full.E)
    campaign = json.loads((tmp_path / "campaign.json").read_text())
    (tmp_path / "campaign.json").write_text(json.dumps({**campaign, "n_trials": campaign["n_trials"] + 1}))
    with pytest.raises(PilcValueError, match=r"campaign\.json does not match its checksum .*restore it"):
        read_log(tmp_path)


def test_a_trial_file_pilc_did_not_write_is_refused(tmp_path):
    _campaign(tmp_path, 2, log_format="npz")
    shutil.copy(tmp_path / "trial_0002.npz", tmp_path / "trial_0003.npz")
    with pytest.raises(PilcValueError, match=r"trial_0003\.npz has no checksum in checksums\.json"):
        read_log(tmp_path)


def test_one_runner_per_log_folder(tmp_path):
    campaign = {"law": predictive().describe(), "n_samples": REFERENCE.shape[0]}
    with TrialLog.create(tmp_path / "log", campaign, "npz"):
        with pytest.raises(PilcValueError, match=rf"being written by another runner \(process {os.getpid()} holds"):
            _campaign(tmp_path / "log", 2, resume=True)
        with pytest.raises(PilcValueError, match="being written by another runner"):
            TrialLog.check(tmp_path / "log", resume=True)
    _campaign(tmp_path / "log", 2, resume=True)                       # closed: free again


def test_a_killed_runner_leaves_the_folder_free(tmp_path):
    campaign = {"law": predictive().describe(), "n_samples": REFERENCE.shape[0]}
    child = os.fork()
    if child == 0:                                                    # holds the lock, then is killed
        TrialLog.create(tmp_path / "log", campaign, "npz")
        os.kill(os.getpid(), signal.SIGKILL)
    os.waitpid(child, 0)
    _campaign(tmp_path / "log", 1, resume=True)


def test_links_are_not_followed(tmp_path):
    real = tmp_path / "real"
    _campaign(real, 2, log_format="npz")
    (tmp_path / "link").symlink_to(real)
    with pytest.raises(PilcValueError, match="is a symbolic link; pilc does not follow links"):
        _campaign(tmp_path / "link", 3, resume=True)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (real / "trial_0002.npz").rename(tmp_path / "moved.npz")
    (real / "trial_0002.npz").symlink_to(tmp_path / "moved.npz")
    with pytest.raises(PilcValueError, match=r"trial_0002\.npz is a symbolic link"):
        _campaign(real, 3, resume=True)
    (real / "trial_0002.npz").unlink()
    (tmp_path / "moved.npz").rename(real / "trial_0002.npz")
    planted = real / f".tmp-{os.getpid()}-trial_0003.npz"          # where the next trial is written first
    planted.symlink_to(victim)
    with pytest.raises(PilcValueError, match=r"\.tmp-\d+-trial_0003\.npz is a symbolic link"):
        _campaign(real, 3, resume=True)
    assert victim.read_text() == "precious" and planted.is_symlink()   # neither written through nor removed


@pytest.mark.parametrize("code, hint", [(errno.ENOSPC, "free some space"), (errno.EROFS, "make the folder writable")])
def test_a_full_disk_or_read_only_folder_is_one_error_and_every_trial_before_is_kept(tmp_path, monkeypatch, code,
                                                                                      hint):
    from pilc.machine import trial_log

    full = run_trials(chemical_like(seed=1, noise_std=1e-3), predictive(), REFERENCE, 5, 0.0)
    real = trial_log.atomic_write

    def failing(path, data):
        if path.name == "trial_0003.npz":
            raise OSError(code, os.strerror(code))
        return real(path, data)

    monkeypatch.setattr(trial_log, "atomic_write", failing)
    with pytest.raises(PilcFileError, match=rf"cannot write trial_0003\.npz: {os.strerror(code)}; trials 1-2 are "
                                            rf"in the log, whole: {hint}, then continue") as caught:
        _campaign(tmp_path, 5, log_format="npz")
    partial = caught.value.result
    assert (partial.status, partial.n_trials, partial.completed) == ("failed", 3, 3)   # trial 3 ran, in memory
    np.testing.assert_array_equal(partial.E, full.E[:3])
    summary = json.loads((tmp_path / "result.json").read_text())     # written on this exit path too
    assert (summary["status"], summary["trials"]) == ("failed", 3) and "trials 1-2 are in the log" in summary["reason"]
    monkeypatch.setattr(trial_log, "atomic_write", real)
    np.testing.assert_array_equal(read_log(tmp_path).result.E, full.E[:2])
    resumed = _campaign(tmp_path, 5, resume=True)                     # space freed: the campaign goes on
    np.testing.assert_array_equal(resumed.E, full.E)


def test_resume_with_another_dt_or_policy_says_so(tmp_path):
    _campaign(tmp_path, 2, log_format="npz")
    with pytest.warns(PilcWarning, match=r"resumed with another policy .*'on_measurement': 'hold'.*'abort'"):
        _campaign(tmp_path, 3, resume=True, policy=FaultPolicy(on_measurement="abort"))


def _unshare_works():
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                           capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not NETCDF, reason="the full-disk crash was in HDF5's writer (netcdf extra)")
@pytest.mark.skipif(not _unshare_works(), reason="needs unshare -m and tmpfs mounts (a private mount namespace)")
def test_a_real_full_disk_with_a_netcdf_log_is_one_line_and_the_json_result(tmp_path):
    command = [sys.executable, "-m", "pilc.cli.main", "serve-plant", "chemical", "--port", "0", "--seed", "2"]
    server = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        url = re.search(r"listening on (udp://[0-9.]+:\d+)", server.stderr.readline())[1]
        mount = tmp_path / "small"
        mount.mkdir()
        run = (f"mount -t tmpfs -o size=200k tmpfs {mount} && {sys.executable} -m pilc.cli.main machine run "
               f"chemical --plant {url} --trials 6 --dt 0 --seed 2 --log {mount}/log --log-format nc --json; "
               f"echo exit=$?; ls {mount}/log; cp -r {mount}/log {tmp_path}/copy")
        done = subprocess.run(["unshare", "-m", "sh", "-c", run], capture_output=True, text=True, timeout=300,
                              env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    finally:
        server.send_signal(signal.SIGTERM)
        server.communicate(timeout=10)
    lines = done.stdout.strip().splitlines()
    assert "exit=1" in lines, done.stdout + done.stderr
    errors = [line for line in done.stderr.splitlines() if not line.startswith("trial ")]
    assert len(errors) == 1 and "No space left on device" in errors[0] and "Traceback" not in done.stderr, errors
    kept = int(re.search(r"trials 1-(\d+) are in the log", errors[0])[1])
    payload = json.loads(lines[0])
    assert payload["status"] == "failed" and payload["trials"] == kept + 1 and "No space left" in payload["reason"]
    logged = read_log(tmp_path / "copy")                              # every trial before, whole and checked
    assert len(logged.trials) == kept >= 1
    assert logged.result.E.tolist() == payload["E"][:kept]
