"""Self-contained HTML replay of a run folder (``tpqp run ... --out DIR``).

:func:`write_replay` reads ``trajectory.npz``, ``summary.json``, ``mission.yaml`` and
``scene.bt`` of a run and writes ``replay.html``: a MeshCat page (no server, no network) with
one animation holding every track:

* the robot's visual geometry (position + quaternion of each geometry, per keyframe);
* the safety spheres of both modes following the robot; a group per mode visible while that
  mode is in use, and each sphere switching from its idle to its "active" copy while its
  avoidance row is active (three.js ``visible`` boolean tracks);
* the obstacle cells of each mode as one merged mesh, visible while the mode is in use;
* the waypoints as triads, a marker on the current waypoint, a marker on the moving reference;
* the end-effector path, growing (chunks appearing as the tool passes) or shown whole.

Long runs are subsampled to at most ``max_fps`` keyframes per simulated second and at most
``max_keyframes`` keyframes; boolean tracks are max-pooled over each keyframe's window so a
short activation is never lost. Key times are simulated seconds (the GUI's time slider reads
simulated time; ``playback_speed`` sets the initial speed-up). ``replay.html#t=12.5`` opens
the page paused at simulated time 12.5 s.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from meshcat.animation import Animation
from scipy.spatial.transform import Rotation

from tpqp.errors import ConfigurationError, DepthError, MissionError, OctreeError, RunFileError
from tpqp.octree import DEFAULT_INTERVENTION_RADIUS, mode_depths
from tpqp.report import route_legs
from tpqp.runs import RunRecord, load_run
from tpqp.viz.replay_page import overlay_html, status_script
from tpqp.viz.scene_geometry import (
    CELL_COLOR,
    CELL_OPACITY,
    PATH_COLOR,
    ROUTE_COLOR,
    STRUCTURE_COLOR,
    ArrayTrack,
    ViewerError,
    boolean_change_track,
    new_clip,
)
from tpqp.viz.viewer import Viewer

if TYPE_CHECKING:
    from tpqp.mission import Mission

MAX_PATH_CHUNKS = 120


@dataclass(frozen=True)
class WaypointMarks:
    """Waypoint poses to draw.

    Attributes:
        names: labels (n,).
        positions: (n, 3) [m], NED world.
        quaternions: (n, 4) (x, y, z, w).
        modes: (n,) obstacle mode of each waypoint.
    """

    names: tuple[str, ...]
    positions: np.ndarray
    quaternions: np.ndarray
    modes: np.ndarray


def keyframe_indices(t: np.ndarray, max_fps: float = 10.0, max_keyframes: int = 2000) -> np.ndarray:
    """Indices of the steps used as keyframes: a regular stride, always with the last step.

    The stride is the smallest integer keeping the keyframe rate at or below ``max_fps`` per
    simulated second and the count at or below ``max_keyframes``.

    Raises:
        ViewerError: ``max_fps`` or ``max_keyframes`` not positive.
    """
    if not max_fps > 0 or max_keyframes < 2:
        raise ViewerError(
            f"need max_fps > 0 and max_keyframes >= 2, got {max_fps} and {max_keyframes}"
        )
    steps = len(t)
    if steps == 0:
        return np.zeros(0, dtype=np.int64)
    dt = float(np.median(np.diff(t))) if steps > 1 else 1.0
    rate = 1.0 / dt if dt > 0 else math.inf
    stride = max(1, math.ceil(rate / max_fps - 1e-9), math.ceil((steps - 1) / (max_keyframes - 1)))
    indices = np.arange(0, steps, stride, dtype=np.int64)
    if indices[-1] != steps - 1:
        indices = np.append(indices, steps - 1)
    return indices


def pooled_any(flags: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """``out[i] = any(flags[indices[i]:indices[i+1]])`` (the last window is the last index on)."""
    flags = np.asarray(flags, dtype=bool)
    return np.logical_or.reduceat(flags, indices, axis=0)


def run_robot(run: RunRecord) -> Any:
    """The robot of a run: its ``mission.yaml``'s ``robot:`` section, else the GIRONA 500.

    Raises:
        RunFileError: ``mission.yaml`` is there but cannot be read, or names a robot that
            cannot be built.
    """
    from tpqp.robot import Robot
    from tpqp.robot_section import build_robot

    mission = saved_mission(run, 8)
    if mission is None or mission.robot is None:
        return Robot.girona500()
    try:
        return build_robot(mission.robot)
    except MissionError as exc:
        raise RunFileError(f"run file mission.yaml: its robot cannot be built: {exc}") from None


def saved_mission(run: RunRecord, nq: int) -> Mission | None:
    """The run's ``mission.yaml`` as a :class:`~tpqp.mission.Mission` (None when absent).

    Raises:
        RunFileError: the file is there but is no valid mission (binary, not YAML, a bad
            field): a replay drawn without it would silently show other waypoints.
    """
    from tpqp.mission import load_mission

    mission_path = run.directory / "mission.yaml"
    if not mission_path.is_file():
        return None
    try:
        return load_mission(mission_path, nq=nq)
    except MissionError as exc:
        message = f"run file mission.yaml cannot be read, no replay drawn: {exc}"
        raise RunFileError(message) from None


def waypoint_marks(run: RunRecord, nq: int, mission: Mission | None = None) -> WaypointMarks:
    """Waypoints from the run's ``mission.yaml`` (or ``mission``, read from it already), else
    from ``summary.json``.

    Raises:
        RunFileError: ``mission.yaml`` is there but cannot be read (see :func:`saved_mission`).
    """
    from tpqp.mission import MODE_OF_KIND

    if mission is None:
        mission = saved_mission(run, nq)
    if mission is not None:
        return WaypointMarks(
            names=tuple(w.name for w in mission.waypoints),
            positions=np.array([w.position for w in mission.waypoints], dtype=float),
            quaternions=np.array([w.quaternion for w in mission.waypoints], dtype=float),
            modes=np.array([w.mode for w in mission.waypoints], dtype=int),
        )
    entries = [w for w in run.summary.get("waypoints", []) if "position" in w]
    return WaypointMarks(
        names=tuple(str(w.get("name", i)) for i, w in enumerate(entries)),
        positions=np.array([w["position"] for w in entries], dtype=float).reshape(-1, 3),
        quaternions=np.array(
            [w.get("quaternion", [0.0, 0.0, 0.0, 1.0]) for w in entries], dtype=float
        ).reshape(-1, 4),
        modes=np.array(
            [w.get("mode", MODE_OF_KIND.get(w.get("kind", ""), 1)) for w in entries], dtype=int
        ),
    )


def _intervention_region(
    mission: Mission | None, marks: WaypointMarks
) -> tuple[np.ndarray | None, float]:
    """Centre and radius of the mode-2 obstacle region (first intervention waypoint)."""
    radius = DEFAULT_INTERVENTION_RADIUS if mission is None else mission.intervention_radius
    intervention = np.flatnonzero(marks.modes == 2)
    center = marks.positions[intervention[0]] if len(intervention) else None
    return center, radius


def _run_octree(run: RunRecord) -> Any:
    """The run's ``scene.bt`` as an :class:`~tpqp.octree.OctreeMap` (None when absent).

    Raises:
        RunFileError: the file is there but cannot be read (corrupt, truncated, a bad header
            field): a replay drawn without it would silently show no obstacles.
    """
    scene_path = run.directory / "scene.bt"
    if not scene_path.is_file():
        return None
    from tpqp.octree import OctreeMap

    try:
        return OctreeMap.from_bt(scene_path)
    except OctreeError as exc:
        message = f"run file scene.bt cannot be read, no replay drawn: {exc}"
        raise RunFileError(message) from None


def _structure_cells(octree: Any) -> tuple[np.ndarray, float] | None:
    """Centres and size of every occupied full-resolution cell of the map (None if too many)."""
    if octree is None:
        return None
    try:
        return np.asarray(octree.full_resolution_centers, dtype=float), float(octree.resolution)
    except OctreeError:  # more cells than an answer may hold (a coarse pruned map)
        return None


def mode_cells(
    run: RunRecord,
    marks: WaypointMarks,
    modes: Sequence[int],
    octree: Any = None,
    mission: Mission | None = None,
) -> dict[int, tuple[np.ndarray, float]]:
    """Obstacle cells (centres, size) of each mode read from the run's ``scene.bt``, with the
    cell sizes and the mode-2 region of its ``mission`` (the defaults without one)."""
    if octree is None:
        octree = _run_octree(run)
    if octree is None:
        return {}
    center, radius = _intervention_region(mission, marks)
    cell_sizes = None if mission is None else mission.mode_cell_size
    try:
        depths = mode_depths(octree.resolution, cell_sizes)
    except DepthError:
        depths = mode_depths(octree.resolution)
    cells: dict[int, tuple[np.ndarray, float]] = {}
    for mode in modes:
        if mode == 1:
            selected = octree.cells(depths[1])
        elif center is not None:
            selected = octree.cells(depths[2], center=center, radius=radius)
        else:
            continue
        cells[mode] = (np.asarray(selected.centers, dtype=float), float(selected.size))
    return cells


def _scene_center(points: Sequence[np.ndarray]) -> tuple[np.ndarray, float]:
    stacked = np.concatenate([np.asarray(p, float).reshape(-1, 3) for p in points if len(p)])
    low, high = stacked.min(axis=0), stacked.max(axis=0)
    return 0.5 * (low + high), float(np.max(high - low))


def _camera_offset(
    center: np.ndarray,
    obstacle_centers: Sequence[np.ndarray],
    path: np.ndarray,
    distance: float,
) -> np.ndarray:
    """Camera offset (display axes, z up): above the scene, on the side away from the
    obstacles and turned towards where the path goes (so the vehicle is seen from the front).
    """
    horizontal = np.array([0.7, 0.8])  # display (x, y): north-west of the scene by default
    cells = [c for c in obstacle_centers if len(c)]
    if cells:
        away = center - np.concatenate(cells).mean(axis=0)  # NED
        away_display = np.array([away[0], -away[1]])
        norm = float(np.linalg.norm(away_display))
        if norm > 1e-6:
            side = np.array([-away_display[1], away_display[0]])
            travel = path[-1] - path[0] if len(path) > 1 else np.zeros(3)
            if side @ np.array([travel[0], -travel[1]]) < 0.0:
                side = -side
            horizontal = (away_display + side) / norm
            horizontal /= float(np.linalg.norm(horizontal))
    horizontal = 1.05 * distance * horizontal
    return np.array([horizontal[0], horizontal[1], 0.7 * distance])


def _add_path(
    viewer: Viewer,
    clip_tracks: list[tuple[str, ArrayTrack]],
    points: np.ndarray,
    times: np.ndarray,
    modes: np.ndarray,
    path_mode: str,
) -> None:
    colors = np.array([PATH_COLOR.get(int(m), (0.5, 0.5, 0.5)) for m in modes])
    if path_mode == "whole" or len(points) < 3:
        viewer.add_path(points, "path/whole", colors)
        return
    chunks = min(MAX_PATH_CHUNKS, len(points) - 1)
    bounds = np.unique(np.linspace(0, len(points) - 1, chunks + 1).round().astype(int))
    for number, (start, stop) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        name = f"path/grow/{number:03d}"
        viewer.add_path(points[start : stop + 1], name, colors[start : stop + 1])
        appear = float(times[stop])
        track = ArrayTrack("visible", "boolean", np.array([times[0], appear]), np.array([0, 1]))
        clip_tracks.append((name, track))


def build_replay(
    run: RunRecord,
    robot: Any,
    *,
    max_fps: float = 10.0,
    max_keyframes: int = 2000,
    path_mode: str = "grow",
    viewer: Viewer | None = None,
) -> tuple[Viewer, Animation, np.ndarray]:
    """Build the scene and the animation of a run.

    Args:
        run: the run folder's content.
        robot: the robot of the run.
        max_fps: keyframes per simulated second, at most.
        max_keyframes: keyframes in total, at most.
        path_mode: ``"grow"`` or ``"whole"`` (see :func:`write_replay`).
        viewer: draw into this viewer (e.g. a live one); a new offline viewer by default.

    Returns:
        ``(viewer, animation, keyframes)`` with the animation already sent to the viewer and
        the indices of the steps used as keyframes.

    Raises:
        ConfigurationError: ``q`` does not match the robot's ``nq``.
        ViewerError: unknown ``path_mode`` or bad subsampling limits.
        RunFileError: a required array is missing, or the run's ``mission.yaml`` or
            ``scene.bt`` is there but cannot be read.
    """
    if path_mode not in ("grow", "whole"):
        raise ViewerError(f"path_mode must be 'grow' or 'whole', got {path_mode!r}")
    q_all = np.asarray(run.array("q"), dtype=float)
    if q_all.ndim != 2 or q_all.shape[1] != robot.nq:
        raise ConfigurationError(
            f"{run.directory / 'trajectory.npz'}: q has shape {q_all.shape}, the robot has "
            f"nq = {robot.nq}"
        )
    keys = keyframe_indices(run.t, max_fps, max_keyframes)
    times = np.asarray(run.t, dtype=float)[keys]
    q = q_all[keys]
    steps = run.steps
    mode_all = np.asarray(run.arrays.get("mode", np.ones(steps, int)), dtype=int)
    mode = mode_all[keys]
    modes = sorted({1, 2} | set(np.unique(mode_all).tolist()))
    tool = np.asarray(run.arrays.get("tool_position", np.zeros((steps, 3))), float)[keys]
    mission = saved_mission(run, robot.nq)
    marks = waypoint_marks(run, robot.nq, mission)
    octree = _run_octree(run)
    cells = mode_cells(run, marks, modes, octree, mission)
    structure = _structure_cells(octree)

    center, extent = _scene_center([tool, q[:, :3], marks.positions])
    if viewer is None:
        viewer = Viewer(robot, center=center)
    else:
        viewer.set_center(center)
    tracks: list[tuple[str, ArrayTrack]] = []

    # robot geometry
    placements = np.array([viewer.geometry_placements(qk) for qk in q])  # (n, g, 4, 4)
    for geometry_index, node_name in viewer.geometry_nodes():
        frames = placements[:, geometry_index]
        quaternions = Rotation.from_matrix(frames[:, :3, :3]).as_quat()  # (x, y, z, w)
        tracks.append((node_name, ArrayTrack("position", "vector3", times, frames[:, :3, 3])))
        tracks.append((node_name, ArrayTrack("quaternion", "quaternion", times, quaternions)))

    # safety spheres of each mode
    states = [robot.state(qk) for qk in q]
    for m in modes:
        try:
            spheres = robot.safety_spheres(m)
        except (ValueError, KeyError):
            continue
        names = viewer.add_spheres(m)
        centers = np.array([s.sphere_centers(spheres) for s in states])  # (n, k, 3)
        name_active = f"sphere_active_{m}"
        if name_active in run.arrays:
            flags = np.asarray(run.arrays[name_active], bool).reshape(steps, -1)
            active = pooled_any(flags & (mode_all == m)[:, None], keys)
        else:
            active = np.zeros((len(keys), len(names)), dtype=bool)
        tracks.append((f"spheres/mode{m}", boolean_change_track("visible", times, mode == m)))
        for j, name in enumerate(names):
            node = f"spheres/mode{m}/{name}"
            tracks.append((node, ArrayTrack("position", "vector3", times, centers[:, j])))
            tracks.append((f"{node}/active", boolean_change_track("visible", times, active[:, j])))
            tracks.append((f"{node}/idle", boolean_change_track("visible", times, ~active[:, j])))

    # the structure at full resolution, always shown, under the (translucent) cells of the modes
    if structure is not None:
        viewer.add_cells("structure", structure[0], structure[1], STRUCTURE_COLOR, 1.0, True)

    # obstacle cells, one merged mesh per mode
    for m, (cell_centers, size) in cells.items():
        node = f"obstacles/mode{m}"
        viewer.add_cells(node, cell_centers, size, CELL_COLOR.get(m, 0x999999), CELL_OPACITY[m])
        tracks.append((node, boolean_change_track("visible", times, mode == m)))

    # waypoints, markers, path
    if len(marks.positions):
        viewer.add_waypoints(marks.positions, marks.quaternions, marks.names)
    viewer.add_markers()
    if "waypoint" in run.arrays and len(marks.positions):
        current = np.clip(np.asarray(run.arrays["waypoint"], int)[keys], 0, len(marks.names) - 1)
        tracks.append(
            (
                "waypoints/current",
                ArrayTrack("position", "vector3", times, marks.positions[current]),
            )
        )
    if "target_position" in run.arrays:
        target = np.asarray(run.arrays["target_position"], float)[keys]
        tracks.append(("target", ArrayTrack("position", "vector3", times, target)))
    _add_path(viewer, tracks, tool, times, mode, path_mode)
    for waypoint, points in route_legs(run):
        viewer.add_path(
            points, f"routes/waypoint{waypoint:03d}", np.tile(ROUTE_COLOR, (len(points), 1))
        )

    # camera and floor
    all_cells = [c for c, _ in cells.values()]
    floor = max([float(np.max(p[:, 2])) for p in [tool, q[:, :3], *all_cells] if len(p)])
    viewer.set_floor(floor + 0.5)
    distance = max(2.5, 0.8 * extent)
    viewer.set_camera(_camera_offset(center, all_cells, tool, distance))

    animation = Animation(default_framerate=1)
    for node_name, track in tracks:
        path = viewer.path_of(node_name)
        clip = animation.clips.setdefault(path, new_clip())
        clip.tracks[track.name] = track
    viewer.animate(animation, play=True)
    return viewer, animation, keys


def replay_html(
    run_dir: str | Path,
    robot: Any = None,
    *,
    max_fps: float = 10.0,
    max_keyframes: int = 2000,
    path_mode: str = "grow",
    playback_speed: float = 1.0,
) -> str:
    """The replay page of a run folder as a string (see :func:`write_replay`)."""
    run = load_run(run_dir)
    if robot is None:
        robot = run_robot(run)
    viewer, _, keys = build_replay(
        run, robot, max_fps=max_fps, max_keyframes=max_keyframes, path_mode=path_mode
    )
    marks = waypoint_marks(run, robot.nq)
    title = f"tpqp replay: {run.summary.get('mission', run.directory.name)}"
    return viewer.static_html(
        title=title,
        overlay_html=overlay_html(run),
        extra_script=status_script(run, keys, marks.names, playback_speed),
    )


def write_replay(
    run_dir: str | Path,
    out_path: str | Path | None = None,
    robot: Any = None,
    *,
    max_fps: float = 10.0,
    max_keyframes: int = 2000,
    path_mode: str = "grow",
    playback_speed: float = 1.0,
) -> Path:
    """Write the self-contained MeshCat replay of a run folder.

    Args:
        run_dir: folder written by ``tpqp run ... --out DIR``.
        out_path: output file; ``run_dir/replay.html`` by default.
        robot: the robot of the run; by default the one its ``mission.yaml`` names
            (:func:`run_robot`: the GIRONA 500 without a ``robot:`` section).
        max_fps: keyframes per simulated second, at most.
        max_keyframes: keyframes in total, at most.
        path_mode: ``"grow"`` (the end-effector path appears as the tool moves) or ``"whole"``.
        playback_speed: initial playback speed-up (the GUI's ``timeScale``).

    Returns:
        the path written.

    The page is built whole before anything is written, then written to a temporary file
    next to ``out_path`` and renamed over it: a replay that is refused (or a write that fails)
    leaves no file, or the earlier one, never part of a page.

    Raises:
        RunFileError: the run folder cannot be read, or its ``mission.yaml`` or ``scene.bt``
            is there but cannot be read.
        ConfigurationError: the run's ``q`` does not match the robot.
    """
    target = Path(out_path) if out_path is not None else Path(run_dir) / "replay.html"
    page = replay_html(
        run_dir,
        robot,
        max_fps=max_fps,
        max_keyframes=max_keyframes,
        path_mode=path_mode,
        playback_speed=playback_speed,
    )
    temporary = target.with_name(f".{target.name}.tmp")
    try:
        temporary.write_text(page, encoding="utf-8")
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return target


def show_run(viewer: Viewer, run_dir: str | Path, **options: Any) -> None:
    """Draw a run folder and play its animation in ``viewer`` (live or offline).

    Args:
        viewer: the viewer to draw into (its robot must be the run's robot).
        run_dir: folder written by ``tpqp run ... --out DIR``.
        options: ``max_fps``, ``max_keyframes``, ``path_mode`` of :func:`build_replay`.

    Raises:
        RunFileError: the run folder cannot be read.
    """
    build_replay(load_run(run_dir), viewer.robot, viewer=viewer, **options)
