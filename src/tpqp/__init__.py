"""tpqp: set-based task-priority kinematic control for underwater vehicle-manipulators."""

from __future__ import annotations

from tpqp.controller import Controller, ControllerSettings
from tpqp.errors import (
    CampaignError,
    CampaignInterruptedError,
    ConfigurationError,
    DepthError,
    ExportError,
    LevelError,
    MissionError,
    ModelFileError,
    ObstacleError,
    OctreeError,
    PathError,
    PointCloudError,
    QuaternionError,
    RecorderError,
    RouteError,
    RunError,
    RunFileError,
    SceneError,
    SolverError,
    SolverSettingsError,
    SphereDefinitionError,
    SphereFileError,
    SphereFitError,
    SphereModeError,
    TaskError,
    TpqpError,
    TpqpWarning,
    UnknownBackendError,
    UnknownFrameError,
    UnknownSettingError,
    ViewerError,
)
from tpqp.levels import Level
from tpqp.map_clearance import clearance
from tpqp.mission import Mission, Waypoint, load_mission
from tpqp.obstacle_sets import ObstacleSet
from tpqp.octree import Cells, OctreeMap
from tpqp.proximity import Proximity, ProximityQuery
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
    "CampaignError",
    "CampaignInterruptedError",
    "ConfigurationError",
    "DepthError",
    "ExportError",
    "LevelError",
    "MissionError",
    "ModelFileError",
    "ObstacleError",
    "OctreeError",
    "PathError",
    "PointCloudError",
    "QuaternionError",
    "RecorderError",
    "RouteError",
    "RunError",
    "RunFileError",
    "SceneError",
    "SolverError",
    "SolverSettingsError",
    "SphereDefinitionError",
    "SphereFileError",
    "SphereFitError",
    "SphereModeError",
    "TaskError",
    "TpqpError",
    "TpqpWarning",
    "UnknownBackendError",
    "UnknownFrameError",
    "UnknownSettingError",
    "ViewerError",
    "__version__",
]
