"""Sphinx extension: run every ```python block of a Markdown page, in order, and show its output.

Each page's blocks run in one namespace, in a temporary working folder that
holds a link to the repository's ``examples/``, so that a page can read the
examples and write files without touching the checkout. What a block prints
is inserted after it as a ``text`` block. A block that raises fails the
build (the warning names the page and the block's line; ``sphinx-build -W``
turns it into an error). A block written as an interactive session
(``>>>`` prompts, the expected output under each) is run as a doctest
instead: it already shows its output, and any difference from it fails the
build. A block right after the line ``<!-- not executed -->`` is shown but
not run (code that needs something the build does not have, such as a
running plant server).

Configuration: ``executed_code_root`` (the repository's root, default the
folder above the source folder), ``executed_code_pages`` (glob patterns of
the pages whose blocks run, default every page) and
``executed_code_in_source`` (pages that run in the source folder itself,
to write files the page then shows, such as figures).
"""

import contextlib
import doctest
import fnmatch
import io
import os
import re
import tempfile
import time
import traceback
from pathlib import Path

from sphinx.util import logging

logger = logging.getLogger(__name__)

_BLOCK = re.compile(r"^(?P<skip><!-- not executed -->\n)?```python[^\n]*\n(?P<code>.*?)^```[ \t]*$", re.M | re.S)


def _run_blocks(source, docname, root, workdir=None):
    """``source`` with each block's output inserted after it; warns for a block that raises."""
    pieces, last, namespace = [], 0, {"__name__": f"docs.{docname}"}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="pilc-docs-") as scratch:
        folder = workdir or scratch
        examples = Path(root) / "examples"
        if workdir is None and examples.is_dir():
            os.symlink(examples, Path(folder) / "examples")
        previous = os.getcwd()
        os.chdir(folder)
        try:
            for match in _BLOCK.finditer(source):
                pieces.append(source[last:match.end()])
                last = match.end()
                if match.group("skip"):
                    continue
                line = source.count("\n", 0, match.start()) + 2
                if match.group("code").lstrip().startswith(">>>"):
                    _run_session(match.group("code"), namespace, docname, line)
                    continue
                output = io.StringIO()
                try:
                    with contextlib.redirect_stdout(output):
                        exec(compile(match.group("code"), f"{docname}.md, line {line}", "exec"), namespace)
                except Exception:  # noqa: BLE001 - every failure of a documented example is reported
                    logger.warning("code block failed:\n%s", traceback.format_exc(limit=-3),
                                   location=(docname, line), type="executed_code", subtype="failed")
                    continue
                text = output.getvalue().rstrip()
                if text:
                    pieces.append(f"\n\n```text\n{text}\n```")
        finally:
            os.chdir(previous)
            import matplotlib.pyplot as plt

            plt.close("all")
    pieces.append(source[last:])
    logger.info("executed the code of %s in %.1f s", docname, time.perf_counter() - started)
    return "".join(pieces)


def _run_session(code, namespace, docname, line):
    """Run an interactive-session block as a doctest in ``namespace``; warn with the report if it differs."""
    test = doctest.DocTestParser().get_doctest(code, namespace, f"{docname}.md", f"{docname}.md", line - 1)
    report = io.StringIO()
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    runner.run(test, out=report.write, clear_globs=False)
    namespace.update(test.globs)  # later blocks see the session's names
    if runner.failures:
        logger.warning("code block failed (its output differs from the page):\n%s", report.getvalue(),
                       location=(docname, line), type="executed_code", subtype="failed")


def _source_read(app, docname, source):
    patterns = app.config.executed_code_pages
    if not any(fnmatch.fnmatch(docname, pattern) for pattern in patterns):
        return
    path = Path(app.env.doc2path(docname))
    if path.suffix != ".md":
        return
    workdir = str(app.srcdir) if docname in app.config.executed_code_in_source else None
    source[0] = _run_blocks(source[0], docname, app.config.executed_code_root or Path(app.srcdir).parent, workdir)


def setup(app):
    import matplotlib

    matplotlib.use("Agg")
    app.add_config_value("executed_code_root", None, "env")
    app.add_config_value("executed_code_pages", ["*"], "env")
    app.add_config_value("executed_code_in_source", [], "env")
    app.connect("source-read", _source_read)
    return {"version": "1.0", "parallel_read_safe": False, "parallel_write_safe": True}
