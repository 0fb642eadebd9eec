"""Scenes that ship with tpqp: octomaps generated in code, with their named places.

* ``"bop"``: a blowout-preventer stack with a valve panel (:mod:`tpqp.scenes.bop`), the
  paper's inspection and valve-turning scene;
* ``"trap"``: a U-shaped cul-de-sac between a start and a goal (:mod:`tpqp.scenes.trap`), a
  local minimum for pure obstacle avoidance.

:func:`get_scene` builds a scene by name; :data:`SCENES` lists them. Structures are generated
once per process (``functools.lru_cache``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tpqp.errors import SceneError
from tpqp.octree import OctreeMap
from tpqp.scenes.bop import BopLayout, bop_layout, bop_structure
from tpqp.scenes.trap import TrapLayout, trap_layout, trap_structure

__all__ = [
    "SCENES",
    "BopLayout",
    "Scene",
    "SceneSpec",
    "TrapLayout",
    "bop_layout",
    "bop_structure",
    "get_scene",
    "load_scene",
    "trap_layout",
    "trap_structure",
]

Layout = BopLayout | TrapLayout
FloatArray = npt.NDArray[np.float64]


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
