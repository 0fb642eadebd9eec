"""Bad inputs, one class at a time: each is answered by a named error (CLI: exit 2) whose
message names the problem, never by a hang, a raw traceback, a silent acceptance or NaN.

The classes: runs that would not end, maps that describe more cells than memory holds, an
unusable output folder, values of the wrong type in mission and run files, what used to be
silently accepted (duplicate keys, waypoints inside solids or out of reach, crossed joint
limits, a run's unreadable scene or mission drawn around, zero joint axes and negative shape
sizes), non-finite numbers in ``summary.json``, numbers too large for the arithmetic (map
resolutions, configurations, level rows), messages that named nothing (YAML numbers read as
text, negative URDF velocity limits), and wrong types or names in the Python API.
"""

from __future__ import annotations

import copy
import json
import re
import sys
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from test_report import write_synthetic_run

from tpqp import HQPSolver, Level, RecursiveSolver, Robot
from tpqp.cli import EXIT_INTERNAL, main
from tpqp.errors import (
    ConfigurationError,
    LevelError,
    MissionError,
    ModelFileError,
    OctreeError,
    RunError,
    RunFileError,
    TaskError,
    TpqpWarning,
    UnknownFrameError,
)
from tpqp.mission import MAX_STEPS, bundled_missions, load_mission, mission_from_dict
from tpqp.octree import MAX_CELLS, OctreeMap
from tpqp.resources import girona500_urdf
from tpqp.runs import load_run, prepare_run_dir, summary_json
from tpqp.scenes import load_scene
from tpqp.simulation import check_against_scene, default_robot, simulate
from tpqp.solvers import SolverSettingsError

BOP = yaml.safe_load(bundled_missions()["bop"].read_text())
_BT_HEADER = b"# Octomap OcTree binary file\nid OcTree\nsize 2\nres 0.1\ndata\n"
# one occupied leaf at depth 1, child 0 of the root (2 bits per child, "10" = occupied leaf)
_DEPTH_ONE_LEAF = bytes([0b10, 0])


def _bop(**changes: Any) -> dict[str, Any]:
    document = copy.deepcopy(BOP)
    document.update(changes)
    return document


def _turn(document: dict[str, Any]) -> dict[str, Any]:
    """The turn_valve parameters of the bundled BOP mission (a mutable copy's)."""
    waypoint = next(w for w in document["waypoints"] if "action" in w)
    params: dict[str, Any] = waypoint["action"]["turn_valve"]
    return params


def _write_mission(tmp_path: Path, document: dict[str, Any]) -> Path:
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(argv)
    return code, capsys.readouterr().err


# -- hangs: ranges and a bounded run ------------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "phrase"),
    [
        ({"control_period": 1e-9}, "control_period: must be within 0.001..10 s"),
        ({"control_period": 60.0}, "control_period: must be within 0.001..10 s"),
        ({"control_period": 0.001}, f"more than the bound of {MAX_STEPS}"),
    ],
)
def test_control_period_out_of_range_is_named(change: dict[str, Any], phrase: str) -> None:
    with pytest.raises(MissionError, match=re.escape(phrase)):
        mission_from_dict(_bop(**change))


@pytest.mark.parametrize(
    ("field", "value", "phrase"),
    [
        ("timeout", 1e308, "waypoints[0].timeout: must be at most 3600 s"),
        ("timeout", float("inf"), "waypoints[0].timeout: must be a finite number"),
        ("speed", 1e6, "waypoints[0].speed: must be at most 5 m/s"),
        ("angular_speed", 100.0, "waypoints[0].angular_speed: must be at most"),
        ("position_tolerance", 1e9, "waypoints[0].position_tolerance: must be at most 10 m"),
    ],
)
def test_unbounded_waypoint_numbers_are_named(field: str, value: float, phrase: str) -> None:
    document = _bop()
    document["waypoints"][0][field] = value
    with pytest.raises(MissionError, match=re.escape(phrase)):
        mission_from_dict(document)


