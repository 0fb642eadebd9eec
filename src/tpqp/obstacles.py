"""Obstacle models built from octree cells, and the proximity queries of every control step.

Two obstacle models of a set of occupied cells of side :math:`s` (``kind``):

* ``"spheres"``: the paper's tolerance spheres, one per cell, centred on it with radius
  :math:`\\rho = s \\sqrt{3} / 2` (the sphere through the cell's corners);
* ``"boxes"``: the exact cells, axis-aligned cubes of side :math:`s`.

:class:`ProximityQuery` answers, for a set of safety spheres (centres :math:`p_S`, radii
:math:`\\varrho`), every (sphere, obstacle) pair whose signed distance is within the activation
distance, keeping the nearest few per sphere. :func:`clearance` measures the exact signed
distance between Coal collision geometries (the robot's links) and the full-resolution map.

Signed distances (negative = overlap), for a sphere :math:`(p_S, \\varrho)`:

.. math::

    d_{sphere} = \\|p_S - p_O\\| - \\rho - \\varrho, \\qquad
    d_{box} = \\operatorname{sd}_{box}(p_S) - \\varrho,

with :math:`\\operatorname{sd}_{box}(p) = \\|\\max(|p - p_O| - s/2, 0)\\|` outside the cube and
minus the distance to the nearest face inside it.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial import cKDTree

from tpqp.errors import ObstacleError, OctreeError
from tpqp.finite import all_finite
from tpqp.octree import Cells, OctreeMap

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
ObstacleKind = Literal["spheres", "boxes"]
OBSTACLE_KINDS: tuple[str, ...] = ("spheres", "boxes")
PairGeometry = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
PairFunction = Callable[[FloatArray, FloatArray, FloatArray, float], PairGeometry]

_DEGENERATE_NORMAL = np.array([0.0, 0.0, -1.0])  # used when p_S == p_O: world up (NED)
_LARGE_SEARCH = 1.0  # [m] clearance caps above this are first tightened with a k-NN bound


# ================================================================================================
# obstacle sets
# ================================================================================================
@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """Obstacles of one size: tolerance spheres or exact boxes around cell centres.

    Attributes:
        centers: (k, 3) obstacle centres [m] (read-only; k may be 0).
        cell_size: side :math:`s` of the cells [m].
        kind: ``"spheres"`` (radius :math:`\\rho = s\\sqrt3/2`) or ``"boxes"`` (cubes of side s).
    """

    centers: FloatArray
    cell_size: float
    kind: ObstacleKind = "spheres"

    def __post_init__(self) -> None:
        centers = np.array(self.centers, dtype=np.float64)
        if centers.size == 0:
            centers = centers.reshape(0, 3)
        if centers.ndim != 2 or centers.shape[1] != 3:
            raise ObstacleError(f"obstacle centres must be (k, 3), got shape {centers.shape}")
        if not np.all(np.isfinite(centers)):
            raise ObstacleError("obstacle centres contain NaN or inf")
        if not (math.isfinite(self.cell_size) and self.cell_size > 0):
            raise ObstacleError(f"obstacle cell size must be > 0, got {self.cell_size}")
        if self.kind not in OBSTACLE_KINDS:
            raise ObstacleError(
                f"unknown obstacle kind {self.kind!r}; use one of {', '.join(OBSTACLE_KINDS)}"
            )
        centers.setflags(write=False)
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "cell_size", float(self.cell_size))

    @classmethod
    def from_cells(cls, cells: Cells, kind: ObstacleKind = "spheres") -> ObstacleSet:
        """One obstacle per occupied cell of an :meth:`OctreeMap.cells` answer."""
        return cls(cells.centers, cells.size, kind)

    @property
    def radius(self) -> float:
        """Tolerance-sphere radius :math:`\\rho = s\\sqrt3/2` [m] (also bounds the boxes)."""
        return self.cell_size * math.sqrt(3.0) / 2.0

    @property
    def half_size(self) -> float:
        """Half the cell side [m]."""
        return self.cell_size / 2.0

    def __len__(self) -> int:
        return int(self.centers.shape[0])

    def _mask(self, mask: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        selection = np.asarray(mask)
        if selection.dtype != np.bool_ or selection.shape != (len(self),):
            raise ObstacleError(
                f"obstacle mask must be a boolean array of shape ({len(self)},), "
                f"got dtype {selection.dtype} shape {selection.shape}"
            )
        return selection

    def select(self, mask: npt.ArrayLike) -> ObstacleSet:
        """The obstacles where ``mask`` (boolean, (k,)) is True."""
        return ObstacleSet(self.centers[self._mask(mask)], self.cell_size, self.kind)

    def without(self, mask: npt.ArrayLike) -> ObstacleSet:
        """The obstacles where ``mask`` (boolean, (k,)) is False."""
        return ObstacleSet(self.centers[~self._mask(mask)], self.cell_size, self.kind)

    def centered_in(self, center: npt.ArrayLike, radius: float) -> npt.NDArray[np.bool_]:
        """Boolean mask of the obstacles whose centre lies within ``radius`` of ``center``."""
        offsets = self.centers - np.asarray(center, dtype=np.float64)
        return np.asarray(np.einsum("ij,ij->i", offsets, offsets) <= radius * radius)


# ================================================================================================
# proximity of safety spheres
# ================================================================================================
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


def _empty_proximity() -> Proximity:
    empty_index = np.zeros(0, dtype=np.intp)
    empty = np.zeros(0)
    return Proximity(
        empty_index, empty_index, empty, empty, np.zeros((0, 3)), np.zeros((0, 3)),
        np.zeros((0, 3)), empty,
    )  # fmt: skip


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


class ProximityQuery:
    """Nearby obstacles of a set of safety spheres; built once per obstacle set.

    Method: a ``scipy.spatial.cKDTree`` over the obstacle centres, built here once; a query
    is one k-nearest-neighbour call for all spheres (k = ``max_per_sphere``, 4x that for
    boxes) bounded by the search radius :math:`\\varrho_j + a + \\rho` (a = activation
    distance; both obstacle kinds fit in their tolerance sphere, so nothing beyond it can be
    within a), then exact distances of the (s, k) candidates in numpy. Measured on the BOP
    (2 cores, medians): 3 spheres vs the 200 mode-1 cells 60 us, 11 spheres vs 914 mode-2
    cells 75 us (spheres) / 110-140 us (boxes). Alternatives measured and rejected: a ball
    query returning index lists (250-300 us in mode 2, Python lists of hundreds of
    candidates), numpy brute force over all cells (about 300 us in mode 2, grows with the
    map); a Coal broad-phase manager or a Coal ``OcTree`` costs a Python call per pair or
    per sphere and Coal's OcTree distance is wrong on overlap (see :func:`clearance`).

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
        self._tree = cKDTree(obstacles.centers) if len(obstacles) else None
        # k of the k-nearest-neighbour search (see _candidates)
        factor = 1 if obstacles.kind == "spheres" else 4
        self._neighbours = factor * self._max_per_sphere
        self._pairs: PairFunction
        if obstacles.kind == "spheres":
            self._pairs = sphere_sphere_pairs
            self._size_parameter = obstacles.radius
        else:
            self._pairs = sphere_box_pairs
            self._size_parameter = obstacles.half_size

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

    def query(self, sphere_centers: npt.ArrayLike, sphere_radii: npt.ArrayLike) -> Proximity:
        """Pairs of the spheres with the obstacles within the activation distance.

        Args:
            sphere_centers: (s, 3) safety-sphere centres in the world [m].
            sphere_radii: (s,) radii :math:`\\varrho` [m].

        Raises:
            ObstacleError: bad shapes, NaN, or non-positive radii.
        """
        centers = np.asarray(sphere_centers, dtype=np.float64)
        radii = np.asarray(sphere_radii, dtype=np.float64)
        if centers.ndim != 2 or centers.shape[1] != 3 or radii.shape != (centers.shape[0],):
            raise ObstacleError(
                f"sphere centres must be (s, 3) and radii (s,), got {centers.shape} and "
                f"{radii.shape}"
            )
        if not (all_finite(centers) and all_finite(radii) and radii.min(initial=1.0) > 0.0):
            if not (np.isfinite(centers).all() and np.isfinite(radii).all()):
                raise ObstacleError("sphere centres or radii contain NaN or inf")
            if (radii <= 0.0).any():
                raise ObstacleError(f"sphere radii must be > 0, got {radii}")
        if self._tree is None or centers.shape[0] == 0:
            return _empty_proximity()
        sphere_index, obstacle_index = self._nearest_pairs(centers, radii)
        if sphere_index.size == 0:
            return _empty_proximity()
        distance, center_distance, normal, on_sphere, on_obstacle = self._pairs(
            centers[sphere_index],
            radii[sphere_index],
            self._obstacles.centers[obstacle_index],
            self._size_parameter,
        )
        return Proximity(
            sphere_index=sphere_index,
            obstacle_index=obstacle_index,
            distance=distance,
            center_distance=center_distance,
            point_on_sphere=on_sphere,
            point_on_obstacle=on_obstacle,
            normal=normal,
            threshold=center_distance - distance,
        )

    def _pair_distance(self, offset: FloatArray, sphere_radii: FloatArray) -> FloatArray:
        """Signed distances from centre offsets :math:`p_S - p_O` (shape (..., 3))."""
        if self._obstacles.kind == "spheres":
            center_distance = np.sqrt(np.einsum("...i,...i->...", offset, offset))
            return center_distance - self._obstacles.radius - sphere_radii
        excess = np.abs(offset) - self._obstacles.half_size
        positive = np.maximum(excess, 0.0)
        outside = np.sqrt(np.einsum("...i,...i->...", positive, positive))
        return outside + np.minimum(excess.max(axis=-1), 0.0) - sphere_radii

    def _nearest_pairs(self, centers: FloatArray, radii: FloatArray) -> tuple[IntArray, IntArray]:
        """(sphere, obstacle) index pairs: the max_per_sphere nearest within the activation.

        One k-nearest-neighbour call for all spheres, within the search radius
        :math:`r_j = \\varrho_j + a + \\rho` of sphere j (no obstacle beyond it is within the
        activation distance a). For spheres the k = max_per_sphere nearest centres are the
        nearest obstacles. For boxes k = 4 max_per_sphere; since the box distance lies in
        :math:`[\\sigma - \\rho, \\sigma - s/2] - \\varrho_j` (:math:`\\sigma` the centre
        distance), an obstacle beyond the k-th neighbour (centre distance :math:`\\sigma_k`) is
        at least :math:`\\sigma_k - \\rho - \\varrho_j` away; when that is not more than the
        max_per_sphere-th best distance found (capped by a), the sphere falls back to an
        exhaustive ball query.
        """
        assert self._tree is not None
        num_spheres = centers.shape[0]
        search_radii = radii + (self._activation + self._obstacles.radius)
        count = min(self._neighbours, len(self._obstacles))
        center_distance, index = self._tree.query(
            centers, k=count, distance_upper_bound=float(search_radii.max())
        )
        center_distance = center_distance.reshape(num_spheres, count)
        index = index.reshape(num_spheres, count)
        valid = center_distance <= search_radii[:, None]
        if not valid.any():
            # no obstacle centre within any search radius: no pair, and no unsure sphere
            # (unsure needs a valid last neighbour)
            empty = np.zeros(0, dtype=np.intp)
            return empty, empty.copy()
        kept = min(self._max_per_sphere, count)
        if self._obstacles.kind == "spheres":
            # equal obstacle radii: the signed distance is the centre distance minus a constant
            # per sphere, so the neighbours come ranked already (ties in tree order, as the
            # stable sort below would keep them); keep those within the activation distance
            ranked = center_distance[:, :kept] - (self._obstacles.radius + radii[:, None])
            rows, columns = np.nonzero(valid[:, :kept] & (ranked <= self._activation))
            return rows.astype(np.intp), index[rows, columns].astype(np.intp)
        index = np.where(valid, index, 0)
        offset = centers[:, None, :] - self._obstacles.centers[index]
        distance = self._pair_distance(offset, radii[:, None])
        distance[~valid] = np.inf
        if count == len(self._obstacles):
            unsure = np.zeros(num_spheres, dtype=bool)
        else:
            cutoff = np.minimum(
                np.partition(distance, kept - 1, axis=1)[:, kept - 1], self._activation
            )
            beyond = center_distance[:, -1] - self._obstacles.radius - radii
            unsure = valid[:, -1] & (beyond <= cutoff)
        distance[distance > self._activation] = np.inf
        best = np.argsort(distance, axis=1, kind="stable")[:, :kept]
        best_distance = distance[np.arange(num_spheres)[:, None], best]
        best_distance[unsure] = np.inf
        rows, columns = np.nonzero(np.isfinite(best_distance))
        sphere_index = rows.astype(np.intp)
        obstacle_index = index[rows, best[rows, columns]].astype(np.intp)
        if not np.any(unsure):
            return sphere_index, obstacle_index
        parts = [(sphere_index, obstacle_index)]
        for sphere in np.flatnonzero(unsure):
            ball = np.asarray(
                self._tree.query_ball_point(centers[sphere], search_radii[sphere]), dtype=np.intp
            )
            ball_distance = self._pair_distance(
                centers[sphere] - self._obstacles.centers[ball], radii[sphere]
            )
            inside = ball_distance <= self._activation
            ball, ball_distance = ball[inside], ball_distance[inside]
            nearest = ball[np.lexsort((ball, ball_distance))[: self._max_per_sphere]]
            parts.append((np.full(nearest.size, sphere, dtype=np.intp), nearest))
        sphere_index = np.concatenate([part[0] for part in parts])
        obstacle_index = np.concatenate([part[1] for part in parts])
        order = np.argsort(sphere_index, kind="stable")
        return sphere_index[order], obstacle_index[order]


