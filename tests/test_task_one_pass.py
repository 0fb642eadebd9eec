"""The one-pass compiles of the control step's tasks against the general path they shortcut.

:meth:`JointLimits.compile` builds its rows in one kernel
(:func:`tpqp.tasks.damper_kernels.selector_damper_rows`), an equality task's compile checks its
rows in one (:func:`tpqp.level_kernels.equality_rows_valid`). These tests hold both to the
general path (:meth:`SetBasedTask.compile`, :meth:`Level.try_finite_rows`) bit for bit, to the
same named errors, and the kernels to their plain-Python source (what ``NUMBA_DISABLE_JIT=1``
runs).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from tpqp.errors import LevelError, TaskError
from tpqp.jit import JIT_DISABLED
from tpqp.level_kernels import equality_rows_valid
from tpqp.levels import MAX_MAGNITUDE, Level
from tpqp.robot import Robot
from tpqp.tasks.base import SetBasedTask
from tpqp.tasks.damper_kernels import selector_damper_rows
from tpqp.tasks.end_effector import EndEffectorOrientation, EndEffectorPose, EndEffectorPosition
from tpqp.tasks.joint_limits import JointLimits
from tpqp.tasks.posture import Posture


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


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
        assert array.tobytes() == reference.tobytes()
        assert not array.flags.writeable


class ConfigurationState:
    """A state of any configuration vector (a NaN or a huge entry too), delegating the rest."""

    def __init__(self, state: Any, q: np.ndarray) -> None:
        self._state = state
        self.q = q

    def __getattr__(self, name: str) -> Any:
        return getattr(self._state, name)


def near_limit_configurations(robot: Robot, count: int, seed: int) -> list[np.ndarray]:
    """Configurations with each arm joint near a limit, inside or just outside, or far."""
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    result = []
    for _ in range(count):
        q = robot.random_configuration(rng)
        for index in range(4, robot.nq):
            choice = rng.integers(0, 3)
            if choice == 0:
                q[index] = lower[index] + rng.uniform(-0.05, 0.15)
            elif choice == 1:
                q[index] = upper[index] - rng.uniform(-0.05, 0.15)
        result.append(q)
    return result


@pytest.mark.parametrize("buffer", [0.0, 0.1, 0.3])
def test_joint_limits_one_pass_equals_the_general_compile(robot: Robot, buffer: float) -> None:
    task = JointLimits(robot, buffer=buffer, gain=2.0)
    rows = 0
    for q in near_limit_configurations(robot, 100, seed=int(buffer * 10)):
        state = robot.state(q)
        level = task.compile(state)
        same_level(level, SetBasedTask.compile(task, state))
        rows += level.m
        value = q[task._q_index_array]
        kept = (value - task._lower <= buffer) | (task._upper - value <= buffer)
        assert level.m == int(kept.sum())
        arguments = (
            np.asarray(q),
            task._q_index_array,
            task._v_index_array,
            task._lower,
            task._upper,
            buffer,
            2.0,
            robot.nv,
            MAX_MAGNITUDE,
        )
        compiled = selector_damper_rows(*arguments)
        plain = _python(selector_damper_rows)(*arguments)
        assert compiled[0] == plain[0]
        for array, reference in zip(compiled[1:], plain[1:], strict=True):
            assert array.tobytes() == reference.tobytes()
    assert rows > 50


def test_joint_limits_bad_values_raise_the_general_errors(robot: Robot) -> None:
    task = JointLimits(robot, buffer=0.1)
    state = robot.state(robot.neutral())
    q = np.array(robot.neutral(), dtype=float)
    q[5] = np.nan
    with pytest.raises(TaskError, match="joint_limits"):
        task.compile(ConfigurationState(state, q))
    q[5] = 1e200  # beyond the limit: a bound of -2e200, which no level holds
    with pytest.raises(LevelError, match="joint_limits"):
        task.compile(ConfigurationState(state, q))


def test_a_subclass_redefining_the_values_takes_the_general_path(robot: Robot) -> None:
    class Shifted(JointLimits):
        def compute_value(self, state: Any) -> np.ndarray:
            return super().compute_value(state) + 10.0

    task = Shifted(robot, buffer=0.1)
    state = robot.state(robot.neutral())
    assert not task._one_pass
    same_level(task.compile(state), SetBasedTask.compile(task, state))
    # the arm joints are beyond their upper limits now
    assert task.compile(state).m > JointLimits(robot, buffer=0.1).compile(state).m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equality_tasks_one_pass_equals_try_finite_rows(robot: Robot, seed: int) -> None:
    rng = np.random.default_rng(seed)
    tasks = [
        EndEffectorPose("end_effector", [1.0, 0.5, 2.0], [0.0, 0.0, 0.0, 1.0], gain=1.5),
        EndEffectorPose("tool", [0.2, -0.5, 1.0], [0.0, 0.0, 0.6, 0.8], target_twist=np.ones(6)),
        EndEffectorPosition("tool", [0.5, 0.5, 1.0], target_velocity=[0.1, 0.0, -0.1]),
        EndEffectorOrientation("end_effector", [0.0, 0.6, 0.0, 0.8], gain=2.0),
        Posture(robot, robot.neutral(), gain=0.3),
    ]
    for _ in range(20):
        state = robot.state(robot.random_configuration(rng))
        for task in tasks:
            error = task.compute_error(state)
            target = task.gain * error
            feedforward = task.compute_feedforward(state)
            if feedforward is not None:
                target = target + feedforward
            jacobian = np.asarray(task.compute_jacobian(state))
            expected = Level.try_finite_rows(jacobian, target, target, task.name, fresh=True)
            assert expected is not None
            same_level(task.compile(state), expected)


def test_equality_rows_valid_is_the_levels_decision() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        A = rng.normal(size=(int(rng.integers(0, 7)), 4))
        target = rng.normal(size=A.shape[0])
        if A.size and rng.random() < 0.5:
            spot = rng.integers(0, A.shape[0])
            value = rng.choice([np.nan, np.inf, 1e151, 1e149])
            if rng.random() < 0.5:
                A[spot, 0] = value
            else:
                target[spot] = value
        expected = Level.try_finite_rows(A, target, target) is not None
        assert equality_rows_valid(A, target, MAX_MAGNITUDE) == expected
        assert _python(equality_rows_valid)(A, target, MAX_MAGNITUDE) == expected
