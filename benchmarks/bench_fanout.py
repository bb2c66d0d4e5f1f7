"""Benchmark: a 6-step gait planned with fan-out on 2 workers against the same gait planned
sequentially (issue 23, gait fan-out).

Run ``python benchmarks/bench_fanout.py [--workers 2] [--write docs/benchmarks.md]``.

With ``--instances``, the fan-out is across instances instead: a router and two instances of
one worker each (each its own process, connected only through the router; section
*Cross-instance gait fan-out*), against one instance of one worker with ``--no-fanout``, in the
same run.

Two services (real planner, compiled functions when cached) are started one after the other
in the same run, each with ``--workers`` workers: one plans gaits as windows on its workers
(the default), the other with ``--no-fanout`` (one job, :meth:`planner.api.Planner.plan_gait`).
Each is sent the same 6-step gait of stop-and-go steps (straight, side, turn, straight, shift,
side) at 100 Hz, fresh workers (*cold*: every grid size is new), then a gait of the same
kinds with lengths 1 cm longer (*second*: the grids mostly exist, on whichever worker took the step). The wall time is
the client's, from sending to having the plan; the plans of the two services are compared
sample by sample. The services run without a memory budget (``--worker-max-rss 0``), so that
no worker is recycled between the two gaits.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402

from service.client import PlannerClient  # noqa: E402
from service.testing import RouterProcess, ServiceProcess  # noqa: E402


def gait(extra: float = 0.0) -> dict:
    return {"rate_hz": 100, "steps": [
        {"kind": "straight", "length": round(0.30 + extra, 3)},
        {"kind": "side", "length": round(0.20 + extra, 3)},
        {"kind": "turn", "angle": round(0.40 + extra, 3)},
        {"kind": "straight", "length": round(0.25 + extra, 3)},
        {"kind": "shift", "target": {"hip": {"p": [round(0.55 + extra, 3), 0.25, 1.06], "q": [0, 0, 0.19867, 0.98007]}}},
        {"kind": "side", "length": round(-0.15 - extra, 3)},
    ]}


def run_service(fanout: bool, workers: int, tmp: Path) -> dict:
    # (no memory budget: a recycled worker would plan the warm gait cold)
    args = ["--workers", str(workers), "--time-limit", "120", "--worker-max-rss", "0"] + ([] if fanout else ["--no-fanout"])
    log = tmp / f"{'fanout' if fanout else 'sequential'}.log"
    svc = ServiceProcess(*args, log=log)
    out: dict = {"plans": [], "wall_s": [], "fanout": []}
    try:
        svc.wait_until("ok", timeout=900)
        with svc.client() as client:
            for k, extra in enumerate((0.0, 0.01)):
                t = time.monotonic()
                plan = client.gait({**gait(extra), "id": f"g{k}"}, timeout=900)
                out["wall_s"].append(time.monotonic() - t)
                out["plans"].append(plan)
        out["fanout"] = [ln for ln in svc.log_lines() if ln.get("event") == "fanout"]
        out["load"] = os.getloadavg()[0]
    finally:
        svc.stop()
    return out


def run_cluster(tmp: Path, prefix: str = "benchfan/planner") -> dict:
    """Two single-worker instances behind a router, the gaits sent to the shared key."""
    router = RouterProcess(log=tmp / "router.log")
    router.wait_ready()
    args = ["--workers", "1", "--time-limit", "120", "--worker-max-rss", "0", "--connect", router.endpoint]
    svcs = {name: ServiceProcess(*args, "--instance", name, prefix=prefix, listen=False, log=tmp / f"{name}.log")
            for name in ("a1", "b2")}
    out: dict = {"plans": [], "wall_s": [], "fanout": [], "windows": []}
    try:
        with PlannerClient(connect=[router.endpoint], prefix=prefix) as client:
            end = time.monotonic() + 900
            reports: dict = {}
            while time.monotonic() < end and not (len(reports) == 2 and all(r["status"] == "ok" for r in reports.values())):
                reports = client.instances()
                time.sleep(0.5)
            for k, extra in enumerate((0.0, 0.01)):
                t = time.monotonic()
                plan = client.gait({**gait(extra), "id": f"g{k}"}, timeout=900)
                out["wall_s"].append(time.monotonic() - t)
                out["plans"].append(plan)
        for svc in svcs.values():
            out["fanout"] += [ln for ln in svc.log_lines() if ln.get("event") == "fanout"]
            out["windows"] += [ln for ln in svc.log_lines() if ln.get("event") == "window"]
        out["load"] = os.getloadavg()[0]
    finally:
        for svc in svcs.values():
            svc.stop()
        router.stop()
    return out


def instances_section(tmp: Path, load0: float) -> str:
    seq = run_service(False, 1, tmp)
    fan = run_cluster(tmp)
    rows = table_rows(seq, fan)
    e = last_join(fan)
    detail = ""
    if e is not None:
        detail = (f" In the second gait the windows went to {e['window_instances']} and took "
                  f"{', '.join(f'{v:.1f}' for v in e['window_solve_s'])} s (a window planned on the other instance: "
                  f"the round trip), the join {e['join_s']:.1f} s on the instance that cut the gait; "
                  f"{len(fan['windows'])} windows were planned for the other instance in both gaits.")
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return "\n".join([
        "## Cross-instance gait fan-out",
        "",
        f"`python benchmarks/bench_fanout.py --instances --write docs/benchmarks.md` ({date}, {machine()}; load "
        f"average {load0:.1f} at the start, {fan['load']:.1f} at the end). The gait of *Gait fan-out* sent to a "
        "router with two instances of one worker each (each its own process, connected only through the router; "
        "the gait to the shared key, the leader forwards it), against one instance of one worker with "
        "`--no-fanout`, in the same run; wall time at the client.",
        "",
        "| gait | motion [s] | one worker, sequential [s] | 2 instances x 1 worker [s] | speed-up | largest difference [m] |",
        "|---|---:|---:|---:|---:|---:|",
        *rows,
        "",
        "The difference is the largest over the actuator lengths and the platforms' positions at every sample."
        + detail + " This machine has 2 cores: two instances of one worker have the same cores as one instance of "
        "two, and the speed-up is bounded as in *Gait fan-out* (the join runs on one worker after the last window).",
    ])


def last_join(fan: dict) -> dict | None:
    """The last ``fanout`` event of a joined gait, or None."""
    joined = [e for e in fan["fanout"] if e.get("state") == "joined"]
    return joined[-1] if joined else None


def table_rows(seq: dict, fan: dict) -> list[str]:
    """The table's rows: per gait its motion, both wall times, the speed-up and the plans'
    largest difference."""
    rows = []
    for k, label in enumerate(("cold (fresh workers)", "second (lengths +1 cm)")):
        s, f = seq["wall_s"][k], fan["wall_s"][k]
        diff = difference(seq["plans"][k], fan["plans"][k])
        rows.append(f"| {label} | {seq['plans'][k]['t'][-1]:.1f} | {s:.1f} | {f:.1f} | {s / f:.2f}x | {diff:.1e} |")
    return rows


def difference(a: dict, b: dict) -> float:
    """Largest difference of the actuator lengths [m] and the platforms' positions [m]."""
    worst = 0.0
    worst = max(worst, float(np.max(np.abs(np.asarray(a["actuators"]["length"]) - np.asarray(b["actuators"]["length"])))))
    for name in a["platforms"]:
        worst = max(worst, float(np.max(np.abs(np.asarray(a["platforms"][name]["p"]) - np.asarray(b["platforms"][name]["p"])))))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write", type=Path, default=None)
    parser.add_argument("--instances", action="store_true", help="fan out across two single-worker instances")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="fanout-"))
    load0 = os.getloadavg()[0]
    if args.instances:
        text = instances_section(tmp, load0)
        print(text)
        if args.write:
            write_section(args.write, "## Cross-instance gait fan-out", text)
        return
    seq = run_service(False, args.workers, tmp)
    fan = run_service(True, args.workers, tmp)
    rows = table_rows(seq, fan)
    e = last_join(fan)
    detail = ""
    if e is not None:
        detail = (f" In the second fan-out the six windows took {', '.join(f'{v:.1f}' for v in e['window_solve_s'])} s "
                  f"on workers {sorted(set(e['window_workers']))}, the join (sampling and the whole gait's check at "
                  f"1 kHz) {e['join_s']:.1f} s, {e['wall_s']:.1f} s in all at the service.")
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    text = "\n".join([
        "## Gait fan-out",
        "",
        f"`python benchmarks/bench_fanout.py --write docs/benchmarks.md` ({date}, {machine()}; load average "
        f"{load0:.1f} at the start, {fan['load']:.1f} at the end: other jobs shared the cores). A 6-step gait of "
        f"stop-and-go steps (straight 0.30 m, side 0.20 m, turn 0.40 rad, straight 0.25 m, shift, side -0.15 m; "
        f"100 Hz), {args.workers} workers, planned by a service that fans it out (6 windows, docs/service.md, "
        "*Gait fan-out*) and by one with `--no-fanout` (one job), in the same run, both without a memory "
        "budget; wall time at the client.",
        "",
        "| gait | motion [s] | sequential [s] | fan-out [s] | speed-up | largest difference [m] |",
        "|---|---:|---:|---:|---:|---:|",
        *rows,
        "",
        "The difference is the largest over the actuator lengths and the platforms' positions at every sample."
        + detail + f" On {args.workers} workers the speed-up cannot pass {args.workers}x, less the join, which "
        "the sequential gait pays too (its plan record), and the slowest window (the turn) bounds it.",
    ])
    print(text)
    if args.write:
        write_section(args.write, "## Gait fan-out", text)


if __name__ == "__main__":
    main()
