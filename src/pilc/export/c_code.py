"""The along-trial controller of a linear law as C99 source: :func:`pilc.export.to_c` and :func:`pilc.export.feedforward`.

A law linear along the trial (:class:`~pilc.laws.base.LinearILCLaw`)
describes its coming trial as data (:class:`~pilc.laws.description.TrialPlan`):
an LTI controller from ``(y, r, f)`` to ``u``, the trial's feedforward ``f``
and an optional watchdog. :func:`to_c` writes that controller as a header and
a source file with a fixed interface (``PREFIX`` is ``name``)::

    #define PREFIX_NU  ...   /* plant inputs u          */
    #define PREFIX_NY  ...   /* measured outputs y (and reference channels r) */
    #define PREFIX_NFF ...   /* feedforward values per sample */
    #define PREFIX_T   ...   /* samples per trial */
    typedef struct {...} PREFIX_state;
    void PREFIX_init(PREFIX_state *s);
    void PREFIX_start_trial(PREFIX_state *s, const double *feedforward);  /* T x NFF, row-major */
    void PREFIX_step(PREFIX_state *s, const double *y, const double *r, double *u);

(``float`` throughout with ``precision="float"``). The real-time target
calls ``PREFIX_start_trial`` with :func:`feedforward` of the law before each
trial and ``PREFIX_step`` once per sample; between trials the workstation
hands the recorded trial to the law (:meth:`~pilc.laws.base.LinearILCLaw.complete_trial`),
which computes the next feedforward. For the same ``y`` and ``r`` the C
steps give the same ``u`` as the law's own ``start_trial`` / ``step``.

What the state also holds, for the trial-level protocol: ``s[PREFIX_NS]``,
the signals the law learns from at the last step (the controller's
``C_s z + D_s v``), ``tripped_at`` (the sample at which the watchdog fired,
-1 if it did not) and ``sample``.

The source is one product per sample,
``[u_c; s; z(p+1)] = M [z(p); y(p); r(p); f(p)]`` with
``M = LTIController.step_matrix`` stored by its nonzeros: each row is one
straight-line sum of its nonzero entries (exact, as C99 hexadecimal
constants) times the entries of ``w`` they multiply, left to right, so the
compiler sees every constant and the step has no index loads (0.14 us for the
robot study's 664 nonzeros here, benchmarks/export.py). Then the watchdog
rule of :class:`~pilc.laws.description.Watchdog` when the plan has one. No
allocation, no recursion, no library call but ``memcpy`` / ``memset`` of
``<string.h>`` (at the start of a trial); a step takes the same operations
every sample.
"""

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pilc._validation import as_choice, as_file_name, as_int
from pilc._version import __version__
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw, LinearILCLaw

__all__ = ["to_c", "feedforward", "CExport", "PRECISIONS", "MAX_NAME_LENGTH", "plan_of", "controller_key"]

PRECISIONS = ("double", "float")
"""``precision=`` choices: the C type of every matrix entry, signal and state."""

MAX_NAME_LENGTH = 19
"""Longest ``name``: C99 guarantees 31 significant characters of an external identifier, and the longest
one emitted is ``name + "_start_trial"``."""

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split()
)

_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class CExport:
    """What :func:`to_c` wrote.

    Attributes
    ----------
    header, source : pathlib.Path
        ``NAME.h`` and ``NAME.c``.
    name : str
        The prefix of every C identifier.
    precision : str
        ``"double"`` or ``"float"``.
    n_inputs, n_outputs, n_feedforward, n_samples, n_signals, n_states : int
        ``NAME_NU``, ``NAME_NY``, ``NAME_NFF``, ``NAME_T``, ``NAME_NS``, ``NAME_NZ``.
    nonzeros : int
        Stored entries of the step matrix.
    controller_key : str
        :attr:`~pilc.laws.description.LTIController.content_key` of the
        exported controller, also in the header as ``NAME_CONTROLLER_KEY``:
        :func:`feedforward` checks a law's coming trial against it.
    """

    header: Path
    source: Path
    name: str
    precision: str
    n_inputs: int
    n_outputs: int
    n_feedforward: int
    n_samples: int
    n_signals: int
    n_states: int
    nonzeros: int
    controller_key: str


