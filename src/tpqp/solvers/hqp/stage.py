"""Rows of one stage of the cascade: the level's own rows, the held rows and the stage QP.

Level :math:`k` is solved in null-space coordinates :math:`\\dot q = \\dot q_{k-1} + Z y`
(:math:`Z` an orthonormal basis of the null space of the rows fixed so far) as

.. math::

    \\min_{y, w_I} \\; \\|\\bar A_E y - e_E\\|^2 + \\|w_I\\|^2 + \\lambda^2 \\|y - y_c\\|^2
    \\quad \\text{s.t.} \\quad l_I \\le A_I \\dot q_{k-1} + \\bar A_I y + w_I \\le u_I,
    \\quad l'_H \\le C_H (\\dot q_{k-1} + Z y) \\le u'_H,

with slacks :math:`w_I` on the level's own set-based rows and the held rows :math:`C_H` of the
levels above kept at their optimal violations (:class:`HeldRows`). The held bounds always
contain the current point, so :math:`y = 0, w_I = ` (distance of each row to its set) is
feasible: every stage has a solution by construction.
"""

from __future__ import annotations

import numpy as np

from tpqp.levels import FloatArray, Level
from tpqp.solvers.backends import QPProblem
from tpqp.solvers.hqp import kernels

__all__ = ["HeldRows", "LevelRows", "least_norm_qp", "level_qp"]

_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)


class LevelRows:
    """One level split once into its equality rows and its set-based rows (finite bounds)."""

    __slots__ = ("name", "A_eq", "b_eq", "A_set", "l_set", "u_set")

    def __init__(self, level: Level) -> None:
        self.name = level.name
        equality = level.equality_mask
        n_equality = np.count_nonzero(equality)
        if n_equality == equality.size:
            self.A_eq, self.b_eq = level.A, level.lower
            self.A_set, self.l_set, self.u_set = level.A[:0], _EMPTY, _EMPTY
            return
        set_rows = ~equality & (np.isfinite(level.lower) | np.isfinite(level.upper))
        if n_equality:
            self.A_eq, self.b_eq = level.A[equality], level.lower[equality]
        else:
            self.A_eq, self.b_eq = level.A[:0], _EMPTY
        if np.count_nonzero(set_rows) == set_rows.size:
            self.A_set, self.l_set, self.u_set = level.A, level.lower, level.upper
        else:
            self.A_set = level.A[set_rows]
            self.l_set, self.u_set = level.lower[set_rows], level.upper[set_rows]


