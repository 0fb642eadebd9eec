"""ROS 2 bags of runs (``tpqp export RUN_DIR --bag``, ``tpqp run --bag``, campaign ``--bags``).

One short run (the end of the bop mission: the panel stand-off, then the pre-grasp in mode 2,
about 170 steps) is shared by the module; its bag is written once per distro and read back
with rosbags' Reader and, independently, with the ``mcap`` library.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

import tpqp
from tpqp.cli import ROS_DISTROS, main
from tpqp.errors import ExportError, RunFileError
from tpqp.mission import bundled_missions, load_mission
from tpqp.octree import OctreeMap, mode_depths
from tpqp.robot import Robot
from tpqp.ros import (
    DEFAULT_DISTRO,
    DISTROS,
    MAP_FRAME,
    TOPICS,
    WORLD_FRAME,
    foxglove_layout,
    rviz_config,
    write_bag,
)
from tpqp.ros.messages import typestore
from tpqp.runs import load_run

rosbag2 = pytest.importorskip("rosbags.rosbag2")

# the bop mission from the panel stand-off on: q where the full bop run reaches it
PANEL_START = [2.282, -4.802, 1.531, 1.532, 0.039, 0.926, 0.645, 0.0]
PER_STEP = [t.name for t in TOPICS if not t.latched]
LATCHED = [t.name for t in TOPICS if t.latched]
SAMPLED_STEPS = (0, 1, 37, 90, -1)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("rosbag_run")
    document = yaml.safe_load(bundled_missions()["bop"].read_text())
    by_name = {w["name"]: w for w in document["waypoints"]}
    document.update(
        name="bop_panel",
        start=PANEL_START,
        waypoints=[by_name["panel_standoff"], by_name["pre_grasp"]],
    )
    mission = folder / "bop_panel.yaml"
    mission.write_text(yaml.safe_dump(document, sort_keys=False))
    return tpqp.simulate(mission, seed=0).write(folder / "run")


@pytest.fixture(scope="module")
def run(run_dir: Path) -> Any:
    return load_run(run_dir)


@pytest.fixture(scope="module", params=DISTROS)
def bag(request: pytest.FixtureRequest, run_dir: Path, robot: Robot) -> dict[str, Any]:
    """The run's bag in one distro, read back with rosbags: messages per topic, in order."""
    distro = request.param
    out = run_dir.parent / f"bag_{distro}"
    info = write_bag(run_dir, out, distro=distro, robot=robot)
    store = typestore(distro)
    messages: dict[str, list[tuple[int, Any]]] = {}
    with rosbag2.Reader(out) as reader:
        connections = {c.topic: c for c in reader.connections}
        for connection, t, raw in reader.messages():
            message = store.deserialize_cdr(raw, connection.msgtype)
            messages.setdefault(connection.topic, []).append((t, message))
    return {
        "distro": distro,
        "path": out,
        "info": info,
        "connections": connections,
        "messages": messages,
    }


def only(bag: dict[str, Any], topic: str) -> Any:
    (entry,) = bag["messages"][topic]
    return entry[1]


def step_message(bag: dict[str, Any], topic: str, step: int) -> Any:
    return bag["messages"][topic][step][1]


def xyz(point: Any) -> list[float]:
    return [point.x, point.y, point.z]


def stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


# -- structure ----------------------------------------------------------------------------------
def test_topics_types_and_counts(bag: dict[str, Any], run: Any) -> None:
    connections = bag["connections"]
    assert list(connections) == [t.name for t in TOPICS]
    for topic in TOPICS:
        assert connections[topic.name].msgtype == topic.msgtype
        expected = 1 if topic.latched else run.steps
        assert connections[topic.name].msgcount == expected, topic.name
        assert len(bag["messages"].get(topic.name, [])) == expected, topic.name
    assert bag["info"].messages == {t.name: connections[t.name].msgcount for t in TOPICS}
    assert bag["info"].steps == run.steps


def test_latched_topics_are_transient_local(bag: dict[str, Any]) -> None:
    from rosbags.interfaces import QosDurability

    for topic in TOPICS:
        (qos,) = bag["connections"][topic.name].ext.offered_qos_profiles
        expected = QosDurability.TRANSIENT_LOCAL if topic.latched else QosDurability.VOLATILE
        assert qos.durability == expected, topic.name
    assert set(LATCHED) >= {"/robot_description", "/tf_static", "/tpqp/cells"}


