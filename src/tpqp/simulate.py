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
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tpqp.controller import Controller, ControllerSettings, mode_obstacles, pose_error
from tpqp.errors import MissionError, SceneError
from tpqp.mission import Mission, Waypoint, load_mission
from tpqp.obstacles import clearance
from tpqp.reference import (
    Leg,
    angle_about_local_z,
    quaternion_to_rotation,
    rotation_about_local_z,
    rotation_to_quaternion,
)
from tpqp.robot import Robot, RobotState
from tpqp.scenes import Scene, load_scene
from tpqp.solvers import Solver, make_solver

ProgressCallback = Callable[[float, int, int], None]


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
        np.savez_compressed(out / "trajectory.npz", **self.arrays)
        self.scene.octree.to_bt(out / "scene.bt")
        if self.mission.source is not None:
            shutil.copyfile(self.mission.source, out / "mission.yaml")
        else:
            (out / "mission.yaml").write_text(yaml.safe_dump({"name": self.mission.name}))
        return out


def check_against_scene(mission: Mission, scene: Scene, robot: Robot) -> None:
    """Reject, before a run, what the mission file alone cannot show to be wrong.

    Raises:
        MissionError: a waypoint inside an obstacle (outside the intended-contact regions of
            the valves that the mission turns), an unknown valve, or a start configuration in
            collision.
    """
    contact = intended_contact(mission, scene)
    for index, waypoint in enumerate(mission.waypoints):
        inside = scene.octree.is_occupied(waypoint.position)
        in_contact = any(
            np.linalg.norm(waypoint.position - center) <= radius for center, radius in contact
        )
        if inside and not in_contact:
            raise MissionError(
                f"waypoints[{index}] ({waypoint.name}): position {waypoint.position.tolist()} "
                f"lies inside an obstacle of scene '{mission.scene}'"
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


def simulate(
    mission: Mission | str | Path,
    solver: str | Solver = "recursive",
    seed: int = 0,
    random_noise: bool = True,
    settings: ControllerSettings | None = None,
    compare: str | Solver | None = None,
    robot: Robot | None = None,
    progress: ProgressCallback | None = None,
) -> MissionRun:
    """Run a mission kinematically.

    Args:
        mission: a :class:`Mission`, a bundled mission name or a YAML path.
        solver: ``"recursive"``, ``"hqp"`` or a :class:`Solver` instance.
        seed: seed of the random-noise task (the only random element of a run).
        random_noise: include the random-noise escape task.
        settings: controller gains and thresholds (defaults: :class:`ControllerSettings`).
        compare: another solver solved at every state of this run (``dq_other`` in the log).
        robot: the robot (default: the GIRONA 500).
        progress: called as ``progress(t, waypoint_index, waypoints_total)`` each step.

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
    settings = (settings or ControllerSettings()).with_seed(seed)
    if not random_noise:
        settings = ControllerSettings(**{**settings.__dict__, "random_noise": False})
    controller = build_controller(mission, scene, robot, solver_obj, settings)
    contact = intended_contact(mission, scene)
    dt = mission.control_period
    n_levels = len(controller.level_names)

    log = _Log()
    state = robot.state(mission.start)
    t = 0.0
    waypoint_results: list[dict[str, Any]] = []
    valve_turned_deg: float | None = None
    obstacle_active = False
    failed_reason = ""
    all_reached = True

    for index, waypoint in enumerate(mission.waypoints):
        controller.set_mode(waypoint.mode if waypoint.mode in controller.modes else 1)
        phases = _phases(state, mission.frame, waypoint)
        started_at = t
        reached_at: float | None = None
        turn_start_rotation: np.ndarray | None = None
        for phase_index, leg in enumerate(phases):
            if phase_index == 1:
                turn_start_rotation = state.frame_rotation(mission.frame)
            goal_quaternion = rotation_to_quaternion(leg.goal_rotation)
            while True:
                position_now = state.frame_position(mission.frame)
                leg.advance(dt, position_now)
                ref_position, ref_rotation, twist = leg.reference()
                controller.set_reference(ref_position, rotation_to_quaternion(ref_rotation), twist)
                noise_on = controller.update_random_noise(t, state, obstacle_active)
                out = controller.step(state)
                shadow = other.solve(out.compiled.nonempty()).dq if other is not None else None
                position_error, angle_error = pose_error(
                    state, mission.frame, leg.goal_position, goal_quaternion
                )
                true_clearance = clearance(
                    scene.octree, state.collision_placements(), exclude=contact
                ).distance
                _log_step(
                    log,
                    t,
                    state,
                    out,
                    controller,
                    index,
                    ref_position,
                    position_error,
                    angle_error,
                    true_clearance,
                    n_levels,
                    noise_on,
                    shadow,
                    robot.nv,
                )
                obstacle_active = out.obstacle_rows > 0
                if progress is not None:
                    progress(t, index, len(mission.waypoints))
                if (
                    leg.done
                    and position_error <= waypoint.position_tolerance
                    and angle_error <= waypoint.angle_tolerance
                ):
                    break
                if t - started_at > waypoint.timeout:
                    failed_reason = f"waypoint {index} ({waypoint.name}) timed out"
                    break
                state = state.integrate(out.dq, dt)
                t += dt
            if failed_reason:
                break
            if phase_index == 0:
                reached_at = t
        if turn_start_rotation is not None and not failed_reason:
            angle, _ = angle_about_local_z(turn_start_rotation, state.frame_rotation(mission.frame))
            valve_turned_deg = math.degrees(angle)
        position_error, angle_error = pose_error(
            state, mission.frame, waypoint.position, waypoint.quaternion
        )
        waypoint_results.append(
            {
                "name": waypoint.name,
                "kind": waypoint.kind,
                "mode": waypoint.mode,
                "position": waypoint.position.tolist(),
                "quaternion": waypoint.quaternion.tolist(),
                "reached": reached_at is not None and not failed_reason,
                "reached_at_s": reached_at,
                "final_position_error_m": position_error,
                "final_angle_error_deg": math.degrees(angle_error),
            }
        )
        if failed_reason:
            all_reached = False
            break

    arrays = log.arrays()
    arrays["level_names"] = np.array(controller.level_names)
    summary = _summary(
        mission,
        scene,
        controller,
        arrays,
        waypoint_results,
        all_reached,
        failed_reason,
        valve_turned_deg,
        solver_obj,
        seed,
        random_noise,
        time.perf_counter() - wall_start,
    )
    return MissionRun(mission, scene, summary, arrays, controller.level_names)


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


def _log_step(
    log: _Log,
    t: float,
    state: RobotState,
    out: Any,
    controller: Controller,
    waypoint_index: int,
    ref_position: np.ndarray,
    position_error: float,
    angle_error: float,
    true_clearance: float,
    n_levels: int,
    noise_on: bool,
    shadow: np.ndarray | None,
    nv: int,
) -> None:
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
    sphere_active = {1: np.zeros(3, dtype=bool), 2: np.zeros(11, dtype=bool)}
    sphere_active[controller.mode] = out.sphere_active
    log.add(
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
        random_noise=noise_on,
        solver_time=out.result.solve_time,
        solver_ok=out.result.success,
    )
    if shadow is not None:
        log.add(dq_other=np.asarray(shadow, dtype=float).reshape(nv))


def _summary(
    mission: Mission,
    scene: Scene,
    controller: Controller,
    arrays: dict[str, np.ndarray],
    waypoint_results: list[dict[str, Any]],
    all_reached: bool,
    failed_reason: str,
    valve_turned_deg: float | None,
    solver: Solver,
    seed: int,
    random_noise: bool,
    wall_s: float,
) -> dict[str, Any]:
    clearance_values = arrays["clearance"]
    solver_ms = 1e3 * arrays["solver_time"]
    reached = sum(1 for w in waypoint_results if w["reached"])
    return {
        "mission": mission.name,
        "scene": mission.scene,
        "solver": solver.name,
        "seed": int(seed),
        "random_noise": bool(random_noise),
        "all_reached": bool(all_reached and reached == len(mission.waypoints)),
        "waypoints_reached": reached,
        "waypoints_total": len(mission.waypoints),
        "failure": failed_reason or None,
        "collisions": int(np.count_nonzero(clearance_values < 0.0)),
        "min_clearance_m": float(np.min(clearance_values)),
        "steps": len(arrays["t"]),
        "sim_time_s": float(arrays["t"][-1]) if len(arrays["t"]) else 0.0,
        "wall_s": float(wall_s),
        "control_period_s": mission.control_period,
        "valve_turned_deg": valve_turned_deg,
        "level_names": list(controller.level_names),
        "obstacle_cells": {
            str(mode): int(len(data.obstacles.centers)) for mode, data in controller.modes.items()
        },
        "waypoints": waypoint_results,
        "solver_time_ms": {
            "median": float(np.median(solver_ms)),
            "p95": float(np.percentile(solver_ms, 95)),
            "max": float(np.max(solver_ms)),
        },
        "nan_steps": int(np.count_nonzero(~np.all(np.isfinite(arrays["dq"]), axis=1))),
        "solver_failures": int(np.count_nonzero(~arrays["solver_ok"])),
        "random_noise_steps": int(np.count_nonzero(arrays["random_noise"])),
    }
