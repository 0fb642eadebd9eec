"""Velocity limits: :math:`-\\dot q_{max} \\le \\dot q \\le \\dot q_{max}` as inequality rows."""

from __future__ import annotations

import math

import numpy as np

from tpqp.errors import TaskError
from tpqp.levels import Level
from tpqp.tasks.base import FloatArray, RobotLike, StateLike, Task


class VelocityLimits(Task):
    """Box limits on the generalized velocity, :math:`A = I_{n_v}`, bounds
    :math:`\\pm s\\,\\dot q_{max}`.

    The rows are always present (not set-based: they bound ``dq`` itself, not a function of
    ``q``). Put them in the top level so that both solvers respect them. Independently of this
    task the simulator scales a returned ``dq`` uniformly, :math:`\\dot q \\leftarrow \\dot q /
    \\max(1, \\max_i |\\dot q_i| / \\dot q_{max,i})`, if a solver returns anything beyond the
    limits (e.g. the recursive solver, which treats these rows like any set-based level).

    ``gain`` is unused (there is no feedback error); the error is zero and the Jacobian the
    identity.

    Args:
        robot: The robot (``velocity_limit`` is read once).
        scale: Fraction :math:`s \\in (0, 1]` of the velocity limits to allow.
        name: Task name.

    Raises:
        TaskError: ``scale`` outside (0, 1] or a non-positive/NaN velocity limit.
    """

    def __init__(self, robot: RobotLike, scale: float = 1.0, name: str = "velocity_limits"):
        super().__init__(name, 1.0)
        scale_value = float(scale)
        if not math.isfinite(scale_value) or not 0.0 < scale_value <= 1.0:
            raise TaskError(f"task '{name}': scale must be in (0, 1], got {scale!r}")
        limit = np.array(robot.velocity_limit, dtype=float).reshape(-1)
        if limit.shape != (robot.nv,) or np.isnan(limit).any() or (limit <= 0.0).any():
            raise TaskError(
                f"task '{name}': velocity limits must be {robot.nv} positive numbers, "
                f"got {limit.tolist()}"
            )
        self._scale = scale_value
        self._upper = scale_value * limit
        self._upper.setflags(write=False)
        identity = np.eye(robot.nv)
        identity.setflags(write=False)
        self._identity = identity
        self._level = Level(identity, -self._upper, self._upper, name=name)

    @property
    def scale(self) -> float:
        """Fraction of the robot's velocity limits allowed."""
        return self._scale

    @property
    def limit(self) -> FloatArray:
        """The allowed :math:`|\\dot q_i|` (read-only)."""
        return self._upper

    def compute_error(self, state: StateLike) -> FloatArray:
        """Zeros ``(nv,)`` (no feedback error)."""
        return np.zeros(self._upper.size)

    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """The identity ``(nv, nv)`` (read-only)."""
        return self._identity

    def compile(self, state: StateLike) -> Level:
        """The inequality rows, built once (levels are immutable, so this one is shared)."""
        return self._level
