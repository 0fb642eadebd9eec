"""Kinematic simulation of a mission: the loop that owns time.

Each tick of ``control_period`` seconds (default 0.1 s: the GIRONA 500's own controller runs at
10 Hz) the loop

1. builds the state of the current configuration (kinematics once),
2. picks the mode of the waypoint being tracked (inspection: mode 1, intervention: mode 2) and
   switches the obstacle tasks accordingly,
3. advances the moving reference of the current leg (:mod:`tpqp.reference`) and feeds the trap
   detector of the random-noise task,
4. compiles the hierarchy and solves it (:class:`tpqp.controller.Controller`),
5. logs everything, including the true clearance of the URDF collision geometry against the
   full-resolution map (not only the spheres),
6. integrates ``q <- q (+) dq * dt`` with the state's ``integrate``.

An inspection leg is straight (``route: direct``, the paper's method) or follows a route
planned through the mode-1 free space (:mod:`tpqp.routes`; ``planned``, or ``auto`` when the
straight leg is blocked); the route is planned when its leg starts, from where the robot is.

A waypoint is reached when its reference has arrived and the tracking frame is within the
waypoint's position and angle tolerances; a ``turn_valve`` action then rotates the reference
about the tool's own z axis by the requested angle, the tool staying on the handle.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin
import yaml

from tpqp.controller import (
    Controller,
    ControllerSettings,
    StepOutput,
    mode_obstacles,
    pose_error,
)
from tpqp.errors import MissionError, SceneError
from tpqp.mission import ROUTE_CHOICES, Mission, Waypoint, load_mission, mission_to_dict
from tpqp.obstacles import clearance
from tpqp.quaternions import quaternion_to_rotation, rotation_to_quaternion
from tpqp.reference import (
    Leg,
    PathLeg,
    angle_about_local_z,
    rotation_about_local_z,
)
from tpqp.robot import Robot, RobotState
from tpqp.routes import RoutePlanner, RouteSettings, leg_seed
from tpqp.scenes import Scene, load_scene
from tpqp.solvers import Solver, make_solver

ProgressCallback = Callable[[float, int, int], None]

TRAP_LAG = 0.1
"""The trap detector counts a step only when the frame lags its reference by more than this
fraction of the leg's ``max_lag``: the obstacles hold the robot back."""


@lru_cache(maxsize=1)
def default_robot() -> Robot:
    """The GIRONA 500, built once per process."""
    return Robot.girona500()


@dataclass
class MissionRun:
    """The result of :func:`simulate`: a summary and per-step arrays (docs/run_format.md)."""

    mission: Mission
    scene: Scene
    summary: dict[str, Any]
    arrays: dict[str, np.ndarray]
    level_names: tuple[str, ...] = field(default_factory=tuple)

    def write(self, out_dir: str | Path) -> Path:
        """Write ``summary.json``, ``trajectory.npz``, ``scene.bt`` and ``mission.yaml``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(self.summary, indent=2) + "\n")
        np.savez_compressed(out / "trajectory.npz", allow_pickle=False, **self.arrays)
        self.scene.octree.to_bt(out / "scene.bt")
        if self.mission.source is not None:
            shutil.copyfile(self.mission.source, out / "mission.yaml")
        else:
            document = mission_to_dict(self.mission)
            (out / "mission.yaml").write_text(yaml.safe_dump(document, sort_keys=False))
        return out


WAYPOINT_PROBE_RADIUS = 0.1
"""[m] A waypoint is rejected when a ball of this radius around it meets an occupied cell:
maps are surface maps (hollow solids), so a point inside a post is free in the map itself."""


def check_against_scene(mission: Mission, scene: Scene, robot: Robot) -> None:
    """Reject, before a run, what the mission file alone cannot show to be wrong.

    Raises:
        MissionError: a waypoint inside or against an obstacle (outside the intended-contact
            regions of the valves that the mission turns), an unknown valve, or a start
            configuration in collision.
    """
    contact = intended_contact(mission, scene)
    probe = coal.Sphere(WAYPOINT_PROBE_RADIUS)
    for index, waypoint in enumerate(mission.waypoints):
        placement = pin.SE3(np.eye(3), np.asarray(waypoint.position, dtype=float))
        distance = clearance(
            scene.octree, [("waypoint", probe, placement)], exclude=contact
        ).distance
        if distance < 0.0:
            raise MissionError(
                f"waypoints[{index}] ({waypoint.name}): position {waypoint.position.tolist()} "
                f"lies inside an obstacle of scene '{mission.scene}' (or within "
                f"{WAYPOINT_PROBE_RADIUS} m of one)"
            )
    start_state = robot.state(mission.start)
    start_clearance = clearance(scene.octree, start_state.collision_placements()).distance
    if start_clearance < 0.0:
        raise MissionError(
            f"start: the robot is in collision with scene '{mission.scene}' "
            f"(clearance {start_clearance:.3f} m)"
        )


def intended_contact(mission: Mission, scene: Scene) -> list[tuple[np.ndarray, float]]:
    """Balls around the valve handles the mission turns: the tool is meant to touch them."""
    balls = []
    for index, waypoint in enumerate(mission.waypoints):
        if waypoint.action is None:
            continue
        try:
            balls.append(scene.handle_region(waypoint.action.valve))
        except SceneError as exc:
            raise MissionError(f"waypoints[{index}].action.turn_valve.valve: {exc}") from None
    return balls


def build_controller(
    mission: Mission,
    scene: Scene,
    robot: Robot,
    solver: Solver,
    settings: ControllerSettings,
) -> Controller:
    """The controller of a mission: both modes' obstacles and the default hierarchy."""
    contact = intended_contact(mission, scene)
    modes = {1: mode_obstacles(robot, scene.octree, 1, settings)}
    center = mission.intervention_center
    if center is not None:
        modes[2] = mode_obstacles(
            robot,
            scene.octree,
            2,
            settings,
            center=center,
            radius=mission.intervention_radius,
            exclude=contact,
        )
    return Controller(
        robot, solver, modes, frame=mission.frame, q_posture=mission.start, settings=settings
    )


