"""A procedural blowout-preventer (BOP) stack with a valve panel, and its layout.

No public BOP model exists, so this module generates one with realistic proportions
(a subsea BOP of a 13 5/8 in bore class stands 5..8 m tall on a 4..5 m square frame; ram
bodies are 1.2..1.5 m across). The surfaces of simple solids are sampled to a point cloud
with spacing :math:`\\le r/2` (no holes at resolution :math:`r = 0.03` m) and binned into an
OctoMap, as a sensor-built map would hold them (surfaces, hollow inside).

World frame NED: x north, y east, z down; the seabed is the plane :math:`z = +5`, so "up" is
:math:`-z` and the structure spans :math:`z \\in [-1, 5]`. The stack axis is the world z axis
through :math:`(0, 0)`. The valve panel is mounted on the inner side of the north (+x) face of
the frame, its front face 0.1 m behind the face beams, just above a face beam that the arm has
to reach over; the vehicle stands outside the frame, north of the panel.

All numbers are module constants below [m]. Numbers that matter for the octree count at depth
11 (0.96 m cells on the OctoMap key grid, boundaries at multiples of 0.96 m): the frame posts
at :math:`\\pm 2.2` m lie inside the cells :math:`[1.92, 2.88]`, so each post fills one column
of cells.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from tpqp.errors import SceneError
from tpqp.octree import OctreeMap

FloatArray = npt.NDArray[np.float64]

RESOLUTION = 0.03
"""Leaf size of the BOP octomap [m] (the paper's 0.03 m)."""

SEABED_Z = 5.0
"""Seabed plane, world z [m] (NED, positive down)."""

# -- frame: 4 corner posts, 3 levels of perimeter beams (square tubes) -----------------------------
FRAME_HALF_WIDTH = 2.2  # post axes at x, y = +-2.2: 4.4 m x 4.4 m in plan
FRAME_TOP_Z = -1.0  # 6 m tall: z from +5 (seabed) up to -1
POST_SIDE = 0.2  # square post section
BEAM_SIDE = 0.2  # square beam section
BEAM_LEVELS_Z = (4.9, 2.25, -0.9)  # bottom (on the seabed), mid (0.5 m below the panel), top

# -- stack on the axis (vertical cylinders: (diameter, z_bottom, z_top), z_bottom > z_top) ---------
WELLHEAD_CONNECTOR = (1.0, 5.0, 4.2)
RAM_BODY_DIAMETER = 1.3
RAM_BODIES_Z = ((4.2, 3.35), (3.15, 2.3), (2.1, 1.25))  # lower, middle, upper ram preventer
SPOOLS = ((0.7, 3.35, 3.15), (0.7, 2.3, 2.1), (0.8, 1.25, 1.0))
BONNET_DIAMETER = 0.7  # ram bonnets: horizontal cylinders along +-y on each ram body
BONNET_REACH = 1.45  # bonnet end cap at |y| = 1.45 (ram actuators)
ANNULAR = (1.5, 1.0, 0.15)  # annular preventer body
ANNULAR_DOME_TOP = (0.55, -0.15)  # dome from the body top (r 0.75) to r 0.55 at z -0.15
RISER_MANDREL = (0.5, -0.15, -1.0)  # riser adapter on top
CHOKE_KILL_LINES = ((-0.9, 0.0), (0.9, 0.0))  # vertical pipes at (x, y), diameter below
CHOKE_KILL_DIAMETER = 0.15
CHOKE_KILL_Z = (4.6, 0.3)

# -- equipment inside the frame -----------------------------------------------------------------
CONTROL_PODS = ((-1.55, -1.1), (-1.55, 1.1))  # box centres (x, y) on the south side
CONTROL_POD_SIZE = (0.7, 0.8, 1.4)  # (x, y, z) sides
CONTROL_POD_Z = 2.3  # pod centre z
ACCUMULATOR_XS = (-1.2, -0.3, 0.6)  # bottle rows along both east and west faces
ACCUMULATOR_Y = 1.85  # bottles at y = +-1.85
ACCUMULATOR_DIAMETER = 0.35
ACCUMULATOR_Z = (4.75, 3.15)

# -- valve panel (facts file: box 0.1 thick x 0.8 x 0.5 m, four T-valves) --------------------------
PANEL_SIZE = (0.1, 0.8, 0.5)  # (thickness along the normal, width, height)
PANEL_ORIGIN_WORLD = (1.9, 0.0, 1.5)  # panel frame origin: centre of the panel's back face
# valve stem bases in the panel frame (x = panel normal, front face at x = 0.1)
VALVE_POSITIONS_PANEL: Mapping[str, tuple[float, float, float]] = MappingProxyType(
    {
        "valve1": (0.1, 0.25, 0.1257),
        "valve2": (0.1, 0.0, 0.1257),
        "valve3": (0.1, -0.25, 0.1257),
        "valve4": (0.1, 0.0, -0.1257),
    }
)
STEM_RADIUS = 0.008
STEM_LENGTH = 0.12
CROSSBAR_RADIUS = 0.01
CROSSBAR_LENGTH = 0.1
CROSSBAR_OFFSET = 0.06  # crossbar centre 0.06 beyond the stem centre, i.e. at the stem tip
PANEL_STRUTS_Y = (-0.3, 0.3)  # two struts from the panel back to the choke-line side
PANEL_STRUT_SIDE = 0.08

# -- suggestions for missions ---------------------------------------------------------------------
INSPECTION_STANDOFF = 2.75  # viewpoints 2.75 m outside each frame face
INSPECTION_Z = 1.0
INTERVENTION_STANDOFF = 1.3  # vehicle centre 1.3 m in front of the handle tip (along the normal)
INTERVENTION_HEIGHT = 0.7  # and 0.7 m above it (the tool reaches 0.6..0.8 m below the centre)


# ================================================================================================
# surface sampling
# ================================================================================================
def _grid(length: float, spacing: float) -> FloatArray:
    """Points from -length/2 to length/2 (ends included) with step <= spacing."""
    count = max(2, math.ceil(length / spacing) + 1)
    return np.linspace(-length / 2.0, length / 2.0, count)


def box_surface_points(size: npt.ArrayLike, spacing: float) -> FloatArray:
    """Points on the six faces of a box centred at the origin, edges included.

    Args:
        size: (3,) box sides [m].
        spacing: largest distance between neighbouring samples along a face axis [m].

    Returns:
        (n, 3) points in the box frame.
    """
    sides = np.asarray(size, dtype=np.float64)
    axes = [_grid(float(s), spacing) for s in sides]
    faces = []
    for normal in range(3):
        u_axis, v_axis = [a for a in range(3) if a != normal]
        u, v = np.meshgrid(axes[u_axis], axes[v_axis], indexing="ij")
        for sign in (-1.0, 1.0):
            face = np.empty((u.size, 3))
            face[:, u_axis] = u.ravel()
            face[:, v_axis] = v.ravel()
            face[:, normal] = sign * sides[normal] / 2.0
            faces.append(face)
    return np.concatenate(faces)


def revolution_surface_points(profile: npt.ArrayLike, spacing: float) -> FloatArray:
    """Points on the surface swept by a (radius, z) polyline turning about the z axis.

    A cylinder of radius :math:`R` from :math:`z_0` to :math:`z_1` with both caps is the
    profile :math:`(0, z_0), (R, z_0), (R, z_1), (0, z_1)`. The polyline is resampled at arc
    length steps :math:`\\le` spacing; each sample of radius :math:`\\rho` becomes a ring of
    :math:`\\lceil 2 \\pi \\rho / spacing \\rceil` points.

    Returns:
        (n, 3) points in the frame of the axis.
    """
    vertices = np.asarray(profile, dtype=np.float64)
    samples = []
    for start, end in zip(vertices[:-1], vertices[1:], strict=True):
        length = float(np.linalg.norm(end - start))
        count = max(2, math.ceil(length / spacing) + 1)
        samples.append(start + np.linspace(0.0, 1.0, count)[:, None] * (end - start))
    radius_z = np.concatenate(samples)
    ring_sizes = np.maximum(1, np.ceil(2.0 * np.pi * radius_z[:, 0] / spacing)).astype(int)
    ring_of_point = np.repeat(np.arange(len(radius_z)), ring_sizes)
    first_of_ring = np.repeat(np.cumsum(ring_sizes) - ring_sizes, ring_sizes)
    position_in_ring = np.arange(ring_of_point.size) - first_of_ring
    angle = 2.0 * np.pi * position_in_ring / ring_sizes[ring_of_point]
    radius = radius_z[ring_of_point, 0]
    return np.column_stack(
        [radius * np.cos(angle), radius * np.sin(angle), radius_z[ring_of_point, 1]]
    )


def cylinder_surface_points(radius: float, length: float, spacing: float) -> FloatArray:
    """Closed cylinder (side and both caps) along z, centred at the origin."""
    half = length / 2.0
    profile = [(0.0, -half), (radius, -half), (radius, half), (0.0, half)]
    return revolution_surface_points(profile, spacing)


def _vertical_cylinder(
    diameter: float, z_bottom: float, z_top: float, x: float, y: float, spacing: float
) -> FloatArray:
    radius = diameter / 2.0
    profile = [(0.0, z_bottom), (radius, z_bottom), (radius, z_top), (0.0, z_top)]
    return revolution_surface_points(profile, spacing) + np.array([x, y, 0.0])


def _box(center: npt.ArrayLike, size: npt.ArrayLike, spacing: float) -> FloatArray:
    return box_surface_points(size, spacing) + np.asarray(center, dtype=np.float64)


def _y_cylinder(
    radius: float, y_from: float, y_to: float, x: float, z: float, spacing: float
) -> FloatArray:
    """Closed cylinder with its axis along world y from y_from to y_to."""
    local = cylinder_surface_points(radius, abs(y_to - y_from), spacing)
    # local z -> world y, local x -> world x, local y -> world z
    return np.column_stack([local[:, 0] + x, local[:, 2] + (y_from + y_to) / 2.0, local[:, 1] + z])


# ================================================================================================
# the structure
# ================================================================================================
def _frame_points(spacing: float) -> list[FloatArray]:
    parts = []
    half = FRAME_HALF_WIDTH
    post_height = SEABED_Z - FRAME_TOP_Z
    for x in (-half, half):
        for y in (-half, half):
            parts.append(
                _box(
                    (x, y, (SEABED_Z + FRAME_TOP_Z) / 2.0),
                    (POST_SIDE, POST_SIDE, post_height),
                    spacing,
                )
            )
    beam_length = 2.0 * half - POST_SIDE
    for z in BEAM_LEVELS_Z:
        for side in (-half, half):
            parts.append(_box((side, 0.0, z), (BEAM_SIDE, beam_length, BEAM_SIDE), spacing))
            parts.append(_box((0.0, side, z), (beam_length, BEAM_SIDE, BEAM_SIDE), spacing))
    return parts


def _stack_points(spacing: float) -> list[FloatArray]:
    parts = [_vertical_cylinder(*WELLHEAD_CONNECTOR, 0.0, 0.0, spacing)]
    bonnet_start = RAM_BODY_DIAMETER / 2.0 - 0.05  # bonnets start just inside the body wall
    for z_bottom, z_top in RAM_BODIES_Z:
        parts.append(_vertical_cylinder(RAM_BODY_DIAMETER, z_bottom, z_top, 0.0, 0.0, spacing))
        z_mid = (z_bottom + z_top) / 2.0
        for sign in (-1.0, 1.0):
            parts.append(
                _y_cylinder(
                    BONNET_DIAMETER / 2.0,
                    sign * bonnet_start,
                    sign * BONNET_REACH,
                    0.0,
                    z_mid,
                    spacing,
                )
            )
    parts.extend(_vertical_cylinder(d, zb, zt, 0.0, 0.0, spacing) for d, zb, zt in SPOOLS)
    diameter, z_bottom, z_top = ANNULAR
    dome_radius, dome_top = ANNULAR_DOME_TOP
    annular_profile = [
        (0.0, z_bottom),
        (diameter / 2.0, z_bottom),
        (diameter / 2.0, z_top),
        (0.5 * (diameter / 2.0 + dome_radius) + 0.05, 0.5 * (z_top + dome_top)),
        (dome_radius, dome_top),
        (0.0, dome_top),
    ]
    parts.append(revolution_surface_points(annular_profile, spacing))
    parts.append(_vertical_cylinder(*RISER_MANDREL, 0.0, 0.0, spacing))
    for x, y in CHOKE_KILL_LINES:
        parts.append(_vertical_cylinder(CHOKE_KILL_DIAMETER, *CHOKE_KILL_Z, x, y, spacing))
    return parts


def _equipment_points(spacing: float) -> list[FloatArray]:
    parts = [_box((x, y, CONTROL_POD_Z), CONTROL_POD_SIZE, spacing) for x, y in CONTROL_PODS]
    for x in ACCUMULATOR_XS:
        for y in (-ACCUMULATOR_Y, ACCUMULATOR_Y):
            parts.append(_vertical_cylinder(ACCUMULATOR_DIAMETER, *ACCUMULATOR_Z, x, y, spacing))
    return parts


def _panel_points(spacing: float) -> list[FloatArray]:
    """The panel box, its two struts and the four T-handles (in world coordinates)."""
    layout = bop_layout()
    thickness = PANEL_SIZE[0]
    panel_local = box_surface_points(PANEL_SIZE, spacing) + np.array([thickness / 2.0, 0.0, 0.0])
    parts = [_to_world(layout.panel_pose, panel_local)]
    strut_length = PANEL_ORIGIN_WORLD[0] - CHOKE_KILL_LINES[1][0]
    for y in PANEL_STRUTS_Y:
        center = (-strut_length / 2.0, y, 0.0)
        strut = _box(center, (strut_length, PANEL_STRUT_SIDE, PANEL_STRUT_SIDE), spacing)
        parts.append(_to_world(layout.panel_pose, strut))
    handle_spacing = min(spacing, STEM_RADIUS)
    stem = cylinder_surface_points(STEM_RADIUS, STEM_LENGTH, handle_spacing)
    stem[:, 2] += STEM_LENGTH / 2.0
    crossbar = cylinder_surface_points(CROSSBAR_RADIUS, CROSSBAR_LENGTH, handle_spacing)
    crossbar = crossbar[:, [0, 2, 1]]  # along the valve y axis
    crossbar[:, 2] += STEM_LENGTH / 2.0 + CROSSBAR_OFFSET
    handle = np.concatenate([stem, crossbar])
    for pose in layout.valve_poses.values():
        parts.append(_to_world(pose, handle))
    return parts


def _to_world(pose: pin.SE3, local_points: FloatArray) -> FloatArray:
    return local_points @ pose.rotation.T + pose.translation


def bop_points(spacing: float = RESOLUTION / 2.0) -> FloatArray:
    """Point cloud of the BOP surfaces (world frame) with sample spacing <= ``spacing`` [m]."""
    if not spacing > 0:
        raise SceneError(f"BOP sample spacing must be > 0, got {spacing}")
    parts = _frame_points(spacing) + _stack_points(spacing) + _equipment_points(spacing)
    parts += _panel_points(spacing)
    return np.concatenate(parts)


@functools.lru_cache(maxsize=1)
def bop_structure() -> OctreeMap:
    """The BOP octomap at 0.03 m (deterministic; built once per process, about 1 s).

    At depth 11 (0.96 m cells) it has about 200 occupied cells, as in the paper.
    """
    return OctreeMap.from_points(bop_points(RESOLUTION / 2.0), resolution=RESOLUTION)


# ================================================================================================
# layout
# ================================================================================================
@dataclass(frozen=True, eq=False)
class BopLayout:
    """Named places of the BOP scene (world frame NED) [m].

    Attributes:
        panel_pose: panel frame in the world: origin at the centre of the panel's back face,
            x axis = panel normal pointing out of the structure (world +x), y, z = world y, z.
            The panel box spans x in [0, 0.1], y in [-0.4, 0.4], z in [-0.25, 0.25].
        valve_poses: per valve, its frame in the world: origin at the stem base on the panel's
            front face, z axis = valve axis out of the panel (world +x), x axis = world +z,
            y axis = world -y (the crossbar direction when the valve is closed).
        bounds: (min corner, max corner) of the structure's bounding box.
        inspection_viewpoints: (4, 3) suggested vehicle positions, 2.75 m outside the centre
            of each frame face (north, east, south, west) at z = 1.
    """

    panel_pose: pin.SE3
    valve_poses: Mapping[str, pin.SE3]
    bounds: tuple[FloatArray, FloatArray]
    inspection_viewpoints: FloatArray

    @property
    def valve_names(self) -> tuple[str, ...]:
        """Names of the valves, ``valve1`` .. ``valve4``."""
        return tuple(self.valve_poses)

    def valve_pose(self, name: str) -> pin.SE3:
        """World pose of one valve (a copy).

        Raises:
            SceneError: unknown valve name.
        """
        try:
            return pin.SE3(self.valve_poses[name])
        except KeyError:
            raise SceneError(
                f"unknown valve {name!r}; the panel has {', '.join(self.valve_poses)}"
            ) from None

    def handle_tip(self, name: str) -> FloatArray:
        """World position of the crossbar centre of a valve handle (the tool's target).

        The crossbar sits at the stem tip, :math:`p = o + 0.12\\, z_{valve}`.
        """
        pose = self.valve_pose(name)
        return pose.translation + (STEM_LENGTH / 2.0 + CROSSBAR_OFFSET) * pose.rotation[:, 2]

    def handle_region(self, name: str, margin: float = 0.06) -> tuple[FloatArray, float]:
        """A ball enclosing a valve handle: (centre (3,), radius) [m].

        Centre at the middle of the stem, :math:`o + 0.06\\, z_{valve}`; radius the distance
        from there to the crossbar ends (:math:`\\sqrt{0.06^2 + 0.05^2} + 0.01 \\approx 0.088`)
        plus ``margin`` (default half a depth-14 cell, 0.06), so the ball holds the centres of
        the mode-2 cells that are occupied by the handle only. A mission removes the mode-2
        obstacles centred in it so the tool can touch the handle.
        """
        if not margin >= 0:
            raise SceneError(f"handle region margin must be >= 0, got {margin}")
        pose = self.valve_pose(name)
        center = pose.translation + (STEM_LENGTH / 2.0) * pose.rotation[:, 2]
        reach = math.hypot(CROSSBAR_OFFSET, CROSSBAR_LENGTH / 2.0) + CROSSBAR_RADIUS
        return center, reach + margin

    def intervention_position(self, name: str) -> FloatArray:
        """Suggested vehicle-centre position to turn a valve: 1.3 m out from the handle tip
        along the valve axis and 0.7 m above it.

        The arm tool reaches 1.2..1.5 m forward of the vehicle centre and 0.6..0.8 m below it;
        from there the vehicle (bow 0.71 m ahead of its centre) stays about 0.4 m outside the
        face beams while the arm reaches in over the mid beam.
        """
        pose = self.valve_pose(name)
        return (
            self.handle_tip(name)
            + INTERVENTION_STANDOFF * pose.rotation[:, 2]
            + np.array([0.0, 0.0, -INTERVENTION_HEIGHT])
        )


def _valve_rotation() -> FloatArray:
    """Valve axes in the panel frame: columns x_v = panel z, y_v = -panel y, z_v = panel x."""
    return np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])


@functools.lru_cache(maxsize=1)
def bop_layout() -> BopLayout:
    """Named places of the BOP scene (see :class:`BopLayout`)."""
    panel_pose = pin.SE3(np.eye(3), np.array(PANEL_ORIGIN_WORLD))
    valve_poses = {
        name: panel_pose * pin.SE3(_valve_rotation(), np.array(position))
        for name, position in VALVE_POSITIONS_PANEL.items()
    }
    half = FRAME_HALF_WIDTH + POST_SIDE / 2.0
    bounds = (np.array([-half, -half, FRAME_TOP_Z]), np.array([half, half, SEABED_Z]))
    reach = FRAME_HALF_WIDTH + POST_SIDE / 2.0 + INSPECTION_STANDOFF
    viewpoints = np.array(
        [
            [reach, 0.0, INSPECTION_Z],
            [0.0, reach, INSPECTION_Z],
            [-reach, 0.0, INSPECTION_Z],
            [0.0, -reach, INSPECTION_Z],
        ]
    )
    for array in (*bounds, viewpoints):
        array.setflags(write=False)
    return BopLayout(
        panel_pose=panel_pose,
        valve_poses=MappingProxyType(valve_poses),
        bounds=bounds,
        inspection_viewpoints=viewpoints,
    )
