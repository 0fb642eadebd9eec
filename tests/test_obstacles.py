"""Tests of tpqp.obstacle_sets, tpqp.proximity and tpqp.map_clearance (through tpqp.obstacles):
brute force (numpy over all cells) and Coal primitive distances."""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin
import pytest

import tpqp.map_clearance as map_clearance_module
from tpqp.errors import OctreeError
from tpqp.obstacles import (
    Clearance,
    ClearanceQuery,
    ObstacleError,
    ObstacleSet,
    Proximity,
    ProximityQuery,
    clearance,
)
from tpqp.octree import OctreeMap
from tpqp.scenes.bop import bop_layout, bop_structure

KINDS = ("spheres", "boxes")


def random_obstacles(seed: int, kind: str, count: int = 150, cell: float = 0.12) -> ObstacleSet:
    """Cells on a grid (distinct centres) in a 2 m cube."""
    rng = np.random.default_rng(seed)
    grid = rng.choice(16**3, size=count, replace=False)
    indices = np.column_stack(np.unravel_index(grid, (16, 16, 16)))
    return ObstacleSet((indices + 0.5) * cell - 1.0, cell, kind)  # type: ignore[arg-type]


def coal_pair(radius: float, center: np.ndarray, obstacles: ObstacleSet, index: int):
    """Signed distance and nearest points from Coal (primitive shapes, penetration included)."""
    if obstacles.kind == "spheres":
        shape = coal.Sphere(obstacles.radius)
    else:
        shape = coal.Box(obstacles.cell_size, obstacles.cell_size, obstacles.cell_size)
    sphere_placement = coal.Transform3s()
    sphere_placement.setTranslation(center)
    obstacle_placement = coal.Transform3s()
    obstacle_placement.setTranslation(obstacles.centers[index])
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    result = coal.DistanceResult()
    distance = coal.distance(
        coal.Sphere(radius), sphere_placement, shape, obstacle_placement, request, result
    )
    return distance, result.getNearestPoint1(), result.getNearestPoint2()


def brute_force_distances(
    centers: np.ndarray, radii: np.ndarray, obstacles: ObstacleSet
) -> np.ndarray:
    """(s, k) signed distances, numpy over every obstacle (independent formula)."""
    offset = centers[:, None, :] - obstacles.centers[None, :, :]
    if obstacles.kind == "spheres":
        return np.linalg.norm(offset, axis=2) - obstacles.radius - radii[:, None]
    half = obstacles.half_size
    outside = np.linalg.norm(np.maximum(np.abs(offset) - half, 0.0), axis=2)
    inside_depth = np.min(half - np.abs(offset), axis=2)  # > 0 inside
    point = np.where(outside > 0.0, outside, -np.maximum(inside_depth, 0.0))
    return point - radii[:, None]


def random_spheres(seed: int, count: int = 11) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(100 + seed)
    return rng.uniform(-1.2, 1.2, size=(count, 3)), rng.uniform(0.03, 0.4, size=count)


# -- obstacle sets -----------------------------------------------------------------------------
def test_obstacle_set_radius_and_masks() -> None:
    obstacles = random_obstacles(0, "spheres", count=20, cell=0.96)
    assert obstacles.radius == pytest.approx(0.96 * math.sqrt(3) / 2)
    assert obstacles.half_size == pytest.approx(0.48)
    mask = np.zeros(20, dtype=bool)
    mask[[2, 5, 7]] = True
    np.testing.assert_array_equal(obstacles.select(mask).centers, obstacles.centers[[2, 5, 7]])
    assert len(obstacles.without(mask)) == 17
    assert not np.any(np.all(obstacles.without(mask).centers == obstacles.centers[5], axis=1))
    inside = obstacles.centered_in(obstacles.centers[3], 1e-9)
    assert np.flatnonzero(inside).tolist() == [3]
    with pytest.raises(ValueError):
        obstacles.centers[0, 0] = 3.0


