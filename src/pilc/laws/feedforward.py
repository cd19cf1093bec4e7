"""Shared machinery of the classic ILC laws that act between trials.

These laws apply a stored input ``u_k`` along trial ``k`` (no feedback inside
the trial), record the error ``e_k = r - y_k`` (pilc's convention, docs/notes.md,
note 1), and compute the whole next-trial input ``u_{k+1}`` between trials
with their public :meth:`TrialInputILC.update` (usable on logged data from a
real machine without the step protocol). A subclass implements
``update(u, e)``, and ``lifted_update(n_samples)`` returning the matrices of
its update written as ``u_{k+1} = M_u u_k + M_e e_k`` on stacked
``(time, channel)`` vectors (for :mod:`pilc.analysis`).

As a :class:`~pilc.laws.base.LinearILCLaw` such a law is a controller
without state, ``u = f`` with the stored input as the feedforward ``f``
(``u = r`` or ``u = 0`` on a first trial).
"""

import numpy as np

from pilc._validation import as_real_array, as_signal, require_finite
from pilc.errors import PilcTypeError, PilcValueError
from pilc.laws.base import LinearILCLaw
from pilc.laws.description import LearningUpdate, LTIController, Product, TrialPlan

__all__ = ["TrialInputILC", "FIRST_INPUTS", "feedforward_controllers"]

FIRST_INPUTS = ("zeros", "reference")
"""Named choices of the first-trial input u_1 (docs/notes.md, note 24); an array is also accepted."""


def feedforward_controllers(n_inputs, n_outputs):
    """``{"zeros", "reference", "feedforward"}``: stateless controllers ``u = 0``, ``u = r``, ``u = f``."""
    zeros = np.zeros((n_inputs, 2 * n_outputs + n_inputs))
    reference = zeros.copy()
    if n_inputs == n_outputs:
        reference[:, n_outputs : 2 * n_outputs] = np.eye(n_inputs)
    feedforward = zeros.copy()
    feedforward[:, 2 * n_outputs :] = np.eye(n_inputs)
    return {
        "zeros": LTIController.static(zeros, n_outputs),
        "reference": LTIController.static(reference, n_outputs),
        "feedforward": LTIController.static(feedforward, n_outputs),
    }


def update_arguments(u, e, n_inputs, n_outputs):
    """``(u, e)`` of a trial update as finite float arrays ``(..., time, channel)``, checked against each other."""
    u = as_real_array(u, "u")
    e = as_real_array(e, "e")
    if u.ndim < 2 or u.shape[-1] != n_inputs:
        raise PilcValueError(f"u must be shaped (time, {n_inputs}), got {u.shape}")
    if e.shape[:-1] != u.shape[:-1] or e.shape[-1] != n_outputs:
        raise PilcValueError(f"e must be shaped {u.shape[:-1] + (n_outputs,)} to match u, got {e.shape}")
    require_finite(u, "u")
    require_finite(e, "e")
    return u, e


class TrialInputILC(LinearILCLaw):
    """Base class of laws that update the whole input between trials.

    Parameters
    ----------
    n_inputs, n_outputs : int
        ``m_u`` and ``m_y``.
    first_input : {"zeros", "reference"} or array_like
        Input of the first trial: zeros, the reference itself (needs
        ``m_u == m_y``; natural for plants with inner position loops of DC gain
        I, docs/notes.md, note 24), or a ``(time, m_u)`` array.
    """

    _described = ("first_input",)
    _learned = ("_input",)

    def __init__(self, n_inputs, n_outputs, first_input="zeros"):
        super().__init__(n_inputs, n_outputs)
        if isinstance(first_input, str):
            if first_input not in FIRST_INPUTS:
                raise PilcValueError(f"first_input must be one of {FIRST_INPUTS} or an array, got {first_input!r}")
            if first_input == "reference" and n_inputs != n_outputs:
                raise PilcValueError(
                    f"first_input='reference' needs as many inputs as outputs, got {n_inputs} and {n_outputs}"
                )
            self.first_input = first_input
        elif first_input is None:
            raise PilcTypeError("first_input must be 'zeros', 'reference' or an array, got None")
        else:
            self.first_input = as_signal(first_input, "first_input", n_inputs)
        self._controllers = feedforward_controllers(n_inputs, n_outputs)
        self._reset()

    def _reset(self):
        self._input = None if isinstance(self.first_input, str) else self.first_input.copy()

    @property
    def next_input(self):
        """The input the next trial will apply, ``(time, m_u)``, or ``None`` before the first trial."""
        return None if self._input is None else self._input.copy()

    def _plan(self, n_samples):
        if self._input is None:
            return TrialPlan(self._controllers[self.first_input])
        if n_samples is not None and self._input.shape[-2] != n_samples:
            raise PilcValueError(
                f"reference has {n_samples} samples but the stored input has {self._input.shape[-2]}; "
                "the trial length must not change between trials"
            )
        return TrialPlan(self._controllers["feedforward"], self._input)

    def _learn(self, record):
        if self._input is not None and self._input.shape[-2] != record.n_samples:
            raise PilcValueError(
                f"the trial had {record.n_samples} samples but the stored input has {self._input.shape[-2]}"
            )
        next_input = self._update(record.inputs, record.errors)
        if not np.all(np.isfinite(next_input)):
            raise PilcValueError("the learning update produced a non-finite input")
        self._input = next_input

    def _learning_update(self, n_samples):
        """:meth:`update` as data (:meth:`update_operations`), the stored input as the feedforward of ``u = f``.

        A first trial's ``u = 0`` or ``u = r`` is ``u = f`` with ``f`` zeros or the reference.
        """
        if self._input is not None and self._input.shape[-2] != n_samples:
            return None
        described = self.update_operations("inputs", "errors", "_input", n_samples)
        if described is None:
            return None
        scratch, operations = described
        first = self.first_input if self._input is None else self._input
        first = None if isinstance(first, str) and first == "zeros" else first
        return LearningUpdate(self._controllers["feedforward"], None, "_input", (("_input", self.n_inputs, first),),
                              scratch, operations, finite=("_input",))

    def update_operations(self, inputs, errors, out, n_samples):
        """:meth:`update` as :class:`~pilc.laws.description.LearningUpdate` operations, or ``None``.

        Parameters
        ----------
        inputs, errors : str
            Buffers holding ``u_k`` and ``e_k``.
        out : str
            The buffer ``u_{k+1}`` is written to (not one of the two).
        n_samples : int
            The trial length.

        Returns
        -------
        (scratch, operations) or None
            The scratch buffers ``((name, channels), ...)`` the operations use
            (names prefixed with ``out``, so two updates can share a store) and the operations.
        """
        return None

    def update(self, u, e):
        """The next trial's input ``u_{k+1}`` from this trial's input and error.

        Parameters
        ----------
        u : ndarray, shape (time, m_u)
            Input applied on trial k (a leading seed axis is allowed).
        e : ndarray, shape (time, m_y)
            Error ``r - y_k`` of trial k.

        Returns
        -------
        ndarray, shape (time, m_u)
        """
        return self._update(*update_arguments(u, e, self.n_inputs, self.n_outputs))

    def _update(self, u, e):
        raise NotImplementedError

    def lifted_update(self, n_samples):
        """``(M_u, M_e)`` with ``vec(u_{k+1}) = M_u vec(u_k) + M_e vec(e_k)``, time-major stacking."""
        raise NotImplementedError
