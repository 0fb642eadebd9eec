"""tpqp: set-based task-priority kinematic control for underwater vehicle-manipulators."""

from __future__ import annotations

from tpqp.controller import Controller, ControllerSettings
from tpqp.errors import (
    ConfigurationError,
    DepthError,
    LevelError,
    MissionError,
    ModelFileError,
    OctreeError,
    PointCloudError,
    QuaternionError,
    RunError,
    SceneError,
    SolverError,
    SphereModeError,
    TaskError,
    TpqpError,
    TpqpWarning,
    UnknownBackendError,
    UnknownFrameError,
)
from tpqp.levels import Level
from tpqp.mission import Mission, Waypoint, load_mission
from tpqp.obstacles import ObstacleSet, Proximity, ProximityQuery, clearance
from tpqp.octree import Cells, OctreeMap
from tpqp.robot import Robot, RobotState
from tpqp.simulation import MissionRun, simulate
from tpqp.solvers import HQPSolver, LevelReport, RecursiveSolver, Solver, SolveResult, make_solver
from tpqp.spheres import SafetySphere, SphereSet
from tpqp.stack import TaskStack

__version__ = "0.1.0"

__all__ = [
    "Cells",
    "Controller",
    "ControllerSettings",
    "HQPSolver",
    "Level",
    "LevelReport",
    "Mission",
    "MissionRun",
    "ObstacleSet",
    "OctreeMap",
    "Proximity",
    "ProximityQuery",
    "RecursiveSolver",
    "Robot",
    "RobotState",
    "SafetySphere",
    "Solver",
    "SolveResult",
    "SphereSet",
    "TaskStack",
    "Waypoint",
    "clearance",
    "load_mission",
    "make_solver",
    "simulate",
    "ConfigurationError",
    "DepthError",
    "LevelError",
    "MissionError",
    "ModelFileError",
    "OctreeError",
    "PointCloudError",
    "QuaternionError",
    "RunError",
    "SceneError",
    "SolverError",
    "SphereModeError",
    "TaskError",
    "TpqpError",
    "TpqpWarning",
    "UnknownBackendError",
    "UnknownFrameError",
    "__version__",
]
