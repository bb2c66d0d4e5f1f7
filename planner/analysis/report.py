"""Terminal summaries and CSV files of the analyses (mm and degrees for people, SI in files).

For each study a ``*_text`` function returns the summary printed by ``centaurob analyze`` and
a ``write_*`` function writes its CSV files into a folder and returns their paths.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from planner.analysis.condition import ConditionSurvey
from planner.analysis.design import DesignSweep
from planner.analysis.ellipsoids import EllipsoidSurvey
from planner.analysis.singularity import SingularityMap
from planner.analysis.tables import write_csv
from planner.analysis.workspace import Workspace

__all__ = ["workspace_text", "write_workspace", "ellipsoid_text", "write_ellipsoids",
           "condition_text", "write_condition", "singularity_text", "write_singularity",
           "design_text", "write_design"]


def _mm(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{1e3 * v:+.0f}"


# ------------------------------------------------------------------ workspace

def workspace_text(ws: Workspace) -> str:
    """Extreme reaches, sizes, clipping and the standing mode."""
    r = ws.ranges
    lines = [
        f"Workspace of leg {ws.leg_id}: z {1e3 * r.z_min:.0f} .. {1e3 * r.z_max:.0f} mm, rho <= "
        f"{1e3 * r.rho_max:.0f} mm, steps {1e3 * r.step:.0f} mm / {math.degrees(r.phi_step):.1f} deg; "
        f"agile: {len(ws.tilts)} tilts up to {math.degrees(r.tilt_max):.0f} deg "
        f"(outer ring every {math.degrees(r.rim_step):.1f} deg of arc, inner rings "
        f"{math.degrees(r.tilt_step):.0f} deg)",
        f"  {ws.evaluations:,} leg evaluations in {ws.seconds:.1f} s",
        "  set                   points   volume [m^3]   x [mm]          y [mm]          z [mm]",
    ]
    for which, label in (("agile", "agile"), ("constant", "constant orientation")):
        e = ws.extremes(which)
        lines.append(
            f"  {label:<20} {len(ws.points(which)):>8,}   {ws.volume(which):12.4f}   "
            + "   ".join(f"{_mm(e[a][0]):>5} .. {_mm(e[a][1]):>5}" for a in "xyz"))
    for which in ("agile", "constant"):
        faces = ws.clipped(which)
        if faces:
            lines.append(f"  note: the {which} set reaches the search range at {', '.join(faces)} "
                         "(it may continue beyond)")
    z = ws.grid.z
    for mask, label in ((ws.standing_level, "level foot"), (ws.standing_tilted, "with every tilt")):
        if mask.any():
            lines.append(f"  standing spin |yaw| <= {math.degrees(r.yaw_max):.0f} deg ({label}): "
                         f"z {1e3 * z[mask].min():.0f} .. {1e3 * z[mask].max():.0f} mm "
                         f"({int(mask.sum())} of {len(z)} heights)")
        else:
            lines.append(f"  standing spin |yaw| <= {math.degrees(r.yaw_max):.0f} deg ({label}): "
                         "at no height")
    for values, what, full in ((ws.standing_tilt, "largest tilt with the whole yaw range",
                                r.tilt_max), (ws.standing_yaw, "largest |yaw| with every tilt", r.yaw_max)):
        if np.all(np.isnan(values)):
            continue
        best = np.nanmax(values)
        at = z[values == best]
        lines.append(f"  standing, {what}: {math.degrees(best):.0f} of {math.degrees(full):.0f} deg "
                     f"(at z {1e3 * at.min():.0f} .. {1e3 * at.max():.0f} mm)")
    return "\n".join(lines)


def write_workspace(ws: Workspace, out: Path) -> list[Path]:
    """``workspace_points.csv`` (every constant-orientation node, agile flag),
    ``workspace_extremes.csv``, ``workspace_standing.csv``, ``workspace_boundary.csv``
    (refined edges at the extremes)."""
    out = Path(out)
    const = ws.constant.copy()
    const[:, 0, 1:] = False
    pts = ws.grid.points()[const]
    agile = ws.agile[const]
    files = [write_csv(out / "workspace_points.csv",
                       {"x_m": pts[:, 0], "y_m": pts[:, 1], "z_m": pts[:, 2], "agile": agile.astype(int)})]
    rows: dict[str, list] = {"set": [], "axis": [], "min_m": [], "max_m": []}
    for which in ("agile", "constant"):
        for a, (lo, hi) in ws.extremes(which).items():
            rows["set"].append(which)
            rows["axis"].append(a)
            rows["min_m"].append(lo)
            rows["max_m"].append(hi)
    files.append(write_csv(out / "workspace_extremes.csv", rows))
    files.append(write_csv(out / "workspace_standing.csv",
                           {"z_m": ws.grid.z, "spin_level": ws.standing_level.astype(int),
                            "spin_tilted": ws.standing_tilted.astype(int),
                            "spin_tilt_max_deg": np.degrees(ws.standing_tilt),
                            "tilted_yaw_max_deg": np.degrees(ws.standing_yaw)}))
    cols: dict[str, list] = {k: [] for k in ("set", "axis", "inside_x_m", "inside_y_m", "inside_z_m",
                                             "outside_x_m", "outside_y_m", "outside_z_m")}
    for which, e in ws.edges.items():
        for i in range(len(e.inside)):
            cols["set"].append(which)
            cols["axis"].append(str(e.axis[i]))
            for k, a in enumerate("xyz"):
                cols[f"inside_{a}_m"].append(e.inside[i, k])
                cols[f"outside_{a}_m"].append(e.outside[i, k])
    files.append(write_csv(out / "workspace_boundary.csv", cols))
    return files


# ------------------------------------------------------------------ ellipsoids

def ellipsoid_text(trans: EllipsoidSurvey, rot: EllipsoidSurvey, ground_z: float) -> str:
    """Axis statistics, anisotropy and axis angles of both ellipsoid families."""
    lines = [f"Velocity ellipsoids (5.3.1), |q_dot| <= sqrt(6) x {trans.rate_bound / math.sqrt(6):.2f} m/s:"]
    for ell, unit, where, char in ((trans, "m/s", "agile workspace, foot level", "minor"),
                                   (rot, "rad/s", f"ground plane z = {1e3 * ground_z:.0f} mm", "major")):
        s = ell.statistics()
        lines.append(f"  {ell.kind} ({where}), {int(s['samples'])} samples")
        if s["samples"] == 0:
            continue
        for name in ("major", "middle", "minor"):
            lines.append(f"    {name:<6} RMS {s[name + '_rms']:8.4f} {unit}, deviation "
                         f"{s[name + '_dev_min_pct']:+.1f} % .. {s[name + '_dev_max_pct']:+.1f} %")
        lines.append(f"    ratios (RMS): major/minor {s['major/minor']:.2f}, middle/minor "
                     f"{s['middle/minor']:.2f}, major/middle {s['major/middle']:.2f}")
        lines.append(f"    angle of the {char} axis to d_H-Fi: {s['angle_min_deg']:.2f} .. "
                     f"{s['angle_max_deg']:.2f} deg, RMS {s['angle_rms_deg']:.2f} deg")
    return "\n".join(lines)


def write_ellipsoids(trans: EllipsoidSurvey, rot: EllipsoidSurvey, out: Path) -> list[Path]:
    """``ellipsoids_translational.csv`` and ``ellipsoids_rotational.csv``: position, the three
    semi-axes (major first) and their directions, and the characteristic-axis angle."""
    files = []
    for ell, unit in ((trans, "mps"), (rot, "radps")):
        cols: dict[str, np.ndarray] = {"x_m": ell.points[:, 0], "y_m": ell.points[:, 1], "z_m": ell.points[:, 2]}
        for k, name in enumerate(("major", "middle", "minor")):
            cols[f"{name}_{unit}"] = ell.axes[:, k]
            for c, a in enumerate("xyz"):
                cols[f"{name}_dir_{a}"] = ell.directions[:, c, k]
        cols["angle_deg"] = np.degrees(ell.angle)
        files.append(write_csv(Path(out) / f"ellipsoids_{ell.kind}.csv", cols))
    return files


# ------------------------------------------------------------------ condition

def condition_text(cond: ConditionSurvey) -> str:
    """Range, GCI and fitted slope of the condition number."""
    if len(cond.kappa) == 0:
        return "Condition number: no agile workspace"
    k = cond.kappa[np.isfinite(cond.kappa)]
    return "\n".join([
        f"Scaled condition number over the agile workspace (5.3.2), {len(cond.kappa)} samples:",
        f"  kappa {k.min():.2f} .. {k.max():.2f}, GCI (5.10) {cond.gci:.2f}",
        f"  fitted line kappa = {cond.intercept:.2f} + {cond.slope / 1e3:.5f} x |d_H-Fi| [mm] "
        f"(|d| {1e3 * cond.displacement.min():.0f} .. {1e3 * cond.displacement.max():.0f} mm)",
    ])


def write_condition(cond: ConditionSurvey, out: Path) -> list[Path]:
    """``condition.csv`` (every sample) and ``condition_binned.csv`` (over |d|)."""
    p = cond.points
    b = cond.binned()
    return [
        write_csv(Path(out) / "condition.csv", {"x_m": p[:, 0], "y_m": p[:, 1], "z_m": p[:, 2],
                                                "displacement_m": cond.displacement, "kappa": cond.kappa}),
        write_csv(Path(out) / "condition_binned.csv", {"displacement_m": b["center"], "count": b["count"],
                                                       "kappa_mean": b["mean"], "kappa_min": b["min"],
                                                       "kappa_max": b["max"]}),
    ]


# ------------------------------------------------------------------ singularity

def _where(mp: SingularityMap, locations: np.ndarray, limit: int = 3) -> str:
    parts = []
    for loc in locations[:limit]:
        parts.append(", ".join(
            f"{a.name} {math.degrees(v):.1f} deg" if a.angle else f"{a.name} {1e3 * v:.0f} mm"
            for a, v in zip(mp.scenario.axes, loc)))
    more = f" (+{len(locations) - limit} more)" if len(locations) > limit else ""
    return "; ".join(f"[{p}]" for p in parts) + more


def singularity_text(maps: list[SingularityMap]) -> str:
    """I_s range per scenario and where it changes sign."""
    lines = ["Screw singularity indicator I_s (5.4.2), per scenario:"]
    for mp in maps:
        s = mp.summary()
        c = mp.crossings
        lines.append(f"  {mp.scenario.name}: {mp.scenario.title}")
        lines.append(f"    {int(s['samples'])} poses: I_s {s['is_min']:.3f} .. {s['is_max']:.3f} m "
                     f"({100 * s['positive_fraction']:.1f} % positive); inside the joint limits "
                     f"({int(s['limits_samples'])}): {s['limits_is_min']:.3f} .. {s['limits_is_max']:.3f} m")
        if len(c.indicator_edges) == 0:
            lines.append("    I_s keeps its sign: no singularity")
            continue
        zeros, poles = c.location[c.kind == "zero"], c.location[c.kind == "pole"]
        if len(zeros):
            lines.append(f"    I_s crosses zero on {len(zeros)} grid edges (singular), e.g. {_where(mp, zeros)}")
        if len(poles):
            lines.append(f"    I_s changes sign through infinity on {len(poles)} edges (BKC planes "
                         f"parallel, not singular), e.g. {_where(mp, poles)}")
        if len(zeros) or len(c.det_edges):
            agree = "coincide with" if c.coincide() else "DIFFER from"
            lines.append(f"    det(J) changes sign on {len(c.det_edges)} edges: the zero crossings "
                         f"{agree} them")
        else:
            lines.append("    det(J) keeps its sign: no singularity")
    return "\n".join(lines)


def write_singularity(maps: list[SingularityMap], out: Path) -> list[Path]:
    """``singularity_<scenario>.csv`` (grid parameters in m or deg, I_s, det J relative to
    the nominal stance, inside the joint limits) and ``singularity_crossings.csv``."""
    files = []
    cross: dict[str, list] = {"scenario": [], "kind": [], "location": []}
    for mp in maps:
        sc = mp.scenario
        v = sc.valid.ravel()
        params = sc.parameters()[v]
        cols: dict[str, np.ndarray] = {}
        for k, a in enumerate(sc.axes):
            cols[f"{a.name}_deg" if a.angle else f"{a.name}_m"] = np.degrees(params[:, k]) if a.angle else params[:, k]
        cols["I_s_m"] = mp.indicator.ravel()[v]
        cols["det_rel"] = mp.det.ravel()[v]
        cols["within_limits"] = mp.within_limits.ravel()[v].astype(int)
        files.append(write_csv(Path(out) / f"singularity_{sc.name}.csv", cols))
        for kind, loc in zip(mp.crossings.kind, mp.crossings.location):
            cross["scenario"].append(sc.name)
            cross["kind"].append(str(kind))
            cross["location"].append(_where(mp, loc[None]).strip("[]").replace(",", ";"))
    files.append(write_csv(Path(out) / "singularity_crossings.csv", cross))
    return files


# ------------------------------------------------------------------ design

def design_text(sweep: DesignSweep) -> str:
    """The sweep table and the trend in a/b at the model's scale."""
    e = sweep.ellipse
    lines = [f"Hip-joint ellipse (5.3.2): model a = {1e3 * e.a:.2f} mm (y), b = {1e3 * e.b:.2f} mm (x), "
             f"a/b = {e.ratio:.3f}; {len(sweep.points)} designs in {sweep.seconds:.1f} s",
             "   a/b   scale   b [mm]   a [mm]     GCI   slope [1/mm]   kappa range     agile [m^3]"]
    for p in sweep.points:
        star = "  <- model" if p.reference else ""
        lines.append(f"  {p.ratio:5.3f}  {p.scale:5.2f}  {1e3 * p.b:7.1f}  {1e3 * p.a:7.1f}  {p.gci:7.2f}  "
                     f"{p.slope / 1e3:12.5f}   {p.kappa_min:6.1f} .. {p.kappa_max:6.1f}   {p.agile_volume:9.4f}{star}")
    for s in sorted({p.scale for p in sweep.points}):
        ok, pair = sweep.ratio_trend(s)
        if ok:
            lines.append(f"  scale {s:.2f}: the GCI falls as a/b grows at fixed b (as the source reports)")
        elif pair is not None:
            lo, hi = pair
            lines.append(f"  scale {s:.2f}: counter-example: a/b {lo.ratio:.3f} -> {hi.ratio:.3f} "
                         f"changes the GCI {lo.gci:.2f} -> {hi.gci:.2f}")
    return "\n".join(lines)


def write_design(sweep: DesignSweep, out: Path) -> list[Path]:
    """``design.csv``: one row per design."""
    pts = sweep.points
    return [write_csv(Path(out) / "design.csv", {
        "ratio": [p.ratio for p in pts], "scale": [p.scale for p in pts], "a_m": [p.a for p in pts],
        "b_m": [p.b for p in pts], "gci": [p.gci for p in pts], "slope_per_m": [p.slope for p in pts],
        "kappa_min": [p.kappa_min for p in pts], "kappa_max": [p.kappa_max for p in pts],
        "agile_volume_m3": [p.agile_volume for p in pts], "samples": [p.samples for p in pts],
        "reference": [int(p.reference) for p in pts]})]
