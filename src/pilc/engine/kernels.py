"""Compiled loops: the closed-loop trial of the engine and the Riccati sweep.

Each loop is written once, in numpy-style Python that numba compiles
(``numba.njit(cache=True)``: compiled on first use and cached on disk, so
later processes start fast). The first compilation prints one line on
standard error (:data:`COMPILE_NOTICE`). The cache sits next to this file
when that folder is writable; otherwise (a read-only install) in
``$XDG_CACHE_HOME/pilc/numba`` or ``~/.cache/pilc/numba``, unless
``NUMBA_CACHE_DIR`` is set (:func:`numba_cache_dir`). Setting the environment variable
``PILC_DISABLE_NUMBA=1`` before importing pilc turns compilation off: the same
functions then run as plain Python (correct, slow; the engine itself then
prefers the step protocol, see :func:`pilc.simulate_trials`). ``FAST`` tells
which is in use, and every kernel keeps its uncompiled form as
``kernel.py_func`` so tests can compare the two.

The kernels know no law by name. :func:`closed_loop_trial` runs a linear
plant and a linear controller described by matrices (packed by
:func:`pilc.engine.packing.pack`), for ``S`` seeds at once: every state is stored
seed-minor (entry ``(j, s)`` at ``j * S + s``), so with several seeds each
matrix-vector product becomes a matrix-matrix product whose inner loop runs
over contiguous seeds. One seed, the usual case, runs its own loop on flat
vectors (``_trial_one``).
"""

import os
import sys
import tempfile

import numpy as np

from pilc.engine.packing import HEADER, OP_FILTER, OP_PRODUCT, OP_TRIANGULAR, OP_WIDTH

__all__ = ["FAST", "closed_loop_trial", "campaign", "seed_blocks", "learning_update", "riccati_sweep", "upper_solve", "STOP_OUTPUT", "STOP_INPUT",
           "STOP_UPDATE", "numba_cache_dir", "COMPILE_NOTICE"]

PLANT_OUTPUT, PLANT_STATE, CONTROLLER_OUTPUT, CONTROLLER_STATE = 0, 1, 2, 3
"""The four packed products of one sample (:func:`pilc.engine.packing.pack`): ``C_p`` on ``x``;
``[A_p, B_p]`` on ``[x; drive]``; ``[C_s, D_s; C, D]`` on ``[z; v]``; ``[A, B, B_u]`` on ``[z; v; u_c]``."""

STOP_OUTPUT = 1
"""Status reason: an output left the divergence limit or stopped being finite."""
STOP_INPUT = 2
"""Status reason: the controller produced a non-finite input."""


COMPILE_NOTICE = ("pilc: compiling the simulation kernels once (about 10 s here, up to a minute on a slow "
                  "machine; later runs load them from the cache) ...")
"""Printed on standard error when a pilc kernel is compiled for the first time in a process."""


def _writable(folder):
    """Whether files can be created in ``folder`` (created if missing), as numba itself checks."""
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return False
    return True


def numba_cache_dir(package_folder=None, environ=None):
    """The folder for numba's cache of pilc's kernels, or ``None`` to leave numba's default.

    ``None`` when the user has set ``NUMBA_CACHE_DIR`` or when the package's
    ``__pycache__`` folder is writable (numba caches there); otherwise
    ``$XDG_CACHE_HOME/pilc/numba``, or ``~/.cache/pilc/numba`` without
    ``XDG_CACHE_HOME``.

    Parameters
    ----------
    package_folder : str or pathlib.Path, optional
        The folder of the compiled modules (default: this file's).
    environ : mapping, optional
        The environment (default ``os.environ``).
    """
    environ = os.environ if environ is None else environ
    if environ.get("NUMBA_CACHE_DIR"):
        return None
    package_folder = os.path.dirname(os.path.abspath(__file__)) if package_folder is None else package_folder
    if _writable(os.path.join(package_folder, "__pycache__")):
        return None
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "pilc", "numba")


def _plain(function):
    function.py_func = function
    return function


def _notice_first_compilation():
    """Print :data:`COMPILE_NOTICE` once, when numba starts compiling a function of pilc (not on a cache hit)."""
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - an older numba: no notice
        return

    class _Notice(event.Listener):
        printed = False

        def on_start(self, occurrence):
            function = getattr((occurrence.data or {}).get("dispatcher"), "py_func", None)
            # A function made by exec may have __module__ None.
            if not self.printed and (getattr(function, "__module__", None) or "").startswith("pilc."):
                type(self).printed = True
                print(COMPILE_NOTICE, file=sys.stderr, flush=True)

        def on_end(self, occurrence):
            pass

    event.register("numba:compile", _Notice())


try:  # pragma: no cover - depends on the environment
    if os.environ.get("PILC_DISABLE_NUMBA"):
        raise ImportError("disabled by PILC_DISABLE_NUMBA")
    # Set before numba is imported (numba reads it then), and only for a read-only install.
    _cache_dir = None if "numba" in sys.modules else numba_cache_dir()
    if _cache_dir is not None:
        os.environ["NUMBA_CACHE_DIR"] = _cache_dir
    import numba

    _notice_first_compilation()

    # Reassociation lets the reductions vectorise; NaN and inf keep their meaning so the
    # divergence checks still see them.
    _compile = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "nsz", "arcp"})
    # Inlined where it is called: a call between compiled functions costs about as much as a
    # small product (the array arguments are reference counted).
    _compile_inline = numba.njit(cache=True, nogil=True, inline="always", fastmath={"reassoc", "contract", "nsz", "arcp"})
    FAST = True
except ImportError:
    _compile = _compile_inline = _plain
    FAST = False


# Indices are cast to unsigned integers in the inner loops: numba then needs no negative-index
# handling, which would stop the loops from vectorising.
_U = np.uint64


