"""Joint-space posture task on a subset of dofs (default: the arm joints)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from tpqp.errors import TaskError
from tpqp.levels import MAX_MAGNITUDE, Level
from tpqp.tasks.base import FloatArray, RobotLike, StateLike, Task, dof_indices
from tpqp.tasks.equality_kernels import posture_target

_FLOAT64 = np.dtype(np.float64)


class Posture(Task):
    """Posture task :math:`\\tilde\\sigma = S\\,(q^* \\ominus q)`, Jacobian :math:`S`.

    :math:`q^* \\ominus q` is ``pin.difference(model, q, q_nominal)``, the tangent vector that
    takes ``q`` to ``q_nominal`` in unit time, and :math:`S` selects the chosen dofs. For
    revolute, prismatic and SO(2) joints :math:`\\frac{d}{dt}(q^* \\ominus q) = -\\dot q`
    exactly, so :math:`J = S` is the exact Jacobian of the task value :math:`-\\tilde\\sigma`.

    Args:
        robot: The robot (model and dof names).
        q_nominal: Nominal configuration ``(nq,)``.
        gain: Feedback gain (1/s).
        dofs: Dof names to regulate; default every dof whose name does not start with
            ``"base"`` (the arm joints).
        name: Task name.

    Raises:
        TaskError: Wrong size or NaN in ``q_nominal``, unknown dof, empty dof list.
    """

    def __init__(
        self,
        robot: RobotLike,
        q_nominal: ArrayLike,
        gain: float = 1.0,
        dofs: list[str] | tuple[str, ...] | None = None,
        name: str = "posture",
    ) -> None:
        super().__init__(name, gain)
        self._model = robot.model
        if dofs is None:
            dofs = tuple(dof for dof in robot.dof_names if not dof.startswith("base"))
        if len(dofs) == 0:
            raise TaskError(f"task '{name}': no dofs to regulate")
        self._v_indices = np.array(dof_indices(robot, dofs, name), dtype=np.intp)
        self._v_index_array = np.ascontiguousarray(self._v_indices, dtype=np.int64)
        self._dofs = tuple(dofs)
        selector = np.zeros((self._v_indices.size, robot.nv))
        selector[np.arange(self._v_indices.size), self._v_indices] = 1.0
        selector.setflags(write=False)
        self._selector = selector
        self._nq = robot.nq
        self._q_nominal = np.zeros(robot.nq)
        self.set_target(q_nominal)

    @property
    def dofs(self) -> tuple[str, ...]:
        """Regulated dof names, in row order."""
        return self._dofs

    @property
    def q_nominal(self) -> FloatArray:
        """Nominal configuration (a copy)."""
        return self._q_nominal.copy()

    def set_target(self, q_nominal: ArrayLike) -> None:
        """Replace the nominal configuration.

        Raises:
            TaskError: Wrong size or NaN/inf entries (the task is left unchanged).
        """
        try:
            target = np.array(q_nominal, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TaskError(
                f"task '{self._name}': q_nominal is not a vector of numbers: {q_nominal!r}"
            ) from None
        if target.shape != (self._nq,):
            raise TaskError(
                f"task '{self._name}': q_nominal must have {self._nq} entries, got {target.size}"
            )
        if not np.all(np.isfinite(target)):
            raise TaskError(f"task '{self._name}': NaN or inf in q_nominal {target.tolist()}")
        self._q_nominal = target

    def compile(self, state: StateLike) -> Level:
        """Equality rows ``S dq = gain * S (q* - q)``: :meth:`Task.compile`'s numbers, the
        target and the level's check in one compiled call
        (:func:`~tpqp.tasks.equality_kernels.posture_target`); a subclass, another state type
        or rows the level refuses go through :meth:`Task.compile`, which names what is wrong."""
        q = state.q
        if (
            type(self) is Posture
            and type(q) is np.ndarray
            and q.dtype == _FLOAT64
            and q.shape == (self._nq,)
            and state.robot.nv == self._selector.shape[1]
        ):
            difference = pin.difference(self._model, q, self._q_nominal)
            target, valid = posture_target(
                difference, self._v_index_array, self._gain, self._selector, MAX_MAGNITUDE
            )
            if valid:
                return Level._checked_equality_rows(self._selector, target, self._name)
        return super().compile(state)

    def compute_error(self, state: StateLike) -> FloatArray:
        """Selected entries of ``pin.difference(model, q, q_nominal)``."""
        difference = pin.difference(self._model, np.asarray(state.q), self._q_nominal)
        return np.asarray(difference)[self._v_indices]

    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """Selector rows ``(m, nv)`` (read-only, shared between calls)."""
        return self._selector
