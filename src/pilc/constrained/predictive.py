"""Predictive ILC under input constraints: a QP at every sample (beyond the paper, its Sec. 7).

``ConstrainedPredictiveILC(design, c)`` (or ``constrain(design, c)``,
:func:`pilc.constrained.constrain`) puts a finished :class:`pilc.PredictiveILC`
under the bounds ``c``. It runs the design's own controller
(:attr:`pilc.PredictiveILC.controller`: observer (25), state (7), law (22) and
the internal model) sample by sample through the step protocol, because the
law is no longer linear along the trial, and learns with the design's own
update (:meth:`pilc.PredictiveILC.next_feedforward`); the design itself is not
changed and can be shared.

At sample ``p`` the unconstrained law minimises (19)/(38),
``J(eta) = eta^T Omega eta - 2 eta^T (-Psi x + R_L eta_k)``, whose minimiser is
``eta* = -K_eta x + (learning feedforward)`` (20). With ``Omega = T^T T``
(``T``: the triangular factor pilc's design already computes by QR,
:class:`~pilc.design.gains.PredictiveGains`) the cost is
``||T eta - T eta*||^2`` up to a constant, so in the scaled variable ``z = T eta``
the QP is a projection with Hessian ``I``::

    min_z 1/2 ||z - z*||^2   s.t.  lower(p) <= (F T^-1) z <= upper(p),   z* = T eta*.

Posing it in ``eta`` instead would hand the solver ``Omega``, whose condition
number is about 4e9 on the robot (docs/constraints.md).

The rows ``F`` hold the plant input the window plans,
``u(p+m|p) = F_m eta + Phi_m [u(p-1); ...; u(p-gamma)]`` for ``m < H``
(:func:`window_matrices`): the filtered plan of the scaled design is
``u^s(p+m|p) = alpha^m L(m)^T eta`` and the plant input is ``u = u^s / D(q^-1)``.
``H = 1`` (the default) constrains the input that is applied, exactly; the
rows of a rate limit bound ``u(p+m|p) - u(p+m-1|p)``.

Anti-windup (``anti_windup=``):

* ``"model"`` (default): model-recovery anti-windup (Zaccarian and Teel 2011).
  The law's loop runs on its own input ``u_d``, and sees the measured output
  plus the design model's response ``C x_aw`` to the part of ``u_d`` the
  actuator did not get: ``x_aw(p+1) = A_m x_aw + B_m (u_d - u_applied)``.
  That part is recovered by ``u_applied = Pi(u_d + K_aw x_aw)``, ``Pi`` the QP
  (or clipping), with ``K_aw`` the LQ gain of the design model for the
  weights ``(recovery_weight C^T Q C, R)``. Needs a stable design model.
* ``"applied"``: the law's internal model ``1 / D`` and observer are driven
  by the applied input (the controller's feedforward input is corrected by
  ``u_applied - u_d``, which moves its ``u^s`` and its output by exactly that).

docs/constraints.md measures both, the horizon, and why longer horizons
and the second mode fail on the robot.

``preview=True`` (needs ``reference``) adds what the internal model does not
annihilate, ``eps = D(q^-1) r``, to the window prediction:
``x(p+m+1) = A x(p+m) + B u^s(p+m) - E eps(p+m+1)`` (6), so that
``eta* = -K_eta x - K_r [eps(p+1); ...; eps(p+Np)] + (learning)``, with ``K_r``
from the design's least-squares problem (:func:`pilc.design.gains.predictive_gains`
with ``disturbance=``).

References
----------
Zaccarian, L. and Teel, A. R. (2011). Modern Anti-windup Synthesis: Control
Augmentation for Actuator Saturation. Princeton University Press (model
recovery anti-windup).
Wang, L. (2009). Model Predictive Control System Design and Implementation
Using MATLAB. Springer (constraints on Laguerre-based predictive control;
prescribed degree of stability).
"""

import time

import numpy as np
import scipy.linalg
from scipy.linalg.blas import dtrsv as _solve_upper  # T^-1 z, T upper triangular: ~1 us

from pilc._validation import as_choice, as_float, as_int, as_signal
from pilc.constrained.qp import ProjectionQP, QPStats
from pilc.design.gains import lqr_equivalent_gain, predictive_gains
from pilc.errors import InfeasibleError, PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw
from pilc.laws.predictive import PredictiveILC
from pilc.lti.limits import as_constraints
from pilc.lti.models import spectral_radius

