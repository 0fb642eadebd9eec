"""tpqp: set-based task-priority kinematic control for underwater vehicle-manipulators."""

from __future__ import annotations

from tpqp.errors import (
    ConfigurationError,
    DepthError,
    LevelError,
    MissionError,
    ModelFileError,
    OctreeError,
    PointCloudError,
    QuaternionError,
    SceneError,
    SolverError,
    SphereModeError,
    TaskError,
    TpqpError,
    UnknownBackendError,
    UnknownFrameError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "DepthError",
    "LevelError",
    "MissionError",
    "ModelFileError",
    "OctreeError",
    "PointCloudError",
    "QuaternionError",
    "SceneError",
    "SolverError",
    "SphereModeError",
    "TaskError",
    "TpqpError",
    "UnknownBackendError",
    "UnknownFrameError",
    "__version__",
]
