"""Sweeps (issue 15): cells equal single runs, executors agree, kills resume, bad input fails first."""

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import pilc
from pilc.cli.main import main
from pilc.sweeps import open_sweep, parse_axis, sweep
from pilc.sweeps.plan import SweepSpec

pytest.importorskip("xarray")
pytest.importorskip("threadpoolctl")

A = [[0.8, 0.2], [0.0, 0.6]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0]]
DT = 0.1


def _reference(samples=30):
    return np.sin(np.linspace(0.0, np.pi, samples)) ** 2


def _experiment(samples=30, trials=3, noise_std=1e-3):
    laws = {
        "norm_optimal": pilc.LawSpec("norm_optimal", {"Q": 1.0, "R": 0.01}),
        "phase_lead": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1}),
        "predictive": pilc.LawSpec("predictive", {"a": 0.5, "N": 3, "Np": 20, "pole_radius": 0.7}),
    }
    model = (np.array(A), np.array(B), np.array(C), DT)
    return pilc.Experiment("test", model, model, _reference(samples), laws, n_trials=trials, seeds=(0,),
                           noise_std=noise_std)


def _assert_same_results(a, b, tolerance=1e-12):
    for name in ("E", "E_true"):
        x, y = a[name].values, b[name].values
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        finite = np.isfinite(x)
        assert np.all(np.abs(x[finite] - y[finite]) <= tolerance * np.maximum(1.0, np.abs(y[finite]))), name
    for name in ("diverged", "failed", "done", "reason"):
        assert np.array_equal(a[name].values, b[name].values), name


AXES = {"gain_error": [0.0, 0.3], "delay": [0, 1], "phase_lead.gain": [0.3, 0.6]}


@pytest.fixture(scope="module")
def serial():
    return sweep(_experiment(), axes=AXES, seeds=[0, 1, 2], executor="serial", seed_group=2, progress=False)


def test_every_cell_equals_a_run_of_the_experiment_at_that_point(serial):
    experiment = _experiment()
    assert serial["E"].dims == ("law", "gain_error", "delay", "phase_lead.gain", "seed", "trial")
    assert serial["done"].all()
    for gain_error in (0.0, 0.3):
        for delay in (0, 1):
            plant = pilc.PerturbedPlant(experiment.plant.model, gain_error=gain_error, delay=delay)
            for lead_gain in (0.3, 0.6):
                laws = dict(experiment.laws, phase_lead=pilc.LawSpec("phase_lead", {"gain": lead_gain, "lead": 1}))
                at = experiment.with_changes(plant=plant, laws=laws)
                result = pilc.run_experiment(at, seeds=[0, 1, 2])
                for label in laws:
                    cell = serial.sel(law=label, gain_error=gain_error, delay=delay)
                    cell = cell.sel({"phase_lead.gain": lead_gain})
                    np.testing.assert_allclose(cell["E"].values, result.E_per_seed[label], rtol=1e-12, atol=0)
                    expected = [r.E_true for r in result.runs[label]]
                    np.testing.assert_allclose(cell["E_true"].values, expected, rtol=1e-12, atol=0)
    # laws that do not depend on phase_lead.gain ran once per point, not once per gain
    spec = SweepSpec(experiment, list(experiment.laws), pilc.sweeps.axes.make_axes(experiment, AXES)[1], (0, 1, 2), 2)
    assert spec.n_cells == 3 * 2 * 2 * 2 * 3 and spec.n_runs == (2 * 4 + 8) * 3
    assert float(serial.attrs["last_session_runs"]) == spec.n_runs


def test_the_pool_gives_the_same_numbers_and_the_store_holds_them(serial, tmp_path):
    store = tmp_path / "pool.nc"
    pooled = sweep(_experiment(), axes=AXES, seeds=[0, 1, 2], store=store, seed_group=2, workers=2, progress=False)
    assert "process pool" in pooled.attrs["last_session_executor"]
    _assert_same_results(pooled, serial, 0.0)
    stored = open_sweep(store)
    _assert_same_results(stored, serial, 0.0)
    description = json.loads(stored.attrs["sweep"])
    assert description["experiment"]["laws"]["phase_lead"]["parameters"] == {"gain": 0.5, "lead": 1}
    assert [axis["name"] for axis in description["axes"]] == ["gain_error", "delay", "phase_lead.gain"]
    assert not (tmp_path / "pool.nc.parts").exists()
    again = sweep(_experiment(), axes=AXES, seeds=[0, 1, 2], store=store, seed_group=2, progress=False)
    assert again.attrs["last_session_runs"] == 0  # resumed: nothing left to run


