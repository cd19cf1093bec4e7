"""Norm-optimal ILC under input constraints: one QP per trial (beyond the paper).

``ConstrainedNormOptimalILC(law, c)`` (or ``constrain(law, c)``,
:func:`pilc.constrained.constrain`) puts a :class:`pilc.NormOptimalILC` under the
bounds ``c``, with its model, weights, method and first input. Trial ``k+1`` applies the minimiser of the norm-optimal cost (Amann, Owens and
Rogers 1996) over the feasible inputs::

    min_u  ||e_k - G (u - u_k)||_Q^2 + ||u - u_k||_R^2 + ||u||_S^2
    s.t.   lower <= u(t) <= upper,   |u(t) - u(t-1)| <= rate,   u(-1) = 0

with ``u_k`` the input applied on trial ``k``, which is feasible, so nothing
winds up from trial to trial (the learning of an unconstrained law on a
saturating actuator does: ``u_k`` grows where the actuator cannot follow).

* ``method="lifted"``: the dense QP in ``v = u - u_k`` with
  ``H = G^T Q G + R + S``, solved by daqp (:func:`pilc.constrained.qp.solve_dense_qp`);
  ``O(T^3)``, for modest ``T``.
* ``method="riccati"``: the same problem as a box-constrained LQ problem,
  solved by an active-set method whose steps are time-varying Riccati
  recursions (:class:`pilc.constrained.box_lq.BoxLQ`), ``O(T n^2)`` per step and a few
  steps per trial from the previous trial's active set: for long trials.
  An amplitude box or a rate box (as a box on the change of the input
  change); both together need ``"lifted"``.

The first trial applies ``first_input`` made feasible by
:meth:`pilc.InputConstraints.clip_signal`. The law runs through the step
protocol (its first trial with ``first_input="reference"`` clips the
reference sample by sample).
"""

import time

import numpy as np

from pilc._validation import as_float
from pilc.constrained.bounds import StoredInputSteps
from pilc.constrained.box_lq import BoxLQ, rate_form
from pilc.constrained.qp import QPStats, solve_dense_qp
from pilc.errors import InfeasibleError, PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw
from pilc.laws.feedforward import update_arguments
from pilc.laws.norm_optimal import NormOptimalILC
from pilc.lti.limits import as_constraints

__all__ = ["ConstrainedNormOptimalILC"]


def _rate_rows(n_samples, n_inputs):
    """``D`` with ``(D u)(t) = u(t) - u(t-1)`` on time-major stacked inputs, ``u(-1) = 0``."""
    size = n_samples * n_inputs
    D = np.eye(size)
    D[np.arange(n_inputs, size), np.arange(0, size - n_inputs)] = -1.0
    return D


