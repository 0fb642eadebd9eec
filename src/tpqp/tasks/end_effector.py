"""Frame pose tasks: 6D pose, position only, orientation only.

Conventions (consistent with ``LOCAL_WORLD_ALIGNED`` Jacobians
:math:`J = [J_v; J_\\omega]`, world-frame linear velocity of the frame origin and world-frame
angular velocity):

.. math::

    \\tilde\\sigma = \\begin{bmatrix} p^* - p \\\\ \\log_3(R^* R^T) \\end{bmatrix},
    \\qquad J_{task} = J_{frame}(q).

The task *value* whose derivative the Jacobian is, is the frame position :math:`p(q)` and the
frame orientation :math:`R(q)` with the world-frame rotation-vector derivative
:math:`\\omega = \\lim_{h\\to 0} \\log_3(R(q + h\\delta) R(q)^T)/h`; for these
:math:`J_{frame}` is exact. Closing the loop with :math:`J\\dot q = K\\tilde\\sigma` gives
:math:`\\dot p = K(p^* - p)` and :math:`\\omega = K\\log_3(R^*R^T)`, which shrinks the rotation
angle of :math:`R^* R^T` at rate :math:`K` about a fixed axis (the angular error and
:math:`\\omega` are collinear), so both errors decay exponentially.

An optional feed-forward target twist :math:`(v^*, \\omega^*)` (world frame) tracks moving
targets: :math:`J\\dot q = K\\tilde\\sigma + [v^*; \\omega^*]`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from tpqp.errors import TaskError
from tpqp.finite import all_finite
from tpqp.levels import MAX_MAGNITUDE, Level
from tpqp.quaternions import as_unit_quaternion, unit_quaternion_to_rotation
from tpqp.tasks.base import FloatArray, StateLike, Task
from tpqp.tasks.equality_kernels import pose_target

_FLOAT64 = np.dtype(np.float64)
_POSITION_ROWS = slice(0, 3)
_ORIENTATION_ROWS = slice(3, 6)
_NO_TWIST = np.zeros(0)
_NO_TWIST.setflags(write=False)


def _finite_vector(values: ArrayLike | None, size: int, what: str) -> FloatArray | None:
    """``values`` as a fresh finite ``(size,)`` float array, or ``None`` when ``None``."""
    if values is None:
        return None
    try:
        array = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise TaskError(f"{what}: cannot read {values!r} as {size} numbers") from exc
    if array.shape != (size,):
        raise TaskError(f"{what}: expected {size} numbers, got {array.size}")
    if not all_finite(array):
        raise TaskError(f"{what}: NaN or inf entry in {array.tolist()}")
    return array


class EndEffectorPose(Task):
    """6D pose task of a frame: :math:`[p^* - p;\\; \\log_3(R^* R^T)]`, Jacobian
    :math:`J_{frame}` (``LOCAL_WORLD_ALIGNED``).

    Args:
        frame: Frame name (e.g. ``"end_effector"``, ``"tool"``).
        target_position: Target origin :math:`p^*` in the world frame (m), 3 numbers.
        target_quaternion: Target orientation :math:`R^*` as ``(x, y, z, w)``.
        gain: Feedback gain :math:`K` (1/s).
        target_twist: Optional feed-forward world-frame twist ``(vx, vy, vz, wx, wy, wz)``.
        name: Task name (default ``"ee_pose"``).

    Raises:
        TaskError: NaN/inf or wrongly sized target, bad gain.
        QuaternionError: ``target_quaternion`` norm differs from 1 by more than 1e-6.
    """

    _rows = slice(0, 6)

    def __init__(
        self,
        frame: str,
        target_position: ArrayLike | None = None,
        target_quaternion: ArrayLike | None = None,
        gain: float = 1.0,
        target_twist: ArrayLike | None = None,
        name: str = "ee_pose",
    ) -> None:
        super().__init__(name, gain)
        if not isinstance(frame, str) or not frame:
            raise TaskError(f"task '{name}': frame must be a non-empty string, got {frame!r}")
        self._frame = frame
        self._target_position = np.zeros(3)
        self._target_quaternion = np.array([0.0, 0.0, 0.0, 1.0])
        self._target_rotation = np.eye(3)
        self._rotation_source = b""  # bytes of the quaternion _target_rotation was made of
        self._target_twist: FloatArray | None = None
        self.set_target(target_position, target_quaternion, target_twist)

    @property
    def frame(self) -> str:
        """Name of the controlled frame."""
        return self._frame

    @property
    def target_position(self) -> FloatArray:
        """Target position (world, m), a copy."""
        return self._target_position.copy()

    @property
    def target_quaternion(self) -> FloatArray:
        """Target orientation ``(x, y, z, w)``, a copy."""
        return self._target_quaternion.copy()

    @property
    def target_rotation(self) -> FloatArray:
        """Target rotation matrix (world), a copy."""
        return self._target_rotation.copy()

    @property
    def target_twist(self) -> FloatArray | None:
        """Feed-forward twist (world, 6 numbers) or ``None``, a copy."""
        return None if self._target_twist is None else self._target_twist.copy()

    def set_target(
        self,
        position: ArrayLike | None = None,
        quaternion: ArrayLike | None = None,
        twist: ArrayLike | None = None,
    ) -> None:
        """Replace the target (for moving waypoints); ``None`` keeps a component unchanged,
        except ``twist`` which is cleared when ``None``.

        Args:
            position: New target position (world, m).
            quaternion: New target orientation ``(x, y, z, w)``.
            twist: Feed-forward world twist ``(v, omega)``; ``None`` removes it.

        Raises:
            TaskError: NaN/inf or wrong size; the task is left unchanged.
            QuaternionError: Non-unit quaternion; the task is left unchanged.
        """
        what = f"task '{self._name}' target"
        new_position = _finite_vector(position, 3, f"{what} position")
        new_quaternion = (
            None
            if quaternion is None
            else as_unit_quaternion(quaternion, f"{what} quaternion (x, y, z, w)")
        )
        new_twist = _finite_vector(twist, 6, f"{what} twist")
        if new_position is not None:
            self._target_position = new_position
        if new_quaternion is not None:
            # the quaternion the rotation was made of, bit for bit (a target held still): the
            # same rotation
            key = new_quaternion.tobytes()
            if key != self._rotation_source:
                self._target_rotation = unit_quaternion_to_rotation(new_quaternion)
                self._rotation_source = key
            self._target_quaternion = new_quaternion
        self._target_twist = new_twist

    def compile(self, state: StateLike) -> Level:
        """Equality rows ``J dq = gain * error (+ twist)`` of this task (:meth:`Task.compile`,
        the same numbers, without its generic conversions); anything the level's one check
        refuses goes through :meth:`Task.compile`, which names it."""
        owner = type(self)
        if owner is EndEffectorPose:
            level = self._compile_pose(state)
            if level is not None:
                return level
        if not (
            owner.compute_error is EndEffectorPose.compute_error
            and owner.compute_jacobian is EndEffectorPose.compute_jacobian
            and owner.compute_feedforward is EndEffectorPose.compute_feedforward
        ):
            return super().compile(state)
        rows = self._rows
        error = self._full_error(state)[rows]
        jacobian = np.asarray(state.frame_jacobian(self._frame))[rows]
        target_velocity = self._gain * error
        if self._target_twist is not None:
            target_velocity = target_velocity + self._target_twist[rows]
        if (
            jacobian.dtype == _FLOAT64
            and jacobian.flags.c_contiguous
            and jacobian.shape == (error.shape[0], state.robot.nv)
        ):
            level = Level._try_equality_rows(jacobian, target_velocity, self._name)
            if level is not None:
                return level
        return super().compile(state)

    def _compile_pose(self, state: StateLike) -> Level | None:
        """The 6-D pose rows in one frame lookup and one compiled call
        (:func:`~tpqp.tasks.equality_kernels.pose_target`), the numbers of the general way;
        ``None`` when the state's type has no
        :meth:`~tpqp.robot.RobotState.frame_pose_jacobian` or
        the rows are not a valid level (the general way names what is wrong)."""
        # a state type of its own that reads both in one lookup (a wrapper that delegates
        # attributes may redefine frame_jacobian or frame_placement: it goes the general way)
        if getattr(type(state), "frame_pose_jacobian", None) is None:
            return None
        homogeneous, jacobian = state.frame_pose_jacobian(self._frame)  # type: ignore[attr-defined]
        if not (
            jacobian.dtype == _FLOAT64
            and jacobian.flags.c_contiguous
            and jacobian.flags.owndata
            and jacobian.shape == (6, state.robot.nv)
        ):
            return None
        # R^T laid out as the general way's placement.rotation.T (a C-contiguous 3 x 3), so
        # that the product is the same one: ndarray.dot and @ of two C-contiguous float64
        # matrices make the same BLAS call (dot without the ufunc machinery of @)
        rotation_t = homogeneous[:3, :3].T.copy()
        rotation_error = pin.log3(self._target_rotation.dot(rotation_t))
        twist = _NO_TWIST if self._target_twist is None else self._target_twist
        target, valid = pose_target(
            homogeneous,
            self._target_position,
            rotation_error,
            self._gain,
            twist,
            jacobian,
            MAX_MAGNITUDE,
        )
        if not valid:
            return None
        return Level._checked_equality_rows(jacobian, target, self._name)

    def _full_error(self, state: StateLike) -> FloatArray:
        placement = state.frame_placement(self._frame)
        error = np.empty(6)
        error[_POSITION_ROWS] = self._target_position - placement.translation
        error[_ORIENTATION_ROWS] = pin.log3(self._target_rotation @ placement.rotation.T)
        return error

    def compute_error(self, state: StateLike) -> FloatArray:
        """:math:`[p^* - p;\\; \\log_3(R^* R^T)]` restricted to this task's rows."""
        return self._full_error(state)[self._rows]  # Task.compile checks it

    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """Rows of the ``LOCAL_WORLD_ALIGNED`` frame Jacobian ``(m, nv)``."""
        return np.asarray(state.frame_jacobian(self._frame))[self._rows]

    def compute_feedforward(self, state: StateLike) -> FloatArray | None:
        """The target twist rows, if a twist was given."""
        if self._target_twist is None:
            return None
        return self._target_twist[self._rows]


