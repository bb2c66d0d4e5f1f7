"""Load split in double support: which 12 forces carry the hip (7.4.3).

Both feet stand and the hip moves, so the hip's 6 equations ``A tau = b`` leave a
6-dimensional family of forces (:class:`planner.dynamics.inverse.DoubleSupportSystem`).
Each member loads the two feet differently: ``W_i = c_i - B_i tau`` is the ground wrench on
foot i. Two strategies pick one member per sample:

``source``
    (7.21)-(7.23) as written: the legs' total load on the feet (about the world origin) is
    split by a diagonal matrix ``A_1``; ``a_f1z`` from the distance of the global FRI to the
    two feet's optimal FRIs along x (7.21), clipped to [0, 1]; ``a_m1x, a_m1y`` so that foot
    1's local FRI sits at its optimum (7.22); ``a_f1x = a_f1y = a_m1z = a_f1z`` (7.23).
``qp``
    Least actuator effort ``sum((tau / force_max)^2)`` subject to the hip's dynamics, both
    local FRIs inside their own soles by ``fri_margin``, vertical foot loads ``>= fz_min``,
    horizontal loads inside the friction pyramid ``|f_x|, |f_y| <= mu / sqrt(2) f_z``
    (inscribed in the friction cone), each yaw moment inside its sole rectangle's
    contact-wrench cone (:mod:`planner.stability.wrench_cone`, when the contacts give the
    soles' axes) and ``|tau| <= force_max``. Solved with proxsuite, one
    QP object updated sample by sample, each solve from the equality-constrained guess.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import proxsuite

from planner.dynamics.inverse import DoubleSupportSystem
from planner.errors import ErrorCode, PlannerError
from planner.model import RobotModel
from planner.stability.fri import fri_from_wrench, transport_wrench
from planner.stability.wrench_cone import YAW_ROWS, yaw_rows

__all__ = ["FootContacts", "split_source", "split_qp", "split", "LoadSplitInfeasible"]


class LoadSplitInfeasible(PlannerError):
    """No split satisfies the conditions at some sample; ``details['condition']`` names which."""

    code = ErrorCode.INFEASIBLE


@dataclass(frozen=True)
class FootContacts:
    """Geometry of the two standing feet for a batch of samples.

    Attributes
    ----------
    origin
        (N, 2, 3) foot frame origins [m].
    sole_height
        (N, 2) sole-plane heights [m].
    polygon
        Per foot, (N, k_i, 2) sole polygon in world x-y, counter-clockwise [m].
    target
        (N, 2, 2) optimal FRI of each foot (world x-y) [m].
    foot_mass
        (2,) [kg].
    foot_com
        (N, 2, 3) foot centres of mass [m].
    """

    origin: np.ndarray
    sole_height: np.ndarray
    polygon: tuple[np.ndarray, np.ndarray]
    target: np.ndarray
    foot_mass: np.ndarray
    foot_com: np.ndarray
    #: (N, 2, 3, 3) contact frame of each sole (:func:`planner.terrain.contact_frame` of its
    #: normal), None: level soles (the identity); ``polygon`` and ``target`` are then world
    #: x-y, else their coordinates in the x-y axes of the contact frame
    frame: np.ndarray | None = None
    #: (N, 2, 3) point of each sole plane under the foot origin along the sole's normal [m]
    #: (None: level soles, ``(origin_xy, sole_height)``)
    sole_point: np.ndarray | None = None
    #: (N, 2, 3, 3) each sole's axes (its foot's rotation), (N, 2, 3) the centre of its
    #: rectangle on the sole plane [m] and (2, 2) the rectangles' half side lengths [m]: the
    #: yaw moment's rows (:func:`planner.stability.wrench_cone.yaw_rows`); None: no yaw rows
    sole_axes: np.ndarray | None = None
    rectangle_centre: np.ndarray | None = None
    rectangle_half: np.ndarray | None = None

    @property
    def level(self) -> bool:
        """Whether every sole is level (its contact frame the identity)."""
        return self.frame is None or bool(np.all(np.abs(self.frame - np.eye(3)) <= 1e-12))

    def take(self, rows: np.ndarray) -> FootContacts:
        """The contacts of the samples ``rows``."""
        pick = lambda a: None if a is None else a[rows]
        return FootContacts(self.origin[rows], self.sole_height[rows], (self.polygon[0][rows], self.polygon[1][rows]),
                            self.target[rows], self.foot_mass, self.foot_com[rows], pick(self.frame),
                            pick(self.sole_point), pick(self.sole_axes), pick(self.rectangle_centre),
                            self.rectangle_half)


def _leg_solve(system: DoubleSupportSystem, wrench: np.ndarray) -> np.ndarray:
    """Forces (N, 12) that make the ground wrenches on the feet (N, 2, 6) equal ``wrench``."""
    tau = np.empty((len(wrench), 12))
    for i in range(2):
        cols = slice(6 * i, 6 * i + 6)
        mat = system.B[:, i][:, :, cols]
        tau[:, cols] = np.linalg.solve(mat, (system.c[:, i] - wrench[:, i])[..., None])[..., 0]
    return tau


def split_source(system: DoubleSupportSystem, contacts: FootContacts, gravity: float) -> np.ndarray:
    """The source's load split (7.21)-(7.23).

    Returns
    -------
    numpy.ndarray
        (N, 12) forces [N].
    """
    n = len(system.b)
    zero = np.zeros((n, 3))
    tau0 = np.einsum("nij,nj->ni", np.linalg.pinv(system.A), system.b)  # any consistent split
    w0 = system.ground_wrenches(tau0)
    w_world = np.stack([transport_wrench(w0[:, i], contacts.origin[:, i], zero) for i in range(2)], 1)
    w_sum = w_world.sum(axis=1)
    grav = np.stack([
        np.concatenate([np.tile([0.0, 0.0, -m * gravity], (n, 1)),
                        np.cross(contacts.foot_com[:, i], [0.0, 0.0, -m * gravity])], axis=1)
        for i, m in enumerate(contacts.foot_mass)
    ], 1)
    load = -w_sum - grav.sum(axis=1)  # legs' total load on the feet, about the world origin
    z_s = contacts.sole_height.mean(axis=1)
    p_sum = fri_from_wrench(w_sum, zero, z_s)
    d1 = np.abs(p_sum[:, 0] - contacts.target[:, 0, 0])
    d2 = np.abs(p_sum[:, 0] - contacts.target[:, 1, 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        af = np.where(d1 + d2 > 1e-12, d2 / (d1 + d2), 0.5)  # (7.21)
    lo = np.minimum(contacts.target[:, 0, 0], contacts.target[:, 1, 0])
    hi = np.maximum(contacts.target[:, 0, 0], contacts.target[:, 1, 0])
    outside = (p_sum[:, 0] < lo) | (p_sum[:, 0] > hi)
    nearer1 = d1 < d2
    af = np.where(outside, np.where(nearer1, 1.0, 0.0), np.clip(af, 0.0, 1.0))
    # (7.22): foot 1's local FRI at its optimum
    fz1 = -(af * load[:, 2]) - grav[:, 0, 2]
    fx1 = -(af * load[:, 0]) - grav[:, 0, 0]
    fy1 = -(af * load[:, 1]) - grav[:, 0, 1]
    t1 = contacts.target[:, 0]
    nx1 = t1[:, 1] * fz1 - z_s * fy1
    ny1 = -t1[:, 0] * fz1 + z_s * fx1
    with np.errstate(invalid="ignore", divide="ignore"):
        amx = np.where(np.abs(load[:, 3]) > 1e-9, -(nx1 + grav[:, 0, 3]) / load[:, 3], af)
        amy = np.where(np.abs(load[:, 4]) > 1e-9, -(ny1 + grav[:, 0, 4]) / load[:, 4], af)
    a1 = np.stack([af, af, af, amx, amy, af], axis=1)  # (7.23)
    w1 = -(a1 * load) - grav[:, 0]
    w2 = w_sum - w1
    wrench = np.stack([transport_wrench(w1, zero, contacts.origin[:, 0]),
                       transport_wrench(w2, zero, contacts.origin[:, 1])], 1)
    return _leg_solve(system, wrench)


def _contact_rows(system: DoubleSupportSystem, contacts: FootContacts, mu: float,
                  fri_margin: float, fz_min: float) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Rows ``r`` with ``r . W_i >= lo`` for both feet at every sample, mapped onto tau:
    returns (C (N, m, 12), l (N, m), labels (m)) with ``C[k] tau >= l[k]``.

    Each foot's rows hold in its contact frame (world axes on level soles): the normal load,
    the friction pyramid along the frame's x and y axes, the local FRI (CoP) inside the sole
    by ``fri_margin`` in the frame's x-y coordinates; then, when ``contacts`` gives the soles'
    axes, the yaw moment's rows on the wrench about the sole rectangle's centre in its axes."""
    n = len(system.b)
    mu_p = mu / np.sqrt(2.0)
    mats, lows, labels = [], [], []
    for i in range(2):
        o = contacts.origin[:, i]
        # normal load, then the friction pyramid (x, y) for each sign, on the local wrench
        fixed = np.array([[0, 0, 1.0, 0, 0, 0], [-1.0, 0, mu_p, 0, 0, 0], [0, -1.0, mu_p, 0, 0, 0],
                          [1.0, 0, mu_p, 0, 0, 0], [0, 1.0, mu_p, 0, 0, 0]])
        poly = contacts.polygon[i]
        edges = np.roll(poly, -1, axis=1) - poly
        inward = np.stack([-edges[..., 1], edges[..., 0]], -1) / np.linalg.norm(edges, axis=-1)[..., None]
        mx, my = inward[..., 0], inward[..., 1]
        if contacts.level:
            rz = o[:, 2] - contacts.sole_height[:, i]
            # the local FRI (moment over vertical force about the sole point under o) inside
            # each edge by fri_margin, multiplied through by the vertical force
            offset = mx * o[:, None, 0] + my * o[:, None, 1] - (np.einsum("nkj,nkj->nk", inward, poly) + fri_margin)
            edge_rows = np.stack([-mx * rz[:, None], -my * rz[:, None], offset, my, -mx, np.zeros_like(mx)], -1)
            r = np.concatenate([np.broadcast_to(fixed, (n, 5, 6)), edge_rows], axis=1)
        else:
            # the same rows on the wrench in the contact frame about the sole point s:
            # W_local = M W, M = [[R^T, 0], [R^T [o - s]x, R^T]]
            rot, s_pt = contacts.frame[:, i], contacts.sole_point[:, i]
            s_t = np.einsum("nji,nj->ni", rot, s_pt)[:, :2]
            offset = mx * s_t[:, None, 0] + my * s_t[:, None, 1] - (np.einsum("nkj,nkj->nk", inward, poly) + fri_margin)
            zero = np.zeros_like(mx)
            local = np.stack([zero, zero, offset, my, -mx, zero], -1)
            r_loc = np.concatenate([np.broadcast_to(fixed, (n, 5, 6)), local], axis=1)
            r = np.einsum("nmj,nja->nma", r_loc, _local_wrench_map(rot, o - s_pt))
        lo = np.concatenate([np.tile([fz_min, 0.0, 0.0, 0.0, 0.0], (n, 1)), np.zeros((n, poly.shape[1]))], 1)
        yaw = contacts.sole_axes is not None
        if yaw:
            rows_yaw = yaw_rows(*contacts.rectangle_half[i], mu_p)
            m6 = _local_wrench_map(contacts.sole_axes[:, i], o - contacts.rectangle_centre[:, i])
            r = np.concatenate([r, np.einsum("mj,nja->nma", rows_yaw, m6)], 1)
            lo = np.concatenate([lo, np.zeros((n, YAW_ROWS))], 1)
        # r . (c - B tau) >= lo  <=>  (-r B) tau >= lo - r . c
        mats.append(-np.einsum("nmj,nja->nma", r, system.B[:, i]))
        lows.append(lo - np.einsum("nmj,nj->nm", r, system.c[:, i]))
        labels += ([f"foot{i + 1} vertical load >= {fz_min:g} N"]
                   + [f"foot{i + 1} friction pyramid (x)", f"foot{i + 1} friction pyramid (y)"] * 2
                   + [f"foot{i + 1} local FRI inside its sole by {fri_margin:g} m"] * poly.shape[1]
                   + [f"foot{i + 1} yaw moment inside its sole's contact-wrench cone"] * (YAW_ROWS if yaw else 0))
    return np.concatenate(mats, 1), np.concatenate(lows, 1), labels


