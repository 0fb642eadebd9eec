"""A run folder as a ROS 2 bag (rosbag2 folder, MCAP storage), for RViz and Foxglove.

:func:`write_bag` reads a run folder (``trajectory.npz``, ``summary.json``, ``mission.yaml``,
``scene.bt``; docs/run_format.md) and writes a rosbag2 folder: ``metadata.yaml`` (rosbag2
metadata version 8) and one ``.mcap`` file, with ``rosbags`` and no ROS installation. Every
stamped message carries the run's simulated time ``t`` (also the bag's log time), and
``/clock`` runs along. The topics are :data:`TOPICS` (docs/ros.md).

Frames: ``world_ned`` is the run's NED world; the one static transform ``map -> world_ned``
(a rotation of pi about (1, 1, 0)/sqrt(2)) relates it to ROS's ENU ``map``. Below ``world_ned``
the frames are the URDF's links (NED / forward-right-down, as the URDF is written): the base
moves with ``world_ned -> base_link`` and the arm links follow the run's own forward
kinematics (Pinocchio model of :class:`tpqp.robot.Robot`), one ``pin.Data`` for every step.

The bag is written into a temporary folder beside its destination and renamed when complete:
an error leaves no partial bag.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from tpqp.errors import ConfigurationError, ExportError, MissionError, RunFileError
from tpqp.mission import load_mission
from tpqp.octree import OctreeMap, depth_for_cell_size
from tpqp.ros.messages import DISTROS, MessageFactory, seconds_to_ns, typestore
from tpqp.runs import RunRecord, load_run
from tpqp.viz.replay import WaypointMarks, mode_cells, saved_mission, waypoint_marks
from tpqp.viz.scene_geometry import (
    CELL_COLOR,
    CELL_OPACITY,
    PATH_COLOR,
    ROUTE_COLOR,
    SPHERE_ACTIVE_COLOR,
    SPHERE_IDLE_COLOR,
    STRUCTURE_COLOR,
)

DEFAULT_DISTRO = "humble"
"""Distro of the message definitions by default: the older LTS, which the bag's metadata
version (8) also serves."""

MAP_FRAME = "map"
"""ROS's world frame (ENU: x east, y north, z up)."""
WORLD_FRAME = "world_ned"
"""The run's world frame (NED: x north, y east, z down)."""
NED_IN_ENU = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)
"""Quaternion (x, y, z, w) of ``map -> world_ned``: R = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]."""

_SPHERE_ALPHA = {False: 0.35, True: 0.6}
_BASE_SIZES = {"planar4": (4, 4), "free": (7, 6), "fixed": (0, 0)}
"""(nq, nv) of each base joint of :class:`tpqp.robot.Robot`: the arm's joints follow."""


class Topic(NamedTuple):
    """One topic of the bag.

    Attributes:
        name: topic name.
        msgtype: ROS 2 message type.
        latched: published once at the first step with transient_local durability (else one
            message per step, volatile).
        what: what it carries.
    """

    name: str
    msgtype: str
    latched: bool
    what: str


TOPICS: tuple[Topic, ...] = (
    Topic("/clock", "rosgraph_msgs/msg/Clock", False, "simulated time of each step"),
    Topic("/robot_description", "std_msgs/msg/String", True, "the run's URDF"),
    Topic(
        "/tf_static",
        "tf2_msgs/msg/TFMessage",
        True,
        "map -> world_ned (ENU to NED) and the URDF's fixed joints",
    ),
    Topic(
        "/tf",
        "tf2_msgs/msg/TFMessage",
        False,
        "world_ned -> base_link (x, y, z, yaw) and the arm's moving joints",
    ),
    Topic("/joint_states", "sensor_msgs/msg/JointState", False, "arm joint positions, velocities"),
    Topic(
        "/tpqp/cells",
        "visualization_msgs/msg/MarkerArray",
        True,
        "CUBE_LIST per mode at its depth, and the structure",
    ),
    Topic(
        "/tpqp/spheres",
        "visualization_msgs/msg/MarkerArray",
        False,
        "safety spheres of the active mode, red while their avoidance row is active",
    ),
    Topic("/tpqp/waypoints", "visualization_msgs/msg/MarkerArray", True, "waypoint triads, names"),
    Topic("/tpqp/route", "visualization_msgs/msg/MarkerArray", True, "planned via-points per leg"),
    Topic("/tpqp/tool_path", "nav_msgs/msg/Path", True, "the tracking frame's path"),
    Topic(
        "/tpqp/target",
        "geometry_msgs/msg/PoseStamped",
        False,
        "the moving reference's position, the waypoint's orientation",
    ),
    Topic(
        "/tpqp/levels",
        "diagnostic_msgs/msg/DiagnosticArray",
        False,
        "residual and active rows of each priority level",
    ),
)
"""Every topic of the bag, in the order they are added."""


