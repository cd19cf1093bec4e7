"""Quadratic programs of the constrained laws, solved by daqp (Arnström, Bemporad and Axehill 2022).

Two shapes occur:

* :class:`ProjectionQP` - the per-sample QP of constrained predictive ILC in
  its scaled variable, ``min 1/2 ||z - target||^2  s.t.  lower <= A z <= upper``
  with a constant ``A``: the Hessian is the identity, so daqp's
  factorisations are set up once and every sample only updates the target
  and the bounds, starting from the previous sample's active set;
* :func:`solve_dense_qp` - ``min 1/2 x^T H x + f^T x`` under simple bounds on
  ``x`` and general two-sided rows ``lower_A <= A x <= upper_A``, for the
  lifted norm-optimal update and the physical limit.

Why daqp: it is a dual active-set solver, exact (to rounding) on these
small dense problems, hot-startable, with no dependencies of its own
(docs/constraints.md has the measurements against quadprog, piqp, osqp,
clarabel and proxsuite). Infinite bounds are passed as daqp's ``1e30``.

References
----------
Arnström, D., Bemporad, A. and Axehill, D. (2022). A dual active-set solver
for embedded quadratic programming using recursive LDL^T updates. IEEE
Transactions on Automatic Control 67(8), 4362-4369.
"""

from dataclasses import dataclass

import numpy as np

from pilc.errors import PilcValueError

__all__ = ["ProjectionQP", "solve_dense_qp", "QPSolution", "QPStats", "INFINITY"]

INFINITY = 1e30
"""daqp's infinity: bounds at or beyond it are absent."""

_FLAGS = {
    -1: "primal infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "nonconvex problem",
    -6: "initial active set overdetermined",
}


def _finite(bound):
    return np.ascontiguousarray(np.clip(np.asarray(bound, dtype=float), -INFINITY, INFINITY))


@dataclass
class QPSolution:
    """What a QP solve returned.

    Attributes
    ----------
    x : ndarray
    ok : bool
        Whether daqp reported an optimal solution.
    iterations : int
    n_active : int
        Number of constraints active at the solution (nonzero multipliers).
    message : str
        daqp's status in words.
    """

    x: np.ndarray
    ok: bool
    iterations: int
    n_active: int
    message: str


def _solution(x, flag, info):
    flag = int(flag)
    lam = np.asarray(info["lam"])
    return QPSolution(np.asarray(x, dtype=float), flag > 0, int(info["iterations"]), int(np.count_nonzero(lam)),
                      "optimal" if flag > 0 else _FLAGS.get(flag, f"daqp exit flag {flag}"))


class ProjectionQP:
    """``min 1/2 ||z - target||^2  s.t.  lower <= A z <= upper`` for a fixed ``A``, hot-started.

    Parameters
    ----------
    A : array_like, shape (rows, n)
        The constraint rows (constant over the trial).
    """

    def __init__(self, A):
        import daqp

        self.A = np.ascontiguousarray(np.asarray(A, dtype=float))
        self._model = daqp.Model()
        self._ready = False

    def __getstate__(self):
        # daqp's workspace is not copyable: a copy (deepcopy, pickle, another process) starts cold.
        return {"A": self.A}

    def __setstate__(self, state):
        self.__init__(state["A"])

    @property
    def n_rows(self):
        """Number of constraint rows."""
        return self.A.shape[0]

    def reset(self):
        """Forget the previous active set (the next solve starts cold)."""
        import daqp

        self._model = daqp.Model()
        self._ready = False

    def solve(self, target, lower, upper):
        """The projection of ``target`` onto ``{z : lower <= A z <= upper}``.

        Parameters
        ----------
        target : ndarray, shape (n,)
        lower, upper : ndarray, shape (rows,)

        Returns
        -------
        QPSolution
        """
        f = np.ascontiguousarray(-np.asarray(target, dtype=float))
        upper, lower = _finite(upper), _finite(lower)
        if not self._ready:
            flag, _ = self._model.setup(np.eye(self.A.shape[1]), f, self.A, upper, lower)
            if flag < 0:
                raise PilcValueError(f"daqp could not set up the projection QP (exit flag {flag})")
            self._ready = True
        else:
            self._model.update(f=f, bupper=upper, blower=lower)
        x, _, flag, info = self._model.solve()
        return _solution(x, flag, info)


