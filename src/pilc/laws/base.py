"""The protocol every ILC law in pilc follows, and the base of the laws linear along the trial.

One object serves simulation and hardware alike::

    law.start_trial()
    for p in range(T):
        u = law.step(y_measured, r[p])   # one sample: output in, input out
        apply(u)
    law.end_trial()                      # learn for the next trial

A law never sees the plant: it gets its design model at construction, and
then only the reference and the measured output.

Two kinds of law:

* :class:`ILCLaw` - any law. Subclass it, call ``super().__init__(m_u, m_y)``
  and implement ``_start_trial()``, ``_step(p, y, r) -> u``,
  ``_end_trial(n_samples)`` and ``_reset()``. :func:`pilc.simulate_trials`
  runs such a law sample by sample through the step protocol. Laws that are
  not linear (a constrained law solving a QP each sample, a user's custom
  law) are of this kind.
* :class:`LinearILCLaw` - a law that is linear along the trial. It describes
  each trial as data (:class:`~pilc.laws.description.TrialPlan`: an LTI
  controller, this trial's feedforward, an optional watchdog) and learns from
  a :class:`~pilc.laws.description.TrialRecord` between trials. Subclasses
  implement ``_plan(n_samples)``, ``_learn(record)`` and ``_reset()``; the
  step protocol is implemented here from the same matrices, and the engine
  (:func:`pilc.simulate_trials`) runs whole trials of it in one compiled
  kernel.

The base class validates every sample (shape, NaN/inf), enforces the call
order and keeps the trial length fixed from the first completed trial on.
"""

import math

import numpy as np

from pilc._validation import as_int, as_sample
from pilc.errors import PilcTypeError, PilcUsageError, PilcValueError
from pilc.laws.description import TrialRecord

__all__ = ["ILCLaw", "LinearILCLaw"]


def _copy_learned(value, name="learned value"):
    """A copy of one learned attribute: ``None``, a bool, a number or a float array."""
    if value is None or isinstance(value, (bool, np.bool_)):
        return None if value is None else bool(value)
    if isinstance(value, (int, float, np.integer, np.floating)):
        return value.item() if isinstance(value, np.generic) else value
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PilcTypeError(f"{name} must be None, a bool, a number or a real array, got {type(value).__name__}") from exc


