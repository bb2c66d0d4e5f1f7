"""Benchmark: latency and throughput of the planner service over loopback zenoh.

Run ``python benchmarks/bench_service.py [--write docs/benchmarks.md] [--uncached N]``.

For 1 and 2 workers, a service (real planner) is started in a subprocess and sent straight
steps of 0.3 m at 200 Hz (default duration):

- *cold*: the first request of a fresh worker (it builds the step NLP for that grid);
- *uncached, warm*: new requests (lengths 0.300 + k mm, so the cache cannot answer) to a worker
  that has planned a straight step before: a real solve every time;
- *cached*: the same request again (a new id each time): the plan cache answers;

each from 1 client sequentially and from 4 concurrent clients. Latency is measured by the
client, from sending the query to having parsed the reply.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402

from service.testing import ServiceProcess  # noqa: E402

BASE = {"kind": "straight", "length": 0.3, "rate_hz": 200}


def pct(values: list[float], q: float) -> float:
    """Percentile by linear interpolation (``q`` in 0..100)."""
    v = sorted(values)
    if len(v) == 1:
        return v[0]
    k = (len(v) - 1) * q / 100.0
    lo = int(k)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (k - lo)


def run(svc: ServiceProcess, clients: int, per_client: int, make) -> tuple[list[float], float]:
    """``clients`` threads, each with its own session, each sending ``per_client`` requests
    ``make(client, i)``; the latencies [s] and the wall time [s]."""
    lat: list[float] = []
    lock = threading.Lock()
    errors: list[Exception] = []

    def worker(k: int) -> None:
        try:
            with svc.client() as c:
                for i in range(per_client):
                    req = make(k, i)
                    t = time.perf_counter()
                    plan = c.step(req, timeout=900)
                    dt = time.perf_counter() - t
                    assert plan["id"] == req["id"]
                    with lock:
                        lat.append(dt)
        except Exception as exc:
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(clients)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return lat, time.perf_counter() - t0


def row(label: str, workers: int, clients: int, lat: list[float], wall: float) -> str:
    return (f"| {label} | {workers} | {clients} | {len(lat)} | {statistics.median(lat):.3f} | {pct(lat, 95):.3f} | "
            f"{pct(lat, 99):.3f} | {len(lat) / wall:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--write", type=Path, default=None)
    parser.add_argument("--uncached", type=int, default=3, help="uncached requests per client (default 3)")
    parser.add_argument("--cached", type=int, default=200, help="cached requests per client (default 200)")
    args = parser.parse_args()
    rows: list[str] = []
    notes: list[str] = []
    counter = iter(range(1, 10**6))
    plan_bytes = "?"
    warm_p50_p99: dict[int, tuple[float, float]] = {}
    for workers in (1, 2):
        log = Path(tempfile.mkdtemp()) / "service.log"  # the request log lines, out of the way
        svc = ServiceProcess("--workers", str(workers), "--queue", "32", "--time-limit", "900", log=log)
        try:
            t0 = time.perf_counter()
            svc.wait_until("ok", timeout=600)
            setup = time.perf_counter() - t0
            ready = [json.loads(line) for line in log.read_text().splitlines() if '"state": "ready"' in line]
            compiled = sorted({bool(r.get("compiled")) for r in ready})
            # cold: the first solve of each worker (send one per worker at once)
            lat, wall = run(svc, workers, 1, lambda k, i: {**BASE, "length": 0.3 + 0.0005 * (k + 1), "id": f"cold{k}"})
            functions = {(True,): "compiled functions", (False,): "CasADi's VM"}.get(tuple(compiled), "mixed")
            notes.append(f"{workers} worker(s) on {functions}: start-up until ready {setup:.1f} s; cold first solve "
                         f"{', '.join(f'{x:.1f}' for x in sorted(lat))} s")
            print(notes[-1], flush=True)
            for clients in (1, 4):
                n = args.uncached if clients == 1 else max(1, args.uncached // 2)
                lat, wall = run(svc, clients, n, lambda k, i: {**BASE, "length": 0.3 + 0.001 * next(counter),
                                                              "id": f"u{k}-{i}"})
                rows.append(row("uncached, warm (real solve)", workers, clients, lat, wall))
                print(rows[-1], flush=True)
                if clients == 1:
                    warm_p50_p99[workers] = (pct(lat, 50), pct(lat, 99))
            # the duration given: the optimizer's timing, no TOPP-RA retiming (after one request
            # of that duration, which builds the NLP of its grid)
            run(svc, 1, 1, lambda k, i: {**BASE, "duration": 3.5, "length": 0.3 + 0.001 * next(counter), "id": "prime"})
            lat, wall = run(svc, 1, args.uncached, lambda k, i: {**BASE, "duration": 3.5,
                                                                "length": 0.3 + 0.001 * next(counter), "id": f"d{i}"})
            rows.append(row("uncached, warm, duration 3.5 s given", workers, 1, lat, wall))
            print(rows[-1], flush=True)
            with svc.client() as c:
                raw = c.call(c.keys.step, json.dumps({**BASE, "id": "prime"}), timeout=900)  # the cached plan
                plan_bytes = f"{len(raw) / 1e6:.2f} MB"
            for clients in (1, 4):
                n = args.cached if clients == 1 else args.cached // 4
                lat, wall = run(svc, clients, n, lambda k, i: {**BASE, "id": f"c{k}-{i}"})
                rows.append(row("cached", workers, clients, lat, wall))
                print(rows[-1], flush=True)
        finally:
            svc.stop()
    text = "\n".join([
        "## Service",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_service.py --write docs/benchmarks.md` "
        f"(uncached {args.uncached} per client, cached {args.cached}).",
        "",
        "Straight step of 0.3 m at 200 Hz (default duration) over loopback zenoh (client session to the "
        f"service's peer), the real planner in the workers; a plan is {plan_bytes} of JSON. Latency from sending "
        "the query to the parsed reply, in seconds; throughput in answered requests per second of wall time.",
        "",
        "| requests | workers | clients | n | p50 [s] | p95 [s] | p99 [s] | throughput [1/s] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
        *rows,
        "",
        *[f"- {n}" for n in notes],
        "- *uncached, warm*: every request a new length (0.3 m + k mm), so each is a real solve by a worker that has "
        "planned a straight step before (its NLP is built); with 4 clients and fewer workers the requests queue, "
        "which the latency includes. With so few samples p95/p99 are close to the maximum.",
        "- *cached*: the same request with a new id each time: the service's plan cache answers "
        "(the id spliced into the stored JSON); no worker is involved. The 4 clients are threads of one process, "
        "so they share one GIL for parsing the 1-2 MB replies; the service's step queryable is read by one thread.",
        f"- Load average (1, 5, 15 min) at the end of the run: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
        "on 2 cores; other jobs running on the machine slow the solves accordingly.",
        "- *duration given*: the request names the step's duration, so the optimizer's own timing is the plan's "
        "(no TOPP-RA retiming, no second dense check).",
        "- Targets (issue 6): warm p50 <= 0.5 s and p99 <= 1.5 s from one client. The cached path meets them; the "
        f"uncached path with 1 worker: p50 {warm_p50_p99[1][0]:.2f} s "
        f"(**{'met' if warm_p50_p99[1][0] <= 0.5 else 'not met'}**), p99 {warm_p50_p99[1][1]:.2f} s "
        f"(**{'met' if warm_p50_p99[1][1] <= 1.5 else 'not met'}**); it is the optimizer's solve, the TOPP-RA "
        "retiming with its dense checks (a step to be retimed skips the optimizer's own check), the plan record "
        "and the reply's transport (see the Optimizer section).",
    ])
    print(text)
    if args.write:
        write_section(args.write, "## Service", text)


if __name__ == "__main__":
    main()
