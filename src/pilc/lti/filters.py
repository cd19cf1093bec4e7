"""Filters applied to whole trials.

:class:`ZeroPhaseLowPass` is the zero-phase Butterworth low-pass ``Q = H^T H``
used by the Q-filter law (:class:`pilc.QFilterILC`) and by the warm-start
law's trial-1 input (:class:`pilc.PredictiveWarmStartILC`, ``cutoff``): a forward pass, then a
backward pass, each from zero initial conditions. Lifted, that is
``Q = H^T H``: symmetric, positive semidefinite, with
``||Q||_2 <= max_w |H(e^{jw})|^2 = 1`` and ``Q(e^{jw}) = |H(e^{jw})|^2``.
(``scipy.signal.filtfilt``'s default odd-extension padding does not have this
property: on the chemical plant of Sec. 5 its lifted Q has 2-norm 1.52 and a
Q-filter law built on it diverges slowly, trial-operator spectral radius 1.013
for gain 0.5, lead 8, cutoff 0.1, T = 400; with ``Q = H^T H`` it is 0.934.)
"""

import numpy as np
import scipy.signal

from pilc._validation import as_float, as_int
from pilc.errors import PilcValueError

__all__ = ["ZeroPhaseLowPass"]


MAX_ORDER = 10
"""Highest Butterworth order accepted (in transfer-function form higher orders lose accuracy)."""


class ZeroPhaseLowPass:
    """Zero-phase Butterworth low-pass ``Q = H^T H`` on ``(time, channel)`` signals.

    Forward pass, then a backward pass, each from zero initial conditions
    (module docstring): symmetric, positive semidefinite, ``||Q||_2 <= 1``.

    Parameters
    ----------
    cutoff : float
        Cutoff as a fraction of the Nyquist frequency, in (0, 1).
    order : int
        Butterworth order (the zero-phase filter has twice this order).
    """

    def __init__(self, cutoff, order=2):
        cutoff = as_float(cutoff, "cutoff")
        if not 0.0 < cutoff < 1.0:
            raise PilcValueError(f"cutoff must be a fraction of the Nyquist frequency in (0, 1), got {cutoff}")
        self.cutoff = cutoff
        self.order = as_int(order, "order", 1, maximum=MAX_ORDER)
        self.b, self.a = scipy.signal.butter(self.order, cutoff)
        dc_gain = np.sum(self.b) / np.sum(self.a)
        poles = np.abs(np.roots(self.a)) if self.order else np.zeros(0)
        if not (abs(dc_gain - 1.0) < 1e-6 and np.all(poles < 1.0)):
            raise PilcValueError(
                f"cutoff={cutoff:g} with order={self.order} gives a Butterworth filter that float64 cannot "
                f"represent (DC gain {dc_gain:.3g}, largest pole radius {poles.max():.6g}); raise cutoff or "
                "lower order"
            )

    def __call__(self, signal, axis=0):
        """Filter along ``axis`` (time)."""
        forward = scipy.signal.lfilter(self.b, self.a, signal, axis=axis)
        backward = scipy.signal.lfilter(self.b, self.a, np.flip(forward, axis=axis), axis=axis)
        return np.flip(backward, axis=axis)

    def describe(self):
        """``{"cutoff", "order"}``."""
        return {"cutoff": self.cutoff, "order": self.order}

    def response(self, z):
        """``Q(z) = |H(z)|^2`` on the unit circle."""
        _, h = scipy.signal.freqz(self.b, self.a, worN=np.angle(np.asarray(z)))
        return np.abs(h) ** 2
