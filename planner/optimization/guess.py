"""The default start of the step NLP: the platforms interpolated between the phases' poses."""

from __future__ import annotations

import numpy as np

from planner.optimization.layout import NT, NW
from planner.optimization.stances import pose_coords, smoothstep

__all__ = ["initial_guess"]


def initial_guess(model, problem) -> np.ndarray:
    """A smooth, kinematically sensible start: platforms interpolated with a quintic
    smoothstep between the phase boundary poses, the hip leaning towards the stance foot
    during single support; forces zero (the solver finds them from the dynamics)."""
    plan = problem.plan
    times = problem.times
    n = len(times)
    coords = np.zeros((n, 18))
    fh = problem.index["footholds"]
    phase_of = problem.index["phase_of"]
    # hip keyframes: the start, every phase end that fixes the hip, the goal
    keys_t, keys_c = [0.0], [pose_coords(plan.start.hip)]
    t_end = 0.0
    for ph in plan.phases:
        t_end += ph.duration
        if ph.hip_end is not None:
            keys_t.append(t_end)
            keys_c.append(pose_coords(ph.hip_end))
    if keys_t[-1] < times[-1] - 1e-9:
        keys_t.append(times[-1])
        keys_c.append(pose_coords(plan.goal.hip))
    for k in range(n):
        i = min(int(np.searchsorted(keys_t, times[k], side="right")) - 1, len(keys_t) - 2)
        s = smoothstep(np.clip((times[k] - keys_t[i]) / (keys_t[i + 1] - keys_t[i]), 0.0, 1.0))
        coords[k, 0:6] = keys_c[i] + s * (keys_c[i + 1] - keys_c[i])
        coords[k, 2] = problem.index["hip_height"][k] if 0 < k < n - 1 else coords[k, 2]
        for f in (1, 2):
            if f in fh[k]:
                coords[k, 6 * f : 6 * f + 6] = fh[k][f]
    # swing feet: interpolate between lift-off and touch-down with a lift
    for p_idx, ph in enumerate(plan.phases):
        ks = [k for k in range(n - 1) if phase_of[k] == p_idx]
        k0, k1 = ks[0], ks[-1] + 1
        if ph.swing_foot is not None:
            f = ph.swing_foot
            a, b = fh[k0][f], fh[k1][f]
            for k in range(k0, k1 + 1):
                s = (times[k] - times[k0]) / (times[k1] - times[k0])
                coords[k, 6 * f : 6 * f + 6] = a + smoothstep(s) * (b - a)
                coords[k, 6 * f + 2] += 4 * (model.limits.swing_clearance + 0.03) * s * (1 - s)
            stance = 3 - f
            for k in range(k0, k1 + 1):
                s = (times[k] - times[k0]) / (times[k1] - times[k0])
                lean = fh[k][stance][:2] - coords[k, 0:2]
                coords[k, 0:2] += 0.6 * np.sin(np.pi * s) * lean
    dcoords = np.gradient(coords, times, axis=0)
    ddcoords = np.gradient(dcoords, times, axis=0)
    x = np.concatenate([coords, dcoords, ddcoords], axis=1)
    jerk = np.diff(ddcoords, axis=0) / problem.steps[:, None]
    # the weight shared by the standing feet
    wrench = np.zeros((n, NW))
    weight = model.total_mass * model.gravity
    for k in range(n):
        for f in problem.index["loaded"][k]:
            wrench[k, 6 * (f - 1) + 2] = weight / len(problem.index["loaded"][k])
    # the separating plane: through the midpoint of the two legs' joint centroids, normal
    # along the line between them
    from planner.casadi_tools import BatchFunction

    kin_out = BatchFunction(problem.structure.knots.kinematic)(x[:, :18], x[:, 18:36], x[:, 36:54])
    joints = np.asarray(kin_out["joint_points"]).reshape(n, 18, 3)
    c1, c2 = joints[:, :9].mean(axis=1), joints[:, 9:].mean(axis=1)
    normal = (c2 - c1) / np.linalg.norm(c2 - c1, axis=1, keepdims=True)
    theta = np.arctan2(normal[:, 1], normal[:, 0])
    phi = np.arcsin(np.clip(normal[:, 2], -1.0, 1.0))
    offset = np.einsum("ij,ij->i", normal, 0.5 * (c1 + c2))
    w = problem.pack(x, np.zeros((n, NT)), jerk, wrench, separation=np.column_stack([theta, phi, offset]))
    return np.clip(w, problem.lbx, problem.ubx)
