"""Files of the offline gait command line: ``plan.json``, ``actuators.csv``, ``report.md``.

- ``plan.json``: the plan record (``centaurob.plan/1``), compact JSON.
- ``actuators.csv``: one row per sample: ``t`` [s], then per actuator ``<name>_length_cmd``
  [m], ``<name>_velocity`` [m/s], ``<name>_force_friction`` [N] (1A, 1B, ..., 2F) — what an
  actuator controller consumes.
- ``report.md``: a summary table (duration, distance, speed), the smallest margin to every
  limit with where and when it occurs, the largest forces, and the solver's figures.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import stat
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np

from planner.errors import ErrorCode, PlannerError
from planner.kinematics import limits
from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.model import DCJ_NAMES, RobotModel
from planner.profiles.readback import array, trajectory_of

__all__ = ["write_plan", "write_actuators_csv", "write_report", "summary", "limit_margins", "LimitMargin",
           "output_folder", "OutputError", "replacing_file"]


class OutputError(PlannerError):
    """An output folder that cannot be written; names it."""

    code = ErrorCode.INVALID_REQUEST


def output_folder(out: str | Path) -> Path:
    """The output folder ``out``, created if need be and checked writable (before a long
    planning run, not after it).

    Raises
    ------
    OutputError
        It is a file, cannot be created, or cannot be written to.
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out, prefix=".centaurob-", delete=True)
        probe.close()
    except OSError as exc:
        raise OutputError(f"output folder {out}: {exc.strerror or exc}", folder=str(out)) from None
    return out


