"""MeshCat scenes of the I-AUV: robot, safety spheres, obstacle cells, waypoints, paths.

:class:`Viewer` draws into a ``meshcat.Visualizer`` whose window is either a :class:`Recorder`
(offline: the scene becomes a self-contained HTML page) or meshcat's zmq server started as a
local subprocess on 127.0.0.1 (``live=True``, for notebooks; stopped by :meth:`Viewer.close`,
the context manager or at interpreter exit).

Scene tree (paths under ``/meshcat/world``)::

    robot/visuals/<geometry>         Pinocchio's MeshcatVisualizer (URDF primitives)
    spheres/mode<m>/<sphere>/idle    safety sphere, semi-transparent
    spheres/mode<m>/<sphere>/active  the same sphere in the "avoidance row active" colour
    obstacles/mode<m>                every obstacle cell of a mode, ONE merged triangle mesh
    waypoints/<i>                    a triad at each waypoint pose; waypoints/current marker
    target                           the moving reference tracked by the tool
    path/whole, path/grow/<chunk>    the end-effector path (Line)

The world is NED (z down) while MeshCat is z-up: ``/meshcat/world`` carries the rotation
:math:`R_x(\\pi)` and a translation that puts the scene centre at the viewer origin (the
camera orbits about it).
"""

from __future__ import annotations

import atexit
import select
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation, AnimationClip
from meshcat.path import Path as MeshcatPath
from scipy.spatial.transform import Rotation

from tpqp.errors import TpqpError
from tpqp.viz.recorder import Recorder

# NED world -> MeshCat's z-up display frame: rotation of pi about x.
NED_TO_DISPLAY = np.diag([1.0, -1.0, -1.0])

# colours (0xRRGGBB)
SPHERE_IDLE_COLOR = {1: 0x2E86C1, 2: 0x28B463}
SPHERE_ACTIVE_COLOR = 0xE74C3C
CELL_COLOR = {1: 0x7F8C8D, 2: 0xE67E22}
CELL_OPACITY = {1: 0.22, 2: 0.65}
STRUCTURE_COLOR = 0xB3B6B7  # the full-resolution map, drawn under the cells of the modes
PATH_COLOR = {1: (1.0, 0.85, 0.0), 2: (1.0, 0.3, 0.1)}
ROUTE_COLOR = (0.56, 0.27, 0.68)  # planned routes: via-points of the frame
WAYPOINT_MARKER_COLOR = 0xFF00FF
TARGET_MARKER_COLOR = 0xC0392B


class ViewerError(TpqpError, RuntimeError):
    """The MeshCat server could not be started, or a scene input has the wrong shape."""