def test_a_mission_built_in_code_cannot_run_forever() -> None:
    mission = load_mission("bop")
    endless = replace(mission.waypoints[0], timeout=1e308)
    with pytest.raises(RunError, match=re.escape("waypoints[0].timeout: must be within")):
        simulate(replace(mission, waypoints=(endless,)))
    with pytest.raises(RunError, match="control_period: must be within"):
        simulate(replace(mission, control_period=1e-9))


def test_cli_refuses_a_hanging_mission_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    document = _bop()
    document["waypoints"][0]["timeout"] = 1e308
    path = _write_mission(tmp_path, document)
    code, err = _cli(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert code == 2
    assert "timeout: must be at most 3600 s" in err
    assert not (tmp_path / "out" / "summary.json").exists()


# -- memory bomb: cells() bounded by what the map holds -------------------------------------
def test_a_tiny_map_cannot_ask_for_gigabytes(tmp_path: Path) -> None:
    path = tmp_path / "bomb.bt"
    path.write_bytes(_BT_HEADER + _DEPTH_ONE_LEAF)
    octree = OctreeMap.from_bt(path)
    assert octree.leaf_depths.tolist() == [1]
    assert octree.cell_count(11) == 8**10 > MAX_CELLS
    with pytest.raises(OctreeError, match=r"cells\(11\) would hold 1073741824 cells"):
        octree.cells(11)
    with pytest.raises(OctreeError, match="MAX_CELLS"):
        octree.cells(16, center=[-1.0, -1.0, -1.0], radius=1.0)
    assert len(octree.cells(4).centers) == 8**3 == octree.cell_count(4)
    # point queries need no expansion at all
    assert octree.is_occupied([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]).tolist() == [True, False]


# -- the output folder, checked before the run, cleaned of an earlier run ---------------------
def test_out_that_is_a_file_fails_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    existing = tmp_path / "existing"
    existing.write_text("keep me")

    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the mission must not be simulated")

    monkeypatch.setattr(sys.modules["tpqp.simulation"], "simulate", no_run)
    code, err = _cli(["run", "bop", "--out", str(existing)], capsys)
    assert code == 2
    assert "exists and is not a folder" in err
    assert existing.read_text() == "keep me"


@pytest.mark.slow
def test_a_run_folder_keeps_no_file_of_an_earlier_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    for stale in ("compare.png", "replay.html", "report.png", "summary.json"):
        (out / stale).write_text("from another mission")
    (out / "notes.txt").write_text("mine")
    code = main(["run", "trap", "--out", str(out), "--quiet", "--no-replay", "--no-report"])
    capsys.readouterr()
    assert code in (0, 1)
    assert not (out / "compare.png").exists() and not (out / "replay.html").exists()
    assert not (out / "report.png").exists()
    assert json.loads((out / "summary.json").read_text())["mission"] == "trap"
    assert (out / "notes.txt").read_text() == "mine"
    # the folder's own mission.yaml can be run again into the same folder
    again = main(["run", str(out / "mission.yaml"), "--out", str(out), "--quiet", "--no-replay"])
    capsys.readouterr()
    assert again in (0, 1)
    assert yaml.safe_load((out / "mission.yaml").read_text())["name"] == "trap"
    assert (out / "report.png").is_file()
    with pytest.raises(RunError, match="is not a folder"):
        prepare_run_dir(out / "notes.txt")


# -- raw errors in the CLI: every input error is exit 2 with a message -----------------------
@pytest.mark.parametrize(
    ("angle", "phrase"),
    [
        ("ninety", "angle_deg: expected a number, got 'ninety'"),
        ([90, 0], "angle_deg: expected a number, got [90, 0]"),
        (True, "angle_deg: expected a number, got True"),
    ],
)
def test_angle_of_the_wrong_type_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], angle: Any, phrase: str
) -> None:
    document = _bop()
    _turn(document)["angle_deg"] = angle
    path = _write_mission(tmp_path, document)
    code, err = _cli(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert code == 2
    assert phrase in err


@pytest.mark.parametrize(
    ("written", "phrase"),
    [
        (
            "1e308",
            "YAML reads '1e308' as text (its floats need a dot and a signed exponent): write "
            "1.0e+308",
        ),
        ("1.0e308", "write 1.0e+308"),
        ("2E-3", "YAML reads '2E-3' as text"),
        ("'5.05'", "'5.05' is a string (quoted?): write the number without quotes"),
    ],
)
def test_a_number_yaml_reads_as_text_says_how_to_write_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], written: str, phrase: str
) -> None:
    text = bundled_missions()["bop"].read_text()
    path = tmp_path / "exponent.yaml"
    path.write_text(text.replace("position: [5.05, 0.0, 1.0]", f"position: [{written}, 0.0, 1.0]"))
    with pytest.raises(MissionError, match=re.escape(phrase)) as error:
        load_mission(path)
    assert "waypoints[0].position: expected numbers, got [" in str(error.value)
    code, err = _cli(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert code == 2 and phrase in err
    assert not (tmp_path / "out").exists()


def test_a_number_written_as_advised_gets_the_next_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = bundled_missions()["bop"].read_text()
    path = tmp_path / "far.yaml"
    path.write_text(text.replace("position: [5.05, 0.0, 1.0]", "position: [1.0e+308, 0.0, 1.0]"))
    assert load_mission(path).waypoints[0].position[0] == 1e308
    code, err = _cli(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert code == 2
    assert "waypoints[0] (north): position [1e+308, 0.0, 1.0] lies outside the base's" in err
    with pytest.raises(MissionError, match=r"timeout: expected a number, got '1e3'; YAML reads"):
        mission_from_dict(_bop(defaults={"inspection": {"timeout": "1e3"}}))


def test_non_utf8_mission_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"name: caf\xe9\nscene: bop\n")
    code, err = _cli(["run", str(path), "--out", str(tmp_path / "out")], capsys)
    assert code == 2
    assert "not UTF-8 text (byte 0xe9 at offset 9)" in err


def test_negative_seed_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "bop", "--seed", "-1", "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    assert "--seed: expected a non-negative integer, got -1" in capsys.readouterr().err
    with pytest.raises(RunError, match="seed must be a non-negative integer, got -1"):
        simulate("bop", seed=-1)
    with pytest.raises(RunError, match="seed must be a non-negative integer, got 1.5"):
        simulate("bop", seed=1.5)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("content", "phrase"),
    [
        (b"", "empty file (zero bytes)"),
        (b"PK\x03\x04" + bytes(20), "cannot be read (truncated or not an .npz)"),
        (b"\x93NUMPY", "cannot be read (truncated or not an .npz)"),
    ],
)
def test_broken_trajectory_given_to_replay_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, phrase: str
) -> None:
    (tmp_path / "trajectory.npz").write_bytes(content)
    code, err = _cli(["replay", str(tmp_path)], capsys)
    assert code == 2
    assert phrase in err


