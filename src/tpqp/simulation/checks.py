"""Checks of a mission against its scene and its robot, made before a run starts.

What the mission file alone cannot show to be wrong: a waypoint inside or against an obstacle,
inside a solid body of the map, out of the tracking frame's reach from the base workspace box,
a start outside the robot's limits or in collision, a valve no one declares, a bad seed.
"""

from __future__ import annotations

from typing import Any

import coal
import numpy as np
import pinocchio as pin

from tpqp.errors import MissionError, RunError, SceneError
from tpqp.mission import Mission
from tpqp.obstacles import clearance
from tpqp.robot import Robot, WorkspaceBox
from tpqp.scenes import Scene

WAYPOINT_PROBE_RADIUS = 0.1
"""[m] A waypoint is rejected when a ball of this radius around it meets an occupied cell:
maps are surface maps (hollow solids), so a point inside a post is free in the map itself."""


def check_against_scene(mission: Mission, scene: Scene, robot: Robot) -> None:
    """Reject, before a run, what the mission file alone cannot show to be wrong.

    Raises:
        MissionError: a start or a waypoint outside the robot's workspace box, a waypoint
            inside or against an obstacle (outside the intended-contact regions of the valves
            that the mission turns), a waypoint enclosed by a solid of the map
            (:meth:`OctreeMap.encloses`: maps are surface maps, so the inside of a solid is free
            space in the map itself), a waypoint the tracking frame cannot reach from the base
            workspace box, a start configuration outside the robot's limits, an unknown valve,
            or a start configuration in collision.
    """
    contact = intended_contact(mission, scene)
    check_workspace(mission, robot)
    probe = coal.Sphere(WAYPOINT_PROBE_RADIUS)
    for index, waypoint in enumerate(mission.waypoints):
        position = np.asarray(waypoint.position, dtype=float)
        placement = pin.SE3(np.eye(3), position)
        distance = clearance(
            scene.octree, [("waypoint", probe, placement)], exclude=contact
        ).distance
        if distance < 0.0:
            raise MissionError(
                f"waypoints[{index}] ({waypoint.name}): position {waypoint.position.tolist()} "
                f"lies inside an obstacle of scene '{scene.name}' (or within "
                f"{WAYPOINT_PROBE_RADIUS} m of one)"
            )
        in_contact = any(np.linalg.norm(position - c) <= r for c, r in contact)
        if not in_contact and bool(scene.octree.encloses(position)):
            raise MissionError(
                f"waypoints[{index}] ({waypoint.name}): position {waypoint.position.tolist()} "
                f"lies inside a solid body of scene '{mission.scene}' (enclosed by its "
                "occupied cells in every direction)"
            )
    start_state = robot.state(mission.start)
    start_clearance = clearance(scene.octree, start_state.collision_placements()).distance
    if start_clearance < 0.0:
        raise MissionError(
            f"start: the robot is in collision with scene '{scene.name}' "
            f"(clearance {start_clearance:.3f} m)"
        )


def check_workspace_box(mission: Mission, box: WorkspaceBox) -> None:
    """Reject a start (base position) or a waypoint outside the base's workspace box.

    Raises:
        MissionError: naming the point, the box and the ``workspace_margin`` that sets it.
    """
    lower = np.asarray(box.lower, dtype=float)
    upper = np.asarray(box.upper, dtype=float)
    shown = f"[{lower.round(2).tolist()}, {upper.round(2).tolist()}]"
    points = [("start", "base position", np.asarray(mission.start[:3], dtype=float))]
    points += [
        (f"waypoints[{i}] ({w.name})", "position", np.asarray(w.position, dtype=float))
        for i, w in enumerate(mission.waypoints)
    ]
    for where, what, point in points:
        if np.any(point < lower) or np.any(point > upper):
            # Python's round: numpy's multiplies by 1000 first, and 1e308 would show as inf
            rounded = [round(float(value), 3) for value in point]
            raise MissionError(
                f"{where}: {what} {rounded} lies outside the base's workspace "
                f"box {shown} (for the default robot: the map's bounds grown by "
                f"workspace_margin = {mission.workspace_margin} m); move it or raise "
                "workspace_margin"
            )


