"""Compiled check of the rows a task has just computed (:meth:`tpqp.levels.Level.from_finite_rows`).

Every task builds its level every control step; the numpy checks of a level (a sum of squares
of ``A``, two of the bounds, a comparison, the equality mask) are four to six small numpy
calls, a few microseconds each on these sizes. :func:`rows_valid` makes the same decision in
one pass: it is the exact per-entry condition of which the numpy sums of squares are the fast
sufficient test (every entry of ``A`` finite and within the bound; per row ``l <= u``, each
bound within the bound or infinite on its own side), so a level accepted here is exactly a
level the validating constructor accepts.
"""

from __future__ import annotations

import numpy as np

from tpqp.jit import kernel

__all__ = ["equality_rows_valid", "rows_valid"]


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
