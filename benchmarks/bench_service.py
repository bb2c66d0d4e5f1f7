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

``--scale-out`` measures several instances instead (issue 23; section "Scale-out"): a
``centaurob router`` and 1, 2, 3 instances of 1 worker each connected to it, 4 clients sending
distinct straight steps on the shared key (the leader forwards them); then the routing
overhead: small queries through the router and cached plans answered by the leader itself
against those it forwards to another instance.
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

from service.client import PlannerClient  # noqa: E402
from service.testing import RouterProcess, ServiceProcess  # noqa: E402

BASE = {"kind": "straight", "length": 0.3, "rate_hz": 200}


#: the duration of the "duration given" rows [s]: the default timing of the 0.3 m step (4.65 s)
#: rounded up (3.5 s, the first envelope's, is too short for the jerk bounds: infeasible)
GIVEN_S = 5.0

def pct(values: list[float], q: float) -> float:
    """Percentile by linear interpolation (``q`` in 0..100)."""
    v = sorted(values)
    if len(v) == 1:
        return v[0]
    k = (len(v) - 1) * q / 100.0
    lo = int(k)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (k - lo)


def _timed_clients(clients: int, connect, requests_of) -> tuple[list[float], float]:
    """``clients`` threads, each with its own client ``connect()`` sending the requests
    ``requests_of(k)`` one at a time; the latencies [s] and the wall time [s]."""
    lat: list[float] = []
    lock = threading.Lock()
    errors: list[Exception] = []

    def worker(k: int) -> None:
        try:
            with connect() as c:
                for req in requests_of(k):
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


def run(svc: ServiceProcess, clients: int, per_client: int, make) -> tuple[list[float], float]:
    """``clients`` threads, each with its own session, each sending ``per_client`` requests
    ``make(client, i)``; the latencies [s] and the wall time [s]."""
    return _timed_clients(clients, svc.client, lambda k: [make(k, i) for i in range(per_client)])


def row(label: str, workers: int, clients: int, lat: list[float], wall: float) -> str:
    return (f"| {label} | {workers} | {clients} | {len(lat)} | {statistics.median(lat):.3f} | {pct(lat, 95):.3f} | "
            f"{pct(lat, 99):.3f} | {len(lat) / wall:.2f} |")


def _clients_run(endpoint: str, prefix: str, clients: int, requests: list[dict]) -> tuple[list[float], float]:
    """``requests`` dealt round robin to ``clients`` threads (own sessions, one at a time
    each) on the shared step key; latencies [s] and wall time [s]."""
    return _timed_clients(clients, lambda: PlannerClient(connect=[endpoint], prefix=prefix),
                          lambda k: requests[k::clients])


def _wait_cluster(endpoint: str, prefix: str, n: int, timeout: float = 900) -> str:
    """Wait until ``n`` instances are ready and one leads; the leader's id."""
    end = time.monotonic() + timeout
    with PlannerClient(connect=[endpoint], prefix=prefix) as c:
        while time.monotonic() < end:
            reports = c.instances()
            leaders = [i for i, r in reports.items() if r.get("leader")]
            if len(reports) == n and len(leaders) == 1:
                return leaders[0]
            time.sleep(0.2)
    raise TimeoutError(f"{n} instances not ready within {timeout} s")