@contextlib.contextmanager
def replacing_file(path: Path, mode: str = "w", newline: str | None = None) -> Iterator[IO]:
    """A file (``mode`` ``"w"``: UTF-8 text, ``"wb"``: bytes) that replaces ``path`` only once
    it is completely written (a full disk or an interruption leaves the previous file, not a
    truncated one)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(os.path.realpath(path))  # (a symbolic link: replace the file it names)
    try:
        permissions = stat.S_IMODE(os.stat(path).st_mode)  # an earlier file keeps its permissions
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        permissions = 0o666 & ~umask  # as open(path, "w") would create it
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, permissions)
        with (os.fdopen(fd, "w", encoding="utf-8", newline=newline) if mode == "w" else os.fdopen(fd, "wb")) as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_plan(plan: dict, path: Path) -> None:
    """``plan.json`` (NaN never appears: the record holds None)."""
    with replacing_file(path) as fh:
        json.dump(plan, fh, separators=(",", ":"), allow_nan=False)


def write_actuators_csv(plan: dict, path: Path) -> None:
    """``actuators.csv`` (see the module docstring)."""
    t = array(plan, "t", (None,))
    m = len(t)
    names = plan["actuators"]["names"]
    cols = {k: array(plan, f"actuators.{k}", (m, len(names))) for k in ("length_cmd", "velocity", "force_friction")}
    with replacing_file(path, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t"] + [f"{n}_{k}" for n in names for k in cols])
        for i in range(m):
            w.writerow([f"{t[i]:.6f}"] + [f"{cols[k][i, j]:.9g}" for j in range(len(names)) for k in cols])


@dataclass
class LimitMargin:
    """The smallest margin to one limit over a plan.

    Attributes
    ----------
    limit
        Name.
    margin
        Smallest ``bound - value`` (positive: within the limit), in ``unit``.
    value, bound
        The value there and its bound.
    where
        Actuator, joint, leg or platform.
    time
        When [s].
    unit
        Unit of margin, value and bound.
    """

    limit: str
    margin: float
    value: float
    bound: float
    where: str
    time: float
    unit: str


def _worst(limit: str, margin: np.ndarray, value: np.ndarray, bound: float | np.ndarray, names, t, unit: str,
           scale: float = 1.0) -> LimitMargin:
    margin = np.where(np.isfinite(margin), margin, np.inf)
    s, c = np.unravel_index(int(np.argmin(margin)), margin.shape)
    b = bound[s, c] if np.ndim(bound) == 2 else bound
    return LimitMargin(limit, float(margin[s, c]) * scale, float(value[s, c]) * scale, float(b) * scale,
                       names[c], float(t[s]), unit)


def limit_margins(model: RobotModel, plan: dict, kin: RobotKinematics | None = None) -> list[LimitMargin]:
    """Smallest margin to every limit over the plan's samples, with where and when.

    Actuator profiles and stability come from the record; joint angles, flare and the
    singularity indicator from the kinematics of its platform poses.
    """
    kin = kin or RobotKinematics(model)
    traj = trajectory_of(plan)
    t = traj.t
    m = len(t)
    act, lim = model.actuator, model.limits
    a = {k: array(plan, f"actuators.{k}", (m, 12)) for k in ("length", "velocity", "acceleration", "force_friction")}
    names = list(ACTUATOR_NAMES)
    out = []
    length = a["length"]
    lo, hi = length - act.length_min, act.length_max - length
    out.append(_worst("length (range)", np.minimum(lo, hi), length, np.where(lo < hi, act.length_min, act.length_max),
                      names, t, "mm", 1e3))
    out.append(_worst("velocity", act.velocity_max - np.abs(a["velocity"]), np.abs(a["velocity"]), act.velocity_max,
                      names, t, "mm/s", 1e3))
    out.append(_worst("acceleration", act.acceleration_max - np.abs(a["acceleration"]), np.abs(a["acceleration"]),
                      act.acceleration_max, names, t, "m/s^2"))
    out.append(_worst("force (with friction)", act.force_max - np.abs(a["force_friction"]),
                      np.abs(a["force_friction"]), act.force_max, names, t, "N"))
    pos = kin.positions(traj.pose)
    mg = limits.margins(model, pos)
    dcj = [f"{leg}{d}" for leg in (1, 2) for d in DCJ_NAMES]
    deg = np.degrees(1.0)
    for key, label in (("cardan_sum", "Cardan |alpha|+|beta| (1:1 range)"), ("cardan_af_curve", "Cardan A/F curve (5.1)"),
                       ("dcj_section", "double Cardan sections (Table 5.1)"), ("flare", "flare angle")):
        if key not in mg:
            continue
        arr = np.asarray(mg[key])
        where = {12: names, 6: dcj, 4: ["1A", "1F", "2A", "2F"]}[arr.shape[1]]
        if key == "flare":
            out.append(_worst(label, arr, pos["flare"], lim.flare_min, where, t, "deg", deg))
        elif key == "cardan_sum":
            out.append(_worst(label, arr, lim.cardan_sum_max - arr, lim.cardan_sum_max, where, t, "deg", deg))
        else:  # a distance to a curved or sectioned boundary: no single value and bound
            out.append(_worst(label, arr, np.full(arr.shape, np.nan), np.nan, where, t, "deg", deg))
    ind = limits.singularity_distance(pos)
    out.append(_worst("singularity indicator I_s", ind - lim.singularity_min, ind, lim.singularity_min,
                      ["leg 1", "leg 2"], t, "m"))
    margin = array(plan, "stability.margin", (m,))[:, None]
    out.append(_worst("FRI in support polygon", margin, margin, 0.0, ["FRI"], t, "mm", 1e3))
    tilt = np.abs(traj.coords[:, 3:5])
    out.append(_worst("hip tilt (roll, pitch)", lim.hip_tilt_max - tilt, tilt, lim.hip_tilt_max, ["roll", "pitch"], t,
                      "deg", np.degrees(1.0)))
    yaw_rate = np.abs(traj.twist[:, 5:6])
    out.append(_worst("hip yaw rate", lim.hip_yaw_rate_max - yaw_rate, yaw_rate, lim.hip_yaw_rate_max, ["hip"], t,
                      "rad/s"))
    acc = np.linalg.norm(traj.accel[:, 0:3], axis=1)[:, None]
    out.append(_worst("hip acceleration", lim.hip_acceleration_max - acc, acc, lim.hip_acceleration_max, ["hip"], t,
                      "m/s^2"))
    return out


def summary(plan: dict) -> dict:
    """Duration [s], hip travel [m] (start to end, horizontal), path length [m], mean speed
    [m/s], turned angle [rad]."""
    t = array(plan, "t", (None,))
    hip = array(plan, "platforms.hip.p", (len(t), 3))
    q = array(plan, "platforms.hip.q", (len(t), 4))
    yaw = np.unwrap(2 * np.arctan2(q[:, 2], q[:, 3]))  # level hip: yaw from the z part
    duration = float(t[-1])
    travel = float(np.linalg.norm(hip[-1, :2] - hip[0, :2]))
    path = float(np.linalg.norm(np.diff(hip[:, :2], axis=0), axis=1).sum())
    return {"duration_s": duration, "distance_m": travel, "path_length_m": path,
            "speed_m_s": travel / duration if duration > 0 else 0.0, "turn_rad": float(yaw[-1] - yaw[0])}


def write_report(plan: dict, model: RobotModel, path: Path, *, title: str = "Gait", timings: dict | None = None,
                 kin: RobotKinematics | None = None) -> None:
    """``report.md`` (see the module docstring); ``timings`` adds wall times [s] by label."""
    s = summary(plan)
    t = array(plan, "t", (None,))
    m = len(t)
    force = array(plan, "actuators.force", (m, 12))
    fric = array(plan, "actuators.force_friction", (m, 12))
    lines = [f"# {title}", "",
             f"Plan `{plan.get('id')}` for model `{plan['model']['name']}` (sha256 `{plan['model']['sha256'][:12]}...`), "
             f"{m} samples at {plan['rate_hz']:g} Hz, {len(plan['phases'])} phases; "
             f"dense check: **{'passed' if plan['checks']['ok'] else 'FAILED'}**.", "",
             "| quantity | value |", "|---|---|",
             f"| duration | {s['duration_s']:.3f} s |",
             f"| distance (hip, start to end) | {s['distance_m']:.3f} m |",
             f"| hip path length (horizontal) | {s['path_length_m']:.3f} m |",
             f"| mean speed | {s['speed_m_s']:.3f} m/s |",
             f"| turned | {np.degrees(s['turn_rad']):.1f} deg |"]
    for label, k in (("rigid-body", force), ("with friction", fric)):
        sm, c = np.unravel_index(int(np.argmax(np.abs(k))), k.shape)
        lines.append(f"| max force ({label}) | {abs(k[sm, c]):.0f} N ({ACTUATOR_NAMES[c]}, t = {t[sm]:.3f} s) |")
    sol = plan["solver"]
    lines += [f"| solver | {sol['name']}, {sol['status']} |",
              f"| solver iterations | {sol['iterations']} |",
              f"| solver time | {sol['solve_time_s']:.2f} s |",
              f"| objective | {sol['objective']:.4g} |"]
    for label, sec in (timings or {}).items():
        lines.append(f"| {label} | {sec:.2f} s |")
    lines += ["", "## Smallest margin to every limit", "",
              "Margin = bound - value (positive: within the limit), at the worst sample; values and bounds "
              "in the margin's unit (joint sections and the (5.1) curve: distance to the boundary only).", "",
              "| limit | margin | value | bound | where | when [s] |", "|---|---:|---:|---:|---|---:|"]
    for r in limit_margins(model, plan, kin):
        value = "-" if not np.isfinite(r.value) else f"{r.value:.4g}"
        bound = "-" if not np.isfinite(r.bound) else f"{r.bound:.4g}"
        lines.append(f"| {r.limit} | {r.margin:.4g} {r.unit} | {value} | {bound} | {r.where} | {r.time:.3f} |")
    lines += ["", "## Phases", "", "| phase | support | moving | t0 [s] | t1 [s] |", "|---|---|---|---:|---:|"]
    for ph in plan["phases"]:
        lines.append(f"| {ph['name']} | {', '.join(ph['support'])} | {', '.join(ph['moving'])} | {ph['t0']:.3f} | {ph['t1']:.3f} |")
    lines += ["", "Plots: `fri.png` (FRI and GCoM over the support polygons), `lengths.png`, `velocities.png`, "
              "`forces.png` (with and without friction), `paths.png` (platform paths); `plan.html`: the motion "
              "in 3-D, to open in a browser (the plots and the replay need the `plots` and `view` extras).", ""]
    with replacing_file(path) as fh:
        fh.write("\n".join(lines))