def _qos(latched: bool) -> Any:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(0, 0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=1 if latched else 10,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


@dataclass(frozen=True)
class BagInfo:
    """What :func:`write_bag` wrote.

    Attributes:
        path: the rosbag2 folder.
        distro: the ROS 2 distro of the message definitions.
        steps: the run's steps (one ``/tf`` and one ``/joint_states`` each).
        messages: messages per topic.
        size_bytes: total size of the folder's files.
        seconds: wall time of the export.
    """

    path: Path
    distro: str
    steps: int
    messages: dict[str, int] = field(default_factory=dict)
    size_bytes: int = 0
    seconds: float = 0.0


# -- the robot's frames -------------------------------------------------------------------------
class UrdfJoint(NamedTuple):
    """A URDF joint: its name, type, parent and child links."""

    name: str
    kind: str
    parent: str
    child: str


def urdf_joints(text: str, source: str = "URDF") -> list[UrdfJoint]:
    """The joints of a URDF document, in file order.

    Raises:
        ExportError: not XML, or a joint without a type, parent or child.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ExportError(f"{source}: not XML: {exc}") from None
    joints = []
    for element in root.iter("joint"):
        parent, child = element.find("parent"), element.find("child")
        name, kind = element.get("name"), element.get("type")
        if parent is None or child is None or not name or not kind:
            raise ExportError(f"{source}: joint {name!r} needs a name, a type, parent and child")
        joints.append(UrdfJoint(name, kind, str(parent.get("link")), str(child.get("link"))))
    return joints


def root_link(joints: list[UrdfJoint], text: str) -> str:
    """The URDF's root link: a link that is no joint's child."""
    children = {j.child for j in joints}
    links = [e.get("name") for e in ET.fromstring(text).iter("link")]
    roots = [str(name) for name in links if name and name not in children]
    if len(roots) != 1:
        raise ExportError(f"the URDF must have one root link, found {roots}")
    return roots[0]


def frame_placements(robot: Any, q: np.ndarray, frames: list[str]) -> np.ndarray:
    """(k, f, 4, 4) world placements of ``frames`` at every configuration ``q`` (k, nq).

    One Pinocchio ``Data``, forward kinematics per step; nothing rebuilt.
    """
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    ids = [robot.frame_id(name) for name in frames]
    placements = np.empty((len(q), len(ids), 4, 4))
    for step, qk in enumerate(np.asarray(q, dtype=float)):
        pin.forwardKinematics(model, data, qk)
        for column, frame_id in enumerate(ids):
            placements[step, column] = pin.updateFramePlacement(model, data, frame_id).homogeneous
    return placements


def relative(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """(..., 4, 4) ``inv(parent) @ child`` of homogeneous placements."""
    rotation_t = np.swapaxes(parent[..., :3, :3], -1, -2)
    out = np.zeros(np.broadcast_shapes(parent.shape, child.shape))
    out[..., :3, :3] = rotation_t @ child[..., :3, :3]
    out[..., :3, 3] = np.einsum(
        "...ij,...j->...i", rotation_t, child[..., :3, 3] - parent[..., :3, 3]
    )
    out[..., 3, 3] = 1.0
    return out


def quaternions(placements: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w) of the rotations of (..., 4, 4) placements."""
    shape = placements.shape[:-2]
    flat = Rotation.from_matrix(placements[..., :3, :3].reshape(-1, 3, 3)).as_quat()
    return flat.reshape(*shape, 4)


# -- what the bag shows -------------------------------------------------------------------------
def _rgba(hex_color: int, alpha: float) -> tuple[float, float, float, float]:
    return (
        ((hex_color >> 16) & 0xFF) / 255.0,
        ((hex_color >> 8) & 0xFF) / 255.0,
        (hex_color & 0xFF) / 255.0,
        alpha,
    )


@dataclass
class _Content:
    """Everything the bag holds, computed from the run before anything is written."""

    t_ns: np.ndarray
    urdf: str
    static: list[tuple[str, str, np.ndarray]]  # (parent, child, 4x4)
    moving: list[tuple[str, str, np.ndarray]]  # (parent, child, (k, 4, 4))
    joint_names: list[str]
    joint_position: np.ndarray
    joint_velocity: np.ndarray
    cells: list[tuple[str, int, np.ndarray, float, tuple[float, float, float, float]]]
    mode: np.ndarray
    spheres: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]  # centres, radii, active
    waypoints: WaypointMarks
    routes: list[tuple[int, np.ndarray]]
    tool_position: np.ndarray
    tool_quaternion: np.ndarray
    target_position: np.ndarray
    target_quaternion: np.ndarray
    level_names: list[str]
    level_residual: np.ndarray
    level_rows: np.ndarray
    level_active: np.ndarray


