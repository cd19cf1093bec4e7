"""Predictive ILC under input constraints: a QP at every sample (beyond the paper, its Sec. 7).

``PredictiveILC(..., constraints=c)`` builds a :class:`ConstrainedPredictiveILC`:
the same design (gains, observer, internal model), run through the step
protocol because the law is no longer linear along the trial.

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
  by the applied input.

docs/constraints.md measures both, the horizon, and why longer horizons
and the second mode fail on the robot.

``preview=True`` (needs ``reference``) adds what the internal model does not
annihilate, ``eps = D(q^-1) r``, to the window prediction:
``x(p+m+1) = A x(p+m) + B u^s(p+m) - E eps(p+m+1)`` (6), so that
``eta* = -K_eta x - K_r [eps(p+1); ...; eps(p+Np)] + (learning)``.

References
----------
Zaccarian, L. and Teel, A. R. (2011). Modern Anti-windup Synthesis: Control
Augmentation for Actuator Saturation. Princeton University Press (model
recovery anti-windup).
Wang, L. (2009). Model Predictive Control System Design and Implementation
Using MATLAB. Springer (constraints on Laguerre-based predictive control;
prescribed degree of stability).
"""

import inspect
import time

import numpy as np
import scipy.linalg
from scipy.linalg.blas import dtrsv as _solve_upper  # T^-1 z, T upper triangular: ~1 us

from pilc._validation import as_choice, as_float, as_int, as_signal
from pilc.constrained.bounds import as_constraints
from pilc.design.gains import _psd_root, lqr_equivalent_gain
from pilc.errors import InfeasibleError, PilcTypeError, PilcUsageError, PilcValueError
from pilc.lti.models import spectral_radius
from pilc.constrained.qp import ProjectionQP, QPStats
from pilc.laws.predictive import CONSTRAINT_DEFAULTS, CONSTRAINT_OPTIONS, PredictiveILC