def test_obstacle_set_from_cells() -> None:
    octree_map = OctreeMap.from_points(np.array([[0.01, 0.01, 0.01], [0.5, 0.5, 0.5]]), 0.1)
    cells = octree_map.cells(15)
    obstacles = ObstacleSet.from_cells(cells, kind="boxes")
    assert obstacles.kind == "boxes"
    assert obstacles.cell_size == pytest.approx(0.2)
    np.testing.assert_array_equal(obstacles.centers, cells.centers)


def test_empty_obstacle_set_is_allowed() -> None:
    empty = ObstacleSet(np.zeros((0, 3)), 0.12)
    assert len(empty) == 0
    proximity = ProximityQuery(empty).query(np.zeros((3, 3)), np.full(3, 0.2))
    assert isinstance(proximity, Proximity)
    assert proximity.num_pairs == 0
    assert proximity.point_on_sphere.shape == (0, 3)


@pytest.mark.parametrize(
    ("arguments", "match"),
    [
        ((np.zeros((2, 2)), 0.1), "\\(k, 3\\)"),
        ((np.array([[0.0, np.nan, 0.0]]), 0.1), "NaN"),
        ((np.zeros((2, 3)), 0.0), "cell size"),
        ((np.zeros((2, 3)), 0.1, "cubes"), "unknown obstacle kind"),
    ],
)
def test_bad_obstacle_sets(arguments: tuple, match: str) -> None:
    with pytest.raises(ObstacleError, match=match):
        ObstacleSet(*arguments)


def test_bad_masks() -> None:
    obstacles = random_obstacles(0, "spheres", count=5)
    with pytest.raises(ObstacleError, match="boolean"):
        obstacles.select(np.array([0, 1]))
    with pytest.raises(ObstacleError, match="shape"):
        obstacles.without(np.ones(4, dtype=bool))


# -- proximity queries --------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("max_per_sphere", [1, 3, 8, 1000])
def test_proximity_matches_brute_force(kind: str, seed: int, max_per_sphere: int) -> None:
    obstacles = random_obstacles(seed, kind)
    centers, radii = random_spheres(seed)
    activation = 0.4
    proximity = ProximityQuery(obstacles, activation, max_per_sphere).query(centers, radii)
    everything = brute_force_distances(centers, radii, obstacles)
    for sphere in range(len(centers)):
        expected = np.sort(everything[sphere][everything[sphere] <= activation])
        expected = expected[:max_per_sphere]
        mine = proximity.sphere_index == sphere
        assert np.count_nonzero(mine) == len(expected)
        # the nearest ones are kept, sorted
        np.testing.assert_allclose(proximity.distance[mine], expected, atol=1e-12)
        np.testing.assert_allclose(
            proximity.distance[mine],
            everything[sphere, proximity.obstacle_index[mine]],
            atol=1e-12,
        )
    assert np.all(np.diff(proximity.sphere_index) >= 0)
    if max_per_sphere == 1000:  # penetrating pairs are part of the random sample
        assert np.any(proximity.distance < 0.0)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(4))
def test_proximity_fields_match_coal(kind: str, seed: int) -> None:
    obstacles = random_obstacles(seed, kind, count=60, cell=0.24)
    centers, radii = random_spheres(seed, count=6)
    proximity = ProximityQuery(obstacles, 0.3, 50).query(centers, radii)
    assert proximity.num_pairs > 0

    for pair in range(proximity.num_pairs):
        sphere = proximity.sphere_index[pair]
        obstacle = proximity.obstacle_index[pair]
        distance, on_sphere, on_obstacle = coal_pair(
            radii[sphere], centers[sphere], obstacles, obstacle
        )
        assert proximity.distance[pair] == pytest.approx(distance, abs=1e-7)
        offset = centers[sphere] - obstacles.centers[obstacle]
        assert proximity.center_distance[pair] == pytest.approx(np.linalg.norm(offset))
        assert np.linalg.norm(proximity.normal[pair]) == pytest.approx(1.0)
        assert proximity.threshold[pair] == pytest.approx(
            proximity.center_distance[pair] - proximity.distance[pair]
        )
        if kind == "spheres":
            assert proximity.threshold[pair] == pytest.approx(obstacles.radius + radii[sphere])
        # nearest points: on the surfaces, distance apart, along the normal
        gap = proximity.point_on_sphere[pair] - proximity.point_on_obstacle[pair]
        np.testing.assert_allclose(
            gap, proximity.distance[pair] * proximity.normal[pair], atol=1e-9
        )
        assert np.linalg.norm(proximity.point_on_sphere[pair] - centers[sphere]) == pytest.approx(
            radii[sphere]
        )
        if distance > 1e-6:  # Coal's witness points are unique when apart
            np.testing.assert_allclose(proximity.point_on_sphere[pair], on_sphere, atol=1e-6)
            np.testing.assert_allclose(proximity.point_on_obstacle[pair], on_obstacle, atol=1e-6)
        else:
            assert distance <= 1e-6


