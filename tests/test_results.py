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
    assert len(fsyncs) == 4  # checksums.json, campaign.json and the folder after each
    log.append(MachineTrial.empty(0, 3, 1, 1), np.zeros((3, 1)), {"learned": {}})
    assert len(fsyncs) == 8  # checksums.json, trial_0001.npz and the folder after each
    log.close()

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


# --------------------------------------------------------------------------
# The one run function: run_laws equals the per-seed loop it replaced
# --------------------------------------------------------------------------
def _old_loop(experiment):
    """run_experiment's loop before run_laws: seeds outer, laws inner, one simulate_trials per run."""
    runs = {label: [] for label in experiment.laws}
    for seed in experiment.seeds:
        d_in, d_out = experiment.disturbances(seed)
        for label in experiment.laws:
            runs[label].append(pilc.simulate_trials(
                experiment.plant, experiment.build(label, seed), experiment.reference, experiment.n_trials,
                input_disturbance=d_in, output_disturbance=d_out, noise_std=experiment.noise_std, seed=seed,
                label=label, on_divergence="flag"))
    return runs


def _same_runs(new, old, exact):
    assert list(new) == list(old)
    for label in old:
        assert len(new[label]) == len(old[label])
        for a, b in zip(new[label], old[label]):
            for name in ("reference", "inputs", "outputs", "true_outputs"):
                x, y = getattr(a, name), getattr(b, name)
                if exact:
                    np.testing.assert_array_equal(x, y, err_msg=f"{label} {name}")
                else:  # batched seeds: matrix-matrix products, equal to rounding (tests/test_engine.py)
                    np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12 * max(1.0, np.max(np.abs(y))),
                                               err_msg=f"{label} {name}")
            assert (a.label, a.diverged, a.dt, a.metadata) == (b.label, b.diverged, b.dt, b.metadata)


@pytest.fixture(scope="module")
def chem():
    from pilc.studies import chemical

    return chemical.build(0)


def test_run_experiment_equals_the_old_per_seed_loop_for_every_kind_of_law(chem):
    from pilc.studies import chemical

    laws = {
        "predictive": lambda experiment: chemical.design(chem, 2),                     # batched seeds
        "norm_optimal": pilc.LawSpec("norm_optimal", {"Q": 1.0, "R": 0.1}),            # batched seeds
        "phase_lead": pilc.PhaseLeadILC(**chemical.CLASSIC_TUNING["phase_lead"]),      # batched, bit-identical
        "seeded": lambda experiment, seed: pilc.PhaseLeadILC(0.3 + 0.1 * seed, lead=1),  # one law per seed
    }
    experiment = pilc.Experiment("runs", chem.model, chem.plant, chem.reference, laws, n_trials=3, seeds=(0, 1, 2),
                                 noise_std=1e-3, input_disturbance=chem.disturbance)
    new, old = pilc.run_experiment(experiment).runs, _old_loop(experiment)
    _same_runs({k: new[k] for k in ("phase_lead", "seeded")}, {k: old[k] for k in ("phase_lead", "seeded")}, True)
    _same_runs(new, old, False)


def test_run_experiment_batches_seeds_of_one_law_and_not_of_a_seeded_factory(monkeypatch):
    from pilc.engine import runs as runs_module

    batched = []
    real = runs_module.simulate_seeds
    monkeypatch.setattr(runs_module, "simulate_seeds",
                        lambda *args, **kwargs: batched.append(kwargs["label"]) or real(*args, **kwargs))
    laws = {"one": pilc.PhaseLeadILC(0.5, lead=1), "spec": pilc.LawSpec("norm_optimal"),
            "per_seed": lambda experiment, seed: pilc.PhaseLeadILC(0.5, lead=1)}
    experiment = pilc.Experiment("b", PLANT, PLANT, REFERENCE, laws, n_trials=2, seeds=(0, 1), noise_std=0.01)
    result = pilc.run_experiment(experiment)
    assert batched == ["one", "spec"]
    np.testing.assert_array_equal(result.E_per_seed["one"], result.E_per_seed["per_seed"])
    assert [run.metadata["seed"] for run in result.runs["one"]] == [0, 1]
    assert all(type(run.metadata["seed"]) is int for run in result.runs["one"])  # JSON, so it saves


