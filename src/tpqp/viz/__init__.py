"""MeshCat views of tpqp: offline HTML replays of runs and a live viewer for notebooks.

* :class:`tpqp.viz.recorder.Recorder`: a meshcat window recording the scene (no server).
* :class:`tpqp.viz.viewer.Viewer`: robot, safety spheres, obstacle cells, waypoints, paths;
  offline or live (``live=True`` starts meshcat's server on 127.0.0.1).
* :func:`tpqp.viz.replay.write_replay`: ``replay.html`` of a run folder;
  :func:`tpqp.viz.replay.show_run`: a run folder played in a viewer.
* :mod:`tpqp.viz.scene_geometry`: what both draw with (display frame, colours, merged cell
  meshes, animation tracks).
"""

from __future__ import annotations

from tpqp.viz.recorder import Recorder, RecorderError
from tpqp.viz.replay import build_replay, replay_html, show_run, write_replay
from tpqp.viz.scene_geometry import ViewerError
from tpqp.viz.viewer import MeshcatServer, Viewer, robot_scene_html

__all__ = [
    "MeshcatServer",
    "Recorder",
    "RecorderError",
    "Viewer",
    "ViewerError",
    "build_replay",
    "replay_html",
    "robot_scene_html",
    "show_run",
    "write_replay",
]
