"""Phase-lead, P-type and D-type ILC (eq. 40; Arimoto et al. 1984).

With pilc's error ``e = r - y`` (docs/notes.md, note 1) the phase-lead law (40) is

    u_{k+1}(p) = u_k(p) + Gamma e_k(p + lead)

per channel, where the paper's ``beta`` is ``Gamma`` and its phase-lead
``lambda`` is ``lead`` (docs/notes.md, note 2). ``lead = 0`` is the plain P-type law.
The D-type (Arimoto) law uses the error difference
``e_k(p + lead) - e_k(p + lead - 1)``. Errors beyond the end of the trial are
taken as zero.
"""

import numpy as np

from pilc._validation import as_int, as_real_array, as_real_matrix
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.models import as_discrete_model
from pilc.laws.description import Product
from pilc.laws.feedforward import TrialInputILC
from pilc.laws.weights import normalisation

__all__ = ["PhaseLeadILC", "DTypeILC", "as_gain_matrix"]

MAX_CHANNELS = 10_000
"""Most channels a scalar gain is repeated over."""


def as_gain_matrix(gain, channels, allow_negative):
    """Learning gain as an ``m_u x m_y`` matrix from a scalar, per-channel values or a matrix.

    Scalars and per-channel gains must be positive unless ``allow_negative``:
    with ``e = r - y`` a negative gain drives the error up on a plant with
    positive gain. A square matrix must not be negative semidefinite.
    """
    if hasattr(gain, "A") and hasattr(gain, "dt"):
        raise PilcTypeError("gain must be a number, per-channel numbers or a gain matrix, got a model; "
                            "the design model goes in model= (needed only with weights='normalised')")
    array = as_real_array(gain, "gain", "a positive number, per-channel numbers or a gain matrix")
    if not isinstance(allow_negative, (bool, np.bool_)):
        raise PilcTypeError(f"allow_negative must be True or False, got {allow_negative!r}")
    if array.size == 0:
        raise PilcValueError("gain must hold at least one value, got an empty array")
    if array.ndim == 0:
        channels = 1 if channels is None else as_int(channels, "channels", 1, maximum=MAX_CHANNELS)
        values = np.full(channels, float(array))
        matrix = np.diag(values)
    elif array.ndim == 1:
        values = array
        if channels is not None and len(values) != channels:
            raise PilcValueError(f"gain has {len(values)} per-channel values but channels={channels}")
        matrix = np.diag(values)
    else:
        matrix = as_real_matrix(array, "gain")
        values = None
    if not np.all(np.isfinite(matrix)):
        raise PilcValueError("gain must be finite (no NaN or inf)")
    if not allow_negative:
        if values is not None and np.any(values <= 0):
            raise PilcValueError(
                f"gain must be positive per channel (e = r - y convention), got {values.tolist()}; "
                "pass allow_negative=True for a plant with negative gain"
            )
        if values is None and matrix.shape[0] == matrix.shape[1]:
            if np.max(np.linalg.eigvalsh(0.5 * (matrix + matrix.T))) <= 0:
                raise PilcValueError(
                    "gain matrix is negative semidefinite, which makes the law diverge with e = r - y; "
                    "pass allow_negative=True to use it anyway"
                )
    return matrix


def _shift(errors, lead):
    """``out[p] = errors[p + lead]`` along the time axis (second to last), zero past the end."""
    out = np.zeros_like(errors)
    n_samples = errors.shape[-2]
    if lead < n_samples:
        out[..., : n_samples - lead, :] = errors[..., lead:, :]
    return out


def _shift_matrix(n_samples, lead):
    return np.eye(n_samples, k=lead)


