"""Re-verification of a plan record against a model's limits, sample by sample.

``centaurob check PLAN.json`` runs :func:`check_plan`. It trusts nothing the plan says about
itself (``checks`` is ignored):

0. the format: the schema version, the actuator columns, finite platform motion with unit
   quaternions (else :class:`PlanFormatError`: the plan cannot be checked); the status
   ``ok``; the sample times on the ``k / rate_hz`` grid; and the recorded twists against the
   recorded poses (over each sample interval the change of position and orientation is the
   integral of the velocity: a clock or twists edited apart from the poses fail);
1. the recorded actuator profiles against the limits: lengths in their range, rates,
   accelerations and forces with friction within their bounds, every FRI margin >= 0;
2. every recorded actuator profile (lengths, commanded lengths, rates, accelerations,
   passive rotations, forces with and without friction) and the stability record (FRI, GCoM,
   margin) against what the recorded platform motion gives (a profile that does not belong
   to the motion it claims is a violation too);
3. the platform motion itself through the dense check of the planner
   (:func:`planner.checks.verify`): lengths, joint ranges, flare, I_s against
   the model's ``singularity_min``, rates, accelerations, jerk, hip comfort bounds, forces
   from the inverse dynamics (the request's split in double support), the contacts of the
   standing feet (vertical load, friction, FRI in the sole and support polygon, yaw moment),
   collisions (limbs, feet, ground) and the swing sole's clearance.

Which feet stand is not taken from the file's phases: a foot the phases call standing must be
standing in the recorded motion (on the ground, flat, still, not slipping) at every sample,
else that foot and time are a violation (a swing relabelled as double support fails there). A
foot that rests on the ground while the phases call it swinging is checked as unloaded, which
asks more of the other foot.

The check judges the samples the file holds; it cannot resample the plan (between samples it
knows nothing of the motion). Below :data:`FINE_RATE_MIN_HZ` the samples do not show the
motion between them (a jerk, a slip, an FRI excursion of a few milliseconds), so such a plan
fails with a violation that says so, unless a coarse check is asked for (``coarse=True``,
``centaurob check --coarse``); the planner itself checks every plan on a grid of at least
1 kHz whatever its rate.

Each violation is one line naming the quantity, the actuator or platform, the time, the value
and the bound.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from planner.dynamics import InverseDynamics
from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.model import RobotModel
from planner.checks import verify
from planner.profiles.readback import PlanFormatError, array, support_of, trajectory_of
from planner.profiles.schema import SCHEMA, unwrapped_passive
from planner.terrain import Terrain, TerrainError
from planner.trajectory.dense import DenseTrajectory
from planner.trajectory.platforms import PLATFORMS
from planner.trajectory.poses import rotations_from_quats

__all__ = ["CheckResult", "check_plan", "FINE_RATE_MIN_HZ"]

#: agreement demanded between recorded and recomputed actuator profiles (the file rounds
#: to 1e-9; rates and accelerations follow from rounded poses and twists), relative to the
#: largest recomputed value (at least 1)
_AGREE = {"length": 1e-6, "length_cmd": 1e-6, "velocity": 1e-5, "acceleration": 1e-4, "passive_rotation": 1e-6,
          "force": 1e-4, "force_friction": 1e-4}
#: the same for the stability record [m]
_AGREE_STABILITY = {"fri": 1e-6, "gcom": 1e-6, "margin": 1e-6}
_MAX_PER_KIND = 20
#: the sample times must be ``k / rate_hz`` within this [s]
_TIME_TOL = 1e-6
#: below this rate [Hz] the recorded twists are not checked against the poses (at 20 Hz a
#: valid plan's hip orientation differs from the integral of its angular velocity by 0.6 %)
MOTION_CHECK_MIN_RATE_HZ = 50.0
#: below this rate [Hz] a plan's samples do not show its motion between them: the check fails
#: unless a coarse check is asked for
FINE_RATE_MIN_HZ = 100.0


@dataclass
class CheckResult:
    """Outcome of :func:`check_plan`.

    Attributes
    ----------
    ok
        No violation.
    violations
        One line each.
    warnings
        Remarks that are not violations (e.g. the plan was made for another model file).
    samples
        Number of samples checked.
    """

    ok: bool
    violations: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    samples: int = 0


def _bound_violations(name: str, values: np.ndarray, t: np.ndarray, lo: float | None, hi: float | None,
                      unit: str) -> list[str]:
    out = []
    bad = ~np.isfinite(values)
    if lo is not None:
        bad |= values < lo * (1 + 1e-9) if lo < 0 else values < lo - 1e-9
    if hi is not None:
        bad |= values > hi * (1 + 1e-9)
    for s, c in np.argwhere(bad)[:_MAX_PER_KIND]:
        rng = f"[{lo:g}, {hi:g}]" if lo is not None and hi is not None else (f">= {lo:g}" if lo is not None else f"<= {hi:g}")
        out.append(f"actuators.{name} of {ACTUATOR_NAMES[c]} at t = {t[s]:.3f} s: {values[s, c]:.6g} {unit} "
                   f"outside {rng} {unit}")
    return out


def _time_violations(t: np.ndarray, rate_hz: float) -> list[str]:
    """The sample times against the uniform grid ``k / rate_hz`` of the schema."""
    out = []
    back = np.flatnonzero(~(np.diff(t) > 0.0))
    if back.size:
        k = int(back[0]) + 1
        out.append(f"t[{k}] = {t[k]:.6f} s does not follow t[{k - 1}] = {t[k - 1]:.6f} s")
    grid = np.arange(len(t)) / rate_hz
    off = np.flatnonzero(~(np.abs(t - grid) <= _TIME_TOL))
    if off.size:
        k = int(off[0])
        out.append(f"t[{k}] = {t[k]:.6f} s, the {rate_hz:g} Hz grid gives {grid[k]:.6f} s ({off.size} samples off)")
    return out


def _motion_violations(traj: DenseTrajectory, rot: np.ndarray) -> list[str]:
    """The recorded twists against the recorded poses: over each sample interval the change
    of position (orientation) must be the trapezoidal integral of the linear (angular, world
    frame) velocity, within the integration error that the recorded accelerations allow
    (``dt^2 / 6 |delta a|``), 1e-6 m (rad) and 0.5 % of the change. A plan whose clock or
    twists were edited apart from its poses fails here (3 % faster or slower: by 5x)."""
    out = []
    t = traj.t
    dt = np.diff(t)
    for b, name in enumerate(PLATFORMS):
        v, a = traj.twist[:, 6 * b : 6 * b + 6], traj.accel[:, 6 * b : 6 * b + 6]
        da = np.diff(a, axis=0)
        dp = np.diff(traj.pose[:, 7 * b : 7 * b + 3], axis=0)
        r = rot[:, b]
        dth = Rotation.from_matrix(r[1:] @ np.transpose(r[:-1], (0, 2, 1))).as_rotvec()
        for label, change, rate, jump in (("position", dp, v[:, :3], da[:, :3]), ("orientation", dth, v[:, 3:], da[:, 3:])):
            err = np.linalg.norm(change - 0.5 * (rate[:-1] + rate[1:]) * dt[:, None], axis=1)
            tol = 1e-6 + dt**2 / 6.0 * np.linalg.norm(jump, axis=1) + 0.005 * np.linalg.norm(change, axis=1)
            bad = np.flatnonzero(~(err <= tol))
            if bad.size:
                k = int(bad[0])
                unit = "m" if label == "position" else "rad"
                out.append(f"platforms.{name}: the {label} changes by {np.linalg.norm(change[k]):.6g} {unit} from "
                           f"t = {t[k]:.3f} s to {t[k + 1]:.3f} s, its recorded velocity gives "
                           f"{np.linalg.norm(0.5 * (rate[k] + rate[k + 1]) * dt[k]):.6g} {unit} ({bad.size} intervals)")
    return out


def _agreement(prefix: str, recorded: np.ndarray, computed: np.ndarray, tol: float, t: np.ndarray,
               column: list[str] | None = None, alternative: np.ndarray | None = None) -> list[str]:
    """Samples (and columns) where a recorded array differs from the recomputed one by more
    than ``tol`` times the largest recomputed value (at least 1); NaN never agrees. Where
    ``alternative`` is finite, agreeing with it is as good (the other support of a sample on
    a phase boundary)."""
    diff = np.abs(recorded - computed).reshape(len(t), -1)
    # (no value on either side agrees: a global FRI where the feet stand on two planes)
    diff = np.where(np.isnan(recorded).reshape(diff.shape) & np.isnan(computed).reshape(diff.shape), 0.0, diff)
    if alternative is not None:
        other = np.abs(recorded - alternative).reshape(len(t), -1)
        diff = np.where(other < diff, other, diff)
    scale = max(1.0, float(np.nanmax(np.abs(computed)))) if computed.size else 1.0
    out = []
    for s, c in np.argwhere(~(diff <= tol * scale))[:_MAX_PER_KIND]:
        what = f"{prefix} of {column[c]}" if column else prefix
        out.append(f"{what} at t = {t[s]:.3f} s: recorded {recorded.reshape(len(t), -1)[s, c]:.6g}, "
                   f"the platform motion gives {computed.reshape(len(t), -1)[s, c]:.6g}")
    return out


def _other_support(plan: dict, traj: DenseTrajectory, kin: RobotKinematics, idm: InverseDynamics,
                   split: str, terrain: Terrain | None = None) -> dict[str, np.ndarray]:
    """Forces, FRI and margin (M, ...) at the samples where the support changes, computed with
    the support of the phase that ends there (NaN elsewhere; empty without such samples)."""
    phases = plan["phases"]
    starts = np.array([float(ph["t0"]) for ph in phases])
    labels, _ = support_of(plan, starts)
    rows, before = [], []
    for i in range(1, len(phases)):
        if labels[i] == labels[i - 1]:
            continue
        at = np.flatnonzero(np.abs(traj.t - starts[i]) <= _TIME_TOL)
        rows += at.tolist()
        before += [i - 1] * len(at)
    if not rows:
        return {}
    idx = np.array(rows)
    sub = DenseTrajectory(t=traj.t[idx], coords=traj.coords[idx], pose=traj.pose[idx], twist=traj.twist[idx],
                          accel=traj.accel[idx], support=labels[np.array(before)], phase=np.array(before))
    other = verify(kin, idm, sub, load_split=split, terrain=terrain)
    out = {}
    for name in ("force", "force_friction", "fri", "margin"):
        ours = np.asarray(getattr(other, name), float)
        full = np.full((len(traj.t),) + ours.shape[1:], np.nan)
        full[idx] = ours
        out[name] = full
    return out


def _terrain(plan: dict) -> Terrain | None:
    """The terrain a plan echoes (None: flat ground), checked as a request's is."""
    if plan.get("terrain") is None:
        return None
    try:
        return Terrain.from_dict(plan["terrain"])
    except TerrainError as exc:
        raise PlanFormatError(exc.field, exc.message.split("': ", 1)[-1]) from None