@pytest.mark.parametrize("kind", KINDS)
def test_penetration_cases_match_coal(kind: str) -> None:
    obstacles = ObstacleSet(np.array([[0.0, 0.0, 0.0]]), 0.5, kind)  # type: ignore[arg-type]
    rng = np.random.default_rng(7)
    centers = rng.uniform(-0.3, 0.3, size=(40, 3))  # most centres inside the cell
    radii = rng.uniform(0.05, 0.3, size=40)
    proximity = ProximityQuery(obstacles, 0.1, 1).query(centers, radii)
    assert proximity.num_pairs == 40
    for pair in range(40):
        distance, _, _ = coal_pair(radii[pair], centers[pair], obstacles, 0)
        assert distance < 0.0
        assert proximity.distance[pair] == pytest.approx(distance, abs=1e-7)
    if kind == "boxes":  # inside the box the closest point lies on the nearest face
        on_face = np.max(np.abs(proximity.point_on_obstacle), axis=1)
        np.testing.assert_allclose(on_face, 0.25, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_normal_is_the_distance_gradient(kind: str) -> None:
    obstacles = random_obstacles(3, kind, count=80, cell=0.24)
    centers, radii = random_spheres(3, count=8)
    query = ProximityQuery(obstacles, 0.5, 100)
    proximity = query.query(centers, radii)
    step = 1e-6
    for pair in range(proximity.num_pairs):
        sphere = proximity.sphere_index[pair]
        obstacle = proximity.obstacle_index[pair]
        gradient = np.zeros(3)
        for axis in range(3):
            delta = np.zeros(3)
            delta[axis] = step
            plus = brute_force_distances(
                (centers[sphere] + delta)[None], radii[sphere : sphere + 1], obstacles
            )[0, obstacle]
            minus = brute_force_distances(
                (centers[sphere] - delta)[None], radii[sphere : sphere + 1], obstacles
            )[0, obstacle]
            gradient[axis] = (plus - minus) / (2 * step)
        np.testing.assert_allclose(proximity.normal[pair], gradient, atol=1e-5)


def test_degenerate_sphere_at_obstacle_centre() -> None:
    obstacles = ObstacleSet(np.array([[1.0, 2.0, 3.0]]), 0.2)
    proximity = ProximityQuery(obstacles).query(np.array([[1.0, 2.0, 3.0]]), np.array([0.1]))
    np.testing.assert_allclose(proximity.normal, [[0.0, 0.0, -1.0]])
    assert proximity.distance[0] == pytest.approx(-obstacles.radius - 0.1)


def test_flat_wall_of_boxes_matches_brute_force() -> None:
    """Flat wall of boxes and a large activation (hundreds of cells within it, many at equal
    distances): the nearest six per sphere are exactly the brute-force ones, ties broken by
    obstacle index."""
    wall = np.stack(np.meshgrid(np.arange(40), np.arange(40), indexing="ij"), -1).reshape(-1, 2)
    centers = np.column_stack([(wall + 0.5) * 0.12 - 2.4, np.zeros(len(wall))])
    obstacles = ObstacleSet(centers, 0.12, "boxes")
    query = ProximityQuery(obstacles, 2.0, 6)
    spheres = np.array([[0.03, -0.01, 1.5], [0.3, 0.2, 0.9], [0.0, 0.0, 0.2]])
    radii = np.array([0.2, 0.3, 0.1])
    proximity = query.query(spheres, radii)
    everything = brute_force_distances(spheres, radii, obstacles)
    for sphere in range(3):
        row = everything[sphere]
        candidates = np.flatnonzero(row <= 2.0)
        expected = candidates[np.lexsort((candidates, row[candidates]))][:6]
        mine = proximity.sphere_index == sphere
        np.testing.assert_array_equal(proximity.obstacle_index[mine], expected)
        np.testing.assert_allclose(proximity.distance[mine], row[expected], atol=1e-12)


def test_proximity_on_the_bop_mode_1_and_mode_2() -> None:
    bop = bop_structure()
    layout = bop_layout()
    mode1 = ObstacleSet.from_cells(bop.cells(11))
    vehicle = layout.intervention_position("valve2")
    mode2 = ObstacleSet.from_cells(bop.cells(14, center=layout.handle_tip("valve2"), radius=2.0))
    for obstacles, count, radius in ((mode1, 3, 0.7), (mode2, 11, 0.25)):
        centers = vehicle + np.random.default_rng(count).uniform(-0.8, 0.8, size=(count, 3))
        radii = np.full(count, radius)
        proximity = ProximityQuery(obstacles, 0.5, 8).query(centers, radii)
        everything = brute_force_distances(centers, radii, obstacles)
        expected = sum(min(8, int(np.count_nonzero(row <= 0.5))) for row in everything)
        assert proximity.num_pairs == expected
        assert np.bincount(proximity.sphere_index, minlength=count).max() <= 8


@pytest.mark.parametrize(
    ("centers", "radii", "match"),
    [
        (np.zeros((2, 2)), np.ones(2), "\\(s, 3\\)"),
        (np.zeros((2, 3)), np.ones(3), "\\(s,\\)"),
        (np.array([[0.0, 0.0, np.nan]]), np.ones(1), "NaN"),
        (np.zeros((1, 3)), np.zeros(1), "> 0"),
    ],
)
def test_bad_query_input(centers: np.ndarray, radii: np.ndarray, match: str) -> None:
    query = ProximityQuery(random_obstacles(0, "spheres", count=10))
    with pytest.raises(ObstacleError, match=match):
        query.query(centers, radii)


@pytest.mark.parametrize(
    ("keywords", "match"),
    [
        ({"activation_distance": -0.1}, "activation"),
        ({"max_per_sphere": 0}, "max_per_sphere"),
        ({"max_per_sphere": 2.5}, "integer"),
    ],
)
def test_bad_query_parameters(keywords: dict, match: str) -> None:
    with pytest.raises(ObstacleError, match=match):
        ProximityQuery(random_obstacles(0, "spheres", count=10), **keywords)


# -- clearance ----------------------------------------------------------------------------------
ROBOT_LIKE_SHAPES = (
    coal.Cylinder(0.154, 1.54),
    coal.Cylinder(0.154, 1.5),
    coal.Box(0.1, 0.8, 0.5),
    coal.Sphere(0.05),
    coal.Cylinder(0.05, 0.2),
    coal.Box(0.08, 0.08, 0.2),
    coal.Capsule(0.02, 0.1),
)


def brute_force_clearance(octree_map: OctreeMap, placements: list, near: float = np.inf) -> float:
    """coal.distance of each shape against every occupied cell box (within ``near`` of it)."""
    resolution = octree_map.resolution
    box = coal.Box(resolution, resolution, resolution)
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    centers = octree_map.full_resolution_centers
    best = np.inf
    for _, geometry, placement in placements:
        transform = coal.Transform3s(placement.rotation, placement.translation)
        geometry.computeLocalAABB()
        reach = geometry.aabb_radius + np.linalg.norm(geometry.aabb_center) + near
        rows = np.flatnonzero(np.linalg.norm(centers - placement.translation, axis=1) <= reach)
        for row in rows:
            cell = coal.Transform3s()
            cell.setTranslation(centers[row])
            best = min(
                best,
                coal.distance(geometry, transform, box, cell, request, coal.DistanceResult()),
            )
    return best


@pytest.fixture(scope="module")
def small_map() -> OctreeMap:
    """A few thousand cells: a plate, a pipe and a block (brute force over all of them)."""
    rng = np.random.default_rng(11)
    plate = np.column_stack(
        [
            rng.uniform(-0.6, 0.6, 6000),
            rng.uniform(-0.6, 0.6, 6000),
            0.3 + 0 * rng.uniform(size=6000),
        ]
    )
    angle = rng.uniform(0, 2 * np.pi, 4000)
    pipe = np.column_stack(
        [0.15 * np.cos(angle), rng.uniform(-0.6, 0.6, 4000), 0.15 * np.sin(angle)]
    )
    block = rng.uniform([0.3, 0.3, -0.4], [0.5, 0.5, -0.2], size=(3000, 3))
    return OctreeMap.from_points(np.concatenate([plate, pipe, block]), resolution=0.04)


def random_placements(rng: np.random.Generator, spread: float, center: np.ndarray) -> list:
    return [
        (
            f"shape{index}",
            shape,
            pin.SE3(
                pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)),
                center + rng.uniform(-spread, spread, 3),
            ),
        )  # fmt: skip
        for index, shape in enumerate(ROBOT_LIKE_SHAPES)
    ]


