"""The control step: the default task hierarchy of the paper, compiled and solved once per tick.

The hierarchy (highest priority first; :data:`DEFAULT_LEVELS`):

0. ``limits``: velocity limits (box rows on every dof) and joint limits (set-based).
1. ``obstacles``: obstacle avoidance of the active mode (eqs. 6-12). Two tasks live here,
   ``obstacles_mode1`` (mode-1 spheres against the depth-11 cells of the whole map) and
   ``obstacles_mode2`` (mode-2 spheres against the depth-14 cells within
   ``intervention_radius`` of the intervention waypoint); the mode switch enables one and
   disables the other, as the paper switches tasks in the hierarchy.
2. ``random_noise``: the escape task (eqs. 13-15), enabled only while the robot is trapped.
3. ``pose``: the 6-D pose of the tracking frame (the tool).
4. ``posture``: the arm posture (lowest priority: uses what redundancy is left).

Intended contact: in mode 2 the jaw beyond ``end_effector`` is outside the safety spheres (so
the tool can reach the handle), and the depth-14 cells whose centre lies in the valve's
``handle_region`` (a ball around the handle, ``BopLayout.handle_region``) are removed from the
mode-2 obstacles of a mission that turns that valve. The same ball is left out of the true
clearance that judges the run (``tpqp.simulate``): touching the handle is the job, not a
collision. The ball (radius about 0.15 m around the middle of the stem) also takes in the
patch of panel face around the stem base, about 0.13 m across; the rest of the panel, the other
valves and the beams stay obstacles.

The controller owns no time: :meth:`Controller.step` maps a state and a reference pose to a
command; the mission loop (:mod:`tpqp.simulate`) advances time and switches modes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin

from tpqp.errors import TpqpError
from tpqp.levels import Level
from tpqp.obstacles import ObstacleSet, ProximityQuery
from tpqp.octree import OctreeMap
from tpqp.robot import Robot, RobotState
from tpqp.solvers import RecursiveSolver, Solver, SolveResult
from tpqp.spheres import SphereSet
from tpqp.stack import CompiledStack, TaskStack
from tpqp.tasks import (
    EndEffectorPose,
    JointLimits,
    ObstacleAvoidance,
    Posture,
    RandomNoise,
    Task,
    VelocityLimits,
)

DEFAULT_LEVELS = ("limits", "obstacles", "random_noise", "pose", "posture")

# Mode-1 cells are read at depth 11, mode-2 cells at depth 14 (the paper, section II).
MODE_DEPTH = {1: 11, 2: 14}


@dataclass(frozen=True)
class ControllerSettings:
    """Gains and thresholds of the default hierarchy (units in brackets).

    Attributes:
        pose_gain: pose task gain [1/s].
        obstacle_gain: velocity-damper gain of the obstacle rows [1/s] (gain * dt <= 1).
        joint_limit_gain: velocity-damper gain of the joint-limit rows [1/s].
        joint_limit_buffer: joint-limit rows appear within this distance of a limit [rad or m].
        posture_gain: arm posture gain [1/s].
        activation_distance: per mode, obstacle pairs closer than this (sphere surface to
            obstacle surface) become rows [m].
        max_pairs_per_sphere: per mode, at most this many nearest obstacles per sphere [-].
        obstacle_model: ``"spheres"`` (the paper's tolerance spheres) or ``"boxes"`` (exact
            cells).
        random_noise: include the random-noise escape task.
        noise_seed: seed of the random-noise task.
        noise_rand_min, noise_rand_max: random task speed range [m/s].
        noise_window: trap-detector window [s].
        noise_trap_distance: travel below which the robot counts as trapped [m].
        noise_escape_distance: travel from the trap after which the robot counts as free [m].
        noise_hold: time a random direction is kept [s].
        noise_frame: frame the random velocity is applied to (default: the tracking frame,
            the paper's end effector).
        suspend_pose_while_escaping: disable the pose task while the random-noise task is on.
            Otherwise the goal attraction pulls the robot straight back into the local minimum
            it is escaping; and in the recursion its predicted push into the walls activates
            the obstacle rows as equalities, which also forbid moving away from them, so the
            noise can no longer move the robot (measured on the ``trap`` mission: 0 of 6
            seeds escape with the recursive solver when the pose stays on, 6 of 6 when it is
            suspended; the HQP escapes in both cases).
        avoidance: keep the obstacle tasks in the hierarchy (False removes them: the robot then
            only tracks its reference, and the run is judged as usual; ``tpqp run
            --no-avoidance``).
        velocity_scale: fraction of the robot's velocity limits the controller may use [-].
        velocity_limits: how the velocity limits are held: ``"level"`` (box rows
            ``-v_max <= dq <= v_max`` in the top level, which the HQP treats as native
            inequalities), ``"scale"`` (no rows; the solved ``dq`` is scaled uniformly into
            the box, which keeps its direction and so the sign of every task velocity), or
            ``"auto"``: ``"level"`` for the HQP, ``"scale"`` for the recursive solver. The
            recursion activates a violated box row as an equality at the bound, so a lower
            task that asks for more speed pins that dof at full speed and the null space
            left to the obstacle rows may not be enough to stop (docs/solvers.md); scaling
            is what the vehicle's own controller does with its thruster setpoints.
    """

    pose_gain: float = 1.0
    obstacle_gain: float = 2.0
    joint_limit_gain: float = 2.0
    joint_limit_buffer: float = 0.1
    posture_gain: float = 0.3
    activation_distance: tuple[float, float] = (0.6, 0.25)
    max_pairs_per_sphere: tuple[int, int] = (4, 4)
    obstacle_model: Literal["spheres", "boxes"] = "spheres"
    random_noise: bool = True
    noise_seed: int = 0
    noise_rand_min: float = 0.3
    noise_rand_max: float = 0.6
    noise_window: float = 3.0
    noise_trap_distance: float = 0.3
    noise_escape_distance: float = 3.5
    noise_hold: float = 8.0
    noise_frame: str | None = None
    suspend_pose_while_escaping: bool = True
    avoidance: bool = True
    velocity_scale: float = 1.0
    velocity_limits: str = "auto"


class ModeObstacles(NamedTuple):
    """The obstacles of one mode and the query built once over them."""

    mode: int
    spheres: SphereSet
    obstacles: ObstacleSet
    query: ProximityQuery


class StepOutput(NamedTuple):
    """What one control step computed.

    Attributes:
        dq: the command (nv,), within the velocity limits.
        result: the solver's result on the compiled levels.
        compiled: every level of the stack at this state (empty ones included).
        obstacle_rows: number of obstacle-avoidance rows compiled.
        sphere_active: per sphere of the active mode, whether it has an obstacle row that is
            active (binding or activated) in the solution.
        random_noise: whether the random-noise task was in the hierarchy.
    """

    dq: np.ndarray
    result: SolveResult
    compiled: CompiledStack
    obstacle_rows: int
    sphere_active: np.ndarray
    random_noise: bool


def mode_obstacles(
    robot: Robot,
    octree: OctreeMap,
    mode: int,
    settings: ControllerSettings,
    center: np.ndarray | None = None,
    radius: float | None = None,
    exclude: list[tuple[np.ndarray, float]] | None = None,
) -> ModeObstacles:
    """Build the obstacle set and proximity query of one mode.

    Args:
        robot: the robot (its sphere set of ``mode``).
        octree: the scene map.
        mode: 1 (whole map at depth 11) or 2 (depth 14 within ``radius`` of ``center``).
        settings: activation distance and pairs per sphere.
        center, radius: the mode-2 region (ignored for mode 1).
        exclude: balls ``(center, radius)``; cells whose centre lies inside one are removed
            (intended contact: the valve handle the tool grasps).
    """
    if mode == 1:
        cells = octree.cells(MODE_DEPTH[1])
    else:
        if center is None or radius is None:
            raise TpqpError("mode 2 needs the intervention waypoint and radius")
        cells = octree.cells(MODE_DEPTH[2], center=center, radius=radius)
    obstacles = ObstacleSet.from_cells(cells, kind=settings.obstacle_model)
    if exclude:
        keep = np.ones(len(obstacles.centers), dtype=bool)
        for ball_center, ball_radius in exclude:
            distance = np.linalg.norm(obstacles.centers - np.asarray(ball_center), axis=1)
            keep &= distance > ball_radius
        obstacles = obstacles.select(keep)
    index = mode - 1
    query = ProximityQuery(
        obstacles,
        activation_distance=settings.activation_distance[index],
        max_per_sphere=settings.max_pairs_per_sphere[index],
    )
    return ModeObstacles(mode, robot.safety_spheres(mode), obstacles, query)


class Controller:
    """The default hierarchy of the paper over one robot and scene, solved by one solver.

    The stack, the obstacle queries and the solver are built once; :meth:`step` only compiles
    and solves.

    Args:
        robot: the robot.
        solver: any :class:`~tpqp.solvers.Solver`.
        modes: per mode (1 and 2), the obstacles from :func:`mode_obstacles`.
        frame: the frame that tracks the reference pose.
        q_posture: nominal configuration of the posture task (its arm joints are used).
        settings: gains and thresholds.
    """

    def __init__(
        self,
        robot: Robot,
        solver: Solver,
        modes: dict[int, ModeObstacles],
        frame: str = "tool",
        q_posture: np.ndarray | None = None,
        settings: ControllerSettings | None = None,
    ) -> None:
        self.robot = robot
        self.solver = solver
        self.settings = settings or ControllerSettings()
        self.frame = frame
        robot.frame_id(frame)  # fail early on an unknown frame
        self.modes = dict(modes)
        s = self.settings
        self.pose = EndEffectorPose(frame, gain=s.pose_gain, name="pose")
        self.obstacle_tasks = {
            mode: ObstacleAvoidance(
                data.spheres,
                data.query,
                gain=s.obstacle_gain,
                measure="center" if s.obstacle_model == "spheres" else "signed",
                name=f"obstacles_mode{mode}",
            )
            for mode, data in self.modes.items()
        }
        self.noise = RandomNoise(
            frame=s.noise_frame or frame,
            rand_min=s.noise_rand_min,
            rand_max=s.noise_rand_max,
            seed=s.noise_seed,
            window=s.noise_window,
            trap_distance=s.noise_trap_distance,
            escape_distance=s.noise_escape_distance,
            hold=s.noise_hold,
            name="random_noise",
        )
        nominal = robot.neutral() if q_posture is None else np.asarray(q_posture, dtype=float)
        limits: list[Task] = [
            JointLimits(robot, buffer=s.joint_limit_buffer, gain=s.joint_limit_gain)
        ]
        self.velocity_mode = _velocity_mode(s.velocity_limits, solver)
        if self.velocity_mode == "level":
            limits.insert(0, VelocityLimits(robot, scale=s.velocity_scale))
        self.stack = TaskStack(
            [
                limits,
                list(self.obstacle_tasks.values()),
                [self.noise],
                [self.pose],
                [Posture(robot, nominal, gain=s.posture_gain, name="posture")],
            ],
            names=list(DEFAULT_LEVELS),
            disabled=("random_noise",),
        )
        self._mode = 0
        self.set_mode(min(self.modes))
        self._velocity_limit = s.velocity_scale * np.asarray(robot.velocity_limit, dtype=float)

    @property
    def mode(self) -> int:
        """The active obstacle mode."""
        return self._mode

    @property
    def level_names(self) -> tuple[str, ...]:
        """Names of the hierarchy levels, highest priority first."""
        return self.stack.level_names

    def set_mode(self, mode: int) -> None:
        """Enable the obstacle task of ``mode`` and disable the others.

        Without avoidance (``ControllerSettings.avoidance`` False) every obstacle task stays
        disabled; the mode still selects the spheres reported in :class:`StepOutput`.
        """
        if mode not in self.obstacle_tasks:
            raise TpqpError(f"mode {mode} has no obstacle task; known: {sorted(self.modes)}")
        for other, task in self.obstacle_tasks.items():
            self.stack.set_enabled(task.name, self.settings.avoidance and other == mode)
        self._mode = mode

    def set_reference(
        self,
        position: np.ndarray,
        quaternion: np.ndarray,
        twist: np.ndarray | None = None,
    ) -> None:
        """Set the pose the tracking frame follows (position, quaternion xyzw, feed-forward)."""
        self.pose.set_target(position, quaternion, twist)

    def update_random_noise(self, t: float, state: RobotState, obstacle_active: bool) -> bool:
        """Feed the trap detector; enable or disable the random-noise task accordingly."""
        if not self.settings.random_noise:
            return False
        enabled = self.noise.update(t, state.frame_position(self.frame), obstacle_active)
        self.stack.set_enabled(self.noise.name, enabled)
        if self.settings.suspend_pose_while_escaping:
            self.stack.set_enabled(self.pose.name, not enabled)
        return enabled

    def step(self, state: RobotState) -> StepOutput:
        """Compile the hierarchy at ``state`` and solve it."""
        compiled = self.stack.compile(state)
        levels: list[Level] = [level for level in compiled.levels if level.m > 0]
        result = self.solver.solve(levels)
        dq = np.asarray(result.dq, dtype=float)
        if not np.all(np.isfinite(dq)):
            dq = np.zeros_like(dq)
        # Uniform scaling into the velocity box: the velocity-limit mode "scale", and a
        # safety net for "level" (a failed solve or round-off).
        ratio = float(np.max(np.abs(dq) / self._velocity_limit))
        if ratio > 1.0:
            dq = dq / ratio
        task = self.obstacle_tasks[self._mode]
        rows = task.last_rows if self.stack.is_enabled(task.name) else None
        n_spheres = len(self.modes[self._mode].spheres.radii)
        sphere_active = np.zeros(n_spheres, dtype=bool)
        obstacle_rows = 0
        if rows is not None:
            obstacle_rows = len(rows.value)
            report = _report_of(result, levels, compiled, DEFAULT_LEVELS.index("obstacles"))
            if report is not None and obstacle_rows:
                start, stop = _rows_of(compiled, DEFAULT_LEVELS.index("obstacles"), task.name)
                active_rows = np.asarray(report.active, dtype=bool)[start:stop]
                sphere_index = np.asarray(rows.pairs.sphere_index, dtype=np.intp)
                sphere_active[sphere_index[active_rows]] = True
        return StepOutput(
            dq=dq,
            result=result,
            compiled=compiled,
            obstacle_rows=obstacle_rows,
            sphere_active=sphere_active,
            random_noise=self.stack.is_enabled(self.noise.name),
        )


def _velocity_mode(setting: str, solver: Solver) -> str:
    if setting == "auto":
        return "scale" if isinstance(solver, RecursiveSolver) else "level"
    if setting not in ("level", "scale"):
        raise TpqpError(f"velocity_limits must be 'auto', 'level' or 'scale', got {setting!r}")
    return setting


def _report_of(result: SolveResult, levels: list[Level], compiled: CompiledStack, index: int):
    """The solver's report of stack level ``index`` (solvers only see non-empty levels)."""
    if compiled.levels[index].m == 0:
        return None
    position = sum(1 for level in compiled.levels[:index] if level.m > 0)
    return result.levels[position] if position < len(result.levels) else None


def _rows_of(compiled: CompiledStack, index: int, task_name: str) -> tuple[int, int]:
    for rows in compiled.rows[index]:
        if rows.task == task_name:
            return rows.start, rows.stop
    return 0, 0


def pose_error(
    state: RobotState, frame: str, position: np.ndarray, rotation: np.ndarray
) -> tuple[float, float]:
    """Position error [m] and orientation error [rad] of ``frame`` to a target pose.

    Args:
        state: the robot state.
        frame: the frame compared.
        position: target position (3,) in the world.
        rotation: target rotation (3, 3) in the world.
    """
    placement = state.frame_placement(frame)
    position_error = float(np.linalg.norm(np.asarray(position) - placement.translation))
    angle_error = float(np.linalg.norm(pin.log3(rotation @ placement.rotation.T)))
    return position_error, angle_error