def test_truncated_real_trajectory_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    full = tmp_path / "full.npz"
    np.savez_compressed(full, t=np.arange(100) * 0.1, q=np.zeros((100, 8)))
    (tmp_path / "trajectory.npz").write_bytes(full.read_bytes()[:-40])
    code, err = _cli(["replay", str(tmp_path)], capsys)
    assert code == 2
    assert "truncated" in err


def test_mode_7_in_a_log_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    np.savez(
        tmp_path / "trajectory.npz",
        t=np.array([0.0, 0.1, 0.2]),
        mode=np.array([1, 7, 1]),
        q=np.zeros((3, 8)),
    )
    code, err = _cli(["replay", str(tmp_path)], capsys)
    assert code == 2
    assert "'mode' = 7 at step 1" in err


@pytest.mark.parametrize(
    ("summary", "phrase"),
    [
        ({"waypoints": "abc"}, "field waypoints must be a list of objects"),
        ({"waypoints": [{"position": [0, "x", 0]}]}, "waypoints[0].position must be a list of 3"),
        ({"waypoints": [{"mode": 7}]}, "waypoints[0].mode must be 1 or 2"),
        ({"solver_time_ms": {"median": "fast"}}, "solver_time_ms must be an object of numbers"),
    ],
)
def test_summary_of_the_wrong_shape_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], summary: dict[str, Any], phrase: str
) -> None:
    np.savez(tmp_path / "trajectory.npz", t=np.array([0.0, 0.1]), q=np.zeros((2, 8)))
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    code, err = _cli(["replay", str(tmp_path)], capsys)
    assert code == 2
    assert phrase in err


