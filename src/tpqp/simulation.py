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
   full-resolution map (not only the spheres): exact within :data:`CLEARANCE_EXACT_BAND` and
   wherever it is below the smallest value of the run so far (up to the cap,
   :data:`DEFAULT_CLEARANCE_CAP`, 2 m), else a cheap nearest-cell lower bound
   (``clearance_exact`` False); so ``min_clearance_m`` is exact wherever it is below the cap,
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
"""

from __future__ import annotations

import json
import math
import os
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

from tpqp.activity import pad_keys, toggles_per_s
from tpqp.controller import (
    Controller,
    ControllerSettings,
    StepOutput,
    mode_obstacles,
    pose_error,
    workspace_box,
)
from tpqp.errors import MissionError, RunError, SceneError
from tpqp.mission import (
    ROUTE_CHOICES,
    Mission,
    Waypoint,
    check_run_budget,
    load_mission,
    mission_to_dict,
)
from tpqp.obstacles import clearance, placement_displacement
from tpqp.octree import mode_depths
from tpqp.quaternions import quaternion_to_rotation, rotation_to_quaternion
from tpqp.reference import (
    Leg,
    PathLeg,
    angle_about_local_z,
    rotation_about_local_z,
)
from tpqp.robot import Robot, RobotState, WorkspaceBox
from tpqp.routes import RoutePlanner, RouteSettings, leg_seed
from tpqp.scenes import MapLayout, Scene, resolve_scene
from tpqp.solvers import Solver, make_solver

ProgressCallback = Callable[[float, int, int], None]

TRAP_LAG = 0.1
"""The trap detector counts a step only when the frame lags its reference by more than this
fraction of the leg's ``max_lag``: the obstacles hold the robot back."""


DEFAULT_CLEARANCE_CAP = 2.0
"""[m] The run's minimum clearance is exact wherever it is below this; above it, the run only
knows that it is above (``clearance_capped`` in the summary)."""

CLEARANCE_EXACT_BAND = 0.5
"""[m] Every step measures the clearance exactly up to this distance, and up to the smallest
clearance of the run so far when that is larger (at most the cap): a step farther than both
cannot hold the run's minimum, and logs a cheap lower bound instead
(:meth:`_MissionLoop.clearance_limit`).

A step is not queried at all when the robot's motion since the last queried step proves its
clearance at most :data:`CLEARANCE_TOLERANCE` below what must be measured
(:func:`tpqp.obstacles.placement_displacement`): a robot held still beside a wall costs
nothing."""

CLEARANCE_QUERY_MARGIN = 0.25
"""[m] A queried step is measured this far beyond what must be measured, so that the motion
bound can skip the next steps (about 8 steps at 0.3 m/s)."""

CLEARANCE_TOLERANCE = 1e-3
"""[m] ``min_clearance_m`` is exact to this: a step skipped by the motion bound is at most this
much below the minimum reported."""


@lru_cache(maxsize=1)
def default_robot() -> Robot:
    """The GIRONA 500, built once per process."""
    return Robot.girona500()


@lru_cache(maxsize=4)
def robot_in_workspace(box: WorkspaceBox) -> Robot:
    """The GIRONA 500 with its base limited to ``box`` (built once per box)."""
    return Robot.girona500(workspace=box)


def mission_scene(mission: Mission, scene: str | Path | Scene | None = None) -> Scene:
    """The scene of a mission: ``scene`` if given (a name, or a path from the working
    directory), else the mission's own ``scene`` (a path relative to the mission file).

    Raises:
        SceneError: an unknown scene name.
        OctreeError: a map file that cannot be read or has no occupied cell (names the file).
    """
    if isinstance(scene, Scene):
        return scene
    if scene is not None:
        return resolve_scene(scene)
    return resolve_scene(mission.scene, mission.scene_dir)


def mission_workspace(mission: Mission, scene: Scene) -> WorkspaceBox:
    """The base's workspace box of a mission: the scene's bounds grown by its margin."""
    return workspace_box(scene.bounds, mission.workspace_margin)


