"""Joint-limit task: every bounded dof kept inside its position limits by velocity dampers."""

from __future__ import annotations

import numpy as np

from tpqp.errors import TaskError
from tpqp.levels import MAX_MAGNITUDE, Level
from tpqp.tasks.base import (
    UNBOUNDED_LIMIT,
    FloatArray,
    RobotLike,
    SetBasedTask,
    StateLike,
    dof_indices,
    scalar_dof_indices,
)
from tpqp.tasks.damper_kernels import SELECTOR_ROWS_VALID, selector_damper_rows

_FLOAT64 = np.dtype(np.float64)


class JointLimits(SetBasedTask):
    """Set-based joint limits: :math:`\\sigma_i = q_i \\in [q_{min,i}, q_{max,i}]`.

    One row per dof that has at least one finite limit (limits of magnitude
    >= :data:`~tpqp.tasks.base.UNBOUNDED_LIMIT` count as infinite) and whose joint has
    ``nq == nv`` (so that :math:`\\dot\\sigma_i = \\dot q_i` exactly). The Jacobian is the
    selector :math:`J = [e_{i_1}; e_{i_2}; \\dots]`. A row enters the level when
    :math:`q_i` is within ``buffer`` of a limit:

    .. math::

        K(q_{min,i} - q_i) \\le \\dot q_i \\le K(q_{max,i} - q_i).

    Args:
        robot: The robot (its ``position_lower``/``position_upper`` are read once).
        buffer: Activation buffer (rad or m) from either limit, >= 0.
        gain: Damper gain :math:`K` (1/s); with control period :math:`\\Delta t` keep
            :math:`K\\Delta t \\le 1` so a step never crosses a limit.
        dofs: Restrict to these dof names (default: every bounded dof).
        name: Task name.

    Raises:
        TaskError: Bad gain/buffer, unknown dof, or a dof without finite limits in ``dofs``.
    """

    def __init__(
        self,
        robot: RobotLike,
        buffer: float = 0.1,
        gain: float = 1.0,
        dofs: list[str] | tuple[str, ...] | None = None,
        name: str = "joint_limits",
    ) -> None:
        super().__init__(name, gain, buffer)
        v_indices, q_indices = scalar_dof_indices(robot)
        lower = np.asarray(robot.position_lower, dtype=float)[q_indices]
        upper = np.asarray(robot.position_upper, dtype=float)[q_indices]
        lower = np.where(np.isfinite(lower) & (lower > -UNBOUNDED_LIMIT), lower, -np.inf)
        upper = np.where(np.isfinite(upper) & (upper < UNBOUNDED_LIMIT), upper, np.inf)
        bounded = np.isfinite(lower) | np.isfinite(upper)
        if dofs is not None:
            wanted = dof_indices(robot, dofs, name)
            for index in wanted:
                position = np.flatnonzero(v_indices == index)
                if position.size == 0 or not bounded[position[0]]:
                    raise TaskError(
                        f"task '{name}': dof {robot.dof_names[index]!r} has no finite "
                        "position limit (or is not a scalar joint coordinate)"
                    )
            bounded &= np.isin(v_indices, wanted)
        self._v_indices = v_indices[bounded]
        self._q_indices = q_indices[bounded]
        self._lower = lower[bounded]
        self._upper = upper[bounded]
        self._dof_names = tuple(robot.dof_names[int(i)] for i in self._v_indices)
        selector = np.zeros((self._v_indices.size, robot.nv))
        selector[np.arange(self._v_indices.size), self._v_indices] = 1.0
        for array in (self._lower, self._upper, selector):
            array.setflags(write=False)
        self._selector = selector
        self._nq = robot.nq
        self._nv = robot.nv
        self._q_index_array = np.ascontiguousarray(self._q_indices, dtype=np.int64)
        self._v_index_array = np.ascontiguousarray(self._v_indices, dtype=np.int64)
        # compile's one pass holds for these methods only (a subclass may redefine them)
        own = JointLimits.__dict__
        self._one_pass = all(
            getattr(type(self), method) is own[method]
            for method in ("compute_value", "valid_set", "compute_jacobian")
        )

    def compile(self, state: StateLike) -> Level:
        """The velocity-damper rows of the dofs within ``buffer`` of a limit.

        The rows of :meth:`SetBasedTask.compile` (the same numbers and errors), in one compiled
        pass over ``q`` (:func:`~tpqp.tasks.damper_kernels.selector_damper_rows`); anything
        unusual (another state type, a NaN, bounds the level refuses) goes the general way,
        which names what is wrong.
        """
        q = state.q
        if (
            self._one_pass
            and type(q) is np.ndarray
            and q.dtype == _FLOAT64
            and q.shape == (self._nq,)
            and q.flags.c_contiguous
            and state.robot.nv == self._nv
        ):
            status, A, lower, upper, equality = selector_damper_rows(
                q,
                self._q_index_array,
                self._v_index_array,
                self._lower,
                self._upper,
                self._buffer,
                self._gain,
                self._nv,
                MAX_MAGNITUDE,
            )
            if status == SELECTOR_ROWS_VALID:
                if not A.shape[0]:
                    return Level.empty(self._nv, self._name)
                for array in (A, lower, upper, equality):
                    array.setflags(write=False)
                return Level._assemble(A, lower, upper, self._name, equality)
        return super().compile(state)

    @property
    def dof_names(self) -> tuple[str, ...]:
        """Names of the limited dofs, in row order."""
        return self._dof_names

    @property
    def v_indices(self) -> np.ndarray:
        """Velocity index of each row's dof."""
        return self._v_indices.copy()

    def compute_value(self, state: StateLike) -> FloatArray:
        """The limited coordinates :math:`q_i`."""
        return np.asarray(state.q, dtype=float)[self._q_indices]

    def valid_set(self, state: StateLike) -> tuple[FloatArray, FloatArray]:
        """The position limits ``(lower, upper)`` of the limited dofs."""
        return self._lower, self._upper

    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """Selector rows ``(m, nv)`` (read-only, shared between calls)."""
        return self._selector

    def active_dofs(self, state: StateLike) -> tuple[str, ...]:
        """Names of the dofs whose rows :meth:`compile` would emit at ``state``."""
        value = self.compute_value(state)
        active = (value - self._lower <= self._buffer) | (self._upper - value <= self._buffer)
        return tuple(name for name, keep in zip(self._dof_names, active, strict=True) if keep)
