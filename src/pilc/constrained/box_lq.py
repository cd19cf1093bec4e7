"""Box-constrained finite-horizon LQ problems in ``O(T n^2)`` per iteration: constrained norm-optimal ILC for long trials.

The problem, for ``z(0) = 0``, ``z(t+1) = A z(t) + B v(t)``, ``t = 0 .. T-1``::

    min_v  sum_t  1/2 z(t)^T Q_z z(t) + z(t)^T N v(t) + 1/2 v(t)^T W v(t) - q(t)^T z(t) - s(t)^T v(t)
    s.t.   lower(t) <= v(t) <= upper(t)

Constrained norm-optimal ILC is this problem: with an amplitude box,
``v = u - u_k``, ``Q_z = C^T Q C``, ``N = 0``, ``W = R + S``,
``q(t) = C^T Q e_k(t)``, ``s(t) = -S u_k(t)``; with a rate box, the same for the
model augmented with the previous input change and ``v`` the change of the
input change (:class:`BoxLQ` handles both through :func:`rate_form`).

:meth:`BoxLQ.solve` is a primal-dual active-set method (Hintermüller, Ito and
Kunisch 2002): every iteration fixes the components the current estimate
puts at a bound and solves for the others exactly, by a time-varying Riccati
recursion (:func:`riccati_with_fixed`); the active set is re-read from the
multipliers, and the iteration stops when it repeats. It starts from the
previous trial's active set, which changes little from trial to trial. When
the active set cycles, a projected Newton method (Bertsekas 1982) finishes
from the best point seen, with the same Riccati recursion for its steps.
The state is taken to real modal coordinates (:func:`pilc.lti.models.modal_form`,
``A`` with 1x1 and 2x2 blocks), so the products with ``A`` cost ``O(n)``.

References
----------
Hintermüller, M., Ito, K. and Kunisch, K. (2002). The primal-dual active set
strategy as a semismooth Newton method. SIAM J. Optimization 13(3), 865-888.
Bertsekas, D. P. (1982). Projected Newton methods for optimization problems
with simple constraints. SIAM J. Control and Optimization 20(2), 221-246.
"""

import numpy as np
import scipy.linalg

from pilc.errors import PilcValueError
from pilc.engine.kernels import _compile
from pilc.lti.models import modal_form

__all__ = ["BoxLQ", "rate_form"]


@_compile
def _tridiagonal_times(out, lower, diagonal, upper, x, transpose):
    """``out += A x`` (or ``A^T x``) for tridiagonal ``A``: ``A[i,i]``, ``A[i,i+1] = upper[i]``, ``A[i+1,i] = lower[i]``."""
    n = diagonal.shape[0]
    for i in range(n):
        total = diagonal[i] * x[i]
        if transpose:
            if i > 0:
                total += upper[i - 1] * x[i - 1]
            if i + 1 < n:
                total += lower[i] * x[i + 1]
        else:
            if i + 1 < n:
                total += upper[i] * x[i + 1]
            if i > 0:
                total += lower[i - 1] * x[i - 1]
        out[i] += total


@_compile
def _cost_gradient(lower, diagonal, upper, B, Qz, N, W, q, s, v, want_gradient):
    """Cost at ``v`` and, if asked, its gradient: a forward simulation and an adjoint sweep, ``O(T n^2)``."""
    T, m = v.shape
    n = diagonal.shape[0]
    z = np.zeros((T + 1, n))
    cost = 0.0
    for t in range(T):
        for i in range(n):
            quadratic = 0.0
            for j in range(n):
                quadratic += Qz[i, j] * z[t, j]
            cross = 0.0
            for a in range(m):
                cross += N[i, a] * v[t, a]
            cost += z[t, i] * (0.5 * quadratic + cross - q[t, i])
        for a in range(m):
            quadratic = 0.0
            for b in range(m):
                quadratic += W[a, b] * v[t, b]
            cost += v[t, a] * (0.5 * quadratic - s[t, a])
        _tridiagonal_times(z[t + 1], lower, diagonal, upper, z[t], False)
        for i in range(n):
            for a in range(m):
                z[t + 1, i] += B[i, a] * v[t, a]
    gradient = np.zeros((T, m))
    if not want_gradient:
        return cost, gradient
    costate = np.zeros(n)  # d cost / d z(t+1)
    earlier = np.zeros(n)
    for t in range(T - 1, -1, -1):
        for a in range(m):
            total = -s[t, a]
            for b in range(m):
                total += W[a, b] * v[t, b]
            for i in range(n):
                total += N[i, a] * z[t, i] + B[i, a] * costate[i]
            gradient[t, a] = total
        for i in range(n):
            total = -q[t, i]
            for j in range(n):
                total += Qz[i, j] * z[t, j]
            for a in range(m):
                total += N[i, a] * v[t, a]
            earlier[i] = total
        _tridiagonal_times(earlier, lower, diagonal, upper, costate, True)
        costate[:] = earlier
    return cost, gradient