def _as_c_name(name):
    if not isinstance(name, str):
        raise PilcTypeError(f"name must be a string (a C identifier), got {type(name).__name__}")
    if not _IDENTIFIER.match(name) or name in _C_KEYWORDS or len(name) > MAX_NAME_LENGTH:
        raise PilcValueError(
            f"name {name!r} cannot prefix the C identifiers: allowed is a letter then letters, digits or '_', at "
            f"most {MAX_NAME_LENGTH} characters (C99's 31 significant characters of '{name[:24]}_start_trial'), "
            "not a C keyword"
        )
    return as_file_name(name, "name")


def _as_directory(directory):
    if not isinstance(directory, (str, Path)):
        raise PilcTypeError(f"directory must be a path (str or pathlib.Path), got {type(directory).__name__}")
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise PilcValueError(f"directory {str(directory)!r} exists and is not a folder")
    return directory


def plan_of(law, n_samples=None):
    """The :class:`~pilc.laws.description.TrialPlan` of ``law``'s coming trial and its length ``T``.

    Refuses, in one line naming the law and why, a law that does not
    describe its trial as data (a constrained law solving a QP at every
    sample, a user's step-protocol law), a law inside a trial, and a plan
    for several seeds at once.

    Parameters
    ----------
    law : LinearILCLaw
    n_samples : int, optional
        ``T``, needed when the law does not know it yet (a first trial with
        no stored feedforward); it must agree with what the law knows.
    """
    if not isinstance(law, LinearILCLaw):
        if isinstance(law, ILCLaw):
            why = _why_not_linear(law)
            raise PilcValueError(f"law: a {type(law).__name__} cannot be exported to C: {why}; pilc.export takes "
                                 "a law linear along the trial (a pilc.laws.LinearILCLaw)")
        raise PilcTypeError(f"law must be a pilc ILC law, got {type(law).__name__}")
    if law._in_trial:
        raise PilcValueError(f"law: the {type(law).__name__} is inside a trial; export it between trials "
                             "(after end_trial() or before start_trial())")
    if n_samples is not None:
        n_samples = as_int(n_samples, "n_samples", 1)
    known = law.trial_length if law.trial_length is not None else n_samples
    plan = law.trial_plan(known)
    lengths = {}
    if known is not None:
        lengths["the trial length"] = known
    for what, array in (("the plan's feedforward", plan.feedforward),
                        ("the watchdog's fallback", _fallback_array(plan.watchdog))):
        if array is not None:
            if np.ndim(array) != 2:
                raise PilcValueError(f"law: {what} of the {type(law).__name__} has shape {np.shape(array)}, a "
                                     "batch of seeds; export a law built for one seed")
            lengths[what] = np.shape(array)[0]
    if n_samples is not None:
        lengths["n_samples"] = n_samples
    if not lengths:
        raise PilcValueError(f"n_samples is needed: the {type(law).__name__} has not run a trial and its plan "
                             "does not fix the trial length; pass n_samples=T (the reference's length)")
    if len(set(lengths.values())) > 1:
        raise PilcValueError("n_samples: the trial lengths disagree: "
                             + ", ".join(f"{what} {value}" for what, value in lengths.items()))
    return plan, next(iter(lengths.values()))


def _why_not_linear(law):
    if hasattr(law, "enforce") and getattr(law, "enforce", None) == "qp":
        return "it solves a QP at every sample (its input constraints), which is not a fixed linear controller"
    if hasattr(law, "constraints"):
        return "its input constraints make it nonlinear along the trial, it does not describe its trial as data"
    return "it runs through the step protocol only and does not describe its trial as data (no trial_plan)"


def _fallback_array(watchdog):
    if watchdog is None or watchdog.fallback is None or isinstance(watchdog.fallback, str):
        return None
    return watchdog.fallback