def test_the_folder_is_rosbag2_metadata_8_with_one_mcap_file(bag: dict[str, Any]) -> None:
    path = bag["path"]
    assert sorted(p.name for p in path.iterdir()) == sorted(["metadata.yaml", f"{path.name}.mcap"])
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 8
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [f"{path.name}.mcap"]
    assert not [p for p in path.parent.iterdir() if p.name.startswith(f".{path.name}-")]


def test_stamps_and_log_times_are_the_simulated_time(bag: dict[str, Any], run: Any) -> None:
    t_ns = np.rint(run.t * 1e9).astype(np.int64)
    clock = bag["messages"]["/clock"]
    assert [t for t, _ in clock] == t_ns.tolist()
    assert [m.clock.sec * 10**9 + m.clock.nanosec for _, m in clock] == t_ns.tolist()
    for topic in ("/tf", "/tpqp/target", "/tpqp/levels", "/joint_states"):
        entries = bag["messages"][topic]
        assert [t for t, _ in entries] == t_ns.tolist(), topic
        for step in SAMPLED_STEPS:
            message = entries[step][1]
            header = message.transforms[0].header if topic == "/tf" else message.header
            assert stamp_ns(header) == t_ns[step], topic
    for topic in LATCHED:
        assert bag["messages"][topic][0][0] == t_ns[0]


# -- robot and transforms -----------------------------------------------------------------------
def test_robot_description_parses_with_the_runs_joints(bag: dict[str, Any], robot: Robot) -> None:
    yourdfpy = pytest.importorskip("yourdfpy")
    text = only(bag, "/robot_description").data
    assert text == robot.urdf_path.read_text()
    model = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False, build_scene_graph=False)
    moving = [j.name for j in model.robot.joints if j.type != "fixed"]
    assert moving == robot.dof_names[4:]
    assert model.robot.name == robot.name


def _tree(bag: dict[str, Any], step: int) -> dict[str, tuple[str, np.ndarray]]:
    """child frame -> (parent frame, 4x4 pose of the child in the parent) at one step."""
    tree = {}
    transforms = [*only(bag, "/tf_static").transforms]
    transforms += step_message(bag, "/tf", step).transforms
    for message in transforms:
        matrix = np.eye(4)
        r = message.transform.rotation
        v = message.transform.translation
        matrix[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
        matrix[:3, 3] = [v.x, v.y, v.z]
        assert message.child_frame_id not in tree, "a frame with two parents"
        tree[message.child_frame_id] = (message.header.frame_id, matrix)
    return tree


def _pose_in(tree: dict[str, tuple[str, np.ndarray]], frame: str, root: str) -> np.ndarray:
    pose = np.eye(4)
    while frame != root:
        parent, local = tree[frame]
        pose = local @ pose
        frame = parent
    return pose


def test_tf_composes_to_the_trajectory(bag: dict[str, Any], run: Any, robot: Robot) -> None:
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False, build_scene_graph=False)
    joints = {j.child: j for j in urdf.robot.joints}
    q = run.arrays["q"]
    enu_from_ned = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    for step in SAMPLED_STEPS:
        tree = _tree(bag, step)
        assert tree[WORLD_FRAME][0] == MAP_FRAME
        np.testing.assert_allclose(tree[WORLD_FRAME][1][:3, :3], enu_from_ned, atol=1e-12)
        # the base: x, y, z and yaw of the run, in the NED world
        base = _pose_in(tree, "base_link", WORLD_FRAME)
        np.testing.assert_allclose(base[:3, 3], q[step, :3], atol=1e-9)
        yaw = math.atan2(base[1, 0], base[0, 0])
        assert abs(math.remainder(yaw - q[step, 3], 2 * math.pi)) < 1e-9
        np.testing.assert_allclose(base[2, :3], [0.0, 0.0, 1.0], atol=1e-12)
        # each arm joint: its URDF origin, then a rotation of q about its axis
        for index, name in enumerate(robot.dof_names[4:]):
            joint = next(j for j in joints.values() if j.name == name)
            parent, local = tree[joint.child]
            assert parent == joint.parent
            turn = np.linalg.inv(joint.origin) @ local
            np.testing.assert_allclose(turn[:3, 3], 0.0, atol=1e-9)
            rotvec = Rotation.from_matrix(turn[:3, :3]).as_rotvec()
            np.testing.assert_allclose(rotvec, q[step, 4 + index] * joint.axis, atol=1e-9)
        # and the whole chain lands the tool where the run logged it (map = ENU of world_ned)
        tool = _pose_in(tree, "tool", MAP_FRAME)
        expected = enu_from_ned @ run.arrays["tool_position"][step]
        np.testing.assert_allclose(tool[:3, 3], expected, atol=1e-9)