class HeldRows:
    """Set-based rows of the levels solved so far, with their relaxed bounds.

    A row is stored normalised (unit norm; zero rows are dropped, they cannot change), with
    bounds :math:`l' = \\min(l, a)`, :math:`u' = \\max(u, a)`, :math:`a` its value at the
    stage's optimum: a met row keeps its set, a violated one cannot get worse. After every stage
    the bounds are widened to contain the new point (:meth:`include`, by at most the accepted
    solver error), so the next stage is feasible at :math:`y = 0`. Storage is allocated once per
    solve; released rows are compacted out, the first ``count`` rows are the held ones.
    """

    __slots__ = ("_rows", "_bounds", "_lower", "_upper", "_stage", "count")

    def __init__(self, n: int, capacity: int) -> None:
        self._rows = np.empty((capacity, n))
        # lower and upper bounds and the stage of each row, one array (one kernel argument)
        self._bounds = np.empty((3, capacity))
        self._lower, self._upper, self._stage = self._bounds
        self.count = 0

    def __len__(self) -> int:
        return self.count

    @property
    def rows(self) -> FloatArray:
        return self._rows[: self.count]

    @property
    def storage(self) -> tuple[FloatArray, FloatArray]:
        """The whole storage, ``(rows, bounds)``: ``bounds`` holds the lower and upper bounds
        and the stage of every row (what :func:`tpqp.solvers.hqp.kernels.plain_cascade`
        fills in; it returns the new ``count``)."""
        return self._rows, self._bounds

    def keep(
        self, A: FloatArray, lower: FloatArray, upper: FloatArray, reached: FloatArray, stage: int
    ) -> None:
        """Hold rows ``lower <= A dq <= upper`` solved at ``stage`` with ``reached = A dq*``."""
        if not A.shape[0]:
            return
        norms = np.sqrt(np.einsum("ij,ij->i", A, A))
        # the normalised rows and bounds in one compiled pass (zero rows dropped)
        self.count = kernels.hold_rows(
            self._rows,
            self._lower,
            self._upper,
            self._stage,
            self.count,
            A,
            lower,
            upper,
            reached,
            norms,
            float(stage),
        )

    def include(self, dq: FloatArray) -> None:
        """Widen the bounds so that ``dq`` is inside every held row."""
        count = self.count
        if count:
            kernels.widen_bounds(self._lower, self._upper, self._rows[:count] @ dq)

    def violation(self, dq: FloatArray) -> float:
        """Largest amount by which ``dq`` leaves a held row's bounds (0 inside all)."""
        count = self.count
        if not count:
            return 0.0
        value = self._rows[:count] @ dq
        below = self._lower[:count] - value
        above = value - self._upper[:count]
        return max(0.0, float(below.max()), float(above.max()))

    def release(self, mask: np.ndarray) -> FloatArray:
        """Drop the rows in ``mask`` (they become fixed equalities); return them."""
        released, self.count = kernels.release_rows(self._rows, self._bounds, self.count, mask)
        return released

    def layout(self) -> bytes:
        """The level each held row came from, in order: two stages whose held rows have the
        same layout (and levels the same rows) can share an active-set guess."""
        return self._stage[: self.count].tobytes()

    def stacked(self, stage: int, margin: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(C, l, u)`` over ``dq`` for ``stage``, widened by ``margin * (stage - j)``."""
        count = self.count
        lower, upper = kernels.widened_bounds(
            self._lower, self._upper, self._stage, count, float(stage), float(margin)
        )
        return self._rows[:count], lower, upper


def level_qp(
    index: int,
    rows: LevelRows,
    held: HeldRows,
    dq: FloatArray,
    basis: FloatArray,
    weight: float,
    center: FloatArray | None,
    margin: float,
) -> QPProblem:
    """QP of one level over ``x = (y, v_I)``, ``dq_k = dq + basis y``, ``w_I = |A_I| v_I``
    (module docstring; each own row and its slack scaled by the row's norm).

    Constraint rows: the held rows first, then the level's own set-based rows (multipliers in
    units of the unit-norm rows, like the held rows).
    """
    r = basis.shape[1]
    A_eq, A_set = rows.A_eq, rows.A_set
    m_in = A_set.shape[0]
    projected = A_eq @ basis
    error_eq = rows.b_eq - A_eq @ dq
    value_set = A_set @ dq
    # slack of own row i as w_i = s_i v_i, s_i = |A_i| (the same QP): every own constraint row
    # is then well scaled, [A_i Z / s_i, 1], and the slack weighs s_i^2 in the objective
    norms = np.sqrt(np.einsum("ij,ij->i", A_set, A_set))
    norms[norms == 0.0] = 1.0
    H = np.zeros((r + m_in, r + m_in))
    H[:r, :r] = projected.T @ projected
    H[:r, :r] += weight * np.eye(r)
    H[r:, r:] = np.diag(norms * norms)
    g = np.zeros(r + m_in)
    g[:r] = -(projected.T @ error_eq)
    if center is not None:
        g[:r] -= weight * center
    C_held, l_held, u_held = held.stacked(index, margin)
    held_value = C_held @ dq
    n_held = C_held.shape[0]
    C = np.zeros((n_held + m_in, r + m_in))
    C[:n_held, :r] = C_held @ basis
    C[n_held:, :r] = (A_set @ basis) / norms[:, None]
    C[n_held:, r:] = np.eye(m_in)
    lower = np.concatenate((l_held - held_value, (rows.l_set - value_set) / norms))
    upper = np.concatenate((u_held - held_value, (rows.u_set - value_set) / norms))
    return QPProblem(H, g, C, lower, upper)


def least_norm_qp(
    stage: int, held: HeldRows, dq: FloatArray, basis: FloatArray, margin: float
) -> QPProblem:
    """``min ||dq + basis y||^2`` over ``y`` subject to the held rows (the last stage)."""
    r = basis.shape[1]
    C_held, l_held, u_held = held.stacked(stage, margin)
    held_value = C_held @ dq
    return QPProblem(
        np.eye(r), basis.T @ dq, C_held @ basis, l_held - held_value, u_held - held_value
    )
