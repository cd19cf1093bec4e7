"""A survey of bad input on pilc's newer surfaces (issue 22): what each one does with it.

    PYTHONPATH=src python benchmarks/bad_input_survey.py [--timeout 20] [--only SURFACE] [--list] [--verbose]

Every case is one bad input (or a demanding but valid one) given to one
surface: experiment files through ``pilc.load_experiment`` (``toml``) and
through ``pilc run`` (``cli-run``), the other commands (``cli-other``),
models (``models``), names that become files (``names``), result files
(``load``), sweeps and stores (``sweep``), robust design and identification
(``robust``) and input constraints (``constraints``). Each case runs in a
worker process with a time limit and is counted as exactly one of

* ``hang`` - no answer within the time limit;
* ``lost`` - a file outside the output folder was written, or an existing
  file replaced without ``--overwrite``, or a multi-file run wrote results
  before refusing a later file;
* ``silent`` - bad input accepted (a result returned, exit status 0);
* ``raw`` - an exception that is not a :class:`pilc.PilcError` (or, on the
  command line, a traceback);
* ``misleading`` - refused, but the message does not name what was wrong;
* ``clean`` - refused in one line naming the parameter, or (for a valid
  case) run correctly.

The script only uses pilc's public API and command line, so it runs on any
checkout: ``PYTHONPATH=/path/to/other/src python benchmarks/bad_input_survey.py``
gives that version's counts.
"""

import argparse
import contextlib
import io
import json
import multiprocessing
import os
import shutil
import sys
import tempfile
import textwrap
import time
import traceback
from collections import Counter, defaultdict
from pathlib import Path

KINDS = ("hang", "lost", "silent", "raw", "misleading", "clean")

