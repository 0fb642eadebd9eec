"""Planned transit routes for the inspection (mode-1) legs of a mission, with OMPL.

A reactive task-priority controller slides along what it meets but cannot go around a large
structure by itself: a straight leg aimed through the stack stops against it. Real I-AUV
systems plan the transit and leave what is near to the controller. This module plans the
transit; obstacle avoidance stays in the hierarchy as the safety layer.

What is planned. The tracking frame (the tool) follows the waypoints, but what has to clear the
structure is the whole robot. During a transit the arm is held at its posture (the mission's
start, stowed), so the robot moves as one rigid body whose yaw follows the reference. The
planner works on the base position :math:`b \\in \\mathbb{R}^3` with the mode-1 safety spheres
*swept about the vertical axis of the base*: a sphere of radius :math:`r` whose centre lies at
horizontal distance :math:`\\rho` from that axis becomes ``ring_samples`` spheres on the circle
it sweeps, of radius :math:`r + 2 \\rho \\sin(\\pi / 2N)` (every point of the swept solid is
inside one of them). A base path that keeps these clear of the mode-1 obstacles is clear for
every yaw the reference takes along it. The via-points are then shifted to the tool frame with
the yaw of the reference at each of them.

Validity of a base position: the smallest signed distance between the swept spheres and the
mode-1 obstacle model (one :class:`~tpqp.obstacles.ProximityQuery` call for all spheres, or
for all states of a segment at once) must be at least the margin. At a leg's ends the robot
may already be closer than the margin (a viewpoint near the structure, the end of an
intervention, or deep in the structure after a run without avoidance); near such an end the
requirement relaxes to that end's own clearance less one motion step, growing by ``slope``
per metre away from it, so the route can leave it. The signed distance is 1-Lipschitz in
:math:`b`, so checking motions every ``margin / 2`` keeps every point of the path within
``margin / 4`` of the requirement.

Planner: OMPL's RRT-Connect in a box around the obstacles and the leg's ends (clipped to the
robot's workspace; never deeper than the deeper end: a route goes over or around, not under a
structure standing on an unmapped seabed), bounded in time, seeded per leg through
``ompl.util.RNG.setSeed``; then rounds of OMPL's vertex reduction, partial shortcut and
collapse of close vertices (a bounded number). Motions are checked by one vectorized proximity
query each (an OMPL ``MotionValidator``). The result is checked again at the motion
resolution before it is used. OMPL's rope shortcut was tried and dropped: it subdivides the
path and took 26 s on a BOP crossing that RRT-Connect solved in 0.06 s.

Why one module (about 540 lines): it is one planner. Most of it is :class:`RoutePlanner`,
whose state space, validity checker, motion validator, simplification and time-out all serve
the one OMPL problem it sets up; the settings and the :class:`Route` it returns are its
interface. No part of it is used without the others.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation, Slerp

from tpqp.errors import RouteError, TpqpError
from tpqp.mission import ROUTE_CHOICES
from tpqp.obstacles import ObstacleSet, ProximityQuery
from tpqp.robot import Robot, RobotState

FloatArray = npt.NDArray[np.float64]

ROUTES = ROUTE_CHOICES
"""Route choices of a leg (:data:`tpqp.mission.ROUTE_CHOICES`): the straight leg (the paper's
method), a planned route, or a planned route only when the straight leg is blocked."""

SIMPLIFY_ROUNDS = 6
"""Most rounds of OMPL's vertex reduction, partial shortcut and collapse of close vertices
(each a bounded number of random tries)."""
SIMPLIFY_SPACING = 1.0
"""[m] Each simplification round first puts a vertex about every this much along the path."""
SIMPLIFY_GAIN = 0.02
"""Simplification stops after a round that shortens the route by less than this fraction."""

_DEGENERATE = 1e-6  # below this the base x axis of a rotation is taken as vertical


@dataclass(frozen=True)
class RouteSettings:
    """How routes are planned (units in brackets).

    Attributes:
        margin: clearance a route keeps between the swept mode-1 spheres and the mode-1
            obstacles [m] (the motion resolution is half of it). The default is the mode-1
            activation distance of the obstacle task: along the route the robot stays out of
            the obstacle rows, which the recursion would otherwise activate as equalities and
            stop on (measured: 3 of 20 random BOP missions timed out with 0.3 m).
        blocked_clearance: ``auto`` plans a leg when its straight line brings the mode-1
            spheres (at the reference's yaw) closer than this to the mode-1 cells (exact
            boxes) [m].
        time_limit: OMPL solve time per leg [s]; no route within it fails the run.
        box_margin: the planning box holds the obstacles and the leg's ends, the room the
            swept robot needs beside them, and this much more on every side [m].
        ring_samples: spheres per swept circle [-].
        slope: relaxation of the margin near a leg end that is closer than it [m/m].
        max_segment_angle: via-points are added so that the reference turns by at most this
            between two of them [rad].
    """

    margin: float = 0.6
    blocked_clearance: float = 0.0
    time_limit: float = 5.0
    box_margin: float = 2.0
    ring_samples: int = 16
    slope: float = 0.25
    max_segment_angle: float = math.radians(15.0)

    def __post_init__(self) -> None:
        for name in ("margin", "time_limit", "box_margin", "slope", "max_segment_angle"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise TpqpError(f"route setting {name} must be a positive number, got {value!r}")
        if not math.isfinite(self.blocked_clearance):
            raise TpqpError(
                f"route setting blocked_clearance must be finite, got {self.blocked_clearance!r}"
            )
        if isinstance(self.ring_samples, bool) or int(self.ring_samples) != self.ring_samples:
            raise TpqpError(
                f"route setting ring_samples must be an integer, got {self.ring_samples!r}"
            )
        if self.ring_samples < 3:
            raise TpqpError(f"route setting ring_samples must be >= 3, got {self.ring_samples}")


class Route(NamedTuple):
    """A planned route of one leg.

    Attributes:
        tool_positions: (n, 3) via-points of the tracking frame, from where it is to the goal.
        tool_rotations: (n, 3, 3) reference orientation at each via-point.
        base_positions: (n, 3) planned base positions at the via-points.
        clearance: smallest signed distance of the swept mode-1 spheres to the mode-1
            obstacles along the base path (checked at the motion resolution) [m].
        planning_time: wall time of the planner and the simplification [s].
        seed: the OMPL seed the leg was planned with.
    """

    tool_positions: FloatArray
    tool_rotations: FloatArray
    base_positions: FloatArray
    clearance: float
    planning_time: float
    seed: int


def leg_seed(seed: int, leg: int) -> int:
    """The OMPL seed of one leg: a positive 31-bit number from the run's seed and the leg."""
    state = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(leg)]).generate_state(1)
    return int(state[0] % (2**31 - 1)) + 1


