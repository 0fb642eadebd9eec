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
import subprocess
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
    random_missions: int  # random BOP missions whose logged states the control step runs on
    sequence_window: int  # at most this many consecutive ticks per mode sequence (0: all)
    drifting_stacks: int  # the drifting 4-level stacks solved in order
    fuzz_stacks: int  # random fuzz stacks (tests/fuzz_stacks.py)
    cli_runs: bool  # end to end through `tpqp run` subprocesses (else the logged runs' wall_s)


QUICK = Budget(
    repeat=60, warmup=10, state_stride=25, heavy_repeat=3, mission_repeat=0,
    random_missions=1, sequence_window=80, drifting_stacks=100, fuzz_stacks=200, cli_runs=False,
)  # fmt: skip
FULL = Budget(
    repeat=1000, warmup=100, state_stride=2, heavy_repeat=10, mission_repeat=3,
    random_missions=20, sequence_window=0, drifting_stacks=500, fuzz_stacks=2000, cli_runs=True,
)  # fmt: skip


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


def logged_run(solver: str, mission: str | Path = "bop") -> LoggedRun:
    """Run ``mission`` with ``solver`` and record every control step."""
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
        run = simulate_module.simulate(mission, solver=solver)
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
    begun = time.perf_counter()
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
    results["worst_case_fuzz"] = worst_case_fuzz(budget.fuzz_stacks)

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
    results["issue_benchmark_wall_s"] = {"before_the_speed_figures": time.perf_counter() - begun}
    issue = speed_issue_figures(budget, robot, runs, scene, contact, sample_q)
    results["issue_benchmark_wall_s"].update(issue.pop("issue_benchmark_wall_s"))
    results.update(issue)
    results["ratios"] = ratios(results)
    return results


# -- the speed issue: every target figure, each timed alternately with Pink ---------------------
# Targets (medians, ratios to Pink solve_ik timed alternately in the same process).
TARGET_STEP_RATIO = {
    ("recursive", 1): 0.5, ("hqp", 1): 0.75, ("recursive", 2): 1.0, ("hqp", 2): 1.0,
}  # fmt: skip
TARGET_DRIFT_RATIO = {"recursive": 0.5, "hqp": 1.0}
TARGET_FUZZ_P99_US = 1000.0
TARGET_FUZZ_MAX_US = 5000.0
TARGET_RUN_WALL_S = 2.0
DRIFT_OBSTACLE_ROWS = 20


class PinkClock:
    """One ``pink.solve_ik`` per call (the baseline of :func:`pink_baseline`), cycling over its
    setups: called between two tpqp calls, so that both feel the same load of the machine."""

    def __init__(self, robot: Robot, configurations: list[np.ndarray]) -> None:
        import pink
        from pink.tasks import FrameTask, PostureTask

        self._pink = pink
        data = robot.model.createData()
        self._frame_task = FrameTask("tool", position_cost=1.0, orientation_cost=1.0)
        self._posture_task = PostureTask(cost=1e-3)
        self._posture_task.set_target(robot.neutral())
        self._setups = []
        for q in configurations:
            configuration = pink.Configuration(robot.model, data, q)
            target = configuration.get_transform_frame_to_world("tool").copy()
            target.translation = target.translation + np.array([0.2, -0.1, 0.1])
            self._frame_task.set_target(target)
            try:  # as in pink_baseline: the few configurations proxqp fails on are left out
                self._solve(configuration)
            except pink.exceptions.NoSolutionFound:
                continue
            self._setups.append((configuration, target))
        self._next = 0

    def _solve(self, configuration: Any) -> None:
        tasks = [self._frame_task, self._posture_task]
        self._pink.solve_ik(configuration, tasks, dt=0.1, solver="proxqp")

    def __call__(self) -> int:
        """Nanoseconds of one ``solve_ik``."""
        configuration, target = self._setups[self._next % len(self._setups)]
        self._next += 1
        self._frame_task.set_target(target)
        start = time.perf_counter_ns()
        self._solve(configuration)
        return time.perf_counter_ns() - start