def test_an_internal_error_is_not_exit_1_or_2(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr("tpqp.viz.write_replay", broken)
    code, err = _cli(["replay", "anywhere"], capsys)
    assert code == EXIT_INTERNAL
    assert "ZeroDivisionError: a bug" in err and "internal error" in err


def test_trajectory_with_no_step_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    np.savez(tmp_path / "trajectory.npz", t=np.zeros(0), q=np.zeros((0, 8)))
    with pytest.raises(RunFileError, match=r"'t' is empty \(no step recorded\)"):
        load_run(tmp_path)
    code, err = _cli(["replay", str(tmp_path)], capsys)
    assert code == 2
    assert "trajectory.npz: 't' is empty" in err
    assert not (tmp_path / "replay.html").exists()


_SCENE_HEADER = b"# Octomap OcTree binary file\nid OcTree\nsize 81837\nres 0.03\ndata\n"


@pytest.mark.parametrize(
    ("name", "content", "phrase"),
    [
        ("scene.bt", _SCENE_HEADER + bytes(64), "scene.bt could not be read (truncated or corrupt"),
        (
            "scene.bt",
            _SCENE_HEADER.replace(b"size 81837", b"size -81837") + bytes(64),
            "header field size is '-81837', not a non-negative integer",
        ),
        ("scene.bt", b"\x89PNG\r\n\x1a\n" + bytes(64), "is not an OctoMap binary file"),
        ("mission.yaml", bytes(range(256)) * 3, "mission.yaml: not UTF-8 text (byte 0x80"),
        ("mission.yaml", b"[1, 2", "mission.yaml: not valid YAML"),
    ],
)
def test_replay_refuses_a_broken_scene_or_mission_file(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    content: bytes,
    phrase: str,
) -> None:
    run_dir = write_synthetic_run(tmp_path / "run", steps=20, compare=False)
    (run_dir / name).write_bytes(content)
    code, err = _cli(["replay", str(run_dir)], capsys)
    assert code == 2
    assert f"run file {name} cannot be read, no replay drawn" in err and phrase in err
    assert not (run_dir / "replay.html").exists()
    assert [p.name for p in run_dir.iterdir() if p.name.startswith(".")] == []


def test_a_refused_replay_keeps_the_earlier_page(tmp_path: Path) -> None:
    from tpqp.viz import write_replay

    run_dir = write_synthetic_run(tmp_path / "run", steps=20, compare=False)
    (run_dir / "replay.html").write_text("the earlier replay")
    (run_dir / "scene.bt").write_bytes(_SCENE_HEADER + bytes(64))
    with pytest.raises(RunFileError, match="scene.bt"):
        write_replay(run_dir)
    assert (run_dir / "replay.html").read_text() == "the earlier replay"


# -- silently accepted before ---------------------------------------------------------------
def test_duplicate_yaml_key_names_key_and_line(tmp_path: Path) -> None:
    text = bundled_missions()["bop"].read_text()
    path = tmp_path / "twice.yaml"
    path.write_text(text.replace("scene: bop\n", "scene: bop\nscene: trap\n", 1))
    line = path.read_text().splitlines().index("scene: trap") + 1
    with pytest.raises(MissionError, match=f"duplicate key 'scene' on line {line}"):
        load_mission(path)
    nested = tmp_path / "nested.yaml"
    nested.write_text(text.replace("kind: inspection,", "kind: inspection, kind: intervention,", 1))
    with pytest.raises(MissionError, match="duplicate key 'kind'"):
        load_mission(nested)


def test_waypoint_deep_inside_a_solid_of_the_bop() -> None:
    # (0, 0, 3) is inside the BOP stack's body, more than 0.1 m from any of its surfaces
    mission = mission_from_dict(_bop())
    inside = replace(mission.waypoints[0], position=np.array([0.0, 0.0, 3.0]))
    scene = load_scene("bop")
    with pytest.raises(MissionError, match=r"waypoints\[0\] \(north\).*inside a solid body"):
        check_against_scene(replace(mission, waypoints=(inside,)), scene, default_robot())
    check_against_scene(mission, scene, default_robot())  # the bundled waypoints are free


def test_start_and_waypoints_outside_the_workspace_box() -> None:
    mission = mission_from_dict(_bop())
    scene = load_scene("bop")
    robot = default_robot()
    start = mission.start.copy()
    start[0] = 25.0
    with pytest.raises(MissionError, match=r"start: base position \[25.0, .*lies outside"):
        check_against_scene(replace(mission, start=start), scene, robot)
    far = replace(mission.waypoints[0], position=np.array([40.0, 0.0, 1.0]))
    with pytest.raises(MissionError, match=r"waypoints\[0\].* outside the base's workspace box"):
        check_against_scene(replace(mission, waypoints=(far,)), scene, robot)


def test_urdf_with_lower_above_upper(tmp_path: Path) -> None:
    text = girona500_urdf().read_text()
    path = tmp_path / "crossed.urdf"
    path.write_text(text.replace('lower="-0.43" upper="1.54"', 'lower="1.54" upper="-0.43"', 1))
    with pytest.raises(ModelFileError, match=r"line \d+: joint 'joint1': <limit> has lower 1.54"):
        Robot.from_urdf(path)


# -- summary.json is valid JSON always ---------------------------------------------------------
def test_summary_json_never_holds_infinity() -> None:
    summary = {"min_clearance_m": float("inf"), "solver_time_ms": {"max": np.float64(np.nan)}}
    text = summary_json(summary)

    def refuse(constant: str) -> None:
        raise AssertionError(f"{constant} in summary.json")

    parsed = json.loads(text, parse_constant=refuse)
    assert parsed["min_clearance_m"] is None and parsed["solver_time_ms"]["max"] is None
    assert parsed["non_finite"] == ["min_clearance_m", "solver_time_ms.max"]


# -- messages that name the problem -------------------------------------------------------------
@pytest.mark.parametrize(
    ("old", "new", "phrase"),
    [
        ('type="revolute"', 'type="spinning"', "joint 'joint1' has type 'spinning'"),
        ('<joint name="joint1"', "<joint", r"line \d+: joint #\d+ has no name"),
        ('lower="-0.43"', 'lower="low"', "joint 'joint1': <limit lower='low'> is not a number"),
    ],
)
def test_invalid_urdf_names_joint_and_line(tmp_path: Path, old: str, new: str, phrase: str) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(girona500_urdf().read_text().replace(old, new, 1))
    with pytest.raises(ModelFileError, match=phrase):
        Robot.from_urdf(path)


@pytest.mark.parametrize(
    ("old", "new", "phrase"),
    [
        (
            '<axis xyz="0 0 1"/>',
            '<axis xyz="0 0 0"/>',
            "joint 'joint1': <axis xyz='0 0 0'> is the zero vector; a revolute joint",
        ),
        ('<axis xyz="0 0 1"/>', '<axis xyz="0 1"/>', "<axis xyz='0 1'> must be 3 finite numbers"),
        (
            'radius="0.154"',
            'radius="-0.154"',
            "link 'base_link', <visual>: <cylinder radius='-0.154'> must be a positive finite",
        ),
        ('length="1.54"', 'length="0"', "<cylinder length='0'> must be a positive finite length"),
        (
            'size="0.04 0.10 0.553"',
            'size="0.04 -0.10 0.553"',
            "<box size='0.04 -0.10 0.553'> must be 3 positive finite lengths [m]",
        ),
        ('size="0.04 0.10 0.553"', 'size="0.04 0.10"', "<box size='0.04 0.10'> must be 3 positive"),
        (
            'velocity="0.8"',
            'velocity="-0.8"',
            "joint 'joint1': <limit velocity='-0.8'> is negative; it must be >= 0",
        ),
        (
            'effort="30.0"',
            'effort="-30.0"',
            "joint 'joint1': <limit effort='-30.0'> is negative; it must be >= 0",
        ),
    ],
)
def test_urdf_axes_shapes_and_limits_that_make_no_sense(
    tmp_path: Path, old: str, new: str, phrase: str
) -> None:
    path = tmp_path / "odd.urdf"
    path.write_text(girona500_urdf().read_text().replace(old, new, 1))
    # the line named: the shape's own line, or the <joint> tag of a joint's axis or limit
    joint_field = old.startswith(("<axis", "velocity", "effort"))
    tag = '<joint name="joint1"' if joint_field else new
    line = next(i for i, row in enumerate(path.read_text().splitlines(), 1) if tag in row)
    with pytest.raises(ModelFileError, match=re.escape(f"odd.urdf, line {line}: ")) as error:
        Robot.from_urdf(path)
    assert phrase in str(error.value) and "Pinocchio" not in str(error.value)


def test_urdf_sphere_radius_in_a_collision_shape(tmp_path: Path) -> None:
    path = tmp_path / "sphere.urdf"
    path.write_text(
        re.sub(
            r'(<collision name="lower_hull">\s*<origin[^>]*>\s*<geometry>)<cylinder[^>]*>',
            r'\1<sphere radius="nan"/>',
            girona500_urdf().read_text(),
            count=1,
        )
    )
    with pytest.raises(ModelFileError, match=r"link 'base_link', <collision>: <sphere radius='nan"):
        Robot.from_urdf(path)


def test_urdf_parts_the_parser_skips_are_named(tmp_path: Path) -> None:
    # urdfdom reports a bad number on stderr and goes on without the element: not accepted
    text = girona500_urdf().read_text()
    path = tmp_path / "three.urdf"
    path.write_text(re.sub(r'<origin xyz="[^"]+"', '<origin xyz="1 2 three"', text, count=1))
    with pytest.raises(ModelFileError, match=r"URDF parser reported .*\[three\]"):
        Robot.from_urdf(path)


@pytest.mark.parametrize("resolution", [b"0", b"-0.1", b"nan"])
def test_bt_resolution_is_named(tmp_path: Path, resolution: bytes) -> None:
    path = tmp_path / "res.bt"
    path.write_bytes(_BT_HEADER.replace(b"res 0.1", b"res " + resolution) + _DEPTH_ONE_LEAF)
    with pytest.raises(OctreeError, match=r"header field res \(resolution\) is"):
        OctreeMap.from_bt(path)


@pytest.mark.parametrize("resolution", [b"1e300", b"1001", b"1e-320"])
def test_bt_resolution_out_of_range_is_named(tmp_path: Path, resolution: bytes) -> None:
    path = tmp_path / "huge.bt"
    path.write_bytes(_BT_HEADER.replace(b"res 0.1", b"res " + resolution) + _DEPTH_ONE_LEAF)
    phrase = f"huge.bt: header field res (resolution) is {resolution.decode()} m; it must be "
    with pytest.raises(OctreeError, match=re.escape(phrase + "within 1e-06..1000 m")):
        OctreeMap.from_bt(path)
    with pytest.raises(OctreeError, match=re.escape("resolution must be a number within")):
        OctreeMap.from_points(np.zeros((1, 3)), resolution=float(resolution))
    path.write_bytes(_BT_HEADER.replace(b"res 0.1", b"res 1000") + _DEPTH_ONE_LEAF)
    assert OctreeMap.from_bt(path).resolution == 1000.0  # the bound itself is a map


# -- wrong types in the Python API ------------------------------------------------------------
def test_wrong_types_in_the_api_are_named() -> None:
    with pytest.raises(SolverSettingsError, match="damping must be a number, got '0.1'"):
        RecursiveSolver(damping="0.1")  # type: ignore[arg-type]
    robot = default_robot()
    state = robot.state(robot.neutral())
    with pytest.raises(UnknownFrameError, match=r"frame name must be a string, got \['tool'\]"):
        state.frame_position(["tool"])  # type: ignore[arg-type]
    assert not robot.has_frame(["tool"])  # type: ignore[arg-type]
    with pytest.raises(LevelError, match="A is not a rectangular array of numbers"):
        Level(A=[[1.0, 2.0], [3.0]], lower=[0.0, 0.0], upper=[1.0, 1.0])  # type: ignore[arg-type]
    with pytest.raises(LevelError, match="lower must be numbers, got the string"):
        Level(A=[[1.0, 2.0]], lower="0", upper=[1.0])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("index", "value", "phrase"),
    [
        (5, 1e308, "q[5] (joint2) = 1e+308 is beyond +-1e+06 (m or rad)"),
        (0, -2e6, "q[0] (base_x) = -2e+06 is beyond +-1e+06 (m or rad)"),
        (3, np.inf, "non-finite entries at indices [3]"),
    ],
)
def test_configuration_too_large_for_the_kinematics(index: int, value: float, phrase: str) -> None:
    robot = default_robot()
    q = robot.neutral()
    q[index] = value
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning before the error
        with pytest.raises(ConfigurationError, match=re.escape(phrase)):
            robot.state(q)
    q[index] = 0.9e6 if index < 4 else 1.0
    assert np.isfinite(robot.state(q).frame_position("tool")).all()
    with pytest.raises(ConfigurationError, match=re.escape("q[0] (base_x) = 1e+299 is beyond")):
        robot.state(robot.neutral()).integrate(np.full(robot.nv, 1e300), 0.1)