def test_static_transforms_are_the_fixed_joints(bag: dict[str, Any], robot: Robot) -> None:
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False, build_scene_graph=False)
    fixed = {(j.parent, j.child): j.origin for j in urdf.robot.joints if j.type == "fixed"}
    static = {(m.header.frame_id, m.child_frame_id): m for m in only(bag, "/tf_static").transforms}
    assert set(static) == {(MAP_FRAME, WORLD_FRAME), *fixed}
    moving = {(m.header.frame_id, m.child_frame_id) for m in step_message(bag, "/tf", 0).transforms}
    assert moving == {(WORLD_FRAME, "base_link")} | {
        (j.parent, j.child) for j in urdf.robot.joints if j.type != "fixed"
    }
    for key, origin in fixed.items():
        v = static[key].transform.translation
        np.testing.assert_allclose([v.x, v.y, v.z], origin[:3, 3], atol=1e-12)


def test_joint_states_are_the_arm_joints(bag: dict[str, Any], run: Any, robot: Robot) -> None:
    entries = bag["messages"]["/joint_states"]
    for step in SAMPLED_STEPS:
        message = entries[step][1]
        assert list(message.name) == robot.dof_names[4:]
        np.testing.assert_array_equal(message.position, run.arrays["q"][step, 4:])
        np.testing.assert_array_equal(message.velocity, run.arrays["dq"][step, 4:])


# -- the scene ----------------------------------------------------------------------------------
def test_cells_are_the_maps_cells_at_each_modes_depth(bag: dict[str, Any], run_dir: Path) -> None:
    octree = OctreeMap.from_bt(run_dir / "scene.bt")
    mission = load_mission(run_dir / "mission.yaml")
    depths = mode_depths(octree.resolution, mission.mode_cell_size)
    expected = {
        "mode1": octree.cells(depths[1]),
        "mode2": octree.cells(
            depths[2], center=mission.intervention_center, radius=mission.intervention_radius
        ),
        "structure": octree.cells(depths[2]),
    }
    markers = {m.ns: m for m in only(bag, "/tpqp/cells").markers}
    assert set(markers) == set(expected)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert len(markers["mode1"].points) == summary["obstacle_cells"]["1"]
    for ns, cells in expected.items():
        marker = markers[ns]
        assert marker.type == 6 and marker.header.frame_id == WORLD_FRAME  # CUBE_LIST
        points = np.array([[p.x, p.y, p.z] for p in marker.points])
        assert len(points) == len(cells.centers), ns
        np.testing.assert_allclose(
            points[np.lexsort(points.T)],
            np.asarray(cells.centers)[np.lexsort(np.asarray(cells.centers).T)],
            atol=1e-12,
        )
        size = cells.size * (0.9 if ns == "structure" else 1.0)
        assert (marker.scale.x, marker.scale.y, marker.scale.z) == pytest.approx((size,) * 3)
        q = marker.pose.orientation
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)