class _Log:
    """Per-step records, stacked into arrays at the end."""

    def __init__(self) -> None:
        self.rows: dict[str, list[Any]] = {}

    def add(self, **values: Any) -> None:
        for key, value in values.items():
            self.rows.setdefault(key, []).append(value)

    def arrays(self) -> dict[str, np.ndarray]:
        return {key: np.asarray(values) for key, values in self.rows.items()}


@dataclass
class _WaypointProgress:
    """Where the loop is within one waypoint: its legs (reach, then the optional turn)."""

    index: int
    waypoint: Waypoint
    legs: list[Leg | PathLeg]
    started_at: float
    leg_index: int = 0
    reached_at: float | None = None
    turn_start_rotation: np.ndarray | None = None

    @property
    def leg(self) -> Leg | PathLeg:
        return self.legs[self.leg_index]

    @property
    def turning(self) -> bool:
        return self.leg_index > 0


class _MissionLoop:
    """The state machine of one run: waypoint after waypoint, leg after leg, tick after tick."""

    def __init__(
        self,
        mission: Mission,
        scene: Scene,
        robot: Robot,
        controller: Controller,
        other: Solver | None,
        progress: ProgressCallback | None,
        routes: _Routes | None = None,
    ) -> None:
        self.mission = mission
        self.routes = routes
        self.scene = scene
        self.robot = robot
        self.controller = controller
        self.other = other
        self.progress = progress
        self.contact = intended_contact(mission, scene)
        self.log = _Log()
        self.waypoint_results: list[dict[str, Any]] = []
        self.valve_turned_deg: float | None = None
        self.failure = ""
        self.sphere_counts = [(mode, len(robot.safety_spheres(mode).radii)) for mode in (1, 2)]

    def run(self) -> None:
        mission, frame = self.mission, self.mission.frame
        dt = mission.control_period
        state = self.robot.state(mission.start)
        step = 0
        obstacle_active = False
        for index, waypoint in enumerate(mission.waypoints):
            self.controller.set_mode(waypoint.mode if waypoint.mode in self.controller.modes else 1)
            phases = _phases(state, frame, waypoint)
            legs: list[Leg | PathLeg] = list(phases)
            if self.routes is not None:
                legs[0] = self.routes.leg(index, waypoint, state, phases[0])
            now = _WaypointProgress(index, waypoint, legs, step * dt)
            while True:
                t = step * dt
                leg = now.leg
                frame_position = state.frame_position(frame)
                leg.advance(dt, frame_position)
                ref_position, ref_rotation, twist = leg.reference()
                self.controller.set_reference(
                    ref_position, rotation_to_quaternion(ref_rotation), twist
                )
                position_error, angle_error = pose_error(
                    state, frame, leg.goal_position, leg.goal_rotation
                )
                # The trap detector only listens while the robot is held back: its frame lags
                # the reference (which restarts from the robot when the lag exceeds max_lag).
                # Holding still or creeping on purpose (turning a valve, a slow final approach,
                # sitting on a reached goal) is no trap.
                lag = float(np.linalg.norm(ref_position - frame_position))
                blocked = not now.turning and lag > TRAP_LAG * leg.max_lag
                self.controller.update_random_noise(t, state, obstacle_active and blocked)
                out = self.controller.step(state)
                self._record(t, state, out, index, ref_position, position_error, angle_error)
                obstacle_active = out.obstacle_rows > 0
                if self.progress is not None:
                    self.progress(t, index, len(mission.waypoints))
                state = state.integrate(out.dq, dt)
                step += 1
                if (
                    leg.done
                    and position_error <= waypoint.position_tolerance
                    and angle_error <= waypoint.angle_tolerance
                ):
                    if not now.turning:
                        now.reached_at = t
                    if now.leg_index + 1 == len(now.legs):
                        break
                    now.leg_index += 1
                    now.turn_start_rotation = state.frame_rotation(frame)
                    continue
                if t - now.started_at > waypoint.timeout + _detour_time(now.legs[0]):
                    self.failure = f"waypoint {index} ({waypoint.name}) timed out"
                    break
            self._finish_waypoint(now, state)
            if self.failure:
                return

    def _finish_waypoint(self, now: _WaypointProgress, state: RobotState) -> None:
        frame, waypoint, leg = self.mission.frame, now.waypoint, now.leg
        if now.turn_start_rotation is not None and not self.failure:
            angle, _ = angle_about_local_z(now.turn_start_rotation, state.frame_rotation(frame))
            self.valve_turned_deg = math.degrees(angle)
        position_error, angle_error = pose_error(state, frame, leg.goal_position, leg.goal_rotation)
        self.waypoint_results.append(
            {
                "name": waypoint.name,
                "kind": waypoint.kind,
                "mode": waypoint.mode,
                "position": waypoint.position.tolist(),
                "quaternion": waypoint.quaternion.tolist(),
                "reached": now.reached_at is not None and not self.failure,
                "reached_at_s": now.reached_at,
                "final_position_error_m": position_error,
                "final_angle_error_deg": math.degrees(angle_error),
                "route": "planned" if isinstance(now.legs[0], PathLeg) else "direct",
            }
        )

    def _record(
        self,
        t: float,
        state: RobotState,
        out: StepOutput,
        waypoint_index: int,
        ref_position: np.ndarray,
        position_error: float,
        angle_error: float,
    ) -> None:
        controller = self.controller
        n_levels = len(controller.level_names)
        residual = np.zeros(n_levels)
        rows = np.zeros(n_levels, dtype=int)
        active = np.zeros(n_levels, dtype=int)
        reports = iter(out.result.levels)
        for level_index, level in enumerate(out.compiled.levels):
            rows[level_index] = level.m
            if level.m == 0:
                continue
            report = next(reports, None)
            if report is None:
                continue
            residual[level_index] = report.residual
            active[level_index] = int(np.count_nonzero(report.active))
        sphere_active = {mode: np.zeros(count, dtype=bool) for mode, count in self.sphere_counts}
        sphere_active[controller.mode] = out.sphere_active
        true_clearance = clearance(
            self.scene.octree, state.collision_placements(), exclude=self.contact
        ).distance
        self.log.add(
            t=t,
            q=np.array(state.q),
            dq=out.dq,
            mode=controller.mode,
            waypoint=waypoint_index,
            tool_position=state.frame_position(controller.frame),
            target_position=ref_position,
            position_error=position_error,
            angle_error=angle_error,
            clearance=true_clearance,
            level_residual=residual,
            level_rows=rows,
            level_active=active,
            obstacle_rows=out.obstacle_rows,
            sphere_active_1=sphere_active[1],
            sphere_active_2=sphere_active[2],
            random_noise=out.random_noise,
            solver_time=out.result.solve_time,
            solver_ok=out.result.success,
        )
        if self.other is not None:
            shadow = self.other.solve(out.compiled.nonempty()).dq
            self.log.add(dq_other=np.asarray(shadow, dtype=float).reshape(self.robot.nv))


