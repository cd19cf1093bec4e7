"""Q-filter ILC: a robust filtered phase-lead law.

    u_{k+1} = Q(q) [u_k + Gamma e_k(. + lead)]

as in Bristow, Tharayil and Alleyne (2006), "A survey of iterative learning
control", IEEE Control Systems Magazine 26(3), eq. (5) with a P-type/phase-lead
learning function ``L(q) = Gamma q^lead``. ``Q`` is a zero-phase low-pass
filter: a Butterworth filter ``H`` of the given order and cutoff applied
forwards, then backwards in time, each pass from zero initial conditions.
Lifted, that is ``Q = H^T H``: symmetric, positive semidefinite, with
``||Q||_2 <= max_w |H(e^{jw})| ^ 2 = 1`` and ``Q(e^{jw}) = |H(e^{jw})|^2``.
(``scipy.signal.filtfilt``'s default odd-extension padding does not have
this property: on the chemical plant of Sec. 5 its lifted Q has 2-norm 1.52
and the filtered law diverges slowly, trial-operator spectral radius 1.013
for gain 0.5, lead 8, cutoff 0.1, T = 400; with ``Q = H^T H`` it is 0.934.)
Filtering trades the final error (no longer zero) for robustness: the law
converges where ``|Q (1 - L G)| < 1``, which a low-pass Q makes easy to meet at
high frequencies where the model is poor.

Lee et al. (2000), cited by the paper for the chemical example, is the
quadratic-criterion ILC ("Q-ILC"), which is the norm-optimal family of
:class:`pilc.NormOptimalILC` (with ``input_weight`` for its input penalty).
"""

import numpy as np
import scipy.signal

from .._validation import as_float, as_int
from ..errors import PilcValueError
from .phase_lead import PhaseLeadILC

__all__ = ["QFilterILC", "ZeroPhaseLowPass"]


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
        self.order = as_int(order, "order", 1)
        self.b, self.a = scipy.signal.butter(self.order, cutoff)

    def __call__(self, signal, axis=0):
        """Filter along ``axis`` (time)."""
        forward = scipy.signal.lfilter(self.b, self.a, signal, axis=axis)
        backward = scipy.signal.lfilter(self.b, self.a, np.flip(forward, axis=axis), axis=axis)
        return np.flip(backward, axis=axis)

    def response(self, z):
        """``Q(z) = |H(z)|^2`` on the unit circle."""
        _, h = scipy.signal.freqz(self.b, self.a, worN=np.angle(np.asarray(z)))
        return np.abs(h) ** 2


class QFilterILC(PhaseLeadILC):
    """Filtered phase-lead ILC ``u_{k+1} = Q(q) [u_k + Gamma e_k(p + lead)]``.

    Parameters
    ----------
    gain : float, sequence of float or array_like
        Learning gain ``Gamma``, as for :class:`~pilc.PhaseLeadILC`.
    lead : int, default 0
        Phase lead in samples.
    cutoff : float, default 0.2
        Cutoff of the Butterworth low-pass as a fraction of the Nyquist
        frequency, in (0, 1).
    order : int, default 2
        Butterworth order (the zero-phase Q has twice this order).
    channels, first_input, allow_negative
        As for :class:`~pilc.PhaseLeadILC`.
    """

    def __init__(self, gain, lead=0, cutoff=0.2, order=2, channels=None, first_input="zeros", allow_negative=False):
        self._lowpass = ZeroPhaseLowPass(cutoff, order)
        self.cutoff, self.order = self._lowpass.cutoff, self._lowpass.order
        super().__init__(gain, lead, channels, first_input, allow_negative)

    def _filter(self, signal):
        return self._lowpass(signal, axis=-2)

    def _update(self, u, e):
        return self._filter(super()._update(u, e))

    def filter_matrix(self, n_samples):
        """The lifted zero-phase filter ``Q`` on one channel, ``(T, T)``."""
        return self._lowpass(np.eye(n_samples), axis=0)

    def lifted_update(self, n_samples):
        """``(M_u, M_e) = (Q, Q (S_lead kron Gamma))`` with Q per channel."""
        Q = np.kron(self.filter_matrix(n_samples), np.eye(self.n_inputs))
        _, M_e = super().lifted_update(n_samples)
        return Q, Q @ M_e

    def q_response(self, z):
        """Zero-phase ``Q(z) = |H(z)|^2`` on the unit circle."""
        return self._lowpass.response(z)
