"""Kinematic simulation of a mission: the loop that owns time.

The package is ``tpqp.simulation``; its entry point, the function :func:`simulate`, is also
``tpqp.simulate``.

Each tick of ``control_period`` seconds (default 0.1 s: the GIRONA 500's own controller runs at
10 Hz) the loop

1. builds the state of the current configuration (kinematics once),
2. picks the mode of the waypoint being tracked (inspection: mode 1, intervention: mode 2) and
   switches the obstacle tasks accordingly,
3. advances the moving reference of the current leg (:mod:`tpqp.reference`) and feeds the trap
   detector of the random-noise task,
4. compiles the hierarchy and solves it (:class:`tpqp.controller.Controller`),
5. logs everything, including the true clearance of the URDF collision geometry against the
   full-resolution map (not only the spheres): exact within :data:`CLEARANCE_EXACT_BAND` and
   wherever it is below the smallest value of the run so far (up to the cap,
   :data:`DEFAULT_CLEARANCE_CAP`, 2 m), else a cheap nearest-cell lower bound
   (``clearance_exact`` False); so ``min_clearance_m`` is exact wherever it is below the cap
   (:class:`~tpqp.simulation.clearance_monitor.ClearanceMonitor`),
6. integrates ``q <- q (+) dq * dt`` with the state's ``integrate``.

The scene is the mission's ``scene`` (a registered scene or an OctoMap ``.bt`` file, see
:func:`tpqp.scenes.resolve_scene`) or the ``scene`` argument of :func:`simulate`. The base's
workspace box is the map's bounds grown by the mission's ``workspace_margin``
(:func:`tpqp.controller.workspace_box`); the obstacle depths follow from the map's resolution
and the mission's ``mode_cell_size`` (:func:`tpqp.octree.mode_depths`).

An inspection leg is straight (``route: direct``, the paper's method) or follows a route
planned through the mode-1 free space (:mod:`tpqp.routes`; ``planned``, or ``auto`` when the
straight leg is blocked); the route is planned when its leg starts, from where the robot is.

A waypoint is reached when its reference has arrived and the tracking frame is within the
waypoint's position and angle tolerances; a ``turn_valve`` action then rotates the reference
about the tool's own z axis by the requested angle, the tool staying on the handle.

The modules: :mod:`~tpqp.simulation.run` (:func:`simulate`, :class:`MissionRun`, the summary),
:mod:`~tpqp.simulation.loop` (the tick loop and its log), :mod:`~tpqp.simulation.legs` (the
legs of a waypoint and their routes), :mod:`~tpqp.simulation.clearance_monitor` (the true
clearance of each step) and :mod:`~tpqp.simulation.checks` (what is rejected before a run).
The run folder is written and read by :mod:`tpqp.runs`.
"""

from tpqp.simulation.checks import (
    WAYPOINT_PROBE_RADIUS,
    check_against_scene,
    check_seed,
    check_workspace,
    check_workspace_box,
    frame_reach,
    intended_contact,
)
from tpqp.simulation.clearance_monitor import (
    CLEARANCE_EXACT_BAND,
    CLEARANCE_QUERY_MARGIN,
    CLEARANCE_TOLERANCE,
    DEFAULT_CLEARANCE_CAP,
    ClearanceMonitor,
)
from tpqp.simulation.loop import TRAP_LAG, MissionLoop, ProgressCallback
from tpqp.simulation.run import (
    MissionRun,
    build_controller,
    default_robot,
    dof_units,
    mission_robot,
    mission_scene,
    mission_workspace,
    robot_in_workspace,
    simulate,
)

__all__ = [
    "CLEARANCE_EXACT_BAND",
    "CLEARANCE_QUERY_MARGIN",
    "CLEARANCE_TOLERANCE",
    "DEFAULT_CLEARANCE_CAP",
    "TRAP_LAG",
    "WAYPOINT_PROBE_RADIUS",
    "ClearanceMonitor",
    "MissionLoop",
    "MissionRun",
    "ProgressCallback",
    "build_controller",
    "check_against_scene",
    "check_seed",
    "check_workspace",
    "check_workspace_box",
    "default_robot",
    "dof_units",
    "frame_reach",
    "intended_contact",
    "mission_scene",
    "mission_workspace",
    "mission_robot",
    "robot_in_workspace",
    "simulate",
]
