"""Convergence analysis of ILC laws.

* Lifted (trial-domain) laws: :func:`lifted_matrix` builds the plant's lifted
  map ``G`` (``y = G u`` from zero initial state, time-major stacking);
  :func:`trial_operator` gives the trial-to-trial input operator
  ``T = M_u - M_e G`` of any :class:`~pilc.laws.feedforward.TrialInputILC`
  on any plant, whose spectral radius decides convergence and whose 2-norm
  below 1 proves monotone convergence (:func:`convergence_report`).
* Frequency-domain laws: :func:`frequency_condition` evaluates
  ``|Q(e^{jw}) (1 - L(e^{jw}) G(e^{jw}))|`` on a grid (Bristow et al. 2006,
  eq. (14)), below 1 for all w being the classic sufficient condition for
  monotone convergence of the trial-to-trial input for long trials.
* Predictive ILC: closed-loop poles and the coefficient contraction
  ``Omega^-1 R_L`` are on the law (:meth:`pilc.PredictiveILC.closed_loop_poles`,
  :attr:`pilc.PredictiveILC.contraction`).
"""

from dataclasses import dataclass

import numpy as np

from pilc._validation import as_int, as_square_matrix
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.models import as_discrete_model, lifted_matrix, markov_parameters, relative_degree, spectral_radius

__all__ = [
    "markov_parameters",
    "lifted_matrix",
    "relative_degree",
    "trial_operator",
    "ConvergenceReport",
    "convergence_report",
    "frequency_condition",
    "plot_frequency_condition",
]


def __dir__():
    """What ``dir(pilc.analysis)`` and tab completion show: the public names, not the imports (``np``, ...)."""
    return sorted(__all__)


def trial_operator(law, plant, n_samples):
    """Trial-to-trial operator ``T = M_u - M_e G`` of a law's learning on a plant model.

    With no disturbance, ``u_{k+1} = T u_k + M_e r``; the law converges on
    ``plant`` iff the spectral radius of ``T`` is below 1. For a law that
    learns a signal through a feedback loop the operator is that of its
    learning on the closed loop around ``plant``:

    * :class:`~pilc.SerialPredictiveILC`: its norm-optimal step on
      ``G_cl = law.feedback.closed_loop(plant, injection)``, acting on ``w``;
    * :class:`~pilc.PredictiveWarmStartILC`: its norm-optimal step on
      ``plant`` itself, from trial 2 on (the feedback only runs trial 1).

    For laws with ``M_u = I`` the inputs of the last ``d`` samples (``d`` the
    plant's relative degree) reach no output within the trial: they only
    accumulate and contribute eigenvalues exactly 1 that say nothing about the
    error. Those rows and columns are dropped, so the operator returned acts
    on the ``T - d`` inputs that matter.

    Parameters
    ----------
    law : TrialInputILC, SerialPredictiveILC or PredictiveWarmStartILC
        A law with ``lifted_update`` (norm-optimal, phase-lead, D-type,
        Q-filter), or one of the two laws beyond the paper.
    plant : control.StateSpace, (A, B, C[, dt]) or DiscreteModel
        A model of the plant the law runs on (may differ from its design
        model; e.g. ``PerturbedPlant.as_linear()``).
    n_samples : int
        Trial length ``T``.
    """
    from pilc.laws.serial import SerialPredictiveILC
    from pilc.laws.warm_start import PredictiveWarmStartILC

    n_samples = as_int(n_samples, "n_samples", 1)
    if isinstance(law, SerialPredictiveILC):
        return trial_operator(law.learning, law.feedback.closed_loop(plant, injection=law.injection), n_samples)
    if isinstance(law, PredictiveWarmStartILC):
        return trial_operator(law.learning, plant, n_samples)
    if not hasattr(law, "lifted_update"):
        raise PilcTypeError(
            f"law must have a lifted form (norm-optimal, phase-lead, D-type, Q-filter, or a serial or warm-start "
            f"predictive law), got {type(law).__name__}"
        )
    model = as_discrete_model(plant, name="plant")
    if (model.n_inputs, model.n_outputs) != (law.n_inputs, law.n_outputs):
        raise PilcValueError(f"plant has {model.n_inputs} input(s) / {model.n_outputs} output(s) but the law "
                             f"{law.n_inputs} / {law.n_outputs}")
    M_u, M_e = law.lifted_update(n_samples)
    operator = M_u - M_e @ lifted_matrix(plant, n_samples)
    if np.array_equal(M_u, np.eye(M_u.shape[0])):
        keep = (n_samples - relative_degree(plant, n_samples)) * law.n_inputs
        operator = operator[:keep, :keep]
    return operator


