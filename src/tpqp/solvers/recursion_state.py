"""Bookkeeping of one solve of the set-based recursion (:mod:`tpqp.solvers.recursive`).

:class:`StackedProblem` holds the stacked rows of a solve and what every pass reuses;
:class:`Activity` which set-based rows are active, at which stage and bound; and
:class:`RecursionState` the recursion's velocity and null-space basis after each level.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from tpqp.levels import BoolArray, FloatArray, Level
from tpqp.solvers.base import stack_levels
from tpqp.solvers.linalg import full_svd, numerical_rank

__all__ = [
    "Activity",
    "PackedState",
    "RecursionState",
    "StackLayout",
    "StackedProblem",
    "blank_packed",
    "identity_step",
    "vector_norm",
]


def vector_norm(vector: FloatArray) -> float:
    """:func:`numpy.linalg.norm` of a contiguous 1-D float array (the same ``sqrt(x . x)``)
    without its dispatch."""
    return math.sqrt(float(vector.dot(vector)))


def identity_step(
    J: FloatArray, error: FloatArray, *, damping: float, rank_tolerance: float
) -> tuple[FloatArray, FloatArray]:
    """:func:`prioritized_step` with the identity as null-space basis, without its products.

    With :math:`Z = I` the projected Jacobian is ``J`` itself, the step is the coordinates and
    the next basis is :math:`V_0` (the same numbers: products with the identity are exact).
    """
    U, s, Vt = full_svd(J)
    rank = numerical_rank(s, rank_tolerance)
    if damping > 0.0:
        k = s.size
        gains = s / (s * s + damping * damping)
        coordinates = Vt[:k].T @ (gains * (U[:, :k].T @ error))
    else:
        coordinates = Vt[:rank].T @ ((U[:, :rank].T @ error) / s[:rank])
    return coordinates, Vt[rank:].T


# the norms, levels, level scales, mixed levels and bound magnitudes of the rows (row_facts)
RowFacts = tuple[FloatArray, np.ndarray, FloatArray, BoolArray, FloatArray, FloatArray]
# a RecursionState as the kernels' arrays (RecursionState.packed)
PackedState = tuple[FloatArray, FloatArray, FloatArray, np.ndarray, FloatArray, np.ndarray]


@dataclasses.dataclass
class RecursionState:
    """The recursion for one choice of active rows: ``dq`` and the null-space basis after each
    level, and before each level's own rows (after the rows it holds for higher levels)."""

    dq_after: list[FloatArray]
    # None stands for the identity (nothing active yet); a basis ``Z`` is the transpose of a
    # C-contiguous ``Z^T`` (the kernels' layout, see tpqp.solvers.recursion_kernels)
    basis_after: list[FloatArray | None]
    dq_entry: list[FloatArray]
    basis_entry: list[FloatArray | None]

    @classmethod
    def start(cls, n: int, count: int) -> RecursionState:
        zero = np.zeros(n)
        return cls([zero] * count, [None] * count, [zero] * count, [None] * count)

    @property
    def dq(self) -> FloatArray:
        return self.dq_after[-1]

    def copy(self) -> RecursionState:
        return RecursionState(
            list(self.dq_after), list(self.basis_after), list(self.dq_entry), list(self.basis_entry)
        )

    def assign(self, other: RecursionState) -> None:
        self.dq_after, self.basis_after = other.dq_after, other.basis_after
        self.dq_entry, self.basis_entry = other.dq_entry, other.basis_entry

    @classmethod
    def from_packed(cls, packed: PackedState) -> RecursionState:
        """The state of a packed one (views of its arrays, which are not to be written after)."""
        dq_after, dq_entry, basis_after, width_after, basis_entry, width_entry = packed
        after_widths, entry_widths = width_after.tolist(), width_entry.tolist()
        return cls(
            list(dq_after),
            [None if w < 0 else basis_after[i, :w].T for i, w in enumerate(after_widths)],
            list(dq_entry),
            [None if w < 0 else basis_entry[i, :w].T for i, w in enumerate(entry_widths)],
        )

    def packed(self) -> PackedState:
        """The state as the kernels' arrays (new ones, the kernels may write them): the
        velocities after and at the entry of each level ``(count, n)``, and the transposed
        bases ``(count, n, n)`` with their widths (-1: the identity), as
        :func:`tpqp.solvers.recursion_kernels.recurse_levels` returns them."""
        count, n = len(self.dq_after), self.dq_after[0].shape[0]
        arrays: list[np.ndarray] = [np.array(self.dq_after), np.array(self.dq_entry)]
        for bases in (self.basis_after, self.basis_entry):
            packed_bases = np.zeros((count, n, n))
            widths = np.full(count, -1, dtype=np.int64)
            for index, basis in enumerate(bases):
                if basis is not None:
                    widths[index] = basis.shape[1]
                    packed_bases[index, : basis.shape[1]] = basis.T
            arrays += [packed_bases, widths]
        dq_after, dq_entry, basis_after, width_after, basis_entry, width_entry = arrays
        return dq_after, dq_entry, basis_after, width_after, basis_entry, width_entry


