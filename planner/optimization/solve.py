"""Solving a transcribed step: Ipopt, warm starts, a time limit (fatrop: see :func:`check_solver`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from planner.errors import PlannerError
from planner.optimization.transcription import StepProblem

__all__ = ["SolverResult", "SolverUnavailable", "solve", "SOLVERS"]

#: solvers a request may name (CONTRACT), and those this OCP can use
SOLVERS = ("ipopt", "fatrop")


class SolverUnavailable(PlannerError):
    """A solver the request names cannot solve the step OCP; ``details['field']`` is
    ``options.solver``."""

    code = "invalid_request"


def check_solver(name: str) -> None:
    """Raise :class:`SolverUnavailable` unless ``name`` can solve the step OCP.

    fatrop cannot: CasADi's interface detects its stage structure from the NLP itself, so it
    needs the variables laid out stage by stage (this NLP groups them by kind) and takes
    neither the assembled constraint Jacobian nor the Gauss-Newton Hessian, which would leave it
    the exact Hessian of the 27-body dynamics expanded over every knot. Measured: its structure
    detection rejects the NLP after about 70 s and 3 GB of expansion, so the request is refused
    at once instead.
    """
    if name == "ipopt":
        return
    if name == "fatrop":
        raise SolverUnavailable(
            "options.solver: 'fatrop' cannot solve the step OCP here (CasADi's fatrop interface "
            "needs the variables stage by stage and takes neither the planner's constraint "
            "Jacobian nor its Gauss-Newton Hessian); use 'ipopt'", field="options.solver", value=name)
    raise SolverUnavailable(f"options.solver: unknown solver '{name}' (ipopt)", field="options.solver", value=name)


@dataclass
class SolverResult:
    """Outcome of one solve.

    Attributes
    ----------
    name, status, success
        Solver name, its return status, whether it converged.
    iterations, solve_time_s, objective
        Iteration count, wall time [s], final cost.
    w, lam_g
        Primal solution and constraint multipliers (for warm starts).
    max_violation
        Largest constraint violation of the returned point (in the constraint's units).
    worst
        Label of the most violated constraint row.
    """

    name: str
    status: str
    success: bool
    iterations: int
    solve_time_s: float
    objective: float
    w: np.ndarray
    lam_g: np.ndarray
    max_violation: float
    worst: str
    g: np.ndarray | None = field(default=None, repr=False)
    stats: dict = field(default_factory=dict, repr=False)


def _solver(problem: StepProblem, name: str, time_limit_s: float | None, max_iter: int, warm: bool,
            hessian: str = "gauss-newton"):
    """The solver instance of the problem's structure (built once per structure and options)."""
    structure = problem.structure
    key = (name, time_limit_s, max_iter, warm, hessian)
    cache = structure._solvers
    if key in cache:
        return cache[key]
    if name == "ipopt":
        ipopt = {
            "print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-4,
            "acceptable_tol": 1e-3, "acceptable_iter": 3,
            "mu_strategy": "adaptive", "constr_viol_tol": 1e-6,
        }
        if hessian == "limited-memory":
            ipopt["hessian_approximation"] = "limited-memory"
        if time_limit_s is not None:
            ipopt["max_wall_time"] = float(time_limit_s)
        if warm:
            ipopt.update({"warm_start_init_point": "yes", "mu_init": 1e-4,
                          "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6})
        # the constraint Jacobian comes from the per-point Jacobians (compiled functions have
        # no derivatives of their own, so no multipliers w.r.t. the parameters either)
        opts = {"ipopt": ipopt, "print_time": False, "record_time": True,
                "jac_g": structure.jacobian_function(), "calc_lam_p": False, "calc_lam_x": False,
                "no_nlp_grad": True}
        if hessian == "gauss-newton":
            opts["hess_lag"] = structure.gauss_newton_hessian()
        solver = ca.nlpsol("step", "ipopt", structure.nlp, opts)
    else:
        raise ValueError(f"unknown solver '{name}' (ipopt, fatrop)")
    if len(cache) >= 6:
        cache.pop(next(iter(cache)))
    cache[key] = solver
    return solver


def solve(
    problem: StepProblem,
    solver: Literal["ipopt", "fatrop"] = "ipopt",
    warm_start: SolverResult | None = None,
    time_limit_s: float | None = None,
    max_iter: int = 400,
    hessian: Literal["gauss-newton", "limited-memory", "exact"] = "gauss-newton",
) -> SolverResult:
    """Solve a step problem.

    Parameters
    ----------
    problem
        The transcribed step.
    solver
        ``ipopt`` (``fatrop`` raises :class:`SolverUnavailable`, see :func:`check_solver`).
    warm_start
        A previous result of a problem of the same shape (primal and dual start).
    time_limit_s
        Wall-time limit of the solver [s].
    max_iter
        Iteration limit.
    hessian
        ``gauss-newton`` (default, from the cost's residuals), ``limited-memory`` (L-BFGS) or
        ``exact`` (CasADi's, slow).

    Returns
    -------
    SolverResult
        Also when the solver fails; ``success`` says whether it converged.
    """
    check_solver(solver)
    warm = warm_start is not None and len(warm_start.w) == len(problem.x0)
    s = _solver(problem, solver, time_limit_s, max_iter, warm and solver == "ipopt", hessian)
    x0 = np.clip(warm_start.w, problem.lbx, problem.ubx) if warm else problem.x0
    args = dict(x0=x0, p=problem.p, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg)
    if warm and solver == "ipopt":
        args["lam_g0"] = warm_start.lam_g
    t0 = time.perf_counter()
    out = s(**args)
    wall = time.perf_counter() - t0
    st = s.stats()
    w = np.asarray(out["x"]).ravel()
    gv = np.asarray(out["g"]).ravel()
    viol = np.maximum(problem.lbg - gv, gv - problem.ubg)
    viol = np.maximum(viol, 0.0)
    worst = int(np.argmax(viol)) if viol.size else 0
    return SolverResult(
        name=solver,
        status=str(st.get("return_status", "")),
        success=bool(st.get("success", False)),
        iterations=int(st.get("iter_count", -1)),
        solve_time_s=wall,
        objective=float(out["f"]),
        w=w,
        lam_g=np.asarray(out["lam_g"]).ravel(),
        max_violation=float(viol.max()) if viol.size else 0.0,
        worst=problem.row_label(worst) if viol.size else "",
        g=gv,
        stats=st,
    )