class PhaseLeadILC(TrialInputILC):
    """Phase-lead ILC (40): ``u_{k+1}(p) = u_k(p) + Gamma e_k(p + lead)``.

    Parameters
    ----------
    gain : float, sequence of float or array_like
        ``Gamma`` (the paper's ``beta``): a scalar, one positive gain per
        channel, or an ``m_u x m_y`` matrix.
    lead : int, default 0
        Phase lead in samples (the paper's ``lambda`` in (40)); 0 is P-type ILC.
    channels : int, optional
        Number of channels for a scalar gain (default 1).
    first_input : {"zeros", "reference"} or array_like
        Input of the first trial (docs/notes.md, note 24).
    allow_negative : bool
        Accept non-positive gains.
    weights : {"absolute", "normalised"}
        ``"normalised"``: ``gain`` is relative to the gain ``g`` of ``model``
        at the reference's frequencies (:mod:`pilc.laws.weights`): the law
        uses ``gain / g``, so that ``gain = 1`` would cancel the error at
        those frequencies in one trial on a plant equal to ``model``. Needs
        ``model`` and ``reference``.
    model : control.StateSpace or (A, B, C[, dt]), optional
        Design model, only for ``weights="normalised"`` (the law itself uses
        no model).
    reference : array_like, optional
        One trial of the reference, only for ``weights="normalised"``.
    """

    _described = ("gain", "lead")

    def __init__(self, gain, lead=0, channels=None, first_input="zeros", allow_negative=False,
                 weights="absolute", model=None, reference=None):
        self.gain = as_gain_matrix(gain, channels, allow_negative)
        if weights != "absolute":
            if model is None:
                raise PilcValueError("weights='normalised' needs model= (the design model) to find its gain")
            self.gain = self.gain / normalisation(weights, as_discrete_model(model), reference)
        self.lead = as_int(lead, "lead", 0)
        m_u, m_y = self.gain.shape
        super().__init__(m_u, m_y, first_input)

    def _learning_signal(self, e):
        return _shift(e, self.lead)

    def _learning_shift(self, n_samples):
        return _shift_matrix(n_samples, self.lead)

    def _update(self, u, e):
        return u + self._learning_signal(e) @ self.gain.T

    def _signal_operations(self, errors, out):
        """``_learning_signal`` as operations: ``out = e(p + lead)``."""
        return [Product(out, errors, np.eye(self.n_outputs), shift=self.lead)]

    def update_operations(self, inputs, errors, out, n_samples):
        """``out = u + Gamma s`` with the learning signal ``s`` (``_learning_signal``) in a scratch buffer."""
        signal = out + ".signal"
        operations = self._signal_operations(errors, signal)
        operations += [Product(out, inputs, np.eye(self.n_inputs)),
                       Product(out, signal, self.gain, accumulate=True)]
        return ((signal, self.n_outputs),), operations

    def lifted_update(self, n_samples):
        """``(M_u, M_e) = (I, S_lead kron Gamma)``."""
        M_e = np.kron(self._learning_shift(n_samples), self.gain)
        return np.eye(n_samples * self.n_inputs), M_e

    def learning_response(self, z):
        """``L(z) = Gamma z^lead`` (SISO) on an array of ``z``, for :func:`pilc.analysis.frequency_condition`."""
        return self.gain[0, 0] * np.asarray(z) ** self.lead


class DTypeILC(PhaseLeadILC):
    """D-type (Arimoto) ILC: ``u_{k+1}(p) = u_k(p) + Gamma (e_k(p+lead) - e_k(p+lead-1))``.

    Parameters
    ----------
    gain : float, sequence of float or array_like
        ``Gamma``, as for :class:`PhaseLeadILC`.
    lead : int, default 1
        Shift of the differenced error, at least 1 (1 suits plants of relative
        degree one).
    channels, first_input, allow_negative, weights, model, reference
        As for :class:`PhaseLeadILC`.
    """

    def __init__(self, gain, lead=1, channels=None, first_input="zeros", allow_negative=False,
                 weights="absolute", model=None, reference=None):
        super().__init__(gain, as_int(lead, "lead", 1), channels, first_input, allow_negative, weights, model,
                         reference)

    def _learning_signal(self, e):
        return _shift(e, self.lead) - _shift(e, self.lead - 1)

    def _signal_operations(self, errors, out):
        eye = np.eye(self.n_outputs)
        return [Product(out, errors, eye, shift=self.lead),
                Product(out, errors, -eye, shift=self.lead - 1, accumulate=True)]

    def _learning_shift(self, n_samples):
        return _shift_matrix(n_samples, self.lead) - _shift_matrix(n_samples, self.lead - 1)

    def learning_response(self, z):
        """``L(z) = Gamma (z^lead - z^(lead-1))`` (SISO)."""
        z = np.asarray(z)
        return self.gain[0, 0] * (z**self.lead - z ** (self.lead - 1))
