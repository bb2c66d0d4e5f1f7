"""Plans as the robot and people consume them: the plan record (``centaurob.plan/1``) sampled
from a :class:`planner.trajectory.segments.Timeline` at a control rate, problem files, the
files of the offline gait command line and their re-verification."""

from planner.profiles.schema import SCHEMA, build_plan

__all__ = ["SCHEMA", "build_plan"]
