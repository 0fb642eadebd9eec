"""Compiled row checks of a solution (:func:`tpqp.solvers.base.build_result`).

Every solve reports, per row of every level, its violation and whether it is active; in numpy
that is a dozen small array operations (two differences, a minimum, a maximum, two absolute
values, comparisons, masks), a few microseconds each on these sizes. :func:`row_violations`
computes the same entries in one pass, with the same IEEE operations per entry, so the entries
are bitwise those of the numpy expressions. :func:`level_violations` adds the sum of squares of
each level to it, in the order of numpy's own reductions (:func:`pairwise_sum`), so a solve's
reports are one kernel call after the product ``A dq``.
"""

from __future__ import annotations

import math

import numpy as np

from tpqp.jit import kernel

__all__ = ["level_reports", "level_violations", "pairwise_sum", "row_violations"]

# numpy's blocks of pairwise summation (PW_BLOCKSIZE in its loops_utils.h.src)
PAIRWISE_BLOCK = 128


@kernel
def row_violations(
    value: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    equality: np.ndarray,
    tolerance: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row ``r`` of ``value = A dq`` (finite) against its bounds: the signed violation
    :math:`v_r = \\min(a_r - l_r, 0) + \\max(a_r - u_r, 0)`, its square, and whether the row is
    active: an inequality row (``not equality[r]``) with ``v_r != 0`` or within ``tolerance``
    of a bound."""
    m = value.shape[0]
    violation = np.empty(m)
    squares = np.empty(m)
    active = np.empty(m, dtype=np.bool_)
    for row in range(m):
        below = value[row] - lower[row]
        above = value[row] - upper[row]
        entry = min(below, 0.0) + max(above, 0.0)
        violation[row] = entry
        squares[row] = entry * entry
        near = abs(below) <= tolerance or abs(above) <= tolerance
        active[row] = (entry != 0.0 or near) and not equality[row]
    return violation, squares, active


@kernel
def _block_sum(values: np.ndarray, start: int, count: int) -> float:
    """One leaf of numpy's pairwise summation: fewer than 8 entries one by one, else eight
    running sums combined as a tree, then the rest one by one."""
    if count < 8:
        total = 0.0
        for i in range(count):
            total += values[start + i]
        return total
    r0, r1, r2, r3 = values[start], values[start + 1], values[start + 2], values[start + 3]
    r4, r5, r6, r7 = values[start + 4], values[start + 5], values[start + 6], values[start + 7]
    i = 8
    while i < count - count % 8:
        at = start + i
        r0 += values[at]
        r1 += values[at + 1]
        r2 += values[at + 2]
        r3 += values[at + 3]
        r4 += values[at + 4]
        r5 += values[at + 5]
        r6 += values[at + 6]
        r7 += values[at + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < count:
        total += values[start + i]
        i += 1
    return total


@kernel
def pairwise_sum(values: np.ndarray, start: int, count: int) -> float:
    """``values[start:start + count]`` summed as numpy's ``add`` reduction sums a contiguous
    float64 run: blocks of at most :data:`PAIRWISE_BLOCK` entries, a longer run split in two
    halves (the first a multiple of 8) whose sums are added. Iterative (a cached recursive
    kernel does not load back): an explicit stack of the runs still to sum and of the sums
    made, in the order of the recursion."""
    if count <= PAIRWISE_BLOCK:
        return _block_sum(values, start, count)
    depth = 2
    while (count >> depth) > 0:
        depth += 1
    starts = np.empty(depth + 1, dtype=np.int64)
    counts = np.empty(depth + 1, dtype=np.int64)
    phases = np.empty(depth + 1, dtype=np.int64)  # 0: left half next, 1: right half, 2: add
    sums = np.empty(depth + 2)
    top, made = 0, 0
    starts[0], counts[0], phases[0] = start, count, 0
    while top >= 0:
        run_start, run_count = starts[top], counts[top]
        if run_count <= PAIRWISE_BLOCK:
            sums[made] = _block_sum(values, run_start, run_count)
            made += 1
            top -= 1
            continue
        half = run_count // 2
        half -= half % 8
        phase = phases[top]
        phases[top] = phase + 1
        if phase == 0:
            top += 1
            starts[top], counts[top], phases[top] = run_start, half, 0
        elif phase == 1:
            top += 1
            starts[top], counts[top], phases[top] = run_start + half, run_count - half, 0
        else:
            sums[made - 2] = sums[made - 2] + sums[made - 1]
            made -= 1
            top -= 1
    return float(sums[0])


@kernel
def level_violations(
    value: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    equality: np.ndarray,
    bounds: np.ndarray,
    tolerance: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Whether each row is active (as :func:`row_violations`) and the sum of the squared
    violations of each level, level ``i`` in rows ``bounds[i]:bounds[i + 1]``, with the bits
    of :func:`tpqp.solvers.base.per_level` (``np.add.reduceat``, which starts from a level's
    first entry, when no level is empty; else ``np.add.reduce`` per level, which starts from
    0)."""
    _, squares, active = row_violations(value, lower, upper, equality, tolerance)
    count = bounds.size - 1
    totals = np.zeros(count)
    any_empty = False
    for level in range(count):
        if bounds[level + 1] <= bounds[level]:
            any_empty = True
    for level in range(count):
        start, size = bounds[level], bounds[level + 1] - bounds[level]
        if size <= 0:
            continue
        if any_empty:
            totals[level] = 0.0 + pairwise_sum(squares, start, size)
        else:
            totals[level] = squares[start] + pairwise_sum(squares, start + 1, size - 1)
    return active, totals


@kernel
def level_reports(
    solution: np.ndarray,
    value: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    equality: np.ndarray,
    bounds: np.ndarray,
    tolerance: float,
    active: np.ndarray,
    residuals: np.ndarray,
) -> bool:
    """The reports of every level at ``solution`` in one call, into ``active`` ``(m,)`` (as
    :func:`level_violations`) and ``residuals`` ``(count,)`` (the square root of each level's
    sum of squared violations: :func:`tpqp.solvers.base.build_result`'s ``math.sqrt``, the
    same IEEE operation). False, with the outputs not to be read, when ``solution`` is not
    finite or a level's sum of squares is not below 1e300: ``build_result`` then takes its
    general path (zeros for a non-finite velocity, the scaled norm for huge violations)."""
    for column in range(solution.size):
        if not np.isfinite(solution[column]):
            return False
    rows, totals = level_violations(value, lower, upper, equality, bounds, tolerance)
    for level in range(totals.size):
        total = totals[level]
        if not total < 1e300:
            return False
        residuals[level] = math.sqrt(total)
    active[:] = rows
    return True
