"""A feedback controller closed around a model, with every channel the robustness analysis needs.

For an :class:`~pilc.laws.LTIController` ``K`` (inputs ``v = [y; r; f]``) around a
strictly proper model ``G`` the loop's state is ``[x_G; z_K]`` and it has
three inputs and two outputs:

* ``r`` - a signal added to the reference the controller sees (the learned
  signal ``w`` of a serial ILC enters here too);
* ``d`` - an input disturbance added to ``u`` in front of ``G``;
* ``n`` - measurement noise added to the output the controller sees;
* ``y`` - the (true) output of ``G``; ``u`` - the controller's output.

The map ``n -> y`` is ``-T_o`` (the output complementary sensitivity), the
map seen by an output multiplicative error in the small-gain test.
"""

from dataclasses import dataclass

import numpy as np

from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.description import LTIController
from pilc.lti.models import DiscreteModel, as_discrete_model, lifted_matrix, spectral_radius

__all__ = ["ClosedLoop", "closed_loop", "frequency_response_matrix", "CHANNELS"]

CHANNELS = ("r", "d", "n")
"""Inputs of a :class:`ClosedLoop`: reference (or learned signal), input disturbance, measurement noise."""


@dataclass(frozen=True)
class ClosedLoop:
    """A controller closed around a model (module docstring).

    Attributes
    ----------
    A : ndarray
        Closed-loop state matrix.
    B : dict
        ``channel -> input matrix`` for ``"r"``, ``"d"``, ``"n"``.
    C_y : ndarray
        Output ``y`` of the model.
    dt : float or True
    """

    A: np.ndarray
    B: dict
    C_y: np.ndarray
    dt: object = True

    @property
    def radius(self):
        """Spectral radius of ``A``: the loop is stable along the trial iff it is below 1."""
        return spectral_radius(self.A)

    def model(self, channel="r"):
        """The map from ``channel`` to ``y`` as a :class:`~pilc.DiscreteModel`."""
        if channel not in CHANNELS:
            raise PilcValueError(f"channel must be one of {CHANNELS}, got {channel!r}")
        return DiscreteModel(self.A, self.B[channel], self.C_y, self.dt)

    def lifted(self, channel, n_samples):
        """Lifted map from ``channel`` to ``y`` over a trial of ``n_samples`` (time-major)."""
        return lifted_matrix(self.model(channel), n_samples)

    def frequency_response(self, channel, omega):
        """``y / channel`` on ``e^{j omega}``, shape ``(len(omega), m_y, m)``."""
        return frequency_response_matrix(self.A, self.B[channel], self.C_y, omega)


def closed_loop(controller, model):
    """Close ``controller`` around ``model``: a :class:`ClosedLoop`.

    Parameters
    ----------
    controller : LTIController
        With ``v = [y; r; f]``; the feedforward ``f`` is left out (zero).
    model : DiscreteModel or model
        Strictly proper, ``m_u`` inputs and ``m_y`` outputs.
    """
    if not isinstance(controller, LTIController):
        raise PilcTypeError(f"controller must be a pilc.laws.LTIController, got {type(controller).__name__}")
    model = as_discrete_model(model, name="model")
    m_y = controller.n_outputs
    if (model.n_inputs, model.n_outputs) != (controller.n_inputs, m_y):
        raise PilcValueError(
            f"model has {model.n_inputs} input(s) / {model.n_outputs} output(s), the controller "
            f"{controller.n_inputs} / {m_y}"
        )
    A_p, B_p, C_p = model.A, model.B, model.C
    # The controller's own output feedback B_u u_c folded in: z' = (A + B_u C) z + (B + B_u D) v.
    A_c = controller.A + controller.B_u @ controller.C
    B_c = controller.B + controller.B_u @ controller.D
    D_y, D_r = controller.D[:, :m_y], controller.D[:, m_y : 2 * m_y]
    B_y, B_r = B_c[:, :m_y], B_c[:, m_y : 2 * m_y]
    n_c = A_c.shape[0]
    A = np.block([[A_p + B_p @ D_y @ C_p, B_p @ controller.C], [B_y @ C_p, A_c]])
    B = {
        "r": np.vstack([B_p @ D_r, B_r]),
        "d": np.vstack([B_p, np.zeros((n_c, B_p.shape[1]))]),
        "n": np.vstack([B_p @ D_y, B_y]),
    }
    C_y = np.hstack([C_p, np.zeros((C_p.shape[0], n_c))])
    return ClosedLoop(A, B, C_y, model.dt)


def frequency_response_matrix(A, B, C, omega):
    """``C (e^{j w} I - A)^-1 B`` for every ``w`` in ``omega``, shape ``(len(omega), m_y, m)``."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    n = A.shape[0]
    shifted = np.exp(1j * omega)[:, None, None] * np.eye(n)[None] - A[None]
    solved = np.linalg.solve(shifted, np.broadcast_to(B.astype(complex), (omega.size,) + B.shape))
    return C[None] @ solved
