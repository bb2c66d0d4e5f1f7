"""Figures of the analyses (PNG, matplotlib's Agg backend, imported only here and lazily).

Each function takes a result object and an output path and returns the path. Lengths are
drawn in mm and angles in degrees, the units of the source's figures.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.analysis.condition import ConditionSurvey
from planner.analysis.design import DesignSweep, hip_ellipse
from planner.analysis.ellipsoids import EllipsoidSurvey
from planner.analysis.singularity import SingularityMap
from planner.analysis.workspace import Workspace
from planner.model import RobotModel

__all__ = ["available", "workspace_slices", "workspace_projections", "ellipsoid_figure",
           "condition_figure", "singularity_figure", "design_figure", "layout_figure"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def available() -> bool:
    """True when matplotlib can be imported (the ``plots`` or ``dev`` extra)."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _save(fig: Any, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def workspace_slices(ws: Workspace, path: Path, levels: int = 6) -> Path:
    """x-y slices of both sets at ``levels`` heights (fig. 5.19(a, b))."""
    plt = _pyplot()
    pts = ws.grid.points()
    counts = ws.constant.sum(axis=(1, 2))
    filled = np.nonzero(counts >= 0.05 * counts.max())[0] if counts.max() else np.zeros(0, int)
    pick = filled[np.linspace(0, len(filled) - 1, min(levels, len(filled))).round().astype(int)] if len(filled) else []
    cols = 3
    rows = max(1, math.ceil(len(pick) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.8 * rows), squeeze=False)
    for ax, iz in zip(axes.ravel(), pick):
        const = pts[iz][ws.constant[iz] & ~ws.agile[iz]]
        agile = pts[iz][ws.agile[iz]]
        ax.scatter(1e3 * const[:, 0], 1e3 * const[:, 1], s=1, c="#9ecae1", label="constant orientation")
        ax.scatter(1e3 * agile[:, 0], 1e3 * agile[:, 1], s=1, c="#08519c", label="agile")
        ax.set_title(f"z = {1e3 * ws.grid.z[iz]:.0f} mm")
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
    for ax in axes.ravel()[len(pick):]:
        ax.axis("off")
    if len(pick):
        axes.ravel()[0].legend(loc="lower left", fontsize=7, markerscale=6)
    fig.suptitle(f"Workspace of leg {ws.leg_id}: slices of d_H-F{ws.leg_id}")
    return _save(fig, path)


def workspace_projections(ws: Workspace, path: Path) -> Path:
    """Projections of both sets on the x-z and y-z planes (fig. 5.19(c, d))."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 3.6))
    const, agile = ws.points("constant"), ws.points("agile")
    for ax, k, name in ((axes[0], 0, "x"), (axes[1], 1, "y")):
        ax.scatter(1e3 * const[:, k], 1e3 * const[:, 2], s=1, c="#9ecae1", label="constant orientation")
        ax.scatter(1e3 * agile[:, k], 1e3 * agile[:, 2], s=1, c="#08519c", label="agile")
        ax.set_xlabel(f"{name} [mm]")
        ax.set_ylabel("z [mm]")
        ax.set_aspect("equal")
        ax.set_title(f"projection on the {name}-z plane")
    axes[0].legend(loc="lower left", fontsize=8, markerscale=6)
    return _save(fig, path)


def ellipsoid_figure(trans: EllipsoidSurvey, rot: EllipsoidSurvey, path: Path) -> Path:
    """Axis lengths over the foot displacement and the axis angles (figs. 5.21, 5.22)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    for row, (ell, unit) in enumerate(((trans, "m/s"), (rot, "rad/s"))):
        if len(ell.axes) == 0:
            continue
        dist = 1e3 * np.linalg.norm(ell.points, axis=1)
        ax = axes[row, 0]
        for k, name in enumerate(("major", "middle", "minor")):
            ax.scatter(dist, ell.axes[:, k], s=2, label=name)
        ax.set_xlabel("|d_H-Fi| [mm]")
        ax.set_ylabel(f"semi-axis [{unit}]")
        ax.set_title(f"{ell.kind} velocity ellipsoid")
        ax.legend(fontsize=8, markerscale=4)
        ax = axes[row, 1]
        which = "minor" if ell.kind == "translational" else "major"
        ax.hist(np.degrees(ell.angle), bins=40, color="#3182bd")
        ax.set_xlabel(f"angle between the {which} axis and d_H-Fi [deg]")
        ax.set_ylabel("samples")
    return _save(fig, path)