def scale_out(args: argparse.Namespace) -> str:
    """The "Scale-out" section (module docstring)."""
    router = RouterProcess()
    router.wait_ready()
    rows: list[str] = []
    notes: list[str] = []
    counter = iter(range(1, 10**6))
    overhead: dict[str, float] = {}
    fake_rows: list[str] = []
    try:
        # the routing alone: a planner that sleeps 0.2 s per request (no CPU), so that the
        # cores do not bound it
        for n in (1, 2, 3):
            prefix = f"bench/fake{n}/planner"
            tmp = Path(tempfile.mkdtemp())
            instances = [ServiceProcess("--planner", "service.testing:FakePlanner", "--workers", "1", "--queue", "64",
                                        "--instance", f"i{k}", "--connect", router.endpoint, prefix=prefix,
                                        log=tmp / f"i{k}.log", listen=False) for k in range(n)]
            try:
                _wait_cluster(router.endpoint, prefix, n)
                requests = [{"kind": "side", "length": 0.001 * (i + 1), "duration": 0.2, "id": f"f{n}-{i}"}
                            for i in range(40)]
                lat, wall = _clients_run(router.endpoint, prefix, 4, requests)
                fake_rows.append(f"| {n} | 4 | {len(lat)} | {statistics.median(lat):.3f} | {pct(lat, 95):.3f} | "
                                 f"{len(lat) / wall:.2f} | {len(lat) / wall * 0.2:.2f} |")
                print(fake_rows[-1], flush=True)
            finally:
                for svc in instances:
                    svc.stop()
        for n in (1, 2, 3):
            prefix = f"bench/scale{n}/planner"
            tmp = Path(tempfile.mkdtemp())
            instances = [ServiceProcess("--workers", "1", "--queue", "64", "--time-limit", "900", "--instance", f"i{k}",
                                        "--connect", router.endpoint, prefix=prefix, log=tmp / f"i{k}.log", listen=False)
                         for k in range(n)]
            try:
                t0 = time.perf_counter()
                leader = _wait_cluster(router.endpoint, prefix, n)
                setup = time.perf_counter() - t0
                with PlannerClient(connect=[router.endpoint], prefix=prefix) as c:  # each worker's cold solve
                    pending = [c.session.get(c.keys.instance(f"i{k}").step, timeout=900, payload=json.dumps(
                        {**BASE, "length": 0.3 + 0.001 * next(counter), "id": f"cold{k}"}).encode()) for k in range(n)]
                    for replies in pending:
                        for reply in replies:
                            assert reply.ok is not None, reply.err.payload.to_bytes()
                requests = [{**BASE, "length": 0.3 + 0.001 * next(counter), "id": f"s{n}-{i}"}
                            for i in range(args.scale_requests)]
                lat, wall = _clients_run(router.endpoint, prefix, 4, requests)
                planned = {}
                for k, svc in enumerate(instances):
                    planned[f"i{k}"] = sum(1 for line in svc.log_lines() if line["event"] == "request"
                                           and not line["cached"] and str(line["id"]).startswith(f"s{n}-"))
                rows.append(f"| {n} | 4 | {len(lat)} | {statistics.median(lat):.2f} | {pct(lat, 95):.2f} | "
                            f"{len(lat) / wall:.2f} | {', '.join(f'{v}' for v in planned.values())} |")
                print(rows[-1], flush=True)
                notes.append(f"{n} instance(s): ready and a leader elected {setup:.1f} s after the start")
                if n == 3:
                    overhead = _routing_overhead(router.endpoint, prefix, leader, instances, counter)
            finally:
                for svc in instances:
                    svc.stop()
    finally:
        router.stop()
    return "\n".join([
        "## Scale-out",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_service.py --scale-out` "
        f"({args.scale_requests} requests per run).",
        "",
        "A `centaurob router` on loopback and 1, 2 or 3 instances of 1 worker each (real planner), connected only "
        "to the router (zenoh clients of it); 4 clients send distinct straight steps of 0.3 m + k mm at 200 Hz "
        "(default duration) on the shared key, one at a time each; the leader forwards each to one instance. "
        "Every worker has made its first (cold) solve before. Latency from the client's query to its parsed reply.",
        "",
        "| instances | clients | n | p50 [s] | p95 [s] | throughput [1/s] | planned per instance |",
        "|---:|---:|---:|---:|---:|---:|---|",
        *rows,
        "",
        *[f"- {x}" for x in notes],
        "- The machine has 2 cores: a third single-worker instance has no core of its own (and the router, the "
        "clients' JSON parsing and the other jobs on the machine share them too), so throughput cannot grow past "
        "about two solves at a time here; more instances only queue differently.",
        f"- Small query through the router (an instance's own health key, client -> router -> instance and back): "
        f"median {overhead.get('health_ms', float('nan')):.2f} ms over 200.",
        f"- A cached plan ({overhead.get('plan_mb', float('nan')):.2f} MB) from the shared key: answered by the "
        f"leader itself median {overhead.get('local_ms', float('nan')):.1f} ms, forwarded to another instance "
        f"and relayed median {overhead.get('forward_ms', float('nan')):.1f} ms (30 each): the forward's cost is "
        "the plan's JSON crossing two more links, not the routing.",
        f"- Load average (1, 5, 15 min) at the end: {', '.join(f'{x:.1f}' for x in os.getloadavg())} on 2 cores.",
        "",
        "The routing alone, with the fake planner (`service.testing:FakePlanner`: a `side` step sleeps its "
        "`duration`, 0.2 s here, using no CPU), the same router, 1 worker per instance, 4 clients, 40 requests; "
        "*busy workers* is throughput x 0.2 s, the mean number of workers planning at once (at most the "
        "instances, and 4 with 4 clients):",
        "",
        "| instances | clients | n | p50 [s] | p95 [s] | throughput [1/s] | busy workers |",
        "|---:|---:|---:|---:|---:|---:|---:|",
        *fake_rows,
    ])


def _routing_overhead(endpoint: str, prefix: str, leader: str, instances: list[ServiceProcess], counter) -> dict:
    """Health round trips through the router; cached plans answered by the leader itself
    against forwarded ones [ms]."""
    out: dict[str, float] = {}
    with PlannerClient(connect=[endpoint], prefix=prefix) as c:
        times = []
        for _ in range(200):
            t = time.perf_counter()
            c.health(instance=leader)
            times.append(time.perf_counter() - t)
        out["health_ms"] = 1e3 * statistics.median(times)
        # plan a few requests through the leader, see from the logs who planned each, then
        # ask each again (new ids): the leader's affinity sends it to the same instance
        seeds = [{**BASE, "length": 0.3 + 0.001 * next(counter), "id": f"seed{i}"} for i in range(6)]
        _clients_run(endpoint, prefix, 3, seeds)
        holder = {}
        for k, svc in enumerate(instances):
            for line in svc.log_lines():
                if line["event"] == "request" and str(line["id"]).startswith("seed") and not line["cached"]:
                    holder[line["id"]] = f"i{k}"
        local = [s for s in seeds if holder.get(s["id"]) == leader]
        remote = [s for s in seeds if holder.get(s["id"]) not in (None, leader)]
        for name, group in (("local_ms", local), ("forward_ms", remote)):
            if not group:
                continue
            times = []
            for i in range(30):
                req = {**group[i % len(group)], "id": f"{name}{i}"}
                t = time.perf_counter()
                raw = c.call(c.keys.step, json.dumps(req), timeout=60)
                times.append(time.perf_counter() - t)
                out["plan_mb"] = len(raw) / 1e6
            out[name] = 1e3 * statistics.median(times)
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--write", type=Path, default=None)
    parser.add_argument("--uncached", type=int, default=3, help="uncached requests per client (default 3)")
    parser.add_argument("--cached", type=int, default=200, help="cached requests per client (default 200)")
    parser.add_argument("--scale-out", action="store_true", help="measure 1, 2, 3 instances behind a router instead")
    parser.add_argument("--scale-requests", type=int, default=12, help="requests per scale-out run (default 12)")
    args = parser.parse_args()
    if args.scale_out:
        text = scale_out(args)
        print(text)
        if args.write:
            write_section(args.write, "## Scale-out", text)
        return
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
            run(svc, 1, 1, lambda k, i: {**BASE, "duration": GIVEN_S, "length": 0.3 + 0.001 * next(counter),
                                         "id": "prime"})
            lat, wall = run(svc, 1, args.uncached, lambda k, i: {**BASE, "duration": GIVEN_S,
                                                                "length": 0.3 + 0.001 * next(counter), "id": f"d{i}"})
            rows.append(row(f"uncached, warm, duration {GIVEN_S:g} s given", workers, 1, lat, wall))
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
