"""The documentation site's build fails on a broken reference, a broken link or a failing code block.

A code block is a script (run, its output shown) or an interactive session
(``>>>``, run as a doctest against the output the page shows).

Each case builds a one-page site with the real configuration (docs/conf.py:
warnings are errors, every reference checked, every Python block run). The
whole site is built by the README's docs command in CI. Skipped without the
``docs`` extra.
"""

from pathlib import Path

import pytest

pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")
pytest.importorskip("numpydoc")

from sphinx.cmd.build import main as sphinx_build  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::PendingDeprecationWarning")

DOCS = Path(__file__).resolve().parents[1] / "docs"

PAGES = {
    "good": "# Good\n\nSee {func}`pilc.zoh` (a re-export) and [the other page](other.md).\n\n"
            "```{eval-rst}\n.. autofunction:: pilc.lti.models.zoh\n```\n\n"
            "```python\nimport pilc\nprint(pilc.InternalModel.ramp().coefficients.tolist())\n```\n\n"
            "```python\n>>> pilc.InternalModel(integrators=1).coefficients.tolist()\n[1.0, -1.0]\n```\n",
    "broken reference": "# Bad\n\nSee {func}`pilc.no_such_function`.\n",
    "broken link": "# Bad\n\nSee [a page that is not there](missing.md).\n",
    "failing code block": "# Bad\n\n```python\nimport pilc\npilc.InternalModel(integrators=-1)\n```\n",
    "session with other output": "# Bad\n\n```python\n>>> import pilc\n"
                                 ">>> pilc.InternalModel(integrators=1).coefficients.tolist()\n[1.0, -2.0]\n```\n",
}


def _build(tmp_path, page):
    source = tmp_path / "source"
    source.mkdir()
    (source / "conf.py").write_text(
        "import runpy\n"
        f"globals().update(runpy.run_path({str(DOCS / 'conf.py')!r}))\n"
        "exclude_patterns = ['_build']\n"
    )
    (source / "index.md").write_text(page + "\n```{toctree}\nother\n```\n")
    (source / "other.md").write_text("# Other\n\nNothing here.\n")
    return sphinx_build(["-W", "--keep-going", "-q", "-b", "html", str(source), str(tmp_path / "html")])


def test_a_correct_page_builds_and_shows_its_code_output(tmp_path):
    assert _build(tmp_path, PAGES["good"]) == 0
    html = (tmp_path / "html" / "index.html").read_text()
    assert "[1.0, -2.0, 1.0]" in html  # the block ran and its output is on the page


@pytest.mark.parametrize("case", ["broken reference", "broken link", "failing code block", "session with other output"])
def test_the_build_fails(case, tmp_path, capsys):
    assert _build(tmp_path, PAGES[case]) != 0
    err = capsys.readouterr().err
    expected = {"broken reference": "pilc.no_such_function", "broken link": "missing",
                "failing code block": "code block failed",
                "session with other output": "its output differs from the page"}[case]
    assert expected in err