def route_legs(run: RunRecord) -> list[tuple[int, np.ndarray]]:
    """The planned routes of a run: (waypoint index, (n, 3) via-points) each (as
    ``tpqp.report.route_legs``, without importing the plots)."""
    points = np.asarray(run.extras.get("route_points", np.zeros((0, 3))), dtype=float)
    owners = np.asarray(run.extras.get("route_waypoint", np.zeros(0, int)), dtype=int)
    if points.ndim != 2 or points.shape[0] == 0 or owners.shape != (points.shape[0],):
        return []
    return [(int(w), points[owners == w]) for w in np.unique(owners)]


def _tracking_frame(run: RunRecord, nq: int) -> str:
    path = run.directory / "mission.yaml"
    if path.is_file():
        try:
            return load_mission(path, nq=nq).frame
        except MissionError:
            pass
    return "tool"


def _array(run: RunRecord, name: str, columns: int | None = None) -> np.ndarray:
    values = np.asarray(run.array(name))
    if columns is not None and (values.ndim != 2 or values.shape[1] != columns):
        raise RunFileError(
            f"{run.directory / 'trajectory.npz'}: '{name}' has shape {values.shape}, expected "
            f"({run.steps}, {columns})"
        )
    return values


def _collect(run: RunRecord, robot: Any, octree: Any) -> _Content:
    steps = run.steps
    if steps == 0:
        raise RunFileError(f"{run.directory / 'trajectory.npz'}: no step to export")
    q = _array(run, "q").astype(float)
    if q.shape[1] != robot.nq:
        raise ConfigurationError(
            f"{run.directory / 'trajectory.npz'}: q has shape {q.shape}, the robot has "
            f"nq = {robot.nq}"
        )
    dq = _array(run, "dq", robot.nv).astype(float)
    mode = _array(run, "mode").astype(int)
    waypoint = _array(run, "waypoint").astype(int)
    tool_position = _array(run, "tool_position", 3).astype(float)
    target_position = _array(run, "target_position", 3).astype(float)
    names = run.level_names
    level_residual = _array(run, "level_residual", len(names)).astype(float)
    level_rows = _array(run, "level_rows", len(names)).astype(int)
    level_active = _array(run, "level_active", len(names)).astype(int)

    urdf = Path(robot.urdf_path).read_text(encoding="utf-8")
    joints = urdf_joints(urdf, str(robot.urdf_path))
    root = root_link(joints, urdf)
    tracking = _tracking_frame(run, robot.nq)
    modes = (1, 2)
    sphere_sets = {m: robot.safety_spheres(m) for m in modes}
    frames = list(
        dict.fromkeys(
            [root, tracking]
            + [name for j in joints for name in (j.parent, j.child)]
            + [f for s in sphere_sets.values() for f in s.unique_frames]
        )
    )
    column = {name: i for i, name in enumerate(frames)}
    placements = frame_placements(robot, q, frames)

    static = [(MAP_FRAME, WORLD_FRAME, _quaternion_matrix(NED_IN_ENU))]
    moving = [(WORLD_FRAME, root, placements[:, column[root]])]
    for joint in joints:
        local = relative(placements[:, column[joint.parent]], placements[:, column[joint.child]])
        if joint.kind == "fixed":
            static.append((joint.parent, joint.child, local[0]))
        else:
            moving.append((joint.parent, joint.child, local))

    base_nq, base_nv = _BASE_SIZES[robot.base]
    joint_names = list(robot.dof_names[base_nv:])
    if robot.nq - base_nq != len(joint_names):
        raise ExportError(
            f"robot '{robot.name}': a joint whose configuration is not one number (a continuous "
            "joint) has no JointState position here"
        )

    mission = saved_mission(run, robot.nq)
    marks = waypoint_marks(run, robot.nq, mission)
    cells_by_mode = mode_cells(run, marks, modes, octree, mission)
    cells = []
    if 2 in cells_by_mode:
        structure = octree.cells(depth_for_cell_size(octree.resolution, cells_by_mode[2][1]))
        cells.append(
            (
                "structure",
                0,
                np.asarray(structure.centers, float),
                float(structure.size) * 0.9,
                _rgba(STRUCTURE_COLOR, 1.0),
            )
        )
    for m, (centers, size) in cells_by_mode.items():
        cells.append((f"mode{m}", m, centers, size, _rgba(CELL_COLOR[m], CELL_OPACITY[m])))

    spheres = {}
    for m, sphere_set in sphere_sets.items():
        frame_column = np.array([column[f] for f in sphere_set.frames])
        frame = placements[:, frame_column]  # (k, S, 4, 4)
        centers = frame[..., :3, 3] + np.einsum(
            "ksij,sj->ksi", frame[..., :3, :3], sphere_set.offsets
        )
        active = _array(run, f"sphere_active_{m}", len(sphere_set)).astype(bool)
        spheres[m] = (centers, np.asarray(sphere_set.radii, float), active)

    n_marks = len(marks.names)
    if n_marks:
        current = np.clip(waypoint, 0, n_marks - 1)
        target_quaternion = np.asarray(marks.quaternions, float)[current]
    else:
        target_quaternion = np.tile([0.0, 0.0, 0.0, 1.0], (steps, 1))
    return _Content(
        t_ns=seconds_to_ns(run.t),
        urdf=urdf,
        static=static,
        moving=moving,
        joint_names=joint_names,
        joint_position=q[:, base_nq:],
        joint_velocity=dq[:, base_nv:],
        cells=cells,
        mode=mode,
        spheres=spheres,
        waypoints=marks,
        routes=route_legs(run),
        tool_position=tool_position,
        tool_quaternion=quaternions(placements[:, column[tracking]]),
        target_position=target_position,
        target_quaternion=target_quaternion,
        level_names=names,
        level_residual=level_residual,
        level_rows=level_rows,
        level_active=level_active,
    )


