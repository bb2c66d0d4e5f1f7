"""Shared fixtures: the default model, its kinematics, and random states.

A state is the pose row of :mod:`planner.kinematics.robot` (21,): hip p, q (xyzw), foot 1 p, q,
foot 2 p, q, all in {E}.
"""

from __future__ import annotations

import dataclasses
import os

# One BLAS thread per process: the suite runs two workers on two cores, and a worker's
# OpenBLAS threads would only contend with the other worker (set before numpy loads it).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from planner.kinematics import limits  # noqa: E402
from planner.kinematics.robot import RobotKinematics  # noqa: E402
from planner.model import RobotModel, load  # noqa: E402

# The suite plans on CasADi's virtual machine (so do the services it starts, which inherit
# this): a fresh machine has no compiled functions, and building them takes minutes. Set
# CENTAUROB_COMPILED=cached to run it on the compiled functions of this machine's cache.
os.environ.setdefault("CENTAUROB_COMPILED", "0")

#: the modules that take longest (about a minute or more of one worker each), longest first:
#: collected first, so that ``--dist loadfile`` hands them out first and the short ones fill
#: the gaps at the end (otherwise the alphabet puts several of them last, on one worker)
SLOW_MODULES = ("test_terrain_plans.py", "test_source_walks.py", "test_optimization.py",
                "test_time_law_jerk.py", "test_gait_cli.py", "test_service_planner.py",
                "test_ocp_vs_baselines.py", "test_jerk_bounded_ocp.py", "test_examples.py")


def pytest_collection_modifyitems(config, items):
    """The slow modules first (each module's own order kept)."""
    rank = {name: i for i, name in enumerate(SLOW_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_MODULES)))


@pytest.fixture(scope="session")
def model() -> RobotModel:
    return load()


def without_jerk_bounds(model: RobotModel) -> RobotModel:
    """``model`` without its jerk bounds (``actuator.jerk_max``, ``limits.hip_jerk_max``).

    TOPP-RA's time laws change the path speed faster than any jerk bound allows, so with the
    bounds the planner delivers the optimizer's own timing and never retimes; the tests of
    the retiming machinery (and the comparisons with the source's searches, which bound no
    jerk either) run on this copy. Its ``sha256`` is the file's: do not hand it to
    :func:`planner.api.shared_planner`, which keys planners by it.
    """
    return dataclasses.replace(model, actuator=dataclasses.replace(model.actuator, jerk_max=None),
                               limits=dataclasses.replace(model.limits, hip_jerk_max=None))


#: the first reconstruction, frozen (docs/model.md): no jerk bounds, the first actuator
#: envelope (0.25 m/s, 2 m/s^2) on which TOPP-RA's retiming and the source's searches were tuned
RECONSTRUCTION_2026 = "centaurob_reconstruction_2026.toml"


@pytest.fixture(scope="session")
def retiming_model() -> RobotModel:
    """A model without jerk bounds, for TOPP-RA's retiming (the frozen 2026 reconstruction)."""
    return reconstruction_2026()


def reconstruction_2026() -> RobotModel:
    """The frozen first reconstruction (:data:`RECONSTRUCTION_2026`)."""
    from planner._data import data_dir

    return load(data_dir("models") / RECONSTRUCTION_2026)


@pytest.fixture(scope="session")
def kin(model: RobotModel) -> RobotKinematics:
    return RobotKinematics(model)


def perturbed_states(nominal: np.ndarray, rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    """``n`` states scattered around ``nominal``: uniform position offsets and random rotation
    vectors applied on the left, ``scale`` times (hip 5 cm / 0.1 rad, feet 20/10/12 cm / 0.15 rad).
    Quaternion signs are randomised (q and -q are the same rotation)."""
    x = np.repeat(nominal[None, :], n, axis=0)
    spread_p = np.array([[0.05, 0.05, 0.05], [0.20, 0.10, 0.12], [0.20, 0.10, 0.12]]) * scale
    spread_r = np.array([0.10, 0.15, 0.15]) * scale
    for b in range(3):
        x[:, 7 * b : 7 * b + 3] += rng.uniform(-1.0, 1.0, (n, 3)) * spread_p[b]
        rot = Rotation.from_rotvec(rng.normal(0.0, spread_r[b], (n, 3))) * Rotation.from_quat(
            x[:, 7 * b + 3 : 7 * b + 7]
        )
        q = rot.as_quat()
        q *= rng.choice([-1.0, 1.0], (n, 1))
        x[:, 7 * b + 3 : 7 * b + 7] = q
    return x


@pytest.fixture(scope="session")
def random_states(model: RobotModel, kin: RobotKinematics):
    """``make(n, seed=0, scale=1.0)`` -> (n, 21) random states that pass every exact limit
    (:func:`planner.kinematics.limits.check` with ``singularity_min=0``)."""

    def make(n: int, seed: int = 0, scale: float = 1.0) -> np.ndarray:
        rng = np.random.default_rng(seed)
        found: list[np.ndarray] = []
        count = 0
        for _ in range(50):
            x = perturbed_states(kin.nominal, rng, max(2 * n, 64), scale)
            bad = {v.sample for v in limits.check(model, kin.positions(x), singularity_min=0.0)}
            ok = x[[i for i in range(len(x)) if i not in bad]]
            found.append(ok)
            count += len(ok)
            if count >= n:
                return np.concatenate(found)[:n]
        raise RuntimeError("could not draw enough valid states")

    return make