def solve_dense_qp(H, f, lower=None, upper=None, A=None, lower_A=None, upper_A=None, primal_start=None):
    """``min 1/2 x^T H x + f^T x``  s.t. ``lower <= x <= upper``, ``lower_A <= A x <= upper_A``.

    Parameters
    ----------
    H : ndarray, shape (n, n)
        Symmetric positive definite.
    f : ndarray, shape (n,)
    lower, upper : ndarray, shape (n,), optional
        Simple bounds (``None``: none).
    A : ndarray, shape (rows, n), optional
    lower_A, upper_A : ndarray, shape (rows,), optional
    primal_start : ndarray, shape (n,), optional
        A guess of the solution (its nearly active constraints start the active set).

    Returns
    -------
    QPSolution
    """
    import daqp

    n = H.shape[0]
    lower = np.full(n, -INFINITY) if lower is None else _finite(lower)
    upper = np.full(n, INFINITY) if upper is None else _finite(upper)
    if A is None:
        A = np.zeros((0, n))
        lower_A = upper_A = np.zeros(0)
    options = {} if primal_start is None else {"primal_start": np.ascontiguousarray(primal_start, dtype=float)}
    x, _, flag, info = daqp.solve(
        np.ascontiguousarray(H, dtype=float), np.ascontiguousarray(f, dtype=float),
        np.ascontiguousarray(A, dtype=float), np.concatenate([upper, _finite(upper_A)]),
        np.concatenate([lower, _finite(lower_A)]), **options,
    )
    return _solution(x, flag, info)


class QPStats:
    """Solver statistics of a constrained law, one entry per constrained step (or per update).

    Attributes
    ----------
    times : ndarray
        Wall-clock seconds of the constrained part of each step: bounds, the
        feasibility check, the QP when needed, and unscaling.
    solved : ndarray of bool
        Whether a QP was solved (``False``: the unconstrained input was feasible).
    iterations : ndarray of int
        Solver iterations (0 without a QP).
    active : ndarray of int
        Constraints active at the solution.
    infeasible : int
        QPs without a solution.
    per : {"step", "update"}
        What an entry is: a sample's step (predictive) or a trial's update (norm-optimal).
    """

    def __init__(self, per="step"):
        self._times, self._solved, self._iterations, self._active = [], [], [], []
        self.infeasible = 0
        self.per = per

    def record(self, seconds, solved, iterations, active):
        """Append one entry."""
        self._times.append(seconds)
        self._solved.append(solved)
        self._iterations.append(iterations)
        self._active.append(active)

    @property
    def times(self):
        return np.asarray(self._times, dtype=float)

    @property
    def solved(self):
        return np.asarray(self._solved, dtype=bool)

    @property
    def iterations(self):
        return np.asarray(self._iterations, dtype=int)

    @property
    def active(self):
        return np.asarray(self._active, dtype=int)

    def __len__(self):
        return len(self._times)

    def summary(self):
        """Medians and 99th percentiles as a JSON-able dict (times in microseconds)."""
        times = self.times * 1e6
        solved = self.solved
        out = {"per": self.per, "entries": len(times), "qp_fraction": float(solved.mean()) if len(times) else 0.0,
               "infeasible": self.infeasible}
        if len(times):
            out.update(median_us=float(np.median(times)), p99_us=float(np.percentile(times, 99)),
                       max_us=float(times.max()))
        if solved.any():
            qp_times = times[solved]
            out.update(qp_median_us=float(np.median(qp_times)), qp_p99_us=float(np.percentile(qp_times, 99)),
                       iterations_max=int(self.iterations.max()), active_max=int(self.active.max()))
        return out

    def describe(self):
        return self.summary()