def feedforward(law, exported=None, n_samples=None):
    """What ``NAME_start_trial`` takes for ``law``'s coming trial: ``f``, shape ``(T, NFF)``.

    Zeros when the plan has no feedforward. With ``exported`` (the
    :class:`CExport` of :func:`to_c`, or its ``controller_key``) the law's
    coming controller must be the exported one: a law whose controller
    changes between trials (a first trial on feedback alone, then a stored
    input) needs the code of that trial.

    Parameters
    ----------
    law : LinearILCLaw
    exported : CExport or str, optional
    n_samples : int, optional
        As for :func:`plan_of`.

    Returns
    -------
    ndarray, shape (T, NFF), float64, C-contiguous
    """
    if exported is not None:
        key = exported.controller_key if isinstance(exported, CExport) else exported
        if not isinstance(key, str):
            raise PilcTypeError(f"exported must be a CExport or its controller_key (str), got {type(key).__name__}")
        if n_samples is None and isinstance(exported, CExport):
            n_samples = exported.n_samples
    plan, T = plan_of(law, n_samples)
    controller = plan.controller
    if exported is not None:
        if key != controller_key(controller):
            raise PilcValueError(
                f"law: the {type(law).__name__}'s controller for trial {law.trials_completed + 1} is not the exported "
                "one (its matrices changed); export this trial's controller again with pilc.export.to_c"
            )
        if isinstance(exported, CExport) and exported.n_samples != T:
            raise PilcValueError(f"law: its trial has {T} samples, the exported code {exported.n_samples}")
    if plan.feedforward is None:
        return np.zeros((T, controller.n_feedforward))
    return np.ascontiguousarray(plan.feedforward, dtype=float)


def to_c(law, directory, name="pilc", precision="double", *, n_samples=None, input_limits=None):
    """Write ``law``'s controller along the trial as C99: ``directory/NAME.h`` and ``directory/NAME.c``.

    The code is the controller of the law's coming trial
    (:meth:`~pilc.laws.base.LinearILCLaw.trial_plan`): the
    :class:`~pilc.laws.description.LTIController` ``(y, r, f) -> u`` and its
    watchdog (module docstring). The feedforward is not in the code: it is
    what :func:`feedforward` returns, passed to ``NAME_start_trial`` before
    every trial. It compiles without a warning under ``cc -std=c99 -Wall
    -Wextra -Werror -pedantic``.

    Parameters
    ----------
    law : LinearILCLaw
        Not changed. A law that does not describe its trial as data (the
        QP-constrained laws of :func:`pilc.constrain`, a step-protocol law) is
        refused.
    directory : str or pathlib.Path
        Created if missing.
    name : str
        Prefix of every C name and of the file names: a C identifier of at
        most :data:`MAX_NAME_LENGTH` characters, not a keyword.
    precision : {"double", "float"}
    n_samples : int, optional
        ``T``, when the law does not know it yet (:func:`plan_of`).
    input_limits : InputConstraints or (lower, upper), optional
        Clip ``u`` on the target, after the watchdog, as
        :meth:`pilc.InputConstraints.clip` does (amplitude, then the rate
        about the last applied input, from rest): what a saturating actuator
        (``PerturbedPlant(input_limits=...)``) does to the law's input. The
        controller's state keeps running on its own output, as the law's
        does on such an actuator; ``u`` (what the target records) is the
        applied input, so a law that learns from its inputs rather than its
        signals learns from the applied ones.

    Returns
    -------
    CExport

    Notes
    -----
    Beyond ``T`` samples in one trial the code takes the feedforward as zero
    and counts the extra steps in ``overruns`` (the Python step refuses
    them); ``sample`` stays at ``T``.
    """
    plan, T = plan_of(law, n_samples)
    name = _as_c_name(name)
    precision = as_choice(precision, "precision", PRECISIONS)
    directory = _as_directory(directory)
    controller = plan.controller
    if plan.watchdog is not None and isinstance(plan.watchdog.fallback, str) and law.n_inputs != law.n_outputs:
        raise PilcValueError("law: its watchdog falls back to the reference, which needs as many inputs as outputs")
    from pilc.lti.limits import InputConstraints, as_constraints, as_input_limits

    limits = (as_constraints(input_limits, law.n_inputs, "input_limits") if isinstance(input_limits, InputConstraints)
              else as_input_limits(input_limits, law.n_inputs))
    header, source = _render(law, controller, plan.watchdog, T, name, precision, limits)
    from pilc.results.atomic import atomic_write

    directory.mkdir(parents=True, exist_ok=True)
    header_path = atomic_write(directory / f"{name}.h", header)
    source_path = atomic_write(directory / f"{name}.c", source)
    return CExport(header_path, source_path, name, precision, controller.n_inputs, controller.n_outputs,
                   controller.n_feedforward, T, controller.n_signals, controller.n_states,
                   int(np.count_nonzero(controller.step_matrix)), controller_key(controller))


def controller_key(controller):
    """The hexadecimal digest of a controller's matrices (its ``content_key``): ``NAME_CONTROLLER_KEY``."""
    return controller.content_key.hex()