def alternate_with_pink(
    count: int,
    prepare_call: Callable[[int], Callable[[], object]],
    pink: PinkClock,
) -> tuple[list[int], list[int]]:
    """Nanoseconds of ``prepare_call(i)()`` for ``i`` in order, each followed by one Pink solve
    (its own nanoseconds). ``prepare_call`` does the untimed set-up of item ``i``."""
    samples, baseline = [], []
    clock = time.perf_counter_ns
    for index in range(count):
        call = prepare_call(index)
        start = clock()
        call()
        samples.append(clock() - start)
        baseline.append(pink())
    return samples, baseline


def ratio_figure(samples: Sequence[int], baseline: Sequence[int]) -> dict[str, Any]:
    """Median and p95 [us] of ``samples``, Pink's median of the same run, and their ratio."""
    values = np.asarray(samples, dtype=np.float64) / 1e3
    pink = np.asarray(baseline, dtype=np.float64) / 1e3
    return {
        "median_us": float(np.median(values)),
        "p95_us": float(np.percentile(values, 95)),
        "n": int(values.size),
        "pink_median_us": float(np.median(pink)),
        "ratio_to_pink": float(np.median(values) / np.median(pink)),
    }


def mode_sequences(run: LoggedRun, window: int) -> dict[int, list[Tick]]:
    """The ticks of each mode in trajectory order (the first ``window`` of them, 0: all)."""
    sequences: dict[int, list[Tick]] = {}
    for tick in run.ticks:
        sequences.setdefault(tick.mode, []).append(tick)
    return {mode: ticks[:window] if window else ticks for mode, ticks in sequences.items()}


def control_step_sequence(
    run: LoggedRun, ticks: list[Tick], pink: PinkClock
) -> tuple[list[int], list[int]]:
    """``robot.state(q)`` + ``Controller.step`` (stack compile + solve) along ``ticks`` in
    order, with a fresh solver of the run's kind reused along them (warm starts act as in the
    run); the tick's mode, reference and enabled tasks are set untimed before each step."""
    controller = run.controller
    robot = controller.robot
    original = controller.solver
    try:
        controller.solver = solver_factories()[run.solver]()  # warm-up of the code paths
        for tick in ticks[:5]:
            apply_tick(controller, tick)
            controller.step(robot.state(tick.q))
        controller.solver = solver_factories()[run.solver]()

        def prepare_call(index: int) -> Callable[[], object]:
            tick = ticks[index]
            apply_tick(controller, tick)
            return lambda: controller.step(robot.state(tick.q))

        return alternate_with_pink(len(ticks), prepare_call, pink)
    finally:
        controller.solver = original


def control_step_figures(
    budget: Budget, runs: dict[str, LoggedRun], pink: PinkClock
) -> dict[str, Any]:
    """The control step on the logged states of ``bop`` and of random BOP missions, per solver
    and mode, in trajectory order (a fresh solver per sequence), alternately with Pink."""
    figures: dict[str, Any] = {}
    for name, run in runs.items():
        for mode, ticks in sorted(mode_sequences(run, budget.sequence_window).items()):
            samples, baseline = control_step_sequence(run, ticks, pink)
            figures[f"bop_{name}_mode{mode}"] = ratio_figure(samples, baseline)
    from tpqp.mission_gen import generate_missions

    with tempfile.TemporaryDirectory() as folder:
        paths = generate_missions("bop", budget.random_missions, 0, folder).paths
        pooled: dict[str, tuple[list[int], list[int]]] = {}
        steps = 0
        for path in paths:
            for name in runs:
                run = logged_run(name, path)
                steps += len(run.ticks)
                for mode, ticks in mode_sequences(run, budget.sequence_window).items():
                    samples, baseline = control_step_sequence(run, ticks, pink)
                    pool = pooled.setdefault(f"random_{name}_mode{mode}", ([], []))
                    pool[0].extend(samples)
                    pool[1].extend(baseline)
    for key in sorted(pooled):
        figures[key] = ratio_figure(*pooled[key])
        figures[key]["missions"] = len(paths)
    return figures


