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
import scipy.optimize
from scipy.signal import lfilter

from pilc._validation import as_float, as_int, as_positive, as_signal
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.models import DiscreteModel, as_discrete_model

__all__ = [
    "InternalModel",
    "ReferenceSelection",
    "AugmentedModel",
    "augment",
    "find_period",
    "remove_trend",
    "MAX_TREND_ORDER",
    "harmonic_energy_fraction",
    "harmonics_for_energy",
]


MAX_FACTORS = 1000
"""Most integrators (or repeats of one frequency) accepted before D(z) is even formed."""

LARGEST_COEFFICIENT = 1e12
"""Largest ``|d_i|`` of ``D(z)`` accepted: ``(1 - z^-1)^n`` passes it at ``n = 43``."""


class InternalModel:
    r"""The annihilator polynomial D(z) of eq. (1).

    .. math::
        D(z) = (1 - z^{-1})^{n_0} \prod_i (1 - 2\cos(\omega_i) z^{-1} + z^{-2})^{n_i}
             = 1 + d_1 z^{-1} + \dots + d_\gamma z^{-\gamma}

    Parameters
    ----------
    integrators : int, default 1
        Multiplicity ``n_0`` of the factor ``1 - z^-1`` (1: constants,
        2: ramps, ...; docs/notes.md, note 3).
    frequencies : sequence of float or (float, int)
        Frequencies ``omega_i`` in rad/sample, strictly between 0 and pi,
        each optionally paired with a multiplicity ``n_i`` (default 1).
        0 is embedded through ``integrators``; pi is not allowed.

    Examples
    --------
    >>> InternalModel(integrators=2).coefficients
    array([ 1., -2.,  1.])
    """

    selection = None
    """How :meth:`from_reference` chose this D(z) (a :class:`ReferenceSelection`), else ``None``."""

    def __init__(self, integrators=1, frequencies=()):
        self.integrators = as_int(integrators, "integrators", 0, maximum=MAX_FACTORS)
        self.frequencies = tuple(_parse_frequencies(frequencies))
        if self.integrators == 0 and not self.frequencies:
            raise PilcValueError("an InternalModel needs integrators >= 1 or at least one frequency")
        coefficients = np.ones(1)
        for _ in range(self.integrators):
            coefficients = np.convolve(coefficients, [1.0, -1.0])
        for omega, multiplicity in self.frequencies:
            for _ in range(multiplicity):
                coefficients = np.convolve(coefficients, [1.0, -2.0 * np.cos(omega), 1.0])
        largest = float(np.max(np.abs(coefficients)))
        if not largest <= LARGEST_COEFFICIENT:
            raise PilcValueError(
                f"D(z) of order {coefficients.size - 1} (integrators={self.integrators}, "
                f"{sum(m for _, m in self.frequencies)} frequency factor(s)) has coefficients up to {largest:.3g}; "
                f"above {LARGEST_COEFFICIENT:.0e} the augmented model (4) cannot be designed accurately in float64: "
                "embed fewer factors"
            )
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
        omega = _period_to_frequency(period)
        below_nyquist = int(np.ceil(float(period) / 2.0)) - 1
        harmonics = as_int(harmonics, f"harmonics (below the Nyquist frequency for period {float(period):g})", 1,
                           maximum=max(1, below_nyquist))
        return cls(integrators=integrators, frequencies=[i * omega for i in range(1, harmonics + 1)])

    @classmethod
    def from_reference(cls, reference, dt=None, energy_fraction=0.99, max_harmonics=None, integrators=None, period=None,
                       trend_order=None):
        """D(z) for a repeating reference: its trend, its fundamental period and the fewest harmonics holding its energy.

        A reference may repeat on top of a polynomial trend (a sine riding on
        a ramp). The trend of the lowest order ``d`` (0, 1 or 2) after whose
        removal (least squares) the reference repeats is taken off first;
        then the period is found from what is left (:func:`find_period`: the
        first strong peak of the autocorrelation), not assumed to be the
        trial length, and the smallest ``l`` whose DC + harmonics ``1..l`` of
        ``2 pi / period`` hold ``energy_fraction`` of the energy left
        (:func:`harmonics_for_energy`) is embedded (Remark 1, eq. 1) with
        ``d + 1`` factors ``1 - z^-1``, which track a polynomial of order
        ``d`` (internal model principle). Without a repeat at any order the
        trial is one period and no trend is removed. What was found and why
        is in the result's :attr:`selection` (:class:`ReferenceSelection`;
        ``print(model.selection)`` says it in a sentence).

        Parameters
        ----------
        reference : array_like, shape (time,) or (time, channel)
            One trial of the reference (at least 4 samples).
        dt : float, optional
            Sampling interval in seconds, only to report the period in seconds.
        energy_fraction : float, default 0.99
            Fraction of the energy the embedded frequencies must hold, in (0, 1).
        max_harmonics : int, optional
            Upper limit on ``l``.
        integrators : int, optional
            Factors ``1 - z^-1`` (default: the trend order + 1; 1 without a
            trend, as :meth:`constant`). Fewer than the trend order + 1 track
            the trend with an error that the selection's message names.
        period : float, optional
            The period in samples, when known (skips the search; the trend
            is then the lowest order after whose removal the reference
            repeats with this period).
        trend_order : int, optional
            The polynomial order to remove, when known (default: searched,
            0 to :data:`MAX_TREND_ORDER`).

        Returns
        -------
        InternalModel

        Examples
        --------
        >>> t = np.arange(400)
        >>> im = InternalModel.from_reference(np.sin(2 * np.pi * t / 100) + 0.3 * np.sin(4 * np.pi * t / 100))
        >>> round(im.selection.period, 4), im.selection.harmonics, im.selection.trend_order
        (100.0, 2, 0)

        A sine of period 40 samples on a ramp: the ramp is removed, the
        period found, and two integrators track the ramp.

        >>> im = InternalModel.from_reference(np.sin(2 * np.pi * t / 40) + 0.01 * t)
        >>> round(im.selection.period, 3), im.selection.harmonics, im.selection.trend_order, im.integrators
        (40.0, 1, 1, 2)
        """
        array = _unit_signal(reference)
        if array.shape[0] < 4:
            raise PilcValueError(f"reference must have at least 4 samples to find its period, got {array.shape[0]}")
        if dt is not None:
            dt = as_positive(dt, "dt")
        if period is not None:
            period = _period_samples(period)
            if period > array.shape[0]:
                raise PilcValueError(f"period must be at most the reference's {array.shape[0]} samples, got {period:g}")
        if trend_order is None:
            orders = range(MAX_TREND_ORDER + 1)
        else:
            orders = [as_int(trend_order, "trend_order", 0, maximum=min(MAX_TREND_ORDER, array.shape[0] - 2))]
        fraction_asked = as_float(energy_fraction, "energy_fraction")
        if not 0.0 < fraction_asked < 1.0:
            raise PilcValueError(f"energy_fraction must lie in (0, 1), got {fraction_asked}")
        total = float(np.sum(array**2))
        if total == 0:
            raise PilcValueError("reference is identically zero; it has no harmonics to embed")
        found = None
        for order in orders:
            residual = remove_trend(array, order)
            left = float(np.sum((residual - residual.mean(axis=0)) ** 2)) if order == 0 else float(np.sum(residual**2))
            if left <= (1.0 - fraction_asked) * total:  # the trend alone holds the energy: integrators only
                found = order, None, float(array.shape[0]), "trend", 0, 1.0 - left / total
                break
            if period is None:
                lag, how = find_period(residual)
            else:
                lag, how = period, "given"
            if how not in ("autocorrelation", "given") and trend_order is None:
                continue
            harmonics = harmonics_for_energy(residual, fraction_asked, max_harmonics, period=lag)
            fraction = harmonic_energy_fraction(residual, harmonics, period=lag)
            if fraction >= fraction_asked or trend_order is not None:
                found = order, residual, lag, how, harmonics, fraction
                break
        if found is None:  # no repeat at any order: the trial is one period, nothing removed (as order 0)
            lag, how = find_period(array) if period is None else (period, "given")
            harmonics = harmonics_for_energy(array, fraction_asked, max_harmonics, period=lag)
            found = 0, array, lag, how, harmonics, harmonic_energy_fraction(array, harmonics, period=lag)
        order, residual, period, how, harmonics, fraction = found
        needed = order + 1
        integrators = needed if integrators is None else as_int(integrators, "integrators", 0, maximum=MAX_FACTORS)
        model = cls.periodic(period, harmonics, integrators=integrators) if harmonics else cls(integrators=integrators)
        seconds = None if dt is None else period * dt
        model.selection = ReferenceSelection(period, seconds, harmonics, fraction, float(energy_fraction), how,
                                             order, integrators, _why(order, how, trend_order is not None,
                                                                     integrators, needed, found[1] is array))
        return model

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

        ``u(p) = u^s(p) - d_1 u(p-1) - ... - d_gamma u(p-gamma)`` (docs/notes.md, note 5).
        """
        array, squeeze = _signal(signal)
        out = lfilter([1.0], self._coefficients, array, axis=0)
        return out[:, 0] if squeeze else out

    def describe(self):
        """``{"integrators", "frequencies": [[omega, multiplicity], ...], "coefficients"}``."""
        return {
            "integrators": self.integrators,
            "frequencies": [[omega, multiplicity] for omega, multiplicity in self.frequencies],
            "coefficients": self._coefficients.tolist(),
        }

    def __repr__(self):
        freqs = ", ".join(
            f"{omega:.6g}" if mult == 1 else f"({omega:.6g}, {mult})" for omega, mult in self.frequencies
        )
        return f"InternalModel(integrators={self.integrators}, frequencies=[{freqs}])"


@dataclass(frozen=True)
class ReferenceSelection:
    """What :meth:`InternalModel.from_reference` found and chose, and why (``str()`` says it in a sentence).

    Attributes
    ----------
    period : float
        Fundamental period in samples.
    period_seconds : float or None
        The same in seconds, when ``dt`` was given.
    harmonics : int
        Harmonics ``l`` of the fundamental embedded (eq. 1).
    energy_fraction : float
        Fraction of the energy left after the trend's removal at DC and
        those harmonics.
    target_fraction : float
        The fraction asked for.
    period_from : str
        How the period was found: ``"autocorrelation"``, ``"trial"`` (no
        shorter period; the trial repeats), ``"trial - 1"`` (the same, with
        the last sample equal to the first), ``"given"``, or ``"trend"``
        (the polynomial trend alone holds the energy: no frequency, only
        integrators; ``harmonics`` is 0).
    trend_order : int
        Order of the polynomial trend removed before the period was sought
        (0: the mean only).
    integrators : int
        Factors ``1 - z^-1`` embedded.
    why : str
        Why this trend order and period, in words.
    """

    period: float
    period_seconds: object
    harmonics: int
    energy_fraction: float
    target_fraction: float
    period_from: str
    trend_order: int = 0
    integrators: int = 1
    why: str = ""

    @property
    def message(self):
        """The selection in a sentence (``str(selection)``)."""
        return str(self)

    def __str__(self):
        seconds = "" if self.period_seconds is None else f" ({self.period_seconds:.6g} s)"
        trend = {0: "no trend", 1: "a linear trend", 2: "a quadratic trend"}.get(self.trend_order,
                                                                                 f"a trend of order {self.trend_order}")
        text = (
            f"period {self.period:.4g} samples{seconds} ({self.period_from}); {self.harmonics} harmonic(s) "
            f"hold {self.energy_fraction:.4f} of the energy (asked for {self.target_fraction:g}); "
            f"{trend} removed, {self.integrators} integrator(s)"
        )
        return f"{text}: {self.why}" if self.why else text


MAX_TREND_ORDER = 2
"""Highest polynomial order :meth:`InternalModel.from_reference` removes before it looks for a period."""


def remove_trend(reference, order):
    """The reference minus its least-squares polynomial of ``order`` in the sample index (per channel).

    Order 0 returns the reference itself: :func:`find_period` removes the
    mean, and DC is one of the embedded frequencies.

    Parameters
    ----------
    reference : array_like, shape (time,) or (time, channel)
    order : int

    Returns
    -------
    ndarray, shape (time, channel)
    """
    array = as_signal(reference, "reference")
    order = as_int(order, "order", 0, maximum=max(0, array.shape[0] - 2))
    if order == 0:
        return array
    x = np.linspace(-1.0, 1.0, array.shape[0])  # well-conditioned Vandermonde columns
    basis = np.vander(x, order + 1)
    return array - basis @ np.linalg.lstsq(basis, array, rcond=None)[0]


def _why(order, how, order_given, integrators, needed, fallback):
    if how == "trend":
        text = f"a polynomial of order {order} holds the energy asked for; it repeats nothing, so no frequency"
    elif fallback and how in ("trial", "trial - 1"):
        text = (f"no shorter period, even with a trend of order up to {MAX_TREND_ORDER} removed: the trial is "
                "one period, so every harmonic of the trial that holds energy is embedded")
    elif order_given:
        text = f"trend order {order} as given"
    elif order == 0:
        text = "the reference repeats as it is"
    else:
        text = (f"the reference repeats only once a polynomial of order {order} is removed (with a lower order "
                "the trend hides the period, or its harmonics cannot hold the energy)")
    if integrators < needed:
        text += (f"; {integrators} integrator(s) cannot track a trend of order {order} without error "
                 f"(it needs {needed})")
    return text


_PERIODICITY = 0.9
"""Normalised autocorrelation a lag must reach to count as a period in :func:`find_period`."""


def find_period(reference):
    """The fundamental period of a reference, in samples, and how it was found.

    The correlation coefficient between the reference and itself shifted by
    a lag (mean removed, channels together, each overlap normalised by its
    own energy, so that it is 1 exactly for a signal that repeats with that
    lag) is computed for every lag; the first local maximum at a lag of
    3 to ``T / 2`` samples that reaches 0.9, after the autocorrelation has
    dipped at least 0.5 below it (a separate peak, not the slow decay of a
    smooth signal), is the period to the nearest sample, then refined to a fraction of a sample as the period within one
    sample of it whose DC and first three harmonics fit the reference best
    (least squares, :func:`harmonic_energy_fraction`).
    Without such a peak the trial is one period: ``T`` samples, or ``T - 1``
    when the last sample equals the first (a trajectory that returns to its
    start, so that ``r(T - 1) = r(0)`` is the next period's first sample).

    Parameters
    ----------
    reference : array_like, shape (time,) or (time, channel)

    Returns
    -------
    period : float
    how : {"autocorrelation", "trial", "trial - 1"}
    """
    array = _unit_signal(reference)
    T = array.shape[0]
    centred = array - array.mean(axis=0)
    energy = np.sum(centred**2)
    scale = max(1.0, float(np.max(np.abs(array))))
    returns = bool(np.all(np.abs(array[-1] - array[0]) <= 1e-9 * scale))
    if energy <= 0 or T < 8:
        return (float(T - 1) if returns and T > 4 else float(T)), ("trial - 1" if returns and T > 4 else "trial")
    correlation = _autocorrelation(centred)
    for lag in range(3, T // 2 + 1):
        if (correlation[lag] >= _PERIODICITY and correlation[lag] >= correlation[lag - 1]
                and correlation[lag] >= correlation[lag + 1]
                and correlation[1:lag].min() <= correlation[lag] - 0.5):
            harmonics = max(1, min(3, int(np.ceil(lag / 2.0)) - 2))
            fit = scipy.optimize.minimize_scalar(
                lambda period: -harmonic_energy_fraction(array, harmonics, period=period),
                bounds=(lag - 1.0, lag + 1.0), method="bounded", options={"xatol": 1e-6},
            )
            return float(fit.x), "autocorrelation"
    return (float(T - 1), "trial - 1") if returns else (float(T), "trial")


def _autocorrelation(centred):
    """Correlation coefficient of a centred ``(time, channel)`` signal with itself shifted by each lag 0..T-1."""
    T = centred.shape[0]
    spectrum = np.fft.rfft(centred, n=2 * T, axis=0)
    cross = np.fft.irfft(np.sum(np.abs(spectrum) ** 2, axis=1), n=2 * T)[:T]
    power = np.cumsum(np.sum(centred**2, axis=1))
    head = power[::-1]  # energy of samples 0 .. T-1-lag
    tail = power[-1] - np.concatenate([[0.0], power[:-1]])  # energy of samples lag .. T-1
    return cross / np.sqrt(np.maximum(head * tail, 1e-300))


def _fourier_basis(n_samples, harmonics, period):
    """Columns 1, cos(i w p), sin(i w p) for i = 1..harmonics, w = 2 pi / period."""
    p = np.arange(n_samples)
    columns = [np.ones(n_samples)]
    for i in range(1, harmonics + 1):
        angle = 2.0 * np.pi * i * p / period
        columns += [np.cos(angle), np.sin(angle)]
    return np.column_stack(columns)


def _unit_signal(reference):
    """The reference as ``(time, channel)`` divided by its largest magnitude (energies then cannot overflow)."""
    array = as_signal(reference, "reference")
    largest = float(np.max(np.abs(array)))
    return array / largest if largest > 0 else array


def harmonic_energy_fraction(reference, harmonics, period=None):
    """Fraction of the reference's energy at DC and harmonics ``1..harmonics`` of ``2 pi / period``.

    With ``period`` the trial length (the default) this is the DFT over one
    trial (all channels together): ``sum_{|i| <= l} |X_i|^2 / sum_i |X_i|^2``.
    For another period it is the energy of the least-squares fit of DC and
    those harmonics (the same number when the trial holds whole periods).
    """
    array = _unit_signal(reference)
    harmonics = as_int(harmonics, "harmonics", 0)
    total = float(np.sum(array**2))
    if total == 0:
        raise PilcValueError("reference is identically zero; it has no harmonics to embed")
    T = array.shape[0]
    if period is None or abs(float(period) - T) < 1e-12:
        power = np.sum(np.abs(np.fft.rfft(array, axis=0)) ** 2, axis=1)
        weights = np.full(power.shape, 2.0)
        weights[0] = 1.0
        if T % 2 == 0:
            weights[-1] = 1.0
        energy = weights * power
        return float(energy[: harmonics + 1].sum() / energy.sum())
    basis = _fourier_basis(T, harmonics, _period_samples(period))
    fit = basis @ np.linalg.lstsq(basis, array, rcond=None)[0]
    return float(min(1.0, np.sum(fit**2) / total))


def harmonics_for_energy(reference, energy_fraction=0.99, max_harmonics=None, period=None):
    """Smallest ``l`` whose DC + harmonics ``1..l`` hold ``energy_fraction`` of the energy.

    Parameters
    ----------
    reference : array_like, shape (time,) or (time, channel)
        One trial of the reference.
    energy_fraction : float
        Target fraction in (0, 1).
    max_harmonics : int, optional
        Upper limit on ``l`` (default: the highest harmonic below Nyquist).
    period : float, optional
        Fundamental period in samples (default: the trial length).

    Returns
    -------
    int
        ``l >= 1``.
    """
    array = _unit_signal(reference)
    fraction = as_float(energy_fraction, "energy_fraction")
    if not 0.0 < fraction < 1.0:
        raise PilcValueError(f"energy_fraction must lie in (0, 1), got {fraction}")
    period = float(array.shape[0]) if period is None else _period_samples(period)
    highest = int(np.ceil(period / 2.0)) - 1
    limit = highest if max_harmonics is None else min(as_int(max_harmonics, "max_harmonics", 1), highest)
    if limit < 1:
        raise PilcValueError(f"a period of {period:g} samples has no harmonic below the Nyquist frequency")
    for harmonics in range(1, limit + 1):
        if harmonic_energy_fraction(array, harmonics, period=period) >= fraction:
            return harmonics
    return limit


def _signal(signal):
    array = as_signal(signal, "signal")
    return array, np.ndim(signal) == 1


def _period_samples(period):
    period = as_float(period, "period")
    if period <= 2.0:
        raise PilcValueError(f"period must exceed 2 samples (below Nyquist), got {period}")
    return period


def _period_to_frequency(period):
    return 2.0 * np.pi / _period_samples(period)


def _parse_frequencies(frequencies):
    if frequencies is None or isinstance(frequencies, (str, bytes, numbers.Number, dict, set, frozenset)) or (
        isinstance(frequencies, np.ndarray) and frequencies.ndim == 0
    ):
        raise PilcTypeError("frequencies must be a sequence of floats or (float, multiplicity) pairs")
    for item in frequencies:
        if isinstance(item, (tuple, list)):
            if len(item) != 2:
                raise PilcTypeError(f"frequencies: a frequency with multiplicity must be (omega, n), got {item!r}")
            omega, multiplicity = item
            multiplicity = as_int(multiplicity, "frequencies multiplicity", 1, maximum=MAX_FACTORS)
        else:
            omega, multiplicity = item, 1
        omega = as_float(omega, "frequencies entry")
        if not 0.0 < omega < np.pi:
            raise PilcValueError(
                f"frequencies must each lie strictly between 0 and pi rad/sample, got {omega}; "
                "embed 0 with integrators=, and pi is the Nyquist frequency"
            )
        yield omega, multiplicity


@dataclass(frozen=True)
class AugmentedModel:
    """The augmented design model (4)/(6): ``x(p+1) = A x(p) + B u^s(p)``, ``y = C x``.

    The state is ``[x^s(p); y(p); y(p-1); ...; y(p-gamma+1)]`` (docs/notes.md, note 4: gamma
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
    The Sec. 5 matrices (docs/notes.md, note 6):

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
