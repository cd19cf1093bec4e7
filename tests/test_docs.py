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


def test_the_tutorial_runs_as_written(monkeypatch):
    """docs/tutorial.md: every code block, in order, in one namespace, from the repository's root."""
    monkeypatch.chdir(ROOT)
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "tutorial.md").read_text(), flags=re.S)
    assert len(blocks) >= 8
    namespace = {}
    for number, block in enumerate(blocks, start=1):
        exec(compile(block, f"docs/tutorial.md block {number}", "exec"), namespace)
    result = namespace["result"]
    uncontrolled = float((namespace["reference"] ** 2).sum())
    for label in ("predictive", "norm_optimal"):
        assert result.E[label][-1] <= uncontrolled / 100
    assert result.E["norm_optimal"][4] < result.E["predictive"][4] < result.E["norm_optimal"][3]
    assert namespace["law"].trials_completed == 1
