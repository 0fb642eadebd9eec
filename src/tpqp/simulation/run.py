"""A mission run: :func:`simulate` sets it up (scene, robot, checks, controller), runs the loop
and sums it up; :class:`MissionRun` is the result and writes the run folder."""

from __future__ import annotations

import importlib
import math
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

from tpqp.activity import pad_keys, toggles_per_s
from tpqp.controller import (
    Controller,
    ControllerSettings,
    mode_obstacles,
    workspace_box,
)
from tpqp.errors import MissionError
from tpqp.jit import KernelLoad, compiles_so_far, load_cached_kernels
from tpqp.mission import (
    ROUTE_CHOICES,
    Mission,
    check_run_budget,
    load_mission,
    mission_to_dict,
)
from tpqp.octree import mode_depths
from tpqp.robot import Robot, WorkspaceBox
from tpqp.robot_section import RobotSection, build_robot, rest_posture
from tpqp.routes import RouteSettings
from tpqp.runs import prepare_run_dir, write_record
from tpqp.scenes import MapLayout, Scene, resolve_scene
from tpqp.simulation.checks import check_against_scene, check_seed, intended_contact
from tpqp.simulation.clearance_monitor import DEFAULT_CLEARANCE_CAP
from tpqp.simulation.legs import LegRoutes
from tpqp.simulation.loop import MissionLoop, ProgressCallback
from tpqp.solvers import RecursiveSolver, Solver, make_solver


@lru_cache(maxsize=1)
def default_robot() -> Robot:
    """The GIRONA 500, built once per process."""
    return Robot.girona500()


@lru_cache(maxsize=4)
def robot_in_workspace(box: WorkspaceBox, section: RobotSection | None = None) -> Robot:
    """The mission's robot (``section``; None: the GIRONA 500) with its base limited to ``box``
    (built once per robot and box)."""
    if section is not None:
        return build_robot(section, box)
    return Robot.girona500(workspace=box)


def mission_robot(mission: Mission, box: WorkspaceBox | None = None) -> Robot:
    """The robot of ``mission`` (its ``robot:`` section, or the GIRONA 500), its base in
    ``box`` (None: the default box)."""
    if box is None:
        return build_robot(mission.robot) if mission.robot is not None else default_robot()
    return robot_in_workspace(box, mission.robot)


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
        write_record(out, self.summary, self.arrays)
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
        robot,
        solver,
        modes,
        frame=mission.frame,
        q_posture=rest_posture(mission.robot, robot, mission.start),
        settings=settings,
    )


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
    seed = check_seed(seed)
    if not (math.isfinite(clearance_cap) and clearance_cap >= 0.0):
        raise MissionError(f"clearance_cap must be a finite number >= 0 m, got {clearance_cap!r}")
    # the solvers (the HQP loads its kernels when built) and every other kernel of the run load
    # before the clock starts: wall_s is the mission's set-up and loop, kernel_load_s the rest
    load_start = time.perf_counter()
    solver_obj = make_solver(solver) if isinstance(solver, str) else solver
    other = make_solver(compare) if isinstance(compare, str) else compare
    load_run_kernels(solver_obj, other)
    kernel_load_s = time.perf_counter() - load_start
    compiles_before = compiles_so_far()
    wall_start = time.perf_counter()
    if not isinstance(mission, Mission):
        mission = load_mission(mission, nq=robot.nq if robot is not None else 8)
    check_run_budget(mission)
    scene_obj = mission_scene(mission, scene)
    robot = robot or robot_in_workspace(mission_workspace(mission, scene_obj), mission.robot)
    check_against_scene(mission, scene_obj, robot)
    # a solver shared by runs (warm starts) starts each one cold: the run does not depend on
    # what it solved before
    solver_obj.reset()
    if other is not None:
        other.reset()
    if route is not None and route not in ROUTE_CHOICES:
        raise MissionError(f"route: must be one of {list(ROUTE_CHOICES)}, got {route!r}")
    settings = replace(
        settings or ControllerSettings(), noise_seed=int(seed), random_noise=bool(random_noise)
    )
    if avoidance is not None:
        settings = replace(settings, avoidance=bool(avoidance))
    controller = build_controller(mission, scene_obj, robot, solver_obj, settings)
    routes = LegRoutes(mission, robot, controller, int(seed), route, route_settings)
    loop = MissionLoop(
        mission, scene_obj, robot, controller, other, progress, clearance_cap, routes
    )
    loop.run()
    arrays = loop.log.arrays()
    arrays["level_names"] = np.array(controller.level_names)
    arrays["active_row_keys"] = pad_keys(loop.active_rows)
    arrays.update(routes.arrays())
    summary = _summary(loop, solver_obj, seed, random_noise, time.perf_counter() - wall_start)
    summary["kernel_load_s"] = kernel_load_s
    summary["kernel_compiles"] = compiles_so_far() - compiles_before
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


def load_run_kernels(*solvers: Solver | None) -> KernelLoad:
    """Load from numba's cache the kernels a run calls (:func:`tpqp.jit.load_cached_kernels`):
    those of the modules imported so far (levels, tasks, proximity, spheres, the HQP), the
    true-clearance judge's and, when a solver is the recursion, the recursion's (their modules
    are otherwise imported at first use). Its time is part of the summary's ``kernel_load_s``."""
    importlib.import_module("tpqp.clearance_kernels")
    if any(isinstance(solver, RecursiveSolver) for solver in solvers):
        importlib.import_module("tpqp.solvers.recursion_kernels")
        importlib.import_module("tpqp.solvers.recursion_search")  # the one call of a solve
    return load_cached_kernels()


def dof_units(robot: Robot) -> list[str]:
    """Unit of each velocity dof: ``"m/s"`` when it rotates no joint frame (a translation, as
    the vehicle's x, y, z), ``"rad/s"`` otherwise (the yaw and the arm joints)."""
    model = robot.model
    data = model.createData()
    jacobians = pin.computeJointJacobians(model, data, pin.neutral(model))
    rotates = np.abs(jacobians[3:]).max(axis=0) > 0.0
    return ["rad/s" if flag else "m/s" for flag in rotates]


def _summary(
    loop: MissionLoop, solver: Solver, seed: int, random_noise: bool, wall_s: float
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
        "clearance_cap_m": loop.clearance.cap,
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
