"""Start-up: ``import pilc`` and the command line's parser load nothing heavy; the top-level names."""

import ast
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import pilc
from pilc.cli import _args

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "control", "matplotlib", "numba", "pilc.studies", "pilc.engine", "pilc.lti")


def _loaded_after(code, prefixes):
    """The modules starting with one of ``prefixes`` that a fresh interpreter has loaded after ``code``."""
    probe = (f"import sys\n{code}\n"
             f"print(sorted({{m.split('.')[0] if not m.startswith('pilc') else m for m in sys.modules "
             f"if m.startswith({tuple(prefixes)!r})}}))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    return eval(done.stdout.strip().splitlines()[-1])


def test_import_pilc_loads_no_figures_studies_or_cli():
    assert _loaded_after("import pilc", ("matplotlib", "pilc.studies", "pilc.cli")) == []


@pytest.mark.parametrize("argv", [["--help"], ["reproduce", "robot", "--help"], ["machine", "run", "--help"],
                                  ["reproduce", "chemical", "--seed", "-1"], ["run", "no_such_file.toml"],
                                  ["sweep", "x.toml", "--trials", "0"]])
def test_the_parser_and_its_errors_load_no_numerical_package(argv):
    """``pilc --help`` and a bad argument stay well under a second: argparse and the standard library only."""
    code = f"from pilc.cli.main import main\nstatus = main({argv!r})\nassert status in (0, 2), status"
    assert _loaded_after(code, HEAVY) == []


def test_top_level_names_resolve_lazily():
    for name in pilc.__all__:
        assert getattr(pilc, name) is not None
    assert set(pilc.__all__) <= set(dir(pilc))
    assert pilc.ExperimentResult.__module__ == "pilc.harness.experiment"
    assert pilc.errors.PilcValueError.__module__ == "pilc.errors"
    assert pilc.lti.models.zoh is pilc.zoh  # other subpackages load on first use too
    with pytest.raises(AttributeError, match="no attribute 'PilcValueError'"):
        pilc.PilcValueError  # noqa: B018  (moved to pilc.errors)


@pytest.mark.parametrize("name", list({module: name for name, module in reversed(pilc._NAMES.items())}.values()))
def test_each_top_level_name_resolves_first_in_a_fresh_interpreter(name):
    """Whatever name a script touches first resolves (no import cycle hidden by another name's
    imports), and only a submodule of pilc resolves to a module: one name per defining module
    (the others import the same modules)."""
    code = f"import pilc, types\nprint(isinstance(pilc.{name}, types.ModuleType))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr.strip().splitlines()[-1]
    assert done.stdout.strip() == str(pilc._NAMES[name] == f"pilc.{name}")


def test_the_api_page_lists_exactly_the_top_level_names():
    page = (ROOT / "docs" / "api.md").read_text()
    blocks = [part.split("```", 1)[0] for part in page.split("```{eval-rst}")[1:]]
    (block,) = [block for block in blocks if ".. currentmodule:: pilc" in block]
    listed = re.findall(r"^   (\w+)$", block, flags=re.MULTILINE)
    assert sorted(listed) == sorted(pilc.__all__)
    assert len(pilc.__all__) == len(set(pilc.__all__))


def test_version_has_one_source():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" in project["project"]["dynamic"] and "version" not in project["project"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "pilc._version.__version__"}
    from pilc._version import __version__

    assert pilc.__version__ == __version__


def test_the_parsers_reading_names_are_the_studys():
    from pilc.studies import chemical

    assert _args.CHEMICAL_READINGS == tuple(chemical.READINGS)
    assert _args.CHEMICAL_DEFAULT_READING == chemical.DEFAULT_READING


def test_the_kernel_cache_folder_follows_the_install(tmp_path):
    from pilc.engine.kernels import numba_cache_dir

    writable = tmp_path / "site" / "pilc" / "engine"
    writable.mkdir(parents=True)
    assert numba_cache_dir(writable, environ={}) is None  # numba's own place, beside the package
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    read_only = blocker / "engine"  # nothing can be created below a regular file
    assert numba_cache_dir(read_only, environ={"XDG_CACHE_HOME": str(tmp_path / "xdg")}) == str(
        tmp_path / "xdg" / "pilc" / "numba")
    assert numba_cache_dir(read_only, environ={"HOME": "unused"}).endswith(str(Path(".cache") / "pilc" / "numba"))
    assert numba_cache_dir(read_only, environ={"NUMBA_CACHE_DIR": str(tmp_path)}) is None  # the user's choice


def test_the_first_compilation_of_a_pilc_kernel_says_so_once(tmp_path):
    pytest.importorskip("numba")
    code = """
import io, sys
import numba
from pilc.engine import kernels

def make(module):
    def twice(x):
        return 2 * x
    twice.__module__ = module
    return numba.njit(twice)

sys.stderr = captured = io.StringIO()
make("somewhere.else")(1)
after_foreign = captured.getvalue()
make("pilc.probe")(1)
make("pilc.other_probe")(2.0)
sys.stderr = sys.__stderr__
print(repr(after_foreign))
print(repr(captured.getvalue()))
"""
    environ = {key: value for key, value in os.environ.items() if key != "PILC_DISABLE_NUMBA"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**environ, "NUMBA_CACHE_DIR": str(tmp_path)}, check=True)
    from pilc.engine.kernels import COMPILE_NOTICE

    after_foreign, after_pilc = map(ast.literal_eval, done.stdout.strip().splitlines()[-2:])
    assert COMPILE_NOTICE not in after_foreign
    assert after_pilc.count(COMPILE_NOTICE) == 1
