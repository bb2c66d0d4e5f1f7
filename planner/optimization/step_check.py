"""The step planner's dense check of a solution (:func:`check_solution`).

The step planner judges each solution on the plan's internal grid, with half the OCP's FRI
margin demanded between the knots (its re-solves tighten what this check finds). On level
ground that check is the plan's own final check, at the physical limits, plus the margin on
the FRI record (:func:`planner.trajectory.verification.with_fri_margin`): the samples are
taken as the plan's timeline takes them, so the final check reuses it instead of computing
it again (:attr:`planner.trajectory.segments.Segment.checked`). On other terrain the margin
also shapes the load split in each sole (the margin there is the soles' CoPs'), and the check
is its own.
"""

from __future__ import annotations

import numpy as np

from planner.optimization.phases import StepPlan
from planner.optimization.segment import sample
from planner.optimization.transcription import StepProblem
from planner.terrain import Terrain
from planner.trajectory.dense import DenseTrajectory
from planner.trajectory.verification import DenseCheck, Verification, with_fri_margin

__all__ = ["check_solution"]


def check_solution(check: DenseCheck, plan: StepPlan, problem: StepProblem, w: np.ndarray, rate_hz: float,
                   fri_margin: float, terrain: Terrain | None) -> tuple[DenseTrajectory, Verification,
                                                                         Verification | None]:
    """Sample the solution ``w`` of ``problem`` at ``rate_hz`` [Hz] and check it, demanding an
    FRI margin of ``fri_margin`` [m].

    Returns
    -------
    tuple
        The samples, their verification with the margin, and on level ground the check at
        the physical limits (what the plan's final check computes on these samples), else
        None.
    """
    traj = sample(problem, w, rate_hz, plan)
    if terrain is None or terrain.is_flat:
        final = check(traj, terrain=terrain)
        return traj, with_fri_margin(final, traj, fri_margin), final
    return traj, check(traj, fri_margin=fri_margin, terrain=terrain), None
