"""Fit safety spheres (Simoni et al., Fig. 1) to the collision bodies of any URDF.

``tpqp spheres fit URDF --mode1 2+1 --mode2 9+2 --out FILE.yaml`` runs :func:`fit_spheres`
and writes a file that a mission's ``robot.spheres`` reads (:func:`tpqp.spheres.read_sphere_file`).
The bundled GIRONA 500 sets in :mod:`tpqp.spheres` are this module's output for
``urdf/girona500_arm.urdf`` (``scripts/fit_spheres.py --write`` puts them there).

A mode's plan ``V+A`` asks for ``V`` spheres on the vehicle (the URDF root link) and ``A`` on
the arm. With arm joints :math:`J_1 \\dots J_n` (one serial chain), the vehicle spheres wrap
the root link and the body of :math:`J_1` swept over :math:`J_1`'s range; arm sphere
:math:`i` rides on the body of :math:`J_{i+1}` and wraps the bodies of :math:`J_{i+1}` up to
the next host (the last one: to the end of the chain), swept over the joints after its own.
Mode 2 leaves the frames given as ``exempt`` outside (the jaw beyond the tool frame, which
may touch a valve); mode 1 wraps everything.

Method (every number printed comes from here):

1. Every collision body is sampled on a lattice that fills it: boxes on a Cartesian grid,
   cylinders on a (radius, angle, height) grid, spheres on a (radius, polar, azimuth) grid,
   all boundaries included; meshes on a Cartesian grid of the points inside (``trimesh``) plus
   their surface, every triangle split until its edges are at most the spacing. With cell
   sizes :math:`\\Delta_i` every point of the solid is within
   :math:`\\delta = \\tfrac12\\sqrt{\\sum_i \\Delta_i^2}` of a sample (for polar grids the
   angular cells are taken at the rim, the chord bound :math:`2\\sin(a/2) \\le a` giving the
   same formula; for a mesh a point whose nearest grid node lies outside is within
   :math:`\\delta` of the surface, and each surface point within one edge of a sample, so the
   bound is :math:`\\delta` plus the spacing).
2. Arm links are swept over the joints *after* the frame a sphere rides on: joint values on a
   grid with step :math:`\\Delta q_j` (ranges of :math:`2\\pi` or more are a full circle). A
   point at distance :math:`\\rho_j` from joint :math:`j`'s origin moves at most
   :math:`\\rho_j \\Delta q_j / 2` to the nearest grid value; these bounds add up along the
   chain. Prismatic joints are refused.
3. Spheres: a minimal enclosing ball of the hull of the points (arm), or of each cell of a
   k-means split of the points (vehicle: best of several seeds, then rounds that move each
   point to the ball where it lies deepest, relative to the radius or in metres, and refit).
   The radius gets a margin equal to the sampling bound of steps 1-2, so a sample at depth
   >= margin guarantees the whole neighbourhood it stands for: every point of the geometry is
   inside the union, for every configuration within the joint limits.
4. Centres are rounded to 1 mm, radii recomputed for the rounded centre and rounded *up* to
   1 mm.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from scipy.cluster.vq import kmeans2
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError

from tpqp.errors import SphereFitError
from tpqp.robot import Robot
from tpqp.spheres import SafetySphere, SphereFile

__all__ = [
    "FitSettings",
    "FittedSphere",
    "ModeFit",
    "SphereFit",
    "parse_plan",
    "fit_spheres",
    "fit_robot_spheres",
]

VEHICLE_SPACING = 0.01  # lattice cell for the vehicle bodies [m]
ARM_SPACING = 0.005  # lattice cell for the arm bodies [m]
JOINT_STEP = 0.005  # joint grid step [rad]
KMEANS_SEEDS = 8
REFINE_ROUNDS = 15
#: The GIRONA 500 plans: 2 vehicle + 1 arm sphere in mode 1, 9 + 2 in mode 2.
DEFAULT_PLANS: dict[int, tuple[int, int]] = {1: (2, 1), 2: (9, 2)}
_PLAN = re.compile(r"^\s*(\d+)\s*\+\s*(\d+)\s*$")


@dataclass(frozen=True)
class FitSettings:
    """Sampling resolution of a fit (the defaults fitted the GIRONA 500 sets).

    Attributes:
        vehicle_spacing: lattice cell of the vehicle bodies [m].
        arm_spacing: lattice cell of the arm bodies [m].
        joint_step: joint grid step [rad].
        kmeans_seeds: k-means starts tried for the vehicle split (fewer: a faster, looser fit).
        refine_rounds: most reassignment rounds per start.
    """

    vehicle_spacing: float = VEHICLE_SPACING
    arm_spacing: float = ARM_SPACING
    joint_step: float = JOINT_STEP
    kmeans_seeds: int = KMEANS_SEEDS
    refine_rounds: int = REFINE_ROUNDS

    def __post_init__(self) -> None:
        for name in ("kmeans_seeds", "refine_rounds"):
            count = getattr(self, name)
            if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 100:
                raise SphereFitError(f"{name} must be an integer within 1 .. 100, got {count!r}")
        for name in ("vehicle_spacing", "arm_spacing", "joint_step"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SphereFitError(f"{name} must be a number, got {value!r}")
            if not (math.isfinite(value) and 1e-4 <= value <= 0.5):
                raise SphereFitError(f"{name} must be within 1e-4 .. 0.5, got {value!r}")


@dataclass(frozen=True)
class FittedSphere:
    """One fitted sphere and the sampling bound its radius includes."""

    name: str
    frame: str
    offset: tuple[float, float, float]
    radius: float
    margin: float  # [m] the sampling bound added to the radius
    wraps: tuple[str, ...]  # frames whose collision bodies it wraps


@dataclass(frozen=True)
class ModeFit:
    """The spheres of one mode."""

    mode: int
    spheres: tuple[FittedSphere, ...]
    vehicle_frame: str

    @property
    def vehicle_volume(self) -> float:
        """Summed volume of the vehicle spheres [m^3]."""
        return sum(
            4 / 3 * math.pi * s.radius**3 for s in self.spheres if s.frame == self.vehicle_frame
        )

    @property
    def volume(self) -> float:
        """Summed volume of all the spheres [m^3]."""
        return sum(4 / 3 * math.pi * s.radius**3 for s in self.spheres)


@dataclass(frozen=True)
class SphereFit:
    """The result of :func:`fit_spheres`: per-mode spheres, the robot and the exempt frames."""

    robot: str
    modes: dict[int, ModeFit]
    exempt: tuple[str, ...]
    collision_volume: float  # [m^3] summed volume of the robot's collision bodies

    @property
    def vehicle_volume_ratio(self) -> float | None:
        """Vehicle volume of mode 2 over mode 1 (None without both modes)."""
        if 1 not in self.modes or 2 not in self.modes:
            return None
        return self.modes[2].vehicle_volume / self.modes[1].vehicle_volume

    def sphere_file(self) -> SphereFile:
        """The fit as sphere-file content (what ``--out`` writes)."""
        sets = {
            mode: tuple(SafetySphere(s.name, s.frame, s.offset, s.radius) for s in fit.spheres)
            for mode, fit in self.modes.items()
        }
        report: dict[str, object] = {}
        for mode, fit in self.modes.items():
            report[f"mode{mode}_margins_mm"] = [round(s.margin * 1000.0, 2) for s in fit.spheres]
            report[f"mode{mode}_volume_m3"] = round(fit.volume, 5)
            report[f"mode{mode}_vehicle_volume_m3"] = round(fit.vehicle_volume, 5)
        ratio = self.vehicle_volume_ratio
        if ratio is not None:
            report["vehicle_volume_ratio_mode2_over_mode1"] = round(ratio, 3)
        report["collision_volume_m3"] = round(self.collision_volume, 5)
        return SphereFile(self.robot, sets, self.exempt, report)

    def summary(self) -> str:
        """Margins and volumes, one line per sphere and per mode."""
        lines = []
        for mode, fit in self.modes.items():
            for s in fit.spheres:
                lines.append(
                    f"mode {mode}: {s.name} on {s.frame} r = {s.radius:.3f} m, "
                    f"margin {s.margin * 1000:.2f} mm, wraps {', '.join(s.wraps)}"
                )
            lines.append(
                f"mode {mode}: {len(fit.spheres)} spheres, vehicle volume "
                f"{fit.vehicle_volume:.4f} m^3, total {fit.volume:.4f} m^3 "
                f"({fit.volume / self.collision_volume:.1f} x the collision bodies' "
                f"{self.collision_volume:.4f} m^3)"
            )
        ratio = self.vehicle_volume_ratio
        if ratio is not None:
            lines.append(f"vehicle volume ratio mode 2 / mode 1: {ratio:.3f}")
        return "\n".join(lines)


@dataclass
class _Samples:
    """Points (n, 3) with the distance bound ``error`` to any point they stand for."""

    points: np.ndarray
    error: float


def parse_plan(text: str, option: str = "plan") -> tuple[int, int]:
    """``"9+2"`` -> (9, 2): vehicle and arm sphere counts.

    Raises:
        SphereFitError: Not ``V+A`` with ``V >= 1`` and ``A >= 1``.
    """
    match = _PLAN.match(str(text))
    if match is None:
        raise SphereFitError(
            f"{option} must read V+A (vehicle + arm spheres), e.g. 9+2; got {text!r}"
        )
    vehicle, arm = int(match.group(1)), int(match.group(2))
    if not (1 <= vehicle <= 64 and 1 <= arm <= 16):
        raise SphereFitError(
            f"{option} {text!r}: 1..64 vehicle spheres and 1..16 arm spheres are allowed"
        )
    return vehicle, arm


def _grid_bound(cells: Sequence[float]) -> float:
    return 0.5 * math.sqrt(sum(c * c for c in cells))


def _lattice(geometry: coal.CollisionGeometry, spacing: float, name: str) -> _Samples:
    """Points filling a collision body (its own frame) with their fill radius."""
    if isinstance(geometry, coal.Box):
        axes, cells = [], []
        for half in geometry.halfSide:
            n = max(2, math.ceil(2.0 * half / spacing) + 1)
            axes.append(np.linspace(-half, half, n))
            cells.append(2.0 * half / (n - 1))
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return _Samples(grid, _grid_bound(cells))
    if isinstance(geometry, coal.Cylinder):
        radius, half = geometry.radius, geometry.halfLength
        n_rho = max(2, math.ceil(radius / spacing) + 1)
        n_theta = max(8, math.ceil(2.0 * math.pi * radius / spacing))
        n_z = max(2, math.ceil(2.0 * half / spacing) + 1)
        rho = np.linspace(0.0, radius, n_rho)
        theta = np.linspace(0.0, 2.0 * math.pi, n_theta, endpoint=False)
        z = np.linspace(-half, half, n_z)
        r_grid, t_grid, z_grid = np.meshgrid(rho, theta, z, indexing="ij")
        grid = np.stack(
            [r_grid * np.cos(t_grid), r_grid * np.sin(t_grid), z_grid], axis=-1
        ).reshape(-1, 3)
        polar = (radius / (n_rho - 1), radius * 2.0 * math.pi / n_theta, 2.0 * half / (n_z - 1))
        return _Samples(grid, _grid_bound(polar))
    if isinstance(geometry, coal.Sphere):
        radius = geometry.radius
        n_rho = max(2, math.ceil(radius / spacing) + 1)
        n_phi = max(5, math.ceil(math.pi * radius / spacing) + 1)
        n_theta = max(8, math.ceil(2.0 * math.pi * radius / spacing))
        rho = np.linspace(0.0, radius, n_rho)
        phi = np.linspace(0.0, math.pi, n_phi)
        theta = np.linspace(0.0, 2.0 * math.pi, n_theta, endpoint=False)
        r_grid, p_grid, t_grid = np.meshgrid(rho, phi, theta, indexing="ij")
        grid = np.stack(
            [
                r_grid * np.sin(p_grid) * np.cos(t_grid),
                r_grid * np.sin(p_grid) * np.sin(t_grid),
                r_grid * np.cos(p_grid),
            ],
            axis=-1,
        ).reshape(-1, 3)
        spherical = (
            radius / (n_rho - 1),
            radius * math.pi / (n_phi - 1),
            radius * 2.0 * math.pi / n_theta,
        )
        return _Samples(grid, _grid_bound(spherical))
    if isinstance(geometry, coal.BVHModelBase):
        return _mesh_lattice(geometry, spacing, name)
    raise SphereFitError(
        f"collision body '{name}' is a {type(geometry).__name__}; sphere fitting samples boxes, "
        "cylinders, spheres and meshes"
    )


def _mesh_lattice(geometry: coal.BVHModelBase, spacing: float, name: str) -> _Samples:
    """Grid points inside a closed mesh plus its surface, each triangle split to ``spacing``."""
    import trimesh

    vertices = np.array(geometry.vertices(), dtype=float)
    faces = np.array(
        [
            [int(t[k]) for k in range(3)]
            for t in (geometry.tri_indices(i) for i in range(geometry.num_tris))
        ],
        dtype=int,
    )
    if len(faces) == 0:
        raise SphereFitError(f"collision mesh '{name}' has no triangles")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    surface = [vertices]
    for a, b, c in vertices[faces]:
        longest = max(np.linalg.norm(b - a), np.linalg.norm(c - b), np.linalg.norm(a - c))
        n = max(1, math.ceil(longest / spacing))
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        u, v = i[keep] / n, j[keep] / n
        surface.append(a + np.outer(u, b - a) + np.outer(v, c - a))
    lower, upper = vertices.min(axis=0), vertices.max(axis=0)
    axes, cells = [], []
    for lo, hi in zip(lower, upper, strict=True):
        n = max(2, math.ceil((hi - lo) / spacing) + 1)
        axes.append(np.linspace(lo, hi, n))
        cells.append(max((hi - lo) / (n - 1), 1e-12))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    # an open mesh has no inside to speak of: its surface samples are all there is to wrap
    grid = grid[mesh.contains(grid)] if mesh.is_watertight else grid[:0]
    # a surface point is within `spacing` of a sample (every split triangle's edge <= spacing)
    return _Samples(np.vstack([grid, *surface]), _grid_bound(cells) + spacing)


def _transform(placement: pin.SE3, points: np.ndarray) -> np.ndarray:
    return points @ placement.rotation.T + placement.translation


def _joint_grid(model: pin.Model, joint: int, step: float) -> np.ndarray:
    """Grid of joint values (full circle when the range spans 2 pi or more)."""
    iq = model.joints[joint].idx_q
    lower, upper = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    if upper - lower >= 2.0 * math.pi:
        n = math.ceil(2.0 * math.pi / step)
        return np.linspace(-math.pi, math.pi, n, endpoint=False)
    n = math.ceil((upper - lower) / step) + 1
    return np.linspace(lower, upper, n)


def _joint_motion(model: pin.Model, joint: int, value: float) -> pin.SE3:
    """Placement of joint ``joint`` in its parent joint's frame at joint value ``value``."""
    data = model.createData()
    q = pin.neutral(model)
    q[model.joints[joint].idx_q] = value
    pin.forwardKinematics(model, data, q)
    return pin.SE3(data.liMi[joint])