def drifting_stacks(robot: Robot, count: int, seed: int = 2) -> list[list[Level]]:
    """``count`` 4-level stacks of a robot drifting slowly (a 10 Hz step of a slow motion):
    joint limits, 20 obstacle rows on the mode-2 spheres, the 6-D tool pose, the posture.

    The rows bind: each normal is turned against the sphere's motion under the pose task alone
    (at the first stack), with a bound between 5 mm/s of approach and 1 cm/s of retreat, so
    the pose task pushes the robot into every row. The first arm joint stays within the buffer
    of its lower limit, so the limits level has a row. No two stacks are equal: the
    configuration, the normals and the bounds all drift.
    """
    rng = np.random.default_rng(seed)
    q = sample_configurations(robot, 1, seed=seed)[0]
    q[4] = robot.position_lower[4] + 0.05  # the first arm joint held within its limit's buffer
    tasks = girona_tasks(robot, q)
    spheres = robot.safety_spheres(2)
    rows = DRIFT_OBSTACLE_ROWS
    sphere = rng.integers(0, len(spheres.radii), size=rows)
    normal = rng.normal(size=(rows, 3))
    first = robot.state(q)
    pose = tasks["pose"].compile(first)
    pose_motion = np.linalg.lstsq(pose.A, pose.lower, rcond=None)[0]
    sphere_motion = first.sphere_jacobians(spheres)[sphere] @ pose_motion  # (rows, 3)
    normal *= -np.sign(np.einsum("pi,pi->p", normal, sphere_motion))[:, None]
    turn = rng.normal(scale=0.005, size=(rows, 3))
    lower = rng.uniform(-0.005, 0.01, size=rows)
    velocity = np.concatenate([rng.normal(scale=0.01, size=4), rng.normal(scale=0.005, size=4)])
    velocity[4] = 0.0
    stacks = []
    for _ in range(count):
        state = robot.state(q)
        unit = normal / np.linalg.norm(normal, axis=1, keepdims=True)
        A = np.einsum("pi,piv->pv", unit, state.sphere_jacobians(spheres)[sphere])
        obstacles = Level(A, lower.copy(), np.full(rows, np.inf), name="obstacles")
        limits, pose, posture = (tasks[n].compile(state) for n in ("limits", "pose", "posture"))
        stacks.append([level for level in (limits, obstacles, pose, posture) if level.m > 0])
        q = np.clip(q + velocity, robot.position_lower, robot.position_upper)
        normal = normal + turn
        lower = np.clip(lower + rng.normal(scale=5e-4, size=rows), -0.005, 0.01)
    return stacks


def drifting_solve_figures(budget: Budget, robot: Robot, pink: PinkClock) -> dict[str, Any]:
    """Solve alone on the drifting stacks, in order (one solver each, reused), alternately with
    Pink: the recursion, the HQP and the recursion with the paper's activation rule."""
    stacks = drifting_stacks(robot, budget.drifting_stacks)
    solvers: dict[str, Callable[[], Solver]] = {
        "recursive": RecursiveSolver,
        "hqp": HQPSolver,
        "recursive_paper": lambda: RecursiveSolver(activation="paper"),
    }
    figures: dict[str, Any] = {}
    for name, factory in solvers.items():
        warm = factory()
        for levels in stacks[:5]:
            warm.solve(levels)
        solver = factory()
        solutions: list[np.ndarray] = []

        def prepare_call(
            index: int, s: Solver = solver, out: list[np.ndarray] = solutions
        ) -> Callable[[], object]:
            return lambda: out.append(s.solve(stacks[index]).dq)

        samples, baseline = alternate_with_pink(len(stacks), prepare_call, pink)
        figures[name] = ratio_figure(samples, baseline)
        # how many of the 20 obstacle rows bind at the solution (at or below their bound)
        rows_of = [next(lv for lv in levels if lv.name == "obstacles") for levels in stacks]
        binding = [
            int(np.count_nonzero(level.A @ dq <= level.lower + 1e-6))
            for level, dq in zip(rows_of, solutions, strict=True)
        ]
        figures[name]["binding_rows_median"] = float(np.median(binding))
    figures["levels"] = len(stacks[0])
    figures["stacks"] = len(stacks)
    figures["obstacle_rows"] = DRIFT_OBSTACLE_ROWS
    return figures


