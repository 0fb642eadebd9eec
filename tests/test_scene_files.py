"""Missions on maps read from OctoMap files: scene paths, declared valves, mode depths,
the workspace box around the map, and the clearance measured below its cap."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import octomap
import pytest
import yaml

from tpqp.cli import main
from tpqp.controller import ControllerSettings, workspace_box
from tpqp.errors import DepthError, MissionError, OctreeError, SceneError, TpqpError
from tpqp.mission import bundled_missions, load_mission
from tpqp.obstacles import ObstacleError, clearance, placement_displacement
from tpqp.octree import depth_for_cell_size, mode_depths
from tpqp.report import load_run, plot_clearance, summary_lines
from tpqp.scenes import MapLayout, resolve_scene
from tpqp.simulation import (
    CLEARANCE_TOLERANCE,
    build_controller,
    default_robot,
    mission_scene,
    simulate,
)
from tpqp.solvers import make_solver

DATA = Path(__file__).parent / "data"
TEST_MAP = DATA / "iauv_testmap.bt"
SOLVERS = ("recursive", "hqp")

# Tool orientation (quaternion x, y, z, w) of the generated valve mission: the tool points -x,
# into the wall.
TOOL_WEST = [0.7071067811865476, 0.0, -0.7071067811865476, 0.0]


# -- helpers --------------------------------------------------------------------------------------
def write_octomap(path: Path, points: np.ndarray, resolution: float, occupied: bool = True) -> Path:
    """Write a .bt file with octomap-python: every point's cell set (occupied or free)."""
    tree = octomap.OcTree(resolution)
    tree.updateNodes(np.asarray(points, dtype=float), occupied, True)
    tree.updateInnerOccupancy()
    assert tree.writeBinary(str(path).encode())
    return path