@pytest.mark.parametrize("seed", range(8))
def test_clearance_matches_brute_force_small_map(small_map: OctreeMap, seed: int) -> None:
    rng = np.random.default_rng(seed)
    placements = random_placements(rng, 0.8, np.zeros(3))
    result = clearance(small_map, placements, max_distance=2.0)
    expected = brute_force_clearance(small_map, placements)
    assert result.in_range
    assert result.distance == pytest.approx(expected, abs=1e-9)
    # the reported pair is consistent
    names = [name for name, _, _ in placements]
    assert result.geometry in names
    assert np.all(np.abs(result.point_on_map - result.cell_center) <= 0.02 + 1e-9)


@pytest.mark.parametrize("seed", range(8))
def test_clearance_with_a_cap_matches_brute_force(small_map: OctreeMap, seed: int) -> None:
    """A cap <= 1 m takes the path that orders geometries by their nearest-cell bound."""
    rng = np.random.default_rng(100 + seed)
    placements = random_placements(rng, 1.0, np.zeros(3))
    expected = brute_force_clearance(small_map, placements)
    result = clearance(small_map, placements, max_distance=0.5)
    assert result.distance == pytest.approx(min(expected, 0.5), abs=1e-9)
    assert result.in_range == (expected <= 0.5)


def test_clearance_penetration_is_negative(small_map: OctreeMap) -> None:
    cell = small_map.full_resolution_centers[100]
    placements = [("ball", coal.Sphere(0.05), pin.SE3(np.eye(3), cell + 0.005))]
    result = clearance(small_map, placements)
    assert result.distance < 0.0
    assert result.distance == pytest.approx(brute_force_clearance(small_map, placements), abs=1e-9)


