"""TaskStack: level order, row stacking, enable/disable, empty levels, errors."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tpqp.errors import TaskError
from tpqp.robot import Robot
from tpqp.spheres import SafetySphere, SphereSet
from tpqp.stack import TaskRows, TaskStack
from tpqp.tasks.end_effector import EndEffectorPose
from tpqp.tasks.joint_limits import JointLimits
from tpqp.tasks.obstacle_avoidance import ObstacleAvoidance
from tpqp.tasks.posture import Posture
from tpqp.tasks.random_noise import RandomNoise
from tpqp.tasks.vehicle import VehicleYaw
from tpqp.tasks.velocity_limits import VelocityLimits


class OnePairQuery:
    """Stand-in proximity query: one obstacle 0.1 m below the first sphere, always."""

    def query(self, sphere_centers, sphere_radii):
        return SimpleNamespace(
            sphere_index=np.array([0]),
            obstacle_index=np.array([0]),
            distance=np.array([0.1]),
            center_distance=np.array([sphere_radii[0] + 0.2]),
            normal=np.array([[0.0, 0.0, -1.0]]),
            threshold=np.array([sphere_radii[0] + 0.1]),
        )


class NoPairQuery:
    def query(self, sphere_centers, sphere_radii):
        empty = np.zeros(0)
        return SimpleNamespace(
            sphere_index=np.zeros(0, int), obstacle_index=np.zeros(0, int), distance=empty,
            center_distance=empty, normal=np.zeros((0, 3)), threshold=empty,
        )  # fmt: skip


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


def build_stack(robot: Robot) -> TaskStack:
    spheres = SphereSet(1, [SafetySphere("hull", "base_link", (0.0, 0.0, 0.0), 0.8)])
    return TaskStack(
        [
            [VelocityLimits(robot), JointLimits(robot, buffer=0.1)],
            [
                ObstacleAvoidance(spheres, OnePairQuery(), name="obstacles_mode1"),
                ObstacleAvoidance(spheres, NoPairQuery(), name="obstacles_mode2"),
            ],
            [RandomNoise()],
            [EndEffectorPose("end_effector", [1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0])],
            [VehicleYaw(0.5), Posture(robot, robot.neutral())],
        ],
        names=["safety", "obstacles", "noise", "reach", "secondary"],
        disabled=["random_noise", "obstacles_mode2"],
    )


def test_levels_in_order_with_stacked_rows(robot: Robot) -> None:
    stack = build_stack(robot)
    q = 0.5 * (robot.position_lower + robot.position_upper)  # no joint near its limits
    state = robot.state(q)
    compiled = stack.compile(state)
    assert compiled.names == ("safety", "obstacles", "noise", "reach", "secondary")
    assert [level.name for level in compiled.levels] == list(compiled.names)
    assert [level.m for level in compiled.levels] == [8, 1, 0, 6, 5]
    assert compiled.rows[0] == (TaskRows("velocity_limits", 0, 8), TaskRows("joint_limits", 8, 8))
    assert compiled.rows[1] == (TaskRows("obstacles_mode1", 0, 1),)
    assert compiled.rows[2] == ()
    assert compiled.rows[4] == (TaskRows("vehicle_yaw", 0, 1), TaskRows("posture", 1, 5))
    secondary = compiled.levels[4]
    yaw_level = stack.tasks["vehicle_yaw"].compile(state)
    posture_level = stack.tasks["posture"].compile(state)
    np.testing.assert_array_equal(secondary.A, np.vstack([yaw_level.A, posture_level.A]))
    np.testing.assert_array_equal(
        secondary.lower, np.concatenate([yaw_level.lower, posture_level.lower])
    )
    nonempty = stack.levels(state)
    assert [level.name for level in nonempty] == ["safety", "obstacles", "reach", "secondary"]


def test_enable_disable_switches_rows(robot: Robot) -> None:
    stack = build_stack(robot)
    state = robot.state(0.5 * (robot.position_lower + robot.position_upper))
    assert not stack.is_enabled("random_noise")
    stack.enable("random_noise")
    assert stack.compile(state).levels[2].m == 1
    # mode switch: mode 2 on, mode 1 off (the paper switches tasks in the hierarchy)
    stack.disable("obstacles_mode1")
    stack.enable("obstacles_mode2")
    compiled = stack.compile(state)
    assert compiled.levels[1].m == 0
    assert compiled.rows[1] == (TaskRows("obstacles_mode2", 0, 0),)
    stack.set_enabled("posture", False)
    assert stack.compile(state).levels[4].m == 1
    assert "posture" not in stack.enabled_tasks
    assert stack.level_of("ee_pose") == 3
    stack.disable("velocity_limits")
    stack.disable("joint_limits")
    assert stack.compile(state).levels[0].m == 0
    assert stack.compile(state).levels[0].n == robot.nv
    assert "(velocity_limits)" in repr(stack)


def test_stack_errors(robot: Robot) -> None:
    yaw = VehicleYaw(0.0)
    with pytest.raises(TaskError, match="no task named 'yaw'"):
        TaskStack([[yaw]]).enable("yaw")
    with pytest.raises(TaskError, match="two tasks are named"):
        TaskStack([[yaw], [VehicleYaw(1.0)]])
    with pytest.raises(TaskError, match="no tasks"):
        TaskStack([[yaw], []])
    with pytest.raises(TaskError, match="at least one level"):
        TaskStack([])
    with pytest.raises(TaskError, match="level names"):
        TaskStack([[yaw]], names=["a", "b"])
    with pytest.raises(TaskError, match="not a Task"):
        TaskStack([[yaw, "posture"]])  # type: ignore[list-item]
    with pytest.raises(TaskError, match="no task named"):
        TaskStack([[yaw]], disabled=["posture"])
    assert TaskStack([[yaw]]).level_names == ("level0",)