_DESIGN_PARAMETERS = tuple(inspect.signature(PredictiveILC.__init__).parameters)[1:-1]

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

    The least-squares problem of :func:`~pilc.design.gains.predictive_gains`
    with the reference's part outside the internal model in the predicted
    state (6); it reproduces ``K_eta`` exactly, which is checked.
    """
    aug, g = law.augmented, law.gains
    A_d, B_d = aug.A / g.alpha, aug.B / g.alpha
    n, n1, m_y, Np = aug.n_states, aug.n1, aug.m_y, law.Np
    columns = law.laguerre.columns(Np + 1)
    n_coef = columns.shape[1]
    Q_root, R_root = _psd_root(g.Q_design), _psd_root(g.R_design)
    state_rows = np.empty((Np, n, n_coef))
    free_rows = np.empty((Np, n, n))
    reference_rows = np.empty((Np, n, Np * m_y))
    phi = np.zeros((n, n_coef))
    A_power = np.eye(n)
    reference_state = np.zeros((n, Np * m_y))  # d (scaled x(m)) / d [eps(p+1); ...]
    for m in range(1, Np + 1):
        phi = A_d @ phi + B_d @ columns[m - 1].T
        A_power = A_d @ A_power
        reference_state = A_d @ reference_state
        reference_state[n1 : n1 + m_y, (m - 1) * m_y : m * m_y] -= g.alpha ** (-m) * np.eye(m_y)
        state_rows[m - 1] = Q_root @ phi
        free_rows[m - 1] = Q_root @ A_power
        reference_rows[m - 1] = Q_root @ reference_state
    input_rows = np.einsum("ab,mib->mai", R_root, columns).reshape(-1, n_coef)
    M = np.vstack([state_rows.reshape(-1, n_coef), input_rows])
    targets = np.zeros((M.shape[0], n + Np * m_y))
    targets[: Np * n, :n] = free_rows.reshape(-1, n)
    targets[: Np * n, n:] = reference_rows.reshape(-1, Np * m_y)
    orthogonal, triangular = scipy.linalg.qr(M, mode="economic", check_finite=False)
    solution = scipy.linalg.solve_triangular(triangular, orthogonal.T @ targets, check_finite=False)
    scale = max(1.0, np.abs(g.K_eta).max())
    if np.abs(solution[:, :n] - g.K_eta).max() > 1e-8 * scale:
        raise PilcValueError("the preview prediction does not reproduce the design's K_eta")  # pragma: no cover
    return solution[:, n:]


def _filtered_reference(law, reference):
    """``eps(t) = D(q^-1) r(t)`` for ``t = 0 .. T + Np`` (the reference held at its last value after the trial)."""
    d = law.internal_model.coefficients
    gamma = d.size - 1
    extended = np.vstack([reference, np.repeat(reference[-1:], law.Np + 1, axis=0)])
    padded = np.vstack([np.zeros((gamma, reference.shape[1])), extended])
    eps = np.zeros_like(extended)
    for j in range(gamma + 1):
        eps += d[j] * padded[gamma - j : gamma - j + extended.shape[0]]
    return eps


class ConstrainedPredictiveILC(PredictiveILC):
    """Predictive ILC with hard input constraints (module docstring); built by ``PredictiveILC(..., constraints=c)``.

    Parameters
    ----------
    *args, **kwargs
        The design, as for :class:`pilc.PredictiveILC`.
    constraints : InputConstraints
        Amplitude and rate bounds on the plant input.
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
    constraints : InputConstraints
    qp_stats : QPStats
        Per sample: time of the constrained part of the step, QP iterations,
        active constraints.
    """

    linear = False

    _described = ("constraints", "constraint_horizon", "anti_windup", "recovery_weight", "preview", "enforce",
                  "on_infeasible")

    def __init__(self, *args, constraints, **options):
        unknown = sorted(set(options) - set(CONSTRAINT_OPTIONS) - set(_DESIGN_PARAMETERS))
        if unknown:
            raise PilcTypeError(f"PredictiveILC got unexpected keyword arguments {unknown}")
        design = {key: value for key, value in options.items() if key not in CONSTRAINT_OPTIONS}
        chosen = {**CONSTRAINT_DEFAULTS, **{key: value for key, value in options.items() if key in CONSTRAINT_OPTIONS}}
        reference = inspect.signature(PredictiveILC.__init__).bind(self, *args, **design).arguments.get("reference")
        checked = self._check_options(reference, **chosen)
        super().__init__(*args, **design)
        self._configure(constraints, reference, **checked)

    @staticmethod
    def _check_options(reference, constraint_horizon, anti_windup, recovery_weight, preview, enforce, on_infeasible):
        options = dict(
            constraint_horizon=as_int(constraint_horizon, "constraint_horizon", 1),
            anti_windup=as_choice(anti_windup, "anti_windup", ANTI_WINDUP),
            recovery_weight=as_float(recovery_weight, "recovery_weight"),
            preview=preview,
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

    def _configure(self, constraints, reference, constraint_horizon, anti_windup, recovery_weight, preview, enforce,
                   on_infeasible):
        """Set up the constrained step on top of the finished design."""
        self.__dict__.pop("_description", None)
        self.constraints = as_constraints(constraints, self.n_inputs)
        if self.constraints is None:
            raise PilcValueError("constraints must be a pilc.InputConstraints, got None")
        self.constraint_horizon = constraint_horizon
        self.anti_windup, self.recovery_weight = anti_windup, recovery_weight
        self.preview, self.enforce, self.on_infeasible = preview, enforce, on_infeasible
        aug, g = self.augmented, self.gains
        model = aug.model
        self._d = self.internal_model.coefficients
        self._gamma = self._d.size - 1
        self._L0T = np.ascontiguousarray(self.laguerre.L0.T)
        self._K_eta = g.K_eta
        self._triangular = g.triangular
        self._triangular_f = np.asfortranarray(g.triangular)
        self._recovery = None
        if anti_windup == "model":
            if spectral_radius(model.A) >= 1.0:
                raise PilcValueError(
                    f"anti_windup='model' needs a stable design model (spectral radius {spectral_radius(model.A):.4g} "
                    ">= 1): the model's response to the saturation defect must die out; use anti_windup='applied'"
                )
            if recovery_weight > 0:
                weight = recovery_weight * model.C.T @ self.Q @ model.C
                self._recovery, _ = lqr_equivalent_gain(model.A, model.B, weight, self.R)
        self._eps = None
        if preview:
            self._K_r = preview_gain(self)
            self._eps = _filtered_reference(self, as_signal(reference, "reference", self.n_outputs))
        self._build_rows()
        self._qp = ProjectionQP(self._rows_z) if enforce == "qp" else None
        self.qp_stats = QPStats()
        self._reset()

    def _build_rows(self):
        """Constraint rows in ``z`` and their constant bounds (before the shift by past inputs)."""
        c, m_u, H = self.constraints, self.n_inputs, self.constraint_horizon
        F, Phi = window_matrices(self, H)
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

    # The law is not linear along the trial: no TrialPlan ---------------------
    def _plan(self, n_samples):
        raise PilcUsageError(
            "a constrained PredictiveILC is not linear along the trial and has no TrialPlan; run it through the "
            "step protocol (pilc.simulate_trials does so)"
        )

    def trial_plan(self, n_samples=None):
        return self._plan(n_samples)

    def complete_trial(self, record):
        raise PilcUsageError("a constrained PredictiveILC learns through end_trial() of the step protocol")

    @property
    def controller(self):
        """The unconstrained along-the-trial controller of the same design (the law's own is not linear)."""
        return self._controller

    # Step protocol -------------------------------------------------------------
    def _reset(self):
        super()._reset()
        if "qp_stats" in self.__dict__:
            self.qp_stats = QPStats()
            if self._qp is not None:
                self._qp.reset()

    def _start_trial(self):
        m_u, m_y, gamma, n1 = self.n_inputs, self.n_outputs, self._gamma, self.augmented.n1
        self._x = np.zeros(self._K_eta.shape[1])  # state (7): [x^s; e(p); ...; e(p - gamma + 1)]
        self._y_past = np.zeros((gamma, m_y))
        self._u_past = np.zeros((gamma, m_u))  # what the law's 1/D remembers
        self._applied_past = np.zeros((gamma, m_u))  # the plant's inputs u(p-1), ..., u(p-gamma)
        self._previous = np.zeros(m_u)  # u(p-1): the trial starts at rest
        self._x_aw = np.zeros(n1)
        self._etas = []
        self._filtered = []

    def _step(self, p, y, r):
        d, gamma, n1, m_y = self._d, self._gamma, self.augmented.n1, self.n_outputs
        model = self.augmented.model
        modelled = self.anti_windup == "model"
        if modelled:
            y = y + model.C @ self._x_aw  # the output the law's own input would have given
        x = self._x
        if gamma:
            x[n1 + m_y :] = x[n1 : n1 + (gamma - 1) * m_y].copy()
            x[n1 : n1 + m_y] = y - r
        eta = -self._K_eta @ x
        if self._coefficient_feedforward is not None:
            eta += self._coefficient_feedforward[p]
        if self._eps is not None:
            if p + 1 + self.Np > self._eps.shape[0]:
                raise PilcValueError(f"the trial is longer than the {self._eps.shape[0] - self.Np - 1} samples of "
                                     "the preview reference")
            eta -= self._K_r @ self._eps[p + 1 : p + 1 + self.Np].ravel()
        memory = d[1:] @ self._u_past
        demand = self._L0T @ eta - memory
        target = eta
        if modelled and self._recovery is not None:
            target = eta + self._recovery_direction @ (self._recovery @ self._x_aw)
        applied, solved_eta = self._enforce(p, target, memory)
        if modelled:
            self._x_aw = model.A @ self._x_aw + model.B @ (demand - applied)
            remembered, filtered = demand, demand + memory
        else:
            remembered, filtered = applied, applied + memory
            eta = solved_eta
        self._x[:n1] = model.A @ x[:n1] + model.B @ filtered + self.K_ob @ (y + d[1:] @ self._y_past - model.C @ x[:n1])
        if gamma:
            self._y_past[1:] = self._y_past[:-1]
            self._u_past[1:] = self._u_past[:-1]
            self._applied_past[1:] = self._applied_past[:-1]
            self._y_past[0], self._u_past[0], self._applied_past[0] = y, remembered, applied
        self._previous = applied
        self._etas.append(eta)
        self._filtered.append(filtered)
        return applied

    @property
    def _recovery_direction(self):
        """``Omega^-1 L0 (L0^T Omega^-1 L0)^-1``: the least-cost change of ``eta`` that moves ``u^s`` by one unit."""
        cached = self.__dict__.get("_direction")
        if cached is None:
            half = scipy.linalg.solve_triangular(self._triangular, self.laguerre.L0, trans="T", check_finite=False)
            scaled = scipy.linalg.solve_triangular(self._triangular, half, check_finite=False)
            cached = self.__dict__["_direction"] = scaled @ np.linalg.inv(self.laguerre.L0.T @ scaled)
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
        if self.previous_trial == "stored":
            self._coefficient_feedforward = eta @ self.gains.learn.T
        else:
            self._coefficient_feedforward = self._projected_feedforward(np.asarray(self._filtered))
        self._feedforward = self._coefficient_feedforward @ self.laguerre.L0
