"""Random-noise task that shakes a trapped robot out of a local minimum (Simoni et al.,
eqs. 13-15), and the trap detector that decides when it is in the hierarchy.

Task (1 row), with a random unit direction :math:`\\eta` and a random speed:

.. math::

    \\tilde\\sigma_{RN} = r, \\quad r \\sim U[r_{min}, r_{max}], \\qquad
    J_{RN} = \\frac{\\eta^T}{\\|\\eta\\|} J^{ee}_{pos}(q),

so that, when the level is satisfied, the end effector moves at :math:`K r` (m/s, default
:math:`K = 1`) along :math:`\\eta`. :class:`RandomNoise` is a task like the others: it holds
the current draw :math:`(\\eta, r)` and its seeded generator, and :meth:`RandomNoise.draw`
makes the next one.

:class:`TrapDetector` is the state machine that decides when the task is enabled; whoever
steps the control loop owns one (:class:`tpqp.controller.Controller`), feeds it through
:meth:`TrapDetector.update`, enables the task when it says so and redraws when
:attr:`TrapDetector.redraw_due`. The detector keeps the last ``window`` seconds of samples
``(t, end-effector position, obstacle task active)`` and

* **enables** the noise when the window is full, the obstacle task was active for at least
  ``active_fraction`` of it (time-weighted, each sample's flag covers the interval since the
  previous sample), and the end effector's net displacement over the window is below
  ``trap_distance`` (net, not path length: a robot oscillating in a local minimum travels a
  long path but goes nowhere);
* while enabled, asks for a new draw every ``hold`` seconds (and one when it enables);
* **disables** it when the robot is free: the end effector moved ``escape_distance`` (default:
  ``trap_distance``) away from where the noise was enabled, or the obstacle task has been
  inactive for ``release_time`` seconds. The history is then cleared, so a new trap needs a
  full window of evidence.

All random numbers come from one ``numpy.random.Generator`` seeded with ``seed``: the same seed
and the same draws give the same sequence. :meth:`RandomNoise.reset` restarts the generator,
:meth:`TrapDetector.reset` the detector; :attr:`TrapDetector.state` returns an immutable
snapshot.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tpqp.errors import TaskError
from tpqp.finite import all_finite, vector_norm
from tpqp.tasks.base import FloatArray, StateLike, Task

_SPAN_TOLERANCE = 1e-9  # [s] slack on "the window is full" against float accumulation


@dataclass(frozen=True)
class TrapDetectorState:
    """Snapshot of the trap detector.

    Attributes:
        enabled: Whether the noise task should be in the hierarchy.
        redraws: Number of draws the detector asked for since its last reset.
        drawn_at: Time of the last draw it asked for, or ``None``.
        enabled_at: Time the noise was last enabled, or ``None``.
        enabled_position: End-effector position when it was enabled, or ``None``.
        inactive_since: Start of the current obstacle-inactive stretch, or ``None``.
        window_span: Time covered by the history (s).
        active_fraction: Time-weighted fraction of the history with the obstacle task active.
        displacement: Net end-effector displacement over the history (m).
    """

    enabled: bool
    redraws: int
    drawn_at: float | None
    enabled_at: float | None
    enabled_position: FloatArray | None
    inactive_since: float | None
    window_span: float
    active_fraction: float
    displacement: float


def _positive(value: float, what: str, owner: str, allow_zero: bool = False) -> float:
    number = float(value)
    if not math.isfinite(number) or number < 0.0 or (number == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise TaskError(f"{owner}: {what} must be finite and {bound}, got {value!r}")
    return number


class TrapDetector:
    """Decides from the end effector's motion and the obstacle task's activity whether the
    robot is trapped, i.e. whether the random-noise task belongs in the hierarchy.

    Args:
        window: Length of the detector's history (s), default 5.
        trap_distance: Net displacement (m) over the window below which the robot counts as
            trapped, default 0.3.
        escape_distance: Displacement (m) from where the noise started beyond which the robot
            counts as free; default ``trap_distance``. A deep concave trap needs more than the
            trap threshold: the robot must leave the basin of the local minimum.
        active_fraction: Fraction of the window the obstacle task must have been active,
            in (0, 1], default 0.8.
        hold: Time (s) a draw is kept before the next one, default 2.
        release_time: Time (s) of continuous obstacle inactivity after which the robot counts
            as free, default 1.
        name: Name of the task it drives (named in error messages).

    Raises:
        TaskError: A parameter out of range (the message names it).
    """

    def __init__(
        self,
        window: float = 5.0,
        trap_distance: float = 0.3,
        escape_distance: float | None = None,
        active_fraction: float = 0.8,
        hold: float = 2.0,
        release_time: float = 1.0,
        name: str = "random_noise",
    ) -> None:
        self._name = name
        owner = f"trap detector of task '{name}'"
        self._window = _positive(window, "window", owner)
        self._trap_distance = _positive(trap_distance, "trap_distance", owner)
        self._escape_distance = (
            self._trap_distance
            if escape_distance is None
            else _positive(escape_distance, "escape_distance", owner)
        )
        fraction = float(active_fraction)
        if not 0.0 < fraction <= 1.0:
            raise TaskError(f"{owner}: active_fraction must be in (0, 1], got {fraction}")
        self._active_fraction = fraction
        self._hold = _positive(hold, "hold", owner)
        self._release_time = _positive(release_time, "release_time", owner)
        self._history: deque[tuple[float, FloatArray, float]] = deque()
        self._active_time = 0.0
        self._enabled = False
        self._redraw_due = False
        self._redraws = 0
        self._drawn_at: float | None = None
        self._enabled_at: float | None = None
        self._enabled_position: FloatArray | None = None
        self._inactive_since: float | None = None

    @property
    def parameters(self) -> dict[str, float]:
        """The detector's parameters, by name."""
        return {
            "window": self._window,
            "trap_distance": self._trap_distance,
            "escape_distance": self._escape_distance,
            "active_fraction": self._active_fraction,
            "hold": self._hold,
            "release_time": self._release_time,
        }

    def reset(self) -> None:
        """Clear the detector: disabled, no history."""
        self._history.clear()
        self._active_time = 0.0
        self._enabled = False
        self._redraw_due = False
        self._redraws = 0
        self._drawn_at = None
        self._enabled_at = None
        self._enabled_position = None
        self._inactive_since = None

    @property
    def enabled(self) -> bool:
        """What the last :meth:`update` decided."""
        return self._enabled

    @property
    def redraw_due(self) -> bool:
        """Whether the last :meth:`update` asks for a new draw of the noise (it enabled the
        noise, or the current draw has been held for ``hold`` seconds)."""
        return self._redraw_due

    @property
    def state(self) -> TrapDetectorState:
        """Immutable snapshot of the detector."""
        span, fraction, displacement = self._window_statistics()
        return TrapDetectorState(
            enabled=self._enabled,
            redraws=self._redraws,
            drawn_at=self._drawn_at,
            enabled_at=self._enabled_at,
            enabled_position=None
            if self._enabled_position is None
            else self._enabled_position.copy(),
            inactive_since=self._inactive_since,
            window_span=span,
            active_fraction=fraction,
            displacement=displacement,
        )

    def _window_statistics(self) -> tuple[float, float, float]:
        if not self._history:
            return 0.0, 0.0, 0.0
        first_time, first_position, _ = self._history[0]
        last_time, last_position, _ = self._history[-1]
        span = last_time - first_time
        fraction = self._active_time / span if span > 0.0 else 0.0
        displacement = vector_norm(last_position - first_position)
        return span, fraction, displacement

    def _ask_draw(self, time: float) -> None:
        self._redraw_due = True
        self._redraws += 1
        self._drawn_at = time

    def update(self, t: float, ee_position: ArrayLike, obstacle_active: bool) -> bool:
        """Feed one sample and return whether the noise is enabled (:attr:`redraw_due` then
        says whether to draw anew).

        Args:
            t: Time (s), non-decreasing between calls.
            ee_position: End-effector position (world, m), 3 numbers.
            obstacle_active: Whether the obstacle-avoidance task had rows at this step.

        Returns:
            ``True`` when the noise task should be in the hierarchy.

        Raises:
            TaskError: Time going backwards, NaN time or position.
        """
        time = float(t)
        position = np.array(ee_position, dtype=float).reshape(-1)
        if not math.isfinite(time) or position.shape != (3,) or not all_finite(position):
            raise TaskError(
                f"trap detector of task '{self._name}': update needs a finite time and 3 "
                f"finite coordinates, got t={t!r}, position={position.tolist()}"
            )
        if self._history and time < self._history[-1][0]:
            raise TaskError(
                f"trap detector of task '{self._name}': time went backwards "
                f"({time} < {self._history[-1][0]})"
            )
        self._redraw_due = False
        active = bool(obstacle_active)
        self._push(time, position, active)
        if active:
            self._inactive_since = None
        elif self._inactive_since is None:
            self._inactive_since = time

        if not self._enabled:
            span, fraction, displacement = self._window_statistics()
            trapped = (
                span >= self._window - _SPAN_TOLERANCE
                and fraction >= self._active_fraction
                and displacement < self._trap_distance
            )
            if trapped:
                self._enabled = True
                self._enabled_at = time
                self._enabled_position = position
                self._ask_draw(time)
            return self._enabled

        assert self._enabled_position is not None and self._drawn_at is not None
        moved_away = vector_norm(position - self._enabled_position) >= self._escape_distance
        obstacle_clear = (
            self._inactive_since is not None
            and time - self._inactive_since >= self._release_time - _SPAN_TOLERANCE
        )
        if moved_away or obstacle_clear:
            self._enabled = False
            self._history.clear()
            self._active_time = 0.0
            self._push(time, position, active)
        elif time - self._drawn_at >= self._hold - _SPAN_TOLERANCE:
            self._ask_draw(time)
        return self._enabled

    def _push(self, time: float, position: FloatArray, active: bool) -> None:
        """Append a sample and drop those older than needed to cover ``window``."""
        credit = 0.0
        if self._history:
            credit = (time - self._history[-1][0]) if active else 0.0
        self._history.append((time, position, credit))
        self._active_time += credit
        # keep the oldest sample such that the history still spans at least `window`
        while len(self._history) >= 2 and time - self._history[1][0] >= self._window:
            self._history.popleft()
            self._active_time -= self._history[0][2]  # its interval now precedes the window
        if len(self._history) == 1:
            self._active_time = 0.0


