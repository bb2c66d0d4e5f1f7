"""The health report of a service instance (the ``health`` keys' answer)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from service.server import PlannerService

__all__ = ["health_report"]


def health_report(service: PlannerService) -> dict[str, Any]:
    """``{"status", "version", "model", "uptime_s", "in_flight", "queued", "served",
    "errors"}`` plus ``instance``, ``workers`` and ``cache`` figures.

    ``status``: ``starting`` (workers still building their planners), ``ok``, ``busy``
    (a new request would be refused), ``degraded`` (a worker could not build its
    planner; every request gets ``internal``), ``stopping``. ``leader``: whether this
    instance serves the shared step and gait keys; ``load``: what the leader balances on
    (``queued``, ``busy_workers``, ``workers``, ``compiled``: every ready worker plans on
    compiled functions). ``memory``: the workers' pids and resident memory [MB], how many
    were recycled past their budget, and the budgets. ``compile`` (running,
    finished, failed) while or after the compiled functions are built in the background.
    """
    from planner import __version__

    state = service.state
    if state == "ok" and service.pool.failures:
        state = "degraded"
    elif state == "ok" and service.pool.full:
        state = "busy"
    out: dict[str, Any] = {
        "status": state,
        "version": __version__,
        "model": {"name": service.model.name, "sha256": service.model.sha256},
        "uptime_s": round(time.monotonic() - service.started_at, 3),
        "in_flight": service.pool.in_flight,
        "queued": service.pool.queued,
        "served": service.served,
        "errors": service.errors,
        "instance": service.instance_id,
        "leader": bool(service.election is not None and service.election.leader),
        "load": {"queued": service.pool.queued, "busy_workers": service.pool.in_flight, "workers": service.pool.size,
                 "compiled": service.pool.compiled},
        "workers": {"total": service.pool.size, "ready": service.pool.ready, "replaced": service.pool.replaced},
        # the workers' memory and its budgets (docs/service.md, *Memory*)
        "memory": {"worker_pids": service.pool.worker_pids(), "worker_rss_mb": service.pool.worker_rss_mb(),
                   "recycled": service.pool.recycled, "max_rss_mb": service.pool.max_rss_mb,
                   "max_requests": service.pool.max_requests},
        "cache": {"entries": len(service.cache), "hits": service.cache.hits, "bytes": service.cache.nbytes},
    }
    if service.pool.failures:
        out["failures"] = service.pool.failures
    if service.compile_status is not None:  # the background build of the compiled functions
        out["compile"] = service.compile_status
    return out
