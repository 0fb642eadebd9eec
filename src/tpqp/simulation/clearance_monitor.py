"""The true clearance that judges a run, measured step after step at the least cost.

Every step measures the clearance of the URDF collision geometry against the full-resolution
map (not only the safety spheres): exactly within :data:`CLEARANCE_EXACT_BAND` and wherever it
is below the smallest value of the run so far (up to the cap, :data:`DEFAULT_CLEARANCE_CAP`),
else a cheap lower bound; so the run's minimum is exact wherever it is below the cap.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tpqp.obstacles import (
    ExclusionBalls,
    PlacedGeometries,
    clearance,
    exclusion_balls,
    placement_displacement,
)
from tpqp.octree import OctreeMap
from tpqp.robot import RobotState

DEFAULT_CLEARANCE_CAP = 2.0
"""[m] The run's minimum clearance is exact wherever it is below this; above it, the run only
knows that it is above (``clearance_capped`` in the summary)."""

CLEARANCE_EXACT_BAND = 0.5
"""[m] Every step measures the clearance exactly up to this distance, and up to the smallest
clearance of the run so far when that is larger (at most the cap): a step farther than both
cannot hold the run's minimum, and logs a cheap lower bound instead
(:meth:`ClearanceMonitor.limit`).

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


_SplitObjects = tuple[tuple[tuple[str, Any], ...], tuple[str, ...], tuple[Any, ...]]
"""A robot's ``collision_objects``, their names and their geometries."""


class ClearanceMonitor:
    """The clearance of each step of one run, exact where it can hold the run's minimum.

    Args:
        octree: the full-resolution map.
        exclude: balls (centre, radius) left out of the clearance: the intended contact.
        cap: the clearance is exact wherever it is below this [m].
    """

    def __init__(
        self,
        octree: OctreeMap,
        exclude: list[tuple[np.ndarray, float]],
        cap: float = DEFAULT_CLEARANCE_CAP,
    ) -> None:
        self.octree = octree
        self.exclude = exclude
        self.cap = float(cap)
        self.smallest = math.inf  # smallest exact clearance of the run so far [m]
        # the last step queried: its placements and a lower bound of its clearance [m]
        self.queried: tuple[PlacedGeometries, float] | None = None
        # the robot's collision objects and their names and geometries, split once per robot
        self._objects: (
            tuple[tuple[tuple[str, Any], ...], tuple[str, ...], tuple[Any, ...]] | None
        ) = None
        # `exclude` validated as arrays, once per list (read when first measured)
        self._balls: tuple[list[tuple[np.ndarray, float]], ExclusionBalls] | None = None

    def balls(self) -> ExclusionBalls:
        """``exclude`` validated as arrays, read once per list given to :attr:`exclude`.

        Raises:
            ObstacleError: a bad exclusion ball.
        """
        if self._balls is None or self._balls[0] is not self.exclude:
            self._balls = (self.exclude, exclusion_balls(self.exclude))
        return self._balls[1]

    def limit(self) -> float:
        """How far this step's clearance is measured exactly [m].

        Up to :data:`CLEARANCE_EXACT_BAND`, and up to the smallest clearance of the run so far
        when that is larger, never beyond the cap. A step farther than that cannot lower the
        run's minimum, so the minimum is exact wherever it is below the cap, while the steps
        far from it pay only the nearest-cell bound.
        """
        band = min(CLEARANCE_EXACT_BAND, self.cap)
        return max(band, min(self.cap, self.smallest))

    def placements(self, state: RobotState) -> PlacedGeometries:
        """The collision geometries of ``state`` placed in the world, as arrays."""
        objects = state.robot.collision_objects
        if self._objects is None or self._objects[0] is not objects:
            names = tuple(name for name, _ in objects)
            self._objects = (objects, names, tuple(geometry for _, geometry in objects))
        rotations, translations = state.collision_placement_arrays()
        _, names, geometries = self._objects
        return PlacedGeometries(names, geometries, rotations, translations)

    def measure(self, state: RobotState) -> tuple[float, bool]:
        """This step's clearance [m] (at most the cap) and whether it is exact (else a lower
        bound)."""
        placements = self.placements(state)
        limit = self.limit()
        if self.queried is not None:
            before, bound_before = self.queried
            bound = bound_before - placement_displacement(placements, before)
            if bound >= limit - CLEARANCE_TOLERANCE:
                return min(bound, self.cap), False
        # measured a little beyond the limit: an exact value (or a bound) with room above the
        # limit lets the next steps be bounded by their motion alone
        reach = min(self.cap, limit + CLEARANCE_QUERY_MARGIN)
        measured = clearance(self.octree, placements, max_distance=reach, exclude=self.balls())
        if measured.in_range:
            self.smallest = min(self.smallest, measured.distance)
        self.queried = (placements, measured.lower_bound)
        return min(measured.lower_bound, self.cap), measured.in_range