@pytest.mark.parametrize(
    ("A", "lower", "upper", "phrase"),
    [
        ([[1e300]], [1e300], [1e300], "level 'big': A[0, 0] = 1e+300 is beyond +-1e+150"),
        ([[1.0, 1.0]], [1e300], [1e300], "level 'big': row 0 has target 1e+300, beyond +-1e+150"),
        ([[1.0], [1.0]], [0.0, -1e200], [1.0, np.inf], "row 1 has lower bound -1e+200, beyond"),
        ([[1.0]], [-np.inf], [1e151], "row 0 has upper bound 1e+151, beyond +-1e+150"),
    ],
)
def test_level_rows_too_large_for_the_solvers(
    A: list[list[float]], lower: list[float], upper: list[float], phrase: str
) -> None:
    rows, low, high = np.array(A), np.array(lower), np.array(upper)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning before the error
        with pytest.raises(LevelError, match=re.escape(phrase)):
            Level(rows, low, high, name="big")
        with pytest.raises(LevelError, match=re.escape(phrase)):
            Level.from_finite_rows(rows, low, high, "big", matrix_checked=True)
    # at the bound the solvers still answer exactly
    level = Level(np.array([[1e150, 1e150]]), np.array([1e150]), np.array([1e150]), name="edge")
    for solver in (RecursiveSolver(), HQPSolver()):
        result = solver.solve([level])
        np.testing.assert_allclose(result.dq, [0.5, 0.5])
        assert result.success


