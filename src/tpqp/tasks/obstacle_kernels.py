"""Compiled kernel of the obstacle rows (Simoni et al., eqs. 9-12), one row per pair.

:class:`tpqp.tasks.obstacle_avoidance.ObstacleAvoidance` hands the pairs of its proximity query
(sphere index, unit normal, task value, border) and the sphere-centre Jacobians of the state to
:func:`obstacle_rows`, which assembles

.. math:: A_r = n_r^T J^{j_r}_{pos}, \\qquad l_r = K\\,(b_r + h\\,[r \\text{ held}] - \\sigma_r)

in one pass, in numpy's arithmetic order (``einsum("pi,piv->pv")`` sums the three products
left to right), so the rows equal the numpy ones bit for bit and ``NUMBA_DISABLE_JIT=1`` runs
the same source as plain Python.
"""

from __future__ import annotations

import math

import numpy as np

from tpqp.jit import kernel

__all__ = ["BAD_SPHERE_INDEX", "NOT_FINITE", "ROWS_FINITE", "obstacle_rows"]

ROWS_FINITE = 0
NOT_FINITE = 1
BAD_SPHERE_INDEX = 2


@kernel
def obstacle_rows(
    normal: np.ndarray,
    sphere_index: np.ndarray,
    sphere_jacobians: np.ndarray,
    value: np.ndarray,
    border: np.ndarray,
    held: np.ndarray,
    hysteresis: float,
    gain: float,
    max_magnitude: float,
) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """Rows ``A`` (p, nv) and lower bounds ``l`` (p,) of the pairs, a status and whether every
    entry of ``A`` and ``l`` is at most ``max_magnitude`` in magnitude (then, with the status
    :data:`ROWS_FINITE`, the rows ``l <= A dq <= +inf`` make a valid level). The status is
    :data:`ROWS_FINITE`, :data:`NOT_FINITE` (an entry of ``A``, of the normals, the values or
    the borders is NaN or inf) or :data:`BAD_SPHERE_INDEX` (a sphere index out of range; the
    rows are then unfinished).

    Args:
        normal: (p, 3) unit normals from the obstacle to the sphere.
        sphere_index: (p,) sphere of each pair, into ``sphere_jacobians`` (k, 3, nv).
        value, border: (p,) task values :math:`\\sigma` and borders :math:`b`.
        held: (p,) pairs given the border ``b + hysteresis``, or an empty array for none.
        hysteresis, gain: the band :math:`h` and the damper gain :math:`K`.
        max_magnitude: the levels' bound on entries (:data:`tpqp.levels.MAX_MAGNITUDE`).
    """
    count = normal.shape[0]
    nv = sphere_jacobians.shape[2]
    rows = np.empty((count, nv))
    lower = np.empty(count)
    status = ROWS_FINITE
    moderate = True
    with_band = held.shape[0] == count
    spheres = sphere_jacobians.shape[0]
    for pair in range(count):
        sphere = sphere_index[pair]
        if sphere < 0 or sphere >= spheres:
            return rows, lower, BAD_SPHERE_INDEX, False
        n0 = normal[pair, 0]
        n1 = normal[pair, 1]
        n2 = normal[pair, 2]
        for column in range(nv):
            entry = (
                n0 * sphere_jacobians[sphere, 0, column] + n1 * sphere_jacobians[sphere, 1, column]
            ) + n2 * sphere_jacobians[sphere, 2, column]
            rows[pair, column] = entry
            if not math.isfinite(entry):
                status = NOT_FINITE
            if not abs(entry) <= max_magnitude:
                moderate = False
        if not (
            math.isfinite(n0)
            and math.isfinite(n1)
            and math.isfinite(n2)
            and math.isfinite(value[pair])
            and math.isfinite(border[pair])
        ):
            status = NOT_FINITE
        damper_border = border[pair]
        if with_band:
            damper_border = damper_border + hysteresis * (1.0 if held[pair] else 0.0)
        bound = gain * (damper_border - value[pair])
        lower[pair] = bound
        if not abs(bound) <= max_magnitude:
            moderate = False
    return rows, lower, status, moderate