@functools.cache
def _motion_validator_class() -> type:
    """An OMPL motion validator that checks a whole motion with one vectorized call."""
    from ompl import base as ob

    class _BatchMotionValidator(ob.MotionValidator):  # type: ignore[misc]
        def __init__(self, information: Any, check: Callable[[Any, Any], bool]) -> None:
            super().__init__(information)
            self._check = check

        def checkMotion(self, a: Any, b: Any, *_: Any) -> bool:  # noqa: N802 (OMPL's name)
            return self._check(a, b)

    return _BatchMotionValidator


def _yaw_of(rotations: FloatArray) -> FloatArray:
    """Yaw (about world z) of rotations (k, 3, 3); when the x axis is vertical, from y."""
    yaw = np.arctan2(rotations[:, 1, 0], rotations[:, 0, 0])
    degenerate = np.hypot(rotations[:, 0, 0], rotations[:, 1, 0]) < _DEGENERATE
    fallback = np.arctan2(-rotations[:, 0, 1], rotations[:, 1, 1])
    return np.where(degenerate, fallback, yaw)


def _yaw_matrices(yaw: FloatArray) -> FloatArray:
    cos, sin = np.cos(yaw), np.sin(yaw)
    matrices = np.zeros((yaw.size, 3, 3))
    matrices[:, 0, 0], matrices[:, 0, 1] = cos, -sin
    matrices[:, 1, 0], matrices[:, 1, 1] = sin, cos
    matrices[:, 2, 2] = 1.0
    return matrices