@pytest.mark.parametrize(
    ("build", "phrase"),
    [
        (lambda: HQPSolver(cache_size="big"), "cache_size must be an integer >= 1, got 'big'"),
        (lambda: HQPSolver(max_iter="many"), "max_iter must be an integer >= 1, got 'many'"),
        (lambda: HQPSolver(proximal_steps=2.5), "proximal_steps must be an integer >= 0, got 2.5"),
        (lambda: HQPSolver(iteration_budget=True), "iteration_budget must be an integer >= 1"),
        (lambda: HQPSolver(closed_form="no"), "closed_form must be True or False, got 'no'"),
        (lambda: RecursiveSolver(max_passes="ten"), "max_passes must be an integer >= 1"),
        (lambda: RecursiveSolver(max_passes=np.inf), "max_passes must be an integer >= 1, got inf"),
    ],
)
def test_solver_settings_of_the_wrong_type_are_named(build: Any, phrase: str) -> None:
    with pytest.raises(SolverSettingsError, match=re.escape(phrase)):
        build()


def test_unknown_solver_settings_are_named_with_the_valid_ones() -> None:
    from tpqp.errors import UnknownSettingError
    from tpqp.solvers import make_solver, solver_settings

    with pytest.raises(UnknownSettingError, match=re.escape("(did you mean 'damping'?)")) as info:
        make_solver("hqp", dampin=0.1)
    message = str(info.value)
    assert message.startswith("solver 'hqp' has no setting 'dampin'")
    assert "valid settings: backend, damping, eps_abs" in message
    assert isinstance(info.value, TypeError) and isinstance(info.value, SolverSettingsError)
    with pytest.raises(UnknownSettingError, match="solver 'recursive' has no setting 'backend';"):
        make_solver("Recursive", backend="daqp")
    with pytest.raises(UnknownSettingError, match="has no settings 'zzz', 'yyy'; valid"):
        make_solver("hqp", zzz=1, yyy=2)
    assert "activation" in solver_settings("recursive") and "self" not in solver_settings("hqp")
    assert make_solver("hqp", max_iter=10.0, closed_form=np.True_).max_iter == 10


