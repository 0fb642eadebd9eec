"""Scenes that ship with tpqp: octomaps generated in code, with their named places.

* ``"bop"``: a blowout-preventer stack with a valve panel (:mod:`tpqp.scenes.bop`), the
  paper's inspection and valve-turning scene;
* ``"trap"``: a U-shaped cul-de-sac between a start and a goal (:mod:`tpqp.scenes.trap`), a
  local minimum for pure obstacle avoidance.

:func:`get_scene` builds a scene by name; :data:`SCENES` lists them. Structures are generated
once per process (``functools.lru_cache``).

Any OctoMap binary file is a scene too: :func:`scene_from_file` reads one (its layout is a
:class:`MapLayout`, the map's bounds; valves come from the mission), and :func:`resolve_scene`
takes what a mission's ``scene`` field holds, a registered name or a ``.bt`` path.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tpqp.errors import SceneError
from tpqp.octree import OctreeMap
from tpqp.scenes.bop import BopLayout, bop_layout, bop_structure
from tpqp.scenes.trap import TrapLayout, trap_layout, trap_structure

__all__ = [
    "SCENES",
    "BopLayout",
    "MapLayout",
    "Scene",
    "SceneSpec",
    "TrapLayout",
    "bop_layout",
    "bop_structure",
    "get_scene",
    "load_scene",
    "resolve_scene",
    "scene_from_file",
    "trap_layout",
    "trap_structure",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class MapLayout:
    """Layout of a scene read from a file: only what the map itself tells.

    Attributes:
        bounds: (min corner, max corner) of the occupied cells [m].
    """

    bounds: tuple[FloatArray, FloatArray]


Layout = BopLayout | TrapLayout | MapLayout


@dataclass(frozen=True)
class SceneSpec:
    """How to build a scene: its structure (an octomap) and its layout (named places)."""

    name: str
    description: str
    structure: Callable[[], OctreeMap]
    layout: Callable[[], Layout]


@dataclass(frozen=True)
class Scene:
    """A built scene: name, octomap and layout."""

    name: str
    octree: OctreeMap
    layout: Layout

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """(min corner, max corner) of the map's occupied cells [m] (:attr:`OctreeMap.bounds`)."""
        return self.octree.bounds

    def handle_region(self, valve: str) -> tuple[FloatArray, float]:
        """Ball (centre, radius) around a valve handle (see :meth:`BopLayout.handle_region`).

        Raises:
            SceneError: the scene has no valves, or no valve of that name.
        """
        if not isinstance(self.layout, BopLayout):
            raise SceneError(f"scene {self.name!r} has no valves (asked for {valve!r})")
        return self.layout.handle_region(valve)


class _SceneRegistry(Mapping[str, SceneSpec]):
    """Read-only name -> :class:`SceneSpec` mapping; unknown names raise :class:`SceneError`."""

    def __init__(self, specs: list[SceneSpec]) -> None:
        self._specs = {spec.name: spec for spec in specs}

    def __getitem__(self, name: str) -> SceneSpec:
        try:
            return self._specs[name]
        except (KeyError, TypeError):
            raise SceneError(
                f"unknown scene {name!r}; known scenes: {', '.join(sorted(self._specs))}"
            ) from None

    def get(self, name: str, default: object = None) -> object:  # type: ignore[override]
        return self._specs.get(name, default)

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[str]:
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    def __repr__(self) -> str:
        return f"SCENES({', '.join(self._specs)})"


SCENES: Mapping[str, SceneSpec] = _SceneRegistry(
    [
        SceneSpec(
            "bop",
            "blowout-preventer stack with a 4-valve panel on the north face (0.03 m octomap)",
            bop_structure,
            bop_layout,
        ),
        SceneSpec(
            "trap",
            "U-shaped cul-de-sac (3 walls + roof) between a start and a goal (0.03 m octomap)",
            trap_structure,
            trap_layout,
        ),
    ]
)


def get_scene(name: str) -> Scene:
    """Build (or fetch from the cache) the scene called ``name``.

    Raises:
        SceneError: unknown name; the message lists the known scenes.
    """
    spec = SCENES[name]
    return Scene(name=spec.name, octree=spec.structure(), layout=spec.layout())


load_scene = get_scene
"""Alias of :func:`get_scene`."""


def scene_from_file(path: str | Path) -> Scene:
    """A scene from an OctoMap binary file (``.bt``); read once per file version.

    Raises:
        OctreeError: the file is missing, unreadable, empty, corrupt or not an OctoMap, or the
            map has no occupied cell; the message names the file.
    """
    file_path = Path(path).expanduser()
    try:
        stat = file_path.resolve().stat()
    except OSError:
        stat = None
    if stat is None:
        # let the reader name the problem (missing file, not a file, ...)
        return _read_scene(str(file_path), 0, 0)
    return _read_scene(str(file_path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=8)
def _read_scene(path: str, mtime_ns: int, size: int) -> Scene:
    """The scene of one file version (``mtime_ns`` and ``size`` key the cache)."""
    octree = OctreeMap.from_bt(path)
    return Scene(name=path, octree=octree, layout=MapLayout(bounds=octree.bounds))


def resolve_scene(scene: str | Path, base_dir: str | Path | None = None) -> Scene:
    """The scene a mission's ``scene`` field names: a registered scene or a ``.bt`` file.

    Args:
        scene: a name of :data:`SCENES`, or the path of an OctoMap binary file.
        base_dir: folder relative paths are read from (the mission file's folder); default
            the working directory.

    Raises:
        SceneError: neither a registered scene nor a path to a file.
        OctreeError: the file cannot be read as a map with occupied cells (names the file).
    """
    text = str(scene)
    if text in SCENES:
        return get_scene(text)
    path = Path(text).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if path.suffix.lower() != ".bt" and not path.is_file():
        raise SceneError(
            f"unknown scene {text!r}: neither a registered scene "
            f"({', '.join(sorted(SCENES))}) nor an OctoMap .bt file"
        )
    return scene_from_file(path)
