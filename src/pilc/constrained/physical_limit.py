"""The physical limit: the best input the actuator can apply, computed offline with full knowledge of the plant.

For a linear plant (lifted ``G``), reference ``r``, disturbances and input
constraints, the smallest ``E = ||r - y||^2`` any input can reach is the
solution of one QP over the whole trial::

    min_u  ||r - d_out - G (u + d_in)||^2   s.t.  lower <= u(t) <= upper,  |u(t) - u(t-1)| <= rate,  u(-1) = 0

No law can do better on that plant: a law sees neither ``G`` nor the
disturbances, so this is a floor for every law's ``E_k`` (plus the
measurement-noise floor ``T m_y sigma^2`` on the measured output). pilc
reports the constrained laws' ``E_k`` as multiples of it
(docs/constraints.md). It is a benchmark: it uses the true plant, which a
law never may.

``G^T G`` is singular (the last input sample of a strictly proper plant, and
the last ``delay`` samples, do not reach the output), so a ridge
``epsilon ||u||^2`` with ``epsilon = ridge * trace(G^T G) / (T m_u)`` selects one
of the optimal inputs; it raises ``E`` by at most ``epsilon ||u*||^2``, which
:class:`PhysicalLimit` reports as ``ridge_bound``.
"""

from dataclasses import dataclass

import numpy as np

from pilc._validation import as_float, as_signal
from pilc.lti.limits import as_constraints
from pilc.errors import InfeasibleError, PilcTypeError, PilcValueError
from pilc.lti.models import DiscreteModel, lifted_matrix
from pilc.lti.plants import LinearPlant, PerturbedPlant, as_plant
from pilc.constrained.qp import solve_dense_qp

__all__ = ["physical_limit", "PhysicalLimit"]


@dataclass(frozen=True)
class PhysicalLimit:
    """The best feasible input and its error.

    Attributes
    ----------
    input : ndarray, shape (T, m_u)
        The optimal input (what the law would send; the plant adds any input disturbance).
    output : ndarray, shape (T, m_y)
        The plant's output under it (noise-free).
    E : float
        ``sum_t ||r(t) - y(t)||^2``, the floor of every law's ``E_k``.
    active_fraction : float
        Fraction of samples with some bound active.
    ridge_bound : float
        Upper bound on how much the ridge raised ``E`` (module docstring).
    """

    input: np.ndarray
    output: np.ndarray
    E: float
    active_fraction: float
    ridge_bound: float

    def ratio(self, E):
        """``E / self.E``: an error as a multiple of the physical limit."""
        return np.asarray(E, dtype=float) / self.E


def _linear_part(plant):
    """``(model, lower, upper)``: the plant's linear dynamics and its own actuator limits."""
    plant = as_plant(plant)
    if isinstance(plant, PerturbedPlant):
        if plant.quantisation > 0:
            raise PilcValueError("the physical limit needs a linear plant; this PerturbedPlant quantises its output")
        linear = PerturbedPlant(plant.model, plant.gain_error, plant.delay).as_linear()
        return linear, plant.lower, plant.upper
    if isinstance(plant, LinearPlant):
        m_u = plant.n_inputs
        return plant.model, np.full(m_u, -np.inf), np.full(m_u, np.inf)
    raise PilcTypeError(f"the physical limit needs a LinearPlant, a PerturbedPlant or an LTI model, got "
                        f"{type(plant).__name__}")


def physical_limit(plant, reference, constraints, input_disturbance=None, output_disturbance=None, ridge=1e-10):
    """The best feasible input for ``plant`` and its ``E`` (module docstring).

    Parameters
    ----------
    plant : LinearPlant, PerturbedPlant or LTI model
        The true plant. A :class:`~pilc.PerturbedPlant`'s gain error and delay
        are part of it, and its ``input_limits`` (on what it receives, the
        input plus the input disturbance) are added to ``constraints``.
    reference : array_like, shape (T,) or (T, m_y)
    constraints : InputConstraints
        Bounds on the input.
    input_disturbance, output_disturbance : array_like, optional
        ``(T, m_u)`` / ``(T, m_y)``, as in :func:`pilc.simulate_trials`
        (the same on every trial).
    ridge : float, default 1e-10
        Relative ridge (module docstring), positive.

    Returns
    -------
    PhysicalLimit

    Raises
    ------
    InfeasibleError
        If no input satisfies the bounds.
    """
    model, plant_lower, plant_upper = _linear_part(plant)
    m_u, m_y = model.n_inputs, model.n_outputs
    constraints = as_constraints(constraints, m_u)
    if constraints is None:
        raise PilcTypeError("constraints must be a pilc.InputConstraints, got None")
    reference = as_signal(reference, "reference", m_y)
    T = reference.shape[0]
    d_in = np.zeros((T, m_u)) if input_disturbance is None else as_signal(input_disturbance, "input_disturbance", m_u, T)
    d_out = np.zeros((T, m_y)) if output_disturbance is None else as_signal(output_disturbance, "output_disturbance",
                                                                            m_y, T)
    ridge = as_float(ridge, "ridge")
    if ridge <= 0:
        raise PilcValueError(f"ridge must be positive, got {ridge}")
    G = lifted_matrix(model if isinstance(model, DiscreteModel) else model, T)
    target = (reference - d_out).reshape(-1) - G @ d_in.reshape(-1)
    H = G.T @ G
    epsilon = ridge * max(np.trace(H) / H.shape[0], np.finfo(float).tiny)
    lower = np.maximum(np.tile(constraints.lower, T), (plant_lower - d_in).reshape(-1))
    upper = np.minimum(np.tile(constraints.upper, T), (plant_upper - d_in).reshape(-1))
    if np.any(lower > upper):
        raise InfeasibleError("the constraints and the plant's own input limits leave no feasible input")
    rows = lower_A = upper_A = None
    if constraints.has_rate:
        size = T * m_u
        rows = np.eye(size)
        rows[np.arange(m_u, size), np.arange(0, size - m_u)] = -1.0
        lower_A, upper_A = np.tile(-constraints.rate, T), np.tile(constraints.rate, T)
    solution = solve_dense_qp(H + epsilon * np.eye(H.shape[0]), -G.T @ target, lower, upper, rows, lower_A, upper_A)
    if not solution.ok:
        raise InfeasibleError(f"the physical-limit QP has no solution: {solution.message}")
    u = np.clip(solution.x, lower, upper)
    if rows is not None:
        u = constraints.clip_signal(u.reshape(T, m_u)).reshape(-1)
    residual = target - G @ u
    best = u.reshape(T, m_u)
    output = (G @ (u + d_in.reshape(-1))).reshape(T, m_y) + d_out
    return PhysicalLimit(best, output, float(residual @ residual), constraints.active_fraction(best),
                         float(epsilon * (u @ u)))
