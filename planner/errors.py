"""Exceptions raised by the planner.

One base class, :class:`PlannerError`; subclasses carry what went wrong (which key, which
limit, which limb, when) so that callers can map them onto the error schema
``centaurob.error/1`` without parsing messages. Its ``code`` is one of :class:`ErrorCode`, the
closed vocabulary of the planner, the service and the client.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any

__all__ = ["ErrorCode", "REPLY_CODES", "PlannerError", "ModelError", "SingularConfigurationError"]


class ErrorCode(StrEnum):
    """Every error code the planner, the service and its client use.

    A :class:`~enum.StrEnum`: each member is its string (``ErrorCode.BUSY == "busy"``,
    ``json.dumps`` and f-strings write ``busy``), so the wire format and code that compares
    with plain strings are unchanged.
    """

    #: the request (or a file, or the model) breaks the contract; answered at once
    INVALID_REQUEST = "invalid_request"
    #: no motion within the limits, or the plan fails its own checks
    INFEASIBLE = "infeasible"
    #: the solve ran out of its time (or an instance did not answer in time)
    TIMEOUT = "timeout"
    #: every worker busy and the queue full, or the service is stopping
    BUSY = "busy"
    #: a failure that should not happen (a bug), or a worker process died
    INTERNAL = "internal"
    #: the client got no reply at all; never in a reply (:class:`service.client.NoReply`)
    NO_REPLY = "no_reply"


#: the codes a ``centaurob.error/1`` reply carries (all but the client's :attr:`ErrorCode.NO_REPLY`)
REPLY_CODES: tuple[ErrorCode, ...] = tuple(c for c in ErrorCode if c is not ErrorCode.NO_REPLY)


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

    code: ErrorCode = ErrorCode.INTERNAL

    def __init_subclass__(cls, **kwargs: Any) -> None:
        # the vocabulary is closed: a subclass that names a code outside it fails on import,
        # and a plain string is stored as its member
        super().__init_subclass__(**kwargs)
        cls.code = ErrorCode(cls.code)

    def __init__(self, message: str, **details: Any) -> None:
        super().__init__(message)
        self.message = message
        self.details: dict[str, Any] = details


class ModelError(PlannerError, ValueError):
    """A robot description file is invalid.

    It is a :class:`ValueError` (the public contract of :func:`planner.model.load`), and its
    ``key`` names the offending entry, e.g. ``legs[id=2].foot.inertia``.
    """

    code = ErrorCode.INVALID_REQUEST

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"model key '{key}': {problem}", key=key)
        self.key = key


class SingularConfigurationError(PlannerError):
    """A Jacobian needed by a computation is singular (or numerically so) at some sample."""

    code = ErrorCode.INFEASIBLE
