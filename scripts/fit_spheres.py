"""Fit the GIRONA 500 safety spheres (Simoni et al., Fig. 1) to the URDF collision geometry.

Usage::

    python scripts/fit_spheres.py            # print the sphere sets as Python constants
    python scripts/fit_spheres.py --write    # also replace the block in src/tpqp/spheres.py

Method (every number printed comes from here):

1. Every collision primitive (box, cylinder) is sampled on a lattice that fills the solid:
   boxes on a Cartesian grid, cylinders on a (radius, angle, height) grid, all boundaries
   included. With cell sizes :math:`\\Delta_i` every point of the solid is within
   :math:`\\delta = \\tfrac12\\sqrt{\\sum_i \\Delta_i^2}` of a sample (for the polar grid the
   angular cell is :math:`r\\,\\Delta\\theta` at the rim; the chord bound
   :math:`2\\sin(a/2) \\le a` gives the same formula).
2. Arm links are swept over the joints *after* the frame a sphere rides on: joint values on a
   grid with step :math:`\\Delta q_j` (ranges of :math:`2\\pi` or more are a full circle). A point
   at distance :math:`\\rho_j` from joint :math:`j`'s origin moves at most
   :math:`\\rho_j \\Delta q_j / 2` to the nearest grid value; these bounds add up along the chain.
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

import argparse
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from scipy.cluster.vq import kmeans2
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from tpqp.resources import girona500_urdf
from tpqp.robot import Robot

VEHICLE_SPACING = 0.01  # lattice cell for the vehicle primitives [m]
ARM_SPACING = 0.005  # lattice cell for the arm primitives [m]
JOINT_STEP = 0.005  # joint grid step [rad]
KMEANS_SEEDS = 8
REFINE_ROUNDS = 15
SPHERES_FILE = Path(__file__).resolve().parents[1] / "src" / "tpqp" / "spheres.py"

#: Per mode: number of vehicle spheres, and arm spheres as (name, host frame, wrapped frames).
#: Geometry on frames upstream of the first arm host (base_link, arm_base, link1) is wrapped by
#: the vehicle spheres, swept over joint 1.
MODE_PLANS: dict[int, tuple[int, tuple[tuple[str, str, tuple[str, ...]], ...]]] = {
    1: (2, (("arm", "link2", ("link2", "link3", "link4", "ft_sensor", "jaw")),)),
    2: (
        9,
        (
            ("arm_upper", "link2", ("link2",)),
            ("arm_wrist", "link3", ("link3", "link4", "ft_sensor")),
        ),
    ),
}


@dataclass
class Samples:
    """Points (n, 3) with the distance bound ``error`` to any point they stand for."""

    points: np.ndarray
    error: float


def lattice(geometry: coal.CollisionGeometry, spacing: float) -> Samples:
    """Points filling a box or a z-axis cylinder (its own frame) with their fill radius."""
    if isinstance(geometry, coal.Box):
        axes, cells = [], []
        for half in geometry.halfSide:
            n = max(2, math.ceil(2.0 * half / spacing) + 1)
            axes.append(np.linspace(-half, half, n))
            cells.append(2.0 * half / (n - 1))
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return Samples(grid, 0.5 * math.sqrt(sum(c * c for c in cells)))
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
        cells = (radius / (n_rho - 1), radius * 2.0 * math.pi / n_theta, 2.0 * half / (n_z - 1))
        return Samples(grid, 0.5 * math.sqrt(sum(c * c for c in cells)))
    raise TypeError(f"unsupported collision primitive {type(geometry).__name__}")


def transform(placement: pin.SE3, points: np.ndarray) -> np.ndarray:
    """Apply a placement to (n, 3) points."""
    return points @ placement.rotation.T + placement.translation


def joint_grid(model: pin.Model, joint: int) -> np.ndarray:
    """Grid of joint values (full circle when the range spans 2 pi or more)."""
    iq = model.joints[joint].idx_q
    lower, upper = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    if upper - lower >= 2.0 * math.pi:
        n = math.ceil(2.0 * math.pi / JOINT_STEP)
        return np.linspace(-math.pi, math.pi, n, endpoint=False)
    n = math.ceil((upper - lower) / JOINT_STEP) + 1
    return np.linspace(lower, upper, n)


def joint_motion(model: pin.Model, joint: int, value: float) -> pin.SE3:
    """Placement of joint ``joint`` in its parent joint's frame at joint value ``value``."""
    data = model.createData()
    q = pin.neutral(model)
    q[model.joints[joint].idx_q] = value
    pin.forwardKinematics(model, data, q)
    return pin.SE3(data.liMi[joint])