def test_spheres_follow_the_robot_and_its_activity(
    bag: dict[str, Any], run: Any, robot: Robot
) -> None:
    modes = run.arrays["mode"]
    assert set(modes.tolist()) == {1, 2}
    red = set()
    for step in range(run.steps):
        mode = int(modes[step])
        message = step_message(bag, "/tpqp/spheres", step)
        clear, *spheres = message.markers
        assert clear.action == 3  # DELETEALL, then the active mode's spheres
        sphere_set = robot.safety_spheres(mode)
        assert [m.ns for m in spheres] == [f"mode{mode}_spheres"] * len(sphere_set)
        active = run.arrays[f"sphere_active_{mode}"][step]
        is_red = [m.color.r > 0.8 and m.color.g < 0.4 for m in spheres]
        assert is_red == active.tolist()
        red |= {(mode, i) for i, on in enumerate(active) if on}
        if step in (0, 37, run.steps - 1):
            centers = robot.state(run.arrays["q"][step]).sphere_centers(sphere_set)
            got = np.array(
                [[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in spheres]
            )
            np.testing.assert_allclose(got, centers, atol=1e-9)
            np.testing.assert_allclose([m.scale.x for m in spheres], 2 * sphere_set.radii)
    assert red, "the run has active spheres: the test must see some"


def test_waypoints_route_path_and_target(bag: dict[str, Any], run: Any, run_dir: Path) -> None:
    mission = load_mission(run_dir / "mission.yaml")
    markers = only(bag, "/tpqp/waypoints").markers
    names = [m.text for m in markers if m.ns == "waypoint_names"]
    assert names == [f"{i} {w.name}" for i, w in enumerate(mission.waypoints)]
    x_axes = [m for m in markers if m.ns == "waypoint_x"]
    for marker, waypoint in zip(x_axes, mission.waypoints, strict=True):
        p, o = marker.pose.position, marker.pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], waypoint.position)
        np.testing.assert_allclose(
            np.abs(np.dot([o.x, o.y, o.z, o.w], waypoint.quaternion)), 1.0, atol=1e-9
        )
    assert only(bag, "/tpqp/route").markers == []  # no leg of this run was planned
    path = only(bag, "/tpqp/tool_path")
    assert path.header.frame_id == WORLD_FRAME and len(path.poses) == run.steps
    points = np.array(
        [[s.pose.position.x, s.pose.position.y, s.pose.position.z] for s in path.poses]
    )
    np.testing.assert_array_equal(points, run.arrays["tool_position"])
    for step in SAMPLED_STEPS:
        target = step_message(bag, "/tpqp/target", step)
        p, o = target.pose.position, target.pose.orientation
        np.testing.assert_array_equal([p.x, p.y, p.z], run.arrays["target_position"][step])
        goal = mission.waypoints[int(run.arrays["waypoint"][step])].quaternion
        np.testing.assert_allclose([o.x, o.y, o.z, o.w], goal)


def test_levels_carry_residuals_and_active_rows(bag: dict[str, Any], run: Any) -> None:
    for step in SAMPLED_STEPS:
        message = step_message(bag, "/tpqp/levels", step)
        assert [s.name for s in message.status] == run.level_names
        for level, status in enumerate(message.status):
            values = {kv.key: kv.value for kv in status.values}
            assert float(values["residual"]) == run.arrays["level_residual"][step, level]
            assert int(values["active_rows"]) == run.arrays["level_active"][step, level]
            assert int(values["rows"]) == run.arrays["level_rows"][step, level]
            assert int(values["priority"]) == level


# -- read independently -------------------------------------------------------------------------
def test_the_mcap_library_reads_the_same_messages(bag: dict[str, Any], run: Any) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = bag["path"].glob("*.mcap")
    counts: dict[str, int] = {}
    schemas = {}
    qos = {}
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name
            qos[channel.topic] = channel.metadata.get("offered_qos_profiles", "")
            if channel.topic == "/tpqp/cells":
                assert {m.ns for m in decoded.markers} == {"mode1", "mode2", "structure"}
            if channel.topic == "/joint_states" and counts[channel.topic] == 1:
                np.testing.assert_array_equal(decoded.position, run.arrays["q"][0, 4:])
                assert message.log_time == 0
    assert counts == {t.name: 1 if t.latched else run.steps for t in TOPICS}
    assert schemas == {t.name: t.msgtype for t in TOPICS}
    for topic in TOPICS:  # rosbag2 keeps the QoS in the channel metadata, where play reads it
        assert ("durability: 1" in qos[topic.name]) == topic.latched, topic.name


def test_the_distros_write_their_own_marker_definition(tmp_path: Path, run_dir: Path) -> None:
    """Jazzy's Marker has ARROW_STRIP, Humble's does not: each bag carries its store's."""
    from mcap.reader import make_reader

    definitions = {}
    for distro in DISTROS:
        out = tmp_path / distro
        write_bag(run_dir, out, distro=distro)
        with next(out.glob("*.mcap")).open("rb") as stream:
            summary = make_reader(stream).get_summary()
        assert summary is not None
        (marker,) = [
            s for s in summary.schemas.values() if s.name == "visualization_msgs/msg/MarkerArray"
        ]
        definitions[distro] = marker.data.decode()
    assert "ARROW_STRIP" in definitions["jazzy"]
    assert "ARROW_STRIP" not in definitions["humble"]


# -- bad inputs ---------------------------------------------------------------------------------
def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def _copy_run(run_dir: Path, to: Path, skip: tuple[str, ...] = ()) -> Path:
    to.mkdir()
    for name in ("summary.json", "trajectory.npz", "scene.bt", "mission.yaml"):
        if name not in skip:
            (to / name).write_bytes((run_dir / name).read_bytes())
    return to