def _local_wrench_map(rot: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(N, 6, 6) ``M`` with ``M [f, n] = [R^T f, R^T (n + d x f)]``: a wrench about a point
    ``o`` (world) taken about ``o - d`` in the axes ``R`` (N, 3, 3); ``d`` (N, 3) [m]."""
    n = len(d)
    dx = np.zeros((n, 3, 3))
    dx[:, 0, 1], dx[:, 0, 2], dx[:, 1, 2] = -d[:, 2], d[:, 1], -d[:, 0]
    dx[:, 1, 0], dx[:, 2, 0], dx[:, 2, 1] = d[:, 2], -d[:, 1], d[:, 0]
    rt = np.swapaxes(rot, 1, 2)
    m6 = np.zeros((n, 6, 6))
    m6[:, :3, :3], m6[:, 3:, 3:], m6[:, 3:, :3] = rt, rt, rt @ dx
    return m6


def split_qp(
    system: DoubleSupportSystem,
    contacts: FootContacts,
    model: RobotModel,
    fri_margin: float | None = None,
    fz_min: float = 10.0,
    eps: float = 1e-9,
) -> np.ndarray:
    """Least-effort load split with proxsuite (see the module docstring).

    Parameters
    ----------
    system, contacts
        Double-support dynamics and foot geometry of N samples.
    model
        Robot description (force_max, friction_mu, fri_margin).
    fri_margin
        Margin of the local FRIs inside their soles [m] (model's when None).
    fz_min
        Smallest vertical load on each foot [N].
    eps
        Solver tolerance.

    Returns
    -------
    numpy.ndarray
        (N, 12) forces [N].

    Raises
    ------
    LoadSplitInfeasible
        Naming the sample and the condition that cannot hold.
    """
    fmax = model.actuator.force_max
    mu = model.limits.friction_mu
    margin = model.limits.fri_margin if fri_margin is None else fri_margin
    n = len(system.b)
    c_rows, lows, labels = _contact_rows(system, contacts, mu, margin, fz_min)
    finite = np.isfinite(system.A).all(axis=(1, 2)) & np.isfinite(system.b).all(axis=1)
    finite &= np.isfinite(c_rows).all(axis=(1, 2)) & np.isfinite(lows).all(axis=1)
    if not finite.all():  # (proxsuite would iterate on NaN to its iteration limit, sample after sample)
        raise ValueError(f"load split: non-finite dynamics or contact data at sample {int(np.argmin(finite))}")
    labels = labels + [f"|force| <= {fmax:g} N"] * 12
    # the QP in the forces over force_max (order 1, the effort's Hessian 2 I): in newtons its
    # Hessian of 2 / force_max^2 (about 1e-6) left the dual residual unable to reach eps on
    # samples where the yaw rows' corners meet: millions of proxsuite iterations for a few samples
    m = lows.shape[1]
    c_rows = np.concatenate([c_rows * fmax, np.broadcast_to(np.eye(12), (n, 12, 12))], axis=1)
    lows = np.concatenate([lows, np.full((n, 12), -1.0)], axis=1)
    u_all = np.concatenate([np.full(m, 1e20), np.full(12, 1.0)])
    a_all = system.A * fmax
    # first without the yaw rows, which slow proxsuite on every sample and bind on some: where
    # that split keeps each yaw moment in its cone it is the split with them (the QP is
    # strictly convex: its one optimum, meeting the further rows, is theirs too); the other
    # samples are solved again with every row
    yaw = np.array(["yaw moment" in lab for lab in labels])
    out = _sequential(a_all, system.b, c_rows[:, ~yaw], lows[:, ~yaw], u_all[~yaw],
                      [lab for lab, y in zip(labels, yaw) if not y], eps)
    if yaw.any():
        again = np.flatnonzero((np.einsum("nmj,nj->nm", c_rows[:, yaw], out) < lows[:, yaw]).any(axis=1))
        if again.size:
            try:
                out[again] = _sequential(a_all[again], system.b[again], c_rows[again], lows[again], u_all, labels, eps)
            except LoadSplitInfeasible as exc:
                k = int(again[exc.details["sample"]])
                raise LoadSplitInfeasible(f"double-support load split infeasible at sample {k}: "
                                          f"{exc.details['condition']} cannot hold",
                                          sample=k, condition=exc.details["condition"]) from None
    return out * fmax


def _sequential(a_all: np.ndarray, b_all: np.ndarray, c_rows: np.ndarray, lows: np.ndarray, u_all: np.ndarray,
                labels: list[str], eps: float) -> np.ndarray:
    """The least-effort scaled forces (N, 12) of N samples: one proxsuite QP updated sample by
    sample (rows ``lows <= c x <= u``, ``a x = b``)."""
    n = len(b_all)
    out = np.empty((n, 12))
    status = np.empty(n, dtype=object)
    qp = None
    for k in range(n):
        # proxsuite needs C-contiguous float arrays (strided views crash the binding)
        c_all = np.ascontiguousarray(c_rows[k])
        l_all = np.ascontiguousarray(lows[k])
        a_k = np.ascontiguousarray(a_all[k])
        b_k = np.ascontiguousarray(b_all[k])
        if qp is None:
            qp = _qp(len(l_all), eps)
            qp.init(2.0 * np.eye(12), np.zeros(12), a_k, b_k, c_all, l_all, u_all)
        else:
            qp.update(A=a_k, b=b_k, C=c_all, l=l_all, u=u_all)
        qp.solve()
        out[k], status[k] = qp.results.x, qp.results.info.status
    bad = ~_solved(status, out, a_all, b_all, c_rows, lows, u_all)
    if bad.any():
        k = int(np.argmax(bad))
        condition = _diagnose(np.ascontiguousarray(a_all[k]), np.ascontiguousarray(b_all[k]),
                              np.ascontiguousarray(c_rows[k]), np.ascontiguousarray(lows[k]), u_all, labels, eps)
        raise LoadSplitInfeasible(f"double-support load split infeasible at sample {k}: {condition} cannot hold",
                                  sample=k, condition=condition)
    return out


#: proxsuite's iteration limit for one sample of the split: a sample whose rows meet at a
#: corner (the yaw rows' signs) may converge slowly in its dual while its forces already hold
#: every row; such an iterate is taken when its rows hold (:func:`_solved`)
SPLIT_MAX_ITER = 50

#: largest violation of the split's rows (in newtons or newton metres) an iterate that hit
#: :data:`SPLIT_MAX_ITER` may have to be taken
SPLIT_ROW_TOLERANCE = 1e-6


#: proxsuite's initial penalty of the inequality rows
SPLIT_MU_IN = 1e-4


def _qp(n_in: int, eps: float):
    qp = proxsuite.proxqp.dense.QP(12, 6, n_in)
    qp.settings.eps_abs = eps
    qp.settings.eps_rel = 0.0
    qp.settings.verbose = False
    qp.settings.max_iter = SPLIT_MAX_ITER
    # (the inequality rows' first penalty: proxsuite's default 1e-1 took 50-70 iterations a
    # sample where the yaw rows bind, 1e-4 takes 8; docs/benchmarks.md, *Tuning*)
    qp.settings.default_mu_in = SPLIT_MU_IN
    # each sample from the equality-constrained guess, not from the previous sample's
    # result: that warm start took thousands of iterations on some samples of a walk
    # (1.2 s instead of 0.05 s for 400 samples, and a less exact result)
    qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
    return qp


def _solved(status: np.ndarray, x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, lo: np.ndarray,
            hi: np.ndarray) -> np.ndarray:
    """(N,) whether each of N proxsuite results (statuses, scaled forces (N, 12); rows of
    shapes (N, 6, 12), (N, 6), (N, m, 12), (N, m), (m,)) is a split: solved, or stopped at its
    iteration limit with its rows holding to :data:`SPLIT_ROW_TOLERANCE`."""
    cx = np.einsum("nmj,nj->nm", c, x)
    viol = np.maximum(np.abs(np.einsum("nmj,nj->nm", a, x) - b).max(axis=1),
                      np.maximum(lo - cx, cx - hi).max(axis=1))
    solved = status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    limit = status == proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED
    return (solved & (viol <= 1e3 * SPLIT_ROW_TOLERANCE)) | (limit & (viol <= SPLIT_ROW_TOLERANCE))


def _diagnose(a: np.ndarray, b: np.ndarray, c_all: np.ndarray, l_all: np.ndarray, u_all: np.ndarray,
              labels_all: list[str], eps: float) -> str:
    """Name the group of conditions (rows ``l_all <= c_all x <= u_all`` labelled
    ``labels_all``, on the scaled forces ``x`` with ``a x = b``) whose removal makes the
    sample feasible."""
    groups = sorted(set(labels_all), key=labels_all.index)  # the force box last
    yaw_groups = {g for g in groups if "yaw moment" in g}
    # the yaw moment's cone narrows with the CoP's distance from the sole centre: a CoP that
    # cannot stay in its sole breaks the yaw rows too, so each group is also tried without them
    for group, also in [(g, set()) for g in groups] + [(g, yaw_groups) for g in groups if g not in yaw_groups]:
        keep = np.array([lab != group and lab not in also for lab in labels_all])
        qp = _qp(int(keep.sum()), eps)
        c, lo, hi = (np.ascontiguousarray(v[keep]) for v in (c_all, l_all, u_all))
        qp.init(2.0 * np.eye(12), np.zeros(12), a, b, c, lo, hi)
        qp.solve()
        if _solved(np.array([qp.results.info.status], dtype=object), qp.results.x[None], a[None], b[None], c[None],
                   lo[None], hi)[0]:
            return group
    return "the hip's dynamics with all contact conditions together"


def split(
    strategy: Literal["qp", "source"],
    system: DoubleSupportSystem,
    contacts: FootContacts,
    model: RobotModel,
    **options,
) -> np.ndarray:
    """Dispatch to :func:`split_qp` or :func:`split_source` by name."""
    if strategy == "qp":
        return split_qp(system, contacts, model, **options)
    if strategy == "source":
        return split_source(system, contacts, model.gravity)
    raise ValueError(f"unknown load split '{strategy}' (qp, source)")
