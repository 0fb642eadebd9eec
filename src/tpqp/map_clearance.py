"""The clearance judge: exact signed distance of the robot's geometry to the full map.

:func:`clearance` measures the exact signed distance between Coal collision geometries (the
robot's URDF links, as :meth:`tpqp.robot.RobotState.collision_placements` places them) and the
full-resolution cells of an :class:`~tpqp.octree.OctreeMap`. It judges a run (the
``clearance`` of ``trajectory.npz``); the control step itself sees only the safety spheres and
:mod:`tpqp.proximity`. :func:`placement_displacement` bounds how far the geometry moved
between two placements, so a run can skip measurements that motion already bounds.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from types import ModuleType
from typing import NamedTuple

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial import cKDTree

from tpqp.errors import ObstacleError, OctreeError
from tpqp.octree import OctreeMap

__all__ = [
    "Clearance",
    "ClearanceQuery",
    "ExclusionBalls",
    "GeometryTable",
    "PlacedGeometries",
    "Placement",
    "clearance",
    "exclusion_balls",
    "geometry_table",
    "placement_displacement",
]

FloatArray = npt.NDArray[np.float64]

_LARGE_SEARCH = 1.0  # [m] clearance caps above this are first tightened with a k-NN bound
_NEAREST_FEW = 16  # cells of that k-NN bound
_EXCLUSION_CACHE_SIZE = 8  # sets of exclusion balls whose masks a ClearanceQuery keeps


def _kernels() -> ModuleType:
    """:mod:`tpqp.clearance_kernels`, imported on the first measurement: numba's import (0.5 to
    2 s) is paid by the processes that measure a clearance, not by every one that imports
    tpqp."""
    import tpqp.clearance_kernels

    return tpqp.clearance_kernels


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


class PlacedGeometries(NamedTuple):
    """Collision geometries placed in the world, as arrays (what a step measures).

    The form :meth:`tpqp.robot.RobotState.collision_placement_arrays` gives without building a
    ``pin.SE3`` per geometry; :func:`clearance` and :func:`placement_displacement` take it as
    well as a list of :data:`Placement`.

    Attributes:
        names: ``(g,)`` geometry names.
        geometries: ``(g,)`` Coal geometries, in the same order.
        rotations: ``(g, 3, 3)`` world rotations (float64, C order).
        translations: ``(g, 3)`` world translations [m].
    """

    names: tuple[str, ...]
    geometries: tuple[coal.CollisionGeometry, ...]
    rotations: FloatArray
    translations: FloatArray


class GeometryTable(NamedTuple):
    """What the clearance needs of each geometry, read once per set of geometries.

    Attributes:
        kinds: ``(g,)`` primitive kind (``tpqp.clearance_kernels.KIND_*``; ``KIND_OTHER`` for a
            mesh or a convex hull).
        parameters: ``(g, 3)`` the primitive's sizes (see the ``KIND_*`` constants) [m].
        local_centers: ``(g, 3)`` centre of each bounding sphere in the geometry frame [m].
        radii: ``(g,)`` radius of each bounding sphere [m].
        offset: ``(g,)`` True where the bounding sphere is not centred on the frame origin.
    """

    kinds: npt.NDArray[np.int64]
    parameters: FloatArray
    local_centers: FloatArray
    radii: FloatArray
    offset: npt.NDArray[np.bool_]


def _primitive(geometry: coal.CollisionGeometry) -> tuple[int, tuple[float, float, float]]:
    """Kind (``tpqp.clearance_kernels.KIND_*``) and parameters of a primitive; ``KIND_OTHER``
    for anything else."""
    kernels = _kernels()
    if isinstance(geometry, coal.Sphere):
        return kernels.KIND_SPHERE, (float(geometry.radius), 0.0, 0.0)
    if isinstance(geometry, coal.Box):
        x, y, z = (float(value) for value in geometry.halfSide)
        return kernels.KIND_BOX, (x, y, z)
    if isinstance(geometry, coal.Cylinder):
        return kernels.KIND_CYLINDER, (float(geometry.radius), float(geometry.halfLength), 0.0)
    if isinstance(geometry, coal.Capsule):
        return kernels.KIND_CAPSULE, (float(geometry.radius), float(geometry.halfLength), 0.0)
    return kernels.KIND_OTHER, (0.0, 0.0, 0.0)


_ORIGIN = np.zeros(3)
_ORIGIN.setflags(write=False)
_IDENTITY = np.eye(3)
_IDENTITY.setflags(write=False)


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


_TABLE_CACHE_SIZE = 32
# geometry ids -> (the geometries, kept alive so that no id is reused, and their table)
_TABLES: dict[tuple[int, ...], tuple[tuple[coal.CollisionGeometry, ...], GeometryTable]] = {}
# the tuple of geometries of the last call (a tuple cannot change) and its table
_LAST_TABLE: list[tuple[tuple[coal.CollisionGeometry, ...], GeometryTable] | None] = [None]


def geometry_table(geometries: Sequence[coal.CollisionGeometry]) -> GeometryTable:
    """The :class:`GeometryTable` of ``geometries``, built on the first call for these objects.

    A robot's geometries are the same objects every step (``Robot.collision_objects``), so the
    type checks and the bounding spheres are paid once per robot, not once per step. A
    geometry's sizes are read when its table is built: resize a geometry, and pass a new one.
    """
    last = _LAST_TABLE[0]
    if last is not None and last[0] is geometries:  # the same tuple as the last call: a step's
        return last[1]
    key = tuple(id(geometry) for geometry in geometries)
    cached = _TABLES.get(key)
    if cached is not None:
        if isinstance(geometries, tuple):
            _LAST_TABLE[0] = (geometries, cached[1])
        return cached[1]
    kinds = np.empty(len(geometries), dtype=np.int64)
    parameters = np.zeros((len(geometries), 3))
    local_centers = np.zeros((len(geometries), 3))
    radii = np.empty(len(geometries))
    for index, geometry in enumerate(geometries):
        kinds[index], parameters[index] = _primitive(geometry)
        local_centers[index], radii[index] = _bounding_sphere(geometry)
    offset = np.any(local_centers != 0.0, axis=1)
    table = GeometryTable(kinds, parameters, local_centers, radii, offset)
    if len(_TABLES) >= _TABLE_CACHE_SIZE:
        del _TABLES[next(iter(_TABLES))]  # the oldest
    _TABLES[key] = (tuple(geometries), table)
    if isinstance(geometries, tuple):
        _LAST_TABLE[0] = (geometries, table)
    return table


def _as_placed(placements: Sequence[Placement] | PlacedGeometries) -> PlacedGeometries:
    """``placements`` as arrays (a list of :data:`Placement` is converted, validated)."""
    if isinstance(placements, PlacedGeometries):
        return placements
    count = len(placements)
    rotations = np.empty((count, 3, 3))
    translations = np.empty((count, 3))
    names: list[str] = []
    geometries: list[coal.CollisionGeometry] = []
    for index, (name, geometry, placement) in enumerate(placements):
        rotations[index], translations[index] = _rotation_translation(placement)
        names.append(name)
        geometries.append(geometry)
    return PlacedGeometries(tuple(names), tuple(geometries), rotations, translations)


class ClearanceQuery:
    """Exact clearance of collision geometries against one map; built once per map.

    For each geometry :math:`G` with world placement :math:`(R, t)`:

    1. broad phase: the cells centred within :math:`r_G + d + \\delta` of the centre of
       :math:`G`'s bounding sphere (radius :math:`r_G`), :math:`d` the best upper bound of the
       clearance so far (at first the cap :math:`d_{max}`), :math:`\\delta = s\\sqrt3/2` the cell
       half-diagonal, less those in an exclusion ball;
    2. bounds: for a primitive (sphere, box, cylinder, capsule) the exact signed distance
       :math:`\\phi(c)` of each cell centre to :math:`G`; the cell-to-:math:`G` signed distance
       lies in :math:`[\\phi(c) - \\delta, \\phi(c)]` (the cell is within the ball of radius
       :math:`\\delta` around c, and G is convex), so :math:`d` falls to the smallest
       :math:`\\phi(c)`;
    3. exact: ``coal.distance`` (GJK/EPA, signed) of :math:`G` against the cell boxes in order
       of increasing lower bound, stopping when the lower bound exceeds the best distance.

    Geometries are measured from the one with the smallest nearest-cell bound on (nearest cell
    centre minus :math:`r_G + \\delta`), and those whose bound exceeds :math:`d` are skipped.
    When :math:`d` is above 1 m, the 16 nearest cell centres first give an upper bound that
    shrinks the broad-phase ball. Non-primitive geometries use the bounding-sphere lower bound
    only (slower, still exact).

    Steps 1 and 2 are compiled (:mod:`tpqp.clearance_kernels`): a tree of bounding boxes over
    the cell centres searches the balls and the nearest cells, with the answers of the
    ``cKDTree`` it replaces (the same squared distances to the bit, the cells of equal bound
    in its order; where the 16 nearest cells are no unique set, the ``cKDTree`` picks them);
    the exclusion balls become a mask over the cells once per set of balls. Python keeps the
    loop over Coal's exact distances. Measured on the monitor's 803 queries of a ``bop`` run
    (18 primitives, about 2.6 measured per query): 0.17-0.2 ms per query, 0.57-0.6 ms with
    the numpy broad phase and ``cKDTree`` searches it replaces.
    A negative clearance is the deepest penetration into a single cell box (at most half a
    cell), not into the union of cells; it flags a collision either way.
    """

    def __init__(self, octree_map: OctreeMap) -> None:
        self._map = octree_map
        self._centers = octree_map.full_resolution_centers
        self._tree = cKDTree(self._centers)
        # the centres in the search tree's order (row r holds cell self._cell_index[r]), their
        # rank in the cKDTree's order, and the bounding boxes of the search tree
        # (tpqp.clearance_kernels.cell_tree_order and cell_box_levels)
        centers = np.ascontiguousarray(self._centers, dtype=np.float64)
        self._cell_index = _kernels().cell_tree_order(centers)
        self._cells = np.ascontiguousarray(self._centers[self._cell_index], dtype=np.float64)
        tree_ranks = np.empty(len(self._cells), dtype=np.int64)
        tree_ranks[self._tree.indices] = np.arange(len(self._cells))
        self._ranks = tree_ranks[self._cell_index]
        self._boxes: tuple[FloatArray, FloatArray, npt.NDArray[np.int64]] = (
            _kernels().cell_box_levels(self._cells)
        )
        self._no_exclusion = np.zeros(len(self._cells), dtype=np.bool_)
        # exclusion balls (their bytes) -> the mask of the tree rows they exclude
        self._exclusions: dict[bytes, npt.NDArray[np.bool_]] = {}
        # the ExclusionBalls of the last query (its arrays are read-only) and their mask
        self._last_exclusion: tuple[ExclusionBalls, npt.NDArray[np.bool_]] | None = None
        resolution = octree_map.resolution
        self._half_diagonal = resolution * math.sqrt(3.0) / 2.0
        self._cell = coal.Box(resolution, resolution, resolution)
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        # the placement of the geometry measured and Coal's result (set before they are read)
        self._scratch = (coal.Transform3s(), coal.DistanceResult())
        # each tree row's cell placement, built when the cell is first measured
        self._cell_transforms: list[coal.Transform3s | None] = [None] * len(self._cells)

    def _excluded(self, balls: tuple[FloatArray, FloatArray]) -> npt.NDArray[np.bool_]:
        """Mask of the tree rows whose cell centre lies in an exclusion ball, built once per
        set of balls: the test of :func:`_in_balls` on the cells near them."""
        ball_centers, ball_radii = balls
        if ball_radii.size == 0:
            return self._no_exclusion
        last = self._last_exclusion
        if last is not None and last[0] is balls:  # the read-only balls of the last query
            return last[1]
        key = ball_centers.tobytes() + ball_radii.tobytes()
        mask = self._exclusions.get(key)
        if mask is None:
            # every cell a ball can exclude, with room to spare for rounding
            near = np.unique(
                np.concatenate(
                    [
                        np.asarray(self._tree.query_ball_point(center, radius), dtype=np.intp)
                        for center, radius in zip(
                            ball_centers, ball_radii * (1.0 + 1e-9) + 1e-9, strict=True
                        )
                    ]
                )
            )
            rows = np.empty(len(self._cells), dtype=np.intp)
            rows[self._cell_index] = np.arange(len(self._cells))
            mask = np.zeros(len(self._cells), dtype=np.bool_)
            mask[rows[near[_in_balls(self._centers[near], balls)]]] = True
            if len(self._exclusions) >= _EXCLUSION_CACHE_SIZE:
                del self._exclusions[next(iter(self._exclusions))]  # the oldest
            self._exclusions[key] = mask
        if isinstance(balls, ExclusionBalls):
            self._last_exclusion = (balls, mask)
        return mask

    @property
    def octree_map(self) -> OctreeMap:
        """The map measured against."""
        return self._map

    def query(
        self,
        placements: Sequence[Placement] | PlacedGeometries,
        max_distance: float = 0.5,
        exclude: Sequence[tuple[npt.ArrayLike, float]] | ExclusionBalls = (),
    ) -> Clearance:
        """Clearance of the placed geometries (see :class:`ClearanceQuery`).

        Args:
            placements: ``(name, coal geometry, pin.SE3 or coal.Transform3s)`` in the world,
                or the same as :class:`PlacedGeometries` arrays.
            max_distance: distances above this are not computed [m] (returned as a bound).
            exclude: balls ``(centre (3,), radius)``; cells centred in any of them are ignored
                (e.g. a valve handle the tool is meant to touch); or the same balls already
                validated, as :func:`exclusion_balls` returns them.

        Raises:
            ObstacleError: bad placement type, bad exclusion ball or max_distance < 0.
        """
        if not (math.isfinite(max_distance) and max_distance >= 0):
            raise ObstacleError(f"clearance max_distance must be >= 0, got {max_distance}")
        balls = exclude if isinstance(exclude, ExclusionBalls) else exclusion_balls(exclude)
        placed = _as_placed(placements)
        best = _NearestCell(max_distance)
        nearest_bound = math.inf
        if placed.names:
            table = geometry_table(placed.geometries)
            # world centres of the bounding spheres: the translation itself for a primitive
            centers = placed.translations.copy()
            for index in np.flatnonzero(table.offset).tolist():
                rotation = placed.rotations[index]
                centers[index] = rotation @ table.local_centers[index] + placed.translations[index]
            # One nearest-cell call for every geometry gives each a lower bound (nearest cell
            # centre minus bounding radius and cell half diagonal); geometries are measured
            # from the most threatened on, so the best distance found early shrinks the
            # search balls of the others, and those whose bound exceeds it are skipped. When
            # every bound exceeds the cap, this one call is the whole query.
            # unbounded: far from the map the nearest cell still gives a useful lower bound
            # unbounded: far from the map the nearest cell still gives a useful lower bound;
            # the squared distances of cKDTree.query(centers, k=1), to the bit
            nearest = np.sqrt(
                _kernels().nearest_squared_distances(self._cells, *self._boxes, centers)
            )
            lower = nearest - table.radii - self._half_diagonal
            nearest_bound = float(lower.min())
            order: list[int] = np.argsort(lower, kind="stable").tolist()
            excluded = self._excluded(balls)
            scratch = self._scratch
            for index in order:
                if lower[index] > best.bound:
                    break
                self._measure(placed, table, index, centers[index], best, balls, excluded, scratch)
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
        placed: PlacedGeometries,
        table: GeometryTable,
        index: int,
        world_center: FloatArray,
        best: _NearestCell,
        balls: tuple[FloatArray, FloatArray],
        excluded: npt.NDArray[np.bool_],
        scratch: tuple[coal.Transform3s, coal.DistanceResult],
    ) -> None:
        """Lower ``best`` with the exact distance of geometry ``index`` if it is smaller."""
        kernels = _kernels()
        geometry = placed.geometries[index]
        rotation, translation = placed.rotations[index], placed.translations[index]
        kind, parameters = int(table.kinds[index]), table.parameters[index]
        if best.bound > _LARGE_SEARCH and kind != kernels.KIND_OTHER:
            # tighten a loose cap with the nearest few cells first
            best.bound = min(
                best.bound,
                self._nearest_few_bound(world_center, rotation, translation, kind, parameters,
                                        balls, excluded),
            )  # fmt: skip
        search = table.radii[index] + best.bound + self._half_diagonal
        rows, lower, best.bound = kernels.cells_to_measure(
            self._cells, *self._boxes, self._ranks, excluded, world_center, search,
            rotation, translation, kind, parameters, table.radii[index], self._half_diagonal,
            best.bound,
        )  # fmt: skip
        if rows.size == 0:
            return
        geometry_transform, result = scratch
        geometry_transform.setRotation(rotation)
        geometry_transform.setTranslation(translation)
        cell_transforms, cells = self._cell_transforms, self._cells
        for row, row_lower in zip(rows.tolist(), lower.tolist(), strict=True):
            if row_lower > best.bound:
                break
            cell_transform = cell_transforms[row]
            if cell_transform is None:
                cell_transform = cell_transforms[row] = coal.Transform3s(_IDENTITY, cells[row])
            result.clear()
            distance = coal.distance(
                geometry, geometry_transform, self._cell, cell_transform, self._request, result
            )
            if distance < best.distance:
                best.distance = float(distance)
                best.bound = min(best.bound, best.distance)
                best.name = placed.names[index]
                best.point_on_geometry = np.array(result.getNearestPoint1(), dtype=np.float64)
                best.point_on_map = np.array(result.getNearestPoint2(), dtype=np.float64)
                best.cell_center = self._cells[row].copy()

    def _nearest_few_bound(
        self,
        world_center: FloatArray,
        rotation: FloatArray,
        translation: FloatArray,
        kind: int,
        parameters: FloatArray,
        balls: tuple[FloatArray, FloatArray],
        excluded: npt.NDArray[np.bool_],
    ) -> float:
        """Smallest signed distance of a primitive to the centres of the nearest
        :data:`_NEAREST_FEW` cells that are not excluded (inf when none): an upper bound of its
        clearance. When the set of nearest cells is not unique (equal distances at its edge),
        ``cKDTree`` picks it, as it always did."""
        if len(self._cells) > _NEAREST_FEW:
            upper, unique = _kernels().nearest_cells_bound(
                self._cells, *self._boxes, excluded, world_center, _NEAREST_FEW,
                rotation, translation, kind, parameters,
            )  # fmt: skip
            if unique:
                return float(upper)
        _, nearest = self._tree.query(world_center, k=min(_NEAREST_FEW, len(self._centers)))
        points = self._centers[np.atleast_1d(nearest)]
        nearest_centers = points[~_in_balls(points, balls)]
        if nearest_centers.shape[0] == 0:
            return math.inf
        upper_bounds = _kernels().cell_signed_distances(
            nearest_centers, rotation, translation, kind, parameters
        )
        return float(upper_bounds.min())


def placement_displacement(
    placements: Sequence[Placement] | PlacedGeometries,
    reference: Sequence[Placement] | PlacedGeometries,
) -> float:
    """Largest distance any point of the geometries moved between two placements [m].

    For a geometry in a ball of radius :math:`r` about its local centre :math:`c`, placed at
    :math:`(R_1, t_1)` then :math:`(R_2, t_2)`, every point moves by at most
    :math:`\\|(R_2 c + t_2) - (R_1 c + t_1)\\| + \\|R_2 - R_1\\|_2\\, r`, with
    :math:`\\|R_2 - R_1\\|_2 = 2 \\sin(\theta / 2)` for the angle :math:`\theta` of
    :math:`R_2 R_1^T`. A clearance is 1-Lipschitz in that motion: it changed by at most this.
    The arithmetic is the kernel :func:`tpqp.clearance_kernels.displacement_bound`, over the
    arrays of both placements.

    Raises:
        ObstacleError: the two lists do not hold the same geometries, or a bad placement.
    """
    now, before = _as_placed(placements), _as_placed(reference)
    if len(now.names) != len(before.names):
        raise ObstacleError(
            f"placement_displacement: {len(now.names)} placements vs {len(before.names)} reference"
        )
    if now.names != before.names:
        for name, other in zip(now.names, before.names, strict=True):
            if name != other:
                raise ObstacleError(f"placement_displacement: geometry {name!r} vs {other!r}")
    if not now.names:
        return 0.0
    table = geometry_table(now.geometries)
    return float(
        _kernels().displacement_bound(
            now.rotations, now.translations, before.rotations, before.translations,
            table.local_centers, table.radii,
        )
    )  # fmt: skip


def _in_balls(points: FloatArray, balls: tuple[FloatArray, FloatArray]) -> npt.NDArray[np.bool_]:
    """Which of the points (cell centres) lie in an exclusion ball."""
    ball_centers, ball_radii = balls
    if ball_radii.size == 0:
        return np.zeros(points.shape[0], dtype=np.bool_)
    offsets = points[:, None, :] - ball_centers[None, :, :]
    inside: npt.NDArray[np.bool_] = np.any(
        np.einsum("ijk,ijk->ij", offsets, offsets) <= ball_radii**2, axis=1
    )
    return inside


class ExclusionBalls(NamedTuple):
    """Exclusion balls of a clearance, validated (:func:`exclusion_balls`).

    A run's monitor measures with the same balls every step: it validates them once and
    passes this to :meth:`ClearanceQuery.query`.

    Attributes:
        centers: ``(b, 3)`` centres [m].
        radii: ``(b,)`` radii [m].
    """

    centers: FloatArray
    radii: FloatArray


def exclusion_balls(exclude: Sequence[tuple[npt.ArrayLike, float]]) -> ExclusionBalls:
    """The balls ``(centre (3,), radius)`` as arrays, validated (copies of the input).

    Raises:
        ObstacleError: a ball is not a (finite (3,) centre, finite radius >= 0) pair.
    """
    if isinstance(exclude, ExclusionBalls):
        return exclude
    centers, radii = _exclusion_balls(exclude)
    centers.setflags(write=False)  # the mask of a ClearanceQuery is kept for these values
    radii.setflags(write=False)
    return ExclusionBalls(centers, radii)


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
    placements: Sequence[Placement] | PlacedGeometries,
    max_distance: float = 0.5,
    exclude: Sequence[tuple[npt.ArrayLike, float]] | ExclusionBalls = (),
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
            ``RobotState.collision_placements()`` returns them, or :class:`PlacedGeometries`.
        max_distance: beyond this the clearance is reported as ``max_distance``, a lower bound,
            with ``in_range`` False [m].
        exclude: balls ``(centre, radius)`` whose cells are ignored (intended contact, e.g.
            :meth:`BopLayout.handle_region` of the valve being turned), or the same as
            :class:`ExclusionBalls` (:func:`exclusion_balls`).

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
