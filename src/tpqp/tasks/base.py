"""Task base classes: equality tasks and set-based (velocity-damper) tasks.

A task answers two questions about a robot state: its error ``compute_error(state)`` and its
Jacobian ``compute_jacobian(state)``; :meth:`Task.compile` turns them into the rows of a
:class:`~tpqp.levels.Level` (``lower <= A dq <= upper``). A task never knows which solver
consumes the rows, and it never mutates the state.

Equality task (closed-loop inverse kinematics, eq. 5 of Simoni et al.):

.. math::

    J(q)\\,\\dot q = K\\,\\tilde\\sigma + \\dot\\sigma_d
    \\quad\\Longrightarrow\\quad
    A = J,\\; \\text{lower} = \\text{upper} = K\\,\\tilde\\sigma + \\dot\\sigma_d.

Set-based task with task value :math:`\\sigma(q)` and valid set
:math:`[\\sigma_{min}, \\sigma_{max}]` (Moe et al. 2016): each scalar row within ``buffer`` of a
border becomes a velocity damper

.. math::

    K(\\sigma_{min} - \\sigma) \\le J\\,\\dot q \\le K(\\sigma_{max} - \\sigma),

and rows farther inside the set are dropped (a level with zero rows is valid). Integrated over a
control period :math:`\\Delta t` with :math:`K\\Delta t \\le 1` the damper cannot overshoot the
border: :math:`\\sigma^+ = \\sigma + \\Delta t J\\dot q \\ge \\sigma + K\\Delta t(\\sigma_{min}
- \\sigma) \\ge \\sigma_{min}` whenever :math:`\\sigma \\ge \\sigma_{min}`; from outside the set
the lower bound is positive and drives :math:`\\sigma` back.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from tpqp.errors import TaskError
from tpqp.finite import all_finite, is_real
from tpqp.levels import Level
from tpqp.tasks.damper_kernels import damper_bounds

if TYPE_CHECKING:
    import pinocchio as pin

FloatArray = NDArray[np.float64]
_FLOAT64 = np.dtype(np.float64)


class RobotLike(Protocol):
    """What tasks read from a robot (see :class:`tpqp.robot.Robot`)."""

    @property
    def model(self) -> pin.Model: ...

    @property
    def nq(self) -> int: ...

    @property
    def nv(self) -> int: ...

    @property
    def position_lower(self) -> np.ndarray: ...

    @property
    def position_upper(self) -> np.ndarray: ...

    @property
    def velocity_limit(self) -> np.ndarray: ...

    @property
    def dof_names(self) -> tuple[str, ...] | list[str]: ...


class SphereSetLike(Protocol):
    """What tasks read from a set of safety spheres (see :class:`tpqp.spheres.SphereSet`)."""

    @property
    def radii(self) -> np.ndarray: ...


class StateLike(Protocol):
    """What tasks read from a robot state (see :class:`tpqp.robot.RobotState`).

    All Jacobians are ``LOCAL_WORLD_ALIGNED``: linear rows are the world-frame velocity of the
    frame origin, angular rows the world-frame angular velocity.
    """

    @property
    def robot(self) -> RobotLike: ...

    @property
    def q(self) -> np.ndarray: ...

    def frame_placement(self, name: str) -> pin.SE3: ...

    def frame_position(self, name: str) -> np.ndarray: ...

    def frame_rotation(self, name: str) -> np.ndarray: ...

    def frame_jacobian(self, name: str) -> np.ndarray: ...

    def frame_position_jacobian(self, name: str) -> np.ndarray: ...

    def sphere_centers(self, spheres: Any) -> np.ndarray: ...

    def sphere_jacobians(self, spheres: Any) -> np.ndarray: ...

    def sphere_kinematics(self, spheres: Any) -> tuple[np.ndarray, np.ndarray]: ...


def validate_gain(gain: float, task_name: str) -> float:
    """Return ``gain`` as a float after checking that it is finite and strictly positive.

    Raises:
        TaskError: ``gain`` is not a finite number > 0.
    """
    if not is_real(gain):
        raise TaskError(f"task '{task_name}': gain {gain!r} is not a number")
    value = float(gain)
    if not math.isfinite(value) or value <= 0.0:
        raise TaskError(f"task '{task_name}': gain must be finite and > 0, got {gain!r}")
    return value


def check_finite(values: FloatArray, task_name: str, what: str) -> FloatArray:
    """Return ``values`` unchanged after checking that every entry is finite.

    Raises:
        TaskError: Naming the task, the quantity (``what``) and the first offending row.
    """
    if values.dtype == np.float64 and all_finite(values):
        return values
    finite = np.isfinite(values)
    if not finite.all():
        bad = np.argwhere(~finite)[0]
        raise TaskError(
            f"task '{task_name}': NaN or inf in its {what} at index {tuple(int(i) for i in bad)}"
        )
    return values


def check_jacobian(jacobian: FloatArray, rows: int, nv: int, task_name: str) -> FloatArray:
    """Check the shape ``(rows, nv)`` and finiteness of a task Jacobian."""
    if jacobian.shape != (rows, nv):
        raise TaskError(
            f"task '{task_name}': Jacobian has shape {jacobian.shape}, expected {(rows, nv)}"
        )
    return check_finite(jacobian, task_name, "Jacobian")


class Task(ABC):
    """An equality task ``J dq = gain * error + feedforward``.

    Subclasses implement :meth:`compute_error` and :meth:`compute_jacobian`; they may override
    :meth:`compute_feedforward` (default: none) and, for inequality tasks, :meth:`compile`.
    Whether a task is enabled is decided by the :class:`~tpqp.stack.TaskStack`, not the task.

    Args:
        name: Unique name of the task in a stack (used in levels, logs and errors).
        gain: Feedback gain :math:`K` (1/s), finite and > 0.

    Raises:
        TaskError: Empty name or a gain that is not finite and > 0.
    """

    def __init__(self, name: str, gain: float = 1.0) -> None:
        if not isinstance(name, str) or not name:
            raise TaskError(f"a task needs a non-empty name, got {name!r}")
        self._name = name
        self._gain = validate_gain(gain, name)

    @property
    def name(self) -> str:
        """Name of the task."""
        return self._name

    @property
    def gain(self) -> float:
        """Feedback gain :math:`K` (1/s)."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        self._gain = validate_gain(value, self._name)

    @abstractmethod
    def compute_error(self, state: StateLike) -> FloatArray:
        """Task error :math:`\\tilde\\sigma` ``(m,)`` at ``state``."""

    @abstractmethod
    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """Task Jacobian ``(m, nv)`` at ``state`` (``LOCAL_WORLD_ALIGNED`` conventions)."""

    def compute_feedforward(self, state: StateLike) -> FloatArray | None:
        """Feed-forward task velocity :math:`\\dot\\sigma_d` ``(m,)``, or ``None`` (default)."""
        return None

    def compile(self, state: StateLike) -> Level:
        """Equality rows ``J dq = gain * error (+ feedforward)`` of this task.

        Raises:
            TaskError: NaN/inf in the error, Jacobian or feed-forward, or inconsistent shapes.
        """
        error = np.asarray(self.compute_error(state), dtype=float)
        jacobian = np.asarray(self.compute_jacobian(state), dtype=float)
        feedforward = self.compute_feedforward(state)
        target_velocity = self._gain * error
        if feedforward is not None:
            feedforward = np.asarray(feedforward, dtype=float)
            target_velocity = target_velocity + feedforward
        if jacobian.shape == (error.shape[0], state.robot.nv):
            # the level's one pass proves the rows and the (shared) target finite and moderate
            if (
                jacobian.dtype == _FLOAT64
                and jacobian.flags.c_contiguous
                and target_velocity.dtype == _FLOAT64
                and target_velocity.shape == error.shape
            ):
                level = Level._try_equality_rows(jacobian, target_velocity, self._name)
            else:
                level = Level.try_finite_rows(
                    jacobian, target_velocity, target_velocity, self._name, fresh=True
                )
            if level is not None:
                return level
        # name what is wrong (a target that only overflowed is the level's to report)
        check_finite(error, self._name, "error")
        check_jacobian(jacobian, error.shape[0], state.robot.nv, self._name)
        if feedforward is not None:
            check_finite(feedforward, self._name, "feed-forward velocity")
        return Level.from_finite_rows(
            jacobian, target_velocity, target_velocity, self._name, fresh=True, matrix_checked=True
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self._name!r}, gain={self._gain:g})"