def box_shell(lower: list[float], upper: list[float], spacing: float) -> np.ndarray:
    """Points on the faces of an axis-aligned box (a surface map, hollow inside)."""
    axes = [np.arange(lo, hi + 1e-9, spacing) for lo, hi in zip(lower, upper, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on_face = np.zeros(len(grid), dtype=bool)
    for axis in range(3):
        on_face |= np.isclose(grid[:, axis], axes[axis][0])
        on_face |= np.isclose(grid[:, axis], axes[axis][-1])
    return grid[on_face]


def rod_points(start: list[float], stop: list[float], radius: float, spacing: float) -> np.ndarray:
    """Points filling a thin rod along x (a valve stem)."""
    xs = np.arange(start[0], stop[0] + 1e-9, spacing / 2)
    offsets = np.arange(-radius, radius + 1e-9, spacing / 2)
    ys, zs = np.meshgrid(offsets, offsets, indexing="ij")
    inside = ys**2 + zs**2 <= radius**2 + 1e-12
    cross = np.column_stack([ys[inside], zs[inside]])
    return np.array([[x, start[1] + y, start[2] + z] for x in xs for y, z in cross])


@pytest.fixture(scope="module")
def valve_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 0.03 m map far from the origin, as real maps are: on a seabed patch at z = 8.2, a
    wall 0.2 m thick and 3 m high facing +x (face at x = 20.2) with a valve stem sticking out
    of it at (y, z) = (-10, 6) to x = 20.32. The old fixed +-20 m base box excluded the
    vehicle."""
    folder = tmp_path_factory.mktemp("valve_map")
    wall = box_shell([20.0, -11.0, 5.0], [20.2, -9.0, 8.0], 0.015)
    stem = rod_points([20.2, -10.0, 6.0], [20.32, -10.0, 6.0], 0.015, 0.015)
    xs, ys = np.meshgrid(np.arange(19.0, 25.0, 0.03), np.arange(-11.5, -8.5, 0.03))
    seabed = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 8.2)])
    points = np.concatenate([wall, stem, seabed])
    return write_octomap(folder / "wall_valve.bt", points, 0.03)


def valve_mission(map_path: Path) -> dict:
    return {
        "name": "wall_valve",
        "scene": map_path.name,  # relative to the mission file
        "valves": {"stem": {"position": [20.3, -10.0, 6.0], "handle_radius": 0.15}},
        # vehicle 4 m out from the wall, 0.7 m above the stem, facing it
        "start": [24.0, -10.0, 5.3, math.pi, 0.0, 0.0, 0.0, 0.0],
        "defaults": {
            "inspection": {"timeout": 60.0, "speed": 0.3},
            "intervention": {"timeout": 60.0, "speed": 0.1},
        },
        "waypoints": [
            {"name": "standoff", "kind": "inspection", "position": [22.2, -10.0, 6.0],
             "quaternion": TOOL_WEST},
            {"name": "pre_grasp", "kind": "intervention", "position": [20.5, -10.0, 6.0],
             "quaternion": TOOL_WEST},
            {"name": "grasp", "kind": "intervention", "position": [20.33, -10.0, 6.0],
             "quaternion": TOOL_WEST, "speed": 0.05,
             "action": {"turn_valve": {"angle_deg": 90.0, "valve": "stem"}}},
        ],
    }  # fmt: skip


def write_mission(path: Path, document: dict) -> Path:
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def copy_testmap_mission(folder: Path) -> Path:
    """The bundled ``iauv_testmap`` mission with its scene path pointing at tests/data."""
    document = yaml.safe_load(bundled_missions()["iauv_testmap"].read_text())
    maps = folder / "maps"
    maps.mkdir(exist_ok=True)
    shutil.copyfile(TEST_MAP, maps / TEST_MAP.name)
    document["scene"] = f"maps/{TEST_MAP.name}"
    return write_mission(folder / "testmap.yaml", document)


# -- mode depths ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("resolution", "expected"),
    [(0.03, {1: 11, 2: 14}), (0.1, {1: 13, 2: 16}), (0.05, {1: 12, 2: 15}), (0.2, {1: 14, 2: 16})],
)
def test_mode_depths_are_the_depths_nearest_to_the_paper_cell_sizes(
    resolution: float, expected: dict[int, int]
) -> None:
    depths = mode_depths(resolution)
    assert depths == expected
    for mode, wanted in ((1, 0.96), (2, 0.12)):
        size = resolution * 2 ** (16 - depths[mode])
        neighbours = [resolution * 2 ** (16 - d) for d in (depths[mode] - 1, depths[mode] + 1)]
        ratio = abs(math.log(size / wanted))
        assert all(ratio <= abs(math.log(n / wanted)) for n in neighbours if depths[mode] < 16)


def test_mode_depths_follow_the_asked_cell_sizes() -> None:
    assert mode_depths(0.1, (0.4, 0.2)) == {1: 14, 2: 15}
    assert depth_for_cell_size(0.1, 1e-3) == 16  # finer than the leaves: the leaves
    assert depth_for_cell_size(0.1, 1e6) == 1
    assert depth_for_cell_size(0.1, 0.1 * 2**1.5) == 15  # a tie goes to the finer depth
    with pytest.raises(DepthError, match="cell size"):
        depth_for_cell_size(0.1, 0.0)
    with pytest.raises(DepthError, match="two"):
        mode_depths(0.1, (0.4,))  # type: ignore[arg-type]


def test_mission_mode_cell_size_is_validated(tmp_path: Path, valve_map: Path) -> None:
    document = valve_mission(valve_map)
    document["mode_cell_size"] = [0.5, -1]
    path = write_mission(valve_map.parent / "bad_cells.yaml", document)
    with pytest.raises(MissionError, match=r"mode_cell_size\[1\]"):
        load_mission(path)


# -- scene files ----------------------------------------------------------------------------------
def test_scene_paths_resolve_against_the_mission_file(tmp_path: Path) -> None:
    path = copy_testmap_mission(tmp_path)
    mission = load_mission(path)
    scene = mission_scene(mission)
    assert isinstance(scene.layout, MapLayout)
    assert scene.name == str((tmp_path / "maps" / TEST_MAP.name).resolve())
    assert scene.octree.resolution == pytest.approx(0.1)
    assert mission_scene(mission, "bop").name == "bop"  # the override wins
    # the bundled mission reads the map shipped with the package
    bundled = mission_scene(load_mission("iauv_testmap"))
    assert bundled.octree.num_occupied_leaves == scene.octree.num_occupied_leaves
    with pytest.raises(SceneError, match="neither a registered scene"):
        resolve_scene("no_such_scene")


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _corrupt(path: Path) -> None:
    path.write_bytes(TEST_MAP.read_bytes()[:300])  # header, then truncated data


def _not_octomap(path: Path) -> None:
    path.write_text("solid cube\nendsolid\n")


def _no_occupied_cell(path: Path) -> None:
    write_octomap(path, np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]), 0.1, occupied=False)


@pytest.mark.parametrize("make", [_empty, _corrupt, _not_octomap, _no_occupied_cell])
def test_unusable_map_files_are_errors_naming_the_file(
    tmp_path: Path, make, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / f"{make.__name__.strip('_')}.bt"
    make(bad)
    with pytest.raises(OctreeError) as error:
        resolve_scene(bad)
    assert str(bad) in str(error.value)
    mission = write_mission(tmp_path / "m.yaml", {**valve_mission(bad), "scene": bad.name})
    with pytest.raises(TpqpError, match=bad.name):
        simulate(mission)
    assert main(["run", "iauv_testmap", "--scene", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert str(bad) in capsys.readouterr().err


def test_missing_scene_file_is_an_error_naming_it(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere" / "map.bt"
    with pytest.raises(OctreeError, match="not found"):
        simulate("iauv_testmap", scene=missing)


# -- workspace box --------------------------------------------------------------------------------
def test_workspace_box_is_the_map_bounds_grown_by_the_margin() -> None:
    box = workspace_box((np.array([18.0, -12.0, 7.5]), np.array([22.0, -8.0, 8.0])), 5.0)
    assert box.lower == pytest.approx((13.0, -17.0, 2.5))
    assert box.upper == pytest.approx((27.0, -3.0, 13.0))
    with pytest.raises(TpqpError, match="margin"):
        workspace_box((np.zeros(3), np.ones(3)), 0.0)


def test_points_outside_the_workspace_box_are_refused_before_the_run(
    tmp_path: Path, valve_map: Path
) -> None:
    document = valve_mission(valve_map)
    far = {**document, "waypoints": [*document["waypoints"][:1]]}
    far["waypoints"] = [{**far["waypoints"][0], "position": [40.0, -10.0, 6.0]}]
    path = write_mission(valve_map.parent / "far.yaml", far)
    with pytest.raises(MissionError, match=r"waypoints\[0\] \(standoff\).*workspace box"):
        simulate(path)
    start_far = {**document, "start": [0.0, -10.0, 5.3, math.pi, 0, 0, 0, 0]}
    path = write_mission(valve_map.parent / "start_far.yaml", start_far)
    with pytest.raises(MissionError, match="start: base position"):
        simulate(path)
    # the fixed +-20 m box of a robot built without the map leaves this map's vehicle out
    valve = write_mission(valve_map.parent / "valve_box.yaml", document)
    with pytest.raises(MissionError, match=r"start: base position \[24.0"):
        simulate(valve, robot=default_robot())
    # a larger margin takes the start in (then the run is checked as usual)
    widened = {**start_far, "workspace_margin": 25.0, "waypoints": document["waypoints"][:1]}
    mission = load_mission(write_mission(valve_map.parent / "widened.yaml", widened))
    assert mission.workspace_margin == 25.0
    with pytest.raises(MissionError, match="workspace_margin"):
        load_mission(
            write_mission(valve_map.parent / "zero.yaml", {**document, "workspace_margin": 0})
        )


# -- missions on file maps (both solvers) ---------------------------------------------------------
@pytest.fixture(scope="module", params=SOLVERS)
def testmap_run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    folder = tmp_path_factory.mktemp(f"testmap_{request.param}")
    return simulate(copy_testmap_mission(folder), solver=request.param), folder


def test_testmap_mission_completes_without_collision(testmap_run) -> None:
    run, _ = testmap_run
    summary = run.summary
    assert summary["all_reached"], summary["failure"]
    assert summary["waypoints_reached"] == summary["waypoints_total"] == 6
    assert summary["collisions"] == 0
    assert summary["mode_depths"] == {"1": 13, "2": 16}
    assert summary["mode_cell_size_m"]["1"] == pytest.approx(0.8)
    lower, upper = run.scene.bounds
    box = summary["workspace_box_m"]
    assert box["lower"] == pytest.approx((lower - 8.0).tolist())
    assert box["upper"] == pytest.approx((upper + 8.0).tolist())


def test_clearance_minimum_is_exact_below_the_cap(testmap_run) -> None:
    run, _ = testmap_run
    summary, arrays = run.summary, run.arrays
    assert summary["clearance_cap_m"] == 2.0 and summary["clearance_capped"] is False
    values, exact = arrays["clearance"], arrays["clearance_exact"]
    # the run stays beyond the 0.5 m band: its minimum was measured as the run's smallest so far
    assert 0.5 < summary["min_clearance_m"] < 2.0
    index = int(np.argmin(np.where(exact, values, np.inf)))
    assert values[index] == summary["min_clearance_m"] == values.min()
    # bounds: never more than the tolerance below it
    assert np.all(values[~exact] >= summary["min_clearance_m"] - CLEARANCE_TOLERANCE)
    robot = default_robot()
    for step in (index, *np.flatnonzero(~exact)[:: max(1, int(np.sum(~exact)) // 5)]):
        placements = robot.state(arrays["q"][step]).collision_placements()
        truth = clearance(run.scene.octree, placements, max_distance=5.0)
        assert truth.in_range
        if exact[step]:
            assert values[step] == pytest.approx(truth.distance, abs=1e-9)
        else:
            assert values[step] <= truth.distance + 1e-9


def test_placement_displacement_bounds_the_motion_of_every_point() -> None:
    import coal
    import pinocchio as pin

    box = coal.Box(2.0, 1.0, 1.0)
    start = [("hull", box, pin.SE3(np.eye(3), np.zeros(3)))]
    moved = [("hull", box, pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])))]
    assert placement_displacement(moved, start) == pytest.approx(0.3)
    turn = pin.utils.rotate("z", 0.1)
    turned = [("hull", box, pin.SE3(turn, np.zeros(3)))]
    corner = np.array([1.0, 0.5, 0.5])
    bound = placement_displacement(turned, start)
    assert bound >= np.linalg.norm(turn @ corner - corner)
    assert bound == pytest.approx(2 * math.sin(0.05) * np.linalg.norm(corner))
    with pytest.raises(ObstacleError, match="reference"):
        placement_displacement(moved, [])


def test_capped_clearance_is_reported_and_drawn_as_a_cap(tmp_path: Path) -> None:
    folder = tmp_path / "mission"
    folder.mkdir()
    capped = simulate(load_mission(copy_testmap_mission(folder)), clearance_cap=0.3)
    summary = capped.summary
    assert summary["clearance_capped"] is True and summary["clearance_cap_m"] == 0.3
    assert summary["min_clearance_m"] == pytest.approx(0.3)
    assert not np.any(capped.arrays["clearance_exact"])
    out = capped.write(tmp_path / "capped")
    record = load_run(out)
    ax = plot_clearance(record).axes[0]
    assert not [line for line in ax.get_lines() if line.get_marker() == "v"]  # no minimum
    texts = " ".join(text.get_text() for text in ax.texts)
    assert "never within" in texts and "min 0.300" not in texts
    assert any("> 0.300 m" in line for line in summary_lines(record))
    # the saved mission reads the saved map
    saved = load_mission(out / "mission.yaml")
    assert saved.scene == "scene.bt" and mission_scene(saved).octree.resolution == 0.1
    with pytest.raises(MissionError, match="clearance_cap"):
        simulate(folder / "testmap.yaml", clearance_cap=-1.0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_declared_valve_is_turned_on_a_generated_map(valve_map: Path, solver: str) -> None:
    path = write_mission(valve_map.parent / "wall_valve.yaml", valve_mission(valve_map))
    run = simulate(path, solver=solver)
    summary = run.summary
    assert summary["all_reached"], summary["failure"]
    assert summary["collisions"] == 0
    assert summary["valve_turned_deg"] == pytest.approx(90.0, abs=1.5)
    assert summary["mode_depths"] == {"1": 11, "2": 14}
    # the handle ball is intended contact: its cells are in the map, not in the obstacles
    handle, radius = run.mission.valves["stem"].region
    assert len(run.scene.octree.cells(14, center=handle, radius=radius).centers) > 0
    controller = build_controller(
        run.mission, run.scene, default_robot(), make_solver(solver), ControllerSettings()
    )
    obstacles = controller.modes[2].obstacles
    assert len(obstacles) == summary["obstacle_cells"]["2"] > 0
    assert not np.any(obstacles.centered_in(handle, radius))


def test_unknown_valve_names_the_declared_ones(valve_map: Path) -> None:
    document = valve_mission(valve_map)
    document["waypoints"][2]["action"]["turn_valve"]["valve"] = "nope"
    path = write_mission(valve_map.parent / "nope.yaml", document)
    with pytest.raises(MissionError, match=r"turn_valve.valve.*declares \['stem'\]"):
        simulate(path)


def test_cli_scene_override(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    document = yaml.safe_load(bundled_missions()["iauv_testmap"].read_text())
    document["scene"] = "bop"  # replaced on the command line
    document["waypoints"] = document["waypoints"][:1]
    mission = write_mission(tmp_path / "one.yaml", document)
    out = tmp_path / "out"
    code = main(
        ["run", str(mission), "--scene", str(TEST_MAP), "--out", str(out), "--quiet"]
        + ["--no-replay", "--no-report"]
    )
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == str(TEST_MAP.resolve())
    assert summary["all_reached"] and summary["collisions"] == 0