__all__ = ["ConstrainedPredictiveILC", "window_matrices", "preview_gain", "ANTI_WINDUP", "ENFORCE", "ON_INFEASIBLE"]

ANTI_WINDUP = ("model", "applied")
"""``anti_windup=`` choices (module docstring)."""

ENFORCE = ("qp", "clip")
"""``enforce=`` choices: the QP, or clipping each channel (the clipped version of the same law)."""

ON_INFEASIBLE = ("raise", "clip")
"""``on_infeasible=`` choices: raise :class:`~pilc.errors.InfeasibleError`, or clip the unconstrained input."""

_FEASIBLE_SLACK = 1e-12
"""An unconstrained optimum this close to the bounds counts as feasible (no QP)."""


def window_matrices(law, horizon):
    """``F`` and ``Phi`` of the planned plant input ``u(p+m|p) = F_m eta + Phi_m [u(p-1); ...; u(p-gamma)]``.

    Parameters
    ----------
    law : PredictiveILC
    horizon : int
        Number of window samples ``m = 0 .. horizon - 1``.

    Returns
    -------
    F : ndarray, shape (horizon, m_u, N_tot)
    Phi : ndarray, shape (horizon, m_u, gamma m_u)

    Notes
    -----
    ``u^s(p+m|p) = alpha^m L(m)^T eta`` (the scaled design (38) plans the
    scaled input ``alpha^-m u^s``) and ``u(q) = u^s(q) - sum_j d_j u(q - j)``
    with planned inputs for ``q >= p`` and applied ones before ``p``.
    """
    d = law.internal_model.coefficients
    gamma, m_u = d.size - 1, law.n_inputs
    columns = law.laguerre.columns(horizon)
    n_coef, n_past = columns.shape[1], gamma * m_u
    F = np.zeros((horizon, m_u, n_coef))
    Phi = np.zeros((horizon, m_u, n_past))
    for m in range(horizon):
        F[m] = law.gains.alpha**m * columns[m].T
        for j in range(1, gamma + 1):
            if m - j >= 0:
                F[m] -= d[j] * F[m - j]
                Phi[m] -= d[j] * Phi[m - j]
            else:
                k = j - m - 1  # u(p - 1 - k), applied
                Phi[m][:, k * m_u : (k + 1) * m_u] -= d[j] * np.eye(m_u)
    return F, Phi


def preview_gain(law):
    """``K_r`` of ``eta* = -K_eta x - K_r [eps(p+1); ...; eps(p+Np)]`` with ``eps = D(q^-1) r``.

    The design's own least-squares problem (:func:`~pilc.design.gains.predictive_gains`
    with the design's parameters) with the reference's part outside the
    internal model in the predicted state (6): ``eps`` enters the error rows
    of the augmented state.

    Parameters
    ----------
    law : PredictiveILC
    """
    aug = law.augmented
    entry = np.zeros((aug.n_states, aug.m_y))
    entry[aug.n1 : aug.n1 + aug.m_y] = np.eye(aug.m_y)
    gains = predictive_gains(aug.A, aug.B, law.state_weight, law.R, law.laguerre, law.Np, law.pole_radius, law.alpha,
                             disturbance=entry)
    return gains.K_disturbance


def _filtered_reference(law, reference):
    """``eps(t) = D(q^-1) r(t)`` for ``t = 0 .. T + Np`` (the reference held at its last value after the trial)."""
    extended = np.vstack([reference, np.repeat(reference[-1:], law.Np + 1, axis=0)])
    return law.internal_model.filter(extended)


