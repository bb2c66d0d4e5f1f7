"""The source's heuristic searches, reimplemented as baselines for the optimizer.

- :func:`fold_line_search` (7.4.5): the double-support hip shift with a fold-line
  acceleration profile (7.25), peak at ``t_p``, zero at ``t_0``, valley at ``t_v``, chosen by a
  grid search that minimises the "FRI range" (largest distance of the global FRI from the
  centre of the two feet), with the peak acceleration limited to ``g / 2``.
- :func:`sinusoid_hip_shift` (7.24): the reference profile ``amp (t/T - sin(2 pi t/T)/(2 pi))``.

Both evaluate the exact global FRI with the batched inverse dynamics (it does not depend on
the load split).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from planner import stability as st
from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics

__all__ = ["HipShiftSetup", "fold_line_profile", "sinusoid_profile", "fri_range", "fold_line_search",
           "BaselineResult"]


@dataclass(frozen=True)
class HipShiftSetup:
    """The 7.4.4 scene: foot 2 ahead of foot 1 by ``amp`` along x, the hip moving from over
    foot 1 to over foot 2 at ``hip_height``."""

    amp: float = 0.5
    hip_height: float = 1.0

    def base_pose(self, kin: RobotKinematics) -> np.ndarray:
        pose = kin.nominal.copy()
        pose[2] = self.hip_height
        pose[14] += self.amp
        return pose


def fold_line_profile(t: np.ndarray, period: float, tp: float, t0: float, tv: float, amp: float):
    """Fold-line acceleration (7.25) scaled so that the hip travels ``amp`` and stops.

    Returns
    -------
    (x, v, a)
        Arrays like ``t`` [m, m/s, m/s^2].
    """
    ap = 1.0
    av = -t0 * ap / (period - t0)  # (7.25): equal areas, so the hip stops at T
    a = np.interp(t, [0.0, tp, t0, tv, period], [0.0, ap, 0.0, av, 0.0])
    v = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))])
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    scale = amp / x[-1]
    return x * scale, v * scale, a * scale


def sinusoid_profile(t: np.ndarray, period: float, amp: float):
    """The source's (7.24) hip profile and its derivatives."""
    w = 2 * np.pi / period
    return (amp * (t / period - np.sin(w * t) / (2 * np.pi)),
            amp / period * (1 - np.cos(w * t)),
            amp / period * w * np.sin(w * t))


def fri_range(kin: RobotKinematics, idm: InverseDynamics, setup: HipShiftSetup, t: np.ndarray,
              x: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[float, np.ndarray]:
    """Largest distance of the global FRI from the centre of the two feet's targets [m], and
    the FRI trajectory (len(t), 2), for hip profiles along x (one or many stacked rows)."""
    model = kin.model
    base = setup.base_pose(kin)
    n = len(x)
    pose = np.repeat(base[None], n, 0)
    pose[:, 0] += x
    twist = np.zeros((n, 18))
    accel = np.zeros((n, 18))
    twist[:, 0] = v
    accel[:, 0] = a
    ds = idm.double_support(pose, twist, accel)
    contacts = st.foot_contacts(model, kin.positions(base))
    tau = np.einsum("nij,nj->ni", np.linalg.pinv(ds.A), ds.b)
    w = ds.ground_wrenches(tau)
    zero = np.zeros((n, 3))
    origin = np.repeat(contacts.origin, n, 0)
    w_sum = sum(st.transport_wrench(w[:, i], origin[:, i], zero) for i in range(2))
    fri = st.fri_from_wrench(w_sum, zero, np.full(n, contacts.sole_height[0].mean()))
    centre = contacts.target[0].mean(axis=0)
    return float(np.nanmax(np.linalg.norm(fri - centre, axis=1))), fri


@dataclass(frozen=True)
class BaselineResult:
    """Outcome of a baseline search."""

    fri_range: float
    params: tuple[float, ...]
    wall_time_s: float
    evaluated: int
    fri: np.ndarray


def fold_line_search(kin: RobotKinematics, idm: InverseDynamics, period: float,
                     setup: HipShiftSetup = HipShiftSetup(), grid: int = 9, samples: int = 61,
                     a_max: float | None = None) -> BaselineResult:
    """Grid search of (t_p, t_0, t_v) of the fold-line profile (7.4.5), minimising the FRI range.

    Parameters
    ----------
    kin, idm
        Numeric model.
    period
        Motion time T [s].
    setup
        Scene (amplitude, hip height).
    grid
        Grid points per parameter.
    samples
        Time samples per profile.
    a_max
        Peak acceleration bound [m/s^2] (g/2 when None, passenger comfort).
    """
    a_max = kin.model.gravity / 2 if a_max is None else a_max
    t0_wall = time.perf_counter()
    t = np.linspace(0.0, period, samples)
    frac = np.linspace(0.05, 0.95, grid)
    best = (np.inf, (), None)
    count = 0
    profiles, params = [], []
    for tp in frac * period:
        for t0 in frac * period:
            for tv in frac * period:
                if not tp < t0 < tv:
                    continue
                x, v, a = fold_line_profile(t, period, tp, t0, tv, setup.amp)
                if np.abs(a).max() > a_max:
                    continue
                profiles.append((x, v, a))
                params.append((tp, t0, tv))
    if profiles:
        xs = np.concatenate([p[0] for p in profiles])
        vs = np.concatenate([p[1] for p in profiles])
        as_ = np.concatenate([p[2] for p in profiles])
        _, fri_all = fri_range(kin, idm, setup, np.tile(t, len(profiles)), xs, vs, as_)
        base = setup.base_pose(kin)
        centre = st.foot_contacts(kin.model, kin.positions(base)).target[0].mean(axis=0)
        dist = np.linalg.norm(fri_all - centre, axis=1).reshape(len(profiles), samples)
        ranges = np.nanmax(dist, axis=1)
        i = int(np.nanargmin(ranges))
        count = len(profiles)
        best = (float(ranges[i]), params[i], fri_all.reshape(len(profiles), samples, 2)[i])
    return BaselineResult(fri_range=best[0], params=best[1], wall_time_s=time.perf_counter() - t0_wall,
                          evaluated=count, fri=best[2])
