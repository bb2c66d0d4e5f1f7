"""A workspace slice and its plot: where one foot can go with the hip held still.

    python examples/analysis.py [--height M] [--step-mm MM] [--out DIR]

Searches the workspace of leg 1 (:func:`planner.analysis.workspace.search_workspace`) on one
horizontal slice: the foot positions ``d_H-F1``, from the leg's frame {H1} (the centroid of its
six hip joints, axes of the hip) to the foot's, at one height (default: the nominal
stance's), with the foot level (the constant-orientation set) and with the foot
also able to tilt by 30 deg in every direction (the agile set). Prints the extreme reaches,
writes the points as CSV and, with matplotlib (the ``plots`` extra), the slice as a PNG.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

from planner.analysis.workspace import SearchRanges, search_workspace
from planner.kinematics.robot import nominal_pose
from planner.model import load


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=float, default=None,
                        help="z of the foot frame in {H1} [m] (default: the nominal stance's)")
    parser.add_argument("--step-mm", type=float, default=20.0, help="grid spacing [mm] (default 20)")
    parser.add_argument("--out", default="out/examples/analysis", help="output folder")
    args = parser.parse_args(argv)

    model = load()
    pose = nominal_pose(model)  # hip p, q, foot 1 p, q, foot 2 p, q in the world
    leg = model.leg(1)
    home = pose[7:10] - pose[0:3] - leg.origin_in_hip  # the nominal foot in {H1} (the hip level)
    z = args.height if args.height is not None else float(home[2])
    step = args.step_mm / 1e3
    ranges = SearchRanges.table_5_2(model, z_min=z, z_max=z, step=step,
                                    phi_step=math.radians(6.0), tilt_step=math.radians(15.0),
                                    rim_step=math.radians(10.0))
    ws = search_workspace(model, ranges, leg_id=1, progress=False)
    print(f"leg 1, foot at z = {z:.3f} m in {{H1}}: {ws.evaluations} leg evaluations in {ws.seconds:.2f} s")
    for which in ("constant", "agile"):
        ext = ws.extremes(which)
        print(f"  {which:9s} {len(ws.points(which)):5d} grid points, x {1e3 * ext['x'][0]:6.0f} .. "
              f"{1e3 * ext['x'][1]:4.0f} mm, y {1e3 * ext['y'][0]:6.0f} .. {1e3 * ext['y'][1]:4.0f} mm")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    agile = {tuple(p) for p in ws.points("agile").round(9).tolist()}
    with open(out / "workspace_slice.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["x_m", "y_m", "z_m", "agile"])
        for p in ws.points("constant").round(9).tolist():
            w.writerow([*p, int(tuple(p) in agile)])
    files = [out / "workspace_slice.csv"]
    try:
        import matplotlib
    except ImportError:
        print("no plot: matplotlib is not installed (pip install 'centaurob-planner[plots]')")
    else:
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 6))
        const, ag = ws.points("constant"), ws.points("agile")
        ax.scatter(1e3 * const[:, 0], 1e3 * const[:, 1], s=4, c="#9ecae1", label="level foot (constant orientation)")
        ax.scatter(1e3 * ag[:, 0], 1e3 * ag[:, 1], s=4, c="#08519c", label="tilting 30 deg (agile)")
        ax.plot(1e3 * home[0], 1e3 * home[1], "r+", ms=12, label="nominal stance")
        ax.set(aspect="equal", xlabel="x [mm]", ylabel="y [mm]",
               title=f"Workspace of leg 1: foot positions in {{H1}} at z = {1e3 * z:.0f} mm")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
        fig.tight_layout()
        fig.savefig(out / "workspace_slice.png", dpi=90)
        plt.close(fig)
        files.append(out / "workspace_slice.png")
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0 if len(ws.points("constant")) else 1


if __name__ == "__main__":
    sys.exit(main())
