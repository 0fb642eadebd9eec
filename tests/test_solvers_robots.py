"""Solver equivalence on real task Jacobians: the GIRONA 500 and a Panda arm.

The stacks are the ones a user builds: a 6-D frame task, the vehicle yaw (GIRONA 500), and a
posture task, at random configurations with random targets. Both solvers must agree with the
independent lexicographic least-norm reference of ``test_solvers_equality`` to 1e-6, with and
without damping. Configurations where a projected Jacobian is nearly singular are kept: the
real stacks are what they are (the tolerance is relative for large steps).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from test_solvers_equality import assert_solvers_agree

from tpqp.robot import Robot, example_robot_urdf
from tpqp.tasks import EndEffectorPose, Posture, VehicleYaw


@cache
def girona() -> Robot:
    return Robot.girona500()


@cache
def panda() -> Robot:
    urdf, package_dir = example_robot_urdf("panda")
    return Robot.from_urdf(urdf, base="fixed", package_dirs=[package_dir])


def _random_quaternion(rng: np.random.Generator) -> np.ndarray:
    quaternion = rng.standard_normal(4)
    return quaternion / np.linalg.norm(quaternion)


def _pairs(robot: Robot, frame: str, seed: int, with_yaw: bool) -> list:
    rng = np.random.default_rng(seed)
    state = robot.state(robot.random_configuration(rng))
    pose = EndEffectorPose(
        frame,
        state.frame_position(frame) + rng.uniform(-0.2, 0.2, 3),
        _random_quaternion(rng),
        gain=1.0,
    )
    tasks = [pose]
    if with_yaw:
        tasks.append(VehicleYaw(float(rng.uniform(-np.pi, np.pi)), gain=1.0))
    tasks.append(Posture(robot, robot.random_configuration(rng), gain=0.5))
    pairs = []
    for task in tasks:
        level = task.compile(state)
        pairs.append((level.A, level.lower))
    return pairs


@pytest.mark.parametrize("damping", [0.0, 0.1])
@pytest.mark.parametrize("seed", range(20))
def test_girona500_stacks_agree(seed: int, damping: float) -> None:
    assert_solvers_agree(_pairs(girona(), "tool", seed, with_yaw=True), damping)


@pytest.mark.parametrize("damping", [0.0, 0.1])
@pytest.mark.parametrize("seed", range(20))
def test_panda_stacks_agree(seed: int, damping: float) -> None:
    assert_solvers_agree(_pairs(panda(), "panda_hand", seed, with_yaw=False), damping)
