"""Internal model D(z) of the reference (eq. 1) and the augmented model (eqs. 2-4, 6-7).

By the internal model principle the controller must contain the poles of the
reference signal. pilc embeds them as in Sec. 2 of the paper: the plant state
and input are filtered by ``D(q^-1)``, the filtered model is augmented with
``gamma`` past outputs, and the controller's filtered input ``u^s`` is turned
back into the plant input by ``1 / D(q^-1)``.
"""

import numbers
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from .._validation import as_float, as_int, as_signal
from ..errors import PilcTypeError, PilcValueError
from ..models import DiscreteModel, as_discrete_model

__all__ = ["InternalModel", "AugmentedModel", "augment", "harmonic_energy_fraction", "harmonics_for_energy"]


class InternalModel:
    r"""The annihilator polynomial D(z) of eq. (1).

    .. math::
        D(z) = (1 - z^{-1})^{n_0} \prod_i (1 - 2\cos(\omega_i) z^{-1} + z^{-2})^{n_i}
             = 1 + d_1 z^{-1} + \dots + d_\gamma z^{-\gamma}

    Parameters
    ----------
    integrators : int, default 1
        Multiplicity ``n_0`` of the factor ``1 - z^-1`` (1: constants,
        2: ramps, ...; NOTES item 3).
    frequencies : sequence of float or (float, int)
        Frequencies ``omega_i`` in rad/sample, strictly between 0 and pi,
        each optionally paired with a multiplicity ``n_i`` (default 1).
        0 is embedded through ``integrators``; pi is not allowed.

    Examples
    --------
    >>> InternalModel(integrators=2).coefficients
    array([ 1., -2.,  1.])
    """

    def __init__(self, integrators=1, frequencies=()):
        self.integrators = as_int(integrators, "integrators", 0)
        self.frequencies = tuple(_parse_frequencies(frequencies))
        if self.integrators == 0 and not self.frequencies:
            raise PilcValueError("an InternalModel needs integrators >= 1 or at least one frequency")
        coefficients = np.ones(1)
        for _ in range(self.integrators):
            coefficients = np.convolve(coefficients, [1.0, -1.0])
        for omega, multiplicity in self.frequencies:
            for _ in range(multiplicity):
                coefficients = np.convolve(coefficients, [1.0, -2.0 * np.cos(omega), 1.0])
        self._coefficients = coefficients

    @classmethod
    def constant(cls):
        """D = 1 - z^-1: tracks constants and rejects constant disturbances."""
        return cls(integrators=1)

    @classmethod
    def ramp(cls):
        """D = (1 - z^-1)^2: tracks ramps and constants (Sec. 5)."""
        return cls(integrators=2)

    @classmethod
    def sinusoid(cls, period, integrators=1):
        """A sinusoid of ``period`` samples (plus ``integrators`` factors 1 - z^-1).

        Parameters
        ----------
        period : float
            Period in samples, greater than 2.
        integrators : int, default 1
            Integrator multiplicity, so that an offset is also tracked.
        """
        return cls(integrators=integrators, frequencies=[_period_to_frequency(period)])

    @classmethod
    def periodic(cls, period, harmonics, integrators=1):
        """Fundamental of a repeating signal and its first harmonics (eq. 1).

        Embeds ``omega = 2 pi / period`` and ``i omega`` for ``i = 1..harmonics``
        (the paper's ``l``), plus ``integrators`` factors 1 - z^-1. Harmonics
        at or above the Nyquist frequency are rejected.
        """
        harmonics = as_int(harmonics, "harmonics", 1)
        omega = _period_to_frequency(period)
        return cls(integrators=integrators, frequencies=[i * omega for i in range(1, harmonics + 1)])

    @classmethod
    def from_reference(cls, reference, energy_fraction=0.99, max_harmonics=None, integrators=1):
        """Fundamental of the trial length and the fewest harmonics holding ``energy_fraction``.

        For a reference that repeats with the trial length ``T`` (Remark 1 and
        eq. 1 with ``omega = 2 pi / T``); see :func:`harmonics_for_energy`.
        """
        array = as_signal(reference, "reference")
        harmonics = harmonics_for_energy(array, energy_fraction, max_harmonics)
        return cls.periodic(array.shape[0], harmonics, integrators=integrators)

    @property
    def coefficients(self):
        """``[1, d_1, ..., d_gamma]`` of eq. (1) (a copy)."""
        return self._coefficients.copy()

    @property
    def degree(self):
        """The degree ``gamma`` of D(z)."""
        return self._coefficients.size - 1

    def filter(self, signal):
        """Apply ``D(q^-1)`` to ``signal`` with zero initial conditions.

        ``signal`` is shaped ``(time,)`` or ``(time, channel)``; the result has
        the same shape. This gives ``u^s = D(q^-1) u`` and ``x^s = D(q^-1) x_m``
        of Sec. 2.
        """
        array, squeeze = _signal(signal)
        out = lfilter(self._coefficients, [1.0], array, axis=0)
        return out[:, 0] if squeeze else out

    def inverse_filter(self, signal):
        """Apply ``1 / D(q^-1)`` with zero initial conditions (``u`` from ``u^s``).

        ``u(p) = u^s(p) - d_1 u(p-1) - ... - d_gamma u(p-gamma)`` (NOTES item 5).
        """
        array, squeeze = _signal(signal)
        out = lfilter([1.0], self._coefficients, array, axis=0)
        return out[:, 0] if squeeze else out

    def __repr__(self):
        freqs = ", ".join(
            f"{omega:.6g}" if mult == 1 else f"({omega:.6g}, {mult})" for omega, mult in self.frequencies
        )
        return f"InternalModel(integrators={self.integrators}, frequencies=[{freqs}])"


