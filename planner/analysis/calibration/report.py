"""Writing a calibration's results: the calibrated model file, the report and the layout figure.

The model file is the input file with only the fitted keys rewritten (leg 1's ``hip_joints``,
``foot_joints`` and ``cardan_yaw_deg``, leg 2's where it gives them explicitly, and
``robot.nominal_hip_height``), comments and all; it is loaded back and compared with the
layout before it is returned, so a file that would not describe the fitted robot is never
written.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from planner.analysis.calibration.fit import Candidate, FitResult
from planner.analysis.calibration.geometry import PARAMETER_NAMES, GeometryParameters, apply
from planner.analysis.calibration.targets import Measurement, Target
from planner.model import RobotModel, loads

__all__ = ["model_toml", "report_text", "measurement_rows", "parameter_table"]

_UNITS = {"foot_radius": "m", "foot_depth": "m"}


def _fmt_rows(rows: np.ndarray, indent: str) -> str:
    body = (",\n" + indent).join("[" + ", ".join(f"{v: .6f}" for v in row) + "]" for row in rows)
    return "[" + body + "]"


def _replace_array(block: str, key: str, value: str) -> str:
    """Replace ``key = [...]`` (balanced brackets, possibly over several lines) in a block."""
    m = re.search(rf"^{key}\s*=\s*\[", block, flags=re.M)
    if m is None:
        raise ValueError(f"key {key!r} not found")
    depth, i = 0, m.end() - 1
    while True:
        ch = block[i]
        depth += ch == "["
        depth -= ch == "]"
        i += 1
        if depth == 0:
            break
    return block[: m.start()] + f"{key} = {value}" + block[i:]


def model_toml(model: RobotModel, params: GeometryParameters, header: str = "") -> str:
    """The model file of ``model`` with the layout ``params`` (see the module docstring).

    Raises
    ------
    ValueError
        When the model has no source file, or the rewritten file does not load back to the
        layout.
    """
    if model.source is None:
        raise ValueError("the model has no source file to rewrite")
    text = Path(model.source).read_text(encoding="utf-8")
    fitted = apply(model, params)
    parts = re.split(r"(?m)^(?=\[\[legs\]\])", text)
    out = [parts[0]]
    for part in parts[1:]:
        m = re.search(r"(?m)^id\s*=\s*(\d+)", part)
        leg = fitted.legs[int(m.group(1)) - 1] if m else None
        if leg is not None:
            head, sep, tail = part.partition("\n[legs.")  # keys of the leg table itself
            for key, value in (
                ("hip_joints", _fmt_rows(leg.hip_joints_in_hip, " " * 14)),
                ("foot_joints", _fmt_rows(leg.foot_joints_in_foot, " " * 15)),
                ("cardan_yaw_deg", "[" + ", ".join(f"{v:.4f}" for v in np.degrees(leg.cardan_yaw)) + "]"),
            ):
                if re.search(rf"(?m)^{key}\s*=", head):
                    head = _replace_array(head, key, value)
            part = head + sep + tail
        out.append(part)
    new = "".join(out)
    new, n = re.subn(r"(?m)^nominal_hip_height\s*=\s*[-+0-9.eE]+",
                     f"nominal_hip_height = {fitted.nominal_hip_height:.4f}", new, count=1)
    if n != 1:
        raise ValueError("robot.nominal_hip_height not found")
    if header:
        new = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines()) + new
    back = loads(new, source=model.source)
    for a, b in zip(back.legs, fitted.legs):
        err = max(np.abs(a.hip_joints_in_hip - b.hip_joints_in_hip).max(),
                  np.abs(a.foot_joints_in_foot - b.foot_joints_in_foot).max())
        yaw = np.abs((np.degrees(a.cardan_yaw - b.cardan_yaw) + 90.0) % 180.0 - 90.0).max()
        if err > 1e-6 or yaw > 1e-3:
            raise ValueError(f"the rewritten model file describes another layout (leg {a.id}: "
                             f"{err:.2e} m, {yaw:.2e} deg)")
    if abs(back.nominal_hip_height - fitted.nominal_hip_height) > 1e-4:
        raise ValueError("the rewritten nominal_hip_height does not load back")
    return new


def _si(label: str, v: float) -> str:
    if not math.isfinite(v):
        return "n/a"
    if label.startswith(("reach", "is_", "shift", "rate")):
        return f"{v * 1e3:.4g}" if abs(v) < 1e5 else f"{v * 1e3:.3e}"
    return f"{v:.4g}"


def measurement_rows(targets: Sequence[Target], before: Measurement, after: Measurement,
                     fine: Measurement | None = None) -> list[dict[str, str]]:
    """One row per fitted number: target, before, after (coarse fit grid), after on the fine
    grid, residual and relative error (lengths and I_s in mm, rates in mm/s)."""
    section = {lab: t.section for t in targets for lab in t.labels}
    rows = []
    final = fine or after
    err = final.relative_error()
    for i, lab in enumerate(after.labels):
        rows.append({
            "figure": lab, "section": section[lab], "target": _si(lab, after.wanted[i]),
            "before": _si(lab, before.computed[i]), "after": _si(lab, after.computed[i]),
            "after_fine": _si(lab, fine.computed[i]) if fine is not None else "",
            "residual": f"{final.residuals[i]:+.3f}",
            "error": f"{100 * err[i]:.1f} %" if math.isfinite(err[i]) else "missing",
        })
    return rows


def parameter_table(items: Sequence[tuple[str, GeometryParameters]]) -> str:
    """Markdown table of layouts side by side."""
    head = "| parameter | " + " | ".join(n for n, _ in items) + " |\n"
    head += "|---|" + "---:|" * len(items) + "\n"
    lines = [f"| long axis | " + " | ".join(p.long_axis for _, p in items) + " |"]
    for name in PARAMETER_NAMES:
        unit = _UNITS.get(name, "deg")
        fmt = "{:.4f}" if unit == "m" else "{:.2f}"
        lines.append(f"| {name} [{unit}] | " + " | ".join(fmt.format(getattr(p, name)) for _, p in items) + " |")
    return head + "\n".join(lines) + "\n"


def report_text(targets: Sequence[Target], start: GeometryParameters, before: Measurement,
                best: Sequence[Candidate], fine: Sequence[Measurement | None], result: FitResult,
                conflicts: Sequence[str] = ()) -> str:
    """The calibration report (markdown): parameters of the start and the best layouts, then
    every target's figure before and after for each."""
    lines = ["# Calibration report", "",
             f"Search: {sum(result.evaluations.values())} layouts "
             f"({', '.join(f'long axis {a}: {n}' for a, n in result.evaluations.items())}) "
             f"in {result.seconds:.0f} s; cost = weighted sum of squared log-ratio residuals.", "",
             "## Layouts", "",
             parameter_table([("start", start)] + [(f"fit {i + 1}", c.params) for i, c in enumerate(best)]),
             "| cost | " + f"{before.cost:.3f} | " + " | ".join(
                 f"{c.cost:.3f} (fine {f.cost:.3f})" if f is not None else f"{c.cost:.3f}"
                 for c, f in zip(best, fine)) + " |", ""]
    for i, (c, f) in enumerate(zip(best, fine)):
        lines += [f"## Fit {i + 1}: figures (mm, mm/s; coarse = fit grid, fine = verification grid)", "",
                  "| figure | section | target | before | after (coarse) | after (fine) | residual | error |",
                  "|---|---|---:|---:|---:|---:|---:|---:|"]
        assert c.measurement is not None
        for r in measurement_rows(targets, before, c.measurement, f):
            lines.append("| " + " | ".join(r.values()) + " |")
        lines.append("")
    if conflicts:
        lines += ["## Targets not met", ""] + [f"- {c}" for c in conflicts] + [""]
    return "\n".join(lines)