def simulate(
    mission: Mission | str | Path,
    solver: str | Solver = "recursive",
    seed: int = 0,
    random_noise: bool = True,
    settings: ControllerSettings | None = None,
    compare: str | Solver | None = None,
    robot: Robot | None = None,
    progress: ProgressCallback | None = None,
    route: str | None = None,
    avoidance: bool | None = None,
    route_settings: RouteSettings | None = None,
) -> MissionRun:
    """Run a mission kinematically.

    Args:
        mission: a :class:`Mission`, a bundled mission name or a YAML path.
        solver: ``"recursive"``, ``"hqp"`` or a :class:`Solver` instance.
        seed: seed of the random-noise task and of the route planner (the only random elements
            of a run: the same mission and seed give the same run).
        random_noise: include the random-noise escape task.
        settings: controller gains and thresholds (defaults: :class:`ControllerSettings`).
        compare: another solver solved at every state of this run (``dq_other`` in the log).
        robot: the robot (default: the GIRONA 500).
        progress: called as ``progress(t, waypoint_index, waypoints_total)`` each step.
        route: ``"direct"``, ``"planned"`` or ``"auto"`` for every inspection leg (None: each
            waypoint's own ``route``, ``auto`` unless the mission says otherwise).
        avoidance: keep the obstacle tasks in the hierarchy (None: ``settings.avoidance``,
            True by default); False removes them and the run is judged as usual.
        route_settings: margins and time limit of the route planner.

    Raises:
        RouteError: a planned leg for which no route was found (the message names it).

    Returns:
        The run (summary and arrays); :meth:`MissionRun.write` saves it.
    """
    wall_start = time.perf_counter()
    robot = robot or default_robot()
    if not isinstance(mission, Mission):
        mission = load_mission(mission, nq=robot.nq)
    scene = load_scene(mission.scene)
    check_against_scene(mission, scene, robot)
    solver_obj = make_solver(solver) if isinstance(solver, str) else solver
    other = make_solver(compare) if isinstance(compare, str) else compare
    if route is not None and route not in ROUTE_CHOICES:
        raise MissionError(f"route: must be one of {list(ROUTE_CHOICES)}, got {route!r}")
    settings = replace(
        settings or ControllerSettings(), noise_seed=int(seed), random_noise=bool(random_noise)
    )
    if avoidance is not None:
        settings = replace(settings, avoidance=bool(avoidance))
    controller = build_controller(mission, scene, robot, solver_obj, settings)
    routes = _Routes(mission, robot, controller, int(seed), route, route_settings)
    loop = _MissionLoop(mission, scene, robot, controller, other, progress, routes)
    loop.run()
    arrays = loop.log.arrays()
    arrays["level_names"] = np.array(controller.level_names)
    arrays.update(routes.arrays())
    summary = _summary(loop, solver_obj, seed, random_noise, time.perf_counter() - wall_start)
    summary["avoidance"] = bool(settings.avoidance)
    summary["route"] = route
    summary["route_legs_planned"] = routes.legs_planned
    summary["planning_time_s"] = routes.planning_time
    if other is not None:
        summary["compare_solver"] = other.name
    return MissionRun(mission, scene, summary, arrays, controller.level_names)


