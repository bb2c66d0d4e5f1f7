"""Benchmark: a soak of the planner service; the resident memory of the service and of every
worker over N distinct requests (issue 19 part 6, bounded memory).

Run ``python benchmarks/bench_soak.py --n N [--workers 2] [--clients 3]
[--worker-max-rss MB] [--worker-max-requests K] [--write docs/benchmarks.md] [--json F]``.

A service (real planner, the shipped model, its default settings unless given) is started in a
subprocess; ``--clients`` clients send ``N`` distinct step requests of mixed kinds (straight,
side, turn, shift, swing; lengths, angles and targets drawn across their ranges, a third with
a hip height and a quarter with a duration of their own, so that the grids differ as they do
in use), seeded. Every ``--sample-s`` the resident memory (RSS) of the service process and of
each worker process (psutil when installed, else ``/proc``) is recorded with the number of
requests answered so far; the workers are told apart by the service's health report
(``memory.worker_pids``: a recycled worker's successor takes its slot).

The table (section *Soak* of docs/benchmarks.md): per worker slot and for the service
process, the RSS when the service is ready, after the N requests and the largest seen (any
process of the slot, the one being retired included), and the slope of the slot's RSS over
the last half of the requests (least squares, MB per 100 requests); the outcomes, the
latency, and how many workers were recycled.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402

from service.client import PlannerClient, ServiceError  # noqa: E402
from service.testing import ServiceProcess, child_pids  # noqa: E402

#: the kinds sent, with their weights
KINDS = {"straight": 3, "side": 2, "turn": 2, "shift": 1, "swing": 1}
FEET_Y, FOOT_Z, HIP_Z = 0.211, 0.07, 1.07


def _quat_z(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def requests(n: int, seed: int = 0) -> list[dict]:
    """``n`` distinct step requests of mixed kinds from the nominal stance (seeded)."""
    rng = np.random.default_rng(seed)
    kinds, weights = list(KINDS), np.array(list(KINDS.values()), float)
    out: list[dict] = []
    seen: set[str] = set()
    while len(out) < n:
        kind = str(rng.choice(kinds, p=weights / weights.sum()))
        sign = 1.0 if rng.random() < 0.7 else -1.0
        req: dict = {"kind": kind}
        if kind == "straight":
            req["length"] = round(sign * float(rng.uniform(0.05, 0.6)), 3)
        elif kind == "side":
            req["length"] = round(sign * float(rng.uniform(0.05, 0.4)), 3)
        elif kind == "turn":
            req["angle"] = round(sign * float(rng.uniform(0.1, 0.8)), 3)
        elif kind == "shift":
            off = rng.uniform(-0.06, 0.06, 2)
            req["target"] = {"hip": {"p": [round(float(off[0]), 4), round(float(off[1]), 4), HIP_Z], "q": _quat_z(0.0)}}
        else:  # swing: a foot forward or back, on the ground or raised
            foot = int(rng.integers(1, 3))
            side = -1.0 if foot == 1 else 1.0
            p = [float(rng.uniform(-0.12, 0.22)), side * (FEET_Y + abs(float(rng.uniform(0.0, 0.04))))]
            z = FOOT_Z + (float(rng.uniform(0.0, 0.06)) if rng.random() < 0.5 else 0.0)
            req["target"] = {"foot": foot, "pose": {"p": [round(p[0], 4), round(p[1], 4), round(z, 4)], "q": _quat_z(0.0)}}
        if kind in ("straight", "side", "turn") and rng.random() < 0.33:
            req["hip_height"] = round(float(rng.uniform(1.01, 1.08)), 3)
        if kind in ("straight", "side") and rng.random() < 0.25:
            req["duration"] = round(float(rng.uniform(4.0, 6.0)), 2)
        elif kind in ("shift", "swing") and rng.random() < 0.25:
            req["duration"] = round(float(rng.uniform(2.0, 4.0)), 2)
        key = json.dumps(req, sort_keys=True)
        if key in seen:
            continue
        seen.add(key)
        out.append(req)
    return out


def _rss_mb(pid: int) -> float | None:
    try:
        import psutil

        return psutil.Process(pid).memory_info().rss / (1 << 20)
    except ImportError:
        pass
    except Exception:  # (no such process)
        return None
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _children(pid: int) -> list[int]:
    try:
        import psutil

        return [c.pid for c in psutil.Process(pid).children()]
    except ImportError:
        return child_pids(pid)
    except Exception:
        return []


class Sampler(threading.Thread):
    """Records ``(t, answered, service RSS, {slot: (pid, RSS)}, {pid: RSS} of every child)``."""

    def __init__(self, svc: ServiceProcess, period_s: float, answered) -> None:
        super().__init__(daemon=True)
        self.svc, self.period_s, self.answered = svc, period_s, answered
        self.samples: list[dict] = []
        self.stop_event = threading.Event()
        self.slot_pids: list[int] = []

    def sample(self, client: PlannerClient) -> dict:
        try:
            self.slot_pids = list(client.health(timeout=5.0)["memory"]["worker_pids"])
        except Exception:  # (a health query that timed out: keep the last pids)
            pass
        pid = self.svc.proc.pid
        children = {c: _rss_mb(c) for c in _children(pid)}
        s = {"t": time.monotonic(), "answered": self.answered(), "service": _rss_mb(pid),
             "slots": [(p, children.get(p) or _rss_mb(p)) for p in self.slot_pids],
             "children": {c: r for c, r in children.items() if r is not None}}
        self.samples.append(s)
        return s

    def run(self) -> None:
        with self.svc.client() as client:
            while not self.stop_event.is_set():
                self.sample(client)
                self.stop_event.wait(self.period_s)
            self.sample(client)


def slope_per_100(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of RSS [MB] against requests answered, per 100 requests."""
    if len(points) < 3:
        return float("nan")
    x = np.array([p[0] for p in points], float)
    y = np.array([p[1] for p in points], float)
    if np.ptp(x) == 0:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0] * 100.0)