@dataclass
class MissionRun:
    """The result of :func:`simulate`: a summary and per-step arrays (docs/run_format.md)."""

    mission: Mission
    scene: Scene
    summary: dict[str, Any]
    arrays: dict[str, np.ndarray]
    level_names: tuple[str, ...] = field(default_factory=tuple)

    def write(self, out_dir: str | Path) -> Path:
        """Write ``summary.json``, ``trajectory.npz``, ``scene.bt`` and ``mission.yaml``.

        The folder is prepared by :func:`prepare_run_dir` (files of an earlier run go).

        Raises:
            RunError: ``out_dir`` is a file or cannot be created.
        """
        # read first: the mission file may be the mission.yaml of the folder being replaced
        source = self.mission.source
        mission_text = source.read_bytes() if source is not None and source.is_file() else None
        out = prepare_run_dir(out_dir)
        (out / "summary.json").write_text(summary_json(self.summary))
        np.savez_compressed(out / "trajectory.npz", allow_pickle=False, **self.arrays)
        self.scene.octree.to_bt(out / "scene.bt")
        if isinstance(self.scene.layout, MapLayout):
            # a map read from a file: the saved mission reads the saved copy of the map
            document = mission_to_dict(self.mission)
            document["scene"] = "scene.bt"
            (out / "mission.yaml").write_text(yaml.safe_dump(document, sort_keys=False))
        elif mission_text is not None:
            (out / "mission.yaml").write_bytes(mission_text)
        else:
            document = mission_to_dict(self.mission)
            (out / "mission.yaml").write_text(yaml.safe_dump(document, sort_keys=False))
        return out


RUN_FILES = (
    "summary.json",
    "trajectory.npz",
    "scene.bt",
    "mission.yaml",
    "report.png",
    "compare.png",
    "replay.html",
)
"""Files a run folder can hold (docs/run_format.md); a new run into the folder removes them."""


def check_run_dir(out_dir: str | Path) -> Path:
    """Check, before a run, that ``out_dir`` can become its run folder (nothing is changed).

    Raises:
        RunError: the path is a file, or its nearest existing parent is not a writable folder.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise RunError(f"output folder {out} exists and is not a folder")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise RunError(f"output folder {out} cannot be created: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunError(f"output folder {out} cannot be written: no write permission on {parent}")
    return out


def prepare_run_dir(out_dir: str | Path) -> Path:
    """Create the run folder ``out_dir`` (or empty it of an earlier run's files) and return it.

    Only the files of :data:`RUN_FILES` are removed: a ``compare.png`` or ``replay.html`` of an
    earlier run never sits next to the new run's record. Call it before a run to fail at once.

    Raises:
        RunError: the path exists and is not a folder, or the folder cannot be created.
    """
    out = check_run_dir(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name in RUN_FILES:
            stale = out / name
            if stale.is_file() or stale.is_symlink():
                stale.unlink()
    except OSError as exc:
        raise RunError(f"output folder {out} cannot be prepared: {exc}") from None
    return out


def json_safe(value: Any) -> tuple[Any, list[str]]:
    """``value`` with every non-finite float replaced by ``None``, and the paths replaced.

    Returns:
        The cleaned value (dicts, lists and tuples rebuilt; numpy scalars made Python) and the
        JSON paths (``solver_time_ms.max``) of the numbers that were not finite.
    """
    replaced: list[str] = []

    def clean(item: Any, path: str) -> Any:
        if isinstance(item, dict):
            return {key: clean(v, f"{path}.{key}" if path else str(key)) for key, v in item.items()}
        if isinstance(item, (list, tuple)):
            return [clean(v, f"{path}[{i}]") for i, v in enumerate(item)]
        if isinstance(item, np.ndarray):
            return clean(item.tolist(), path)
        if isinstance(item, (bool, np.bool_)):
            return bool(item)
        if isinstance(item, (np.integer,)):
            return int(item)
        if isinstance(item, (float, np.floating)):
            if not math.isfinite(float(item)):
                replaced.append(path)
                return None
            return float(item)
        return item

    return clean(value, ""), replaced


def summary_json(summary: dict[str, Any]) -> str:
    """``summary.json`` text: valid JSON always.

    A number that is not finite (a run whose clearance or solve time was NaN or infinite) is
    written as ``null``, and the field ``non_finite`` lists where that happened.
    """
    cleaned, replaced = json_safe(summary)
    if replaced:
        cleaned["non_finite"] = sorted(set(cleaned.get("non_finite") or []) | set(replaced))
    return json.dumps(cleaned, indent=2, allow_nan=False) + "\n"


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
            raise MissionError(
                f"{where}: {what} {point.round(3).tolist()} lies outside the base's workspace "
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


def build_controller(
    mission: Mission,
    scene: Scene,
    robot: Robot,
    solver: Solver,
    settings: ControllerSettings,
) -> Controller:
    """The controller of a mission: both modes' obstacles and the default hierarchy."""
    contact = intended_contact(mission, scene)
    depths = mode_depths(scene.octree.resolution, mission.mode_cell_size)
    modes = {1: mode_obstacles(robot, scene.octree, 1, settings, depth=depths[1])}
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
            depth=depths[2],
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
        clearance_cap: float = DEFAULT_CLEARANCE_CAP,
        routes: _Routes | None = None,
    ) -> None:
        self.clearance_cap = float(clearance_cap)
        self.smallest_clearance = math.inf  # smallest exact clearance of the run so far [m]
        # the last step queried: its placements and a lower bound of its clearance [m]
        self.queried: tuple[list[Any], float] | None = None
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
        self.active_rows: list[np.ndarray] = []  # per step, keys of the active set-based rows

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

    def clearance_limit(self) -> float:
        """How far this step's clearance is measured exactly [m].

        Up to :data:`CLEARANCE_EXACT_BAND`, and up to the smallest clearance of the run so far
        when that is larger, never beyond the cap. A step farther than that cannot lower the
        run's minimum, so the minimum is exact wherever it is below the cap, while the steps
        far from it pay only the nearest-cell bound.
        """
        band = min(CLEARANCE_EXACT_BAND, self.clearance_cap)
        return max(band, min(self.clearance_cap, self.smallest_clearance))

    def _true_clearance(self, state: RobotState) -> tuple[float, bool]:
        """This step's clearance [m] and whether it is exact (else a lower bound)."""
        placements = list(state.collision_placements())
        limit = self.clearance_limit()
        if self.queried is not None:
            before, bound_before = self.queried
            bound = bound_before - placement_displacement(placements, before)
            if bound >= limit - CLEARANCE_TOLERANCE:
                return bound, False
        # measured a little beyond the limit: an exact value (or a bound) with room above the
        # limit lets the next steps be bounded by their motion alone
        reach = min(self.clearance_cap, limit + CLEARANCE_QUERY_MARGIN)
        measured = clearance(
            self.scene.octree, placements, max_distance=reach, exclude=self.contact
        )
        if measured.in_range:
            self.smallest_clearance = min(self.smallest_clearance, measured.distance)
        self.queried = (placements, measured.lower_bound)
        return measured.lower_bound, measured.in_range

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
        logged, exact = self._true_clearance(state)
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
            clearance=min(logged, self.clearance_cap),
            clearance_exact=exact,
            level_residual=residual,
            level_rows=rows,
            level_active=active,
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


