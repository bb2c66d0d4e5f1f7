"""Time laws ``s(t)``: how fast a geometric path is traversed.

A time-optimal parametrization (TOPP-RA) comes as a path-speed profile on a grid of path
points: ``x_i = s'_i^2`` at each, linear in ``s`` between (constant ``s''``).
:func:`from_grid` turns it into ``s(t)`` (:class:`PiecewiseLaw`, piecewise quadratic in t).

Its ``s''`` jumps at every switch between accelerating and braking, so the platforms'
accelerations jump too. :func:`smooth_profile` rounds those corners in the phase plane
``(s, x)``, where the limits live (every limit is linear in ``(s'', x)`` at a fixed ``s``):

1. erosion: ``x_e(s) = min x`` over ``[s - w, s + w]``, so ``x_e <= x`` and a braking corner
   at a bottleneck becomes a plateau at the bottleneck's speed;
2. averaging: ``x~(s) = mean x_e`` over ``[s - w, s + w]``: ``x~ <= x`` everywhere and
   ``s'' = x~'/2`` is an average of neighbouring path accelerations, i.e. continuous.

The window half-width is ``w = min(window/2, s/2, (S - s)/2)``, so the law still starts and
ends at rest. It is evaluated on a grid ``refine`` times finer than TOPP-RA's and turned into
a time law by quintic Hermite interpolation of ``(s, s', s'')`` at those points
(:class:`HermiteLaw`): ``s''`` is continuous, so the platforms' accelerations are too.

3. ramps at rest: the window shrinks to nothing at the ends, where TOPP-RA's law leaves rest
   at full path acceleration ``a``; near an end at rest ``x`` is also capped by a start whose
   path acceleration ramps from zero to ``a`` over ``ramp_time`` and then stays (tangent to
   the profile's line), so a retimed step joins the rest before and after it without a step
   in acceleration.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PiecewiseLaw", "HermiteLaw", "from_grid", "smooth_profile", "JERK_RAMP_TIME_S"]

#: time over which a smoothed law's path acceleration ramps up from rest (and down to it) [s]
JERK_RAMP_TIME_S = 0.1


class PiecewiseLaw:
    """``s(t)`` with constant ``s''`` on each interval.

    Parameters
    ----------
    t, s, sd
        (N+1,) knot times [s], path positions and path velocities at the knots.
    sdd
        (N,) path acceleration on each interval.
    """

    def __init__(self, t: np.ndarray, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray) -> None:
        self.t, self.s, self.sd, self.sdd = (np.asarray(a, float) for a in (t, s, sd, sdd))
        self.duration = float(self.t[-1])
        dt = np.diff(self.t)
        # antiderivative of s at the knots (for SmoothedLaw)
        inc = self.s[:-1] * dt + self.sd[:-1] * dt**2 / 2 + self.sdd * dt**3 / 6
        self.integral = np.concatenate([[0.0], np.cumsum(inc)])

    def _locate(self, t: np.ndarray):
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        return k, t - self.t[k]

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, s', s'')`` at times ``t``; at rest (s' = s'' = 0) outside ``[0, duration]``."""
        t = np.asarray(t, float)
        tc = np.clip(t, 0.0, self.duration)
        k, dt = self._locate(tc)
        a = self.sdd[k]
        s = self.s[k] + self.sd[k] * dt + a * dt**2 / 2
        sd = self.sd[k] + a * dt
        outside = (t < 0.0) | (t > self.duration)
        return s, np.where(outside, 0.0, sd), np.where(outside, 0.0, a)

    def antiderivative(self, t: np.ndarray) -> np.ndarray:
        """``integral_0^t s`` with ``s = 0`` before 0 and ``s = s_end`` after the end."""
        t = np.asarray(t, float)
        tc = np.clip(t, 0.0, self.duration)
        k, dt = self._locate(tc)
        f = self.integral[k] + self.s[k] * dt + self.sd[k] * dt**2 / 2 + self.sdd[k] * dt**3 / 6
        f = f + np.maximum(t - self.duration, 0.0) * self.s[-1]
        return np.where(t < 0.0, 0.0, f)

    def time_of(self, s_query: np.ndarray) -> np.ndarray:
        """Times at which the law reaches path positions ``s_query`` (first passage)."""
        s_query = np.asarray(s_query, float)
        k = np.clip(np.searchsorted(self.s, s_query, side="right") - 1, 0, len(self.s) - 2)
        a, v, ds = self.sdd[k], self.sd[k], s_query - self.s[k]
        # solve a/2 dt^2 + v dt - ds = 0 for the smallest dt >= 0
        disc = np.sqrt(np.maximum(v * v + 2 * a * ds, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(np.abs(a) > 1e-12, (disc - v) / a, ds / np.where(v > 0, v, np.inf))
        dt = np.clip(np.nan_to_num(dt), 0.0, np.diff(self.t)[k])
        return np.where(s_query >= self.s[-1], self.duration, self.t[k] + dt)


class HermiteLaw:
    """``s(t)`` quintic between knots, matching ``s``, ``s'`` and ``s''`` at each: twice
    continuously differentiable.

    Parameters
    ----------
    t, s, sd, sdd
        (N+1,) knot times [s], path positions, speeds and accelerations.
    """

    def __init__(self, t: np.ndarray, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray) -> None:
        self.t, self.s, self.sd, self.sdd = (np.asarray(a, float) for a in (t, s, sd, sdd))
        self.duration = float(self.t[-1])
        h = np.diff(self.t)
        p0, v0, a0 = self.s[:-1], self.sd[:-1], self.sdd[:-1]
        d = self.s[1:] - (p0 + v0 * h + a0 * h**2 / 2)
        dv = self.sd[1:] - (v0 + a0 * h)
        da = self.sdd[1:] - a0
        self._coef = np.stack([p0, v0, a0 / 2,
                               (10 * d - 4 * dv * h + da * h**2 / 2) / h**3,
                               (-15 * d + 7 * dv * h - da * h**2) / h**4,
                               (6 * d - 3 * dv * h + da * h**2 / 2) / h**5], axis=1)

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, s', s'')`` at times ``t`` (clamped to ``[0, duration]``; at rest outside)."""
        t = np.asarray(t, float)
        tc = np.clip(t, 0.0, self.duration)
        k = np.clip(np.searchsorted(self.t, tc, side="right") - 1, 0, len(self.t) - 2)
        x = tc - self.t[k]
        c = self._coef[k]
        s = c[:, 0] + x * (c[:, 1] + x * (c[:, 2] + x * (c[:, 3] + x * (c[:, 4] + x * c[:, 5]))))
        sd = c[:, 1] + x * (2 * c[:, 2] + x * (3 * c[:, 3] + x * (4 * c[:, 4] + x * 5 * c[:, 5])))
        sdd = 2 * c[:, 2] + x * (6 * c[:, 3] + x * (12 * c[:, 4] + x * 20 * c[:, 5]))
        outside = (t < 0.0) | (t > self.duration)
        return s, np.where(outside, 0.0, sd), np.where(outside, 0.0, sdd)

    def time_of(self, s_query: np.ndarray) -> np.ndarray:
        """Times at which the law reaches ``s_query`` (monotone: bisection)."""
        s_query = np.asarray(s_query, float)
        lo = np.zeros_like(s_query)
        hi = np.full_like(s_query, self.duration)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = self(mid)[0] < s_query
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        return np.where(s_query <= self.s[0], 0.0, np.where(s_query >= self.s[-1], self.duration, hi))


def from_grid(s: np.ndarray, sd: np.ndarray) -> PiecewiseLaw:
    """The law of a path-velocity profile on a grid: ``s'`` (N+1,) at path points ``s``
    (N+1,), constant ``s''`` between (``s'^2`` linear in ``s``, as TOPP-RA's discretisation)."""
    s, sd = np.asarray(s, float), np.maximum(np.asarray(sd, float), 0.0)
    ds = np.diff(s)
    vsum = sd[:-1] + sd[1:]
    if np.any(vsum <= 0.0):
        raise ValueError("the path velocity is zero on a whole interval")
    dt = 2.0 * ds / vsum
    sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    return PiecewiseLaw(t, s, sd, sdd)


def _jerk_ramp_cap(x: np.ndarray, grid: np.ndarray, distance: np.ndarray, ramp_time: float) -> np.ndarray:
    """``x = s'^2`` of a start from rest whose path acceleration ramps linearly to the
    profile's own acceleration ``a`` at the rest point (``x = 2 a d`` there) over ``T =
    ramp_time``, then stays: ``s = a t^3 / (6 T)`` up to ``d1 = a T^2 / 6``, then
    ``x = 2 a (d - a T^2 / 24)``, a line parallel to the profile's and tangent to the ramp (so
    the acceleration is continuous where the two meet), at path distance ``d``."""
    a = abs(x[1] - x[0]) / (2.0 * abs(grid[1] - grid[0]))
    if a <= 0.0:
        return np.full_like(x, np.inf)
    d = np.maximum(distance, 0.0)
    d1 = a * ramp_time**2 / 6.0
    t = np.cbrt(6.0 * ramp_time * np.minimum(d, d1) / a)
    return np.where(d <= d1, (a * t**2 / (2.0 * ramp_time)) ** 2, 2.0 * a * (d - a * ramp_time**2 / 24.0))


def smooth_profile(s: np.ndarray, sd: np.ndarray, window: float, refine: int = 4,
                   ramp_time: float = JERK_RAMP_TIME_S) -> HermiteLaw:
    """The smoothed law of a path-speed profile (see the module docstring).

    Parameters
    ----------
    s, sd
        (N+1,) path points and path speeds (TOPP-RA's output, rest at both ends).
    window
        Smoothing width along the path [units of s].
    refine
        Grid refinement of the result.
    ramp_time
        At an end at rest, the path acceleration ramps up (down) at constant jerk over about
        this time [s] instead of starting (stopping) at once (0: no ramp).

    Returns
    -------
    HermiteLaw
        Never faster than the input at any grid point.
    """
    s, sd = np.asarray(s, float), np.asarray(sd, float)
    fine = np.concatenate([np.linspace(a, b, refine, endpoint=False) for a, b in zip(s[:-1], s[1:])] + [s[-1:]])
    if ramp_time > 0.0:  # resolve the ramps: geometric points towards the ends
        span = fine[1] - fine[0], fine[-1] - fine[-2]
        geo = np.geomspace(1e-4, 1.0, 24, endpoint=False)
        fine = np.unique(np.concatenate([fine, fine[0] + span[0] * geo, fine[-1] - span[1] * geo]))
    x = np.interp(fine, s, sd**2)  # exact: x is linear in s between grid points
    total = fine[-1]
    half = np.minimum(0.5 * window, 0.5 * np.minimum(fine - fine[0], total - fine))
    lo = np.searchsorted(fine, fine - half - 1e-12, side="left")
    hi = np.searchsorted(fine, fine + half + 1e-12, side="right")
    eroded = np.array([x[a:b].min() for a, b in zip(lo, hi)])
    csum = np.concatenate([[0.0], np.cumsum(eroded)])
    mean = (csum[hi] - csum[lo]) / (hi - lo)
    mean = np.minimum(mean, x)
    mean[0], mean[-1] = x[0], x[-1]
    if ramp_time > 0.0:  # no acceleration step where the law leaves or reaches rest
        # (tangent to the smoothed profile's own line at the rest point)
        if x[0] == 0.0:
            mean = np.minimum(mean, _jerk_ramp_cap(mean, fine, fine - fine[0], ramp_time))
        if x[-1] == 0.0:
            mean = np.minimum(mean, _jerk_ramp_cap(mean[::-1], fine[::-1], total - fine, ramp_time))
    mean = np.maximum(mean, 0.0)
    knots = from_grid(fine, np.sqrt(mean))  # knot times of the smoothed profile
    sdd = np.gradient(mean, fine) / 2
    if ramp_time > 0.0:  # the ramps start (end) at zero acceleration
        sdd[[0, -1]] = np.where(mean[[0, -1]] == 0.0, 0.0, sdd[[0, -1]])
    return HermiteLaw(knots.t, fine, knots.sd, sdd)
