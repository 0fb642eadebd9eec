"""The task hierarchy: ordered priority levels of tasks, with enable/disable by task name.

A :class:`TaskStack` compiles its enabled tasks, level by level, into the
:class:`~tpqp.levels.Level` list both solvers consume (level 0 has the highest priority). The
rows of the tasks sharing a level are stacked in the order the tasks were given.

Intended default order (the mission integrator builds it; names are suggestions):

0. ``velocity_limits`` (:class:`~tpqp.tasks.velocity_limits.VelocityLimits`) and
   ``joint_limits`` (:class:`~tpqp.tasks.joint_limits.JointLimits`): safety of the machine;
1. ``obstacles_mode1`` / ``obstacles_mode2``
   (:class:`~tpqp.tasks.obstacle_avoidance.ObstacleAvoidance`, one per mode, exactly one
   enabled: the paper switches modes by switching tasks);
2. ``random_noise`` (:class:`~tpqp.tasks.random_noise.RandomNoise`), disabled until its trap
   detector fires;
3. ``ee_pose`` (:class:`~tpqp.tasks.end_effector.EndEffectorPose`);
4. ``vehicle_yaw`` / ``posture`` (:class:`~tpqp.tasks.vehicle.VehicleYaw`,
   :class:`~tpqp.tasks.posture.Posture`).

Empty levels: :meth:`TaskStack.levels` returns only levels with at least one row (each
:class:`Level` carries its level name, so reports can tell which priorities were present);
:meth:`TaskStack.compile` returns every level, empty ones included, with the row ranges of each
task, for logging.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import NamedTuple

from tpqp.errors import TaskError
from tpqp.levels import Level
from tpqp.tasks.base import StateLike, Task


class TaskRows(NamedTuple):
    """Rows ``start:stop`` of a compiled level that came from task ``task``."""

    task: str
    start: int
    stop: int


class CompiledStack(NamedTuple):
    """Every level of a stack at one state, empty levels included.

    Attributes:
        levels: One :class:`Level` per stack level, in priority order.
        names: Level names (equal to ``level.name``).
        rows: Per level, the row ranges of its enabled tasks (disabled tasks are absent).
    """

    levels: tuple[Level, ...]
    names: tuple[str, ...]
    rows: tuple[tuple[TaskRows, ...], ...]

    def nonempty(self) -> list[Level]:
        """The levels with at least one row, in priority order."""
        return [level for level in self.levels if level.m > 0]


class TaskStack:
    """Ordered priority levels of tasks; every task starts enabled unless listed in ``disabled``.

    Args:
        levels: Priority levels, highest first; each a non-empty sequence of tasks.
        names: One name per level (default ``"level0"``, ``"level1"``, ...).
        disabled: Names of tasks that start disabled (e.g. ``("random_noise",)``).

    Raises:
        TaskError: No levels, an empty level, a non-task entry, duplicate task or level names,
            a wrong number of level names, or an unknown name in ``disabled``.
    """

    def __init__(
        self,
        levels: Sequence[Sequence[Task]],
        names: Sequence[str] | None = None,
        disabled: Iterable[str] = (),
    ) -> None:
        level_tasks = tuple(tuple(level) for level in levels)
        if not level_tasks:
            raise TaskError("a task stack needs at least one level")
        if names is None:
            names = [f"level{index}" for index in range(len(level_tasks))]
        level_names = tuple(names)
        if len(level_names) != len(level_tasks):
            raise TaskError(
                f"task stack: {len(level_names)} level names for {len(level_tasks)} levels"
            )
        if len(set(level_names)) != len(level_names):
            raise TaskError(f"task stack: duplicate level names in {list(level_names)}")
        tasks: dict[str, Task] = {}
        for level_name, tasks_of_level in zip(level_names, level_tasks, strict=True):
            if not tasks_of_level:
                raise TaskError(f"task stack: level {level_name!r} has no tasks")
            for task in tasks_of_level:
                if not isinstance(task, Task):
                    raise TaskError(
                        f"task stack: level {level_name!r} holds a {type(task).__name__}, "
                        "not a Task"
                    )
                if task.name in tasks:
                    raise TaskError(f"task stack: two tasks are named {task.name!r}")
                tasks[task.name] = task
        self._level_tasks = level_tasks
        self._level_names = level_names
        self._tasks = MappingProxyType(tasks)
        self._level_of = {
            task.name: index for index, group in enumerate(level_tasks) for task in group
        }
        self._enabled = dict.fromkeys(tasks, True)
        self._task_rows_cache: dict[tuple[str, int, int], TaskRows] = {}
        self._single_rows_cache: dict[tuple[str, int], tuple[TaskRows, ...]] = {}
        # per level, its enabled tasks; rebuilt by the next compile after an enable/disable
        self._plan: tuple[tuple[str, tuple[Task, ...]], ...] | None = None
        for name in disabled:
            self.disable(name)

    # -- structure ------------------------------------------------------------------------------
    @property
    def tasks(self) -> Mapping[str, Task]:
        """Read-only mapping from task name to task."""
        return self._tasks

    @property
    def level_names(self) -> tuple[str, ...]:
        """Names of all levels, in priority order."""
        return self._level_names

    @property
    def level_tasks(self) -> tuple[tuple[Task, ...], ...]:
        """The tasks of each level, in priority order."""
        return self._level_tasks

    def level_of(self, task_name: str) -> int:
        """Index of the level holding ``task_name``."""
        self._check_name(task_name)
        return self._level_of[task_name]

    def __len__(self) -> int:
        return len(self._level_tasks)

    # -- enable / disable ---------------------------------------------------------------------
    def _check_name(self, task_name: str) -> None:
        if task_name not in self._tasks:
            raise TaskError(
                f"task stack: no task named {task_name!r}; tasks are {list(self._tasks)}"
            )

    def enable(self, task_name: str) -> None:
        """Put ``task_name`` back into its level."""
        self.set_enabled(task_name, True)

    def disable(self, task_name: str) -> None:
        """Remove ``task_name`` from its level (it keeps its place for re-enabling)."""
        self.set_enabled(task_name, False)

    def set_enabled(self, task_name: str, enabled: bool) -> None:
        """Enable or disable ``task_name``.

        Raises:
            TaskError: Unknown task name.
        """
        self._check_name(task_name)
        enabled = bool(enabled)
        if self._enabled[task_name] != enabled:
            self._enabled[task_name] = enabled
            self._plan = None

    def is_enabled(self, task_name: str) -> bool:
        """Whether ``task_name`` is currently enabled."""
        self._check_name(task_name)
        return self._enabled[task_name]

    @property
    def enabled_tasks(self) -> tuple[str, ...]:
        """Names of the enabled tasks, in priority order."""
        return tuple(
            task.name for group in self._level_tasks for task in group if self._enabled[task.name]
        )

    # -- compile --------------------------------------------------------------------------------
    def compile(self, state: StateLike) -> CompiledStack:
        """Compile every level at ``state`` (empty levels included), with row provenance.

        Raises:
            TaskError: A task produced NaN/inf rows (the message names it) or a wrong width.
        """
        nv = state.robot.nv
        plan = self._plan
        if plan is None:
            plan = self._plan = tuple(
                (level_name, tuple(task for task in group if self._enabled[task.name]))
                for level_name, group in zip(self._level_names, self._level_tasks, strict=True)
            )
        levels: list[Level] = []
        rows: list[tuple[TaskRows, ...]] = []
        for level_name, group in plan:
            if not group:
                levels.append(Level.empty(nv, level_name))
                rows.append(())
                continue
            if len(group) == 1:
                # the usual level: one enabled task
                task = group[0]
                part = task.compile(state)
                shape = part.A.shape
                if shape[1] != nv:
                    self._raise_width(task, part, level_name, nv)
                rows.append(self._single_task_rows(task.name, shape[0]))
                # a task named after its level: its level as it is; else the same rows renamed
                levels.append(part if part.name == level_name else part.renamed(level_name))
                continue
            parts = [task.compile(state) for task in group]
            ranges: list[TaskRows] = []
            start = 0
            for task, part in zip(group, parts, strict=True):
                if part.A.shape[1] != nv:
                    self._raise_width(task, part, level_name, nv)
                stop = start + part.A.shape[0]
                ranges.append(self._task_rows(task.name, start, stop))
                start = stop
            # rows come only from the parts that have some: stacking the others adds nothing
            filled = [part for part in parts if part.A.shape[0]]
            if len(filled) == 1:
                level = filled[0].renamed(level_name)
            elif not filled:
                level = Level.empty(nv, level_name)
            else:
                # the parts are validated Levels of the same width: stack them without re-checks
                level = Level._stack_valid(filled, level_name)
            levels.append(level)
            rows.append(tuple(ranges))
        return CompiledStack(tuple(levels), self._level_names, tuple(rows))

    @staticmethod
    def _raise_width(task: Task, part: Level, level_name: str, nv: int) -> None:
        raise TaskError(
            f"task '{task.name}' in level {level_name!r} compiled {part.n} columns, "
            f"the robot has nv = {nv}"
        )

    def _single_task_rows(self, task_name: str, stop: int) -> tuple[TaskRows, ...]:
        """``(TaskRows(task_name, 0, stop),)``, shared between compiles (it is immutable)."""
        key = (task_name, stop)
        ranges = self._single_rows_cache.get(key)
        if ranges is None:
            ranges = self._single_rows_cache[key] = (self._task_rows(task_name, 0, stop),)
        return ranges

    def _task_rows(self, task_name: str, start: int, stop: int) -> TaskRows:
        """``TaskRows(task_name, start, stop)``, shared between compiles (it is immutable)."""
        key = (task_name, start, stop)
        task_rows = self._task_rows_cache.get(key)
        if task_rows is None:
            task_rows = self._task_rows_cache[key] = TaskRows(task_name, start, stop)
        return task_rows

    def levels(self, state: StateLike) -> list[Level]:
        """The non-empty levels at ``state``, in priority order (each named after its level)."""
        return self.compile(state).nonempty()

    def __repr__(self) -> str:
        parts = []
        for level_name, group in zip(self._level_names, self._level_tasks, strict=True):
            members = ", ".join(
                task.name if self._enabled[task.name] else f"({task.name})" for task in group
            )
            parts.append(f"{level_name}: [{members}]")
        return "TaskStack(" + "; ".join(parts) + ")"