def _api_cases() -> list[tuple[str, Any, type[Exception], str]]:
    from tpqp import ControllerSettings
    from tpqp.robot import WorkspaceBox
    from tpqp.tasks import EndEffectorPose, JointLimits, Posture, VehicleYaw

    robot = default_robot()
    octree = load_scene("trap").octree
    state = robot.state(robot.neutral())
    return [
        ("task gain", lambda: EndEffectorPose("tool", gain="2"), TaskError, "gain '2' is not"),
        ("yaw gain", lambda: VehicleYaw(0.0, gain=[1.0]), TaskError, "gain [1.0] is not"),
        ("buffer", lambda: JointLimits(robot, buffer="x"), TaskError, "buffer 'x' is not"),
        ("posture", lambda: Posture(robot, [[0.0] * 4, [0.0] * 3]), TaskError, "not a vector"),
        ("dt", lambda: state.integrate(np.zeros(8), "0.1"), ConfigurationError, "dt must be"),
        ("box", lambda: WorkspaceBox(lower="abc"), ConfigurationError, "bounds must be numbers"),
        ("settings", lambda: ControllerSettings(pose_gain="1"), TaskError, "pose_gain must be"),
        ("center", lambda: octree.cells(11, center="abc", radius=1.0), OctreeError, "string"),
        ("radius", lambda: octree.cells(11, center=[0, 0, 0], radius="1"), OctreeError, "'1'"),
        ("points", lambda: octree.is_occupied([[0, 0], [1]]), OctreeError, "array of numbers"),
        ("cloud", lambda: OctreeMap.from_points("abc"), OctreeError, "point cloud must be"),
        ("mission", lambda: load_mission(3), MissionError, "bundled name or a path, got 3"),
        ("urdf", lambda: Robot.from_urdf(3), ModelFileError, "str or a Path, got 3"),
    ]