def simulate(
    mission: Mission | str | Path,
    solver: str | Solver = "recursive",
    seed: int = 0,
    random_noise: bool = True,
    settings: ControllerSettings | None = None,
    compare: str | Solver | None = None,
    robot: Robot | None = None,
    progress: ProgressCallback | None = None,
    scene: str | Path | Scene | None = None,
    clearance_cap: float = DEFAULT_CLEARANCE_CAP,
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
        robot: the robot (default: the GIRONA 500 with its base in the mission's workspace
            box, :func:`mission_workspace`; a robot given here keeps its own box).
        progress: called as ``progress(t, waypoint_index, waypoints_total)`` each step.
        scene: overrides the mission's scene: a registered name or an OctoMap ``.bt`` path
            (relative to the working directory), or a :class:`Scene` already built (lets a
            caller that runs many missions build it once).
        clearance_cap: the true clearance is exact wherever it is below this [m] (>= 0).
        route: ``"direct"``, ``"planned"`` or ``"auto"`` for every inspection leg (None: each
            waypoint's own ``route``, ``auto`` unless the mission says otherwise).
        avoidance: keep the obstacle tasks in the hierarchy (None: ``settings.avoidance``,
            True by default); False removes them and the run is judged as usual.
        route_settings: margins and time limit of the route planner.

    Returns:
        The run (summary and arrays); :meth:`MissionRun.write` saves it.

    Raises:
        MissionError: an invalid mission file, or a mission that the scene or the robot's
            workspace rules out (:func:`check_against_scene`), an unknown ``route``, or a
            negative ``clearance_cap``.
        RunError: a bad seed, or a mission whose run would not be bounded
            (:func:`tpqp.mission.check_run_budget`).
        SceneError, OctreeError: the scene is unknown or its map file cannot be used.
        RouteError: a planned leg for which no route was found (the message names it).
    """
    wall_start = time.perf_counter()
    seed = check_seed(seed)
    if not (math.isfinite(clearance_cap) and clearance_cap >= 0.0):
        raise MissionError(f"clearance_cap must be a finite number >= 0 m, got {clearance_cap!r}")
    if not isinstance(mission, Mission):
        mission = load_mission(mission, nq=robot.nq if robot is not None else 8)
    check_run_budget(mission)
    scene_obj = mission_scene(mission, scene)
    robot = robot or robot_in_workspace(mission_workspace(mission, scene_obj))
    check_against_scene(mission, scene_obj, robot)
    solver_obj = make_solver(solver) if isinstance(solver, str) else solver
    other = make_solver(compare) if isinstance(compare, str) else compare
    if route is not None and route not in ROUTE_CHOICES:
        raise MissionError(f"route: must be one of {list(ROUTE_CHOICES)}, got {route!r}")
    settings = replace(
        settings or ControllerSettings(), noise_seed=int(seed), random_noise=bool(random_noise)
    )
    if avoidance is not None:
        settings = replace(settings, avoidance=bool(avoidance))
    controller = build_controller(mission, scene_obj, robot, solver_obj, settings)
    routes = _Routes(mission, robot, controller, int(seed), route, route_settings)
    loop = _MissionLoop(
        mission, scene_obj, robot, controller, other, progress, clearance_cap, routes
    )
    loop.run()
    arrays = loop.log.arrays()
    arrays["level_names"] = np.array(controller.level_names)
    arrays["active_row_keys"] = pad_keys(loop.active_rows)
    arrays.update(routes.arrays())
    summary = _summary(loop, solver_obj, seed, random_noise, time.perf_counter() - wall_start)
    summary["activation_toggles_per_s"] = toggles_per_s(arrays["active_row_keys"], arrays["t"])
    summary["velocity_limits"] = controller.velocity_mode
    summary["dof_names"] = list(robot.dof_names)
    summary["dof_units"] = dof_units(robot)
    summary["avoidance"] = bool(settings.avoidance)
    summary["route"] = route
    summary["route_legs_planned"] = routes.legs_planned
    summary["planning_time_s"] = routes.planning_time
    if other is not None:
        summary["compare_solver"] = other.name
    return MissionRun(mission, scene_obj, summary, arrays, controller.level_names)


def dof_units(robot: Robot) -> list[str]:
    """Unit of each velocity dof: ``"m/s"`` when it rotates no joint frame (a translation, as
    the vehicle's x, y, z), ``"rad/s"`` otherwise (the yaw and the arm joints)."""
    model = robot.model
    data = model.createData()
    jacobians = pin.computeJointJacobians(model, data, pin.neutral(model))
    rotates = np.abs(jacobians[3:]).max(axis=0) > 0.0
    return ["rad/s" if flag else "m/s" for flag in rotates]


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
    exact = np.asarray(arrays["clearance_exact"], dtype=bool)
    depths = mode_depths(loop.scene.octree.resolution, mission.mode_cell_size)
    solver_ms = 1e3 * np.asarray(arrays["solver_time"])
    dq = np.asarray(arrays["dq"])
    reached = sum(1 for w in loop.waypoint_results if w["reached"])
    return {
        "mission": mission.name,
        "scene": loop.scene.name,
        "solver": solver.name,
        "seed": int(seed),
        "random_noise": bool(random_noise),
        "all_reached": bool(not loop.failure and reached == len(mission.waypoints)),
        "waypoints_reached": reached,
        "waypoints_total": len(mission.waypoints),
        "failure": loop.failure or None,
        "collisions": int(np.count_nonzero(clearance_values < 0.0)),
        "min_clearance_m": float(np.min(clearance_values)),
        "clearance_cap_m": loop.clearance_cap,
        "clearance_capped": bool(not np.any(exact)),
        "steps": len(arrays["t"]),
        "sim_time_s": float(arrays["t"][-1]),
        "wall_s": float(wall_s),
        "control_period_s": mission.control_period,
        "valve_turned_deg": loop.valve_turned_deg,
        "level_names": list(controller.level_names),
        "map_resolution_m": loop.scene.octree.resolution,
        "workspace_box_m": {
            "lower": [float(v) for v in loop.robot.workspace.lower],
            "upper": [float(v) for v in loop.robot.workspace.upper],
        },
        "mode_cell_size_m": {
            str(mode): loop.scene.octree.cell_size(depth) for mode, depth in depths.items()
        },
        "mode_depths": {str(mode): depth for mode, depth in depths.items()},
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
        "sphere_names": {
            str(mode): [sphere.name for sphere in loop.robot.safety_spheres(mode).spheres]
            for mode, _ in loop.sphere_counts
        },
    }