class RoutePlanner:
    """Plans the mode-1 legs of one robot through one obstacle model (built once per run).

    Args:
        robot: the robot (its mode-1 safety spheres).
        obstacles: the mode-1 obstacle model.
        q_posture: configuration whose arm joints the robot holds during a transit.
        frame: the tracking frame (the via-points are its positions).
        settings: margins and bounds.
    """

    def __init__(
        self,
        robot: Robot,
        obstacles: ObstacleSet,
        q_posture: npt.ArrayLike,
        frame: str = "tool",
        settings: RouteSettings | None = None,
    ) -> None:
        self.robot = robot
        self.frame = frame
        self.settings = settings or RouteSettings()
        self.obstacles = obstacles
        s = self.settings
        q = np.array(q_posture, dtype=float)
        q[:3] = 0.0
        q[3] = 0.0
        body = robot.state(q)  # base at the origin, yaw 0: world = base frame
        spheres = robot.safety_spheres(1)
        centers = body.sphere_centers(spheres)
        radii = np.asarray(spheres.radii, dtype=float)
        self._tool_offset = body.frame_position(frame)  # in the base frame
        self._tool_rotation = body.frame_rotation(frame)  # in the base frame
        self._centers = centers  # exact model at yaw 0
        self._radii = radii
        # swept model: every sphere turned about the base z axis
        ring = 2.0 * np.pi * np.arange(s.ring_samples) / s.ring_samples
        offsets, swept_radii = [], []
        for center, radius in zip(centers, radii, strict=True):
            rho = float(np.hypot(center[0], center[1]))
            if rho < 1e-9:
                offsets.append(center[None, :])
                swept_radii.append(np.array([radius]))
                continue
            circle = np.column_stack(
                [rho * np.cos(ring), rho * np.sin(ring), np.full(ring.size, center[2])]
            )
            offsets.append(circle)
            inflation = 2.0 * rho * math.sin(math.pi / (2 * s.ring_samples))
            swept_radii.append(np.full(ring.size, radius + inflation))
        self._swept_offsets = np.concatenate(offsets)
        self._swept_radii = np.concatenate(swept_radii)
        self._reach = float(np.max(np.linalg.norm(self._swept_offsets, axis=1) + self._swept_radii))
        # distances above the cap are not needed (they are reported as the cap)
        self._cap = s.margin + max(abs(s.blocked_clearance), s.margin) + 1.0
        self._query = ProximityQuery(obstacles, activation_distance=self._cap, max_per_sphere=1)
        # the straight-leg test measures against the cells themselves (exact boxes)
        cells = ObstacleSet(obstacles.centers, obstacles.cell_size, kind="boxes")
        self._cell_query = ProximityQuery(cells, activation_distance=self._cap, max_per_sphere=1)
        self.resolution = s.margin / 2.0  # [m] motion-check step

    # -- distances ---------------------------------------------------------------------------------
    def _min_distance(
        self,
        centers: FloatArray,
        radii: FloatArray,
        per_state: int,
        query: ProximityQuery | None = None,
    ) -> FloatArray:
        """Per state (consecutive blocks of ``per_state`` spheres), the smallest distance."""
        states = centers.shape[0] // per_state
        pairs = (query or self._query).query(centers, radii)
        distance = np.full(states, self._cap)
        if pairs.num_pairs:
            np.minimum.at(distance, pairs.sphere_index // per_state, pairs.distance)
        return np.minimum(distance, self._cap)

    def swept_clearance(self, base_positions: npt.ArrayLike) -> FloatArray:
        """(k,) clearance of the swept mode-1 spheres at base positions (k, 3) [m] (capped)."""
        bases = np.atleast_2d(np.asarray(base_positions, dtype=float))
        count = self._swept_offsets.shape[0]
        centers = (bases[:, None, :] + self._swept_offsets[None, :, :]).reshape(-1, 3)
        radii = np.tile(self._swept_radii, bases.shape[0])
        return self._min_distance(centers, radii, count)

    def _exact_clearance(self, base_positions: FloatArray, yaw: FloatArray) -> FloatArray:
        """(k,) clearance of the mode-1 spheres at base positions (k, 3) and yaws (k,) to the
        mode-1 cells (as boxes, not their tolerance spheres)."""
        rotations = _yaw_matrices(yaw)
        centers = base_positions[:, None, :] + np.einsum("kij,sj->ksi", rotations, self._centers)
        radii = np.tile(self._radii, base_positions.shape[0])
        return self._min_distance(
            centers.reshape(-1, 3), radii, self._centers.shape[0], self._cell_query
        )

    # -- the rigid robot along a reference --------------------------------------------------
    def _base_of(
        self, tool_positions: FloatArray, tool_rotations: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Base positions and yaws of the rigid robot whose frame has these poses."""
        yaw = _yaw_of(tool_rotations @ self._tool_rotation.T)
        bases = tool_positions - _yaw_matrices(yaw) @ self._tool_offset
        return bases, yaw

    def _reference(
        self,
        start: RobotState,
        goal_position: FloatArray,
        goal_rotation: FloatArray,
        fractions: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Tool poses of the straight leg (line and geodesic) at the given fractions."""
        p0 = start.frame_position(self.frame)
        r0 = start.frame_rotation(self.frame)
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([r0, goal_rotation])))
        positions = p0 + fractions[:, None] * (np.asarray(goal_position) - p0)
        return positions, slerp(fractions).as_matrix()

    def straight_clearance(
        self, start: RobotState, goal_position: npt.ArrayLike, goal_rotation: npt.ArrayLike
    ) -> float:
        """Smallest clearance of the mode-1 spheres to the mode-1 cells (boxes) along the
        straight leg to a goal pose [m].

        The controller keeps the spheres out of the cells' tolerance spheres and slides along
        them; a straight leg that would take the spheres into the cells themselves runs into
        the structure, not past it: ``auto`` plans it (below ``blocked_clearance``).

        The robot is rigid (arm at its posture) and follows the straight reference: the
        frame's position on the line, its orientation on the geodesic, the base where that
        pose puts it (offset so that it starts where it is).
        """
        goal_position = np.asarray(goal_position, dtype=float)
        goal_rotation = np.asarray(goal_rotation, dtype=float)
        p0 = start.frame_position(self.frame)
        angle = float(
            np.linalg.norm(
                Rotation.from_matrix(goal_rotation @ start.frame_rotation(self.frame).T).as_rotvec()
            )
        )
        length = float(np.linalg.norm(goal_position - p0)) + angle * self._reach
        count = max(2, math.ceil(length / self.resolution) + 1)
        fractions = np.linspace(0.0, 1.0, count)
        tools, rotations = self._reference(start, goal_position, goal_rotation, fractions)
        yaw, offsets = self._carried(start, rotations, fractions)
        bases = tools - np.einsum("kij,kj->ki", _yaw_matrices(yaw), offsets)
        return float(self._exact_clearance(bases, yaw).min())

    def _carried(
        self, start: RobotState, rotations: FloatArray, fractions: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Base yaw and frame offset (base frame) along a reference at ``fractions``.

        The rigid robot (arm at its posture) puts the base at the yaw that the frame's
        orientation gives; the robot starts from its actual yaw and arm, though (the arm may
        hold the frame's yaw with its wrist). Both differences fade linearly to zero over the
        leg: the base starts where it is and ends where the rigid robot would.
        """
        yaw = _yaw_of(rotations @ self._tool_rotation.T)
        actual_offset = start.frame_position(self.frame) - np.asarray(start.q[:3])
        start_yaw = float(start.q[3])
        yaw_gap = math.remainder(start_yaw - float(yaw[0]), 2.0 * math.pi)
        yaw = yaw + (1.0 - fractions) * yaw_gap
        cos, sin = math.cos(start_yaw), math.sin(start_yaw)
        start_offset = np.array(
            [
                cos * actual_offset[0] + sin * actual_offset[1],
                -sin * actual_offset[0] + cos * actual_offset[1],
                actual_offset[2],
            ]
        )
        weights = fractions[:, None]
        offsets = (1.0 - weights) * start_offset + weights * self._tool_offset
        return yaw, offsets

    # -- planning ----------------------------------------------------------------------------------
    def _box(self, start: FloatArray, goal: FloatArray) -> tuple[FloatArray, FloatArray]:
        s = self.settings
        points = np.vstack([start, goal])
        if len(self.obstacles):
            points = np.vstack([points, self.obstacles.centers])
        # room for the swept robot beside the outermost obstacles, plus box_margin of free space
        room = s.box_margin + s.margin + self._reach + self.obstacles.radius
        lower = points.min(axis=0) - room
        upper = points.max(axis=0) + room
        upper[2] = max(start[2], goal[2]) + self.resolution  # never deeper than the deeper end
        workspace_lower = np.asarray(self.robot.position_lower[:3], dtype=float)
        workspace_upper = np.asarray(self.robot.position_upper[:3], dtype=float)
        lower = np.maximum(lower, workspace_lower)
        upper = np.minimum(upper, workspace_upper)
        return lower, upper

    def _requirement(
        self, bases: FloatArray, ends: FloatArray, end_clearance: FloatArray
    ) -> FloatArray:
        s = self.settings
        gap = np.linalg.norm(bases[:, None, :] - ends[None, :, :], axis=2)
        # an end's own clearance, less one motion step, growing at ``slope`` away from it
        relaxed = np.min(end_clearance[None, :] - self.resolution + s.slope * gap, axis=1)
        return np.minimum(s.margin, relaxed)

    def _segment_points(self, path: FloatArray) -> FloatArray:
        """Points every ``resolution`` along a polyline (its vertices included)."""
        parts = [path[:1]]
        for a, b in zip(path[:-1], path[1:], strict=True):
            count = max(1, math.ceil(float(np.linalg.norm(b - a)) / self.resolution))
            t = np.arange(1, count + 1) / count
            parts.append(a + t[:, None] * (b - a))
        return np.concatenate(parts)

    def plan(
        self,
        start: RobotState,
        goal_position: npt.ArrayLike,
        goal_rotation: npt.ArrayLike,
        seed: int,
        leg: str = "leg",
    ) -> Route:
        """Plan the route of one leg from the robot's state to a goal pose of the frame.

        Args:
            start: the robot where the leg starts.
            goal_position: (3,) goal position of the frame [m].
            goal_rotation: (3, 3) goal orientation of the frame.
            seed: OMPL seed of this leg (see :func:`leg_seed`).
            leg: name of the leg in error messages.

        Raises:
            RouteError: no route within the time limit, or a start or goal that no route can
                leave (outside the workspace).
        """
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_NONE)
        s = self.settings
        clock = time.perf_counter()
        goal_position = np.asarray(goal_position, dtype=float)
        goal_rotation = np.asarray(goal_rotation, dtype=float)
        start_base = np.array(start.q[:3], dtype=float)
        goal_base = self._base_of(goal_position[None, :], goal_rotation[None, :, :])[0][0]
        ends = np.vstack([start_base, goal_base])
        end_clearance = self.swept_clearance(ends)
        lower, upper = self._box(start_base, goal_base)
        for name, point in (("start", start_base), ("goal", goal_base)):
            if np.any(point < lower - 1e-9) or np.any(point > upper + 1e-9):
                raise RouteError(
                    f"{leg}: the {name} base position {np.round(point, 3).tolist()} is outside the "
                    f"planning box {np.round(lower, 3).tolist()} .. {np.round(upper, 3).tolist()}"
                )
        upper = np.maximum(upper, lower + 1e-6)

        def valid_points(points: FloatArray) -> bool:
            required = self._requirement(points, ends, end_clearance)
            return bool(np.all(self.swept_clearance(points) >= required))

        def valid(state: Any) -> bool:
            return valid_points(np.array([[state[0], state[1], state[2]]]))

        def valid_motion(a: Any, b: Any) -> bool:
            segment = np.array([[a[0], a[1], a[2]], [b[0], b[1], b[2]]])
            return valid_points(self._segment_points(segment))

        space = ob.RealVectorStateSpace(3)
        bounds = ob.RealVectorBounds(3)
        for axis in range(3):
            bounds.setLow(axis, float(lower[axis]))
            bounds.setHigh(axis, float(upper[axis]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(valid)
        information = setup.getSpaceInformation()
        information.setStateValidityCheckingResolution(self.resolution / space.getMaximumExtent())
        # every motion is checked at the resolution in one proximity query
        validator = _motion_validator_class()(information, valid_motion)
        information.setMotionValidator(validator)
        start_state, goal_state = space.allocState(), space.allocState()
        for axis in range(3):
            start_state[axis] = float(start_base[axis])
            goal_state[axis] = float(goal_base[axis])
        setup.setStartAndGoalStates(start_state, goal_state)
        ou.RNG.setSeed(int(seed))
        setup.setPlanner(og.RRTConnect(information))
        solved = setup.solve(float(s.time_limit))
        if not (solved and setup.haveExactSolutionPath()):
            raise RouteError(
                f"{leg}: no route found within {s.time_limit:g} s from base position "
                f"{np.round(start_base, 3).tolist()} to {np.round(goal_base, 3).tolist()} "
                f"that keeps the mode-1 spheres {s.margin:g} m clear of the obstacles"
            )
        path = setup.getSolutionPath()
        simplifier = og.PathSimplifier(information)
        for _ in range(SIMPLIFY_ROUNDS):
            length = path.length()
            # vertices every metre give the shortcuts somewhere to land
            path.interpolate(max(2, math.ceil(length / SIMPLIFY_SPACING)))
            tries = 4 * path.getStateCount()
            simplifier.reduceVertices(path, tries)
            simplifier.partialShortcutPath(path, tries)
            simplifier.collapseCloseVertices(path)
            if path.length() > (1.0 - SIMPLIFY_GAIN) * length:
                break
        bases = np.array(
            [[path.getState(i)[k] for k in range(3)] for i in range(path.getStateCount())]
        )
        bases[0], bases[-1] = start_base, goal_base
        points = self._segment_points(bases)
        clearance = self.swept_clearance(points)
        shortfall = self._requirement(points, ends, end_clearance) - clearance
        if float(shortfall.max()) > self.resolution / 2.0 + 1e-9:
            raise RouteError(
                f"{leg}: the planned route comes {float(shortfall.max()):.3f} m closer to the "
                "obstacles than its margin allows"
            )
        tools, rotations, bases = self._via_points(start, bases, goal_position, goal_rotation)
        return Route(
            tool_positions=tools,
            tool_rotations=rotations,
            base_positions=bases,
            clearance=float(clearance.min()),
            planning_time=time.perf_counter() - clock,
            seed=int(seed),
        )

    def _via_points(
        self,
        start: RobotState,
        bases: FloatArray,
        goal_position: FloatArray,
        goal_rotation: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Tool via-points, their rotations and bases: the reference's yaw by arc length."""
        s = self.settings
        r0 = start.frame_rotation(self.frame)
        total_angle = float(np.linalg.norm(Rotation.from_matrix(goal_rotation @ r0.T).as_rotvec()))
        # subdivide so that the reference turns by at most max_segment_angle per segment
        lengths = np.linalg.norm(np.diff(bases, axis=0), axis=1)
        total = float(lengths.sum())
        fractions = np.concatenate([[0.0], np.cumsum(lengths)]) / max(total, 1e-12)
        parts = [bases[:1]]
        part_fractions = [fractions[:1]]
        for i in range(len(lengths)):
            pieces = max(
                1, math.ceil(total_angle * (fractions[i + 1] - fractions[i]) / s.max_segment_angle)
            )
            t = np.arange(1, pieces + 1) / pieces
            parts.append(bases[i] + t[:, None] * (bases[i + 1] - bases[i]))
            part_fractions.append(fractions[i] + t * (fractions[i + 1] - fractions[i]))
        bases = np.concatenate(parts)
        fractions = np.clip(np.concatenate(part_fractions), 0.0, 1.0)  # round-off at the end
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([r0, goal_rotation])))
        rotations = slerp(fractions).as_matrix()
        yaw, offsets = self._carried(start, rotations, fractions)
        tools = bases + np.einsum("kij,kj->ki", _yaw_matrices(yaw), offsets)
        tools[0] = start.frame_position(self.frame)
        tools[-1] = goal_position
        rotations[-1] = goal_rotation
        return tools, rotations, bases
