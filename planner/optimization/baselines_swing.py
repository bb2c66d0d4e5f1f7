"""The source's hip compensation during a swing (7.3.2), reimplemented as a baseline.

:func:`hip_compensation_search` (figs. 7.5-7.6, (7.10)-(7.12)): a hip trajectory searched time
step by time step on a shrinking polar grid, keeping the stance foot's FRI near its target
while the other foot swings (:func:`planner.optimization.baselines.table_6_7_case3`). It
evaluates the exact FRI with the batched inverse dynamics, every candidate of a search step in
one call.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from planner import stability as st
from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics
from planner.optimization.baselines import kinematic_limits_ok, table_6_7_case3

__all__ = ["SwingSetup", "SwingBaselineResult", "balanced_hip", "polar_grid", "hip_compensation_search"]


@dataclass(frozen=True)
class SwingSetup:
    """The 7.3.2 scene: both feet at their nominal footholds, foot ``swing_foot`` swings along
    x with the Table 6.7 case-3 motion (:func:`table_6_7_case3`) while the other foot stands.

    The swing foot is lifted by ``lift sin^2(pi t / T)`` (zero at lift-off and touch-down),
    the hip keeps its height and attitude and starts at rest where the stance foot's static
    FRI is at its target (:func:`balanced_hip`), i.e. after the weight shift.

    Attributes
    ----------
    amp, period, out_and_back
        Foot motion (:func:`table_6_7_case3`) [m, s].
    lift
        Sole lift at mid swing [m].
    swing_foot
        1 or 2.
    hip_height
        Hip height [m]; the model's nominal when None.
    """

    amp: float = 0.5
    period: float = 4.0
    out_and_back: bool = True
    lift: float = 0.05
    swing_foot: int = 1
    hip_height: float | None = None

    @property
    def stance_foot(self) -> int:
        return 3 - self.swing_foot

    def base_pose(self, kin: RobotKinematics) -> np.ndarray:
        """Nominal pose (21,) at ``hip_height`` (hip not yet balanced)."""
        pose = kin.nominal.copy()
        if self.hip_height is not None:
            pose[2] = self.hip_height
        return pose

    def foot_motion(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Swing-foot offsets from its foothold: position, velocity, acceleration (len(t), 3)."""
        t = np.asarray(t, float)
        x, v, a = table_6_7_case3(t, self.period, self.amp, self.out_and_back)
        w = 2 * np.pi / self.period
        z = self.lift * (1 - np.cos(w * t)) / 2  # lift sin^2(pi t / T)
        vz = self.lift * w * np.sin(w * t) / 2
        az = self.lift * w * w * np.cos(w * t) / 2
        zero = np.zeros_like(t)
        return (np.stack([x, zero, z], -1), np.stack([v, zero, vz], -1), np.stack([a, zero, az], -1))


@dataclass(frozen=True)
class _StanceFoot:
    """Contact data of the standing foot (it does not move)."""

    foot: int
    origin: np.ndarray  # (3,) {Fi} origin, world
    sole_height: float
    target: np.ndarray  # (2,) optimal FRI: sole centroid, world x-y


def _stance_foot(kin: RobotKinematics, pose: np.ndarray, foot: int) -> _StanceFoot:
    contacts = st.foot_contacts(kin.model, kin.positions(pose))
    i = foot - 1
    return _StanceFoot(foot, contacts.origin[0, i], float(contacts.sole_height[0, i]), contacts.target[0, i])


def _stance_fri(idm: InverseDynamics, foot: _StanceFoot, pose: np.ndarray, twist: np.ndarray,
                accel: np.ndarray) -> np.ndarray:
    """FRI (N, 2) of the standing foot (7.3)-(7.9) for a batch of single-support states."""
    ss = idm.single_support(pose, twist, accel, stance=foot.foot)
    n = len(pose)
    return st.fri_from_wrench(ss.ground_wrench, np.repeat(foot.origin[None], n, 0), np.full(n, foot.sole_height))


