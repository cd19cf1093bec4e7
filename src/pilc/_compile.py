"""The compile switch of pilc's loops: numba when it is there and wanted, plain Python otherwise.

A leaf below every layer, so that the engine's kernels
(:mod:`pilc.engine.kernels`), the laws' (:mod:`pilc.laws.kernels`) and the
box-constrained LQ solver (:mod:`pilc.constrained.box_lq`) compile the same way
without importing each other.

Each loop is written once, in numpy-style Python that numba compiles
(``numba.njit(cache=True)``: compiled on first use and cached on disk, so
later processes start fast). Setting the environment variable
``PILC_DISABLE_NUMBA=1`` before importing pilc turns compilation off: the same
functions then run as plain Python (correct, slow). :data:`FAST` tells which
is in use, and every compiled function keeps its uncompiled form as
``function.py_func`` so tests can compare the two.
"""

import os

__all__ = ["FAST", "jit", "jit_inline"]


def _plain(function):
    function.py_func = function
    return function


try:  # pragma: no cover - depends on the environment
    if os.environ.get("PILC_DISABLE_NUMBA"):
        raise ImportError("disabled by PILC_DISABLE_NUMBA")
    import numba

    # Reassociation lets the reductions vectorise; NaN and inf keep their meaning so the
    # divergence checks still see them.
    jit = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "nsz", "arcp"})
    # Inlined where it is called: a call between compiled functions costs about as much as a
    # small product (the array arguments are reference counted).
    jit_inline = numba.njit(cache=True, nogil=True, inline="always", fastmath={"reassoc", "contract", "nsz", "arcp"})
    FAST = True
except ImportError:
    jit = jit_inline = _plain
    FAST = False
