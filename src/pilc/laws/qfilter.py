"""Q-filter ILC: a robust filtered phase-lead law.

    u_{k+1} = Q(q) [u_k + Gamma e_k(. + lead)]

as in Bristow, Tharayil and Alleyne (2006), "A survey of iterative learning
control", IEEE Control Systems Magazine 26(3), eq. (5) with a P-type/phase-lead
learning function ``L(q) = Gamma q^lead``. ``Q`` is a zero-phase low-pass
filter ``Q = H^T H``: a Butterworth filter ``H`` of the given order and cutoff
applied forwards, then backwards in time (:class:`pilc.lti.filters.ZeroPhaseLowPass`,
which explains why not ``scipy.signal.filtfilt``).
Filtering trades the final error (no longer zero) for robustness: the law
converges where ``|Q (1 - L G)| < 1``, which a low-pass Q makes easy to meet at
high frequencies where the model is poor.

Lee et al. (2000), cited by the paper for the chemical example, is the
quadratic-criterion ILC ("Q-ILC"), which is the norm-optimal family of
:class:`pilc.NormOptimalILC` (with ``input_weight`` for its input penalty).
"""

import numpy as np

from pilc.laws.description import FilterPass
from pilc.lti.filters import ZeroPhaseLowPass
from pilc.laws.phase_lead import PhaseLeadILC

__all__ = ["QFilterILC"]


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
    channels, first_input, allow_negative, weights, model, reference
        As for :class:`~pilc.PhaseLeadILC`.
    """

    _described = ("cutoff", "order")

    def __init__(self, gain, lead=0, cutoff=0.2, order=2, channels=None, first_input="zeros", allow_negative=False,
                 weights="absolute", model=None, reference=None):
        self._lowpass = ZeroPhaseLowPass(cutoff, order)
        self.cutoff, self.order = self._lowpass.cutoff, self._lowpass.order
        super().__init__(gain, lead, channels, first_input, allow_negative, weights, model, reference)

    def _filter(self, signal):
        return self._lowpass(signal, axis=-2)

    def _update(self, u, e):
        return self._filter(super()._update(u, e))

    def update_operations(self, inputs, errors, out, n_samples):
        """The phase-lead update into a scratch buffer, then the forward and the backward Butterworth pass."""
        raw, forward = out + ".unfiltered", out + ".forward"
        scratch, operations = super().update_operations(inputs, errors, raw, n_samples)
        b, a = self._lowpass.b, self._lowpass.a
        operations += [FilterPass(forward, raw, b, a), FilterPass(out, forward, b, a, reverse=True)]
        return tuple(scratch) + ((raw, self.n_inputs), (forward, self.n_inputs)), operations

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
