"""A concave trap: a U-shaped cul-de-sac between a start and a goal, and its layout.

Three thin walls and a roof form a cup open towards the start (and open underneath), in free
water far above the seabed (NED, seabed at :math:`z = +5`). The straight line from the start
to the goal enters the cup and ends against its back wall, so a controller that only avoids
obstacles while heading for the goal gets stuck inside; going around a side wall is free.

Sizes follow from the mode-1 obstacle model, not from the vehicle alone: at depth 11 a cell
is 0.96 m wide and its tolerance sphere has radius :math:`\\rho = 0.96\\sqrt3/2 = 0.83` m; a
mode-1 vehicle safety sphere wrapping half of the 1.5 x 1 x 1 m GIRONA 500 has a radius of
about 0.85 m, so a sphere centre must stay :math:`\\approx 1.7` m from every wall-cell centre.
The cup is 3 m wide, 3 m tall and 2 m deep: its walls fill the depth-11 cells centred at
:math:`y = \\pm 1.44` and :math:`z = -1.44` and the back wall the cells at :math:`x = 2.40`,
leaving the cells inside empty, so the obstacle is concave at the mode-1 resolution too. The
vehicle cannot enter (no free corridor between the side-wall cells) and comes to rest in the
mouth, where the side walls and the roof surround its front: a local minimum for pure
avoidance. Leaving it takes about 3 m of sideways or vertical travel (past a side wall, under
the open bottom or over the roof), which is what the random-noise task has to provide; a
deeper cup that the vehicle could drive into would need the robot to back out first, which a
random walk does not do reliably within a mission.

All numbers below are in metres, world frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tpqp.octree import OctreeMap
from tpqp.scenes.bop import RESOLUTION, box_surface_points

FloatArray = npt.NDArray[np.float64]

CUP_AXIS_Y = 0.0  # the cup is symmetric about the plane y = 0
CUP_AXIS_Z = 0.0  # and about z = 0 (5 m above the seabed)
CUP_MOUTH_X = 0.0  # open side (towards the start)
CUP_BACK_X = 2.0  # back wall plane
CUP_HALF_WIDTH = 1.5  # side walls at y = +-1.5
CUP_HALF_HEIGHT = 1.5  # roof at z = -1.5; walls reach down to z = +1.5 (open bottom)
WALL_THICKNESS = 0.1
START = (-5.0, 0.0, 0.0)
GOAL = (9.5, 0.0, 0.0)
DETOUR_Y = 5.0  # going around the east wall: |y| >= 2.4 + 1.7 keeps mode-1 spheres clear


@dataclass(frozen=True, eq=False)
class TrapLayout:
    """Named places of the trap scene (world frame NED) [m].

    Attributes:
        start: (3,) start position of the vehicle centre, in front of the mouth.
        goal: (3,) goal position on the far side of the back wall.
        mouth_center: (3,) centre of the open side of the cup.
        interior: (min corner, max corner) of the free inside of the cup.
        bounds: (min corner, max corner) of the walls.
        detour: (2, 3) waypoints that go around the east wall, clear of the mode-1 obstacles.
    """

    start: FloatArray
    goal: FloatArray
    mouth_center: FloatArray
    interior: tuple[FloatArray, FloatArray]
    bounds: tuple[FloatArray, FloatArray]
    detour: FloatArray


def trap_points(spacing: float = RESOLUTION / 2.0) -> FloatArray:
    """Point cloud of the cup walls (world frame), sample spacing <= ``spacing`` [m]."""
    depth = CUP_BACK_X - CUP_MOUTH_X
    height = 2.0 * CUP_HALF_HEIGHT
    width = 2.0 * CUP_HALF_WIDTH
    half_wall = WALL_THICKNESS / 2.0
    center_x = (CUP_MOUTH_X + CUP_BACK_X) / 2.0
    walls = [
        # side walls (y = -+2.2), back wall (x = 4.2), roof (z = -2.2)
        ((center_x, CUP_AXIS_Y - CUP_HALF_WIDTH, CUP_AXIS_Z), (depth, WALL_THICKNESS, height)),
        ((center_x, CUP_AXIS_Y + CUP_HALF_WIDTH, CUP_AXIS_Z), (depth, WALL_THICKNESS, height)),
        ((CUP_BACK_X, CUP_AXIS_Y, CUP_AXIS_Z), (WALL_THICKNESS, width + 2 * half_wall, height)),
        (
            (center_x, CUP_AXIS_Y, CUP_AXIS_Z - CUP_HALF_HEIGHT),
            (depth + 2 * half_wall, width + 2 * half_wall, WALL_THICKNESS),
        ),
    ]
    return np.concatenate(
        [box_surface_points(size, spacing) + np.array(center) for center, size in walls]
    )


@functools.lru_cache(maxsize=1)
def trap_structure() -> OctreeMap:
    """The trap octomap at 0.03 m (deterministic; built once per process)."""
    return OctreeMap.from_points(trap_points(RESOLUTION / 2.0), resolution=RESOLUTION)


@functools.lru_cache(maxsize=1)
def trap_layout() -> TrapLayout:
    """Named places of the trap scene (see :class:`TrapLayout`)."""
    half_wall = WALL_THICKNESS / 2.0
    interior = (
        np.array(
            [CUP_MOUTH_X, CUP_AXIS_Y - CUP_HALF_WIDTH + half_wall, CUP_AXIS_Z - CUP_HALF_HEIGHT]
        )
        + np.array([0.0, 0.0, half_wall]),
        np.array(
            [
                CUP_BACK_X - half_wall,
                CUP_AXIS_Y + CUP_HALF_WIDTH - half_wall,
                CUP_AXIS_Z + CUP_HALF_HEIGHT,
            ]
        ),
    )
    bounds = (
        np.array(
            [
                CUP_MOUTH_X - half_wall,  # the roof overhangs the mouth by half a wall
                CUP_AXIS_Y - CUP_HALF_WIDTH - half_wall,
                CUP_AXIS_Z - CUP_HALF_HEIGHT - half_wall,
            ]
        ),
        np.array(
            [
                CUP_BACK_X + half_wall,
                CUP_AXIS_Y + CUP_HALF_WIDTH + half_wall,
                CUP_AXIS_Z + CUP_HALF_HEIGHT,
            ]
        ),
    )
    detour = np.array(
        [
            [START[0] + 3.0, CUP_AXIS_Y + DETOUR_Y, CUP_AXIS_Z],
            [GOAL[0] - 3.0, CUP_AXIS_Y + DETOUR_Y, CUP_AXIS_Z],
        ]
    )
    layout = TrapLayout(
        start=np.array(START),
        goal=np.array(GOAL),
        mouth_center=np.array([CUP_MOUTH_X, CUP_AXIS_Y, CUP_AXIS_Z]),
        interior=interior,
        bounds=bounds,
        detour=detour,
    )
    for array in (layout.start, layout.goal, layout.mouth_center, *interior, *bounds, detour):
        array.setflags(write=False)
    return layout
