"""Timing benchmarks of the control step, its parts, the solvers and a Pink baseline.

Run ``python benchmarks/solve_times.py [--quick] [--json FILE]``. Every figure is a median and a
95th percentile of ``time.perf_counter_ns`` samples after warm-up, in microseconds (mission wall
times in seconds). States are those logged by the ``bop`` mission: the controller of a run is
captured (``tpqp.simulation.run.build_controller`` is wrapped for that run only) and its
``Controller.step`` records, per tick, the state, the mode, the pose reference and which tasks
were enabled, so that every later measurement sets the controller up as the mission had it.

The baseline is Pink (``pink.solve_ik``, solver ``"proxqp"`` through qpsolvers) on the same
GIRONA 500 model with one level (a 6-D ``FrameTask`` on ``"tool"`` and a ``PostureTask``, Pink's
default configuration and velocity limits). Ratios are tpqp / Pink medians of the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import math
import os
import platform
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from tpqp.controller import Controller
from tpqp.levels import Level
from tpqp.obstacles import clearance
from tpqp.octree import OctreeMap
from tpqp.robot import Robot, RobotState
from tpqp.scenes import get_scene
from tpqp.scenes.bop import bop_structure
from tpqp.solvers import HQPSolver, RecursiveSolver, Solver
from tpqp.tasks import EndEffectorPose, JointLimits, Posture, VehicleYaw
from tpqp.tasks.vehicle import VehicleDepth

# the module that holds the function tpqp.simulate
simulate_module = importlib.import_module("tpqp.simulation.run")
monitor_module = importlib.import_module("tpqp.simulation.clearance_monitor")

PACKAGES = ("numpy", "pin", "coal", "proxsuite", "qpsolvers", "pin-pink", "scipy")
OBSTACLE_ROWS = (0, 10, 50, 200)
LEVEL_COUNTS = (1, 2, 3, 4, 5, 6)
QPSOLVERS_BACKENDS = ("proxqp", "daqp", "osqp")
# Targets of issue 7 (medians, microseconds / ratios / seconds).
TARGET_HQP_RATIO = 1.0
TARGET_RECURSIVE_RATIO = 0.5
TARGET_STEP_US = {1: 300.0, 2: 1000.0}
TARGET_MISSION_S = 15.0


@dataclass(frozen=True)
class Budget:
    """How long each measurement runs: repetitions, warm-up and state subsampling."""

    repeat: int
    warmup: int
    state_stride: int
    heavy_repeat: int
    mission_repeat: int


QUICK = Budget(repeat=60, warmup=10, state_stride=25, heavy_repeat=3, mission_repeat=0)
FULL = Budget(repeat=1000, warmup=100, state_stride=2, heavy_repeat=10, mission_repeat=3)


# -- timing ----------------------------------------
def time_calls(
    function: Callable[[Any], object], items: Sequence[Any], repeat: int, warmup: int
) -> dict[str, float]:
    """Median and p95 (us) of ``function(item)``, cycling over ``items``."""
    if not items:
        raise ValueError("no items to time")
    for index in range(warmup):
        function(items[index % len(items)])
    samples = np.empty(repeat, dtype=np.int64)
    clock = time.perf_counter_ns
    for index in range(repeat):
        item = items[index % len(items)]
        start = clock()
        function(item)
        samples[index] = clock() - start
    microseconds = samples / 1e3
    return {
        "median_us": float(np.median(microseconds)),
        "p95_us": float(np.percentile(microseconds, 95)),
        "n": int(repeat),
    }


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Redirect file descriptor 1 (C-level prints of QP backends) to /dev/null."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as sink:
        os.dup2(sink.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)


# -- the logged mission ----------------------------------------
@dataclass
class Tick:
    """One control step of the mission as the controller saw it."""

    q: np.ndarray
    mode: int
    position: np.ndarray
    quaternion: np.ndarray
    twist: np.ndarray | None
    enabled: dict[str, bool]


@dataclass
class LoggedRun:
    """A ``bop`` run with its controller and every tick."""

    solver: str
    wall_s: float
    controller: Controller
    ticks: list[Tick]
    summary: dict[str, Any]


def logged_run(solver: str) -> LoggedRun:
    """Run ``bop`` with ``solver`` and record every control step."""
    captured: list[Controller] = []
    ticks: list[Tick] = []
    original = simulate_module.build_controller

    def capture(*args: Any, **kwargs: Any) -> Controller:
        controller = original(*args, **kwargs)
        step = controller.step

        def recording_step(state: RobotState) -> Any:
            pose = controller.pose
            ticks.append(
                Tick(
                    q=np.array(state.q),
                    mode=controller.mode,
                    position=pose.target_position,
                    quaternion=pose.target_quaternion,
                    twist=pose.target_twist,
                    enabled={
                        name: controller.stack.is_enabled(name) for name in controller.stack.tasks
                    },
                )
            )
            return step(state)

        controller.step = recording_step  # type: ignore[method-assign]
        captured.append(controller)
        return controller

    simulate_module.build_controller = capture  # type: ignore[assignment]
    try:
        start = time.perf_counter()
        run = simulate_module.simulate("bop", solver=solver)
        wall = time.perf_counter() - start
    finally:
        simulate_module.build_controller = original  # type: ignore[assignment]
    controller = captured[0]
    del controller.step  # back to the class method
    return LoggedRun(solver, wall, controller, ticks, run.summary)


def apply_tick(controller: Controller, tick: Tick) -> None:
    """Set the controller's mode, reference and enabled tasks as at ``tick``."""
    controller.set_mode(tick.mode)
    controller.set_reference(tick.position, tick.quaternion, tick.twist)
    for name, enabled in tick.enabled.items():
        controller.stack.set_enabled(name, enabled)