def _literal(value, precision):
    """An exact C99 constant: the hexadecimal form of the double (or of the value rounded to float)."""
    value = float(value)
    if precision == "float":
        return float(np.float32(value)).hex() + "f"
    return value.hex()


def _table(values, per_line=4):
    lines = []
    for start in range(0, len(values), per_line):
        lines.append("    " + ", ".join(values[start : start + per_line]) + ",")
    return "\n".join(lines)


def _clip_code(limits, m_u, real, precision):
    """C lines clipping ``u`` to ``limits`` (amplitude, then the rate about ``s->u_applied``), or ``""``."""
    if limits is None:
        return ""
    lines = ["    /* The input limits (pilc.InputConstraints.clip): amplitude, then the rate about the last applied u. */\n"]
    for i in range(m_u):
        low, high = float(limits.lower[i]), float(limits.upper[i])
        rate = None if limits.rate is None or not np.isfinite(limits.rate[i]) else float(limits.rate[i])
        bounds = []
        if np.isfinite(low):
            bounds.append(f"        if (u[{i}] < {_literal(low, precision)}) u[{i}] = {_literal(low, precision)};\n")
        if np.isfinite(high):
            bounds.append(f"        if (u[{i}] > {_literal(high, precision)}) u[{i}] = {_literal(high, precision)};\n")
        if rate is not None:
            r = _literal(rate, precision)
            bounds.append(f"        {{\n            {real} lo = s->u_applied[{i}] - {r}, hi = s->u_applied[{i}] + {r};\n"
                          f"            if (u[{i}] < lo) u[{i}] = lo;\n            if (u[{i}] > hi) u[{i}] = hi;\n        }}\n")
        if bounds:
            lines.append("    {\n" + "".join(bounds) + "    }\n")
    lines.append(f"    for (i = 0; i < {m_u}; i++) {{\n        s->u_applied[i] = u[i];\n    }}\n")
    return "".join(lines)


