"""Solver interface shared by the recursive and the hierarchical-QP solvers.

A solver maps a priority-ordered sequence of :class:`~tpqp.levels.Level` (highest priority
first) to a velocity :math:`\\dot q` and a report per level. Both solvers return the same
:class:`SolveResult`, so the control loop, the reports and the tests treat them identically.
"""

from __future__ import annotations

import math
import numbers
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tpqp.errors import SolverSettingsError
from tpqp.finite import all_finite
from tpqp.levels import BoolArray, FloatArray, Level
from tpqp.solvers.report_kernels import level_reports, level_violations

__all__ = ["LevelReport", "SolveResult", "Solver", "build_result", "build_stacked_result"]

STATUS_OPTIMAL = "optimal"
STATUS_FAILED = "failed"
STATUS_BUDGET_EXHAUSTED = "budget_exhausted"
STATUS_INEXACT = "inexact"
STATUS_SUBOPTIMAL = "suboptimal"
STATUSES = (
    STATUS_OPTIMAL,
    STATUS_FAILED,
    STATUS_BUDGET_EXHAUSTED,
    STATUS_INEXACT,
    STATUS_SUBOPTIMAL,
)


@dataclass(frozen=True, eq=False)
class LevelReport:
    """How one level fared at the solution.

    Attributes:
        name: The level's name.
        residual: :math:`\\|v(\\dot q)\\|_2`, norm of the level's violation (0 when every row is
            inside its set / meets its target).
        active: Boolean ``(m,)``: inequality rows that are binding or violated at the solution
            (``v_r != 0`` or :math:`|a_r - b| \\le` tol on a finite bound ``b``); equality rows
            are always False.
        satisfied: ``residual <= tol``.
    """

    name: str
    residual: float
    active: BoolArray
    satisfied: bool


@dataclass(frozen=True, eq=False)
class SolveResult:
    """Result of one hierarchical solve.

    Attributes:
        dq: Velocity, shape ``(n,)``; never NaN (zeros or the last good partial solution when
            the solve failed).
        levels: One :class:`LevelReport` per level, in priority order.
        status: ``"optimal"``; ``"failed"`` (nothing could be computed for some stage: every
            QP backend and fallback broke down, or a per-QP iteration cap was hit; ``dq`` is the
            solution of the levels above it); ``"budget_exhausted"`` (the solver's iteration
            budget per solve ran out; ``dq`` is the best point found, optimal for the levels
            solved before); ``"inexact"`` (every backend broke down on some stage, which was
            then left where the levels above put ``dq``, and the cascade went on; ``message``
            names the stage); or ``"suboptimal"`` (a solution whose unmet level the solver
            cannot blame on the higher ones, e.g. a set-based row left outside its set although
            its level could still move along it; ``message`` says which). A level that
            conflicts with a higher one is a normal outcome: the status stays ``"optimal"`` and
            ``unmet_level`` tells which level gave way.
        unmet_level: Index of the first level whose residual exceeds the tolerance, or None.
        unmet_by: Residual of that level (0.0 when every level is met).
        iterations: QP iterations summed over the cascade (HQP) or recursion passes (recursive).
        solve_time: Wall time of the solve in seconds.
        solver: Name of the solver that produced the result.
        message: Why the solve failed or stopped early (empty when it did not).
        fallbacks: What the solver did to recover from numerical breakdowns, one entry per
            stage that needed it (e.g. the stage, the status of the backend that broke down and
            the fallback that solved it); empty on the normal path.
    """

    dq: FloatArray
    levels: tuple[LevelReport, ...]
    status: str
    unmet_level: int | None
    unmet_by: float
    iterations: int
    solve_time: float
    solver: str
    message: str = ""
    fallbacks: tuple[str, ...] = ()

    @property
    def residuals(self) -> FloatArray:
        """Residual of every level, shape ``(L,)``."""
        return np.array([report.residual for report in self.levels], dtype=np.float64)

    @property
    def success(self) -> bool:
        """True when ``status == "optimal"``."""
        return self.status == STATUS_OPTIMAL


def _safe_norm(vector: FloatArray) -> float:
    """Euclidean norm without overflow of the squares (rows scaled up to ~1e300)."""
    largest = float(np.abs(vector).max(initial=0.0))
    if largest == 0.0 or not np.isfinite(largest):
        return largest
    return largest * float(np.linalg.norm(vector / largest))


