"""The clearance judge as it was before its kernels: the reference the tests compare with.

A copy of ``tpqp.map_clearance`` (query, motion bound) and of
``tpqp.simulation.clearance_monitor.ClearanceMonitor`` as they were in pure numpy, one
geometry at a time with ``pin.SE3`` placements, before the geometry tables, the placement
arrays and :mod:`tpqp.clearance_kernels`. ``tests/test_clearance_monitor.py`` checks that the
monitor of today logs the very same values on the states of a ``bop`` run, and
``benchmarks/solve_times.py`` times the two alternately.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial import cKDTree

from tpqp.errors import ObstacleError
from tpqp.map_clearance import Clearance
from tpqp.octree import OctreeMap
from tpqp.robot import RobotState
from tpqp.simulation.clearance_monitor import (
    CLEARANCE_EXACT_BAND,
    CLEARANCE_QUERY_MARGIN,
    CLEARANCE_TOLERANCE,
    DEFAULT_CLEARANCE_CAP,
)

FloatArray = npt.NDArray[np.float64]

_LARGE_SEARCH = 1.0  # [m] clearance caps above this are first tightened with a k-NN bound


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


class ReferenceQuery:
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


class ReferenceMonitor:
    """``ClearanceMonitor`` as it was: the same decisions, on the reference query."""

    def __init__(
        self,
        octree: OctreeMap,
        exclude: list[tuple[np.ndarray, float]],
        cap: float = DEFAULT_CLEARANCE_CAP,
    ) -> None:
        self.query = ReferenceQuery(octree)
        self.exclude = exclude
        self.cap = float(cap)
        self.smallest = math.inf
        self.queried: tuple[list[Any], float] | None = None

    def limit(self) -> float:
        """How far this step's clearance is measured exactly [m].

        Up to :data:`CLEARANCE_EXACT_BAND`, and up to the smallest clearance of the run so far
        when that is larger, never beyond the cap. A step farther than that cannot lower the
        run's minimum, so the minimum is exact wherever it is below the cap, while the steps
        far from it pay only the nearest-cell bound.
        """
        band = min(CLEARANCE_EXACT_BAND, self.cap)
        return max(band, min(self.cap, self.smallest))

    def measure(self, state: RobotState) -> tuple[float, bool]:
        """This step's clearance [m] (at most the cap) and whether it is exact (else a lower
        bound)."""
        placements = list(state.collision_placements())
        limit = self.limit()
        if self.queried is not None:
            before, bound_before = self.queried
            bound = bound_before - placement_displacement(placements, before)
            if bound >= limit - CLEARANCE_TOLERANCE:
                return min(bound, self.cap), False
        # measured a little beyond the limit: an exact value (or a bound) with room above the
        # limit lets the next steps be bounded by their motion alone
        reach = min(self.cap, limit + CLEARANCE_QUERY_MARGIN)
        measured = self.query.query(placements, max_distance=reach, exclude=self.exclude)
        if measured.in_range:
            self.smallest = min(self.smallest, measured.distance)
        self.queried = (placements, measured.lower_bound)
        return min(measured.lower_bound, self.cap), measured.in_range