def geometry_samples(robot: Robot, frames: tuple[str, ...], spacing: float) -> dict[int, Samples]:
    """Lattice points of the collision objects on ``frames``, per joint, in the joint frame."""
    model = robot.model
    per_joint: dict[int, list[np.ndarray]] = {}
    errors: dict[int, float] = {}
    for obj in robot.collision_model.geometryObjects:
        if model.frames[obj.parentFrame].name not in frames:
            continue
        samples = lattice(obj.geometry, spacing)
        per_joint.setdefault(obj.parentJoint, []).append(transform(obj.placement, samples.points))
        errors[obj.parentJoint] = max(errors.get(obj.parentJoint, 0.0), samples.error)
    return {j: Samples(np.vstack(p), errors[j]) for j, p in per_joint.items()}


def swept(
    robot: Robot, host_joint: int, frames: tuple[str, ...], spacing: float, reduce_to_hull: bool
) -> Samples:
    """Points of the geometry on ``frames`` in ``host_joint``'s frame over the distal joints."""
    model = robot.model
    per_joint = geometry_samples(robot, frames, spacing)
    deepest = max(per_joint)
    current = per_joint[deepest]
    for joint in range(deepest, host_joint, -1):
        reach = float(np.max(np.linalg.norm(current.points, axis=1))) + current.error
        grid = joint_grid(model, joint)
        full_circle = grid[-1] - grid[0] < 2.0 * math.pi and not np.isclose(
            grid[-1], model.upperPositionLimit[model.joints[joint].idx_q]
        )
        step = 2.0 * math.pi / grid.size if full_circle else float(np.max(np.diff(grid)))
        moved = np.vstack([transform(joint_motion(model, joint, v), current.points) for v in grid])
        error = current.error + reach * step / 2.0
        if joint - 1 in per_joint:
            moved = np.vstack([moved, per_joint[joint - 1].points])
            error = max(error, per_joint[joint - 1].error)
        if reduce_to_hull:
            moved = moved[ConvexHull(moved).vertices]
        current = Samples(moved, error)
    return current


