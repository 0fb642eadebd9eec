"""Tests of the generated scenes: BOP stack with valve panel, and the concave trap."""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from tpqp.errors import SceneError
from tpqp.obstacles import ObstacleSet, clearance
from tpqp.octree import OctreeMap
from tpqp.scenes import SCENES, Scene, get_scene
from tpqp.scenes.bop import (
    FRAME_HALF_WIDTH,
    POST_SIDE,
    SEABED_Z,
    VALVE_POSITIONS_PANEL,
    bop_layout,
    bop_points,
    bop_structure,
)
from tpqp.scenes.trap import trap_layout, trap_structure

VEHICLE_BOX = coal.Box(1.54, 1.01, 1.01)  # GIRONA 500 bounding box
MODE1_VEHICLE_RADIUS = 0.85  # a sphere wrapping half of the vehicle


def occupied(octree_map: OctreeMap, point: np.ndarray) -> bool:
    tree = octree_map.octomap_tree
    node = tree.search(np.asarray(point, dtype=np.float64))  # type: ignore[attr-defined]
    try:
        return bool(tree.isNodeOccupied(node))  # type: ignore[attr-defined]
    except Exception:  # octomap-python raises on a null node (unknown space)
        return False


# -- BOP structure --------------------------------------------------------------------------------
def test_bop_depth_11_has_about_200_cells() -> None:
    cells = bop_structure().cells(11)
    assert cells.size == pytest.approx(0.96)
    assert 150 <= len(cells.centers) <= 250


def test_bop_resolution_and_extent() -> None:
    bop = bop_structure()
    assert bop.resolution == pytest.approx(0.03)
    low, high = bop.bounds
    half = FRAME_HALF_WIDTH + POST_SIDE / 2.0
    np.testing.assert_allclose(low[:2], [-half, -half], atol=0.03)
    np.testing.assert_allclose(high[:2], [half, half], atol=0.03)
    assert low[2] == pytest.approx(-1.0, abs=0.03)  # 6 m tall ...
    assert high[2] == pytest.approx(SEABED_Z, abs=0.03)  # ... standing on the seabed
    layout_low, layout_high = bop_layout().bounds
    assert np.all(low >= layout_low - 0.03) and np.all(high <= layout_high + 0.03)


def test_bop_is_deterministic_and_cached() -> None:
    np.testing.assert_array_equal(bop_points(0.03), bop_points(0.03))
    assert bop_structure() is bop_structure()


def test_bop_surfaces_have_no_holes() -> None:
    """Sampling at r/2: a post face is a continuous column of occupied cells."""
    bop = bop_structure()
    x_face = FRAME_HALF_WIDTH + POST_SIDE / 2.0 - 0.001
    heights = np.arange(-0.95, 4.95, 0.03)
    column = [occupied(bop, np.array([x_face, FRAME_HALF_WIDTH, z])) for z in heights]
    assert all(column)


def test_bop_bt_round_trip(tmp_path: Path) -> None:
    bop = bop_structure()
    loaded = OctreeMap.from_bt(bop.to_bt(tmp_path / "bop.bt"))
    for depth in (11, 14, 16):
        np.testing.assert_array_equal(loaded.cells(depth).centers, bop.cells(depth).centers)


def test_bop_parts_are_where_documented() -> None:
    bop = bop_structure()
    stack_wall = np.array([0.65, 0.0, 3.8])  # lower ram body wall (1.3 m across)
    assert occupied(bop, stack_wall)
    assert not occupied(bop, np.array([0.0, 0.0, 3.8]))  # hollow inside (a surface map)
    assert not occupied(bop, np.array([3.5, 0.0, 1.0]))  # free water in front of the panel


