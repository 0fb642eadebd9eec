"""Proximity queries of the control step: the obstacles near each safety sphere.

:class:`ProximityQuery` answers, for a set of safety spheres (centres :math:`p_S`, radii
:math:`\\varrho`), every (sphere, obstacle) pair of an :class:`~tpqp.obstacle_sets.ObstacleSet`
whose signed distance is within the activation distance, keeping the nearest few per sphere.

Signed distances (negative = overlap), for a sphere :math:`(p_S, \\varrho)`:

.. math::

    d_{sphere} = \\|p_S - p_O\\| - \\rho - \\varrho, \\qquad
    d_{box} = \\operatorname{sd}_{box}(p_S) - \\varrho,

with :math:`\\operatorname{sd}_{box}(p) = \\|\\max(|p - p_O| - s/2, 0)\\|` outside the cube and
minus the distance to the nearest face inside it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from tpqp.errors import ObstacleError
from tpqp.finite import all_finite
from tpqp.obstacle_sets import ObstacleSet
from tpqp.proximity_kernels import nearest_pairs

__all__ = ["Proximity", "ProximityQuery", "sphere_box_pairs", "sphere_sphere_pairs"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
PairGeometry = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]

_DEGENERATE_NORMAL = np.array([0.0, 0.0, -1.0])  # used when p_S == p_O: world up (NED)


class Proximity(NamedTuple):
    """(safety sphere, obstacle) pairs within the activation distance; p pairs.

    Pairs are grouped by sphere (ascending) and sorted by distance within a sphere.

    Attributes:
        sphere_index: (p,) index of the safety sphere.
        obstacle_index: (p,) index of the obstacle in the query's :class:`ObstacleSet`.
        distance: (p,) signed distance between sphere and obstacle [m] (negative = overlap).
        center_distance: (p,) :math:`\\sigma = \\|p_S - p_O\\|` [m] (the paper's task value).
        point_on_sphere: (p, 3) closest point on the safety sphere's surface [m].
        point_on_obstacle: (p, 3) closest point on the obstacle's surface [m].
        normal: (p, 3) unit vector from the obstacle towards the sphere, the gradient of
            ``distance`` with respect to :math:`p_S`.
        threshold: (p,) :math:`\\sigma_{min}` with ``distance = center_distance - threshold``;
            :math:`\\rho + \\varrho` for spheres (the set :math:`[\\rho + \\varrho, \\infty)`),
            the local equivalent for boxes.
    """

    sphere_index: IntArray
    obstacle_index: IntArray
    distance: FloatArray
    center_distance: FloatArray
    point_on_sphere: FloatArray
    point_on_obstacle: FloatArray
    normal: FloatArray
    threshold: FloatArray

    def __len__(self) -> int:  # type: ignore[override]
        """Number of pairs (not the number of fields)."""
        return int(self.sphere_index.shape[0])

    @property
    def num_pairs(self) -> int:
        """Number of pairs p."""
        return int(self.sphere_index.shape[0])


def _build_empty_proximity() -> Proximity:
    empty_index = np.zeros(0, dtype=np.intp)
    empty = np.zeros(0)
    points = np.zeros((0, 3))
    for array in (empty_index, empty, points):
        array.setflags(write=False)
    return Proximity(empty_index, empty_index, empty, empty, points, points, points, empty)


_EMPTY_PROXIMITY = _build_empty_proximity()


def _empty_proximity() -> Proximity:
    """The answer without pairs (immutable: one, shared by every query)."""
    return _EMPTY_PROXIMITY


def sphere_sphere_pairs(
    sphere_centers: FloatArray,
    sphere_radii: FloatArray,
    obstacle_centers: FloatArray,
    obstacle_radius: float,
) -> PairGeometry:
    """Distances of paired spheres (row i of each input is one pair).

    Returns:
        distance, center_distance, normal, point_on_sphere, point_on_obstacle.
    """
    offset = sphere_centers - obstacle_centers
    center_distance = np.sqrt(np.einsum("ij,ij->i", offset, offset))
    degenerate = center_distance == 0.0
    normal = offset / np.where(degenerate, 1.0, center_distance)[:, None]
    normal[degenerate] = _DEGENERATE_NORMAL
    distance = center_distance - obstacle_radius - sphere_radii
    point_on_sphere = sphere_centers - sphere_radii[:, None] * normal
    point_on_obstacle = obstacle_centers + obstacle_radius * normal
    return distance, center_distance, normal, point_on_sphere, point_on_obstacle


def sphere_box_pairs(
    sphere_centers: FloatArray,
    sphere_radii: FloatArray,
    box_centers: FloatArray,
    half_size: float,
) -> PairGeometry:
    """Exact distances of paired spheres and axis-aligned cubes of half side ``half_size``.

    Outside the cube the closest point is the clamp :math:`q = p_O + \\mathrm{clip}(p_S - p_O,
    -h, h)`; inside, it is the projection on the nearest face and the distance is negative.

    Returns:
        distance, center_distance, normal, point_on_sphere, point_on_obstacle.
    """
    offset = sphere_centers - box_centers
    center_distance = np.sqrt(np.einsum("ij,ij->i", offset, offset))
    clamped = np.clip(offset, -half_size, half_size)
    outside_vector = offset - clamped
    outside_distance = np.sqrt(np.einsum("ij,ij->i", outside_vector, outside_vector))
    inside = outside_distance == 0.0
    gaps = half_size - np.abs(offset)  # >= 0 on every axis when inside
    face_axis = np.argmin(gaps, axis=1)
    rows = np.arange(offset.shape[0])
    face_sign = np.where(offset[rows, face_axis] < 0.0, -1.0, 1.0)
    normal = outside_vector / np.where(inside, 1.0, outside_distance)[:, None]
    point_on_obstacle = box_centers + clamped
    if np.any(inside):
        inner = np.flatnonzero(inside)
        normal[inner] = 0.0
        normal[inner, face_axis[inner]] = face_sign[inner]
        point_on_obstacle[inner, face_axis[inner]] = (
            box_centers[inner, face_axis[inner]] + face_sign[inner] * half_size
        )
    point_distance = np.where(inside, -gaps[rows, face_axis], outside_distance)
    distance = point_distance - sphere_radii
    point_on_sphere = sphere_centers - sphere_radii[:, None] * normal
    return distance, center_distance, normal, point_on_sphere, point_on_obstacle


def _check_spheres(centers: FloatArray, radii: FloatArray) -> None:
    """Raise ObstacleError for NaN/inf centres or radii, or a radius that is not > 0."""
    if not (all_finite(centers) and all_finite(radii) and radii.min(initial=1.0) > 0.0):
        if not (np.isfinite(centers).all() and np.isfinite(radii).all()):
            raise ObstacleError("sphere centres or radii contain NaN or inf")
        if (radii <= 0.0).any():
            raise ObstacleError(f"sphere radii must be > 0, got {radii}")


class ProximityQuery:
    """Nearby obstacles of a set of safety spheres; built once per obstacle set.

    Method: the obstacle centres sorted by x, once, here; a query is one compiled kernel
    (:func:`tpqp.proximity_kernels.nearest_pairs`) that scans, per sphere, the slab of centres
    whose x lies within the search radius :math:`\\varrho_j + a + \\rho` (a = activation
    distance; both obstacle kinds fit in their tolerance sphere, so nothing beyond it can be
    within a), keeps the nearest ``max_per_sphere`` by exact signed distance and computes their
    geometry (the arithmetic of :func:`sphere_sphere_pairs` / :func:`sphere_box_pairs`).
    Measured on the BOP (2 cores, medians, logged states): 3 spheres vs the 186 mode-1 cells
    6 us a query (4 us in the kernel), 11 spheres vs the 1952 mode-2 cells 8 us (6 us), where
    the ``scipy.spatial.cKDTree`` k-NN query and its numpy bookkeeping it replaces took 50-90
    us. Alternatives measured and
    rejected before: a ball query returning index lists (250-300 us in mode 2), numpy brute
    force over all cells (about 300 us in mode 2); a Coal broad-phase manager or a Coal
    ``OcTree`` costs a Python call per pair or per sphere and Coal's OcTree distance is wrong on
    overlap (see :func:`clearance`).

    Args:
        obstacles: the obstacle set (may be empty).
        activation_distance: a pair is reported when its signed distance is <= this [m].
        max_per_sphere: at most this many pairs per sphere (the nearest ones; ties broken by
            obstacle index). A sphere beside a wall of 0.12 m cells sees hundreds within the
            margin; the nearest few carry the constraint.

    Raises:
        ObstacleError: negative activation distance or max_per_sphere < 1.
    """

    def __init__(
        self,
        obstacles: ObstacleSet,
        activation_distance: float = 0.5,
        max_per_sphere: int = 8,
    ) -> None:
        if not (math.isfinite(activation_distance) and activation_distance >= 0):
            raise ObstacleError(f"activation distance must be >= 0, got {activation_distance}")
        if isinstance(max_per_sphere, bool) or int(max_per_sphere) != max_per_sphere:
            raise ObstacleError(f"max_per_sphere must be an integer, got {max_per_sphere!r}")
        if max_per_sphere < 1:
            raise ObstacleError(f"max_per_sphere must be >= 1, got {max_per_sphere}")
        self._obstacles = obstacles
        self._activation = float(activation_distance)
        self._max_per_sphere = int(max_per_sphere)
        # the obstacle centres sorted by x, once: a query scans the slab of each sphere
        x_order = np.argsort(obstacles.centers[:, 0], kind="stable").astype(np.int64)
        self._x_order = x_order
        self._sorted_x = np.ascontiguousarray(obstacles.centers[x_order, 0])
        self._size_parameter = (
            obstacles.radius if obstacles.kind == "spheres" else obstacles.half_size
        )
        self._tolerance_radius = obstacles.radius
        self._boxes = obstacles.kind == "boxes"

    @property
    def obstacles(self) -> ObstacleSet:
        """The obstacle set queried."""
        return self._obstacles

    @property
    def activation_distance(self) -> float:
        """Largest signed distance of a reported pair [m]."""
        return self._activation

    @property
    def max_per_sphere(self) -> int:
        """Most pairs kept per sphere."""
        return self._max_per_sphere

    def scan_arguments(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float, bool, int] | None:
        """The obstacle arguments of :func:`~tpqp.proximity_kernels.nearest_pairs` (centres,
        sorted x, x order, activation, tolerance radius, size, boxes, max per sphere), for a
        caller that runs the query inside its own kernel; ``None`` for an empty obstacle set
        (whose query answers no pairs without the kernel)."""
        if len(self._obstacles) == 0:
            return None
        return (
            self._obstacles.centers,
            self._sorted_x,
            self._x_order,
            self._activation,
            self._tolerance_radius,
            self._size_parameter,
            self._boxes,
            self._max_per_sphere,
        )

    def query(self, sphere_centers: npt.ArrayLike, sphere_radii: npt.ArrayLike) -> Proximity:
        """Pairs of the spheres with the obstacles within the activation distance.

        Args:
            sphere_centers: (s, 3) safety-sphere centres in the world [m].
            sphere_radii: (s,) radii :math:`\\varrho` [m].

        Raises:
            ObstacleError: bad shapes, NaN, or non-positive radii.
        """
        centers = np.ascontiguousarray(sphere_centers, dtype=np.float64)
        radii = np.ascontiguousarray(sphere_radii, dtype=np.float64)
        if centers.ndim != 2 or centers.shape[1] != 3 or radii.shape != (centers.shape[0],):
            raise ObstacleError(
                f"sphere centres must be (s, 3) and radii (s,), got {centers.shape} and "
                f"{radii.shape}"
            )
        if len(self._obstacles) == 0 or centers.shape[0] == 0:
            _check_spheres(centers, radii)
            return _empty_proximity()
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
            self._obstacles.centers,
            self._sorted_x,
            self._x_order,
            self._activation,
            self._tolerance_radius,
            self._size_parameter,
            self._boxes,
            self._max_per_sphere,
        )
        if not spheres_valid:
            _check_spheres(centers, radii)  # raises, naming what is wrong
        if sphere_index.size == 0:
            return _empty_proximity()
        return Proximity(
            sphere_index=sphere_index.astype(np.intp, copy=False),
            obstacle_index=obstacle_index.astype(np.intp, copy=False),
            distance=distance,
            center_distance=center_distance,
            point_on_sphere=on_sphere,
            point_on_obstacle=on_obstacle,
            normal=normal,
            threshold=center_distance - distance,
        )
