"""Tests of tpqp.octree against the OctoMap library itself (octomap-python)."""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import octomap
import pytest

from tpqp.errors import DepthError, OctreeError, PointCloudError
from tpqp.octree import OctreeMap
from tpqp.scenes.bop import bop_structure

DATA = Path(__file__).parent / "data"
TEST_MAP = DATA / "iauv_testmap.bt"


@pytest.fixture(scope="module")
def real_map() -> OctreeMap:
    return OctreeMap.from_bt(TEST_MAP)


@pytest.fixture(scope="module")
def block_map() -> OctreeMap:
    """A map with pruned leaves: a 4x4x4 block aligned at depth 14 and a 2x2x2 block at 15."""
    resolution = 0.05
    block14 = np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3)
    block15 = np.stack(np.meshgrid(*[np.arange(2)] * 3, indexing="ij"), -1).reshape(-1, 3)
    cells = np.concatenate([block14 + [8, 0, -4], block15 + [-6, 2, 2], [[1, 1, 1], [3, -7, 5]]])
    return OctreeMap.from_points((cells + 0.5) * resolution, resolution=resolution)


def octomap_cells(tree: object, depth: int, size: float) -> np.ndarray:
    """Occupied cell centres at ``depth`` from OctoMap's own iterator, larger leaves expanded."""
    centers = []
    for node in tree.begin_leafs(maxDepth=depth):  # type: ignore[attr-defined]
        if not tree.isNodeOccupied(node):  # type: ignore[attr-defined]
            continue
        node_size = node.getSize()
        count = int(round(node_size / size))
        offsets = (np.arange(count) + 0.5) * size - node_size / 2.0
        grid = np.stack(np.meshgrid(offsets, offsets, offsets, indexing="ij"), -1).reshape(-1, 3)
        centers.append(np.asarray(node.getCoordinate(), dtype=np.float64) + grid)
    return np.concatenate(centers)


def assert_same_cells(ours: np.ndarray, reference: np.ndarray, size: float) -> None:
    """Same set of centres (OctoMap's coordinates are float32)."""
    assert ours.shape == reference.shape
    scale = size / 2.0
    ours_keys = np.round(ours / scale).astype(np.int64)
    reference_keys = np.round(reference / scale).astype(np.int64)
    order_ours = np.lexsort(ours_keys.T[::-1])
    order_reference = np.lexsort(reference_keys.T[::-1])
    assert len(np.unique(ours_keys, axis=0)) == len(ours)
    np.testing.assert_array_equal(ours_keys[order_ours], reference_keys[order_reference])
    np.testing.assert_allclose(ours[order_ours], reference[order_reference], atol=1e-4)


# -- the real map ------------------------------------------------------------------------------
def test_real_map_loads(real_map: OctreeMap) -> None:
    assert real_map.resolution == pytest.approx(0.1)
    assert real_map.depth == 16
    assert real_map.num_occupied_leaves == 1216
    assert real_map.octomap_tree.size() == 7311  # type: ignore[attr-defined]
    centers = real_map.full_resolution_centers
    np.testing.assert_allclose(centers.min(axis=0), [-3.05, 2.25, -4.45], atol=1e-9)
    np.testing.assert_allclose(centers.max(axis=0), [3.75, 4.05, -1.55], atol=1e-9)
    low, high = real_map.bounds
    np.testing.assert_allclose(low, [-3.1, 2.2, -4.5], atol=1e-9)
    np.testing.assert_allclose(high, [3.8, 4.1, -1.5], atol=1e-9)


def test_real_map_leaves_match_octomap(real_map: OctreeMap) -> None:
    tree = real_map.octomap_tree
    leaves = [
        (*node.getCoordinate(), node.getSize())
        for node in tree.begin_leafs()  # type: ignore[attr-defined]
        if tree.isNodeOccupied(node)  # type: ignore[attr-defined]
    ]
    reference = np.array(leaves)
    assert len(reference) == real_map.num_occupied_leaves
    np.testing.assert_allclose(real_map.leaf_centers, reference[:, :3], atol=1e-5)
    np.testing.assert_allclose(real_map.leaf_sizes, reference[:, 3], rtol=1e-6)
    # the real map has pruned leaves (0.2 m) that cells(16) must expand
    assert set(np.unique(real_map.leaf_depths)) == {15, 16}
    pruned = int(np.count_nonzero(real_map.leaf_depths == 15))
    assert len(real_map.cells(16).centers) == real_map.num_occupied_leaves - pruned + 8 * pruned


@pytest.mark.parametrize("depth", [16, 15, 14, 13, 12, 11, 9, 5, 1])
def test_cells_match_octomap_real_map(real_map: OctreeMap, depth: int) -> None:
    cells = real_map.cells(depth)
    assert cells.depth == depth
    assert cells.size == pytest.approx(0.1 * 2 ** (16 - depth))
    assert_same_cells(cells.centers, octomap_cells(real_map.octomap_tree, depth, cells.size), 0.1)