# -- BOP layout ------------------------------------------------------------------------------------
def test_valve_poses_follow_the_panel_facts() -> None:
    layout = bop_layout()
    assert layout.valve_names == ("valve1", "valve2", "valve3", "valve4")
    panel = layout.panel_pose
    for name, position in VALVE_POSITIONS_PANEL.items():
        pose = layout.valve_pose(name)
        np.testing.assert_allclose(panel.actInv(pose).translation, position, atol=1e-12)
        rotation = pose.rotation
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        # z axis = panel normal pointing out of the structure (north, +x)
        np.testing.assert_allclose(rotation[:, 2], panel.rotation[:, 0], atol=1e-12)
        np.testing.assert_allclose(rotation[:, 2], [1.0, 0.0, 0.0], atol=1e-12)
        tip = layout.handle_tip(name)
        np.testing.assert_allclose(tip, pose.translation + 0.12 * rotation[:, 2], atol=1e-12)


def test_valve_handles_and_panel_are_in_the_map() -> None:
    bop = bop_structure()
    layout = bop_layout()
    for name in layout.valve_names:
        pose = layout.valve_pose(name)
        axis = pose.rotation[:, 2]
        assert occupied(bop, layout.handle_tip(name))  # crossbar
        assert occupied(bop, pose.translation + 0.06 * axis)  # stem
        assert occupied(bop, pose.translation - 0.005 * axis)  # panel front face
        assert not occupied(bop, pose.translation + 0.2 * axis)  # free in front of the handle
        crossbar_end = layout.handle_tip(name) + 0.045 * pose.rotation[:, 1]
        assert occupied(bop, crossbar_end)


def test_handle_region_holds_the_handle_cells_only() -> None:
    bop = bop_structure()
    layout = bop_layout()
    for name in layout.valve_names:
        center, radius = layout.handle_region(name)
        assert 0.09 < radius < 0.2
        pose = layout.valve_pose(name)
        handle_points = [pose.translation + t * pose.rotation[:, 2] for t in (0.0, 0.06, 0.12)]
        handle_points.append(layout.handle_tip(name) + 0.05 * pose.rotation[:, 1])
        for point in handle_points:
            assert np.linalg.norm(point - center) <= radius
        mode2 = ObstacleSet.from_cells(bop.cells(14, center=layout.handle_tip(name), radius=2.0))
        excluded = mode2.centered_in(center, radius)
        assert 0 < np.count_nonzero(excluded) < 20
        # the other valves' handles stay obstacles
        for other in layout.valve_names:
            if other != name:
                other_center, _ = layout.handle_region(other)
                assert np.linalg.norm(other_center - center) > radius
    with pytest.raises(SceneError, match="valve1"):
        layout.valve_pose("valve9")
    with pytest.raises(SceneError, match="margin"):
        layout.handle_region("valve1", margin=-1.0)


@pytest.mark.parametrize("name", ["valve1", "valve2", "valve3", "valve4"])
def test_intervention_position_is_free_and_within_reach(name: str) -> None:
    layout = bop_layout()
    position = layout.intervention_position(name)
    tip = layout.handle_tip(name)
    forward = position[0] - tip[0]  # the vehicle faces south (-x) towards the panel
    below = tip[2] - position[2]
    assert 1.2 <= forward <= 1.5
    assert 0.6 <= below <= 0.8
    facing_panel = pin.SE3(pin.utils.rotate("z", np.pi), position)
    result = clearance(bop_structure(), [("vehicle", VEHICLE_BOX, facing_panel)], max_distance=1.0)
    assert result.distance > 0.25
    # the panel is behind the frame face: the arm must reach in past it
    assert tip[0] < FRAME_HALF_WIDTH - POST_SIDE / 2.0 + 0.05


def test_inspection_viewpoints_are_free() -> None:
    layout = bop_layout()
    viewpoints = layout.inspection_viewpoints
    assert viewpoints.shape[0] >= 4
    face = FRAME_HALF_WIDTH + POST_SIDE / 2.0
    mode1 = ObstacleSet.from_cells(bop_structure().cells(11))
    for point in viewpoints:
        assert 2.5 <= np.max(np.abs(point[:2])) - face <= 3.0
        gap = np.min(np.linalg.norm(mode1.centers - point, axis=1)) - mode1.radius
        assert gap > MODE1_VEHICLE_RADIUS


