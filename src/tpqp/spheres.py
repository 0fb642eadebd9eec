"""Safety spheres that wrap the robot (Simoni et al., Fig. 1).

The paper wraps the I-AUV in virtual *safety spheres* and keeps them out of the obstacles'
tolerance spheres. Two modes:

* mode 1, navigation and inspection: 2 spheres on the vehicle and 1 on the arm, wrapping
  everything, the jaw included;
* mode 2, intervention: 9 smaller spheres on the vehicle and 2 on the arm, so the vehicle can
  get close to a structure. The jaw beyond the ``end_effector`` (F/T) frame is deliberately
  left outside so the tool can touch a valve.

Each :class:`SafetySphere` rides on a Pinocchio frame with a constant offset; its world centre
is :math:`c = p_F + R_F\\,o`. The GIRONA 500 sets below are data produced by
``scripts/fit_spheres.py``: the script samples every collision primitive of
``urdf/girona500_arm.urdf`` on a lattice that fills it (fill radius :math:`\\delta`), sweeps
the arm links over the joint ranges of the joints after each sphere's frame, fits minimal
enclosing spheres (vehicle: k-means split of the points first) and adds a margin equal to the
sampling bound, so that *every* point of the wrapped geometry is inside the union of the
mode's spheres for *every* arm configuration within limits. ``tests/test_spheres.py`` checks
this by independent random sampling.

Vehicle spheres of both modes also wrap the arm mount and link 1 over the whole joint-1 range
(the arm spheres ride on link 2 and link 3). Fitted figures (script output): margins 9.0 mm
(vehicle), 6.0 / 4.3 / 4.5 mm (arm); summed vehicle volume 3.590 m^3 in mode 1 and 1.749 m^3
in mode 2 (ratio 0.487); mode-1 arm sphere r = 0.373 m on link2, mode-2 arm spheres
r = 0.128 m (link2) and 0.165 m (link3). ``volume`` is the *summed* volume of the spheres,
not the volume of their union.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np

from tpqp.errors import SphereDefinitionError

__all__ = [
    "SafetySphere",
    "SphereSet",
    "SphereDefinitionError",
    "GIRONA500_SPHERES",
    "GIRONA500_JAW_FRAME",
    "sphere_definitions",
]


@dataclass(frozen=True)
class SafetySphere:
    """One safety sphere riding on a robot frame.

    Attributes:
        name: Unique name within its set (e.g. ``"vehicle_0"``, ``"arm_wrist"``).
        frame: Pinocchio frame the sphere moves with.
        offset: Centre in that frame :math:`o \\in \\mathbb{R}^3` [m].
        radius: Radius :math:`\\varrho > 0` [m].
    """

    name: str
    frame: str
    offset: tuple[float, float, float]
    radius: float

    def __post_init__(self) -> None:
        offset = tuple(float(v) for v in self.offset)
        if len(offset) != 3 or not all(math.isfinite(v) for v in offset):
            raise SphereDefinitionError(
                f"safety sphere '{self.name}' needs a finite 3-vector offset, got {self.offset}"
            )
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise SphereDefinitionError(
                f"safety sphere '{self.name}' needs a positive radius, got {self.radius}"
            )
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def volume(self) -> float:
        """:math:`\\tfrac{4}{3}\\pi\\varrho^3` [m^3]."""
        return 4.0 / 3.0 * math.pi * self.radius**3


class SphereSet(Sequence[SafetySphere]):
    """The safety spheres of one mode: a read-only sequence of :class:`SafetySphere`, plus the
    same data as arrays for the vectorised queries of the control step.

    ``len``, indexing, slicing (a tuple of spheres) and iteration work as on a tuple. The set is
    plain data: it knows nothing of a robot or a collision library; world centres and their
    Jacobians come from :meth:`tpqp.robot.RobotState.sphere_centers` and
    :meth:`~tpqp.robot.RobotState.sphere_jacobians`.

    Args:
        mode: Mode number (1 or 2 for the paper's sets).
        spheres: The spheres (unique names).

    Raises:
        SphereDefinitionError: Empty set or duplicate names.
    """

    def __init__(self, mode: int, spheres: Sequence[SafetySphere]) -> None:
        self._mode = int(mode)
        self._spheres = tuple(spheres)
        if not self._spheres:
            raise SphereDefinitionError(f"safety-sphere set of mode {mode} is empty")
        names = [s.name for s in self._spheres]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise SphereDefinitionError(
                f"safety-sphere set of mode {mode} repeats names {duplicates}"
            )
        self._radii = np.array([s.radius for s in self._spheres])
        self._offsets = np.array([s.offset for s in self._spheres], dtype=float)
        frames = tuple(s.frame for s in self._spheres)
        self._unique_frames = tuple(dict.fromkeys(frames))
        self._frame_index = np.array([self._unique_frames.index(f) for f in frames])
        for array in (self._radii, self._offsets, self._frame_index):
            array.flags.writeable = False

    @property
    def mode(self) -> int:
        """Mode number."""
        return self._mode

    @property
    def spheres(self) -> tuple[SafetySphere, ...]:
        """The spheres, in order."""
        return self._spheres

    @property
    def names(self) -> tuple[str, ...]:
        """Sphere names, in order."""
        return tuple(s.name for s in self._spheres)

    @property
    def frames(self) -> tuple[str, ...]:
        """Frame of each sphere, in order."""
        return tuple(s.frame for s in self._spheres)

    @property
    def unique_frames(self) -> tuple[str, ...]:
        """Distinct frames, in order of first use."""
        return self._unique_frames

    @property
    def frame_index(self) -> np.ndarray:
        """(k,) index of each sphere's frame in :attr:`unique_frames`."""
        return self._frame_index

    @property
    def radii(self) -> np.ndarray:
        """(k,) radii [m] (read-only)."""
        return self._radii

    @property
    def offsets(self) -> np.ndarray:
        """(k, 3) centres in their frames [m] (read-only)."""
        return self._offsets

    @property
    def volume(self) -> float:
        """Sum of the sphere volumes :math:`\\sum_k \\tfrac{4}{3}\\pi\\varrho_k^3` [m^3]."""
        return float(np.sum(4.0 / 3.0 * np.pi * self._radii**3))

    def subset_volume(self, frames: Sequence[str]) -> float:
        """Summed volume of the spheres riding on any of ``frames`` [m^3]."""
        mask = np.isin(np.array(self.frames), list(frames))
        return float(np.sum(4.0 / 3.0 * np.pi * self._radii[mask] ** 3))

    def __len__(self) -> int:
        return len(self._spheres)

    @overload
    def __getitem__(self, index: int) -> SafetySphere: ...

    @overload
    def __getitem__(self, index: slice) -> tuple[SafetySphere, ...]: ...

    def __getitem__(self, index: int | slice) -> SafetySphere | tuple[SafetySphere, ...]:
        """The sphere at ``index``, or a tuple of spheres for a slice."""
        return self._spheres[index]

    def __iter__(self) -> Iterator[SafetySphere]:
        return iter(self._spheres)

    def __repr__(self) -> str:
        return f"SphereSet(mode={self._mode}, k={len(self)}, volume={self.volume:.4f} m^3)"


#: Frame whose geometry (jaw base and fingers) mode 2 leaves outside the spheres.
GIRONA500_JAW_FRAME = "jaw"

# -- GIRONA 500 sphere sets: output of scripts/fit_spheres.py (do not edit by hand) -------------
# BEGIN FITTED SPHERES
GIRONA500_SPHERES: dict[int, tuple[SafetySphere, ...]] = {
    1: (
        SafetySphere("vehicle_0", "base_link", (0.541, 0.000, -0.073), 0.624),
        SafetySphere("vehicle_1", "base_link", (-0.231, 0.000, -0.085), 0.850),
        SafetySphere("arm", "link2", (0.230, 0.000, 0.227), 0.373),
    ),
    2: (
        SafetySphere("vehicle_0", "base_link", (0.694, -0.003, 0.404), 0.220),
        SafetySphere("vehicle_1", "base_link", (-0.424, -0.292, -0.363), 0.443),
        SafetySphere("vehicle_2", "base_link", (-0.564, 0.350, -0.339), 0.290),
        SafetySphere("vehicle_3", "base_link", (0.331, -0.318, -0.316), 0.427),
        SafetySphere("vehicle_4", "base_link", (-0.184, 0.010, 0.239), 0.360),
        SafetySphere("vehicle_5", "base_link", (-0.074, 0.256, -0.263), 0.378),
        SafetySphere("vehicle_6", "base_link", (0.276, 0.007, 0.261), 0.356),
        SafetySphere("vehicle_7", "base_link", (0.441, 0.267, -0.276), 0.376),
        SafetySphere("vehicle_8", "base_link", (-0.614, 0.000, 0.361), 0.266),
        SafetySphere("arm_upper", "link2", (0.117, 0.000, 0.000), 0.128),
        SafetySphere("arm_wrist", "link3", (0.071, 0.000, 0.108), 0.165),
    ),
}
# END FITTED SPHERES


def sphere_definitions(robot_name: str) -> dict[int, tuple[SafetySphere, ...]] | None:
    """Sphere sets per mode defined for the robot called ``robot_name`` (None if none)."""
    if robot_name == "girona500_arm":
        return GIRONA500_SPHERES
    return None