def condition_figure(cond: ConditionSurvey, path: Path) -> Path:
    """Condition numbers over the displacement with the fitted line, and on the x = 0 and
    y = 0 planes (figs. 5.24(b), 5.25)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    d = 1e3 * cond.displacement
    ax = axes[0]
    ax.scatter(d, cond.kappa, s=1, c="#3182bd")
    if math.isfinite(cond.slope):
        x = np.array([d.min(), d.max()])
        ax.plot(x, cond.intercept + cond.slope * x / 1e3, "r-",
                label=f"fit: slope {cond.slope / 1e3:.4f} per mm")
        ax.legend(fontsize=8)
    ax.set_xlabel("|d_H-Fi| [mm]")
    ax.set_ylabel("condition number")
    ax.set_title(f"GCI = {cond.gci:.2f}")
    for ax, k, name in ((axes[1], 0, "x"), (axes[2], 1, "y")):
        tol = 1e-6 + 1e-3 * np.abs(cond.points).max()
        on = np.abs(cond.points[:, k]) < tol
        other = 1 - k
        sc = ax.scatter(1e3 * cond.points[on, other], 1e3 * cond.points[on, 2], c=cond.kappa[on], s=8,
                        cmap="viridis")
        fig.colorbar(sc, ax=ax)
        ax.set_xlabel(f"{'xy'[other]} [mm]")
        ax.set_ylabel("z [mm]")
        ax.set_title(f"condition number on the {name} = 0 plane")
        ax.set_aspect("equal")
    return _save(fig, path)


def singularity_figure(mp: SingularityMap, path: Path) -> Path:
    """``I_s`` over a scenario: 2-D maps over its last two axes, at up to three values of
    the first axis (or the whole map for a 2-D scenario), crossings marked."""
    plt = _pyplot()
    sc = mp.scenario
    axes_def = sc.axes
    scale = [math.degrees(1.0) if a.angle else 1e3 for a in axes_def]
    units = ["deg" if a.angle else "mm" for a in axes_def]
    ind = np.where(sc.valid, mp.indicator, np.nan)
    if len(axes_def) == 2:
        panels = [(None, ind)]
    else:
        n0 = len(axes_def[0].values)
        filled = [i for i in range(n0) if np.isfinite(ind[i]).any()]
        picks = [filled[j] for j in sorted({0, len(filled) // 2, len(filled) - 1})] if filled else []
        panels = [(i, ind[i]) for i in picks]
        if len(axes_def) == 3 and sc.name == "swinging":  # z, rho, phi: project to a z-x slice
            panels = []
    fig, axs = plt.subplots(1, max(len(panels), 1), figsize=(5.0 * max(len(panels), 1), 4.3),
                            squeeze=False)
    if not panels:  # swinging: I_s over |d| like fig. 5.33, coloured scatter
        params = sc.parameters()[sc.valid.ravel()]
        d, _ = sc.pose(params)
        ax = axs[0, 0]
        sca = ax.scatter(1e3 * d[:, 0], 1e3 * d[:, 2], c=mp.indicator[sc.valid], s=2, cmap="viridis")
        fig.colorbar(sca, ax=ax, label="I_s [m]")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("z [mm]")
        ax.set_title(sc.title)
        return _save(fig, path)
    a1, a2 = axes_def[-2], axes_def[-1]
    extent = [scale[-1] * a2.values[0], scale[-1] * a2.values[-1],
              scale[-2] * a1.values[0], scale[-2] * a1.values[-1]]
    finite = ind[np.isfinite(ind)]
    lo, hi = (np.percentile(finite, [2, 98]) if len(finite) else (0.0, 1.0))
    for ax, (i, img) in zip(axs.ravel(), panels):
        im = ax.imshow(img, origin="lower", extent=extent, aspect="auto", cmap="RdYlGn", vmin=lo, vmax=hi)
        if np.nanmin(img) < 0 < np.nanmax(img):
            ax.contour(np.ma.masked_invalid(np.sign(img)), levels=[0.0], colors="k",
                       extent=extent, origin="lower", linewidths=1.0)
        fig.colorbar(im, ax=ax, label="I_s [m]")
        ax.set_xlabel(f"{a2.name} [{units[-1]}]")
        ax.set_ylabel(f"{a1.name} [{units[-2]}]")
        if i is not None:
            a0 = axes_def[0]
            ax.set_title(f"{a0.name} = {scale[0] * a0.values[i]:.0f} {units[0]}")
    fig.suptitle(sc.title)
    return _save(fig, path)


def design_figure(sweep: DesignSweep, path: Path) -> Path:
    """GCI and slope over ``a/b`` for each scale (figs. 5.27, 5.28)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    for s in sorted({p.scale for p in sweep.points}):
        pts = sweep.at_scale(s)
        r = [p.ratio for p in pts]
        axes[0].plot(r, [p.gci for p in pts], "o-", label=f"scale {s:.2f} (b = {1e3 * pts[0].b:.0f} mm)")
        axes[1].plot(r, [p.slope / 1e3 for p in pts], "o-")
    ref = [p for p in sweep.points if p.reference]
    for p in ref:
        axes[0].plot(p.ratio, p.gci, "k*", ms=14, label="model")
        axes[1].plot(p.ratio, p.slope / 1e3, "k*", ms=14)
    axes[0].set_xlabel("a / b")
    axes[0].set_ylabel("GCI")
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("a / b")
    axes[1].set_ylabel("slope of kappa over |d| [1/mm]")
    return _save(fig, path)


