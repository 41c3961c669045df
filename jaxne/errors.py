"""The project's own error types.

Every check that rejects user input raises a subclass of :class:`JaxneError`, whose
message names the argument, the offending shape or value, and the fix. Catch
``JaxneError`` to handle any of them; each also derives from the built-in type a
caller would expect (``ValueError`` for bad values, ``RuntimeError`` for solver faults).
"""

from __future__ import annotations

from typing import NoReturn


class JaxneError(Exception):
    """Base class of every error raised by jaxne on purpose."""


class ValidationError(JaxneError, ValueError):
    """An argument has the wrong shape, type or value."""


class GraphError(ValidationError):
    """A communication graph breaks Assumption 4 (connectivity) or is malformed."""


class InfeasibleError(ValidationError):
    """The constraints admit no point, or no strictly feasible one (Assumption 3)."""


class NotMonotoneError(JaxneError, ValueError):
    """The game's pseudo-gradient is not monotone, so the convex KKT programme does not apply."""


class NoEquilibriumError(JaxneError, ValueError):
    """The game has no NE although its constraints are feasible (it is unbounded)."""


class SolverError(JaxneError, RuntimeError):
    """A numerical solver failed, stalled or reported an inaccurate solution."""


class AccuracyWarning(UserWarning):
    """A solver reported an inaccurate solution; the message carries the certificate's numbers."""


def fail(argument: str, problem: str, fix: str, cls: type[JaxneError] = ValidationError) -> NoReturn:
    """Raise ``cls`` with the project's message layout: ``argument: problem. Fix: fix.``"""
    raise cls(f"{argument}: {problem}. Fix: {fix}.")

__all__ = ["AccuracyWarning", "GraphError", "InfeasibleError", "JaxneError", "NoEquilibriumError",
           "NotMonotoneError", "SolverError", "ValidationError"]
