"""Property-based checks of the TOML reader and the sweep/plan layer (issue 22; hypothesis, derandomised).

* The reader: a valid experiment file with one value replaced by a random
  TOML value (numbers of any size, NaN, infinities, strings, booleans,
  nested arrays, tables) is either read into an experiment whose laws build,
  or refused with a :class:`pilc.PilcError` that names the file; no other
  exception escapes, and a refusal names the key's table.
* The plan: for random axes, ``parse_axis`` and ``make_axes`` either refuse
  with a PilcError or give a grid whose tasks fill every cell exactly once,
  whose first cells are the tasks' first cells, and whose fingerprint is the
  same for whole numbers written as integers or floats, and differs when a
  value differs.
"""

import json
import math
import textwrap
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pilc
from pilc import PilcError
from pilc.harness.files import read_experiment
from pilc.laws.base import ILCLaw

SETTINGS = settings(max_examples=150, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

BASE = {
    "name": '"prop"',
    "dt": "0.1",
    "trials": "2",
    "seeds": "[0]",
    "noise_std": "0.001",
    "model.tf.num": "[1.0]",
    "model.tf.den": "[1.0, 1.0]",
    "model.discrete": "false",
    "plant.gain_error": "0.1",
    "plant.delay": "0",
    "plant.quantisation": "0.0",
    "plant.input_limits": "[-10.0, 10.0]",
    "reference.frequency": "0.5",
    "reference.duration": "1.5",
    "reference.amplitude": "1.0",
    "laws.pl.kind": '"phase_lead"',
    "laws.pl.gain": "0.5",
    "laws.pl.lead": "1",
    "output.format": '"npz"',
}

TEMPLATE = textwrap.dedent(
    """
    name = {name}
    dt = {dt}
    trials = {trials}
    seeds = {seeds}
    noise_std = {noise_std}
    [model]
    discrete = {model.discrete}
    tf = {{num = {model.tf.num}, den = {model.tf.den}}}
    [plant]
    gain_error = {plant.gain_error}
    delay = {plant.delay}
    quantisation = {plant.quantisation}
    input_limits = {plant.input_limits}
    [reference]
    kind = "sine"
    frequency = {reference.frequency}
    duration = {reference.duration}
    amplitude = {reference.amplitude}
    [laws.pl]
    kind = {laws.pl.kind}
    gain = {laws.pl.gain}
    lead = {laws.pl.lead}
    [output]
    format = {output.format}
    """
)


def _toml_float(value):
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    text = repr(value)
    return text if any(c in text for c in ".e") else text + ".0"


scalars = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1).map(str),
    st.sampled_from([0, 1, -1, 2, 10**9, 10**15]).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(_toml_float),
    st.sampled_from([0.0, 1e-320, 1e-300, 1e300, 1e308, -1e308, 0.5, -0.5]).map(_toml_float),
    st.booleans().map(lambda b: "true" if b else "false"),
    st.text(max_size=12).map(json.dumps),
    st.sampled_from(['"0-3"', '"3-1"', '"0-99999999999"', '"no"', '"../x"', '"a/b"', '".."', '"phase_lead"',
                     '"norm_optimal"', '"nc"', '"npz"', '""']),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4).map(lambda items: "[" + ", ".join(items) + "]"),
        st.dictionaries(st.sampled_from(["a", "num", "den", "x"]), inner, max_size=2).map(
            lambda table: "{" + ", ".join(f"{k} = {v}" for k, v in table.items()) + "}"),
    ),
    max_leaves=8,
)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("properties")


def _file(folder, replaced):
    text = TEMPLATE
    for key, value in {**BASE, **replaced}.items():
        text = text.replace("{" + key + "}", value)
    path = folder / "prop.toml"
    path.write_text(text.replace("{{", "{").replace("}}", "}"))
    return path


def test_the_template_is_a_valid_experiment(folder):
    experiment, output = read_experiment(_file(folder, {}))
    assert experiment.name == "prop" and output == {"format": "npz"}
    assert isinstance(experiment.build("pl", 0), ILCLaw)


@SETTINGS
@given(key=st.sampled_from(sorted(BASE)), value=values)
def test_one_random_value_is_read_or_refused_by_name(folder, key, value):
    path = _file(folder, {key: value})
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            experiment, _ = read_experiment(path)
            law = experiment.build("pl", experiment.seeds[0])
    except PilcError as exc:
        message = str(exc)
        assert "\n" not in message.strip() or "TOML" in message, message
        assert str(path) in message or key.split(".")[-1] in message, (key, value, message)
        return
    assert isinstance(law, ILCLaw)
    assert np.all(np.isfinite(experiment.reference))
    assert len(set(experiment.seeds)) == len(experiment.seeds)
    for name in ("A", "B", "C"):
        assert np.all(np.isfinite(getattr(experiment.model, name)))


