"""Tests of tpqp.viz: the recording window, merged cell meshes, the HTML replay, live viewer.

The replay is built from the synthetic run folder of tests/test_report.py. The browser test
takes a headless Chromium screenshot and skips cleanly where Chromium is absent (CI).
"""

from __future__ import annotations

import base64
import itertools
import json
import re
import shutil
import subprocess
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from meshcat.animation import Animation
from test_report import write_synthetic_run

from tpqp.octree import mode_depths
from tpqp.report import load_run
from tpqp.robot import Robot
from tpqp.viz.recorder import Recorder, RecorderError, iter_page_commands
from tpqp.viz.replay import (
    keyframe_indices,
    pooled_any,
    replay_html,
    show_run,
    write_replay,
)
from tpqp.viz.scene_geometry import (
    ArrayTrack,
    ViewerError,
    boolean_change_track,
    merged_box_mesh,
)
from tpqp.viz.viewer import MeshcatServer, Viewer, robot_scene_html


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_run(tmp_path_factory.mktemp("viz_run"))


@pytest.fixture(scope="module")
def replay(run_dir: Path, robot: Robot) -> tuple[Path, str, list[dict]]:
    path = write_replay(run_dir, robot=robot)
    page = path.read_text()
    return path, page, list(iter_page_commands(page))


def _animation(commands: list[dict]) -> dict[str, dict[str, dict]]:
    """``{node path: {track name: track}}`` of the single set_animation command."""
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    return {
        entry["path"]: {track["name"]: track for track in entry["clip"]["tracks"]}
        for entry in animations[0]["animations"]
    }


# -- recorder -----------------------------------------------------------------------------------
def test_recorder_follows_the_server_tree_rules() -> None:
    recorder = Recorder()
    vis = meshcat.Visualizer(window=recorder)
    vis["a/b"].set_object(mg.Box([1, 1, 1]))
    vis["a/b"].set_property("visible", False)
    vis["a/b"].set_object(mg.Sphere(0.5))  # replaces the object, drops its properties
    vis["a/b"].set_transform(np.eye(4))
    vis["a/c"].set_object(mg.Box([1, 2, 3]))
    vis["a/c"].delete()
    commands = [umsgpack.unpackb(data) for data in recorder.scene_commands()]
    kinds = [(c["type"], c["path"]) for c in commands]
    assert kinds == [("set_object", "/meshcat/a/b"), ("set_transform", "/meshcat/a/b")]
    assert commands[0]["object"]["geometries"][0]["type"] == "SphereGeometry"
    assert recorder.commands_received == 6
    vis.delete()
    assert recorder.scene_commands() == []


def test_recorder_puts_the_animation_after_the_scene() -> None:
    recorder = Recorder()
    vis = meshcat.Visualizer(window=recorder)
    animation = Animation()
    with animation.at_frame(vis, 0) as frame:
        frame["late"].set_property("visible", "boolean", True)
    vis.set_animation(animation)  # sent first, on the root path
    vis["late"].set_object(mg.Box([1, 1, 1]))
    vis["late"].set_property("visible", False)
    kinds = [umsgpack.unpackb(data)["type"] for data in recorder.scene_commands()]
    assert kinds == ["set_object", "set_property", "set_animation"]