class _Fitter:
    """One robot's samples and sweeps (kept per fit so a body is sampled once per spacing)."""

    def __init__(self, robot: Robot, settings: FitSettings) -> None:
        self.robot = robot
        self.model = robot.model
        self.settings = settings

    def geometry_samples(self, frames: tuple[str, ...], spacing: float) -> dict[int, _Samples]:
        """Lattice points of the collision bodies on ``frames``, per joint, in the joint frame."""
        model = self.model
        per_joint: dict[int, list[np.ndarray]] = {}
        errors: dict[int, float] = {}
        for obj in self.robot.collision_model.geometryObjects:
            if model.frames[obj.parentFrame].name not in frames:
                continue
            samples = _lattice(obj.geometry, spacing, obj.name)
            per_joint.setdefault(obj.parentJoint, []).append(
                _transform(obj.placement, samples.points)
            )
            errors[obj.parentJoint] = max(errors.get(obj.parentJoint, 0.0), samples.error)
        return {j: _Samples(np.vstack(p), errors[j]) for j, p in per_joint.items()}

    def swept(
        self, host_joint: int, frames: tuple[str, ...], spacing: float, reduce_to_hull: bool
    ) -> _Samples:
        """Points of the bodies on ``frames`` in ``host_joint``'s frame over the distal joints."""
        model = self.model
        per_joint = self.geometry_samples(frames, spacing)
        if not per_joint:
            raise SphereFitError(f"no collision body on frames {list(frames)} to wrap")
        deepest = max(per_joint)
        current = per_joint[deepest]
        for joint in range(deepest, host_joint, -1):
            reach = float(np.max(np.linalg.norm(current.points, axis=1))) + current.error
            grid = _joint_grid(model, joint, self.settings.joint_step)
            full_circle = grid[-1] - grid[0] < 2.0 * math.pi and not np.isclose(
                grid[-1], model.upperPositionLimit[model.joints[joint].idx_q]
            )
            step = 2.0 * math.pi / grid.size if full_circle else float(np.max(np.diff(grid)))
            moved = np.vstack(
                [_transform(_joint_motion(model, joint, v), current.points) for v in grid]
            )
            error = current.error + reach * step / 2.0
            if joint - 1 in per_joint:
                moved = np.vstack([moved, per_joint[joint - 1].points])
                error = max(error, per_joint[joint - 1].error)
            if reduce_to_hull:
                moved = _hull_points(moved)
            current = _Samples(moved, error)
        return current


