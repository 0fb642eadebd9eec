"""The clearance judge's searches and broad phase give the answers of ``cKDTree`` and numpy.

:mod:`tpqp.clearance_kernels` searches the cell centres on a tree of its own: the cells of a
ball, the nearest cell and the nearest few must be those ``scipy``'s ``cKDTree`` returns (the
same squared distances to the bit), and :func:`cells_to_measure` must pick and order the cells
as the numpy broad phase did (exclusion balls, signed distances, lower bounds, the stable sort
in the tree's order). The kernels also agree with their plain-Python run
(``NUMBA_DISABLE_JIT=1``, a subprocess).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from clearance_reference import ReferenceQuery
from scipy.spatial import cKDTree

from tpqp import clearance_kernels as kernels
from tpqp.map_clearance import ClearanceQuery, _in_balls
from tpqp.octree import OctreeMap
from tpqp.scenes import get_scene

ROOT = Path(__file__).resolve().parents[1]


class Searched:
    """A map's cells as the kernels search them, next to a ``cKDTree`` over the same cells."""

    def __init__(self, centers: np.ndarray) -> None:
        self.centers = np.ascontiguousarray(centers, dtype=np.float64)
        self.tree = cKDTree(self.centers)
        self.index = kernels.cell_tree_order(self.centers)  # row -> cell
        self.cells = np.ascontiguousarray(self.centers[self.index])
        self.boxes = kernels.cell_box_levels(self.cells)
        ranks = np.empty(len(self.cells), dtype=np.int64)
        ranks[self.tree.indices] = np.arange(len(self.cells))
        self.ranks = ranks[self.index]


@pytest.fixture(scope="module")
def bop() -> Searched:
    return Searched(get_scene("bop").octree.full_resolution_centers)


@pytest.fixture(scope="module")
def small() -> Searched:
    """A few thousand cells of a 4 cm lattice: a plate and a block."""
    rng = np.random.default_rng(2)
    plate = np.column_stack([rng.uniform(-0.6, 0.6, (3000, 2)), np.full(3000, 0.3)])
    block = rng.uniform([0.3, 0.3, -0.4], [0.5, 0.5, -0.2], size=(2000, 3))
    octree = OctreeMap.from_points(np.concatenate([plate, block]), resolution=0.04)
    return Searched(octree.full_resolution_centers)


