"""``centaurob serve``, ``centaurob router``, ``centaurob cluster-config`` and ``centaurob request step|gait|health``.

Registered by :mod:`planner.cli` through :func:`add_parser`. Exit codes of ``request``: 0 for
a plan (or a health report), 1 for an error reply (printed to stderr), 2 for no reply (no
service, access refused, or nothing within ``--timeout``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from planner.schema import STEP_KINDS, cli_flags
from service.config import (DEFAULT_PLANNER, DEFAULT_PREFIX, DEFAULT_TIME_LIMIT_S, DEFAULT_WORKER_MAX_REQUESTS,
                            DEFAULT_WORKER_MAX_RSS_MB, ServiceConfig)

__all__ = ["add_parser", "write_plan_files", "load_gait_problem"]


# ---------------------------------------------------------------------------------- serve
def _cmd_serve(args: argparse.Namespace) -> int:
    from service.run import serve

    config = ServiceConfig(
        prefix=args.prefix, workers=args.workers, queue_size=args.queue, time_limit_s=args.time_limit,
        model=args.model, zenoh_config=args.config, listen=args.listen, cache_entries=args.cache_entries,
        shutdown_grace_s=args.grace, log_file=args.log, planner_factory=args.planner,
        compile_in_background=not args.no_compile, connect=args.connect, instance=args.instance,
        worker_max_rss_mb=args.worker_max_rss, worker_max_requests=args.worker_max_requests,
        gait_fanout=not args.no_fanout,
        fanout_instances=not args.no_fanout_instances,
    )
    try:
        config.validate()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return serve(config)


def _cmd_router(args: argparse.Namespace) -> int:
    from service.logs import JsonLog
    from service.router import run_router

    return run_router(args.listen, args.connect, args.config, JsonLog(args.log))


def _cmd_cluster_config(args: argparse.Namespace) -> int:
    from service.acl import DEFAULT_INSTANCES, render_cluster_config

    try:
        text = render_cluster_config(args.instance or DEFAULT_INSTANCES, args.prefix, args.listen)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.out is None:
        sys.stdout.write(text)
    else:
        Path(args.out).write_text(text)
    return 0


# -------------------------------------------------------------------------------- request
def write_plan_files(plan: dict[str, Any], out: Path, model_path: str | None = None,
                     title: str = "Plan") -> list[Path]:
    """Write the offline CLI's files for a plan into ``out``: ``plan.json``,
    ``actuators.csv``, ``report.md``, the plots and ``plan.html`` (:mod:`planner.profiles.writers`,
    :mod:`planner.profiles.outputs`; the plots and the replay only with their extras, else a
    warning naming the extra). Returns the files written."""
    from planner import model as model_mod
    from planner.profiles.outputs import write_visuals
    from planner.profiles.writers import write_actuators_csv, write_plan, write_report

    out.mkdir(parents=True, exist_ok=True)
    model = model_mod.load(model_path)
    sha = (plan.get("model") or {}).get("sha256")
    if sha and sha != model.sha256:
        print(f"warning: the plan was made for model {sha[:12]}..., the files use {model.sha256[:12]}... "
              "(pass --model)", file=sys.stderr)
    files = [out / "plan.json", out / "actuators.csv", out / "report.md"]
    write_plan(plan, files[0])
    write_actuators_csv(plan, files[1])
    files += write_visuals(plan, model, out)
    write_report(plan, model, files[2], title=title)
    return files


def load_gait_problem(path: str) -> tuple[str | None, dict[str, Any]]:
    """The model path (None: the default) and the gait payload of a problem file
    (``problems/*.toml``, or the name of a shipped one). The service plans with its own model;
    the client uses the problem's for the ``--out`` files."""
    from planner.profiles.problem import load_problem

    model_path, gait = load_problem(path)
    return (None if model_path is None else str(model_path)), dict(gait)


def _summary(plan: dict[str, Any]) -> str:
    t = plan.get("t") or [0.0]
    req = plan.get("request") or {}
    what = req.get("kind") or f"gait of {len(req.get('steps', []))} steps"
    phases = plan.get("phases") or []
    lines = [f"plan {plan.get('id') or '(no id)'}: {what}, {t[-1]:.2f} s, {len(t)} samples at "
             f"{plan.get('rate_hz', 0):g} Hz, {len(phases)} phases"
             + (f" ({', '.join(p.get('name', '?') for p in phases[:8])}{', ...' if len(phases) > 8 else ''})" if phases else "")]
    solver = plan.get("solver") or {}
    if solver:
        lines.append(f"solver {solver.get('name')}: {solver.get('status')}, {solver.get('iterations')} iterations, "
                     f"{float(solver.get('solve_time_s') or 0):.2f} s")
    checks = plan.get("checks") or {}
    if checks:
        figures = ", ".join(f"{k} {v:.4g}" for k, v in checks.items() if isinstance(v, (int, float)) and not isinstance(v, bool))
        lines.append(f"checks {'ok' if checks.get('ok') else 'FAILED'}" + (f": {figures}" if figures else ""))
    return "\n".join(lines)


def _print_error(exc: Exception) -> None:
    from service.client import ServiceError

    if isinstance(exc, ServiceError):
        print(f"error: {exc.code}: {exc.message}", file=sys.stderr)
        if exc.details:
            print(f"details: {json.dumps(exc.details)}", file=sys.stderr)
    else:
        print(f"error: {exc}", file=sys.stderr)


def _client(args: argparse.Namespace):
    from service.client import PlannerClient

    password = args.password if args.password is not None else os.environ.get("CENTAUROB_PASSWORD")
    return PlannerClient(connect=args.connect, config=args.zenoh_config, prefix=args.prefix,
                         user=args.user, password=password if args.user or password else None,
                         open_timeout_s=min(10.0, args.timeout))


def _run_request(args: argparse.Namespace, call) -> int:
    from planner.errors import PlannerError
    from service.client import ClientConfigError, NoReply, ServiceError

    out = getattr(args, "out", None)
    if out:
        from planner.profiles.writers import output_folder

        try:  # (checked before the request: a plan may take minutes)
            output_folder(out)
        except PlannerError as exc:
            _print_error(exc)
            return 2
    try:
        with _client(args) as client:
            result = call(client)
    except (NoReply, ClientConfigError) as exc:
        _print_error(exc)
        return 2
    except ServiceError as exc:
        _print_error(exc)
        return 1
    if args.json:
        print(json.dumps(result, indent=1))
    elif "schema" in result:
        print(_summary(result))
    else:
        print(json.dumps(result, indent=1))
    if out and "schema" in result:
        files = write_plan_files(result, Path(out), getattr(args, "model", None), title=getattr(args, "title", "Plan"))
        print(f"wrote {', '.join(str(p) for p in files)}")
    return 0


def _step_payload(args: argparse.Namespace) -> dict[str, Any]:
    req: dict[str, Any] = json.loads(Path(args.request).read_text()) if args.request else {}
    fields = {"id": args.id, "kind": args.kind, "rate_hz": args.rate, "target": json.loads(args.target) if args.target else None}
    fields.update({name: getattr(args, name) for _, name, _, _ in cli_flags()})
    req.update({k: v for k, v in fields.items() if v is not None})
    options = {"solver": args.solver, "time_limit_s": args.solver_time_limit}
    if any(v is not None for v in options.values()):
        req["options"] = {**req.get("options", {}), **{k: v for k, v in options.items() if v is not None}}
    return req


def _cmd_step(args: argparse.Namespace) -> int:
    try:
        payload = _step_payload(args)
    except OSError as exc:
        print(f"error: --request {args.request}: {exc.strerror}", file=sys.stderr)
        return 2
    except ValueError as exc:  # (json.JSONDecodeError)
        which = "--target" if args.target and not args.request else "--request/--target"
        print(f"error: {which}: not valid JSON: {exc}", file=sys.stderr)
        return 2
    args.title = f"Step: {payload.get('kind')}"
    return _run_request(args, lambda c: c.step(payload, timeout=args.timeout))


def _cmd_gait(args: argparse.Namespace) -> int:
    try:
        model_path, gait = load_gait_problem(args.problem)
    except (OSError, ValueError) as exc:
        print(f"error: {args.problem}: {exc}", file=sys.stderr)
        return 2
    if args.id:
        gait["id"] = args.id
    if args.model is None:
        args.model = model_path
    args.title = f"Gait: {Path(args.problem).name}"
    return _run_request(args, lambda c: c.gait(gait, timeout=args.timeout))


def _cmd_health(args: argparse.Namespace) -> int:
    args.json = True
    if args.all:  # every live instance's report, by instance id
        return _run_request(args, lambda c: {"instances": c.instances(timeout=args.timeout)})
    return _run_request(args, lambda c: c.health(timeout=args.timeout, instance=args.instance))


def _positive_seconds(text: str) -> float:
    """``--timeout``: a positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0 s, got {text}")
    return value


def _client_options(p: argparse.ArgumentParser, timeout: float) -> None:
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="service endpoint (repeatable; default tcp/127.0.0.1:7447)")
    p.add_argument("--zenoh-config", metavar="F", help="zenoh JSON5 configuration of the client (e.g. credentials)")
    p.add_argument("--user", help="zenoh user name (user/password authentication)")
    p.add_argument("--password", help="zenoh password (default $CENTAUROB_PASSWORD)")
    p.add_argument("--prefix", default=DEFAULT_PREFIX, help=f"key prefix (default {DEFAULT_PREFIX})")
    p.add_argument("--timeout", type=_positive_seconds, default=timeout, metavar="S",
                   help=f"seconds to wait (default {timeout:g})")
    p.add_argument("--json", action="store_true", help="print the whole reply as JSON")


def add_parser(subparsers: Any) -> None:
    """Add ``serve`` and ``request`` to the ``centaurob`` command line."""
    serve = subparsers.add_parser("serve", help="run the planner service on zenoh")
    serve.add_argument("--config", metavar="F", help="zenoh JSON5 configuration (default: peer on tcp/127.0.0.1:7447)")
    serve.add_argument("--prefix", default=DEFAULT_PREFIX, help=f"key prefix (default {DEFAULT_PREFIX})")
    serve.add_argument("--workers", type=int, default=1, metavar="N", help="planner processes (default 1)")
    serve.add_argument("--model", metavar="F", help="robot model file (default models/centaurob.toml)")
    serve.add_argument("--listen", action="append", metavar="ENDPOINT",
                       help="listen endpoint, replacing the configuration's (repeatable)")
    serve.add_argument("--queue", type=int, default=8, metavar="N", help="requests that may wait for a worker (default 8)")
    serve.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT_S, metavar="S",
                       help=f"longest solve per request before 'timeout' (default {DEFAULT_TIME_LIMIT_S:g})")
    serve.add_argument("--cache-entries", type=int, default=256, metavar="N", help="plan cache size (0: off; default 256)")
    serve.add_argument("--grace", type=float, default=30.0, metavar="S",
                       help="on SIGINT/SIGTERM, how long running solves may finish (default 30)")
    serve.add_argument("--log", metavar="F", help="append the JSON log lines to F (default stderr)")
    serve.add_argument("--planner", default=DEFAULT_PLANNER, metavar="MODULE:CALLABLE",
                       help="planner factory (tests use service.testing:FakePlanner)")
    serve.add_argument("--no-compile", action="store_true",
                       help="do not build missing compiled functions in the background (the workers use "
                            "those in the cache, else CasADi's VM)")
    serve.add_argument("--connect", action="append", metavar="ENDPOINT",
                       help="connect to a router (repeatable); without --listen and --config the instance is a "
                            "zenoh client of it and listens nowhere")
    serve.add_argument("--instance", metavar="NAME",
                       help="instance id: keys <prefix>/@NAME/..., token <prefix>/alive/NAME (default: a fresh one)")
    serve.add_argument("--worker-max-rss", type=float, default=DEFAULT_WORKER_MAX_RSS_MB, metavar="MB",
                       help="recycle a worker whose resident memory is above MB after an answer (0: never; "
                            f"default {DEFAULT_WORKER_MAX_RSS_MB:g})")
    serve.add_argument("--worker-max-requests", type=int, default=DEFAULT_WORKER_MAX_REQUESTS, metavar="N",
                       help="recycle a worker after N requests (0: never; default "
                            f"{DEFAULT_WORKER_MAX_REQUESTS})")
    serve.add_argument("--no-fanout", action="store_true",
                       help="plan each gait as one job (default: a gait's steps that meet at rest on fixed "
                            "footholds are planned on several workers at once, then joined and checked whole)")
    serve.add_argument("--no-fanout-instances", action="store_true",
                       help="fan a gait out on this instance's workers only (default: on the other live "
                            "instances of the prefix too)")
    serve.set_defaults(func=_cmd_serve)

    router = subparsers.add_parser("router", help="run a zenoh router for instances and clients on several hosts")
    router.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help="listen endpoint (repeatable; default tcp/127.0.0.1:7447; tcp/0.0.0.0:7447 for other hosts)")
    router.add_argument("--connect", action="append", metavar="ENDPOINT", help="another router to join (repeatable)")
    router.add_argument("--config", metavar="F", help="zenoh JSON5 configuration (its mode is set to router)")
    router.add_argument("--log", metavar="F", help="append the JSON log lines to F (default stderr)")
    router.set_defaults(func=_cmd_router)

    cluster = subparsers.add_parser("cluster-config", help="write the router configuration with access control "
                                    "for named instances (docs/service.md, Access control)")
    cluster.add_argument("--instance", action="append", metavar="NAME",
                         help="an instance name (repeatable; default planner-1, planner-2, planner-3)")
    cluster.add_argument("--prefix", default="centaurob/planner", help="key prefix (default centaurob/planner)")
    cluster.add_argument("--listen", default="tcp/127.0.0.1:7447", metavar="ENDPOINT",
                         help="the router's listen endpoint (default tcp/127.0.0.1:7447)")
    cluster.add_argument("--out", metavar="F", help="write to F (default stdout); zenoh-users.txt goes beside it")
    cluster.set_defaults(func=_cmd_cluster_config)

    request = subparsers.add_parser("request", help="send a request to a running planner service")
    which = request.add_subparsers(dest="request_kind", required=True)
    step = which.add_parser("step", help="plan one step")
    step.add_argument("--kind", required=True, choices=STEP_KINDS)
    for flag, name, typ, help_ in cli_flags():  # (each kind's fields, from planner.schema)
        step.add_argument(flag, dest=name, type=typ, help=help_, **({"choices": (1, 2)} if name == "lead_foot" else {}))
    step.add_argument("--rate", type=float, help="Hz of the profiles (default 200)")
    step.add_argument("--target", metavar="JSON", help='target object, e.g. \'{"hip": {"p": [0.1, 0, 1.05], "q": [0, 0, 0, 1]}}\'')
    step.add_argument("--solver", choices=("ipopt", "fatrop"))
    step.add_argument("--solver-time-limit", type=float, metavar="S", help="options.time_limit_s")
    step.add_argument("--request", metavar="F", help="a JSON step request to start from (flags override it)")
    step.add_argument("--id", help="request id (echoed)")
    step.add_argument("--out", metavar="DIR", help="write plan.json, actuators.csv, report.md, plots and plan.html into DIR")
    step.add_argument("--model", metavar="F", help="model file for the --out files (default models/centaurob.toml)")
    _client_options(step, 300.0)
    step.set_defaults(func=_cmd_step)
    gait = which.add_parser("gait", help="plan the steps of a problem file")
    gait.add_argument("problem", metavar="PROBLEM.toml")
    gait.add_argument("--id", help="request id (echoed)")
    gait.add_argument("--out", metavar="DIR", help="write plan.json, actuators.csv, report.md, plots and plan.html into DIR")
    gait.add_argument("--model", metavar="F", help="model file for the --out files (default: the problem's)")
    _client_options(gait, 900.0)
    gait.set_defaults(func=_cmd_gait)
    health = which.add_parser("health", help="the service's health report")
    health.add_argument("--instance", metavar="ID", help="the report of this instance (its own key)")
    health.add_argument("--all", action="store_true", help="the report of every live instance")
    _client_options(health, 5.0)
    health.set_defaults(func=_cmd_health)