def clearance_monitor_figures(
    budget: Budget, robot: Robot, runs: dict[str, LoggedRun], scene: Any, contact: Any
) -> dict[str, Any]:
    """The clearance monitor of a run on its logged states in order, and the judge as it was
    before its kernels (``tests/clearance_reference.py``), step by step alternately; also
    whether both logged the same values."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from clearance_reference import ReferenceMonitor

    figures: dict[str, Any] = {}
    clock = time.perf_counter_ns
    for name, run in runs.items():
        ticks = run.ticks if not budget.sequence_window else run.ticks[: 3 * budget.sequence_window]
        monitor = monitor_module.ClearanceMonitor(scene.octree, contact)
        reference = ReferenceMonitor(scene.octree, contact)
        now, before, same = [], [], True
        for tick in ticks:
            state, other = robot.state(tick.q), robot.state(tick.q)
            start = clock()
            logged = monitor.measure(state)
            now.append(clock() - start)
            start = clock()
            expected = reference.measure(other)
            before.append(clock() - start)
            same = same and logged == expected
        for key, samples in ((f"{name}_monitor", now), (f"{name}_before_kernels", before)):
            values = np.asarray(samples, dtype=np.float64) / 1e3
            figures[key] = {
                "median_us": float(np.median(values)),
                "p95_us": float(np.percentile(values, 95)),
                "n": int(values.size),
                "total_s": float(values.sum() / 1e6),
            }
        figures[f"{name}_same_values"] = bool(same)
    return figures


def run_wall_figures(budget: Budget, runs: dict[str, LoggedRun]) -> dict[str, Any]:
    """``wall_s`` of ``tpqp run bop`` per solver: through the CLI in a subprocess (full run),
    or the summary of the logged in-process runs (--quick); the process wall time too."""
    figures: dict[str, Any] = {}
    for name, run in runs.items():
        if not budget.cli_runs:
            wall = float(run.summary["wall_s"])
            figures[name] = {"median_s": wall, "max_s": wall, "n": 1, "source": "in process"}
            continue
        walls, process = [], []
        for _ in range(max(1, budget.mission_repeat)):
            with tempfile.TemporaryDirectory() as folder:
                start = time.perf_counter()
                subprocess.run(
                    [sys.executable, "-m", "tpqp", "run", "bop", "--solver", name, "--out",
                     folder, "--no-replay", "--no-report", "--quiet"],
                    check=True, capture_output=True, env=_child_environment(),
                )  # fmt: skip
                process.append(time.perf_counter() - start)
                summary = json.loads((Path(folder) / "summary.json").read_text())
                walls.append(float(summary["wall_s"]))
        figures[name] = {
            "median_s": float(np.median(walls)),
            "max_s": float(np.max(walls)),
            "n": len(walls),
            "process_median_s": float(np.median(process)),
            "source": "tpqp run",
        }
    return figures


_FIRST_SOLVE_PROBE = """
import time
start = time.perf_counter()
import numpy as np
from tpqp.obstacles import clearance, placement_displacement
from tpqp.octree import OctreeMap
from tpqp.simulation import default_robot
from tpqp.solvers import HQPSolver, RecursiveSolver
from tpqp.tasks import JointLimits, Posture
robot = default_robot()
state = robot.state(robot.neutral())
levels = [JointLimits(robot).compile(state), Posture(robot, robot.neutral()).compile(state)]
RecursiveSolver().solve(levels)
HQPSolver().solve(levels)
# a wall 0.3 m beside the robot: the exact phase of the clearance runs
placements = state.collision_placements()
tool = state.frame_position("tool")
wall = np.stack(np.meshgrid(np.arange(-1, 1, 0.05), [0.0], np.arange(-1, 1, 0.05)), -1)
octree = OctreeMap.from_points(wall.reshape(-1, 3) + tool + [0.0, 0.3, 0.0], resolution=0.05)
clearance(octree, placements, 2.0)
placement_displacement(placements, robot.state(robot.neutral() + 0.01).collision_placements())
print(time.perf_counter() - start)
"""


def _child_environment(**extra: str) -> dict[str, str]:
    """The environment of a child process: this one's, with tpqp's sources on the path."""
    environment = dict(os.environ, **extra)
    source = str(Path(__file__).resolve().parents[1] / "src")
    environment["PYTHONPATH"] = os.pathsep.join(
        [source, *filter(None, [environment.get("PYTHONPATH")])]
    )
    return environment


def jit_cost_figures() -> dict[str, Any]:
    """The JIT's cost: a process that imports tpqp, solves once with each solver and measures
    one clearance, first with an empty numba cache (``NUMBA_CACHE_DIR`` a fresh folder: every
    kernel compiles), then again (the kernels load from that cache)."""
    figures: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as cache:
        for key in ("first_process_empty_cache", "later_process_cached"):
            start = time.perf_counter()
            completed = subprocess.run(
                [sys.executable, "-c", _FIRST_SOLVE_PROBE],
                check=True, capture_output=True, text=True,
                env=_child_environment(NUMBA_CACHE_DIR=cache),
            )  # fmt: skip
            process = time.perf_counter() - start
            inside = float(completed.stdout.strip().splitlines()[-1])
            figures[key] = {"median_s": process, "max_s": process, "n": 1, "in_script_s": inside}
    return figures


def speed_issue_figures(
    budget: Budget,
    robot: Robot,
    runs: dict[str, LoggedRun],
    scene: Any,
    contact: Any,
    configurations: list[np.ndarray],
) -> dict[str, Any]:
    """Every figure of the speed issue's targets (see :func:`speed_targets`)."""
    pink = PinkClock(robot, configurations)
    parts: dict[str, Callable[[], dict[str, Any]]] = {
        "issue_control_step": lambda: control_step_figures(budget, runs, pink),
        "issue_drifting_solve": lambda: drifting_solve_figures(budget, robot, pink),
        "issue_clearance_monitor": lambda: clearance_monitor_figures(
            budget, robot, runs, scene, contact
        ),
        "issue_run_wall": lambda: run_wall_figures(budget, runs),
        "issue_jit_cost": jit_cost_figures,
    }
    figures: dict[str, Any] = {}
    walls: dict[str, float] = {}  # what each part of the benchmark itself took [s]
    for key, part in parts.items():
        start = time.perf_counter()
        figures[key] = part()
        walls[key] = time.perf_counter() - start
    figures["issue_benchmark_wall_s"] = walls
    return figures