def frame_reach(robot: Robot, frame: str) -> float:
    """Upper bound of the distance from the base to ``frame`` [m], whatever the joints.

    The sum of the lengths of the joint and frame placements on the chain from the base joint
    to the frame: no configuration of the arm puts the frame farther from the base.
    """
    model = robot.model
    frame_obj = model.frames[robot.frame_id(frame)]
    reach = float(np.linalg.norm(frame_obj.placement.translation))
    joint = int(frame_obj.parentJoint)
    first_arm_joint = 1 if robot.base == "fixed" else 2
    while joint >= first_arm_joint:
        reach += float(np.linalg.norm(model.jointPlacements[joint].translation))
        joint = int(model.parents[joint])
    return reach


def check_workspace(mission: Mission, robot: Robot) -> None:
    """The start within the robot's limits, every waypoint within reach of the base box.

    For a mobile base, the start's base position and every waypoint must also lie inside the
    box (:func:`check_workspace_box`). The box is the one the controller uses: the robot's base
    position limits (its :class:`~tpqp.robot.WorkspaceBox`). A waypoint farther from the box than
    :func:`frame_reach` cannot be reached by the tracking frame.

    Raises:
        MissionError: naming the start entry or the waypoint, and the box.
    """
    if robot.base != "fixed":
        check_workspace_box(mission, robot.workspace)
    lower, upper = robot.position_lower, robot.position_upper
    start = np.asarray(mission.start, dtype=float)
    outside = np.flatnonzero((start < lower - 1e-9) | (start > upper + 1e-9))
    if outside.size:
        i = int(outside[0])
        raise MissionError(
            f"start[{i}] ({robot.dof_names[i]}) = {start[i]:g} lies outside the robot's limits "
            f"[{lower[i]:g}, {upper[i]:g}] (base workspace box and joint limits)"
        )
    if robot.base == "fixed":
        box_lower, box_upper = np.zeros(3), np.zeros(3)
    else:
        box_lower, box_upper = lower[:3], upper[:3]
    reach = frame_reach(robot, mission.frame)
    for index, waypoint in enumerate(mission.waypoints):
        position = np.asarray(waypoint.position, dtype=float)
        gap = float(np.linalg.norm(position - np.clip(position, box_lower, box_upper)))
        if gap > reach:
            raise MissionError(
                f"waypoints[{index}] ({waypoint.name}): position {position.tolist()} is "
                f"{gap:.2f} m outside the base workspace box {box_lower.tolist()}.."
                f"{box_upper.tolist()}, farther than the {reach:.2f} m reach of frame "
                f"'{mission.frame}'"
            )


def intended_contact(mission: Mission, scene: Scene) -> list[tuple[np.ndarray, float]]:
    """Balls around the valve handles the mission turns: the tool is meant to touch them.

    A valve the mission declares (``valves``) comes first; otherwise the scene's own.
    """
    balls = []
    for index, waypoint in enumerate(mission.waypoints):
        if waypoint.action is None:
            continue
        valve = mission.valves.get(waypoint.action.valve)
        if valve is not None:
            balls.append(valve.region)
            continue
        try:
            balls.append(scene.handle_region(waypoint.action.valve))
        except SceneError as exc:
            declared = sorted(mission.valves)
            hint = f"; the mission declares {declared}" if declared else ""
            raise MissionError(f"waypoints[{index}].action.turn_valve.valve: {exc}{hint}") from None
    return balls


def check_seed(seed: Any) -> int:
    """The seed of a run as an int: a non-negative integer (what numpy's generators accept).

    Raises:
        RunError: a negative, non-integer or boolean seed.
    """
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise RunError(f"seed must be a non-negative integer, got {seed!r}")
    if seed < 0:
        raise RunError(f"seed must be a non-negative integer, got {seed}")
    return int(seed)
