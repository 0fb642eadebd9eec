"""The legs of a waypoint: reach it (straight, or along a route planned through the mode-1 free
space, :mod:`tpqp.routes`), then the optional valve turn; and the extra time a planned route
gets before its waypoint times out."""

from __future__ import annotations

import time

import numpy as np

from tpqp.controller import Controller
from tpqp.mission import Mission, Waypoint
from tpqp.quaternions import quaternion_to_rotation
from tpqp.reference import Leg, PathLeg, rotation_about_local_z
from tpqp.robot import Robot, RobotState
from tpqp.routes import RoutePlanner, RouteSettings, leg_seed


def waypoint_legs(state: RobotState, frame: str, waypoint: Waypoint) -> list[Leg]:
    """The legs of a waypoint: reach it, then (turn_valve) rotate about the tool axis."""
    goal_rotation = quaternion_to_rotation(waypoint.quaternion)
    legs = [
        Leg(
            start_position=state.frame_position(frame),
            goal_position=np.asarray(waypoint.position, dtype=float),
            start_rotation=state.frame_rotation(frame),
            goal_rotation=goal_rotation,
            speed=waypoint.speed,
            angular_speed=waypoint.angular_speed,
        )
    ]
    if waypoint.action is not None:
        legs.append(
            Leg(
                start_position=np.asarray(waypoint.position, dtype=float),
                goal_position=np.asarray(waypoint.position, dtype=float),
                start_rotation=goal_rotation,
                goal_rotation=rotation_about_local_z(goal_rotation, waypoint.action.angle),
                speed=waypoint.speed,
                angular_speed=waypoint.action.angular_speed,
            )
        )
    return legs


def detour_time(leg: Leg | PathLeg) -> float:
    """Extra time a planned route gets beyond the waypoint's timeout: its extra length (over
    the straight line from its start to its goal) at the leg's speed [s]."""
    if not isinstance(leg, PathLeg):
        return 0.0
    length = float(np.sum(np.linalg.norm(np.diff(leg.positions, axis=0), axis=1)))
    straight = float(np.linalg.norm(leg.positions[-1] - leg.positions[0]))
    return max(0.0, length - straight) / leg.speed


class LegRoutes:
    """Decides, plans and records the route of every leg of one run (:mod:`tpqp.routes`)."""

    def __init__(
        self,
        mission: Mission,
        robot: Robot,
        controller: Controller,
        seed: int,
        route: str | None,
        settings: RouteSettings | None,
    ) -> None:
        self.mission = mission
        self.robot = robot
        self.controller = controller
        self.seed = seed
        self.route = route
        self.settings = settings or RouteSettings()
        self._planner: RoutePlanner | None = None
        self.legs_planned = 0
        self.planning_time = 0.0  # [s] straight-leg checks and planning
        self.points: list[np.ndarray] = []
        self.point_waypoint: list[np.ndarray] = []

    @property
    def planner(self) -> RoutePlanner:
        """The route planner of the run, built on the first leg that needs it."""
        if self._planner is None:
            self._planner = RoutePlanner(
                self.robot,
                self.controller.modes[1].obstacles,
                self.mission.start,
                frame=self.mission.frame,
                settings=self.settings,
            )
        return self._planner

    def leg(self, index: int, waypoint: Waypoint, state: RobotState, leg: Leg) -> Leg | PathLeg:
        """The leg to ``waypoint``: the straight ``leg`` or a planned route."""
        if waypoint.kind != "inspection":
            return leg  # intervention legs stay direct
        choice = self.route or waypoint.route
        if choice == "direct":
            return leg
        clock = time.perf_counter()
        if choice == "auto":
            straight = self.planner.straight_clearance(state, leg.goal_position, leg.goal_rotation)
            if straight >= self.settings.blocked_clearance:
                self.planning_time += time.perf_counter() - clock
                return leg
        name = f"waypoint {index} ({waypoint.name})"
        try:
            route = self.planner.plan(
                state, leg.goal_position, leg.goal_rotation, leg_seed(self.seed, index), leg=name
            )
        finally:
            self.planning_time += time.perf_counter() - clock
        self.legs_planned += 1
        self.points.append(route.tool_positions)
        self.point_waypoint.append(np.full(len(route.tool_positions), index, dtype=int))
        return PathLeg(
            route.tool_positions,
            route.tool_rotations,
            speed=leg.speed,
            angular_speed=leg.angular_speed,
            max_lag=leg.max_lag,
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """``route_points`` (m, 3): via-points of the frame on every planned leg, and
        ``route_waypoint`` (m,): the waypoint each belongs to."""
        if not self.points:
            return {"route_points": np.zeros((0, 3)), "route_waypoint": np.zeros(0, dtype=int)}
        return {
            "route_points": np.concatenate(self.points),
            "route_waypoint": np.concatenate(self.point_waypoint),
        }
