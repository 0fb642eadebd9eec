"""A picture of a tpqp bag drawn from the bag alone (matplotlib; no ROS, RViz or Foxglove).

:func:`read_bag` reads a rosbag2 folder written by :func:`tpqp.ros.write_bag` back with
``rosbags`` (the typestore is the distro whose ``MarkerArray`` definition the bag carries);
:func:`plot_bag` draws, in ROS's ``map`` frame (ENU: east right, north up), what the bag's
messages hold: the cells of ``/tpqp/cells``, the tool path of ``/tpqp/tool_path``, the
waypoints, the vehicle's path and kinematic chain composed from ``/tf_static`` and ``/tf``, and
the safety spheres of ``/tpqp/spheres`` at one step, red where their avoidance row is active.
It is a check of the bag's content, not a screenshot of a viewer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from tpqp.errors import ExportError
from tpqp.ros.bag import MAP_FRAME
from tpqp.ros.messages import DISTROS, typestore

_CHAIN = ("base_link", "arm_base", "link1", "link2", "link3", "link4", "end_effector", "tool")


@dataclass
class BagContent:
    """The messages of a bag, deserialised.

    Attributes:
        distro: the distro whose message definitions the bag carries.
        messages: per topic, ``(log time [ns], message)`` in time order.
    """

    distro: str
    messages: dict[str, list[tuple[int, Any]]]

    def first(self, topic: str) -> Any:
        return self.messages[topic][0][1]


def _distro_of(connections: list[Any]) -> str:
    by_topic = {c.topic: c for c in connections}
    marker = by_topic.get("/tpqp/cells")
    if marker is None:
        raise ExportError("not a tpqp bag: no /tpqp/cells topic")
    for distro in DISTROS:
        definition, _ = typestore(distro).generate_msgdef(marker.msgtype, ros_version=2)
        if definition == marker.msgdef.data:
            return distro
    raise ExportError("the bag's MarkerArray definition is neither Humble's nor Jazzy's")


def read_bag(path: str | Path) -> BagContent:
    """Every message of a tpqp bag, deserialised with the bag's own distro."""
    from rosbags.rosbag2 import Reader

    messages: dict[str, list[tuple[int, Any]]] = {}
    with Reader(Path(path)) as reader:
        distro = _distro_of(list(reader.connections))
        store = typestore(distro)
        for connection, t, raw in reader.messages():
            message = store.deserialize_cdr(raw, connection.msgtype)
            messages.setdefault(connection.topic, []).append((t, message))
    return BagContent(distro, messages)


