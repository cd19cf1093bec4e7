"""Predictive ILC (Sec. 3-4): receding-horizon law with an embedded internal model.

On trial ``k+1`` at sample ``p`` the law solves the window problem (15)/(38)
for Laguerre coefficients ``eta_{k+1}`` (20), applies the first filtered input
``u^s = L^T(0) eta_{k+1}`` (21)-(22), and turns it into the plant input with the
internal model ``u = u^s / D(q^-1)`` (docs/notes.md, note 5). The state ``x`` of (7) is
formed from the reduced-order observer estimate of ``x^s`` (25) and the
measured errors.

Error convention: inside this law the augmented state holds the paper's
``e = y - r`` (eq. 5), which obeys the augmented dynamics (6); pilc's results
report ``r - y``. Both give the same ``E_k``.
"""

import sys
import warnings

import numpy as np

from pilc.engine import kernels
from pilc._validation import as_float, as_int, as_weight
from pilc.design.gains import check_scaling, lqr_equivalent_gain, predictive_gains, weight_scale_hint
from pilc.design.internal_model import InternalModel, augment
from pilc.design.laguerre import StackedLaguerre, as_bases
from pilc.design.observer import as_observer, observer_gain
from pilc.design.suggest import suggest_design
from pilc.laws.weights import normalisation
from pilc.errors import PilcTypeError, PilcValueError, PoleRadiusWarning
from pilc.lti.models import as_discrete_model, modal_form, spectral_radius
from pilc.laws.base import LinearILCLaw
from pilc.laws.description import LearningUpdate, LTIController, Product, TrialPlan, TriangularSolve

__all__ = ["PredictiveILC", "PREVIOUS_TRIAL_READINGS", "SUGGEST_NOTE"]

SUGGEST_NOTE = ("pilc: note: PredictiveILC.suggest sets the loop along the trial only; this law will not learn "
                "the error away when the model is wrong (1/(s+1)^2 with +10% gain: E_10/E_1 = 0.99). "
                "For a law that learns on a set of plants use pilc.tune(model, reference, uncertainty) "
                "or `pilc tune FILE.toml`.")
"""What :meth:`PredictiveILC.suggest` prints on standard error, the first time it runs in a process."""

_suggest_noted = []


MAX_HORIZON = 1_000_000
"""Longest prediction horizon ``Np`` accepted (the design's work grows as ``Np N^2``)."""


def _settling_time(pole_radius, dt):
    """The 2% settling time (s) of a pole of this radius: inverse of the rule in :mod:`pilc.design.suggest`."""
    radius = float(pole_radius)
    step = dt if isinstance(dt, float) else 1.0
    return step * np.log(0.02) / np.log(radius) if 0.0 < radius < 1.0 else None

PREVIOUS_TRIAL_READINGS = ("stored", "projected")
"""The two readings of the previous-trial vector ``eta_k`` (docs/notes.md, note 11)."""