# ================================================================================================
# clearance of collision geometries against the full-resolution map
# ================================================================================================
class Clearance(NamedTuple):
    """Signed distance between a set of collision geometries and an occupancy map.

    Attributes:
        distance: min over all geometries and occupied cells of the signed distance [m];
            negative = collision. When nothing is within ``max_distance`` it is
            ``max_distance`` (a lower bound) and ``in_range`` is False.
        geometry: name of the closest geometry (None when not ``in_range``).
        point_on_geometry: (3,) closest point on that geometry (NaN when not ``in_range``).
        point_on_map: (3,) closest point on the closest cell (NaN when not ``in_range``).
        cell_center: (3,) centre of the closest cell (NaN when not ``in_range``).
        in_range: True when ``distance`` is exact (<= max_distance).
        lower_bound: a lower bound of the true clearance [m]: ``distance`` when ``in_range``,
            else the larger of ``max_distance`` and the nearest-cell bound (nearest cell
            centre to each geometry's bounding sphere, minus the cell half diagonal).
    """

    distance: float
    geometry: str | None
    point_on_geometry: FloatArray
    point_on_map: FloatArray
    cell_center: FloatArray
    in_range: bool
    lower_bound: float = math.nan


Placement = tuple[str, coal.CollisionGeometry, "pin.SE3 | coal.Transform3s"]


