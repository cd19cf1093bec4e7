"""One house for results: the atomic writer every results writer uses."""

import os

import numpy as np
import pytest

import pilc
from pilc.results import atomic
from pilc.results.atomic import atomic_write, remove_temporaries

PLANT = (np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), 1.0)
REFERENCE = (np.sin(np.pi * np.arange(30) / 30) ** 2)[:, None]


@pytest.fixture
def fsyncs(monkeypatch):
    """Count os.fsync calls (they still happen)."""
    calls = []
    real = os.fsync

    def counting(descriptor):
        calls.append(descriptor)
        return real(descriptor)

    monkeypatch.setattr(os, "fsync", counting)
    return calls


def test_atomic_write_replaces_the_file_and_syncs_the_file_and_its_folder(tmp_path, fsyncs):
    path = tmp_path / "summary.json"
    path.write_text("old")
    assert atomic_write(path, '{"new": true}') == path
    assert path.read_text() == '{"new": true}'
    assert len(fsyncs) == 2  # the file's content, then the folder's entry (the rename)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]
    atomic_write(path, lambda temporary: temporary.write_bytes(b"by a writer function"))
    assert path.read_bytes() == b"by a writer function" and len(fsyncs) == 4


def test_a_failure_mid_write_leaves_the_old_file_intact(tmp_path, fsyncs):
    path = tmp_path / "run.npz"
    path.write_bytes(b"the previous run")

    def half_then_fail(temporary):
        assert temporary.parent == tmp_path and temporary.suffix == ".npz"  # the writer sees the suffix
        temporary.write_bytes(b"half a ")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        atomic_write(path, half_then_fail)
    assert path.read_bytes() == b"the previous run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]  # no temporary left behind
    assert not fsyncs  # nothing was renamed


def test_a_failing_fsync_leaves_the_old_file_intact(tmp_path, monkeypatch):
    path = tmp_path / "campaign.json"
    path.write_text("old")

    def broken(descriptor):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "fsync", broken)
    with pytest.raises(OSError, match="Input/output"):
        atomic_write(path, "new")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["campaign.json"]


def test_a_killed_writer_leaves_a_temporary_that_is_removed_on_reopening(tmp_path):
    (tmp_path / f"{atomic.TEMPORARY_PREFIX}123-OUT.nc").write_bytes(b"killed")
    (tmp_path / f"{atomic.TEMPORARY_PREFIX}123-other.nc").write_bytes(b"killed")
    (tmp_path / "OUT.nc").write_bytes(b"kept")
    assert [p.name for p in remove_temporaries(tmp_path, "OUT.nc")] == [".tmp-123-OUT.nc"]
    assert [p.name for p in remove_temporaries(tmp_path)] == [".tmp-123-other.nc"]
    assert [p.name for p in tmp_path.iterdir()] == ["OUT.nc"]


@pytest.mark.parametrize("suffix", [".npz", ".nc"])
def test_every_results_writer_goes_through_the_atomic_writer(tmp_path, monkeypatch, suffix):
    """save, ExperimentResult.save (summary.json), the trial log, the sweep store and RobustDesign.save."""
    written = []
    real = atomic.atomic_write

    def recording(path, content):
        written.append(os.fspath(path))
        return real(path, content)

    for module in ("pilc.results.io", "pilc.harness.experiment", "pilc.machine.trial_log", "pilc.sweeps.store",
                   "pilc.robust.design"):
        monkeypatch.setattr(f"{module}.atomic_write", recording)
    result = pilc.simulate_trials(PLANT, pilc.PhaseLeadILC(0.5, lead=1), REFERENCE, 2)
    result.save(tmp_path / f"run{suffix}")
    assert written == [str(tmp_path / f"run{suffix}")]
    experiment = pilc.Experiment("atomic", PLANT, PLANT, REFERENCE, {"p": pilc.PhaseLeadILC(0.5, lead=1)}, n_trials=2)
    written.clear()
    pilc.run_experiment(experiment).save(tmp_path / "experiment", suffix=suffix)
    assert [os.path.basename(p) for p in written] == [f"p_seed0{suffix}", "summary.json"]


def test_the_trial_log_and_the_sweep_store_write_through_it_and_sync(tmp_path, fsyncs, monkeypatch):
    from pilc.machine.result import MachineTrial
    from pilc.machine.trial_log import TrialLog

    log = TrialLog.create(tmp_path / "log", {"law": {"law": "x"}, "n_samples": 3}, file_format="npz")
    assert len(fsyncs) == 2  # campaign.json and the folder
    log.append(MachineTrial.empty(0, 3, 1, 1), np.zeros((3, 1)), {"learned": {}})
    assert len(fsyncs) == 4  # trial_0001.npz and the folder

    pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    written = []
    real = atomic.atomic_write

    def recording(path, content):
        written.append(os.path.basename(path))
        return real(path, content)

    monkeypatch.setattr("pilc.sweeps.store.atomic_write", recording)
    experiment = pilc.Experiment("tiny", PLANT, PLANT, REFERENCE, {"p": pilc.PhaseLeadILC(0.5, lead=1)}, n_trials=2)
    fsyncs.clear()
    pilc.sweep(experiment, axes={"noise_std": [0.0, 0.01]}, seeds=[0], store=tmp_path / "OUT.nc",
               executor="serial", progress=False)
    parts = [name for name in written if name.startswith("part-")]
    assert parts and written[0] == written[-1] == "OUT.nc"
    assert len(fsyncs) == 2 * len(written)  # every file written and its folder
