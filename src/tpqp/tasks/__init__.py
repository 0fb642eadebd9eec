"""Tasks: error and Jacobian of a robot state, compiled to the rows of a priority level.

One class per module; a task never knows which solver consumes its rows.
"""

from __future__ import annotations

from tpqp.tasks.base import SetBasedTask, Task
from tpqp.tasks.end_effector import EndEffectorOrientation, EndEffectorPose, EndEffectorPosition
from tpqp.tasks.joint_limits import JointLimits
from tpqp.tasks.obstacle_avoidance import ObstacleAvoidance, ObstacleRows
from tpqp.tasks.posture import Posture
from tpqp.tasks.random_noise import RandomNoise, TrapDetector, TrapDetectorState
from tpqp.tasks.vehicle import VehicleDepth, VehiclePosition, VehicleYaw
from tpqp.tasks.velocity_limits import VelocityLimits

__all__ = [
    "EndEffectorOrientation",
    "EndEffectorPose",
    "EndEffectorPosition",
    "JointLimits",
    "ObstacleAvoidance",
    "ObstacleRows",
    "Posture",
    "RandomNoise",
    "SetBasedTask",
    "Task",
    "TrapDetector",
    "TrapDetectorState",
    "VehicleDepth",
    "VehiclePosition",
    "VehicleYaw",
    "VelocityLimits",
]