class RandomNoise(Task):
    """Random end-effector velocity along a random direction (the escape task).

    It is enabled and redrawn by its owner, on the word of a :class:`TrapDetector`.

    Args:
        frame: Frame whose position Jacobian is used (default ``"end_effector"``).
        rand_min: Smallest random task error :math:`r_{min}` (m/s), default 0.3.
        rand_max: Largest random task error :math:`r_{max}` (m/s), default 0.6.
        seed: Seed of the random generator (default 0; same seed, same sequence).
        gain: Multiplies :math:`r` in the level (default 1: the speed is :math:`r`).
        name: Task name.

    Raises:
        TaskError: A parameter out of range (the message names it).
    """

    def __init__(
        self,
        frame: str = "end_effector",
        rand_min: float = 0.3,
        rand_max: float = 0.6,
        seed: int | None = 0,
        gain: float = 1.0,
        name: str = "random_noise",
    ) -> None:
        super().__init__(name, gain)
        owner = f"task '{name}'"
        self._frame = frame
        self._rand_min = _positive(rand_min, "rand_min", owner, allow_zero=True)
        self._rand_max = _positive(rand_max, "rand_max", owner)
        if self._rand_min > self._rand_max:
            raise TaskError(f"{owner}: rand_min {rand_min} > rand_max {rand_max}")
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._direction = np.array([1.0, 0.0, 0.0])
        self._speed = self._rand_min
        self._draws = 0
        self.reset()

    @property
    def frame(self) -> str:
        """Frame whose position Jacobian the row uses."""
        return self._frame

    @property
    def parameters(self) -> dict[str, float | int | None]:
        """The draw parameters, by name."""
        return {"rand_min": self._rand_min, "rand_max": self._rand_max, "seed": self._seed}

    def reset(self, seed: int | None = None) -> None:
        """Reseed the generator and make the first draw.

        Args:
            seed: New seed; ``None`` reuses the seed given at construction.
        """
        if seed is not None:
            self._seed = seed
        self._rng = np.random.default_rng(self._seed)
        self._draws = 0
        self.draw()

    def draw(self) -> None:
        """Draw a new direction :math:`\\eta` (uniform on the sphere) and speed :math:`r`."""
        direction = self._rng.standard_normal(3)
        while np.linalg.norm(direction) < 1e-9:  # probability zero, but never divide by ~0
            direction = self._rng.standard_normal(3)
        self._direction = direction / np.linalg.norm(direction)
        self._speed = float(self._rng.uniform(self._rand_min, self._rand_max))
        self._draws += 1

    @property
    def draws(self) -> int:
        """Number of draws made since the last reset (the first is made by the reset)."""
        return self._draws

    @property
    def direction(self) -> FloatArray:
        """Current unit direction (a copy)."""
        return self._direction.copy()

    @property
    def speed(self) -> float:
        """Current random task error :math:`r` (m/s)."""
        return self._speed

    def compute_error(self, state: StateLike) -> FloatArray:
        """The random speed :math:`r` as a ``(1,)`` array (m/s)."""
        return np.array([self._speed])

    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """:math:`\\eta^T J^{ee}_{pos}` as a ``(1, nv)`` array."""
        jacobian = np.asarray(state.frame_position_jacobian(self._frame), dtype=float)
        return (self._direction @ jacobian)[np.newaxis, :]