@pytest.mark.parametrize("index", range(13))
def test_more_wrong_types_in_the_api_are_named(index: int) -> None:
    label, call, error, phrase = _api_cases()[index]
    with pytest.raises(error, match=re.escape(phrase)):
        call()


# -- orientations people type ------------------------------------------------------------------
def test_four_decimal_quaternion_is_normalised_with_a_warning() -> None:
    document = _bop()
    document["waypoints"][1]["quaternion"] = [0.0, 0.0, -0.9239, 0.3827]
    with pytest.warns(TpqpWarning, match=r"waypoints\[1\].quaternion: quaternion norm 1.00002"):
        mission = mission_from_dict(document)
    assert np.linalg.norm(mission.waypoints[1].quaternion) == pytest.approx(1.0, abs=1e-12)
    document["waypoints"][1]["quaternion"] = [0.0, 0.0, -0.93, 0.39]
    with pytest.raises(MissionError, match="must have unit norm, got norm 1.008"):
        mission_from_dict(document)


def test_yaw_and_rpy_degrees_give_the_same_orientation_as_the_quaternion() -> None:
    exact = mission_from_dict(_bop())
    document = _bop()
    east = document["waypoints"][2]  # a yaw of -90 degrees
    del east["quaternion"]
    east["yaw_deg"] = -90
    grasp = next(w for w in document["waypoints"] if w["name"] == "grasp")
    del grasp["quaternion"]
    grasp["rpy_deg"] = [0.0, 90.0, 180.0]  # tool pointing south (-x world)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        typed = mission_from_dict(document)
    for index in (2, [w.name for w in exact.waypoints].index("grasp")):
        q_exact, q_typed = exact.waypoints[index].quaternion, typed.waypoints[index].quaternion
        assert abs(float(np.dot(q_exact, q_typed))) == pytest.approx(1.0, abs=1e-9)
    east["quaternion"] = [0.0, 0.0, 0.0, 1.0]
    with pytest.raises(MissionError, match="give the orientation exactly once"):
        mission_from_dict(document)