def harmonic_energy_fraction(reference, harmonics):
    """Fraction of the reference's energy at DC and harmonics ``1..harmonics`` of ``2 pi / T``.

    Computed from the DFT over one trial (all channels together):
    ``sum_{|i| <= l} |X_i|^2 / sum_i |X_i|^2``.
    """
    array = as_signal(reference, "reference")
    harmonics = as_int(harmonics, "harmonics", 0)
    power = np.sum(np.abs(np.fft.rfft(array, axis=0)) ** 2, axis=1)
    weights = np.full(power.shape, 2.0)
    weights[0] = 1.0
    if array.shape[0] % 2 == 0:
        weights[-1] = 1.0
    energy = weights * power
    total = energy.sum()
    if total == 0:
        raise PilcValueError("reference is identically zero; it has no harmonics to embed")
    return float(energy[: harmonics + 1].sum() / total)


def harmonics_for_energy(reference, energy_fraction=0.99, max_harmonics=None):
    """Smallest ``l`` whose DC + harmonics ``1..l`` hold ``energy_fraction`` of the energy.

    Parameters
    ----------
    reference : array_like, shape (time,) or (time, channel)
        One trial of a reference that repeats with the trial length.
    energy_fraction : float
        Target fraction in (0, 1).
    max_harmonics : int, optional
        Upper limit on ``l`` (default: the highest harmonic below Nyquist).

    Returns
    -------
    int
        ``l >= 1``.
    """
    array = as_signal(reference, "reference")
    fraction = as_float(energy_fraction, "energy_fraction")
    if not 0.0 < fraction < 1.0:
        raise PilcValueError(f"energy_fraction must lie in (0, 1), got {fraction}")
    highest = (array.shape[0] - 1) // 2
    limit = highest if max_harmonics is None else min(as_int(max_harmonics, "max_harmonics", 1), highest)
    for harmonics in range(1, limit + 1):
        if harmonic_energy_fraction(array, harmonics) >= fraction:
            return harmonics
    return limit


def _signal(signal):
    array = as_signal(signal, "signal")
    return array, np.ndim(signal) == 1


def _period_to_frequency(period):
    period = as_float(period, "period")
    if period <= 2.0:
        raise PilcValueError(f"period must exceed 2 samples (below Nyquist), got {period}")
    return 2.0 * np.pi / period