@_compile_inline
def _mv_one(out, ints, floats, which, x, x0):
    """``out += M x[x0:]`` for packed matrix ``which`` and one seed."""
    h = HEADER * which
    rows, cols = ints[h], ints[h + 1]
    for d in range(ints[h + 2]):
        offset, start = ints[ints[h + 3] + 2 * d], ints[ints[h + 3] + 2 * d + 1]
        first, last = max(0, -offset), min(rows, cols - offset)
        values, source = _U(start + first), _U(x0 + offset + first)
        for i in range(last - first):
            out[_U(first + i)] += floats[values + _U(i)] * x[source + _U(i)]
    meta = ints[h + 5]
    for block in range(ints[h + 4]):
        m = meta + 6 * block
        row, col, n_rows, n_cols = _U(ints[m]), _U(x0 + ints[m + 1]), ints[m + 2], ints[m + 3]
        start = _U(ints[m + 4])
        if ints[m + 5] == 1:
            for j in range(n_cols):
                value = x[col + _U(j)]
                column = start + _U(j * n_rows)
                for i in range(n_rows):
                    out[row + _U(i)] += floats[column + _U(i)] * value
        else:
            for i in range(n_rows):
                line = start + _U(i * n_cols)
                total = 0.0
                for j in range(n_cols):
                    total += floats[line + _U(j)] * x[col + _U(j)]
                out[row + _U(i)] += total
    entries = _U(ints[h + 7])
    n_entries = ints[h + 6]
    values = _U(ints[entries + _U(2 * n_entries)])
    for e in range(n_entries):
        pair = entries + _U(2 * e)
        target, origin = _U(ints[pair]), _U(x0 + ints[pair + _U(1)])
        out[target] += floats[values + _U(e)] * x[origin]


@_compile_inline
def _terms(out, target, x, a0, a1, a2, a3, v0, v1, v2, v3, n, S):
    """``out[target + s] += v0 x[a0 + s] + ... `` (the first ``n`` of four terms) for ``s < S``.

    One pass over the seeds for up to four products into one row of ``out``: its row is loaded and
    stored once for them, where a pass per product loads and stores it every time. With
    reassociation the sum compiles to the same chain of fused multiply-adds as ``n`` passes
    (``out + v0 x0``, then ``+ v1 x1``, ...), so the numbers are those of one product at a time.
    """
    t = _U(target)
    if n == 4:
        b0, b1, b2, b3 = _U(a0), _U(a1), _U(a2), _U(a3)
        for s in range(S):
            u = _U(s)
            out[t + u] += v0 * x[b0 + u] + v1 * x[b1 + u] + v2 * x[b2 + u] + v3 * x[b3 + u]
    elif n == 3:
        b0, b1, b2 = _U(a0), _U(a1), _U(a2)
        for s in range(S):
            u = _U(s)
            out[t + u] += v0 * x[b0 + u] + v1 * x[b1 + u] + v2 * x[b2 + u]
    elif n == 2:
        b0, b1 = _U(a0), _U(a1)
        for s in range(S):
            u = _U(s)
            out[t + u] += v0 * x[b0 + u] + v1 * x[b1 + u]
    else:
        b0 = _U(a0)
        for s in range(S):
            u = _U(s)
            out[t + u] += v0 * x[b0 + u]


@_compile
def _mv_batch(out, ints, floats, which, x, x0, S):
    """``out += M x[x0:]`` for ``S`` seeds stored seed-minor: a matrix-matrix product, seeds innermost.

    Up to four products into the same row share one pass over the seeds (:func:`_terms`): the
    diagonals four at a time over the rows where all of them exist (each alone at the ends), a
    block's row four columns at a time, and runs of single entries into the same row. Against one
    pass per product this cuts the robot's batched products from about 150 to 90 ns per seed and
    sample at 256 seeds (AVX2), less at 64 seeds (160 to 120 ns).
    """
    h = HEADER * which
    rows, cols = ints[h], ints[h + 1]
    n_diagonals, diagonals = ints[h + 2], ints[h + 3]
    for g in range(0, n_diagonals, 4):
        n = min(4, n_diagonals - g)
        d = diagonals + 2 * g
        # Diagonals past the n-th repeat the first, with value 0 in the pass (never read: n terms).
        o0, f0 = ints[d], ints[d + 1]
        o1, f1 = (ints[d + 2], ints[d + 3]) if n > 1 else (o0, f0)
        o2, f2 = (ints[d + 4], ints[d + 5]) if n > 2 else (o0, f0)
        o3, f3 = (ints[d + 6], ints[d + 7]) if n > 3 else (o0, f0)
        lo = max(0, max(max(-o0, -o1), max(-o2, -o3)))
        hi = min(rows, min(min(cols - o0, cols - o1), min(cols - o2, cols - o3)))
        for k in range(n):  # the rows where not all n diagonals exist: one pass per diagonal
            offset, start = ints[d + 2 * k], ints[d + 2 * k + 1]
            for i in range(max(0, -offset), min(rows, cols - offset)):
                if i < lo or i >= hi:
                    _terms(out, i * S, x, (x0 + i + offset) * S, 0, 0, 0, floats[start + i], 0.0, 0.0, 0.0, 1, S)
        for i in range(lo, hi):
            origin = (x0 + i) * S
            _terms(out, i * S, x, origin + o0 * S, origin + o1 * S, origin + o2 * S, origin + o3 * S,
                   floats[f0 + i], floats[f1 + i], floats[f2 + i], floats[f3 + i], n, S)
    meta = ints[h + 5]
    for block in range(ints[h + 4]):
        m = meta + 6 * block
        row, col, n_rows, n_cols, start = ints[m], ints[m + 1], ints[m + 2], ints[m + 3], ints[m + 4]
        # Entry (i, j) of the block sits at start + i * row_step + j * col_step.
        row_step, col_step = (1, n_rows) if ints[m + 5] == 1 else (n_cols, 1)
        for i in range(n_rows):
            for j in range(0, n_cols, 4):
                n = min(4, n_cols - j)
                v = start + i * row_step + j * col_step
                origin = (x0 + col + j) * S
                _terms(out, (row + i) * S, x, origin, origin + S, origin + 2 * S, origin + 3 * S, floats[v],
                       floats[v + col_step] if n > 1 else 0.0, floats[v + 2 * col_step] if n > 2 else 0.0,
                       floats[v + 3 * col_step] if n > 3 else 0.0, n, S)
    entries = ints[h + 7]
    n_entries = ints[h + 6]
    values = ints[entries + 2 * n_entries]
    e = 0
    while e < n_entries:
        target = ints[entries + 2 * e]
        n = 1
        while n < 4 and e + n < n_entries and ints[entries + 2 * (e + n)] == target:
            n += 1
        c = entries + 2 * e + 1
        a0 = (x0 + ints[c]) * S
        a1 = (x0 + ints[c + 2]) * S if n > 1 else a0
        a2 = (x0 + ints[c + 4]) * S if n > 2 else a0
        a3 = (x0 + ints[c + 6]) * S if n > 3 else a0
        v = values + e
        _terms(out, target * S, x, a0, a1, a2, a3, floats[v], floats[v + 1] if n > 1 else 0.0,
               floats[v + 2] if n > 2 else 0.0, floats[v + 3] if n > 3 else 0.0, n, S)
        e += n