def active_rows(level: Level, dq: FloatArray, tolerance: float) -> BoolArray:
    """Inequality rows of ``level`` that are violated or within ``tolerance`` of a finite bound."""
    value = level.A @ dq
    violated = (value < level.lower) | (value > level.upper)
    with np.errstate(invalid="ignore"):  # inf - inf never happens: value is finite
        near_lower = np.abs(value - level.lower) <= tolerance
        near_upper = np.abs(value - level.upper) <= tolerance
    return (violated | near_lower | near_upper) & level.inequality_mask


def build_result(
    levels: Sequence[Level],
    dq: FloatArray,
    *,
    solver: str,
    tolerance: float,
    started: float,
    iterations: int,
    failure: str = "",
    stacked: tuple[FloatArray, FloatArray, FloatArray, BoolArray, list[int]] | None = None,
    status: str = "",
    fallbacks: Sequence[str] = (),
) -> SolveResult:
    """Assemble a :class:`SolveResult` for ``dq`` (reports, unmet level, timing).

    Args:
        levels: The levels that were solved, highest priority first.
        dq: Solution; replaced by zeros if it is not finite (a solver never returns NaN).
        solver: Solver name.
        tolerance: Residual below which a level is met; also the binding tolerance.
        started: ``time.perf_counter()`` at the start of the solve.
        iterations: QP iterations or recursion passes.
        failure: Failure message; non-empty means status ``"failed"``.
        stacked: The rows of every level stacked, if the solver has them already:
            ``(A, lower, upper, equality_mask, bounds)`` with level ``i`` in rows
            ``bounds[i]:bounds[i + 1]``; otherwise they are stacked here.
        status: Status other than ``"optimal"``/``"failed"`` (e.g. ``"budget_exhausted"``, with
            ``failure`` as its message); empty: decided by ``failure``.
        fallbacks: Recoveries from numerical breakdowns (see :class:`SolveResult`).
    """
    solution = np.array(dq, dtype=np.float64)
    if not all_finite(solution):
        failure = (failure + "; " if failure else "") + "non-finite dq replaced by zeros"
        solution = np.zeros_like(solution)
        status = STATUS_FAILED
    if not status:
        status = STATUS_FAILED if failure else STATUS_OPTIMAL
    solution.setflags(write=False)
    if stacked is None:
        stacked = stack_levels(levels, solution.size)
    A, lower, upper, equality, bounds = stacked
    reports = []
    unmet_level: int | None = None
    unmet_by = 0.0
    # every level at once: one product, then one compiled pass for the activity of every row
    # and the sum of squared violations of every level (the numpy expressions' bits)
    value = A @ solution
    plain = _plain_rows(value, lower, upper, equality)
    violation: FloatArray | None = None
    if plain:
        active_all, level_totals = level_violations(
            value, lower, upper, equality, np.array(bounds, dtype=np.int64), float(tolerance)
        )
        totals = level_totals.tolist()
    else:
        violation, squares, active_all = _row_violations_numpy(
            value, lower, upper, equality, tolerance
        )
        totals = per_level(np.add, squares, bounds)  # one sum of squares per level
    active_all.setflags(write=False)  # its per-level slices are the reports' read-only masks
    start = bounds[0]
    for index, level in enumerate(levels):
        stop = bounds[index + 1]
        total = totals[index]
        # |v_r| near or above 1e150: the scaled norm
        if total < 1e300:
            residual = math.sqrt(total)
        else:
            if violation is None:
                violation = _row_violations_numpy(value, lower, upper, equality, tolerance)[0]
            with np.errstate(over="ignore"):
                residual = _safe_norm(violation[start:stop])
        satisfied = residual <= tolerance
        if not satisfied and unmet_level is None:
            unmet_level, unmet_by = index, residual
        reports.append(_level_report(level.name, residual, active_all[start:stop], satisfied))
        start = stop
    return _solve_result(
        dq=solution,
        levels=tuple(reports),
        status=status,
        unmet_level=unmet_level,
        unmet_by=unmet_by,
        iterations=int(iterations),
        solve_time=time.perf_counter() - started,
        solver=solver,
        message=failure,
        fallbacks=tuple(fallbacks),
    )


