"""A client of the planner service that uses only zenoh, not this project.

    python examples/zenoh_client.py [--connect tcp/127.0.0.1:7447] [--prefix centaurob/planner]

What any program in any language with a zenoh binding does: open a session, send a query
with a JSON payload on ``<prefix>/step`` or ``<prefix>/gait``, read the reply. A plan comes
as an ``ok`` reply (``centaurob.plan/1``, JSON); a refusal as an ``err`` reply
(``centaurob.error/1``: ``code``, ``message``, ``details``). It asks for the health report,
one step, a gait of two steps, and a step the service must refuse. Start a service first
(``make serve``, or ``centaurob serve``).
"""

from __future__ import annotations

import argparse
import json
import sys

import zenoh


def open_session(endpoint: str) -> zenoh.Session:
    """A client session to one endpoint (no scouting: it works on a machine without a network)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def query(session: zenoh.Session, key: str, payload: dict | None, timeout_s: float) -> tuple[bool, dict]:
    """Send one query; ``(True, plan or report)`` or ``(False, error)``."""
    body = None if payload is None else json.dumps(payload).encode()
    for reply in session.get(key, payload=body, timeout=timeout_s):
        if reply.ok is not None:
            return True, json.loads(reply.ok.payload.to_bytes())
        raw = reply.err.payload.to_bytes()
        try:
            return False, json.loads(raw)
        except ValueError:  # zenoh's own error replies (e.g. its query timeout) are plain text
            return False, {"code": raw.decode("utf-8", "replace"), "message": "", "details": {}}
    raise SystemExit(f"no reply on {key}: is a service running there?")


def describe(plan: dict) -> str:
    t = plan["t"]
    checks = plan["checks"]
    return (f"plan {plan['id']}: {t[-1]:.2f} s, {len(t)} samples at {plan['rate_hz']:g} Hz, "
            f"{len(plan['phases'])} phases, {len(plan['actuators']['names'])} actuator profiles; "
            f"dense check {'ok' if checks['ok'] else 'FAILED'}, smallest length margin "
            f"{1e3 * checks['min_length_margin']:.1f} mm, largest force {checks['max_abs_force']:.0f} N")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the service's endpoint")
    parser.add_argument("--prefix", default="centaurob/planner", help="the service's key prefix")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds to wait for a plan")
    args = parser.parse_args(argv)
    zenoh.init_log_from_env_or("error")

    with open_session(args.connect) as session:
        ok, health = query(session, f"{args.prefix}/health", None, 10.0)
        print(f"health: {health.get('status')}, model {health.get('model', {}).get('name')}, "
              f"served {health.get('served')}")
        if not ok:
            return 1

        # one step: the duration given, so the planner need not search for the shortest
        step = {"id": "zenoh-step", "kind": "straight", "length": 0.25, "duration": 4.0}
        ok, plan = query(session, f"{args.prefix}/step", step, args.timeout)
        print(describe(plan) if ok else f"step refused: {plan}")
        if not ok:
            return 1

        # a gait: steps planned one after the other into one plan
        gait = {"id": "zenoh-gait", "steps": [{"kind": "straight", "length": 0.2, "duration": 4.0},
                                              {"kind": "straight", "length": 0.2, "duration": 4.0}]}
        ok, plan = query(session, f"{args.prefix}/gait", gait, args.timeout)
        print(describe(plan) if ok else f"gait refused: {plan}")
        if not ok:
            return 1

        # a request the service refuses: a field that is not in the contract
        bad = {"id": "zenoh-bad", "kind": "straight", "length": 0.25, "lenght": 0.3}
        ok, error = query(session, f"{args.prefix}/step", bad, 30.0)
        if ok:
            print("the service planned a request with an unknown field")
            return 1
        print(f"error reply, as expected: {error['code']} on field {error.get('details', {}).get('field')!r} "
              f"({error.get('message')})")
        return 0 if error["code"] == "invalid_request" else 1


if __name__ == "__main__":
    sys.exit(main())