def enclosing_ball(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Near-minimal enclosing ball (centre, radius); the radius is exact for the centre."""
    if len(points) > 8:
        points = points[ConvexHull(points).vertices]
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


def rounded_sphere(points: np.ndarray, margin: float) -> tuple[np.ndarray, float]:
    """Ball enclosing ``points`` with ``margin``, centre rounded to 1 mm, radius rounded up."""
    center, _ = enclosing_ball(points)
    center = np.round(center, 3)
    radius = float(np.max(np.linalg.norm(points - center, axis=1))) + margin
    return center, math.ceil(radius * 1000.0 - 1e-9) / 1000.0


def distances(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """(n, k) Euclidean distances without an (n, k, 3) temporary."""
    squared = (
        np.sum(points**2, axis=1)[:, None]
        - 2.0 * points @ centers.T
        + np.sum(centers**2, axis=1)[None, :]
    )
    return np.sqrt(np.maximum(squared, 0.0))


def split_cover(points: np.ndarray, k: int, margin: float) -> list[tuple[np.ndarray, float]]:
    """k balls covering ``points`` (each with ``margin``) of small summed volume."""
    best: list[tuple[np.ndarray, float]] = []
    best_volume = math.inf
    rng = np.random.default_rng(0)
    subsample = points[rng.choice(len(points), size=min(len(points), 60000), replace=False)]
    for seed, rule in itertools.product(range(KMEANS_SEEDS), ("relative", "absolute")):
        centroids, _ = kmeans2(subsample, k, seed=seed, minit="++")
        labels = np.argmin(distances(points, centroids), axis=1)
        if len(np.unique(labels)) < k:
            continue
        for _ in range(REFINE_ROUNDS):
            balls = [enclosing_ball(points[labels == i]) for i in range(k)]
            centers = np.array([c for c, _ in balls])
            radii = np.array([r for _, r in balls])
            gap = distances(points, centers)
            gap = gap / radii if rule == "relative" else gap - radii
            new_labels = np.argmin(gap, axis=1)
            if np.array_equal(new_labels, labels) or len(np.unique(new_labels)) < k:
                break
            labels = new_labels
        spheres = [rounded_sphere(points[labels == i], margin) for i in range(k)]
        volume = sum(r**3 for _, r in spheres)
        if volume < best_volume:
            best, best_volume = spheres, volume
    return best


def fit_mode(robot: Robot, mode: int) -> list[tuple[str, str, np.ndarray, float]]:
    """(name, frame, offset, radius) of the spheres of ``mode``."""
    model = robot.model
    n_vehicle, arm_plan = MODE_PLANS[mode]
    first_host_joint = min(model.frames[robot.frame_id(h)].parentJoint for _, h, _ in arm_plan)
    vehicle_frames = tuple(
        f.name
        for f in model.frames
        if f.type == pin.FrameType.BODY and f.parentJoint < first_host_joint
    )
    vehicle = swept(robot, 0, vehicle_frames, VEHICLE_SPACING, reduce_to_hull=False)
    base_link = pin.SE3(model.frames[robot.frame_id("base_link")].placement)
    points = transform(base_link.inverse(), vehicle.points)
    print(
        f"mode {mode}: vehicle frames {vehicle_frames}, {len(points)} points, "
        f"margin {vehicle.error * 1000:.2f} mm"
    )
    result = [
        (f"vehicle_{i}", "base_link", c, r)
        for i, (c, r) in enumerate(split_cover(points, n_vehicle, vehicle.error))
    ]
    for name, host, frames in arm_plan:
        frame = model.frames[robot.frame_id(host)]
        sweep = swept(robot, frame.parentJoint, frames, ARM_SPACING, reduce_to_hull=True)
        local = transform(pin.SE3(frame.placement).inverse(), sweep.points)
        center, radius = rounded_sphere(local, sweep.error)
        print(f"mode {mode}: {name} on {host} wraps {frames}, margin {sweep.error * 1000:.2f} mm")
        result.append((name, host, center, radius))
    return result


def render(sets: dict[int, list[tuple[str, str, np.ndarray, float]]]) -> str:
    """The Python block for src/tpqp/spheres.py."""
    lines = ["GIRONA500_SPHERES: dict[int, tuple[SafetySphere, ...]] = {"]
    for mode, spheres in sets.items():
        lines.append(f"    {mode}: (")
        for name, frame, c, r in spheres:
            offset = ", ".join(f"{v + 0.0:.3f}" if abs(v) >= 5e-4 else "0.000" for v in c)
            lines.append(f'        SafetySphere("{name}", "{frame}", ({offset}), {r:.3f}),')
        lines.append("    ),")
    lines.append("}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--write", action="store_true", help="update src/tpqp/spheres.py")
    args = parser.parse_args()
    robot = Robot.from_urdf(girona500_urdf(), base="fixed")
    sets = {mode: fit_mode(robot, mode) for mode in MODE_PLANS}
    for mode, spheres in sets.items():
        vehicle = sum(4 / 3 * math.pi * r**3 for _, f, _, r in spheres if f == "base_link")
        total = sum(4 / 3 * math.pi * r**3 for *_, r in spheres)
        print(
            f"mode {mode}: {len(spheres)} spheres, vehicle volume {vehicle:.4f} m^3, "
            f"total {total:.4f} m^3"
        )
    vehicle_volume = {m: sum(r**3 for _, f, _, r in s if f == "base_link") for m, s in sets.items()}
    print(f"vehicle volume ratio mode 2 / mode 1: {vehicle_volume[2] / vehicle_volume[1]:.3f}")
    block = render(sets)
    print(block)
    if args.write:
        text = SPHERES_FILE.read_text()
        pattern = re.compile(r"(# BEGIN FITTED SPHERES\n).*?(\n# END FITTED SPHERES)", re.S)
        SPHERES_FILE.write_text(pattern.sub(lambda m: m.group(1) + block + m.group(2), text))
        print(f"wrote {SPHERES_FILE}")


if __name__ == "__main__":
    main()