def build_stacked_result(
    levels: Sequence[Level],
    dq: FloatArray,
    *,
    solver: str,
    tolerance: float,
    started: float,
    iterations: int,
    stacked: tuple[FloatArray, FloatArray, FloatArray, BoolArray, list[int]],
    bounds_array: NDArray[np.int64],
    residuals: FloatArray,
) -> SolveResult:
    """:func:`build_result` ``(levels, dq, ..., stacked=stacked)`` for a solve that did not fail
    (no failure message, no status, no fallbacks): the same result, bit for bit, with the
    finiteness test, the activity of every row and the residual of every level in one compiled
    call (:func:`tpqp.solvers.report_kernels.level_reports`).

    Args:
        stacked: As for :func:`build_result`, made by ``numpy.concatenate`` of the levels' rows
            (C-contiguous float64 ``A``, ``lower`` and ``upper``, the bool ``lower == upper``).
        bounds_array: ``bounds`` as an int64 array.
        residuals: A float64 array of one entry per level, overwritten (scratch space).

    A non-finite ``dq``, a level whose sum of squared violations reaches 1e300 or bounds of
    another dtype take :func:`build_result` itself.
    """
    A, lower, upper, equality, bounds = stacked
    solution = np.array(dq, dtype=np.float64)
    value = A @ solution
    active_all = np.empty(value.shape[0], dtype=np.bool_)
    if not (
        lower.dtype == _FLOAT64
        and upper.dtype == _FLOAT64
        and level_reports(
            solution,
            value,
            lower,
            upper,
            equality,
            bounds_array,
            float(tolerance),
            active_all,
            residuals,
        )
    ):
        return build_result(
            levels,
            dq,
            solver=solver,
            tolerance=tolerance,
            started=started,
            iterations=iterations,
            stacked=stacked,
        )
    solution.setflags(write=False)
    active_all.setflags(write=False)  # its per-level slices are the reports' read-only masks
    reports = []
    unmet_level: int | None = None
    unmet_by = 0.0
    start = 0
    for index, residual in enumerate(residuals.tolist()):
        stop = bounds[index + 1]
        satisfied = residual <= tolerance
        if not satisfied and unmet_level is None:
            unmet_level, unmet_by = index, residual
        report = _new(LevelReport)  # (as _level_report, without its call)
        report.__dict__.update(
            name=levels[index].name,
            residual=residual,
            active=active_all[start:stop],
            satisfied=satisfied,
        )
        reports.append(report)
        start = stop
    return _solve_result(
        dq=solution,
        levels=tuple(reports),
        status=STATUS_OPTIMAL,
        unmet_level=unmet_level,
        unmet_by=unmet_by,
        iterations=int(iterations),
        solve_time=time.perf_counter() - started,
        solver=solver,
        message="",
        fallbacks=(),
    )


def _plain_rows(
    value: NDArray[Any], lower: NDArray[Any], upper: NDArray[Any], equality: Any
) -> bool:
    """Whether the stacked rows are the kernel's one argument type: contiguous float64 (and
    bool) vectors of one length (what the solvers' levels always give)."""
    m = value.shape[0]
    return (
        lower.dtype == _FLOAT64
        and upper.dtype == _FLOAT64
        and equality.dtype == np.bool_
        and lower.shape == upper.shape == equality.shape == (m,)
        and lower.flags.c_contiguous
        and upper.flags.c_contiguous
        and equality.flags.c_contiguous
    )


