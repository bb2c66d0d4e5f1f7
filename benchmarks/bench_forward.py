"""Timing of the leg forward kinematics: ``forward_all`` (all assembly modes) and ``track``.

Usage::

    python benchmarks/bench_forward.py [--samples 300] [--seed 0] [--write docs/benchmarks.md]

Each sample is a random foot pose of leg 1 around the nominal stance (foot origin within
+-0.2 m of its nominal place, rotation up to about 17 deg about each axis) whose six lengths
lie inside the actuator range. ``forward_all`` is timed once per sample; ``track`` starts
from the true pose moved by one control cycle of fast motion (0.25 mm, 1 mrad in random
directions). Every call is timed separately with ``time.perf_counter`` after a warm-up; the
table gives the median and the 90th percentile per call. With ``--write FILE`` the section
``## Forward kinematics`` of FILE is replaced (or appended; FILE is created if absent),
other sections are left alone.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from planner.kinematics.forward import forward_all, leg_lengths, track  # noqa: E402
from planner.model import load  # noqa: E402

SECTION = "## Forward kinematics"


def rotation(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector [rad] (Rodrigues)."""
    angle = float(np.linalg.norm(phi))
    if angle < 1e-15:
        return np.eye(3)
    k = np.array([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]]) / angle
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def sample_poses(samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, list, list]:
    """Geometry of leg 1 and ``samples`` (true pose, lengths) pairs inside the stroke."""
    model = load()
    leg = model.leg(1)
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    act = model.actuator
    rng = np.random.default_rng(seed)
    poses, lengths = [], []
    while len(poses) < samples:
        pose = np.eye(4)
        pose[:3, :3] = rotation(rng.uniform(-0.3, 0.3, 3))
        pose[:3, 3] = leg.origin_in_hip + [0.0, 0.0, -1.0] + rng.uniform(-0.2, 0.2, 3)
        length = leg_lengths(hip, foot, pose)
        if act.length_min <= length.min() and length.max() <= act.length_max:
            poses.append(pose)
            lengths.append(length)
    return hip, foot, poses, lengths


def per_call(fn, args: list[tuple]) -> np.ndarray:
    """Wall time of each call ``fn(*a)`` [s], after a warm-up on the first few."""
    for a in args[:20]:
        fn(*a)
    out = np.empty(len(args))
    for i, a in enumerate(args):
        t0 = time.perf_counter()
        fn(*a)
        out[i] = time.perf_counter() - t0
    return out


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def run(samples: int, seed: int) -> str:
    """The benchmark as a markdown section."""
    hip, foot, poses, lengths = sample_poses(samples, seed)
    rng = np.random.default_rng(seed + 1)
    fa_args = [(hip, foot, l) for l in lengths]
    counts = [len(forward_all(*a)) for a in fa_args]
    t_all = per_call(forward_all, fa_args)

    def nudge(pose: np.ndarray) -> np.ndarray:
        d = rng.normal(size=3)
        w = rng.normal(size=3)
        prev = pose.copy()
        prev[:3, 3] += 2.5e-4 * d / np.linalg.norm(d)
        prev[:3, :3] = rotation(1e-3 * w / np.linalg.norm(w)) @ pose[:3, :3]
        return prev

    tr_args = [(hip, foot, l, nudge(p)) for p, l in zip(poses, lengths)]
    worst = max(float(np.abs(track(*a) - p).max()) for a, p in zip(tr_args, poses))
    t_track = per_call(track, tr_args)

    def us(t: np.ndarray, q: float) -> str:
        return f"{np.percentile(t, q) * 1e6:.0f} us"

    when = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    lines = [
        SECTION,
        "",
        f"`python benchmarks/bench_forward.py`: {samples} random reachable poses of leg 1 "
        f"(seed {seed}), each call timed on its own.",
        "",
        "| function | median per call | p90 per call | notes |",
        "|---|---|---|---|",
        f"| `forward_all` | {us(t_all, 50)} | {us(t_all, 90)} | all assembly modes; "
        f"{min(counts)}-{max(counts)} per pose, mean {np.mean(counts):.2f} |",
        f"| `track` | {us(t_track, 50)} | {us(t_track, 90)} | from the pose one control cycle "
        f"earlier (0.25 mm, 1 mrad); largest pose error {worst:.1e} |",
        "",
        f"Machine: {platform.platform()}, {os.cpu_count()} CPUs ({cpu_model()}), Python "
        f"{platform.python_version()}, numpy {np.__version__}; {when}.",
        "",
    ]
    return "\n".join(lines)


def write_section(path: Path, section: str) -> None:
    """Replace the ``## Forward kinematics`` section of ``path`` (or append it)."""
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("# Benchmarks\n\n" + section)
        return
    lines = path.read_text().splitlines(keepends=True)
    start = next((i for i, l in enumerate(lines) if l.rstrip() == SECTION), None)
    if start is None:
        text = "".join(lines)
        if text and not text.endswith("\n"):
            text += "\n"
        path.write_text(text + ("\n" if text and not text.endswith("\n\n") else "") + section)
        return
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    tail = "".join(lines[end:])
    path.write_text("".join(lines[:start]) + section + ("\n" + tail if tail else ""))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--write", type=Path, default=None, metavar="FILE")
    args = parser.parse_args(argv)
    section = run(args.samples, args.seed)
    print(section)
    if args.write is not None:
        write_section(args.write, section)
        print(f"(written to {args.write})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
