"""Vehicle tasks: yaw, depth and position of the vehicle frame.

The GIRONA 500 is passively stable in roll and pitch and actuated in x, y, z and yaw, so its
``base_link`` keeps :math:`z` parallel to the world :math:`z` (NED, down). Its yaw is then
:math:`\\psi = \\operatorname{atan2}(R_{10}, R_{00})` and :math:`\\dot\\psi = \\omega_z`, the
last row of the ``LOCAL_WORLD_ALIGNED`` frame Jacobian.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from tpqp.errors import TaskError
from tpqp.tasks.base import FloatArray, StateLike, Task
from tpqp.tasks.end_effector import EndEffectorPosition


def wrap_angle(angle: float | FloatArray) -> FloatArray:
    """Wrap angles to :math:`(-\\pi, \\pi]`: :math:`a - 2\\pi\\lceil (a - \\pi)/(2\\pi) \\rceil`."""
    values = np.asarray(angle, dtype=float)
    return values - 2.0 * np.pi * np.ceil((values - np.pi) / (2.0 * np.pi))


def _finite_scalar(value: float, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise TaskError(f"{what}: {value!r} is not a number") from exc
    if not math.isfinite(number):
        raise TaskError(f"{what}: must be finite, got {value!r}")
    return number


def frame_yaw(rotation: FloatArray) -> float:
    """Yaw :math:`\\psi = \\operatorname{atan2}(R_{10}, R_{00})` of a rotation (rad)."""
    return float(math.atan2(rotation[1, 0], rotation[0, 0]))


class VehicleYaw(Task):
    """Heading task, 1 row: :math:`\\tilde\\sigma = \\mathrm{wrap}(\\psi^* - \\psi)`,
    :math:`J = J_{\\omega_z}` of ``frame``.

    Args:
        target_yaw: Target heading :math:`\\psi^*` (rad, about world z, NED).
        gain: Feedback gain (1/s).
        frame: Vehicle frame (default ``"base_link"``).
        name: Task name.
    """

    def __init__(
        self,
        target_yaw: float = 0.0,
        gain: float = 1.0,
        frame: str = "base_link",
        name: str = "vehicle_yaw",
    ) -> None:
        super().__init__(name, gain)
        self._frame = frame
        self._target_yaw = 0.0
        self.set_target(target_yaw)

    @property
    def target_yaw(self) -> float:
        """Target heading (rad), wrapped to (-pi, pi]."""
        return self._target_yaw

    def set_target(self, target_yaw: float) -> None:
        """Replace the target heading (rad)."""
        yaw = _finite_scalar(target_yaw, f"task '{self._name}' target yaw")
        self._target_yaw = float(wrap_angle(yaw))

    def compute_value(self, state: StateLike) -> float:
        """Current heading :math:`\\psi` (rad)."""
        return frame_yaw(np.asarray(state.frame_rotation(self._frame)))

    def compute_error(self, state: StateLike) -> FloatArray:
        """:math:`\\mathrm{wrap}(\\psi^* - \\psi)` as a ``(1,)`` array."""
        return np.atleast_1d(wrap_angle(self._target_yaw - self.compute_value(state)))

    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """World angular-z row of the frame Jacobian, ``(1, nv)``."""
        return np.asarray(state.frame_jacobian(self._frame))[5:6]


class VehicleDepth(Task):
    """Depth task, 1 row: :math:`\\tilde\\sigma = z^* - z` (NED, m, positive down),
    :math:`J = J_{v_z}` of ``frame``.

    Args:
        target_depth: Target :math:`z^*` of the frame origin (m, world NED).
        gain: Feedback gain (1/s).
        frame: Vehicle frame (default ``"base_link"``).
        name: Task name.
    """

    def __init__(
        self,
        target_depth: float = 0.0,
        gain: float = 1.0,
        frame: str = "base_link",
        name: str = "vehicle_depth",
    ) -> None:
        super().__init__(name, gain)
        self._frame = frame
        self._target_depth = 0.0
        self.set_target(target_depth)

    @property
    def target_depth(self) -> float:
        """Target depth (m)."""
        return self._target_depth

    def set_target(self, target_depth: float) -> None:
        """Replace the target depth (m)."""
        self._target_depth = _finite_scalar(target_depth, f"task '{self._name}' target depth")

    def compute_error(self, state: StateLike) -> FloatArray:
        """:math:`z^* - z` as a ``(1,)`` array."""
        return np.array([self._target_depth - float(state.frame_position(self._frame)[2])])

    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """World linear-z row of the frame Jacobian, ``(1, nv)``."""
        return np.asarray(state.frame_position_jacobian(self._frame))[2:3]


class VehiclePosition(EndEffectorPosition):
    """Vehicle position task :math:`p^* - p` of ``base_link`` (an
    :class:`~tpqp.tasks.end_effector.EndEffectorPosition` on the vehicle frame).

    Args:
        target_position: Target origin (m, world NED).
        gain: Feedback gain (1/s).
        frame: Vehicle frame (default ``"base_link"``).
        name: Task name.
    """

    def __init__(
        self,
        target_position: ArrayLike | None = None,
        gain: float = 1.0,
        frame: str = "base_link",
        name: str = "vehicle_position",
    ) -> None:
        super().__init__(frame, target_position, gain, None, name)
