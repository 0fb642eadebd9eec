"""The bundled BlueROV2-Heavy-class URDF against the published figures it was written from.

The arm's forward kinematics is checked against the standard DH parameters of the Reach Alpha 5
datasheet, the vehicle's collision bodies against its published outer size, the masses and
limits against the figures in the URDF's header (bluerov2_alpha5_facts.md).
"""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin
import pytest

from tpqp.resources import bluerov2_urdf, bundled_robots
from tpqp.robot import Robot

#: (theta offset, d, a, alpha) of the four rows, [rad] and [m].
DH_ROWS = (
    (0.0, 0.0462, 0.020, math.pi / 2),
    (math.atan(40.0 / 145.3), 0.0, 0.1507, 0.0),
    (0.0, 0.0, 0.020, -math.pi / 2),
    (0.0, -0.180, 0.0, 0.0),
)
ARM_JOINTS = ("slew", "shoulder", "elbow", "wrist_roll")


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@pytest.fixture(scope="module")
def rov() -> Robot:
    return Robot.from_urdf(bluerov2_urdf(), base="planar4")


def test_bundled_and_loadable_with_planar4(rov: Robot) -> None:
    assert bundled_robots()["bluerov2_alpha5"] == bluerov2_urdf()
    assert rov.name == "bluerov2_alpha5"
    assert rov.nq == rov.nv == 8
    assert rov.dof_names == ["base_x", "base_y", "base_z", "base_yaw", *ARM_JOINTS]


@pytest.mark.parametrize("seed", range(6))
def test_arm_forward_kinematics_is_the_datasheet_dh_chain(rov: Robot, seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = rov.random_configuration(rng)
    state = rov.state(q)
    base_to_world = state.frame_placement("alpha_base")
    wrist_in_base = (base_to_world.inverse() * state.frame_placement("wrist_end")).homogeneous
    expected = np.eye(4)
    for value, (offset, d, a, alpha) in zip(q[4:], DH_ROWS, strict=True):
        expected = expected @ dh_transform(value + offset, d, a, alpha)
    np.testing.assert_allclose(wrist_in_base, expected, atol=1e-6)
    # every intermediate DH frame too: joint i+1's axis is z_i
    partial = np.eye(4)
    for index, (value, (offset, d, a, alpha)) in enumerate(zip(q[4:], DH_ROWS, strict=True)):
        if index < 3:
            partial = partial @ dh_transform(value + offset, d, a, alpha)
            joint_id = rov.model.getJointId(ARM_JOINTS[index + 1])
            joint_in_base = base_to_world.inverse() * pin.SE3(state_joint(state, joint_id))
            np.testing.assert_allclose(joint_in_base.translation, partial[:3, 3], atol=1e-6)
            np.testing.assert_allclose(joint_in_base.rotation[:, 2], partial[:3, 2], atol=1e-6)


def state_joint(state: object, joint_id: int) -> pin.SE3:
    """World placement of a joint, from a fresh forward-kinematics pass (test-only)."""
    robot = state.robot  # type: ignore[attr-defined]
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, state.q)  # type: ignore[attr-defined]
    return data.oMi[joint_id]


def test_mount_tool_and_joint_ranges(rov: Robot) -> None:
    state = rov.state(rov.neutral())
    np.testing.assert_allclose(state.frame_position("alpha_base"), [0.24, -0.10, 0.03])
    # the slew axis points forward
    slew_axis = state.frame_rotation("alpha_base")[:, 2]
    np.testing.assert_allclose(slew_axis, [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(state.frame_position("camera"), [0.21, 0.0, 0.015])
    # end_effector is wrist_end with z out of the wrist; the jaw tip 0.07 m beyond
    wrist = state.frame_placement("wrist_end")
    tool = state.frame_placement("tool")
    np.testing.assert_allclose(
        tool.translation, wrist.translation - 0.07 * wrist.rotation[:, 2], atol=1e-12
    )
    np.testing.assert_allclose(rov.position_lower[4:], [0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(rov.position_upper[4:], [6.10, 3.49, 3.22, 3.22])
    np.testing.assert_allclose(rov.velocity_limit[4:], [0.5, 1.0, 1.0, 1.0])


def extent(geometry: coal.CollisionGeometry, rotation: np.ndarray) -> np.ndarray:
    """Exact half-extent along the world axes of a box, a z cylinder or a sphere."""
    if isinstance(geometry, coal.Box):
        return np.abs(rotation) @ np.asarray(geometry.halfSide)
    if isinstance(geometry, coal.Cylinder):
        axis = rotation[:, 2]
        return np.abs(axis) * geometry.halfLength + geometry.radius * np.sqrt(1.0 - axis**2)
    assert isinstance(geometry, coal.Sphere)
    return np.full(3, geometry.radius)


def test_vehicle_size_and_mass(rov: Robot) -> None:
    lower, upper = np.full(3, np.inf), np.full(3, -np.inf)
    for obj in rov.collision_model.geometryObjects:
        if rov.model.frames[obj.parentFrame].name != "base_link":
            continue
        half = extent(obj.geometry, obj.placement.rotation)
        lower = np.minimum(lower, obj.placement.translation - half)
        upper = np.maximum(upper, obj.placement.translation + half)
    np.testing.assert_allclose(upper - lower, [0.457, 0.575, 0.254], atol=1.5e-3)
    np.testing.assert_allclose(0.5 * (upper + lower), [0.0, 0.0, 0.0], atol=2e-3)
    masses = [inertia.mass for inertia in rov.model.inertias]
    arm = 0.23 + 0.16 + 0.38 + 0.14 + 0.36
    assert 11.0 <= masses[1] - 0.23 <= 13.0  # the base joint carries base_link and alpha_base
    assert math.isclose(sum(masses[1:]) - masses[1] + 0.23, arm, rel_tol=1e-9)
