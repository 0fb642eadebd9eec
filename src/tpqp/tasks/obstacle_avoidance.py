"""Obstacle avoidance between safety spheres and obstacles (Simoni et al., eqs. 6-12).

For the :math:`i`-th obstacle (a tolerance sphere of radius :math:`\\rho` at :math:`p_O`) and
the :math:`j`-th safety sphere (radius :math:`\\varrho` at :math:`p_S(q)`), the task value is

.. math::

    \\sigma^{ij} = \\|p_S - p_O\\| \\in [\\rho + \\varrho, \\infty), \\qquad
    J^{ij} = -\\frac{(p_O - p_S)^T}{\\sigma^{ij}} J^j_{pos}(q) = n^T J^j_{pos}(q),

with :math:`n = (p_S - p_O)/\\sigma` the unit normal from the obstacle to the sphere. The pairs
returned by the proximity query (those within its activation distance, a few nearest per
sphere) are stacked into one vector task (eqs. 9-11), each row a velocity damper

.. math::

    K\\,(\\rho + \\varrho - \\sigma^{ij}) \\le J^{ij}\\dot q \\le +\\infty,

which allows approaching at a rate that vanishes on the border and pushes the sphere out
(positive lower bound) when it penetrates. The activation buffer is the query's activation
distance, so every returned pair is a row. With ``measure="signed"`` (exact obstacle shapes
such as boxes) the value is the signed sphere-obstacle distance with valid set
:math:`[0, \\infty)`; its derivative is again :math:`n^T J^j_{pos}` (the query's normal is
the gradient of the signed distance).

The query reports ``threshold = center_distance - distance`` for every obstacle kind, so the
lower bound :math:`K(\\text{border} - \\sigma) = -K d` is the same number in both measures; the
measure changes only the values and borders recorded in :attr:`ObstacleAvoidance.last_rows`. For
exact boxes the row is the derivative of the signed distance, not of the centre distance, so use
``measure="signed"`` there to keep the record consistent with the rows.

The paper switches between the mode-1 and mode-2 sphere and obstacle sets by switching tasks in
the hierarchy: build one :class:`ObstacleAvoidance` per mode and enable/disable them in the
:class:`~tpqp.stack.TaskStack`.
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple, Protocol

import numpy as np

from tpqp.errors import TaskError
from tpqp.levels import MAX_MAGNITUDE, Level
from tpqp.proximity import Proximity, ProximityQuery, _empty_proximity
from tpqp.spheres import SphereSet
from tpqp.tasks.base import (
    FloatArray,
    SetBasedTask,
    SphereSetLike,
    StateLike,
    check_finite,
)
from tpqp.tasks.obstacle_kernels import (
    BAD_SPHERE_INDEX,
    ROWS_FINITE,
    obstacle_rows,
    obstacle_step,
)


class ProximityLike(Protocol):
    """Sphere-obstacle pairs (see :class:`tpqp.proximity.Proximity`), arrays over ``p`` pairs."""

    @property
    def sphere_index(self) -> np.ndarray: ...

    @property
    def obstacle_index(self) -> np.ndarray: ...

    @property
    def distance(self) -> FloatArray: ...

    @property
    def center_distance(self) -> FloatArray: ...

    @property
    def normal(self) -> FloatArray: ...

    @property
    def threshold(self) -> FloatArray: ...


class ProximityQueryLike(Protocol):
    """Anything with the :meth:`tpqp.proximity.ProximityQuery.query` signature."""

    def query(self, sphere_centers: FloatArray, sphere_radii: FloatArray) -> ProximityLike: ...


class ObstacleRows(NamedTuple):
    """The numbers behind the rows of one compile (row ``r`` is pair ``r``).

    Attributes:
        pairs: The proximity pairs the rows came from (``sphere_index``, ``obstacle_index``...).
        value: Task values :math:`\\sigma` ``(p,)`` (m).
        border: Lower borders of the valid set ``(p,)`` (m).
    """

    pairs: ProximityLike
    value: FloatArray
    border: FloatArray


class ObstacleAvoidance(SetBasedTask):
    """Set-based obstacle avoidance, one scalar row per (obstacle, safety sphere) pair.

    Args:
        spheres: The safety spheres wrapping the robot (one mode's :class:`SphereSet`).
        query: Proximity query over one obstacle set (``query(centers, radii)``).
        gain: Damper gain :math:`K` (1/s), :math:`K\\Delta t \\le 1` recommended.
        measure: ``"center"`` (paper, tolerance spheres: :math:`\\sigma` = center distance,
            border :math:`\\rho + \\varrho`) or ``"signed"`` (signed distance, border 0).
        name: Task name (e.g. ``"obstacles_mode1"``).
        hysteresis: Activation hysteresis band :math:`h` (m, >= 0; 0 = none). The rows of the
            pairs given to :meth:`hold` (those active in the previous solution) use the border
            :math:`b + h`, i.e. :math:`K(b + h - \\sigma) \\le J\\dot q`: a row that was
            active is released only once the solution moves away faster than :math:`K h`
            above the damper rate that activated it (a Schmitt trigger on the activation),
            which stops a row from switching on and off from one step to the next.

    Raises:
        TaskError: Bad gain or unknown ``measure``; at compile time NaN/inf in the pairs.
    """

    def __init__(
        self,
        spheres: SphereSetLike,
        query: ProximityQueryLike,
        gain: float = 1.0,
        measure: Literal["center", "signed"] = "center",
        name: str = "obstacle_avoidance",
        hysteresis: float = 0.0,
    ) -> None:
        super().__init__(name, gain, 0.0)
        if measure not in ("center", "signed"):
            raise TaskError(f"task '{name}': measure must be 'center' or 'signed', got {measure!r}")
        band = float(hysteresis)
        if not np.isfinite(band) or band < 0.0:
            raise TaskError(
                f"task '{name}': hysteresis must be finite and >= 0, got {hysteresis!r}"
            )
        self._hysteresis = band
        self._held = _NO_KEYS
        radii = np.array(spheres.radii, dtype=float).reshape(-1)
        radii.setflags(write=False)
        self._spheres = spheres
        self._radii = radii
        self._query = query
        self._measure = measure
        self._last_rows: ObstacleRows | None = None
        # the constant arguments of the one-call compile (set by the first compile; () if none)
        self._scan: tuple[Any, ...] | None = None

    @property
    def spheres(self) -> SphereSetLike:
        """The safety spheres."""
        return self._spheres

    @property
    def query(self) -> ProximityQueryLike:
        """The proximity query."""
        return self._query

    @property
    def measure(self) -> str:
        """``"center"`` or ``"signed"``."""
        return self._measure

    @property
    def last_rows(self) -> ObstacleRows | None:
        """What the last :meth:`compile` produced (pairs, values, borders), or ``None``.

        This is a record for logging; it is replaced, never mutated, by each compile.
        """
        return self._last_rows

    @property
    def hysteresis(self) -> float:
        """Activation hysteresis band :math:`h` (m)."""
        return self._hysteresis

    def hold(self, sphere_index: np.ndarray, obstacle_index: np.ndarray) -> None:
        """The (sphere, obstacle) pairs whose rows were active: the next compiles give them the
        border ``b + hysteresis`` (no effect with ``hysteresis == 0``). Replaces the previous
        set; empty arrays release every pair."""
        if len(sphere_index) == 0 and len(obstacle_index) == 0:
            self._held = _NO_KEYS  # what the controller passes on every mode switch
            return
        self._held = np.unique(_pair_keys(sphere_index, obstacle_index))

    # -- the pairs ---------------------------------------------------------------------------
    def pairs(self, state: StateLike) -> ProximityLike:
        """Query the sphere-obstacle pairs within the activation distance at ``state``."""
        centers = np.asarray(state.sphere_centers(self._spheres), dtype=float)
        return self._query.query(centers, self._radii)

    def _value_and_border(self, pairs: ProximityLike) -> tuple[FloatArray, FloatArray]:
        if self._measure == "center":
            value = np.asarray(pairs.center_distance, dtype=float)
            border = np.asarray(pairs.threshold, dtype=float)
        else:
            value = np.asarray(pairs.distance, dtype=float)
            border = np.zeros(value.shape)
        check_finite(value, self._name, "sphere-obstacle distances")
        check_finite(border, self._name, "sphere-obstacle thresholds")
        return value, border

    def jacobian_from_pairs(self, state: StateLike, pairs: ProximityLike) -> FloatArray:
        """Rows :math:`n_r^T J^{j_r}_{pos}` ``(p, nv)`` of the given pairs."""
        sphere_index = np.asarray(pairs.sphere_index, dtype=np.intp)
        if sphere_index.size == 0:
            return np.zeros((0, state.robot.nv))
        normal = check_finite(np.asarray(pairs.normal, dtype=float), self._name, "normals")
        sphere_jacobians = np.asarray(state.sphere_jacobians(self._spheres), dtype=float)
        return np.einsum("pi,piv->pv", normal, sphere_jacobians[sphere_index])

    def compile_from_pairs(self, state: StateLike, pairs: ProximityLike) -> Level:
        """Velocity-damper rows of the given pairs (all of them), in pair order.

        Args:
            state: Robot state at which the pairs were queried.
            pairs: Output of :meth:`pairs` (or of the query) at ``state``.

        Returns:
            Level with rows :math:`K(b - \\sigma) \\le n^T J_{pos}\\dot q \\le \\infty`,
            :math:`b` the border.
        """
        return self._rows(state, pairs)[0]

    def _rows(
        self, state: StateLike, pairs: ProximityLike, sphere_jacobians: FloatArray | None = None
    ) -> tuple[Level, ObstacleRows]:
        """The level of ``pairs`` and its record; ``sphere_jacobians`` (k, 3, nv) of the state
        when the caller has them already (:meth:`compile`)."""
        if self._measure == "center":
            value = np.ascontiguousarray(pairs.center_distance, dtype=np.float64)
            border = np.ascontiguousarray(pairs.threshold, dtype=np.float64)
        else:
            value = np.ascontiguousarray(pairs.distance, dtype=np.float64)
            border = np.zeros(value.shape)
        if value.size == 0:
            if border.size:
                self._value_and_border(pairs)  # names NaN/inf in malformed empty answers
            return Level.empty(state.robot.nv, self._name), ObstacleRows(pairs, value, border)
        normal = np.ascontiguousarray(pairs.normal, dtype=np.float64)
        sphere_index = np.ascontiguousarray(pairs.sphere_index, dtype=np.int64)
        if normal.shape != (value.size, 3) or sphere_index.shape != value.shape:
            raise TaskError(
                f"task '{self._name}': {value.size} pairs with normals of shape {normal.shape} "
                f"and sphere indices of shape {sphere_index.shape}"
            )
        if sphere_jacobians is None:
            sphere_jacobians = state.sphere_jacobians(self._spheres)
        held = _NOTHING_HELD
        if self._hysteresis > 0.0 and self._held.size:
            held = np.isin(_pair_keys(pairs.sphere_index, pairs.obstacle_index), self._held)
        jacobian, lower, status, moderate = obstacle_rows(
            normal,
            sphere_index,
            np.ascontiguousarray(sphere_jacobians, dtype=np.float64),
            value,
            border,
            held,
            self._hysteresis,
            self._gain,
            MAX_MAGNITUDE,
        )
        if status == BAD_SPHERE_INDEX:
            raise TaskError(
                f"task '{self._name}': a pair's sphere index is outside 0..{len(self._radii) - 1}"
            )
        if status == ROWS_FINITE and moderate:
            # the level's checks passed in the kernel: its fresh arrays frozen, no copies
            jacobian.setflags(write=False)
            lower.setflags(write=False)
            level = Level._assemble(
                jacobian, lower, _unbounded(value.size), self._name, _no_equality(value.size)
            )
            return level, ObstacleRows(pairs, value, border)
        if status != ROWS_FINITE:
            # name what is not finite, in the order of the checks (the last one raises)
            self._value_and_border(pairs)
            check_finite(normal, self._name, "normals")
            check_finite(jacobian, self._name, "Jacobian")
        # the Jacobian is checked finite above (naming the task); the level checks the bounds
        level = Level.from_finite_rows(
            jacobian, lower, _unbounded(value.size), self._name, fresh=True, matrix_checked=True
        )
        return level, ObstacleRows(pairs, value, border)

    def compile(self, state: StateLike) -> Level:
        """Query the pairs, record them in :attr:`last_rows` and compile their rows.

        With a :class:`~tpqp.spheres.SphereSet`, a :class:`~tpqp.proximity.ProximityQuery`
        over a non-empty obstacle set and a state that gives its spheres' frame data
        (:meth:`tpqp.robot.RobotState.sphere_frame_data`), the kinematics, the query and the
        rows are one compiled call (:func:`~tpqp.tasks.obstacle_kernels.obstacle_step`: the
        same numbers); otherwise, or when that call finds anything to name (a NaN, a bound
        beyond the levels' limit), the sphere centres and Jacobians in one pass
        (:meth:`RobotState.sphere_kinematics`), then the query, then the rows.
        """
        scan = self._scan
        if scan is None:
            scan = self._scan = self._scan_of(state)
        if scan:
            level = self._compile_fused(state, scan)
            if level is not None:
                return level
        centers, sphere_jacobians = state.sphere_kinematics(self._spheres)
        level, rows = self._rows(state, self._query.query(centers, self._radii), sphere_jacobians)
        self._last_rows = rows
        return level

    def _scan_of(self, state: StateLike) -> tuple[Any, ...]:
        """The constant arguments of :func:`obstacle_step` for this task (sphere set, query),
        or ``()`` when the task's parts are not those it knows how to fuse."""
        spheres = self._spheres
        query = self._query
        if not (
            isinstance(spheres, SphereSet)
            and type(query) is ProximityQuery
            and callable(getattr(type(state), "sphere_frame_data", None))
        ):
            return ()
        arguments = query.scan_arguments()
        if arguments is None:
            return ()
        frame_index = np.ascontiguousarray(spheres.frame_index, dtype=np.int64)
        offsets = np.ascontiguousarray(spheres.offsets, dtype=np.float64)
        radii = np.ascontiguousarray(self._radii, dtype=np.float64)
        return (frame_index, offsets, radii, *arguments, self._measure == "signed")

    def _compile_fused(self, state: StateLike, scan: tuple[Any, ...]) -> Level | None:
        """:meth:`compile` in one compiled call; ``None`` when its answer needs the general
        way (something to name, or a state without frame data)."""
        # a state type of its own with the frame data (a wrapper that delegates attributes may
        # redefine sphere_kinematics: it goes the general way)
        if getattr(type(state), "sphere_frame_data", None) is None:
            return None
        homogeneous, joint_jacobians, support = state.sphere_frame_data(self._spheres)  # type: ignore[attr-defined]
        held = self._held if self._hysteresis > 0.0 else _NO_KEYS
        signed = self._measure == "signed"
        # scan: the task's constant arguments in obstacle_step's order (_scan_of)
        indices, scalars, points, jacobian, lower, status, moderate, spheres_valid = obstacle_step(  # type: ignore[call-arg]
            homogeneous,
            joint_jacobians,
            support,
            *scan,
            held,
            self._hysteresis,
            self._gain,
            MAX_MAGNITUDE,
        )
        if not (spheres_valid and status == ROWS_FINITE and moderate):
            return None
        count = lower.shape[0]
        if count == 0:
            pairs: ProximityLike = _empty_proximity()
            # the record of an empty answer, as the query and _rows make it
            empty = np.ascontiguousarray(pairs.center_distance, dtype=np.float64)
            empty_border = (
                np.zeros(empty.shape)
                if self._measure == "signed"
                else np.ascontiguousarray(pairs.threshold, dtype=np.float64)
            )
            self._last_rows = ObstacleRows(pairs, empty, empty_border)
            return Level.empty(state.robot.nv, self._name)
        sphere_index, obstacle_index = indices
        distance, center_distance, threshold = scalars
        normal, on_sphere, on_obstacle = points
        pairs = Proximity(
            sphere_index=sphere_index,
            obstacle_index=obstacle_index,
            distance=distance,
            center_distance=center_distance,
            point_on_sphere=on_sphere,
            point_on_obstacle=on_obstacle,
            normal=normal,
            threshold=threshold,
        )
        if signed:
            value, border = distance, np.zeros(count)
        else:
            value, border = center_distance, threshold
        # the level's checks passed in the kernel: its fresh arrays frozen, no copies
        jacobian.setflags(write=False)
        lower.setflags(write=False)
        self._last_rows = ObstacleRows(pairs, value, border)
        return Level._assemble(jacobian, lower, _unbounded(count), self._name, _no_equality(count))

    # -- the SetBasedTask interface (each call queries again) -------------------------------
    def compute_value(self, state: StateLike) -> FloatArray:
        """Task values :math:`\\sigma` of the current pairs (m)."""
        return self._value_and_border(self.pairs(state))[0]

    def valid_set(self, state: StateLike) -> tuple[FloatArray, FloatArray]:
        """``(border, +inf)`` of the current pairs."""
        border = self._value_and_border(self.pairs(state))[1]
        return border, np.full(border.shape, np.inf)

    def compute_jacobian(self, state: StateLike) -> FloatArray:
        """Rows of the current pairs ``(p, nv)``."""
        return self.jacobian_from_pairs(state, self.pairs(state))


_NOTHING_HELD = np.zeros(0, dtype=np.bool_)
_NO_KEYS = np.zeros(0, dtype=np.int64)
_NO_KEYS.setflags(write=False)
_UNBOUNDED: dict[int, FloatArray] = {}


def _unbounded(count: int) -> FloatArray:
    """A read-only ``+inf`` vector of ``count`` entries (the rows' upper bounds), one per size,
    shared between compiles (a level shares read-only arrays rather than copying them)."""
    upper = _UNBOUNDED.get(count)
    if upper is None:
        upper = _UNBOUNDED[count] = np.full(count, np.inf)
        upper.setflags(write=False)
    return upper


_NO_EQUALITY: dict[int, np.ndarray] = {}


def _no_equality(count: int) -> np.ndarray:
    """A read-only all-False mask of ``count`` rows (no obstacle row is an equality: its upper
    bound is ``+inf``), one per size, shared between compiles."""
    mask = _NO_EQUALITY.get(count)
    if mask is None:
        mask = _NO_EQUALITY[count] = np.zeros(count, dtype=bool)
        mask.setflags(write=False)
    return mask


def _pair_keys(sphere_index: np.ndarray, obstacle_index: np.ndarray) -> np.ndarray:
    """One ``int64`` per (sphere, obstacle) pair."""
    spheres = np.asarray(sphere_index, dtype=np.int64).reshape(-1)
    obstacles = np.asarray(obstacle_index, dtype=np.int64).reshape(-1)
    return (spheres << 32) | obstacles
