"""Solving a transcribed step: Ipopt (default) or fatrop, warm starts, a time limit.

fatrop solves the same NLP in its stage-wise form (:mod:`planner.optimization.fatrop_form`)
with the same derivatives (the assembled constraint Jacobian, the Gauss-Newton Hessian); its
result is mapped back to the planner's variables and rows, so everything after the solve
(the violation check, the dense check, warm starts) is the same for both.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from planner.errors import ErrorCode, PlannerError
from planner.optimization.fatrop_form import fatrop_form
from planner.optimization.runtime import tune_process
from planner.optimization.transcription import StepProblem

__all__ = ["SolverResult", "SolverUnavailable", "solve", "SOLVERS"]

#: solvers a request may name (CONTRACT), and those this OCP can use
SOLVERS = ("ipopt", "fatrop")

#: a left-out row violated by more than this at a solution is brought back (Ipopt's
#: ``constr_viol_tol``)
_VIOLATION_TOL = 1e-6

#: fatrop's return codes in Ipopt's words (the planner reads Ipopt's statuses)
_FATROP_STATUS = {"0": "Solve_Succeeded"}


class SolverUnavailable(PlannerError):
    """A solver the request names cannot solve the step OCP; ``details['field']`` is
    ``options.solver``."""

    code = ErrorCode.INVALID_REQUEST


def check_solver(name: str, objective: str = "track") -> None:
    """Raise :class:`SolverUnavailable` unless ``name`` can solve a step OCP with ``objective``.

    fatrop serves the ``track`` objective only: the ``fri_range`` objective's min-max
    variable couples every stage, which fatrop's stage-wise structure cannot hold.
    """
    if name == "ipopt":
        return
    if name == "fatrop":
        if objective != "track":
            raise SolverUnavailable(
                f"options.solver: 'fatrop' solves the 'track' objective only (this step asks for "
                f"'{objective}', whose FRI-range variable couples every stage); use 'ipopt'",
                field="options.solver", value=name)
        return
    raise SolverUnavailable(f"options.solver: unknown solver '{name}' (ipopt, fatrop)", field="options.solver", value=name)


@dataclass
class SolverResult:
    """Outcome of one solve.

    Attributes
    ----------
    name, status, success
        Solver name, its return status, whether it converged.
    iterations, solve_time_s, objective
        Iteration count, wall time [s] (the solver's calls and the screening's evaluations;
        not building a solver instance), final cost. With screening rounds: their sum.
    w, lam_g
        Primal solution and constraint multipliers (for warm starts).
    max_violation
        Largest constraint violation of the returned point (in the constraint's units).
    worst
        Label of the most violated constraint row.
    g
        Constraint values of the returned point, every row of the structure (evaluated at
        the point: also the rows the solver did not see, which carry multiplier 0).
    stats
        The solver's statistics (of the last part, with screening rounds), with ``n_rows``
        (rows given to the solver), ``build_s`` (time building solver instances) and, after
        screening rounds, ``screen_rounds`` and ``iter_count`` and the ``t_wall_*`` times
        summed over the parts.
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


def bounded_rows(problem: StepProblem) -> np.ndarray:
    """Rows of the problem's constraints with a finite bound (the others -- the gap rows of a
    standing foot, a foot in the air's contact rows, the separating plane when it is off --
    constrain nothing in this step)."""
    return np.flatnonzero(~(np.isneginf(problem.lbg) & np.isposinf(problem.ubg)))


#: row groups a solve may leave out where its start is far inside their bounds: limits that
#: are rarely near their bounds in a step (a joint-angle row that starts well inside its
#: bound stays there, and the forces stay below half of ``force_max``), a third of the rows.
#: Not the actuator accelerations: the first solutions of longer steps cross many of them,
#: and bringing them back costs more iterations than leaving them out saves
#: (docs/benchmarks.md, "Tuning")
SCREENED_GROUPS = ("joint_limits", "force")
#: rounds that bring back only the crossed left-out rows and those near their bounds; the
#: round after them brings back every row
_SCREEN_ROUNDS = 2


def _room(problem: StepProblem, gv: np.ndarray) -> np.ndarray:
    """How far each row is inside its bounds at the constraint values ``gv`` (negative:
    violated): two-sided rows as a fraction of their half width, one-sided rows in their
    units (joint angles [rad])."""
    lb, ub = problem.lbg, problem.ubg
    room = np.minimum(gv - lb, ub - gv)
    two = np.isfinite(lb) & np.isfinite(ub) & (ub > lb)
    half = np.where(two, 0.5 * (ub - lb), 1.0)
    return np.where(two, room / half, room)


def _screenable(problem: StepProblem) -> np.ndarray:
    """Rows of :data:`SCREENED_GROUPS` (joint-limit rows: the angle ones, not the singularity
    rows [m])."""
    s = problem.structure
    out = np.isin(s.row_group, [g for g in SCREENED_GROUPS if g != "joint_limits"])
    if "joint_limits" in SCREENED_GROUPS:
        lim = s.row_group == "joint_limits"
        out[lim] = s.knots.angle_rows[s.row_sub[lim]] > 0
    return out


def screened_rows(problem: StepProblem, x: np.ndarray, slack: float | None) -> np.ndarray:
    """The bounded rows (:func:`bounded_rows`) the solver needs from the start ``x``: without
    the rows of :data:`SCREENED_GROUPS` that are more than ``slack`` inside their bounds at
    ``x`` (:func:`_room`: joint angles [rad], forces [fraction of ``force_max``]; the
    singularity rows [m] are always kept). ``slack`` None: every bounded row.

    A left-out row constrains nothing while it stays inside its bound; :func:`solve` checks
    every row at the solution and brings back the ones that are not.
    """
    rows = bounded_rows(problem)
    if slack is None:
        return rows
    room = _room(problem, problem.structure.constraint_values(x, problem.p))
    return rows[~(_screenable(problem)[rows] & (room[rows] > slack))]


def _to_rows(n: int, index: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Values of the solver's rows ``index`` placed among the structure's ``n`` rows (0 elsewhere)."""
    out = np.zeros(n)
    out[index] = values
    return out


def _row_subset(structure, rows: np.ndarray) -> tuple[dict, ca.Function, ca.Function]:
    """The structure's NLP with only ``rows`` of its constraints, with their Jacobian and the
    Gauss-Newton Hessian (which does not depend on the constraints)."""
    x, p = structure.nlp["x"], structure.nlp["p"]
    sel = rows.tolist()
    xs, ps = ca.MX.sym("x", x.sparsity()), ca.MX.sym("p", p.sparsity())
    g, jac = structure.jacobian_function()(xs, ps)
    jac_fn = ca.Function("nlp_jac_g", [xs, ps], [g[sel], jac[sel, :]], ["x", "p"], ["g", "jac_g_x"])
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", len(sel))
    hess = structure.gauss_newton_hessian()(xs, ps, lam_f, ca.MX(structure.n_g, 1))
    hess_fn = ca.Function("nlp_hess_l", [xs, ps, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"],
                          ["triu_hess_gamma_x_x"])
    return dict(structure.nlp, g=structure.nlp["g"][sel]), jac_fn, hess_fn


#: solver instances kept per structure (least recently used dropped first): an Ipopt instance
#: takes about 10 ms and 1 MB to build, a fatrop one 0.4-0.7 s
_CACHE_SIZE = 12


def _solver(problem: StepProblem, name: str, time_limit_s: float | None, max_iter: int, warm: bool,
            hessian: str = "gauss-newton", from_guess: bool = True, rows: np.ndarray | None = None,
            cache: bool = True):
    """The solver instance of the problem's structure (built once per structure, options and,
    for Ipopt, set of ``rows``; kept unless ``cache`` is False)."""
    structure = problem.structure
    from_oracle = name == "ipopt" and from_guess and not warm  # (fatrop's options do not depend on it)
    key = (name, time_limit_s, max_iter, warm, hessian, from_oracle, None if rows is None else rows.tobytes())
    kept = structure._solvers
    if key in kept:
        kept[key] = kept.pop(key)  # most recently used last
        return kept[key]
    tune_process()  # (once per process: glibc keeps freed memory, one BLAS thread)
    if name == "ipopt":
        ipopt = {
            "print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-4,
            "mu_strategy": "adaptive", "constr_viol_tol": 1e-6,
            # stop at the first iterate that holds every row to 1e-6 with an optimality error
            # below 1e-2 and a cost that changed by less than 1e-4 (relative to max(1, |cost|)):
            # the last iterations to tol barely move the cost and take a tenth to a quarter
            # of the iterations (docs/benchmarks.md, "Tuning")
            "acceptable_tol": 1e-2, "acceptable_iter": 1, "acceptable_constr_viol_tol": 1e-6,
            "acceptable_obj_change_tol": 1e-4,
        }
        if hessian == "limited-memory":
            ipopt["hessian_approximation"] = "limited-memory"
        if time_limit_s is not None:
            ipopt["max_wall_time"] = float(time_limit_s)
        if from_oracle:
            # from an initial guess, the quality-function barrier rule: fewer iterations than
            # LOQO's (itself faster than the default rule) on every step kind measured
            # (docs/benchmarks.md, "Tuning"). From a previous solution the default rule (with
            # multipliers) is as good as either
            ipopt["mu_oracle"] = "quality-function"
        if warm:
            ipopt.update({"warm_start_init_point": "yes", "mu_init": 1e-4,
                          "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6})
        # the constraint Jacobian comes from the per-point Jacobians (compiled functions have
        # no derivatives of their own, so no multipliers w.r.t. the parameters either)
        # only the rows with a bound: an unbounded row still costs Ipopt a row and a slack in
        # every factorisation (a straight step: 8.2k -> 6.3k rows, 45 -> 37 ms per iteration)
        nlp, jac_fn, hess_fn = _row_subset(structure, rows)
        opts = {"ipopt": ipopt, "print_time": False, "record_time": True,
                "jac_g": jac_fn, "calc_lam_p": False, "calc_lam_x": False, "no_nlp_grad": True}
        if hessian == "gauss-newton":
            opts["hess_lag"] = hess_fn
        solver = ca.nlpsol("step", "ipopt", nlp, opts)
    elif name == "fatrop":
        form = fatrop_form(structure)
        # CasADi's fatrop interface passes no initial multipliers (primal warm starts only);
        # a small initial barrier parameter: straight 0.3 m cold 45 -> 39 iterations, from the
        # previous solution of a 5 cm shorter step 84 -> 38
        fatrop = {"print_level": 0, "max_iter": max_iter, "tol": 1e-4, "mu_init": 1e-3}
        solver = ca.nlpsol("step_fatrop", "fatrop", form.nlp, {
            "structure_detection": "manual", "N": form.N, "nx": form.nx, "nu": form.nu, "ng": form.ng,
            "fatrop": fatrop, "print_time": False, "record_time": True})
    else:
        raise ValueError(f"unknown solver '{name}' (ipopt, fatrop)")
    if cache:
        if len(kept) >= _CACHE_SIZE:
            kept.pop(next(iter(kept)))
        kept[key] = solver
    return solver


#: default ``give_up`` of :func:`solve`: no feasible step of the benchmarks and sweeps needed
#: more than 77 iterations from a guess
GIVE_UP = (120, 0.05)


def solve(
    problem: StepProblem,
    solver: Literal["ipopt", "fatrop"] = "ipopt",
    warm_start: SolverResult | None = None,
    time_limit_s: float | None = None,
    max_iter: int = 400,
    hessian: Literal["gauss-newton", "limited-memory", "exact"] = "gauss-newton",
    from_guess: bool = True,
    screen: bool = True,
    give_up: tuple[int, float] | None = GIVE_UP,
) -> SolverResult:
    """Solve a step problem.

    Parameters
    ----------
    problem
        The transcribed step.
    solver
        ``ipopt`` or ``fatrop`` (``track`` objective only, see :func:`check_solver`).
    warm_start
        A previous result of a problem of the same shape (primal and, for Ipopt, dual start).
    time_limit_s
        Wall-time limit of the solver [s], shared by the screening rounds (the first part
        has all of it; a round after it what is left). fatrop (through CasADi) cannot be
        interrupted: a fatrop solve that took longer without converging is reported as
        ``Maximum_WallTime_Exceeded``.
    max_iter
        Iteration limit.
    hessian
        ``gauss-newton`` (default, from the cost's residuals), ``limited-memory`` (L-BFGS) or
        ``exact`` (CasADi's, slow).
    from_guess
        Whether ``problem.x0`` is an initial guess rather than a previous solution (without
        ``warm_start``): it picks Ipopt's barrier rule (the quality-function rule from a
        guess, the default from a solution).
    screen
        Leave out the rows far inside their bounds at the start (Ipopt, with the problem's
        ``options.screen_slack``; :func:`screened_rows`); if one of them is violated at the
        solution, the solve goes on from there with those rows and the ones close to their
        bounds, and after two such rounds with every row (``stats["screen_rounds"]`` records
        the earlier parts; iterations and time are the sum).
    give_up
        ``(iterations, violation)``: an Ipopt solve that has not converged after this many
        iterations and still violates a row by more than ``violation`` (in the row's units:
        m, rad, or a fraction of the force limit) stops there, unsuccessful, with
        ``stats["gave_up"]`` (a step out of reach: a 3 m straight step is 0.85 m short of
        its actuator lengths then); a solve closer to feasible goes on to ``max_iter`` from
        where it is. None: never.

    Returns
    -------
    SolverResult
        Also when the solver fails; ``success`` says whether it converged.
    """
    check_solver(solver, problem.options.objective)
    # multipliers of another structure (other rows, e.g. more midpoint rows) do not apply
    warm = (warm_start is not None and len(warm_start.w) == len(problem.x0)
            and len(warm_start.lam_g) == len(problem.lbg))
    x0 = np.clip(warm_start.w, problem.lbx, problem.ubx) if warm else problem.x0
    if solver != "ipopt":
        return _solve_rows(problem, solver, None, warm_start if warm else None, x0, time_limit_s, max_iter,
                           hessian, from_guess)
    slack = problem.options.screen_slack if screen else None
    bounded = bounded_rows(problem)
    t_screen = time.perf_counter()
    rows = screened_rows(problem, x0, slack)
    t_screen = time.perf_counter() - t_screen
    first = max_iter if give_up is None else min(max_iter, give_up[0])
    result = _solve_rows(problem, solver, rows, warm_start if warm else None, x0, time_limit_s, first,
                         hessian, from_guess)
    parts = [result]
    if first < max_iter and not result.success and result.iterations >= first:
        if result.max_violation > give_up[1]:
            result.stats["gave_up"] = True
            result.status = "Maximum_Iterations_Exceeded"
        else:  # near enough to feasible: go on from here (with the multipliers)
            spent = result.solve_time_s + t_screen
            result = _solve_rows(problem, solver, rows, result, np.clip(result.w, problem.lbx, problem.ubx),
                                 None if time_limit_s is None else time_limit_s - spent, max_iter - first,
                                 hessian, False, cache=False)
            parts.append(result)
    rounds: list[dict] = []
    while len(rows) < len(bounded) and not result.stats.get("gave_up"):
        left_out = np.setdiff1d(bounded, rows)
        g = result.g[left_out]
        crossed = (problem.lbg[left_out] - g > _VIOLATION_TOL) | (g - problem.ubg[left_out] > _VIOLATION_TOL)
        if not crossed.any():
            break
        spent = sum(r.solve_time_s for r in parts) + t_screen
        rounds.append(dict(rows=len(rows), iterations=result.iterations, violated=int(crossed.sum())))
        total = sum(max(r.iterations, 0) for r in parts)
        if total >= max_iter or (time_limit_s is not None and spent >= time_limit_s):
            # out of iterations or time with a left-out row crossed: not a solution
            result.success = False
            result.status = ("Maximum_Iterations_Exceeded" if total >= max_iter else "Maximum_WallTime_Exceeded")
            break
        # go on from this solution with the crossed rows and those near their bounds (with
        # every row after _SCREEN_ROUNDS such rounds)
        near = crossed | (_room(problem, result.g)[left_out] < 0.5 * slack)
        rows = np.union1d(rows, left_out[near] if len(rounds) <= _SCREEN_ROUNDS else left_out)
        result = _solve_rows(problem, solver, rows, result, np.clip(result.w, problem.lbx, problem.ubx),
                             None if time_limit_s is None else time_limit_s - spent, max_iter - total, hessian,
                             False, cache=False)
        parts.append(result)
    if len(parts) > 1:
        result.iterations = sum(max(r.iterations, 0) for r in parts)
        summed = {k: sum(float(r.stats.get(k, 0.0)) for r in parts)
                  for k in result.stats if k.startswith("t_wall_") or k in ("iter_count", "build_s")}
        result.stats.update(summed, screen_rounds=rounds)
    elif rounds:
        result.stats["screen_rounds"] = rounds
    result.solve_time_s = sum(r.solve_time_s for r in parts) + t_screen
    return result


def _solve_rows(problem: StepProblem, solver: str, rows: np.ndarray | None, warm_start: SolverResult | None,
                x0: np.ndarray, time_limit_s: float | None, max_iter: int, hessian: str,
                from_guess: bool, cache: bool = True) -> SolverResult:
    """One solve from ``x0`` (with ``warm_start``'s multipliers, if given) that gives Ipopt
    the constraint ``rows`` only; the result has every row, evaluated at the solution."""
    warm = warm_start is not None
    t_build = time.perf_counter()
    s = _solver(problem, solver, time_limit_s, max_iter, warm and solver == "ipopt", hessian, from_guess, rows,
                cache=cache)
    t0 = time.perf_counter()
    build_s = t0 - t_build
    if solver == "fatrop":
        form = fatrop_form(problem.structure)
        bounds = form.bounds(problem)
        args = dict(x0=np.clip(x0[: form.n_w], bounds["lbx"], bounds["ubx"]), p=problem.p, **bounds)
    else:
        args = dict(x0=x0, p=problem.p, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg[rows],
                    ubg=problem.ubg[rows])
        if warm:
            args["lam_g0"] = warm_start.lam_g[rows]
    t_solver = time.perf_counter()
    out = s(**args)
    wall = time.perf_counter() - t_solver
    st = s.stats()
    w = np.asarray(out["x"]).ravel()
    gv = np.asarray(out["g"]).ravel()
    lam_g = np.asarray(out["lam_g"]).ravel()
    status = str(st.get("return_status", ""))
    if rows is not None:  # back to every row: the rows Ipopt did not see carry no multiplier
        lam_g = _to_rows(len(problem.lbg), rows, lam_g)
        g_seen = gv
        gv = problem.structure.constraint_values(w, problem.p)  # every row, the unseen ones too
        st = dict(st, g_seen_mismatch=float(np.max(np.abs(gv[rows] - g_seen), initial=0.0)))
    if solver == "fatrop":  # back to the planner's variables (r = 0) and rows
        w = np.concatenate([w, [0.0]])
        gv, lam_g = _to_rows(len(problem.lbg), form.perm, gv), _to_rows(len(problem.lbg), form.perm, lam_g)
        status = _FATROP_STATUS.get(status, f"fatrop_return_{status}")
        if status != "Solve_Succeeded" and int(st.get("iter_count", -1)) >= max_iter:
            status = "Maximum_Iterations_Exceeded"  # (fatrop returns 1 then)
        if time_limit_s is not None and wall > time_limit_s and status != "Solve_Succeeded":
            status = "Maximum_WallTime_Exceeded"
    viol = np.maximum(problem.lbg - gv, gv - problem.ubg)
    viol = np.maximum(viol, 0.0)
    worst = int(np.argmax(viol)) if viol.size else 0
    st = dict(st, n_rows=len(problem.lbg) if rows is None else len(rows), build_s=build_s)
    return SolverResult(
        name=solver,
        status=status,
        success=bool(st.get("success", False)),
        iterations=int(st.get("iter_count", -1)),
        solve_time_s=time.perf_counter() - t0,
        objective=float(out["f"]),
        w=w,
        lam_g=lam_g,
        max_violation=float(viol.max()) if viol.size else 0.0,
        worst=problem.row_label(worst) if viol.size else "",
        g=gv,
        stats=st,
    )