def balanced_hip(kin: RobotKinematics, idm: InverseDynamics, pose: np.ndarray, stance: int,
                 tol: float = 1e-9, max_iter: int = 20) -> np.ndarray:
    """Hip x-y [m] at which the standing foot's static FRI is at its target (rest, single support).

    Newton's method on the hip position with a finite-difference Jacobian (one batched
    inverse-dynamics call of three states per iteration).

    Parameters
    ----------
    pose
        (21,) state; its hip x-y is the initial guess.
    stance
        Standing foot, 1 or 2.
    """
    foot = _stance_foot(kin, pose, stance)
    hip = np.array(pose[0:2], float)
    h = 1e-4
    zero = np.zeros((3, 18))
    for _ in range(max_iter):
        batch = np.repeat(pose[None], 3, 0)
        batch[:, 0:2] = hip
        batch[1, 0] += h
        batch[2, 1] += h
        fri = _stance_fri(idm, foot, batch, zero, zero)
        err = fri[0] - foot.target
        if np.linalg.norm(err) < tol:
            break
        jac = np.column_stack([(fri[1] - fri[0]) / h, (fri[2] - fri[0]) / h])
        hip = hip - np.linalg.solve(jac, err)
    return hip


@dataclass(frozen=True)
class SwingBaselineResult:
    """Outcome of the 7.3.2 hip-compensation search.

    Attributes
    ----------
    fri_metric
        Largest distance of the stance foot's FRI from its target over the swing [m], on the
        dense grid (both sides of every acceleration switch).
    fri_metric_uncompensated
        The same with the hip held still at its start [m].
    t, hip, hip_velocity, hip_acceleration
        Search grid (n+1,) [s] and the hip's x-y there (n+1, 2) [m, m/s, m/s^2]; the
        acceleration of sample k is the constant one of the interval ending at it (Table 7.1).
    fri, target
        Stance FRI at the grid times (n+1, 2) and its target (2,) [m].
    dense_t, dense_fri
        Dense evaluation (M,), (M, 2).
    wall_time_s
        Search time (without the dense evaluation) [s].
    evaluated
        Candidate states evaluated.
    start_pose
        (21,) the balanced start state.
    limits_kept, first_limit_break_s
        Whether every dense sample keeps the actuator and joint limits
        (:func:`kinematic_limits_ok`; the search itself checks none, as in the source), and the
        first time one breaks [s] (None when all hold).
    """

    fri_metric: float
    fri_metric_uncompensated: float
    t: np.ndarray
    hip: np.ndarray
    hip_velocity: np.ndarray
    hip_acceleration: np.ndarray
    fri: np.ndarray
    target: np.ndarray
    dense_t: np.ndarray
    dense_fri: np.ndarray
    wall_time_s: float
    evaluated: int
    start_pose: np.ndarray
    limits_kept: bool = True
    first_limit_break_s: float | None = None


def polar_grid(n_rho: int, n_phi: int) -> np.ndarray:
    """Unit polar grid of (7.11) (fig. 7.5): the centre and ``n_rho`` rings of ``n_phi``
    directions, (1 + n_rho n_phi, 2)."""
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    rings = [r * np.column_stack([np.cos(phi), np.sin(phi)]) for r in np.arange(1, n_rho + 1) / n_rho]
    return np.vstack([np.zeros((1, 2))] + rings)


