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

At a rest end the geometric path itself is at rest (``dp/ds = 0``), so a platform's
acceleration there is ``p''(s) s'^2``: TOPP-RA's profile, which leaves rest within its first
grid interval, would make it jump. :class:`EndRampedLaw` therefore slows each end into a
ramp, ``s(tau(t))`` with ``tau' = 3 u^2 - 2 u^3`` (``u = t / T``) over ``T =``
:data:`END_RAMP_S`: speed, acceleration and the platforms' accelerations leave and reach zero
continuously, at the cost of ``T`` in all (``T / 2`` per end).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PiecewiseLaw", "HermiteLaw", "EndRampedLaw", "from_grid", "smooth_profile", "END_RAMP_S",
           "time_of"]


def time_of(law, s_query: np.ndarray) -> np.ndarray:
    """Times at which a monotone time law reaches ``s_query``, by bisection (60 halvings of
    its duration); ``law(t)[0]`` is ``s(t)`` and ``law.s`` its grid."""
    s_query = np.asarray(s_query, float)
    lo = np.zeros_like(s_query)
    hi = np.full_like(s_query, law.duration)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = law(mid)[0] < s_query
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return np.where(s_query <= law.s[0], 0.0, np.where(s_query >= law.s[-1], law.duration, hi))

#: time over which a smoothed law leaves and reaches rest [s] (:class:`EndRampedLaw`)
END_RAMP_S = 0.1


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
        return time_of(self, s_query)


class EndRampedLaw:
    """A law ``s(t)`` at rest at both ends, slowed into a ramp at each: ``s~(t) = s(tau(t))``
    with ``tau(t) = T (u^3 - u^4 / 2)``, ``u = t / T``, for ``t <= T`` (``tau' = 3 u^2 - 2 u^3``
    rises from 0 to 1 with ``tau''`` continuous), ``tau = t - T / 2`` in between, and the
    mirror image at the end. ``s~'`` and ``s~''`` are zero at both ends and continuous; the
    path is traversed as by ``law`` but for the ramps.

    Parameters
    ----------
    law
        The law to ramp (``law(t) -> (s, s', s'')``, ``duration``, ``time_of``), at rest at
        both ends.
    ramp_time
        ``T`` [s], at most half the law's duration.
    """

    def __init__(self, law, ramp_time: float = END_RAMP_S) -> None:
        self.law = law
        self.ramp = float(min(ramp_time, 0.5 * law.duration))
        self.duration = float(law.duration) + self.ramp
        self.s, self.sd = getattr(law, "s", None), getattr(law, "sd", None)

    def _tau(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``tau, tau', tau''`` at times ``t`` (clamped to the duration)."""
        T, D = self.ramp, self.duration
        t = np.clip(np.asarray(t, float), 0.0, D)
        tau, d1, d2 = t - 0.5 * T, np.ones_like(t), np.zeros_like(t)
        if T <= 0.0:
            return t, d1, d2
        for end in (False, True):
            x = (D - t) if end else t
            on = x < T
            u = x[on] / T
            r, r1, r2 = T * (u**3 - 0.5 * u**4), 3 * u**2 - 2 * u**3, (6 * u - 6 * u**2) / T
            tau[on] = (self.law.duration - r) if end else r
            d1[on] = r1
            d2[on] = -r2 if end else r2
        return tau, d1, d2

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, s', s'')`` at times ``t`` (at rest outside ``[0, duration]``)."""
        t = np.asarray(t, float)
        tau, d1, d2 = self._tau(t)
        s, sd, sdd = self.law(tau)
        outside = (t < 0.0) | (t > self.duration)
        return s, np.where(outside, 0.0, sd * d1), np.where(outside, 0.0, sdd * d1**2 + sd * d2)

    def time_of(self, s_query: np.ndarray) -> np.ndarray:
        """Times at which the law reaches ``s_query``."""
        tau = self.law.time_of(s_query)
        T, D0 = self.ramp, self.law.duration
        t = tau + 0.5 * T
        if T <= 0.0:
            return t
        # invert the ramps by bisection (tau is monotone in t)
        ramped = (tau < 0.5 * T) | (tau > D0 - 0.5 * T)
        if np.any(ramped):
            lo = np.where(tau < 0.5 * T, 0.0, self.duration - T)
            hi = np.where(tau < 0.5 * T, T, self.duration)
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                below = self._tau(mid)[0] < tau
                lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
            t = np.where(ramped, 0.5 * (lo + hi), t)
        return t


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


def smooth_profile(s: np.ndarray, sd: np.ndarray, window: float, refine: int = 4) -> HermiteLaw:
    """The smoothed law of a path-speed profile (see the module docstring).

    Parameters
    ----------
    s, sd
        (N+1,) path points and path speeds (TOPP-RA's output, rest at both ends).
    window
        Smoothing width along the path [units of s].
    refine
        Grid refinement of the result.

    Returns
    -------
    HermiteLaw
        Never faster than the input at any grid point.
    """
    s, sd = np.asarray(s, float), np.asarray(sd, float)
    fine = np.concatenate([np.linspace(a, b, refine, endpoint=False) for a, b in zip(s[:-1], s[1:])] + [s[-1:]])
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
    mean = np.maximum(mean, 0.0)
    knots = from_grid(fine, np.sqrt(mean))  # knot times of the smoothed profile
    return HermiteLaw(knots.t, fine, knots.sd, np.gradient(mean, fine) / 2)
