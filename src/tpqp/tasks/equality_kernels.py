"""Compiled kernels of the equality tasks' rows: the target velocity and the level's check.

An equality task's level is ``J dq = K e + v``. For the frame pose task
(:class:`tpqp.tasks.end_effector.EndEffectorPose`) the error is
:math:`e = [p^* - p;\\; \\log_3(R^* R^T)]`, the position read from the frame's homogeneous
placement and the rotation vector from ``pin.log3``; for the posture task
(:class:`tpqp.tasks.posture.Posture`) it is the selected entries of ``pin.difference``. These
kernels assemble :math:`K e (+ v)` with numpy's operations (one subtraction, one product, one
sum per entry, no fused multiply-add), so the target equals the numpy one bit for bit, and run
the level's check of the rows (:func:`tpqp.level_kernels.equality_rows_valid`) in the same
call. ``NUMBA_DISABLE_JIT=1`` runs the same source as plain Python.
"""

from __future__ import annotations

import numpy as np

from tpqp.jit import kernel
from tpqp.level_kernels import equality_rows_valid

__all__ = ["pose_target", "posture_target"]


@kernel
def pose_target(
    homogeneous: np.ndarray,
    target_position: np.ndarray,
    rotation_error: np.ndarray,
    gain: float,
    twist: np.ndarray,
    jacobian: np.ndarray,
    max_magnitude: float,
) -> tuple[np.ndarray, bool]:
    """The target :math:`K [p^* - p; \\log_3(R^*R^T)] (+ v^*)` (6,) of the pose rows and
    whether the rows ``jacobian`` (6, nv) with it make a valid level.

    Args:
        homogeneous: (4, 4) world placement of the frame (its translation is :math:`p`).
        target_position: (3,) :math:`p^*`.
        rotation_error: (3,) :math:`\\log_3(R^* R^T)`.
        gain: :math:`K`.
        twist: (6,) feed-forward twist, or an empty array for none.
        jacobian: (6, nv) rows; ``max_magnitude`` the levels' bound on entries.
    """
    target = np.empty(6)
    for row in range(3):
        target[row] = gain * (target_position[row] - homogeneous[row, 3])
        target[3 + row] = gain * rotation_error[row]
    if twist.shape[0] == 6:
        for row in range(6):
            target[row] = target[row] + twist[row]
    return target, equality_rows_valid(jacobian, target, max_magnitude)


@kernel
def posture_target(
    difference: np.ndarray,
    v_indices: np.ndarray,
    gain: float,
    selector: np.ndarray,
    max_magnitude: float,
) -> tuple[np.ndarray, bool]:
    """The target :math:`K\\,S(q^* \\ominus q)` (m,) of the posture rows (``difference`` the
    (nv,) tangent vector, ``v_indices`` the m selected dofs) and whether the rows
    ``selector`` (m, nv) with it make a valid level."""
    count = v_indices.shape[0]
    target = np.empty(count)
    for row in range(count):
        target[row] = gain * difference[v_indices[row]]
    return target, equality_rows_valid(selector, target, max_magnitude)
