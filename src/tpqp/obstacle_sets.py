"""Obstacle sets: the occupied cells of a map as tolerance spheres or exact boxes.

Two obstacle models of a set of occupied cells of side :math:`s` (``kind``):

* ``"spheres"``: the paper's tolerance spheres, one per cell, centred on it with radius
  :math:`\\rho = s \\sqrt{3} / 2` (the sphere through the cell's corners);
* ``"boxes"``: the exact cells, axis-aligned cubes of side :math:`s`.

An :class:`ObstacleSet` is plain, immutable data; :mod:`tpqp.proximity` answers the queries of
the control step against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from tpqp.errors import ObstacleError
from tpqp.octree import Cells

__all__ = ["OBSTACLE_KINDS", "ObstacleKind", "ObstacleSet"]

FloatArray = npt.NDArray[np.float64]
ObstacleKind = Literal["spheres", "boxes"]
OBSTACLE_KINDS: tuple[str, ...] = ("spheres", "boxes")


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """Obstacles of one size: tolerance spheres or exact boxes around cell centres.

    Attributes:
        centers: (k, 3) obstacle centres [m] (read-only; k may be 0).
        cell_size: side :math:`s` of the cells [m].
        kind: ``"spheres"`` (radius :math:`\\rho = s\\sqrt3/2`) or ``"boxes"`` (cubes of side s).
    """

    centers: FloatArray
    cell_size: float
    kind: ObstacleKind = "spheres"

    def __post_init__(self) -> None:
        centers = np.array(self.centers, dtype=np.float64)
        if centers.size == 0:
            centers = centers.reshape(0, 3)
        if centers.ndim != 2 or centers.shape[1] != 3:
            raise ObstacleError(f"obstacle centres must be (k, 3), got shape {centers.shape}")
        if not np.all(np.isfinite(centers)):
            raise ObstacleError("obstacle centres contain NaN or inf")
        if not (math.isfinite(self.cell_size) and self.cell_size > 0):
            raise ObstacleError(f"obstacle cell size must be > 0, got {self.cell_size}")
        if self.kind not in OBSTACLE_KINDS:
            raise ObstacleError(
                f"unknown obstacle kind {self.kind!r}; use one of {', '.join(OBSTACLE_KINDS)}"
            )
        centers.setflags(write=False)
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "cell_size", float(self.cell_size))

    @classmethod
    def from_cells(cls, cells: Cells, kind: ObstacleKind = "spheres") -> ObstacleSet:
        """One obstacle per occupied cell of an :meth:`OctreeMap.cells` answer."""
        return cls(cells.centers, cells.size, kind)

    @property
    def radius(self) -> float:
        """Tolerance-sphere radius :math:`\\rho = s\\sqrt3/2` [m] (also bounds the boxes)."""
        return self.cell_size * math.sqrt(3.0) / 2.0

    @property
    def half_size(self) -> float:
        """Half the cell side [m]."""
        return self.cell_size / 2.0

    def __len__(self) -> int:
        return int(self.centers.shape[0])

    def _mask(self, mask: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        selection = np.asarray(mask)
        if selection.dtype != np.bool_ or selection.shape != (len(self),):
            raise ObstacleError(
                f"obstacle mask must be a boolean array of shape ({len(self)},), "
                f"got dtype {selection.dtype} shape {selection.shape}"
            )
        return selection

    def select(self, mask: npt.ArrayLike) -> ObstacleSet:
        """The obstacles where ``mask`` (boolean, (k,)) is True."""
        return ObstacleSet(self.centers[self._mask(mask)], self.cell_size, self.kind)

    def without(self, mask: npt.ArrayLike) -> ObstacleSet:
        """The obstacles where ``mask`` (boolean, (k,)) is False."""
        return ObstacleSet(self.centers[~self._mask(mask)], self.cell_size, self.kind)

    def centered_in(self, center: npt.ArrayLike, radius: float) -> npt.NDArray[np.bool_]:
        """Boolean mask of the obstacles whose centre lies within ``radius`` of ``center``."""
        offsets = self.centers - np.asarray(center, dtype=np.float64)
        return np.asarray(np.einsum("ij,ij->i", offsets, offsets) <= radius * radius)
