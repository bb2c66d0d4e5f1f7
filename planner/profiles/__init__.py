"""Plans as the robot and people consume them: continuous segments chained on one clock,
sampled at a control rate into the plan record (``centaurob.plan/1``), problem files, the
files of the offline gait command line and their re-verification."""

from planner.profiles.schema import SCHEMA, build_plan
from planner.profiles.segments import OptimizedSegment, PhaseSpan, RetimedSegment, SampledSegment, Segment, Timeline

__all__ = ["SCHEMA", "build_plan", "Segment", "OptimizedSegment", "RetimedSegment", "SampledSegment",
           "PhaseSpan", "Timeline"]