@dataclass
class Prepared:
    """States and compiled levels of one mode of a logged run."""

    ticks: list[Tick]
    states: list[RobotState]
    levels: list[list[Level]]


def prepare(run: LoggedRun, robot: Robot, mode: int, stride: int) -> Prepared:
    """Every ``stride``-th tick of ``mode`` with its state and compiled (non-empty) levels."""
    ticks = [tick for tick in run.ticks if tick.mode == mode][::stride]
    states = [robot.state(tick.q) for tick in ticks]
    levels = []
    for tick, state in zip(ticks, states, strict=True):
        apply_tick(run.controller, tick)
        levels.append(run.controller.stack.compile(state).nonempty())
    return Prepared(ticks, states, levels)


# -- synthetic GIRONA 500 stacks ----------------------------------------
def synthetic_obstacle_level(state: RobotState, rows: int, seed: int = 0) -> Level:
    """``rows`` obstacle-like rows ``n^T J_s dq >= -K d`` on the mode-2 spheres of ``state``."""
    rng = np.random.default_rng(seed)
    spheres = state.robot.safety_spheres(2)
    jacobians = state.sphere_jacobians(spheres)
    sphere = rng.integers(0, len(spheres.radii), size=rows)
    normal = rng.normal(size=(rows, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    A = np.einsum("pi,piv->pv", normal, jacobians[sphere])
    lower = -2.0 * rng.uniform(-0.05, 0.5, size=rows)
    return Level(A, lower, np.full(rows, np.inf), name="obstacles")


def girona_tasks(robot: Robot, q: np.ndarray) -> dict[str, Any]:
    """The tasks of the issue-3 stack, targets a little away from ``q``."""
    state = robot.state(q)
    pose = EndEffectorPose("tool", gain=1.0, name="pose")
    placement = state.frame_placement("tool")
    pose.set_target(placement.translation + np.array([0.2, -0.1, 0.1]), _quaternion(placement))
    return {
        "limits": JointLimits(robot, buffer=0.1, gain=2.0),
        "pose": pose,
        "yaw": VehicleYaw(target_yaw=float(q[3]) + 0.3, gain=1.0),
        "posture": Posture(robot, robot.neutral(), gain=0.3),
        "depth": VehicleDepth(target_depth=float(q[2]) + 0.2, gain=1.0),
    }


def _quaternion(placement: Any) -> np.ndarray:
    import pinocchio as pin

    return np.array(pin.Quaternion(placement.rotation).coeffs())


def girona_levels(
    tasks: dict[str, Any], state: RobotState, obstacle_rows: int, count: int = 4
) -> list[Level]:
    """``count`` levels: limits, [obstacles], pose, yaw, posture, depth (obstacles if rows)."""
    order: list[Level] = [tasks["limits"].compile(state)]
    if obstacle_rows:
        order.append(synthetic_obstacle_level(state, obstacle_rows))
    order += [tasks[name].compile(state) for name in ("pose", "yaw", "posture", "depth")]
    return [level for level in order if level.m > 0][:count]


def sample_configurations(robot: Robot, count: int, seed: int = 1) -> list[np.ndarray]:
    """Configurations near the BOP start: vehicle anywhere nearby, arm inside its limits."""
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    result = []
    for _ in range(count):
        q = robot.neutral().copy()
        q[:3] = rng.uniform(-2.0, 2.0, size=3)
        q[3] = rng.uniform(-math.pi, math.pi)
        span = upper[4:] - lower[4:]
        q[4:] = rng.uniform(lower[4:] + 0.2 * span, upper[4:] - 0.2 * span)
        result.append(q)
    return result


# -- Pink baseline ----------------------------------------
def pink_baseline(robot: Robot, configurations: list[np.ndarray], budget: Budget) -> dict[str, Any]:
    """``pink.solve_ik`` (FrameTask on tool + PostureTask, proxqp) and Configuration + solve."""
    import pink
    from pink.tasks import FrameTask, PostureTask

    model = robot.model
    data = model.createData()
    frame_task = FrameTask("tool", position_cost=1.0, orientation_cost=1.0)
    posture_task = PostureTask(cost=1e-3)
    posture_task.set_target(robot.neutral())
    setups = []
    for q in configurations:
        configuration = pink.Configuration(model, data, q)
        target = configuration.get_transform_frame_to_world("tool").copy()
        target.translation = target.translation + np.array([0.2, -0.1, 0.1])
        frame_task.set_target(target)
        try:  # ProxQP through qpsolvers fails on a few configurations: leave those out
            pink.solve_ik(configuration, [frame_task, posture_task], dt=0.1, solver="proxqp")
        except pink.exceptions.NoSolutionFound:
            continue
        setups.append((q, configuration, target))

    def solve(setup: Any) -> None:
        frame_task.set_target(setup[2])
        pink.solve_ik(setup[1], [frame_task, posture_task], dt=0.1, solver="proxqp")

    def configure_and_solve(setup: Any) -> None:
        frame_task.set_target(setup[2])
        configuration = pink.Configuration(model, data, setup[0])
        pink.solve_ik(configuration, [frame_task, posture_task], dt=0.1, solver="proxqp")

    return {
        "configurations": len(setups),
        "solve_ik": time_calls(solve, setups, budget.repeat, budget.warmup),
        "configuration_and_solve_ik": time_calls(
            configure_and_solve, setups, budget.repeat, budget.warmup
        ),
    }


# -- the benchmark ----------------------------------------
def solver_factories() -> dict[str, Callable[[], Solver]]:
    return {"recursive": RecursiveSolver, "hqp": HQPSolver}


def run_benchmarks(budget: Budget) -> dict[str, Any]:
    """Every figure of the benchmark (nested dict of medians/p95 in us, walls in s)."""
    results: dict[str, Any] = {}
    runs = {name: logged_run(name) for name in ("recursive", "hqp")}
    robot = runs["recursive"].controller.robot  # the run's robot (its base box is the map's)
    scene = get_scene("bop")
    contact = simulate_module.intended_contact(simulate_module.load_mission("bop"), scene)
    modes = (1, 2)
    prepared = {
        (name, mode): prepare(run, robot, mode, budget.state_stride)
        for name, run in runs.items()
        for mode in modes
    }
    reps, warm = budget.repeat, budget.warmup

    # kinematics and spheres
    states = prepared[("recursive", 1)].states + prepared[("recursive", 2)].states
    configurations = [state.q for state in states]
    kinematics: dict[str, Any] = {"state": time_calls(robot.state, configurations, reps, warm)}
    for mode in modes:
        spheres = robot.safety_spheres(mode)
        kinematics[f"sphere_centers_mode{mode}"] = time_calls(
            lambda s, sp=spheres: s.sphere_centers(sp), states, reps, warm
        )
        kinematics[f"sphere_jacobians_mode{mode}"] = time_calls(
            lambda s, sp=spheres: s.sphere_jacobians(sp), states, reps, warm
        )
    results["kinematics"] = kinematics

    # proximity queries at logged states of each mode
    controller = runs["recursive"].controller
    proximity: dict[str, Any] = {}
    for mode in modes:
        data = controller.modes[mode]
        centers = [s.sphere_centers(data.spheres) for s in prepared[("recursive", mode)].states]
        radii = np.asarray(data.spheres.radii)
        proximity[f"mode{mode}"] = time_calls(
            lambda c, d=data, r=radii: d.query.query(c, r), centers, reps, warm
        )
        proximity[f"mode{mode}"]["spheres"] = int(radii.size)
        proximity[f"mode{mode}"]["cells"] = int(len(data.obstacles.centers))
    results["proximity"] = proximity

    # compile and solve the default hierarchy, per solver and mode
    compile_times: dict[str, Any] = {}
    solve_times: dict[str, Any] = {}
    for (name, mode), prep in prepared.items():
        run = runs[name]
        pairs = list(zip(prep.ticks, prep.states, strict=True))

        def compile_at(pair: Any, c: Controller = run.controller) -> None:
            apply_tick(c, pair[0])
            c.stack.compile(pair[1])

        compile_times[f"{name}_mode{mode}"] = time_calls(compile_at, pairs, reps, warm)
        solver = solver_factories()[name]()
        entry = time_calls(solver.solve, prep.levels, reps, warm)
        entry["rows_median"] = float(np.median([sum(lv.m for lv in ls) for ls in prep.levels]))
        entry["levels_median"] = float(np.median([len(ls) for ls in prep.levels]))
        solve_times[f"{name}_mode{mode}"] = entry
    results["compile"] = compile_times
    # what the compile and step figures spend on setting the tick up (mode, reference, enables)
    results["apply_tick"] = {
        name: time_calls(
            lambda tick, c=run.controller: apply_tick(c, tick),
            run.ticks[:: budget.state_stride],
            reps,
            warm,
        )
        for name, run in runs.items()
    }
    results["solve_default_stack"] = solve_times

    # whole control step (+ clearance), per solver and mode
    steps: dict[str, Any] = {}
    for (name, mode), prep in prepared.items():
        run = runs[name]
        pairs = list(zip(prep.ticks, [t.q for t in prep.ticks], strict=True))

        def step_only(pair: Any, c: Controller = run.controller) -> None:
            apply_tick(c, pair[0])
            c.step(robot.state(pair[1]))

        step_states = list(zip(prep.ticks, prep.states, strict=True))

        def step_prebuilt(pair: Any, c: Controller = run.controller) -> None:
            apply_tick(c, pair[0])
            c.step(pair[1])

        def step_and_clearance(pair: Any, c: Controller = run.controller) -> None:
            apply_tick(c, pair[0])
            state = pair[1]
            c.step(state)
            clearance(scene.octree, state.collision_placements(), exclude=contact)

        def clearance_only(state: RobotState) -> None:
            clearance(scene.octree, state.collision_placements(), exclude=contact)

        # fresh states so that the lazily cached collision placements are recomputed each call
        count = min(reps, 400)
        fresh = [
            (prep.ticks[i % len(prep.ticks)], robot.state(prep.ticks[i % len(prep.ticks)].q))
            for i in range(count + warm)
        ]
        steps[f"{name}_mode{mode}"] = {
            "step": time_calls(step_prebuilt, step_states, reps, warm),
            "clearance": time_calls(clearance_only, [f[1] for f in fresh[warm:]], count, 0),
            "step_and_clearance": time_calls(step_and_clearance, fresh, count, 0),
            "state_and_step": time_calls(step_only, pairs, reps, warm),
        }
    results["control_step"] = steps
    results["clearance_cap"] = clearance_cap_figures(budget, robot, runs, scene, contact)

    # scaling with obstacle rows and levels (GIRONA 500 stack)
    sample_q = sample_configurations(robot, 20)
    sample_states = [robot.state(q) for q in sample_q]
    tasks = [girona_tasks(robot, q) for q in sample_q]
    scaling_rows: dict[str, Any] = {}
    for rows in OBSTACLE_ROWS:
        stacks = [
            girona_levels(t, s, rows, count=5) for t, s in zip(tasks, sample_states, strict=True)
        ]
        for name, factory in solver_factories().items():
            scaling_rows[f"{name}_rows{rows}"] = time_calls(factory().solve, stacks, reps, warm)
    scaling_levels: dict[str, Any] = {}
    for count_levels in LEVEL_COUNTS:
        stacks = [
            girona_levels(t, s, 30, count=count_levels)
            for t, s in zip(tasks, sample_states, strict=True)
        ]
        for name, factory in solver_factories().items():
            scaling_levels[f"{name}_levels{count_levels}"] = time_calls(
                factory().solve, stacks, reps, warm
            )
    results["scaling_obstacle_rows"] = scaling_rows
    results["scaling_levels"] = scaling_levels

    # issue 3: 4-level GIRONA 500 stack (joint limits, pose, yaw, posture)
    four = [girona_levels(t, s, 0, count=4) for t, s in zip(tasks, sample_states, strict=True)]
    four30 = [girona_levels(t, s, 30, count=5) for t, s in zip(tasks, sample_states, strict=True)]
    results["issue3_four_levels"] = {
        name: time_calls(factory().solve, four, reps, warm)
        for name, factory in solver_factories().items()
    }
    results["issue3_four_levels_30_obstacle_rows"] = {
        name: time_calls(factory().solve, four30, reps, warm)
        for name, factory in solver_factories().items()
    }

    # HQP backends on the logged default stack
    import qpsolvers

    backends: dict[str, Any] = {}
    available = ["proxsuite"] + [b for b in QPSOLVERS_BACKENDS if b in qpsolvers.available_solvers]
    for backend in available:
        for mode in modes:
            levels = prepared[("hqp", mode)].levels
            solver = HQPSolver(backend=backend)
            backend_reps = reps if backend == "proxsuite" else max(20, reps // 4)
            with _quiet_stdout(), warnings.catch_warnings():  # OSQP prints from C
                warnings.simplefilter("ignore")
                backends[f"{backend}_mode{mode}"] = time_calls(
                    solver.solve, levels, backend_reps, min(warm, backend_reps)
                )
    results["hqp_backends"] = backends

    # issue 11: worst case on random 8-column stacks (tests/fuzz_stacks.py, up to ~60 rows)
    results["worst_case_fuzz"] = worst_case_fuzz(200 if budget is QUICK else 2000)

    # issue 4: map loading and cells
    results["octree"] = octree_figures(budget, robot, controller)

    # Pink baseline
    results["pink"] = pink_baseline(robot, sample_q, budget)

    # mission wall time (setup included)
    mission: dict[str, Any] = {}
    for name, run in runs.items():
        walls = [run.wall_s]
        for _ in range(budget.mission_repeat):
            start = time.perf_counter()
            simulate_module.simulate("bop", solver=name)
            walls.append(time.perf_counter() - start)
        mission[name] = {
            "median_s": float(np.median(walls)),
            "max_s": float(np.max(walls)),
            "n": len(walls),
            "steps": int(run.summary["steps"]),
            "all_reached": bool(run.summary["all_reached"]),
        }
    results["mission_wall"] = mission
    results["ratios"] = ratios(results)
    return results


def worst_case_fuzz(count: int) -> dict[str, Any]:
    """Solve time of both solvers over ``count`` random fuzz stacks (one solver each, reused):
    median, p99 and max, and the number of solves over 5 ms."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from fuzz_stacks import stack_from_seed

    stacks = [stack_from_seed(seed).levels for seed in range(count)]
    figures: dict[str, Any] = {}
    for name, factory in solver_factories().items():
        solver = factory()
        for levels in stacks[:10]:  # warm-up
            solver.solve(levels)
        times = []
        for levels in stacks:
            start = time.perf_counter()
            solver.solve(levels)
            times.append(time.perf_counter() - start)
        values = np.array(times) * 1e6
        figures[name] = {
            "median_us": float(np.median(values)),
            "p99_us": float(np.percentile(values, 99)),
            "max_us": float(values.max()),
            "over_5ms": int(np.count_nonzero(values > 5e3)),
            "n": count,
        }
    return figures


def clearance_cap_figures(
    budget: Budget,
    robot: Robot,
    runs: dict[str, LoggedRun],
    scene: Any,
    contact: list[tuple[np.ndarray, float]],
) -> dict[str, Any]:
    """The clearance that judges a run, exact below the cap (issue 12).

    ``per_step_band``: what the mission loop measures each tick (exact within
    ``CLEARANCE_EXACT_BAND``, a nearest-cell bound beyond); ``exact_to_cap``: what measuring
    exactly up to ``DEFAULT_CLEARANCE_CAP`` each tick would cost, both on every ``bop`` state
    of the recursive run (fresh states); ``mission_iauv_testmap``: every clearance query of
    the mission loop on a run whose minimum lies beyond the band (``iauv_testmap``, 0.1 m map),
    which measures exactly up to the smallest clearance of the run so far.
    """
    band = monitor_module.CLEARANCE_EXACT_BAND
    cap = monitor_module.DEFAULT_CLEARANCE_CAP
    ticks = runs["recursive"].ticks[:: budget.state_stride]
    count = min(budget.repeat, 400)
    fresh = [robot.state(ticks[i % len(ticks)].q) for i in range(count)]

    def measure(limit: float) -> Callable[[RobotState], object]:
        def call(state: RobotState) -> object:
            return clearance(scene.octree, state.collision_placements(), limit, exclude=contact)

        return call

    figures: dict[str, Any] = {
        "per_step_band": time_calls(measure(band), fresh, count, 0),
        "exact_to_cap": time_calls(
            measure(cap), [robot.state(state.q) for state in fresh], count, 0
        ),
        "band_m": band,
        "cap_m": cap,
    }
    measured = monitor_module.clearance
    samples: list[float] = []

    def timed(*args: Any, **kwargs: Any) -> Any:
        begin = time.perf_counter_ns()
        result = measured(*args, **kwargs)
        samples.append((time.perf_counter_ns() - begin) / 1e3)
        return result

    monitor_module.clearance = timed  # type: ignore[assignment]
    try:
        run = simulate_module.simulate("iauv_testmap", solver="recursive")
    finally:
        monitor_module.clearance = measured  # type: ignore[assignment]
    exact = np.asarray(run.arrays["clearance_exact"], dtype=bool)
    figures["mission_iauv_testmap"] = {
        "median_us": float(np.median(samples)),
        "p95_us": float(np.percentile(samples, 95)),
        "n": len(samples),
        "exact_steps": int(np.count_nonzero(exact)),
        "steps": int(run.summary["steps"]),
        "min_clearance_m": float(run.summary["min_clearance_m"]),
    }
    return figures


def octree_figures(budget: Budget, robot: Robot, controller: Controller) -> dict[str, Any]:
    """Issue-4 figures: .bt load + Coal tree, cells uncached/cached, proximity per mode."""
    bop = bop_structure()
    figures: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bop.bt"
        bop.to_bt(path)

        def load_and_tree(_: object) -> None:
            OctreeMap.from_bt(path).coal_tree  # noqa: B018 - building the tree is the point

        figures["from_bt_and_coal_tree"] = time_calls(load_and_tree, [0], budget.heavy_repeat, 1)
        loaded = OctreeMap.from_bt(path)
    center = (
        np.array(controller.modes[2].obstacles.centers.mean(axis=0))
        if 2 in controller.modes
        else np.zeros(3)
    )

    def uncached(_: object) -> None:
        loaded._cells_cache.clear()  # benchmark only: measure the first call of a depth
        loaded.cells(14, center, 2.0)

    figures["cells14_uncached"] = time_calls(uncached, [0], max(5, budget.heavy_repeat * 3), 1)
    loaded.cells(14)
    figures["cells14_cached"] = time_calls(
        lambda _: loaded.cells(14, center, 2.0), [0], budget.repeat, budget.warmup
    )
    return figures


def ratios(results: dict[str, Any]) -> dict[str, float]:
    """tpqp / Pink median ratios."""
    # the baseline is the faster of Pink's two medians (solve_ik alone can come out slower than
    # Configuration + solve_ik on a loaded machine): conservative for the ratios of tpqp
    pink = min(
        results["pink"]["solve_ik"]["median_us"],
        results["pink"]["configuration_and_solve_ik"]["median_us"],
    )
    out: dict[str, float] = {}
    for key, value in results["solve_default_stack"].items():
        out[f"solve_{key}"] = value["median_us"] / pink
    for group in ("issue3_four_levels", "issue3_four_levels_30_obstacle_rows"):
        for key, value in results[group].items():
            out[f"{group}_{key}"] = value["median_us"] / pink
    return out


def targets(results: dict[str, Any]) -> list[dict[str, Any]]:
    """The issue-7 targets with their figures and met/missed."""
    rows: list[dict[str, Any]] = []
    r = results["ratios"]
    for name, limit in (("hqp", TARGET_HQP_RATIO), ("recursive", TARGET_RECURSIVE_RATIO)):
        worst = max(
            r[f"solve_{name}_mode1"],
            r[f"solve_{name}_mode2"],
            r[f"issue3_four_levels_30_obstacle_rows_{name}"],
        )
        rows.append(
            {
                "target": f"{name} solve / Pink solve_ik <= {limit}",
                "value": worst,
                "limit": limit,
                "met": worst <= limit,
            }
        )
    for mode, limit in TARGET_STEP_US.items():
        worst = max(
            results["control_step"][f"{name}_mode{mode}"]["step_and_clearance"]["median_us"]
            for name in ("recursive", "hqp")
        )
        rows.append(
            {
                "target": f"control step + clearance, mode {mode} <= {limit:g} us",
                "value": worst,
                "limit": limit,
                "met": worst <= limit,
            }
        )
    # The control step proper, per solver: what the controller runs each tick (the state of
    # the measured q, then compile + solve); the true clearance is the mission's judge, logged
    # for evaluation, and is reported above with the step.
    for name in ("recursive", "hqp"):
        for mode, limit in TARGET_STEP_US.items():
            value = results["control_step"][f"{name}_mode{mode}"]["state_and_step"]["median_us"]
            rows.append(
                {
                    "target": f"control step (state + step), {name}, mode {mode} <= {limit:g} us",
                    "value": value,
                    "limit": limit,
                    "met": value <= limit,
                }
            )
    worst_wall = max(v["median_s"] for v in results["mission_wall"].values())
    rows.append(
        {
            "target": f"bop mission wall <= {TARGET_MISSION_S:g} s",
            "value": worst_wall,
            "limit": TARGET_MISSION_S,
            "met": worst_wall <= TARGET_MISSION_S,
        }
    )
    return rows


def machine_info() -> dict[str, Any]:
    versions = {}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "packages": versions,
    }


def format_table(results: dict[str, Any]) -> str:
    """Readable table: every timed figure, the ratios and the targets."""
    lines = [f"{'figure':58s} {'median':>11s} {'p95':>11s}"]

    def walk(prefix: str, node: dict[str, Any]) -> None:
        if "max_us" in node:
            lines.append(
                f"{prefix:58s} {node['median_us']:9.1f}us {node['p99_us']:9.1f}us (p99) "
                f"{node['max_us']:9.1f}us (max), {node['over_5ms']} over 5 ms"
            )
            return
        if "median_us" in node:
            lines.append(f"{prefix:58s} {node['median_us']:9.1f}us {node['p95_us']:9.1f}us")
            return
        if "median_s" in node:
            lines.append(f"{prefix:58s} {node['median_s']:10.2f}s  {node['max_s']:9.2f}s (max)")
            return
        for key, value in node.items():
            if isinstance(value, dict):
                walk(f"{prefix}.{key}" if prefix else key, value)

    for section, node in results.items():
        if section in ("ratios", "targets", "machine"):
            continue
        walk(section, node)
    lines.append("")
    lines.append("ratios tpqp / Pink solve_ik (medians; Pink: the faster of its two figures)")
    for key, value in results["ratios"].items():
        lines.append(f"  {key:56s} {value:8.2f}")
    lines.append("")
    lines.append("targets")
    for row in results["targets"]:
        mark = "met" if row["met"] else "MISSED"
        lines.append(f"  {row['target']:56s} {row['value']:10.2f}  {mark}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run (under 30 s)")
    parser.add_argument("--json", type=Path, default=None, help="write every figure here")
    args = parser.parse_args(argv)
    budget = QUICK if args.quick else FULL
    start = time.perf_counter()
    results = run_benchmarks(budget)
    results["targets"] = targets(results)
    results["machine"] = machine_info()
    results["machine"]["benchmark_wall_s"] = time.perf_counter() - start
    results["machine"]["quick"] = bool(args.quick)
    print(format_table(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
