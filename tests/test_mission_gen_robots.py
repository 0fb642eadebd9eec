"""``tpqp missions random --robot``: random missions and campaigns for any I-AUV.

The robot's scale, rest posture, tool orientation, yaw span and speed factor; the files carry
the ``robot:`` section and load from anywhere; the GIRONA 500 by name gives the default files
plus the section; bad robots are named errors (CLI: exit 2); BlueROV2 missions on its manifold
map run through a campaign with both solvers.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from tpqp.cli import main
from tpqp.errors import MissionError
from tpqp.mission import load_mission
from tpqp.mission_gen import (
    RandomMissionSpec,
    RobotMeasures,
    generate_missions,
    robot_measures,
)
from tpqp.quaternions import quaternion_to_rotation
from tpqp.resources import bluerov2_urdf, maps_dir
from tpqp.robot import Robot
from tpqp.robot_section import build_robot, load_robot_section
from tpqp.scenes import load_scene, resolve_scene
from tpqp.simulation import check_against_scene, mission_robot, mission_workspace

MANIFOLD = maps_dir() / "bluerov2_manifold.bt"
PANEL = maps_dir() / "bluerov2_panel.bt"


def _measures(name: str) -> RobotMeasures:
    return robot_measures(build_robot(load_robot_section(name)), load_robot_section(name))


def _ball_holds_the_mode1_spheres(measures: RobotMeasures) -> None:
    robot = measures.robot
    state = robot.state(measures.rest)
    spheres = robot.safety_spheres(1)
    centres = state.sphere_centers(spheres)
    for centre, sphere in zip(centres, spheres.spheres, strict=True):
        assert np.linalg.norm(centre - measures.rest[:3]) + sphere.radius <= measures.length + 1e-12
    assert any(
        np.linalg.norm(c - measures.rest[:3]) + s.radius == pytest.approx(measures.length)
        for c, s in zip(centres, spheres.spheres, strict=True)
    )


def test_robot_measures_of_the_bundled_robots() -> None:
    girona, blue = _measures("girona500_arm"), _measures("bluerov2_alpha5")
    # the GIRONA 500 is the unit: its files keep the GIRONA constants exactly
    assert girona.scale == 1.0 and girona.speed_factor == 1.0
    assert girona.length == pytest.approx(1.605, abs=1e-3)
    assert girona.tool_aligned and girona.yaw_span_deg == 720.0
    assert np.all(girona.rest == 0.0)
    assert girona.cell_sizes() is None and girona.intervention_radius() is None
    # the BlueROV2: its ball of mode-1 spheres at rest, 0.70 m, is 0.435 of the GIRONA's
    assert blue.length == pytest.approx(0.698, abs=1e-3)
    assert blue.scale == pytest.approx(blue.length / girona.length)
    assert 0.43 < blue.scale < 0.44
    assert blue.cell_sizes() == (round(0.96 * blue.scale, 3), round(0.12 * blue.scale, 3))
    assert blue.intervention_radius() == round(2.0 * blue.scale, 3)
    assert not blue.tool_aligned and blue.yaw_span_deg == 720.0
    # the Alpha 5's joints all start at 0, their lower limit: at rest they are mid-range
    robot = blue.robot
    lower, upper = robot.position_lower[4:], robot.position_upper[4:]
    assert np.all((lower < blue.rest[4:]) & (blue.rest[4:] < upper))
    assert blue.rest[4:] == pytest.approx(0.5 * (lower + upper))
    for measures in (girona, blue):
        _ball_holds_the_mode1_spheres(measures)


def test_larger_spheres_make_a_longer_robot(tmp_path: Path) -> None:
    """The length is the ball of the mode-1 spheres: every radius 0.5 m larger (the same URDF)
    makes it 0.5 m longer, and the scale follows."""
    folder = tmp_path / "robots"
    folder.mkdir()
    shutil.copy(bluerov2_urdf(), folder / "big.urdf")
    spheres = yaml.safe_load(bluerov2_urdf().with_suffix(".spheres.yaml").read_text())
    for mode in spheres["modes"].values():
        for sphere in mode:
            sphere["radius"] += 0.5
    (folder / "big.spheres.yaml").write_text(yaml.safe_dump(spheres))
    big, blue = _measures(str(folder / "big.urdf")), _measures("bluerov2_alpha5")
    assert big.length == pytest.approx(blue.length + 0.5, abs=1e-12)
    assert big.scale / blue.scale == pytest.approx(big.length / blue.length)
    _ball_holds_the_mode1_spheres(big)


def _heading(quaternion: np.ndarray, measures: RobotMeasures) -> np.ndarray:
    """The vehicle's heading that puts the tool at ``quaternion`` with the arm at rest."""
    yaw_rotation = quaternion_to_rotation(quaternion) @ measures.tool_rotation.T
    assert yaw_rotation[2, 2] == pytest.approx(1.0, abs=1e-9)  # a pure yaw of the vehicle
    return yaw_rotation[:2, 0]


