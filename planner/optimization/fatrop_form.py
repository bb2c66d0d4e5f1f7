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

Status (docs/optimization.md, "fatrop"): this form is checked (its Jacobian and Hessian are
the planner's, its sparsity fits fatrop's stage blocks: tests/test_transcription.py), but
fatrop 1.1.8 stops at its first iterate on it (primal infeasibility reported as infinite,
also with CasADi's own exact derivatives), so the planner does not offer fatrop yet. A
standing foot is fixed twice over, by its states at every knot and its jerk, which Ipopt
absorbs (fixed variables become parameters) and a Riccati recursion may not.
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
        """``lbx, ubx, lbg, ubg`` of a problem in this form."""
        return {"lbx": problem.lbx[: self.n_w], "ubx": problem.ubx[: self.n_w],
                "lbg": problem.lbg[self.perm], "ubg": problem.ubg[self.perm]}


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
    f_inner = ca.Function("centaurob_fatrop_f", [w, p], [s.nlp["f"]])
    g_out = ca.MX.sym("g", m)
    jac_sp = jac_inner.sparsity_out(0)
    jac_x, jac_p = ca.MX.sym("jx", jac_sp), ca.MX.sym("jp", m, n_p)
    # the Jacobian's own derivative: zero (Gauss-Newton), in the blocks CasADi expects
    zero = [ca.MX(a * b, c) for a, b in ((m, n_w), (m, n_p)) for c in (n_w, n_p, m)]
    jac_jac = ca.Function("jac_jac_g", [wf, p, g_out, jac_x, jac_p], zero, _JACOBIAN_ONLY)
    jac = ca.Function("jac_g", [wf, p, g_out], [jac_inner(full, p), ca.MX(m, n_p)],
                      dict(_JACOBIAN_ONLY, custom_jacobian=jac_jac))
    g = ca.Function("g", [wf, p], [g_inner(full, p)], dict(_JACOBIAN_ONLY, custom_jacobian=jac))
    nlp = {"x": wf, "p": p, "f": f_inner(full, p), "g": g(wf, p)}
    nx = [NX] * (n + 1)
    nu = [STAGE - NX] * n + [NK - NX]
    form = FatropForm(nlp=nlp, perm=perm, n_w=n_w, N=n, nx=nx, nu=nu, ng=ng)
    s._fatrop_form = form
    return form