def test_a_dask_local_cluster_gives_the_same_numbers(serial):
    pytest.importorskip("distributed")
    from pilc.sweeps import dask_executor

    with dask_executor("local", workers=1) as executor:
        on_dask = sweep(_experiment(), axes=AXES, seeds=[0, 1, 2], executor=executor, seed_group=2, progress=False)
    assert on_dask.attrs["last_session_executor"].startswith("dask")
    _assert_same_results(on_dask, serial)


def test_diverging_cells_are_results_with_their_reason():
    result = sweep(_experiment(samples=40, trials=4), axes={"gain_error": [0.0, 6.0]}, seeds=[0, 1],
                   executor="serial", progress=False)
    predictive = result.sel(law="predictive")
    assert predictive["diverged"].sel(gain_error=0.0).sum() == 0 and predictive["diverged"].sel(gain_error=6.0).all()
    assert result["diverged"].dtype == np.int8 and result["failed"].sum() == 0
    assert "divergence limit" in str(predictive["reason"].sel(gain_error=6.0, seed=0).values)
    assert str(predictive["reason"].sel(gain_error=0.0, seed=0).values) == ""
    stopped = predictive["E"].sel(gain_error=6.0, seed=0).values
    assert np.isnan(stopped[-1]) and np.all(np.isfinite(predictive["E"].sel(gain_error=0.0).values))


def test_a_law_without_a_design_at_a_value_is_flagged_failed():
    A_u = np.array([[0.9, 0.0], [0.0, 0.6]])
    model = (A_u, np.array([[0.0], [1.0]]), np.array([[1.0, 1.0]]), DT)  # the mode at 0.9 is not controllable
    laws = {"predictive": pilc.LawSpec("predictive", {"a": 0.5, "N": 3, "Np": 20, "pole_radius": 0.95})}
    experiment = pilc.Experiment("uncontrollable", model, model, _reference(), laws, n_trials=2)
    result = sweep(experiment, axes={"predictive.pole_radius": [0.95, 0.5]}, executor="serial", progress=False)
    failed = result["failed"].sel(law="predictive").values.ravel()
    assert failed.tolist() == [0, 1]
    assert "NotStabilisableError" in str(result["reason"].sel(law="predictive").values.ravel()[1])
    assert np.all(np.isnan(result["E"].sel(law="predictive").values[1]))


_KILLED = """
import sys
import numpy as np
import pilc
sys.path.insert(0, {tests!r})
from test_sweep import _experiment
from pilc.sweeps import sweep

def report(done, total, diverged):
    print(done, flush=True)

sweep(_experiment(samples=60, trials=4), axes={{"gain_error": {gains}, "delay": [0, 1, 2]}},
      seeds=range(4), store={store!r}, workers=2, batch=12, seed_group=1, progress=report)
print("finished", flush=True)
"""