@_compile_inline
def _mv(out, ints, floats, which, x, x0, S):
    """``out += M x[x0:]`` (seed-minor, ``S`` seeds)."""
    if S == 1:
        _mv_one(out, ints, floats, which, x, x0)
    else:
        # np.int64: the constant arguments of the call sites would otherwise compile one
        # specialisation of _mv_batch per literal value (four where one does).
        _mv_batch(out, ints, floats, np.int64(which), x, np.int64(x0), S)


@_compile_inline
def _copy(out, start, values):
    """``out[start : start + len(values)] = values``, as a loop: a slice assignment compiles numba's
    shape-mismatch error message, which costs seconds of the first compilation."""
    first = _U(start)
    for i in range(values.shape[0]):
        out[first + _U(i)] = values[_U(i)]


@_compile_inline
def _mv_set(out, ints, floats, which, x, x0):
    """``out = M x[x0:]`` for one seed."""
    for i in range(out.shape[0]):
        out[_U(i)] = 0.0
    _mv_one(out, ints, floats, which, x, x0)


@_compile
def _trial_one(
    ints, floats, delay, lower, upper, quantum, limit, reference, feedforward, d_in, d_out, noise, error_limit,
    fallback, inputs, true_outputs, measured, signals, status,
):
    """:func:`closed_loop_trial` of one seed: every signal ``(T, channel)``, ``status`` ``(3,)``.

    The same sample as the batched loop, without its per-seed bookkeeping: one flat work vector
    ``[x; drive; z; v; u_c]``, and the trial returns at its stop.
    """
    T, m_y = reference.shape
    n_p = ints[HEADER * PLANT_STATE]
    m_u = lower.shape[0]
    n_c = ints[HEADER * CONTROLLER_STATE]
    n_s = ints[HEADER * CONTROLLER_OUTPUT] - m_u
    m_f = feedforward.shape[1]
    o_x = 0
    o_drive = o_x + n_p
    o_z = o_drive + m_u
    o_v = o_z + n_c
    o_u = o_v + 2 * m_y + m_f
    work = np.zeros(o_u + m_u)
    y = np.zeros(m_y)
    outputs = np.zeros(n_s + m_u)
    z_next = np.zeros(n_c)
    x_next = np.zeros(n_p)
    status[0] = -1
    status[1] = 0
    status[2] = -1
    watching = error_limit < np.inf
    # Unsigned indices throughout: numba then compiles no negative-index handling.
    u_v, u_r, u_f, u_u, u_drive, u_s = _U(o_v), _U(o_v + m_y), _U(o_v + 2 * m_y), _U(o_u), _U(o_drive), _U(n_s)
    for p in range(T):
        q = _U(p)
        _mv_set(y, ints, floats, PLANT_OUTPUT, work, o_x)
        stop = False
        for j in range(m_y):
            i = _U(j)
            value = y[i]
            if quantum > 0.0:
                value = quantum * np.rint(value / quantum)
            value += d_out[q, i]
            if not abs(value) <= limit:
                stop = True
            true_outputs[q, i] = value
            seen = value + noise[q, i]
            measured[q, i] = seen
            work[u_v + i] = seen
            work[u_r + i] = reference[q, i]
        if stop:
            status[0] = p
            status[1] = STOP_OUTPUT
            return
        for j in range(m_f):
            work[u_f + _U(j)] = feedforward[q, _U(j)]
        _mv_set(outputs, ints, floats, CONTROLLER_OUTPUT, work, o_z)
        for j in range(m_u):
            value = outputs[u_s + _U(j)]
            work[u_u + _U(j)] = value
            if not np.isfinite(value):
                stop = True
        if stop:
            status[0] = p
            status[1] = STOP_INPUT
            return
        if watching and status[2] < 0:
            for j in range(m_y):
                if abs(reference[q, _U(j)] - work[u_v + _U(j)]) > error_limit:
                    status[2] = p
        if status[2] >= 0:
            for j in range(m_u):
                inputs[q, _U(j)] = fallback[q, _U(j)]
        else:
            for j in range(m_u):
                inputs[q, _U(j)] = outputs[u_s + _U(j)]
        for j in range(n_s):
            signals[q, _U(j)] = outputs[_U(j)]
        _mv_set(z_next, ints, floats, CONTROLLER_STATE, work, o_z)
        _copy(work, o_z, z_next)
        if p >= delay:
            source = _U(p - delay)
            for j in range(m_u):
                i = _U(j)
                work[u_drive + i] = min(max(inputs[source, i] + d_in[source, i], lower[i]), upper[i])
        _mv_set(x_next, ints, floats, PLANT_STATE, work, o_x)
        _copy(work, o_x, x_next)


