"""TOPP-RA on a path: the fastest time law under the path's rate, acceleration, force and FRI rows.

:func:`parametrize` evaluates the path's rows (:mod:`planner.timing.constraints`) on a grid
(:func:`path_grid`), conditions them and runs TOPP-RA's ``seidel`` solver on them
(:func:`toppra_profile`); :func:`planner.timing.toppra.retime` builds its time laws on the
result and checks them densely.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from planner.dynamics import InverseDynamics
from planner.errors import ErrorCode, PlannerError
from planner.kinematics.robot import RobotKinematics
from planner.timing.constraints import PathRows, PathTerms, path_rows, path_terms
from planner.timing.timelaw import PiecewiseLaw, from_grid
from planner.trajectory.segments import Segment

__all__ = ["RetimeFailed", "Parametrization", "parametrize", "path_grid", "conditioned", "toppra_profile", "preload"]


class RetimeFailed(PlannerError):
    """No retiming of the path passed the dense check (or TOPP-RA found none);
    ``details`` name the limit, where and when."""

    code = ErrorCode.INFEASIBLE


def path_grid(path: Segment, step: float, extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Grid points on a path's own clock (uniform ``step`` plus every phase boundary and the
    ``extra`` points, e.g. the optimizer's knots) and the support label at each; a boundary
    takes the single-support label of a neighbour."""
    bounds = np.array([p.t0 for p in path.phases] + [path.duration])
    if extra is not None:
        extra = np.asarray(extra, float)
        extra = extra[(extra > 0.0) & (extra < path.duration)]
        far = np.min(np.abs(extra[:, None] - bounds[None, :]), axis=1) > 0.3 * step if extra.size else []
        bounds = np.sort(np.concatenate([bounds, extra[far]])) if extra.size else bounds
    n = max(2, int(np.ceil(path.duration / step)))
    uniform = np.linspace(0.0, path.duration, n + 1)
    keep = np.min(np.abs(uniform[:, None] - bounds[None, :]), axis=1) > 0.3 * step
    s = np.unique(np.concatenate([uniform[keep], bounds]))
    idx = np.minimum(path.phase_index(s), len(path.phases) - 1)
    support = np.array([path.phases[k].support for k in idx], dtype=object)
    for k in range(1, len(path.phases)):
        b = path.phases[k].t0
        i = int(np.argmin(np.abs(s - b)))
        pair = [path.phases[k - 1].support, path.phases[k].support]
        single = [p for p in pair if p != "both"]
        if single:
            support[i] = single[0]
    return s, support.astype(str)


#: rows that could only bind beyond these path accelerations / squared speeds are dropped
#: (the seidel LP fails on rows with tiny coefficients), and these bounds imposed instead
_U_MAX, _X_MAX = 1e4, 2.5e3


