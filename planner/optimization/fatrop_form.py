"""The step NLP in the stage-wise form fatrop solves, with the planner's own derivatives.

fatrop (through CasADi's ``nlpsol`` plugin, structure given by hand) wants an optimal-control
problem: per stage ``k`` the states ``x_k`` then the controls ``u_k``; per stage the gap rows
``x_k+1 - F(x_k, u_k)`` first (coefficient exactly +1 on ``x_k+1``), then the stage's path
rows, which depend on ``x_k, u_k`` only; a Lagrangian Hessian that is block diagonal by
stage. The planner's NLP (:class:`planner.optimization.transcription.OcpStructure`) already
orders its variables that way (``x_k`` = the 54 platform coordinates and derivatives,
``u_k`` = scaled forces, wrenches, separating plane and jerk); here

- the rows are permuted stage by stage (each midpoint row belongs to the stage of its
  interval), and the FRI-range variable ``r`` (the last one, coupling every stage) is fixed at
  zero, so fatrop serves the ``track`` objective only;
- the derivatives are the planner's: the constraint function carries the assembled
  Jacobian of the per-point Jacobians as its CasADi ``custom_jacobian``, and that Jacobian in
  turn declares a zero derivative, so the Hessian CasADi derives for fatrop is the
  Gauss-Newton one (the cost's residuals are linear; the constraints' curvature is left out,
  as for Ipopt). Without this fatrop would take CasADi's exact Hessian of the 27-body
  dynamics at every knot (minutes of expansion).

A standing foot's gap rows, free in the planner's NLP (its states are fixed by bounds at
every knot), are equalities here and define its states (:meth:`FatropForm.bounds`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.optimization.transcription import NK, NX, STAGE, OcpStructure, StepProblem

__all__ = ["FatropForm", "fatrop_form"]

#: function options that make CasADi differentiate a function through its custom Jacobian only
_JACOBIAN_ONLY = {"enable_forward": False, "enable_reverse": False, "enable_fd": False, "never_inline": True}


@dataclass
class FatropForm:
    """The stage-wise NLP of one structure and what maps the planner's vectors onto it.

    Attributes
    ----------
    nlp
        ``{"x", "p", "f", "g"}`` for ``nlpsol(..., "fatrop", ...)``.
    perm
        Row permutation: fatrop's row ``i`` is the planner's row ``perm[i]``.
    n_w
        Number of variables (the planner's, less ``r``).
    N, nx, nu, ng
        fatrop's structure options.
    """

    nlp: dict
    perm: np.ndarray
    n_w: int
    N: int
    nx: list[int]
    nu: list[int]
    ng: list[int]

    def bounds(self, problem: StepProblem) -> dict[str, np.ndarray]:
        """``lbx, ubx, lbg, ubg`` of a problem in this form.

        The planner leaves the gap rows of a standing foot free (its states are fixed by
        bounds at both knots, its jerk at zero: Ipopt takes fixed variables as parameters,
        and the rows would repeat the bounds). fatrop takes every gap row as an equality
        that defines the next state, so here those rows are equalities and the states they
        define are free instead: the same feasible set (the constant-jerk gap is exact)."""
        s = problem.structure
        lbx, ubx = problem.lbx[: self.n_w].copy(), problem.ubx[: self.n_w].copy()
        lbg, ubg = problem.lbg.copy(), problem.ubg.copy()
        gap = np.flatnonzero(s.row_group == "gap")
        free = gap[np.isinf(lbg[gap]) & np.isinf(ubg[gap])]
        lbg[free] = ubg[free] = 0.0
        defined = (s.row_point[free] + 1) * STAGE + s.row_sub[free]
        lbx[defined], ubx[defined] = -np.inf, np.inf
        return {"lbx": lbx, "ubx": ubx, "lbg": lbg[self.perm], "ubg": ubg[self.perm]}


def _stage_rows(s: OcpStructure) -> tuple[np.ndarray, list[int]]:
    """Row permutation and path rows per stage."""
    n = s.n_int
    stage = np.where(s.row_point <= n, s.row_point, s.row_point - (n + 1))
    gap = s.row_group == "gap"
    order, ng = [], []
    for k in range(n + 1):
        gap_k = np.flatnonzero(gap & (stage == k))
        path_k = np.flatnonzero(~gap & (stage == k))
        order += [gap_k, path_k]
        ng.append(len(path_k))
    perm = np.concatenate(order)
    assert len(perm) == s.n_g and len(np.unique(perm)) == s.n_g
    return perm, ng


def fatrop_form(s: OcpStructure) -> FatropForm:
    """Build (once per structure, kept on it) the fatrop form of an NLP structure."""
    cached = getattr(s, "_fatrop_form", None)
    if cached is not None:
        return cached
    n = s.n_int
    perm, ng = _stage_rows(s)
    w, p = s.nlp["x"], s.nlp["p"]
    m, n_w, n_p = s.n_g, s.n_w - 1, p.numel()
    wf = ca.MX.sym("w", n_w)
    full = ca.vertcat(wf, ca.MX(0.0))  # r = 0: the "track" objective
    rows = perm.tolist()
    g_inner = ca.Function("centaurob_fatrop_g", [w, p], [s.nlp["g"][rows]])
    jac_inner = ca.Function("centaurob_fatrop_jac", [w, p], [s.jacobian[rows, :n_w]])
    # the cost r^T r with linear residuals r: gradient 2 J_r^T r, Hessian 2 J_r^T J_r (exact)
    res_fn = ca.Function("centaurob_fatrop_res", [w, p], [s.residuals, s.residual_jacobian[:, :n_w]])
    r_val, jr_val = res_fn(full, p)
    f_out = ca.MX.sym("f")
    grad_x, grad_p = ca.MX.sym("gx", 1, n_w), ca.MX.sym("gp", 1, n_p)
    hess = 2 * (jr_val.T @ jr_val)
    f_jac_jac = ca.Function("jac_jac_f", [wf, p, f_out, grad_x, grad_p],
                            [hess, ca.MX(n_w, n_p), ca.MX(n_w, 1), ca.MX(n_p, n_w), ca.MX(n_p, n_p), ca.MX(n_p, 1)],
                            _JACOBIAN_ONLY)
    f_jac = ca.Function("jac_f", [wf, p, f_out], [2 * (r_val.T @ jr_val), ca.MX(1, n_p)],
                        dict(_JACOBIAN_ONLY, custom_jacobian=f_jac_jac))
    f_fn = ca.Function("f", [wf, p], [ca.sumsqr(r_val)], dict(_JACOBIAN_ONLY, custom_jacobian=f_jac))
    g_out = ca.MX.sym("g", m)
    jac_sp = jac_inner.sparsity_out(0)
    jac_x, jac_p = ca.MX.sym("jx", jac_sp), ca.MX.sym("jp", m, n_p)
    # the Jacobian's own derivative: zero (Gauss-Newton), in the blocks CasADi expects
    zero = [ca.MX(a * b, c) for a, b in ((m, n_w), (m, n_p)) for c in (n_w, n_p, m)]
    jac_jac = ca.Function("jac_jac_g", [wf, p, g_out, jac_x, jac_p], zero, _JACOBIAN_ONLY)
    jac = ca.Function("jac_g", [wf, p, g_out], [jac_inner(full, p), ca.MX(m, n_p)],
                      dict(_JACOBIAN_ONLY, custom_jacobian=jac_jac))
    g = ca.Function("g", [wf, p], [g_inner(full, p)], dict(_JACOBIAN_ONLY, custom_jacobian=jac))
    nlp = {"x": wf, "p": p, "f": f_fn(wf, p), "g": g(wf, p)}
    nx = [NX] * (n + 1)
    nu = [STAGE - NX] * n + [NK - NX]
    form = FatropForm(nlp=nlp, perm=perm, n_w=n_w, N=n, nx=nx, nu=nu, ng=ng)
    s._fatrop_form = form
    return form
