"""Plots of a plan record (PNG, matplotlib's Agg backend; imported only by the command line).

- ``fri.png``: the FRI (stance foot in single support, global in double support) and the
  GCoM over the support polygons, with every footprint of the walk;
- ``lengths.png``: the 12 actuator lengths and their range;
- ``velocities.png``: the actuator rates and their bound;
- ``forces.png``: actuator forces without and with friction, and their bound;
- ``paths.png``: the platform paths seen from above and their heights over time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.model import RobotModel
from planner.profiles.extras import MissingExtra
from planner.profiles.readback import array
from planner.profiles.writers import replacing_file
from planner.terrain import Terrain

__all__ = ["write_plots", "PLOT_FILES"]

PLOT_FILES = ("fri.png", "lengths.png", "velocities.png", "forces.png", "paths.png")


def _plt():
    """matplotlib's pyplot on the Agg backend; :class:`MissingExtra` without matplotlib."""
    try:
        import matplotlib
    except ImportError:
        raise MissingExtra("plots", "matplotlib", "plots") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _shade_phases(ax, plan: dict) -> None:
    for ph in plan["phases"]:
        if len(ph["support"]) == 1:
            ax.axvspan(ph["t0"], ph["t1"], color="0.92", lw=0)


def _actuator_plot(plt, plan: dict, key: str, ylabel: str, bounds, path: Path, scale: float = 1.0,
                   second: str | None = None) -> None:
    t = array(plan, "t", (None,))
    names = plan["actuators"]["names"]
    keys = [key] + ([second] if second else [])
    fig, axes = plt.subplots(len(keys), 2, figsize=(12, 3.6 * len(keys)), sharex=True, squeeze=False)
    for r, k in enumerate(keys):
        data = array(plan, f"actuators.{k}", (len(t), len(names))) * scale
        for leg in (0, 1):
            ax = axes[r, leg]
            _shade_phases(ax, plan)
            for j in range(6):
                ax.plot(t, data[:, 6 * leg + j], lw=1.0, label=names[6 * leg + j])
            for b in bounds:
                ax.axhline(b * scale, color="k", ls="--", lw=0.8)
            ax.set_title(f"leg {leg + 1}: {k.replace('_', ' ')}")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            if r == len(keys) - 1:
                ax.set_xlabel("t [s]")
            ax.legend(fontsize=7, ncol=3, loc="upper right")  # ("best" scans every point: seconds)
    fig.suptitle("grey: single support; dashed: limits", fontsize=9)
    fig.tight_layout()
    with replacing_file(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=90)
    plt.close(fig)


def _fri_plot(plt, plan: dict, path: Path) -> None:
    t = array(plan, "t", (None,))
    fri = array(plan, "stability.fri", (len(t), 2))
    gcom = array(plan, "stability.gcom", (len(t), 2))
    fig, ax = plt.subplots(figsize=(10, 6))
    seen: set = set()
    for poly in plan["stability"]["support_polygon"]:
        if poly is None:
            continue
        p = np.asarray(poly, float)
        key = tuple(np.round(p, 4).ravel())
        if key in seen:
            continue
        seen.add(key)
        closed = np.vstack([p, p[:1]])
        single = len(p) <= 4
        ax.plot(closed[:, 0], closed[:, 1], color="tab:blue" if single else "0.6", lw=1.2 if single else 0.6,
                ls="-" if single else ":")
    support = [len(ph["support"]) for ph in plan["phases"]]
    starts = np.array([ph["t0"] for ph in plan["phases"]])
    idx = np.clip(np.searchsorted(starts, t + 1e-9, side="right") - 1, 0, len(starts) - 1)
    single = np.array(support)[idx] == 1
    ax.plot(gcom[:, 0], gcom[:, 1], color="tab:green", lw=1.0, label="GCoM")
    ax.plot(np.where(single, fri[:, 0], np.nan), np.where(single, fri[:, 1], np.nan), color="tab:red", lw=1.2,
            label="FRI (stance foot)")
    ax.plot(np.where(~single, fri[:, 0], np.nan), np.where(~single, fri[:, 1], np.nan), color="tab:orange", lw=1.2,
            label="FRI (global, double support)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("FRI and GCoM over the support polygons (blue: soles; dotted: double-support hulls)")
    fig.tight_layout()
    with replacing_file(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=90)
    plt.close(fig)


def _terrain_top_view(ax, terrain: Terrain) -> None:
    """The patches, shaded by height, each labelled with its height (and tilt)."""
    heights = [p.z for p in terrain.patches] or [0.0]
    lo, hi = min(heights + [0.0]), max(heights + [0.0])
    for i, patch in enumerate(terrain.patches):
        shade = 0.85 - 0.5 * ((patch.z - lo) / (hi - lo) if hi > lo else 0.0)
        ax.fill(patch.polygon[:, 0], patch.polygon[:, 1], color=str(shade), alpha=0.6, lw=0.8, ec="0.3")
        tilt = np.degrees(np.arccos(min(1.0, patch.normal[2])))
        label = f"{patch.z:+.2f} m" + (f", {tilt:.0f} deg" if tilt > 0.05 else "")
        cx, cy = patch.polygon.mean(axis=0)
        ax.annotate(label, (cx, cy), fontsize=7, ha="center", color="0.2")


def _paths_plot(plt, plan: dict, path: Path) -> None:
    t = array(plan, "t", (None,))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5))
    terrain = Terrain.from_dict(plan["terrain"]) if plan.get("terrain") else None
    if terrain is not None:
        _terrain_top_view(ax1, terrain)
    for name, color in (("hip", "k"), ("foot1", "tab:red"), ("foot2", "tab:blue")):
        p = array(plan, f"platforms.{name}.p", (len(t), 3))
        ax1.plot(p[:, 0], p[:, 1], color=color, label=name)
        ax2.plot(t, p[:, 2], color=color, label=name)
        if terrain is not None and name != "hip":  # the ground's profile under the foot
            ax2.plot(t, terrain.height_at(p[:, :2]), color=color, ls=":", lw=1.0, label=f"ground under {name}")
    ax1.set_aspect("equal")
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("y [m]")
    ax1.set_title("platform paths (top view)")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("z [m]")
    ax2.set_title("platform heights" + (" and the ground under the feet" if terrain is not None else ""))
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    with replacing_file(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=90)
    plt.close(fig)


def write_plots(plan: dict, model: RobotModel, out: Path) -> list[Path]:
    """Write the plots of :data:`PLOT_FILES` into ``out``; returns their paths.

    Raises
    ------
    MissingExtra
        matplotlib is not installed (the ``plots`` extra).
    """
    plt = _plt()
    act = model.actuator
    paths = [out / name for name in PLOT_FILES]
    _fri_plot(plt, plan, paths[0])
    _actuator_plot(plt, plan, "length", "length [m]", (act.length_min, act.length_max), paths[1])
    _actuator_plot(plt, plan, "velocity", "rate [mm/s]", (-act.velocity_max, act.velocity_max), paths[2], 1e3)
    _actuator_plot(plt, plan, "force", "force [N]", (-act.force_max, act.force_max), paths[3],
                   second="force_friction")
    _paths_plot(plt, plan, paths[4])
    return paths