# --------------------------------------------------------------------------- experiment files
BASE = {
    "name": '"survey"', "dt": "0.1", "trials": "2", "seeds": "[0]", "noise_std": "0.001",
    "model.discrete": "false", "model.tf.num": "[1.0]", "model.tf.den": "[1.0, 1.0]",
    "plant.gain_error": "0.1", "plant.delay": "0", "plant.quantisation": "0.0", "plant.input_limits": "[-10.0, 10.0]",
    "reference.frequency": "0.5", "reference.duration": "1.5", "reference.amplitude": "1.0",
    "laws.pl.kind": '"phase_lead"', "laws.pl.gain": "0.5", "laws.pl.lead": "1", "output.format": '"npz"',
}
TEMPLATE = """name = {name}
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


def experiment_text(**replaced):
    text = TEMPLATE
    values = {**BASE, **{key.replace("__", "."): value for key, value in replaced.items()}}
    for key, value in values.items():
        text = text.replace("{" + key + "}", value)
    return text.replace("{{", "{").replace("}}", "}")


GENERIC_BAD = ["nan", "inf", "-inf", '"1"', "true", "{a = 1}", '"x"']
"""Values no numeric key takes."""

BAD_VALUES = {
    "dt": ["[]", "0", "-0.1", "1e-320", "[0.1]", "1e400"],
    "trials": ["[]", "0", "-1", "2.0", "2.5", "10000000000000", "[2]"],
    "seeds": ['"0-99999999999"', '"3-1"', '"a-b"', "[1, 1]", "[-1]", "[0.5]", "[]", '["0"]', "[[0]]"],
    "noise_std": ["-1", "1e308", "[0.1, 0.2]", "[[0.1]]"],
    "model.discrete": ['"no"', '"false"', "0", "1", '"true"'],
    "model.tf.num": ["[nan]", "[inf]", '"x"', "[]", '["a"]', "[1, 2, 3]", "[[1], 2]", "{a = 1}", "[true]"],
    "model.tf.den": ["[nan, 1]", "[1, inf]", "[]", "[0, 0]", '"x"', "[[0], 0]", "[[1, 1], []]", "[1e400, 1]", "[0]"],
    "plant.gain_error": ["-1", "-2", "[0.1, 0.2]", "[]"],
    "plant.delay": ["[]", "-1", "0.5", "10000000", "1e3"],
    "plant.quantisation": ["[]", "-1", "1e-320"],
    "plant.input_limits": ["[1]", "[1, -1]", "[nan, 1]", '["a", 1]', "1", "[1, 2, 3]"],
    "reference.frequency": ["[]", "-1"],
    "reference.duration": ["[]", "0", "-1", "1e12"],
    "reference.amplitude": [],
    "laws.pl.kind": ['"nope"', "1", "[]", '""'],
    "laws.pl.gain": ["0", "-1", "[]", "[[1, 2]]"],
    "laws.pl.lead": ["[]", "-1", "0.5", "100000000"],
    "output.format": ['"csv"', "1", "true"],
    "name": ['"../../escaped"', '"a/b"', '".."', '""', '".hidden"', "1", '"' + "x" * 150 + '"'],
}
GENERIC_KEYS = ("dt", "trials", "noise_std", "plant.gain_error", "plant.delay", "plant.quantisation",
                "reference.frequency", "reference.duration", "reference.amplitude", "laws.pl.gain", "laws.pl.lead")

STRUCTURAL = {
    "no dt": ("dt = 0.1\n", ""),
    "no model": None,
    "empty laws": None,
    "unknown top key": ("trials = 2\n", "trials = 2\nsurprise = 1\n"),
    "unknown model key": ("[model]\n", "[model]\nzz = 1\n"),
    "two model kinds": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "tf = {num = [1.0], den = [1.0, 1.0]}\nss = {A = [[0.5]], B = [[1.0]], C = [[1.0]]}\n"),
    "ragged ss": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "ss = {A = [[1, 2], [3]], B = [[1], [1]], C = [[1, 0]]}\n"),
    "non-square ss": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "ss = {A = [[1, 2]], B = [[1]], C = [[1, 0]]}\n"),
    "B rows wrong": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "ss = {A = [[0.5]], B = [[1], [1]], C = [[1]]}\n"),
    "string ss": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", 'ss = {A = "x", B = [[1]], C = [[1]]}\n'),
    "nan ss": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "ss = {A = [[nan]], B = [[1]], C = [[1]]}\n"),
    "missing npz": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", 'npz = "missing.npz"\n'),
    "garbage npz": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", 'npz = "garbage.npz"\n'),
    "partial npz": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", 'npz = "partial.npz"\n'),
    "complex npz": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", 'npz = "complex.npz"\n'),
    "npz as number": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "npz = 3\n"),
    "bad csv": ('kind = "sine"\nfrequency = 0.5\nduration = 1.5\namplitude = 1.0\n', 'kind = "file"\npath = "bad.csv"\n'),
    "complex npy": ('kind = "sine"\nfrequency = 0.5\nduration = 1.5\namplitude = 1.0\n', 'kind = "file"\npath = "complex.npy"\n'),
    "pickled npy": ('kind = "sine"\nfrequency = 0.5\nduration = 1.5\namplitude = 1.0\n', 'kind = "file"\npath = "object.npy"\n'),
    "nan npy": ('kind = "sine"\nfrequency = 0.5\nduration = 1.5\namplitude = 1.0\n', 'kind = "file"\npath = "nan.npy"\n'),
    "missing csv": ('kind = "sine"\nfrequency = 0.5\nduration = 1.5\namplitude = 1.0\n', 'kind = "file"\npath = "no.csv"\n'),
    "txt signal": ('kind = "sine"\nfrequency = 0.5\nduration = 1.5\namplitude = 1.0\n', 'kind = "file"\npath = "x.txt"\n'),
    "empty npy": ('kind = "sine"\nfrequency = 0.5\nduration = 1.5\namplitude = 1.0\n', 'kind = "file"\npath = "empty.npy"\n'),
    "unknown signal": ('kind = "sine"\n', 'kind = "triangle"\n'),
    "unknown reference key": ("amplitude = 1.0\n", "amplitude = 1.0\nwobble = 2\n"),
    "law without kind": ('kind = "phase_lead"\n', ""),
    "unknown law key": ("lead = 1\n", "lead = 1\nfrobnicate = 2\n"),
    "law label slash": ("[laws.pl]", '[laws."../good/pl"]'),
    "law label dot": ("[laws.pl]", '[laws.".x"]'),
    "law label nul": ("[laws.pl]", '[laws."a\\u0000b"]'),
    "law label long": ("[laws.pl]", '[laws."' + "y" * 120 + '"]'),
    "output folder number": ('format = "npz"\n', 'format = "npz"\nfolder = 3\n'),
    "unknown output key": ('format = "npz"\n', 'format = "npz"\ncolour = "red"\n'),
    "deep nesting": ("trials = 2\n", "trials = 2\nx = " + "[" * 3000 + "]" * 3000 + "\n"),
    "not toml": ("[model]\n", "[model\n"),
    "not utf-8": None,
    "disturbance huge": ("[laws.pl]", '[disturbance.output]\nkind = "step"\nsize = 1e300\ntime = 0.5\nduration = 1.5\n[laws.pl]'),
    "disturbance between": ("[laws.pl]", '[disturbance.output]\nkind = "step"\nsize = 1.0\ntime = 0.5\nduration = 1.5\nbetween_trials = "sometimes"\n[laws.pl]'),
    "disturbance string size": ("[laws.pl]", '[disturbance.input]\nkind = "step"\nsize = "big"\ntime = 0.5\nduration = 1.5\n[laws.pl]'),
    "robust design missing": ('kind = "phase_lead"\ngain = 0.5\nlead = 1\n', 'kind = "robust"\ndesign = "nothere.json"\n'),
    "robust design number": ('kind = "phase_lead"\ngain = 0.5\nlead = 1\n', 'kind = "robust"\ndesign = 3\n'),
    "tf matrix discrete": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "tf = {num = [[[1.0]]], den = [[[1.0, 1.0]]]}\n"),
    "tf matrix ragged": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "tf = {num = [[[1.0], [1.0]], [[1.0]]], den = [[[1.0, 1.0], [1.0, 1.0]], [[1.0, 1.0]]]}\n"),
    "tf matrix nan": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "tf = {num = [[[nan]]], den = [[[1.0, 1.0]]]}\n"),
    "order on siso": ("tf = {num = [1.0], den = [1.0, 1.0]}\n", "tf = {num = [1.0], den = [1.0, 1.0]}\norder = 2\n"),
}

STRUCTURAL_KEYWORDS = {
    "no dt": "dt", "no model": "model", "empty laws": "laws", "unknown top key": "surprise",
    "unknown model key": "zz", "two model kinds": "exactly one", "ragged ss": "ss", "non-square ss": "A",
    "B rows wrong": "B", "string ss": "A", "nan ss": "A", "missing npz": "missing.npz", "garbage npz": "garbage.npz",
    "partial npz": "C", "complex npz": "complex", "npz as number": "npz", "bad csv": "bad.csv",
    "complex npy": "complex", "pickled npy": "object.npy", "nan npy": "finite", "missing csv": "no.csv",
    "txt signal": "x.txt", "empty npy": "empty.npy", "unknown signal": "triangle", "unknown reference key": "wobble",
    "law without kind": "kind", "unknown law key": "frobnicate", "law label slash": "../good/pl",
    "law label dot": ".x", "law label nul": "label", "law label long": "label", "output folder number": "folder",
    "unknown output key": "colour", "deep nesting": "nested", "not toml": "TOML", "not utf-8": "UTF-8",
    "disturbance huge": "disturbance", "disturbance between": "between_trials", "disturbance string size": "size",
    "robust design missing": "nothere.json", "robust design number": "design", "tf matrix discrete": "discrete",
    "tf matrix ragged": "rows", "tf matrix nan": "finite", "order on siso": "order",
}


def _data_files(folder):
    import numpy as np

    (folder / "garbage.npz").write_bytes(b"definitely not a zip archive")
    np.savez(folder / "partial.npz", A=np.eye(1), B=np.ones((1, 1)))
    np.savez(folder / "complex.npz", A=np.eye(1) * 0.5j, B=np.ones((1, 1)), C=np.ones((1, 1)))
    (folder / "bad.csv").write_text("1,2\n3\nfour,5\n")
    np.save(folder / "complex.npy", np.exp(1j * np.linspace(0.0, 1.0, 16)))
    np.save(folder / "object.npy", np.array([{"a": 1}, None], dtype=object), allow_pickle=True)
    np.save(folder / "nan.npy", np.array([0.0, np.nan, 1.0]))
    np.save(folder / "empty.npy", np.zeros((0,)))
    (folder / "x.txt").write_text("1\n2\n")


def structural_text(name):
    text = experiment_text()
    if name == "no model":
        start, stop = text.index("[model]"), text.index("[plant]")
        return text[:start] + text[stop:]
    if name == "empty laws":
        start, stop = text.index("[laws.pl]"), text.index("[output]")
        return text[:start] + "[laws]\n" + text[stop:]
    old, new = STRUCTURAL[name]
    if old == "[laws.pl]" and name.startswith("law label"):
        return text.replace(old, new)
    if name.startswith("tf matrix") or name == "order on siso":
        text = text.replace("discrete = false\n", "discrete = true\n" if name == "tf matrix discrete" else "")
        text = text.replace("[plant]\ngain_error = 0.1\n", "[plant]\n")  # one input, one gain error
    assert old in text, (name, old)
    return text.replace(old, new, 1)


# --------------------------------------------------------------------------- the cases
def toml_cases():
    """``(name, text, keyword)``: one experiment file each, and the word its refusal must hold."""
    cases = []
    for key, bad in BAD_VALUES.items():
        values = list(bad) + ([value for value in GENERIC_BAD if value not in bad] if key in GENERIC_KEYS else [])
        for value in values:
            keyword = "seed" if key == "seeds" else key.split(".")[-1]  # "seed must be ..." names an entry
            cases.append((f"{key} = {value[:40]}", experiment_text(**{key.replace(".", "__"): value}), keyword))
    for name, keyword in STRUCTURAL_KEYWORDS.items():
        cases.append((name, None if name == "not utf-8" else structural_text(name), keyword))
    return cases


def _write_case(folder, name, text):
    path = folder / "case.toml"
    if text is None:
        path.write_bytes(b"name = \"x\"\n\xff\xfe dt = 0.1\n")
    else:
        path.write_text(text)
    return path


def _snapshot(root):
    return {str(p): (p.stat().st_mtime_ns, p.stat().st_size) for p in Path(root).rglob("*") if p.is_file()}


def _classify_error(exc, keyword):
    from pilc.errors import PilcError

    if not isinstance(exc, PilcError):
        return "raw", f"{type(exc).__name__}: {str(exc)[:160]}"
    message = str(exc)
    if keyword is not None and keyword.lower() not in message.lower():
        return "misleading", message[:200]
    return "clean", message[:200]


def run_toml(case, root):
    import warnings

    import pilc

    name, text, keyword = case
    folder = Path(root)
    path = _write_case(folder, name, text)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            experiment = pilc.load_experiment(path)
            for label in experiment.laws:
                experiment.build(label, experiment.seeds[0])
    except Exception as exc:  # noqa: BLE001 - the survey classifies every exception
        return _classify_error(exc, keyword)
    return "silent", "accepted"


def _cli(argv):
    from pilc.cli.main import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            status = main([str(a) for a in argv])
        except SystemExit as exit_:
            status = exit_.code
        except BaseException as exc:  # noqa: BLE001
            traceback.print_exc(file=err)
            status = f"raised {type(exc).__name__}"
    return status, err.getvalue()


def _classify_cli(status, err, keyword):
    lines = [line for line in err.strip().splitlines() if not line.startswith("pilc: warning:")]
    if "Traceback" in err or not (status in (0, 2)):
        return "raw", (lines[-1] if lines else str(status))[:200]
    if status == 0:
        return "silent", "exit 0"
    if len(lines) != 1 or not lines[0].startswith("pilc: error:"):
        return "raw", " | ".join(lines)[:200]
    if keyword is not None and keyword.lower() not in lines[0].lower():
        return "misleading", lines[0][:200]
    return "clean", lines[0][:200]


def run_cli_toml(case, root):
    name, text, keyword = case
    folder = Path(root)
    path = _write_case(folder, name, text)
    out = folder / "runs" / "other"
    (folder / "good").mkdir(exist_ok=True)
    (folder / "good" / "pl_seed0.npz").write_bytes(b"precious")
    before = _snapshot(folder)
    status, err = _cli(["run", path, "--out", out])
    after = _snapshot(folder)
    outside = [p for p in after if not p.startswith(str(out)) and after[p] != before.get(p)]
    if outside:
        return "lost", f"wrote {outside[:2]}"
    return _classify_cli(status, err, keyword)


GOOD_FILE = experiment_text()


def _other_cli_cases():
    """``(name, argv builder(folder) -> argv, keyword, check)``: commands other than ``run FILE``."""
    cases = []

    def add(name, build, keyword, check=None):
        cases.append((name, build, keyword, check))

    def good(folder, stem="good", **replaced):
        path = folder / f"{stem}.toml"
        path.write_text(experiment_text(**replaced))
        return path

    def bad(folder, stem="bad", **replaced):
        replaced.setdefault("laws__pl__kind", '"no_such_kind"')
        return good(folder, stem, **replaced)

    add("run good+bad --out", lambda f: ["run", good(f), bad(f, name='"bad"'), "--out", f / "multi"], "no_such_kind",
        lambda f: not any((f / "multi").rglob("*.npz")))
    add("run bad+good --out", lambda f: ["run", bad(f, name='"bad"'), good(f), "--out", f / "multi"], "no_such_kind",
        lambda f: not any((f / "multi").rglob("*.npz")))
    add("run good+bad-model --out", lambda f: ["run", good(f), good(f, "b2", name='"b2"', model__tf__num="[nan]"),
                                               "--out", f / "multi"], "num",
        lambda f: not any((f / "multi").rglob("*.npz")))
    add("run twice, same names", lambda f: ["run", good(f), good(f, "g2"), "--out", f / "multi"], "distinct")
    for value in ["0", "-1", "x", "1.5", ""]:
        add(f"run --trials {value!r}", lambda f, v=value: ["run", good(f), "--trials", v], "trials")
    for value in ["-1", "x", "3-1", "0-999999999", "1.5"]:
        add(f"run --seeds {value!r}", lambda f, v=value: ["run", good(f), "--seeds", v], "seeds")
    add("run --seeds 1 1", lambda f: ["run", good(f), "--seeds", "1", "1"], "distinct")
    add("run --format csv", lambda f: ["run", good(f), "--format", "csv"], "format")
    add("run missing file", lambda f: ["run", f / "missing.toml"], "missing.toml")
    add("run folder as file", lambda f: ["run", f], "experiment file")
    add("run --out is a file", lambda f: ["run", good(f), "--out", good(f, "x")], "--out")
    add("run existing results", lambda f: _twice(f, good(f)), "--overwrite",
        lambda f: (f / "again" / "pl_seed0.npz").read_bytes() == (f / "again.keep").read_bytes())
    for value in ["", "x", "delay", "=1", "delay=", "delay=1,,2", "delay=0:1:100000000", "delay=a:b:3",
                  "delay=1:2:0", "delay=[1,", "delay={}", "delay=0:1:3:lin", "delay=-1:1:3:log", "nope=1,2",
                  "delay=nan", "delay=inf", "gain_error=-2", "delay=0.5", "law=nope", "pl.gain=0",
                  "pl.nothere=1", "noise_std=-1", "quantisation=1e-320", "delay=1,1", "pl.gain=a",
                  "delay=1e400", "delay=" + ",".join(str(i) for i in range(10001)), "input_limits=[[1]]"]:
        keyword = value.split("=")[0] if "=" in value and value.split("=")[0] else "axis"
        add(f"sweep --axis {value[:40]!r}", lambda f, v=value: ["sweep", good(f), "--axis", v, "--store", f / "s.nc"],
            keyword)
    add("sweep two same axes", lambda f: ["sweep", good(f), "--axis", "delay=0,1", "--axis", "delay=2",
                                          "--store", f / "s.nc"], "twice")
    add("sweep no axis", lambda f: ["sweep", good(f), "--store", f / "s.nc"], "axis")
    add("sweep grid too big", lambda f: ["sweep", good(f), "--axis", "delay=0:2999:3000", "--axis",
                                         "gain_error=0:0.5:3000", "--store", f / "s.nc"], "cells")
    add("sweep store .txt", lambda f: ["sweep", good(f), "--axis", "delay=0,1", "--store", f / "s.txt"], ".nc")
    add("sweep store no folder", lambda f: ["sweep", good(f), "--axis", "delay=0,1", "--store", f / "no" / "s.nc"],
        "folder")
    add("sweep store is a folder", lambda f: ["sweep", good(f), "--axis", "delay=0,1", "--store", _folder(f, "d.nc")],
        "folder")
    add("sweep bad file", lambda f: ["sweep", bad(f, model__tf__den="[0, 0]", laws__pl__kind='"phase_lead"'),
                                     "--axis", "delay=0,1", "--store", f / "s.nc"], "den")
    add("sweep --workers 0", lambda f: ["sweep", good(f), "--axis", "delay=0,1", "--store", f / "s.nc",
                                        "--workers", "0"], "workers")
    add("sweep --workers with remote", lambda f: ["sweep", good(f), "--axis", "delay=0,1", "--store", f / "s.nc",
                                                  "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "workers")
    add("sweep --seeds 1 1", lambda f: ["sweep", good(f), "--axis", "delay=0,1", "--store", f / "s.nc",
                                        "--seeds", "1", "1"], "distinct")
    add("sweep --batch 0", lambda f: ["sweep", good(f), "--axis", "delay=0,1", "--store", f / "s.nc",
                                      "--batch", "0"], "batch")
    add("plot-sweep missing", lambda f: ["plot-sweep", f / "none.nc"], "none.nc")
    add("plot-sweep not netcdf", lambda f: ["plot-sweep", _garbage(f, "g.nc")], "g.nc")
    add("plot-sweep --at bad", lambda f: ["plot-sweep", _garbage(f, "g.nc"), "--at", "x"], "at")
    add("plot-sweep --trial 0", lambda f: ["plot-sweep", _garbage(f, "g.nc"), "--trial", "0"], "trial")
    for case_name in ["nope", "bad.toml"]:
        add(f"serve-plant {case_name}", lambda f, c=case_name: ["serve-plant", f / c if c.endswith(".toml") else c,
                                                                "--port", "0", "--duration", "0.2"],
            "nope" if case_name == "nope" else "bad.toml")
    add("serve-plant bad model file", lambda f: ["serve-plant", bad(f, model__tf__num='"x"', laws__pl__kind='"phase_lead"'),
                                                 "--port", "0", "--duration", "0.2"], "num")
    add("serve-plant --port -1", lambda f: ["serve-plant", "chemical", "--port", "-1"], "port")
    add("serve-plant --drop nan", lambda f: ["serve-plant", "chemical", "--port", "0", "--drop", "nan"], "drop")
    add("machine run no plant", lambda f: ["machine", "run", "chemical", "--trials", "1"], "plant")
    add("machine run bad plant url", lambda f: ["machine", "run", "chemical", "--plant", "http://x", "--trials", "1"],
        "plant")
    add("machine run bad file", lambda f: ["machine", "run", bad(f, model__tf__den="[]", laws__pl__kind='"phase_lead"'),
                                           "--plant", "udp://127.0.0.1:9", "--trials", "1"], "den")
    add("compare --disturbance robot", lambda f: ["compare", "robot", "--disturbance", "output"], "disturbance")
    add("compare --trials 0", lambda f: ["compare", "chemical", "--trials", "0"], "trials")
    add("reproduce unknown", lambda f: ["reproduce", "nothing"], "nothing")
    return cases


def _twice(folder, path):
    out = folder / "again"
    _cli(["run", path, "--out", out])
    (folder / "again.keep").write_bytes((out / "pl_seed0.npz").read_bytes())
    path.write_text(path.read_text().replace("gain = 0.5", "gain = 0.25"))
    return ["run", path, "--out", out]


def _folder(folder, name):
    (folder / name).mkdir(exist_ok=True)
    return folder / name


def _garbage(folder, name):
    (folder / name).write_bytes(b"not netcdf")
    return folder / name


def run_cli_other(case, root):
    name, build, keyword, check = case
    folder = Path(root)
    argv = build(folder)
    before = _snapshot(folder)
    status, err = _cli(argv)
    if check is not None and not check(folder):
        return "lost", "results written or replaced"
    after = _snapshot(folder)
    replaced = [p for p in before if p in after and after[p] != before[p] and "again" not in p]
    if replaced:
        return "lost", f"replaced {replaced[:2]}"
    return _classify_cli(status, err, keyword)


# --------------------------------------------------------------------------- API cases
def _api_cases():
    """``(surface, name, call() -> result, keyword, valid)``; ``valid=True``: the input must run (``call`` checks
    its result, raising AssertionError when it is wrong); ``"either"``: a checked result or a refusal naming
    ``keyword`` are both right."""
    import numpy as np

    cases = []

    def add(surface, name, call, keyword, valid=False):
        cases.append((surface, name, call, keyword, valid))

    # models ------------------------------------------------------------
    def zoh(num, den, dt=0.1):
        import control
        import pilc

        return lambda: pilc.zoh(control.tf(num, den), dt)

    nan, inf = float("nan"), float("inf")
    for label, num, den, keyword in [
        ("tf nan num", [nan], [1, 1], "num"), ("tf inf num", [inf], [1, 1], "num"), ("tf nan den", [1], [1, nan], "den"),
        ("tf inf den", [1], [inf, 1], "den"), ("tf -inf den", [1], [1, -inf], "den"), ("tf nan both", [nan], [nan, 1], "num"),
        ("tf nan high order", [1, nan], [1, 2, 3], "num"), ("tf 1e400", [1e400], [1, 1], "num"),
    ]:
        add("models", f"zoh {label}", zoh(num, den), keyword)
    for dt, keyword in [("0.1", "dt"), (0, "dt"), (-1, "dt"), (nan, "dt"), (inf, "dt"), (True, "dt"), (None, "dt")]:
        add("models", f"zoh dt={dt!r}", zoh([1], [1, 1], dt), "dt")

    def ss(A, B, C, continuous=True):
        import control
        import pilc
        from pilc.lti.models import as_discrete_model

        if continuous:
            return lambda: pilc.zoh(control.ss(A, B, C, np.zeros((len(C), len(B[0])))), 0.1)
        return lambda: as_discrete_model((np.array(A), np.array(B), np.array(C), 0.1))

    for continuous in (True, False):
        kind = "zoh" if continuous else "discrete"
        add("models", f"{kind} ss nan A", ss([[nan]], [[1.0]], [[1.0]], continuous), "A")
        add("models", f"{kind} ss inf B", ss([[0.5]], [[inf]], [[1.0]], continuous), "B")
        add("models", f"{kind} ss nan C", ss([[0.5]], [[1.0]], [[nan]], continuous), "C")

    def discrete_tf(num, den):
        import control
        from pilc.lti.models import as_discrete_model

        return lambda: as_discrete_model(control.tf(num, den, 0.1))

    add("models", "discrete tf nan", discrete_tf([nan], [1, 0.5]), "num")
    add("models", "discrete tf inf den", discrete_tf([1], [1, inf]), "den")
    add("models", "zoh of a valid tf", lambda: _valid_zoh(), None, True)

    # names that become files ---------------------------------------------
    def experiment(name="x", label="pl", **options):
        import pilc

        model = (np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), 0.1)
        return lambda: pilc.Experiment(name, model, model, np.ones(10),
                                       {label: pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})}, **options)

    for bad in ["../x", "a/b", "/abs", "..", ".", ".hidden", "", "a\\b", "a\x00b", "tab\tx", " pad", "x" * 120,
                "é" * 60, "line\nbreak"]:
        add("names", f"label {bad[:20]!r}", experiment(label=bad), "label")
        add("names", f"name {bad[:20]!r}", experiment(name=bad), "name")
    add("names", "label 3", experiment(label=3), "label")
    add("names", "name None", experiment(name=None), "name")
    add("names", "seeds duplicate", experiment(seeds=(1, 1)), "distinct")
    add("names", "seeds 10^6", experiment(seeds=tuple(range(10**6))), "seeds")
    add("names", "noise 1e308", experiment(noise_std=1e308), "noise_std")
    add("names", "noise 1e200", experiment(noise_std=1e200), "noise_std")
    add("names", "output disturbance 1e300", experiment(output_disturbance=np.full(10, 1e300)), "disturbance")
    add("names", "input disturbance 1e300", experiment(input_disturbance=np.full(10, 1e300)), "disturbance")
    add("names", "trials 10^9", experiment(n_trials=10**9), "trials")
    add("names", "ordinary label with spaces", lambda: _valid_experiment("predictive (a=0.5)"), None, True)

    # loading -----------------------------------------------------------
    def tampered(change, keyword):
        return lambda: _load_tampered(change), keyword

    changes = [
        ("inf outputs", lambda a: {"outputs": a["outputs"] * np.inf}, "outputs"),
        ("inf inputs", lambda a: {"inputs": np.full_like(a["inputs"], np.inf)}, "inputs"),
        ("nan reference", lambda a: {"reference": _with_nan(a["reference"])}, "reference"),
        ("complex reference", lambda a: {"reference": a["reference"] + 1j}, "complex"),
        ("complex outputs", lambda a: {"outputs": a["outputs"] * (1 + 1j)}, "complex"),
        ("short true_outputs", lambda a: {"true_outputs": a["true_outputs"][:, :-1]}, "shape"),
        ("1-D reference", lambda a: {"reference": a["reference"][:, 0]}, "reference"),
        ("wrong input trials", lambda a: {"inputs": a["inputs"][:1]}, "shape"),
        ("string outputs", lambda a: {"outputs": np.array(["a"])}, "outputs"),
        ("object outputs", None, "outputs"),
        ("-inf true_outputs", lambda a: {"true_outputs": a["true_outputs"] - np.inf}, "true_outputs"),
        ("4-D outputs", lambda a: {"outputs": a["outputs"][None]}, "outputs"),
        ("extra channel", lambda a: {"reference": np.hstack([a["reference"]] * 2)}, "shape"),
    ]
    for name, change, keyword in changes:
        if change is None:
            add("load", name, lambda: _load_object_array(), keyword)
            continue
        call, keyword = tampered(change, keyword)
        add("load", name, call, keyword)
    for name, attrs, keyword in [("dt string", {"dt": "x"}, "dt"), ("dt -1", {"dt": -1.0}, "dt"),
                                 ("dt inf", {"dt": float("inf")}, "dt"), ("version 9", {"format_version": 9}, "version"),
                                 ("metadata list", {"metadata": "[1]"}, "metadata"),
                                 ("metadata not json", {"metadata": "{"}, "metadata")]:
        add("load", f"attribute {name}", lambda a=attrs: _load_attributes(a), keyword)
    for name, content, keyword in [("garbage npz", b"xx", "not a result"), ("empty npz", b"", "not a result")]:
        add("load", name, lambda c=content: _load_bytes(c), keyword)
    add("load", "missing file", lambda: __import__("pilc").load("/nonexistent/x.npz"), "no such file")
    add("load", "txt suffix", lambda: __import__("pilc").load("x.txt"), ".npz")
    add("load", "untouched result", lambda: _load_tampered(lambda a: {}, check=True), None, True)

    # sweeps ------------------------------------------------------------
    for text in ["", "x", "=1", "delay=", "delay=1,,2", "delay=0:1:100000000", "delay=0:1:1e12", "delay=a:b:3",
                 "delay=1:2:0", "delay=[1,", 'delay={"a": 1}', "delay=0:1:3:lin", "delay=-1:1:3:log", "delay=nan",
                 "delay=inf", "delay=1e400", "delay=0:inf:3", "delay=[]", "delay=0:1:99999999999999999999"]:
        add("sweep", f"parse_axis {text[:30]!r}", lambda t=text: __import__("pilc.sweeps.axes", fromlist=["x"]).parse_axis(t),
            "axis")
    for axes, keyword in [
        ({"delay": list(range(10001))}, "values"), ({"delay": []}, "value"), ({"delay": [1, 1]}, "repeated"),
        ({"delay": "01"}, "delay"), ({"delay": 3}, "delay"), ({"nope": [1]}, "nope"), ({3: [1]}, "axis"),
        ({"law": ["zz"]}, "zz"), ({"gain_error": [-2]}, "gain_error"), ({"delay": [0.5]}, "delay"),
        ({"delay": [-1]}, "delay"), ({"quantisation": [-1]}, "quantisation"), ({"noise_std": [-1]}, "noise_std"),
        ({"noise_std": [1e308]}, "noise_std"), ({"pl.gain": [0]}, "pl.gain"), ({"pl.gain": ["a"]}, "pl.gain"),
        ({"pl.": [1]}, "pl."), ({"pl.lead": [-1]}, "pl.lead"), ({"gain_error": [float("nan")]}, "gain_error"),
        ({"input_limits": [[1]]}, "input_limits"), ({"delay": list(range(3000)), "gain_error": [i / 1e4 for i in range(3000)]},
                                                    "cells"),
({"quantisation": [1e-320]}, "quantisation"),
        ({"delay": [10**7]}, "delay"),
    ]:
        add("sweep", f"axes {str(axes)[:40]}", lambda a=axes: _sweep(a), keyword)
    for seeds, keyword in [([1, 1], "distinct"), ([], "seed"), ([-1], "seed"), (["0"], "seed"), ([0.5], "seed"),
                           ("0-3", "seeds"), (range(10**6), "seeds")]:
        add("sweep", f"seeds {str(seeds)[:20]}", lambda s=seeds: _sweep({"delay": [0]}, seeds=s), keyword)
    for option, value, keyword in [("seed_group", 0, "seed_group"), ("batch", 0, "batch"), ("workers", 0, "workers"),
                                   ("n_trials", 0, "n_trials"), ("progress", "yes", "progress"),
                                   ("executor", "gpu", "executor"), ("store", "x.txt", ".nc"), ("store", 3, "store")]:
        add("sweep", f"{option}={value!r}", lambda o=option, v=value: _sweep({"delay": [0]}, **{o: v}), keyword)
    add("sweep", "store of another sweep", lambda: _resume_other(), "different sweep")
    add("sweep", "fresh sweep after a failed resume", lambda: _after_failed_resume(), None, True)
    add("sweep", "resume with 0.0 for 0 and a relative path", lambda: _resume_spelled_differently(), None, True)
    add("sweep", "existing store without resume", lambda: _existing_store(), "already exists")
    add("sweep", "a valid small sweep", lambda: _sweep({"gain_error": [0.0, 0.1]}, check=True), None, True)

    # robust ------------------------------------------------------------
    def uncertainty(**options):
        from pilc.robust import Uncertainty

        return lambda: Uncertainty(**options)

    for delay, keyword in [((0, 10**12), "delay"), ((0, 10**5), "delay"), ((0, 5000), "delay"), ((3, 1), "delay"),
                           ((-1, 2), "delay"), ((0.5, 2), "delay"), ("0-2", "delay"), ((0, 1, 2), "delay"),
                           (10**9, "delay"), ((None, 1), "delay")]:
        add("robust", f"Uncertainty delay={delay!r}", uncertainty(delay=delay), keyword)
    for gain, keyword in [((0.0, 1.0), "gain"), ((1.3, 0.7), "gain"), ((nan, 1.0), "gain"), ("wide", "gain"),
                          ((0.5, inf), "gain"), (((0.7, 1.3, 2.0),), "gain")]:
        add("robust", f"Uncertainty gain={gain!r}", uncertainty(gain=gain), keyword)
    for options, keyword in [({"noise_std": -1}, "noise_std"), ({"noise_std": nan}, "noise_std"),
                             ({"weight": "x"}, "weight"), ({"weight": -1.0}, "weight"), ({"omega": [nan]}, "omega")]:
        add("robust", f"Uncertainty {options}", uncertainty(**options), keyword)

    def identify(u, y, **options):
        from pilc.robust import identify as run

        return lambda: run(u, y, **options)

    rng = np.random.default_rng(0)
    u_random, y_random = rng.normal(size=(221, 1)), rng.normal(size=(221, 1))
    for name, u, y, options, keyword in [
        ("constant data", np.ones((221, 1)), np.ones((221, 1)), {}, "excit"),
        ("zero data", np.zeros((221, 1)), np.zeros((221, 1)), {}, "excit"),
        ("constant input", np.ones((221, 1)), y_random, {}, "excit"),
        ("zero input", np.zeros((221, 1)), y_random, {}, "excit"),
        ("repeated channel", np.hstack([u_random, u_random]), np.hstack([y_random, y_random]), {"n_lags": 20}, "excit"),
        ("a sine of one frequency", np.sin(0.3 * np.arange(221))[:, None], y_random, {}, "excit"),
        ("zero output", u_random, np.zeros((221, 1)), {}, "output"),
        ("nan input", _with_nan(u_random), y_random, {}, "inputs"),
        ("complex input", u_random + 1j, y_random, {}, "inputs"),
        ("mismatched lengths", u_random, y_random[:-1], {}, "outputs"),
        ("fit_fraction 1", u_random, y_random, {"fit_fraction": 1.0}, "fit_fraction"),
        ("n_lags 1", u_random, y_random, {"n_lags": 1}, "n_lags"),
        ("n_lags huge", u_random, y_random, {"n_lags": 10**6}, "fit_fraction"),
        ("orders empty", u_random, y_random, {"orders": ()}, "orders"),
        ("orders string", u_random, y_random, {"orders": "8"}, "orders"),
        ("delay (0, 10**12)", u_random, y_random, {"delay": (0, 10**12)}, "delay"),
        ("noise_correction without noise_std", u_random, y_random, {"noise_correction": True}, "noise_std"),
        ("factor 0", u_random, y_random, {"factor": 0.0}, "factor"),
    ]:
        add("robust", f"identify {name}", identify(u, y, **options), keyword)
    add("robust", "identify a random input", lambda: _valid_identify(), None, True)

    # constraints -------------------------------------------------------
    def violation(u):
        import pilc

        return lambda: _not_feasible(pilc.InputConstraints(-1, 1).violation(u))

    for name, u in [("nan then 2", [[nan], [2.0]]), ("only nan", [[nan]]), ("inf", [[inf]]), ("-inf", [[-inf]]),
                    ("nan in the middle", [[0.0], [nan], [0.0]])]:
        add("constraints", f"violation {name}", violation(u), "u", "either")
    for lower, upper, keyword in [(1, -1, "lower"), (nan, 1, "lower"), (-1, nan, "upper"), ("a", 1, "lower"),
                                  (-inf, inf, None)]:
        add("constraints", f"InputConstraints({lower!r}, {upper!r})",
            lambda lo=lower, up=upper: __import__("pilc").InputConstraints(lo, up), keyword, lower == -inf)
    return cases


def _not_feasible(value):
    """A NaN or infinite input must not be reported as (nearly) feasible: NaN, inf, or a refusal are right."""
    import math

    assert not (math.isfinite(value) and value < 1.0), f"violation {value} for a non-finite input"
    return value


def _with_nan(array):
    import numpy as np

    array = np.array(array, dtype=float, copy=True)
    array.flat[min(1, array.size - 1)] = np.nan
    return array


def _small_result():
    import numpy as np

    import pilc

    model = pilc.DiscreteModel(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), 0.1)
    return pilc.simulate_trials(model, pilc.PhaseLeadILC(0.5, 1, channels=1), np.ones(8), 2)


def _load_tampered(change, check=False):
    import numpy as np

    import pilc

    path = Path(tempfile.mkdtemp(dir=".")) / "r.npz"
    result = _small_result()
    result.save(path)
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays.update(change({name: arrays[name] for name in ("reference", "outputs", "true_outputs", "inputs")}))
    np.savez(path, **arrays)
    loaded = pilc.load(path)
    if check:
        assert np.array_equal(loaded.outputs, result.outputs) and np.array_equal(loaded.E, result.E)
    return loaded


def _load_object_array():
    import numpy as np

    import pilc

    path = Path(tempfile.mkdtemp(dir=".")) / "r.npz"
    _small_result().save(path)
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["outputs"] = np.array([None, {"a": 1}], dtype=object)
    np.savez(path, **arrays)
    return pilc.load(path)


def _load_attributes(changes):
    import numpy as np

    import pilc

    path = Path(tempfile.mkdtemp(dir=".")) / "r.npz"
    _small_result().save(path)
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    attributes = json.loads(str(arrays["attributes"]))
    attributes.update(changes)
    arrays["attributes"] = np.array(json.dumps(attributes))
    np.savez(path, **arrays)
    return pilc.load(path)


def _load_bytes(content):
    import pilc

    path = Path(tempfile.mkdtemp(dir=".")) / "r.npz"
    path.write_bytes(content)
    return pilc.load(path)


def _valid_zoh():
    import control
    import numpy as np

    import pilc

    model = pilc.zoh(control.tf([1.0], [1.0, 1.0]), 0.1)
    assert np.isclose(model.A[0, 0], np.exp(-0.1)) or np.isclose(np.linalg.eigvals(model.A)[0], np.exp(-0.1))
    return model


def _valid_experiment(label):
    import numpy as np

    import pilc

    model = (np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), 0.1)
    experiment = pilc.Experiment("x", model, model, np.ones(10), {label: pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})})
    folder = Path(tempfile.mkdtemp(dir="."))
    paths = pilc.run_experiment(experiment).save(folder)
    assert all(Path(p).parent == folder for p in paths)
    return experiment


def _valid_identify():
    import numpy as np

    from pilc.lti.models import DiscreteModel, forced_response
    from pilc.robust import identify

    rng = np.random.default_rng(1)
    u = rng.normal(size=(300, 1))
    model = DiscreteModel(np.array([[0.8, 0.1], [0.0, 0.5]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    found = identify(u, forced_response(model, u), n_lags=30, orders=(2, 3))
    assert found.order in (2, 3)
    return found


def _sweep_experiment():
    import numpy as np

    import pilc

    model = (np.array([[0.8, 0.2], [0.0, 0.6]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), 0.1)
    laws = {"pl": pilc.LawSpec("phase_lead", {"gain": 0.5, "lead": 1})}
    return pilc.Experiment("s", model, model, np.sin(np.linspace(0, np.pi, 12)) ** 2, laws, n_trials=2)


def _sweep(axes, check=False, **options):
    import numpy as np

    import pilc

    options.setdefault("executor", "serial")
    options.setdefault("progress", False)
    result = pilc.sweep(_sweep_experiment(), axes=axes, **options)
    if check:
        assert int(result["done"].sum()) == result["done"].size and np.all(np.isfinite(result["E"].values))
    return result


def _store_file_sweep(folder, axes, file_text=None, path=None):
    import pilc

    path = path or folder / "sweep.toml"
    path.write_text(file_text or GOOD_FILE.replace("[output]\nformat = \"npz\"\n", ""))
    return pilc.sweep(pilc.load_experiment(path), axes=axes, store=folder / "out.nc", executor="serial", progress=False)


def _resume_other():
    import pilc

    folder = Path(tempfile.mkdtemp(dir="."))
    _store_file_sweep(folder, {"gain_error": [0, 0.1]})
    other = pilc.load_experiment(folder / "sweep.toml").with_changes(n_trials=3)
    return pilc.sweep(other, axes={"gain_error": [0, 0.1]}, store=folder / "out.nc", executor="serial", progress=False)


def _after_failed_resume():
    import pilc

    folder = Path(tempfile.mkdtemp(dir="."))
    _store_file_sweep(folder, {"gain_error": [0, 0.1]})
    other = pilc.load_experiment(folder / "sweep.toml").with_changes(n_trials=3)
    try:
        pilc.sweep(other, axes={"gain_error": [0, 0.1]}, store=folder / "out.nc", executor="serial", progress=False)
    except pilc.PilcError:
        pass
    (folder / "out.nc").unlink()
    fresh = pilc.sweep(other, axes={"gain_error": [0, 0.1]}, store=folder / "out.nc", resume=False, executor="serial",
                       progress=False)
    assert int(fresh["done"].sum()) == 2
    return fresh


def _resume_spelled_differently():
    import pilc

    folder = Path(tempfile.mkdtemp(dir="."))
    _store_file_sweep(folder, {"gain_error": [0, 0.1]})
    previous = os.getcwd()
    os.chdir(folder)
    try:
        again = pilc.sweep(pilc.load_experiment("sweep.toml"), axes={"gain_error": [0.0, 0.1]}, store="out.nc",
                           executor="serial", progress=False)
    finally:
        os.chdir(previous)
    assert again.attrs["last_session_runs"] == 0
    return again


def _existing_store():
    import pilc

    folder = Path(tempfile.mkdtemp(dir="."))
    _store_file_sweep(folder, {"gain_error": [0, 0.1]})
    return pilc.sweep(pilc.load_experiment(folder / "sweep.toml"), axes={"gain_error": [0, 0.1]},
                      store=folder / "out.nc", resume=False, executor="serial", progress=False)


def run_api(case, root):
    import warnings

    surface, name, call, keyword, valid = case
    previous = os.getcwd()
    os.chdir(root)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            call()
    except AssertionError:
        return "silent", "wrong result"
    except Exception as exc:  # noqa: BLE001
        if valid is True:  # a valid input refused: wrong, whatever the message
            return ("misleading" if _is_pilc(exc) else "raw"), \
                f"a valid input was refused: {type(exc).__name__}: {str(exc)[:150]}"
        return _classify_error(exc, keyword)
    finally:
        os.chdir(previous)
    return ("clean", "ran correctly") if valid else ("silent", "accepted")  # "either": a checked result is right


def _is_pilc(exc):
    from pilc.errors import PilcError

    return isinstance(exc, PilcError)


# --------------------------------------------------------------------------- the runner
def all_cases():
    cases = []
    for case in toml_cases():
        cases.append(("toml", case[0], run_toml, case))
        cases.append(("cli-run", case[0], run_cli_toml, case))
    for case in _other_cli_cases():
        cases.append(("cli-other", case[0], run_cli_other, case))
    for case in _api_cases():
        cases.append((case[0], case[1], run_api, case))
    return cases


def _warm_up():
    """Import and compile what the cases use, so a case's time limit measures the case, not numba."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _valid_experiment("warm")
        _sweep({"gain_error": [0.0]})