class EndEffectorPosition(EndEffectorPose):
    """Position-only frame task :math:`p^* - p` with Jacobian :math:`J_v` (3 rows).

    Args:
        frame: Frame name.
        target_position: Target position in the world frame (m).
        gain: Feedback gain (1/s).
        target_velocity: Optional feed-forward world linear velocity (m/s).
        name: Task name (default ``"ee_position"``).
    """

    _rows = _POSITION_ROWS

    def __init__(
        self,
        frame: str,
        target_position: ArrayLike | None = None,
        gain: float = 1.0,
        target_velocity: ArrayLike | None = None,
        name: str = "ee_position",
    ) -> None:
        twist = None
        if target_velocity is not None:
            linear = _finite_vector(target_velocity, 3, f"task '{name}' target velocity")
            twist = np.concatenate([linear if linear is not None else np.zeros(3), np.zeros(3)])
        super().__init__(frame, target_position, None, gain, twist, name)

    def _full_error(self, state: StateLike) -> FloatArray:
        error = np.zeros(6)
        error[_POSITION_ROWS] = self._target_position - state.frame_position(self._frame)
        return error


class EndEffectorOrientation(EndEffectorPose):
    """Orientation-only frame task :math:`\\log_3(R^* R^T)` with Jacobian :math:`J_\\omega`.

    Args:
        frame: Frame name.
        target_quaternion: Target orientation ``(x, y, z, w)``.
        gain: Feedback gain (1/s).
        target_angular_velocity: Optional feed-forward world angular velocity (rad/s).
        name: Task name (default ``"ee_orientation"``).
    """

    _rows = _ORIENTATION_ROWS

    def __init__(
        self,
        frame: str,
        target_quaternion: ArrayLike | None = None,
        gain: float = 1.0,
        target_angular_velocity: ArrayLike | None = None,
        name: str = "ee_orientation",
    ) -> None:
        twist = None
        if target_angular_velocity is not None:
            angular = _finite_vector(
                target_angular_velocity, 3, f"task '{name}' target angular velocity"
            )
            twist = np.concatenate([np.zeros(3), angular if angular is not None else np.zeros(3)])
        super().__init__(frame, None, target_quaternion, gain, twist, name)

    def _full_error(self, state: StateLike) -> FloatArray:
        error = np.zeros(6)
        rotation = np.asarray(state.frame_rotation(self._frame))
        error[_ORIENTATION_ROWS] = pin.log3(self._target_rotation @ rotation.T)
        return error
