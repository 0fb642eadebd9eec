"""The control step: the default task hierarchy of the paper, compiled and solved once per tick.

The hierarchy (highest priority first; :data:`DEFAULT_LEVELS`):

0. ``limits``: velocity limits (box rows on every dof) and joint limits (set-based).
1. ``obstacles``: obstacle avoidance of the active mode (eqs. 6-12). Two tasks live here,
   ``obstacles_mode1`` (mode-1 spheres against the coarse cells of the whole map, 0.96 m on
   the paper's 0.03 m map: depth 11) and ``obstacles_mode2`` (mode-2 spheres against the fine
   cells, 0.12 m: depth 14, within ``intervention_radius`` of the intervention waypoint); the
   depths follow from the map's resolution (:func:`tpqp.octree.mode_depths`). The mode switch
   enables one and disables the other, as the paper switches tasks in the hierarchy.
2. ``random_noise``: the escape task (eqs. 13-15), enabled only while the robot is trapped.
3. ``pose``: the 6-D pose of the tracking frame (the tool).
4. ``posture``: the arm posture (lowest priority: uses what redundancy is left).

Intended contact: in mode 2 the jaw beyond ``end_effector`` is outside the safety spheres (so
the tool can reach the handle), and the mode-2 cells whose centre lies in the valve's
``handle_region`` (a ball around the handle, ``BopLayout.handle_region``, or the
``handle_radius`` ball of a valve the mission declares) are removed from the
mode-2 obstacles of a mission that turns that valve. The same ball is left out of the true
clearance that judges the run (``tpqp.simulation``): touching the handle is the job, not a
collision. The ball (radius about 0.15 m around the middle of the stem) also takes in the
patch of panel face around the stem base, about 0.13 m across; the rest of the panel, the other
valves and the beams stay obstacles.

The base's position limits (the ``limits`` level) are a workspace box around the map
(:func:`workspace_box`): the map's bounds grown by a margin, wherever the map lies.

The controller owns no time: :meth:`Controller.step` maps a state and a reference pose to a
command; the mission loop (:mod:`tpqp.simulation`) advances time and switches modes.

Why one module (about 520 lines): it is the control step. :class:`ControllerSettings`,
the obstacles of each mode, :class:`Controller` and the :class:`StepOutput` it returns are one
interface to the mission loop; the tasks, levels and solvers it composes live in their own
modules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin

from tpqp.activity import KIND_JOINT_LIMIT, KIND_OBSTACLE, row_keys
from tpqp.errors import TaskError, TpqpError
from tpqp.finite import all_finite, is_real, vector_norm
from tpqp.levels import Level
from tpqp.obstacles import ObstacleSet, ProximityQuery
from tpqp.octree import OctreeMap, mode_depths
from tpqp.robot import Robot, RobotState, WorkspaceBox
from tpqp.solvers import RecursiveSolver, Solver, SolveResult
from tpqp.spheres import SphereSet
from tpqp.stack import CompiledStack, TaskStack
from tpqp.step_kernels import (
    joint_limit_keys,
    obstacle_keys,
    unique_keys,
    unique_keys_of_two,
    velocity_ratio,
)
from tpqp.tasks import (
    EndEffectorPose,
    JointLimits,
    ObstacleAvoidance,
    Posture,
    RandomNoise,
    Task,
    TrapDetector,
    VelocityLimits,
)

DEFAULT_LEVELS = ("limits", "obstacles", "random_noise", "pose", "posture")


def workspace_box(
    bounds: tuple[np.ndarray, np.ndarray], margin: float, yaw: tuple[float, float] | None = None
) -> WorkspaceBox:
    """The base's workspace box: the map's bounds grown by ``margin`` on every side.

    Args:
        bounds: (min corner, max corner) of the map [m] (:attr:`OctreeMap.bounds`).
        margin: [m], > 0.
        yaw: yaw range [rad] (default: that of :class:`WorkspaceBox`).

    Raises:
        TpqpError: a non-positive or non-finite margin, or non-finite bounds.
    """
    if not (np.isfinite(margin) and margin > 0):
        raise TpqpError(f"workspace margin must be a positive number of metres, got {margin!r}")
    lower = np.asarray(bounds[0], dtype=float) - margin
    upper = np.asarray(bounds[1], dtype=float) + margin
    if lower.shape != (3,) or upper.shape != (3,) or not np.all(np.isfinite([lower, upper])):
        raise TpqpError(f"workspace box needs finite (3,) bounds, got {bounds!r}")
    box = WorkspaceBox(lower=tuple(lower.tolist()), upper=tuple(upper.tolist()))  # type: ignore[arg-type]
    return box if yaw is None else WorkspaceBox(box.lower, box.upper, yaw)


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
            ``"auto"``: ``"scale"`` for the recursive solver with the paper's activation
            (``RecursiveSolver(activation="paper")``), ``"level"`` for every other solver.
            The paper's rule activates a violated box row as an equality at the bound and
            keeps it, so a lower task that asks for more speed pins that dof at full speed and
            the null space left to the obstacle rows may not be enough to stop
            (docs/solvers.md); scaling is what the vehicle's own controller does with its
            thruster setpoints. The tangent-cone activation releases the box rows that the
            lower levels do not need at their bound, like the HQP; and uniform scaling slows
            every dof when one saturates, which on ``bop_corner`` holds the HQP at the corner
            post (7/11 waypoints) where box rows let it round it (11/11).
        activation_hysteresis: hysteresis band on the activation of the obstacle rows [m]
            (0: none): a (sphere, cell) row active in the previous solution gets its border
            moved out by this much (:class:`~tpqp.tasks.ObstacleAvoidance` ``hysteresis``), so
            it is released only when the solution moves clearly away. Against chatter: the
            activation toggles per second of ``summary.json`` (docs/solvers.md).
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
    activation_hysteresis: float = 0.0

    def __post_init__(self) -> None:
        """Every number-valued setting is a finite number (a string gain is named, not cast)."""
        for item in fields(self):
            default = item.default
            value = getattr(self, item.name)
            if isinstance(default, float) and not (is_real(value) and math.isfinite(value)):
                raise TaskError(
                    f"ControllerSettings.{item.name} must be a finite number, got {value!r}"
                )
            if isinstance(default, bool) and not isinstance(value, bool):
                raise TaskError(
                    f"ControllerSettings.{item.name} must be True or False, got {value!r}"
                )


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
        active_rows: identity keys (:func:`tpqp.activity.row_keys`) of the set-based rows
            (obstacle and joint-limit rows) active in the solution, sorted, ``int64``.
    """

    dq: np.ndarray
    result: SolveResult
    compiled: CompiledStack
    obstacle_rows: int
    sphere_active: np.ndarray
    random_noise: bool
    active_rows: np.ndarray = np.zeros(0, dtype=np.int64)