# ---------------------------------------------------------------------- the plan layer
def _experiment():
    model = (np.array([[0.8, 0.2], [0.0, 0.6]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), 0.1)
    laws = {
        "phase_lead": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1}),
        "other": pilc.LawSpec("phase_lead", {"gain": 0.3, "lead": 1}),
    }
    return pilc.Experiment("plan", model, model, np.sin(np.linspace(0, np.pi, 12)) ** 2, laws, n_trials=2)


EXPERIMENT = _experiment()
AXIS_NAMES = ["gain_error", "delay", "quantisation", "noise_std", "law", "phase_lead.gain", "other.gain",
              "phase_lead.lead", "unknown", "phase_lead.", "input_limits"]
axis_values = st.one_of(
    st.lists(st.integers(min_value=-3, max_value=6), min_size=0, max_size=4),
    st.lists(st.floats(min_value=-0.5, max_value=3.0), min_size=1, max_size=3),
    st.lists(st.sampled_from(["phase_lead", "other", "x", 0.1, None, True]), min_size=1, max_size=3),
    st.just([]),
    st.text(max_size=3),
)


@SETTINGS
@given(axes=st.dictionaries(st.sampled_from(AXIS_NAMES), axis_values, max_size=3),
       seeds=st.lists(st.integers(min_value=0, max_value=5), min_size=1, max_size=4),
       group=st.integers(min_value=1, max_value=4))
def test_a_grid_is_refused_or_its_tasks_fill_every_cell_once(axes, seeds, group):
    from pilc.sweeps.axes import make_axes
    from pilc.sweeps.plan import SweepSpec, check_seeds

    try:
        seeds = check_seeds(seeds)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            labels, made = make_axes(EXPERIMENT, axes, n_seeds=len(seeds))
    except PilcError as exc:
        assert str(exc), "an empty message"
        return
    spec = SweepSpec(EXPERIMENT, labels, made, seeds, min(group, len(seeds)))
    counts = np.zeros(spec.n_cells, dtype=int)
    for index in range(spec.n_tasks):
        cells = spec.cells(index)
        counts[cells.ravel()] += 1
        assert spec.task_runs(index) == cells.shape[1]
    assert np.all(counts == 1)
    firsts = spec.first_cells()
    assert [int(f) for f in firsts] == [int(spec.cells(i).min()) for i in range(spec.n_tasks)]


numeric_axes = st.dictionaries(
    st.sampled_from(["gain_error", "noise_std", "phase_lead.gain"]),
    st.lists(st.integers(min_value=1, max_value=4), min_size=1, max_size=3, unique=True),
    min_size=1, max_size=2,
)


@settings(max_examples=40, derandomize=True, deadline=None, database=None)
@given(axes=numeric_axes)
def test_the_fingerprint_is_by_value(axes):
    from pilc.sweeps.axes import make_axes
    from pilc.sweeps.plan import SweepSpec

    def fingerprint(given):
        labels, made = make_axes(EXPERIMENT, given)
        return SweepSpec(EXPERIMENT, labels, made, (0,), 1).fingerprint()

    as_ints = {name: [v / 10 if name == "gain_error" else v for v in values] for name, values in axes.items()}
    as_floats = {name: [float(v) for v in values] for name, values in as_ints.items()}
    assert fingerprint(as_ints) == fingerprint(as_floats)
    name = sorted(as_floats)[0]
    changed = {**as_floats, name: [v + 0.5 for v in as_floats[name]]}
    assert fingerprint(changed) != fingerprint(as_floats)


@settings(max_examples=200, derandomize=True, deadline=None, database=None)
@given(text=st.one_of(
    st.text(max_size=30),
    st.builds(lambda n, v: f"{n}={v}", st.sampled_from(["delay", "gain_error", "x", ""]),
              st.one_of(st.text(alphabet="0123456789.,:-[]elog ", max_size=20),
                        st.sampled_from(["0:1:100000000", "1:2:3:log", "0:0:0", "[1,", "[[1,2]]", "1,,2",
                                         "nan", "inf,1", "1e400", "-1:1:3:log"]))),
))
def test_parse_axis_returns_values_or_refuses(text):
    from pilc.sweeps.axes import parse_axis

    try:
        name, values = parse_axis(text)
    except PilcError as exc:
        assert str(exc)
        return
    assert isinstance(name, str) and name
    assert isinstance(values, list) and 1 <= len(values) <= 10_000 or text.split("=", 1)[1].strip().startswith("[")