def layout_figure(layouts: Sequence[tuple[str, RobotModel]], path: Path) -> Path:
    """Hip joints in {H} and foot joints in {F1} of each model, one colour per model (PNG)."""
    plt = _pyplot()
    fig, (ax_h, ax_f) = plt.subplots(1, 2, figsize=(11, 5))
    for k, (name, model) in enumerate(layouts):
        colour = f"C{k}"
        for leg in model.legs:
            hj = leg.hip_joints_in_hip * 1e3
            ax_h.plot(hj[:, 0], hj[:, 1], "o", color=colour, label=name if leg.id == 1 else None)
            for j, letter in enumerate("ABCDEF"):
                ax_h.annotate(f"{leg.id}{letter}", hj[j, :2], fontsize=7, color=colour,
                              xytext=(3, 3), textcoords="offset points")
        fj = model.legs[0].foot_joints_in_foot * 1e3
        ax_f.plot(np.append(fj[:, 0], fj[0, 0]), np.append(fj[:, 1], fj[0, 1]), "o-", color=colour,
                  label=name)
        for j, dcj in enumerate(("BC", "DE", "FA")):
            ax_f.annotate(dcj, fj[j, :2], fontsize=8, color=colour, xytext=(3, 3),
                          textcoords="offset points")
    t = np.linspace(0, 2 * np.pi, 200)
    for k, (_, model) in enumerate(layouts):
        try:
            e = hip_ellipse(model)
        except ValueError:
            continue
        ax_h.plot(e.b * 1e3 * np.cos(t), e.a * 1e3 * np.sin(t), ":", color=f"C{k}", lw=0.8)
    ax_h.set(title="hip joints in {H} (x forward, y left)", xlabel="x [mm]", ylabel="y [mm]",
             aspect="equal")
    ax_f.set(title="foot joints of leg 1 in {F1}", xlabel="x [mm]", ylabel="y [mm]", aspect="equal")
    for ax in (ax_h, ax_f):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)
