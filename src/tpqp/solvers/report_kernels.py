"""Compiled row checks of a solution (:func:`tpqp.solvers.base.build_result`).

Every solve reports, per row of every level, its violation and whether it is active; in numpy
that is a dozen small array operations (two differences, a minimum, a maximum, two absolute
values, comparisons, masks), a few microseconds each on these sizes. :func:`row_violations`
computes the same entries in one pass, with the same IEEE operations per entry, so the entries
are bitwise those of the numpy expressions (the per-level sums of squares stay numpy's).
"""

from __future__ import annotations

import numpy as np

from tpqp.jit import kernel

__all__ = ["row_violations"]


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