def soak(args: argparse.Namespace) -> dict:
    reqs = requests(args.n, args.seed)
    tmp = Path(tempfile.mkdtemp(prefix="soak-"))
    extra = ["--workers", str(args.workers), "--queue", str(max(8, args.clients))]
    if args.worker_max_rss is not None:
        extra += ["--worker-max-rss", str(args.worker_max_rss)]
    if args.worker_max_requests is not None:
        extra += ["--worker-max-requests", str(args.worker_max_requests)]
    svc = ServiceProcess(*extra, log=tmp / "service.log")
    results: list[dict] = []
    lock = threading.Lock()
    next_i = [0]
    try:
        svc.wait_until("ok", timeout=900)
        start_health = svc.client().__enter__().health(timeout=5.0)
        sampler = Sampler(svc, args.sample_s, lambda: len(results))
        with svc.client() as client:
            first = sampler.sample(client)
        sampler.start()
        load0 = os.getloadavg()
        t0 = time.monotonic()

        def client_loop(k: int) -> None:
            with svc.client() as c:
                while True:
                    with lock:
                        i = next_i[0]
                        next_i[0] += 1
                    if i >= len(reqs):
                        return
                    req = {**reqs[i], "id": f"soak-{i}"}
                    t = time.monotonic()
                    try:
                        c.step(req, timeout=300)
                        status = "ok"
                    except ServiceError as exc:
                        status = exc.code
                    except Exception as exc:  # no reply
                        status = f"no reply ({type(exc).__name__})"
                    with lock:
                        results.append({"i": i, "kind": req["kind"], "status": status, "latency_s": time.monotonic() - t})
                    if args.progress and len(results) % 25 == 0:
                        print(f"  {len(results)}/{len(reqs)} answered, {time.monotonic() - t0:.0f} s", file=sys.stderr,
                              flush=True)

        threads = [threading.Thread(target=client_loop, args=(k,)) for k in range(args.clients)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        wall = time.monotonic() - t0
        time.sleep(args.sample_s)
        sampler.stop_event.set()
        sampler.join(30)
        load1 = os.getloadavg()
        with svc.client() as client:
            end_health = client.health(timeout=5.0)
        log = svc.log_lines()
    finally:
        svc.stop()
    return {"date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), "machine": machine(),
            "requests": reqs, "results": results, "samples": sampler.samples, "first": first, "wall_s": wall,
            "load": [load0, load1], "health": [start_health, end_health], "log": log, "args": vars(args)}


def summarise(run: dict) -> str:
    args = run["args"]
    samples, results, log = run["samples"], run["results"], run["log"]
    n = len(results)
    half = n / 2.0
    workers = args["workers"]
    # per slot: the RSS of its current worker over time; the largest of any process of the
    # slot (successors and workers being retired included: every child but the slots' others)
    rows = []
    worker_events = [ln for ln in log if ln.get("event") == "worker"]
    recycled = [ln for ln in worker_events if ln.get("state") == "recycled"]
    replaced = [ln for ln in worker_events if ln.get("state") == "replaced"]
    slot_of: dict[int, int] = {}
    for ln in worker_events:
        if ln.get("pid") is not None and ln.get("state") == "ready":
            slot_of[int(ln["pid"])] = int(ln["worker"])
        if ln.get("successor") is not None:
            slot_of[int(ln["successor"])] = int(ln["worker"])
    for k in range(workers):
        series = [(s["answered"], s["slots"][k][1]) for s in samples if len(s["slots"]) > k and s["slots"][k][1]]
        peak = max([r for s in samples for pid, r in s["children"].items() if slot_of.get(pid) == k] + [v for _, v in series])
        last = [(a, r) for a, r in series if a >= half]
        rows.append((f"worker {k}", series[0][1], series[-1][1], peak, slope_per_100(last),
                     sum(1 for ln in recycled if ln.get("worker") == k)))
    svc_series = [(s["answered"], s["service"]) for s in samples if s["service"]]
    rows.append(("service process", svc_series[0][1], svc_series[-1][1], max(v for _, v in svc_series),
                 slope_per_100([(a, r) for a, r in svc_series if a >= half]), None))
    statuses: dict[str, int] = {}
    for r in results:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    lat = sorted(r["latency_s"] for r in results)
    p = lambda q: lat[min(len(lat) - 1, int(q * (len(lat) - 1) + 0.5))]  # noqa: E731
    kinds: dict[str, int] = {}
    for r in run["requests"]:
        kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
    budget_rss = run["health"][0]["memory"]["max_rss_mb"]
    budget_req = run["health"][0]["memory"]["max_requests"]
    date = run.get("date") or datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"N = {n} distinct step requests ({', '.join(f'{v} {k}' for k, v in kinds.items())}; seed {args['seed']}), "
        f"{args['clients']} clients, {workers} workers, worker memory budget "
        f"{budget_rss:g} MB{'' if budget_rss else ' (off)'}, request budget {budget_req or 'off'}; "
        f"{run['wall_s']:.0f} s ({n / run['wall_s']:.2f} requests/s), load average "
        f"{run['load'][0][0]:.1f} at the start, {run['load'][1][0]:.1f} at the end.",
        "",
        "| process | RSS at start [MB] | after N [MB] | max [MB] | slope, last half [MB / 100 requests] | recycled |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, a, b, m, sl, rec in rows:
        lines.append(f"| {name} | {a:.0f} | {b:.0f} | {m:.0f} | {sl:+.1f} | {'' if rec is None else rec} |")
    lines += ["",
              f"Outcomes: {', '.join(f'{v} {k}' for k, v in sorted(statuses.items()))}; latency p50 {p(0.5):.2f} s, "
              f"p95 {p(0.95):.2f} s, max {lat[-1]:.2f} s; workers recycled {len(recycled)}"
              + (f" (hand-over {statistics.median(ln['handover_s'] for ln in recycled):.1f} s median from the "
                 f"budget to the successor's first request; the old worker answered meanwhile)" if recycled else "")
              + (f", replaced after a time limit or crash {len(replaced)}" if replaced else "") + "."]
    return date, "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=300, help="distinct requests (default 300)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--clients", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sample-s", type=float, default=1.0, help="seconds between RSS samples")
    parser.add_argument("--worker-max-rss", type=float, default=None, metavar="MB",
                        help="the service's --worker-max-rss (default: the service's default; 0: off)")
    parser.add_argument("--worker-max-requests", type=int, default=None, metavar="K")
    parser.add_argument("--label", default="", help="a label for the run in the section")
    parser.add_argument("--write", type=Path, default=None, help="write the Soak section of this markdown file")
    parser.add_argument("--append", action="store_true", help="add the run to the Soak section instead of replacing it")
    parser.add_argument("--json", type=Path, default=None, help="write the samples and results as JSON")
    parser.add_argument("--progress", action="store_true")
    parser.add_argument("--from-json", type=Path, default=None, metavar="F",
                        help="summarise (and --write) a run saved with --json instead of running one")
    parser.add_argument("--service-log", type=Path, default=None, metavar="F",
                        help="with --from-json: the service's log, when the JSON has none")
    args = parser.parse_args()
    if args.from_json:
        run = json.loads(args.from_json.read_text())
        if args.service_log is not None:
            run["log"] = [json.loads(ln) for ln in args.service_log.read_text().splitlines() if ln.strip()]
        for s in run["samples"]:
            s["children"] = {int(k): v for k, v in s["children"].items()}
        run["args"] = {**run["args"], "label": args.label or run["args"].get("label", "")}
    else:
        run = soak(args)
    if args.json and not args.from_json:
        args.json.write_text(json.dumps(run, default=str))
    date, table = summarise(run)
    label = f"**{args.label}** " if args.label else ""
    body = f"{label}({date}, {run.get('machine') or machine()})\n\n{table}\n"
    print(body)
    if args.write:
        heading = "## Soak"
        intro = (f"{heading}\n\n`python benchmarks/bench_soak.py --n N [--worker-max-rss MB] --write "
                 "docs/benchmarks.md [--append]`: a service with the real planner and its defaults, N distinct step "
                 "requests of mixed kinds, the resident memory (RSS) of the service and of each worker sampled every "
                 "second (issue 19 part 6; docs/service.md, *Memory*). *max* is the largest RSS of any process of "
                 "the slot, a worker being retired included; the slope is a least-squares fit of the slot's RSS "
                 "against the requests answered, over the last half of them.\n")
        old = args.write.read_text() if args.write.exists() else ""
        existing = ""
        if args.append and f"\n{heading}\n" in old:  # the earlier runs: the section less its intro
            section = old.split(f"\n{heading}\n", 1)[1].split("\n## ", 1)[0].strip("\n")
            existing = section.split("\n\n", 1)[1] if "\n\n" in section else ""
        write_section(args.write, heading, intro + existing.rstrip("\n") + "\n\n" + body)


if __name__ == "__main__":
    main()