def _children(pid):
    try:
        return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_a_killed_sweep_resumes_to_the_uninterrupted_result(tmp_path):
    gains = [float(g) for g in np.linspace(0.0, 0.5, 12)]
    axes = {"gain_error": gains, "delay": [0, 1, 2]}
    store = tmp_path / "killed.nc"
    script = tmp_path / "killed.py"
    script.write_text(_KILLED.format(tests=str(Path(__file__).parent), store=str(store), gains=gains))
    child = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    reported = 0
    for line in child.stdout:
        if line.strip().isdigit():
            reported = int(line)
        if reported >= 60:
            break
    workers = _children(child.pid)
    child.send_signal(signal.SIGKILL)
    rest = child.stdout.read()
    child.wait()
    assert "finished" not in rest, "the sweep ended before it was killed; make it longer"
    reported = max([reported] + [int(line) for line in rest.split() if line.isdigit()])
    deadline = time.monotonic() + 10
    while any(Path(f"/proc/{pid}").exists() for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(Path(f"/proc/{pid}").exists() for pid in workers), "pool workers outlived their parent"

    partial = open_sweep(store)
    stored = int(partial["done"].sum())
    total = 3 * 12 * 3 * 4
    assert reported - stored <= 12  # at most one batch lost
    assert 0 < stored < total
    resumed = sweep(_experiment(samples=60, trials=4), axes=axes, seeds=range(4), store=store, workers=2, batch=12,
                    seed_group=1, progress=False)
    assert resumed.attrs["last_session_runs"] == total - stored  # nothing redone
    assert not (tmp_path / "killed.nc.parts").exists()
    clean = sweep(_experiment(samples=60, trials=4), axes=axes, seeds=range(4), executor="serial", seed_group=1,
                  progress=False)
    _assert_same_results(open_sweep(store), clean)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


_TOML = """
name = "tiny"
dt = 0.1
trials = 3
noise_std = 1e-3
[model]
ss = {{ A = {A}, B = {B}, C = {C} }}
discrete = true
[reference]
kind = "sine"
frequency = 0.5
amplitude = 1.0
duration = 3.0
[laws.norm_optimal]
kind = "norm_optimal"
Q = 1.0
R = 0.01
[laws.phase_lead]
kind = "phase_lead"
gain = 0.5
lead = 1
"""


@pytest.fixture()
def toml(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(textwrap.dedent(_TOML.format(A=A, B=B, C=C)))
    return path


def test_cli_progress_goes_to_stderr_and_json_to_stdout(toml, tmp_path, capsys, monkeypatch):
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    store = tmp_path / "cli.nc"
    status = main(["sweep", str(toml), "--axis", "gain_error=0,0.2,0.4", "--axis", "phase_lead.gain=0.3,0.6",
                   "--seeds", "0-2", "--store", str(store), "--workers", "2", "--json"])
    assert status == 0
    out = capsys.readouterr().out
    payload = json.loads(out)  # exactly one JSON object
    assert payload["cells"] == 2 * 3 * 2 * 3 and payload["done"] == payload["cells"]
    assert payload["dims"] == {"law": 2, "gain_error": 3, "phase_lead.gain": 2, "seed": 3}
    progress = terminal.getvalue()
    assert "run" in progress and "diverged=0" in progress and "runs_this_session" not in progress
    assert main(["plot-sweep", str(store), "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)["figures"]
    assert sorted(Path(f).suffix for f in figures) == [".png", ".png", ".svg", ".svg"]
    assert all(Path(f).stat().st_size > 0 for f in figures)


@pytest.mark.parametrize("arguments, message", [
    (["--axis", "gain_eror=0,1"], "unknown sweep axis 'gain_eror'; allowed: 'law', 'gain_error'"),
    (["--axis", "gain_error=0,-2"], "sweep axis 'gain_error', value -2: gain_error must be"),
    (["--axis", "delay=0,1.5"], "sweep axis 'delay', value 1.5: delay must be an integer"),
    (["--axis", "noise_std=-1"], "sweep axis 'noise_std', value -1"),
    (["--axis", "delay=0,0"], "repeated values"),
    (["--axis", "delay="], "needs at least one value"),
    (["--axis", "law=norm_optimal,nope"], "unknown law label(s) ['nope']"),
    (["--axis", "phase_lead.gian=1,2"], "sweep axis 'phase_lead.gian', value 1"),
    (["--axis", "delay=0,1", "--seeds", "3-1"], "--seeds"),
])
def test_cli_bad_input_is_one_line_before_any_work(toml, tmp_path, capsys, arguments, message):
    store = tmp_path / "bad.nc"
    status = main(["sweep", str(toml), *arguments, "--store", str(store)])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert message in err
    assert not store.exists() and not (tmp_path / "bad.nc.parts").exists()


def test_bad_store_paths_are_refused_before_any_work(toml, tmp_path, capsys, monkeypatch):
    import pilc.sweeps.run as run

    def no_work(*args, **kwargs):
        raise AssertionError("work started")

    monkeypatch.setattr(run, "executing", no_work)
    experiment = _experiment()
    with pytest.raises(pilc.errors.PilcValueError, match="folder '.*missing' does not exist"):
        sweep(experiment, axes={"delay": [0]}, store=tmp_path / "missing" / "s.nc")
    with pytest.raises(pilc.errors.PilcValueError, match="ending in .nc"):
        sweep(experiment, axes={"delay": [0]}, store=tmp_path / "s.zarr")
    existing = tmp_path / "s.nc"
    existing.write_text("")
    with pytest.raises(pilc.errors.PilcValueError, match="already exists; resume it"):
        sweep(experiment, axes={"delay": [0]}, store=existing, resume=False)
    with pytest.raises(pilc.errors.PilcValueError, match="LawSpec"):
        sweep(experiment.with_changes(laws={"own": lambda ex: None}), axes={"own.gain": [1.0]})
    with pytest.raises(pilc.errors.PilcTypeError, match="axes must be a dict"):
        sweep(experiment, axes=[("delay", [0])])
    assert main(["sweep", str(toml), "--axis", "delay=0", "--store", str(existing)]) == 2
    assert "--resume" in capsys.readouterr().err


def test_a_store_of_another_sweep_is_not_resumed(tmp_path):
    store = tmp_path / "s.nc"
    sweep(_experiment(), axes={"delay": [0, 1]}, store=store, executor="serial", progress=False)
    with pytest.raises(pilc.errors.PilcValueError, match="holds a different sweep"):
        sweep(_experiment(), axes={"delay": [0, 2]}, store=store, executor="serial", progress=False)


def test_axis_text_forms():
    assert parse_axis("delay=0:4:3") == ("delay", [0, 2, 4])
    assert parse_axis("noise_std=1e-4:1e-2:3:log") == ("noise_std", pytest.approx([1e-4, 1e-3, 1e-2]))
    assert parse_axis("gain_error=[[0.05,-0.05],[0.3,-0.3]]") == ("gain_error", [[0.05, -0.05], [0.3, -0.3]])
    assert parse_axis("law=a,b") == ("law", ["a", "b"])
    with pytest.raises(pilc.errors.PilcValueError, match="NAME=V1,V2"):
        parse_axis("delay")


def test_a_changed_design_file_is_a_different_sweep(tmp_path):
    """A spec naming a file (a stored robust design) is fingerprinted by the law it builds, not by its path."""
    import shutil

    from pilc.studies import chemical
    from pilc.studies.chemical import robust as chemical_robust

    design = tmp_path / "design.json"
    shutil.copy(chemical_robust.DESIGN_FILE, design)
    study = chemical.build(0)
    experiment = pilc.Experiment("robust", study.model, study.plant, study.reference,
                                 {"robust": pilc.LawSpec("robust", {"design": str(design)})}, n_trials=2, seeds=(0,))
    store = tmp_path / "out.nc"
    sweep(experiment, executor="serial", store=store, progress=False)
    stored = json.loads(design.read_text())
    changed = stored["design"]  # the stored chemical design is a pilc.tune record: its RobustDesign is "design"
    changed["beta_fallback"] = 0.5 * changed["beta_fallback"]
    design.write_text(json.dumps(stored))
    with pytest.raises(pilc.errors.PilcValueError, match="holds a different sweep"):
        sweep(experiment, executor="serial", store=store, progress=False)


def test_a_disturbance_of_seed_and_trials_is_taken_as_the_experiment_takes_it():
    import dataclasses

    experiment = dataclasses.replace(_experiment(), seeds=(0, 1),
                                     input_disturbance=lambda seed, n_trials: np.full((n_trials, 30, 1), 0.01 * (seed + 1)))
    result = sweep(experiment, seeds=[0, 1], executor="serial", progress=False)
    direct = pilc.run_experiment(experiment)
    for label in experiment.laws:
        for s, seed in enumerate((0, 1)):
            np.testing.assert_allclose(result["E"].sel(law=label).values[s], direct.runs[label][s].E, rtol=1e-12)


@pytest.mark.parametrize("options", [{"executor": "bogus"}, {"executor": "serial", "workers": 2}])
def test_a_bad_executor_is_refused_before_the_store_is_written(tmp_path, options):
    store = tmp_path / "out.nc"
    with pytest.raises(pilc.errors.PilcValueError):
        sweep(_experiment(), store=store, progress=False, **options)
    assert not store.exists()


def test_a_thread_pool_sweep_leaves_the_callers_blas_threads_as_they_were():
    from concurrent.futures import ThreadPoolExecutor

    import threadpoolctl

    before = [info["num_threads"] for info in threadpoolctl.threadpool_info()]
    environment = {name: os.environ.get(name) for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    with ThreadPoolExecutor(2) as pool:
        sweep(_experiment(), executor=pool, progress=False)
    assert [info["num_threads"] for info in threadpoolctl.threadpool_info()] == before
    assert {name: os.environ.get(name) for name in environment} == environment


def test_a_bad_law_parameter_is_refused_before_any_run(tmp_path):
    import dataclasses

    experiment = dataclasses.replace(_experiment(), laws={"bad": pilc.LawSpec("phase_lead", {"gain": -0.5})})
    store = tmp_path / "out.nc"
    with pytest.raises(pilc.errors.PilcValueError, match="gain"):
        sweep(experiment, executor="serial", store=store, progress=False)
    assert not store.exists()


def test_a_file_that_is_not_a_store_is_named(tmp_path):
    path = tmp_path / "text.nc"
    path.write_text("hello")
    with pytest.raises(pilc.errors.PilcValueError, match="text.nc' is not a sweep store pilc can read"):
        open_sweep(path)