def speed_targets(results: dict[str, Any]) -> list[dict[str, Any]]:
    """The speed issue's targets: each figure, its limit, met or missed."""
    rows: list[dict[str, Any]] = []

    def row(target: str, value: float, limit: float) -> None:
        rows.append({"target": target, "value": value, "limit": limit, "met": value <= limit})

    steps = results["issue_control_step"]
    for (name, mode), limit in TARGET_STEP_RATIO.items():
        key = f"bop_{name}_mode{mode}"
        if key in steps:
            value = steps[key]["ratio_to_pink"]
            row(f"control step, bop, {name}, mode {mode} / Pink <= {limit:g}", value, limit)
    drift = results["issue_drifting_solve"]
    for name, limit in TARGET_DRIFT_RATIO.items():
        value = drift[name]["ratio_to_pink"]
        row(f"solve, {drift['stacks']} drifting stacks, {name} / Pink <= {limit:g}", value, limit)
    for name, entry in results["worst_case_fuzz"].items():
        n = entry["n"]
        row(f"fuzz ({n} stacks), {name}, p99 <= {TARGET_FUZZ_P99_US:g} us", entry["p99_us"],
            TARGET_FUZZ_P99_US)  # fmt: skip
        row(f"fuzz ({n} stacks), {name}, max <= {TARGET_FUZZ_MAX_US:g} us", entry["max_us"],
            TARGET_FUZZ_MAX_US)  # fmt: skip
    for name, entry in results["issue_run_wall"].items():
        row(f"tpqp run bop wall_s, {name} <= {TARGET_RUN_WALL_S:g} s ({entry['source']})",
            entry["median_s"], TARGET_RUN_WALL_S)  # fmt: skip
    return rows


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
    # the speed issue's figures carry their own ratio: to Pink timed alternately with them
    for group in ("issue_control_step", "issue_drifting_solve"):
        for key, value in results.get(group, {}).items():
            if isinstance(value, dict) and "ratio_to_pink" in value:
                out[f"{group}_{key}"] = value["ratio_to_pink"]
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
    results["targets"] = targets(results) + speed_targets(results)
    results["machine"] = machine_info()
    results["machine"]["benchmark_wall_s"] = time.perf_counter() - start
    results["machine"]["quick"] = bool(args.quick)
    print(format_table(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
