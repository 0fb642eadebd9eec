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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, overload

import numpy as np
import yaml

from tpqp.errors import SphereDefinitionError, SphereFileError

__all__ = [
    "SafetySphere",
    "SphereSet",
    "SphereDefinitionError",
    "GIRONA500_SPHERES",
    "GIRONA500_JAW_FRAME",
    "sphere_definitions",
    "SphereFile",
    "read_sphere_file",
    "sphere_file_text",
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


# -- sphere files (written by `tpqp spheres fit`, read by a mission's `robot.spheres`) ----------
SPHERE_FILE_KEYS = {"robot", "exempt", "modes", "fit"}


@dataclass(frozen=True)
class SphereFile:
    """The content of a safety-sphere YAML file.

    Attributes:
        robot: ``<robot name>`` of the URDF the spheres were fitted to.
        sets: Spheres per mode.
        exempt: Frames whose geometry mode 2 leaves outside (the parts that may touch a valve).
        fit: What the fit reported (margins [m], volumes [m^3]); informative only.
    """

    robot: str
    sets: dict[int, tuple[SafetySphere, ...]]
    exempt: tuple[str, ...] = ()
    fit: dict[str, Any] = field(default_factory=dict)


def _format_number(value: float) -> str:
    """Millimetre figures as the fit rounds them (``-0.000`` printed as ``0.000``)."""
    return f"{value + 0.0:.3f}" if abs(value) >= 5e-4 else "0.000"


def _flow(value: Any) -> str:
    """A number, a text or a list of them as one YAML flow line."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    return repr(value) if isinstance(value, float) else str(value)


def sphere_file_text(content: SphereFile, header: str = "") -> str:
    """The YAML text of a sphere file (one sphere a line, 1 mm figures, stable order)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines.append(f"robot: {content.robot}")
    lines.append("exempt: [" + ", ".join(content.exempt) + "]")
    lines.append("modes:")
    for mode, spheres in sorted(content.sets.items()):
        lines.append(f"  {mode}:")
        for sphere in spheres:
            offset = ", ".join(_format_number(v) for v in sphere.offset)
            lines.append(
                f"    - {{name: {sphere.name}, frame: {sphere.frame}, offset: [{offset}], "
                f"radius: {sphere.radius:.3f}}}"
            )
    if content.fit:
        lines.append("fit:")
        for key, value in content.fit.items():
            lines.append(f"  {key}: {_flow(value)}")
    return "\n".join(lines) + "\n"


def read_sphere_file(path: str | Path) -> SphereFile:
    """Read a sphere file written by ``tpqp spheres fit``.

    Raises:
        SphereFileError: Missing or unreadable file, not YAML, an unknown key, a mode that is
            not a positive integer, a sphere without ``name``, ``frame``, ``offset`` or
            ``radius``, or a bad value (the message names the file and the field).
    """
    file = Path(path)
    if not file.is_file():
        raise SphereFileError(f"sphere file not found: {file}")
    try:
        data = yaml.safe_load(file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise SphereFileError(f"sphere file {file} cannot be read as YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise SphereFileError(f"sphere file {file} must be a mapping with robot and modes")
    unknown = sorted(set(map(str, data)) - SPHERE_FILE_KEYS)
    if unknown:
        raise SphereFileError(
            f"sphere file {file}: unknown keys {unknown}; allowed: {sorted(SPHERE_FILE_KEYS)}"
        )
    robot = data.get("robot")
    if not isinstance(robot, str) or not robot:
        raise SphereFileError(f"sphere file {file}: 'robot' must be the URDF's robot name")
    exempt = data.get("exempt") or []
    if not isinstance(exempt, list) or not all(isinstance(e, str) for e in exempt):
        raise SphereFileError(f"sphere file {file}: 'exempt' must be a list of frame names")
    modes = data.get("modes")
    if not isinstance(modes, dict) or not modes:
        raise SphereFileError(f"sphere file {file}: 'modes' must map a mode number to spheres")
    sets: dict[int, tuple[SafetySphere, ...]] = {}
    for mode, entries in modes.items():
        where = f"sphere file {file}: modes.{mode}"
        if isinstance(mode, bool) or not isinstance(mode, int) or mode < 1:
            raise SphereFileError(f"{where}: a mode is a positive integer")
        if not isinstance(entries, list) or not entries:
            raise SphereFileError(f"{where} must be a non-empty list of spheres")
        spheres = []
        for index, entry in enumerate(entries):
            spheres.append(_sphere_entry(entry, f"{where}[{index}]"))
        try:
            SphereSet(mode, spheres)
        except SphereDefinitionError as exc:
            raise SphereFileError(f"{where}: {exc}") from exc
        sets[mode] = tuple(spheres)
    fit = data.get("fit") or {}
    if not isinstance(fit, dict):
        raise SphereFileError(f"sphere file {file}: 'fit' must be a mapping")
    return SphereFile(robot, sets, tuple(exempt), fit)


def _sphere_entry(entry: Any, where: str) -> SafetySphere:
    keys = {"name", "frame", "offset", "radius"}
    if not isinstance(entry, dict) or set(map(str, entry)) != keys:
        raise SphereFileError(f"{where} must be a mapping with exactly {sorted(keys)}")
    name, frame, offset, radius = (entry[k] for k in ("name", "frame", "offset", "radius"))
    if not isinstance(name, str) or not isinstance(frame, str):
        raise SphereFileError(f"{where}: name and frame must be text")
    if (
        not isinstance(offset, list)
        or len(offset) != 3
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in offset)
    ):
        raise SphereFileError(f"{where}.offset must be 3 numbers [m], got {offset!r}")
    if isinstance(radius, bool) or not isinstance(radius, (int, float)):
        raise SphereFileError(f"{where}.radius must be a number [m], got {radius!r}")
    try:
        return SafetySphere(name, frame, (offset[0], offset[1], offset[2]), float(radius))
    except SphereDefinitionError as exc:
        raise SphereFileError(f"{where}: {exc}") from exc
