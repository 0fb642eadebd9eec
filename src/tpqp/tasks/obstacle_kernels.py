"""Compiled kernel of the obstacle rows (Simoni et al., eqs. 9-12), one row per pair.

:class:`tpqp.tasks.obstacle_avoidance.ObstacleAvoidance` hands the pairs of its proximity query
(sphere index, unit normal, task value, border) and the sphere-centre Jacobians of the state to
:func:`obstacle_rows`, which assembles

.. math:: A_r = n_r^T J^{j_r}_{pos}, \\qquad l_r = K\\,(b_r + h\\,[r \\text{ held}] - \\sigma_r)

in one pass, in numpy's arithmetic order (``einsum("pi,piv->pv")`` sums the three products
left to right), so the rows equal the numpy ones bit for bit and ``NUMBA_DISABLE_JIT=1`` runs
the same source as plain Python. :func:`obstacle_step` is the task's whole compile in one
call: the sphere kinematics, the proximity query and these rows, from the frame data
Pinocchio computed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tpqp.jit import kernel
from tpqp.proximity_kernels import nearest_pairs
from tpqp.sphere_kernels import frame_jacobians, sphere_kinematics

__all__ = [
    "BAD_SPHERE_INDEX",
    "NOT_FINITE",
    "ROWS_FINITE",
    "held_pairs",
    "obstacle_rows",
    "obstacle_step",
]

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


@kernel
def held_pairs(
    sphere_index: np.ndarray, obstacle_index: np.ndarray, held: np.ndarray
) -> np.ndarray:
    """(p,) whether the key ``(sphere << 32) | obstacle`` of each pair is in ``held`` (sorted
    unique ``int64`` keys): what ``np.isin`` of the task's pair keys gives."""
    count = sphere_index.shape[0]
    mask = np.zeros(count, dtype=np.bool_)
    size = held.shape[0]
    for pair in range(count):
        key = (np.int64(sphere_index[pair]) << np.int64(32)) | np.int64(obstacle_index[pair])
        slot = np.searchsorted(held, key)
        mask[pair] = slot < size and held[slot] == key
    return mask


@kernel
def obstacle_step(  # noqa: PLR0913 - the whole obstacle task in one call
    homogeneous: np.ndarray,
    joint_jacobians: np.ndarray,
    support: np.ndarray,
    frame_index: np.ndarray,
    offsets: np.ndarray,
    radii: np.ndarray,
    obstacle_centers: np.ndarray,
    sorted_x: np.ndarray,
    x_order: np.ndarray,
    activation: float,
    tolerance_radius: float,
    size: float,
    boxes: bool,
    max_per_sphere: int,
    signed: bool,
    held: np.ndarray,
    hysteresis: float,
    gain: float,
    max_magnitude: float,
) -> tuple[Any, ...]:
    """The obstacle task of one state in one call: the frames' Jacobians and the sphere
    kinematics (:func:`tpqp.sphere_kernels.sphere_kinematics`), the proximity query
    (:func:`tpqp.proximity_kernels.nearest_pairs`) and the rows (:func:`obstacle_rows`), the
    same kernels one after the other, so the numbers are theirs bit for bit.

    Args:
        homogeneous, joint_jacobians, support: (f, 4, 4) placements of the spheres' distinct
            frames, the (6, nv) world-frame joint Jacobians and the (f, nv) support masks
            (:meth:`tpqp.robot.RobotState.sphere_frame_data`), which give the frames'
            ``LOCAL_WORLD_ALIGNED`` Jacobians (:func:`tpqp.sphere_kernels.frame_jacobians`).
        frame_index, offsets, radii: the sphere set (k,), (k, 3), (k,).
        obstacle_centers ... max_per_sphere: the query's arguments of
            :func:`~tpqp.proximity_kernels.nearest_pairs`.
        signed: the task value is the signed distance (border 0), else the centre distance
            (border the threshold).
        held: sorted unique keys of the held pairs (empty: none); ``hysteresis``, ``gain`` and
            ``max_magnitude`` as in :func:`obstacle_rows`.

    Returns:
        The query's pairs in three blocks: (2, p) ``int64`` sphere and obstacle indices, (3, p)
        distance, centre distance and threshold, (3, p, 3) normal, point on the sphere and
        point on the obstacle; then the rows ``A`` (p, nv), their lower bounds (p,), the rows'
        status (:data:`ROWS_FINITE`...), whether they are moderate, and whether every sphere
        centre and radius is finite with radii > 0 (when not, no pairs: the caller names the
        problem). The task value is the distance (``signed``) or the centre distance, the
        border 0 or the threshold.
    """
    centers, sphere_jacobians = sphere_kinematics(
        homogeneous, frame_jacobians(homogeneous, joint_jacobians, support), frame_index, offsets
    )
    (
        sphere_index,
        obstacle_index,
        distance,
        center_distance,
        normal,
        on_sphere,
        on_obstacle,
        spheres_valid,
    ) = nearest_pairs(
        centers,
        radii,
        obstacle_centers,
        sorted_x,
        x_order,
        activation,
        tolerance_radius,
        size,
        boxes,
        max_per_sphere,
    )
    count = sphere_index.shape[0]
    # the pairs in three blocks (fewer arrays to hand back to Python, which views them)
    indices = np.empty((2, count), dtype=np.int64)
    scalars = np.empty((3, count))
    points = np.empty((3, count, 3))
    for pair in range(count):
        indices[0, pair] = sphere_index[pair]
        indices[1, pair] = obstacle_index[pair]
        scalars[0, pair] = distance[pair]
        scalars[1, pair] = center_distance[pair]
        scalars[2, pair] = center_distance[pair] - distance[pair]  # the threshold
        for axis in range(3):
            points[0, pair, axis] = normal[pair, axis]
            points[1, pair, axis] = on_sphere[pair, axis]
            points[2, pair, axis] = on_obstacle[pair, axis]
    if signed:
        value = scalars[0]
        border = np.zeros(count)
    else:
        value = scalars[1]
        border = scalars[2]
    if hysteresis > 0.0 and held.shape[0] > 0 and count > 0:
        held_mask = held_pairs(sphere_index, obstacle_index, held)
    else:
        held_mask = np.zeros(0, dtype=np.bool_)
    rows, lower, status, moderate = obstacle_rows(
        normal,
        sphere_index,
        sphere_jacobians,
        value,
        border,
        held_mask,
        hysteresis,
        gain,
        max_magnitude,
    )
    return indices, scalars, points, rows, lower, status, moderate, spheres_valid