def check_plan(plan: dict, model: RobotModel, kin: RobotKinematics | None = None,
               idm: InverseDynamics | None = None, coarse: bool = False) -> CheckResult:
    """Re-verify a plan record (see the module docstring).

    Parameters
    ----------
    plan
        The plan record (``centaurob.plan/1``).
    model
        The robot description to check against.
    kin, idm
        Its numeric model (built when None).
    coarse
        Check a plan sampled below :data:`FINE_RATE_MIN_HZ` on its samples alone (with a
        warning) instead of failing it.

    Raises
    ------
    planner.profiles.readback.PlanFormatError
        A field is missing or has the wrong shape (the plan cannot be checked at all).
    """
    if not isinstance(plan, dict):
        raise PlanFormatError("plan", f"expected a JSON object, got {type(plan).__name__}")
    if plan.get("schema") != SCHEMA:
        raise PlanFormatError("schema", f"{plan.get('schema')!r}, this check reads {SCHEMA!r}")
    actuators = plan.get("actuators")
    if not isinstance(actuators, dict) or actuators.get("names") != list(ACTUATOR_NAMES):
        raise PlanFormatError("actuators.names", f"expected {list(ACTUATOR_NAMES)} (the columns of every actuator array)")
    try:
        rate_hz = float(plan.get("rate_hz")) if not isinstance(plan.get("rate_hz"), bool) else float("nan")
    except (TypeError, ValueError, OverflowError):
        rate_hz = float("nan")
    if not 0.0 < rate_hz < float("inf"):
        raise PlanFormatError("rate_hz", f"expected a positive number, got {str(plan.get('rate_hz'))[:40]}")
    kin = kin or RobotKinematics(model)
    idm = idm or InverseDynamics(kin)
    res = CheckResult(ok=True)
    model_record = plan.get("model")
    sha = model_record.get("sha256") if isinstance(model_record, dict) else None
    if sha != model.sha256:
        res.warnings.append(f"the plan was made for model sha256 {sha}, checking against {model.sha256}")
    traj = trajectory_of(plan)
    t = traj.t
    m = len(t)
    if m < 2:
        raise PlanFormatError("t", f"{m} sample(s): a plan has at least its start and its end")
    res.samples = m
    act = model.actuator
    rec = {k: array(plan, f"actuators.{k}", (m, 12)) for k in
           ("length", "length_cmd", "velocity", "acceleration", "force", "force_friction", "passive_rotation")}
    v = res.violations
    if plan.get("status") != "ok":
        v.append(f"status is {plan.get('status')!r}, not 'ok'")
    if rate_hz < FINE_RATE_MIN_HZ:
        said = (f"the plan is sampled at {rate_hz:g} Hz: below {FINE_RATE_MIN_HZ:g} Hz its samples do not show "
                f"the motion between them, which this check cannot verify")
        if coarse:
            res.warnings.append(said + " (coarse check: the samples alone are checked)")
        else:
            v.append(said + " (ask for a coarse check to check the samples alone)")
    # 0. the clock and the motion's own consistency
    v += _time_violations(t, rate_hz)
    if rate_hz >= MOTION_CHECK_MIN_RATE_HZ:
        v += _motion_violations(traj, np.stack([rotations_from_quats(traj.pose[:, 7 * b + 3 : 7 * b + 7])
                                                for b in range(3)], axis=1))
    else:
        res.warnings.append(f"at {rate_hz:g} Hz the recorded twists are not checked against the poses "
                            f"(below {MOTION_CHECK_MIN_RATE_HZ:g} Hz the samples do not resolve the motion)")
    # 1. recorded profiles against the limits
    v += _bound_violations("length", rec["length"], t, act.length_min, act.length_max, "m")
    v += _bound_violations("velocity", rec["velocity"], t, -act.velocity_max, act.velocity_max, "m/s")
    v += _bound_violations("acceleration", rec["acceleration"], t, -act.acceleration_max, act.acceleration_max, "m/s^2")
    v += _bound_violations("force_friction", rec["force_friction"], t, -act.force_max, act.force_max, "N")
    margin = array(plan, "stability.margin", (m,))
    for s in np.flatnonzero(~(margin >= -1e-9))[:_MAX_PER_KIND]:
        v.append(f"stability.margin at t = {t[s]:.3f} s: {margin[s]:.6g} m, the FRI is outside its support polygon")
    # 2. the motion itself, and every recorded profile against what the motion gives
    request = plan.get("request")
    options = request.get("options") if isinstance(request, dict) else None
    split = options.get("load_split") if isinstance(options, dict) else None
    split = split if split in ("qp", "source") else "qp"
    terrain = _terrain(plan)
    ver = verify(kin, idm, traj, load_split=split, terrain=terrain)
    # (the dense check has evaluated the kinematics of the motion: its lengths and rates)
    passive, length_cmd = unwrapped_passive(model, ver.positions)
    computed = {"length": ver.positions["length"], "length_cmd": length_cmd, "velocity": ver.length_rate,
                "acceleration": ver.length_accel, "passive_rotation": passive, "force": ver.force,
                "force_friction": ver.force_friction}
    # a sample at the instant the support changes (a lift-off, a touch-down) belongs to both
    # phases: its forces and FRI depend on the support it is given. The motion's limits are
    # checked with the phase that starts there, and the recorded values may agree with either
    alternative = _other_support(plan, traj, kin, idm, split, terrain)
    support_dependent = ("force", "force_friction", "fri", "margin")
    for name, tol in _AGREE.items():
        v += _agreement(f"actuators.{name}", rec[name], computed[name], tol, t, list(ACTUATOR_NAMES),
                        alternative=alternative.get(name) if name in support_dependent else None)
    for name, tol in _AGREE_STABILITY.items():
        ours = np.asarray(getattr(ver, name), float)
        v += _agreement(f"stability.{name}", array(plan, f"stability.{name}", ours.shape), ours, tol, t,
                        alternative=alternative.get(name) if name in support_dependent else None)
    v += ver.violations
    res.ok = not v
    return res
