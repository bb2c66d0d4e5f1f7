"""Exceptions raised by the planner.

One base class, :class:`PlannerError`; subclasses carry what went wrong (which key, which
limit, which limb, when) so that callers can map them onto the error schema
``centaurob.error/1`` without parsing messages.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PlannerError", "ModelError", "SingularConfigurationError"]


class PlannerError(Exception):
    """Base class of every error the planner raises on purpose.

    Parameters
    ----------
    message
        Human-readable description.
    details
        Machine-readable details (field, limit, limb, time, ...), copied into the ``details``
        member of an error reply.
    """

    code = "internal"

    def __init__(self, message: str, **details: Any) -> None:
        super().__init__(message)
        self.message = message
        self.details: dict[str, Any] = details


class ModelError(PlannerError, ValueError):
    """A robot description file is invalid.

    It is a :class:`ValueError` (the public contract of :func:`planner.model.load`), and its
    ``key`` names the offending entry, e.g. ``legs[id=2].foot.inertia``.
    """

    code = "invalid_request"

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"model key '{key}': {problem}", key=key)
        self.key = key


class SingularConfigurationError(PlannerError):
    """A Jacobian needed by a computation is singular (or numerically so) at some sample."""

    code = "infeasible"