def probe_points(searched: Searched, rng: np.random.Generator, count: int) -> np.ndarray:
    """Points near, inside and far from the cells; some on the lattice itself and halfway
    between lattice points (equal distances to many cells)."""
    low, high = searched.centers.min(axis=0), searched.centers.max(axis=0)
    spread = rng.uniform(low - 1.5, high + 1.5, size=(count, 3))
    on_cells = searched.centers[rng.integers(len(searched.centers), size=count // 4)]
    step = float(np.min(np.diff(np.unique(searched.centers[:, 0]))))
    halfway = on_cells + step / 2.0
    return np.concatenate([spread, on_cells, halfway])


def test_the_tree_order_holds_every_cell_once_and_its_boxes_hold_their_cells(small: Searched):
    assert np.array_equal(np.sort(small.index), np.arange(len(small.centers)))
    lower, upper, starts = small.boxes
    fanout = kernels.CELL_BOX_FANOUT
    for box in range(starts[1]):
        cells = small.cells[fanout * box : fanout * (box + 1)]
        assert np.all(cells >= lower[box]) and np.all(cells <= upper[box])
    assert starts[-1] - starts[-2] <= fanout  # the top level is scanned box by box


@pytest.mark.parametrize("name", ["bop", "small"])
def test_ball_cells_are_those_of_ckdtree_in_its_order(name: str, request) -> None:
    searched: Searched = request.getfixturevalue(name)
    rng = np.random.default_rng(0)
    for point in probe_points(searched, rng, 60):
        for radius in (0.0, 0.04, rng.uniform(0.05, 0.6), rng.uniform(0.6, 2.5)):
            rows = kernels.ball_cells(searched.cells, *searched.boxes, point, radius)
            assert np.all(np.diff(rows) > 0)
            expected = searched.tree.query_ball_point(point, radius)
            # the same cells; listed by their rank in the tree, in cKDTree's order
            got = searched.index[rows][np.argsort(searched.ranks[rows])]
            assert got.tolist() == expected


@pytest.mark.parametrize("name", ["bop", "small"])
def test_nearest_distances_are_those_of_ckdtree_to_the_bit(name: str, request) -> None:
    searched: Searched = request.getfixturevalue(name)
    points = probe_points(searched, np.random.default_rng(1), 200)
    squared = kernels.nearest_squared_distances(searched.cells, *searched.boxes, points)
    expected, _ = searched.tree.query(points, k=1)
    assert np.array_equal(np.sqrt(squared), expected)
    for point in points[::7]:
        rows, few = kernels.nearest_cells(searched.cells, *searched.boxes, point, 17)
        distances, _ = searched.tree.query(point, k=17)
        assert np.array_equal(np.sqrt(few), distances)
        offsets = searched.cells[rows] - point
        assert np.array_equal(few, (offsets[:, 0] ** 2 + offsets[:, 1] ** 2) + offsets[:, 2] ** 2)


def brute_force_cells_to_measure(
    searched: Searched, excluded_cells: np.ndarray, center: np.ndarray, search: float,
    rotation: np.ndarray, translation: np.ndarray, kind: int, parameters: np.ndarray,
    radius: float, half_diagonal: float, bound: float,
) -> tuple[list[int], np.ndarray, float]:  # fmt: skip
    """The numpy broad phase of one geometry, as it was: ball cells in cKDTree's order, the
    exclusion, the bounds, the stable sort (cell indices, lower bounds, new bound)."""
    candidates = np.asarray(searched.tree.query_ball_point(center, search), dtype=np.intp)
    candidates = candidates[~excluded_cells[candidates]]
    if candidates.size == 0:
        return [], np.zeros(0), bound
    cell_centers = searched.centers[candidates]
    if kind != kernels.KIND_OTHER:
        distance = kernels.cell_signed_distances(
            cell_centers, rotation, translation, kind, parameters
        )
        lower = distance - half_diagonal
        bound = min(bound, float(distance.min()))
    else:
        lower = np.linalg.norm(cell_centers - center, axis=1) - radius - half_diagonal
    possible = np.flatnonzero(lower <= bound)
    possible = possible[np.argsort(lower[possible], kind="stable")]
    return candidates[possible].tolist(), lower[possible], bound


@pytest.mark.parametrize("seed", range(4))
def test_cells_to_measure_equals_the_numpy_broad_phase(small: Searched, seed: int) -> None:
    rng = np.random.default_rng(seed)
    half_diagonal = 0.04 * math.sqrt(3.0) / 2.0
    shapes = [
        (kernels.KIND_SPHERE, [0.1, 0.0, 0.0], 0.1),
        (kernels.KIND_BOX, [0.2, 0.05, 0.1], math.hypot(0.2, 0.05, 0.1)),
        (kernels.KIND_CYLINDER, [0.05, 0.3, 0.0], math.hypot(0.05, 0.3)),
        (kernels.KIND_CAPSULE, [0.04, 0.2, 0.0], 0.24),
        (kernels.KIND_OTHER, [0.0, 0.0, 0.0], 0.15),
    ]
    # balls on a cell centre with a radius of whole cells: centres on their very surface
    lattice_ball = (small.centers[rng.integers(len(small.centers))], 0.08)
    for _ in range(15):
        center = rng.uniform(-0.8, 0.8, 3)
        balls_list = [[], [lattice_ball], [lattice_ball, (center + rng.normal(0, 0.1, 3), 0.2)]]
        balls_list = balls_list[rng.integers(3)]
        balls = (
            np.array([c for c, _ in balls_list]).reshape(-1, 3),
            np.array([r for _, r in balls_list]),
        )
        excluded_cells = _in_balls(small.centers, balls)
        excluded_rows = excluded_cells[small.index]
        axis_aligned = rng.integers(2) == 0  # exact ties of the bounds
        rotation = np.eye(3) if axis_aligned else pin.rpy.rpyToMatrix(*rng.uniform(-3, 3, 3))
        for kind, parameters, radius in shapes:
            for bound in (0.05, 0.5, 1.5):
                search = radius + bound + half_diagonal
                arguments = (
                    center, search, np.ascontiguousarray(rotation), center, kind,
                    np.array(parameters), radius, half_diagonal, bound,
                )  # fmt: skip
                rows, lower, new_bound = kernels.cells_to_measure(
                    small.cells, *small.boxes, small.ranks, excluded_rows, *arguments
                )
                expected = brute_force_cells_to_measure(small, excluded_cells, *arguments)
                assert small.index[rows].tolist() == expected[0]
                np.testing.assert_array_equal(lower, expected[1])
                assert new_bound == expected[2]


def test_exclusion_mask_is_the_ball_test_on_every_cell() -> None:
    octree = get_scene("bop").octree
    query = ClearanceQuery(octree)
    centers = octree.full_resolution_centers
    # a ball on a cell centre whose radius is a whole number of cells, and one anywhere
    balls = (np.array([centers[1234], centers[99] + 0.01]), np.array([0.09, 0.3]))
    mask = query._excluded(balls)
    expected = _in_balls(centers, balls)[query._cell_index]
    assert np.array_equal(mask, expected) and expected.sum() > 10
    assert query._excluded((balls[0].copy(), balls[1].copy())) is mask  # built once


def lattice_placements(octree: OctreeMap, rng: np.random.Generator) -> list[tuple]:
    """Primitives centred on cell centres or halfway between them, axis aligned: equal
    distances everywhere (the ties of the nearest cells and of the bounds)."""
    centers = octree.full_resolution_centers
    placements = []
    for index, shape in enumerate(
        [
            coal.Sphere(0.05),
            coal.Box(0.2, 0.1, 0.3),
            coal.Cylinder(0.06, 0.3),
            coal.Capsule(0.03, 0.2),
        ]
    ):
        center = centers[rng.integers(len(centers))] + octree.resolution * rng.integers(-20, 20, 3)
        if index % 2:
            center = center + octree.resolution / 2.0
        placements.append((f"g{index}", shape, pin.SE3(np.eye(3), center)))
    return placements


@pytest.mark.parametrize("seed", range(3))
def test_query_on_the_lattice_equals_the_reference(seed: int) -> None:
    """Where distances tie (the nearest few cells are no unique set, bounds equal), the
    query still returns the reference's answer: cKDTree picks the nearest few then."""
    octree = get_scene("bop").octree
    query, reference = ClearanceQuery(octree), ReferenceQuery(octree)
    rng = np.random.default_rng(seed)
    for _ in range(6):
        placements = lattice_placements(octree, rng)
        exclude = [(octree.full_resolution_centers[rng.integers(1000)], 0.09)]
        for reach in (0.3, 2.0):
            got = query.query(placements, reach, exclude)
            expected = reference.query(placements, reach, exclude)
            assert got.distance == expected.distance and got.lower_bound == expected.lower_bound
            assert got.in_range == expected.in_range and got.geometry == expected.geometry
            np.testing.assert_array_equal(got.point_on_geometry, expected.point_on_geometry)
            np.testing.assert_array_equal(got.cell_center, expected.cell_center)


_KERNEL_SCRIPT = """
import json, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_clearance_kernels import Searched
from tpqp import clearance_kernels as kernels
from tpqp.jit import JIT_DISABLED
rng = np.random.default_rng(4)
centers = np.round(rng.uniform(-0.5, 0.5, size=(3000, 3)) / 0.04) * 0.04
searched = Searched(np.unique(centers, axis=0))
out = {{"jit_disabled": JIT_DISABLED, "index": searched.index.tolist(),
       "boxes": [array.tolist() for array in searched.boxes], "searches": []}}
points = rng.uniform(-1.0, 1.0, size=(20, 3))
out["nearest"] = kernels.nearest_squared_distances(searched.cells, *searched.boxes, points).tolist()
excluded = rng.uniform(size=len(searched.cells)) < 0.1
for point in points:
    rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    rows, squared = kernels.nearest_cells(searched.cells, *searched.boxes, point, 17)
    upper, unique = kernels.nearest_cells_bound(
        searched.cells, *searched.boxes, excluded, point, 16, rotation, point, 1,
        np.array([0.1, 0.2, 0.05]))
    measured = kernels.cells_to_measure(
        searched.cells, *searched.boxes, searched.ranks, excluded, point, 0.6, rotation, point,
        2, np.array([0.05, 0.2, 0.0]), 0.21, 0.035, 0.3)
    out["searches"].append([
        kernels.ball_cells(searched.cells, *searched.boxes, point, 0.4).tolist(),
        rows.tolist(), squared.tolist(), upper, bool(unique),
        measured[0].tolist(), measured[1].tolist(), measured[2]])
print(json.dumps(out))
"""


def _kernel_figures(disable_jit: bool) -> dict:
    environment = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    environment["NUMBA_DISABLE_JIT"] = "1" if disable_jit else "0"
    completed = subprocess.run(
        [sys.executable, "-c", _KERNEL_SCRIPT.format(tests=str(ROOT / "tests"))],
        capture_output=True,
        text=True,
        env=environment,
        timeout=600,
        check=True,
    )
    return json.loads(completed.stdout.strip().splitlines()[-1])


def test_search_kernels_agree_with_their_plain_python_run() -> None:
    compiled, plain = _kernel_figures(False), _kernel_figures(True)
    assert not compiled["jit_disabled"] and plain["jit_disabled"]
    # the tree, the searches and the picked cells are the same; the bounds agree to 1e-12
    assert compiled["index"] == plain["index"] and compiled["boxes"] == plain["boxes"]
    assert compiled["nearest"] == plain["nearest"]
    for got, expected in zip(compiled["searches"], plain["searches"], strict=True):
        ball, rows, squared, upper, unique, measured_rows, lower, bound = got
        assert [ball, rows, squared, unique, measured_rows] == [
            expected[0],
            expected[1],
            expected[2],
            expected[4],
            expected[5],
        ]
        assert upper == pytest.approx(expected[3], abs=1e-12)
        np.testing.assert_allclose(lower, expected[6], rtol=0, atol=1e-12)
        assert bound == pytest.approx(expected[7], abs=1e-12)
