"""Compiled kernel of the proximity query: the nearest obstacles of each safety sphere.

:class:`tpqp.proximity.ProximityQuery` sorts the obstacle centres by their x coordinate once
per obstacle set; a query then scans, per sphere, only the slab of centres whose x lies within
the search radius :math:`\\varrho_j + a + \\rho` of the sphere's (a binary search finds it),
keeps the ``max_per_sphere`` nearest pairs within the activation distance ``a`` (ties broken by
obstacle index) and computes their exact geometry. Obstacles are the cell centres OctoMap gave
(:class:`~tpqp.obstacle_sets.ObstacleSet`); nothing of the octree is re-implemented here.

The arithmetic is that of :func:`tpqp.proximity.sphere_sphere_pairs` and
:func:`tpqp.proximity.sphere_box_pairs`, operation by operation, so ``NUMBA_DISABLE_JIT=1``
(plain Python, the reference path) and the compiled kernel agree to rounding.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tpqp.jit import kernel

__all__ = ["nearest_pairs"]


@kernel
def _norm3(x: float, y: float, z: float) -> float:
    """Euclidean norm of (x, y, z), summed as numpy's ``einsum("ij,ij->i")`` sums three
    squares (x and z first, then y), so that the kernel's distances equal numpy's bit for bit."""
    return math.sqrt((x * x + z * z) + y * y)


@kernel
def _signed_distance(
    dx: float, dy: float, dz: float, sphere_radius: float, size: float, boxes: bool
) -> float:
    """Signed distance of a sphere (radius ``sphere_radius``) at offset (dx, dy, dz) from an
    obstacle centre: tolerance sphere of radius ``size`` or cube of half side ``size``."""
    if not boxes:
        return _norm3(dx, dy, dz) - size - sphere_radius
    ex = abs(dx) - size
    ey = abs(dy) - size
    ez = abs(dz) - size
    px = max(ex, 0.0)
    py = max(ey, 0.0)
    pz = max(ez, 0.0)
    outside = _norm3(px, py, pz)
    return outside + min(max(ex, max(ey, ez)), 0.0) - sphere_radius


@kernel
def nearest_pairs(  # noqa: PLR0913, PLR0915 - one kernel for the whole query
    centers: np.ndarray,
    radii: np.ndarray,
    obstacle_centers: np.ndarray,
    sorted_x: np.ndarray,
    x_order: np.ndarray,
    activation: float,
    tolerance_radius: float,
    size: float,
    boxes: bool,
    max_per_sphere: int,
) -> tuple[Any, ...]:
    """The pairs of the query and their geometry, after a check of the spheres.

    Args:
        centers, radii: (s, 3) sphere centres and (s,) radii.
        obstacle_centers: (k, 3) obstacle centres; ``sorted_x`` their x ascending and
            ``x_order`` the obstacle index of each entry of ``sorted_x``.
        activation: activation distance a.
        tolerance_radius: :math:`\\rho`, radius of the sphere bounding one obstacle.
        size: the tolerance radius (spheres) or the half side (boxes).
        boxes: obstacles are cubes, not spheres.
        max_per_sphere: pairs kept per sphere.

    Returns:
        sphere_index, obstacle_index (int64), distance, center_distance, normal (p, 3),
        point_on_sphere (p, 3), point_on_obstacle (p, 3): grouped by sphere, nearest first;
        and whether every centre and radius is finite and every radius > 0 (when not, no
        pairs: the caller names the problem).
    """
    num_spheres = centers.shape[0]
    keep = max_per_sphere
    for sphere in range(num_spheres):
        if not (
            math.isfinite(centers[sphere, 0])
            and math.isfinite(centers[sphere, 1])
            and math.isfinite(centers[sphere, 2])
            and math.isfinite(radii[sphere])
            and radii[sphere] > 0.0
        ):
            nothing = np.zeros(0, dtype=np.int64)
            none = np.zeros(0)
            points = np.zeros((0, 3))
            return nothing, nothing, none, none, points, points, points, False
    best_distance = np.full((num_spheres, keep), np.inf)
    best_index = np.full((num_spheres, keep), -1, dtype=np.int64)
    counts = np.zeros(num_spheres, dtype=np.int64)
    for sphere in range(num_spheres):
        cx = centers[sphere, 0]
        cy = centers[sphere, 1]
        cz = centers[sphere, 2]
        radius = radii[sphere]
        search = radius + (activation + tolerance_radius)
        start = np.searchsorted(sorted_x, cx - search, side="left")
        stop = np.searchsorted(sorted_x, cx + search, side="right")
        found = 0
        for entry in range(start, stop):
            obstacle = x_order[entry]
            dy = cy - obstacle_centers[obstacle, 1]
            if abs(dy) > search:
                continue
            dz = cz - obstacle_centers[obstacle, 2]
            if abs(dz) > search:
                continue
            dx = cx - obstacle_centers[obstacle, 0]
            distance = _signed_distance(dx, dy, dz, radius, size, boxes)
            if not distance <= activation:
                continue
            # insert (distance, obstacle) into the sorted buffer of the nearest ones
            if found == keep:
                last_distance = best_distance[sphere, keep - 1]
                if distance > last_distance or (
                    distance == last_distance and obstacle > best_index[sphere, keep - 1]
                ):
                    continue
                slot = keep - 1
            else:
                slot = found
                found += 1
            while slot > 0 and (
                best_distance[sphere, slot - 1] > distance
                or (
                    best_distance[sphere, slot - 1] == distance
                    and best_index[sphere, slot - 1] > obstacle
                )
            ):
                best_distance[sphere, slot] = best_distance[sphere, slot - 1]
                best_index[sphere, slot] = best_index[sphere, slot - 1]
                slot -= 1
            best_distance[sphere, slot] = distance
            best_index[sphere, slot] = obstacle
        counts[sphere] = found
    total = int(counts.sum())
    sphere_index = np.empty(total, dtype=np.int64)
    obstacle_index = np.empty(total, dtype=np.int64)
    distance_out = np.empty(total)
    center_distance = np.empty(total)
    normal = np.empty((total, 3))
    on_sphere = np.empty((total, 3))
    on_obstacle = np.empty((total, 3))
    offset = np.empty(3)
    gaps = np.empty(3)
    pair = 0
    for sphere in range(num_spheres):
        radius = radii[sphere]
        for rank in range(counts[sphere]):
            obstacle = best_index[sphere, rank]
            sphere_index[pair] = sphere
            obstacle_index[pair] = obstacle
            for axis in range(3):
                offset[axis] = centers[sphere, axis] - obstacle_centers[obstacle, axis]
            sigma = _norm3(offset[0], offset[1], offset[2])
            center_distance[pair] = sigma
            if not boxes:
                # sphere_sphere_pairs
                if sigma == 0.0:
                    normal[pair, 0] = 0.0
                    normal[pair, 1] = 0.0
                    normal[pair, 2] = -1.0  # world up (NED)
                else:
                    for axis in range(3):
                        normal[pair, axis] = offset[axis] / sigma
                distance_out[pair] = sigma - size - radius
                for axis in range(3):
                    on_obstacle[pair, axis] = (
                        obstacle_centers[obstacle, axis] + size * normal[pair, axis]
                    )
            else:
                # sphere_box_pairs
                for axis in range(3):
                    clamped = min(max(offset[axis], -size), size)
                    gaps[axis] = offset[axis] - clamped
                    on_obstacle[pair, axis] = obstacle_centers[obstacle, axis] + clamped
                outside = _norm3(gaps[0], gaps[1], gaps[2])
                if outside == 0.0:
                    face_axis = 0
                    face_gap = size - abs(offset[0])
                    for axis in range(1, 3):
                        gap = size - abs(offset[axis])
                        if gap < face_gap:
                            face_axis = axis
                            face_gap = gap
                    face_sign = -1.0 if offset[face_axis] < 0.0 else 1.0
                    for axis in range(3):
                        normal[pair, axis] = 0.0
                    normal[pair, face_axis] = face_sign
                    on_obstacle[pair, face_axis] = (
                        obstacle_centers[obstacle, face_axis] + face_sign * size
                    )
                    distance_out[pair] = -face_gap - radius
                else:
                    for axis in range(3):
                        normal[pair, axis] = gaps[axis] / outside
                    distance_out[pair] = outside - radius
            for axis in range(3):
                on_sphere[pair, axis] = centers[sphere, axis] - radius * normal[pair, axis]
            pair += 1
    return (
        sphere_index,
        obstacle_index,
        distance_out,
        center_distance,
        normal,
        on_sphere,
        on_obstacle,
        True,
    )
