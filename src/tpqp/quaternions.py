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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tpqp.errors import QuaternionError, TaskError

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
    if not np.all(np.isfinite(values)):
        raise TaskError(f"{what}: NaN or inf entry in {values.tolist()}")
    norm = float(np.linalg.norm(values))
    if abs(norm - 1.0) > tolerance:
        raise QuaternionError(
            f"{what}: quaternion (x, y, z, w) = {values.tolist()} has norm {norm:.9g}, "
            f"not 1 within {tolerance:g}"
        )
    return values / norm


def quaternion_to_rotation(quaternion: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion ``(x, y, z, w)`` (validated first).

    Args:
        quaternion: Four numbers, scalar last, of unit norm.

    Returns:
        ``(3, 3)`` rotation matrix.
    """
    x, y, z, w = as_unit_quaternion(quaternion)
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


def rotation_to_quaternion(rotation: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion ``(x, y, z, w)`` with ``w >= 0`` of a rotation matrix.

    Uses Shepperd's method: the largest of the four squared components is computed from the
    trace and the others from off-diagonal sums, which keeps the result accurate near 180°.

    Args:
        rotation: ``(3, 3)`` rotation matrix.

    Returns:
        ``(4,)`` unit quaternion, scalar last, with non-negative scalar part.
    """
    R = np.asarray(rotation, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise TaskError(f"rotation matrix: expected a finite 3x3 array, got shape {R.shape}")
    diagonal_and_trace = np.array([R[0, 0], R[1, 1], R[2, 2], np.trace(R)])
    largest = int(np.argmax(diagonal_and_trace))
    if largest == 3:
        w = 0.5 * np.sqrt(1.0 + diagonal_and_trace[3])
        x = (R[2, 1] - R[1, 2]) / (4.0 * w)
        y = (R[0, 2] - R[2, 0]) / (4.0 * w)
        z = (R[1, 0] - R[0, 1]) / (4.0 * w)
    elif largest == 0:
        x = 0.5 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        y = (R[0, 1] + R[1, 0]) / (4.0 * x)
        z = (R[0, 2] + R[2, 0]) / (4.0 * x)
        w = (R[2, 1] - R[1, 2]) / (4.0 * x)
    elif largest == 1:
        y = 0.5 * np.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        x = (R[0, 1] + R[1, 0]) / (4.0 * y)
        z = (R[1, 2] + R[2, 1]) / (4.0 * y)
        w = (R[0, 2] - R[2, 0]) / (4.0 * y)
    else:
        z = 0.5 * np.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        x = (R[0, 2] + R[2, 0]) / (4.0 * z)
        y = (R[1, 2] + R[2, 1]) / (4.0 * z)
        w = (R[1, 0] - R[0, 1]) / (4.0 * z)
    quaternion = np.array([x, y, z, w])
    quaternion /= np.linalg.norm(quaternion)
    return -quaternion if quaternion[3] < 0.0 else quaternion
