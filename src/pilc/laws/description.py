"""A law as data: its controller along the trial, this trial's feedforward, what it learns from.

A law that is linear along the trial (:class:`~pilc.laws.base.LinearILCLaw`)
describes the coming trial with a :class:`TrialPlan`:

* an :class:`LTIController` from the measured output ``y``, the reference
  ``r`` and this trial's feedforward ``f`` to the plant input ``u``, which
  also names the internal signals the law needs at the end of the trial;
* the feedforward ``f`` itself (``(time, m_f)``, or ``None`` for zeros);
* optionally a :class:`Watchdog` that replaces ``u`` by a fallback once the
  error leaves a bound.

After the trial it receives a :class:`TrialRecord` (measured outputs,
reference, applied inputs, the named signals) and updates itself. The engine
(:func:`pilc.simulate_trials`) and the step API (``start_trial``, ``step``,
``end_trial``) both use exactly these matrices, so a law behaves the same in
simulation and on hardware.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pilc._content import content_key
from pilc._validation import (
    as_choice,
    as_finite_array,
    as_int,
    as_positive,
    as_real_array,
    as_real_matrix,
    as_signal,
)
from pilc.errors import PilcTypeError, PilcValueError
from pilc.lti.models import DiscreteModel

__all__ = ["LTIController", "TrialPlan", "TrialRecord", "Watchdog", "INJECTIONS", "LearningUpdate", "Product",
           "FilterPass", "TriangularSolve", "RiccatiSweep", "RECORDED"]

INJECTIONS = ("reference", "input")
"""Where a signal enters a closed loop: added to the reference the controller sees, or to the plant input."""


@dataclass(frozen=True, eq=False)
class LTIController:
    r"""A discrete linear controller with a recorded output.

    With ``v = [y; r; f]`` (measured output, reference, feedforward)::

        u_c(p)    = C z(p) + D v(p)
        s(p)      = C_s z(p) + D_s v(p)
        z(p + 1)  = A z(p) + B v(p) + B_u u_c(p)

    ``u_c`` is the controller's output (the plant input unless a watchdog
    overrides it); ``s`` are the signals the law learns from. The term
    ``B_u u_c`` lets a realisation feed its own output back (as the internal
    model's ``1 / D(q^-1)`` does) without repeating ``C`` in ``A``.
    ``z(0) = 0`` on every trial.

    Attributes
    ----------
    A, B, B_u, C, D, C_s, D_s : ndarray
        Shapes ``(n_c, n_c)``, ``(n_c, 2 m_y + m_f)``, ``(n_c, m_u)``,
        ``(m_u, n_c)``, ``(m_u, 2 m_y + m_f)``, ``(n_s, n_c)``,
        ``(n_s, 2 m_y + m_f)``.
    n_outputs : int
        ``m_y``.
    """

    A: np.ndarray
    B: np.ndarray
    B_u: np.ndarray
    C: np.ndarray
    D: np.ndarray
    C_s: np.ndarray
    D_s: np.ndarray
    n_outputs: int

    def __post_init__(self):
        for name in ("A", "B", "B_u", "C", "D", "C_s", "D_s"):
            matrix = np.array(as_real_matrix(getattr(self, name), f"LTIController.{name}"))
            matrix.setflags(write=False)  # shared by law copies; content_key is taken once
            object.__setattr__(self, name, matrix)
        object.__setattr__(self, "n_outputs", as_int(self.n_outputs, "LTIController.n_outputs", 1))
        n_c, m_u = self.A.shape[0], self.C.shape[0]
        n_v = self.B.shape[1]
        expected = {
            "A": (n_c, n_c), "B": (n_c, n_v), "B_u": (n_c, m_u), "C": (m_u, n_c), "D": (m_u, n_v),
            "C_s": (self.C_s.shape[0], n_c), "D_s": (self.C_s.shape[0], n_v),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise PilcValueError(f"LTIController.{name} must have shape {shape}, got {getattr(self, name).shape}")
        if n_v < 2 * self.n_outputs:
            raise PilcValueError("LTIController.B must have at least 2 m_y columns (y and r)")

    @classmethod
    def static(cls, D, n_outputs, n_signals=0):
        """A controller without state: ``u = D v`` (the open-loop laws)."""
        D = as_real_matrix(D, "D")
        n_signals = as_int(n_signals, "n_signals", 0)
        m_u, n_v = D.shape
        return cls(
            np.zeros((0, 0)), np.zeros((0, n_v)), np.zeros((0, m_u)), np.zeros((m_u, 0)), D,
            np.zeros((n_signals, 0)), np.zeros((n_signals, n_v)), n_outputs,
        )

    def __deepcopy__(self, memo):
        # Immutable, so a copied law may share it (and its content_key, taken once).
        return self

    @cached_property
    def content_key(self):
        """Digest of the matrices (read-only, so taken once): the engine's cache key (:mod:`pilc.engine.cache`)."""
        return content_key("controller", self.A, self.B, self.B_u, self.C, self.D, self.C_s, self.D_s,
                           self.n_outputs)

    @property
    def n_states(self):
        """Controller order ``n_c``."""
        return self.A.shape[0]

    @property
    def n_inputs(self):
        """``m_u``, the plant inputs it produces."""
        return self.C.shape[0]

    @property
    def n_feedforward(self):
        """``m_f``, the channels of the feedforward ``f``."""
        return self.B.shape[1] - 2 * self.n_outputs

    @property
    def n_signals(self):
        """``n_s``, the recorded signals."""
        return self.C_s.shape[0]

    @cached_property
    def step_matrix(self):
        """``M`` with ``[u_c; s; z(p+1)] = M [z(p); v(p)]``: one sample as one product (the step API)."""
        top = np.hstack([self.C, self.D])
        signals = np.hstack([self.C_s, self.D_s])
        state = np.hstack([self.A + self.B_u @ self.C, self.B + self.B_u @ self.D])
        return np.ascontiguousarray(np.vstack([top, signals, state]))

    def with_feedforward(self, B_f, D_f):
        """The same controller with the feedforward columns replaced by ``B_f``, ``D_f``."""
        cut = 2 * self.n_outputs
        B = np.hstack([self.B[:, :cut], B_f])
        D = np.hstack([self.D[:, :cut], D_f])
        D_s = np.hstack([self.D_s[:, :cut], np.zeros((self.n_signals, np.shape(B_f)[1]))])
        return LTIController(self.A, B, self.B_u, self.C, D, self.C_s, D_s, self.n_outputs)

    def closed_loop(self, model, injection="reference"):
        """This controller closing the loop around ``model``: a :class:`~pilc.DiscreteModel` from ``w`` to ``y``.

        The feedforward is zero. ``injection="reference"`` adds ``w`` to the
        reference the controller sees (``m_y`` channels); ``"input"`` adds it
        to the model's input behind the controller (``m_u`` channels). The
        state is ``[x_model; z]``.

        Parameters
        ----------
        model : DiscreteModel
            Strictly proper model with ``m_u`` inputs and ``m_y`` outputs.
        injection : {"reference", "input"}
        """
        if injection not in INJECTIONS:
            raise PilcValueError(f"injection must be one of {INJECTIONS}, got {injection!r}")
        m_y = self.n_outputs
        A_p, B_p, C_p = model.A, model.B, model.C
        D_y, D_r = self.D[:, :m_y], self.D[:, m_y : 2 * m_y]
        B_y, B_r = self.B[:, :m_y], self.B[:, m_y : 2 * m_y]
        A = np.block(
            [
                [A_p + B_p @ D_y @ C_p, B_p @ self.C],
                [(B_y + self.B_u @ D_y) @ C_p, self.A + self.B_u @ self.C],
            ]
        )
        if injection == "reference":
            B = np.vstack([B_p @ D_r, B_r + self.B_u @ D_r])
        else:
            B = np.vstack([B_p, np.zeros((self.n_states, B_p.shape[1]))])
        C = np.hstack([C_p, np.zeros((C_p.shape[0], self.n_states))])
        return DiscreteModel(A, B, C, model.dt)


@dataclass(frozen=True)
class Watchdog:
    """Replace the controller's output by ``fallback`` once ``max |r - y| > error_limit``.

    From the first sample at which any channel's error exceeds the limit
    until the end of the trial the plant receives ``fallback(p)``. The
    controller's own state keeps running on its output.

    This is pilc's one watchdog: the step API
    (:meth:`~pilc.laws.base.LinearILCLaw.step`) and the machine runner
    (:attr:`pilc.machine.FaultPolicy.watchdog`) call :meth:`tripped` and
    :meth:`fallback_input`; the compiled kernel
    (:func:`pilc.engine.kernels.closed_loop_trial`) applies the same rule to
    the plan's ``error_limit`` and ``fallback`` in compiled form (both paths
    trip at the same sample, ``tests/test_engine.py``).

    Attributes
    ----------
    error_limit : float
    fallback : None, "reference" or ndarray
        Zeros (``None``), the reference itself (``"reference"``, needs
        ``m_u == m_y``), or a ``(time, m_u)`` array.
    """

    error_limit: float
    fallback: object = None

    def __post_init__(self):
        object.__setattr__(self, "error_limit", as_positive(self.error_limit, "error_limit"))
        fallback = self.fallback
        if isinstance(fallback, str):
            as_choice(fallback, "fallback", ("reference",))
        elif fallback is not None:
            object.__setattr__(self, "fallback", as_finite_array(fallback, "fallback", (None, None),
                                                                  'None, "reference" or a (time, m_u) array'))

    def tripped(self, y, r):
        """Whether the error of one sample leaves the bound: ``max_i |r_i - y_i| > error_limit``.

        Parameters
        ----------
        y, r : ndarray, shape (m_y,)
            The measured output and the reference at the sample.
        """
        return bool(np.max(np.abs(r - y)) > self.error_limit)

    def fallback_input(self, p, r, n_inputs):
        """The plant input ``fallback(p)`` once tripped, shape ``(n_inputs,)`` (``r``: the sample's reference)."""
        return fallback_input(self.fallback, p, r, n_inputs)


def fallback_input(fallback, p, r, n_inputs):
    """A fallback input at sample ``p``: zeros (``None``), the reference ``r`` (``"reference"``) or ``fallback[p]``.

    The one reading of a fallback, for :class:`Watchdog` and for the machine
    runner's fault actions (:class:`pilc.machine.FaultPolicy`).
    """
    if fallback is None:
        return np.zeros(n_inputs)
    if isinstance(fallback, str):
        return np.array(r, dtype=float)
    return np.array(fallback[p], dtype=float)


@dataclass(frozen=True)
class TrialPlan:
    """What a linear law does on the coming trial.

    Attributes
    ----------
    controller : LTIController
    feedforward : ndarray or None
        ``f``, ``(time, m_f)`` (a leading seed axis when the law runs several
        seeds at once), or ``None`` for zeros.
    watchdog : Watchdog or None
    """

    controller: LTIController
    feedforward: object = None
    watchdog: object = None

    def __post_init__(self):
        if not isinstance(self.controller, LTIController):
            raise PilcTypeError(f"controller must be an LTIController, got {type(self.controller).__name__}")
        if self.feedforward is not None:
            feedforward = as_real_array(self.feedforward, "feedforward")
            m_f = self.controller.n_feedforward
            if feedforward.ndim not in (2, 3) or feedforward.shape[-1] != m_f:
                raise PilcValueError(f"feedforward must be shaped (time, {m_f}) (or (seed, time, {m_f})) for this "
                                     f"controller, got {feedforward.shape}")
            object.__setattr__(self, "feedforward", feedforward)
        if self.watchdog is not None and not isinstance(self.watchdog, Watchdog):
            raise PilcTypeError(f"watchdog must be a Watchdog or None, got {type(self.watchdog).__name__}")


class TrialRecord:
    """A complete trial as the law saw it, handed to the law when the trial ends (:meth:`~pilc.laws.base.ILCLaw.end_trial`).

    Arrays are ``(time, channel)``, or ``(seed, time, channel)`` when the
    engine runs several seeds at once.

    Attributes
    ----------
    outputs : ndarray
        Measured outputs ``y_k``.
    reference : ndarray
        ``r``.
    inputs : ndarray
        Plant inputs the law produced (after any watchdog).
    signals : ndarray
        The controller's recorded signals ``s`` (``n_s`` channels).
    tripped_at : int, ndarray or None
        Sample at which the watchdog fired (-1: it did not), per seed.
    """

    __slots__ = ("outputs", "reference", "inputs", "signals", "tripped_at")

    def __init__(self, outputs, reference, inputs, signals, tripped_at=None):
        reference = as_signal(reference, "reference")
        T, m_y = reference.shape
        outputs = as_finite_array(outputs, "outputs", (..., T, m_y), f"shaped (..., {T}, {m_y}) like reference")
        inputs = as_finite_array(inputs, "inputs", (..., T, None), f"shaped (..., {T}, m_u)")
        signals = as_finite_array(signals, "signals", (..., T, None), f"shaped (..., {T}, n_s)")
        if tripped_at is not None:
            tripped_at = np.asarray(as_real_array(tripped_at, "tripped_at"), dtype=int)
        self._set(outputs, reference, inputs, signals, tripped_at)

    def _set(self, outputs, reference, inputs, signals, tripped_at):
        self.outputs = outputs
        self.reference = reference
        self.inputs = inputs
        self.signals = signals
        self.tripped_at = tripped_at

    @classmethod
    def trusted(cls, outputs, reference, inputs, signals, tripped_at=None):
        """A record from arrays the engine or the step API produced itself (not checked again)."""
        record = cls.__new__(cls)
        record._set(outputs, reference, inputs, signals, tripped_at)
        return record

    @property
    def errors(self):
        """``e_k = r - y_k`` (pilc's convention, docs/notes.md, note 1)."""
        return self.reference - self.outputs

    @property
    def n_samples(self):
        """Trial length."""
        return self.outputs.shape[-2]


# The learning update as data ------------------------------------------------------------------------
RECORDED = ("outputs", "reference", "inputs", "signals", "errors")
"""Buffers every learning update can read: a trial's measured outputs, reference, applied inputs, recorded
signals and errors ``r - y`` (:class:`TrialRecord`)."""


def _matrix(value, name):
    """A finite 2-D float copy of ``value`` (:func:`~pilc._validation.as_real_matrix` copies and checks)."""
    return as_real_matrix(value, name)


@dataclass(frozen=True)
class Product:
    """``out(p) = M source(p + shift)`` (``+=`` with ``accumulate``), zero where ``p + shift`` is outside the trial.

    A lifted block-diagonal (``shift = 0``) or block-shift matrix product on
    stacked signals; a sum of them is an FIR filter along the trial.

    Attributes
    ----------
    out, source : str
        Buffer names (different buffers).
    matrix : ndarray, shape (channels of out, channels of source)
    shift : int
        Samples ahead (negative: behind).
    accumulate : bool
    start : int
        The first channel of ``source`` read (``matrix`` reads as many as it has columns).
    """

    kind = "product"
    """What the engine runs (:func:`pilc.engine.packing.pack_update`)."""

    out: str
    source: str
    matrix: np.ndarray
    shift: int = 0
    accumulate: bool = False
    start: int = 0

    def __post_init__(self):
        object.__setattr__(self, "matrix", _matrix(self.matrix, "Product.matrix"))
        object.__setattr__(self, "shift", int(self.shift))
        object.__setattr__(self, "start", as_int(self.start, "Product.start", 0))
        if self.out == self.source:
            raise PilcValueError(f"Product writes {self.out!r} while reading it; use another buffer")


@dataclass(frozen=True)
class FilterPass:
    """``out = lfilter(b, a, source)`` along the trial per channel from zero state, backwards when ``reverse``.

    The recursion of ``scipy.signal.lfilter`` (transposed direct form II)
    with ``a[0] = 1``; a forward and a reverse pass make a zero-phase filter.
    """

    kind = "filter"
    """What the engine runs (:func:`pilc.engine.packing.pack_update`)."""

    out: str
    source: str
    b: np.ndarray
    a: np.ndarray
    reverse: bool = False

    def __post_init__(self):
        b = np.atleast_1d(np.array(self.b, dtype=float))
        a = np.atleast_1d(np.array(self.a, dtype=float))
        if b.ndim != 1 or a.shape != b.shape or a[0] == 0 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise PilcValueError("FilterPass needs finite b and a of the same length with a[0] != 0")
        object.__setattr__(self, "b", b / a[0])
        object.__setattr__(self, "a", a / a[0])


@dataclass(frozen=True)
class TriangularSolve:
    """``out(p) = U^-1 source(p)`` at every sample, ``U`` upper triangular (back substitution)."""

    kind = "triangular"
    """What the engine runs (:func:`pilc.engine.packing.pack_update`)."""

    out: str
    source: str
    matrix: np.ndarray

    def __post_init__(self):
        matrix = _matrix(self.matrix, "TriangularSolve.matrix")
        if matrix.shape[0] != matrix.shape[1] or np.any(np.tril(matrix, -1)) or not np.all(np.diag(matrix)):
            raise PilcValueError("TriangularSolve.matrix must be square upper triangular with a nonzero diagonal")
        object.__setattr__(self, "matrix", matrix)


@dataclass(frozen=True)
class RiccatiSweep:
    """The norm-optimal input change: the backward adjoint and forward passes of :func:`pilc.engine.kernels.riccati_sweep`.

    ``drive`` holds ``e C^T Q`` (``n`` channels), ``step`` holds ``u S``
    (``m_u``); ``gains`` is ``(A, B, K, M_inv, closed_T, K_T)`` as the
    kernel takes them (the time-varying gains of the last samples, the last
    standing for every earlier sample).
    """

    kind = "riccati"
    """What the engine runs (:func:`pilc.engine.packing.pack_update`)."""

    out: str
    drive: str
    step: str
    gains: tuple

    def __post_init__(self):
        arrays = tuple(np.ascontiguousarray(np.array(g, dtype=float)) for g in self.gains)
        if len(arrays) != 6:
            raise PilcValueError("RiccatiSweep.gains must be (A, B, K, M_inv, closed_T, K_T)")
        object.__setattr__(self, "gains", arrays)


OPERATIONS = (Product, FilterPass, TriangularSolve, RiccatiSweep)
"""The operations a :class:`LearningUpdate` is made of."""


@dataclass(frozen=True, eq=False)
class LearningUpdate:
    """A law's whole between-trial update as data, so that the engine runs trials and learning in one compiled call.

    The law's plan is the same on every trial: ``controller`` and
    ``watchdog``, with the feedforward held in the buffer named
    ``feedforward``. After a trial the :data:`RECORDED` buffers hold what
    the law saw and ``operations`` run in order; every buffer is
    ``(time, channels)`` per seed. ``state`` names the law's learned
    attributes (the ``_learned`` names of :class:`pilc.laws.base.ILCLaw`) that are buffers
    kept from trial to trial, with their values before the coming trial
    (``None``: zeros); the engine writes them back to the law after the
    call, so the law is where the per-trial path would have left it.
    ``scratch`` names the other buffers with their channels.

    Attributes
    ----------
    controller : LTIController
    watchdog : Watchdog or None
    feedforward : str
        The state buffer the controller reads as ``f``.
    state : tuple of (str, int, value)
        ``(attribute, channels, value)``, ``value`` an array ``(time, channels)``
        (or ``(seed, time, channels)``), ``None`` for zeros or ``"reference"``
        for the run's reference.
    scratch : tuple of (str, int)
    operations : tuple
        Of :data:`OPERATIONS`.
    finite : tuple of str
        State buffers an update must leave finite (else the law's own
        update would raise): the engine raises the law's error.
    """

    controller: LTIController
    watchdog: object
    feedforward: str
    state: tuple
    scratch: tuple
    operations: tuple
    finite: tuple = ()

    def __post_init__(self):
        if not isinstance(self.controller, LTIController):
            raise PilcTypeError(f"controller must be an LTIController, got {type(self.controller).__name__}")
        if self.watchdog is not None and not isinstance(self.watchdog, Watchdog):
            raise PilcTypeError(f"watchdog must be a Watchdog or None, got {type(self.watchdog).__name__}")
        names = [name for name, _, _ in self.state] + [name for name, _ in self.scratch]
        if len(set(names)) != len(names) or set(names) & set(RECORDED):
            raise PilcValueError(f"LearningUpdate buffer names must be distinct and not {RECORDED}, got {names}")
        if self.feedforward not in [name for name, _, _ in self.state]:
            raise PilcValueError(f"feedforward {self.feedforward!r} must be a state buffer")
        for operation in self.operations:
            if not isinstance(operation, OPERATIONS):
                raise PilcTypeError(f"operations must be of {[op.__name__ for op in OPERATIONS]}, got "
                                    f"{type(operation).__name__}")