@_compile
def closed_loop_trial(
    ints, floats, delay, lower, upper, quantum, limit, reference, feedforward, d_in, d_out, noise,
    error_limit, fallback, trial, inputs, true_outputs, measured, signals, status,
):
    """One trial of a linear plant in closed loop with a linear controller, for ``S`` seeds.

    At sample ``p`` of seed ``s``, from zero plant state ``x`` and controller state ``z``::

        y    = Q(C_p x) + d_out(p)                       (true output; Q rounds to quantum)
        ym   = y + noise(p)                              (measured)
        v    = [ym; r(p); f(p)]
        u_c  = C z + D v                                 (controller output)
        u    = u_c, or fallback(p) once |r - ym| > error_limit (watchdog)
        sig  = C_s z + D_s v                             (signals the law learns from)
        z   <- A z + B v + B_u u_c
        x   <- A_p x + B_p sat(u + d_in)(p - delay)     (saturated to [lower, upper], delayed)

    One work vector per seed holds ``[x; drive; z; v; u_c]``, so a sample is
    four structured products (:data:`PLANT_OUTPUT` ... :data:`CONTROLLER_STATE`).

    Parameters
    ----------
    ints, floats : ndarray
        :func:`pilc.engine.packing.pack` of ``C_p``, ``[A_p, B_p]``, ``[C_s, D_s; C, D]``, ``[A, B, B_u]``.
    delay : int
        Input delay of the plant in samples.
    lower, upper : ndarray, shape (m_u,)
        Saturation of what the plant receives (``-inf``/``inf`` for none).
    quantum : float
        Output quantisation step (0 for none).
    limit : float
        Divergence limit on ``|y|``.
    reference : ndarray, shape (T, m_y)
    feedforward, d_in, d_out, fallback : ndarray, shape (S or 1, T, .)
        A first axis of length 1 is shared by every seed.
    noise : ndarray, shape (S, T, m_y)
    error_limit : float
        Watchdog threshold (``inf``: no watchdog).
    trial : int
        Index of the trial in ``inputs`` and the output arrays.
    inputs, true_outputs, measured : ndarray, shape (S, K, T, .)
        Written at ``[:, trial]`` up to each seed's stop.
    signals : ndarray, shape (S, T, n_s)
    status : ndarray of int64, shape (S, 3)
        Written: ``(stop sample or -1, reason, watchdog sample or -1)``; reasons
        :data:`STOP_OUTPUT` and :data:`STOP_INPUT`.
    """
    S = noise.shape[0]
    if S == 1:  # its own loop; the batched one below multiplies matrices by S columns (_mv_batch)
        _trial_one(ints, floats, delay, lower, upper, quantum, limit, reference, feedforward[0], d_in[0], d_out[0],
                   noise[0], error_limit, fallback[0], inputs[0, trial], true_outputs[0, trial], measured[0, trial],
                   signals[0], status[0])
        return
    T, m_y = reference.shape
    n_p = ints[HEADER * PLANT_STATE]
    m_u = lower.shape[0]
    n_c = ints[HEADER * CONTROLLER_STATE]
    n_s = ints[HEADER * CONTROLLER_OUTPUT] - m_u
    m_f = feedforward.shape[2]
    n_v = 2 * m_y + m_f
    o_drive, o_z = n_p, n_p + m_u
    o_v, o_u = o_z + n_c, o_z + n_c + n_v
    work = np.zeros((o_u + m_u) * S)
    y = np.zeros(m_y * S)
    outputs = np.zeros((m_u + n_s) * S)
    z_next = np.zeros(n_c * S)
    x_next = np.zeros(n_p * S)
    active = np.ones(S, dtype=np.bool_)
    for s in range(S):
        status[s, 0] = -1
        status[s, 1] = 0
        status[s, 2] = -1
    watching = error_limit < np.inf
    for p in range(T):
        y[:] = 0.0
        _mv_batch(y, ints, floats, np.int64(PLANT_OUTPUT), work, np.int64(0), S)
        for s in range(S):
            if not active[s]:
                continue
            f_s, o_s = min(s, feedforward.shape[0] - 1), min(s, d_out.shape[0] - 1)
            for i in range(m_y):
                value = y[i * S + s]
                if quantum > 0.0:
                    value = quantum * np.rint(value / quantum)
                value += d_out[o_s, p, i]
                if not abs(value) <= limit:
                    active[s] = False
                    status[s, 0] = p
                    status[s, 1] = STOP_OUTPUT
                true_outputs[s, trial, p, i] = value
                seen = value + noise[s, p, i]
                measured[s, trial, p, i] = seen
                work[(o_v + i) * S + s] = seen
                work[(o_v + m_y + i) * S + s] = reference[p, i]
            for i in range(m_f):
                work[(o_v + 2 * m_y + i) * S + s] = feedforward[f_s, p, i]
        outputs[:] = 0.0
        _mv_batch(outputs, ints, floats, np.int64(CONTROLLER_OUTPUT), work, np.int64(o_z), S)
        for s in range(S):
            if not active[s]:
                continue
            for i in range(m_u):
                value = outputs[(n_s + i) * S + s]
                work[(o_u + i) * S + s] = value
                if not np.isfinite(value):
                    active[s] = False
                    status[s, 0] = p
                    status[s, 1] = STOP_INPUT
            if not active[s]:
                continue
            if watching and status[s, 2] < 0:
                for i in range(m_y):
                    if abs(reference[p, i] - work[(o_v + i) * S + s]) > error_limit:
                        status[s, 2] = p
            b_s = min(s, fallback.shape[0] - 1)
            for i in range(m_u):
                inputs[s, trial, p, i] = fallback[b_s, p, i] if status[s, 2] >= 0 else outputs[(n_s + i) * S + s]
            for i in range(n_s):
                signals[s, p, i] = outputs[i * S + s]
        z_next[:] = 0.0
        _mv_batch(z_next, ints, floats, np.int64(CONTROLLER_STATE), work, np.int64(o_z), S)
        _copy(work, o_z * S, z_next)
        source = p - delay
        for s in range(S):
            i_s = min(s, d_in.shape[0] - 1)
            for i in range(m_u):
                value = 0.0
                if active[s] and source >= 0:
                    value = min(max(inputs[s, trial, source, i] + d_in[i_s, source, i], lower[i]), upper[i])
                work[(o_drive + i) * S + s] = value
        x_next[:] = 0.0
        _mv_batch(x_next, ints, floats, np.int64(PLANT_STATE), work, np.int64(0), S)
        _copy(work, 0, x_next)
        all_stopped = True
        for s in range(S):
            if active[s]:
                all_stopped = False
            else:
                for j in range(o_u + m_u):
                    work[j * S + s] = 0.0
        if all_stopped:
            break


