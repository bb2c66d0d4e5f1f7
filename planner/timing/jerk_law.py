"""A jerk-limited time law on TOPP-RA's path grid: third-order time scaling warm-started from
TOPP-RA's law.

TOPP-RA's law (:class:`planner.timing.timelaw.PiecewiseLaw`) has a constant ``s''`` on each
grid interval, so the platforms' accelerations jump at every grid point: unbounded jerk, the
"drastic accelerations changing" the source excludes for the passenger (7.4.5). Here the
path parameter is a chain of cubics in time with a constant jerk ``j_i = s'''`` on each grid
interval ``[s_i, s_i+1]`` of TOPP-RA's grid (:class:`CubicLaw`): ``s, s', s''`` continuous, so
every platform's and actuator's acceleration is continuous, and their jerk is bounded by the
chain rule along the path (``l`` an actuator length, ``p`` the hip's position)::

    l''' = l_s s''' + 3 l_ss s' s'' + l_sss s'^3

A small NLP (CasADi, Ipopt) chooses the interval durations ``dt_i``, jerks ``j_i`` and node
speeds and accelerations ``(v_i, u_i)`` for the least duration ``sum dt_i`` subject to

- the exact constant-jerk integration over each interval (the interval ends at ``s_i+1``);
- every row TOPP-RA imposes, ``a_i u_i + b_i v_i^2 + c_i <= 0`` at each node
  (:mod:`planner.timing.constraints`: actuator rates, accelerations and forces with friction,
  the hip's acceleration and yaw rate, the FRI rows and the feet's loads);
- ``|l'''| <= jerk_safety * jerk_max`` for the 12 actuators and ``|p'''| <=
  jerk_safety * hip_jerk_max`` for the hip, at both ends of every interval with that
  interval's jerk;
- rest with zero ``s''`` at both ends (the law meets the standing robot without an
  acceleration step).

TOPP-RA stays the tool for the fastest timing: its law is the warm start, and its rows (its
safety factors and FRI margin) are the constraints. The path derivatives ``l_s, l_ss`` (and
the hip's) are the model's (:func:`planner.timing.constraints.path_terms`); ``l_sss`` is
their difference along the grid, since the path's own jerk is piecewise constant. Between
nodes nothing is imposed: the dense check (:func:`planner.checks.verify`, on at
least a 1 kHz grid) decides, and :func:`planner.timing.toppra.retime` tightens and repeats.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.errors import ErrorCode, PlannerError
from planner.model import RobotModel
from planner.timing.constraints import PathRows, PathTerms
from planner.timing.timelaw import PiecewiseLaw, time_of

__all__ = ["CubicLaw", "JerkLawFailed", "JerkLawResult", "jerk_limited_law", "path_jerk_terms"]

#: bound on the path parameter's own jerk |s'''| [1/s^2] (conditioning: near the rest ends
#: the path barely moves and the platform bounds leave s''' free)
MAX_PATH_JERK = 2.0e3
#: bounds on an interval's duration [s]
_DT_MIN, _DT_MAX = 1e-4, 2.0


class JerkLawFailed(PlannerError):
    """The time-scaling NLP found no jerk-limited law within TOPP-RA's rows."""

    code = ErrorCode.INFEASIBLE