def blank_packed(count: int, n: int) -> PackedState:
    """A packed state of ``count`` levels and ``n`` columns whose arrays are not written yet
    (the first pass of :func:`tpqp.solvers.recursion_search.activation_search` writes every
    slot)."""
    return (
        np.empty((count, n)),
        np.empty((count, n)),
        np.empty((count, n, n)),
        np.empty(count, dtype=np.int64),
        np.empty((count, n, n)),
        np.empty(count, dtype=np.int64),
    )


class StackLayout:
    """What a solve of the recursion needs that depends only on the level sizes: the level
    bounds and the scratch arrays of a solve that is one compiled call (the activity's arrays,
    the packed state, the residual of each level and the stranded rows, all written from
    scratch by the solve).

    The controller solves stacks of one layout thousands of times; a solver keeps the layouts
    it met (:meth:`tpqp.solvers.recursive.RecursiveSolver.solve`), one solve at a time per
    layout, so that a solve allocates only what its result keeps."""

    def __init__(self, sizes: tuple[int, ...], n: int) -> None:
        bounds = [0]
        for size in sizes:
            bounds.append(bounds[-1] + size)
        self.n, self.count, self.m = n, len(sizes), bounds[-1]
        self.bounds = bounds
        self.bounds_array = np.array(bounds, dtype=np.int64)
        m = self.m
        self.activity = (
            np.empty(m, dtype=np.int64),  # stage
            np.empty(m),  # target
            np.empty(m, dtype=np.int8),  # side
            np.empty(m, dtype=np.int64),  # order
            np.empty(m, dtype=bool),  # tested
        )
        self.packed = blank_packed(self.count, n)
        self.residuals = np.empty(self.count)
        self.stranded_out = np.empty(m, dtype=np.int64)  # the search's stranded rows


class StackedProblem:
    """The stacked rows of one solve and the quantities every pass reuses.

    The stacked arrays are made on construction; what the Python passes read about the rows
    (norms, levels, scales, slices, ...) is computed on first use: a solve that is one compiled
    call (:func:`tpqp.solvers.recursion_search.activation_search` computes them itself) never
    reads it."""

    def __init__(self, levels: list[Level], n: int, layout: StackLayout | None = None) -> None:
        self.n = n
        if layout is None:
            A, lower, upper, equality, bounds = stack_levels(levels, n)
            bounds_array = np.array(bounds, dtype=np.int64)
        else:
            # stack_levels' arrays with the layout's bounds, the bounds in one call (both
            # halves of it are C-contiguous, as the kernels take them)
            rows, bounds_values = [], []
            for level in levels:
                rows.append(level.A)
                bounds_values.append(level.lower)
            for level in levels:
                bounds_values.append(level.upper)
            A = np.concatenate(rows, axis=0)
            both = np.concatenate(bounds_values)
            lower, upper = both[: layout.m], both[layout.m :]
            equality = lower == upper
            bounds, bounds_array = layout.bounds, layout.bounds_array
        A = np.ascontiguousarray(A, dtype=np.float64)  # the kernels' layout (a no-op as a rule)
        self.stacked = (A, lower, upper, equality, bounds)
        self.A, self.lower, self.upper, self.equality, self.bounds = (
            A,
            lower,
            upper,
            equality,
            bounds,
        )
        self.count = len(levels)
        self.bounds_array = bounds_array
        # where the compiled search writes the stranded rows (the layout's scratch)
        self.stranded_out = (
            np.empty(A.shape[0], dtype=np.int64) if layout is None else layout.stranded_out
        )
        # states already computed in this solve, keyed on the activity that determines them
        # (see RecursiveSolver._recurse)
        self.memo: dict[bytes, RecursionState] | None = {}
        # the last sets test per tolerance, with the velocity it was made at (kept alive, so
        # that an identity check is exact)
        self.outside: dict[float, tuple[FloatArray, tuple[BoolArray, BoolArray, FloatArray]]] = {}

    @functools.cached_property
    def slices(self) -> list[slice]:
        bounds = self.bounds
        return [slice(bounds[i], bounds[i + 1]) for i in range(self.count)]

    @functools.cached_property
    def inequality(self) -> BoolArray:
        return ~self.equality

    @functools.cached_property
    def any_inequality(self) -> bool:
        return bool(self.inequality.any())

    @functools.cached_property
    def _facts(self) -> RowFacts:
        """Norms, levels, level scales, levels with set-based rows (levels of equality rows
        only are always fully active: no per-pass row selection) and bound magnitudes, in one
        call (:func:`tpqp.solvers.recursion_kernels.row_facts`)."""
        from tpqp.solvers.recursion_kernels import row_facts  # imports numba: on first use

        rows = (self.A, self.lower, self.upper, self.equality, self.bounds_array)
        facts: RowFacts = row_facts(*rows)
        return facts

    @property
    def norms(self) -> FloatArray:
        return self._facts[0]

    @property
    def row_level(self) -> np.ndarray:
        return self._facts[1]

    @property
    def level_scale_array(self) -> FloatArray:
        return self._facts[2]

    @property
    def mixed_array(self) -> BoolArray:
        return self._facts[3]

    @property
    def lower_size(self) -> FloatArray:
        return self._facts[4]

    @property
    def upper_size(self) -> FloatArray:
        return self._facts[5]

    @functools.cached_property
    def row_level_list(self) -> list[int]:
        levels: list[int] = self.row_level.tolist()
        return levels

    @functools.cached_property
    def no_basis(self) -> FloatArray:
        """The transposed basis argument of the identity."""
        return np.zeros((0, self.n))

    def level_of(self, row: int) -> int:
        return self.row_level_list[row]

    def groups(self, rows: list[int]) -> list[list[int]]:
        """``rows`` (sorted) cut into runs of one source level each, in order."""
        level = self.row_level_list
        runs: list[list[int]] = []
        for row in rows:
            if runs and level[runs[-1][0]] == level[row]:
                runs[-1].append(row)
            else:
                runs.append([row])
        return runs


