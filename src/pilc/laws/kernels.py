"""Compiled loops of the laws: the Riccati sweep of norm-optimal ILC.

Compiled like the engine's kernels (:mod:`pilc._compile`: numba, or plain
Python with ``PILC_DISABLE_NUMBA=1``; each function keeps its uncompiled form
as ``py_func``). Below the engine in the layers, so a law never imports the
engine that runs it.
"""

import numpy as np

from pilc._compile import jit as _compile

__all__ = ["riccati_sweep"]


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