@_compile
def _solve_small(M, rhs):
    """Solve ``M X = rhs`` for a small symmetric positive definite ``M`` (Cholesky, in place on copies)."""
    k = M.shape[0]
    L = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            total = M[i, j]
            for l in range(j):
                total -= L[i, l] * L[j, l]
            if i == j:
                L[i, i] = np.sqrt(total)
            else:
                L[i, j] = total / L[j, j]
    X = rhs.copy()
    for c in range(X.shape[1]):
        for i in range(k):
            total = X[i, c]
            for l in range(i):
                total -= L[i, l] * X[l, c]
            X[i, c] = total / L[i, i]
        for i in range(k - 1, -1, -1):
            total = X[i, c]
            for l in range(i + 1, k):
                total -= L[l, i] * X[l, c]
            X[i, c] = total / L[i, i]
    return X


@_compile
def riccati_with_fixed(lower, diagonal, upper, B, Qz, N, W, steady, q, s, free, fixed):
    """The minimiser with the components ``~free`` fixed to ``fixed`` (time-varying Riccati recursion).

    With the cost-to-go ``1/2 z^T P z - p^T z`` of ``z(t+1)``, stage ``t`` has
    Hessian ``H = W + B^T P B`` in ``v``, coupling ``G = N^T + B^T P A`` and
    linear term ``h = s + B^T p``; the free components solve their block,
    ``v = k - K z``, and then ``P <- Q_z + A^T P A - G^T K`` (``K`` is zero on the fixed rows),
    ``p <- q + A^T p - G^T k + K^T (H k - h)``. Forward: ``v(t) = k(t) - K(t) z(t)``.

    ``steady = (P, H, H^-1, G)`` of the unconstrained recursion's limit: once
    ``P`` has reached it on a stretch where every component is free, the
    stage needs only the ``O(n m)`` update of ``p``. Otherwise a stage costs
    ``O(n^2 m)`` (tridiagonal ``A``). ``free``, ``fixed``: ``(T, m)``.
    """
    P_inf, H_inf, H_inf_inv, G_inf = steady
    T, m = free.shape
    n = diagonal.shape[0]
    gains = np.zeros((T, m, n))
    offsets = np.zeros((T, m))
    P = np.zeros((n, n))
    p = np.zeros(n)
    p_next = np.zeros(n)
    PA = np.zeros((n, n))
    P_new = np.zeros((n, n))
    PB = np.zeros((n, m))
    G = np.zeros((m, n))
    H = np.zeros((m, m))
    h = np.zeros(m)
    K = np.zeros((m, n))
    k = np.zeros(m)
    residual = np.zeros(m)
    index = np.zeros(m, dtype=np.int64)
    block = np.zeros((m, m))
    rhs = np.zeros((m, n + 1))
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(P_inf[i, j]))
    tolerance = 1e-13 * max(scale, 1e-300)
    settled = False
    for t in range(T - 1, -1, -1):
        n_free = 0
        for a in range(m):
            if free[t, a]:
                index[n_free] = a
                n_free += 1
        if n_free < m:
            settled = False
        # h = s + B^T p
        for a in range(m):
            total = s[t, a]
            for i in range(n):
                total += B[i, a] * p[i]
            h[a] = total
        if settled:
            for a in range(m):
                total = 0.0
                for b in range(m):
                    total += H_inf_inv[a, b] * h[b]
                k[a] = total
            for a in range(m):
                offsets[t, a] = k[a]
                for j in range(n):
                    total = 0.0
                    for b in range(m):
                        total += H_inf_inv[a, b] * G_inf[b, j]
                    gains[t, a, j] = total
            # p <- q + A^T p - G^T k   (H k - h = 0)
            for i in range(n):
                total = q[t, i]
                for a in range(m):
                    total -= G_inf[a, i] * k[a]
                p_next[i] = total
            _tridiagonal_times(p_next, lower, diagonal, upper, p, True)
            p[:] = p_next
            continue
        # P A: (P A)[i, j] = P[i, j] A[j, j] + P[i, j-1] A[j-1, j] + P[i, j+1] A[j+1, j]
        for i in range(n):
            for j in range(n):
                total = P[i, j] * diagonal[j]
                if j > 0:
                    total += P[i, j - 1] * upper[j - 1]
                if j + 1 < n:
                    total += P[i, j + 1] * lower[j]
                PA[i, j] = total
        for i in range(n):
            for a in range(m):
                total = 0.0
                for j in range(n):
                    total += P[i, j] * B[j, a]
                PB[i, a] = total
        for a in range(m):
            for b in range(m):
                total = W[a, b]
                for i in range(n):
                    total += B[i, a] * PB[i, b]
                H[a, b] = total
            for j in range(n):
                total = N[j, a]
                for i in range(n):
                    total += B[i, a] * PA[i, j]
                G[a, j] = total
        for a in range(m):
            k[a] = 0.0 if free[t, a] else fixed[t, a]
            for j in range(n):
                K[a, j] = 0.0
        if n_free > 0:
            for x in range(n_free):
                a = index[x]
                for y in range(n_free):
                    block[x, y] = H[a, index[y]]
                for j in range(n):
                    rhs[x, j] = G[a, j]
                total = h[a]
                for b in range(m):
                    if not free[t, b]:
                        total -= H[a, b] * fixed[t, b]
                rhs[x, n] = total
            solution = _solve_small(block[:n_free, :n_free], rhs[:n_free])
            for x in range(n_free):
                a = index[x]
                for j in range(n):
                    K[a, j] = solution[x, j]
                k[a] = solution[x, n]
        for a in range(m):
            offsets[t, a] = k[a]
            for j in range(n):
                gains[t, a, j] = K[a, j]
        # p <- q + A^T p - G^T k + K^T (H k - h)
        for a in range(m):
            total = -h[a]
            for b in range(m):
                total += H[a, b] * k[b]
            residual[a] = total
        for i in range(n):
            total = q[t, i]
            for a in range(m):
                total += -G[a, i] * k[a] + K[a, i] * residual[a]
            p_next[i] = total
        _tridiagonal_times(p_next, lower, diagonal, upper, p, True)
        p[:] = p_next
        # P <- Qz + A^T (P A) - G^T K - K^T G + K^T H K = Qz + A^T P A - G^T K: the rows of K of fixed
        # components are zero and H_FF K_F = G_F on the free ones.
        change = 0.0
        for i in range(n):
            for j in range(i, n):
                total = Qz[i, j] + diagonal[i] * PA[i, j]
                if i > 0:
                    total += upper[i - 1] * PA[i - 1, j]
                if i + 1 < n:
                    total += lower[i] * PA[i + 1, j]
                for a in range(m):
                    total -= G[a, i] * K[a, j]
                change = max(change, abs(total - P_inf[i, j]))
                P_new[i, j] = total
        for i in range(n):
            for j in range(i, n):
                P[i, j] = P_new[i, j]
                P[j, i] = P_new[i, j]
        if n_free == m and change <= tolerance:
            settled = True
            for i in range(n):
                for j in range(n):
                    P[i, j] = P_inf[i, j]
    v = np.zeros((T, m))
    z = np.zeros(n)
    z_next = np.zeros(n)
    for t in range(T):
        for a in range(m):
            total = offsets[t, a]
            for j in range(n):
                total -= gains[t, a, j] * z[j]
            v[t, a] = total
        z_next[:] = 0.0
        _tridiagonal_times(z_next, lower, diagonal, upper, z, False)
        for i in range(n):
            for a in range(m):
                z_next[i] += B[i, a] * v[t, a]
        z[:] = z_next
    return v


