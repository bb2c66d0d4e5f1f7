"""Throughput of the batched whole-robot kinematics on one core.

Usage::

    python benchmarks/bench_kinematics.py [--states 100000] [--loop 2000] [--write [docs/benchmarks.md]]

Measures, on ``--states`` random states around the nominal stance (2 legs per state):

- ``RobotKinematics.basic`` (lengths, unit vectors, Cardan angles) and
  ``RobotKinematics.positions`` (everything, incl. DCJ angles, passive rotation, body frames),
  each compiled to C (``compiled=True``) and on CasADi's virtual machine;
- the same public functions called state by state in a Python loop on ``--loop`` states, and
  the batch/loop speed ratio.

Targets: compiled ``basic`` >= 1e6 leg evaluations/s, batch/loop ratio >= 15x.

The process is pinned to one CPU and BLAS/OpenMP threads are set to 1 (CasADi's ``map`` is
serial by default). ``compiled=True`` generates C and compiles it once into
``$CENTAUROB_CACHE`` or ``~/.cache/centaurob`` (some seconds the first time, milliseconds
after); that time is reported apart and not counted in the throughput.

``--write`` replaces (or appends) the section ``## Kinematics`` of the given markdown file and
leaves its other sections alone.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import datetime  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from planner.casadi_tools import cache_dir  # noqa: E402
from planner.kinematics.robot import RobotKinematics  # noqa: E402
from planner.model import load  # noqa: E402

SECTION = "## Kinematics"
TARGET_RATE = 1e6  # leg evaluations / s, compiled basic
TARGET_RATIO = 15.0  # batch / Python loop


def pin_one_core() -> str:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[0]})
        return f"pinned to CPU {cpus[0]}"
    except (AttributeError, OSError):
        return "not pinned"


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def random_states(nominal: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """Random states around the nominal stance: position offsets and small rotations."""
    rng = np.random.default_rng(seed)
    x = np.repeat(nominal[None], n, axis=0)
    spread = np.array([[0.05, 0.05, 0.05], [0.2, 0.1, 0.12], [0.2, 0.1, 0.12]])
    for b in range(3):
        x[:, 7 * b : 7 * b + 3] += rng.uniform(-1, 1, (n, 3)) * spread[b]
        half = rng.normal(0.0, 0.05, (n, 3))  # half rotation vector, about 0.1 rad
        q = np.hstack([np.sin(np.linalg.norm(half, axis=1, keepdims=True)) * half
                       / np.maximum(np.linalg.norm(half, axis=1, keepdims=True), 1e-300),
                       np.cos(np.linalg.norm(half, axis=1, keepdims=True))])
        x[:, 7 * b + 3 : 7 * b + 7] = q  # nominal rotations are the identity
    return x


def best_time(fn, arg: np.ndarray, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(arg)
        best = min(best, time.perf_counter() - t0)
    return best


def loop_time(fn, states: np.ndarray) -> float:
    t0 = time.perf_counter()
    for row in states:
        fn(row)
    return time.perf_counter() - t0


def kernel_time(batch_fn, x: np.ndarray, repeat: int, chunk: int = 4096) -> float:
    """Diagnostic: the same mapped CasADi function evaluated through ``Function.buffer`` on
    numpy memory (no DM conversion), in chunks like the public wrapper. Returns seconds."""
    n = len(x) - len(x) % chunk
    f = batch_fn.fn.map(chunk)
    buf, trigger = f.buffer()
    outs = [np.empty((chunk, f.numel_out(i) // chunk)) for i in range(f.n_out())]
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    blocks = [np.ascontiguousarray(x[s : s + chunk]) for s in range(0, n, chunk)]
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for b in blocks:
            buf.set_arg(0, memoryview(b))
            trigger()
        best = min(best, time.perf_counter() - t0)
    return best * len(x) / n


def run(n_states: int, n_loop: int, repeat: int) -> tuple[str, bool]:
    pinned = pin_one_core()
    model = load()
    x = random_states(RobotKinematics(model).nominal, n_states)
    sub = x[:n_loop]
    rows = []
    results = {}
    kernels = {}
    notes = []
    for compiled in (True, False):
        kin = RobotKinematics(model, compiled=compiled)
        for name in ("basic", "positions"):
            fn = getattr(kin, name)
            t1 = time.perf_counter()
            fn(x[:1])  # builds (and for compiled, generates + compiles or loads) the function
            setup = time.perf_counter() - t1
            fn(x)  # creates the mapped functions for every chunk width
            t_batch = best_time(fn, x, repeat)
            t_loop = loop_time(fn, sub)
            batch_rate = 2 * n_states / t_batch
            loop_rate = 2 * n_loop / t_loop
            mode = "compiled (C)" if compiled else "CasADi VM"
            results[(name, compiled)] = (batch_rate, loop_rate, fn(sub))
            rows.append((name, mode, setup, t_batch, batch_rate, loop_rate, batch_rate / loop_rate))
            kernels[(name, compiled)] = 2 * n_states / kernel_time(getattr(kin, "_" + name), x, repeat)
            print(f"{name:9s} {mode:12s} setup {setup:7.2f} s  batch {t_batch:7.3f} s  "
                  f"{batch_rate:12,.0f} leg evals/s  loop {loop_rate:10,.0f} /s  ratio {batch_rate / loop_rate:6.1f}x",
                  flush=True)
        del kin
        if compiled:
            total = sum(r[2] for r in rows)
            notes.append(f"set-up of the compiled functions {total:.2f} s in this run (C is generated and "
                         f"compiled once into {cache_dir()}, some seconds; later runs load it from there)")
    # the compiled and VM functions agree, and the loop gives the batch's numbers
    diff = max(
        float(np.max(np.abs(results[(name, True)][2][k] - results[(name, False)][2][k])))
        for name in ("basic", "positions") for k in results[(name, True)][2]
    )
    notes.append(f"compiled vs VM outputs on the loop subset: max |difference| {diff:.1e}")
    notes.append(
        "diagnostic, not the public API: the same mapped functions evaluated through CasADi's "
        "`Function.buffer` on numpy memory (no DM <-> numpy conversion): "
        + ", ".join(f"`{name}` {'compiled' if c else 'VM'} {r:,.0f}" for (name, c), r in kernels.items())
        + " leg evaluations/s"
    )

    basic_rate = results[("basic", True)][0]
    ratio = basic_rate / results[("basic", True)][1]
    ok = basic_rate >= TARGET_RATE and ratio >= TARGET_RATIO
    now = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    lines = [
        SECTION,
        "",
        f"`python benchmarks/bench_kinematics.py` ({now}). Machine: {cpu_name()}; "
        f"{platform.platform()}; Python {platform.python_version()}, CasADi {ca.__version__}, "
        f"NumPy {np.__version__}. One core ({pinned}, OMP/BLAS threads 1).",
        "",
        f"{n_states:,} random states around the nominal stance (2 legs each); throughput in leg "
        f"evaluations per second, best of {repeat}; the loop calls the same public function state "
        f"by state on the first {n_loop:,} states.",
        "",
        "| function | mode | set-up [s] | batch time [s] | batch [leg evals/s] | Python loop [leg evals/s] | batch / loop |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for name, mode, setup, t_batch, rate, lrate, r in rows:
        lines.append(f"| `{name}` | {mode} | {setup:.2f} | {t_batch:.3f} | {rate:,.0f} | {lrate:,.0f} | {r:.1f}x |")
    lines += [
        "",
        f"Targets: compiled `basic` >= {TARGET_RATE:,.0f} leg evaluations/s: **{'met' if basic_rate >= TARGET_RATE else 'NOT met'}** "
        f"({basic_rate:,.0f}); batch/loop ratio >= {TARGET_RATIO:.0f}x: "
        f"**{'met' if ratio >= TARGET_RATIO else 'NOT met'}** ({ratio:.1f}x).",
        "",
    ]
    lines += [f"- {n}" for n in notes]
    lines.append("")
    return "\n".join(lines), ok


def write_section(path: Path, text: str) -> None:
    """Replace the ``## Kinematics`` section of ``path`` (up to the next ``## `` heading), or
    append it; other sections are kept as they are."""
    old = path.read_text(encoding="utf-8") if path.exists() else "# Benchmarks\n"
    pattern = re.compile(rf"^{re.escape(SECTION)}[ \t]*\n.*?(?=^## |\Z)", re.M | re.S)
    if pattern.search(old):
        new = pattern.sub(lambda _: text.rstrip("\n") + "\n\n", old, count=1)
    else:
        new = old.rstrip("\n") + "\n\n" + text
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(new.rstrip("\n") + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--states", type=int, default=100_000)
    ap.add_argument("--loop", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--write", nargs="?", const=str(ROOT / "docs" / "benchmarks.md"), default=None,
                    metavar="PATH", help="update the '## Kinematics' section of PATH (docs/benchmarks.md)")
    args = ap.parse_args(argv)
    print("Note: compiled=True generates C and compiles it once into the cache "
          f"({cache_dir()}); the first run takes some seconds more.", flush=True)
    text, ok = run(args.states, args.loop, args.repeat)
    print()
    print(text)
    if args.write:
        write_section(Path(args.write), text)
        print(f"wrote section '{SECTION}' of {args.write}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
