"""Exceptions raised by tpqp.

Every error that bad input can cause is a :class:`TpqpError` subclass whose message names the
problem (the file, frame, level, row or field at fault). Subclasses also derive from the
closest built-in exception so that generic handlers keep working.
"""

from __future__ import annotations


class TpqpError(Exception):
    """Base class of every error raised by tpqp."""


# -- robot --------------------------------------------------------------------------------------
class ModelFileError(TpqpError, OSError):
    """A robot description file is missing or cannot be parsed (malformed URDF)."""


class UnknownFrameError(TpqpError, KeyError):
    """A frame name that the robot model does not have."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class ConfigurationError(TpqpError, ValueError):
    """A configuration or velocity vector of the wrong size or with NaN/inf entries, or a
    configuration entry too large for the kinematics (the message names the coordinate)."""


class SphereModeError(TpqpError, ValueError):
    """An unknown safety-sphere mode (the paper defines modes 1 and 2)."""


class SphereDefinitionError(TpqpError, ValueError):
    """A safety sphere with a non-positive radius, a bad offset or an empty set."""


class SphereFileError(SphereDefinitionError):
    """A safety-sphere YAML file that cannot be read, is malformed (the message names the file
    and the field), or was fitted to another robot (frames the robot does not have)."""


class SphereFitError(TpqpError, ValueError):
    """Sphere fitting cannot run on this robot or with these settings (a mode plan such as
    ``2+1`` that does not parse or needs more arm joints than the robot has, an exempt link it
    lacks, a collision shape it cannot sample, an arm that is not one serial chain)."""


# -- levels, tasks and solvers ---------------------------------------------------------------
class LevelError(TpqpError, ValueError):
    """A priority level with inconsistent shapes, NaN entries or lower > upper."""


class TaskError(TpqpError, ValueError):
    """A task with a bad target, gain, dimension, or NaN in its error or Jacobian."""


class QuaternionError(TaskError):
    """A quaternion whose norm differs from 1 by more than the tolerance."""


class SolverError(TpqpError, RuntimeError):
    """A solver could not produce a step (it reports failures in its result when it can)."""


class UnknownBackendError(SolverError, ValueError):
    """A QP backend name that is neither proxsuite nor an installed qpsolvers backend."""


class SolverSettingsError(SolverError, ValueError):
    """A solver setting out of range or of the wrong type (negative damping, non-positive
    tolerance, a count that is not an integer...)."""


class UnknownSettingError(SolverSettingsError, TypeError):
    """A setting that the solver does not take (the message lists the valid ones)."""


# -- scenes -------------------------------------------------------------------------------------
class OctreeError(TpqpError, ValueError):
    """A missing, empty, truncated or non-OctoMap file, a header field out of range (a
    resolution outside 1e-6..1e3 m), or an empty map."""


class PointCloudError(OctreeError):
    """A point cloud with NaN, no points, or a resolution out of range."""


class DepthError(OctreeError):
    """An octree depth outside 1..16."""


class SceneError(TpqpError, ValueError):
    """An unknown scene name or an inconsistent scene description."""


class ObstacleError(TpqpError, ValueError):
    """Bad obstacle-set or proximity-query input (shape, kind, NaN, negative distance)."""


# -- missions -----------------------------------------------------------------------------------
class MissionError(TpqpError, ValueError):
    """A mission file with a missing or invalid field (the message names the field)."""


class PathError(TpqpError, ValueError):
    """A reference leg with bad via-points or rotations, or a speed or lag that is not a
    positive finite number."""


# -- campaigns ----------------------------------------------------------------------------------
class CampaignError(TpqpError, ValueError):
    """A campaign that cannot start: a bad mission file (named), solver, seed list or executor."""


class CampaignInterruptedError(TpqpError, RuntimeError):
    """A campaign stopped early (Ctrl-C, a dead worker); its finished runs are saved."""


class RunError(TpqpError, ValueError):
    """A bad argument of a run: a negative seed, an output path that is a file, a run that
    would exceed the bounded simulated time."""


# -- run records, reports and viewers -----------------------------------------------------------
class RunFileError(TpqpError, ValueError):
    """A run folder with a missing or unreadable file, or arrays of inconsistent length."""


class ExportError(TpqpError, ValueError):
    """A run folder that cannot be exported (its map missing, an unknown ROS distro) or an
    export destination that exists or cannot be written."""


class ViewerError(TpqpError, RuntimeError):
    """The MeshCat server could not be started, or a scene input has the wrong shape."""


class RecorderError(TpqpError, RuntimeError):
    """A request that only a live MeshCat server can answer, or an unknown command type."""


# -- warnings -----------------------------------------------------------------------------------
class TpqpWarning(UserWarning):
    """Something tpqp accepted after correcting it (a nearly-unit quaternion, normalised)."""


class RouteError(TpqpError, RuntimeError):
    """No route was found for a planned leg within its time limit (the message names the leg)."""
