"""The import-layer contract of docs/architecture.md, checked on the source with ``ast``.

Every import of every module under src/pilc counts: at the top, inside functions,
and string imports (``importlib.import_module("...")``, ``__import__("...")``).
A module may import its own layer and the layers below it, never one above. The
package root (``pilc/__init__.py``) is the composition root above every layer.
"""

import ast
import functools
from pathlib import Path

import pytest

SOURCE = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SOURCE / "pilc"

LAYERS = (
    ("pilc.errors", "pilc._validation", "pilc._version", "pilc._content"),
    ("pilc.results", "pilc.viz"),
    ("pilc.lti", "pilc.signals"),
    ("pilc.engine.kernels", "pilc.engine.packing"),
    ("pilc.design",),
    ("pilc.laws",),
    ("pilc.constrained",),
    ("pilc.export",),
    ("pilc.engine",),
    ("pilc.analysis",),
    ("pilc.robust",),
    ("pilc.harness",),
    ("pilc.sweeps", "pilc.machine"),
    ("pilc.studies",),
    ("pilc.cli",),
)
"""Bottom to top; each entry a package (folder) or a module; a module listed in a lower layer than
its package (the compiled loops, which laws and constrained call) takes that lower layer."""

KNOWN_VIOLATIONS = set()
"""Imports that break the contract today, each with the branch that removes it: delete an entry when it lands."""

DYNAMIC_IMPORTERS = {"pilc.harness.registry"}
"""Modules that may import a module whose name is not a literal: the registry imports the declared providers."""

TOP = {"pilc", "pilc.cli"}
"""The package root and the command line: nothing is above them, so their dynamic imports cannot point up."""


def _module_name(path):
    parts = list(path.relative_to(SOURCE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


@functools.cache
def _tree(path):
    return ast.parse(path.read_text(encoding="utf-8"))


def _resolve(module, node):
    """The absolute module a ``from ... import`` names (relative imports resolved)."""
    if not node.level:
        return node.module
    package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
    base = package.split(".")
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module):
    """``[(imported module, line, how)]`` of every import in ``module``; ``how`` is "import", "from",
    "from-root" (``from pilc import X``), "string" or "dynamic" (a name that is not a literal)."""
    found = []
    for node in ast.walk(_tree(MODULES[module])):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno, "root" if alias.name == "pilc" else "import") for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node)
            for alias in node.names:
                full = f"{target}.{alias.name}"
                if target == "pilc":
                    found.append(("pilc", node.lineno, "from-root"))
                found.append((full if full in MODULES else target, node.lineno, "from"))
        elif isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", None)
            if name in ("import_module", "__import__") and node.args:
                argument = node.args[0]
                if isinstance(argument, ast.Constant) and isinstance(argument.value, str):
                    found.append((argument.value, node.lineno, "string"))
                else:
                    found.append((ast.unparse(argument), node.lineno, "dynamic"))
    return found


def _layer(module):
    for index, group in enumerate(LAYERS):
        if any(module == entry or module.startswith(entry + ".") for entry in group):
            return index
    return None


def _violations():
    """Every import that points up a layer or into the package root: ``{(importer, imported): {lines}}``."""
    found = {}
    for module in MODULES:
        if module == "pilc":
            continue
        own = _layer(module)
        for imported, line, how in _imports(module):
            if how == "dynamic" or not imported.startswith("pilc"):
                continue
            if imported == "pilc" and how in ("from-root", "root"):
                found.setdefault((module, "pilc"), set()).add(line)
                continue
            if imported == "pilc":
                continue
            target = _layer(imported)
            if target is not None and own is not None and target > own:
                found.setdefault((module, imported), set()).add(line)
    return found


def test_every_module_has_a_layer():
    missing = sorted(m for m in MODULES if m != "pilc" and _layer(m) is None)
    assert not missing, f"add these modules' folders to LAYERS (and to docs/architecture.md): {missing}"


def test_imports_point_down_the_layers():
    new = {pair: lines for pair, lines in _violations().items() if pair not in KNOWN_VIOLATIONS}
    assert not new, "imports that point up a layer or into the package root (see docs/architecture.md):\n" + "\n".join(
        f"  {importer} (line {', '.join(map(str, sorted(lines)))}) imports {imported}" for (importer, imported), lines in
        sorted(new.items()))


