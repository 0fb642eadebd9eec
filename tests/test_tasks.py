"""Task errors, Jacobians (against central finite differences with pin.integrate) and levels."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import finite_difference, finite_difference_rotation

from tpqp.errors import QuaternionError, TaskError
from tpqp.quaternions import as_unit_quaternion, quaternion_to_rotation, rotation_to_quaternion
from tpqp.robot import Robot, RobotState
from tpqp.tasks.base import SetBasedTask, Task
from tpqp.tasks.end_effector import EndEffectorOrientation, EndEffectorPose, EndEffectorPosition
from tpqp.tasks.joint_limits import JointLimits
from tpqp.tasks.posture import Posture
from tpqp.tasks.vehicle import VehicleDepth, VehiclePosition, VehicleYaw, wrap_angle
from tpqp.tasks.velocity_limits import VelocityLimits

FD_TOLERANCE = 1e-6  # absolute tolerance on Jacobian entries
SEEDS = [0, 1, 2, 3]


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


def random_state(robot: Robot, seed: int) -> RobotState:
    return robot.state(robot.random_configuration(np.random.default_rng(seed)))


class NaNJacobianState:
    """A state whose frame Jacobians are NaN (everything else delegates to a real state)."""

    def __init__(self, state: RobotState) -> None:
        self._state = state

    def __getattr__(self, name: str):
        return getattr(self._state, name)

    def frame_jacobian(self, name: str) -> np.ndarray:
        return np.full((6, self._state.robot.nv), np.nan)


# -- quaternions -------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
def test_quaternion_round_trip_matches_pinocchio(seed: int) -> None:
    rng = np.random.default_rng(seed)
    quaternion = rng.normal(size=4)
    quaternion /= np.linalg.norm(quaternion)
    rotation = quaternion_to_rotation(quaternion)
    expected = pin.Quaternion(quaternion).toRotationMatrix()  # Eigen coeffs are (x, y, z, w)
    np.testing.assert_allclose(rotation, expected, atol=1e-12)
    back = rotation_to_quaternion(rotation)
    np.testing.assert_allclose(back, quaternion * np.sign(quaternion[3]), atol=1e-12)


def test_quaternion_validation() -> None:
    with pytest.raises(QuaternionError, match="norm"):
        as_unit_quaternion([0.0, 0.0, 0.0, 1.1])
    with pytest.raises(TaskError, match="NaN"):
        as_unit_quaternion([0.0, np.nan, 0.0, 1.0])
    with pytest.raises(TaskError, match="4 numbers"):
        as_unit_quaternion([0.0, 0.0, 1.0])
    nearly = as_unit_quaternion([0.0, 0.0, 0.0, 1.0 + 5e-7])
    assert np.linalg.norm(nearly) == pytest.approx(1.0, abs=1e-15)


# -- end-effector pose ---------------------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("frame", ["end_effector", "tool", "link2"])
def test_pose_jacobian_matches_finite_differences(robot: Robot, seed: int, frame: str) -> None:
    state = random_state(robot, seed)
    task = EndEffectorPose(frame, [1.0, 0.0, 2.0], [0.0, 0.0, 0.0, 1.0])
    jacobian = task.compute_jacobian(state)
    expected_position = finite_difference(robot, state.q, lambda s: s.frame_position(frame))
    expected_rotation = finite_difference_rotation(robot, state.q, frame)
    np.testing.assert_allclose(jacobian[:3], expected_position, atol=FD_TOLERANCE)
    np.testing.assert_allclose(jacobian[3:], expected_rotation, atol=FD_TOLERANCE)


@pytest.mark.parametrize("seed", SEEDS)
def test_position_and_orientation_variants_are_row_subsets(robot: Robot, seed: int) -> None:
    state = random_state(robot, seed)
    position, quaternion = [0.5, -0.2, 1.0], [0.0, 0.0, np.sin(0.4), np.cos(0.4)]
    pose = EndEffectorPose("end_effector", position, quaternion)
    only_position = EndEffectorPosition("end_effector", position)
    only_orientation = EndEffectorOrientation("end_effector", quaternion)
    np.testing.assert_allclose(only_position.compute_error(state), pose.compute_error(state)[:3])
    np.testing.assert_allclose(only_orientation.compute_error(state), pose.compute_error(state)[3:])
    np.testing.assert_allclose(
        only_position.compute_jacobian(state), pose.compute_jacobian(state)[:3]
    )
    np.testing.assert_allclose(
        only_orientation.compute_jacobian(state), pose.compute_jacobian(state)[3:]
    )


def test_pose_error_is_zero_at_target_and_matches_definition(robot: Robot) -> None:
    state = random_state(robot, 5)
    placement = state.frame_placement("end_effector")
    task = EndEffectorPose(
        "end_effector", placement.translation, rotation_to_quaternion(placement.rotation)
    )
    np.testing.assert_allclose(task.compute_error(state), np.zeros(6), atol=1e-9)
    # target rotated 0.3 rad about world z, shifted by 0.1 m along x: error (0.1, 0, 0, 0, 0, 0.3)
    rotation_z = pin.exp3(np.array([0.0, 0.0, 0.3]))
    task.set_target(
        placement.translation + [0.1, 0.0, 0.0],
        rotation_to_quaternion(rotation_z @ placement.rotation),
    )
    np.testing.assert_allclose(task.compute_error(state), [0.1, 0.0, 0.0, 0.0, 0.0, 0.3], atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_pose_closed_loop_converges(robot: Robot, seed: int) -> None:
    """Integrating dq = J^+ K e drives the 6D error to zero (sign and frame conventions)."""
    start = robot.state(robot.neutral())
    rng = np.random.default_rng(seed)
    placement = start.frame_placement("end_effector")
    target_rotation = pin.exp3(rng.uniform(-0.4, 0.4, size=3)) @ placement.rotation
    task = EndEffectorPose(
        "end_effector",
        placement.translation + rng.uniform(-0.3, 0.3, size=3),
        rotation_to_quaternion(target_rotation),
        gain=2.0,
    )
    state = start
    initial = np.linalg.norm(task.compute_error(state))
    for _ in range(150):
        level = task.compile(state)
        dq = np.linalg.pinv(level.A) @ level.lower
        state = state.integrate(dq, 0.05)
    assert initial > 0.1
    assert np.linalg.norm(task.compute_error(state)) < 1e-4


def test_pose_compile_bounds_and_feedforward(robot: Robot) -> None:
    state = random_state(robot, 7)
    twist = [0.1, 0.0, -0.1, 0.0, 0.05, 0.0]
    task = EndEffectorPose(
        "end_effector", [1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0], gain=1.5, target_twist=twist
    )
    level = task.compile(state)
    assert (level.m, level.n) == (6, robot.nv)
    assert level.is_equality
    assert level.name == "ee_pose"
    np.testing.assert_allclose(level.lower, 1.5 * task.compute_error(state) + twist)
    np.testing.assert_allclose(level.A, state.frame_jacobian("end_effector"))
    task.set_target(twist=None)
    np.testing.assert_allclose(task.compile(state).lower, 1.5 * task.compute_error(state))


@pytest.mark.parametrize("kind", [EndEffectorPose, EndEffectorPosition, EndEffectorOrientation])
@pytest.mark.parametrize("with_twist", [False, True])
def test_frame_task_rows_match_their_definition(robot: Robot, kind: type, with_twist: bool) -> None:
    """Compiled rows of the frame tasks: A = J[rows], lower = upper = K e + twist[rows]."""
    state = random_state(robot, 11)
    task = kind("tool", gain=0.7)
    placement = state.frame_placement("tool")
    position = placement.translation + 0.2
    quaternion = rotation_to_quaternion(placement.rotation @ ROTATION_Z)
    if kind is not EndEffectorOrientation:
        task.set_target(position=position)
    if kind is not EndEffectorPosition:
        task.set_target(quaternion=quaternion)
    twist = np.array([0.1, -0.2, 0.05, 0.01, 0.02, -0.03])
    if with_twist:
        task.set_target(twist=twist)
    rows = {EndEffectorPose: slice(0, 6), EndEffectorPosition: slice(0, 3)}.get(kind, slice(3, 6))
    level = task.compile(state)
    expected = 0.7 * task.compute_error(state) + (twist[rows] if with_twist else 0.0)
    np.testing.assert_array_equal(level.A, state.frame_jacobian("tool")[rows])
    np.testing.assert_allclose(level.lower, expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(level.upper, level.lower)
    assert level.name == task.name and level.is_equality


ROTATION_Z = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)


def test_pose_target_validation() -> None:
    with pytest.raises(QuaternionError, match="ee_pose"):
        EndEffectorPose("end_effector", [0, 0, 0], [0.0, 0.0, 0.5, 0.5])
    with pytest.raises(TaskError, match="position"):
        EndEffectorPose("end_effector", [0, np.nan, 0], [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(TaskError, match="twist"):
        EndEffectorPose("end_effector", [0, 0, 0], [0, 0, 0, 1], target_twist=[0.0] * 5)
    task = EndEffectorPose("end_effector", [1, 2, 3], [0, 0, 0, 1])
    with pytest.raises(QuaternionError):
        task.set_target([4, 5, 6], [1.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(task.target_position, [1, 2, 3])  # unchanged on failure


def test_target_rotation_follows_every_new_quaternion_bit_for_bit() -> None:
    """The rotation is made again only for a quaternion of other bits than the last one (a
    target held still keeps it); a zero of the other sign is other bits."""
    half = np.sqrt(0.5)
    task = EndEffectorPose("end_effector", [0, 0, 0])
    np.testing.assert_array_equal(task.target_rotation, np.eye(3))
    for quaternion in (
        [0.0, 0.0, half, half],
        [0.0, 0.0, half, half],
        [half, 0.0, 0.0, half],
        [0.0, 0.0, half, half],
        [-0.0, 0.0, half, half],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0, -1.0],
    ):
        task.set_target(None, quaternion)
        expected = quaternion_to_rotation(quaternion)
        assert task.target_rotation.tobytes() == expected.tobytes()
        assert task.target_quaternion.tobytes() == as_unit_quaternion(quaternion).tobytes()
    with pytest.raises(QuaternionError):
        task.set_target(None, [0.0, 0.0, 0.0, 2.0])  # still refused when it repeats
    with pytest.raises(QuaternionError):
        task.set_target(None, [0.0, 0.0, 0.0, 2.0])
    assert task.target_rotation.tobytes() == quaternion_to_rotation([0, 0, 0, -1.0]).tobytes()


@pytest.mark.parametrize("gain", [0.0, -1.0, np.nan, np.inf, "fast"])
def test_bad_gain_raises(gain: object) -> None:
    with pytest.raises(TaskError, match="gain"):
        EndEffectorPosition("end_effector", [0, 0, 0], gain=gain)  # type: ignore[arg-type]


def test_nan_jacobian_raises_task_error_naming_the_task(robot: Robot) -> None:
    state = NaNJacobianState(random_state(robot, 0))
    task = EndEffectorPose("end_effector", [0, 0, 0], [0, 0, 0, 1], name="reach_valve")
    with pytest.raises(TaskError, match="reach_valve.*Jacobian"):
        task.compile(state)  # type: ignore[arg-type]


def test_nan_error_raises_task_error(robot: Robot) -> None:
    class NaNError(Task):
        def compute_error(self, state):
            return np.array([np.nan])

        def compute_jacobian(self, state):
            return np.zeros((1, state.robot.nv))

    with pytest.raises(TaskError, match="broken.*error"):
        NaNError("broken").compile(robot.state(robot.neutral()))


def test_unknown_frame_is_reported(robot: Robot) -> None:
    task = EndEffectorPosition("no_such_frame", [0, 0, 0])
    with pytest.raises(KeyError, match="no_such_frame"):
        task.compile(robot.state(robot.neutral()))


# -- joint limits --------------------------------------------------------------------------------
def middle_configuration(robot: Robot) -> np.ndarray:
    return 0.5 * (robot.position_lower + robot.position_upper)


def test_joint_limits_rows_only_within_buffer(robot: Robot) -> None:
    task = JointLimits(robot, buffer=0.1, gain=2.0)
    assert task.dof_names == tuple(robot.dof_names)  # every GIRONA dof has finite limits
    q = middle_configuration(robot)
    assert task.compile(robot.state(q)).m == 0
    joint2 = robot.dof_names.index("joint2")
    joint3 = robot.dof_names.index("joint3")
    q[joint2] = robot.position_lower[joint2] + 0.05  # inside the buffer
    q[joint3] = robot.position_upper[joint3] + 0.02  # beyond the limit
    level = task.compile(robot.state(q))
    assert level.m == 2
    assert task.active_dofs(robot.state(q)) == ("joint2", "joint3")
    np.testing.assert_array_equal(level.A[0], np.eye(robot.nv)[joint2])
    np.testing.assert_array_equal(level.A[1], np.eye(robot.nv)[joint3])
    np.testing.assert_allclose(level.lower[0], 2.0 * -0.05)
    np.testing.assert_allclose(level.upper[0], 2.0 * (robot.position_upper[joint2] - q[joint2]))
    assert level.upper[1] == pytest.approx(2.0 * -0.02)  # pushes joint3 back inside
    assert level.lower[1] < level.upper[1]
    q[joint2] = robot.position_lower[joint2] + 0.1001  # just outside the buffer
    assert task.compile(robot.state(q)).m == 1


@pytest.mark.parametrize("seed", SEEDS)
def test_joint_limits_jacobian_matches_finite_differences(robot: Robot, seed: int) -> None:
    task = JointLimits(robot)
    state = random_state(robot, seed)
    expected = finite_difference(robot, state.q, task.compute_value)
    np.testing.assert_allclose(task.compute_jacobian(state), expected, atol=FD_TOLERANCE)


def test_joint_limits_error_is_the_violation(robot: Robot) -> None:
    task = JointLimits(robot, dofs=["joint1", "joint2"])
    q = middle_configuration(robot)
    q[robot.dof_names.index("joint1")] = robot.position_upper[4] + 0.3
    np.testing.assert_allclose(task.compute_error(robot.state(q)), [-0.3, 0.0])
    with pytest.raises(TaskError, match="unknown dof"):
        JointLimits(robot, dofs=["elbow"])
    with pytest.raises(TaskError, match="buffer"):
        JointLimits(robot, buffer=-0.1)


# -- velocity limits -----------------------------------------------------------------------------
def test_velocity_limits_level(robot: Robot) -> None:
    task = VelocityLimits(robot, scale=0.5)
    level = task.compile(robot.state(robot.neutral()))
    np.testing.assert_array_equal(level.A, np.eye(robot.nv))
    np.testing.assert_allclose(level.upper, 0.5 * robot.velocity_limit)
    np.testing.assert_allclose(level.lower, -0.5 * robot.velocity_limit)
    assert not level.equality_mask.any()
    for scale in (0.0, 1.5, np.nan):
        with pytest.raises(TaskError, match="scale"):
            VelocityLimits(robot, scale=scale)


# -- vehicle -------------------------------------------------------------------------------------
def test_wrap_angle() -> None:
    np.testing.assert_allclose(wrap_angle(np.pi), np.pi)
    np.testing.assert_allclose(wrap_angle(-np.pi), np.pi)
    np.testing.assert_allclose(wrap_angle(3 * np.pi / 2), -np.pi / 2)
    angles = np.linspace(-20, 20, 401)
    wrapped = wrap_angle(angles)
    assert np.all((wrapped > -np.pi) & (wrapped <= np.pi))
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_vehicle_task_jacobians_match_finite_differences(robot: Robot, seed: int) -> None:
    state = random_state(robot, seed)
    yaw = VehicleYaw(0.3)
    expected_yaw = finite_difference(robot, state.q, lambda s: np.array([yaw.compute_value(s)]))
    np.testing.assert_allclose(yaw.compute_jacobian(state), expected_yaw, atol=FD_TOLERANCE)
    depth = VehicleDepth(2.0)
    expected_depth = finite_difference(robot, state.q, lambda s: s.frame_position("base_link")[2:])
    np.testing.assert_allclose(depth.compute_jacobian(state), expected_depth, atol=FD_TOLERANCE)
    position = VehiclePosition([0, 0, 1])
    expected_position = finite_difference(robot, state.q, lambda s: s.frame_position("base_link"))
    np.testing.assert_allclose(
        position.compute_jacobian(state), expected_position, atol=FD_TOLERANCE
    )


def test_vehicle_yaw_error_wraps(robot: Robot) -> None:
    q = robot.neutral()
    yaw_index = robot.dof_names.index("base_yaw")
    q[yaw_index] = -np.pi + 0.1
    task = VehicleYaw(np.pi - 0.1, gain=3.0)
    state = robot.state(q)
    np.testing.assert_allclose(task.compute_value(state), -np.pi + 0.1)
    np.testing.assert_allclose(task.compute_error(state), [-0.2], atol=1e-12)
    level = task.compile(state)
    np.testing.assert_allclose(level.A, np.eye(robot.nv)[yaw_index : yaw_index + 1])
    np.testing.assert_allclose(level.lower, [-0.6], atol=1e-12)
    with pytest.raises(TaskError, match="yaw"):
        VehicleYaw(np.nan)


def test_vehicle_depth_error(robot: Robot) -> None:
    q = robot.neutral()
    q[robot.dof_names.index("base_z")] = 1.5
    np.testing.assert_allclose(VehicleDepth(2.0).compute_error(robot.state(q)), [0.5])


# -- posture -------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
def test_posture_jacobian_matches_finite_differences(robot: Robot, seed: int) -> None:
    nominal = robot.random_configuration(np.random.default_rng(100 + seed))
    task = Posture(robot, nominal, gain=1.0)
    assert task.dofs == ("joint1", "joint2", "joint3", "joint4")
    state = random_state(robot, seed)
    # the task value is -error (error = q_nominal - q): J = d(-error)/dt
    expected = finite_difference(robot, state.q, lambda s: -task.compute_error(s))
    np.testing.assert_allclose(task.compute_jacobian(state), expected, atol=FD_TOLERANCE)
    arm = [robot.dof_names.index(name) for name in task.dofs]
    np.testing.assert_allclose(task.compute_error(state), (nominal - state.q)[arm])


def test_posture_validation(robot: Robot) -> None:
    with pytest.raises(TaskError, match="q_nominal"):
        Posture(robot, np.zeros(3))
    with pytest.raises(TaskError, match="unknown dof"):
        Posture(robot, robot.neutral(), dofs=["wrist"])
    with pytest.raises(TaskError, match="NaN"):
        Posture(robot, np.full(robot.nq, np.nan))


# -- generic set-based task ----------------------------------------------------------------------
class EndEffectorDepthBand(SetBasedTask):
    """Test task: end-effector z kept within [1, 3] m."""

    def compute_value(self, state):
        return state.frame_position("end_effector")[2:]

    def valid_set(self, state):
        return np.array([1.0]), np.array([3.0])

    def compute_jacobian(self, state):
        return state.frame_position_jacobian("end_effector")[2:]


@pytest.mark.parametrize(
    ("depth", "rows", "lower_sign"),
    [(2.0, 0, 0), (1.2, 1, -1), (0.8, 1, 1), (2.9, 1, -1), (3.5, 1, -1)],
)
def test_set_based_rows_within_buffer(robot: Robot, depth: float, rows: int, lower_sign: int):
    task = EndEffectorDepthBand("depth_band", gain=1.0, buffer=0.3)
    q = robot.neutral()
    ee_depth = robot.state(q).frame_position("end_effector")[2]
    q[robot.dof_names.index("base_z")] += depth - ee_depth
    state = robot.state(q)
    level = task.compile(state)
    assert level.m == rows
    if rows:
        assert np.sign(level.lower[0]) == lower_sign
        np.testing.assert_allclose(level.lower, 1.0 - depth, atol=1e-12)
        np.testing.assert_allclose(level.upper, 3.0 - depth, atol=1e-12)
        expected_error = np.clip(depth, 1.0, 3.0) - depth
        np.testing.assert_allclose(task.compute_error(state), [expected_error], atol=1e-12)