def velocity_damper_level(
    value: FloatArray,
    jacobian: FloatArray,
    value_min: FloatArray,
    value_max: FloatArray,
    buffer: FloatArray | float,
    gain: float,
    name: str,
    *,
    checked: bool = False,
) -> Level:
    """Velocity-damper rows of the scalar set-based values within ``buffer`` of a border.

    Row ``i`` is kept when :math:`\\sigma_i - \\sigma_{min,i} \\le b_i` or
    :math:`\\sigma_{max,i} - \\sigma_i \\le b_i` (also when the value lies outside the set) and
    reads :math:`K(\\sigma_{min,i} - \\sigma_i) \\le J_i \\dot q \\le K(\\sigma_{max,i} -
    \\sigma_i)` (infinite borders give infinite bounds).

    Args:
        value: Task values :math:`\\sigma` ``(m,)``.
        jacobian: ``(m, nv)``, the derivative of ``value``.
        value_min: Lower borders ``(m,)`` (may be ``-inf``).
        value_max: Upper borders ``(m,)`` (may be ``+inf``).
        buffer: Activation buffer(s) :math:`b \\ge 0`, scalar or ``(m,)``.
        gain: Damper gain :math:`K` (1/s).
        name: Name of the task (the level's name).
        checked: The caller has checked ``value`` and ``jacobian`` (finite, matching shapes).

    Returns:
        A level with the kept rows (possibly zero rows).
    """
    if not checked:
        check_finite(value, name, "task value")
        check_jacobian(jacobian, value.shape[0], jacobian.shape[1], name)
    if isinstance(buffer, float) and _plain_vectors(value, value_min, value_max):
        # the control step's case (a scalar buffer, float64 vectors): one compiled pass
        rows, lower, upper = damper_bounds(value, value_min, value_max, buffer, float(gain))
        if rows.size == 0:
            return Level.empty(jacobian.shape[1], name)
    else:
        active = (value - value_min <= buffer) | (value_max - value <= buffer)
        if not active.any():
            return Level.empty(jacobian.shape[1], name)
        rows = active.nonzero()[0]
        kept_value = value[rows]
        lower = np.asarray(gain * (value_min[rows] - kept_value), dtype=np.float64)
        upper = np.asarray(gain * (value_max[rows] - kept_value), dtype=np.float64)
    # the Jacobian is checked finite above (naming the task); the bounds are temporaries
    return Level.from_finite_rows(
        np.asarray(jacobian[rows], dtype=np.float64),
        lower,
        upper,
        name,
        fresh=True,
        matrix_checked=True,
    )