class CubicLaw:
    """``s(t)`` cubic in ``t`` between knots, with constant jerk on each interval.

    Parameters
    ----------
    t
        (N+1,) knot times [s].
    s, sd, sdd
        (N+1,) path positions, speeds and accelerations at the knots.
    jerk
        (N,) ``s'''`` on each interval.
    """

    def __init__(self, t: np.ndarray, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray,
                 jerk: np.ndarray) -> None:
        self.t, self.s, self.sd, self.sdd, self.jerk = (np.asarray(a, float) for a in (t, s, sd, sdd, jerk))
        self.duration = float(self.t[-1])

    def _locate(self, t: np.ndarray):
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        return k, t - self.t[k]

    def derivatives(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(s, s', s'', s''')`` at times ``t`` (at rest outside ``[0, duration]``)."""
        t = np.asarray(t, float)
        k, h = self._locate(np.clip(t, 0.0, self.duration))
        # (from the interval's start: the knots after it are the NLP's, equal to 1e-8)
        v, a, j = self.sd[k], self.sdd[k], self.jerk[k]
        s = self.s[k] + h * (v + h * (a / 2 + h * j / 6))
        sd = v + h * (a + h * j / 2)
        sdd = a + h * j
        out = (t < 0.0) | (t > self.duration)
        return s, np.where(out, 0.0, sd), np.where(out, 0.0, sdd), np.where(out, 0.0, j)

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, s', s'')`` at times ``t``."""
        return self.derivatives(t)[:3]

    def time_of(self, s_query: np.ndarray) -> np.ndarray:
        """Times at which the law reaches ``s_query`` (``s`` is monotone: bisection)."""
        return time_of(self, s_query)


@dataclass
class JerkLawResult:
    """Result of :func:`jerk_limited_law`.

    Attributes
    ----------
    law
        The jerk-limited law.
    iterations
        Ipopt iterations.
    solve_time_s
        Wall time of building and solving the NLP [s].
    status
        Ipopt's return status.
    build_time_s
        Of which building the NLP [s].
    """

    law: CubicLaw
    iterations: int
    solve_time_s: float
    status: str
    build_time_s: float = 0.0


def path_jerk_terms(terms: PathTerms) -> dict[str, np.ndarray]:
    """The path derivatives the jerk rows need, at the grid of ``terms``.

    Returns
    -------
    dict
        ``l_s, l_ss`` (N+1, 12) of the actuator lengths and ``p_s, p_ss`` (N+1, 3) of the
        hip's position at the nodes (per unit ``s``, ``s^2``), and ``l_sss`` (N, 12),
        ``p_sss`` (N, 3) on each interval: the difference of the second derivatives over the
        interval, i.e. their mean third derivative there (a central difference at a node
        would average the path's jerk across the optimizer's knots, where it jumps).
    """
    ds = np.diff(terms.s)[:, None]
    l_ss = terms.length_accel_x
    p_ss = terms.hip_accel[:, :, 1]
    return {"l_s": terms.length_rate, "l_ss": l_ss, "l_sss": np.diff(l_ss, axis=0) / ds,
            "p_s": terms.hip_accel[:, :, 0], "p_ss": p_ss, "p_sss": np.diff(p_ss, axis=0) / ds}


def _active_rows(rows: PathRows, u_max: float, x_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(node, row)`` index pairs of the rows that can bind within ``|u| <= u_max`` and
    ``0 <= x <= x_max`` (N+1,) (the others hold for every law in that box; a law outside it
    is caught by the dense check)."""
    reach = np.abs(rows.a) * u_max + np.maximum(rows.b, 0.0) * np.asarray(x_max, float)[:, None]
    return np.nonzero((reach + rows.c > 0.0) & (np.abs(rows.a) + np.abs(rows.b) > 1e-12))


def jerk_limited_law(
    model: RobotModel,
    rows: PathRows,
    terms: PathTerms,
    warm: PiecewiseLaw,
    *,
    jerk_safety: float = 0.9,
    max_iter: int = 1000,
    warm_slowdown: float = 1.5,
    moving_ends: bool = False,
    x_max: np.ndarray | None = None,
) -> JerkLawResult:
    """The shortest jerk-limited law on TOPP-RA's grid (see the module docstring).

    Parameters
    ----------
    model
        The robot model: ``actuator.jerk_max`` [m/s^3] and ``limits.hip_jerk_max`` [m/s^3]
        (each bound only if given).
    rows
        TOPP-RA's rows at the grid (:class:`planner.timing.constraints.PathRows`).
    terms
        The model along the path at the same grid (:func:`planner.timing.constraints.path_terms`).
    warm
        TOPP-RA's law on the same grid (warm start).
    jerk_safety
        Fraction of the jerk bounds imposed at the nodes.
    max_iter
        Ipopt iteration limit.
    warm_slowdown
        The warm start is TOPP-RA's law this many times slower (its speeds divided by it, its
        accelerations by its square): closer to the jerk bounds, and still within the rows'
        velocity and acceleration limits, from which Ipopt converges more reliably.
    moving_ends
        Leave ``s'`` and ``s''`` free at both ends: right for a path whose platforms are at
        rest with zero acceleration at its ends (``c' = c'' = 0``, an optimized step), which
        then stand still whatever ``s'`` (the law need not crawl out of ``s' = 0``, and a
        path that needs its speed soon after lift-off keeps it). Else rest at both ends.
    x_max
        (N+1,) upper ends of TOPP-RA's controllable sets of ``s'^2``: a law within the rows
        stays below them (to the difference of the discretisations), so rows that cannot bind
        there are left out of the NLP (None: a bound of 2500).

    Raises
    ------
    JerkLawFailed
        Ipopt did not converge to a feasible law.
    """
    t0 = time.perf_counter()
    s = np.asarray(rows.s, float)
    if len(s) != len(terms.s) or not np.allclose(s, terms.s):
        raise ValueError("jerk_limited_law: rows and terms of different grids")
    n = len(s) - 1
    ds = np.diff(s)
    jt = path_jerk_terms(terms)
    j_act = model.actuator.jerk_max
    j_hip = model.limits.hip_jerk_max

    dt = ca.SX.sym("dt", n)
    jk = ca.SX.sym("j", n)
    v = ca.SX.sym("v", n + 1)
    u = ca.SX.sym("u", n + 1)
    g, lbg, ubg = [], [], []

    def add(expr, lo, hi):
        g.append(expr)
        k = expr.shape[0]
        lbg.append(np.broadcast_to(lo, (k,)))
        ubg.append(np.broadcast_to(hi, (k,)))

    # exact constant-jerk integration over each interval, scaled to order one
    v0, v1, u0, u1 = v[:-1], v[1:], u[:-1], u[1:]
    add((v0 * dt + u0 * dt**2 / 2 + jk * dt**3 / 6) / ds - 1.0, 0.0, 0.0)
    add(v0 + u0 * dt + jk * dt**2 / 2 - v1, 0.0, 0.0)
    add(u0 + jk * dt - u1, 0.0, 0.0)
    # TOPP-RA's rows at the nodes, those that can bind in a box around TOPP-RA's law: a law
    # within the rows has its squared speed in TOPP-RA's controllable sets (to the difference
    # of the two discretisations), and a slower law needs no larger path accelerations than
    # twice TOPP-RA's largest (most rows never bind, and the rows are most of the NLP)
    x = v**2
    x_cap = np.full(n + 1, 2.5e3) if x_max is None else np.asarray(x_max, float) * (1 + 1e-6) + 1e-9
    u_cap = 2.0 * float(np.max(np.abs(warm.sdd))) + 1.0
    node, col = _active_rows(rows, u_cap, x_cap)
    shape = (len(node), n + 1)
    sel = ca.DM(ca.Sparsity.triplet(shape[0], shape[1], list(range(len(node))), node.tolist()), 1.0)
    add(ca.DM(rows.a[node, col]) * ca.mtimes(sel, u) + ca.DM(rows.b[node, col]) * ca.mtimes(sel, x)
        + ca.DM(rows.c[node, col]), -np.inf, 0.0)
    # jerk at both ends of each interval with that interval's jerk
    for end in (0, 1):
        node = np.arange(n) + end
        vv, uu = v[end : n + end], u[end : n + end]
        if j_act is not None:
            bound = jerk_safety * j_act
            for c in range(12):
                expr = (ca.DM(jt["l_s"][node, c]) * jk + 3 * ca.DM(jt["l_ss"][node, c]) * vv * uu
                        + ca.DM(jt["l_sss"][:, c]) * vv**3) / bound
                add(expr, -1.0, 1.0)
        if j_hip is not None:
            bound = jerk_safety * j_hip
            sq = 0
            for c in range(3):
                comp = (ca.DM(jt["p_s"][node, c]) * jk + 3 * ca.DM(jt["p_ss"][node, c]) * vv * uu
                        + ca.DM(jt["p_sss"][:, c]) * vv**3) / bound
                sq = sq + comp**2
            add(sq, -np.inf, 1.0)
    w = ca.vertcat(dt, jk, v, u)
    nlp = {"x": w, "f": ca.sum1(dt), "g": ca.vertcat(*g)}
    inf = np.inf
    lbw = np.concatenate([np.full(n, _DT_MIN), np.full(n, -MAX_PATH_JERK), np.zeros(n + 1), np.full(n + 1, -inf)])
    ubw = np.concatenate([np.full(n, _DT_MAX), np.full(n, MAX_PATH_JERK), np.full(n + 1, inf), np.full(n + 1, inf)])
    if not moving_ends:
        # rest with zero path acceleration at both ends
        for k in (2 * n, 3 * n, 2 * n + 1 + n, 3 * n + 1 + n):
            lbw[k] = ubw[k] = 0.0
    # warm start: TOPP-RA's law, its node accelerations the mean of the neighbouring intervals'
    sd0 = np.interp(s, warm.s, warm.sd)
    dt0 = np.clip(2.0 * ds / np.maximum(sd0[:-1] + sd0[1:], 1e-6), _DT_MIN, _DT_MAX)
    sdd_iv = (sd0[1:] ** 2 - sd0[:-1] ** 2) / (2.0 * ds)
    u_0 = np.concatenate([[0.0], 0.5 * (sdd_iv[:-1] + sdd_iv[1:]), [0.0]])
    j0 = np.clip(np.diff(u_0) / dt0, -MAX_PATH_JERK, MAX_PATH_JERK)
    k = float(warm_slowdown)
    w0 = np.concatenate([dt0 * k, j0 / k**3, sd0 / k, u_0 / k**2])
    opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-6,
                                           "acceptable_tol": 1e-4, "constr_viol_tol": 1e-7,
                                           "mu_strategy": "monotone"}}
    solver = ca.nlpsol("jerk_law", "ipopt", nlp, opts)
    t_built = time.perf_counter() - t0
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    stats = solver.stats()
    status = str(stats.get("return_status", ""))
    wv = np.asarray(sol["x"]).ravel()
    if not stats.get("success", False) and status != "Solved_To_Acceptable_Level":
        raise JerkLawFailed(f"the jerk-limited time law did not converge ({status})", limit="jerk",
                            where="time law")
    dt_, j_, v_, u_ = wv[:n], wv[n : 2 * n], wv[2 * n : 3 * n + 1], wv[3 * n + 1 :]
    t = np.concatenate([[0.0], np.cumsum(dt_)])
    law = CubicLaw(t, s, np.maximum(v_, 0.0), u_, j_)
    return JerkLawResult(law=law, iterations=int(stats.get("iter_count", 0)),
                         solve_time_s=time.perf_counter() - t0, status=status, build_time_s=t_built)