# -- geometry helpers ---------------------------------------------------------------------------
# For each of the 6 face directions: the unit normal and the 4 corners of the face of a unit
# cube centred at the origin, counter-clockwise seen from outside.
_FACE_NORMALS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)
_FACE_CORNERS = 0.5 * np.array(
    [
        [[1, -1, -1], [1, 1, -1], [1, 1, 1], [1, -1, 1]],
        [[-1, -1, -1], [-1, -1, 1], [-1, 1, 1], [-1, 1, -1]],
        [[-1, 1, -1], [-1, 1, 1], [1, 1, 1], [1, 1, -1]],
        [[-1, -1, -1], [1, -1, -1], [1, -1, 1], [-1, -1, 1]],
        [[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
        [[-1, -1, -1], [-1, 1, -1], [1, 1, -1], [1, -1, -1]],
    ]
)


def merged_box_mesh(
    centers: np.ndarray, size: float, shared_vertices: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """One triangle mesh for a set of equal axis-aligned cubes (octree cells).

    Faces shared by two cells of the set are left out, so a solid block of cells costs only
    its outer surface. Each kept face has its own 4 vertices (flat normals), unless
    ``shared_vertices``: then faces meeting at a corner share its vertex, about 4 times fewer
    vertices for a full-resolution map (the normals are then averaged at the corners).

    Args:
        centers: cell centres (k, 3) [m].
        size: cell edge length [m].
        shared_vertices: merge the coincident corners of the faces.

    Returns:
        ``(vertices (v, 3) float32, faces (2 f, 3) uint32)`` for ``f`` exposed faces, with
        ``v = 4 f`` unless ``shared_vertices``.

    Raises:
        ViewerError: centres not of shape (k, 3), or a non-positive size.
    """
    centers = np.asarray(centers, dtype=float)
    if centers.ndim != 2 or centers.shape[1] != 3:
        raise ViewerError(f"cell centres must have shape (k, 3), got {centers.shape}")
    if not size > 0.0:
        raise ViewerError(f"cell size must be positive, got {size}")
    if len(centers) == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    index = np.floor(centers / size).astype(np.int64)
    index -= index.min(axis=0) - 1  # every neighbour index is >= 0
    span = index.max(axis=0) + 2
    strides = np.array([span[1] * span[2], span[2], 1], dtype=np.int64)
    occupied = np.unique(index @ strides)
    corner_blocks = []
    for normal, corners in zip(_FACE_NORMALS, _FACE_CORNERS, strict=True):
        neighbour = (index + normal) @ strides
        exposed = ~np.isin(neighbour, occupied, assume_unique=False)
        corner_blocks.append(centers[exposed][:, None, :] + size * corners[None, :, :])
    quads = np.concatenate(corner_blocks)  # (f, 4, 3)
    first = 4 * np.arange(len(quads), dtype=np.uint32)[:, None]
    faces = np.concatenate([first + [0, 1, 2], first + [0, 2, 3]], axis=1).reshape(-1, 3)
    if not shared_vertices:
        return quads.reshape(-1, 3).astype(np.float32), faces.astype(np.uint32)
    # corners lie on the grid of half cells: pack their integer coordinates into one key each
    corner_index = np.rint(quads.reshape(-1, 3) * (2.0 / size)).astype(np.int64)
    corner_index -= corner_index.min(axis=0)
    corner_span = corner_index.max(axis=0) + 1
    keys = corner_index @ np.array([corner_span[1] * corner_span[2], corner_span[2], 1])
    unique_keys, first_of, remap = np.unique(keys, return_index=True, return_inverse=True)
    vertices = quads.reshape(-1, 3)[first_of].astype(np.float32)
    return vertices, remap.reshape(-1)[faces].astype(np.uint32)


def display_transform(center: np.ndarray) -> np.ndarray:
    """4x4 transform from the NED world to the display frame, ``center`` at the origin."""
    transform = np.eye(4)
    transform[:3, :3] = NED_TO_DISPLAY
    transform[:3, 3] = -NED_TO_DISPLAY @ np.asarray(center, dtype=float)
    return transform


def pose_matrix(position: np.ndarray, quaternion_xyzw: np.ndarray) -> np.ndarray:
    """4x4 homogeneous matrix of a position and an (x, y, z, w) quaternion."""
    matrix = np.eye(4)
    matrix[:3, :3] = Rotation.from_quat(np.asarray(quaternion_xyzw, dtype=float)).as_matrix()
    matrix[:3, 3] = position
    return matrix


def _safe_name(name: str) -> str:
    return name.replace("/", "_").replace(" ", "_") or "unnamed"


# -- compact animation tracks -------------------------------------------------------------------
class ArrayTrack:
    """A keyframe track lowered as flat typed arrays (three.js ``times`` / ``values``).

    ``meshcat.animation.AnimationTrack`` lowers every key as ``{time, value}`` map entries
    (about 60 bytes per vector key); three.js ``KeyframeTrack.parse`` also accepts flat
    ``times`` and ``values`` arrays, which this class sends as float32 typed arrays (4 bytes a
    number). Boolean tracks (``visible``) keep a list of booleans, as three.js wants.

    Attributes:
        name: the animated property (``position``, ``quaternion``, ``visible``...).
        jstype: three.js track type (``vector3``, ``quaternion``, ``boolean``, ``number``).
        times: key times (n,), in clip frames (seconds when the clip's fps is 1).
        values: key values (n, d) or (n,).
    """

    __slots__ = ("name", "jstype", "times", "values")

    def __init__(self, name: str, jstype: str, times: np.ndarray, values: np.ndarray) -> None:
        times = np.asarray(times, dtype=float)
        values = np.asarray(values)
        if times.ndim != 1 or len(values) != len(times) or len(times) == 0:
            raise ViewerError(
                f"track '{name}': need one value per key time and at least one key, got "
                f"{times.shape} times and {values.shape} values"
            )
        self.name = name
        self.jstype = jstype
        self.times = times
        self.values = values

    def lower(self) -> dict[str, Any]:
        """The three.js JSON of the track, with typed arrays as msgpack extensions."""
        if self.jstype == "boolean":
            values: Any = [bool(v) for v in self.values]
        else:
            values = mg.pack_numpy_array(self.values.astype(np.float32).ravel())["array"]
        return {
            "name": "." + self.name,
            "type": self.jstype,
            "times": mg.pack_numpy_array(self.times.astype(np.float32))["array"],
            "values": values,
        }


def boolean_change_track(name: str, times: np.ndarray, flags: np.ndarray) -> ArrayTrack:
    """A ``boolean`` track keeping only the first key and the keys where the value changes."""
    flags = np.asarray(flags, dtype=bool)
    keep = np.ones(len(flags), dtype=bool)
    keep[1:] = flags[1:] != flags[:-1]
    return ArrayTrack(name, "boolean", np.asarray(times)[keep], flags[keep])


# -- live server --------------------------------------------------------------------------------
class MeshcatServer:
    """meshcat's zmq/websocket server in a subprocess bound to 127.0.0.1.

    Attributes:
        process: the server subprocess.
        zmq_url: where clients send commands (``tcp://127.0.0.1:6000`` or the next free port).
        web_url: the page to open in a browser.
    """

    def __init__(self, timeout: float = 20.0) -> None:
        """Start the server and wait until it prints its URLs.

        Raises:
            ViewerError: the server exited or did not report its URLs within ``timeout`` [s].
        """
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            bufsize=0,  # unbuffered: select() sees every line still unread
        )
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        assert self.process.stdout is not None
        try:
            while len(urls) < 2:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0 or self.process.poll() is not None:
                    raise ViewerError(
                        "the meshcat server did not start "
                        f"(exit code {self.process.poll()}, urls seen: {urls})"
                    )
                ready, _, _ = select.select([self.process.stdout], [], [], remaining)
                if ready:
                    line = self.process.stdout.readline().decode("utf-8").strip()
                    key, _, value = line.partition("=")
                    if key in ("zmq_url", "web_url"):
                        urls[key] = value
        except BaseException:
            self.stop()
            raise
        self.zmq_url = urls["zmq_url"]
        self.web_url = urls["web_url"]
        atexit.register(self.stop)

    @property
    def running(self) -> bool:
        """Whether the subprocess is still alive."""
        return self.process.poll() is None

    def stop(self) -> None:
        """Terminate the subprocess (kill it after 5 s) and release its pipe. Idempotent."""
        atexit.unregister(self.stop)
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()


# -- the viewer ---------------------------------------------------------------------------------
class Viewer:
    """A MeshCat scene of one robot, offline (recorded to HTML) or live (local server).

    Example::

        with Viewer(robot, live=True) as viewer:      # prints the URL to open
            viewer.add_spheres(2)
            viewer.display(q)

        viewer = Viewer(robot)                          # offline
        viewer.display(q)
        page = viewer.static_html()

    Attributes:
        robot: the robot shown.
        vis: the root ``meshcat.Visualizer``.
        world: the visualizer at ``/meshcat/world`` (NED frame, see module docstring).
        server: the live server, or ``None`` offline.
    """

    def __init__(
        self,
        robot: Any,
        *,
        live: bool = False,
        center: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        server_timeout: float = 20.0,
    ) -> None:
        """Create the scene and load the robot's visual geometry.

        Args:
            robot: a :class:`tpqp.robot.Robot` (``model``, ``collision_model``, ``visual_model``,
                ``state(q)``, ``safety_spheres(mode)``).
            live: start meshcat's server on 127.0.0.1 and send commands to it.
            center: world point [m] (NED) shown at the viewer origin; the camera orbits it.
            server_timeout: seconds to wait for the live server to start.
        """
        from pinocchio.visualize import MeshcatVisualizer

        self.robot = robot
        self.server: MeshcatServer | None = None
        self._window: Any
        if live:
            from meshcat.visualizer import ViewerWindow

            self.server = MeshcatServer(timeout=server_timeout)
            try:
                self._window = ViewerWindow(
                    zmq_url=self.server.zmq_url, start_server=False, server_args=[]
                )
            except BaseException:
                self.server.stop()
                raise
        else:
            self._window = Recorder()
        self.vis = meshcat.Visualizer(window=self._window)
        self.world = self.vis["world"]
        self.center = np.zeros(3)
        self.set_center(center)
        visual_model = robot.visual_model
        # the collision geometry is drawn only when the robot has no visual geometry
        collision_model = robot.collision_model if visual_model is None else None
        self._robot_viz = MeshcatVisualizer(robot.model, collision_model, visual_model)
        self._robot_viz.initViewer(viewer=self.world)
        self._robot_viz.loadViewerModel(rootNodeName="robot")
        self._geometry_type = (
            pin.GeometryType.VISUAL if visual_model is not None else pin.GeometryType.COLLISION
        )
        if visual_model is None:
            self._robot_viz.displayCollisions(True)
        self._sphere_modes: list[int] = []
        self._closed = False
        if live:
            atexit.register(self.close)

    # -- life cycle ------------------------------------------------------------------------------
    @property
    def live(self) -> bool:
        """Whether commands go to a live server."""
        return self.server is not None

    @property
    def url(self) -> str | None:
        """The page of the live viewer (``None`` offline)."""
        return self.server.web_url if self.server is not None else None

    def close(self) -> None:
        """Stop the live server (if any) and close its socket. Idempotent."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.close)
        if self.server is not None:
            socket = getattr(self._window, "zmq_socket", None)
            if socket is not None:
                socket.close(linger=0)
            self.server.stop()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    # -- static content --------------------------------------------------------------------------
    def node(self, name: str) -> meshcat.Visualizer:
        """The visualizer at ``/meshcat/world/<name>``."""
        return self.world[name]

    def path_of(self, name: str) -> MeshcatPath:
        """meshcat path of the node ``/meshcat/world/<name>`` (for animation clips)."""
        return self.world[name].path

    def geometry_nodes(self) -> list[tuple[int, str]]:
        """``(geometry id, node name)`` of every robot geometry drawn."""
        viz = self._robot_viz
        model = viz.visual_model if self._geometry_type == pin.GeometryType.VISUAL else None
        model = model if model is not None else viz.collision_model
        return [
            (index, viz.getViewerNodeName(obj, self._geometry_type))
            for index, obj in enumerate(model.geometryObjects)
        ]

    def geometry_placements(self, q: np.ndarray) -> np.ndarray:
        """World placements (g, 4, 4) of the drawn robot geometries at configuration ``q``."""
        viz = self._robot_viz
        if self._geometry_type == pin.GeometryType.VISUAL:
            geometry_model, geometry_data = viz.visual_model, viz.visual_data
        else:
            geometry_model, geometry_data = viz.collision_model, viz.collision_data
        pin.forwardKinematics(viz.model, viz.data, np.asarray(q, dtype=float))
        pin.updateGeometryPlacements(viz.model, viz.data, geometry_model, geometry_data)
        return np.array([placement.homogeneous for placement in geometry_data.oMg])

    def add_spheres(self, mode: int) -> list[str]:
        """Draw the safety spheres of ``mode`` (idle and active copies); returns their names."""
        spheres = self.robot.safety_spheres(mode)
        names = [_safe_name(name) for name in spheres.names]
        for name, radius in zip(names, np.asarray(spheres.radii, dtype=float), strict=True):
            node = self.node(f"spheres/mode{mode}/{name}")
            node["idle"].set_object(
                mg.Sphere(float(radius)),
                mg.MeshLambertMaterial(
                    color=SPHERE_IDLE_COLOR.get(mode, 0x2E86C1), opacity=0.3, depthWrite=False
                ),
            )
            node["active"].set_object(
                mg.Sphere(float(radius) * 1.01),
                mg.MeshLambertMaterial(color=SPHERE_ACTIVE_COLOR, opacity=0.55, depthWrite=False),
            )
            node["active"].set_property("visible", False)
        if mode not in self._sphere_modes:
            self._sphere_modes.append(mode)
        return names

    def add_cells(
        self,
        name: str,
        centers: np.ndarray,
        size: float,
        color: int = 0xE67E22,
        opacity: float = 0.6,
        shared_vertices: bool = False,
    ) -> int:
        """Draw octree cells as ONE merged mesh at ``/meshcat/world/<name>``.

        ``shared_vertices`` (see :func:`merged_box_mesh`) makes large maps lighter.

        Returns:
            the number of triangles sent.
        """
        vertices, faces = merged_box_mesh(centers, size, shared_vertices=shared_vertices)
        node = self.node(name)
        if len(faces) == 0:
            node.delete()
            return 0
        node.set_object(
            mg.TriangularMeshGeometry(vertices, faces),
            mg.MeshLambertMaterial(
                color=color, opacity=opacity, transparent=opacity < 1.0, depthWrite=opacity >= 1.0
            ),
        )
        return len(faces)

    def add_waypoints(
        self,
        positions: np.ndarray,
        quaternions: np.ndarray,
        names: Sequence[str] | None = None,
        scale: float = 0.25,
    ) -> list[str]:
        """Draw a triad (x red, y green, z blue) at every waypoint pose; returns node names."""
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        quaternions = np.asarray(quaternions, dtype=float).reshape(-1, 4)
        labels = list(names) if names is not None else [str(i) for i in range(len(positions))]
        nodes = []
        for index, (position, quaternion) in enumerate(zip(positions, quaternions, strict=True)):
            node_name = f"waypoints/{index:02d}_{_safe_name(labels[index])}"
            node = self.node(node_name)
            node.set_object(mg.triad(scale))
            node.set_transform(pose_matrix(position, quaternion))
            nodes.append(node_name)
        return nodes

    def add_markers(self, waypoint_radius: float = 0.06, target_radius: float = 0.03) -> None:
        """Draw the current-waypoint marker and the moving-reference marker."""
        self.node("waypoints/current").set_object(
            mg.Sphere(waypoint_radius), mg.MeshLambertMaterial(color=WAYPOINT_MARKER_COLOR)
        )
        self.node("target").set_object(
            mg.Sphere(target_radius), mg.MeshLambertMaterial(color=TARGET_MARKER_COLOR)
        )

    def add_path(
        self, points: np.ndarray, name: str = "path/whole", colors: np.ndarray | None = None
    ) -> None:
        """Draw a polyline through ``points`` (n, 3), optionally with per-point RGB colours."""
        points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        if len(points) < 2:
            return
        color_array = None if colors is None else np.asarray(colors, np.float32).reshape(-1, 3)
        geometry = mg.PointsGeometry(points.T, color=None if color_array is None else color_array.T)
        material = mg.LineBasicMaterial(
            color=0xFFFFFF if color_array is not None else 0x1F77B4,
            vertexColors=color_array is not None,
        )
        self.node(name).set_object(mg.Line(geometry, material))

    def set_center(self, center: Sequence[float] | np.ndarray) -> None:
        """Show the world point ``center`` [m] (NED) at the viewer origin (the orbit centre)."""
        self.center = np.asarray(center, dtype=float).reshape(3).copy()
        self.world.set_transform(display_transform(self.center))

    def show_run(self, run_dir: str | Path, **options: Any) -> None:
        """Draw a run folder and play its animation in this viewer (live or offline).

        Args:
            run_dir: folder written by ``tpqp run ... --out DIR``.
            options: ``max_fps``, ``max_keyframes``, ``path_mode`` of
                :func:`tpqp.viz.replay.build_replay`.
        """
        from tpqp.runs import load_run
        from tpqp.viz.replay import build_replay

        build_replay(load_run(run_dir), self.robot, viewer=self, **options)

    def set_camera(self, offset: Sequence[float] | np.ndarray) -> None:
        """Put the camera at ``offset`` from the scene centre, in display axes (z up)."""
        x, y, z = (float(v) for v in offset)
        # the default camera sits under a node turning three.js' y-up into z-up
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])

    def set_floor(self, depth: float) -> None:
        """Move MeshCat's grid to the horizontal plane at NED ``z = depth``."""
        transform = np.eye(4)
        transform[2, 3] = -(depth - self.center[2])
        self.vis["/Grid"].set_transform(transform)

    # -- state -----------------------------------------------------------------------------------
    def display(
        self,
        q: Sequence[float] | np.ndarray,
        mode: int | None = None,
        sphere_active: Sequence[bool] | np.ndarray | None = None,
    ) -> None:
        """Show the robot at ``q``; move the drawn spheres with it.

        Args:
            q: configuration (nq,).
            mode: if given, only the spheres of this mode are shown.
            sphere_active: which spheres of ``mode`` have an active avoidance row.
        """
        q = np.asarray(q, dtype=float)
        self._robot_viz.display(q)
        if not self._sphere_modes:
            return
        state = self.robot.state(q)
        for drawn_mode in self._sphere_modes:
            spheres = self.robot.safety_spheres(drawn_mode)
            group = self.node(f"spheres/mode{drawn_mode}")
            group.set_property("visible", mode is None or mode == drawn_mode)
            centers = np.asarray(state.sphere_centers(spheres), dtype=float)
            active = np.zeros(len(centers), dtype=bool)
            if sphere_active is not None and drawn_mode == mode:
                active = np.asarray(sphere_active, dtype=bool)
            for name, center, flag in zip(spheres.names, centers, active, strict=True):
                node = self.node(f"spheres/mode{drawn_mode}/{_safe_name(name)}")
                node.set_transform(meshcat.transformations.translation_matrix(center))
                node["active"].set_property("visible", bool(flag))
                node["idle"].set_property("visible", not bool(flag))

    def animate(self, animation: Animation, play: bool = True) -> None:
        """Send one animation (every track of the scene) to the viewer."""
        self.vis.set_animation(animation, play=play, repetitions=1)

    def static_html(
        self, title: str = "tpqp", overlay_html: str = "", extra_script: str = ""
    ) -> str:
        """Self-contained HTML of the current scene (offline viewers only).

        Raises:
            ViewerError: the viewer is live (use its URL, or ``vis.static_html()``).
        """
        if not isinstance(self._window, Recorder):
            raise ViewerError("static_html() needs an offline Viewer (live=False)")
        return self._window.static_html(
            title=title, overlay_html=overlay_html, extra_script=extra_script
        )


def new_clip() -> AnimationClip:
    """An animation clip whose key times are seconds (fps 1)."""
    return AnimationClip(fps=1)


def robot_scene_html(
    robot: Any,
    spheres_modes: Sequence[int] = (1, 2),
    q: Sequence[float] | np.ndarray | None = None,
) -> str:
    """Static HTML of the robot with the safety spheres of ``spheres_modes``.

    Args:
        robot: a :class:`tpqp.robot.Robot`.
        spheres_modes: sphere sets to draw (each a group that can be hidden in the GUI).
        q: configuration; the robot's neutral configuration by default.
    """
    q_shown = np.asarray(robot.neutral() if q is None else q, dtype=float)
    base = q_shown[:3] if q_shown.size >= 3 else np.zeros(3)
    viewer = Viewer(robot, center=base + [0.5, 0.0, 0.3])
    for mode in spheres_modes:
        viewer.add_spheres(mode)
    viewer.display(q_shown)
    viewer.set_camera([2.2, -2.6, 1.4])
    viewer.set_floor(float(base[2]) + 1.0)
    return viewer.static_html(title=f"{getattr(robot, 'name', 'robot')}: safety spheres")