def conditioned(rows: PathRows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows for the LP: coefficients so small that the row cannot bind within
    ``|u| <= _U_MAX, x <= _X_MAX`` are zeroed, and the two bounds on ``u`` and ``x >= 0``
    appended."""
    a, b, c = rows.a.copy(), rows.b.copy(), rows.c.copy()
    reach = np.abs(a) * _U_MAX + np.abs(b) * _X_MAX
    idle = (reach + c <= 0.0) | (reach < 1e-9)
    a[idle], b[idle] = 0.0, 0.0
    c[idle] = np.minimum(c[idle], -1.0)
    n = len(a)
    bound = np.full((n, 1), 1.0 / _U_MAX)
    # and x >= 0: TOPP-RA's one-step LPs leave the squared speed free below, and the seidel
    # solver wandered there (a 30 deg turn: the least x at s = 3.16 s came out at -2.1, with
    # u = 52, and in the backward pass as NaN, so TOPP-RA reported no parametrization)
    a = np.hstack([a, bound, -bound, np.zeros((n, 1))])
    b = np.hstack([b, np.zeros((n, 2)), -np.ones((n, 1))])
    c = np.hstack([c, -np.ones((n, 2)), np.zeros((n, 1))])
    return a, b, c


def preload() -> None:
    """Import TOPP-RA now (with the SciPy modules it loads: about 1 s), not in the first
    retiming: :class:`planner.api.Planner` calls it, so that a service worker pays it while
    starting instead of in its first answer (which took 1.3 s in the retiming instead of
    0.3 s)."""
    import toppra  # noqa: F401
    import toppra.algorithm  # noqa: F401
    from toppra import constraint  # noqa: F401
    from toppra.interpolator import AbstractGeometricPath  # noqa: F401


def toppra_profile(rows: PathRows) -> tuple[np.ndarray, np.ndarray]:
    """Path speeds (N+1,) of the time-optimal rest-to-rest profile under ``rows``, and the
    controllable sets (N+1, 2) of squared speeds (bounds from which rest at the end is still
    reachable)."""
    import toppra
    import toppra.algorithm as algo
    from toppra import constraint
    from toppra.interpolator import AbstractGeometricPath

    toppra.setup_logging("ERROR")
    logging.getLogger("toppra").setLevel(logging.ERROR)
    s = rows.s
    a, b, c = conditioned(rows)

    class _Rows(constraint.LinearConstraint):
        def __init__(self) -> None:
            super().__init__()
            self.identical = True
            self.set_discretization_type(constraint.DiscretizationType.Interpolation)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            if len(gridpoints) != len(s) or not np.allclose(gridpoints, s):
                raise ValueError("grid mismatch")
            m = a.shape[1]
            return constraint.canlinear_colloc_to_interpolate(
                a, b, c, np.eye(m), np.zeros(m), None, None, gridpoints, identical=True)

    class _Interval(AbstractGeometricPath):
        # the rows carry the path; TOPP-RA only needs its interval here
        @property
        def dof(self):
            return 1

        @property
        def path_interval(self):
            return np.array([s[0], s[-1]])

        def __call__(self, path_positions, order=0):
            return np.zeros((np.size(path_positions), 1))

    inst = algo.TOPPRA([_Rows()], _Interval(), gridpoints=s, solver_wrapper="seidel",
                       parametrizer="ParametrizeConstAccel")
    _, sd, _, controllable = inst.compute_parameterization(0.0, 0.0, return_data=True)
    if sd is None or np.any(~np.isfinite(sd)):
        raise RetimeFailed("TOPP-RA found no parametrization of the path within the limits",
                           limit="path", where="toppra")
    return np.maximum(np.asarray(sd, float), 0.0), np.asarray(controllable, float)


@dataclass
class Parametrization:
    """One TOPP-RA solution.

    Attributes
    ----------
    law
        The time law (:class:`PiecewiseLaw` on the grid).
    rows
        The constraint rows of the grid.
    sd
        (N+1,) path speeds at the grid.
    controllable
        (N+1, 2) TOPP-RA's controllable sets of ``s'^2``: the forward pass takes the
        largest ``s'^2`` at each stage that its own limits and this set allow.
    """

    law: PiecewiseLaw
    rows: PathRows
    sd: np.ndarray
    controllable: np.ndarray


def parametrize(kin: RobotKinematics, idm: InverseDynamics, path: Segment, *, safety: float = 0.97,
                grid_step: float = 0.02, fri_margin: float | None = None,
                max_path_speed: float = 4.0, acceleration_safety: float | None = None,
                terms: PathTerms | None = None,
                grid: tuple[np.ndarray, np.ndarray] | None = None) -> Parametrization:
    """TOPP-RA on a path (steps 1-3 of the module docstring); ``safety``,
    ``acceleration_safety`` and ``terms`` (of this path on its grid) as in
    :func:`planner.timing.constraints.path_rows`; ``grid`` the path points and supports
    (:func:`path_grid` of ``grid_step`` when None)."""
    s, support = path_grid(path, grid_step) if grid is None else grid
    if terms is None:
        terms = path_terms(kin, idm, path, s, support)
    opts = dict(safety=safety, acceleration_safety=acceleration_safety, fri_margin=fri_margin,
                max_path_speed=max_path_speed, terms=terms)
    rows = path_rows(kin, idm, path, s, support, **opts)
    sd, _ = toppra_profile(rows)
    rows = path_rows(kin, idm, path, s, support, x_ref=sd**2, **opts)
    sd, controllable = toppra_profile(rows)
    return Parametrization(from_grid(s, sd), rows, sd, controllable)