def test_bluerov2_missions_on_its_manifold_map(tmp_path: Path) -> None:
    result = generate_missions(str(MANIFOLD), 4, 0, tmp_path / "a", robot="bluerov2_alpha5")
    section = load_robot_section("bluerov2_alpha5")  # a RobotSection gives the same files
    again = generate_missions(str(MANIFOLD), 4, 0, tmp_path / "b", robot=section)
    assert [p.read_text() for p in result.paths] == [p.read_text() for p in again.paths]
    spec, measures = result.spec, result.robot
    assert spec is not None and measures is not None and spec.radius and spec.depth
    s = measures.scale
    scene = resolve_scene(str(MANIFOLD))
    lo, hi = scene.bounds
    half_diagonal = 0.5 * float(np.linalg.norm(hi[:2] - lo[:2]))
    # every range from the scene and the robot's scale
    assert spec.radius == pytest.approx((half_diagonal + 1.5 * s, half_diagonal + 3.0 * s))
    assert spec.depth == pytest.approx((lo[2] + 0.5 * s, hi[2] - 1.0 * s))
    assert spec.start_radius == pytest.approx((spec.radius[1] + s, spec.radius[1] + 3.0 * s))
    assert spec.speed == 0.3 and spec.timeout == 120.0  # the base limits are the GIRONA's
    axis = 0.5 * (lo[:2] + hi[:2])
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    for path in result.paths:
        document = yaml.safe_load(path.read_text())
        assert document["robot"] == {
            "urdf": "bluerov2_alpha5",
            "base": "planar4",
            "tool_frame": "tool",
        }
        assert document["mode_cell_size"] == list(measures.cell_sizes() or ())
        assert document["intervention_radius"] == measures.intervention_radius()
        # the file loads from anywhere: a bundled robot and the map's absolute path
        mission = load_mission(shutil.copy(path, moved / path.name))
        assert mission.robot is not None and mission.robot.name == "bluerov2_alpha5"
        assert mission.start[4:] == pytest.approx(measures.rest[4:])
        robot = mission_robot(mission, mission_workspace(mission, scene))
        check_against_scene(mission, scene, robot)
        for view in mission.waypoints:
            radius = float(np.linalg.norm(view.position[:2] - axis))
            assert spec.radius[0] - 1e-3 <= radius <= spec.radius[1] + 1e-3
            assert spec.depth[0] - 1e-3 <= view.position[2] <= spec.depth[1] + 1e-3
            # the vehicle, arm at rest, faces the structure's axis
            inward = (axis - view.position[:2]) / radius
            assert _heading(view.quaternion, measures) @ inward == pytest.approx(1.0, abs=1e-6)


def test_the_tours_stay_centred_in_the_yaw_joint(tmp_path: Path) -> None:
    """The start's yaw is shifted by 2 pi k so that the vehicle's headings along the tour
    (arm at rest) stay within half a turn of the middle of its yaw joint."""
    result = generate_missions(str(MANIFOLD), 20, 0, tmp_path, robot="bluerov2_alpha5")
    measures = result.robot
    assert measures is not None
    for path in result.paths:
        mission = load_mission(path)
        headings = [math.atan2(h[1], h[0]) for h in
                    (_heading(w.quaternion, measures) for w in mission.waypoints)]  # fmt: skip
        yaws = np.unwrap([mission.start[3], *headings])
        middle = 0.5 * (yaws.min() + yaws.max())
        assert abs(middle - measures.yaw_middle) <= math.pi + 1e-9
        assert yaws.max() - yaws.min() <= measures.yaw_span_deg / 2.0 * math.pi / 180.0


def test_girona_by_name_gives_the_default_files_and_its_section(tmp_path: Path) -> None:
    spec = RandomMissionSpec(intervention=0.5)
    default = generate_missions("bop", 3, 3, tmp_path / "a", spec)
    named = generate_missions("bop", 3, 3, tmp_path / "b", spec, robot="girona500_arm")
    section = "robot: {urdf: girona500_arm, base: planar4, tool_frame: tool}\n"
    for plain, with_robot in zip(default.paths, named.paths, strict=True):
        assert "robot:" not in plain.read_text()
        assert with_robot.read_text().replace(section, "") == plain.read_text()
        assert section in with_robot.read_text()