def _rotation_translation(placement: object) -> tuple[FloatArray, FloatArray]:
    if isinstance(placement, pin.SE3):
        return np.asarray(placement.rotation), np.asarray(placement.translation)
    if isinstance(placement, coal.Transform3s):
        return np.asarray(placement.getRotation()), np.asarray(placement.getTranslation())
    raise ObstacleError(
        f"placement must be a pin.SE3 or coal.Transform3s, got {type(placement).__name__}"
    )


def _point_signed_distance(
    geometry: coal.CollisionGeometry, points: FloatArray
) -> FloatArray | None:
    """Exact signed distance of points (geometry frame) to a primitive; None if not a primitive."""
    if isinstance(geometry, coal.Sphere):
        return np.sqrt(np.einsum("ij,ij->i", points, points)) - geometry.radius
    if isinstance(geometry, coal.Box):
        excess = np.abs(points) - np.asarray(geometry.halfSide)
        outside = np.linalg.norm(np.maximum(excess, 0.0), axis=1)
        return outside + np.minimum(excess.max(axis=1), 0.0)
    if isinstance(geometry, coal.Cylinder):
        radial = np.hypot(points[:, 0], points[:, 1]) - geometry.radius
        axial = np.abs(points[:, 2]) - geometry.halfLength
        outside = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))
        return outside + np.minimum(np.maximum(radial, axial), 0.0)
    if isinstance(geometry, coal.Capsule):
        axial = points[:, 2] - np.clip(points[:, 2], -geometry.halfLength, geometry.halfLength)
        return np.sqrt(points[:, 0] ** 2 + points[:, 1] ** 2 + axial**2) - geometry.radius
    return None


