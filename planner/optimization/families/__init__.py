"""The step NLP's constraint families, one module each.

A family is everything about one kind of constraint row: its expression, written once for
every point of the grid (:meth:`Family.rows`, when the NLP structure of a grid size is
built), its bounds for one step (:meth:`Family.bounds`, from the step's phases, footholds
and options), the limits of the dense check (:mod:`planner.checks`) that answer
for it (:attr:`Family.checked_by`), and how a re-solve tightens its margins when that check
fails between the knots (:meth:`Family.tighten`). In the order of the rows:

=================== ======================================================================
module              rows
=================== ======================================================================
``gaps``            constant-jerk integration between knots (linear)
``dynamics``        virtual-work dynamics (6.46) and the force limits with friction (6.55)
``contacts``        per standing foot: load, friction pyramid, FRI in its sole (7.14);
                    the FRI range of the ``fri_range`` objective
``kinematics``      lengths, rates, accelerations, joint limits and I_s (5.1)-(5.5), sole
                    corners above the ground, the feet apart, hip acceleration; at knots and
                    midpoints
``separation``      a plane between the two legs' joint centres
``pyramids``        the swinging foot above its foothold near lift-off and touch-down
``jerk``            no rows: the jerk controls' box bounds (tightened as a family)
=================== ======================================================================

Adding a family means adding a module with a :class:`Family` subclass and listing it in
:func:`families`; :class:`planner.optimization.transcription.OcpStructure` stacks the rows
and :func:`planner.optimization.transcription.build` the bounds in that order.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["RowBlock", "Symbols", "StepData", "Family", "chain", "families"]

#: compiled per-point Jacobians are thread-safe C: evaluated on this many threads
JAC_THREADS = 2


@dataclass
class RowBlock:
    """Rows of one family at some points: ``expr`` (len(names), len(points)), one column per
    point; ``jac`` its Jacobian with respect to ``w`` (by AD of ``expr`` when None: linear
    rows)."""

    expr: ca.MX
    names: list[str]
    points: np.ndarray
    jac: ca.MX | None = None


@dataclass
class Symbols:
    """What the rows of every step with ``n_int`` intervals are written in.

    Attributes
    ----------
    model, knots
        The robot and its per-knot functions (:class:`planner.optimization.stage.KnotFunctions`).
    n_int
        Intervals ``N``.
    turn
        The DCJ box of turning steps.
    midpoints
        ``OcpOptions.midpoints`` of the structure.
    w, p
        The decision and parameter vectors (MX).
    var
        Blocks of ``w`` by name (:meth:`planner.optimization.layout.VariableLayout.symbols`).
    par
        Blocks of ``p`` by name (:meth:`planner.optimization.layout.ParameterLayout.symbols`).
    point
        The per-point functions (:meth:`KnotFunctions.point_functions`).
    """

    model: Any
    knots: Any
    n_int: int
    turn: bool
    midpoints: str
    w: ca.MX
    p: ca.MX
    var: dict[str, ca.MX]
    par: dict[str, ca.MX]
    point: dict[str, ca.Function]

    @property
    def knot_points(self) -> np.ndarray:
        return np.arange(self.n_int + 1)


def chain(sym: Symbols, jac_fn: ca.Function, z: ca.MX, rows: list[int] | None = None) -> ca.MX:
    """Jacobian of a per-point function mapped over the columns of ``z`` (its argument):
    block-diagonal per-point Jacobians (of the output ``rows`` only, if given) times
    ``d vec(z) / d w``."""
    from planner.optimization.sparse import placement

    m, nz = z.shape[1], z.shape[0]
    blocks = (jac_fn.map(m, "thread", JAC_THREADS) if sym.knots.compiled else jac_fn.map(m))(z)
    dz = ca.jacobian(ca.vec(z), sym.w)
    if rows is None and not ca.symvar(dz):
        # z gathers entries of w: the product only places the blocks' nonzeros
        placed = placement(blocks.sparsity(), nz, ca.evalf(dz))
        if placed is not None:
            sp, perm = placed
            return ca.sparsity_cast(blocks.nz[perm.tolist()], sp)
    split = ca.horzsplit(blocks, nz)
    if rows is not None:
        split = [b[rows, :] for b in split]
    return ca.diagcat(*split) @ dz


@dataclass
class StepData:
    """One step's numbers that the families' bounds are filled in from.

    Attributes
    ----------
    model, plan, options
        The robot, the step's phases and the OCP options.
    structure
        The :class:`planner.optimization.transcription.OcpStructure` of the step's size.
    times, steps, phase_of
        Knot times (N+1,) [s], interval lengths (N,) [s], phase of each interval.
    terrain
        The step's terrain (flat ground when the plan has none).
    support
        Per knot: ``both``, ``foot1`` or ``foot2`` (single support wins at a phase boundary).
    footholds
        Per knot: foot -> coordinates ``[p, rpy]`` of every foot on the ground there.
    phase_knots
        Per phase: its first and last knot.
    loaded
        Per knot: the feet carrying load (at lift-off and touch-down the stance foot only).
    moving
        (N, 3): whether each platform moves on each interval.
    """

    model: Any
    plan: Any
    options: Any
    structure: Any
    times: np.ndarray
    steps: np.ndarray
    phase_of: list[int]
    terrain: Any
    support: list[str]
    footholds: list[dict[int, np.ndarray]]
    phase_knots: list[tuple[int, int]]
    loaded: list[list[int]]
    moving: np.ndarray

    @property
    def n(self) -> int:
        return len(self.steps)

    @cached_property
    def point_swing(self) -> list[int | None]:
        """The swinging foot at each constraint point (knots, then the midpoints when the
        structure imposes rows there), None in double support."""
        out = [{"foot1": 2, "foot2": 1}.get(self.support[k]) for k in range(self.n + 1)]
        if self.structure.family("kinematics").mid_rows:
            out += [self.plan.phases[self.phase_of[k]].swing_foot for k in range(self.n)]
        return out

    @cached_property
    def swing_ground(self) -> tuple[np.ndarray, list, np.ndarray]:
        """``(ground, ramps, near)`` of :func:`planner.optimization.terrain_bounds.swing_ground`
        for this step's swings."""
        from planner.optimization.terrain_bounds import swing_ground
        from planner.optimization.families.kinematics import TERRAIN_EDGE_MARGIN
        from planner.optimization.families.jerk import jerk_bounds

        opt = self.options
        return swing_ground(self.model, self.plan, self.terrain, self.times, self.phase_knots, self.footholds,
                            len(self.point_swing) > self.n + 1, margin=opt.sole_margin + TERRAIN_EDGE_MARGIN,
                            lift_jerk=float(jerk_bounds(self.model, opt)[8]) if opt.jerk_limits else np.inf)