def test_clearance_far_away_is_a_lower_bound(small_map: OctreeMap) -> None:
    placements = [("ball", coal.Sphere(0.1), pin.SE3(np.eye(3), np.array([5.0, 5.0, 5.0])))]
    result = clearance(small_map, placements, max_distance=0.5)
    assert isinstance(result, Clearance)
    assert not result.in_range
    assert result.distance == 0.5
    assert result.geometry is None
    assert brute_force_clearance(small_map, placements) > 0.5


def test_clearance_accepts_coal_transforms_and_other_shapes(small_map: OctreeMap) -> None:
    rng = np.random.default_rng(5)
    for _ in range(3):
        placement = pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-3, 3, 3)), rng.uniform(-0.5, 0.5, 3))
        for shape in (coal.Ellipsoid(0.1, 0.2, 0.05), coal.Cone(0.1, 0.3)):
            transform = coal.Transform3s(placement.rotation, placement.translation)
            result = clearance(small_map, [("other", shape, transform)], max_distance=1.0)
            expected = brute_force_clearance(small_map, [("other", shape, placement)])
            assert result.distance == pytest.approx(min(expected, 1.0), abs=1e-7)


@pytest.mark.parametrize("seed", range(3))
def test_clearance_near_the_bop_panel(seed: int) -> None:
    bop = bop_structure()
    layout = bop_layout()
    rng = np.random.default_rng(seed)
    center = layout.handle_tip("valve2") + np.array([0.5, 0.0, -0.3])
    placements = random_placements(rng, 0.6, center)
    result = ClearanceQuery(bop).query(placements, max_distance=0.5)
    expected = brute_force_clearance(bop, placements, near=0.6)
    assert result.distance == pytest.approx(min(expected, 0.5), abs=1e-9)