_ORIGIN = np.zeros(3)
_ORIGIN.setflags(write=False)


def _bounding_sphere(geometry: coal.CollisionGeometry) -> tuple[FloatArray, float]:
    """Centre (geometry frame) and radius of a sphere enclosing the geometry."""
    if isinstance(geometry, coal.Sphere):
        return _ORIGIN, float(geometry.radius)
    if isinstance(geometry, coal.Box):
        return _ORIGIN, math.hypot(*geometry.halfSide.tolist())
    if isinstance(geometry, coal.Cylinder):
        return _ORIGIN, math.hypot(geometry.radius, geometry.halfLength)
    if isinstance(geometry, coal.Capsule):
        return _ORIGIN, float(geometry.radius + geometry.halfLength)
    geometry.computeLocalAABB()
    return np.asarray(geometry.aabb_center, dtype=np.float64), float(geometry.aabb_radius)


class ClearanceQuery:
    """Exact clearance of collision geometries against one map; built once per map.

    For each geometry :math:`G` with world placement :math:`(R, t)`:

    1. broad phase: a ``cKDTree`` over the full-resolution cell centres returns the cells
       centred within :math:`r_G + d_{max} + \\delta` of the centre of :math:`G`'s bounding
       sphere (radius :math:`r_G`), :math:`\\delta = s\\sqrt3/2` the cell half-diagonal;
    2. bounds: for a primitive (sphere, box, cylinder, capsule) the exact signed distance
       :math:`\\phi(c)` of each cell centre to :math:`G` is computed in numpy; the cell-to-
       :math:`G` signed distance lies in :math:`[\\phi(c) - \\delta, \\phi(c)]` (the cell is
       within the ball of radius :math:`\\delta` around c, and G is convex);
    3. exact: ``coal.distance`` (GJK/EPA, signed) of :math:`G` against the cell boxes in order
       of increasing lower bound, stopping when the lower bound exceeds the best distance.

    When the cap is above 1 m, the 16 nearest cell centres first give an upper bound that
    shrinks the broad-phase ball. Non-primitive geometries use the bounding-sphere lower bound
    only (slower, still exact). Measured on the BOP: 12 robot-sized primitives at the valve
    standoff 0.4-0.5 ms, nothing within the cap 0.1 ms.
    A negative clearance is the deepest penetration into a single cell box (at most half a
    cell), not into the union of cells; it flags a collision either way.
    """

    def __init__(self, octree_map: OctreeMap) -> None:
        self._map = octree_map
        self._centers = octree_map.full_resolution_centers
        self._tree = cKDTree(self._centers)
        resolution = octree_map.resolution
        self._half_diagonal = resolution * math.sqrt(3.0) / 2.0
        self._cell = coal.Box(resolution, resolution, resolution)
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True

    @property
    def octree_map(self) -> OctreeMap:
        """The map measured against."""
        return self._map

    def query(
        self,
        placements: Sequence[Placement],
        max_distance: float = 0.5,
        exclude: Sequence[tuple[npt.ArrayLike, float]] = (),
    ) -> Clearance:
        """Clearance of the placed geometries (see :class:`ClearanceQuery`).

        Args:
            placements: ``(name, coal geometry, pin.SE3 or coal.Transform3s)`` in the world.
            max_distance: distances above this are not computed [m] (returned as a bound).
            exclude: balls ``(centre (3,), radius)``; cells centred in any of them are ignored
                (e.g. a valve handle the tool is meant to touch).

        Raises:
            ObstacleError: bad placement type, bad exclusion ball or max_distance < 0.
        """
        if not (math.isfinite(max_distance) and max_distance >= 0):
            raise ObstacleError(f"clearance max_distance must be >= 0, got {max_distance}")
        balls = _exclusion_balls(exclude)
        best = _NearestCell(max_distance)
        nearest_bound = math.inf
        placed: list[tuple[str, coal.CollisionGeometry, FloatArray, FloatArray, FloatArray, float]]
        placed = []
        for name, geometry, placement in placements:
            rotation, translation = _rotation_translation(placement)
            local_center, bounding_radius = _bounding_sphere(geometry)
            world_center = rotation @ local_center + translation
            placed.append((name, geometry, rotation, translation, world_center, bounding_radius))
        if placed:
            # One nearest-cell call for every geometry gives each a lower bound (nearest cell
            # centre minus bounding radius and cell half diagonal); geometries are measured
            # from the most threatened on, so the best distance found early shrinks the
            # search balls of the others, and those whose bound exceeds it are skipped. When
            # every bound exceeds the cap, this one call is the whole query.
            centers = np.array([entry[4] for entry in placed])
            radii = np.array([entry[5] for entry in placed])
            # unbounded: far from the map the nearest cell still gives a useful lower bound
            nearest, _ = self._tree.query(centers, k=1)
            lower = np.asarray(nearest) - radii - self._half_diagonal
            nearest_bound = float(lower.min())
            order: list[int] = np.argsort(lower, kind="stable").tolist()
            for index in order:
                if lower[index] > best.bound:
                    break
                name, geometry, rotation, translation, center, radius = placed[index]
                self._measure(name, geometry, rotation, translation, center, radius, best, balls)
        if best.name is None or best.distance > max_distance:
            nan = np.full(3, np.nan)
            bound = max(float(max_distance), nearest_bound)
            return Clearance(float(max_distance), None, nan, nan.copy(), nan.copy(), False, bound)
        return Clearance(
            best.distance, best.name, best.point_on_geometry, best.point_on_map,
            best.cell_center, True, best.distance,
        )  # fmt: skip

    def _measure(
        self,
        name: str,
        geometry: coal.CollisionGeometry,
        rotation: FloatArray,
        translation: FloatArray,
        world_center: FloatArray,
        bounding_radius: float,
        best: _NearestCell,
        balls: tuple[FloatArray, FloatArray],
    ) -> None:
        """Lower ``best`` with the exact distance of one geometry if it is smaller."""
        if best.bound > _LARGE_SEARCH:  # tighten a loose cap with the nearest few cells first
            _, nearest = self._tree.query(world_center, k=min(16, len(self._centers)))
            nearest_centers = _outside_balls(self._centers[np.atleast_1d(nearest)], balls)
            if nearest_centers.shape[0]:
                upper = _point_signed_distance(geometry, (nearest_centers - translation) @ rotation)
                if upper is not None:
                    best.bound = min(best.bound, float(upper.min()))
        search = bounding_radius + best.bound + self._half_diagonal
        candidates = np.asarray(self._tree.query_ball_point(world_center, search), dtype=np.intp)
        if candidates.size == 0:
            return
        cell_centers = _outside_balls(self._centers[candidates], balls)
        if cell_centers.shape[0] == 0:
            return
        point_distance = _point_signed_distance(geometry, (cell_centers - translation) @ rotation)
        if point_distance is None:
            gap = np.linalg.norm(cell_centers - world_center, axis=1) - bounding_radius
            lower = gap - self._half_diagonal
        else:
            lower = point_distance - self._half_diagonal
            best.bound = min(best.bound, float(point_distance.min()))
        possible = np.flatnonzero(lower <= best.bound)
        if possible.size == 0:
            return
        possible = possible[np.argsort(lower[possible], kind="stable")]
        geometry_transform = coal.Transform3s(rotation, translation)
        cell_transform = coal.Transform3s()
        for row in possible:
            if lower[row] > best.bound:
                break
            cell_transform.setTranslation(cell_centers[row])
            result = coal.DistanceResult()
            distance = coal.distance(
                geometry, geometry_transform, self._cell, cell_transform, self._request, result
            )
            if distance < best.distance:
                best.distance = float(distance)
                best.bound = min(best.bound, best.distance)
                best.name = name
                best.point_on_geometry = np.array(result.getNearestPoint1(), dtype=np.float64)
                best.point_on_map = np.array(result.getNearestPoint2(), dtype=np.float64)
                best.cell_center = cell_centers[row].copy()


