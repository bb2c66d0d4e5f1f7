"""Kinematic analysis of one leg (Ch. 5 of the source): workspace, velocity ellipsoids,
condition number and GCI, singularity maps, and the hip-layout design sweep.

The command line is ``centaurob analyze workspace|ellipsoids|condition|singularity|design``
(:mod:`planner.analysis.cli`); every study is also a function:

- :func:`search_workspace` (5.2.4, Table 5.2, fig. 5.19);
- :func:`ellipsoid_survey` (5.3.1);
- :func:`condition_survey` (5.3.2, (5.10));
- :func:`singularity_scenarios` and :func:`singularity_map` (5.4.2);
- :func:`sweep_hip_ellipse` (5.3.2, figs. 5.26-5.28).

Plotting (:mod:`planner.analysis.plots`) imports matplotlib only when called.
"""

from planner.analysis.condition import ConditionSurvey, condition_survey
from planner.analysis.design import DesignSweep, hip_ellipse, sweep_hip_ellipse, with_hip_ellipse
from planner.analysis.ellipsoids import EllipsoidSurvey, ellipsoid_survey
from planner.analysis.sampling import LegSampler
from planner.analysis.workspace import SearchRanges, Workspace, search_workspace

__all__ = [
    "LegSampler",
    "SearchRanges",
    "Workspace",
    "search_workspace",
    "EllipsoidSurvey",
    "ellipsoid_survey",
    "ConditionSurvey",
    "condition_survey",
    "DesignSweep",
    "hip_ellipse",
    "with_hip_ellipse",
    "sweep_hip_ellipse",
]