def _matrix(transform: Any) -> np.ndarray:
    out = np.eye(4)
    r, v = transform.rotation, transform.translation
    out[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    out[:3, 3] = [v.x, v.y, v.z]
    return out


def frame_positions(content: BagContent, step: int, frames: tuple[str, ...]) -> np.ndarray:
    """(n, 3) positions of ``frames`` in ``map`` at one step, composed from ``/tf_static`` and
    that step's ``/tf``."""
    tree = {}
    for message in [
        *content.first("/tf_static").transforms,
        *content.messages["/tf"][step][1].transforms,
    ]:
        tree[message.child_frame_id] = (message.header.frame_id, _matrix(message.transform))
    out = []
    for name in frames:
        pose, frame = np.eye(4), name
        while frame != MAP_FRAME:
            parent, local = tree[frame]
            pose, frame = local @ pose, parent
        out.append(pose[:3, 3])
    return np.array(out)


def _to_map(content: BagContent, points: Any) -> np.ndarray:
    """Points of ``world_ned`` in ``map``, by the bag's own static transform."""
    (world,) = [m for m in content.first("/tf_static").transforms if m.header.frame_id == MAP_FRAME]
    matrix = _matrix(world.transform)
    return np.asarray(points, float) @ matrix[:3, :3].T + matrix[:3, 3]


def _xyz(points: Any) -> np.ndarray:
    return np.array([[p.x, p.y, p.z] for p in points], dtype=float).reshape(-1, 3)


def _rgba(color: Any) -> tuple[float, float, float, float]:
    return (float(color.r), float(color.g), float(color.b), float(color.a))


def _draw_cells(ax: Any, content: BagContent, order: tuple[str, ...]) -> None:
    from matplotlib.collections import PolyCollection

    corners = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    markers = {m.ns: m for m in content.first("/tpqp/cells").markers}
    for ns in order:
        if ns not in markers:
            continue
        marker = markers[ns]
        centers = _to_map(content, _xyz(marker.points))
        size = float(marker.scale.x)
        rgba = _rgba(marker.color)
        if ns == "structure":
            rgba = (*rgba[:3], 0.8)
        squares = centers[:, None, :2] + size * corners[None]  # (n, 4, 2), seen from above
        ax.add_collection(
            PolyCollection(squares, facecolors=rgba, edgecolors="none", label=f"/tpqp/cells {ns}")
        )


def _busiest_step(content: BagContent) -> int:
    """The step whose spheres have the most red (active) ones, the latest of equals."""
    counts = [
        sum(1 for m in message.markers[1:] if m.color.r > 0.8 and m.color.g < 0.4)
        for _, message in content.messages["/tpqp/spheres"]
    ]
    return int(len(counts) - 1 - np.argmax(counts[::-1]))


def plot_bag(path: str | Path, out: str | Path, step: int | None = None) -> Path:
    """Draw a tpqp bag (plan view of the whole scene, and of the robot at ``step``) to a PNG.

    Args:
        path: the rosbag2 folder.
        out: the image to write.
        step: the step whose spheres and kinematic chain are drawn; by default the step with
            the most active spheres.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    content = read_bag(path)
    step = _busiest_step(content) if step is None else step
    t_step = content.messages["/tpqp/spheres"][step][0] * 1e-9
    tool = _to_map(content, _xyz(s.pose.position for s in content.first("/tpqp/tool_path").poses))
    base = _to_map(
        content,
        [
            _xyz([m.transform.translation])[0]
            for _, message in content.messages["/tf"]
            for m in message.transforms
            if m.child_frame_id == "base_link"
        ],
    )
    names = [m for m in content.first("/tpqp/waypoints").markers if m.ns == "waypoint_names"]
    waypoints = _to_map(content, _xyz(m.pose.position for m in names))
    chain = frame_positions(content, step, _CHAIN)
    spheres = content.messages["/tpqp/spheres"][step][1].markers[1:]

    figure, axes = plt.subplots(1, 2, figsize=(13, 6.2))
    for number, ax in enumerate(axes):
        _draw_cells(ax, content, ("mode1", "structure", "mode2"))
        ax.plot(base[:, 0], base[:, 1], color="0.35", lw=0.8, ls="--", label="base_link (/tf)")
        ax.plot(tool[:, 0], tool[:, 1], color="#D4AC0D", lw=1.4, label="/tpqp/tool_path")
        ax.plot(waypoints[:, 0], waypoints[:, 1], "k+", ms=8, label="/tpqp/waypoints")
        if number == 0:
            for marker, (x, y, _) in zip(names, waypoints, strict=True):
                ax.annotate(
                    marker.text, (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points"
                )
        for marker in spheres:
            center = _to_map(content, _xyz([marker.pose.position]))[0]
            rgba = _rgba(marker.color)
            ax.add_patch(
                Circle(center[:2], marker.scale.x / 2, facecolor=(*rgba[:3], 0.25),
                       edgecolor=rgba[:3], lw=0.8)
            )  # fmt: skip
        ax.plot(chain[:, 0], chain[:, 1], "o-", color="k", ms=2.5, lw=1.2, label="links (/tf)")
        ax.set_aspect("equal")
        ax.set_xlabel("map x = east [m]")
        ax.set_ylabel("map y = north [m]")
    low = np.minimum(tool.min(axis=0), base.min(axis=0)) - 1.5
    high = np.maximum(tool.max(axis=0), base.max(axis=0)) + 1.5
    axes[0].set_xlim(low[0], high[0])
    axes[0].set_ylim(low[1], high[1])
    axes[0].set_title("whole run (plan view, ENU map frame)", fontsize=10)
    axes[0].legend(loc="upper left", fontsize=7, framealpha=0.85)
    reach = max(2.0, float(np.ptp(chain[:, :2], axis=0).max()) + 1.2)
    middle = chain[:, :2].mean(axis=0)
    axes[1].set_xlim(middle[0] - reach, middle[0] + reach)
    axes[1].set_ylim(middle[1] - reach, middle[1] + reach)
    active = sum(1 for m in spheres if m.color.r > 0.8 and m.color.g < 0.4)
    axes[1].set_title(
        f"t = {t_step:.1f} s: {len(spheres)} safety spheres (/tpqp/spheres), {active} active (red)",
        fontsize=10,
    )
    figure.suptitle(
        f"Drawn with matplotlib from the messages of {Path(path).name}/ read back with rosbags "
        f"({content.distro} definitions); not a screenshot of RViz or Foxglove",
        fontsize=9,
    )
    figure.tight_layout()
    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(target, dpi=110)
    plt.close(figure)
    return target
