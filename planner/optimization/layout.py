"""Where each quantity sits in the step NLP's decision vector ``w`` and parameter vector ``p``.

The decision vector is stage-wise (the order structure-exploiting solvers want): knot ``k``'s
variables, then the jerk on interval ``k``, ..., the last knot, then one scalar:

====== ====== ===============================================================================
block  size   meaning
====== ====== ===============================================================================
x      54     platform coordinates ``c = [p, rpy]`` of hip, foot 1, foot 2 and their first
              and second derivatives [m, rad, /s, /s^2]
tau    12     actuator forces at the knot / ``force_max`` (rigid-body part)
wrench 12     ground wrench ``[f, n]`` on each foot about its origin (world) / robot weight
sep    3      the plane between the legs: normal azimuth, elevation [rad], offset [m]
jerk   18     constant jerk on the interval after the knot [m/s^3, rad/s^3] (not after the last)
r      1      the FRI range of the ``fri_range`` objective [m] (once, at the end)
====== ====== ===============================================================================

The parameters: the interval lengths ``h`` [s] (N), per knot the contact parameters of foot 1,
foot 2 and the double-support FRI target (:mod:`planner.optimization.families.contacts`) and
the hip's height target [m], then the cost weights by name (:data:`WEIGHTS`).

:class:`VariableLayout` and :class:`ParameterLayout` give these blocks by name, symbolic (for
the rows) and numeric (pack, unpack): no offset is computed by hand anywhere else.

>>> layout = VariableLayout(n_int=2)
>>> layout.n_w  # 3 knots of 81, 2 intervals of 18, and r
280
>>> layout.indices("jerk")[0, :3]  # the first interval's jerk follows knot 0's variables
array([81, 82, 83])
>>> layout.unpack(np.arange(280.0))["r"]
279.0
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["KNOT_BLOCKS", "NX", "NT", "NW", "NS", "NJ", "NK", "STAGE", "WEIGHTS", "VariableLayout", "ParameterLayout"]

#: the per-knot blocks of ``w``, in order, and their sizes
KNOT_BLOCKS = {"x": 54, "tau": 12, "wrench": 12, "sep": 3}
NX, NT, NW, NS = (KNOT_BLOCKS[k] for k in ("x", "tau", "wrench", "sep"))
NJ = 18  #: jerk controls per interval
NK = sum(KNOT_BLOCKS.values())  #: variables of a knot (the jerk follows, but for the last knot)
STAGE = NK + NJ  #: variables of a knot and its interval

#: the cost weights at the end of ``p``, in order (square roots of the weights where the
#: residual is multiplied by them; the jerk's enters as ``sqrt(w_jerk h)``)
WEIGHTS = ("height", "attitude", "jerk", "effort", "range", "yaw_rate")


def _offsets(blocks: dict[str, int]) -> dict[str, slice]:
    out, at = {}, 0
    for name, size in blocks.items():
        out[name] = slice(at, at + size)
        at += size
    return out


@dataclass(frozen=True)
class VariableLayout:
    """The decision vector of a step with ``n_int`` intervals."""

    n_int: int

    @property
    def n_w(self) -> int:
        """Length of ``w``."""
        return (self.n_int + 1) * NK + self.n_int * NJ + 1

    def indices(self, block: str) -> np.ndarray:
        """Indices of ``block`` in ``w``: (count, size), one row per knot (``jerk``: per
        interval; ``r``: one)."""
        n = self.n_int
        if block == "r":
            return np.array([[self.n_w - 1]])
        if block == "jerk":
            start, size, count = NK, NJ, n
        else:
            sl = _offsets(KNOT_BLOCKS)[block]
            start, size, count = sl.start, sl.stop - sl.start, n + 1
        return np.arange(count)[:, None] * STAGE + start + np.arange(size)[None, :]

    def symbols(self, w: ca.MX) -> dict[str, ca.MX]:
        """Each block of the symbolic ``w`` as a (size, count) matrix, one column per knot
        (per interval for ``jerk``); ``r`` a scalar."""
        out = {}
        for block in (*KNOT_BLOCKS, "jerk"):
            idx = self.indices(block)
            out[block] = ca.reshape(w[idx.ravel().tolist()], idx.shape[1], idx.shape[0])
        out["r"] = w[self.n_w - 1]
        return out

    def unpack(self, w: np.ndarray) -> dict[str, np.ndarray]:
        """Each block of a numeric ``w``: (count, size) arrays; ``r`` a float."""
        w = np.asarray(w, float)
        out = {block: w[self.indices(block)] for block in (*KNOT_BLOCKS, "jerk")}
        out["r"] = float(w[-1])
        return out

    def pack(self, x: np.ndarray, tau: np.ndarray, wrench: np.ndarray, sep: np.ndarray, jerk: np.ndarray,
             r: float) -> np.ndarray:
        """``w`` from its blocks ((N+1, size) per knot, (N, 18) jerks, ``r``); the inverse of
        :meth:`unpack`."""
        w = np.empty(self.n_w)
        for block, value in (("x", x), ("tau", tau), ("wrench", wrench), ("sep", sep), ("jerk", jerk)):
            w[self.indices(block)] = value
        w[-1] = r
        return w


@dataclass(frozen=True)
class ParameterLayout:
    """The parameter vector of a step with ``n_int`` intervals and ``n_contact`` contact
    parameters per knot (the hip's height target follows them)."""

    n_int: int
    n_contact: int

    @property
    def n_knot(self) -> int:
        """Parameters of a knot: the contacts', then the hip's height target."""
        return self.n_contact + 1

    @property
    def n_p(self) -> int:
        return self.n_int + (self.n_int + 1) * self.n_knot + len(WEIGHTS)

    def symbols(self, p: ca.MX) -> dict[str, ca.MX]:
        """``h`` (1, N) [s], ``contact`` (n_contact, N+1), ``hip_height`` (1, N+1) [m] and
        each weight of :data:`WEIGHTS` by name."""
        n = self.n_int
        knot = ca.reshape(p[n : n + (n + 1) * self.n_knot], self.n_knot, n + 1)
        out = {"h": ca.reshape(p[0:n], 1, n), "contact": knot[: self.n_contact, :],
               "hip_height": knot[self.n_contact, :]}
        for i, name in enumerate(WEIGHTS):
            out[name] = p[self.n_p - len(WEIGHTS) + i]
        return out

    def pack(self, h: np.ndarray, contact: np.ndarray, hip_height: np.ndarray, weights: dict[str, float]) -> np.ndarray:
        """``p`` from the interval lengths (N,), the contact parameters (N+1, n_contact), the
        hip height targets (N+1,) and the weights by name."""
        knot = np.column_stack([np.asarray(contact, float), np.asarray(hip_height, float)])
        return np.concatenate([np.asarray(h, float), knot.ravel(), [float(weights[k]) for k in WEIGHTS]])
