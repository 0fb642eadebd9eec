"""Compiled kernel of the velocity-damper rows of set-based tasks (joint limits and the like).

:func:`tpqp.tasks.base.velocity_damper_level` keeps row ``i`` of the scalar task values
:math:`\\sigma` when it is within the buffer :math:`b` of a border and bounds it by
:math:`K(\\sigma_{min,i} - \\sigma_i) \\le J_i \\dot q \\le K(\\sigma_{max,i} - \\sigma_i)`.
:func:`damper_bounds` makes that selection and the bounds in one pass, with the same scalar
operations as the numpy expressions it replaces (so the same bits), for a scalar buffer.
"""

from __future__ import annotations

import numpy as np

from tpqp.jit import kernel

__all__ = ["damper_bounds"]


@kernel
def damper_bounds(
    value: np.ndarray, value_min: np.ndarray, value_max: np.ndarray, buffer: float, gain: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of the rows within ``buffer`` of a border (or outside the set), and their lower
    and upper bounds ``gain * (border - value)``."""
    count = value.shape[0]
    rows = np.empty(count, dtype=np.int64)
    kept = 0
    for row in range(count):
        if value[row] - value_min[row] <= buffer or value_max[row] - value[row] <= buffer:
            rows[kept] = row
            kept += 1
    lower = np.empty(kept)
    upper = np.empty(kept)
    for index in range(kept):
        row = rows[index]
        lower[index] = gain * (value_min[row] - value[row])
        upper[index] = gain * (value_max[row] - value[row])
    return rows[:kept].copy(), lower, upper
