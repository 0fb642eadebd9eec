"""Unit-quaternion validation and conversion (scalar-last order ``(x, y, z, w)``).

Mission files and task targets give orientations as quaternions ``(x, y, z, w)``, the order
used by ROS and by Eigen's ``coeffs()``. A quaternion is accepted when its norm is within
:data:`UNIT_TOLERANCE` of 1 and is then renormalised exactly; anything else is rejected with a
:class:`~tpqp.errors.QuaternionError` rather than silently normalised, because a non-unit
waypoint usually means a typo in the mission.

The rotation matrix of a unit quaternion :math:`(x, y, z, w)` is

.. math::

    R = \\begin{bmatrix}
        1 - 2(y^2 + z^2) & 2(xy - zw) & 2(xz + yw) \\\\
        2(xy + zw) & 1 - 2(x^2 + z^2) & 2(yz - xw) \\\\
        2(xz - yw) & 2(yz + xw) & 1 - 2(x^2 + y^2)
    \\end{bmatrix}.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from tpqp.errors import QuaternionError, TaskError
from tpqp.finite import all_finite, vector_norm

UNIT_TOLERANCE = 1e-6
"""Largest accepted deviation :math:`| \\|q\\| - 1 |` of a quaternion norm from 1."""


def as_unit_quaternion(
    quaternion: ArrayLike, what: str = "quaternion", tolerance: float = UNIT_TOLERANCE
) -> NDArray[np.float64]:
    """Validate a quaternion ``(x, y, z, w)`` and return it renormalised as a new array.

    Args:
        quaternion: Four numbers, scalar last.
        what: Name used in error messages (e.g. ``"task 'ee_pose' target quaternion"``).
        tolerance: Largest accepted :math:`| \\|q\\| - 1 |`.

    Returns:
        A fresh ``(4,)`` float array of unit norm.

    Raises:
        TaskError: Wrong shape or NaN/inf entries.
        QuaternionError: Norm farther than ``tolerance`` from 1.
    """
    try:
        values = np.array(quaternion, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise TaskError(f"{what}: cannot read {quaternion!r} as 4 numbers ({exc})") from exc
    if values.shape != (4,):
        raise TaskError(f"{what}: expected 4 numbers (x, y, z, w), got {values.size}")
    norm = math.sqrt(float(values @ values))
    if not math.isfinite(norm):  # a NaN or inf entry makes the norm NaN or inf
        raise TaskError(f"{what}: NaN or inf entry in {values.tolist()}")
    if abs(norm - 1.0) > tolerance:
        raise QuaternionError(
            f"{what}: quaternion (x, y, z, w) = {values.tolist()} has norm {norm:.9g}, "
            f"not 1 within {tolerance:g}"
        )
    return values / norm


def quaternion_to_rotation(quaternion: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion ``(x, y, z, w)`` (validated first; Pinocchio/Eigen).

    Args:
        quaternion: Four numbers, scalar last, of unit norm.

    Returns:
        ``(3, 3)`` rotation matrix.
    """
    return unit_quaternion_to_rotation(as_unit_quaternion(quaternion))


def unit_quaternion_to_rotation(quaternion: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`quaternion_to_rotation` of a ``(4,)`` float array already validated as unit
    (by :func:`as_unit_quaternion`): no second check on the control step's path."""
    return np.asarray(pin.Quaternion(quaternion).toRotationMatrix())


def rotation_to_quaternion(rotation: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion ``(x, y, z, w)`` with ``w >= 0`` of a rotation matrix (Pinocchio/Eigen).

    Args:
        rotation: ``(3, 3)`` rotation matrix.

    Returns:
        ``(4,)`` unit quaternion, scalar last, with non-negative scalar part.
    """
    R = np.asarray(rotation, dtype=float)
    if R.shape != (3, 3) or not all_finite(R):
        raise TaskError(f"rotation matrix: expected a finite 3x3 array, got shape {R.shape}")
    # coeffs() is (x, y, z, w) in one call, the four numbers of .x, .y, .z, .w
    quaternion = np.array(pin.Quaternion(R).coeffs())
    quaternion /= vector_norm(quaternion)
    return -quaternion if quaternion[3] < 0.0 else quaternion
