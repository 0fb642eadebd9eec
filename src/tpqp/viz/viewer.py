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
from types import TracebackType
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from meshcat.path import Path as MeshcatPath

from tpqp.viz.recorder import Recorder
from tpqp.viz.scene_geometry import (
    SPHERE_ACTIVE_COLOR,
    SPHERE_IDLE_COLOR,
    TARGET_MARKER_COLOR,
    WAYPOINT_MARKER_COLOR,
    ViewerError,
    display_transform,
    merged_box_mesh,
    pose_matrix,
    safe_name,
)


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
        names = [safe_name(name) for name in spheres.names]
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
            node_name = f"waypoints/{index:02d}_{safe_name(labels[index])}"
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
                node = self.node(f"spheres/mode{drawn_mode}/{safe_name(name)}")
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
