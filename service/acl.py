"""The zenoh router configuration for several named planner instances behind one router.

``centaurob cluster-config --instance NAME ...`` writes it (:func:`render_cluster_config`);
``service/zenoh-cluster.json5`` is its output for :data:`DEFAULT_INSTANCES`
(``tests/test_service_auth_cluster.py`` checks that, and runs it). The router authenticates
every session (user/password, the dictionary ``zenoh-users.txt``) and enforces the policy on
its faces; the instances (``service/zenoh-instance.json5``, user ``planner``) and the clients
are zenoh clients of the router. Each instance serves its own keys ``<prefix>/@NAME/...``,
a zenoh verbatim chunk that no wildcard matches, so the policy lists every instance by name:

- ``planner``: queryables, queries and replies on the shared ``step``, ``gait``, ``health``
  and on every listed instance's ``@NAME/**`` (the leader forwards, every instance asks the
  others' health and ``has``); its liveliness token only as ``alive/NAME`` of a listed name
  (an instance with another name is seen by no other, so it is given no requests);
  liveliness subscribers and queries on ``alive/**``;
- ``operator``: queries (and their replies) on the shared ``step``, ``gait``, ``health`` and
  on each instance's ``@NAME/health`` (``request health --instance`` and ``--all``), never on
  an instance's own ``step``, ``gait``, ``window`` or ``has``; liveliness queries and
  subscribers on ``alive/**``, and the tokens sent to it. It may declare neither a queryable
  nor a token, so it can neither answer other clients' requests nor pose as an instance;
- ``monitor``: the same, without ``step`` and ``gait``.

Whoever has the ``planner`` password can serve the shared keys: an unlisted instance whose
name sorts before every listed one elects itself leader (it sees the others, they do not
see it) and declares them too, and requests are then planned twice. The password is what
keeps instances out, the names only scope what a listed one is seen as.
"""

from __future__ import annotations

import json
from typing import Any

from service.protocol import validate_instance_id

__all__ = ["DEFAULT_INSTANCES", "cluster_policy", "cluster_config", "render_cluster_config"]

#: the instance names of the shipped ``service/zenoh-cluster.json5``
DEFAULT_INSTANCES = ("planner-1", "planner-2", "planner-3")

_BOTH = ["ingress", "egress"]

_HEADER = """\
// zenoh configuration of a router for several planner instances on one prefix, with
// user/password authentication and access control (docs/service.md, "Access control").
// Written by: centaurob cluster-config{args}
// Instances: {names} (centaurob serve --instance NAME); prefix {prefix}.
//
//     centaurob router --config service/zenoh-cluster.json5
//     centaurob serve --config service/zenoh-instance.json5 --instance planner-1   # each instance
//     centaurob request step --kind straight --length 0.3 --zenoh-config service/zenoh-operator.json5
//
// The router enforces the policy on every session connected to it. "planner" (the instances)
// may serve and query the shared keys and every listed instance's own keys @NAME/**, and
// declare its liveliness token only as alive/NAME of a listed name (an instance with another
// name is seen by no other, so it is given no requests); "operator" may query step, gait,
// health and each instance's @NAME/health, never an instance's own step, gait, window or has,
// and may declare no queryable and no token; "monitor" only health (shared and @NAME/health)
// and the liveliness tokens. An instance with a new name needs a new configuration (@NAME is
// a verbatim chunk: no wildcard matches it). Keep the planner password to the instances: an
// unlisted instance with it whose name sorts first would elect itself and serve step too.
//
// CHANGE THE PASSWORDS before using this outside a test bench: edit zenoh-users.txt (one
// user:password a line, the dictionary below, relative to this file) and the clients'
// configurations. User/password authentication does not encrypt: add TLS across hosts.
"""


def _rule(rule_id: str, messages: list[str], keys: list[str], flows: list[str] | None = None) -> dict[str, Any]:
    return {"id": rule_id, "permission": "allow", "flows": list(flows or _BOTH), "messages": list(messages),
            "key_exprs": list(keys)}


def cluster_policy(instances: list[str] | tuple[str, ...], prefix: str = "centaurob/planner") -> dict[str, Any]:
    """The ``access_control`` section for the named instances on ``prefix``.

    Parameters
    ----------
    instances
        The instance names (``centaurob serve --instance NAME``), at least one.
    prefix
        The service's key prefix.

    Returns
    -------
    dict
        zenoh's ``access_control`` configuration: default deny, rules for the users
        ``planner`` (the instances), ``operator`` and ``monitor`` (module docstring).

    Raises
    ------
    ValueError
        No instance, a name repeated, or a name that is not a valid instance id.
    """
    names = list(instances)
    if not names:
        raise ValueError("at least one instance name is needed")
    if len(set(names)) != len(names):
        raise ValueError(f"an instance name is repeated: {names}")
    for name in names:
        validate_instance_id(name)
    shared = [f"{prefix}/step", f"{prefix}/gait"]
    health = [f"{prefix}/health"] + [f"{prefix}/@{n}/health" for n in names]
    own = [f"{prefix}/@{n}/**" for n in names]
    alive = [f"{prefix}/alive/**"]
    serve = ["query", "reply", "declare_queryable"]
    watch = ["liveliness_query", "declare_liveliness_subscriber"]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            _rule("instances serve", serve, shared + [f"{prefix}/health"] + own),
            _rule("instances watch", watch, alive),
            _rule("instances live", ["liveliness_token"], [f"{prefix}/alive/{n}" for n in names]),
            _rule("plan", ["query", "reply"], shared + health),
            _rule("read health", ["query", "reply"], health),
            _rule("watch", watch, alive),
            _rule("see instances", ["liveliness_token"], alive, flows=["egress"]),
        ],
        "subjects": [
            {"id": "instances", "usernames": ["planner"]},
            {"id": "operators", "usernames": ["operator"]},
            {"id": "monitors", "usernames": ["monitor"]},
        ],
        "policies": [
            {"rules": ["instances serve", "instances watch", "instances live"], "subjects": ["instances"]},
            {"rules": ["plan", "watch", "see instances"], "subjects": ["operators"]},
            {"rules": ["read health", "watch", "see instances"], "subjects": ["monitors"]},
        ],
    }


def cluster_config(instances: list[str] | tuple[str, ...], prefix: str = "centaurob/planner",
                   listen: str = "tcp/127.0.0.1:7447", dictionary_file: str = "zenoh-users.txt") -> dict[str, Any]:
    """The router's whole zenoh configuration: router mode, listening on ``listen``, scouting
    off, user/password authentication against ``dictionary_file`` (relative to the
    configuration file) and :func:`cluster_policy`."""
    return {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": dictionary_file}}},
        "access_control": cluster_policy(instances, prefix),
    }


def render_cluster_config(instances: list[str] | tuple[str, ...] = DEFAULT_INSTANCES,
                          prefix: str = "centaurob/planner", listen: str = "tcp/127.0.0.1:7447") -> str:
    """:func:`cluster_config` as the text of a JSON5 file (JSON with a comment header that
    says how it was written)."""
    args = "".join(f" --instance {n}" for n in instances)
    if prefix != "centaurob/planner":
        args += f" --prefix {prefix}"
    if listen != "tcp/127.0.0.1:7447":
        args += f" --listen {listen}"
    header = _HEADER.format(args=args, names=", ".join(instances), prefix=prefix)
    return header + json.dumps(cluster_config(instances, prefix, listen), indent=2) + "\n"