def _hull_points(points: np.ndarray) -> np.ndarray:
    """The vertices of the points' convex hull (all the points when they are flat: a panel's
    face, a cluster on one plane, where qhull finds no volume)."""
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:
        return points


def _enclosing_ball(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Near-minimal enclosing ball (centre, radius); the radius is exact for the centre."""
    if len(points) > 8:
        points = _hull_points(points)
    start = 0.5 * (points.min(axis=0) + points.max(axis=0))
    # minimise t subject to t >= |p_i - c|^2 over x = (c, t)
    ones = np.ones((len(points), 1))
    result = minimize(
        lambda x: x[3],
        np.append(start, np.max(np.sum((points - start) ** 2, axis=1))),
        jac=lambda x: np.array([0.0, 0.0, 0.0, 1.0]),
        constraints={
            "type": "ineq",
            "fun": lambda x: x[3] - np.sum((points - x[:3]) ** 2, axis=1),
            "jac": lambda x: np.hstack([2.0 * (points - x[:3]), ones]),
        },
        method="SLSQP",
        options={"maxiter": 300, "ftol": 1e-12},
    )
    center = result.x[:3]
    return center, float(np.max(np.linalg.norm(points - center, axis=1)))


def _rounded_sphere(points: np.ndarray, margin: float) -> tuple[np.ndarray, float]:
    """Ball enclosing ``points`` with ``margin``, centre rounded to 1 mm, radius rounded up."""
    center, _ = _enclosing_ball(points)
    center = np.round(center, 3)
    radius = float(np.max(np.linalg.norm(points - center, axis=1))) + margin
    return center, math.ceil(radius * 1000.0 - 1e-9) / 1000.0


def _distances(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """(n, k) Euclidean distances without an (n, k, 3) temporary."""
    squared = (
        np.sum(points**2, axis=1)[:, None]
        - 2.0 * points @ centers.T
        + np.sum(centers**2, axis=1)[None, :]
    )
    return np.sqrt(np.maximum(squared, 0.0))


def _split_cover(
    points: np.ndarray, k: int, margin: float, settings: FitSettings
) -> list[tuple[np.ndarray, float]]:
    """k balls covering ``points`` (each with ``margin``) of small summed volume."""
    best: list[tuple[np.ndarray, float]] = []
    best_volume = math.inf
    rng = np.random.default_rng(0)
    subsample = points[rng.choice(len(points), size=min(len(points), 60000), replace=False)]
    for seed, rule in itertools.product(range(settings.kmeans_seeds), ("relative", "absolute")):
        centroids, _ = kmeans2(subsample, k, seed=seed, minit="++")
        labels = np.argmin(_distances(points, centroids), axis=1)
        if len(np.unique(labels)) < k:
            continue
        for _ in range(settings.refine_rounds):
            balls = [_enclosing_ball(points[labels == i]) for i in range(k)]
            centers = np.array([c for c, _ in balls])
            radii = np.array([r for _, r in balls])
            gap = _distances(points, centers)
            gap = gap / radii if rule == "relative" else gap - radii
            new_labels = np.argmin(gap, axis=1)
            if np.array_equal(new_labels, labels) or len(np.unique(new_labels)) < k:
                break
            labels = new_labels
        spheres = [_rounded_sphere(points[labels == i], margin) for i in range(k)]
        volume = sum(r**3 for _, r in spheres)
        if volume < best_volume:
            best, best_volume = spheres, volume
    if not best:
        raise SphereFitError(f"could not split the vehicle's points into {k} spheres")
    return best


def _arm_names(count: int) -> list[str]:
    """Names of the arm spheres: ``arm``; ``arm_upper``, ``arm_wrist``; ``arm_upper``,
    ``arm_1`` .. ``arm_wrist`` for more."""
    if count == 1:
        return ["arm"]
    return ["arm_upper", *(f"arm_{i}" for i in range(1, count - 1)), "arm_wrist"]


def _arm_chain(robot: Robot) -> list[int]:
    """Indices of the arm's joints in the fixed-base model: one serial chain of revolute joints."""
    model = robot.model
    joints = [j for j in range(1, model.njoints) if model.joints[j].nv > 0]
    for j in joints:
        if j > 1 and model.parents[j] != j - 1:
            raise SphereFitError(
                f"joint '{model.names[j]}' does not follow '{model.names[j - 1]}': sphere "
                "fitting needs the arm to be one serial chain"
            )
        shortname = model.joints[j].shortname()
        if "Prismatic" in shortname or "PX" in shortname[-2:] or model.joints[j].nv != 1:
            raise SphereFitError(
                f"joint '{model.names[j]}' ({shortname}) is not revolute: sphere fitting sweeps "
                "revolute joints"
            )
    return joints


def _geometry_frames(robot: Robot, joints: Sequence[int]) -> tuple[str, ...]:
    """BODY frames on ``joints`` that carry collision geometry, in collision-model order."""
    model = robot.model
    names: dict[str, None] = {}
    for obj in robot.collision_model.geometryObjects:
        frame = model.frames[obj.parentFrame]
        if frame.type == pin.FrameType.BODY and frame.parentJoint in joints:
            names.setdefault(str(frame.name), None)
    return tuple(names)


def fit_robot_spheres(
    robot: Robot,
    plans: dict[int, tuple[int, int]] | None = None,
    exempt: Sequence[str] = (),
    settings: FitSettings | None = None,
    log: bool = False,
) -> SphereFit:
    """Fit the safety spheres of each mode to ``robot`` (loaded with ``base="fixed"``).

    Args:
        robot: The robot, its URDF root as the world (``base="fixed"``).
        plans: Mode -> (vehicle spheres, arm spheres); default :data:`DEFAULT_PLANS`.
        exempt: Frames mode 2 leaves outside (they must lie beyond the last arm joint).
        settings: Sampling resolution.
        log: Print progress (the script's and the CLI's output).

    Raises:
        SphereFitError: Not a fixed-base robot, no arm joints, a plan with more arm spheres
            than arm joints after the first, an unknown or misplaced exempt frame, a collision
            body that cannot be sampled.
    """
    if robot.base != "fixed":
        raise SphereFitError(
            f"fit the spheres on the URDF alone (base='fixed'), not on a '{robot.base}' base"
        )
    settings = settings or FitSettings()
    plans = dict(DEFAULT_PLANS if plans is None else plans)
    model = robot.model
    joints = _arm_chain(robot)
    if len(joints) < 2:
        raise SphereFitError(
            f"robot '{robot.name}' has {len(joints)} arm joint(s); sphere fitting needs a vehicle "
            "and an arm of two joints or more"
        )
    frame_names = [f.name for f in model.frames]
    for name in exempt:
        if name not in frame_names:
            raise SphereFitError(
                f"exempt frame '{name}' is not in robot '{robot.name}'; its frames: "
                + ", ".join(sorted(set(frame_names)))
            )
        if model.frames[robot.frame_id(name)].parentJoint != joints[-1]:
            raise SphereFitError(
                f"exempt frame '{name}' must ride on the last arm joint "
                f"'{model.names[joints[-1]]}' (the parts beyond the tool that touch a valve)"
            )
    for mode, (_, n_arm) in plans.items():
        if n_arm > len(joints) - 1:
            raise SphereFitError(
                f"mode {mode}: {n_arm} arm spheres need {n_arm + 1} arm joints; robot "
                f"'{robot.name}' has {len(joints)}"
            )
    vehicle_frame = model.frames[robot.frame_id(_root_link(robot))].name
    modes: dict[int, ModeFit] = {}
    for mode, (n_vehicle, n_arm) in plans.items():
        fitter = _Fitter(robot, settings)
        skip = set(exempt) if mode == 2 else set()
        vehicle_frames = _geometry_frames(robot, [0, joints[0]])
        vehicle = fitter.swept(0, vehicle_frames, settings.vehicle_spacing, reduce_to_hull=False)
        root = pin.SE3(model.frames[robot.frame_id(vehicle_frame)].placement)
        points = _transform(root.inverse(), vehicle.points)
        if log:
            print(
                f"mode {mode}: vehicle frames {vehicle_frames}, {len(points)} points, "
                f"margin {vehicle.error * 1000:.2f} mm"
            )
        spheres = [
            FittedSphere(
                f"vehicle_{i}", vehicle_frame, _offset(c), r, vehicle.error, vehicle_frames
            )
            for i, (c, r) in enumerate(_split_cover(points, n_vehicle, vehicle.error, settings))
        ]
        hosts = joints[1 : n_arm + 1]
        for index, (name, host_joint) in enumerate(zip(_arm_names(n_arm), hosts, strict=True)):
            last = index == n_arm - 1
            wrapped_joints = joints[index + 1 :] if last else [host_joint]
            frames = tuple(f for f in _geometry_frames(robot, wrapped_joints) if f not in skip)
            host = _geometry_frames(robot, [host_joint])
            host_frame = host[0] if host else _body_frame(robot, host_joint)
            frame = model.frames[robot.frame_id(host_frame)]
            sweep = fitter.swept(
                frame.parentJoint, frames, settings.arm_spacing, reduce_to_hull=True
            )
            local = _transform(pin.SE3(frame.placement).inverse(), sweep.points)
            center, radius = _rounded_sphere(local, sweep.error)
            if log:
                print(
                    f"mode {mode}: {name} on {host_frame} wraps {frames}, "
                    f"margin {sweep.error * 1000:.2f} mm"
                )
            spheres.append(
                FittedSphere(name, host_frame, _offset(center), radius, sweep.error, frames)
            )
        modes[mode] = ModeFit(mode, tuple(spheres), vehicle_frame)
    return SphereFit(robot.name, modes, tuple(exempt), _collision_volume(robot))


def _offset(center: np.ndarray) -> tuple[float, float, float]:
    return (float(center[0]), float(center[1]), float(center[2]))


def _root_link(robot: Robot) -> str:
    """The URDF root link (the first BODY frame on the universe joint)."""
    for frame in robot.model.frames:
        if frame.type == pin.FrameType.BODY and frame.parentJoint == 0:
            return str(frame.name)
    raise SphereFitError(f"robot '{robot.name}' has no root link")


def _body_frame(robot: Robot, joint: int) -> str:
    for frame in robot.model.frames:
        if frame.type == pin.FrameType.BODY and frame.parentJoint == joint:
            return str(frame.name)
    raise SphereFitError(f"joint '{robot.model.names[joint]}' carries no link")


def _collision_volume(robot: Robot) -> float:
    """Summed volume of the collision bodies [m^3] (the volume ratio's denominator)."""
    total = 0.0
    for obj in robot.collision_model.geometryObjects:
        geometry = obj.geometry
        if isinstance(geometry, coal.Box):
            total += float(np.prod(2.0 * np.asarray(geometry.halfSide)))
        elif isinstance(geometry, coal.Cylinder):
            total += math.pi * geometry.radius**2 * 2.0 * geometry.halfLength
        elif isinstance(geometry, coal.Sphere):
            total += 4.0 / 3.0 * math.pi * geometry.radius**3
        elif isinstance(geometry, coal.BVHModelBase):
            total += abs(float(geometry.computeVolume()))
    return total


def fit_spheres(
    urdf: str | Path,
    plans: dict[int, tuple[int, int]] | None = None,
    exempt: Sequence[str] = (),
    settings: FitSettings | None = None,
    package_dirs: Sequence[str | Path] | None = None,
    log: bool = False,
) -> SphereFit:
    """Load ``urdf`` with its root fixed and fit its spheres (:func:`fit_robot_spheres`)."""
    robot = Robot.from_urdf(urdf, base="fixed", package_dirs=package_dirs)
    return fit_robot_spheres(robot, plans, exempt, settings, log)
