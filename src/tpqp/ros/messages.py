"""ROS 2 messages built from one distro's ``rosbags`` typestore.

The message classes come from the chosen distro's store (``visualization_msgs/Marker`` differs
between Humble and Jazzy, so a bag's schemas and its messages must come from one store).
:class:`MessageFactory` builds the few messages the bag holds, from numpy values, with every
field a viewer reads set (a Marker's orientation is a unit quaternion, never zeros: RViz drops
a marker with an invalid quaternion).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tpqp.errors import ExportError

DISTROS = ("humble", "jazzy")
"""ROS 2 distributions whose message definitions a bag can be written with."""

Vector = Sequence[float] | np.ndarray
"""A point, vector or quaternion: a sequence of floats or a numpy array."""

_EMPTY_BYTES = np.zeros(0, dtype=np.uint8)
_IDENTITY_QUATERNION = (0.0, 0.0, 0.0, 1.0)


def typestore(distro: str) -> Any:
    """The ``rosbags`` typestore of a ROS 2 distro (``"humble"`` or ``"jazzy"``).

    Raises:
        ExportError: another distro name.
    """
    from rosbags.typesys import Stores, get_typestore

    stores = {"humble": Stores.ROS2_HUMBLE, "jazzy": Stores.ROS2_JAZZY}
    if distro not in stores:
        raise ExportError(f"unknown ROS 2 distro {distro!r}; choose one of {', '.join(DISTROS)}")
    return get_typestore(stores[distro])


def time_parts(t_ns: int) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time in nanoseconds (nanosec in [0, 1e9))."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return sec, nanosec


def seconds_to_ns(t: np.ndarray) -> np.ndarray:
    """Times [s] as int64 nanoseconds, rounded to the nearest nanosecond."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