def test_static_html_is_self_contained_and_round_trips() -> None:
    recorder = Recorder()
    vis = meshcat.Visualizer(window=recorder)
    vis["box"].set_object(mg.Box([0.1, 0.2, 0.3]), mg.MeshLambertMaterial(color=0xFF0000))
    vis["box"].set_transform(meshcat.transformations.translation_matrix([1.0, 2.0, 3.0]))
    page = vis.static_html()  # Visualizer -> window.get_scene()
    assert "MeshCat.Viewer" in page
    assert not re.search(r"<script[^>]*\bsrc=", page), "no external scripts"
    assert len(page) > 800_000  # the viewer bundle is inlined
    # independent decoding: the JSON block of base64 msgpack commands
    block = re.search(r'id="tpqp-meshcat-commands">(.*?)</script>', page, re.DOTALL)
    assert block is not None
    decoded = [umsgpack.unpackb(base64.b64decode(s)) for s in json.loads(block.group(1))]
    assert [c["type"] for c in decoded] == ["set_object", "set_transform"]
    matrix = np.array(decoded[1]["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(matrix[:3, 3], [1.0, 2.0, 3.0])


def test_recorder_refuses_server_only_requests() -> None:
    vis = meshcat.Visualizer(window=Recorder())
    with pytest.raises(RecorderError, match="live MeshCat server"):
        vis.get_image()
    with pytest.raises(RecorderError):
        vis.open()


def test_recorder_with_pinocchio_and_meshcat_animation(robot: Robot) -> None:
    """Pinocchio's MeshcatVisualizer and a stock meshcat Animation record into one page."""
    from pinocchio.visualize import MeshcatVisualizer

    vis = meshcat.Visualizer(window=Recorder())
    viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName="robot")
    viz.display(robot.neutral())
    animation = Animation()
    frames = 5
    for frame in range(frames):
        q = robot.neutral()
        q[0] = 0.1 * frame
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        with animation.at_frame(vis, frame) as frame_vis:
            for index, obj in enumerate(viz.visual_model.geometryObjects):
                name = viz.getViewerNodeName(obj, pin.GeometryType.VISUAL)
                frame_vis[name].set_transform(viz.visual_data.oMg[index].homogeneous)
    vis.set_animation(animation)
    commands = list(iter_page_commands(vis.static_html()))
    tracks = _animation(commands)
    names = {f"/meshcat/robot/visuals/{o.name}" for o in robot.visual_model.geometryObjects}
    assert names == set(tracks)
    for clip in tracks.values():
        assert len(clip[".position"]["keys"]) == frames
        assert len(clip[".quaternion"]["keys"]) == frames
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert names <= objects


# -- geometry and tracks ------------------------------------------------------------------------
def _exposed_faces_brute_force(index_set: set[tuple[int, int, int]]) -> int:
    steps = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    return sum(
        (i + a, j + b, k + c) not in index_set for (i, j, k) in index_set for (a, b, c) in steps
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_merged_box_mesh_keeps_only_exposed_faces(seed: int) -> None:
    rng = np.random.default_rng(seed)
    size = 0.12
    cells = {tuple(v) for v in rng.integers(-4, 4, size=(120, 3)).tolist()}
    indices = np.array(sorted(cells))
    centers = (indices + 0.5) * size + np.array([10.0, -3.0, 2.0]) * size
    vertices, faces = merged_box_mesh(centers, size)
    expected = _exposed_faces_brute_force(cells)
    assert len(faces) == 2 * expected
    assert len(vertices) == 4 * expected
    # every triangle's normal points away from the cell it belongs to
    tri = vertices[faces].astype(float)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centroid = tri.mean(axis=1)
    owner = centers[np.argmin(((centroid[:, None] - centers[None]) ** 2).sum(-1), axis=1)]
    assert np.all(np.einsum("ij,ij->i", normal, centroid - owner) > 0)


def test_merged_box_mesh_single_cube_bounds() -> None:
    vertices, faces = merged_box_mesh(np.array([[1.0, 2.0, 3.0]]), 0.5)
    assert faces.shape == (12, 3) and vertices.shape == (24, 3)
    np.testing.assert_allclose(vertices.min(axis=0), [0.75, 1.75, 2.75])
    np.testing.assert_allclose(vertices.max(axis=0), [1.25, 2.25, 3.25])
    with pytest.raises(ViewerError, match="shape"):
        merged_box_mesh(np.zeros((3, 2)), 0.5)


def test_array_track_lowers_to_typed_arrays() -> None:
    times = np.array([0.0, 0.5, 1.0])
    values = np.arange(9.0).reshape(3, 3)
    lowered = ArrayTrack("position", "vector3", times, values).lower()
    packed = umsgpack.unpackb(umsgpack.packb(lowered))
    assert packed["name"] == ".position" and packed["type"] == "vector3"
    np.testing.assert_array_equal(np.frombuffer(packed["times"].data, np.float32), times)
    np.testing.assert_array_equal(np.frombuffer(packed["values"].data, np.float32), values.ravel())
    flags = boolean_change_track("visible", np.arange(6.0), np.array([0, 0, 1, 1, 0, 0]))
    assert flags.times.tolist() == [0.0, 2.0, 4.0]
    assert flags.lower()["values"] == [False, True, False]
    with pytest.raises(ViewerError, match="one value per key"):
        ArrayTrack("position", "vector3", times, values[:2])


@pytest.mark.parametrize(
    ("steps", "dt", "max_fps", "max_keyframes", "stride"),
    [(300, 0.1, 10.0, 2000, 1), (300, 0.01, 10.0, 2000, 10), (50_000, 0.1, 10.0, 2000, 26)],
)
def test_keyframe_indices(steps, dt, max_fps, max_keyframes, stride) -> None:
    t = dt * np.arange(steps)
    keys = keyframe_indices(t, max_fps, max_keyframes)
    assert keys[0] == 0 and keys[-1] == steps - 1
    assert len(keys) <= max_keyframes
    assert np.diff(keys)[0] == stride
    assert np.all(np.diff(keys) <= stride)


def test_pooled_any_keeps_short_events() -> None:
    flags = np.zeros(100, dtype=bool)
    flags[37] = True
    keys = np.arange(0, 100, 10)
    pooled = pooled_any(flags, keys)
    assert pooled.tolist() == [i == 3 for i in range(10)]


# -- replay -------------------------------------------------------------------------------------
def test_replay_written_self_contained(replay, run_dir: Path) -> None:
    path, page, _ = replay
    assert path == run_dir / "replay.html"
    assert not re.search(r"<script[^>]*\bsrc=", page)
    assert not re.search(r"""(?:src|href)=["']https?://""", page)
    assert path.stat().st_size < 5_000_000


def test_replay_animates_every_robot_geometry(replay, robot: Robot, run_dir: Path) -> None:
    _, _, commands = replay
    tracks = _animation(commands)
    run = load_run(run_dir)
    keys = keyframe_indices(run.t)
    for obj in robot.visual_model.geometryObjects:
        clip = tracks[f"/meshcat/world/robot/visuals/{obj.name}"]
        assert len(clip[".position"]["times"]) == len(keys)
        assert clip[".quaternion"]["values"].shape == (4 * len(keys),)
    # the base geometry follows q: compare one keyframe against pinocchio directly
    model, data = robot.model, robot.model.createData()
    geometry_data = pin.GeometryData(robot.visual_model)
    frame = len(keys) // 2
    q = run.arrays["q"][keys[frame]]
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, robot.visual_model, geometry_data)
    for index, obj in enumerate(robot.visual_model.geometryObjects):
        clip = tracks[f"/meshcat/world/robot/visuals/{obj.name}"]
        positions = clip[".position"]["values"].reshape(-1, 3)
        np.testing.assert_allclose(
            positions[frame], geometry_data.oMg[index].translation, atol=1e-5
        )


def test_replay_obstacles_one_object_per_mode(replay, run_dir: Path) -> None:
    _, _, commands = replay
    objects = [c for c in commands if c["type"] == "set_object"]
    obstacle_objects = [c for c in objects if c["path"].startswith("/meshcat/world/obstacles")]
    assert sorted(c["path"] for c in obstacle_objects) == [
        "/meshcat/world/obstacles/mode1",
        "/meshcat/world/obstacles/mode2",
    ]
    for command in obstacle_objects:
        geometry = command["object"]["geometries"][0]
        assert geometry["type"] == "BufferGeometry"
        assert len(geometry["data"]["index"]["array"]) % 3 == 0
        assert len(geometry["data"]["index"]["array"]) >= 36
    # visible exactly while the mode is in use
    run = load_run(run_dir)
    keys = keyframe_indices(run.t)
    mode = run.arrays["mode"][keys]
    tracks = _animation(commands)
    for m in (1, 2):
        track = tracks[f"/meshcat/world/obstacles/mode{m}"][".visible"]
        times = track["times"]
        shown = np.array(track["values"])[np.searchsorted(times, run.t[keys], "right") - 1]
        np.testing.assert_array_equal(shown, mode == m)


def test_replay_mode2_cells_are_within_the_intervention_radius(replay) -> None:
    _, _, commands = replay
    (command,) = [c for c in commands if c["path"] == "/meshcat/world/obstacles/mode2"]
    vertices = command["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    vertices = vertices.reshape(-1, 3).astype(float)
    grasp = np.array([0.5, 2.4, -2.8])  # intervention waypoint of the synthetic mission
    cell = 0.1 * 2 ** (16 - mode_depths(0.1)[2])  # test map resolution 0.1 m: 0.1 m cells
    assert np.linalg.norm(vertices - grasp, axis=1).max() <= 2.0 + cell * np.sqrt(3) / 2 + 1e-6


def test_replay_spheres_follow_activity(replay, robot: Robot, run_dir: Path) -> None:
    _, _, commands = replay
    tracks = _animation(commands)
    run = load_run(run_dir)
    keys = keyframe_indices(run.t)
    for m, count in ((1, 3), (2, 11)):
        spheres = robot.safety_spheres(m)
        assert len(spheres.names) == count
        assert f"/meshcat/world/spheres/mode{m}" in tracks
        active_nodes = [p for p in tracks if re.match(rf".*/spheres/mode{m}/[^/]+/active$", p)]
        assert len(active_nodes) == count
    # the one-step activation of mode-2 sphere 9 (step 133) shows in its active track
    name = robot.safety_spheres(2).names[9].replace("/", "_").replace(" ", "_")
    track = tracks[f"/meshcat/world/spheres/mode2/{name}/active"][".visible"]
    assert True in track["values"]
    # sphere centres at one keyframe match RobotState.sphere_centers
    frame = len(keys) // 3
    state = robot.state(run.arrays["q"][keys[frame]])
    centers = state.sphere_centers(robot.safety_spheres(1))
    for j, sphere_name in enumerate(robot.safety_spheres(1).names):
        node = f"/meshcat/world/spheres/mode1/{sphere_name.replace('/', '_').replace(' ', '_')}"
        values = tracks[node][".position"]["values"].reshape(-1, 3)
        np.testing.assert_allclose(values[frame], centers[j], atol=1e-5)


def test_replay_path_grows(replay, run_dir: Path) -> None:
    _, _, commands = replay
    chunks = [c for c in commands if c["path"].startswith("/meshcat/world/path/grow/")]
    assert 10 <= len(chunks) <= 120
    tracks = _animation(commands)
    first_seen = sorted(tracks[c["path"]][".visible"]["times"][-1] for c in chunks)
    run = load_run(run_dir)
    assert first_seen[-1] == pytest.approx(run.t[-1], abs=1e-4)
    waypoint_triads = [
        c for c in commands if re.match(r"/meshcat/world/waypoints/\d\d_", c["path"] or "")
    ]
    assert len(waypoint_triads) == 3 + 3  # set_object + set_transform per waypoint


def test_replay_whole_path_and_subsampling(tmp_path: Path, robot: Robot) -> None:
    run_dir = write_synthetic_run(tmp_path / "long", steps=4000, compare=False)
    page = replay_html(run_dir, robot, max_keyframes=500, path_mode="whole")
    commands = list(iter_page_commands(page))
    paths = [c["path"] for c in commands if c["type"] == "set_object"]
    assert "/meshcat/world/path/whole" in paths
    assert not any("/path/grow/" in p for p in paths)
    tracks = _animation(commands)
    base = next(p for p in tracks if "/robot/visuals/" in p)
    assert len(tracks[base][".position"]["times"]) <= 500
    assert len(page) < 5_000_000


def test_replay_rejects_wrong_configuration_size(tmp_path: Path, robot: Robot) -> None:
    run_dir = write_synthetic_run(tmp_path / "bad", steps=20, compare=False)
    with np.load(run_dir / "trajectory.npz") as archive:
        arrays = dict(archive)
    arrays["q"] = arrays["q"][:, :5]
    np.savez(run_dir / "trajectory.npz", **arrays)
    from tpqp.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match="nq"):
        write_replay(run_dir, robot=robot)


def test_robot_scene_html_has_both_sphere_sets(robot: Robot) -> None:
    commands = list(iter_page_commands(robot_scene_html(robot)))
    objects = [c["path"] for c in commands if c["type"] == "set_object"]
    for m, count in ((1, 3), (2, 11)):
        idle = [p for p in objects if re.match(rf".*/spheres/mode{m}/[^/]+/idle$", p)]
        assert len(idle) == count
    assert any("/robot/visuals/" in p for p in objects)


# -- live server --------------------------------------------------------------------------------
def test_offline_viewer_show_run(robot: Robot, run_dir: Path) -> None:
    viewer = Viewer(robot)
    show_run(viewer, run_dir, max_keyframes=50)
    tracks = _animation(list(iter_page_commands(viewer.static_html())))
    base = next(p for p in tracks if "/robot/visuals/" in p)
    assert len(tracks[base][".position"]["times"]) <= 50
    with pytest.raises(ViewerError, match="path_mode"):
        show_run(viewer, run_dir, path_mode="sideways")


def test_live_viewer_starts_and_stops_a_local_server(robot: Robot, run_dir: Path) -> None:
    pytest.importorskip("zmq")
    pytest.importorskip("tornado")
    try:
        viewer = Viewer(robot, live=True, server_timeout=15.0)
    except ViewerError as exc:
        pytest.skip(f"meshcat server unavailable here: {exc}")
    with viewer:
        assert viewer.live and viewer.server is not None
        assert viewer.url is not None and viewer.url.startswith("http://127.0.0.1:")
        viewer.add_cells("obstacles/test", np.zeros((1, 3)), 0.5)
        viewer.display(robot.neutral())
        show_run(viewer, run_dir, max_keyframes=100)  # every command answered by the server
        process = viewer.server.process
        assert process.poll() is None
    assert process.poll() is not None, "closing the viewer stops its server"
    viewer.close()  # idempotent


def test_meshcat_server_stop_is_idempotent() -> None:
    pytest.importorskip("zmq")
    try:
        server = MeshcatServer(timeout=15.0)
    except ViewerError as exc:
        pytest.skip(f"meshcat server unavailable here: {exc}")
    assert server.running and server.zmq_url.startswith("tcp://127.0.0.1:")
    server.stop()
    server.stop()
    assert not server.running


# -- browser rendering (skipped without Chromium) -----------------------------------------------
CHROMIUM = next(
    (p for p in (shutil.which("chromium"), "/usr/bin/chromium") if p and Path(p).exists()), None
)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (not in CI)")
def test_replay_renders_in_headless_chromium(replay, tmp_path: Path) -> None:
    from PIL import Image

    path, _, _ = replay
    shot = tmp_path / "replay.png"
    command = [
        str(CHROMIUM),
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--window-size=900,600",
        "--virtual-time-budget=1500",
        f"--screenshot={shot}",
        path.resolve().as_uri(),
    ]
    try:
        subprocess.run(command, capture_output=True, timeout=90, check=False)
    except subprocess.TimeoutExpired:
        pytest.skip("headless chromium did not finish in time")
    if not shot.exists():
        pytest.skip("headless chromium produced no screenshot (no WebGL here?)")
    pixels = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    lower = pixels[pixels.shape[0] // 3 :]  # below the text overlay
    # MeshCat's background is a blue gradient (B > R); WebGL drew the yellow/grey robot and
    # the orange/grey cells on top of it
    warm = np.count_nonzero(lower[..., 0] > lower[..., 2] + 40)
    assert warm > 300, f"only {warm} non-background pixels: the scene did not render"
    distinct = len({tuple(p) for p in itertools.islice(lower.reshape(-1, 3).tolist(), 0, None, 7)})
    assert distinct > 100


def test_merged_box_mesh_with_shared_vertices_is_the_same_surface() -> None:
    rng = np.random.default_rng(3)
    size = 0.05
    cells = {tuple(v) for v in rng.integers(-5, 5, size=(200, 3)).tolist()}
    centers = (np.array(sorted(cells)) + 0.5) * size
    vertices, faces = merged_box_mesh(centers, size)
    shared_vertices, shared_faces = merged_box_mesh(centers, size, shared_vertices=True)
    assert len(shared_faces) == len(faces)
    assert len(shared_vertices) < len(vertices) / 2
    assert len(np.unique(shared_vertices, axis=0)) == len(shared_vertices)
    np.testing.assert_allclose(shared_vertices[shared_faces], vertices[faces], atol=1e-6)


def test_replay_shows_the_structure_at_full_resolution(replay, run_dir: Path) -> None:
    from tpqp.octree import OctreeMap

    _, _, commands = replay
    (command,) = [c for c in commands if c["path"] == "/meshcat/world/structure"]
    data = command["object"]["geometries"][0]["data"]
    vertices = data["attributes"]["position"]["array"].reshape(-1, 3).astype(float)
    octree = OctreeMap.from_bt(run_dir / "scene.bt")
    _, expected_faces = merged_box_mesh(octree.full_resolution_centers, octree.resolution)
    assert len(data["index"]["array"]) == expected_faces.size  # every exposed voxel face
    low, high = octree.bounds
    np.testing.assert_allclose(vertices.min(axis=0), low, atol=1e-5)
    np.testing.assert_allclose(vertices.max(axis=0), high, atol=1e-5)
    # always shown: no visibility track switches it off in either mode
    assert "/meshcat/world/structure" not in _animation(commands)