# -- trap ------------------------------------------------------------------------------------------
def mode1_gap(obstacles: ObstacleSet, point: np.ndarray) -> float:
    """Signed distance of a mode-1 vehicle sphere at ``point`` to the tolerance spheres."""
    distances = np.linalg.norm(obstacles.centers - point, axis=1)
    return float(distances.min() - obstacles.radius - MODE1_VEHICLE_RADIUS)


def test_trap_blocks_the_straight_line_inside_the_cup() -> None:
    layout = trap_layout()
    obstacles = ObstacleSet.from_cells(trap_structure().cells(11))
    line = [layout.start + t * (layout.goal - layout.start) for t in np.linspace(0, 1, 400)]
    gaps = np.array([mode1_gap(obstacles, point) for point in line])
    assert gaps[0] > 1.0 and gaps[-1] > 1.0
    blocked = np.flatnonzero(gaps < 0.0)
    assert blocked.size > 0
    first_blocked = line[blocked[0]]
    # the vehicle is stopped in the mouth of the concavity, within 1.5 m of its plane, and the
    # cells around the blocked point are concave: on both sides of the axis and above it
    assert abs(first_blocked[0] - layout.mouth_center[0]) < 1.5
    centers = obstacles.centers
    near = centers[np.linalg.norm(centers - first_blocked, axis=1) < 2.5]
    assert (near[:, 1] > 0.9).any() and (near[:, 1] < -0.9).any() and (near[:, 2] < -0.9).any()


def test_trap_can_be_gone_around() -> None:
    layout = trap_layout()
    obstacles = ObstacleSet.from_cells(trap_structure().cells(11))
    path = [layout.start, *layout.detour, layout.goal]
    for start, end in zip(path[:-1], path[1:], strict=True):
        for t in np.linspace(0.0, 1.0, 100):
            assert mode1_gap(obstacles, start + t * (end - start)) > 0.2


def test_trap_shape() -> None:
    trap = trap_structure()
    layout = trap_layout()
    low, high = trap.bounds
    np.testing.assert_allclose(low, layout.bounds[0], atol=0.03)
    np.testing.assert_allclose(high, layout.bounds[1], atol=0.03)
    assert high[2] < SEABED_Z - 2.0  # free water far above the seabed
    inside = (layout.interior[0] + layout.interior[1]) / 2.0
    assert not occupied(trap, inside)
    # inner faces of the (hollow, 0.1 m thick) walls
    for wall_point in (
        [1.0, 1.451, 0.0],
        [1.0, -1.451, 0.0],
        [1.951, 0.0, 0.0],
        [1.0, 0.0, -1.451],
    ):
        assert occupied(trap, np.array(wall_point))
    assert not occupied(trap, np.array([1.0, 0.0, 1.55]))  # open underneath
    assert not occupied(trap, np.array([0.0, 0.0, 0.0]))  # open towards the start


# -- registry --------------------------------------------------------------------------------------
def test_scene_registry() -> None:
    assert set(SCENES) == {"bop", "trap"}
    assert "bop" in SCENES and "nope" not in SCENES
    scene = get_scene("bop")
    assert isinstance(scene, Scene)
    assert scene.octree is bop_structure()
    assert scene.layout is bop_layout()
    np.testing.assert_array_equal(
        scene.handle_region("valve3")[0], bop_layout().handle_region("valve3")[0]
    )
    trap = get_scene("trap")
    assert trap.octree is trap_structure()
    with pytest.raises(SceneError, match="no valves"):
        trap.handle_region("valve1")
    with pytest.raises(SceneError, match="unknown valve"):
        scene.handle_region("valve7")


@pytest.mark.parametrize("name", ["BOP", "", "valve", None])
def test_unknown_scene(name: object) -> None:
    with pytest.raises(SceneError, match="known scenes: bop, trap"):
        get_scene(name)  # type: ignore[arg-type]
    with pytest.raises(SceneError):
        SCENES[name]  # type: ignore[index]
