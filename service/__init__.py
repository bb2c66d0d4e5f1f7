"""The planner as a zenoh service, and the operator's client.

Modules, one job each:

- :mod:`service.config`: service settings and the zenoh session configurations;
- :mod:`service.protocol`: key expressions, the error schema, plan templates (the id spliced
  into a cached plan);
- :mod:`service.cache`: the plan cache (LRU, bounded in entries and bytes);
- :mod:`service.workers`: the pool of planner processes with a bounded queue and per-request
  time limits;
- :mod:`service.server`: the queryables, health, liveliness, logging and shutdown;
- :mod:`service.routing`: the live instances (liveliness tokens) and one query to one of them;
- :mod:`service.election`: which instance serves the shared step and gait keys;
- :mod:`service.forwarder`: that instance's forwarding of each request to one instance;
- :mod:`service.router`: ``centaurob router``, a zenoh router for several hosts;
- :mod:`service.client`: a small client for the three queryables;
- :mod:`service.cli`: ``centaurob serve``, ``router`` and ``request``;
- :mod:`service.testing`: fake planners and a service subprocess for tests and benchmarks;
- :mod:`service.demo`: ``make demo``.

Configuration files: ``zenoh-auth.json5`` (the service with user/password authentication and
access control), ``zenoh-users.txt`` (its users), ``zenoh-operator.json5`` (the operator's
client).

See ``docs/service.md``.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
