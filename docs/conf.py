"""Sphinx configuration of pilc's documentation site.

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html`` (README.md).
Warnings are errors: a reference to a pilc name that does not exist, a link
to a page that does not exist, a docstring Sphinx cannot parse and a
Markdown code block that raises (``_ext/executed_code.py``) all fail it.
"""

import importlib
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import pilc  # noqa: E402  (after the path set-up)

project = "pilc"
author = "the pilc developers"
release = version = pilc.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "executed_code",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "_templates", "_generated", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]

# Markdown: heading anchors for links such as page.md#section, and $...$ maths.
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

# API reference: one page per module, generated from the docstrings (numpydoc).
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"
# The package page (generated/pilc) lists every top-level name, from pilc.__all__ itself.
TOP_LEVEL_NAMES = [name for name, module in pilc._NAMES.items() if module != f"pilc.{name}"]
autosummary_context = {"top_level_names": TOP_LEVEL_NAMES}
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
numpydoc_class_members_toctree = False

# Every cross-reference must resolve. Names outside pilc cannot be checked
# offline (no intersphinx inventories), so they are let through.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|scipy|matplotlib|control|xarray|numba|pathlib|dask|tqdm|h5netcdf)(\..*)?"),
    (r"py:.*", r"(ndarray|array_like|callable|dict|list|tuple|str|int|float|bool|None|sequence|object)"),
]

executed_code_root = str(HERE.parent)
executed_code_in_source = ["figures"]  # writes _generated/, which the page shows

html_theme = "furo"
html_title = f"pilc {release}"
html_static_path = []


def _object(path):
    """The object at the dotted ``path`` (``pilc.X`` or ``pilc.module.X.attr``), or ``None``."""
    parts = path.split(".")
    for split in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        try:
            for name in parts[split:]:
                obj = getattr(obj, name)
        except AttributeError:
            return None
        return obj
    return None


def _canonical(obj):
    module = getattr(obj, "__module__", None)
    qualname = getattr(obj, "__qualname__", None)
    if isinstance(obj, type(sys)):
        return obj.__name__
    if module and qualname:
        return f"{module}.{qualname}"
    return None


def _resolve_alias(app, env, node, contnode):
    """Resolve ``pilc.Name`` (a re-export) to where ``Name`` is documented."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    module = node.get("py:module") or ""
    domain = env.get_domain("py")
    # A short name: the current module's, then each enclosing package's (a re-export there), then pilc's.
    packages = [module.rsplit(".", depth)[0] for depth in range(module.count(".") + 1)] if module else []
    candidates = [target] if target.startswith("pilc") else [f"{package}.{target}" for package in packages] + [
        f"pilc.{target}"]
    for candidate in candidates:
        if "." not in candidate:  # the package itself: documented under its own name, nothing to alias
            continue
        parent_path, short = candidate.rsplit(".", 1)
        parent = _object(parent_path)
        obj = _object(candidate)
        if obj is None and not isinstance(parent, type):
            continue
        canonical = None if obj is None else _canonical(obj)
        if canonical is None and isinstance(parent, type):  # a property or attribute (a field) of a class
            canonical = f"{_canonical(parent)}.{short}"
        if canonical is None:  # data: the one documented object of that name, nearest the reference
            package = parent_path
            while package and canonical is None:
                matches = [name for name in domain.objects if name.endswith(f".{short}") and name.startswith(package)]
                canonical = matches[0] if len(matches) == 1 else None
                package = package.rpartition(".")[0]
        if canonical and canonical != target:
            resolved = domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], canonical, node,
                                           contnode)
            if resolved is not None:
                return resolved
            resolved = domain.resolve_any_xref(env, node["refdoc"], app.builder, canonical, node, contnode)
            if resolved:
                return resolved[0][1]
    return None


def setup(app):
    app.connect("missing-reference", _resolve_alias)