@dataclass(frozen=True)
class ConvergenceReport:
    """Spectral radius and 2-norm of a trial-to-trial operator.

    Attributes
    ----------
    spectral_radius : float
        Below 1: the iteration converges.
    norm : float
        Induced 2-norm; below 1: monotone convergence in the 2-norm.
    """

    spectral_radius: float
    norm: float

    @property
    def converges(self):
        """Whether the spectral radius is below 1."""
        return self.spectral_radius < 1.0

    @property
    def monotone(self):
        """Whether the 2-norm is below 1."""
        return self.norm < 1.0


def convergence_report(operator):
    """Spectral radius and 2-norm of ``operator`` (see :func:`trial_operator`)."""
    operator = as_square_matrix(operator, "operator")
    if operator.size == 0:
        raise PilcValueError("operator must not be empty")
    return ConvergenceReport(spectral_radius(operator), float(np.linalg.norm(operator, 2)))


def frequency_condition(plant, learning, q_filter=None, n_points=512):
    """``|Q(e^{jw}) (1 - L(e^{jw}) G(e^{jw}))|`` on ``w`` in ``[0, pi]`` (SISO).

    Parameters
    ----------
    plant : control.StateSpace or (A, B, C[, dt])
        SISO discrete plant ``G``.
    learning : callable
        ``L(z)`` evaluated on an array of ``z`` (e.g. a law's ``learning_response``).
    q_filter : callable, optional
        ``Q(z)`` evaluated on an array of ``z`` (1 if omitted).
    n_points : int
        Grid size.

    Returns
    -------
    omega : ndarray
        Frequencies in rad/sample.
    magnitude : ndarray
        The condition's left-hand side; below 1 everywhere is sufficient for
        (asymptotically monotone) convergence.
    """
    model = as_discrete_model(plant, name="plant")
    if model.n_inputs != 1 or model.n_outputs != 1:
        raise PilcTypeError("frequency_condition is for SISO plants; analyse each channel pair separately")
    if learning is None:
        raise PilcTypeError("learning must be a function of z (e.g. a law's learning_response), got None")
    for name, function in (("learning", learning), ("q_filter", q_filter)):
        if function is not None and not callable(function):
            raise PilcTypeError(f"{name} must be a function of z (e.g. a law's learning_response), got {function!r}")
    omega = np.linspace(0.0, np.pi, as_int(n_points, "n_points", 2, maximum=10_000_000))
    z = np.exp(1j * omega)
    eye = np.eye(model.n_states)
    G = np.array([(model.C @ np.linalg.solve(zi * eye - model.A, model.B))[0, 0] for zi in z])
    value = 1.0 - _response(learning, z, "learning") * G
    if q_filter is not None:
        value = _response(q_filter, z, "q_filter") * value
    return omega, np.abs(value)


def _response(function, z, name):
    """``function(z)`` as a finite complex array of ``z``'s shape (or a scalar), else a named error."""
    raw = np.asarray(function(z))
    if raw.dtype.kind not in "iufc" or raw.shape not in ((), z.shape):
        raise PilcValueError(f"{name}(z) must return numbers, one per z ({z.size}), got {raw.dtype} shaped {raw.shape}")
    if not np.all(np.isfinite(raw)):
        raise PilcValueError(f"{name}(z) returned non-finite values")
    return raw


def plot_frequency_condition(omega, magnitude, ax=None, label=None):
    """Plot the output of :func:`frequency_condition` with the bound 1."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    ax.plot(omega, magnitude, label=label)
    ax.axhline(1.0, color="k", linestyle="--", linewidth=1)
    ax.set_xlabel("frequency (rad/sample)")
    ax.set_ylabel(r"$|Q(1 - LG)|$")
    ax.grid(alpha=0.3)
    if label:
        ax.legend()
    return ax
