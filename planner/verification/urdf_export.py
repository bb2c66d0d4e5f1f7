"""Export the verification tree as URDF, with the loop closures in a JSON sidecar.

URDF describes trees only, so the file holds the open tree of
:class:`planner.verification.PinocchioRobot` (composite joints split into one URDF joint per
axis with massless intermediate links; the platforms on ``floating`` joints from a ``world``
link), and ``<name>.loops.json`` lists the 12 weld closures (pairs of links whose frames must
coincide). The URDF zero configuration is *not* assembled (limb lengths 0): a user must solve
the closures (or use :meth:`PinocchioRobot.state`) before using it.

Loading it back: ``pin.buildModelFromUrdf(path)`` gives the same tree (same v layout up to the
order of the joints), and the closures can be rebuilt as ``RigidConstraintModel(CONTACT_6D,
model, joint_of(link_a), SE3.Identity(), joint_of(link_b), SE3.Identity(), LOCAL)``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:  # pragma: no cover
    from planner.verification.loop_tree import LoopTree

__all__ = ["export_urdf", "urdf_coordinate_map"]


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{float(x):.12g}" for x in np.asarray(v).ravel())


def _origin(placement: pin.SE3) -> str:
    rpy = pin.rpy.matrixToRpy(placement.rotation)
    return f'<origin xyz="{_fmt(placement.translation)}" rpy="{_fmt(rpy)}"/>'


def _link(name: str, inertia: pin.Inertia | None) -> str:
    if inertia is None or inertia.mass <= 0.0:
        return f'  <link name="{name}"/>'
    i = inertia.inertia  # about the com, body axes
    return (
        f'  <link name="{name}">\n    <inertial>\n      <origin xyz="{_fmt(inertia.lever)}" rpy="0 0 0"/>\n'
        f'      <mass value="{inertia.mass:.12g}"/>\n'
        f'      <inertia ixx="{i[0, 0]:.12g}" ixy="{i[0, 1]:.12g}" ixz="{i[0, 2]:.12g}" '
        f'iyy="{i[1, 1]:.12g}" iyz="{i[1, 2]:.12g}" izz="{i[2, 2]:.12g}"/>\n    </inertial>\n  </link>'
    )


def export_urdf(tree: "LoopTree", path: str | Path) -> tuple[str, str]:
    """Write ``path`` (URDF) and ``path`` with suffix ``.loops.json`` (closures).

    Parameters
    ----------
    tree
        The internal tree of a :class:`PinocchioRobot` (use :meth:`PinocchioRobot.export_urdf`).
    path
        Output URDF path.

    Returns
    -------
    (str, str)
        Paths of the URDF and of the JSON sidecar.
    """
    path = Path(path)
    lines = ['<?xml version="1.0"?>', f'<robot name="{tree.model.name}">', '  <link name="world"/>']
    for rec in tree.urdf:
        subs = rec["subjoints"]
        parent = rec["parent"]
        for n, (jname, jtype, axis) in enumerate(subs):
            last = n == len(subs) - 1
            child = rec["child"] if last else f"{jname}_link"
            lines.append(_link(child, rec["inertia"] if last else None))
            origin = _origin(rec["placement"]) if n == 0 else '<origin xyz="0 0 0" rpy="0 0 0"/>'
            body = f'  <joint name="{jname}" type="{jtype}">\n    <parent link="{parent}"/>\n' \
                   f'    <child link="{child}"/>\n    {origin}\n'
            if jtype != "floating":
                body += f'    <axis xyz="{_fmt(axis)}"/>\n'
                lo, hi = (0.0, 10.0) if jtype == "prismatic" else (-np.pi, np.pi)
                body += f'    <limit lower="{lo:.12g}" upper="{hi:.12g}" effort="1e6" velocity="1e3"/>\n'
            lines.append(body + "  </joint>")
            parent = child
    lines.append("</robot>")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    m = tree.model
    loops = [
        {
            "type": "weld (CONTACT_6D)",
            "limb": li.name,
            "link_a": m.frames[m.getFrameId(f"{li.name}_shaft_a")].name,
            "link_b": m.frames[m.getFrameId(f"{li.name}_shaft_b")].name,
            "placement_a": "identity",
            "placement_b": "identity",
            "note": "the two halves of one shaft (half the shaft's mass data each)",
        }
        for li in tree.limbs
    ]
    side = path.with_suffix(".loops.json")
    side.write_text(json.dumps({
        "robot": m.name,
        "urdf": path.name,
        "closures": loops,
        "actuated_joints": [f"{li.name}_slide" for li in tree.limbs],
        "actuator_sign": "force positive along the prismatic axis (0 0 -1 in the sleeve frame) = pushes the shaft "
                         "away from the hip",
        "zero_configuration_assembled": False,
    }, indent=2) + "\n", encoding="utf-8")
    return str(path), str(side)


def urdf_coordinate_map(tree: "LoopTree") -> dict[str, tuple[int, int]]:
    """For each URDF joint name, (index in q, index in v) of its coordinate in the tree.

    Floating joints map to the first of their 7 (q) / 6 (v) coordinates; the layout of the
    block is the same ([p, quaternion xyzw] and the LOCAL twist).
    """
    m = tree.model
    out: dict[str, tuple[int, int]] = {}
    for rec in tree.urdf:
        jid = m.getJointId(rec["name"])
        for n, (jname, _jtype, _axis) in enumerate(rec["subjoints"]):
            out[jname] = (m.idx_qs[jid] + n, m.idx_vs[jid] + n)
    return out