class ConstrainedNormOptimalILC(StoredInputSteps, ILCLaw):
    """A :class:`pilc.NormOptimalILC` with hard input constraints (module docstring).

    Parameters
    ----------
    law : NormOptimalILC
        The unconstrained law: its model, weights ``Q``, ``R``, ``S``, its
        ``method`` (``"riccati"`` for long trials, or ``"lifted"``) and its
        ``first_input`` are used.
    constraints : InputConstraints
    tolerance : float, default 1e-10
        Stopping tolerance of the ``"riccati"`` method on the projected
        gradient (relative to the largest gradient at ``u_k``).

    Attributes
    ----------
    unconstrained : NormOptimalILC
        ``law``.
    qp_stats : QPStats
        One entry per update: seconds, iterations, active constraints.
    """

    _described = ("unconstrained", "constraints", "tolerance")
    _learned = ("_input",)

    def __init__(self, law, constraints, *, tolerance=1e-10):
        if not isinstance(law, NormOptimalILC):
            raise PilcTypeError(f"law must be a pilc.NormOptimalILC, got {type(law).__name__}")
        super().__init__(law.n_inputs, law.n_outputs)
        self.unconstrained = law
        self.constraints = as_constraints(constraints, self.n_inputs)
        if self.constraints is None:
            raise PilcValueError("constraints must be a pilc.InputConstraints, got None")
        self.tolerance = as_float(tolerance, "tolerance")
        if not 0 < self.tolerance < 1:
            raise PilcValueError(f"tolerance must lie in (0, 1), got {self.tolerance}")
        c = self.constraints
        if law.method == "riccati" and c.has_rate and c.has_amplitude:
            raise PilcValueError(
                "method='riccati' handles an amplitude box or a rate box, not both; use method='lifted' "
                "(a dense QP, O(T^3)) for both"
            )
        self._cache = {}
        self._reset()

    @property
    def model(self):
        """The design model of the update (the unconstrained law's)."""
        return self.unconstrained.model

    @property
    def next_input(self):
        """The input of the next trial, or ``None`` before the first update."""
        return None if self._input is None else self._input.copy()

    # Step protocol: apply the stored (feasible) input ------------------------------
    def _reset(self):
        first = self.unconstrained.first_input
        self._input = None if isinstance(first, str) else self.constraints.clip_signal(first)
        self._warm = None
        self.qp_stats = QPStats("update")

    def _start_trial(self):
        if self._input is not None and self.trial_length is not None and self._input.shape[0] != self.trial_length:
            raise PilcValueError("the stored input does not match the trial length")  # pragma: no cover
        StoredInputSteps._start_trial(self)

    @property
    def _first_input(self):
        return self.unconstrained.first_input

    def _end_trial(self, n_samples):
        self._input = self._update(*self._applied_and_errors())

    def update(self, u, e):
        """The next trial's feasible input ``u_{k+1}`` from this trial's applied input and error.

        Parameters
        ----------
        u : ndarray, shape (time, m_u)
            Input applied on trial k, feasible (a leading seed axis is allowed).
        e : ndarray, shape (time, m_y)
            Error ``r - y_k`` of trial k.

        Returns
        -------
        ndarray, shape (time, m_u)
        """
        return self._update(*update_arguments(u, e, self.n_inputs, self.n_outputs))

    # The update -----------------------------------------------------------------
    def _update(self, u, e):
        if u.ndim > 2:
            return np.stack([self._update(u_s, e_s) for u_s, e_s in zip(u, e)])
        started = time.perf_counter()
        if self.unconstrained.method == "lifted":
            u_next, iterations, active = self._lifted_update(u, e)
        else:
            u_next, iterations, active = self._riccati_update(u, e)
        # The solvers land on the bounds to rounding; clipping makes the input exactly feasible.
        u_next = self.constraints.clip_signal(u_next)
        self.qp_stats.record(time.perf_counter() - started, 1, iterations, active)
        return u_next

    def _lifted_data(self, n_samples):
        key = ("constrained lifted", n_samples)
        if key not in self._cache:
            H, GtQ = self.unconstrained.lifted_problem(n_samples)
            rows = _rate_rows(n_samples, self.n_inputs) if self.constraints.has_rate else None
            self._cache[key] = (H, GtQ, rows)
        return self._cache[key]

    def _lifted_update(self, u, e):
        T, m = u.shape
        H, GtQ, rows = self._lifted_data(T)
        c = self.constraints
        u_flat = u.reshape(-1)
        S = self.unconstrained.S
        gradient = -(GtQ @ e.reshape(-1) - np.kron(np.eye(T), S) @ u_flat) if S.any() else -(GtQ @ e.reshape(-1))
        lower = np.tile(c.lower, T) - u_flat
        upper = np.tile(c.upper, T) - u_flat
        lower_A = upper_A = None
        if rows is not None:
            change = rows @ u_flat
            lower_A, upper_A = np.tile(-c.rate, T) - change, np.tile(c.rate, T) - change
        solution = solve_dense_qp(H, gradient, lower, upper, rows, lower_A, upper_A)
        if not solution.ok:
            raise InfeasibleError(f"the constrained norm-optimal QP failed: {solution.message}")
        return (u_flat + solution.x).reshape(T, m), solution.iterations, solution.n_active

    def _box_problem(self, rate):
        key = ("box lq", rate)
        if key not in self._cache:
            m = self.model
            law = self.unconstrained
            Qz, W = m.C.T @ law.Q @ m.C, law.R + law.S
            if rate:
                A, B, Qz, N = rate_form(m.A, m.B, Qz, W)
            else:
                A, B, N = m.A, m.B, np.zeros((m.n_states, self.n_inputs))
            self._cache[key] = BoxLQ(A, B, Qz, N, W)
        return self._cache[key]

    def _riccati_update(self, u, e):
        m, c = self.model, self.constraints
        q = e @ (m.C.T @ self.unconstrained.Q).T
        s = -(u @ self.unconstrained.S.T)
        if c.has_rate:
            change = np.diff(np.vstack([np.zeros((1, self.n_inputs)), u]), axis=0)
            q = np.hstack([q, s])
            lower, upper = -c.rate - change, c.rate - change
        else:
            lower = np.broadcast_to(c.lower, u.shape) - u
            upper = np.broadcast_to(c.upper, u.shape) - u
        problem = self._box_problem(c.has_rate)
        # The previous update's active set starts this one (it changes little from trial to trial). The first
        # starts from none active: guessing "where u_k is at a bound" sent the active-set iteration astray on
        # the robot (15 iterations instead of 4 at T = 10,000).
        warm = self._warm if self._warm is not None and self._warm.shape == u.shape else None
        v, info = problem.solve(q, s, lower, upper, active=warm, tolerance=self.tolerance)
        if not info["converged"]:
            raise InfeasibleError(
                f"the long-trial constrained update did not converge (projected-gradient residual {info['kkt']:.3g})"
            )
        self._warm = info["active"]
        v = np.clip(v, lower, upper)
        u_next = u + (np.cumsum(v, axis=0) if c.has_rate else v)
        return u_next, info["iterations"], int(np.count_nonzero(info["active"]))