def placement_displacement(
    placements: Sequence[Placement], reference: Sequence[Placement]
) -> float:
    """Largest distance any point of the geometries moved between two placements [m].

    For a geometry in a ball of radius :math:`r` about its local centre :math:`c`, placed at
    :math:`(R_1, t_1)` then :math:`(R_2, t_2)`, every point moves by at most
    :math:`\\|(R_2 c + t_2) - (R_1 c + t_1)\\| + \\|R_2 - R_1\\|_2\\, r`, with
    :math:`\\|R_2 - R_1\\|_2 = 2 \\sin(\theta / 2)` for the angle :math:`\theta` of
    :math:`R_2 R_1^T`. A clearance is 1-Lipschitz in that motion: it changed by at most this.

    Raises:
        ObstacleError: the two lists do not hold the same geometries, or a bad placement.
    """
    if len(placements) != len(reference):
        raise ObstacleError(
            f"placement_displacement: {len(placements)} placements vs {len(reference)} reference"
        )
    largest = 0.0
    for (name, geometry, placement), (other, _, placed_before) in zip(
        placements, reference, strict=True
    ):
        if name != other:
            raise ObstacleError(f"placement_displacement: geometry {name!r} vs {other!r}")
        rotation, translation = _rotation_translation(placement)
        rotation_before, translation_before = _rotation_translation(placed_before)
        local_center, radius = _bounding_sphere(geometry)
        shift = (rotation - rotation_before) @ local_center + translation - translation_before
        cosine = (float(np.trace(rotation @ rotation_before.T)) - 1.0) / 2.0
        turn = 2.0 * math.sin(math.acos(min(1.0, max(-1.0, cosine))) / 2.0)
        largest = max(largest, float(np.linalg.norm(shift)) + turn * radius)
    return largest