def _quaternion_matrix(xyzw: tuple[float, float, float, float]) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(xyzw).as_matrix()
    return out


# -- the messages -------------------------------------------------------------------------------
_X_TO_Y = Rotation.from_euler("z", 90.0, degrees=True)
_X_TO_Z = Rotation.from_euler("y", -90.0, degrees=True)


def _waypoint_markers(content: _Content, f: MessageFactory, t0: int) -> list[Any]:
    """A triad (arrows along x red, y green, z blue) and a label at every waypoint."""
    marks = content.waypoints
    markers = []
    axes = (
        ("x", Rotation.identity(), (0.9, 0.1, 0.1, 1.0)),
        ("y", _X_TO_Y, (0.1, 0.8, 0.1, 1.0)),
        ("z", _X_TO_Z, (0.1, 0.3, 1.0, 1.0)),
    )
    for index, (name, position, xyzw, mode) in enumerate(
        zip(marks.names, marks.positions, marks.quaternions, marks.modes, strict=True)
    ):
        pose = Rotation.from_quat(xyzw)
        for axis, turn, rgba in axes:
            markers.append(
                f.marker(
                    t0,
                    WORLD_FRAME,
                    f"waypoint_{axis}",
                    index,
                    "ARROW",
                    position=position,
                    xyzw=(pose * turn).as_quat(),
                    scale=(0.25, 0.02, 0.03),
                    rgba=rgba,
                )
            )
        color = PATH_COLOR.get(int(mode), (0.8, 0.8, 0.8))
        markers.append(
            f.marker(
                t0,
                WORLD_FRAME,
                "waypoint_names",
                index,
                "TEXT_VIEW_FACING",
                position=np.asarray(position, float) + (0.0, 0.0, -0.2),  # above: z is down
                scale=(0.15, 0.15, 0.15),
                rgba=(*color, 1.0),
                text=f"{index} {name}",
            )
        )
    return markers


