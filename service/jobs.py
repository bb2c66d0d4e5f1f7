"""What the service hands a worker and gets back: a :class:`Job` and its :class:`Outcome`."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from planner.errors import ErrorCode

__all__ = ["Job", "Outcome"]


@dataclass
class Outcome:
    """How a job ended.

    ``ok`` with a plan ``template`` (JSON bytes, see :func:`service.protocol.make_template`),
    or an error ``code`` (contract codes) with ``message`` and ``details``. ``solve_s`` is the
    time the worker spent on it [s]; ``cacheable`` says whether the answer depends only on the
    request (a plan, ``infeasible``, ``invalid_request``).
    """

    ok: bool
    template: bytes = b""
    code: ErrorCode | str = ""
    message: str = ""
    details: dict[str, Any] = field(default_factory=dict)
    solve_s: float | None = None
    worker: int | None = None

    @property
    def cacheable(self) -> bool:
        return self.ok or self.code in (ErrorCode.INFEASIBLE, ErrorCode.INVALID_REQUEST)


@dataclass
class Job:
    """A normalised request (without id) for ``op`` (``step`` or ``gait``)."""

    op: str
    request: dict[str, Any]
    on_done: Callable[[Job, Outcome], None]
    submitted: float = field(default_factory=time.monotonic)
    started: float | None = None
    context: Any = None  #: the caller's (the service keeps the waiting queries here)
    #: whether the job holds an admission of the pool (a gait's windows and join do not: the
    #: gait holds one, :meth:`WorkerPool.reserve`)
    counted: bool = True