@pytest.mark.parametrize("depth", [16, 14, 12, 11, 10])
def test_cells_match_octomap_bop(depth: int) -> None:
    bop = bop_structure()
    cells = bop.cells(depth)
    assert_same_cells(cells.centers, octomap_cells(bop.octomap_tree, depth, cells.size), 0.03)


@pytest.mark.parametrize("depth", [16, 15, 14, 13, 12])
def test_pruned_leaf_expansion(block_map: OctreeMap, depth: int) -> None:
    assert {14, 15, 16} <= set(np.unique(block_map.leaf_depths).tolist())
    cells = block_map.cells(depth)
    reference = octomap_cells(block_map.octomap_tree, depth, cells.size)
    assert_same_cells(cells.centers, reference, 0.05)
    expected_counts = {16: 64 + 8 + 2, 15: 8 + 1 + 2, 14: 1 + 1 + 2}
    if depth in expected_counts:
        assert len(cells.centers) == expected_counts[depth]


def test_bounds_are_the_leaves_box_in_fresh_arrays(real_map: OctreeMap) -> None:
    half = real_map.leaf_sizes[:, None] / 2.0
    low, high = real_map.bounds
    assert low.tobytes() == (real_map.leaf_centers - half).min(axis=0).tobytes()
    assert high.tobytes() == (real_map.leaf_centers + half).max(axis=0).tobytes()
    low[:] = 0.0  # the caller's own arrays: the next answer is the same box
    again, _ = real_map.bounds
    assert again.tobytes() == (real_map.leaf_centers - half).min(axis=0).tobytes()


def test_cells_are_cached_and_read_only(real_map: OctreeMap) -> None:
    first = real_map.cells(14)
    assert real_map.cells(14) is first
    with pytest.raises(ValueError):
        first.centers[0, 0] = 1.0
    with pytest.raises(ValueError):
        real_map.leaf_centers[0, 0] = 1.0


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("depth", [16, 14, 11])
def test_radius_filter_matches_brute_force(real_map: OctreeMap, seed: int, depth: int) -> None:
    rng = np.random.default_rng(seed)
    low, high = real_map.bounds
    center = rng.uniform(low, high)
    radius = float(rng.uniform(0.3, 3.0))
    everything = real_map.cells(depth).centers
    expected = everything[np.linalg.norm(everything - center, axis=1) <= radius]
    selected = real_map.cells(depth, center=center, radius=radius)
    np.testing.assert_array_equal(selected.centers, expected)
    assert selected.size == real_map.cells(depth).size


def test_radius_filter_needs_both_arguments(real_map: OctreeMap) -> None:
    with pytest.raises(OctreeError, match="center and radius"):
        real_map.cells(14, center=np.zeros(3))
    with pytest.raises(OctreeError, match="radius"):
        real_map.cells(14, center=np.zeros(3), radius=-1.0)
    with pytest.raises(OctreeError, match="center"):
        real_map.cells(14, center=np.array([0.0, np.nan, 0.0]), radius=1.0)


@pytest.mark.parametrize("depth", [0, 17, -1, 2.5, True])
def test_bad_depth(real_map: OctreeMap, depth: object) -> None:
    with pytest.raises(DepthError):
        real_map.cells(depth)  # type: ignore[arg-type]


# -- building from points ----------------------------------------------------------------------
def test_from_points_marks_every_point_cell_occupied() -> None:
    rng = np.random.default_rng(4)
    points = rng.uniform(-1.0, 1.0, size=(3000, 3)) * [1.0, 0.5, 0.2]
    octree_map = OctreeMap.from_points(points, resolution=0.04)
    tree = octree_map.octomap_tree
    for point in points[:300]:
        node = tree.search(point)  # type: ignore[attr-defined]
        assert tree.isNodeOccupied(node)  # type: ignore[attr-defined]
    # and every occupied full-resolution cell holds at least one point
    keys = np.unique(np.floor(points / 0.04).astype(np.int64), axis=0)
    assert len(octree_map.full_resolution_centers) == len(keys)
    inside = np.floor(octree_map.full_resolution_centers / 0.04).astype(np.int64)
    np.testing.assert_array_equal(np.unique(inside, axis=0), keys)


def test_bt_round_trip(tmp_path: Path, block_map: OctreeMap) -> None:
    path = block_map.to_bt(tmp_path / "block.bt")
    loaded = OctreeMap.from_bt(path)
    assert loaded.resolution == pytest.approx(block_map.resolution)
    np.testing.assert_array_equal(loaded.leaf_keys, block_map.leaf_keys)
    np.testing.assert_array_equal(loaded.leaf_depths, block_map.leaf_depths)
    for depth in (16, 13, 9):
        np.testing.assert_array_equal(loaded.cells(depth).centers, block_map.cells(depth).centers)


def test_real_map_round_trip(tmp_path: Path, real_map: OctreeMap) -> None:
    loaded = OctreeMap.from_bt(real_map.to_bt(tmp_path / "copy.bt"))
    np.testing.assert_array_equal(loaded.cells(16).centers, real_map.cells(16).centers)


