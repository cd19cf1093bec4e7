"""pilc.harness.registry: the names studies and plug-ins add, and the provider a missing name imports."""

import subprocess
import sys
import textwrap
from pathlib import Path

import control

import numpy as np
import pytest

import pilc
from pilc.errors import PilcValueError
from pilc.harness import registry
from pilc.harness.files import load_experiment
from pilc.machine.cases import load_case

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """Registries and providers that the test may change; restored afterwards."""
    for table in (registry.cases, registry.signal_kinds, registry.law_kinds, registry.robust_designs):
        monkeypatch.setattr(table, "_entries", dict(table._entries))
    monkeypatch.setattr(registry, "_providers", list(registry._providers))
    monkeypatch.setattr(registry, "_imported", set(registry._imported))
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def _provider(folder, name, body):
    (folder / f"{name}.py").write_text(textwrap.dedent(body))
    return name


def test_the_package_root_declares_the_studies():
    assert "pilc.studies" in registry.providers()


def test_the_studies_register_their_names():
    assert {"chemical", "robot"} <= set(registry.cases)
    assert "pick_and_place" in registry.signal_kinds
    assert {"chemical", "robot"} <= set(registry.robust_designs)


def test_a_declared_provider_is_imported_on_the_first_miss_only(fresh):
    name = _provider(fresh, "pilc_test_provider_a", """
        from pilc.harness import registry
        IMPORTS = globals().get("IMPORTS", 0) + 1
        registry.signal_kinds.register("ones_test", lambda dt, duration: [[1.0]] * int(round(duration / dt)))
    """)
    registry.add_provider(name)
    assert name not in sys.modules  # declaring imports nothing
    assert "sine" in registry.signal_kinds and name not in sys.modules  # a hit imports nothing
    assert "ones_test" in registry.signal_kinds  # the miss imports the provider
    assert sys.modules[name].IMPORTS == 1
    registry.add_provider(name)
    assert "not_there" not in registry.signal_kinds
    assert sys.modules[name].IMPORTS == 1 and registry.providers().count(name) == 1


def test_a_miss_names_the_known_names_and_how_to_register(fresh):
    with pytest.raises(PilcValueError, match=r"^law kind must be one of \['predictive', .*'robust', 'tuned'\], got 'nope' "
                                             r"\(a package adds one with pilc.harness.registry.law_kinds.register\(\)"):
        registry.law_kinds.lookup("nope")
    with pytest.raises(PilcValueError, match=r"^case must be one of \['chemical', 'robot'\], got 3"):
        registry.cases.lookup(3)


def test_a_name_is_registered_once_unless_replaced(fresh):
    def first(dt, duration):
        return np.ones(3)

    def second(dt, duration):
        return np.zeros(3)

    registry.signal_kinds.register("twice_test", first)
    registry.signal_kinds.register("twice_test", first)  # the same entry again is harmless
    with pytest.raises(PilcValueError, match=r"^signal kind 'twice_test' is already registered \(by test_registry\)"):
        registry.signal_kinds.register("twice_test", second)
    registry.signal_kinds.register("twice_test", second, replace=True)
    assert registry.signal_kinds.lookup("twice_test") is second


def test_a_provider_that_fails_raises_and_is_tried_again(fresh):
    name = _provider(fresh, "pilc_test_provider_broken", "raise RuntimeError('broken provider')\n")
    registry.add_provider(name)
    for _ in range(2):
        with pytest.raises(RuntimeError, match="broken provider"):
            registry.cases.lookup("anything")


def test_a_plugin_signal_kind_in_an_experiment_file(fresh):
    """A file names a plug-in's kind; its parameters without defaults are required; seeded ones get the seed."""
    name = _provider(fresh, "pilc_test_provider_signals", """
        import numpy as np
        from pilc.harness import registry

        @registry.signal_kinds.register("ramp_test")
        def ramp(dt, duration, slope, offset=0.0):
            return offset + slope * dt * np.arange(int(round(duration / dt)))[:, None]

        @registry.signal_kinds.register("noise_test")
        def noise(dt, duration, seed=0):
            return np.random.default_rng(seed).normal(size=(int(round(duration / dt)), 1))
    """)
    registry.add_provider(name)
    text = textwrap.dedent("""
        dt = 0.1
        trials = 2
        [model]
        tf = { num = [1.0], den = [1.0, 1.0] }
        [reference]
        kind = "ramp_test"
        duration = 1.0
        slope = 2.0
        [disturbance.output]
        kind = "noise_test"
        duration = 1.0
        [laws.p]
        kind = "phase_lead"
        gain = 0.5
    """)
    path = fresh / "ramp.toml"
    path.write_text(text)
    experiment = load_experiment(path)
    np.testing.assert_allclose(experiment.reference[:, 0], 0.2 * np.arange(10))
    assert callable(experiment.output_disturbance)  # drawn per seed
    assert not np.allclose(experiment.output_disturbance(1), experiment.output_disturbance(2))
    path.write_text(text.replace("slope = 2.0\n", ""))
    with pytest.raises(PilcValueError, match=r"\[reference\] needs 'slope'"):
        load_experiment(path)
    path.write_text(text.replace('kind = "ramp_test"', 'kind = "nope"'))
    with pytest.raises(PilcValueError, match=r"kind must be one of \['file', .*'sine', .*'ramp_test', 'noise_test'\], "
                                             r"got 'nope'"):
        load_experiment(path)


def test_a_plugin_case_and_law_kind(fresh):
    @registry.law_kinds.register("gain_test")
    def gain(experiment, gain=0.5):
        return pilc.PhaseLeadILC(gain=gain, lead=1, channels=experiment.model.n_outputs)

    @registry.cases.register("first_order_test")
    def case(seed):
        model = pilc.zoh(control.tf([1.0], [1.0, 1.0]), 0.1)
        experiment = pilc.Experiment("first_order_test", model, model, np.ones((20, 1)),
                                     {"g": pilc.LawSpec("gain_test", {"gain": 0.3})}, seeds=(seed,))
        return experiment, "g"

    loaded = load_case("first_order_test", seed=4)
    assert (loaded.name, loaded.main_law, loaded.seed) == ("first_order_test", "g", 4)
    assert loaded.law().gain == pytest.approx(0.3)


def test_loading_a_study_file_imports_the_studies_only_through_the_registry():
    """In a fresh interpreter with the studies' provider the only route to them, robot.toml still loads."""
    script = textwrap.dedent("""
        import sys
        import pilc.harness.registry as registry
        blocked = [name for name in sys.modules if name.startswith("pilc.studies")]
        for name in blocked:
            del sys.modules[name]
        from pilc.harness import files
        for table in (registry.cases, registry.signal_kinds, registry.robust_designs):
            table._entries = {k: v for k, v in table._entries.items() if k in ("sine", "piecewise_linear", "step",
                                                                                "filtered_square")}
        registry._imported.clear()
        experiment = files.load_experiment("examples/robot.toml")
        print(experiment.reference.shape, "pilc.studies.robot" in sys.modules)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["(221,", "2)", "True"]
