"""Robot and RobotState: Jacobians against finite differences, limits, errors, immutability."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import finite_difference, finite_difference_rotation

from tpqp.errors import ConfigurationError, ModelFileError, UnknownFrameError
from tpqp.robot import Robot, RobotState, WorkspaceBox, example_robot_urdf

EPS = 1e-6  # finite-difference step
TOL = 1e-6  # Jacobian tolerance (central differences: error ~ EPS^2)


@pytest.fixture(scope="module")
def girona() -> Robot:
    return Robot.girona500()


@pytest.fixture(scope="module")
def panda_free() -> Robot:
    urdf, package_dir = example_robot_urdf("panda")
    return Robot.from_urdf(urdf, base="free", package_dirs=[package_dir])


def finite_difference_jacobian(robot: Robot, q: np.ndarray, frame: str) -> np.ndarray:
    """(6, nv) world-aligned Jacobian by central differences along pin.integrate."""
    linear = finite_difference(robot, q, lambda state: state.frame_position(frame), EPS)
    return np.vstack([linear, finite_difference_rotation(robot, q, frame, EPS)])


@pytest.mark.parametrize("frame", ["end_effector", "tool", "base_link", "link2", "link3", "jaw"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_girona_frame_jacobian_finite_differences(girona: Robot, frame: str, seed: int) -> None:
    q = girona.random_configuration(np.random.default_rng(seed))
    state = girona.state(q)
    jacobian = state.frame_jacobian(frame)
    assert jacobian.shape == (6, 8)
    np.testing.assert_allclose(jacobian, finite_difference_jacobian(girona, q, frame), atol=TOL)
    np.testing.assert_array_equal(state.frame_position_jacobian(frame), jacobian[:3])


@pytest.mark.parametrize("mode", [1, 2])
@pytest.mark.parametrize("seed", [3, 4])
def test_sphere_jacobians_finite_differences(girona: Robot, mode: int, seed: int) -> None:
    spheres = girona.safety_spheres(mode)
    q = girona.random_configuration(np.random.default_rng(seed))
    jacobians = girona.state(q).sphere_jacobians(spheres)
    assert jacobians.shape == (len(spheres), 3, 8)
    expected = finite_difference(girona, q, lambda state: state.sphere_centers(spheres), EPS)
    np.testing.assert_allclose(jacobians, expected, atol=TOL)


def test_sphere_centers_match_frame_placements(girona: Robot) -> None:
    state = girona.state(girona.random_configuration(np.random.default_rng(5)))
    for mode in (1, 2):
        spheres = girona.safety_spheres(mode)
        centers = state.sphere_centers(spheres)
        for sphere, center in zip(spheres.spheres, centers, strict=True):
            expected = state.frame_placement(sphere.frame).act(np.array(sphere.offset))
            np.testing.assert_allclose(center, expected, atol=1e-12)


@pytest.mark.parametrize("frame", ["panda_hand", "panda_link4", "panda_leftfinger"])
def test_panda_free_base_jacobian_finite_differences(panda_free: Robot, frame: str) -> None:
    q = panda_free.random_configuration(np.random.default_rng(7))
    jacobian = panda_free.state(q).frame_jacobian(frame)
    expected = finite_difference_jacobian(panda_free, q, frame)
    np.testing.assert_allclose(jacobian, expected, atol=TOL)


@pytest.mark.parametrize(
    ("name", "nq_fixed", "frame"), [("panda", 9, "panda_hand"), ("ur5", 6, "tool0")]
)
@pytest.mark.parametrize("base", ["fixed", "free"])
def test_example_robots_load(name: str, nq_fixed: int, frame: str, base: str) -> None:
    urdf, package_dir = example_robot_urdf(name)
    robot = Robot.from_urdf(urdf, base=base, package_dirs=[package_dir])
    extra_q, extra_v = (7, 6) if base == "free" else (0, 0)
    assert (robot.nq, robot.nv) == (nq_fixed + extra_q, nq_fixed + extra_v)
    assert len(robot.dof_names) == robot.nv
    assert robot.collision_model.ngeoms > 0
    q = robot.random_configuration(np.random.default_rng(0))
    assert np.all(q >= robot.position_lower - 1e-12)
    assert np.all(q <= robot.position_upper + 1e-12)
    state = robot.state(q)
    assert state.frame_jacobian(frame).shape == (6, robot.nv)
    assert len(state.collision_placements()) == robot.collision_model.ngeoms
    if base == "fixed":
        urdf_velocity = np.array(robot.model.velocityLimit)
        np.testing.assert_allclose(robot.velocity_limit, urdf_velocity)
        with pytest.raises(pytest.importorskip("tpqp.errors").SphereModeError, match=name):
            robot.safety_spheres(1)


def test_limits_and_velocity(girona: Robot) -> None:
    np.testing.assert_allclose(girona.position_lower[:4], [-20, -20, -10, -2 * np.pi])
    np.testing.assert_allclose(girona.position_upper[:4], [20, 20, 6, 2 * np.pi])
    np.testing.assert_allclose(girona.velocity_limit, [0.5, 0.25, 0.4, 0.3, 0.8, 0.8, 0.8, 0.8])
    assert not girona.position_lower.flags.writeable
    box = WorkspaceBox(lower=(-1, -2, -3), upper=(1, 2, 3), yaw=(-1, 1))
    small = Robot.girona500(workspace=box)
    np.testing.assert_allclose(small.position_lower[:4], [-1, -2, -3, -1])
    rng = np.random.default_rng(11)
    samples = np.array([small.random_configuration(rng) for _ in range(200)])
    assert np.all(samples >= small.position_lower) and np.all(samples <= small.position_upper)
    assert samples[:, 7].max() - samples[:, 7].min() > 10.0  # joint4 spans two turns


def test_free_base_limits_from_workspace() -> None:
    robot = Robot.from_urdf(Robot.girona500().urdf_path, base="free")
    assert (robot.nq, robot.nv) == (11, 10)
    np.testing.assert_allclose(robot.position_lower[:3], [-20, -20, -10])
    np.testing.assert_allclose(robot.position_upper[:3], [20, 20, 6])
    assert robot.dof_names[:6] == ["base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz"]


def test_base_joint_moves_base_link(girona: Robot) -> None:
    q = np.zeros(8)
    q[:4] = [1.0, -2.0, 3.0, np.pi / 2]
    placement = girona.state(q).frame_placement("base_link")
    np.testing.assert_allclose(placement.translation, [1, -2, 3], atol=1e-12)
    np.testing.assert_allclose(placement.rotation, pin.rpy.rpyToMatrix(0, 0, np.pi / 2), atol=1e-12)


def test_collision_placements(girona: Robot) -> None:
    q = np.zeros(8)
    q[:3] = [1.0, 0.0, 0.0]
    placements = girona.state(q).collision_placements()
    assert len(placements) == girona.collision_model.ngeoms == 18
    name, geometry, placement = placements[0]
    assert name == "base_link_0"
    assert geometry.radius == pytest.approx(0.154)
    np.testing.assert_allclose(placement.translation, [1 - 0.049, 0, 0.361], atol=1e-12)
    np.testing.assert_allclose(placement.rotation[:, 2], [1, 0, 0], atol=1e-12)  # along x


def test_integrate_returns_new_state(girona: Robot) -> None:
    state = girona.state(np.zeros(8))
    position_before = state.frame_position("end_effector")
    dq = np.array([0.5, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    moved = state.integrate(dq, 0.1)
    assert isinstance(moved, RobotState) and moved is not state
    np.testing.assert_array_equal(state.q, np.zeros(8))
    np.testing.assert_array_equal(state.frame_position("end_effector"), position_before)
    np.testing.assert_allclose(moved.q, pin.integrate(girona.model, np.zeros(8), dq * 0.1))
    assert moved.q[0] == pytest.approx(0.05)


def test_state_is_immutable(girona: Robot) -> None:
    q = np.zeros(8)
    state = girona.state(q)
    assert not state.q.flags.writeable
    with pytest.raises(ValueError):
        state.q[0] = 1.0
    q[0] = 5.0  # the caller's array is copied
    assert state.q[0] == 0.0
    with pytest.raises(AttributeError):
        state.q = np.ones(8)  # type: ignore[misc]
    placement = state.frame_placement("tool")
    placement.translation = np.array([9.0, 9.0, 9.0])
    assert state.frame_position("tool")[0] != 9.0


def test_state_of_an_array_equals_the_state_of_a_list(girona: Robot) -> None:
    """A float64 vector (the control step's case, checked by one sum of squares) and any other
    sequence give the same state."""
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = rng.uniform(-0.5, 0.5, size=8)
        from_array, from_list = girona.state(q), girona.state(q.tolist())
        assert from_array.q.tobytes() == from_list.q.tobytes()
        assert from_array.q is not q and not from_array.q.flags.writeable
        assert from_array.frame_jacobian("tool").tobytes() == (
            from_list.frame_jacobian("tool").tobytes()
        )
        strided = np.repeat(q, 2)[::2]  # not contiguous: copied contiguous
        assert girona.state(strided).q.tobytes() == from_list.q.tobytes()


def test_states_reusing_pinocchio_data_stay_independent(girona: Robot) -> None:
    """States reuse the pin.Data of collected states: a live state never changes, and a state
    built on reused data equals one built on fresh data."""
    rng = np.random.default_rng(3)
    configurations = [rng.uniform(-0.5, 0.5, size=8) for _ in range(12)]
    expected = []
    for q in configurations:
        data = girona.model.createData()
        pin.forwardKinematics(girona.model, data, q)
        pin.updateFramePlacements(girona.model, data)
        jacobian = pin.computeFrameJacobian(
            girona.model, data, q, girona.frame_id("tool"), pin.LOCAL_WORLD_ALIGNED
        )
        expected.append((data.oMf[girona.frame_id("tool")].translation.copy(), jacobian))
    kept = girona.state(configurations[0])
    for index, q in enumerate(configurations):
        state = girona.state(q)  # the previous loop state is collected here: its data reused
        np.testing.assert_allclose(state.frame_position("tool"), expected[index][0], atol=1e-12)
        np.testing.assert_allclose(state.frame_jacobian("tool"), expected[index][1], atol=1e-12)
        moved = state.integrate(np.ones(8), 0.1)
        del moved
        np.testing.assert_allclose(kept.frame_position("tool"), expected[0][0], atol=1e-12)
    assert 0 < len(girona._data_pool) <= 8
    # copies of an immutable state are the state itself: no second owner of its pin.Data
    assert copy.copy(kept) is kept and copy.deepcopy(kept) is kept


@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.zeros(7), "shape"),
        (np.array([0, 0, np.nan, 0, 0, 0, 0, 0.0]), "indices \\[2\\]"),
        (np.full(8, np.inf), "non-finite"),
        (np.array([0, 0, 0, 0, 1e200, 0, 0, 0.0]), "q\\[4\\] .* is beyond"),
        ("abc", "numeric"),
    ],
)
def test_bad_configuration(girona: Robot, q: object, message: str) -> None:
    with pytest.raises(ConfigurationError, match=message):
        girona.state(q)  # type: ignore[arg-type]


def test_bad_velocity_and_quaternion(girona: Robot, panda_free: Robot) -> None:
    state = girona.state(np.zeros(8))
    with pytest.raises(ConfigurationError, match="dq"):
        state.integrate(np.zeros(3), 0.1)
    with pytest.raises(ConfigurationError, match="dq"):
        state.integrate(np.full(8, np.nan), 0.1)
    with pytest.raises(ConfigurationError, match="dt"):
        state.integrate(np.zeros(8), float("nan"))
    q = panda_free.neutral()
    q[3:7] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(ConfigurationError, match="quaternion"):
        panda_free.state(q)
    with pytest.raises(ConfigurationError, match="velocity_limit"):
        Robot.from_urdf(girona.urdf_path, velocity_limit=np.ones(3))
    with pytest.raises(ConfigurationError, match="base kind"):
        Robot.from_urdf(girona.urdf_path, base="planar6")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="lower < upper"):
        WorkspaceBox(lower=(0, 0, 0), upper=(0, 1, 1))


def test_unknown_frame(girona: Robot) -> None:
    with pytest.raises(UnknownFrameError, match="gripper_tip") as info:
        girona.frame_id("gripper_tip")
    assert "end_effector" in str(info.value)
    assert isinstance(info.value, KeyError)
    with pytest.raises(UnknownFrameError):
        girona.state(np.zeros(8)).frame_position("nope")
    assert girona.has_frame("tool") and not girona.has_frame("nope")


BAD_URDFS = {
    "not_xml.urdf": ("this is not <xml", "not valid XML"),
    "no_robot.urdf": ("<?xml version='1.0'?><model name='x'><link name='a'/></model>", "<robot>"),
    "no_link.urdf": ("<?xml version='1.0'?><robot name='x'></robot>", "no <link>"),
    "bad_joint.urdf": (
        "<?xml version='1.0'?><robot name='x'><link name='a'/>"
        "<joint name='j' type='revolute'><parent link='a'/><child link='missing'/>"
        "<axis xyz='0 0 1'/><limit lower='0' upper='1' effort='1' velocity='1'/></joint></robot>",
        "joint 'j': its child link 'missing' is not declared",
    ),
    "missing_mesh.urdf": (
        "<?xml version='1.0'?><robot name='x'><link name='a'><collision><geometry>"
        "<mesh filename='package://nowhere/none.stl'/></geometry></collision></link></robot>",
        "Pinocchio could not parse",
    ),
}


@pytest.mark.parametrize("file_name", sorted(BAD_URDFS))
def test_bad_urdf_raises_model_file_error(tmp_path: Path, file_name: str) -> None:
    text, message = BAD_URDFS[file_name]
    path = tmp_path / file_name
    path.write_text(text)
    with pytest.raises(ModelFileError, match=message) as info:
        Robot.from_urdf(path, base="fixed")
    assert file_name in str(info.value)


def test_missing_urdf_file(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="not found"):
        Robot.from_urdf(tmp_path / "absent.urdf")
    with pytest.raises(ModelFileError, match="not found"):
        example_robot_urdf("no_such_robot")
