"""Compiled kernels of the clearance judge (:mod:`tpqp.map_clearance`): arrays in, arrays out.

The clearance monitor runs every step of a mission; what it spends outside Coal's exact
``distance`` was Python bookkeeping over a dozen small geometries (type checks, 3x3 products,
norms one geometry at a time). These kernels do that arithmetic over arrays:

- :func:`displacement_bound`: how far any point of the placed geometries moved between two
  placements (the motion bound that lets a step skip its query);
- :func:`cell_signed_distances`: the exact signed distance of cell centres to one primitive
  (sphere, box, cylinder, capsule), the bounds that order and prune the exact narrow phase.

They keep the arithmetic of the numpy code they replace (same products, same order, the BLAS
``dot`` and ``@`` where numpy used them), so ``NUMBA_DISABLE_JIT=1`` runs the same source as
plain Python and the logged clearance values do not move. :mod:`tpqp.map_clearance` imports
this module on its first measurement only (numba's import is not paid by every tpqp process).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from tpqp.jit import kernel

__all__ = [
    "KIND_BOX",
    "KIND_CAPSULE",
    "KIND_CYLINDER",
    "KIND_OTHER",
    "KIND_SPHERE",
    "cell_signed_distances",
    "displacement_bound",
]

FloatArray = npt.NDArray[np.float64]

# The primitive kinds of a tpqp.map_clearance.GeometryTable.
KIND_OTHER = -1
"""A geometry that is not a primitive (a mesh, a convex hull): bounded by its sphere only."""
KIND_SPHERE = 0
"""Parameters ``(radius, 0, 0)``."""
KIND_BOX = 1
"""Parameters: the three half sides."""
KIND_CYLINDER = 2
"""Parameters ``(radius, half length, 0)``, axis z."""
KIND_CAPSULE = 3
"""Parameters ``(radius, half length, 0)``, axis z."""


@kernel
def displacement_bound(
    rotations: FloatArray,
    translations: FloatArray,
    rotations_before: FloatArray,
    translations_before: FloatArray,
    local_centers: FloatArray,
    radii: FloatArray,
) -> float:
    """Largest distance any point of ``g`` geometries moved between two placements [m].

    ``rotations``/``rotations_before`` (g, 3, 3), ``translations``/``translations_before``
    (g, 3), each geometry in the ball ``(local_centers[i], radii[i])`` of its own frame; see
    :func:`tpqp.map_clearance.placement_displacement` for the bound.
    """
    largest = 0.0
    for index in range(rotations.shape[0]):
        rotation = np.ascontiguousarray(rotations[index])
        rotation_before = np.ascontiguousarray(rotations_before[index])
        shift = (rotation - rotation_before) @ np.ascontiguousarray(local_centers[index])
        shift = shift + translations[index] - translations_before[index]
        product = rotation @ rotation_before.T
        cosine = (product[0, 0] + product[1, 1] + product[2, 2] - 1.0) / 2.0
        turn = 2.0 * math.sin(math.acos(min(1.0, max(-1.0, cosine))) / 2.0)
        moved = math.sqrt(np.dot(shift, shift)) + turn * radii[index]
        largest = max(largest, moved)
    return largest


@kernel
def cell_signed_distances(
    cell_centers: FloatArray,
    rotation: FloatArray,
    translation: FloatArray,
    kind: int,
    parameters: FloatArray,
) -> FloatArray:
    """Exact signed distance [m] of world points (n, 3) to one placed primitive (n,).

    The points are taken to the geometry frame (``(p - t) R``) and measured against the
    primitive ``kind`` with ``parameters`` (see the ``KIND_*`` constants); any other kind gets
    NaN (the caller bounds it by its sphere instead).
    """
    count = cell_centers.shape[0]
    points = np.ascontiguousarray(cell_centers - translation) @ np.ascontiguousarray(rotation)
    distances = np.empty(count)
    for row in range(count):
        x, y, z = points[row, 0], points[row, 1], points[row, 2]
        if kind == KIND_SPHERE:
            distances[row] = math.sqrt(x * x + y * y + z * z) - parameters[0]
        elif kind == KIND_BOX:
            ex = abs(x) - parameters[0]
            ey = abs(y) - parameters[1]
            ez = abs(z) - parameters[2]
            ox, oy, oz = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
            outside = math.sqrt(ox * ox + oy * oy + oz * oz)
            distances[row] = outside + min(max(ex, max(ey, ez)), 0.0)
        elif kind == KIND_CYLINDER:
            radial = np.hypot(x, y) - parameters[0]
            axial = abs(z) - parameters[1]
            outside = np.hypot(max(radial, 0.0), max(axial, 0.0))
            distances[row] = outside + min(max(radial, axial), 0.0)
        elif kind == KIND_CAPSULE:
            axial = z - min(max(z, -parameters[1]), parameters[1])
            distances[row] = math.sqrt(x * x + y * y + axial * axial) - parameters[0]
        else:
            distances[row] = math.nan
    return distances