def _outside_balls(points: FloatArray, balls: tuple[FloatArray, FloatArray]) -> FloatArray:
    """The points (cell centres) that lie in none of the exclusion balls."""
    ball_centers, ball_radii = balls
    if ball_radii.size == 0:
        return points
    offsets = points[:, None, :] - ball_centers[None, :, :]
    excluded = np.any(np.einsum("ijk,ijk->ij", offsets, offsets) <= ball_radii**2, axis=1)
    return points[~excluded]


def _exclusion_balls(
    exclude: Sequence[tuple[npt.ArrayLike, float]],
) -> tuple[FloatArray, FloatArray]:
    """(b, 3) centres and (b,) radii of the exclusion balls, validated."""
    if len(exclude) == 0:
        return np.zeros((0, 3)), np.zeros(0)
    try:
        centers = np.array([np.asarray(center, dtype=np.float64) for center, _ in exclude])
        radii = np.array([float(radius) for _, radius in exclude])
    except (TypeError, ValueError) as error:
        raise ObstacleError(f"exclusion balls must be (centre, radius) pairs: {error}") from None
    if centers.shape != (len(exclude), 3) or not np.all(np.isfinite(centers)):
        raise ObstacleError(f"exclusion ball centres must be finite (3,) vectors, got {centers}")
    if not np.all(np.isfinite(radii) & (radii >= 0)):
        raise ObstacleError(f"exclusion ball radii must be >= 0, got {radii}")
    return centers, radii