def _row_violations_numpy(
    value: FloatArray, lower: FloatArray, upper: FloatArray, equality: BoolArray, tolerance: float
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """:func:`tpqp.solvers.report_kernels.row_violations` in numpy (any array layout)."""
    with np.errstate(invalid="ignore", over="ignore"):  # inf - inf never happens: A dq is finite
        below = value - lower
        above = value - upper
        violation = np.minimum(below, 0.0) + np.maximum(above, 0.0)
        squares = violation * violation
        near = (np.abs(below) <= tolerance) | (np.abs(above) <= tolerance)
        active = ((violation != 0.0) | near) & ~np.asarray(equality, dtype=bool)
    return violation, squares, active


_FLOAT64 = np.dtype(np.float64)
_new = object.__new__


def _level_report(name: str, residual: float, active: BoolArray, satisfied: bool) -> LevelReport:
    """``LevelReport(name, residual, active, satisfied)`` without the frozen dataclass's four
    checked setattrs (one report per level per solve)."""
    report = object.__new__(LevelReport)
    report.__dict__.update(name=name, residual=residual, active=active, satisfied=satisfied)
    return report


def _solve_result(**values: Any) -> SolveResult:
    """``SolveResult(**values)`` (every field given) without the frozen dataclass's ten
    checked setattrs (one result per solve)."""
    result = object.__new__(SolveResult)
    result.__dict__.update(values)
    return result


def per_level(ufunc: np.ufunc, values: NDArray[Any], bounds: list[int]) -> list[Any]:
    """``ufunc.reduce`` of each level's rows ``values[bounds[i]:bounds[i + 1]]``, as a list.

    One ``reduceat`` call when no level is empty (it cannot express an empty segment), else one
    reduction per level (an empty level gets the ufunc's identity).
    """
    count = len(bounds) - 1
    if count and all(bounds[i] < bounds[i + 1] for i in range(count)):
        return list(ufunc.reduceat(values, bounds[:-1]).tolist())
    return [ufunc.reduce(values[bounds[i] : bounds[i + 1]]).item() for i in range(count)]


def stack_levels(
    levels: Sequence[Level], n: int
) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray, list[int]]:
    """Rows of ``levels`` (``n`` columns) stacked: ``(A, lower, upper, equality_mask, bounds)``,
    level ``i`` in rows ``bounds[i]:bounds[i + 1]``."""
    if not levels:
        return np.zeros((0, n)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool), [0]
    bounds = [0]
    rows, lowers, uppers = [], [], []
    for level in levels:
        rows.append(level.A)
        lowers.append(level.lower)
        uppers.append(level.upper)
        bounds.append(bounds[-1] + level.A.shape[0])
    A = np.concatenate(rows, axis=0)
    lower = np.concatenate(lowers)
    upper = np.concatenate(uppers)
    # each level's mask is its ``lower == upper``: the same entries in one comparison
    equality = lower == upper
    return A, lower, upper, equality, bounds


class Solver(ABC):
    """A hierarchical solver: priority-ordered levels in, one velocity and reports out."""

    @property
    @abstractmethod
    def name(self) -> str:
        """Short name used in reports (e.g. ``"recursive"``, ``"hqp[proxsuite]"``)."""

    @abstractmethod
    def solve(self, levels: Sequence[Level]) -> SolveResult:
        """Solve the hierarchy ``levels`` (highest priority first).

        Raises:
            LevelError: the levels are not all Level objects with the same ``n``.
        """

    def reset(self) -> None:  # noqa: B027 (a no-op default, not abstract)
        """Forget what earlier solves left (warm starts): the next solve is a cold one, with
        the bits of a fresh solver. Runs call it at their start, so that a solver shared by
        runs carries no history from one into the other. Solvers without history: a no-op."""


def check_integer(name: str, value: object, minimum: int) -> int:
    """Return ``value`` as int if it is a whole number >= ``minimum`` (``3`` or ``3.0``; not a
    bool, a string or inf), else raise :class:`SolverSettingsError` naming the setting."""
    error = SolverSettingsError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise error
    if isinstance(value, numbers.Integral):
        whole = int(value)
    else:
        number = float(value)
        if not number.is_integer():  # also inf and NaN
            raise error
        whole = int(number)
    if whole < minimum:
        raise error
    return whole


def check_flag(name: str, value: object) -> bool:
    """Return ``value`` if it is a bool (numpy's too), else raise :class:`SolverSettingsError`
    (``bool("no")`` would be True)."""
    if not isinstance(value, (bool, np.bool_)):
        raise SolverSettingsError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_nonnegative(name: str, value: float, *, strict: bool = False) -> float:
    """Return ``value`` as float if finite and >= 0 (> 0 when ``strict``), else raise."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise SolverSettingsError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not np.isfinite(number) or number < 0.0 or (strict and number == 0.0):
        relation = "> 0" if strict else ">= 0"
        raise SolverSettingsError(f"{name} must be finite and {relation}, got {value!r}")
    return number