class Family:
    """A constraint family (module docstring): rows, bounds, checks and tightening.

    Attributes
    ----------
    name
        Its name (the module's).
    checked_by
        The dense check's limits (:mod:`planner.checks`) that answer for it.
    """

    name: str = ""
    checked_by: frozenset[str] = frozenset()

    def rows(self, sym: Symbols) -> list[RowBlock]:
        """The family's rows of every step of the structure's size."""
        return []

    def bounds(self, step: StepData) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of :meth:`rows`, flat, in the same order."""
        return np.zeros(0), np.zeros(0)

    def tighten(self, options: Any, model: Any, limits: set[str]) -> bool:
        """Tighten ``options`` in place for the dense check's violated ``limits``; whether
        anything changed."""
        return False


def families() -> list[Family]:
    """A fresh instance of every family, in the order of the rows."""
    from planner.optimization.families.contacts import Contacts
    from planner.optimization.families.dynamics import Dynamics
    from planner.optimization.families.gaps import Gaps
    from planner.optimization.families.jerk import JerkBounds
    from planner.optimization.families.kinematics import Kinematics
    from planner.optimization.families.pyramids import SwingPyramids
    from planner.optimization.families.separation import Separation

    return [Gaps(), Dynamics(), Contacts(), Kinematics(), Separation(), SwingPyramids(), JerkBounds()]