def _parse_frequencies(frequencies):
    if frequencies is None or isinstance(frequencies, (str, numbers.Number)) or (
        isinstance(frequencies, np.ndarray) and frequencies.ndim == 0
    ):
        raise PilcTypeError("frequencies must be a sequence of floats or (float, multiplicity) pairs")
    for item in frequencies:
        if isinstance(item, (tuple, list)):
            if len(item) != 2:
                raise PilcTypeError(f"a frequency with multiplicity must be (omega, n), got {item!r}")
            omega, multiplicity = item
            multiplicity = as_int(multiplicity, "frequency multiplicity", 1)
        else:
            omega, multiplicity = item, 1
        omega = as_float(omega, "frequency")
        if not 0.0 < omega < np.pi:
            raise PilcValueError(
                f"each frequency must lie strictly between 0 and pi rad/sample, got {omega}; "
                "embed 0 with integrators=, and pi is the Nyquist frequency"
            )
        yield omega, multiplicity


@dataclass(frozen=True)
class AugmentedModel:
    """The augmented design model (4)/(6): ``x(p+1) = A x(p) + B u^s(p)``, ``y = C x``.

    The state is ``[x^s(p); y(p); y(p-1); ...; y(p-gamma+1)]`` (NOTES item 4: gamma
    copies). In the ILC setting the output copies hold the error instead
    (eq. 7), which obeys the same dynamics because ``D(q^-1) r = 0``.

    Attributes
    ----------
    A, B, C : ndarray
        Augmented matrices, shapes ``(n, n)``, ``(n, m_u)``, ``(m_y, n)`` with
        ``n = n1 + gamma * m_y``.
    model : DiscreteModel
        The design model ``(A_m, B_m, C_m)`` of eq. (2).
    internal_model : InternalModel
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    model: DiscreteModel
    internal_model: InternalModel

    @property
    def n1(self):
        """Order of the design model."""
        return self.model.n_states

    @property
    def gamma(self):
        """Degree of D(z)."""
        return self.internal_model.degree

    @property
    def m_u(self):
        """Number of inputs."""
        return self.model.n_inputs

    @property
    def m_y(self):
        """Number of outputs."""
        return self.model.n_outputs

    @property
    def n_states(self):
        """Augmented order ``n1 + gamma * m_y``."""
        return self.A.shape[0]


def augment(model, internal_model, dt=None):
    """Build the augmented model (4) from a plant model and D(z).

    Parameters
    ----------
    model : control.StateSpace or (A, B, C[, dt])
        Discrete strictly proper model ``(A_m, B_m, C_m)`` of eq. (2).
    internal_model : InternalModel
        The D(z) of eq. (1).
    dt : float, optional
        Sampling interval when ``model`` is an ``(A, B, C)`` tuple.

    Returns
    -------
    AugmentedModel
        With ``A = [[A_m, 0], [C_hat, A_d]]``, ``B = [B_m; C_m B_m; 0]``,
        ``C = [0, I, 0, ..., 0]`` as printed under eq. (4).

    Examples
    --------
    The Sec. 5 matrices (NOTES item 6):

    >>> Am = [[1.8417, -0.8465], [1, 0]]; Bm = [[1], [0]]; Cm = [[0.003, 0.0027]]
    >>> aug = augment((Am, Bm, Cm), InternalModel.ramp())
    >>> aug.A.round(4)[2]
    array([ 0.0082, -0.0025,  2.    , -1.    ])
    """
    if not isinstance(internal_model, InternalModel):
        raise PilcTypeError(f"internal_model must be a pilc.InternalModel, got {type(internal_model).__name__}")
    plant = as_discrete_model(model, dt=dt)
    Am, Bm, Cm = plant.A, plant.B, plant.C
    n1, m_u, m_y = plant.n_states, plant.n_inputs, plant.n_outputs
    d = internal_model.coefficients
    gamma = internal_model.degree
    n = n1 + gamma * m_y
    A = np.zeros((n, n))
    A[:n1, :n1] = Am
    A[n1 : n1 + m_y, :n1] = Cm @ Am
    eye = np.eye(m_y)
    for i in range(gamma):
        A[n1 : n1 + m_y, n1 + i * m_y : n1 + (i + 1) * m_y] = -d[i + 1] * eye
    for i in range(1, gamma):
        A[n1 + i * m_y : n1 + (i + 1) * m_y, n1 + (i - 1) * m_y : n1 + i * m_y] = eye
    B = np.zeros((n, m_u))
    B[:n1] = Bm
    B[n1 : n1 + m_y] = Cm @ Bm
    C = np.zeros((m_y, n))
    C[:, n1 : n1 + m_y] = eye
    return AugmentedModel(A, B, C, plant, internal_model)