def test_a_robot_file_with_relative_paths_posture_and_slower_limits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A YAML ``robot:`` section names its URDF and spheres relative to itself; the files
    written elsewhere name them absolutely; the posture is the start arm; a base slower than
    the GIRONA's slows the legs down."""
    folder = tmp_path / "vehicle"
    (folder / "robots").mkdir(parents=True)
    shutil.copy(bluerov2_urdf(), folder / "robots" / "my_rov.urdf")
    shutil.copy(bluerov2_urdf().with_suffix(".spheres.yaml"), folder / "robots" / "rov.yaml")
    robot_file = folder / "robot.yaml"
    robot_file.write_text(
        "robot:\n  urdf: robots/my_rov.urdf\n  spheres: robots/rov.yaml\n"
        "  posture: {slew: 3.0, shoulder: 1.5, elbow: 1.5, wrist_roll: 0.5}\n"
        "  velocity_limits: {base_x: 0.2, base_yaw: 0.3}\n"
    )
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "missions"
    args = ["missions", "random", "--scene", str(MANIFOLD), "--count", "2", "--seed", "4"]
    assert main([*args, "--robot", "vehicle/robot.yaml", "--out", str(out)]) == 0
    assert "for bluerov2_alpha5 (scale 0.4" in capsys.readouterr().out
    paths = sorted(out.glob("*.yaml"))
    assert len(paths) == 2
    factor = 0.2 / 0.5  # base_x: 0.2 of the GIRONA's 0.5 m/s
    scene = resolve_scene(str(MANIFOLD))
    monkeypatch.chdir(folder / "robots")  # load from another working directory
    for path in paths:
        document = yaml.safe_load(path.read_text())
        assert document["robot"]["urdf"] == str((folder / "robots" / "my_rov.urdf").resolve())
        assert document["robot"]["spheres"] == str((folder / "robots" / "rov.yaml").resolve())
        inspection = document["defaults"]["inspection"]
        assert inspection["speed"] == pytest.approx(0.3 * factor)
        assert inspection["timeout"] == pytest.approx(120.0 / factor)
        assert inspection["angular_speed"] == pytest.approx(0.25 * factor)
        mission = load_mission(path)
        assert mission.start[4:] == pytest.approx([3.0, 1.5, 1.5, 0.5])
        check_against_scene(
            mission, scene, mission_robot(mission, mission_workspace(mission, scene))
        )


def test_spec_options_override_the_robot_derived_ranges(tmp_path: Path) -> None:
    spec = RandomMissionSpec(radius=(2.6, 2.7), speed=0.25, timeout=60.0, viewpoints=(1, 1))
    result = generate_missions(str(MANIFOLD), 2, 1, tmp_path, spec, robot="bluerov2_alpha5")
    assert result.spec is not None and result.robot is not None
    assert result.spec.radius == (2.6, 2.7) and result.spec.speed == 0.25
    s = result.robot.scale
    assert result.spec.start_radius == pytest.approx((2.7 + s, 2.7 + 3.0 * s))
    for path in result.paths:
        document = yaml.safe_load(path.read_text())
        assert document["defaults"]["inspection"] == {"timeout": 60.0, "speed": 0.25}


def test_a_urdf_path_is_a_robot(tmp_path: Path) -> None:
    """A bare URDF path: its spheres are read beside it (``<stem>.spheres.yaml``)."""
    shutil.copy(bluerov2_urdf(), tmp_path / "rov.urdf")
    shutil.copy(bluerov2_urdf().with_suffix(".spheres.yaml"), tmp_path / "rov.spheres.yaml")
    result = generate_missions(str(PANEL), 1, 0, tmp_path / "m", robot=tmp_path / "rov.urdf")
    document = yaml.safe_load(result.paths[0].read_text())
    assert document["robot"]["urdf"] == str((tmp_path / "rov.urdf").resolve())