def _same_description(a, b, rtol=1e-9):
    """Whether two :meth:`ILCLaw.describe` results agree (numbers to ``rtol``: another machine rounds differently)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return set(a) == set(b) and all(_same_description(a[key], b[key], rtol) for key in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same_description(x, y, rtol) for x, y in zip(a, b))
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) and not isinstance(b, bool):
        return a == b or (a != a and b != b) or abs(a - b) <= rtol * max(abs(a), abs(b))
    return a == b


def _is_clean(value, n_channels):
    """Whether ``value`` is already a float64 array of ``n_channels`` (the fast path of ``step``)."""
    return type(value) is np.ndarray and value.shape == (n_channels,) and value.dtype == np.float64


def jsonable(value):
    """``value`` with numpy arrays and scalars, tuples and pilc design objects as plain JSON types."""
    if isinstance(value, dict):
        return {str(key): jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(item) for item in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "describe"):
        return jsonable(value.describe())
    return repr(value)


class ILCLaw:
    """Base class of pilc's ILC laws (the step protocol).

    Parameters
    ----------
    n_inputs : int
        Number of plant inputs ``m_u`` the law produces.
    n_outputs : int
        Number of measured outputs ``m_y`` (and reference channels).

    Attributes
    ----------
    trials_completed : int
        Number of trials ended since construction or the last :meth:`reset`.
    trial_length : int or None
        Samples per trial, fixed by the first completed trial.
    """

    _described = ()
    """Attribute names :meth:`describe` reports (each class adds its own)."""

    _learned = ()
    """Attribute names holding what the law has learned (each class adds its own): saved by :meth:`state`."""

    STATE_VERSION = 1
    """Version of the dict :meth:`state` returns."""

    def __init__(self, n_inputs, n_outputs):
        self.n_inputs = int(n_inputs)
        self.n_outputs = int(n_outputs)
        self.trials_completed = 0
        self.trial_length = None
        self._in_trial = False
        self._sample = 0

    def describe(self):
        """The law and its parameters as JSON types: ``{"law": class name, parameter: value, ...}``.

        Stored with every result (``metadata`` of :class:`pilc.TrialResult`), so a
        saved run says which law produced it. A law's parameters do not
        change after construction, so the description is computed once.
        """
        cached = self.__dict__.get("_description")
        if cached is None:
            names = []
            for cls in reversed(type(self).__mro__):
                names += [name for name in cls.__dict__.get("_described", ()) if name not in names]
            cached = {"law": type(self).__name__, **{name: jsonable(getattr(self, name)) for name in names}}
            self.__dict__["_description"] = cached
        return dict(cached)

    def _learned_names(self):
        names = []
        for cls in reversed(type(self).__mro__):
            names += [name for name in cls.__dict__.get("_learned", ()) if name not in names]
        return names

    def state(self):
        """What the law has learned so far, as data, for :meth:`load_state` (e.g. to resume a campaign).

        Returns
        -------
        dict
            ``state_version``, ``law`` (class name), ``description``
            (:meth:`describe`), ``trials_completed``, ``trial_length`` and
            ``learned``: ``{attribute: ndarray, number, bool or None}``, the
            attributes the law's classes name in ``_learned`` (copies).
        """
        if self._in_trial:
            raise PilcUsageError("state() called inside a trial; call end_trial() or abort_trial() first")
        learned = {name: _copy_learned(getattr(self, name)) for name in self._learned_names()}
        return {"state_version": self.STATE_VERSION, "law": type(self).__name__, "description": self.describe(),
                "trials_completed": self.trials_completed, "trial_length": self.trial_length, "learned": learned}

    def load_state(self, state):
        """Continue from a :meth:`state` of a law of the same class and parameters.

        After it the law behaves exactly as the law whose state it was, from
        the trial after the one that state followed.

        Parameters
        ----------
        state : dict
            As returned by :meth:`state`.
        """
        if not isinstance(state, dict):
            raise PilcTypeError(f"state must be a dict from ILCLaw.state(), got {type(state).__name__}")
        if self._in_trial:
            raise PilcUsageError("load_state() called inside a trial; call end_trial() or abort_trial() first")
        missing = {"state_version", "law", "trials_completed", "trial_length", "learned"} - set(state)
        if missing:
            raise PilcValueError(f"state lacks {sorted(missing)}; it must come from ILCLaw.state()")
        if state["state_version"] != self.STATE_VERSION:
            raise PilcValueError(f"state has state_version {state['state_version']!r}; this pilc reads "
                                 f"{self.STATE_VERSION}")
        if state["law"] != type(self).__name__:
            raise PilcValueError(f"state is of a {state['law']!r} law, not of this {type(self).__name__}")
        if "description" in state and not _same_description(state["description"], self.describe()):
            raise PilcValueError("state was saved by a law with other parameters (its description differs)")
        learned = state["learned"]
        names = self._learned_names()
        if not isinstance(learned, dict) or set(learned) != set(names):
            got = sorted(learned) if isinstance(learned, dict) else learned
            raise PilcValueError(f"state['learned'] must hold exactly {sorted(names)}, got {got!r}")
        trial_length = state["trial_length"]
        if trial_length is not None:
            trial_length = as_int(trial_length, "state['trial_length']", 1)
        trials = as_int(state["trials_completed"], "state['trials_completed']", 0)
        values = {name: _copy_learned(learned[name], f"state['learned'][{name!r}]") for name in names}
        self.trials_completed, self.trial_length = trials, trial_length
        self._in_trial, self._sample = False, 0
        for name, value in values.items():
            setattr(self, name, value)

    def reset(self):
        """Forget everything learnt; the next trial is a first trial."""
        self.trials_completed = 0
        self.trial_length = None
        self._in_trial = False
        self._sample = 0
        self._reset()

    def start_trial(self):
        """Begin a trial (the plant has been reset to its initial state)."""
        if self._in_trial:
            raise PilcUsageError("start_trial() called inside a trial; call end_trial() first")
        self._in_trial = True
        self._sample = 0
        self._start_trial()

    def step(self, y, r):
        """Return the plant input ``u(p)`` for one sample.

        Parameters
        ----------
        y : array_like, shape (m_y,)
            Measured output at sample ``p``.
        r : array_like, shape (m_y,)
            Reference at sample ``p``.

        Returns
        -------
        ndarray, shape (m_u,)
        """
        if not self._in_trial:
            raise PilcUsageError("step() called outside a trial; call start_trial() first")
        if self.trial_length is not None and self._sample >= self.trial_length:
            self._require_length(self._sample + 1)
        if not (_is_clean(y, self.n_outputs) and _is_clean(r, self.n_outputs) and math.isfinite(y @ y + r @ r)):
            y = as_sample(y, "y (measured output)", self.n_outputs)
            r = as_sample(r, "r (reference)", self.n_outputs)
        u = self._step(self._sample, y, r)
        self._sample += 1
        return u

    def _require_length(self, n_samples):
        if self.trial_length is None or n_samples == self.trial_length:
            return
        if n_samples > self.trial_length:
            found = f"reference is longer than the {self.trial_length} samples of earlier trials"
        else:
            found = f"reference has {n_samples} samples but earlier trials had {self.trial_length}"
        raise PilcValueError(f"{found}; the trial length must not change between trials")

    def end_trial(self):
        """End the trial and store what the next trial learns from."""
        if not self._in_trial:
            raise PilcUsageError("end_trial() called outside a trial; call start_trial() first")
        n_samples = self._sample
        if n_samples == 0:
            raise PilcUsageError("end_trial() called before any step()")
        self._in_trial = False
        self._require_length(n_samples)
        self._end_trial(n_samples)
        self.trial_length = n_samples
        self.trials_completed += 1

    def abort_trial(self):
        """Discard the trial in progress: nothing is learned from it, the next trial starts afresh.

        For a trial that cannot be completed (the loop diverged, a fault on a
        machine). Does nothing outside a trial.
        """
        self._in_trial = False
        self._sample = 0

    def _reset(self):
        raise NotImplementedError

    def _start_trial(self):
        raise NotImplementedError

    def _step(self, p, y, r):
        raise NotImplementedError

    def _end_trial(self, n_samples):
        raise NotImplementedError


class LinearILCLaw(ILCLaw):
    """A law linear along the trial: a :class:`~pilc.laws.description.TrialPlan` per trial.

    Parameters
    ----------
    n_inputs, n_outputs : int
        ``m_u`` and ``m_y``, as for :class:`ILCLaw`.

    Subclasses implement:

    * ``_plan(n_samples)`` - the plan of the coming trial (``n_samples`` is
      ``None`` on a first trial run through the step API, whose length is not
      known yet);
    * ``_learn(record)`` - the update between trials from a complete
      :class:`~pilc.laws.description.TrialRecord`. With ``batchable = True``
      it must accept records with a leading seed axis (the engine then runs
      several noise seeds of one law at once, :func:`pilc.simulate_seeds`);
    * ``_reset()``.

    The step protocol below multiplies the controller's
    :attr:`~pilc.laws.description.LTIController.step_matrix` with
    ``[z; y; r; f(p)]`` once per sample, so a step costs one matrix-vector
    product; the engine uses the same matrices.
    """

    batchable = True
    """Whether ``_learn`` accepts records with a leading seed axis."""

    def trial_plan(self, n_samples=None):
        """The :class:`~pilc.laws.description.TrialPlan` of the coming trial.

        Parameters
        ----------
        n_samples : int, optional
            Length of the coming trial, when known.
        """
        if n_samples is not None:
            self._require_length(n_samples)
        return self._plan(n_samples)

    def learning_update(self, n_samples):
        """The coming trials' plan and the update between them as data, or ``None`` (the default).

        A law whose plan stays the same from trial to trial (only its
        feedforward changes) and whose update is linear in the recorded
        signals returns a :class:`~pilc.laws.description.LearningUpdate`:
        the engine then runs all remaining trials, learning included, in one
        compiled call (:func:`pilc.simulate_trials`) and writes the learned
        state back with :meth:`finish_campaign`. ``None`` (a non-linear
        step, an estimator that refits, a trial that differs from the next)
        runs the coming trial through :meth:`trial_plan` and
        :meth:`complete_trial`, and asks again before the next one.

        Parameters
        ----------
        n_samples : int
            Length of the coming trials.
        """
        self._require_length(n_samples)
        return self._learning_update(n_samples)

    def _learning_update(self, n_samples):
        return None

    def finish_campaign(self, learned, n_updates, n_samples):
        """Take the learned state after ``n_updates`` updates run outside Python (:meth:`learning_update`).

        Parameters
        ----------
        learned : dict
            ``attribute -> array`` of the update's state buffers, ``(time, channels)`` or
            ``(seed, time, channels)``.
        n_updates : int
            Trials learnt from.
        n_samples : int
            Their length.
        """
        if n_updates <= 0:
            return
        for name, value in learned.items():
            setattr(self, name, value)
        self.trial_length = n_samples
        self.trials_completed += n_updates

    def complete_trial(self, record):
        """Learn from a trial run outside the step API (the engine, or logged data).

        Parameters
        ----------
        record : TrialRecord
            The complete trial.
        """
        if self._in_trial:
            raise PilcUsageError("complete_trial() called inside a step-API trial; call end_trial() instead")
        if not isinstance(record, TrialRecord):
            raise PilcTypeError(f"record must be a pilc TrialRecord, got {type(record).__name__}")
        if record.outputs.shape[-1] != self.n_outputs or record.inputs.shape[-1] != self.n_inputs:
            raise PilcValueError(
                f"record has {record.outputs.shape[-1]} output(s) and {record.inputs.shape[-1]} input(s); "
                f"this law has {self.n_outputs} and {self.n_inputs}"
            )
        n_samples = record.n_samples
        self._require_length(n_samples)
        self._learn(record)
        self.trial_length = n_samples
        self.trials_completed += 1

    # Step protocol from the plan's matrices --------------------------------
    def _start_trial(self):
        plan = self.trial_plan(self.trial_length)
        controller = plan.controller
        if controller.n_inputs != self.n_inputs or controller.n_outputs != self.n_outputs:
            raise PilcValueError("the law's controller does not match its numbers of inputs and outputs")
        self._active_plan = plan
        self._step_matrix = controller.step_matrix
        self._n_state = controller.n_states
        self._n_out = self.n_inputs + controller.n_signals
        self._work = np.zeros(self._step_matrix.shape[1])
        self._result = np.empty(self._step_matrix.shape[0])
        feedforward = plan.feedforward
        self._feedforward = None if feedforward is None else np.asarray(feedforward, dtype=float)
        capacity = self.trial_length or (1024 if feedforward is None else self._feedforward.shape[0])
        self._log_inputs = np.empty((capacity, self._work.size - self._n_state))
        self._log_outputs = np.empty((capacity, self._n_out))
        self._tripped_at = -1

    def _step(self, p, y, r):
        n_c, m_y = self._n_state, self.n_outputs
        work = self._work
        work[n_c : n_c + m_y] = y
        work[n_c + m_y : n_c + 2 * m_y] = r
        if self._feedforward is not None:
            if p >= self._feedforward.shape[0]:
                raise PilcValueError(
                    f"the trial is longer than the {self._feedforward.shape[0]} samples of this trial's feedforward"
                )
            work[n_c + 2 * m_y :] = self._feedforward[p]
        out = np.dot(self._step_matrix, work, out=self._result)
        work[:n_c] = out[self._n_out :]
        if p >= self._log_inputs.shape[0]:
            self._log_inputs = np.concatenate([self._log_inputs, np.empty_like(self._log_inputs)])
            self._log_outputs = np.concatenate([self._log_outputs, np.empty_like(self._log_outputs)])
        self._log_inputs[p] = work[n_c:]
        self._log_outputs[p] = out[: self._n_out]
        u = out[: self.n_inputs].copy()
        watchdog = self._active_plan.watchdog
        if watchdog is not None:
            if self._tripped_at < 0 and watchdog.tripped(y, r):
                self._tripped_at = p
            if self._tripped_at >= 0:
                u = watchdog.fallback_input(p, r, self.n_inputs)
                self._log_outputs[p, : self.n_inputs] = u
        return u

    def _end_trial(self, n_samples):
        m_y, m_u = self.n_outputs, self.n_inputs
        inputs, outputs = self._log_inputs[:n_samples], self._log_outputs[:n_samples]
        record = TrialRecord.trusted(
            outputs=inputs[:, :m_y].copy(),
            reference=inputs[:, m_y : 2 * m_y].copy(),
            inputs=outputs[:, :m_u].copy(),
            signals=outputs[:, m_u:].copy(),
            tripped_at=self._tripped_at,
        )
        self._learn(record)

    def _plan(self, n_samples):
        raise NotImplementedError

    def _learn(self, record):
        raise NotImplementedError
