"""The mission's ``robot:`` section: validation (named errors with the line, exit 2) and whole
missions run by a robot that is not the GIRONA 500 (the tests' own torpedo5 URDF)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from robot_factory import write_torpedo

from tpqp.cli import main
from tpqp.errors import MissionError
from tpqp.mission import load_mission, mission_from_dict, mission_to_dict
from tpqp.octree import OctreeMap
from tpqp.quaternions import rotation_to_quaternion
from tpqp.robot import Robot
from tpqp.robot_section import build_robot
from tpqp.simulation import mission_robot, simulate
from tpqp.sphere_fitting import FitSettings, fit_spheres
from tpqp.spheres import GIRONA500_SPHERES, SphereFile, sphere_file_text

COARSE = FitSettings(
    vehicle_spacing=0.03, arm_spacing=0.015, joint_step=0.03, kmeans_seeds=1, refine_rounds=2
)
START = [0.0, 0.0, 0.0, 0.0, 0.0, 0.4, 0.6, 0.0, 0.0]


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the torpedo5 URDF, its sphere file and a pillar map."""
    folder = tmp_path_factory.mktemp("mission_robot")
    urdf = write_torpedo(folder / "robots")
    fit = fit_spheres(urdf, {1: (2, 1), 2: (4, 2)}, exempt=["gripper"], settings=COARSE)
    (folder / "robots" / "torpedo5.spheres.yaml").write_text(
        sphere_file_text(fit.sphere_file()), encoding="utf-8"
    )
    # a pillar 0.4 m across, 3 m ahead of the start
    grid = np.mgrid[2.8:3.2:0.05, -0.2:0.2:0.05, -1.0:1.0:0.05].reshape(3, -1).T
    OctreeMap.from_points(grid, resolution=0.05).to_bt(folder / "pillar.bt")
    return folder


def tool_goal(folder: Path, base_x: float) -> tuple[list[float], list[float]]:
    """The tip's pose at the start configuration with the base moved to ``base_x``."""
    robot = Robot.from_urdf(folder / "robots" / "torpedo5.urdf")
    q = np.array(START)
    q[0] = base_x
    placement = robot.state(q).frame_placement("tip")
    quaternion = rotation_to_quaternion(placement.rotation)
    return placement.translation.tolist(), [float(v) for v in quaternion]


def mission_document(folder: Path, **robot: object) -> dict[str, object]:
    position, quaternion = tool_goal(folder, 1.4)
    return {
        "name": "torpedo_pillar",
        "scene": "pillar.bt",
        "workspace_margin": 4.0,
        "robot": {"urdf": "robots/torpedo5.urdf", "tool_frame": "tip", **robot},
        "start": START,
        "waypoints": [
            {
                "name": "near_pillar",
                "kind": "inspection",
                "position": position,
                "quaternion": quaternion,
                "speed": 0.3,
                "timeout": 40.0,
                "route": "direct",
            }
        ],
    }


def write_mission(folder: Path, document: dict[str, object], name: str = "m.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    return path


@pytest.mark.parametrize("solver", ["recursive", "hqp"])
def test_a_third_robot_runs_a_mission_end_to_end(world: Path, solver: str) -> None:
    path = write_mission(world, mission_document(world, posture={"lift": 0.4, "bend": 0.6}))
    mission = load_mission(path)
    assert mission.frame == "tip" and mission.start.shape == (9,)
    robot = mission_robot(mission)
    assert robot.name == "torpedo5" and robot.nq == 9
    assert robot.safety_spheres(2).frames[:4] == ("hull",) * 4
    run = simulate(mission, solver=solver)
    assert run.summary["all_reached"], run.summary["failure"]
    assert run.summary["collisions"] == 0 and run.summary["solver_failures"] == 0
    assert run.summary["dof_names"][4:] == ["yaw_joint", "lift", "bend", "twist", "roll"]


def test_the_robot_section_round_trips(world: Path) -> None:
    mission = load_mission(write_mission(world, mission_document(world, valve_joint="roll")))
    again = mission_from_dict(mission_to_dict(mission), source=mission.source)
    assert again.robot == mission.robot and again.robot is not None
    assert again.robot.valve_joint == "roll" and again.frame == "tip"
    np.testing.assert_array_equal(again.start, mission.start)


def test_girona_by_name_is_the_default_robot(world: Path) -> None:
    document = {
        "scene": "bop",
        "robot": {"urdf": "girona500_arm"},
        "start": [9.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0],
        "waypoints": [{"name": "a", "kind": "inspection", "position": [5, 0, 1], "yaw_deg": 180.0}],
    }
    robot = mission_robot(load_mission(write_mission(world, document, "g.yaml")))
    assert robot.name == "girona500_arm"
    assert robot.safety_spheres(2).spheres == GIRONA500_SPHERES[2]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"urdf": "robots/none.urdf"}, r"robot.urdf \(line \d+\): URDF file not found"),
        ({"tool_frame": "claw"}, r"'claw' is not a frame of torpedo5; its frames: .*tip"),
        ({"valve_joint": "wrist"}, r"'wrist' is not a joint of torpedo5; its joints: yaw_joint"),
        ({"valve_joint": "lift"}, r"the axis of 'lift' is not the z axis of 'tip'"),
        ({"posture": {"knee": 0.3}}, r"robot.posture.knee: not a joint of torpedo5"),
        ({"posture": {"lift": 5.0}}, r"robot.posture.lift: 5 rad is outside .*\[-0.3, 1.2\]"),
        ({"posture": {"lift": "high"}}, r"robot.posture \(line \d+\).lift: expected a number"),
        ({"velocity_limits": {"base_q": 0.3}}, r"not a degree of freedom of torpedo5"),
        ({"velocity_limits": {"lift": -1.0}}, r"velocity_limits \(line \d+\).lift: must be"),
        ({"base": "free"}, r"only planar4 and fixed bases run missions"),
        ({"base": "wheels"}, r"robot.base \(line \d+\): expected planar4 or fixed"),
        ({"spheres": "robots/none.yaml"}, r"robot.spheres \(line \d+\): sphere file not found"),
        ({"spheres": "girona.spheres.yaml"}, r"'jaw', 'link2', 'link3'\] that robot 'torpedo5'"),
        ({"exempt": ["gripper"]}, r"robot.exempt \(line \d+\): only with spheres: fit"),
        ({"colour": "red"}, r"robot: unknown fields \['colour'\]"),
    ],
)
def test_bad_robot_sections_are_named(world: Path, change: dict[str, object], message: str) -> None:
    girona = SphereFile("girona500_arm", dict(GIRONA500_SPHERES), ("jaw",))
    (world / "girona.spheres.yaml").write_text(sphere_file_text(girona), encoding="utf-8")
    document = mission_document(world)
    document["robot"] = {**document["robot"], **change}  # type: ignore[dict-item]
    path = write_mission(world, document, "bad.yaml")
    with pytest.raises(MissionError, match=message):
        load_mission(path)
    assert main(["run", str(path), "--out", str(world / "out_bad"), "--quiet"]) == 2