class MessageFactory:
    """Builds messages of one typestore.

    Args:
        store: a ``rosbags`` typestore (:func:`typestore`).
    """

    def __init__(self, store: Any) -> None:
        self.store = store
        self._headers: dict[tuple[int, str], Any] = {}
        types = store.types
        self._time = types["builtin_interfaces/msg/Time"]
        self._duration = types["builtin_interfaces/msg/Duration"]
        self._header = types["std_msgs/msg/Header"]
        self._string = types["std_msgs/msg/String"]
        self._color = types["std_msgs/msg/ColorRGBA"]
        self._vector3 = types["geometry_msgs/msg/Vector3"]
        self._point = types["geometry_msgs/msg/Point"]
        self._quaternion = types["geometry_msgs/msg/Quaternion"]
        self._pose = types["geometry_msgs/msg/Pose"]
        self._pose_stamped = types["geometry_msgs/msg/PoseStamped"]
        self._transform = types["geometry_msgs/msg/Transform"]
        self._transform_stamped = types["geometry_msgs/msg/TransformStamped"]
        self._tf_message = types["tf2_msgs/msg/TFMessage"]
        self._joint_state = types["sensor_msgs/msg/JointState"]
        self._compressed_image = types["sensor_msgs/msg/CompressedImage"]
        self._marker = types["visualization_msgs/msg/Marker"]
        self._marker_array = types["visualization_msgs/msg/MarkerArray"]
        self._mesh_file = types["visualization_msgs/msg/MeshFile"]
        self._path = types["nav_msgs/msg/Path"]
        self._clock = types["rosgraph_msgs/msg/Clock"]
        self._key_value = types["diagnostic_msgs/msg/KeyValue"]
        self._status = types["diagnostic_msgs/msg/DiagnosticStatus"]
        self._diagnostic_array = types["diagnostic_msgs/msg/DiagnosticArray"]
        self.marker_types = {
            name: int(getattr(self._marker, name))
            for name in ("ARROW", "CUBE", "SPHERE", "LINE_STRIP", "CUBE_LIST", "SPHERE_LIST")
        }
        self.marker_types["TEXT_VIEW_FACING"] = int(self._marker.TEXT_VIEW_FACING)
        self.marker_actions = {
            name: int(getattr(self._marker, name)) for name in ("ADD", "DELETE", "DELETEALL")
        }

    def serialize(self, message: Any) -> bytes:
        """CDR bytes of a message of this store."""
        return bytes(self.store.serialize_cdr(message, message.__msgtype__))

    # -- small pieces --------------------------------------------------------------------------
    def time(self, t_ns: int) -> Any:
        sec, nanosec = time_parts(t_ns)
        return self._time(sec=sec, nanosec=nanosec)

    def header(self, t_ns: int, frame_id: str) -> Any:
        """A ``std_msgs/Header``; the headers of the latest stamps are shared (messages are
        only serialised, never changed)."""
        key = (int(t_ns), frame_id)
        header = self._headers.get(key)
        if header is None:
            if len(self._headers) > 64:
                self._headers.clear()
            header = self._headers[key] = self._header(stamp=self.time(t_ns), frame_id=frame_id)
        return header

    def point(self, xyz: Vector) -> Any:
        return self._point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))

    def quaternion(self, xyzw: Vector) -> Any:
        return self._quaternion(
            x=float(xyzw[0]), y=float(xyzw[1]), z=float(xyzw[2]), w=float(xyzw[3])
        )

    def pose(self, position: Vector, xyzw: Vector = _IDENTITY_QUATERNION) -> Any:
        return self._pose(position=self.point(position), orientation=self.quaternion(xyzw))

    def color(self, rgba: Vector) -> Any:
        return self._color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))

    # -- messages ------------------------------------------------------------------------------
    def string(self, text: str) -> Any:
        return self._string(data=text)

    def clock(self, t_ns: int) -> Any:
        return self._clock(clock=self.time(t_ns))

    def transform(
        self,
        t_ns: int,
        parent: str,
        child: str,
        translation: Vector,
        xyzw: Vector,
    ) -> Any:
        """``geometry_msgs/TransformStamped``: the pose of ``child`` in ``parent``."""
        return self._transform_stamped(
            header=self.header(t_ns, parent),
            child_frame_id=child,
            transform=self._transform(
                translation=self._vector3(
                    x=float(translation[0]), y=float(translation[1]), z=float(translation[2])
                ),
                rotation=self.quaternion(xyzw),
            ),
        )

    def tf_message(self, transforms: Sequence[Any]) -> Any:
        return self._tf_message(transforms=list(transforms))

    def joint_state(
        self, t_ns: int, names: Sequence[str], position: np.ndarray, velocity: np.ndarray
    ) -> Any:
        return self._joint_state(
            header=self.header(t_ns, ""),
            name=list(names),
            position=np.asarray(position, dtype=np.float64),
            velocity=np.asarray(velocity, dtype=np.float64),
            effort=np.zeros(0, dtype=np.float64),
        )

    def pose_stamped(
        self,
        t_ns: int,
        frame_id: str,
        position: Vector,
        xyzw: Vector = _IDENTITY_QUATERNION,
    ) -> Any:
        return self._pose_stamped(
            header=self.header(t_ns, frame_id), pose=self.pose(position, xyzw)
        )

    def path(self, t_ns: int, frame_id: str, poses: Sequence[Any]) -> Any:
        return self._path(header=self.header(t_ns, frame_id), poses=list(poses))

    def marker(
        self,
        t_ns: int,
        frame_id: str,
        ns: str,
        marker_id: int,
        kind: str,
        *,
        action: str = "ADD",
        position: Vector = (0.0, 0.0, 0.0),
        xyzw: Vector = _IDENTITY_QUATERNION,
        scale: Vector = (1.0, 1.0, 1.0),
        rgba: Vector = (1.0, 1.0, 1.0, 1.0),
        points: np.ndarray | None = None,
        text: str = "",
    ) -> Any:
        """A ``visualization_msgs/Marker`` of this store (``kind``: ``"CUBE_LIST"``...)."""
        point_list = [] if points is None else [self.point(p) for p in np.asarray(points, float)]
        return self._marker(
            header=self.header(t_ns, frame_id),
            ns=ns,
            id=int(marker_id),
            type=self.marker_types[kind],
            action=self.marker_actions[action],
            pose=self.pose(position, xyzw),
            scale=self._vector3(x=float(scale[0]), y=float(scale[1]), z=float(scale[2])),
            color=self.color(rgba),
            lifetime=self._duration(sec=0, nanosec=0),
            frame_locked=False,
            points=point_list,
            colors=[],
            texture_resource="",
            texture=self._compressed_image(header=self.header(0, ""), format="", data=_EMPTY_BYTES),
            uv_coordinates=[],
            text=text,
            mesh_resource="",
            mesh_file=self._mesh_file(filename="", data=_EMPTY_BYTES),
            mesh_use_embedded_materials=False,
        )

    def delete_all(self, t_ns: int, frame_id: str) -> Any:
        """A DELETEALL marker: the viewer drops the markers the topic drew before."""
        return self.marker(t_ns, frame_id, "", 0, "SPHERE", action="DELETEALL")

    def marker_array(self, markers: Sequence[Any]) -> Any:
        return self._marker_array(markers=list(markers))

    def diagnostic_status(
        self, name: str, message: str, values: Sequence[tuple[str, str]], level: int = 0
    ) -> Any:
        return self._status(
            level=int(level),
            name=name,
            message=message,
            hardware_id="tpqp",
            values=[self._key_value(key=k, value=v) for k, v in values],
        )

    def diagnostic_array(self, t_ns: int, statuses: Sequence[Any]) -> Any:
        return self._diagnostic_array(header=self.header(t_ns, ""), status=list(statuses))