def test_clearance_bad_input(small_map: OctreeMap) -> None:
    with pytest.raises(ObstacleError, match="SE3"):
        clearance(small_map, [("x", coal.Sphere(0.1), np.eye(4))])
    with pytest.raises(ObstacleError, match="max_distance"):
        clearance(small_map, [], max_distance=-1.0)
    with pytest.raises(OctreeError, match="OctreeMap"):
        clearance(object(), [])  # type: ignore[arg-type]
    assert not clearance(small_map, []).in_range


def test_clearance_query_is_reused(small_map: OctreeMap) -> None:
    clearance(small_map, [])
    first = map_clearance_module._CLEARANCE_QUERIES[small_map]
    clearance(small_map, [])
    assert map_clearance_module._CLEARANCE_QUERIES[small_map] is first


def test_box_nearest_beyond_the_k_nearest_centres() -> None:
    """Four boxes nearer by centre, one nearer by box distance (corner towards the sphere)."""
    half = 0.3
    axis_boxes = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]
    diagonal_box = np.full(3, 1.05 / math.sqrt(3.0))
    obstacles = ObstacleSet(np.array([*axis_boxes, diagonal_box]), 2 * half, "boxes")
    proximity = ProximityQuery(obstacles, 2.0, 1).query(np.zeros((1, 3)), np.array([0.01]))
    assert proximity.obstacle_index.tolist() == [4]
    assert proximity.distance[0] == pytest.approx(1.05 - half * math.sqrt(3.0) - 0.01)


def test_clearance_exclusion_balls(small_map: OctreeMap) -> None:
    cell = small_map.full_resolution_centers[100]
    placements = [("ball", coal.Sphere(0.03), pin.SE3(np.eye(3), cell))]
    assert clearance(small_map, placements).distance < 0.0
    excluded = clearance(small_map, placements, max_distance=1.0, exclude=[(cell, 0.2)])
    # brute force over the cells outside the ball
    kept = small_map.full_resolution_centers
    kept = kept[np.linalg.norm(kept - cell, axis=1) > 0.2]
    box = coal.Box(0.04, 0.04, 0.04)
    sphere_placement = coal.Transform3s(np.eye(3), cell)
    expected = min(
        coal.distance(
            coal.Sphere(0.03), sphere_placement, box, coal.Transform3s(np.eye(3), center),
            coal.DistanceRequest(), coal.DistanceResult(),
        )
        for center in kept
    )  # fmt: skip
    assert excluded.distance == pytest.approx(min(expected, 1.0), abs=1e-9)
    assert excluded.distance > 0.1
    with pytest.raises(ObstacleError, match="radii"):
        clearance(small_map, placements, exclude=[(cell, -1.0)])
    with pytest.raises(ObstacleError, match="centre"):
        clearance(small_map, placements, exclude=[(np.zeros(2), 1.0)])
