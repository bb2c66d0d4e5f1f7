"""What a failed solve says: the error that names the limit, the limb or platform and the time.

The step planner (:mod:`planner.optimization.planner`) raises these when the solver ends
outside the constraints: :func:`solver_infeasible` reads the most fundamental violated
constraint of the solver's final iterate (the workspace before rates, rates before forces and
balance) or, when only the equations of motion are left unmet, the active inequality that
holds them off.
"""

from __future__ import annotations

import re

import numpy as np

from planner.errors import ErrorCode, PlannerError
from planner.kinematics.robot import ACTUATOR_NAMES
from planner.optimization.solve import SolverResult
from planner.optimization.transcription import StepProblem

__all__ = ["Infeasible", "TimeLimitReached", "feasible", "solver_infeasible", "describe_row", "FEASIBLE_STOPS"]


class Infeasible(PlannerError):
    """The step cannot be planned within the limits; details name ``limit``, ``where`` and ``time``."""

    code = ErrorCode.INFEASIBLE


class TimeLimitReached(PlannerError):
    """The request's ``time_limit_s`` ran out before the solver found a plan within the limits
    (which says nothing about whether one exists); details give ``time_limit_s`` and what the
    last iterate still violated (``limit``, ``where``, ``time``)."""

    code = ErrorCode.TIMEOUT


#: the solver's stops at a limit of its own (iterations, wall time, an acceptable level) whose
#: point may still be inside every constraint
FEASIBLE_STOPS = ("Maximum_Iterations_Exceeded", "Maximum_WallTime_Exceeded", "Solved_To_Acceptable_Level")
#: constraint groups whose rows belong to one actuator (the row's sub-index is the limb)
_LIMB_GROUPS = ("length", "velocity", "acceleration", "force")
#: the order in which violated groups are reported: the most fundamental first
_PRIORITY = ("length", "joint_limits", "sole_above_ground", "swing_clearance", "foot_collision",
             "velocity", "acceleration", "hip_acceleration", "force")
#: equality rows of the motion itself (not limits)
_MOTION_GROUPS = {"dynamics", "gap"}


def feasible(result: SolverResult) -> bool:
    """A converged solve, or one stopped at its iteration or time limit at a point inside every
    constraint (suboptimal; the dense check is the arbiter)."""
    return result.max_violation <= 1e-6 and (result.success or result.status in FEASIBLE_STOPS)


def _priority(group: str) -> int:
    return _PRIORITY.index(group) if group in _PRIORITY else len(_PRIORITY)


def describe_row(problem: StepProblem, row: int) -> dict:
    """Limit, time and limb or platform of a constraint row (the ``details`` of an error)."""
    s = problem.structure
    limit, _, where = problem.row_label(row).partition("@")
    details: dict = {"limit": limit}
    m = re.match(r"t=([0-9.]+)s", where)
    if m:
        details["time"] = float(m.group(1))
    sub = int(s.row_sub[row])
    if limit in _LIMB_GROUPS:
        details["limb"] = ACTUATOR_NAMES[sub]
    elif limit in ("sole_above_ground", "swing_clearance"):
        details["platform"] = f"foot{1 + sub // (s.n_corners // 2)}"
    elif limit.startswith("foot"):
        details["platform"] = limit.split("_")[0]
    elif limit.startswith("hip"):
        details["platform"] = "hip"
    return details


def solver_infeasible(kind: str, problem: StepProblem, result: SolverResult,
                      time_limit_s: float | None = None) -> PlannerError:
    """The error for a failed solve: the most fundamental violated limit of its final iterate
    (:class:`Infeasible`, or :class:`TimeLimitReached` when the solver was stopped by
    ``time_limit_s``)."""
    gv = result.g if result.g is not None else problem.structure.constraint_values(result.w, problem.p)
    viol = np.maximum(np.maximum(problem.lbg - gv, gv - problem.ubg), 0.0)
    groups = np.array([problem.row_label(i).partition("@")[0] if viol[i] > 1e-5 else ""
                       for i in range(len(viol))])
    violated = sorted({g for g in groups[viol > 1e-5]}, key=_priority)
    binding = _binding_row(problem, result, gv) if set(violated) <= _MOTION_GROUPS else None
    # report the most fundamental violated limit: the workspace before rates, rates before
    # forces and balance (a step out of reach also overloads the actuators); when only the
    # equations of motion are left unmet, the limit that holds them off: the active
    # inequality with the largest multiplier (e.g. the hip's acceleration bound for a shift
    # too short)
    if binding is not None:
        row = binding
    elif violated:
        rows = np.flatnonzero(groups == violated[0])
        row = int(rows[np.argmax(viol[rows])])
    else:
        row = int(np.argmax(viol))
    details = describe_row(problem, row)
    details["violated"] = [str(g) for g in violated]
    if binding is not None:
        what = f"the motion ({', '.join(violated)}) unmet with {problem.row_label(row)} at its bound"
    else:
        what = f"{problem.row_label(row)} violated by {viol[row]:.3g}"
    if result.status == "Maximum_WallTime_Exceeded" and time_limit_s is not None:
        return TimeLimitReached(f"step '{kind}': no plan within the time limit of {time_limit_s:g} s; the "
                                f"solver's last iterate has {what}", time_limit_s=time_limit_s,
                                solver_status=result.status, violation=float(viol[row]), **details)
    return Infeasible(f"step '{kind}' infeasible: the solver ended with '{result.status}' and {what}",
                      solver_status=result.status, violation=float(viol[row]), **details)


def _binding_row(problem: StepProblem, result: SolverResult, gv: np.ndarray) -> int | None:
    """The active inequality row (within 1e-4 of a bound) with the largest multiplier of a
    failed solve, or None when no inequality is active."""
    if result.lam_g is None or len(result.lam_g) != len(gv):
        return None
    two_sided = problem.lbg < problem.ubg
    gap = np.minimum(np.abs(gv - problem.lbg), np.abs(problem.ubg - gv))
    active = np.flatnonzero(two_sided & (gap < 1e-4) & (np.abs(result.lam_g) > 0.0))
    if active.size == 0:
        return None
    return int(active[np.argmax(np.abs(result.lam_g[active]))])