def _detour_time(leg: Leg | PathLeg) -> float:
    """Extra time a planned route gets beyond the waypoint's timeout: its extra length (over
    the straight line from its start to its goal) at the leg's speed [s]."""
    if not isinstance(leg, PathLeg):
        return 0.0
    length = float(np.sum(np.linalg.norm(np.diff(leg.positions, axis=0), axis=1)))
    straight = float(np.linalg.norm(leg.positions[-1] - leg.positions[0]))
    return max(0.0, length - straight) / leg.speed


class _Routes:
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


def _phases(state: RobotState, frame: str, waypoint: Waypoint) -> list[Leg]:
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


def _summary(
    loop: _MissionLoop, solver: Solver, seed: int, random_noise: bool, wall_s: float
) -> dict[str, Any]:
    mission, controller = loop.mission, loop.controller
    arrays = loop.log.rows
    clearance_values = np.asarray(arrays["clearance"])
    solver_ms = 1e3 * np.asarray(arrays["solver_time"])
    dq = np.asarray(arrays["dq"])
    reached = sum(1 for w in loop.waypoint_results if w["reached"])
    return {
        "mission": mission.name,
        "scene": mission.scene,
        "solver": solver.name,
        "seed": int(seed),
        "random_noise": bool(random_noise),
        "all_reached": bool(not loop.failure and reached == len(mission.waypoints)),
        "waypoints_reached": reached,
        "waypoints_total": len(mission.waypoints),
        "failure": loop.failure or None,
        "collisions": int(np.count_nonzero(clearance_values < 0.0)),
        "min_clearance_m": float(np.min(clearance_values)),
        "steps": len(arrays["t"]),
        "sim_time_s": float(arrays["t"][-1]),
        "wall_s": float(wall_s),
        "control_period_s": mission.control_period,
        "valve_turned_deg": loop.valve_turned_deg,
        "level_names": list(controller.level_names),
        "obstacle_cells": {
            str(mode): int(len(data.obstacles.centers)) for mode, data in controller.modes.items()
        },
        "waypoints": loop.waypoint_results,
        "solver_time_ms": {
            "median": float(np.median(solver_ms)),
            "p95": float(np.percentile(solver_ms, 95)),
            "max": float(np.max(solver_ms)),
        },
        "nan_steps": int(np.count_nonzero(~np.all(np.isfinite(dq), axis=1))),
        "solver_failures": int(np.count_nonzero(~np.asarray(arrays["solver_ok"]))),
        "random_noise_steps": int(np.count_nonzero(arrays["random_noise"])),
    }
