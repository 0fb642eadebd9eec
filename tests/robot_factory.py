"""A third I-AUV written by the tests themselves: a torpedo-shaped vehicle (a cylinder hull, a
spherical nose, a mesh fin) with a 5-joint arm and a jaw, and random points in collision
bodies (box, cylinder, sphere, mesh) for the independent coverage checks."""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np

ARM_JOINTS = ("yaw_joint", "lift", "bend", "twist", "roll")

URDF_TEXT = """<?xml version="1.0"?>
<robot name="torpedo5">
  <link name="hull">
    <inertial><mass value="40"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <collision><origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.12" length="0.9"/></geometry></collision>
    <collision><origin xyz="0.45 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.12"/></geometry></collision>
    <collision><origin xyz="-0.40 0 -0.12" rpy="0 0 0"/>
      <geometry><mesh filename="{fin}"/></geometry></collision>
    <collision><origin xyz="0.1 0 0.14" rpy="0 0 0"/>
      <geometry><box size="0.3 0.12 0.05"/></geometry></collision>
  </link>
  <joint name="arm_mount" type="fixed"><parent link="hull"/><child link="arm_root"/>
    <origin xyz="0.3 0 0.17" rpy="0 0 0"/></joint>
  <link name="arm_root"/>
  <joint name="yaw_joint" type="revolute"><parent link="arm_root"/><child link="l1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.0" upper="1.0" effort="5" velocity="0.6"/></joint>
  <link name="l1"><collision><origin xyz="0 0 0.03" rpy="0 0 0"/>
    <geometry><cylinder radius="0.03" length="0.06"/></geometry></collision></link>
  <joint name="lift" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="1.2" effort="5" velocity="0.6"/></joint>
  <link name="l2"><collision><origin xyz="0.1 0 0" rpy="0 0 0"/>
    <geometry><box size="0.2 0.05 0.05"/></geometry></collision></link>
  <joint name="bend" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="1.5" effort="5" velocity="0.6"/></joint>
  <link name="l3"><collision><origin xyz="0.08 0 0" rpy="0 1.5707963267948966 0"/>
    <geometry><cylinder radius="0.025" length="0.16"/></geometry></collision></link>
  <joint name="twist" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.16 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" effort="5" velocity="0.6"/></joint>
  <link name="l4"><collision><origin xyz="0.04 0 0" rpy="0 0 0"/>
    <geometry><box size="0.08 0.04 0.04"/></geometry></collision></link>
  <joint name="roll" type="revolute"><parent link="l4"/><child link="l5"/>
    <origin xyz="0.08 0 0" rpy="0 1.5707963267948966 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="5" velocity="0.6"/></joint>
  <link name="l5"><collision><origin xyz="0 0 0.01" rpy="0 0 0"/>
    <geometry><cylinder radius="0.02" length="0.02"/></geometry></collision></link>
  <joint name="gripper_mount" type="fixed"><parent link="l5"/><child link="gripper"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/></joint>
  <link name="gripper"><collision><origin xyz="0 0 0.03" rpy="0 0 0"/>
    <geometry><box size="0.02 0.04 0.06"/></geometry></collision></link>
  <joint name="tip_joint" type="fixed"><parent link="l5"/><child link="tip"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/></joint>
  <link name="tip"/>
</robot>
"""


def write_torpedo(folder: Path) -> Path:
    """Write the torpedo5 URDF (and its fin mesh) into ``folder``; return the URDF path."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    fin = trimesh.creation.box(extents=(0.16, 0.02, 0.14))
    fin.apply_translation((0.0, 0.0, -0.07))
    fin_path = folder / "fin.stl"
    fin.export(fin_path)
    urdf = folder / "torpedo5.urdf"
    urdf.write_text(URDF_TEXT.format(fin=fin_path), encoding="utf-8")
    return urdf


def random_points(
    geometry: coal.CollisionGeometry, rng: np.random.Generator, n: int = 200
) -> np.ndarray:
    """Random points in the solid and on its surface, plus extreme points (its own frame)."""
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide)
        inside = rng.uniform(-half, half, size=(n, 3))
        surface = rng.uniform(-half, half, size=(n, 3))
        axis = rng.integers(0, 3, size=n)
        surface[np.arange(n), axis] = half[axis] * rng.choice([-1.0, 1.0], size=n)
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half
        return np.vstack([inside, surface, corners])
    if isinstance(geometry, coal.Cylinder):
        radius, half_length = geometry.radius, geometry.halfLength
        angle = rng.uniform(0, 2 * np.pi, size=2 * n + 64)
        rho = np.concatenate(
            [radius * np.sqrt(rng.uniform(size=n)), np.full(n, radius), np.full(64, radius)]
        )
        z = np.concatenate(
            [
                rng.uniform(-half_length, half_length, size=2 * n),
                np.repeat([-1, 1], 32) * half_length,
            ]
        )
        return np.column_stack([rho * np.cos(angle), rho * np.sin(angle), z])
    if isinstance(geometry, coal.Sphere):
        direction = rng.normal(size=(2 * n, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        rho = np.concatenate(
            [geometry.radius * rng.uniform(size=n) ** (1 / 3), np.full(n, geometry.radius)]
        )
        return direction * rho[:, None]
    assert isinstance(geometry, coal.BVHModelBase)
    vertices = np.array(geometry.vertices())
    triangles = np.array(
        [
            [int(t[k]) for k in range(3)]
            for t in (geometry.tri_indices(i) for i in range(geometry.num_tris))
        ]
    )
    corners = vertices[triangles[rng.integers(0, len(triangles), size=n)]]
    u, v = rng.uniform(size=(2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    surface = (
        corners[:, 0]
        + u[:, None] * (corners[:, 1] - corners[:, 0])
        + v[:, None] * (corners[:, 2] - corners[:, 0])
    )
    # the fin is convex: mixtures of its vertices are inside it
    weights = rng.dirichlet(np.ones(len(vertices)), size=n)
    return np.vstack([vertices, surface, weights @ vertices])


def uncovered_depth(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """For each point: min over spheres of (distance to centre - radius); <= 0 means covered."""
    gaps = np.linalg.norm(points[:, None, :] - centers[None, :, :], axis=2) - radii[None, :]
    return gaps.min(axis=1)