def test_known_violations_are_still_there():
    """An entry of KNOWN_VIOLATIONS whose import is gone must be deleted, so the list stays the truth."""
    gone = sorted(KNOWN_VIOLATIONS - set(_violations()))
    assert not gone, f"delete these fixed entries from KNOWN_VIOLATIONS: {gone}"


def test_no_module_below_studies_imports_studies():
    offenders = []
    for module in MODULES:
        if module in TOP or module.startswith(("pilc.studies", "pilc.cli")):
            continue
        offenders += [(module, line, imported) for imported, line, _ in _imports(module)
                      if imported == "pilc.studies" or imported.startswith("pilc.studies.")]
    assert not offenders, f"core modules import the studies (register in pilc.harness.registry instead): {offenders}"


def test_no_core_module_names_a_study_module_as_data():
    """A table of study module paths in core is an import of the studies by another name (docstrings aside)."""
    offenders = []
    for module, path in MODULES.items():
        if module in TOP or module.startswith(("pilc.studies", "pilc.cli")):
            continue
        tree = _tree(path)
        docstrings = {id(node.value) for node in ast.walk(tree) if isinstance(node, ast.Expr)}
        offenders += [(module, node.lineno, node.value) for node in ast.walk(tree)
                      if isinstance(node, ast.Constant) and isinstance(node.value, str)
                      and node.value.startswith("pilc.studies") and id(node) not in docstrings]
    assert not offenders, offenders


def test_dynamic_imports_are_declared():
    """An import of a computed name hides its target from this contract; only the registry may do it."""
    offenders = [(module, line, expression) for module in MODULES if module not in TOP | DYNAMIC_IMPORTERS
                 for expression, line, how in _imports(module) if how == "dynamic"]
    assert not offenders, offenders


def test_imports_are_absolute():
    relative = [(module, node.lineno) for module, path in MODULES.items()
                for node in ast.walk(_tree(path))
                if isinstance(node, ast.ImportFrom) and node.level]
    assert not relative, f"write imports absolute (from pilc.x import y): {relative}"


def test_laws_do_not_define_new():
    """A law is what its constructor builds: no ``__new__`` choosing a subclass (laws/ and constrained/)."""
    offenders = [(module, node.lineno) for module, path in MODULES.items()
                 if module.startswith(("pilc.laws", "pilc.constrained"))
                 for node in ast.walk(_tree(path))
                 if isinstance(node, ast.FunctionDef) and node.name == "__new__"]
    assert not offenders, offenders


# The checks above, on small sources, so that each would fail on the import it is there to catch.

def _check(tmp_path, monkeypatch, files):
    root = tmp_path / "src"
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    monkeypatch.setitem(globals(), "SOURCE", root)
    monkeypatch.setitem(globals(), "MODULES", {_module_name(path): path for path in sorted(root.rglob("*.py"))})
    return _violations()


@pytest.mark.parametrize("source, expected", [
    ("from pilc.engine.simulate import simulate_trials\n", ("pilc.laws.x", "pilc.engine.simulate")),
    ("def f():\n    import pilc.harness.files\n", ("pilc.laws.x", "pilc.harness.files")),
    ("import importlib\nimportlib.import_module('pilc.studies.robot')\n", ("pilc.laws.x", "pilc.studies.robot")),
    ("from pilc import __version__\n", ("pilc.laws.x", "pilc")),
    ("from ..engine import simulate\n", ("pilc.laws.x", "pilc.engine.simulate")),
])
def test_an_upward_import_is_caught(tmp_path, monkeypatch, source, expected):
    found = _check(tmp_path, monkeypatch, {"pilc/__init__.py": "", "pilc/laws/__init__.py": "",
                                           "pilc/laws/x.py": source, "pilc/engine/__init__.py": "",
                                           "pilc/engine/simulate.py": "", "pilc/harness/__init__.py": "",
                                           "pilc/harness/files.py": ""})
    assert expected in found


def test_a_downward_import_passes(tmp_path, monkeypatch):
    found = _check(tmp_path, monkeypatch, {"pilc/__init__.py": "from pilc import studies\n",
                                           "pilc/laws/__init__.py": "", "pilc/lti/__init__.py": "",
                                           "pilc/lti/models.py": "",
                                           "pilc/laws/x.py": "from pilc.lti.models import zoh\nimport numpy\n"})
    assert found == {}