def test_coal_tree_holds_the_occupied_volume(real_map: OctreeMap) -> None:
    tree = real_map.coal_tree
    assert isinstance(tree, coal.OcTree)
    assert tree.getResolution() == pytest.approx(0.1)
    boxes = np.asarray(tree.toBoxes())
    occupied = boxes[boxes[:, 4] >= tree.getOccupancyThres()]
    volume = float(np.sum(occupied[:, 3] ** 3))
    assert volume == pytest.approx(len(real_map.full_resolution_centers) * 0.1**3, rel=1e-9)
    # a small sphere at an occupied cell centre collides, one far away does not
    sphere = coal.Sphere(0.01)
    request = coal.CollisionRequest()
    for position, expected in ((real_map.full_resolution_centers[17], True), ((0, 0, 50), False)):
        placement = coal.Transform3s()
        placement.setTranslation(np.asarray(position, dtype=np.float64))
        result = coal.CollisionResult()
        coal.collide(sphere, placement, tree, coal.Transform3s(), request, result)
        assert result.isCollision() is expected


# -- bad input ----------------------------------------------------------------------------------
def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(OctreeError, match="not found") as error:
        OctreeMap.from_bt(tmp_path / "nope.bt")
    assert "nope.bt" in str(error.value)


def test_directory_is_not_a_file(tmp_path: Path) -> None:
    with pytest.raises(OctreeError, match="not a file"):
        OctreeMap.from_bt(tmp_path)


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.bt"
    path.write_bytes(b"")
    with pytest.raises(OctreeError, match="empty.bt is empty"):
        OctreeMap.from_bt(path)


@pytest.mark.parametrize(
    "content",
    [b"hello world\n", b"# Octomap OcTree file\nid OcTree\n", b"\x00\x01\x02binary", b"ply\n"],
)
def test_non_octomap_file(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "other.bt"
    path.write_bytes(content)
    with pytest.raises(OctreeError, match="not an OctoMap binary file") as error:
        OctreeMap.from_bt(path)
    assert "other.bt" in str(error.value)


@pytest.mark.parametrize("keep", [0.99, 0.5, 0.04])
def test_truncated_file(tmp_path: Path, keep: float) -> None:
    data = TEST_MAP.read_bytes()
    path = tmp_path / "truncated.bt"
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(OctreeError, match="truncated") as error:
        OctreeMap.from_bt(path)
    assert "truncated.bt" in str(error.value)


def test_map_without_occupied_leaf(tmp_path: Path) -> None:
    tree = octomap.OcTree(0.1)
    tree.updateNode(np.array([0.05, 0.05, 0.05]), False)
    path = tmp_path / "free.bt"
    assert tree.writeBinary(str(path).encode())
    with pytest.raises(OctreeError, match="empty octomap") as error:
        OctreeMap.from_bt(path)
    assert "free.bt" in str(error.value)


@pytest.mark.parametrize(
    ("points", "match"),
    [
        (np.zeros((0, 3)), "no points"),
        (np.array([[0.0, np.nan, 1.0], [1.0, 2.0, 3.0]]), "NaN"),
        (np.array([[0.0, np.inf, 1.0]]), "NaN or inf"),
        (np.zeros((4, 2)), "shape"),
        (np.zeros(3), "shape"),
        (np.array([[5000.0, 0.0, 0.0]]), "outside the octree range"),
    ],
)
def test_bad_point_cloud(points: np.ndarray, match: str) -> None:
    with pytest.raises(PointCloudError, match=match):
        OctreeMap.from_points(points, resolution=0.03)


@pytest.mark.parametrize("resolution", [0.0, -0.1, float("nan")])
def test_bad_resolution(resolution: float) -> None:
    with pytest.raises(PointCloudError, match="resolution"):
        OctreeMap.from_points(np.zeros((3, 3)), resolution=resolution)


def test_depth_other_than_16_is_refused() -> None:
    with pytest.raises(DepthError, match="16"):
        OctreeMap.from_points(np.zeros((3, 3)), resolution=0.1, depth=12)


def test_is_occupied_matches_octomap_search(real_map: OctreeMap) -> None:
    tree = real_map.octomap_tree
    rng = np.random.default_rng(9)
    low, high = real_map.bounds
    # points near occupied cells and random points in the bounding box
    near = real_map.full_resolution_centers[rng.choice(3197, 200)] + rng.uniform(
        -0.04, 0.04, (200, 3)
    )
    points = np.concatenate([near, rng.uniform(low, high, size=(300, 3))])
    expected = []
    for point in points:
        try:
            expected.append(bool(tree.isNodeOccupied(tree.search(point))))  # type: ignore[attr-defined]
        except Exception:  # unknown space: null node
            expected.append(False)
    found = real_map.is_occupied(points)
    np.testing.assert_array_equal(found, expected)
    assert any(expected) and not all(expected)
    assert real_map.is_occupied(real_map.full_resolution_centers[0]) is True
    assert real_map.is_occupied(np.array([1e6, 0.0, 0.0])) is False
    with pytest.raises(OctreeError, match="is_occupied"):
        real_map.is_occupied(np.array([np.nan, 0.0, 0.0]))
