"""The virtual-work inverse dynamics against the independent Pinocchio multibody model.

planner.verification shares no code with planner.kinematics / planner.dynamics beyond the
model loader: it builds its own closed-loop tree, solves its own joint configuration and
extracts the forces from RNEA with loop-closure multipliers.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import stability as st
from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics
from planner.model import load
from planner.rotations import quat_from_axis_angle, quat_multiply
from planner.verification import PinocchioRobot


@pytest.fixture(scope="module")
def setup():
    model = load()
    kin = RobotKinematics(model)
    return model, kin, InverseDynamics(kin), PinocchioRobot(model)


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def _table67(kin, case, n=9):
    """Foot-1 motions of Table 6.7 (yaw, roll, x 0.5 m, z) out and back over T = 4 s."""
    t = np.linspace(0.0, 4.0, n)
    w = 2 * np.pi / 4.0
    s, sd, sdd = (1 - np.cos(w * t)) / 2, w * np.sin(w * t) / 2, w * w * np.cos(w * t) / 2
    pose = np.repeat(kin.nominal[None], n, 0)
    pose[:, 9] += 0.1
    twist = np.zeros((n, 18))
    accel = np.zeros((n, 18))
    if case in (1, 2):
        axis = np.eye(3)[2 if case == 1 else 0]
        amp = np.pi / 8 if case == 1 else np.pi / 16
        pose[:, 10:14] = [quat_from_axis_angle(axis, amp * v) for v in s]
        twist[:, 9:12] = np.outer(amp * sd, axis)
        accel[:, 9:12] = np.outer(amp * sdd, axis)
    else:
        k, amp = (0, 0.5) if case == 3 else (2, 0.15)
        pose[:, 7 + k] += amp * s
        twist[:, 6 + k] = amp * sd
        accel[:, 6 + k] = amp * sdd
    return pose, twist, accel


def _random_motion(kin, rng, n, move_hip):
    """Random smooth state samples: hip and swing foot (foot 1) displaced, turning, accelerating."""
    pose = np.repeat(kin.nominal[None], n, 0)
    twist = np.zeros((n, 18))
    accel = np.zeros((n, 18))
    for k in range(n):
        blocks = (0, 1) if move_hip else (1,)
        for b in blocks:
            pose[k, 7 * b : 7 * b + 3] += rng.uniform(-0.08, 0.08, 3) + ([0, 0, 0.1] if b == 1 else 0)
            dq = quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, 0.12))
            pose[k, 7 * b + 3 : 7 * b + 7] = quat_multiply(dq, pose[k, 7 * b + 3 : 7 * b + 7])
            twist[k, 6 * b : 6 * b + 6] = rng.normal(scale=0.3, size=6)
            accel[k, 6 * b : 6 * b + 6] = rng.normal(scale=2.0, size=6)
    return pose, twist, accel


@pytest.mark.parametrize("case", [1, 2, 3, 4])
def test_table67_forces_match_pinocchio(setup, case):
    model, kin, idm, pin = setup
    pose, twist, accel = _table67(kin, case)
    ours = idm.single_support(pose, twist, accel, stance=2, phase="swing_one").force
    theirs = np.array([pin.actuator_forces(p, v, a, stance=2) for p, v, a in zip(pose, twist, accel)])
    assert _rel(ours, theirs) < 1e-6
    swing = np.array([pin.swing_leg_forces_hip_fixed(p, v, a, swing=1) for p, v, a in zip(pose, twist, accel)])
    assert _rel(ours[:, :6], swing) < 1e-6


@pytest.mark.parametrize("stance", [1, 2])
def test_random_swing_both_legs_match_pinocchio(setup, stance):
    model, kin, idm, pin = setup
    rng = np.random.default_rng(stance)
    pose, twist, accel = _random_motion(kin, rng, 12, move_hip=True)
    if stance == 1:  # swap: foot 2 swings, foot 1 stands still
        pose[:, 7:14], pose[:, 14:21] = kin.nominal[7:14], pose[:, 7:14] + np.r_[0, 0.422, 0, 0, 0, 0, 0]
        twist[:, 12:18], twist[:, 6:12] = twist[:, 6:12], 0.0
        accel[:, 12:18], accel[:, 6:12] = accel[:, 6:12], 0.0
    ours = idm.single_support(pose, twist, accel, stance=stance, phase="swing_both")
    theirs = np.array([pin.actuator_forces(p, v, a, stance=stance) for p, v, a in zip(pose, twist, accel)])
    assert _rel(ours.force, theirs) < 1e-6


def test_random_swing_one_leg_matches_pinocchio(setup):
    model, kin, idm, pin = setup
    pose, twist, accel = _random_motion(kin, np.random.default_rng(7), 12, move_hip=False)
    ours = idm.single_support(pose, twist, accel, stance=2, phase="swing_one").force[:, :6]
    theirs = np.array([pin.swing_leg_forces_hip_fixed(p, v, a, swing=1) for p, v, a in zip(pose, twist, accel)])
    assert _rel(ours, theirs) < 1e-6


def test_stance_fri_equals_whole_body_zmp(setup):
    model, kin, idm, pin = setup
    pose, twist, accel = _random_motion(kin, np.random.default_rng(11), 12, move_hip=True)
    ss = idm.single_support(pose, twist, accel, stance=2)
    contacts = st.foot_contacts(model, kin.positions(pose))
    fri = st.fri_from_wrench(ss.ground_wrench, contacts.origin[:, 1], contacts.sole_height[:, 1])
    zmp = np.array([pin.zmp(p, v, a, stance=2) for p, v, a in zip(pose, twist, accel)])
    assert np.abs(fri - zmp).max() < 1e-6


def test_double_support_splits_are_consistent_for_pinocchio(setup):
    """Any split of ours reproduces the hip's dynamics in the independent model."""
    model, kin, idm, pin = setup
    rng = np.random.default_rng(3)
    pose = np.repeat(kin.nominal[None], 4, 0)
    pose[:, 0:3] += rng.uniform(-0.03, 0.03, (4, 3))
    twist = np.zeros((4, 18))
    accel = np.zeros((4, 18))
    twist[:, :6] = rng.normal(scale=0.05, size=(4, 6))
    accel[:, :6] = rng.normal(scale=0.2, size=(4, 6))
    ds = idm.double_support(pose, twist, accel)
    contacts = st.foot_contacts(model, kin.positions(pose))
    for strategy in ("qp", "source"):
        tau = st.split(strategy, ds, contacts, model, **({"fri_margin": 0.0} if strategy == "qp" else {}))
        for k in range(4):
            res = pin.double_support_residual(pose[k], twist[k], accel[k], tau[k])
            assert np.abs(res).max() < 1e-6 * np.abs(tau[k]).max()