def _route_markers(content: _Content, f: MessageFactory, t0: int) -> list[Any]:
    """Each planned leg: its via-points (SPHERE_LIST) joined by a LINE_STRIP."""
    markers = []
    rgba = (*ROUTE_COLOR, 1.0)
    for leg, (waypoint, points) in enumerate(content.routes):
        markers.append(
            f.marker(
                t0,
                WORLD_FRAME,
                "route",
                leg,
                "LINE_STRIP",
                scale=(0.02, 0, 0),
                rgba=rgba,
                points=points,
            )
        )
        markers.append(
            f.marker(
                t0,
                WORLD_FRAME,
                "route_points",
                leg,
                "SPHERE_LIST",
                scale=(0.06, 0.06, 0.06),
                rgba=rgba,
                points=points,
                text=str(waypoint),
            )
        )
    return markers


def _latched(content: _Content, f: MessageFactory) -> list[tuple[str, int, Any]]:
    t0 = int(content.t_ns[0])
    tf_static = f.tf_message(
        [
            f.transform(t0, parent, child, matrix[:3, 3], quaternions(matrix))
            for parent, child, matrix in content.static
        ]
    )
    cells = f.marker_array(
        [
            f.marker(
                t0,
                WORLD_FRAME,
                ns,
                marker_id,
                "CUBE_LIST",
                scale=(size, size, size),
                rgba=rgba,
                points=centers,
            )
            for ns, marker_id, centers, size, rgba in content.cells
        ]
    )
    tool_path = f.path(
        t0,
        WORLD_FRAME,
        [
            f.pose_stamped(int(t), WORLD_FRAME, p, xyzw)
            for t, p, xyzw in zip(
                content.t_ns, content.tool_position, content.tool_quaternion, strict=True
            )
        ],
    )
    return [
        ("/robot_description", t0, f.string(content.urdf)),
        ("/tf_static", t0, tf_static),
        ("/tpqp/cells", t0, cells),
        ("/tpqp/waypoints", t0, f.marker_array(_waypoint_markers(content, f, t0))),
        ("/tpqp/route", t0, f.marker_array(_route_markers(content, f, t0))),
        ("/tpqp/tool_path", t0, tool_path),
    ]


def _per_step(content: _Content, f: MessageFactory) -> Any:
    """``(topic, t_ns, message)`` of every step, in time order."""
    moving = [
        (parent, child, local[:, :3, 3], quaternions(local))
        for parent, child, local in content.moving
    ]
    idle = {m: _rgba(SPHERE_IDLE_COLOR.get(m, 0x2E86C1), _SPHERE_ALPHA[False]) for m in (1, 2)}
    active_rgba = _rgba(SPHERE_ACTIVE_COLOR, _SPHERE_ALPHA[True])
    names = content.level_names
    for step, t in enumerate(content.t_ns.tolist()):
        yield "/clock", t, f.clock(t)
        yield (
            "/tf",
            t,
            f.tf_message(
                [
                    f.transform(t, parent, child, translation[step], rotation[step])
                    for parent, child, translation, rotation in moving
                ]
            ),
        )
        yield (
            "/joint_states",
            t,
            f.joint_state(
                t, content.joint_names, content.joint_position[step], content.joint_velocity[step]
            ),
        )
        yield (
            "/tpqp/target",
            t,
            f.pose_stamped(
                t, WORLD_FRAME, content.target_position[step], content.target_quaternion[step]
            ),
        )
        mode = int(content.mode[step])
        markers = [f.delete_all(t, WORLD_FRAME)]
        if mode in content.spheres:
            centers, radii, active = content.spheres[mode]
            for index, (center, radius, on) in enumerate(
                zip(centers[step], radii, active[step], strict=True)
            ):
                diameter = 2.0 * float(radius)
                markers.append(
                    f.marker(
                        t,
                        WORLD_FRAME,
                        f"mode{mode}_spheres",
                        index,
                        "SPHERE",
                        position=center,
                        scale=(diameter, diameter, diameter),
                        rgba=active_rgba if on else idle[mode],
                    )
                )
        yield "/tpqp/spheres", t, f.marker_array(markers)
        statuses = []
        for level, name in enumerate(names):
            residual = float(content.level_residual[step, level])
            rows = int(content.level_rows[step, level])
            active_rows = int(content.level_active[step, level])
            statuses.append(
                f.diagnostic_status(
                    name,
                    f"residual {residual:.3g}, {active_rows} of {rows} rows active",
                    (
                        ("priority", str(level)),
                        ("residual", repr(residual)),
                        ("rows", str(rows)),
                        ("active_rows", str(active_rows)),
                    ),
                )
            )
        yield "/tpqp/levels", t, f.diagnostic_array(t, statuses)