@_compile
def _dense_mv(out, matrix, x, S):
    """``out += matrix x`` with ``x``, ``out`` seed-minor (``S`` columns)."""
    rows, cols = matrix.shape
    if S == 1:
        for i in range(rows):
            total = 0.0
            for j in range(cols):
                total += matrix[i, j] * x[j]
            out[i] += total
    else:
        for i in range(rows):
            for j in range(cols):
                value = matrix[i, j]
                for s in range(S):
                    out[i * S + s] += value * x[j * S + s]


@_compile
def riccati_sweep(A, B, K, M_inv, closed_T, K_T, drive, s):
    """Backward adjoint and forward passes of the Riccati norm-optimal update, ``S`` seeds at once.

    ``K[j]``, ``M_inv[j]``, ``closed_T[j]`` (``(A - B K_j)^T``) and ``K_T[j]``
    (``K_j^T``) belong to sample ``T - 1 - j``; the last entry stands for every
    earlier sample. ``drive = e C^T Q`` and ``s = u_k S``, shapes
    ``(S, T, n)`` and ``(S, T, m_u)``. Returns the input change ``(S, T, m_u)``.
    """
    S, T, n = drive.shape
    m_u = B.shape[1]
    last = K.shape[0] - 1
    Bt = np.ascontiguousarray(B.T)
    xi = np.zeros(n * S)
    xi_next = np.zeros(n * S)
    work = np.zeros(m_u * S)
    step = np.zeros(m_u * S)
    feedforward = np.zeros((T, m_u * S))
    for t in range(T - 1, -1, -1):
        j = min(T - 1 - t, last)
        for i in range(m_u):
            for k in range(S):
                work[i * S + k] = -s[k, t, i]
        _dense_mv(work, Bt, xi, S)
        _dense_mv(feedforward[t], M_inv[j], work, S)
        for i in range(n):
            for k in range(S):
                xi_next[i * S + k] = drive[k, t, i]
        _dense_mv(xi_next, closed_T[j], xi, S)
        for i in range(m_u):
            for k in range(S):
                step[i * S + k] = s[k, t, i]
        _dense_mv(xi_next, K_T[j], step, S)
        xi, xi_next = xi_next, xi
    change = np.zeros((S, T, m_u))
    z = np.zeros(n * S)
    z_next = np.zeros(n * S)
    for t in range(T):
        j = min(T - 1 - t, last)
        step[:] = 0.0
        _dense_mv(step, K[j], z, S)
        for i in range(m_u):
            for k in range(S):
                value = feedforward[t, i * S + k] - step[i * S + k]
                change[k, t, i] = value
                work[i * S + k] = value
        z_next[:] = 0.0
        _dense_mv(z_next, A, z, S)
        _dense_mv(z_next, B, work, S)
        z, z_next = z_next, z
    return change


# The learning update between trials, as a program -------------------------------------------------
STOP_UPDATE = 3
"""Status reason: the learning update produced a non-finite value where the law requires finite ones."""


_UPDATE_BLOCK_BYTES = 256 * 1024
"""How much of ``store`` one pass of the learning update program works on: the program runs on blocks of
seeds whose rows fit in this budget (at least one seed), all of its operations on one block before the
next, so that the block stays in the core's second-level cache (256 KiB and more on x86-64 CPUs of the
last decade) between operations instead of the whole store streaming from memory once per operation."""


@_compile
def _product(store, s0, s1, T, out, n_out, source, n_in, shift, matrix, accumulate):
    """``out(p) (+)= M source(p + shift)`` on columns of ``store`` ``(S, T, W)`` for seeds ``s0 .. s1 - 1``;
    zero outside the trial.

    With four outputs or more, four rows of the sample at a time and two matrix rows at a time:
    each loaded matrix entry serves four rows and each loaded source entry two outputs, and the
    eight dot products vectorise over the source columns (2.4x the one-row loop for 16 x 28 on
    AVX2). Fewer outputs gain little (1.65 to 1.2 us per robot seed for 2 x 16) and keep the
    one-row loop. ``accumulate`` + 2 marks ``M = I`` (an elementwise copy or sum).
    """
    identity = accumulate >= 2
    add = accumulate % 2 == 1
    first, last = max(0, -shift), min(T, T - shift)  # the rows whose source row p + shift exists
    for s in range(s0, s1):
        if not add:
            for p in range(T):
                if p < first or p >= last:
                    target = store[s, p]
                    for i in range(n_out):
                        target[_U(out + i)] = 0.0
        if identity:  # M = I: an elementwise copy or sum, as numpy's + is
            for p in range(first, last):
                target, values = store[s, p], store[s, p + shift]
                for i in range(n_out):
                    if add:
                        target[_U(out + i)] += values[_U(source + i)]
                    else:
                        target[_U(out + i)] = values[_U(source + i)]
            continue
        p = first
        while p + 4 <= last and n_out >= 4:
            r0, r1, r2, r3 = store[s, p + shift], store[s, p + shift + 1], store[s, p + shift + 2], store[s, p + shift + 3]
            w0, w1, w2, w3 = store[s, p], store[s, p + 1], store[s, p + 2], store[s, p + 3]
            i = 0
            while i < n_out:
                pair = i + 1 < n_out
                la = _U(i * n_in)
                lb = _U((i + 1) * n_in) if pair else la
                t0 = t1 = t2 = t3 = u0 = u1 = u2 = u3 = 0.0
                for j in range(n_in):
                    a, b = matrix[la + _U(j)], matrix[lb + _U(j)]
                    c = _U(source + j)
                    x0, x1, x2, x3 = r0[c], r1[c], r2[c], r3[c]
                    t0 += a * x0
                    t1 += a * x1
                    t2 += a * x2
                    t3 += a * x3
                    u0 += b * x0
                    u1 += b * x1
                    u2 += b * x2
                    u3 += b * x3
                o = _U(out + i)
                if add:
                    w0[o] += t0
                    w1[o] += t1
                    w2[o] += t2
                    w3[o] += t3
                else:
                    w0[o] = t0
                    w1[o] = t1
                    w2[o] = t2
                    w3[o] = t3
                if pair:
                    o += _U(1)
                    if add:
                        w0[o] += u0
                        w1[o] += u1
                        w2[o] += u2
                        w3[o] += u3
                    else:
                        w0[o] = u0
                        w1[o] = u1
                        w2[o] = u2
                        w3[o] = u3
                i += 2
            p += 4
        while p < last:
            target, values = store[s, p], store[s, p + shift]
            for i in range(n_out):
                line = _U(i * n_in)
                total = 0.0
                for j in range(n_in):
                    total += matrix[line + _U(j)] * values[_U(source + j)]
                if add:
                    target[_U(out + i)] += total
                else:
                    target[_U(out + i)] = total
            p += 1


