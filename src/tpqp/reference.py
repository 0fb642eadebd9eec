"""Moving reference poses along the legs of a mission.

A leg goes from the pose the tracking frame had when the leg started to the waypoint pose.
The reference advances along the straight line (position) and the geodesic (orientation) at
the waypoint's speeds, with a feed-forward twist. When the frame falls more than ``max_lag``
behind it (an obstacle blocks the way, or the random-noise task pushed the robot aside), the
leg starts again from where the frame is, keeping the orientation reached so far: the pose
task's error stays bounded by ``max_lag`` and always points from the robot towards the goal,
never back to a point the robot was pushed away from. The commanded velocities thus stay
within the vehicle's limits instead of saturating against them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from tpqp.errors import PathError
from tpqp.finite import is_real, vector_norm


@dataclass
class Leg:
    """One leg of a mission: from a start pose to a goal pose.

    Attributes:
        start_position, goal_position: [m] world.
        start_rotation, goal_rotation: world rotations (3, 3).
        speed: [m/s] reference speed along the line.
        angular_speed: [rad/s] reference rotation speed.
        max_lag: the reference waits while the frame is farther than this from it [m].
        progress: fraction of the leg done, in [0, 1].
    """

    start_position: np.ndarray
    goal_position: np.ndarray
    start_rotation: np.ndarray
    goal_rotation: np.ndarray
    speed: float
    angular_speed: float
    max_lag: float = 0.25
    progress: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed", "angular_speed", "max_lag"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0.0):
                raise PathError(f"a leg needs a positive finite {name}, got {value!r}")
        for name in ("start_position", "goal_position", "start_rotation", "goal_rotation"):
            given = getattr(self, name)
            shape = (3,) if name.endswith("position") else (3, 3)
            try:
                value = np.asarray(given, dtype=float)
            except (TypeError, ValueError):
                value = np.full(0, np.nan)
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise PathError(f"a leg needs a finite {shape} array as {name}, got {given!r}")
            setattr(self, name, value)
        self._plan()

    def _plan(self) -> None:
        self._delta_position = self.goal_position - self.start_position
        self._delta_rotation = np.asarray(pin.log3(self.goal_rotation @ self.start_rotation.T))
        length = float(np.linalg.norm(self._delta_position))
        angle = float(np.linalg.norm(self._delta_rotation))
        self.duration = max(length / self.speed, angle / self.angular_speed, 1e-9)

    @property
    def done(self) -> bool:
        """Whether the reference has reached the goal pose."""
        return self.progress >= 1.0

    def reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, rotation and feed-forward twist (linear; angular) now."""
        s = self.progress
        position = self.start_position + s * self._delta_position
        rotation = np.asarray(pin.exp3(s * self._delta_rotation)) @ self.start_rotation
        if self.done:
            twist = np.zeros(6)
        else:
            twist = np.concatenate([self._delta_position, self._delta_rotation]) / self.duration
        return position, rotation, twist

    def advance(self, dt: float, frame_position: np.ndarray) -> None:
        """Advance the reference by ``dt``; restart the leg from the frame if it lags behind."""
        # the position of reference() (its rotation and twist only when the leg restarts)
        position = self.start_position + self.progress * self._delta_position
        if vector_norm(position - frame_position) > self.max_lag:
            rotation = self.reference()[1]
            self.start_position = np.array(frame_position, dtype=float)
            self.start_rotation = rotation
            self.progress = 0.0
            self._plan()
        self.progress = min(1.0, self.progress + dt / self.duration)


class PathLeg:
    """A leg through via-points: one :class:`Leg` per segment, followed in turn.

    The reference runs along each segment at the leg's speeds (line and geodesic, with the
    feed-forward twist of the segment) and goes on to the next one when it arrives; the
    ``max_lag`` restart of :class:`Leg` applies within the current segment, so a frame held
    back by an obstacle is led on to the next via-point from where it is.

    Args:
        positions: (n, 3) via-points [m] world, n >= 2; the first is where the leg starts, the
            last its goal.
        rotations: (n, 3, 3) orientation of the reference at each via-point.
        speed: [m/s] reference speed along the segments.
        angular_speed: [rad/s] reference rotation speed.
        max_lag: as in :class:`Leg` [m].
    """

    def __init__(
        self,
        positions: np.ndarray,
        rotations: np.ndarray,
        speed: float,
        angular_speed: float,
        max_lag: float = 0.25,
    ) -> None:
        try:
            positions = np.asarray(positions, dtype=float)
            rotations = np.asarray(rotations, dtype=float)
        except (TypeError, ValueError):
            raise PathError(
                "a path leg needs numeric via-points and rotations, got "
                f"{positions!r} and {rotations!r}"
            ) from None
        if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] < 2:
            raise PathError(f"a path leg needs (n >= 2, 3) via-points, got {positions.shape}")
        if rotations.shape != (positions.shape[0], 3, 3):
            raise PathError(
                f"a path leg needs one rotation per via-point, got {rotations.shape} for "
                f"{positions.shape[0]} via-points"
            )
        self.positions = positions
        self.rotations = rotations
        self.speed = speed
        self.max_lag = max_lag
        self.segments = [
            Leg(
                start_position=positions[i].copy(),
                goal_position=positions[i + 1].copy(),
                start_rotation=rotations[i].copy(),
                goal_rotation=rotations[i + 1].copy(),
                speed=speed,
                angular_speed=angular_speed,
                max_lag=max_lag,
            )
            for i in range(positions.shape[0] - 1)
        ]
        self.segment = 0

    @property
    def goal_position(self) -> np.ndarray:
        """The last via-point [m]."""
        return self.segments[-1].goal_position

    @property
    def goal_rotation(self) -> np.ndarray:
        """The orientation at the last via-point."""
        return self.segments[-1].goal_rotation

    @property
    def done(self) -> bool:
        """Whether the reference has reached the last via-point."""
        return self.segment == len(self.segments) - 1 and self.segments[-1].done

    def reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, rotation and feed-forward twist (linear; angular) now."""
        return self.segments[self.segment].reference()

    def advance(self, dt: float, frame_position: np.ndarray) -> None:
        """Advance the reference by ``dt`` along the current segment, then on to the next."""
        current = self.segments[self.segment]
        current.advance(dt, frame_position)
        if current.done and self.segment + 1 < len(self.segments):
            self.segment += 1


def rotation_about_local_z(rotation: np.ndarray, angle: float) -> np.ndarray:
    """``rotation`` followed by a rotation of ``angle`` about its own z axis."""
    return rotation @ np.asarray(pin.exp3(np.array([0.0, 0.0, angle])))


def angle_about_local_z(start: np.ndarray, end: np.ndarray) -> tuple[float, float]:
    """Rotation from ``start`` to ``end`` about start's own z axis, and the off-axis remainder.

    Returns:
        (angle about z [rad], norm of the rotation about x and y [rad]).
    """
    relative = np.asarray(pin.log3(start.T @ end))
    return float(relative[2]), float(math.hypot(relative[0], relative[1]))
