"""Obstacles of a map and the distance queries against them (one import path for the three).

This module gathers, under the import path the package has always offered, the names of
three modules that each hold one thing:

* :mod:`tpqp.obstacle_sets`: :class:`ObstacleSet`, occupied cells as tolerance spheres or
  exact boxes;
* :mod:`tpqp.proximity`: :class:`ProximityQuery` and :class:`Proximity`, the nearby obstacles
  of the safety spheres at every control step;
* :mod:`tpqp.map_clearance`: :func:`clearance`, the exact clearance of the robot's collision
  geometry against the full-resolution map, which judges a run.
"""

from __future__ import annotations

from tpqp.errors import ObstacleError
from tpqp.map_clearance import (
    Clearance,
    ClearanceQuery,
    ExclusionBalls,
    PlacedGeometries,
    Placement,
    clearance,
    exclusion_balls,
    placement_displacement,
)
from tpqp.obstacle_sets import OBSTACLE_KINDS, ObstacleKind, ObstacleSet
from tpqp.proximity import Proximity, ProximityQuery, sphere_box_pairs, sphere_sphere_pairs

__all__ = [
    "OBSTACLE_KINDS",
    "Clearance",
    "ClearanceQuery",
    "ExclusionBalls",
    "ObstacleError",
    "ObstacleKind",
    "ObstacleSet",
    "PlacedGeometries",
    "Placement",
    "Proximity",
    "ProximityQuery",
    "clearance",
    "exclusion_balls",
    "placement_displacement",
    "sphere_box_pairs",
    "sphere_sphere_pairs",
]
