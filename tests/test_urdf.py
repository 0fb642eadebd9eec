"""The bundled GIRONA 500 URDF against the published facts, and Pinocchio against yourdfpy."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from tpqp.resources import girona500_urdf
from tpqp.robot import Robot

# Facts (shared/reference/girona500_facts.md): origin, axis, limits of every arm joint.
ARM_JOINTS = {
    "joint1": ((0.0, 0.0, 0.0), (0, 0, 1), (-0.43, 1.54)),
    "joint2": ((0.1065, 0.0, 0.0), (0, 1, 0), (-0.10, 1.45)),
    "joint3": ((0.23332, 0.0, 0.0), (0, 1, 0), (-1.22, 0.645)),
    "joint4": ((0.103, 0.0, 0.201), (0, 0, 1), (-2 * np.pi, 2 * np.pi)),
}
MOUNT = (0.74, 0.0, 0.372)  # base_link -> arm_base (documented choice in the URDF)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


@pytest.fixture(scope="module")
def urdf_joints() -> dict[str, ET.Element]:
    root = ET.parse(girona500_urdf()).getroot()
    return {j.get("name"): j for j in root.findall("joint")}


def _floats(text: str | None) -> tuple[float, ...]:
    assert text is not None
    return tuple(float(v) for v in text.split())


def test_sizes_and_dof_names(robot: Robot) -> None:
    assert (robot.nq, robot.nv) == (8, 8)
    assert robot.dof_names == [
        "base_x",
        "base_y",
        "base_z",
        "base_yaw",
        "joint1",
        "joint2",
        "joint3",
        "joint4",
    ]


def test_end_effector_at_zero_configuration(robot: Robot) -> None:
    state = robot.state(np.zeros(8))
    np.testing.assert_allclose(state.frame_position("end_effector"), [1.183, 0.0, 0.63], atol=0.02)
    # in the arm base frame the facts give (0.4428, 0, 0.251)
    arm_base = state.frame_placement("arm_base")
    in_arm_base = arm_base.actInv(state.frame_position("end_effector"))
    np.testing.assert_allclose(in_arm_base, [0.4428, 0.0, 0.251], atol=1e-3)


@pytest.mark.parametrize("name", sorted(ARM_JOINTS))
def test_joint_origin_axis_limits_match_facts(
    robot: Robot, urdf_joints: dict[str, ET.Element], name: str
) -> None:
    origin, axis, (lower, upper) = ARM_JOINTS[name]
    joint = urdf_joints[name]
    assert joint.get("type") == "revolute"
    np.testing.assert_allclose(_floats(joint.find("origin").get("xyz")), origin, atol=1e-9)
    np.testing.assert_allclose(_floats(joint.find("origin").get("rpy")), 0.0, atol=1e-12)
    np.testing.assert_allclose(_floats(joint.find("axis").get("xyz")), axis)
    limit = joint.find("limit")
    np.testing.assert_allclose(
        [float(limit.get("lower")), float(limit.get("upper"))], [lower, upper], atol=1e-5
    )
    assert float(limit.get("velocity")) == pytest.approx(0.8)
    # the same numbers reached the Pinocchio model and the Robot's limit vectors
    index = robot.dof_names.index(name)
    np.testing.assert_allclose(
        [robot.position_lower[index], robot.position_upper[index]], [lower, upper], atol=1e-5
    )
    assert robot.velocity_limit[index] == pytest.approx(0.8)
    model = robot.model
    joint_id = model.getJointId(name)
    # Pinocchio folds the fixed arm mount into joint1's placement
    folded = np.add(origin, MOUNT) if name == "joint1" else origin
    np.testing.assert_allclose(model.jointPlacements[joint_id].translation, folded, atol=1e-9)
    # the joint axis, measured: a small joint motion rotates the child about it
    q = np.zeros(8)
    q[index] = 1e-3
    state0, state1 = robot.state(np.zeros(8)), robot.state(q)
    delta = state0.frame_rotation(f"link{name[-1]}").T @ state1.frame_rotation(f"link{name[-1]}")
    np.testing.assert_allclose(pin.log3(delta) / 1e-3, axis, atol=1e-9)


def test_arm_mount_and_fixed_frames(urdf_joints: dict[str, ET.Element]) -> None:
    mount = urdf_joints["arm_mount"]
    assert mount.get("type") == "fixed"
    np.testing.assert_allclose(_floats(mount.find("origin").get("xyz")), MOUNT)
    ee = urdf_joints["end_effector_joint"]
    assert (ee.find("parent").get("link"), ee.get("type")) == ("link4", "fixed")
    np.testing.assert_allclose(_floats(ee.find("origin").get("xyz")), (0.0, 0.0, 0.05))


@pytest.mark.parametrize("seed", range(5))
def test_tool_is_0166_below_end_effector(robot: Robot, seed: int) -> None:
    state = robot.state(robot.random_configuration(np.random.default_rng(seed)))
    ee = state.frame_placement("end_effector")
    np.testing.assert_allclose(ee.actInv(state.frame_position("tool")), [0, 0, 0.166], atol=1e-12)
    np.testing.assert_allclose(state.frame_rotation("tool"), ee.rotation, atol=1e-12)


def test_vehicle_bounding_box_matches_facts(robot: Robot) -> None:
    """Extreme points of the vehicle primitives vs the published bounding box."""
    state = robot.state(np.zeros(8))
    corners = []
    for name, geometry, placement in state.collision_placements():
        if not name.startswith("base_link"):
            continue
        if hasattr(geometry, "halfSide"):
            signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            local = signs * geometry.halfSide
        else:
            angle = np.linspace(0, 2 * np.pi, 721)
            ring = np.stack([np.cos(angle), np.sin(angle)], axis=1) * geometry.radius
            local = np.vstack(
                [
                    np.column_stack([ring, np.full(721, z)])
                    for z in (-geometry.halfLength, geometry.halfLength)
                ]
            )
        corners.append(local @ placement.rotation.T + placement.translation)
    points = np.vstack(corners)
    mast_top = points[:, 2].min()
    assert mast_top == pytest.approx(-0.77, abs=0.01)
    body = points[points[:, 2] > -0.55]  # without the antenna mast
    np.testing.assert_allclose(body.min(axis=0), [-0.83, -0.504, -0.496], atol=0.015)
    np.testing.assert_allclose(body.max(axis=0), [0.71, 0.504, 0.519], atol=0.015)


def test_visual_equals_collision_geometry(robot: Robot) -> None:
    collision = robot.collision_model.geometryObjects
    visual = robot.visual_model.geometryObjects
    assert len(collision) == len(visual) == 18
    for c, v in zip(collision, visual, strict=True):
        assert type(c.geometry) is type(v.geometry)
        assert c.parentJoint == v.parentJoint
        assert c.placement.isApprox(v.placement)
        assert not c.meshPath or c.meshPath in ("BOX", "CYLINDER")


@pytest.mark.parametrize("seed", range(4))
def test_pinocchio_matches_yourdfpy(robot: Robot, seed: int) -> None:
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(girona500_urdf()), load_meshes=False, build_scene_graph=True)
    rng = np.random.default_rng(seed)
    q = np.zeros(8)
    q[4:] = rng.uniform(robot.position_lower[4:], robot.position_upper[4:])
    urdf.update_cfg({f"joint{i + 1}": q[4 + i] for i in range(4)})
    state = robot.state(q)
    base = state.frame_placement("base_link")
    for link in urdf.link_map:
        expected = urdf.get_transform(frame_to=link, frame_from="base_link")
        actual = (base.inverse() * state.frame_placement(link)).homogeneous
        np.testing.assert_allclose(actual, expected, atol=1e-9, err_msg=link)


def test_meshcat_visualizer_accepts_models(robot: Robot) -> None:
    """The viewer class can be built from the models (no server is started)."""
    pytest.importorskip("meshcat")
    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
    assert viz.visual_model.ngeoms == robot.visual_model.ngeoms