class ConstrainedPredictiveILC(ILCLaw):
    """A finished :class:`pilc.PredictiveILC` design under hard input constraints (module docstring).

    Parameters
    ----------
    law : PredictiveILC
        The unconstrained design; its gains, observer and controller are used
        as they are (it is not changed, and may be shared).
    constraints : InputConstraints
        Amplitude and rate bounds on the plant input.
    reference : array_like, optional
        One trial of the reference, for ``preview=True``.
    constraint_horizon : int, default 1
        Window samples whose planned plant input is constrained (``H``);
        more than 1 needs ``anti_windup="applied"``.
    anti_windup : {"model", "applied"}
        Module docstring.
    recovery_weight : float, default 100
        ``q`` in the recovery gain's state weight ``q C^T Q C`` (``"model"`` only);
        0 recovers open loop (the design model's own dynamics).
    preview : bool, default False
        Use the reference in the window prediction (needs ``reference``).
    enforce : {"qp", "clip"}
        ``"clip"`` clips each channel instead of solving the QP (the clipped
        version of the same law, for comparison).
    on_infeasible : {"raise", "clip"}
        What to do when the QP has no solution (possible with
        ``constraint_horizon > 1``): raise :class:`~pilc.errors.InfeasibleError`,
        or apply the clipped unconstrained input; counted in
        ``qp_stats.infeasible`` either way.

    Attributes
    ----------
    unconstrained : PredictiveILC
        ``law``.
    constraints : InputConstraints
    qp_stats : QPStats
        Per sample: time of the constrained part of the step, QP iterations,
        active constraints.

    Examples
    --------
    >>> import control, pilc
    >>> from pilc.constrained.predictive import ConstrainedPredictiveILC
    >>> G = control.c2d(control.tf2ss(control.tf([1.2], [18, 9, 1])), 0.25)
    >>> design = pilc.PredictiveILC(G, pilc.InternalModel.ramp(), a=0.35, N=10, Np=100, pole_radius=0.4)
    >>> law = ConstrainedPredictiveILC(design, pilc.InputConstraints.symmetric(1.0), anti_windup="applied")
    >>> law.unconstrained is design, isinstance(law, pilc.laws.LinearILCLaw)
    (True, False)
    """

    _described = ("unconstrained", "constraints", "constraint_horizon", "anti_windup", "recovery_weight", "preview",
                  "enforce", "on_infeasible")
    _learned = ("_feedforward", "_coefficient_feedforward", "_eta_previous")

    def __init__(self, law, constraints, *, reference=None, constraint_horizon=1, anti_windup="model",
                 recovery_weight=100.0, preview=False, enforce="qp", on_infeasible="raise"):
        if not isinstance(law, PredictiveILC):
            raise PilcTypeError(f"law must be a pilc.PredictiveILC (a finished design), got {type(law).__name__}")
        options = self._check_options(reference, constraint_horizon, anti_windup, recovery_weight, preview, enforce,
                                      on_infeasible)
        super().__init__(law.n_inputs, law.n_outputs)
        self.unconstrained = law
        self.constraints = as_constraints(constraints, self.n_inputs)
        if self.constraints is None:
            raise PilcValueError("constraints must be a pilc.InputConstraints, got None")
        self.constraint_horizon = options["constraint_horizon"]
        self.anti_windup, self.recovery_weight = options["anti_windup"], options["recovery_weight"]
        self.preview, self.enforce, self.on_infeasible = preview, options["enforce"], options["on_infeasible"]
        model = law.augmented.model
        self._recovery = None
        if self.anti_windup == "model":
            if spectral_radius(model.A) >= 1.0:
                raise PilcValueError(
                    f"anti_windup='model' needs a stable design model (spectral radius {spectral_radius(model.A):.4g} "
                    ">= 1): the model's response to the saturation defect must die out; use anti_windup='applied'"
                )
            if self.recovery_weight > 0:
                weight = self.recovery_weight * model.C.T @ law.Q @ model.C
                self._recovery, _ = lqr_equivalent_gain(model.A, model.B, weight, law.R)
        self._eps = None
        if preview:
            self._K_r = preview_gain(law)
            self._eps = _filtered_reference(law, as_signal(reference, "reference", self.n_outputs))
        # The design's controller, one sample as one product: [u_d; signals; z(p+1)] = M [z; y; r; f].
        controller = law.controller
        self._M = controller.step_matrix
        self._n_c, self._n_out = controller.n_states, self.n_inputs + controller.n_signals
        self._n_x = controller.n_signals - self.n_inputs  # the recorded state (7), then u^s
        self._feedforward_columns = self._M[self._n_out :, self._n_c + 2 * self.n_outputs :]
        self._gamma = law.internal_model.coefficients.size - 1
        self._L0T = np.ascontiguousarray(law.laguerre.L0.T)
        self._triangular = law.gains.triangular
        self._triangular_f = np.asfortranarray(law.gains.triangular)
        self._build_rows()
        self._qp = ProjectionQP(self._rows_z) if self.enforce == "qp" else None
        self.qp_stats = QPStats()
        self._reset()

    @staticmethod
    def _check_options(reference, constraint_horizon, anti_windup, recovery_weight, preview, enforce, on_infeasible):
        options = dict(
            constraint_horizon=as_int(constraint_horizon, "constraint_horizon", 1),
            anti_windup=as_choice(anti_windup, "anti_windup", ANTI_WINDUP),
            recovery_weight=as_float(recovery_weight, "recovery_weight"),
            enforce=as_choice(enforce, "enforce", ENFORCE),
            on_infeasible=as_choice(on_infeasible, "on_infeasible", ON_INFEASIBLE),
        )
        if not isinstance(preview, bool):
            raise PilcValueError(f"preview must be True or False, got {preview!r}")
        if preview and reference is None:
            raise PilcValueError("preview=True needs reference= (one trial of the reference)")
        if options["recovery_weight"] < 0:
            raise PilcValueError(f"recovery_weight must be >= 0, got {options['recovery_weight']}")
        if options["constraint_horizon"] > 1 and options["anti_windup"] != "applied":
            raise PilcValueError(
                f"constraint_horizon={options['constraint_horizon']} plans inputs the law applies itself: it needs "
                "anti_windup='applied' (with 'model' only the applied sample is constrained)"
            )
        return options

    def _build_rows(self):
        """Constraint rows in ``z`` and their constant bounds (before the shift by past inputs)."""
        c, m_u, H = self.constraints, self.n_inputs, self.constraint_horizon
        F, Phi = window_matrices(self.unconstrained, H)
        rows, shifts, lower, upper = [], [], [], []
        if c.has_amplitude:
            rows.append(F.reshape(-1, F.shape[2]))
            shifts.append(Phi.reshape(-1, Phi.shape[2]))
            lower.append(np.tile(c.lower, H))
            upper.append(np.tile(c.upper, H))
        if c.has_rate:
            F_rate, Phi_rate = F.copy(), Phi.copy()
            F_rate[1:] -= F[:-1]
            Phi_rate[1:] -= Phi[:-1]
            Phi_rate[0, :, :m_u] -= np.eye(m_u)  # u(p) - u(p-1)
            rows.append(F_rate.reshape(-1, F.shape[2]))
            shifts.append(Phi_rate.reshape(-1, Phi.shape[2]))
            lower.append(np.tile(-c.rate, H))
            upper.append(np.tile(c.rate, H))
        if H == 1 and c.has_amplitude and c.has_rate:
            # Both rows are u(p): one row per channel with the tighter of the two bounds (see _bounds).
            rows, shifts = rows[:1], shifts[:1]
        self._rows = np.vstack(rows)
        self._shifts = np.vstack(shifts)
        self._lower0, self._upper0 = np.concatenate(lower), np.concatenate(upper)
        self._rows_z = scipy.linalg.solve_triangular(self._triangular, self._rows.T, trans="T", check_finite=False).T

    # Step protocol -------------------------------------------------------------
    def _reset(self):
        self._feedforward = None
        self._coefficient_feedforward = None
        self._eta_previous = None
        self.qp_stats = QPStats()
        if self._qp is not None:
            self._qp.reset()

    def _start_trial(self):
        m_u, gamma = self.n_inputs, self._gamma
        self._work = np.zeros(self._M.shape[1])  # [z; y; r; f]
        self._out = np.empty(self._M.shape[0])
        self._applied_past = np.zeros((gamma, m_u))  # the plant's inputs u(p-1), ..., u(p-gamma)
        self._previous = np.zeros(m_u)  # u(p-1): the trial starts at rest
        self._x_aw = np.zeros(self.unconstrained.augmented.n1)
        self._etas = []
        self._filtered = []

    def _step(self, p, y, r):
        law, n_c, m_u, m_y = self.unconstrained, self._n_c, self.n_inputs, self.n_outputs
        model = law.augmented.model
        modelled = self.anti_windup == "model"
        if modelled:
            y = y + model.C @ self._x_aw  # the output the law's own input would have given
        work = self._work
        work[n_c : n_c + m_y] = y
        work[n_c + m_y : n_c + 2 * m_y] = r
        learned = None if self._coefficient_feedforward is None else self._coefficient_feedforward[p]
        if self._eps is not None:
            if p + 1 + law.Np > self._eps.shape[0]:
                raise PilcValueError(f"the trial is longer than the {self._eps.shape[0] - law.Np - 1} samples of "
                                     "the preview reference")
            preview = -(self._K_r @ self._eps[p + 1 : p + 1 + law.Np].ravel())
            learned = preview if learned is None else learned + preview
        work[n_c + 2 * m_y :] = 0.0 if learned is None else self._L0T @ learned
        out = np.dot(self._M, work, out=self._out)
        demand = out[:m_u]  # u_d: the design's input for what it sees
        signals = out[m_u : self._n_out]
        filtered = signals[self._n_x :]  # its u^s
        memory = filtered - demand  # sum_j d_j u(p - j) of the internal model 1 / D
        eta = law.state_coefficients(signals)
        if learned is not None:
            eta += learned
        target = eta
        if modelled and self._recovery is not None:
            target = eta + self._recovery_direction @ (self._recovery @ self._x_aw)
        applied, solved_eta = self._enforce(p, target, memory)
        if modelled:
            self._x_aw = model.A @ self._x_aw + model.B @ (demand - applied)
            work[:n_c] = out[self._n_out :]
            filtered = filtered.copy()
        else:
            # The controller's own input moved to the applied one: u^s and u_d shift by the same amount.
            work[:n_c] = out[self._n_out :] + self._feedforward_columns @ (applied - demand)
            filtered = applied + memory
            eta = solved_eta
        if self._gamma:
            self._applied_past[1:] = self._applied_past[:-1]
            self._applied_past[0] = applied
        self._previous = applied
        self._etas.append(eta)
        self._filtered.append(filtered)
        return applied

    @property
    def _recovery_direction(self):
        """``Omega^-1 L0 (L0^T Omega^-1 L0)^-1``: the least-cost change of ``eta`` that moves ``u^s`` by one unit."""
        cached = self.__dict__.get("_direction")
        if cached is None:
            L0 = self.unconstrained.laguerre.L0
            half = scipy.linalg.solve_triangular(self._triangular, L0, trans="T", check_finite=False)
            scaled = scipy.linalg.solve_triangular(self._triangular, half, check_finite=False)
            cached = self.__dict__["_direction"] = scaled @ np.linalg.inv(L0.T @ scaled)
        return cached

    def _bounds(self, memory):
        """Bounds of the constraint rows at this sample (shifted by the inputs already applied)."""
        c = self.constraints
        if self.constraint_horizon == 1:
            # One row per channel: u(p) = L0^T eta - memory within amplitude and rate of the applied u(p-1).
            lower, upper = c.lower, c.upper
            if c.has_rate:
                lower = np.maximum(lower, self._previous - c.rate)
                upper = np.minimum(upper, self._previous + c.rate)
            return lower + memory, upper + memory
        shift = self._shifts @ self._applied_past.ravel()
        return self._lower0 - shift, self._upper0 - shift

    def _enforce(self, p, eta, memory):
        """The applied input for the target coefficients ``eta``, and coefficients that give it."""
        started = time.perf_counter()
        lower, upper = self._bounds(memory)
        solved = iterations = active = 0
        planned = self._rows @ eta
        if self._qp is not None and not (np.all(planned >= lower - _FEASIBLE_SLACK)
                                         and np.all(planned <= upper + _FEASIBLE_SLACK)):
            solution = self._qp.solve(self._triangular @ eta, lower, upper)
            solved, iterations, active = 1, solution.iterations, solution.n_active
            if solution.ok:
                eta = _solve_upper(self._triangular_f, solution.x)
            else:
                self.qp_stats.infeasible += 1
                if self.on_infeasible == "raise":
                    raise InfeasibleError(f"the constraint QP at sample {p} has no solution ({solution.message}); "
                                          "lower constraint_horizon, or pass on_infeasible='clip'")
        u = self._L0T @ eta - memory
        # Clipping the QP's solution only removes rounding (<= 1e-12); after "clip" or an infeasible QP it is
        # the saturation, and eta moves by the least-cost change that gives the applied input.
        applied = self.constraints.clip(u, self._previous)
        if np.any(applied != u):
            eta = eta + self._recovery_direction @ (applied - u)
        self.qp_stats.record(time.perf_counter() - started, solved, iterations, active)
        return applied, eta

    def _end_trial(self, n_samples):
        eta = np.asarray(self._etas)
        self._eta_previous = eta
        self._coefficient_feedforward, self._feedforward = self.unconstrained.next_feedforward(
            eta, np.asarray(self._filtered))

    @property
    def previous_coefficients(self):
        """``eta_k(p)`` of the last completed trial, shape ``(T, N_tot)``, or ``None``."""
        return None if self._eta_previous is None else self._eta_previous.copy()
