"""Compiled kernel of the velocity-damper rows of set-based tasks (joint limits and the like).

:func:`tpqp.tasks.base.velocity_damper_level` keeps row ``i`` of the scalar task values
:math:`\\sigma` when it is within the buffer :math:`b` of a border and bounds it by
:math:`K(\\sigma_{min,i} - \\sigma_i) \\le J_i \\dot q \\le K(\\sigma_{max,i} - \\sigma_i)`.
:func:`damper_bounds` makes that selection and the bounds in one pass, with the same scalar
operations as the numpy expressions it replaces (so the same bits), for a scalar buffer.
:func:`selector_damper_rows` goes one step further for the joint limits, whose values are
coordinates of ``q`` and whose Jacobian rows are selectors: the values, the kept rows, their
bounds and the level's checks in one pass.
"""

from __future__ import annotations

import math

import numpy as np

from tpqp.jit import kernel

__all__ = [
    "BOUNDS_INVALID",
    "SELECTOR_ROWS_VALID",
    "VALUE_NOT_FINITE",
    "damper_bounds",
    "selector_damper_rows",
]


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


SELECTOR_ROWS_VALID = 0
"""Status of :func:`selector_damper_rows`: the rows make a valid level."""
VALUE_NOT_FINITE = 1
"""Status of :func:`selector_damper_rows`: a task value is NaN or inf (nothing was built)."""
BOUNDS_INVALID = 2
"""Status of :func:`selector_damper_rows`: a kept row's bounds fail the level's checks."""


@kernel
def selector_damper_rows(
    q: np.ndarray,
    q_indices: np.ndarray,
    v_indices: np.ndarray,
    value_min: np.ndarray,
    value_max: np.ndarray,
    buffer: float,
    gain: float,
    nv: int,
    max_magnitude: float,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The velocity-damper rows of the coordinates ``q[q_indices]`` with selector Jacobian
    rows :math:`e_{v_i}` (joint limits), in one pass: the status, ``A`` (kept, nv), the lower
    and upper bounds and the equality mask.

    The same numbers as :func:`damper_bounds` on ``value = q[q_indices]`` with the selector's
    kept rows, and the same decision as :func:`tpqp.level_kernels.rows_valid` on them: status
    :data:`VALUE_NOT_FINITE` when a value is NaN or inf, :data:`BOUNDS_INVALID` when a kept
    row has ``lower > upper`` (or NaN) or a finite bound beyond ``max_magnitude`` or an
    infinite one on the wrong side, else :data:`SELECTOR_ROWS_VALID`.
    """
    count = q_indices.shape[0]
    rows = np.empty(count, dtype=np.int64)
    kept = 0
    for row in range(count):
        value = q[q_indices[row]]
        if not math.isfinite(value):
            empty = np.empty(0)
            return VALUE_NOT_FINITE, np.empty((0, nv)), empty, empty, np.empty(0, np.bool_)
        if value - value_min[row] <= buffer or value_max[row] - value <= buffer:
            rows[kept] = row
            kept += 1
    A = np.zeros((kept, nv))
    lower = np.empty(kept)
    upper = np.empty(kept)
    equality = np.empty(kept, dtype=np.bool_)
    status = SELECTOR_ROWS_VALID
    for index in range(kept):
        row = rows[index]
        value = q[q_indices[row]]
        low = gain * (value_min[row] - value)
        high = gain * (value_max[row] - value)
        lower[index] = low
        upper[index] = high
        A[index, v_indices[row]] = 1.0
        if not (
            low <= high
            and (abs(low) <= max_magnitude or low == -np.inf)
            and (abs(high) <= max_magnitude or high == np.inf)
        ):
            status = BOUNDS_INVALID
        equality[index] = low == high
    return status, A, lower, upper, equality