def _render(law, controller, watchdog, T, name, precision, limits=None):
    real = precision
    M = controller.step_matrix
    m_u, m_y, m_f = controller.n_inputs, controller.n_outputs, controller.n_feedforward
    n_s, n_c = controller.n_signals, controller.n_states
    rows, columns = np.nonzero(M)  # row-major order, so each row's entries are contiguous; summed left to right
    values = M[rows, columns]
    row_start = np.searchsorted(rows, np.arange(M.shape[0] + 1))
    P = name.upper()
    described = ", ".join(f"{key}={value}" for key, value in law.describe().items() if key != "law")
    if len(described) > 300:
        described = described[:297] + "..."
    described = described.replace("*/", "* /").replace("\n", " ")
    header = f"""/* {name}.h: the along-trial controller of a pilc {type(law).__name__}, generated by pilc {__version__}.
 *
 * [u_c; s; z(p+1)] = M [z(p); y(p); r(p); f(p)], M stored by its {len(values)} nonzeros (pilc.export.to_c).
 * Before each trial call {name}_start_trial with the law's feedforward (pilc.export.feedforward(law),
 * {name}_T x {name}_NFF, row-major; NULL for zeros), then {name}_step once per sample.
 */
#ifndef {P}_H_INCLUDED
#define {P}_H_INCLUDED

#define {name}_NU {m_u}
#define {name}_NY {m_y}
#define {name}_NFF {m_f}
#define {name}_T {T}
#define {name}_NS {n_s}
#define {name}_NZ {n_c}
#define {name}_CONTROLLER_KEY "{controller_key(controller)}"

typedef struct {{
    {real} z[{max(n_c, 1)}];        /* controller state z(p) */
    {real} ff[{max(T * m_f, 1)}];      /* this trial's feedforward, T x NFF */
    {real} s[{max(n_s, 1)}];        /* the signals the law learns from, at the last step */
    long sample;        /* samples stepped in this trial (at most T) */
    long tripped_at;    /* sample at which the watchdog fired, -1: it did not */
    long overruns;      /* steps beyond T in this trial (feedforward taken as zero) */
    {real} u_applied[{m_u}]; /* the last applied input (the rate limit's reference; 0 at the start) */
}} {name}_state;

void {name}_init({name}_state *s);
void {name}_start_trial({name}_state *s, const {real} *feedforward);
void {name}_step({name}_state *s, const {real} *y, const {real} *r, {real} *u);

#endif
"""
    n_w = n_c + 2 * m_y + m_f
    body = [f"""/* {name}.c: generated by pilc {__version__} from a {type(law).__name__}: {described} */
#include <string.h>

#include "{name}.h"
"""]
    fallback = None if watchdog is None else watchdog.fallback
    if watchdog is not None and fallback is not None and not isinstance(fallback, str):
        flat = np.asarray(fallback, dtype=float).reshape(-1)
        body.append(f"""/* The watchdog's fallback input, T x NU, row-major. */
static const {real} {name}_fallback[{flat.size}] = {{
{_table([_literal(v, precision) for v in flat])}
}};
""")
    body.append(f"""void {name}_init({name}_state *s)
{{
    memset(s, 0, sizeof *s);
    s->tripped_at = -1;
}}

void {name}_start_trial({name}_state *s, const {real} *feedforward)
{{
    memset(s->z, 0, sizeof s->z);
    memset(s->s, 0, sizeof s->s);
    if (feedforward != NULL && {name}_T * {name}_NFF > 0) {{
        memcpy(s->ff, feedforward, sizeof({real}) * {name}_T * {name}_NFF);
    }} else {{
        memset(s->ff, 0, sizeof s->ff);
    }}
    memset(s->u_applied, 0, sizeof s->u_applied);
    s->sample = 0;
    s->tripped_at = -1;
    s->overruns = 0;
}}

void {name}_step({name}_state *s, const {real} *y, const {real} *r, {real} *u)
{{
    {real} w[{n_w}];   /* [z(p); y; r; f(p)] */
    const long p = s->sample;
    int i;
""")
    if n_c:
        body.append(f"    for (i = 0; i < {n_c}; i++) {{\n        w[i] = s->z[i];\n    }}\n")
    body.append(f"""    for (i = 0; i < {m_y}; i++) {{
        w[{n_c} + i] = y[i];
        w[{n_c + m_y} + i] = r[i];
    }}
""")
    if m_f:
        body.append(f"""    for (i = 0; i < {m_f}; i++) {{
        w[{n_c + 2 * m_y} + i] = p < {name}_T ? s->ff[p * {m_f} + i] : ({real})0;
    }}
""")
    body.append(f"    /* [u_c; s; z(p+1)] = M w: the {len(values)} nonzeros of M, row by row */\n")
    targets = [f"u[{i}]" for i in range(m_u)] + [f"s->s[{i}]" for i in range(n_s)] + [f"s->z[{i}]" for i in range(n_c)]
    for i, target in enumerate(targets):
        terms = [f"{_literal(values[k], precision)} * w[{columns[k]}]" for k in range(row_start[i], row_start[i + 1])]
        if not terms:
            body.append(f"    {target} = 0;\n")
            continue
        lines = [" + ".join(terms[start : start + 3]) for start in range(0, len(terms), 3)]
        body.append(f"    {target} = " + "\n        + ".join(lines) + ";\n")
    if watchdog is not None:
        if fallback is None:
            replace = f"        for (i = 0; i < {m_u}; i++) {{\n            u[i] = 0;\n        }}\n"
        elif isinstance(fallback, str):
            replace = f"        for (i = 0; i < {m_u}; i++) {{\n            u[i] = r[i];\n        }}\n"
        else:
            replace = (f"        for (i = 0; i < {m_u}; i++) {{\n            u[i] = p < {name}_T ? "
                       f"{name}_fallback[p * {m_u} + i] : ({real})0;\n        }}\n")
        body.append(f"""    /* The watchdog (pilc.laws.Watchdog): once max |r - y| > limit, the fallback until the trial ends;
       the controller's state keeps running on its own output. */
    if (s->tripped_at < 0) {{
        for (i = 0; i < {m_y}; i++) {{
            {real} e = r[i] - y[i];
            if (e > {_literal(watchdog.error_limit, precision)} || -e > {_literal(watchdog.error_limit, precision)}) {{
                s->tripped_at = p;
            }}
        }}
    }}
    if (s->tripped_at >= 0) {{
{replace}    }}
""")
    body.append(_clip_code(limits, m_u, real, precision))
    body.append(f"""    if (p < {name}_T) {{
        s->sample = p + 1;
    }} else {{
        s->overruns++;
    }}
}}
""")
    return header, "".join(body)