@_compile
def _filter_pass(store, s0, s1, T, out, n_ch, source, order, reverse, coefficients):
    """``lfilter(b, a)`` (transposed direct form II, ``a[0] = 1``, zero initial state) per channel, forwards or
    backwards, for seeds ``s0 .. s1 - 1``."""
    b = coefficients[: order + 1]
    a = coefficients[order + 1 : 2 * order + 2]
    state = np.zeros(order + 1)
    for s in range(s0, s1):
        for c in range(n_ch):
            for i in range(order + 1):
                state[i] = 0.0
            for n in range(T):
                p = T - 1 - n if reverse == 1 else n
                x = store[s, p, source + c]
                y = state[0] + b[0] * x
                for i in range(order - 1):
                    state[i] = state[i + 1] + b[i + 1] * x - a[i + 1] * y
                if order > 0:
                    state[order - 1] = b[order] * x - a[order] * y
                store[s, p, out + c] = y


@_compile
def upper_solve(matrix, rhs):
    """``U^-1 b`` for every row ``b`` of ``rhs`` ``(rows, n)``, ``U`` upper triangular ``(n, n)`` (back substitution).

    The one triangular solve of the learning updates: the predictive law's
    projected reading calls it between trials in Python, the campaign kernel
    inside its update, so both paths give the same numbers.
    """
    rows, n = rhs.shape
    out = np.empty((rows, n))
    for r in range(rows):
        for i in range(n - 1, -1, -1):
            total = rhs[r, i]
            for j in range(i + 1, n):
                total -= matrix[i, j] * out[r, j]
            out[r, i] = total / matrix[i, i]
    return out


@_compile
def _triangular_solve(store, s0, s1, T, out, n, source, matrix):
    """``out(p) = U^-1 source(p)`` on columns of ``store`` for seeds ``s0 .. s1 - 1`` (:func:`upper_solve`)."""
    S = s1 - s0
    rhs = np.empty((S * T, n))
    for s in range(S):
        for p in range(T):
            for i in range(n):
                rhs[s * T + p, i] = store[s0 + s, p, source + i]
    solution = upper_solve(np.ascontiguousarray(matrix).reshape((n, n)), rhs)
    for s in range(S):
        for p in range(T):
            for i in range(n):
                store[s0 + s, p, out + i] = solution[s * T + p, i]


@_compile
def _riccati_op(store, s0, s1, T, out, drive, step, n, m_u, n_gains, floats, start):
    """The norm-optimal change of :func:`riccati_sweep` from ``drive`` (``n``) and ``step`` (``m_u``) columns,
    for seeds ``s0 .. s1 - 1``."""
    A = np.ascontiguousarray(floats[start : start + n * n]).reshape((n, n))
    start += n * n
    B = np.ascontiguousarray(floats[start : start + n * m_u]).reshape((n, m_u))
    start += n * m_u
    K = np.ascontiguousarray(floats[start : start + n_gains * m_u * n]).reshape((n_gains, m_u, n))
    start += n_gains * m_u * n
    M_inv = np.ascontiguousarray(floats[start : start + n_gains * m_u * m_u]).reshape((n_gains, m_u, m_u))
    start += n_gains * m_u * m_u
    closed_T = np.ascontiguousarray(floats[start : start + n_gains * n * n]).reshape((n_gains, n, n))
    start += n_gains * n * n
    K_T = np.ascontiguousarray(floats[start : start + n_gains * n * m_u]).reshape((n_gains, n, m_u))
    S = s1 - s0
    d = np.empty((S, T, n))
    u = np.empty((S, T, m_u))
    for s in range(S):
        for p in range(T):
            for i in range(n):
                d[s, p, i] = store[s0 + s, p, drive + i]
            for i in range(m_u):
                u[s, p, i] = store[s0 + s, p, step + i]
    change = riccati_sweep(A, B, K, M_inv, closed_T, K_T, d, u)
    for s in range(S):
        for p in range(T):
            for i in range(m_u):
                store[s0 + s, p, out + i] = change[s, p, i]