class _NearestCell:
    """Running minimum of :meth:`ClearanceQuery.query` (mutable scratch, not exported).

    ``distance`` is the smallest exact distance found (inf before the first); ``bound`` an
    upper bound of the true minimum used for pruning (starts at ``max_distance``).
    """

    def __init__(self, max_distance: float) -> None:
        self.distance = math.inf
        self.bound = float(max_distance)
        self.name: str | None = None
        self.point_on_geometry = np.full(3, np.nan)
        self.point_on_map = np.full(3, np.nan)
        self.cell_center = np.full(3, np.nan)


_CLEARANCE_QUERIES: weakref.WeakKeyDictionary[OctreeMap, ClearanceQuery] = (
    weakref.WeakKeyDictionary()
)


def clearance(
    octree_map: OctreeMap,
    placements: Sequence[Placement],
    max_distance: float = 0.5,
    exclude: Sequence[tuple[npt.ArrayLike, float]] = (),
) -> Clearance:
    """Exact signed clearance of placed Coal geometries against the full-resolution map.

    The acceleration structure is built on the first call for a map and reused (see
    :class:`ClearanceQuery` for the method). Coal's own ``distance`` against a ``coal.OcTree``
    is not used: measured on the BOP, a 0.1 m sphere centred on the panel face gets -0.007 m
    (exact: -0.1 m against the cell box it is in), a 0.05 m sphere on the ram-body wall
    -0.000 m (exact -0.05 m), and a query 3 m away takes 1-4 ms.

    Args:
        octree_map: the map (its depth-16 cells are the obstacles).
        placements: ``(name, geometry, pin.SE3 or coal.Transform3s)`` in the world, as
            ``RobotState.collision_placements()`` returns them.
        max_distance: beyond this the clearance is reported as ``max_distance``, a lower bound,
            with ``in_range`` False [m].
        exclude: balls ``(centre, radius)`` whose cells are ignored (intended contact, e.g.
            :meth:`BopLayout.handle_region` of the valve being turned).

    Raises:
        ObstacleError: bad placement or max_distance.
        OctreeError: the map is not an :class:`OctreeMap`.
    """
    if not isinstance(octree_map, OctreeMap):
        raise OctreeError(f"clearance needs an OctreeMap, got {type(octree_map).__name__}")
    query = _CLEARANCE_QUERIES.get(octree_map)
    if query is None:
        query = ClearanceQuery(octree_map)
        _CLEARANCE_QUERIES[octree_map] = query
    return query.query(placements, max_distance, exclude)
