"""OctoMap maps read at a chosen depth: :class:`OctreeMap` and :class:`Cells`.

An OctoMap (Hornung et al., *Autonomous Robots* 2013) is an octree of fixed depth
:math:`D = 16` over a cubic grid of resolution :math:`r`. A node at depth :math:`d` is a cube of
side

.. math:: s_d = r \\, 2^{D - d},

and its index along each axis is the 16-bit OctoMap key shifted right by :math:`D - d` bits
(keys are :math:`k = \\lfloor x / r \\rfloor + 2^{15}`). Its centre is

.. math::

    c_d = \\left(\\left\\lfloor k / 2^{D-d} \\right\\rfloor - 2^{15 - (D - d)}
          + \\tfrac12\\right) s_d.

An inner node is occupied when any of its children is (OctoMap stores the maximum child
log-odds in inner nodes). :meth:`OctreeMap.cells` reproduces exactly what OctoMap's
``begin_leafs(maxDepth=d)`` reports as occupied, except that a pruned leaf larger than
:math:`s_d` is expanded into all the depth-:math:`d` cells it covers, so that every cell of the
answer has the same size.

The OctoMap library itself (through ``octomap-python``) builds, reads and writes the ``.bt``
files; this module only extracts the occupied leaves once, as integer keys, and answers depth
queries with vectorised numpy on those keys.

The module stays one piece of about 550 lines: most of it is :class:`OctreeMap`, and the key
arithmetic above the class (packing, expanding pruned leaves) serves only its depth queries.
The checks of the ``.bt`` header live in :mod:`tpqp.bt_files`. :func:`mode_depths` (with
:data:`MODE_CELL_SIZES` and :data:`DEFAULT_INTERVENTION_RADIUS`) is the single place where
the control modes' reading of a map is decided, next to the depth arithmetic it uses.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from tpqp.bt_files import RESOLUTION_RANGE, check_bt_file
from tpqp.errors import DepthError, OctreeError, PointCloudError
from tpqp.finite import is_real

TREE_DEPTH = 16
"""Depth of every OctoMap octree (fixed by the library's 16-bit keys)."""

MAX_CELLS = 1 << 22
"""Most cells one :meth:`OctreeMap.cells` answer may hold (4 194 304, about 100 MB of
centres): a pruned leaf near the root covers :math:`8^{d - d_{leaf}}` cells at depth
:math:`d`, so a tiny file can describe more cells than memory holds."""

ENCLOSURE_DIRECTIONS = 64
"""Rays cast by :meth:`OctreeMap.encloses` (a Fibonacci sphere of directions)."""

_KEY_CENTER = 1 << (TREE_DEPTH - 1)  # 32768: the key of coordinate 0

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class Cells(NamedTuple):
    """Occupied cells of an octree at one depth.

    Attributes:
        centers: (k, 3) cell centres in the map frame [m].
        size: side of every cell [m], ``resolution * 2**(16 - depth)``.
        depth: octree depth of the cells (1..16).
    """

    centers: FloatArray
    size: float
    depth: int


def _fibonacci_directions(n: int) -> FloatArray:
    """``n`` unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / n)
    azimuth = np.pi * (1.0 + np.sqrt(5.0)) * i
    return np.column_stack(
        [np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]
    )


_ENCLOSURE_RAYS = _fibonacci_directions(ENCLOSURE_DIRECTIONS)


def _points_array(values: object, what: str, error: type[OctreeError]) -> FloatArray:
    """``values`` as a float array; a string, ragged or non-numeric input is ``error``."""
    if isinstance(values, (str, bytes)):
        raise error(f"{what} must be numbers, got the string {values!r}")
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{what} must be an array of numbers, got {values!r}") from None


def _query_points(points: object, method: str) -> tuple[FloatArray, bool]:
    """``points`` of a point query as an (n, 3) finite array, and whether one point was given.

    Raises:
        OctreeError: naming ``method``: a bad shape, NaN or inf, or not numbers.
    """
    array = _points_array(points, "points", OctreeError)
    single = array.shape == (3,)
    array = array.reshape(-1, 3) if single else array
    if array.ndim != 2 or array.shape[1] != 3 or not np.all(np.isfinite(array)):
        raise OctreeError(f"{method}(): points must be finite (3,) or (n, 3), got {points!r}")
    return array, single


def _check_depth(depth: int) -> int:
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)):
        raise DepthError(f"octree depth must be an integer in 1..{TREE_DEPTH}, got {depth!r}")
    if not 1 <= int(depth) <= TREE_DEPTH:
        raise DepthError(f"octree depth {depth} outside 1..{TREE_DEPTH}")
    return int(depth)


MODE_CELL_SIZES = (0.96, 0.12)
"""[m] Obstacle cell sides the paper reads its 0.03 m map at: mode 1 (navigation,
inspection) 0.96 m, mode 2 (intervention) 0.12 m."""

DEFAULT_INTERVENTION_RADIUS = 2.0
"""[m] Default radius of the intervention region: mode-2 obstacles are the mode-2 cells
centred within this distance of the intervention waypoint (a mission's
``intervention_radius``; the mission, the simulation and the replay all default to it)."""


def depth_for_cell_size(resolution: float, cell_size: float) -> int:
    """The octree depth whose cells are nearest to ``cell_size`` (ratio, not difference).

    Depth :math:`d` has cells of side :math:`r \\cdot 2^{16-d}`; the depth chosen minimises
    :math:`|\\log(r \\cdot 2^{16-d} / s)|`, ties going to the finer depth, clipped to 1..16.

    Raises:
        DepthError: ``resolution`` or ``cell_size`` not a positive finite number.
    """
    for name, value in (("resolution", resolution), ("cell size", cell_size)):
        if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value) and value > 0):
            raise DepthError(f"{name} must be a positive finite number, got {value!r}")
    exact = TREE_DEPTH - float(np.log2(float(cell_size) / float(resolution)))
    # round half up: a tie between two depths goes to the deeper (finer) one
    return int(min(TREE_DEPTH, max(1, np.floor(exact + 0.5))))


def mode_depths(resolution: float, cell_sizes: tuple[float, float] | None = None) -> dict[int, int]:
    """Depths of the mode-1 and mode-2 obstacle cells of a map of this ``resolution``.

    The single place where the depths are decided: the controller, the replay and the report
    all call it. At 0.03 m (the paper's maps) the defaults give depths 11 (0.96 m) and
    14 (0.12 m); at 0.1 m, 13 (0.8 m) and 16 (0.1 m).

    Args:
        resolution: leaf size of the map [m].
        cell_sizes: wanted cell sides (mode 1, mode 2) [m]; default :data:`MODE_CELL_SIZES`.

    Raises:
        DepthError: a non-positive resolution or cell size, or not two sizes.
    """
    sizes = MODE_CELL_SIZES if cell_sizes is None else tuple(cell_sizes)
    if len(sizes) != 2:
        raise DepthError(f"mode cell sizes must be two numbers (mode 1, mode 2), got {sizes!r}")
    return {
        mode: depth_for_cell_size(resolution, size)
        for mode, size in zip((1, 2), sizes, strict=True)
    }


def _pack(indices: IntArray) -> IntArray:
    """Pack (n, 3) per-axis node indices (< 2**16 each) into one int64 per node."""
    return (indices[:, 0] << 32) | (indices[:, 1] << 16) | indices[:, 2]


def _unpack(packed: IntArray) -> IntArray:
    mask = (1 << 16) - 1
    return np.column_stack([(packed >> 32) & mask, (packed >> 16) & mask, packed & mask])


def _node_indices_at_depth(keys: IntArray, leaf_depths: IntArray, depth: int) -> IntArray:
    """Indices of the depth-``depth`` nodes covered by leaves with the given keys and depths.

    Leaves at or below ``depth`` map to their ancestor (``key >> (16 - depth)``); a pruned
    leaf above ``depth`` is expanded into all :math:`8^{depth - d_{leaf}}` nodes it covers.
    Duplicates are removed.
    """
    shift = TREE_DEPTH - depth
    deep = leaf_depths >= depth
    parts = [_pack(keys[deep] >> shift)]
    for leaf_depth in np.unique(leaf_depths[~deep]):
        rows = leaf_depths == leaf_depth
        levels = depth - int(leaf_depth)  # how many levels the leaf spans below itself
        leaf_index = keys[rows] >> (TREE_DEPTH - int(leaf_depth))
        span = np.arange(1 << levels, dtype=np.int64)
        offsets = np.stack(np.meshgrid(span, span, span, indexing="ij"), axis=-1).reshape(-1, 3)
        expanded = (leaf_index[:, None, :] << levels) + offsets[None, :, :]
        parts.append(_pack(expanded.reshape(-1, 3)))
    return _unpack(np.unique(np.concatenate(parts)))


class OctreeMap:
    """An occupancy octree (OctoMap) with vectorised depth queries.

    Build one with :meth:`from_points` or :meth:`from_bt`; the constructor takes an
    ``octomap.OcTree`` and converts it in place to max-likelihood and prunes it (what OctoMap
    does before writing a ``.bt`` file), so that ``from_bt(to_bt(m))`` has the same leaves.

    The occupied leaves are extracted once at construction as integer OctoMap keys and depths;
    :meth:`cells` caches its answer per depth. Raises :class:`OctreeError` for a map without
    occupied leaves ("empty octomap").
    """

    def __init__(self, tree: object, source: str = "<memory>") -> None:
        """Wrap an ``octomap.OcTree``.

        Args:
            tree: an ``octomap.OcTree`` with inner occupancy up to date (it is converted to
                max-likelihood and pruned in place).
            source: where the map came from, used in error messages.

        Raises:
            OctreeError: the tree is not 16 deep or has no occupied leaf.
        """
        self._tree = tree
        self._source = source
        self._resolution = float(tree.getResolution())  # type: ignore[attr-defined]
        tree_depth = int(tree.getTreeDepth())  # type: ignore[attr-defined]
        if tree_depth != TREE_DEPTH:
            raise OctreeError(f"{source}: octree depth {tree_depth}, expected {TREE_DEPTH}")
        keys: list[tuple[int, int, int]] = []
        depths: list[int] = []
        if tree.size() > 0:  # type: ignore[attr-defined]
            # max-likelihood + prune in place, as OctoMap does before writing a .bt file (the
            # bytes are discarded): the leaves below are then those of the file to_bt writes
            tree.writeBinary()  # type: ignore[attr-defined]
            is_occupied = tree.isNodeOccupied  # type: ignore[attr-defined]
            for leaf in tree.begin_leafs():  # type: ignore[attr-defined]
                if is_occupied(leaf):
                    key = leaf.getKey()
                    keys.append((key[0], key[1], key[2]))
                    depths.append(leaf.getDepth())
        if not keys:
            raise OctreeError(f"{source}: empty octomap (no occupied leaf)")
        self._leaf_keys: IntArray = np.asarray(keys, dtype=np.int64)
        self._leaf_depths: IntArray = np.asarray(depths, dtype=np.int64)
        self._leaf_sizes: FloatArray = self._resolution * np.exp2(
            TREE_DEPTH - self._leaf_depths
        ).astype(np.float64)
        self._leaf_centers: FloatArray = self._centers_of(
            self._leaf_keys >> (TREE_DEPTH - self._leaf_depths[:, None]), self._leaf_depths
        )
        self._cells_cache: dict[int, Cells] = {}
        for array in (self._leaf_keys, self._leaf_depths, self._leaf_sizes, self._leaf_centers):
            array.setflags(write=False)

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_points(
        cls, points: npt.ArrayLike, resolution: float = 0.03, depth: int = TREE_DEPTH
    ) -> OctreeMap:
        """Occupancy map with every cell that holds at least one point marked occupied.

        Points are binned on the OctoMap key grid, :math:`k = \\lfloor x / r \\rfloor + 2^{15}`;
        each distinct cell is set occupied once (at its centre, so the library bins it in the
        same cell), then the tree is converted to max-likelihood and pruned (see the class).

        Args:
            points: (n, 3) points in the map frame [m].
            resolution: leaf size [m].
            depth: tree depth; OctoMap only supports 16.

        Raises:
            PointCloudError: NaN/inf points, no points, wrong shape, a resolution outside
                :data:`~tpqp.bt_files.RESOLUTION_RANGE`, or points outside the key range
                :math:`\\pm 2^{15} r`.
            DepthError: depth other than 16.
        """
        import octomap

        cloud = _points_array(points, "point cloud", PointCloudError)
        if cloud.ndim != 2 or cloud.shape[1] != 3:
            raise PointCloudError(f"point cloud must have shape (n, 3), got {cloud.shape}")
        if cloud.shape[0] == 0:
            raise PointCloudError("point cloud has no points")
        if not np.all(np.isfinite(cloud)):
            bad = int(np.count_nonzero(~np.all(np.isfinite(cloud), axis=1)))
            raise PointCloudError(f"point cloud has {bad} points with NaN or inf coordinates")
        low, high = RESOLUTION_RANGE
        if not (is_real(resolution) and low <= resolution <= high):
            raise PointCloudError(
                f"octree resolution must be a number within {low:g}..{high:g} m, got {resolution!r}"
            )
        if depth != TREE_DEPTH:
            raise DepthError(f"OctoMap trees have depth {TREE_DEPTH}, got depth {depth}")
        keys = np.floor(cloud * (1.0 / resolution)).astype(np.int64) + _KEY_CENTER
        if keys.min() < 0 or keys.max() >= 2 * _KEY_CENTER:
            raise PointCloudError(
                f"points outside the octree range +-{_KEY_CENTER * resolution:.1f} m "
                f"at resolution {resolution}"
            )
        unique_keys = _unpack(np.unique(_pack(keys)))
        cell_centers = (unique_keys - _KEY_CENTER + 0.5) * resolution
        tree = octomap.OcTree(float(resolution))
        tree.updateNodes(cell_centers, True, True)
        tree.updateInnerOccupancy()
        return cls(tree, source=f"<{len(unique_keys)}-cell point cloud>")

    @classmethod
    def from_bt(cls, path: str | Path) -> OctreeMap:
        """Read an OctoMap binary file (``.bt``).

        Raises:
            OctreeError: missing, empty, truncated or non-OctoMap file, or a map with no
                occupied leaf; the message names the file.
        """
        import octomap

        file_path = Path(path)
        check_bt_file(file_path)
        tree = octomap.OcTree(0.1)
        if not tree.readBinary(str(file_path).encode()):
            raise OctreeError(
                f"octomap file {file_path} could not be read (truncated or corrupt data; "
                f"OctoMap read {tree.size()} nodes)"
            )
        return cls(tree, source=str(file_path))

    def to_bt(self, path: str | Path) -> Path:
        """Write the map as an OctoMap binary file and return its path.

        Raises:
            OctreeError: the file cannot be written.
        """
        file_path = Path(path)
        if not file_path.parent.is_dir():
            raise OctreeError(f"cannot write {file_path}: folder {file_path.parent} not found")
        if not self._tree.writeBinary(str(file_path).encode()):  # type: ignore[attr-defined]
            raise OctreeError(f"OctoMap could not write {file_path}")
        return file_path

    # -- properties -----------------------------------------------------------------------------
    @property
    def resolution(self) -> float:
        """Leaf size at depth 16 [m]."""
        return self._resolution

    @property
    def depth(self) -> int:
        """Tree depth (16 for every OctoMap)."""
        return TREE_DEPTH

    @property
    def source(self) -> str:
        """File name or description of where the map came from."""
        return self._source

    @property
    def octomap_tree(self) -> object:
        """The wrapped ``octomap.OcTree`` (do not modify it)."""
        return self._tree

    @property
    def num_occupied_leaves(self) -> int:
        """Number of occupied leaves as OctoMap stores them (pruned leaves count once)."""
        return int(self._leaf_keys.shape[0])

    @property
    def leaf_keys(self) -> IntArray:
        """(n, 3) OctoMap keys of the occupied leaves (read-only)."""
        return self._leaf_keys

    @property
    def leaf_depths(self) -> IntArray:
        """(n,) depths of the occupied leaves; < 16 for pruned leaves (read-only)."""
        return self._leaf_depths

    @property
    def leaf_centers(self) -> FloatArray:
        """(n, 3) centres of the occupied leaves [m] (read-only)."""
        return self._leaf_centers

    @property
    def leaf_sizes(self) -> FloatArray:
        """(n,) sides of the occupied leaves [m] (read-only)."""
        return self._leaf_sizes

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """(min corner, max corner) of the box enclosing every occupied leaf [m] (fresh
        arrays)."""
        low, high = self._bounds
        return low.copy(), high.copy()

    @functools.cached_property
    def _bounds(self) -> tuple[FloatArray, FloatArray]:
        """:attr:`bounds`, computed once (the leaves are read-only; a pass over them costs
        about 10 ms on ``bop``'s map, and a run's checks ask about a dozen times)."""
        half = self._leaf_sizes[:, None] / 2.0
        return (
            (self._leaf_centers - half).min(axis=0),
            (self._leaf_centers + half).max(axis=0),
        )

    @functools.cached_property
    def full_resolution_centers(self) -> FloatArray:
        """(m, 3) centres of all occupied depth-16 cells (pruned leaves expanded) [m]."""
        return self.cells(TREE_DEPTH).centers

    @functools.cached_property
    def coal_tree(self) -> object:
        """A ``coal.OcTree`` of the full-resolution map (built on first use).

        Built with ``coal.makeOctree`` from the centres of all occupied depth-16 cells, so it
        holds the same occupied volume as this map.
        """
        import coal

        return coal.makeOctree(self.full_resolution_centers, self._resolution)

    # -- queries --------------------------------------------------------------------------------
    def is_occupied(self, points: npt.ArrayLike) -> bool | npt.NDArray[np.bool_]:
        """Whether each point lies in an occupied full-resolution cell.

        Args:
            points: (3,) point or (n, 3) points [m].

        Returns:
            A bool for one point, a (n,) boolean array for several. Points outside the key range
            are free.

        Raises:
            OctreeError: bad shape or NaN.
        """
        array, single = _query_points(points, "is_occupied")
        keys = np.floor(array * (1.0 / self._resolution)).astype(np.int64) + _KEY_CENTER
        in_range = np.all((keys >= 0) & (keys < 2 * _KEY_CENTER), axis=1)
        keys = np.where(in_range[:, None], keys, 0)
        found = np.zeros(len(keys), dtype=bool)
        # a point is in an occupied cell when its ancestor at some leaf depth is that leaf
        for leaf_depth, leaf_index in self._leaf_index_by_depth.items():
            packed = _pack(keys >> (TREE_DEPTH - leaf_depth))
            position = np.minimum(np.searchsorted(leaf_index, packed), len(leaf_index) - 1)
            found |= leaf_index[position] == packed
        found &= in_range
        return bool(found[0]) if single else found

    @functools.cached_property
    def _leaf_index_by_depth(self) -> dict[int, IntArray]:
        """Per leaf depth, the sorted packed node indices of the occupied leaves of that depth."""
        return {
            int(d): np.sort(_pack(self._leaf_keys[self._leaf_depths == d] >> (TREE_DEPTH - int(d))))
            for d in np.unique(self._leaf_depths)
        }

    def cell_size(self, depth: int) -> float:
        """Side of a cell at ``depth`` [m]: ``resolution * 2**(16 - depth)``."""
        return self._resolution * float(1 << (TREE_DEPTH - _check_depth(depth)))

    def cells(
        self,
        depth: int,
        center: npt.ArrayLike | None = None,
        radius: float | None = None,
    ) -> Cells:
        """Occupied cells at ``depth``, optionally only those centred within a ball.

        Args:
            depth: octree depth 1..16 (cell side ``resolution * 2**(16 - depth)``).
            center: (3,) ball centre [m]; required with ``radius``.
            radius: keep only cells whose centre :math:`c` has :math:`\\|c - center\\| \\le
                radius` [m].

        Returns:
            The cells, sorted by key (x, then y, then z). The arrays are read-only.

        Raises:
            DepthError: depth outside 1..16.
            OctreeError: only one of ``center`` / ``radius`` given, bad shape or NaN.
        """
        level = _check_depth(depth)
        all_cells = self._cells_cache.get(level)
        if all_cells is None:
            count = self.cell_count(level)
            if count > MAX_CELLS:
                shallowest = int(self._leaf_depths.min())
                raise OctreeError(
                    f"{self._source}: cells({level}) would hold {count} cells, more than "
                    f"MAX_CELLS = {MAX_CELLS} (a pruned leaf at depth {shallowest} covers "
                    f"{8 ** max(level - shallowest, 0)} cells of depth {level}); query a "
                    "shallower depth"
                )
            indices = _node_indices_at_depth(self._leaf_keys, self._leaf_depths, level)
            centers = self._centers_of(indices, np.full(len(indices), level, dtype=np.int64))
            centers.setflags(write=False)
            all_cells = Cells(centers, self.cell_size(level), level)
            self._cells_cache[level] = all_cells
        if center is None and radius is None:
            return all_cells
        if center is None or radius is None:
            raise OctreeError("cells(): give both center and radius, or neither")
        point = _points_array(center, "cells(): center", OctreeError)
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise OctreeError(f"cells(): center must be a finite (3,) vector, got {center!r}")
        if not (is_real(radius) and np.isfinite(radius) and radius >= 0):
            raise OctreeError(f"cells(): radius must be a finite number >= 0, got {radius!r}")
        offsets = all_cells.centers - point
        inside = np.einsum("ij,ij->i", offsets, offsets) <= radius * radius
        selected = all_cells.centers[inside]
        selected.setflags(write=False)
        return Cells(selected, all_cells.size, level)

    def cell_count(self, depth: int) -> int:
        """Number of occupied cells at ``depth``, counted from the leaves without building them.

        Leaves are disjoint: a leaf at or below ``depth`` lies in one depth-``depth`` cell
        (shared with its siblings), a pruned leaf above it covers :math:`8^{depth - d}` cells.
        """
        level = _check_depth(depth)
        deep = self._leaf_depths >= level
        count = int(np.unique(_pack(self._leaf_keys[deep] >> (TREE_DEPTH - level))).size)
        shallow_depths, shallow_counts = np.unique(self._leaf_depths[~deep], return_counts=True)
        for leaf_depth, n in zip(shallow_depths, shallow_counts, strict=True):
            count += int(n) * 8 ** (level - int(leaf_depth))
        return count

    def encloses(self, points: npt.ArrayLike) -> bool | npt.NDArray[np.bool_]:
        """Whether each point is enclosed by occupied cells: every ray from it hits one.

        Maps of solids are surface maps (the inside of a closed surface is free in the map), so
        :meth:`is_occupied` misses a point deep inside a solid. Here OctoMap casts
        :data:`ENCLOSURE_DIRECTIONS` rays (``castRay``, unknown cells passed through) from the
        point, each up to the far side of the map's bounds; the point is enclosed when none
        escapes. A point on an occupied cell is enclosed.

        Args:
            points: (3,) point or (n, 3) points [m].

        Returns:
            A bool for one point, a (n,) boolean array for several.

        Raises:
            OctreeError: bad shape or NaN.
        """
        array, single = _query_points(points, "encloses")
        low, high = self.bounds
        tree = self._tree
        end = np.zeros(3)
        result = np.zeros(len(array), dtype=bool)
        for i, point in enumerate(array):
            if np.any(point < low) or np.any(point > high):
                continue  # outside the bounding box: some axis ray escapes
            max_range = float(np.linalg.norm(np.maximum(high - point, point - low))) + 1.0
            result[i] = all(
                tree.castRay(point, direction, end, True, max_range)  # type: ignore[attr-defined]
                for direction in _ENCLOSURE_RAYS
            )
        return bool(result[0]) if single else result

    def _centers_of(self, indices: IntArray, depths: IntArray) -> FloatArray:
        """Centres of nodes given per-axis indices at their depths (see module docstring)."""
        shift = TREE_DEPTH - depths[:, None]
        size = self._resolution * np.exp2(shift)
        return ((indices - (_KEY_CENTER >> shift)) + 0.5) * size

    def __repr__(self) -> str:
        return (
            f"OctreeMap(source={self._source!r}, resolution={self._resolution}, "
            f"occupied_leaves={self.num_occupied_leaves})"
        )