def _plain_vectors(*arrays: object) -> bool:
    """Whether every argument is a contiguous float64 vector of one common length."""
    first = arrays[0]
    if not isinstance(first, np.ndarray):
        return False
    shape = first.shape
    return len(shape) == 1 and all(
        isinstance(array, np.ndarray)
        and array.dtype == np.float64
        and array.shape == shape
        and array.flags.c_contiguous
        for array in arrays
    )


class SetBasedTask(Task):
    """A set-based task: scalar task values :math:`\\sigma(q)` kept in :math:`[\\sigma_{min},
    \\sigma_{max}]` by velocity dampers activated within ``buffer`` of a border.

    Subclasses implement :meth:`compute_value`, :meth:`compute_jacobian` (the derivative of the
    value) and :meth:`valid_set`. The error is the violation
    :math:`\\mathrm{clip}(\\sigma, \\sigma_{min}, \\sigma_{max}) - \\sigma` (zero inside the set).

    Args:
        name: Task name.
        gain: Damper gain :math:`K` (1/s); choose :math:`K \\Delta t \\le 1`.
        buffer: Activation buffer (units of :math:`\\sigma`), finite and >= 0.
    """

    def __init__(self, name: str, gain: float = 1.0, buffer: float = 0.0) -> None:
        super().__init__(name, gain)
        if not is_real(buffer):
            raise TaskError(f"task '{name}': buffer {buffer!r} is not a number")
        buffer_value = float(buffer)
        if not math.isfinite(buffer_value) or buffer_value < 0.0:
            raise TaskError(f"task '{name}': buffer must be finite and >= 0, got {buffer!r}")
        self._buffer = buffer_value

    @property
    def buffer(self) -> float:
        """Activation buffer (units of the task value)."""
        return self._buffer

    @abstractmethod
    def compute_value(self, state: StateLike) -> FloatArray:
        """Task values :math:`\\sigma` ``(m,)`` at ``state``."""

    @abstractmethod
    def valid_set(self, state: StateLike) -> tuple[FloatArray, FloatArray]:
        """Borders :math:`(\\sigma_{min}, \\sigma_{max})`, each ``(m,)``, possibly infinite."""

    def compute_error(self, state: StateLike) -> FloatArray:
        """Violation of the valid set, :math:`\\mathrm{clip}(\\sigma) - \\sigma` (0 inside)."""
        value = self.compute_value(state)
        value_min, value_max = self.valid_set(state)
        return np.clip(value, value_min, value_max) - value

    def compile(self, state: StateLike) -> Level:
        """Velocity-damper rows of the values within ``buffer`` of a border."""
        value = check_finite(
            np.asarray(self.compute_value(state), dtype=float), self._name, "task value"
        )
        value_min, value_max = self.valid_set(state)
        jacobian = check_jacobian(
            np.asarray(self.compute_jacobian(state), dtype=float),
            value.shape[0],
            state.robot.nv,
            self._name,
        )
        return velocity_damper_level(
            value,
            jacobian,
            value_min,
            value_max,
            self._buffer,
            self._gain,
            self._name,
            checked=True,
        )