def test_start_of_the_wrong_length_for_the_robot(world: Path) -> None:
    document = mission_document(world)
    document["start"] = START[:8]  # a GIRONA 500 start: 8 coordinates, torpedo5 has 9
    with pytest.raises(MissionError, match=r"start \(robot robots/torpedo5.urdf: 9 coordinates\)"):
        load_mission(write_mission(world, document, "short.yaml"))


def test_a_urdf_without_spheres_is_refused(world: Path) -> None:
    bare = world / "bare"
    urdf = write_torpedo(bare)
    document = mission_document(world)
    document["robot"] = {"urdf": str(urdf), "tool_frame": "tip"}
    with pytest.raises(MissionError, match="has no safety spheres: give a sphere file"):
        load_mission(write_mission(world, document, "bare.yaml"))


def test_info_for_another_robot(world: Path, capsys: pytest.CaptureFixture[str]) -> None:
    urdf = world / "robots" / "torpedo5.urdf"
    assert main(["info", "--robot", str(urdf), "--json"]) == 0
    info = yaml.safe_load(capsys.readouterr().out)
    assert info["robot"] == "torpedo5" and info["nq"] == 9
    assert len(info["safety_spheres"]["2"]) == 6
    assert info["exempt_frames"] == ["gripper"]
    assert main(["info", "--robot", str(world / "none.urdf")]) == 2


def test_info_reads_a_robot_file(world: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``tpqp info --robot FILE.yaml``: the robot: section of a file, paths relative to it."""
    robot_file = world / "my_torpedo.yaml"
    robot_file.write_text(
        "robot:\n  urdf: robots/torpedo5.urdf\n  tool_frame: tip\n"
        "  velocity_limits: {base_x: 0.2}\n"
    )
    assert main(["info", "--robot", str(robot_file), "--json"]) == 0
    info = yaml.safe_load(capsys.readouterr().out)
    assert info["robot"] == "torpedo5" and info["nq"] == 9
    limits = {dof["name"]: dof["velocity_limit"] for dof in info["dofs"]}
    assert limits["base_x"] == 0.2
    (world / "no_section.yaml").write_text("urdf: robots/torpedo5.urdf\n")
    assert main(["info", "--robot", str(world / "no_section.yaml")]) == 2
    assert "robot:" in capsys.readouterr().err


def test_build_robot_is_cached(world: Path) -> None:
    mission = load_mission(write_mission(world, mission_document(world)))
    assert mission.robot is not None
    assert build_robot(mission.robot) is build_robot(mission.robot)


BUNDLED_STARTS = {
    "girona500_arm": ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "tool", 0.8),
    "bluerov2_alpha5": ([0.0, 0.0, 0.0, 0.0, 3.0, 1.5, 1.5, 0.5], "tool", 1.0),
}


@pytest.mark.parametrize("name", sorted(BUNDLED_STARTS))
@pytest.mark.parametrize("solver", ["recursive", "hqp"])
def test_both_bundled_robots_run_a_mission_by_name(world: Path, name: str, solver: str) -> None:
    start, frame, base_x = BUNDLED_STARTS[name]
    robot = Robot.girona500() if name == "girona500_arm" else Robot.bluerov2()
    q = np.array(start)
    q[0] = base_x
    placement = robot.state(q).frame_placement(frame)
    document = {
        "name": f"{name}_pillar",
        "scene": "pillar.bt",
        "workspace_margin": 4.0,
        "robot": {"urdf": name},
        "start": start,
        "waypoints": [
            {
                "name": "ahead",
                "kind": "inspection",
                "position": placement.translation.tolist(),
                "quaternion": [float(v) for v in rotation_to_quaternion(placement.rotation)],
                "speed": 0.3,
                "timeout": 40.0,
                "route": "direct",
            }
        ],
    }
    mission = load_mission(write_mission(world, document, f"{name}.yaml"))
    assert mission_robot(mission).name == name
    run = simulate(mission, solver=solver)
    assert run.summary["all_reached"], run.summary["failure"]
    assert run.summary["collisions"] == 0 and run.summary["solver_failures"] == 0