def _write(path: Path, content: _Content, factory: MessageFactory) -> dict[str, int]:
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

    counts = {topic.name: 0 for topic in TOPICS}
    writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
    # zstd-compressed MCAP chunks (metadata.yaml then says no file/message compression)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        connections = {
            topic.name: writer.add_connection(
                topic.name,
                topic.msgtype,
                typestore=factory.store,
                offered_qos_profiles=[_qos(topic.latched)],
            )
            for topic in TOPICS
        }
        messages = _latched(content, factory)
        for topic, t, message in [*messages, *_per_step(content, factory)]:
            writer.write(connections[topic], t, factory.serialize(message))
            counts[topic] += 1
    return counts


# -- the export ---------------------------------------------------------------------------------
def check_destination(target: str | Path, replace: bool = False) -> None:
    """Check, before any work, that a bag can be written at ``target`` (nothing is changed).

    Raises:
        ExportError: ``target`` exists (with ``replace``: exists and is not a rosbag2 folder),
            or its nearest existing parent is not a writable folder.
    """
    target = Path(target)
    if target.exists() or target.is_symlink():
        if not replace:
            raise ExportError(
                f"{target} exists: a bag is written into a new folder (remove it, or give "
                "another --out)"
            )
        if not (target.is_dir() and (target / "metadata.yaml").is_file()):
            raise ExportError(f"{target} exists and is not a rosbag2 folder: not replaced")
    parent = target.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ExportError(f"{target} cannot be written: {parent} is not a writable folder")


def _scene(run: RunRecord, octree: Any) -> Any:
    if octree is not None:
        return octree
    path = run.directory / "scene.bt"
    if not path.is_file():
        raise ExportError(
            f"{path}: missing; the bag's /tpqp/cells are the run's map (a campaign run keeps "
            "scene.bt only with --keep-runs; --bags writes its bag during the campaign)"
        )
    return OctreeMap.from_bt(path)


def folder_size(path: Path) -> int:
    """Total size [bytes] of the files under ``path``."""
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())


def write_bag(
    run_dir: str | Path,
    out: str | Path | None = None,
    *,
    distro: str = DEFAULT_DISTRO,
    robot: Any = None,
    octree: Any = None,
    replace: bool = False,
) -> BagInfo:
    """Write a run folder as a rosbag2 folder (MCAP storage, metadata version 8).

    Args:
        run_dir: a folder written by ``tpqp run ... --out DIR`` (docs/run_format.md).
        out: the bag folder to create; ``run_dir/bag`` by default.
        distro: ROS 2 distro of the message definitions: ``"humble"`` or ``"jazzy"``.
        robot: the run's robot; by default the one its ``mission.yaml`` names (the GIRONA
            500 without a ``robot:`` section).
        octree: the run's map, if already in memory (else read from ``scene.bt``).
        replace: replace an existing bag folder at ``out`` (``tpqp run --bag`` does); by
            default an existing ``out`` is an error.

    Returns:
        What was written (:class:`BagInfo`).

    Raises:
        ExportError: unknown distro, ``out`` exists (or is not writable), ``scene.bt`` missing.
        RunFileError: the run folder or its ``trajectory.npz`` is missing or unreadable, or an
            array the bag needs is missing or of the wrong shape.
        OctreeError: ``scene.bt`` cannot be read.
        ConfigurationError: the run's ``q`` does not fit the robot.
    """
    start = time.perf_counter()
    run_dir = Path(run_dir)
    target = Path(out) if out is not None else run_dir / "bag"
    if distro not in DISTROS:
        raise ExportError(f"unknown ROS 2 distro {distro!r}; choose one of {', '.join(DISTROS)}")
    check_destination(target, replace)
    run = load_run(run_dir)
    if robot is None:
        from tpqp.viz.replay import run_robot

        robot = run_robot(run)
    factory = MessageFactory(typestore(distro))
    content = _collect(run, robot, _scene(run, octree))
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}-", dir=target.parent))
    except OSError as exc:
        raise ExportError(f"{target} cannot be written: {exc}") from None
    try:
        written = staging / target.name
        counts = _write(written, content, factory)
        if target.exists():  # replace: move the old bag aside, then put the new one in place
            os.replace(target, staging / "replaced")
        os.replace(written, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return BagInfo(
        path=target,
        distro=distro,
        steps=run.steps,
        messages=counts,
        size_bytes=folder_size(target),
        seconds=time.perf_counter() - start,
    )
