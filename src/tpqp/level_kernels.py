"""Compiled check of the rows a task has just computed (:meth:`tpqp.levels.Level.from_finite_rows`).

Every task builds its level every control step; the numpy checks of a level (a sum of squares
of ``A``, two of the bounds, a comparison, the equality mask) are four to six small numpy
calls, a few microseconds each on these sizes. :func:`rows_valid` makes the same decision in
one pass: it is the exact per-entry condition of which the numpy sums of squares are the fast
sufficient test (every entry of ``A`` finite and within the bound; per row ``l <= u``, each
bound within the bound or infinite on its own side), so a level accepted here is exactly a
level the validating constructor accepts.

:func:`stacked_rows` stacks the rows of two levels (a task stack's level of two tasks with
rows, every control step) in one call instead of four ``np.concatenate``: copies, so the same
bytes.
"""

from __future__ import annotations

import numpy as np

from tpqp.jit import kernel

__all__ = ["equality_rows_valid", "rows_valid", "stacked_rows"]


@kernel
def rows_valid(
    A: np.ndarray, lower: np.ndarray, upper: np.ndarray, max_magnitude: float
) -> tuple[bool, np.ndarray]:
    """Whether ``A`` (m, n), ``lower`` and ``upper`` (m,) make a valid level (entries of ``A``
    and finite bounds at most ``max_magnitude``; NaN fails), and the equality mask
    ``lower == upper``."""
    m = A.shape[0]
    equality = np.empty(m, dtype=np.bool_)
    for row in range(m):
        for column in range(A.shape[1]):
            if not abs(A[row, column]) <= max_magnitude:
                return False, equality
        low = lower[row]
        high = upper[row]
        if not low <= high:
            return False, equality
        if not (abs(low) <= max_magnitude or low == -np.inf):
            return False, equality
        if not (abs(high) <= max_magnitude or high == np.inf):
            return False, equality
        equality[row] = low == high
    return True, equality


@kernel
def equality_rows_valid(A: np.ndarray, target: np.ndarray, max_magnitude: float) -> bool:
    """Whether ``A`` (m, n) and the equality targets ``target`` (m,) make a valid level of
    equality rows (``lower = upper = target``): :func:`rows_valid`'s decision for
    ``lower is upper``, where every row is an equality."""
    for row in range(A.shape[0]):
        for column in range(A.shape[1]):
            if not abs(A[row, column]) <= max_magnitude:
                return False
        if not abs(target[row]) <= max_magnitude:
            return False
    return True


@kernel
def stacked_rows(
    A_first: np.ndarray,
    lower_first: np.ndarray,
    upper_first: np.ndarray,
    equality_first: np.ndarray,
    A_second: np.ndarray,
    lower_second: np.ndarray,
    upper_second: np.ndarray,
    equality_second: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rows of a first level (``A_first`` (m1, n), its bounds and equality mask) followed
    by those of a second (m2, n): fresh ``A`` (m1 + m2, n), lower and upper bounds and
    equality mask, what ``np.concatenate`` of each pair gives."""
    first = A_first.shape[0]
    count = first + A_second.shape[0]
    n = A_first.shape[1]
    A = np.empty((count, n))
    lower = np.empty(count)
    upper = np.empty(count)
    equality = np.empty(count, dtype=np.bool_)
    for row in range(first):
        for column in range(n):
            A[row, column] = A_first[row, column]
        lower[row] = lower_first[row]
        upper[row] = upper_first[row]
        equality[row] = equality_first[row]
    for row in range(first, count):
        source = row - first
        for column in range(n):
            A[row, column] = A_second[source, column]
        lower[row] = lower_second[source]
        upper[row] = upper_second[source]
        equality[row] = equality_second[source]
    return A, lower, upper, equality