def mode_obstacles(
    robot: Robot,
    octree: OctreeMap,
    mode: int,
    settings: ControllerSettings,
    center: np.ndarray | None = None,
    radius: float | None = None,
    exclude: list[tuple[np.ndarray, float]] | None = None,
    depth: int | None = None,
) -> ModeObstacles:
    """Build the obstacle set and proximity query of one mode.

    Args:
        robot: the robot (its sphere set of ``mode``).
        octree: the scene map.
        mode: 1 (whole map, coarse cells) or 2 (fine cells within ``radius`` of ``center``).
        settings: activation distance and pairs per sphere.
        center, radius: the mode-2 region (ignored for mode 1).
        exclude: balls ``(center, radius)``; cells whose centre lies inside one are removed
            (intended contact: the valve handle the tool grasps).
        depth: octree depth of the cells; default ``mode_depths(octree.resolution)[mode]``.
    """
    level = mode_depths(octree.resolution)[mode] if depth is None else depth
    if mode == 1:
        cells = octree.cells(level)
    else:
        if center is None or radius is None:
            raise TpqpError("mode 2 needs the intervention waypoint and radius")
        cells = octree.cells(level, center=center, radius=radius)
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
                hysteresis=s.activation_hysteresis,
            )
            for mode, data in self.modes.items()
        }
        self._mode_of = {task.name: mode for mode, task in self.obstacle_tasks.items()}
        self._sphere_counts = {mode: len(data.spheres.radii) for mode, data in self.modes.items()}
        self.noise = RandomNoise(
            frame=s.noise_frame or frame,
            rand_min=s.noise_rand_min,
            rand_max=s.noise_rand_max,
            seed=s.noise_seed,
            name="random_noise",
        )
        self.trap = TrapDetector(
            window=s.noise_window,
            trap_distance=s.noise_trap_distance,
            escape_distance=s.noise_escape_distance,
            hold=s.noise_hold,
            name=self.noise.name,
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
        # the tasks whose active rows have identity keys (tpqp.activity), by name
        self._keyed: dict[str, ObstacleAvoidance | JointLimits] = {
            task.name: task
            for group in self.stack.level_tasks
            for task in group
            if isinstance(task, (ObstacleAvoidance, JointLimits))
        }
        self._mode = 0
        self.set_mode(min(self.modes))
        self._velocity_limit = s.velocity_scale * np.asarray(robot.velocity_limit, dtype=float)
        # the kernel of limit_velocity divides by the limits (numba raises on a zero division)
        self._positive_limit = bool((self._velocity_limit > 0.0).all())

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
            if other != mode:
                task.hold(np.zeros(0, np.intp), np.zeros(0, np.intp))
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
        """Feed the trap detector (:attr:`trap`); enable or disable the random-noise task
        accordingly, and draw its next direction and speed when the detector asks."""
        if not self.settings.random_noise:
            return False
        enabled = self.trap.update(t, state.frame_position(self.frame), obstacle_active)
        if self.trap.redraw_due:
            self.noise.draw()
        self.stack.set_enabled(self.noise.name, enabled)
        if self.settings.suspend_pose_while_escaping:
            self.stack.set_enabled(self.pose.name, not enabled)
        return enabled

    def step(self, state: RobotState) -> StepOutput:
        """Compile the hierarchy at ``state`` and solve it."""
        compiled = self.stack.compile(state)
        levels: list[Level] = [level for level in compiled.levels if level.A.shape[0]]
        result = self.solver.solve(levels)
        dq = self.limit_velocity(result.dq)
        mode = self._mode
        task = self.obstacle_tasks[mode]
        stack = self.stack
        active_keys, on, touched = self._active_keys(compiled, result, task)
        rows = task.last_rows if stack.is_enabled(task.name) else None
        if task.hysteresis > 0.0:
            # the pairs of this mode's active obstacle rows (what decoding their keys gives)
            if on is not None and rows is not None:
                pairs = rows.pairs
                task.hold(
                    np.asarray(pairs.sphere_index, dtype=np.int64)[on],
                    np.asarray(pairs.obstacle_index, dtype=np.int64)[on],
                )
            else:
                task.hold(_NO_INDICES, _NO_INDICES)
        obstacle_rows = 0
        sphere_active: np.ndarray | None = None
        if rows is not None:
            obstacle_rows = len(rows.value)
            if touched is not None:
                sphere_active = touched
        if sphere_active is None:
            sphere_active = np.zeros(self._sphere_counts[mode], dtype=bool)
        return StepOutput(
            dq,
            result,
            compiled,
            obstacle_rows,
            sphere_active,
            stack.is_enabled(self.noise.name),
            active_keys,
        )

    def limit_velocity(self, dq: np.ndarray) -> np.ndarray:
        """The command applied for a solver's ``dq``: zeros if it is not finite, then scaled
        uniformly into the velocity box (the velocity-limit mode ``"scale"``, and a safety net
        for ``"level"``: a failed solve or round-off). The same handling is given to the other
        solver of a ``--compare`` run, so that the two commands compare like with like."""
        command = np.asarray(dq, dtype=float)
        limit = self._velocity_limit
        if self._positive_limit and command.shape == limit.shape:
            # the control step's case: one pass (tpqp.step_kernels), the same numbers
            ratio = velocity_ratio(command, limit)
            if ratio < 0.0:
                return np.zeros_like(command)
        else:
            if not all_finite(command):
                command = np.zeros_like(command)
            ratio = float(np.max(np.abs(command) / limit))
        if ratio > 1.0:
            command = command / ratio
        return command

    def active_row_keys(self, compiled: CompiledStack, result: SolveResult) -> np.ndarray:
        """Identity keys of the set-based rows active in ``result`` (sorted ``int64``).

        Obstacle rows are keyed by (mode, sphere, cell), joint-limit rows by (dof, side), the
        side being the bound the row's velocity ``A dq`` is nearer to (:mod:`tpqp.activity`).
        """
        return self._active_keys(compiled, result, None)[0]

    def _active_keys(
        self, compiled: CompiledStack, result: SolveResult, watched: ObstacleAvoidance | None
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """:meth:`active_row_keys`; the active rows of the obstacle task ``watched`` (a boolean
        mask over its rows; None when none is active or it compiled none); and the spheres of
        ``watched`` that have an active row (None with the mask)."""
        keyed = self._keyed
        dq: np.ndarray | None = None
        parts: list[np.ndarray] = []
        watched_on: np.ndarray | None = None
        watched_spheres: np.ndarray | None = None
        reports = result.levels
        position = 0  # the solver's report of the next non-empty stack level
        for level, ranges in zip(compiled.levels, compiled.rows, strict=True):
            if not level.A.shape[0]:
                continue
            if position >= len(reports):
                break
            report = reports[position]
            position += 1
            active: np.ndarray | None = None
            for task_rows in ranges:
                task = keyed.get(task_rows.task)
                if task is None:
                    continue  # no identity keys: the rows of other tasks are not logged
                start, stop = task_rows.start, task_rows.stop
                if stop <= start:
                    continue
                if active is None:
                    active = np.asarray(report.active, dtype=bool)
                if isinstance(task, ObstacleAvoidance):
                    last_rows = task.last_rows
                    if last_rows is None:
                        continue
                    pairs = last_rows.pairs
                    mode = self._mode_of[task.name]
                    sphere_index = np.asarray(pairs.sphere_index)
                    obstacle_index = np.asarray(pairs.obstacle_index)
                    keys, touched, in_range = obstacle_keys(
                        active,
                        start,
                        stop,
                        KIND_OBSTACLE,
                        mode,
                        sphere_index,
                        obstacle_index,
                        self._sphere_counts[mode],
                    )
                    if not keys.shape[0]:
                        continue
                    on = active[start:stop]
                    if not in_range:  # row_keys names the field out of range
                        keys = row_keys(KIND_OBSTACLE, mode, sphere_index[on], obstacle_index[on])
                    if task is watched:
                        watched_on = on
                        watched_spheres = touched
                elif level.A.shape[1] < _KEYED_DOFS:
                    # the rows are selectors e_i (JointLimits): the dof is the column of the 1
                    if dq is None:
                        dq = np.asarray(result.dq, dtype=float)
                    keys = joint_limit_keys(
                        active,
                        start,
                        stop,
                        KIND_JOINT_LIMIT,
                        level.A,
                        level.lower,
                        level.upper,
                        dq,
                    )
                    if not keys.shape[0]:
                        continue
                else:  # row_keys names the dof out of range
                    if dq is None:
                        dq = np.asarray(result.dq, dtype=float)
                    on = active[start:stop]
                    if not on.any():
                        continue
                    keys = _joint_limit_keys_numpy(level, start, stop, on, dq)
                parts.append(keys)
        if not parts:
            return _NO_KEYS, watched_on, watched_spheres
        if len(parts) == 1:
            keys = unique_keys(parts[0])
        elif len(parts) == 2:
            keys = unique_keys_of_two(parts[0], parts[1])
        else:
            keys = unique_keys(np.concatenate(parts))
        return keys, watched_on, watched_spheres  # sorted, each row once


def _joint_limit_keys_numpy(
    level: Level, start: int, stop: int, on: np.ndarray, dq: np.ndarray
) -> np.ndarray:
    """:func:`tpqp.step_kernels.joint_limit_keys` in numpy, through :func:`row_keys` (which
    checks the fields)."""
    rows = slice(start, stop)
    value = level.A[rows] @ dq
    with np.errstate(invalid="ignore"):
        upper = np.abs(value - level.upper[rows]) < np.abs(value - level.lower[rows])
    dof = np.argmax(level.A[rows] != 0.0, axis=1)
    return row_keys(KIND_JOINT_LIMIT, 0, dof[on], upper[on].astype(int))


_KEYED_DOFS = 1 << 16  # a key's dof field holds 16 bits
_NO_INDICES = np.zeros(0, dtype=np.int64)
_NO_INDICES.setflags(write=False)
_NO_KEYS = np.zeros(0, dtype=np.int64)
_NO_KEYS.setflags(write=False)


def _velocity_mode(setting: str, solver: Solver) -> str:
    if setting == "auto":
        paper = isinstance(solver, RecursiveSolver) and solver.activation == "paper"
        return "scale" if paper else "level"
    if setting not in ("level", "scale"):
        raise TpqpError(f"velocity_limits must be 'auto', 'level' or 'scale', got {setting!r}")
    return setting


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
    position_error = vector_norm(np.asarray(position) - placement.translation)
    angle_error = vector_norm(pin.log3(rotation @ placement.rotation.T))
    return position_error, angle_error