def _swing_states(base: np.ndarray, setup: SwingSetup, t: float | np.ndarray, hip: np.ndarray,
                  hip_v: np.ndarray, hip_a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States (N, 21), (N, 18), (N, 18): hip x-y motion rows, swing foot on its prescribed path."""
    n = len(hip)
    t = np.broadcast_to(np.asarray(t, float), (n,))
    fp, fv, fa = setup.foot_motion(t)
    pose = np.repeat(base[None], n, 0)
    twist = np.zeros((n, 18))
    accel = np.zeros((n, 18))
    b = 7 * setup.swing_foot
    pose[:, b : b + 3] += fp
    twist[:, 6 * setup.swing_foot : 6 * setup.swing_foot + 3] = fv
    accel[:, 6 * setup.swing_foot : 6 * setup.swing_foot + 3] = fa
    pose[:, 0:2] = hip
    twist[:, 0:2] = hip_v
    accel[:, 0:2] = hip_a
    return pose, twist, accel


def _candidates(centre: np.ndarray, rho: float, grid: np.ndarray, hip: np.ndarray, rho_max: float) -> np.ndarray:
    """Candidate hip positions (7.11) around ``centre``, kept within ``rho_max`` of ``hip``."""
    cand = centre + rho * grid
    off = cand - hip
    r = np.linalg.norm(off, axis=1)
    return hip + off * np.minimum(1.0, rho_max / np.maximum(r, 1e-15))[:, None]


def _search_step(idm: InverseDynamics, foot: _StanceFoot, base: np.ndarray, setup: SwingSetup,
                 t_next: float, hip: np.ndarray, vel: np.ndarray, dt: float, grid: np.ndarray,
                 rho_max: float, shrink: float, spread_tol: float, max_refine: int,
                 a_max: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, int]:
    """One time step of fig. 7.6: refine the polar search until the spread of the candidates'
    FRI distances is below ``spread_tol``; returns the new hip position, velocity and
    acceleration (7.12), the FRI distance and the number of candidates evaluated."""
    centre, rho, count = hip.copy(), rho_max, 0
    best = None
    for _ in range(max_refine):
        cand = _candidates(centre, rho, grid, hip, rho_max)
        acc = 2 * (cand - hip - vel * dt) / dt**2  # (7.12), constant over the interval (Table 7.1)
        if a_max is not None:
            keep = np.linalg.norm(acc, axis=1) <= a_max
            if not keep.any():
                keep = np.linalg.norm(acc, axis=1) == np.linalg.norm(acc, axis=1).min()
            cand, acc = cand[keep], acc[keep]
        v_next = vel + acc * dt
        fri = _stance_fri(idm, foot, *_swing_states(base, setup, t_next, cand, v_next, acc))
        dist = np.linalg.norm(fri - foot.target, axis=1)  # (7.10)
        count += len(cand)
        i = int(np.nanargmin(dist))
        if best is None or dist[i] <= best[3]:
            best = (cand[i], v_next[i], acc[i], float(dist[i]))
        centre = best[0]
        if np.nanmax(dist) - np.nanmin(dist) < spread_tol:
            break
        rho *= shrink
    assert best is not None
    return best[0], best[1], best[2], best[3], count


def _dense_states(base: np.ndarray, setup: SwingSetup, t: np.ndarray, hip: np.ndarray, vel: np.ndarray,
                  acc: np.ndarray, per_interval: int) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Times (M,) and states (:func:`_swing_states`) of the piecewise-constant-acceleration hip
    motion of Table 7.1, sampled ``per_interval + 1`` times in every interval (both ends, so
    both sides of each switch)."""
    tau = np.linspace(0.0, 1.0, per_interval + 1)[None, :] * np.diff(t)[:, None]  # (n, m)
    a = acc[1:, None, :]
    x = hip[:-1, None, :] + vel[:-1, None, :] * tau[..., None] + 0.5 * a * tau[..., None] ** 2
    v = vel[:-1, None, :] + a * tau[..., None]
    tt = (t[:-1, None] + tau).ravel()
    return tt, _swing_states(base, setup, tt, x.reshape(-1, 2), v.reshape(-1, 2),
                             np.broadcast_to(a, x.shape).reshape(-1, 2))


def hip_compensation_search(
    kin: RobotKinematics,
    idm: InverseDynamics,
    setup: SwingSetup = SwingSetup(),
    *,
    dt: float = 0.2,
    rho_max: float = 5e-4,
    n_rho: int = 3,
    n_phi: int = 8,
    shrink: float = 0.5,
    spread_tol: float = 5e-4,
    max_refine: int = 12,
    a_max: float | None = None,
    per_interval: int = 8,
) -> SwingBaselineResult:
    """The source's discrete search of a hip compensation trajectory during a swing (7.3.2).

    At every time step ``n dt`` the hip's next position is searched on a polar grid of
    radius ``rho_max`` around its present one (7.11), fig. 7.5; each candidate's velocity
    and (constant over the interval) acceleration follow from (7.12) (Table 7.1), and its
    stance-foot FRI from the inverse dynamics (one batched call for all candidates). The
    candidate nearest the optimal FRI (the sole centroid, objective (7.10)) becomes the
    centre of a finer grid (radius times ``shrink``) until the spread of the candidates'
    distances is below ``spread_tol`` (fig. 7.6); then the search advances one step.

    Notes
    -----
    (7.12) as printed reads ``a = 2 (t(n+1) - t(n) + v(n) dt) / dt^2``; Table 7.1 gives
    ``t(n+1) = t(n) + v(n) dt + a dt^2 / 2``, so we use ``a = 2 (t(n+1) - t(n) - v(n) dt) / dt^2``.
    Candidates stay within ``rho_max`` of the present position through the refinements
    (``rho <= rho_max`` in (7.11)). The source gives neither ``dt`` nor ``rho_max``; the
    defaults are the best radius at ``dt = 0.2 s`` of a small scan (docs/optimization.md,
    "Baselines"). The search
    is greedy (no look-ahead): with a large radius it tracks the target for a while and then
    diverges, the hip running away like an inverted pendulum; with a small one it cannot
    compensate much.

    Parameters
    ----------
    kin, idm
        Numeric model.
    setup
        Scene and foot motion.
    dt
        Time step [s].
    rho_max
        Search radius [m].
    n_rho, n_phi
        Rings and directions of the polar grid.
    shrink
        Radius factor per refinement.
    spread_tol
        Stop refining when ``max - min`` of the candidates' FRI distances is below this [m].
    max_refine
        Refinements per step at most.
    a_max
        Optional bound on the hip acceleration [m/s^2] (the source has none in 7.3.2).
    per_interval
        Dense samples per interval for the reported metric.

    Returns
    -------
    SwingBaselineResult
    """
    base = setup.base_pose(kin)
    base[0:2] = balanced_hip(kin, idm, base, setup.stance_foot)
    foot = _stance_foot(kin, base, setup.stance_foot)
    n = max(1, int(round(setup.period / dt)))
    t = np.linspace(0.0, setup.period, n + 1)
    step = setup.period / n
    grid = polar_grid(n_rho, n_phi)
    hip = np.zeros((n + 1, 2))
    vel = np.zeros((n + 1, 2))
    acc = np.zeros((n + 1, 2))
    dist = np.zeros(n + 1)
    hip[0] = base[0:2]
    evaluated = 0
    wall = time.perf_counter()
    for k in range(n):
        hip[k + 1], vel[k + 1], acc[k + 1], dist[k + 1], c = _search_step(
            idm, foot, base, setup, t[k + 1], hip[k], vel[k], step, grid, rho_max, shrink,
            spread_tol, max_refine, a_max)
        evaluated += c
    wall = time.perf_counter() - wall
    fri_knots = _stance_fri(idm, foot, *_swing_states(base, setup, t, hip, vel, acc))
    dense_t, dense_states = _dense_states(base, setup, t, hip, vel, acc, per_interval)
    dense_fri = _stance_fri(idm, foot, *dense_states)
    kept = kinematic_limits_ok(kin, *dense_states)
    still = np.repeat(hip[:1], len(dense_t), 0)
    zero = np.zeros_like(still)
    fri_still = _stance_fri(idm, foot, *_swing_states(base, setup, dense_t, still, zero, zero))
    return SwingBaselineResult(
        fri_metric=float(np.nanmax(np.linalg.norm(dense_fri - foot.target, axis=1))),
        fri_metric_uncompensated=float(np.nanmax(np.linalg.norm(fri_still - foot.target, axis=1))),
        t=t, hip=hip, hip_velocity=vel, hip_acceleration=acc, fri=fri_knots, target=foot.target,
        dense_t=dense_t, dense_fri=dense_fri, wall_time_s=wall, evaluated=evaluated, start_pose=base,
        limits_kept=bool(kept.all()), first_limit_break_s=float(dense_t[~kept][0]) if not kept.all() else None,
    )


# ------------------------------------------------------------------ the same metrics on a plan
