"""``tpqp missions random``: seeded, every file valid, redraws counted, ranges checked."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tpqp.cli import main
from tpqp.errors import MissionError
from tpqp.mission import load_mission
from tpqp.mission_gen import RandomMissionSpec, generate_missions, load_spec, spec_from_mapping
from tpqp.octree import OctreeMap
from tpqp.scenes import Scene, load_scene, trap_layout
from tpqp.simulation import check_against_scene, default_robot


def _texts(paths: list[Path]) -> list[str]:
    return [path.read_text() for path in paths]


def test_same_seed_same_files_and_every_file_is_valid(tmp_path: Path) -> None:
    spec = RandomMissionSpec(intervention=0.5)
    first = generate_missions("bop", 6, 3, tmp_path / "a", spec)
    second = generate_missions("bop", 6, 3, tmp_path / "b", spec)
    other = generate_missions("bop", 2, 4, tmp_path / "c", spec)
    assert [p.name for p in first.paths] == [f"bop_s3_{i:03d}.yaml" for i in range(6)]
    assert _texts(first.paths) == _texts(second.paths)
    assert _texts(other.paths) != _texts(first.paths[:2])
    # mission k does not depend on how many are drawn
    assert _texts(generate_missions("bop", 2, 3, tmp_path / "d", spec).paths) == _texts(
        first.paths[:2]
    )
    scene, robot = load_scene("bop"), default_robot()
    resolved = first.spec
    assert resolved is not None and resolved.radius is not None and resolved.depth is not None
    axis = np.zeros(2)  # the BOP stands on the world z axis
    valves = 0
    for path in first.paths:
        mission = load_mission(path)
        check_against_scene(mission, scene, robot)  # raises if invalid
        views = [w for w in mission.waypoints if w.name.startswith("view")]
        assert resolved.viewpoints[0] <= len(views) <= resolved.viewpoints[1]
        for view in views:
            radius = float(np.linalg.norm(view.position[:2] - axis))
            assert resolved.radius[0] - 1e-3 <= radius <= resolved.radius[1] + 1e-3
            assert resolved.depth[0] - 1e-3 <= view.position[2] <= resolved.depth[1] + 1e-3
            # facing the axis: the tool's x axis (the vehicle's heading) points at it
            yaw = 2.0 * math.atan2(view.quaternion[2], view.quaternion[3])
            heading = np.array([math.cos(yaw), math.sin(yaw)])
            inward = (axis - view.position[:2]) / radius
            assert heading @ inward == pytest.approx(1.0, abs=1e-6)
        turns = [w for w in mission.waypoints if w.action is not None]
        valves += len(turns)
        for waypoint in turns:
            assert waypoint.action is not None
            assert waypoint.action.valve in scene.layout.valve_names  # type: ignore[union-attr]
            assert 45.0 <= math.degrees(waypoint.action.angle) <= 90.0
        assert -2 * math.pi <= mission.start[3] <= 2 * math.pi
    assert valves >= 1


def test_rejected_viewpoints_are_redrawn_and_counted(tmp_path: Path) -> None:
    spec = RandomMissionSpec(radius=(1.9, 2.6), depth=(-0.9, 4.8), viewpoints=(3, 3))
    result = generate_missions("bop", 3, 0, tmp_path, spec)
    assert result.viewpoint_redraws > 0
    scene, robot = load_scene("bop"), default_robot()
    for path in result.paths:
        check_against_scene(load_mission(path), scene, robot)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (RandomMissionSpec(radius=(6.0, 5.0)), "radius"),
        (RandomMissionSpec(viewpoints=(0, 2)), "viewpoints"),
        (RandomMissionSpec(intervention=1.5), "probability"),
        (RandomMissionSpec(viewpoints=(5, 9), step_deg=(60.0, 90.0)), "yaw joint"),
        (RandomMissionSpec(radius=(0.62, 0.68), depth=(1.5, 1.8)), "no valid viewpoint"),
    ],
)
def test_bad_ranges_are_named(tmp_path: Path, spec: RandomMissionSpec, message: str) -> None:
    with pytest.raises(MissionError, match=message):
        generate_missions("bop", 1, 0, tmp_path, spec)


def test_intervention_needs_valves(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="no valves"):
        generate_missions("trap", 1, 0, tmp_path, RandomMissionSpec(intervention=0.5))


def test_spec_file_and_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text("viewpoints: [1, 1]\nradius: [5.0, 5.5]\nintervention: 0\n")
    spec = load_spec(spec_file)
    assert spec.viewpoints == (1, 1) and spec.radius == (5.0, 5.5)
    assert spec_from_mapping({"radius": "4.9,5.1"}, spec).radius == (4.9, 5.1)
    out = tmp_path / "missions"
    args = ["missions", "random", "--scene", "bop", "--count", "2", "--seed", "7"]
    args += ["--out", str(out), "--spec", str(spec_file), "--depth", "1.0"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "wrote 2 missions" in printed and "viewpoint redraws" in printed
    for path in sorted(out.glob("*.yaml")):
        mission = load_mission(path)
        assert len(mission.waypoints) == 1 and mission.waypoints[0].position[2] == 1.0
    spec_file.write_text("radius: [5.0, 5.5]\nspeeed: 1\n")
    assert main(["missions", "random", "--scene", "bop", "--count", "1", "--out", str(out),
                 "--spec", str(spec_file)]) == 2  # fmt: skip
    assert "speeed" in capsys.readouterr().err
    assert (
        main(["missions", "random", "--scene", "nowhere", "--count", "1", "--out", str(out)]) == 2
    )
    assert "unknown scene" in capsys.readouterr().err


def test_generator_works_on_a_scene_read_from_a_bt_file(tmp_path: Path) -> None:
    """Only the scene's occupied cells are used: the bundled OctoMap test map (no valves)."""
    octree = OctreeMap.from_bt(Path(__file__).parent / "data" / "iauv_testmap.bt")
    scene = Scene(name="iauv_testmap", octree=octree, layout=trap_layout())
    result = generate_missions(scene, 2, 0, tmp_path, RandomMissionSpec(viewpoints=(2, 2)))
    lo, hi = octree.bounds
    robot = default_robot()
    for path in result.paths:
        mission = load_mission(path)
        assert mission.scene == str((Path(__file__).parent / "data" / "iauv_testmap.bt").resolve())
        check_against_scene(mission, scene, robot)
        for waypoint in mission.waypoints:
            assert lo[2] <= waypoint.position[2] <= hi[2]
    with pytest.raises(MissionError, match="no valves"):
        generate_missions(scene, 1, 0, tmp_path, RandomMissionSpec(intervention=1.0))


def test_command_line_generates_runnable_missions_from_a_bt_path(tmp_path: Path) -> None:
    """``--scene`` may be a ``.bt`` path: the missions name that file, and a run of one reaches
    its viewpoints without collision on the real test map."""
    from tpqp import simulate

    bt = Path(__file__).parent / "data" / "iauv_testmap.bt"
    out = tmp_path / "missions"
    args = ["missions", "random", "--scene", str(bt), "--count", "1", "--seed", "1"]
    assert main([*args, "--viewpoints", "1,1", "--out", str(out)]) == 0
    (path,) = sorted(out.glob("*.yaml"))
    mission = load_mission(path)
    assert mission.scene == str(bt.resolve())
    summary = simulate(mission).summary
    assert summary["all_reached"] and summary["collisions"] == 0