UNBOUNDED_LIMIT = 1e10
"""Position limits with magnitude at or above this (e.g. Pinocchio's ``±DBL_MAX`` default for
unbounded joints) are treated as infinite."""


def scalar_dof_indices(robot: RobotLike) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Velocity and configuration indices of the dofs whose joint has ``nq == nv``.

    For such joints (revolute, prismatic, planar-free translations) the configuration entry
    ``q[iq]`` is the dof's coordinate and its derivative is ``dq[iv]`` exactly; joints with a
    different representation (e.g. continuous ``cos/sin`` or quaternions) are skipped.

    Returns:
        ``(v_indices, q_indices)``, two integer arrays of the same length, in ``v`` order.
    """
    v_indices: list[int] = []
    q_indices: list[int] = []
    model = robot.model
    for joint in model.joints[1:]:
        if joint.nq == joint.nv:
            v_indices.extend(range(joint.idx_v, joint.idx_v + joint.nv))
            q_indices.extend(range(joint.idx_q, joint.idx_q + joint.nq))
    return np.array(v_indices, dtype=np.intp), np.array(q_indices, dtype=np.intp)


def dof_indices(robot: RobotLike, dofs: list[str] | tuple[str, ...], task_name: str) -> list[int]:
    """Velocity indices of the named dofs (``robot.dof_names``).

    Raises:
        TaskError: A name that is not a dof of the robot, or a repeated name.
    """
    names = list(robot.dof_names)
    indices: list[int] = []
    for dof in dofs:
        if dof not in names:
            raise TaskError(f"task '{task_name}': unknown dof {dof!r}; the robot has {names}")
        if names.index(dof) in indices:
            raise TaskError(f"task '{task_name}': dof {dof!r} listed twice")
        indices.append(names.index(dof))
    return indices