def test_bluerov2_intervention_on_the_bop_panel(tmp_path: Path) -> None:
    """Standoff, pre-grasp and retreat at the GIRONA's distances times the scale; the tool's z
    into the panel, its roll the one nearest the rest orientation."""
    spec = RandomMissionSpec(intervention=1.0, viewpoints=(1, 1))
    result = generate_missions("bop", 2, 2, tmp_path, spec, robot="bluerov2_alpha5")
    measures = result.robot
    assert measures is not None
    s = measures.scale
    layout = load_scene("bop").layout
    for path in result.paths:
        mission = load_mission(path)
        by_name = {w.name: w for w in mission.waypoints}
        valve = by_name["grasp"].action.valve  # type: ignore[union-attr]
        pose = layout.valve_pose(valve)  # type: ignore[union-attr]
        tip = layout.handle_tip(valve)  # type: ignore[union-attr]
        axis = pose.rotation[:, 2]
        for name, offset in (("panel_standoff", 2.0 * s), ("pre_grasp", 0.18 * s),
                             ("grasp", 0.01), ("retreat", 0.48 * s)):  # fmt: skip
            assert by_name[name].position == pytest.approx(tip + offset * axis, abs=1e-4)
        approach = quaternion_to_rotation(by_name["pre_grasp"].quaternion)
        assert approach[:, 2] == pytest.approx(-axis, abs=1e-9)
        # the smallest rotation from the rest orientation of a vehicle facing the panel
        heading = math.atan2(-axis[1], -axis[0])
        c, n = math.cos(heading), math.sin(heading)
        rest = np.array([[c, -n, 0.0], [n, c, 0.0], [0.0, 0.0, 1.0]]) @ measures.tool_rotation
        turned = math.acos(np.clip((np.trace(approach @ rest.T) - 1.0) / 2.0, -1.0, 1.0))
        assert turned == pytest.approx(math.acos(float(rest[:, 2] @ -axis)), abs=1e-6)
        assert mission.intervention_radius == pytest.approx(2.0 * s, abs=1e-3)


def test_a_yaw_span_from_the_robot(tmp_path: Path) -> None:
    """The sweep bound follows the yaw joint's span (690 deg for +-2 pi); none when unlimited."""
    scene = load_scene("trap")
    blue = _measures("bluerov2_alpha5")
    wide = RandomMissionSpec(viewpoints=(5, 9), step_deg=(60.0, 90.0))
    with pytest.raises(MissionError, match="690 deg"):
        wide.resolved(scene, blue)
    with pytest.raises(MissionError, match="330 deg"):
        RandomMissionSpec().resolved(scene, replace(blue, yaw_span_deg=360.0))
    assert wide.resolved(scene, replace(blue, yaw_span_deg=None)).viewpoints == (5, 9)


@pytest.mark.parametrize(
    ("robot", "message"),
    [
        ("nautilus", "neither a bundled robot"),
        ("missing/rov.urdf", "nor a URDF or YAML file"),
        ("no_section.yaml", "with a robot: section"),
        ("bad_field.yaml", "unknown fields"),
        ("bad_urdf.yaml", "URDF file not found"),
        ("bad_posture.yaml", "robot.posture.shoulder"),
        ("fixed.yaml", "planar4 base"),
        ("broken.yaml", "not valid YAML"),
    ],
)
def test_bad_robots_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], robot: str, message: str
) -> None:
    files = {
        "no_section.yaml": "urdf: bluerov2_alpha5\n",
        "bad_field.yaml": "robot: {urdf: bluerov2_alpha5, arms: 2}\n",
        "bad_urdf.yaml": "robot: {urdf: robots/none.urdf}\n",
        "bad_posture.yaml": "robot: {urdf: bluerov2_alpha5, posture: {shoulder: 9.0}}\n",
        "fixed.yaml": "robot: {urdf: bluerov2_alpha5, base: fixed}\n",
        "broken.yaml": "robot: {urdf: [\n",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    path = robot if robot == "nautilus" else str(tmp_path / robot)
    with pytest.raises(MissionError, match=message):
        generate_missions("trap", 1, 0, tmp_path / "out", robot=path)
    args = ["missions", "random", "--scene", "trap", "--count", "1", "--robot", path]
    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err


def test_a_robot_instance_other_than_the_girona_is_refused(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="as a robot: section"):
        generate_missions("trap", 1, 0, tmp_path, robot=Robot.bluerov2())


def test_no_intervention_on_a_map_without_valves(tmp_path: Path) -> None:
    """A ``.bt`` scene has no valve layout: intervention > 0 is refused."""
    spec = RandomMissionSpec(intervention=0.5)
    with pytest.raises(MissionError, match="no valves"):
        generate_missions(str(PANEL), 1, 0, tmp_path, spec, robot="bluerov2_alpha5")


@pytest.mark.slow
def test_a_campaign_of_bluerov2_random_missions(tmp_path: Path) -> None:
    """Three BlueROV2 random missions on the manifold, both solvers, ``auto`` routes: every
    run completes without a collision (each run built with the mission's robot)."""
    from tpqp.campaign import run_campaign

    paths = generate_missions(str(MANIFOLD), 3, 0, tmp_path / "m", robot="bluerov2_alpha5").paths
    result = run_campaign(
        paths, tmp_path / "c", ["recursive", "hqp"], routes=["auto"], workers=2, progress=False
    )
    groups = result.summary["groups"]
    assert [(g["solver"], g["route"]) for g in groups] == [("recursive", "auto"), ("hqp", "auto")]
    for group in groups:
        assert group["runs"] == 3 and group["errors"] == 0
        assert group["collisions"] == 0
        assert group["completed"] == 3
