"""Compiled kernels of the safety-sphere kinematics: centres and Jacobians from frame data.

:class:`tpqp.robot.RobotState` reads, per distinct frame of a sphere set, the homogeneous
placement and the ``LOCAL_WORLD_ALIGNED`` Jacobian from Pinocchio (one binding call each);
these kernels do the arithmetic per sphere that numpy did in a dozen small calls,

.. math:: c_k = p_{F_k} + R_{F_k} o_k, \\qquad J_{c_k} = J_v - [r_k]_\\times J_\\omega,
    \\quad r_k = R_{F_k} o_k.

The sums of three products are taken in the order numpy's ``einsum`` takes them (entries 0 and
2 first, then 1), so that the centres equal the numpy ones bit for bit; the Jacobians differ
from numpy's BLAS product (which may fuse multiply-adds) by rounding only.

:func:`frame_jacobians` gives the frames' ``LOCAL_WORLD_ALIGNED`` Jacobians from the joint
Jacobians Pinocchio's ``computeJointJacobians`` left in ``data.J`` (world frame) with the
operations of Pinocchio's ``getFrameJacobian``: on the columns of the joints that support the
frame, :math:`J_v - p_F \\times J_\\omega` (one subtraction per entry of the cross product's
two products), zero elsewhere; ``tests/test_obstacle_fused.py`` holds it to ``getFrameJacobian``
byte for byte.
"""

from __future__ import annotations

import numpy as np

from tpqp.jit import kernel

__all__ = ["frame_jacobians", "sphere_centers", "sphere_kinematics"]


@kernel
def _arm(homogeneous: np.ndarray, frame: int, offset: np.ndarray, row: int) -> float:
    """Entry ``row`` of :math:`R_F o` (einsum's order of the three products)."""
    return (
        homogeneous[frame, row, 0] * offset[0] + homogeneous[frame, row, 2] * offset[2]
    ) + homogeneous[frame, row, 1] * offset[1]


@kernel
def sphere_centers(
    homogeneous: np.ndarray, frame_index: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """(k, 3) world centres of the spheres from the (f, 4, 4) placements of their frames."""
    count = frame_index.shape[0]
    centers = np.empty((count, 3))
    for sphere in range(count):
        frame = frame_index[sphere]
        for row in range(3):
            centers[sphere, row] = homogeneous[frame, row, 3] + _arm(
                homogeneous, frame, offsets[sphere], row
            )
    return centers


@kernel
def sphere_kinematics(
    homogeneous: np.ndarray,
    frame_jacobians: np.ndarray,
    frame_index: np.ndarray,
    offsets: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(k, 3) centres and (k, 3, nv) centre Jacobians from the frames' placements (f, 4, 4)
    and ``LOCAL_WORLD_ALIGNED`` Jacobians (f, 6, nv), linear rows first."""
    count = frame_index.shape[0]
    nv = frame_jacobians.shape[2]
    centers = np.empty((count, 3))
    jacobians = np.empty((count, 3, nv))
    arm = np.empty(3)
    for sphere in range(count):
        frame = frame_index[sphere]
        for row in range(3):
            arm[row] = _arm(homogeneous, frame, offsets[sphere], row)
            centers[sphere, row] = homogeneous[frame, row, 3] + arm[row]
        for column in range(nv):
            wx = frame_jacobians[frame, 3, column]
            wy = frame_jacobians[frame, 4, column]
            wz = frame_jacobians[frame, 5, column]
            # J_v - r x J_w, row by row: [r]_x = [[0, -rz, ry], [rz, 0, -rx], [-ry, rx, 0]]
            jacobians[sphere, 0, column] = frame_jacobians[frame, 0, column] - (
                arm[1] * wz - arm[2] * wy
            )
            jacobians[sphere, 1, column] = frame_jacobians[frame, 1, column] - (
                arm[2] * wx - arm[0] * wz
            )
            jacobians[sphere, 2, column] = frame_jacobians[frame, 2, column] - (
                arm[0] * wy - arm[1] * wx
            )
    return centers, jacobians


@kernel
def frame_jacobians(
    homogeneous: np.ndarray, joint_jacobians: np.ndarray, support: np.ndarray
) -> np.ndarray:
    """(f, 6, nv) ``LOCAL_WORLD_ALIGNED`` Jacobians of frames with (f, 4, 4) world placements,
    from the (6, nv) world-frame joint Jacobians ``data.J`` and the (f, nv) mask of the
    columns of the joints supporting each frame."""
    count = support.shape[0]
    nv = joint_jacobians.shape[1]
    jacobians = np.zeros((count, 6, nv))
    for frame in range(count):
        px = homogeneous[frame, 0, 3]
        py = homogeneous[frame, 1, 3]
        pz = homogeneous[frame, 2, 3]
        for column in range(nv):
            if not support[frame, column]:
                continue
            wx = joint_jacobians[3, column]
            wy = joint_jacobians[4, column]
            wz = joint_jacobians[5, column]
            jacobians[frame, 0, column] = joint_jacobians[0, column] - (py * wz - pz * wy)
            jacobians[frame, 1, column] = joint_jacobians[1, column] - (pz * wx - px * wz)
            jacobians[frame, 2, column] = joint_jacobians[2, column] - (px * wy - py * wx)
            jacobians[frame, 3, column] = wx
            jacobians[frame, 4, column] = wy
            jacobians[frame, 5, column] = wz
    return jacobians
