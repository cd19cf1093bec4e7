"""Docstrings: every public name has a numpydoc docstring, and the examples run; so does the tutorial."""

import doctest
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import matplotlib
import pytest

import pilc

matplotlib.use("Agg")
ROOT = Path(__file__).resolve().parents[1]

MODULES = [
    importlib.import_module(info.name)
    for info in pkgutil.walk_packages(pilc.__path__, prefix="pilc.")
]


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.__name__)
def test_doctests_pass(module):
    failures, _ = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert failures == 0


@pytest.mark.parametrize("name", pilc.__all__)
def test_public_names_have_docstrings(name):
    obj = getattr(pilc, name)
    assert inspect.getdoc(obj), f"pilc.{name} has no docstring"


def test_public_functions_document_parameters():
    """Public functions and classes taking arguments document them (numpydoc).

    Data classes document their fields under Attributes.
    """
    missing = []
    for name in pilc.__all__:
        obj = getattr(pilc, name)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)) or issubclass_safe(obj, BaseException):
            continue
        try:
            signature = inspect.signature(obj)
        except (TypeError, ValueError):
            continue
        doc = inspect.getdoc(obj) or ""
        takes_arguments = [p for p in signature.parameters if p not in ("self", "args", "kwargs")]
        if takes_arguments and "Parameters" not in doc and "Attributes" not in doc:
            missing.append(name)
    assert not missing, f"no Parameters section: {missing}"


def issubclass_safe(obj, cls):
    return inspect.isclass(obj) and issubclass(obj, cls)


def run_page(page, folder, least_blocks):
    """Every ```python block of ``docs/<page>``, in order, in one namespace, with ``folder`` as working folder."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / page).read_text(), flags=re.S)
    assert len(blocks) >= least_blocks
    namespace = {}
    for number, block in enumerate(blocks, start=1):
        exec(compile(block, f"docs/{page} block {number}", "exec"), namespace)
    return namespace


@pytest.fixture(scope="module")
def tutorial(tmp_path_factory):
    """The namespace of docs/tutorial.md run from a folder that is not the checkout."""
    with pytest.MonkeyPatch.context() as patch:
        folder = tmp_path_factory.mktemp("tutorial")
        patch.chdir(folder)
        return run_page("tutorial.md", folder, 8)


def test_the_tutorial_runs_as_written(tutorial):
    """docs/tutorial.md: every code block, in order, in one namespace, from a folder that is not the checkout."""
    namespace = tutorial
    result = namespace["result"]
    uncontrolled = float((namespace["reference"] ** 2).sum())
    for label in ("predictive", "norm_optimal"):
        assert result.E[label][-1] <= uncontrolled / 100
    assert result.E["norm_optimal"][4] < result.E["predictive"][4] < result.E["norm_optimal"][3]
    assert namespace["law"].trials_completed == 1


def test_the_tutorials_numbers_on_the_rate_of_normalised_norm_optimal_ilc(tutorial):
    """What the tutorial says of 1/(s+1)^2 with +10 % gain (R = 1, 0.1, 0.01), against the runs of its block.

    No noise: the runs are deterministic to rounding; the bands only hold the rounded words of the page.
    """
    lag_E = tutorial["lag_E"]
    ratios = {R: E[1:] / E[:-1] for R, E in lag_E.items()}
    assert 0.115 <= ratios[1.0][0] <= 0.125 and 0.645 <= ratios[1.0][-1] <= 0.655  # 88 % removed, then 35 %
    assert lag_E[0.01][3] / lag_E[0.01][0] < 1.5e-6 and 0.865 <= ratios[0.01][-1] <= 0.875
    assert lag_E[0.01][-1] < lag_E[0.1][-1] < lag_E[1.0][-1]
    assert not all(0.4 <= r <= 0.6 for r in ratios[1.0])  # not "about half per trial"


def test_the_first_hour_page_runs_as_written_and_says_what_its_runs_show(monkeypatch, tmp_path):
    """docs/first_hour.md: every block, from an empty folder; the numbers its prose quotes."""
    monkeypatch.chdir(tmp_path)
    namespace = run_page("first_hour.md", tmp_path, 4)
    result = namespace["result"]
    E = result.E
    assert 250 <= E["norm_optimal"][0] / E["norm_optimal"][-1] <= 290  # "about 270-fold in eight trials"
    assert result.best_at(1) == ["predictive"] and result.best_at(8) == ["norm_optimal"]
    assert abs(E["predictive"][-1] / E["predictive"][0] - 1) < 0.05  # holds its error
    assert E["phase_lead"][-1] > 10 * E["norm_optimal"][-1]
    assert (tmp_path / "my-plant.png").stat().st_size > 0 and (tmp_path / "my-plant" / "summary.json").exists()
    assert "first_hour" in (ROOT / "docs" / "index.md").read_text()