@pytest.mark.parametrize("damage", ["missing", "truncated", "empty", "no folder"])
def test_a_bad_run_folder_is_named_and_leaves_no_bag(
    damage: str, run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "damaged"
    if damage != "no folder":
        _copy_run(run_dir, folder, skip=("trajectory.npz",))
        if damage == "truncated":
            data = (run_dir / "trajectory.npz").read_bytes()
            (folder / "trajectory.npz").write_bytes(data[: len(data) // 2])
        elif damage == "empty":
            (folder / "trajectory.npz").write_bytes(b"")
    out = tmp_path / "out" / "bag"
    with pytest.raises(RunFileError, match="trajectory.npz"):
        write_bag(folder, out)
    assert main(["export", str(folder), "--bag", "--out", str(out)]) == 2
    assert "trajectory.npz" in capsys.readouterr().err
    assert not out.exists() and not (folder / "bag").exists()
    if out.parent.exists():
        assert list(out.parent.iterdir()) == []


def test_a_missing_array_or_map_is_named(run_dir: Path, tmp_path: Path) -> None:
    folder = _copy_run(run_dir, tmp_path / "no_map", skip=("scene.bt",))
    with pytest.raises(ExportError, match="scene.bt"):
        write_bag(folder)
    assert sorted(p.name for p in folder.iterdir()) == [
        "mission.yaml",
        "summary.json",
        "trajectory.npz",
    ]
    folder = _copy_run(run_dir, tmp_path / "no_spheres")
    with np.load(folder / "trajectory.npz") as archive:
        arrays = {k: archive[k] for k in archive.files if k != "sphere_active_2"}
    np.savez_compressed(folder / "trajectory.npz", **arrays)
    with pytest.raises(RunFileError, match="sphere_active_2"):
        write_bag(folder)
    assert not (folder / "bag").exists() and _leftovers(folder) == []


def test_an_existing_out_is_refused_and_kept(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ExportError, match="exists"):
        write_bag(run_dir, out)
    assert main(["export", str(run_dir), "--bag", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    file_out = tmp_path / "a_file"
    file_out.write_text("x")
    assert main(["export", str(run_dir), "--bag", "--out", str(file_out)]) == 2
    assert file_out.read_text() == "x"
    with pytest.raises(ExportError, match="not a rosbag2 folder"):
        write_bag(run_dir, out, replace=True)  # replace only ever replaces a bag
    with pytest.raises(ExportError, match="distro"):
        write_bag(run_dir, tmp_path / "new", distro="rolling")
    assert not (tmp_path / "new").exists()
    assert _leftovers(tmp_path) == []


def test_a_failure_while_writing_leaves_no_partial_bag(
    run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tpqp.ros.bag as module

    real = module.MessageFactory.serialize
    calls = iter(range(10**6))

    def failing(self: Any, message: Any) -> bytes:
        if next(calls) == 500:  # well into the per-step messages: the .mcap file exists
            raise OSError("disk full")
        return real(self, message)

    monkeypatch.setattr(module.MessageFactory, "serialize", failing)
    out = tmp_path / "bag"
    with pytest.raises(OSError, match="disk full"):
        write_bag(run_dir, out)
    assert list(tmp_path.iterdir()) == []


# -- command line, runs and campaigns -----------------------------------------------------------
def test_cli_export_writes_the_default_bag(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _copy_run(run_dir, tmp_path / "run")
    assert main(["export", str(folder), "--bag", "--ros-distro", "jazzy"]) == 0
    printed = capsys.readouterr().out
    assert "ROS 2 bag (jazzy)" in printed and "/joint_states" in printed
    assert (folder / "bag" / "metadata.yaml").is_file()
    assert main(["export", str(folder), "--bag"]) == 2  # the default bag exists now
    with pytest.raises(SystemExit) as exit_info:
        main(["export", str(folder)])  # no format chosen
    assert exit_info.value.code == 2
    assert ROS_DISTROS == DISTROS and ROS_DISTROS[0] == DEFAULT_DISTRO


def _mission_near_start(folder: Path) -> Path:
    start = [8.0, 0.0, 0.3, -math.pi, 0.0, 0.0, 0.0, 0.0]
    tool = Robot.girona500().state(np.array(start)).frame_position("tool")
    document = {
        "name": "near",
        "scene": "bop",
        "start": start,
        "waypoints": [
            {
                "name": "near",
                "kind": "inspection",
                "position": [float(v) for v in tool + np.array([-0.3, 0.0, 0.0])],
                "quaternion": [0.0, 0.0, 1.0, 0.0],
                "timeout": 40.0,
            }
        ],
    }
    path = folder / "near.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def test_tpqp_run_bag_writes_into_the_run_folder(tmp_path: Path) -> None:
    mission = _mission_near_start(tmp_path)
    out = tmp_path / "out"
    command = ["run", str(mission), "--out", str(out), "--quiet", "--no-replay", "--no-report"]
    assert main([*command, "--bag", "--ros-distro", "jazzy"]) == 0
    steps = load_run(out).steps
    with rosbag2.Reader(out / "bag") as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/tf"] == counts["/joint_states"] == steps
    assert main(command) == 0  # a new run into the folder removes the earlier run's bag
    assert not (out / "bag").exists()
    (out / "bag").mkdir()  # not a bag: refused before the run, and kept
    (out / "bag" / "notes.txt").write_text("mine")
    assert main([*command, "--bag"]) == 2
    assert [p.name for p in (out / "bag").iterdir()] == ["notes.txt"]


def test_campaign_bags_one_per_run(tmp_path: Path) -> None:
    from tpqp.campaign import run_campaign

    mission = _mission_near_start(tmp_path)
    result = run_campaign(
        [mission], tmp_path / "campaign", ["recursive"], (0,), workers=1, progress=False, bags=True
    )
    (row,) = result.rows
    assert row["status"] == "done"
    folder = tmp_path / "campaign" / "runs" / "near" / "recursive_direct_seed0"
    assert sorted(p.name for p in folder.iterdir()) == ["bag", "summary.json", "trajectory.npz"]
    with rosbag2.Reader(folder / "bag") as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/tf"] == load_run(folder).steps
    assert _leftovers(folder.parent) == []


# -- the viewer configurations ------------------------------------------------------------------
def _rviz_displays(config: dict[str, Any]) -> Iterator[dict[str, Any]]:
    yield from config["Visualization Manager"]["Displays"]


def test_the_rviz_config_shows_the_bag() -> None:
    config = yaml.safe_load(rviz_config().read_text())
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"] == MAP_FRAME
    latched = {t.name: t.latched for t in TOPICS}
    shown = {}
    for display in _rviz_displays(config):
        topic = display.get("Topic") or display.get("Description Topic")
        if topic:
            shown[topic["Value"]] = display["Class"]
            expected = "Transient Local" if latched[topic["Value"]] else "Volatile"
            assert topic["Durability Policy"] == expected, topic["Value"]
    assert shown["/robot_description"] == "rviz_default_plugins/RobotModel"
    for topic in ("/tpqp/cells", "/tpqp/spheres", "/tpqp/waypoints", "/tpqp/route"):
        assert shown[topic] == "rviz_default_plugins/MarkerArray"
    assert shown["/tpqp/tool_path"] == "rviz_default_plugins/Path"
    assert shown["/tpqp/target"] == "rviz_default_plugins/Pose"


def test_the_foxglove_layout_shows_the_bag() -> None:
    layout = json.loads(foxglove_layout().read_text())
    panels = layout["configById"]
    three_d = next(v for k, v in panels.items() if k.startswith("3D!"))
    visible = {name for name, entry in three_d["topics"].items() if entry.get("visible")}
    assert visible == {
        "/robot_description",
        "/tpqp/cells",
        "/tpqp/spheres",
        "/tpqp/waypoints",
        "/tpqp/route",
        "/tpqp/tool_path",
        "/tpqp/target",
    }
    assert set(three_d["topics"]) <= {t.name for t in TOPICS}
    diagnostics = next(v for k, v in panels.items() if k.startswith("DiagnosticSummary!"))
    assert diagnostics["topicToRender"] == "/tpqp/levels"
    referenced = json.dumps(layout["layout"])
    assert all(panel in referenced for panel in panels)


def test_the_configurations_ship_in_the_package() -> None:
    package = Path(tpqp.__file__).parent / "ros"
    assert foxglove_layout().parent == package and foxglove_layout().is_file()
    assert rviz_config().parent == package and rviz_config().is_file()
    assert os.access(rviz_config(), os.R_OK)


def test_the_preview_reads_the_bag_with_its_own_distro(bag: dict[str, Any], tmp_path: Path) -> None:
    from tpqp.ros.preview import plot_bag, read_bag

    content = read_bag(bag["path"])
    assert content.distro == bag["distro"]
    assert {t: len(m) for t, m in content.messages.items()} == bag["info"].messages
    image = plot_bag(bag["path"], tmp_path / "bag.png")
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