def _steady_state(lower, diagonal, upper, B, Qz, N, W):
    """``(P, H, H^-1, G)`` at the limit of the unconstrained backward recursion: the stabilising DARE solution."""
    n = diagonal.shape[0]
    A = np.diag(diagonal) + np.diag(upper[:-1], 1) + np.diag(lower[:-1], -1) if n > 1 else np.diag(diagonal)
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Qz, W, s=N)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise PilcValueError(f"the long-trial constrained method needs a stabilisable model: {exc}") from exc
    for _ in range(3):  # polish: a few steps of the recursion itself
        G = N.T + B.T @ P @ A
        P = Qz + A.T @ P @ A - G.T @ np.linalg.solve(W + B.T @ P @ B, G)
        P = 0.5 * (P + P.T)
    H = W + B.T @ P @ B
    G = N.T + B.T @ P @ A
    return tuple(np.ascontiguousarray(M) for M in (P, H, np.linalg.inv(H), G))


def _tridiagonal(A_modal):
    """The three diagonals of a modal ``A`` (1x1 and 2x2 blocks), or ``None`` if it has other nonzeros."""
    n = A_modal.shape[0]
    band = np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= 1
    if n and np.abs(A_modal[~band]).max(initial=0.0) > 1e-12 * max(1.0, np.abs(A_modal).max()):
        return None
    return (np.ascontiguousarray(np.append(np.diag(A_modal, -1), 0.0)), np.ascontiguousarray(np.diag(A_modal)),
            np.ascontiguousarray(np.append(np.diag(A_modal, 1), 0.0)))


