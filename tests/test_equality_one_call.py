"""The one-call compiles of the frame pose and posture tasks against :meth:`Task.compile`.

:meth:`EndEffectorPose.compile` reads the frame's placement and Jacobian in one lookup
(:meth:`RobotState.frame_pose_jacobian`) and builds its target and the level's check in one
kernel (:func:`tpqp.tasks.equality_kernels.pose_target`); :meth:`Posture.compile` likewise
(:func:`~tpqp.tasks.equality_kernels.posture_target`). These tests hold both to the general
path bit for bit, to the same named errors, and the kernels to their plain-Python source (what
``NUMBA_DISABLE_JIT=1`` runs).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from tpqp.errors import LevelError
from tpqp.jit import JIT_DISABLED
from tpqp.levels import MAX_MAGNITUDE, Level
from tpqp.robot import Robot
from tpqp.tasks.base import Task
from tpqp.tasks.end_effector import EndEffectorPose
from tpqp.tasks.equality_kernels import pose_target, posture_target
from tpqp.tasks.posture import Posture


@pytest.fixture(scope="module", params=["girona500", "bluerov2"])
def robot(request: pytest.FixtureRequest) -> Robot:
    return Robot.girona500() if request.param == "girona500" else Robot.bluerov2()


def _python(kernel: Any) -> Any:
    return kernel if JIT_DISABLED else kernel.py_func


def same_level(level: Level, expected: Level) -> None:
    assert level.name == expected.name
    assert level.A.shape == expected.A.shape
    for array, reference in (
        (level.A, expected.A),
        (level.lower, expected.lower),
        (level.upper, expected.upper),
        (level.equality_mask, expected.equality_mask),
    ):
        assert array.dtype == reference.dtype
        assert array.tobytes() == reference.tobytes()
        assert not array.flags.writeable
    assert level.lower is level.upper


def _unit_quaternion(rng: np.random.Generator) -> np.ndarray:
    quaternion = rng.normal(size=4)
    return quaternion / np.linalg.norm(quaternion)


def _frame(robot: Robot) -> str:
    return "end_effector" if robot.has_frame("end_effector") else robot.model.frames[-1].name


@pytest.mark.parametrize("with_twist", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_pose_compile_is_task_compile(robot: Robot, with_twist: bool, seed: int) -> None:
    rng = np.random.default_rng(seed)
    frame = _frame(robot)
    for _ in range(10):
        state = robot.state(robot.random_configuration(rng))
        placement = state.frame_placement(frame)
        # near the frame (the control step's case) and far from it, a half turn included
        position = placement.translation + rng.normal(size=3) * rng.choice([0.01, 1.0])
        quaternion = _unit_quaternion(rng)
        twist = rng.normal(size=6) if with_twist else None
        task = EndEffectorPose(frame, position, quaternion, gain=0.7, target_twist=twist)
        same_level(task.compile(state), Task.compile(task, state))
    near_half_turn = pin.Quaternion(placement.rotation @ pin.exp3(np.array([0.0, 0.0, 3.14])))
    task.set_target(quaternion=near_half_turn.coeffs())
    same_level(task.compile(state), Task.compile(task, state))


def test_pose_rows_beyond_the_bound_are_named_as_before(robot: Robot) -> None:
    state = robot.state(robot.neutral())
    frame = _frame(robot)
    far = state.frame_position(frame) + 1e140
    task = EndEffectorPose(frame, far, gain=1e20)
    with pytest.raises(LevelError) as general:
        Task.compile(task, state)
    with pytest.raises(LevelError) as fused:
        task.compile(state)
    assert str(fused.value) == str(general.value)


@pytest.mark.parametrize("seed", range(4))
def test_posture_compile_is_task_compile(robot: Robot, seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    task = Posture(robot, robot.random_configuration(rng), gain=1.3)
    for _ in range(10):
        state = robot.state(robot.random_configuration(rng))
        same_level(task.compile(state), Task.compile(task, state))
    task.set_target(np.full(robot.nq, 1e300) if robot.nq == robot.nv else task.q_nominal)
    if robot.nq == robot.nv:
        with pytest.raises(LevelError) as general:
            Task.compile(task, state)
        with pytest.raises(LevelError) as fused:
            task.compile(state)
        assert str(fused.value) == str(general.value)


def test_kernels_match_their_python_source(robot: Robot) -> None:
    rng = np.random.default_rng(3)
    state = robot.state(robot.random_configuration(rng))
    homogeneous, jacobian = state.frame_pose_jacobian(_frame(robot))
    for twist in (np.zeros(0), rng.normal(size=6)):
        call = (homogeneous, rng.normal(size=3), rng.normal(size=3), 0.8, twist, jacobian)
        compiled = pose_target(*call, MAX_MAGNITUDE)
        plain = _python(pose_target)(*call, MAX_MAGNITUDE)
        np.testing.assert_allclose(compiled[0], plain[0], rtol=0.0, atol=1e-9)
        assert compiled[1] == plain[1] is True
        assert not pose_target(*call, 1e-3)[1]
    difference = rng.normal(size=robot.nv)
    indices = np.arange(robot.nv - 3, robot.nv, dtype=np.int64)
    selector = np.eye(robot.nv)[indices]
    compiled = posture_target(difference, indices, 1.1, selector, MAX_MAGNITUDE)
    plain = _python(posture_target)(difference, indices, 1.1, selector, MAX_MAGNITUDE)
    np.testing.assert_allclose(compiled[0], plain[0], rtol=0.0, atol=1e-9)
    assert compiled[1] == plain[1] is True


def test_frame_pose_jacobian_is_the_frame_accessors(robot: Robot) -> None:
    state = robot.state(robot.random_configuration(np.random.default_rng(5)))
    frame = _frame(robot)
    homogeneous, jacobian = state.frame_pose_jacobian(frame)
    assert homogeneous.flags.owndata and jacobian.flags.owndata
    np.testing.assert_array_equal(homogeneous, state.frame_placement(frame).homogeneous)
    np.testing.assert_array_equal(jacobian, state.frame_jacobian(frame))


def test_pose_rows_on_many_states(robot: Robot) -> None:
    """The rotation error of the one-call compile (``dot`` of the same C-contiguous matrices as
    the general way's ``@``) on 1,000 random states and targets, byte for byte."""
    rng = np.random.default_rng(99)
    frame = _frame(robot)
    task = EndEffectorPose(frame, np.zeros(3), gain=0.9)
    for _ in range(1000):
        state = robot.state(robot.random_configuration(rng))
        task.set_target(rng.normal(size=3) * 3.0, _unit_quaternion(rng))
        same_level(task.compile(state), Task.compile(task, state))
