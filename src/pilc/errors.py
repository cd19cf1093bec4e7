"""Exceptions and warnings raised by pilc.

Every error pilc raises on bad input is a subclass of :class:`PilcError` and
also of the matching built-in (``ValueError`` or ``TypeError``), so callers can
catch either.
"""

__all__ = [
    "PilcError",
    "PilcValueError",
    "PilcTypeError",
    "NotStabilisableError",
    "PilcUsageError",
    "DivergenceError",
    "InfeasibleError",
    "PilcFileError",


    "PlantNotAnsweringError",
    "PlantProtocolError",
    "PilcWarning",
    "PoleRadiusWarning",
    "LiftedMemoryWarning",
]


class PilcError(Exception):
    """Base class of every exception raised by pilc."""


class PilcValueError(PilcError, ValueError):
    """A parameter has the right type but a value pilc does not allow."""


class PilcTypeError(PilcError, TypeError):
    """A parameter has a type pilc does not accept."""


class NotStabilisableError(PilcValueError):
    """A Riccati equation has no stabilising solution (Sec. 4, eqs. 27, 36).

    Raised instead of a bare ``numpy.linalg.LinAlgError``; the message names
    the pair that is not stabilisable (or detectable) and the offending mode.
    """


class PilcUsageError(PilcError, RuntimeError):
    """A law's step API was called out of order (e.g. ``step`` outside a trial)."""


class DivergenceError(PilcError, ArithmeticError):
    """A simulation produced a non-finite signal; the run is stopped, not returned."""


class InfeasibleError(PilcError, ArithmeticError):
    """A constrained law's QP has no solution (with ``on_infeasible="raise"``)."""


class PilcFileError(PilcError, OSError):
    """A file or folder pilc was asked to read or write cannot be used (missing, not a folder, not writable)."""


class PlantNotAnsweringError(PilcError, TimeoutError):
    """A plant (:mod:`pilc.machine`) gave no reply within its timeout, resends included."""


class PlantProtocolError(PilcError, RuntimeError):
    """A plant (:mod:`pilc.machine`) refused a request or answered with a malformed message."""


class PilcWarning(UserWarning):
    """Base class of every warning emitted by pilc."""


class PoleRadiusWarning(PilcWarning):
    """The designed closed loop does not reach the prescribed pole radius.

    Finite Laguerre order ``N`` and prediction horizon ``Np`` only approximate
    the Riccati gain of eq. (36); when the achieved spectral radius of
    ``A - B K_mpc`` exceeds ``pole_radius`` this warning says by how much.
    """


class LiftedMemoryWarning(PilcWarning):
    """A method whose memory grows as ``T^2`` (lifted matrices) will need a lot of it.

    Above pilc's memory budget (8 GiB) pilc refuses instead; the
    message names an alternative (for norm-optimal ILC, ``method="riccati"``).
    """