def test_a_seeded_disturbance_is_drawn_once_per_seed_and_matches_the_old_loop():
    drawn = []

    def disturbance(seed, n_trials):
        drawn.append(seed)
        return np.random.default_rng(seed).normal(0.0, 0.05, (n_trials, REFERENCE.shape[0], 1))

    laws = {"a": pilc.PhaseLeadILC(0.5, lead=1), "b": pilc.LawSpec("norm_optimal")}
    experiment = pilc.Experiment("d", PLANT, PLANT, REFERENCE, laws, n_trials=2, seeds=(4, 5), noise_std=0.01,
                                 input_disturbance=disturbance)
    new = pilc.run_experiment(experiment).runs
    assert drawn == [4, 5]  # once per seed, not per law
    _same_runs(new, _old_loop(experiment), True)


def test_one_seed_runs_the_given_law_itself():
    from pilc.engine.runs import run_laws

    law = pilc.PhaseLeadILC(0.5, lead=1)
    runs, seconds = run_laws(PLANT, {"p": law}, REFERENCE, 3, [7], noise_std=0.01)
    assert law.trials_completed == 3 and set(seconds) == {"p"}
    direct = pilc.simulate_trials(PLANT, pilc.PhaseLeadILC(0.5, lead=1), REFERENCE, 3, noise_std=0.01, seed=7,
                                  label="p")
    np.testing.assert_array_equal(runs["p"][0].outputs, direct.outputs)


def test_raise_names_the_first_diverged_run_in_seed_order_and_bad_input_is_refused():
    from pilc.engine.runs import run_laws

    laws = {"calm": pilc.PhaseLeadILC(0.5, lead=1), "wild": pilc.PhaseLeadILC(40.0, lead=0)}
    with pytest.raises(pilc.errors.DivergenceError, match=r"^wild, seed 0: "):
        run_laws(PLANT, laws, REFERENCE, 12, [0, 1], on_divergence="raise")
    with pytest.raises(pilc.errors.PilcValueError, match="seeds must hold at least one seed"):
        run_laws(PLANT, laws, REFERENCE, 2, [])
    with pytest.raises(pilc.errors.PilcTypeError, match="law 'x' must be an ILCLaw or a callable"):
        run_laws(PLANT, {"x": 3}, REFERENCE, 2)
    with pytest.raises(pilc.errors.PilcValueError, match="on_divergence must be one of"):
        run_laws(PLANT, laws, REFERENCE, 2, on_divergence="ignore")


# --------------------------------------------------------------------------
# .plot() returns the same kind everywhere: a matplotlib Figure
# --------------------------------------------------------------------------
def test_every_plot_of_every_result_returns_a_figure(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from pilc.machine.result import MachineResult, MachineTrial
    from pilc.robust.analysis import RobustnessReport

    result = pilc.simulate_trials(PLANT, pilc.PhaseLeadILC(0.5, lead=1), REFERENCE, 3)
    experiment = pilc.run_experiment(pilc.Experiment("p", PLANT, PLANT, REFERENCE,
                                                     {"p": pilc.PhaseLeadILC(0.5, lead=1)}, n_trials=3))
    trials = []
    for index in range(2):
        trial = MachineTrial.empty(index, REFERENCE.shape[0], 1, 1)
        trial.outputs[:] = trial.inputs[:] = 0.5
        trials.append(trial)
    machine = MachineResult.from_trials(REFERENCE, trials)
    report = RobustnessReport([], None, 2)
    plots = {
        "TrialResult.plot": result.plot, "TrialResult.plot_trials": result.plot_trials,
        "TrialResult.plot_error_norms": result.plot_error_norms, "TrialResult.plot_inputs": result.plot_inputs,
        "MachineResult.plot": machine.plot, "MachineResult.plot_inputs": machine.plot_inputs,
        "MachineResult.plot_error_norms": machine.plot_error_norms,
        "ExperimentResult.plot": experiment.plot, "RobustnessReport.plot": report.plot,
    }
    for name, plot in plots.items():
        figure = plot()
        assert type(figure) is Figure, name
        assert figure.axes, name
        plt.close(figure)
    # given axes to draw on, the same kind: the axes' figure
    figure, ax = plt.subplots()
    assert result.plot_error_norms(ax=ax) is figure and result.plot_inputs(ax=ax) is figure
    assert experiment.plot(ax=ax) is figure
    plt.close(figure)
    figure, axes = plt.subplots(2, 1)
    assert result.plot(axes=axes) is figure
    plt.close(figure)