def _kkt_residual(v, gradient, lower, upper):
    """``||v - P(v - gradient)||_inf``: zero exactly at the constrained minimiser."""
    return float(np.max(np.abs(v - np.clip(v - gradient, lower, upper)), initial=0.0))


def rate_form(A, B, Qz, W):
    """A rate box as an amplitude box: state ``zeta(t) = [z(t); v(t-1)]``, variable ``delta(t) = v(t) - v(t-1)``.

    With ``v(t) = E zeta(t) + delta(t)`` the stage cost becomes the generic one
    with ``Q_z`` gaining the block ``W``, ``N = E^T W``, and the linear term
    ``q`` gaining the block ``s`` (the caller stacks ``[q, s]``); ``v`` is the
    running sum of ``delta``.

    Parameters
    ----------
    A, B, Qz, W : ndarray
        The amplitude form's data (with ``N = 0``).

    Returns
    -------
    A_a, B_a, Qz_a, N_a : ndarray
    """
    n, m = B.shape
    A_a = np.block([[A, B], [np.zeros((m, n)), np.eye(m)]])
    B_a = np.vstack([B, np.eye(m)])
    Qz_a = np.block([[Qz, np.zeros((n, m))], [np.zeros((m, n)), W]])
    N_a = np.vstack([np.zeros((n, m)), W])
    return A_a, B_a, Qz_a, N_a


