"""Runs as ROS 2 bags, and the viewer configurations that show them.

* :func:`tpqp.ros.bag.write_bag`: a run folder as a rosbag2 folder (MCAP storage), the bag
  behind ``tpqp export RUN_DIR --bag`` and ``tpqp run ... --bag`` (docs/ros.md).
* :func:`foxglove_layout` and :func:`rviz_config`: the Foxglove layout and the RViz
  configuration that ship with tpqp and show such a bag (robot, cells, spheres, paths).
"""

from __future__ import annotations

from pathlib import Path

from tpqp.ros.bag import (
    DEFAULT_DISTRO,
    MAP_FRAME,
    NED_IN_ENU,
    TOPICS,
    WORLD_FRAME,
    BagInfo,
    Topic,
    write_bag,
)
from tpqp.ros.messages import DISTROS

_HERE = Path(__file__).resolve().parent


def foxglove_layout() -> Path:
    """Path of the Foxglove layout (JSON) for a tpqp bag."""
    return _HERE / "foxglove_layout.json"


def rviz_config() -> Path:
    """Path of the RViz 2 configuration (``.rviz``) for a tpqp bag."""
    return _HERE / "tpqp.rviz"


__all__ = [
    "BagInfo",
    "DEFAULT_DISTRO",
    "DISTROS",
    "MAP_FRAME",
    "NED_IN_ENU",
    "TOPICS",
    "Topic",
    "WORLD_FRAME",
    "foxglove_layout",
    "rviz_config",
    "write_bag",
]