class Activity:
    """Which set-based rows are active, where they are held and at which bound.

    A row of level ``j`` activated at stage ``k >= j`` (``stage[r] = k``) is an equality at its
    bound from stage ``k`` on: among level ``k``'s own rows when ``k == j``, else in the block
    that level ``k`` holds for the higher levels, solved just before its own rows.
    Equality rows have ``stage`` = their level; inactive rows -1.
    """

    def __init__(self, problem: StackedProblem) -> None:
        m = problem.A.shape[0]
        self.stage = np.where(problem.equality, problem.row_level, -1)
        self.target = np.where(problem.equality, problem.lower, 0.0)
        self.side = np.zeros(m, dtype=np.int8)  # +1 upper, -1 lower, 0 inactive
        self.order = np.zeros(m, dtype=np.int64)  # activation counter per row
        self.tested = np.zeros(m, dtype=bool)  # one release test per row and solve
        self.held: dict[int, list[int]] = {}
        self.counter = 0

    @classmethod
    def blank(cls, m: int, arrays: tuple[np.ndarray, ...] | None = None) -> Activity:
        """An activity of ``m`` rows whose arrays are not written yet (the compiled search
        writes them: :func:`tpqp.solvers.recursion_search.activation_search` with
        ``first_pass``): new ones, or ``arrays`` (stage, target, side, order, tested, as
        :attr:`StackLayout.activity` holds them)."""
        activity = cls.__new__(cls)
        if arrays is None:
            arrays = (
                np.empty(m, dtype=np.int64),
                np.empty(m),
                np.empty(m, dtype=np.int8),
                np.empty(m, dtype=np.int64),
                np.empty(m, dtype=bool),
            )
        activity.stage, activity.target, activity.side, activity.order, activity.tested = arrays
        activity.held = {}
        activity.counter = 0
        return activity

    def activate(
        self, problem: StackedProblem, rows: list[int], below: BoolArray, stage: int
    ) -> None:
        for row in rows:
            low = bool(below[row])
            self.stage[row] = stage
            self.side[row] = -1 if low else 1
            self.target[row] = problem.lower[row] if low else problem.upper[row]
            self.counter += 1
            self.order[row] = self.counter
            if problem.row_level_list[row] < stage:
                self.held.setdefault(stage, []).append(row)
                self.held[stage].sort()

    def release(self, problem: StackedProblem, row: int) -> None:
        stage = int(self.stage[row])
        if problem.row_level_list[row] < stage:
            self.held[stage].remove(row)
            if not self.held[stage]:
                del self.held[stage]
        self.stage[row], self.side[row], self.target[row] = -1, 0, 0.0

    def rebuild_held(self, problem: StackedProblem) -> None:
        """``held`` from the stages (after a kernel changed them in place): the rows of each
        stage that come from a higher level, in row order."""
        held: dict[int, list[int]] = {}
        level = problem.row_level_list
        for row, stage in enumerate(self.stage.tolist()):
            if stage > level[row]:
                held.setdefault(stage, []).append(row)
        self.held = held

    @property
    def active(self) -> BoolArray:
        return self.stage >= 0

    def copy(self) -> Activity:
        clone = Activity.__new__(Activity)
        clone.stage, clone.target = self.stage.copy(), self.target.copy()
        clone.side, clone.order, clone.tested = self.side.copy(), self.order.copy(), self.tested
        clone.held = {stage: list(rows) for stage, rows in self.held.items()}
        clone.counter = self.counter
        return clone