class BoxLQ:
    """One box-constrained LQ problem's fixed data (model and weights) in modal coordinates.

    Parameters
    ----------
    A, B, Qz, N, W : ndarray
        Problem data (module docstring); ``W`` symmetric positive definite.
    """

    def __init__(self, A, B, Qz, N, W):
        modal = modal_form(A)
        bands = None if modal is None else _tridiagonal(modal[1])
        if bands is None:
            raise PilcValueError(
                "the long-trial constrained method needs a model with a well-conditioned real modal form; "
                "use method='lifted'"
            )
        V = modal[0]
        self._V = V
        self._data = bands + tuple(np.ascontiguousarray(M) for M in (np.linalg.solve(V, B), V.T @ Qz @ V, V.T @ N, W))
        self._steady = _steady_state(*self._data)

    def cost_gradient(self, q, s, v, gradient=True):
        """``(cost, gradient)`` at ``v`` for the linear terms ``q`` (original coordinates) and ``s``."""
        return _cost_gradient(*self._data, self._modal(q), np.ascontiguousarray(s), np.ascontiguousarray(v), gradient)

    def _modal(self, q):
        return np.ascontiguousarray(q @ self._V)

    def solve(self, q, s, lower, upper, active=None, max_active_set=15, tolerance=1e-10, max_newton=200):
        """The minimiser under ``lower <= v <= upper``.

        Parameters
        ----------
        q, s : ndarray, shape (T, n) and (T, m)
        lower, upper : ndarray, shape (T, m)
        active : ndarray of int, shape (T, m), optional
            A guess of the active set: -1 at the lower bound, 1 at the upper, 0 free.
        tolerance : float
            On the projected gradient, relative to the largest gradient at zero.

        Returns
        -------
        v : ndarray, shape (T, m)
        info : dict
            ``iterations`` (Riccati solves), ``method``, ``kkt`` (projected-gradient
            residual), ``converged`` and ``active`` (for the next warm start).
        """
        q_modal, s = self._modal(q), np.ascontiguousarray(s)
        lower, upper = np.ascontiguousarray(lower, dtype=float), np.ascontiguousarray(upper, dtype=float)
        T, m = s.shape
        act = np.zeros((T, m), dtype=np.int64) if active is None else np.asarray(active, dtype=np.int64).copy()
        _, gradient0 = _cost_gradient(*self._data, q_modal, s, np.zeros((T, m)), True)
        scale = max(1.0, float(np.max(np.abs(gradient0), initial=0.0)))
        best, best_cost, seen = None, np.inf, set()
        solves = 0
        for _ in range(max_active_set):
            fixed = np.where(act > 0, upper, np.where(act < 0, lower, 0.0))
            v = riccati_with_fixed(*self._data, self._steady, q_modal, s, act == 0, fixed)
            solves += 1
            cost, gradient = _cost_gradient(*self._data, q_modal, s, v, True)
            feasible = np.clip(v, lower, upper)
            feasible_cost = cost if np.array_equal(feasible, v) else _cost_gradient(*self._data, q_modal, s, feasible,
                                                                                      False)[0]
            if feasible_cost < best_cost:
                best, best_cost = feasible, feasible_cost
            trial = v - gradient  # multipliers: -gradient on the fixed components
            new = np.zeros_like(act)
            new[trial > upper] = 1
            new[trial < lower] = -1
            if np.array_equal(new, act):
                kkt = _kkt_residual(v, gradient, lower, upper)
                if kkt <= tolerance * scale and np.all(v >= lower) and np.all(v <= upper):
                    return v, dict(iterations=solves, method="active set", kkt=kkt, converged=True, active=act)
                break
            key = new.tobytes()
            if key in seen:
                break
            seen.add(key)
            act = new
        v, newton = self._projected_newton(q_modal, s, lower, upper, best, tolerance * scale, max_newton)
        active = np.where(v >= upper, 1, np.where(v <= lower, -1, 0))
        return v, dict(iterations=solves + newton["iterations"], method="active set + projected Newton",
                       kkt=newton["kkt"], converged=newton["converged"], active=active)

    def _projected_newton(self, q, s, lower, upper, v, tolerance, max_iterations, sigma=1e-4, epsilon=1e-3):
        """Bertsekas' projected Newton from the feasible ``v`` (globally convergent on a strictly convex box QP)."""
        T, m = v.shape
        zero_q = np.zeros_like(q)
        kkt = np.inf
        for iteration in range(1, max_iterations + 1):
            cost, gradient = _cost_gradient(*self._data, q, s, v, True)
            kkt = _kkt_residual(v, gradient, lower, upper)
            if kkt <= tolerance:
                return v, dict(iterations=iteration - 1, kkt=kkt, converged=True)
            margin = min(epsilon, kkt)
            held = ((v >= upper - margin) & (gradient < 0)) | ((v <= lower + margin) & (gradient > 0))
            # Newton step on the free components (the Hessian's block, by the Riccati recursion), gradient on the rest.
            step = riccati_with_fixed(*self._data, self._steady, zero_q, np.ascontiguousarray(-gradient), ~held,
                                      np.zeros((T, m)))
            step = np.where(held, -gradient, step)
            length = 1.0
            while True:
                candidate = np.clip(v + length * step, lower, upper)
                decrease = sigma * float(np.sum(np.where(held, gradient * (v - candidate), -length * gradient * step)))
                if cost - _cost_gradient(*self._data, q, s, candidate, False)[0] >= decrease or length < 1e-12:
                    break
                length *= 0.5
            v = candidate
        return v, dict(iterations=max_iterations, kkt=kkt, converged=False)
