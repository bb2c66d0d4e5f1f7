"""``centaurob view PLAN.json [--out plan.html] [--model F] [--fps N]``: the 3-D replay of a plan.

Writes one HTML file that any browser opens offline (:mod:`planner.viewer.page`). Exit 0 when
written, 2 when the plan cannot be read or the ``view`` extra is missing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_parser", "run_view"]


def run_view(plan_path: str | Path, out: str | Path | None = None, model_path: str | Path | None = None,
             fps: float = 50.0) -> Path:
    """Read a plan file and write its replay; returns the HTML file (default: ``plan.html``
    beside the plan)."""
    from planner import model as model_mod
    from planner.profiles.readback import PlanFormatError
    from planner.viewer import VIEW_FILE, write_view

    plan_path = Path(plan_path)
    try:
        plan = json.loads(plan_path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise PlanFormatError("file", f"not UTF-8 ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise PlanFormatError("file", f"not valid JSON: {exc.msg} (line {exc.lineno})") from None
    if not isinstance(plan, dict):
        raise PlanFormatError("file", "expected a JSON object")
    model = model_mod.load(model_path)
    sha = (plan.get("model") or {}).get("sha256")
    if sha and sha != model.sha256:
        print(f"warning: the plan was made for model {str(sha)[:12]}..., the replay uses {model.sha256[:12]}... "
              "(pass --model)", file=sys.stderr)
    return write_view(plan, model, out if out is not None else plan_path.with_name(VIEW_FILE), fps=fps,
                      title=f"CENTAUROB plan {plan.get('id') or plan_path.name}")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 < value <= 1000.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1000], got {text}")
    return value


def _cmd_view(args: argparse.Namespace) -> int:
    try:
        path = run_view(args.plan, args.out, args.model, args.fps)
    except ValueError as exc:  # PlanFormatError, ModelError
        print(f"error: {args.plan}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} (open it in a browser: it needs no network and no server)")
    return 0


def add_parser(subparsers) -> None:
    """Register ``view`` with the ``centaurob`` command line."""
    v = subparsers.add_parser("view", help="write a plan's 3-D replay as one self-contained HTML file")
    v.add_argument("plan", help="plan file (plan.json)")
    v.add_argument("--out", default=None, help="HTML file (default: plan.html beside the plan)")
    v.add_argument("--model", default=None, help="model file (default: models/centaurob.toml)")
    v.add_argument("--fps", type=_positive, default=50.0, help="samples shown per second of motion (default 50)")
    v.set_defaults(func=_cmd_view)