class PredictiveILC(LinearILCLaw):
    """Predictive iterative learning control of eqs. (15)-(25), with Sec. 4's pole radius.

    Parameters
    ----------
    model : control.StateSpace or (A, B, C[, dt])
        Discrete, strictly proper design model ``(A_m, B_m, C_m)`` of eq. (2).
    internal_model : InternalModel
        D(z) of eq. (1), embedded by :func:`pilc.design.augment` (eq. 4).
    a : float or sequence of float, optional
        Laguerre scaling factor(s) ``0 <= a < 1``, one per input or common.
    N : int or sequence of int, optional
        Number of Laguerre terms, one per input or common (eq. 9).
    Np : int, optional
        Prediction horizon ``N_p >= 1`` of (15). Any of ``a``, ``N``, ``Np``
        left out is taken from :meth:`suggest`, for ``pole_radius`` when it
        is given; with none of the four given the suggestion's pole radius
        (a closed loop settling in the model's dominant time constant) is used
        too, so ``PredictiveILC(model, internal_model)`` is a complete design.
    Q : float or array_like, optional
        Weight on the error (the output of the augmented model),
        ``m_y x m_y`` symmetric positive semidefinite (a scalar means
        ``Q I``); the state weight of (15) is then ``C^T Q C``. Default
        ``I``: the paper's ``Q = C^T C``. The same meaning as in every pilc
        law.
    R : float or array_like, default 1.0
        Weight on the trial-to-trial change of the filtered input (15);
        symmetric positive definite ``m_u x m_u`` (a scalar means ``R I``).
    state_weight : array_like, optional
        The weight on the augmented state itself, ``n x n`` symmetric positive
        semidefinite, instead of ``C^T Q C`` (give ``Q`` or this, not both).
    weights : {"absolute", "normalised"}
        ``"normalised"``: ``Q`` is relative to the model's gain ``g`` at the
        reference's frequencies (:func:`pilc.lti.models.reference_gain`): the
        design uses ``Q / g^2``, so that ``Q = R`` weighs error and input
        alike whatever the plant's units. Needs ``reference``.
    reference : array_like, optional
        One trial of the reference, only for ``weights="normalised"``.
    pole_radius : float, optional
        ``lambda`` of Sec. 4 in (0, 1). With it, the gain comes from the
        prescribed-degree-of-stability procedure (36)-(38) and its limit puts
        every eigenvalue of ``A - B K_mpc`` inside ``lambda``.
    alpha : float, optional
        Model scaling of (38); must exceed the spectral radius of the
        augmented ``A`` (at least 1 because D(z) has unit-circle roots).
        Default with ``pole_radius``: ``1.1 * max(1, rho(A))`` (Table 1 uses 1.1).
        Given without ``pole_radius``, the procedure runs with ``lambda = 1``.
    observer : ObserverDesign, float, sequence or None
        Reduced-order observer (25) design: an
        :class:`~pilc.design.observer.ObserverDesign`, a pole radius, explicit
        poles, or ``None`` for the Kalman predictor with ``W = I``, ``V = I``
        (:data:`~pilc.design.observer.DEFAULT_OBSERVER`).
    previous_trial : {"stored", "projected"}
        Reading of ``eta_k`` (docs/notes.md, note 11). ``"stored"`` reuses the optimal
        vector computed at the same sample of the previous trial (eq. 20
        literally). ``"projected"`` projects the previous trial's filtered
        input over the window onto the (exponentially weighted) basis, the
        sentence before (16).

    Attributes
    ----------
    augmented : AugmentedModel
    K_mpc : ndarray, shape (m_u, n)
        Eq. (23).
    Omega, Psi, R_L : ndarray
        Eq. (19); see :class:`~pilc.design.gains.PredictiveGains` for shapes.
    learning_gain : ndarray, shape (m_u, N_tot)
        ``L^T(0) Omega^-1 R_L``, the coefficient of ``eta_k`` in (22).
    K_ob : ndarray, shape (n1, m_y)
        Observer gain of (25).
    achieved_pole_radius : float
        Spectral radius of ``A - B K_mpc``.

    Warns
    -----
    PoleRadiusWarning
        When ``achieved_pole_radius`` exceeds ``pole_radius``.

    Examples
    --------
    >>> import control, pilc
    >>> G = control.c2d(control.tf2ss(control.tf([1.2], [18, 9, 1])), 0.25)
    >>> law = pilc.PredictiveILC(G, pilc.InternalModel.ramp(), a=0.35, N=10, Np=100,
    ...                          pole_radius=0.4, alpha=1.1)
    >>> bool(law.achieved_pole_radius < 0.4)
    True
    """

    _described = ("internal_model", "bases", "Np", "Q", "R", "pole_radius", "alpha", "observer", "previous_trial",
                  "achieved_pole_radius")
    _learned = ("_feedforward", "_coefficient_feedforward", "_eta_previous")

    def __init__(
        self,
        model,
        internal_model,
        a=None,
        N=None,
        Np=None,
        Q=None,
        R=1.0,
        pole_radius=None,
        alpha=None,
        observer=None,
        previous_trial="stored",
        state_weight=None,
        weights="absolute",
        reference=None,
    ):
        if not isinstance(internal_model, InternalModel):
            raise PilcTypeError(
                f"internal_model must be a pilc.InternalModel, got {type(internal_model).__name__}"
            )
        if previous_trial not in PREVIOUS_TRIAL_READINGS:
            raise PilcValueError(f"previous_trial must be one of {PREVIOUS_TRIAL_READINGS}, got {previous_trial!r}")
        aug = augment(model, internal_model)
        n, m_u, m_y = aug.n_states, aug.m_u, aug.m_y
        if Q is not None and state_weight is not None:
            raise PilcValueError("give Q (the error weight) or state_weight (the augmented-state weight), not both")
        output_weight = as_weight(1.0 if Q is None else Q, m_y, "Q", definite=False)
        output_weight = output_weight / normalisation(weights, aug.model, reference) ** 2
        if a is None or N is None or Np is None:
            settling = None if pole_radius is None else _settling_time(as_float(pole_radius, "pole_radius"),
                                                                       aug.model.dt)
            suggestion = suggest_design(aug.model, internal_model, settling_time=settling,
                                        dt=None if isinstance(aug.model.dt, float) else 1.0, Q=Q, R=R)
            if a is None and N is None and Np is None and pole_radius is None:
                pole_radius = suggestion.pole_radius
            a = suggestion.a if a is None else a
            N = suggestion.N if N is None else N
            Np = suggestion.Np if Np is None else Np
        bases = as_bases(a, N, m_u)
        Np = as_int(Np, "Np", 1, maximum=MAX_HORIZON)
        for basis in bases:
            if basis.a == 0.0 and basis.N > Np + 1:
                raise PilcValueError(f"with a = 0 (pulse functions) N must not exceed Np + 1 = {Np + 1}, got {basis.N}")
        if state_weight is None:
            state_weight = aug.C.T @ output_weight @ aug.C
        else:
            state_weight = as_weight(state_weight, n, "state_weight", definite=False)
        R = as_weight(R, m_u, "R", definite=True)
        if alpha is None and pole_radius is not None:
            alpha = 1.1 * max(1.0, spectral_radius(aug.A))
        pole_radius, alpha = check_scaling(aug.A, pole_radius, alpha)
        observer_design = as_observer(observer)

        super().__init__(m_u, m_y)
        self.augmented = aug
        self.internal_model = internal_model
        self.bases = tuple(bases)
        self.laguerre = StackedLaguerre(bases)
        self.Np = Np
        self.Q = output_weight
        self.state_weight = state_weight
        self.R = R
        self.pole_radius = pole_radius
        self.alpha = alpha
        self.previous_trial = previous_trial
        self.observer = observer_design

        self.gains = predictive_gains(aug.A, aug.B, state_weight, R, self.laguerre, Np, pole_radius, alpha)
        self.K_ob = observer_gain(observer_design, aug.model.A, aug.model.C)
        self.achieved_pole_radius = spectral_radius(aug.A - aug.B @ self.gains.K_mpc)
        if pole_radius is not None and self.achieved_pole_radius > pole_radius:
            excess = self.achieved_pole_radius - pole_radius
            warnings.warn(
                f"closed-loop pole radius {self.achieved_pole_radius:.4f} exceeds pole_radius={pole_radius} "
                f"by {excess:.4f}: N={[b.N for b in bases]} and Np={Np} do not reach the Riccati gain of "
                "eq. (36); increase N or Np" + weight_scale_hint(aug.A, aug.B, state_weight, R),
                PoleRadiusWarning,
                stacklevel=2,
            )
        self._controller = self._feedback_controller()
        K_eta = self.gains.K_eta.copy()
        K_eta[:, : aug.n1] = K_eta[:, : aug.n1] @ self._modal_basis
        self._K_eta_modal = K_eta
        self._upper = np.ascontiguousarray(np.triu(self.gains.triangular))
        self._reset()

    @staticmethod
    def suggest(model, internal_model, settling_time=None, dt=None, Q=None, R=1.0):
        """Suggested ``a``, ``N``, ``Np``, ``pole_radius``, ``alpha`` (:func:`pilc.design.suggest.suggest_design`).

        Parameters
        ----------
        model : control.StateSpace, (A, B, C[, dt]) or DiscreteModel
            The design model.
        internal_model : InternalModel
        settling_time : float, optional
            Desired 2% settling time along the trial, seconds.
        dt : float, optional
            Sampling interval when the model has none.
        Q, R : optional
            The weights the design will use.

        Returns
        -------
        DesignSuggestion
            ``.parameters`` are keyword arguments of this class; printing it
            says why each was chosen.

        Notes
        -----
        The suggestion sets the along-the-trial loop only; nothing in it
        makes the law learn when the model is wrong, and it usually does not:
        on ``1/(s+1)^2`` (dt 0.05 s) with +10% gain and a sine-plus-ramp
        reference, E_10 / E_1 = 0.99. It says so on standard error, once per process
        (:data:`SUGGEST_NOTE`), pointing to :func:`pilc.tune`, which designs
        a law that learns on a whole set of plants.
        """
        suggestion = suggest_design(model, internal_model, settling_time=settling_time, dt=dt, Q=Q, R=R)
        if not _suggest_noted:  # once per process: a script that designs many laws is told once
            _suggest_noted.append(True)
            print(SUGGEST_NOTE, file=sys.stderr)
        return suggestion

    # Design quantities -------------------------------------------------
    @property
    def K_mpc(self):
        """State-feedback gain of eq. (23), shape ``(m_u, n)``."""
        return self.gains.K_mpc

    @property
    def Omega(self):
        """``Omega`` of eq. (19)."""
        return self.gains.Omega

    @property
    def Psi(self):
        """``Psi`` of eq. (19)."""
        return self.gains.Psi

    @property
    def R_L(self):
        """``R_L`` of eqs. (16)-(18)."""
        return self.gains.R_L

    @property
    def learning_gain(self):
        """``L^T(0) Omega^-1 R_L``, the feedforward gain on ``eta_k`` in eq. (22)."""
        return self.gains.learning_gain

    @property
    def contraction(self):
        """``Omega^-1 R_L``, the trial-to-trial map of the coefficients (docs/notes.md, note 12)."""
        return self.gains.learn

    @property
    def controller(self):
        """The along-the-trial controller as an :class:`~pilc.laws.description.LTIController`.

        Inputs ``v = [y; r; f]`` with ``f`` the feedforward added to the
        filtered input ``u^s`` (the learning term of (22)); see
        ``_feedback_controller`` for its realisation.
        """
        return self._controller

    def _feedback_controller(self):
        r"""Observer (25), state (7), law (22) and ``u = u^s / D(q^-1)`` as one LTI controller.

        With ``K_mpc = [K_x, K_e0, ..., K_e(gamma-1)]`` split over ``x^s`` and
        the stacked errors ``e(p - j)`` of (7) (``e = y - r``), the step is

            u^s(p)    = f(p) - K_x x^s(p) - sum_{j<gamma} K_ej e(p - j)
            u(p)      = u^s(p) - sum_{j>=1} d_j u(p - j)
            x^s(p+1)  = A_m x^s + B_m u^s + K_ob (D(q^-1) y(p) - C_m x^s).

        Realised so that every matrix is sparse (the engine's cost follows
        its nonzeros), with the controller state
        ``z = [xi; s_1..s_gamma; t_1..t_(gamma-1); e_1..e_(gamma-1); q_1..q_gamma]``:

        * ``xi``: ``x^s`` in modal coordinates of ``F = A_m - K_ob C_m - B_m K_x``
          (``x^s = V xi``, :func:`pilc.lti.models.modal_form`; ``V = I`` when that
          is not well conditioned), so ``F`` becomes block-diagonal;
        * ``s``: the filter ``D(q^-1) y = y + s_1`` in transposed direct form,
          ``s_j(p+1) = d_j y(p) + s_(j+1)(p)``;
        * ``t``: ``sum_{j>=1} K_ej e(p - j) = t_1`` in transposed form,
          ``t_j(p+1) = K_ej e(p) + t_(j+1)(p)``;
        * ``e_j = e(p - j)``: the past errors of (7), kept for the record;
        * ``q``: ``-sum_{j>=1} d_j u(p - j) = q_1`` in transposed form, fed by
          the controller's own output through ``B_u``.

        Each chain is stored stage by stage, so its shifts lie on one
        diagonal. Recorded signals: the state (7) with ``xi`` in place of
        ``x^s``, and ``u^s``, from which :meth:`_learn` forms the coefficients
        (20).
        """
        aug = self.augmented
        n1, gamma, m_y, m_u = aug.n1, aug.gamma, aug.m_y, aug.m_u
        d = self.internal_model.coefficients
        K = self.gains.K_mpc
        K_x = K[:, :n1]
        K_e = [K[:, n1 + j * m_y : n1 + (j + 1) * m_y] for j in range(gamma)]
        A_m, B_m, C_m, K_ob = aug.model.A, aug.model.B, aug.model.C, self.K_ob
        F = A_m - K_ob @ C_m - B_m @ K_x
        modal = modal_form(F)
        V, F_xi = (np.eye(n1), F) if modal is None else modal
        V_inv = np.linalg.inv(V)
        self._modal_basis = V

        starts = np.cumsum([n1, gamma * m_y, (gamma - 1) * m_u, (gamma - 1) * m_y, gamma * m_u])
        s0, t0, e0, q0, n_c = (int(v) for v in starts)

        def stage(start, width, j):
            return slice(start + (j - 1) * width, start + j * width)

        y_cols, r_cols, f_cols = slice(0, m_y), slice(m_y, 2 * m_y), slice(2 * m_y, 2 * m_y + m_u)
        n_v = 2 * m_y + m_u
        xi = slice(0, n1)
        eye_y, eye_u = np.eye(m_y), np.eye(m_u)
        A = np.zeros((n_c, n_c))
        B = np.zeros((n_c, n_v))
        B_u = np.zeros((n_c, m_u))
        # u^s = f - K_x V xi - K_e0 (y - r) - t_1;  u = u^s + q_1
        C_us = np.zeros((m_u, n_c))
        D_us = np.zeros((m_u, n_v))
        C_us[:, xi] = -K_x @ V
        if gamma > 1:
            C_us[:, stage(t0, m_u, 1)] = -eye_u
        D_us[:, y_cols] = -K_e[0]
        D_us[:, r_cols] = K_e[0]
        D_us[:, f_cols] = eye_u
        C = C_us.copy()
        C[:, stage(q0, m_u, 1)] = eye_u
        # xi' = F_xi xi + V^-1 (-B_m t_1 + K_ob s_1 + (K_ob - B_m K_e0) y + B_m K_e0 r + B_m f)
        A[xi, xi] = F_xi
        A[xi, stage(s0, m_y, 1)] = V_inv @ K_ob
        if gamma > 1:
            A[xi, stage(t0, m_u, 1)] = -V_inv @ B_m
        B[xi, y_cols] = V_inv @ (K_ob - B_m @ K_e[0])
        B[xi, r_cols] = V_inv @ B_m @ K_e[0]
        B[xi, f_cols] = V_inv @ B_m
        for j in range(1, gamma + 1):
            B[stage(s0, m_y, j), y_cols] = d[j] * eye_y
            B_u[stage(q0, m_u, j)] = -d[j] * eye_u
            if j < gamma:
                A[stage(s0, m_y, j), stage(s0, m_y, j + 1)] = eye_y
                A[stage(q0, m_u, j), stage(q0, m_u, j + 1)] = eye_u
        for j in range(1, gamma):
            B[stage(t0, m_u, j), y_cols] = K_e[j]
            B[stage(t0, m_u, j), r_cols] = -K_e[j]
            if j < gamma - 1:
                A[stage(t0, m_u, j), stage(t0, m_u, j + 1)] = eye_u
            if j == 1:
                B[stage(e0, m_y, 1), y_cols] = eye_y
                B[stage(e0, m_y, 1), r_cols] = -eye_y
            else:
                A[stage(e0, m_y, j), stage(e0, m_y, j - 1)] = eye_y
        # Recorded: the state (7) in modal coordinates, [xi; e(p); e_1; ...; e_(gamma-1)], and u^s.
        n_x = n1 + gamma * m_y
        C_s = np.zeros((n_x + m_u, n_c))
        D_s = np.zeros((n_x + m_u, n_v))
        C_s[:n1, xi] = np.eye(n1)
        D_s[n1 : n1 + m_y, y_cols] = eye_y
        D_s[n1 : n1 + m_y, r_cols] = -eye_y
        C_s[n1 + m_y : n_x, e0:q0] = np.eye((gamma - 1) * m_y)
        C_s[n_x:] = C_us
        D_s[n_x:] = D_us
        return LTIController(A, B, B_u, C, D_us, C_s, D_s, m_y)

    def closed_loop(self, model=None, injection="reference"):
        """The first-trial closed loop of this controller around ``model`` as a :class:`~pilc.DiscreteModel`.

        Parameters
        ----------
        model : control.StateSpace, (A, B, C[, dt]) or None
            Strictly proper model (default: the design model; for analysis, a
            model of another plant, such as the simulated plant).
        injection : {"reference", "input"}
            The closed loop's input: a signal added to the reference the
            controller sees, or to the model's input behind the controller.
            Its output is the model's output ``y``.
        """
        model = self.augmented.model if model is None else as_discrete_model(model, name="model")
        if model.n_inputs != self.n_inputs or model.n_outputs != self.n_outputs:
            raise PilcValueError(
                f"model has {model.n_inputs} input(s) / {model.n_outputs} output(s), the law "
                f"{self.n_inputs} / {self.n_outputs}"
            )
        return self._controller.closed_loop(model, injection)

    def closed_loop_poles(self):
        """Eigenvalues of ``A - B K_mpc`` (the along-the-trial dynamics, eq. 29)."""
        return np.linalg.eigvals(self.augmented.A - self.augmented.B @ self.gains.K_mpc)

    def observer_poles(self):
        """Eigenvalues of ``A_m - K_ob C_m`` (eq. 25)."""
        model = self.augmented.model
        return np.linalg.eigvals(model.A - self.K_ob @ model.C)

    def riccati_gain(self):
        """The gain ``K_mpc`` tends to as N, Np grow: (26)-(27), or (36) with ``pole_radius``."""
        if self.gains.riccati_K is not None and self.pole_radius is not None:
            return self.gains.riccati_K
        K, _ = lqr_equivalent_gain(self.augmented.A, self.augmented.B, self.state_weight, self.R, self.pole_radius)
        return K

    # Trial plan and learning -----------------------------------------------
    def _reset(self):
        self._feedforward = None
        self._coefficient_feedforward = None
        self._eta_previous = None

    def _plan(self, n_samples):
        return TrialPlan(self._controller, self._feedforward)

    def _learn(self, record):
        """Eq. (20) at every sample of the finished trial, then the next trial's feedforward of (22).

        ``eta_k(p) = -K_eta x(p) + (this trial's coefficient feedforward)``
        with the state (7) recorded by the controller (``x^s = V xi``).
        """
        eta = self.state_coefficients(record.signals)
        if self._coefficient_feedforward is not None:
            eta += self._coefficient_feedforward
        self._eta_previous = eta
        self._coefficient_feedforward, self._feedforward = self.next_feedforward(
            eta, record.signals[..., self._K_eta_modal.shape[1]:])

    def _learning_update(self, n_samples):
        """:meth:`_learn` as data: (20) as a product on the recorded state, (22) in either reading.

        ``eta = -K_eta x + c``, then ``c = Omega^-1 R_L eta`` (stored) or the
        window sum over ``u^s`` solved with the design's triangular factor
        (projected), then ``f = L^T(0) c``.
        """
        n_eta, m_u = self.laguerre.n_coefficients, self.n_inputs
        state = (("_feedforward", m_u, self._feedforward),
                 ("_coefficient_feedforward", n_eta, self._coefficient_feedforward),
                 ("_eta_previous", n_eta, self._eta_previous))
        scratch, operations = self._update_operations(n_samples)
        return LearningUpdate(self._controller, None, "_feedforward", state, scratch, operations)

    def _update_operations(self, n_samples):
        n_x = self._K_eta_modal.shape[1]
        n_eta = self.laguerre.n_coefficients
        operations = [Product("_eta_previous", "signals", -self._K_eta_modal),
                      Product("_eta_previous", "_coefficient_feedforward", np.eye(n_eta), accumulate=True)]
        scratch = ()
        if self.previous_trial == "stored":
            operations.append(Product("_coefficient_feedforward", "_eta_previous", self.gains.learn))
        else:
            window = self.gains.projection_weights
            scratch = (("weighted", n_eta),)
            operations += [Product("weighted", "signals", window[m], shift=m, accumulate=m > 0, start=n_x)
                           for m in range(min(window.shape[0], n_samples))]
            operations.append(TriangularSolve("_coefficient_feedforward", "weighted", self._upper))
        operations.append(Product("_feedforward", "_coefficient_feedforward", self.laguerre.L0.T))
        return scratch, tuple(operations)

    def state_coefficients(self, signals):
        """``-K_eta x`` of (20) from the controller's recorded signals (state (7) with ``xi``, then ``u^s``).

        Parameters
        ----------
        signals : ndarray, shape (..., n_s)
            Recorded signals of :attr:`controller` at one or more samples.
        """
        return -(signals[..., : self._K_eta_modal.shape[1]] @ self._K_eta_modal.T)

    def next_feedforward(self, eta, filtered_inputs):
        """The next trial's learning term of (22) from this trial's coefficients ``eta_k(p)`` (20).

        Parameters
        ----------
        eta : ndarray, shape (..., T, N_tot)
            The optimal coefficients at every sample of the finished trial.
        filtered_inputs : ndarray, shape (..., T, m_u)
            The filtered inputs ``u^s`` of that trial (for ``previous_trial="projected"``).

        Returns
        -------
        coefficient_feedforward : ndarray, shape (..., T, N_tot)
            ``Omega^-1 R_L eta_k(p)`` (or its projected reading).
        feedforward : ndarray, shape (..., T, m_u)
            ``L^T(0)`` times it: the feedforward input of :attr:`controller`.
        """
        if self.previous_trial == "stored":
            coefficient_feedforward = eta @ self.gains.learn.T
        else:
            coefficient_feedforward = self._projected_feedforward(filtered_inputs)
        return coefficient_feedforward, coefficient_feedforward @ self.laguerre.L0

    def _projected_feedforward(self, filtered_inputs):
        """``Omega^-1 sum_m L_blk(m) R alpha^-m u^s_k(p+m)`` for every ``p`` (reading (b)).

        Window samples past the end of the previous trial count as zero.
        Solved with the QR factors of the design (see
        :func:`~pilc.design.gains.predictive_gains`), not with ``Omega``, by
        :func:`pilc.engine.kernels.upper_solve`, the solve the compiled campaign runs too.
        """
        n_samples = filtered_inputs.shape[-2]
        window = self.gains.projection_weights
        weighted = np.zeros(filtered_inputs.shape[:-1] + (self.laguerre.n_coefficients,))
        for m in range(min(window.shape[0], n_samples)):
            weighted[..., : n_samples - m, :] += filtered_inputs[..., m:, :] @ window[m].T
        flat = np.ascontiguousarray(weighted.reshape(-1, weighted.shape[-1]))
        return kernels.upper_solve(self._upper, flat).reshape(weighted.shape)

    @property
    def previous_coefficients(self):
        """``eta_k(p)`` of the last completed trial, shape ``(T, N_tot)``, or ``None``."""
        return None if self._eta_previous is None else self._eta_previous.copy()