def _worker(connection):
    cases = all_cases()
    _data_root = Path(tempfile.mkdtemp(prefix="pilc-survey-"))
    os.chdir(_data_root)  # whatever a case writes in its working folder stays out of the checkout
    _warm_up()
    connection.send("ready")
    while True:
        index = connection.recv()
        if index is None:
            return
        surface, name, runner, case = cases[index]
        root = _data_root / f"case{index}"
        root.mkdir()
        _data_files(root)
        try:
            kind, detail = runner(case, root)
        except BaseException as exc:  # noqa: BLE001 - a failure of the survey itself is reported, not hidden
            kind, detail = "raw", f"survey harness: {type(exc).__name__}: {exc}"
        shutil.rmtree(root, ignore_errors=True)
        connection.send((kind, detail))


class Worker:
    def __init__(self):
        context = multiprocessing.get_context("spawn")
        self.connection, child = context.Pipe()
        # not a daemon: a case may start a process pool (pilc sweep's default executor)
        self.process = context.Process(target=_worker, args=(child,), daemon=False)
        self.process.start()
        if self.connection.recv() != "ready":  # no time limit on the start-up and warm-up
            raise RuntimeError("the survey worker did not start")

    def run(self, index, timeout):
        self.connection.send(index)
        if self.connection.poll(timeout):
            return self.connection.recv()
        self._kill()
        return None

    def _kill(self):
        """Kill the worker and any process pool it started (their ids, children first)."""
        import signal

        children = []
        with contextlib.suppress(Exception):
            children = [int(line.split()[0]) for line in
                        os.popen(f"ps -o pid= --ppid {self.process.pid}").read().splitlines() if line.strip()]
        for pid in children:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        self.process.kill()
        self.process.join()

    def close(self):
        with contextlib.suppress(Exception):
            self.connection.send(None)
        self.process.join(5)
        if self.process.is_alive():
            self._kill()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds before a case counts as a hang")
    parser.add_argument("--only", default=None, help="one surface")
    parser.add_argument("--list", action="store_true", help="list the cases and stop")
    parser.add_argument("--verbose", action="store_true", help="print every case that is not clean")
    parser.add_argument("--json", default=None, help="write every case's outcome to this file")
    args = parser.parse_args(argv)
    cases = all_cases()
    chosen = [i for i, case in enumerate(cases) if args.only in (None, case[0])]
    if args.list:
        for i in chosen:
            print(f"{cases[i][0]:<12} {cases[i][1]}")
        print(f"{len(chosen)} cases")
        return 0
    counts = defaultdict(Counter)
    outcomes = []
    worker = Worker()
    start = time.perf_counter()
    try:
        for done, index in enumerate(chosen, 1):
            surface, name = cases[index][:2]
            answer = worker.run(index, args.timeout)
            if answer is None:
                kind, detail = "hang", f"no answer in {args.timeout:g} s"
                worker = Worker()
            else:
                kind, detail = answer
            counts[surface][kind] += 1
            outcomes.append({"surface": surface, "case": name, "outcome": kind, "detail": detail})
            if args.verbose and kind != "clean":
                print(f"{kind:<11}{surface:<12}{name[:50]:<52}{detail[:150]}", flush=True)
            if done % 50 == 0:
                print(f"... {done}/{len(chosen)} cases, {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    finally:
        worker.close()
    print(f"\n{'surface':<12}" + "".join(f"{kind:>11}" for kind in KINDS) + f"{'total':>8}")
    total = Counter()
    for surface in sorted(counts):
        row = counts[surface]
        total.update(row)
        print(f"{surface:<12}" + "".join(f"{row[kind]:>11}" for kind in KINDS) + f"{sum(row.values()):>8}")
    print(f"{'all':<12}" + "".join(f"{total[kind]:>11}" for kind in KINDS) + f"{sum(total.values()):>8}")
    n = sum(total.values())
    print(f"clean or correct: {total['clean']} of {n} ({100 * total['clean'] / max(n, 1):.1f}%) in "
          f"{time.perf_counter() - start:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(outcomes, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
