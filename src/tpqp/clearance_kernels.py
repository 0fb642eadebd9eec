"""Compiled kernels of the clearance judge (:mod:`tpqp.map_clearance`): arrays in, arrays out.

The clearance monitor runs every step of a mission; what it spends outside Coal's exact
``distance`` was Python bookkeeping over a dozen small geometries (type checks, 3x3 products,
norms one geometry at a time). These kernels do that arithmetic over arrays:

- :func:`displacement_bound`: how far any point of the placed geometries moved between two
  placements (the motion bound that lets a step skip its query);
- :func:`cell_signed_distances`: the exact signed distance of cell centres to one primitive
  (sphere, box, cylinder, capsule), the bounds that order and prune the exact narrow phase;
- :func:`nearest_squared_distances`, :func:`nearest_cells`, :func:`ball_cells`: the neighbour
  searches over the cell centres, on a tree of bounding boxes (:data:`CELL_BOX_FANOUT` cells,
  then boxes, per box) over the centres in the order of ``scipy``'s ``cKDTree``;
- :func:`cells_to_measure`: one geometry's broad phase, from the cells in its ball to the cells
  the narrow phase measures, in order.

The searches give ``cKDTree``'s answers: a squared distance is summed as it sums it
(``(dx^2 + dy^2) + dz^2``), a box is pruned only when its own squared distance (the same sum
of the same rounded differences, never above any of its centres') is beyond the bound, and the
cells of a ball come in the tree's order, the order ``cKDTree.query_ball_point`` lists them in.

They keep the arithmetic of the numpy code they replace (same products, same order, the BLAS
``dot`` and ``@`` where numpy used them), so ``NUMBA_DISABLE_JIT=1`` runs the same source as
plain Python and the logged clearance values do not move. :mod:`tpqp.map_clearance` imports
this module on its first measurement only (numba's import is not paid by every tpqp process).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from tpqp.jit import kernel

__all__ = [
    "KIND_BOX",
    "KIND_CAPSULE",
    "KIND_CYLINDER",
    "KIND_OTHER",
    "KIND_SPHERE",
    "CELL_BOX_FANOUT",
    "ball_cells",
    "cell_signed_distances",
    "cells_to_measure",
    "displacement_bound",
    "cell_box_levels",
    "cell_tree_order",
    "nearest_cells",
    "nearest_cells_bound",
    "nearest_squared_distances",
]

FloatArray = npt.NDArray[np.float64]

# The primitive kinds of a tpqp.map_clearance.GeometryTable.
KIND_OTHER = -1
"""A geometry that is not a primitive (a mesh, a convex hull): bounded by its sphere only."""
KIND_SPHERE = 0
"""Parameters ``(radius, 0, 0)``."""
KIND_BOX = 1
"""Parameters: the three half sides."""
KIND_CYLINDER = 2
"""Parameters ``(radius, half length, 0)``, axis z."""
KIND_CAPSULE = 3
"""Parameters ``(radius, half length, 0)``, axis z."""

CELL_BOX_FANOUT = 16
"""Cells per box of the lowest level of the search tree, and boxes per box above it."""


@kernel
def displacement_bound(
    rotations: FloatArray,
    translations: FloatArray,
    rotations_before: FloatArray,
    translations_before: FloatArray,
    local_centers: FloatArray,
    radii: FloatArray,
) -> float:
    """Largest distance any point of ``g`` geometries moved between two placements [m].

    ``rotations``/``rotations_before`` (g, 3, 3), ``translations``/``translations_before``
    (g, 3), each geometry in the ball ``(local_centers[i], radii[i])`` of its own frame; see
    :func:`tpqp.map_clearance.placement_displacement` for the bound.
    """
    largest = 0.0
    for index in range(rotations.shape[0]):
        rotation = np.ascontiguousarray(rotations[index])
        rotation_before = np.ascontiguousarray(rotations_before[index])
        shift = (rotation - rotation_before) @ np.ascontiguousarray(local_centers[index])
        shift = shift + translations[index] - translations_before[index]
        product = rotation @ rotation_before.T
        cosine = (product[0, 0] + product[1, 1] + product[2, 2] - 1.0) / 2.0
        turn = 2.0 * math.sin(math.acos(min(1.0, max(-1.0, cosine))) / 2.0)
        moved = math.sqrt(np.dot(shift, shift)) + turn * radii[index]
        largest = max(largest, moved)
    return largest


@kernel
def cell_signed_distances(
    cell_centers: FloatArray,
    rotation: FloatArray,
    translation: FloatArray,
    kind: int,
    parameters: FloatArray,
) -> FloatArray:
    """Exact signed distance [m] of world points (n, 3) to one placed primitive (n,).

    The points are taken to the geometry frame (``(p - t) R``) and measured against the
    primitive ``kind`` with ``parameters`` (see the ``KIND_*`` constants); any other kind gets
    NaN (the caller bounds it by its sphere instead).
    """
    count = cell_centers.shape[0]
    points = np.ascontiguousarray(cell_centers - translation) @ np.ascontiguousarray(rotation)
    distances = np.empty(count)
    for row in range(count):
        x, y, z = points[row, 0], points[row, 1], points[row, 2]
        if kind == KIND_SPHERE:
            distances[row] = math.sqrt(x * x + y * y + z * z) - parameters[0]
        elif kind == KIND_BOX:
            ex = abs(x) - parameters[0]
            ey = abs(y) - parameters[1]
            ez = abs(z) - parameters[2]
            ox, oy, oz = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
            outside = math.sqrt(ox * ox + oy * oy + oz * oz)
            distances[row] = outside + min(max(ex, max(ey, ez)), 0.0)
        elif kind == KIND_CYLINDER:
            radial = np.hypot(x, y) - parameters[0]
            axial = abs(z) - parameters[1]
            outside = np.hypot(max(radial, 0.0), max(axial, 0.0))
            distances[row] = outside + min(max(radial, axial), 0.0)
        elif kind == KIND_CAPSULE:
            axial = z - min(max(z, -parameters[1]), parameters[1])
            distances[row] = math.sqrt(x * x + y * y + axial * axial) - parameters[0]
        else:
            distances[row] = math.nan
    return distances


@kernel
def cell_tree_order(cells: FloatArray) -> npt.NDArray[np.int64]:
    """An order of the cell centres (n, 3) in which every aligned run of
    :data:`CELL_BOX_FANOUT` ** j cells is a compact block: a k-d tree whose every cut (across
    the widest side of its cells, by a quickselect) falls on a multiple of the largest such
    run it holds. Loops only: ``np.partition`` takes 13 s to compile."""
    fanout = CELL_BOX_FANOUT
    count = cells.shape[0]
    order = np.arange(count)
    keys = np.empty(count)
    stack_start = np.empty(128, dtype=np.int64)
    stack_end = np.empty(128, dtype=np.int64)
    stack_start[0], stack_end[0] = 0, count
    size = 1
    while size > 0:
        size -= 1
        start, end = stack_start[size], stack_end[size]
        if end - start <= fanout:
            continue
        block = fanout
        while block * fanout < end - start:
            block *= fanout
        cut = start + block * (((end - start + block - 1) // block) // 2)
        widest, extent = 0, -1.0
        for axis in range(3):
            low, high = math.inf, -math.inf
            for index in range(start, end):
                value = cells[order[index], axis]
                low, high = min(low, value), max(high, value)
            if high - low > extent:
                widest, extent = axis, high - low
        for index in range(start, end):
            keys[index] = cells[order[index], widest]
        # quickselect: the cut - start smallest keys before the cut
        low, high = start, end - 1
        while low < high:
            pivot = keys[(low + high) // 2]
            left, right = low, high
            while left <= right:
                while keys[left] < pivot:
                    left += 1
                while keys[right] > pivot:
                    right -= 1
                if left <= right:
                    keys[left], keys[right] = keys[right], keys[left]
                    order[left], order[right] = order[right], order[left]
                    left += 1
                    right -= 1
            if cut <= right:
                high = right
            elif cut >= left:
                low = left
            else:
                break
        stack_start[size], stack_end[size] = start, cut
        stack_start[size + 1], stack_end[size + 1] = cut, end
        size += 2
    return order


@kernel
def cell_box_levels(cells: FloatArray) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """The search tree over ``cells`` (n, 3), the centres in tree order: the bounding box of
    each run of :data:`CELL_BOX_FANOUT` cells, then of each run of that many boxes, up to a
    level of at most that many boxes.

    Returns the lower and upper corners (b, 3) of every box, level after level, and
    ``level_starts`` (levels + 1,): the boxes of level ``l`` are rows
    ``level_starts[l]:level_starts[l + 1]``; box ``j`` of level 0 holds cells
    ``fanout * j`` to ``fanout * (j + 1)``, box ``j`` of level ``l`` the boxes
    ``fanout * j`` to ``fanout * (j + 1)`` of level ``l - 1``.
    """
    fanout = CELL_BOX_FANOUT
    counts = [(cells.shape[0] + fanout - 1) // fanout]
    while counts[-1] > fanout:
        counts.append((counts[-1] + fanout - 1) // fanout)
    level_starts = np.zeros(len(counts) + 1, dtype=np.int64)
    for level in range(len(counts)):
        level_starts[level + 1] = level_starts[level] + counts[level]
    lower = np.empty((level_starts[-1], 3))
    upper = np.empty((level_starts[-1], 3))
    for level in range(len(counts)):
        if level == 0:
            children_lower, children_upper = cells, cells
        else:
            children_lower = lower[level_starts[level - 1] : level_starts[level]]
            children_upper = upper[level_starts[level - 1] : level_starts[level]]
        for box in range(counts[level]):
            row = level_starts[level] + box
            last = min(fanout * (box + 1), children_lower.shape[0])
            for axis in range(3):
                lower[row, axis] = children_lower[fanout * box : last, axis].min()
                upper[row, axis] = children_upper[fanout * box : last, axis].max()
    return lower, upper, level_starts


@kernel
def _squared_distance(cells: FloatArray, row: int, point: FloatArray) -> float:
    """Squared distance of cell ``row`` to ``point``, summed as ``cKDTree`` sums it."""
    dx = cells[row, 0] - point[0]
    dy = cells[row, 1] - point[1]
    dz = cells[row, 2] - point[2]
    return (dx * dx + dy * dy) + dz * dz


@kernel
def _box_squared_distance(
    box_lower: FloatArray, box_upper: FloatArray, row: int, point: FloatArray
) -> float:
    """Squared distance of ``point`` to box ``row``: at most the :func:`_squared_distance` of
    any centre in the box (each rounded difference is at most the centre's, and so each sum)."""
    total = 0.0
    for axis in range(3):
        if point[axis] < box_lower[row, axis]:
            gap = box_lower[row, axis] - point[axis]
        elif point[axis] > box_upper[row, axis]:
            gap = point[axis] - box_upper[row, axis]
        else:
            gap = 0.0
        total = total + gap * gap
    return total


@kernel
def nearest_cells(
    cells: FloatArray,
    box_lower: FloatArray,
    box_upper: FloatArray,
    level_starts: npt.NDArray[np.int64],
    point: FloatArray,
    count: int,
) -> tuple[npt.NDArray[np.int64], FloatArray]:
    """The ``count`` cells nearest to ``point`` (tree rows, nearest first) and their squared
    distances (``count`` <= the number of cells).

    Equal distances come in no particular order: a caller that needs a unique set asks for one
    more cell and checks that the last two distances differ.
    """
    fanout = CELL_BOX_FANOUT
    levels = level_starts.shape[0] - 1
    rows = np.full(count, -1, dtype=np.int64)
    squared = np.full(count, np.inf)
    stack_level = np.empty(levels * fanout + fanout, dtype=np.int64)
    stack_node = np.empty(levels * fanout + fanout, dtype=np.int64)
    stack_distance = np.empty(levels * fanout + fanout)
    child_distance = np.empty(fanout)
    child_order = np.empty(fanout, dtype=np.int64)
    size = 0
    level, first, last = levels - 1, 0, level_starts[levels] - level_starts[levels - 1]
    while True:
        if level >= 0:  # push the children [first, last) of level `level`, nearest on top
            children = last - first
            for index in range(children):
                child_distance[index] = _box_squared_distance(
                    box_lower, box_upper, level_starts[level] + first + index, point
                )
                child_order[index] = index
                slot = index  # insertion sort, farthest first
                while slot > 0 and (
                    child_distance[child_order[slot - 1]] < child_distance[child_order[slot]]
                ):
                    child_order[slot - 1], child_order[slot] = (
                        child_order[slot], child_order[slot - 1],
                    )  # fmt: skip
                    slot -= 1
            for index in range(children):
                child = child_order[index]
                if child_distance[child] <= squared[count - 1]:
                    stack_level[size] = level
                    stack_node[size] = first + child
                    stack_distance[size] = child_distance[child]
                    size += 1
        if size == 0:
            break
        size -= 1
        if stack_distance[size] > squared[count - 1]:
            level = -1
            continue
        level, node = stack_level[size], stack_node[size]
        if level == 0:
            for row in range(fanout * node, min(fanout * (node + 1), cells.shape[0])):
                distance = _squared_distance(cells, row, point)
                if distance < squared[count - 1]:
                    slot = count - 1
                    while slot > 0 and squared[slot - 1] > distance:
                        squared[slot] = squared[slot - 1]
                        rows[slot] = rows[slot - 1]
                        slot -= 1
                    squared[slot] = distance
                    rows[slot] = row
            level = -1
        else:
            first = fanout * node
            last = min(fanout * (node + 1), level_starts[level] - level_starts[level - 1])
            level -= 1
    return rows, squared


@kernel
def nearest_squared_distances(
    cells: FloatArray,
    box_lower: FloatArray,
    box_upper: FloatArray,
    level_starts: npt.NDArray[np.int64],
    points: FloatArray,
) -> FloatArray:
    """Squared distance of each of ``points`` (g, 3) to its nearest cell (g,): the square of
    what ``cKDTree.query(points, k=1)`` returns, to the bit."""
    squared = np.empty(points.shape[0])
    for index in range(points.shape[0]):
        point = np.ascontiguousarray(points[index])
        squared[index] = nearest_cells(cells, box_lower, box_upper, level_starts, point, 1)[1][0]
    return squared


@kernel
def ball_cells(
    cells: FloatArray,
    box_lower: FloatArray,
    box_upper: FloatArray,
    level_starts: npt.NDArray[np.int64],
    point: FloatArray,
    radius: float,
) -> npt.NDArray[np.int64]:
    """Tree rows of the cells within ``radius`` of ``point``, in increasing order (the order of
    ``cKDTree.query_ball_point``): the cells whose squared distance is at most ``radius**2``."""
    fanout = CELL_BOX_FANOUT
    levels = level_starts.shape[0] - 1
    limit = radius * radius
    stack_level = np.empty(levels * fanout + fanout, dtype=np.int64)
    stack_node = np.empty(levels * fanout + fanout, dtype=np.int64)
    found = np.empty(1024, dtype=np.int64)
    count = 0
    size = 0
    for node in range(level_starts[levels] - level_starts[levels - 1] - 1, -1, -1):
        stack_level[size] = levels - 1
        stack_node[size] = node
        size += 1
    while size > 0:
        size -= 1
        level, node = stack_level[size], stack_node[size]
        if _box_squared_distance(box_lower, box_upper, level_starts[level] + node, point) > limit:
            continue
        if level == 0:
            for row in range(fanout * node, min(fanout * (node + 1), cells.shape[0])):
                if _squared_distance(cells, row, point) <= limit:
                    if count == found.shape[0]:
                        grown = np.empty(2 * count, dtype=np.int64)
                        grown[:count] = found
                        found = grown
                    found[count] = row
                    count += 1
        else:
            last = min(fanout * (node + 1), level_starts[level] - level_starts[level - 1])
            for child in range(last - 1, fanout * node - 1, -1):
                stack_level[size] = level - 1
                stack_node[size] = child
                size += 1
    return found[:count].copy()


_RELEVANCE_MARGIN = 1e-9
"""[m] Slack of :func:`cells_to_measure`'s test of the cells that can matter."""


@kernel
def _primitive_gap_bound(
    cells: FloatArray,
    row: int,
    rotation: FloatArray,
    translation: FloatArray,
    kind: int,
    parameters: FloatArray,
) -> float:
    """A lower bound of the signed distance of cell ``row``'s centre to a primitive (within
    rounding): its largest excess along the primitive's axes (box, cylinder), or the distance
    itself (sphere, capsule); cheaper than :func:`cell_signed_distances`."""
    dx = cells[row, 0] - translation[0]
    dy = cells[row, 1] - translation[1]
    dz = cells[row, 2] - translation[2]
    x = dx * rotation[0, 0] + dy * rotation[1, 0] + dz * rotation[2, 0]
    y = dx * rotation[0, 1] + dy * rotation[1, 1] + dz * rotation[2, 1]
    z = dx * rotation[0, 2] + dy * rotation[1, 2] + dz * rotation[2, 2]
    if kind == KIND_SPHERE:
        return math.sqrt(x * x + y * y + z * z) - parameters[0]
    if kind == KIND_BOX:
        return max(abs(x) - parameters[0], max(abs(y) - parameters[1], abs(z) - parameters[2]))
    if kind == KIND_CYLINDER:
        return max(math.sqrt(x * x + y * y) - parameters[0], abs(z) - parameters[1])
    axial = z - min(max(z, -parameters[1]), parameters[1])  # capsule
    return math.sqrt(x * x + y * y + axial * axial) - parameters[0]


@kernel
def cells_to_measure(
    cells: FloatArray,
    box_lower: FloatArray,
    box_upper: FloatArray,
    level_starts: npt.NDArray[np.int64],
    ranks: npt.NDArray[np.int64],
    excluded: npt.NDArray[np.bool_],
    center: FloatArray,
    search: float,
    rotation: FloatArray,
    translation: FloatArray,
    kind: int,
    parameters: FloatArray,
    radius: float,
    half_diagonal: float,
    bound: float,
) -> tuple[npt.NDArray[np.int64], FloatArray, float]:
    """One geometry's broad phase: the cells its exact narrow phase measures, in order.

    The cells within ``search`` of its bounding-sphere centre ``center`` (:func:`ball_cells`)
    that are not ``excluded`` (a mask over the tree rows), and for a primitive not farther than
    ``bound + half_diagonal`` from it (:func:`_primitive_gap_bound`: the others can neither
    lower ``bound`` nor be measured), get a lower bound of their distance to the geometry: for
    a primitive ``kind``, the signed distance of their centre (:func:`cell_signed_distances`)
    less ``half_diagonal``, and ``bound`` (an upper bound of the clearance) falls to the
    smallest signed distance; else their centre's distance to the bounding sphere
    (``radius``) less ``half_diagonal``. The cells whose lower bound is at most
    ``bound`` are returned by increasing lower bound, equal bounds by increasing ``ranks``
    (the order ``cKDTree.query_ball_point`` lists the cells in), with those bounds and the new
    ``bound``.
    """
    rows = ball_cells(cells, box_lower, box_upper, level_starts, center, search)
    primitive = kind != KIND_OTHER
    # a cell whose centre is farther than this from the primitive is in no answer: it cannot
    # lower `bound` nor be measured (the margin is far above any rounding of the distances)
    relevant = bound + half_diagonal + _RELEVANCE_MARGIN
    kept = 0
    for index in range(rows.shape[0]):
        row = rows[index]
        if excluded[row]:
            continue
        if (
            primitive
            and _primitive_gap_bound(cells, row, rotation, translation, kind, parameters) > relevant
        ):
            continue
        rows[kept] = row
        kept += 1
    rows = rows[:kept]
    if kept == 0:
        return rows, np.empty(0), bound
    centers = np.empty((kept, 3))
    for index in range(kept):
        centers[index] = cells[rows[index]]
    if primitive:
        point_distance = cell_signed_distances(centers, rotation, translation, kind, parameters)
        lower = point_distance - half_diagonal
        bound = min(bound, point_distance.min())
    else:
        gap = np.empty(kept)
        for index in range(kept):
            gap[index] = math.sqrt(_squared_distance(centers, index, center)) - radius
        lower = gap - half_diagonal
    possible = np.flatnonzero(lower <= bound)
    possible = possible[np.argsort(ranks[rows[possible]])]
    order = possible[np.argsort(lower[possible], kind="mergesort")]
    return rows[order], lower[order], bound


@kernel
def nearest_cells_bound(
    cells: FloatArray,
    box_lower: FloatArray,
    box_upper: FloatArray,
    level_starts: npt.NDArray[np.int64],
    excluded: npt.NDArray[np.bool_],
    point: FloatArray,
    count: int,
    rotation: FloatArray,
    translation: FloatArray,
    kind: int,
    parameters: FloatArray,
) -> tuple[float, bool]:
    """An upper bound of a primitive's clearance from the ``count`` cells nearest ``point``.

    Returns the smallest signed distance (:func:`cell_signed_distances`) of the primitive to
    the centres of those cells that are not ``excluded`` (inf when all are), and whether those
    cells are the only ``count`` nearest (False when the next cell is as near as the last:
    another search may pick another set). Needs more than ``count`` cells.
    """
    rows, squared = nearest_cells(cells, box_lower, box_upper, level_starts, point, count + 1)
    unique = squared[count - 1] < squared[count]
    kept = 0
    for index in range(count):
        if not excluded[rows[index]]:
            kept += 1
    if kept == 0:
        return math.inf, unique
    centers = np.empty((kept, 3))
    kept = 0
    for index in range(count):
        if not excluded[rows[index]]:
            centers[kept] = cells[rows[index]]
            kept += 1
    distances = cell_signed_distances(centers, rotation, translation, kind, parameters)
    return distances.min(), unique
