"""The loop of one run: waypoint after waypoint, leg after leg, tick after tick.

Each tick builds the state (kinematics once), advances the moving reference of the current leg,
feeds the trap detector, asks the controller for a command, logs the step (with the true
clearance of :class:`~tpqp.simulation.clearance_monitor.ClearanceMonitor`) and integrates
``q <- q (+) dq * dt``. A waypoint ends when it is reached (its reference has arrived and the
frame is within its tolerances) or when it times out; a time-out ends the run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from tpqp.controller import Controller, StepOutput, pose_error
from tpqp.finite import vector_norm
from tpqp.mission import Mission, Waypoint
from tpqp.quaternions import rotation_to_quaternion
from tpqp.reference import Leg, PathLeg, angle_about_local_z
from tpqp.robot import Robot, RobotState
from tpqp.scenes import Scene
from tpqp.simulation.checks import intended_contact
from tpqp.simulation.clearance_monitor import DEFAULT_CLEARANCE_CAP, ClearanceMonitor
from tpqp.simulation.legs import LegRoutes, detour_time, waypoint_legs
from tpqp.solvers import Solver

ProgressCallback = Callable[[float, int, int], None]

TRAP_LAG = 0.1
"""The trap detector counts a step only when the frame lags its reference by more than this
fraction of the leg's ``max_lag``: the obstacles hold the robot back."""

TRAP_ANGLE_LAG = math.radians(5.0)
"""... or when its orientation lags the reference's by more than this [rad]: the joint limits
and the obstacles can freeze the robot on its goal position, short of the goal orientation
(measured: ``bop_corner --route auto`` stood still 14 degrees short of ``panel_standoff``
for 90 s, both solvers giving ``dq = 0`` at that state)."""


class StepLog:
    """Per-step records, stacked into arrays at the end."""

    def __init__(self) -> None:
        self.rows: dict[str, list[Any]] = {}

    def add(self, **values: Any) -> None:
        """Append one step's value of each named array."""
        rows = self.rows
        for key, value in values.items():
            column = rows.get(key)  # setdefault would build an empty list per value
            if column is None:
                column = rows[key] = []
            column.append(value)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every named array, one row per step (``trajectory.npz``, :mod:`tpqp.runs`)."""
        return {key: np.asarray(values) for key, values in self.rows.items()}


@dataclass
class WaypointProgress:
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
        """The leg being followed."""
        return self.legs[self.leg_index]

    @property
    def turning(self) -> bool:
        """Whether the waypoint is reached and its valve is being turned."""
        return self.leg_index > 0


class MissionLoop:
    """The state machine of one run: waypoint after waypoint, leg after leg, tick after tick."""

    def __init__(
        self,
        mission: Mission,
        scene: Scene,
        robot: Robot,
        controller: Controller,
        other: Solver | None,
        progress: ProgressCallback | None,
        clearance_cap: float = DEFAULT_CLEARANCE_CAP,
        routes: LegRoutes | None = None,
    ) -> None:
        self.mission = mission
        self.routes = routes
        self.scene = scene
        self.robot = robot
        self.controller = controller
        self.other = other
        self.progress = progress
        self.clearance = ClearanceMonitor(
            scene.octree, intended_contact(mission, scene), clearance_cap
        )
        self.log = StepLog()
        self.waypoint_results: list[dict[str, Any]] = []
        self.valve_turned_deg: float | None = None
        self.failure = ""
        self.sphere_counts = [(mode, len(robot.safety_spheres(mode).radii)) for mode in (1, 2)]
        self.no_sphere_active = {}
        for mode, count in self.sphere_counts:
            self.no_sphere_active[mode] = none = np.zeros(count, dtype=bool)
            none.setflags(write=False)
        self.active_rows: list[np.ndarray] = []  # per step, keys of the active set-based rows

    def run(self) -> None:
        mission, frame = self.mission, self.mission.frame
        dt = mission.control_period
        state = self.robot.state(mission.start)
        step = 0
        obstacle_active = False
        last_rotation = b""  # the bytes of the last reference rotation, and its quaternion
        ref_quaternion = np.zeros(4)
        for index, waypoint in enumerate(mission.waypoints):
            self.controller.set_mode(waypoint.mode if waypoint.mode in self.controller.modes else 1)
            phases = waypoint_legs(state, frame, waypoint)
            legs: list[Leg | PathLeg] = list(phases)
            if self.routes is not None:
                legs[0] = self.routes.leg(index, waypoint, state, phases[0])
            now = WaypointProgress(index, waypoint, legs, step * dt)
            while True:
                t = step * dt
                leg = now.leg
                frame_position = state.frame_position(frame)
                leg.advance(dt, frame_position)
                ref_position, ref_rotation, twist = leg.reference()
                # a reference held still (a leg that has arrived) gives the same rotation step
                # after step: its quaternion is that of the last step, bit for bit
                rotation_bytes = ref_rotation.tobytes()
                if rotation_bytes != last_rotation:
                    last_rotation = rotation_bytes
                    ref_quaternion = rotation_to_quaternion(ref_rotation)
                self.controller.set_reference(ref_position, ref_quaternion, twist)
                position_error, angle_error = pose_error(
                    state, frame, leg.goal_position, leg.goal_rotation
                )
                # The trap detector only listens while the robot is held back: its frame lags
                # the reference (which restarts from the robot when the lag exceeds max_lag).
                # Holding still or creeping on purpose (turning a valve, a slow final approach,
                # sitting on a reached goal) is no trap.
                lag = vector_norm(ref_position - frame_position)
                angle_lag = vector_norm(pin.log3(ref_rotation @ state.frame_rotation(frame).T))
                blocked = not now.turning and (
                    lag > TRAP_LAG * leg.max_lag or angle_lag > TRAP_ANGLE_LAG
                )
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
                if t - now.started_at > waypoint.timeout + detour_time(now.legs[0]):
                    self.failure = f"waypoint {index} ({waypoint.name}) timed out"
                    break
            self._finish_waypoint(now, state)
            if self.failure:
                return

    def _finish_waypoint(self, now: WaypointProgress, state: RobotState) -> None:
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
        residual = [0.0] * n_levels
        rows = [0] * n_levels
        active = [0] * n_levels
        reports = out.result.levels
        position = 0  # the report of the next non-empty level
        for level_index, level in enumerate(out.compiled.levels):
            m = level.A.shape[0]
            rows[level_index] = m
            if m == 0 or position >= len(reports):
                continue
            report = reports[position]
            position += 1
            residual[level_index] = report.residual
            active[level_index] = int(np.count_nonzero(report.active))
        # the spheres of the modes not active: no active row (shared all-False rows)
        sphere_active = dict(self.no_sphere_active)
        sphere_active[controller.mode] = out.sphere_active
        logged, exact = self.clearance.measure(state)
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
            clearance=logged,
            clearance_exact=exact,
            level_residual=np.array(residual, dtype=float),
            level_rows=np.array(rows, dtype=int),
            level_active=np.array(active, dtype=int),
            obstacle_rows=out.obstacle_rows,
            sphere_active_1=sphere_active[1],
            sphere_active_2=sphere_active[2],
            random_noise=out.random_noise,
            solver_time=out.result.solve_time,
            solver_ok=out.result.status != "failed",  # "suboptimal" still gives a dq
        )
        self.active_rows.append(out.active_rows)
        if self.other is not None:
            # the same levels, and the same velocity handling as the run's own command
            shadow = controller.limit_velocity(self.other.solve(out.compiled.nonempty()).dq)
            self.log.add(dq_other=np.asarray(shadow, dtype=float).reshape(self.robot.nv))
