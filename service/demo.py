"""``make demo``: start a service, send a straight step, write the plan's files, stop it.

The files are those of ``centaurob request step --out``: ``plan.json``, ``actuators.csv``,
``report.md``, the plots and ``plan.html`` (open it in a browser to watch the step).

``python -m service.demo [--port P] [--out DIR] [--length M]``; the service runs in a
subprocess on ``tcp/127.0.0.1:P`` (default 7449, so that it does not collide with a
``make serve`` on 7447) and the client is ``centaurob request step`` itself.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

from service.testing import ServiceProcess

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m service.demo", description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, default=7449)
    parser.add_argument("--out", default="out/demo")
    parser.add_argument("--length", type=float, default=0.3)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    prefix = "centaurob/planner"
    print(f"starting the planner service on tcp/127.0.0.1:{args.port} ...", flush=True)
    svc = ServiceProcess("--workers", str(args.workers), port=args.port, prefix=prefix)
    try:
        t0 = time.monotonic()
        svc.wait_until("ok", timeout=600)
        print(f"ready after {time.monotonic() - t0:.1f} s; sending a {args.length} m straight step", flush=True)
        cmd = [sys.executable, "-m", "service", "request", "step", "--kind", "straight", "--length", str(args.length),
               "--id", "demo", "--connect", svc.endpoint, "--prefix", prefix, "--out", args.out, "--timeout", "600"]
        print("$ centaurob " + " ".join(cmd[3:]), flush=True)
        t0 = time.monotonic()
        code = subprocess.call(cmd)
        print(f"answered in {time.monotonic() - t0:.1f} s (exit code {code})", flush=True)
        if code == 0:
            print(f"open {args.out}/plan.html in a browser to watch the step", flush=True)
        return code
    finally:
        svc.stop()
        print("service stopped", flush=True)


if __name__ == "__main__":
    sys.exit(main())