@_compile
def learning_update(program, floats, store):
    """Run a packed learning update (:func:`pilc.engine.packing.pack_update`) on ``store`` ``(S, T, W)``.

    Every operation of the program acts on each seed's rows alone, so the program runs block by
    block of seeds (``_UPDATE_BLOCK_BYTES``); the numbers are those of one pass over all seeds.
    """
    S, T, W = store.shape
    block = max(1, min(S, _UPDATE_BLOCK_BYTES // max(1, 8 * T * W)))
    for s0 in range(0, S, block):
        s1 = min(S, s0 + block)
        for o in range(program.shape[0] // OP_WIDTH):
            op = program[o * OP_WIDTH : (o + 1) * OP_WIDTH]
            code = op[0]
            if code == OP_PRODUCT:
                size = op[2] * op[4]
                _product(store, s0, s1, T, op[1], op[2], op[3], op[4], op[5],
                         np.ascontiguousarray(floats[op[6] : op[6] + size]), op[7])
            elif code == OP_FILTER:
                _filter_pass(store, s0, s1, T, op[1], op[2], op[3], op[4], op[5], floats[op[6] : op[6] + 2 * op[4] + 2])
            elif code == OP_TRIANGULAR:
                _triangular_solve(store, s0, s1, T, op[1], op[2], op[3], floats[op[6] : op[6] + op[2] * op[2]])
            else:
                _riccati_op(store, s0, s1, T, op[1], op[2], op[3], op[4], op[5], op[7], floats, op[6])


@_compile
def _campaign_seeds(
    ints, floats, delay, lower, upper, quantum, limit, reference, d_in, d_out, noise, error_limit, fallback,
    first, inputs, true_outputs, measured, status, program, program_floats, store, columns, dead, updates,
):
    """:func:`campaign` for one block of seeds (the same arguments, for the block's seeds).

    Each trial is :func:`closed_loop_trial` with the feedforward held in
    ``store``; after it the trial's measured outputs, reference, inputs,
    recorded signals and errors ``r - y`` are written to their columns of
    ``store`` (``(S, T, W)``) and the packed update ``program`` runs on it
    (:func:`learning_update`), leaving the next trial's feedforward in its
    columns. A seed that stopped learns from zeros (its later trials are not
    run), so the batch stays finite, as the per-trial path does. ``updates``
    counts this block's updates (negative as :func:`campaign` says).
    """
    K, S, T, m_y = noise.shape
    m_u = lower.shape[0]
    n_s = ints[HEADER * CONTROLLER_OUTPUT] - m_u
    c_y, c_r, c_u, c_s, c_e, c_f, c_check, n_check = (columns[0], columns[1], columns[2], columns[3], columns[4],
                                                      columns[5], columns[6], columns[7])
    reads_outputs, reads_inputs = columns[8] == 1, columns[9] == 1
    m_f = ints[HEADER * CONTROLLER_STATE + 1] - ints[HEADER * CONTROLLER_STATE] - 2 * m_y - m_u
    feedforward = np.empty((S, T, m_f))
    signals = np.empty((S, T, n_s))
    trial_in = np.empty((1, T, d_in.shape[2]))
    trial_out = np.empty((1, T, d_out.shape[2]))
    trial_status = np.empty((S, 3), dtype=np.int64)
    for k in range(status.shape[0]):
        for s in range(S):
            status[k, s, 0] = -2
            status[k, s, 1] = 0
            status[k, s, 2] = -1
    updates[0] = 0
    for k in range(first, K):
        for s in range(S):
            for p in range(T):
                for i in range(m_f):
                    feedforward[s, p, i] = store[s, p, c_f + i]
        row_in, row_out = k % d_in.shape[0], k % d_out.shape[0]
        for p in range(T):
            for i in range(d_in.shape[2]):
                trial_in[0, p, i] = d_in[row_in, p, i]
            for i in range(d_out.shape[2]):
                trial_out[0, p, i] = d_out[row_out, p, i]
        closed_loop_trial(ints, floats, delay, lower, upper, quantum, limit, reference, feedforward, trial_in,
                          trial_out, noise[k], error_limit, fallback, k, inputs, true_outputs, measured, signals,
                          trial_status)
        all_dead = True
        for s in range(S):
            for j in range(3):
                status[k, s, j] = trial_status[s, j]
            if trial_status[s, 0] >= 0:
                dead[s] = True
            if not dead[s]:
                all_dead = False
        if all_dead:
            break
        for s in range(S):
            live = not dead[s]
            for p in range(T):
                row = store[s, p]
                if reads_outputs:
                    for i in range(m_y):
                        y = measured[s, k, p, i] if live else 0.0
                        row[c_y + i] = y
                        row[c_r + i] = reference[p, i]
                        row[c_e + i] = reference[p, i] - y
                if reads_inputs:
                    for i in range(m_u):
                        row[c_u + i] = inputs[s, k, p, i] if live else 0.0
                for i in range(n_s):
                    row[c_s + i] = signals[s, p, i] if live else 0.0
        learning_update(program, program_floats, store)
        updates[0] += 1
        if n_check > 0:
            for s in range(S):
                for p in range(T):
                    for i in range(n_check):
                        if not np.isfinite(store[s, p, c_check + i]):
                            updates[0] = -(k + 1)
            if updates[0] < 0:
                break


_SEED_BLOCK_BYTES = 128 * 1024
"""The per-sample working set of one block of seeds in :func:`campaign`: the work vector and the four
products' outputs of the block fit in it, so a sample's products read their operands from the
core's second-level cache (256 KiB and more on x86-64 CPUs of the last decade), and the block's
rows of the learning update's store stay in the shared cache between the trial and the update.
On the robot study (1,920 bytes per seed) this makes blocks of 64 of 256 seeds: 80 us per
seed and trial against 108 us for all 256 seeds at once (AVX2; 83 us with blocks of 32, 90
with blocks of 128)."""


@_compile
def seed_blocks(ints, n_seeds, seeds_per_block=0):
    """How many blocks :func:`campaign` splits ``n_seeds`` seeds into (balanced: sizes differ by one at most).

    ``seeds_per_block`` > 0 caps a block at that many seeds; 0 takes the cap from
    ``_SEED_BLOCK_BYTES`` and the per-seed working set of the packed matrices ``ints``.
    A block holds two seeds at least: one seed alone runs the single-seed products, whose sums
    go in another order, and every seed of a batch gets the numbers of the batched products.

    Parameters
    ----------
    ints : ndarray of int64
        The packed matrices of :func:`closed_loop_trial`.
    n_seeds : int
    seeds_per_block : int, optional

    Returns
    -------
    int
    """
    if seeds_per_block <= 0:
        n = 0
        for which in (PLANT_OUTPUT, PLANT_STATE, CONTROLLER_OUTPUT, CONTROLLER_STATE):
            n += ints[HEADER * which]  # the product's output
        n += ints[HEADER * PLANT_STATE + 1] + ints[HEADER * CONTROLLER_STATE + 1]  # the work vector [x; drive; z; v; u_c]
        seeds_per_block = _SEED_BLOCK_BYTES // (8 * n)
    seeds_per_block = max(2, seeds_per_block)
    return max(1, (n_seeds + seeds_per_block - 1) // seeds_per_block)


@_compile
def campaign(
    ints, floats, delay, lower, upper, quantum, limit, reference, d_in, d_out, noise, error_limit, fallback,
    first, inputs, true_outputs, measured, status, program, program_floats, store, columns, dead, updates,
    seeds_per_block=0,
):
    """Trials ``first .. K - 1`` of a linear law, its learning update between them, for ``S`` seeds, in one call.

    Each trial is :func:`closed_loop_trial` with the feedforward held in
    ``store``; after it the trial's measured outputs, reference, inputs,
    recorded signals and errors ``r - y`` are written to their columns of
    ``store`` (``(S, T, W)``) and the packed update ``program`` runs on it
    (:func:`learning_update`), leaving the next trial's feedforward in its
    columns. A seed that stopped learns from zeros (its later trials are not
    run), so the batch stays finite, as the per-trial path does.

    The seeds run in blocks (:func:`seed_blocks`), each through all its trials
    before the next, so that a block's working set stays in cache; every
    seed's numbers are the same as in one block (the products and the
    update act on each seed alone). A block whose seeds have all stopped
    runs no more trials, and one update that leaves a non-finite value stops
    its block.

    Parameters
    ----------
    ints, floats, delay, lower, upper, quantum, limit, reference, error_limit
        As for :func:`closed_loop_trial`.
    fallback : ndarray, shape (S or 1, T, m_u)
        As for :func:`closed_loop_trial`.
    d_in, d_out : ndarray, shape (trials or 1, T, .)
        Disturbances, one per trial or one for all.
    noise : ndarray, shape (K, S, T, m_y)
    first : int
        The first trial to run.
    inputs, true_outputs, measured : ndarray, shape (S, K, T, .)
    status : ndarray of int64, shape (K, S, 3)
        Per trial, as :func:`closed_loop_trial` writes it; ``(-2, 0, -1)`` for a trial not run.
    program, program_floats : ndarray
        The packed update.
    store : ndarray, shape (S, T, W)
        The update's buffers; the feedforward's columns hold the first trial's on entry.
    columns : ndarray of int64
        ``(outputs, reference, inputs, signals, errors, feedforward, check, n_check, reads_outputs,
        reads_inputs)``: column offsets (``check`` the first column that must stay finite, ``n_check``
        how many; 0 for none), then whether the program reads the outputs, reference or errors, and
        the inputs (the others are not written).
    dead : ndarray of bool, shape (S,)
        Seeds stopped before ``first`` (updated).
    updates : ndarray of int64, shape (1,)
        Written: the number of learning updates done (the most of any block); negative
        ``-(trial + 1)`` when an update of that trial produced a non-finite value in the checked
        columns (the earliest such trial of any block).
    seeds_per_block : int, optional
        The most seeds of a block (default: :func:`seed_blocks`' cache budget).
    """
    K, S = noise.shape[0], noise.shape[1]
    n_blocks = seed_blocks(ints, S, seeds_per_block)
    if n_blocks == 1:
        _campaign_seeds(ints, floats, delay, lower, upper, quantum, limit, reference, d_in, d_out, noise,
                        error_limit, fallback, first, inputs, true_outputs, measured, status, program,
                        program_floats, store, columns, dead, updates)
        return
    n_fallback = fallback.shape[0]
    done, failed = 0, K
    block_updates = np.zeros(1, dtype=np.int64)
    for b in range(n_blocks):
        s0, s1 = b * S // n_blocks, (b + 1) * S // n_blocks
        block_noise = np.ascontiguousarray(noise[:, s0:s1])
        block_status = np.empty((status.shape[0], s1 - s0, 3), dtype=np.int64)
        block_fallback = fallback
        if n_fallback > 1:  # one per seed: the block's rows (the last row for seeds past the end, as the trial reads them)
            block_fallback = np.empty((s1 - s0, fallback.shape[1], fallback.shape[2]))
            for s in range(s1 - s0):
                row = min(s0 + s, n_fallback - 1)
                for p in range(fallback.shape[1]):
                    for i in range(fallback.shape[2]):
                        block_fallback[s, p, i] = fallback[row, p, i]
        _campaign_seeds(ints, floats, delay, lower, upper, quantum, limit, reference, d_in, d_out, block_noise,
                        error_limit, block_fallback, first, inputs[s0:s1], true_outputs[s0:s1], measured[s0:s1],
                        block_status, program, program_floats, store[s0:s1], columns, dead[s0:s1], block_updates)
        for k in range(status.shape[0]):
            for s in range(s1 - s0):
                for j in range(3):
                    status[k, s0 + s, j] = block_status[k, s, j]
        if block_updates[0] < 0:
            failed = min(failed, -block_updates[0] - 1)
        else:
            done = max(done, block_updates[0])
    updates[0] = -(failed + 1) if failed < K else done
