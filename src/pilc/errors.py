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
    "PilcWarning",
    "PoleRadiusWarning",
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


class PilcWarning(UserWarning):
    """Base class of every warning emitted by pilc."""


class PoleRadiusWarning(PilcWarning):
    """The designed closed loop does not reach the prescribed pole radius.

    Finite Laguerre order ``N`` and prediction horizon ``Np`` only approximate
    the Riccati gain of eq. (36); when the achieved spectral radius of
    ``A - B K_mpc`` exceeds ``pole_radius`` this warning says by how much.
    """
