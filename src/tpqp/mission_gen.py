"""Random missions around a scene's structure: ``tpqp missions random``.

A generated mission is an inspection tour on a ring around the structure, optionally ending
with turning a valve. Every quantity is drawn uniformly from a range of
:class:`RandomMissionSpec`; ranges left at ``None`` are derived from the scene (the bounding
box of its occupied cells):

* **start**: the vehicle on a ring of radius ``start_radius`` [m] about the structure's vertical
  axis, at vehicle depth ``start_depth`` (world z, NED), facing the axis, arm stowed (joints 0).
  Default radius: ``radius`` upper end + 1 .. 3 m; default depth: ``depth``.
* **viewpoints**: ``viewpoints`` (lo, hi) inspection waypoints per mission. The tool is placed on
  a ring of radius ``radius`` [m] about the axis (default: half the horizontal diagonal of the
  structure + 1.5 .. 3 m) at tool depth ``depth`` (default: top of the structure + 0.5 m ..
  bottom - 1 m), the vehicle facing the axis (a pure-yaw orientation). The first viewpoint's
  bearing is uniform; each next one is ``step_deg`` degrees further around the ring, all in one
  direction (drawn once per mission).
* **intervention**: with probability ``intervention``, the mission ends by turning a valve of
  the scene drawn at random by ``turn_deg`` degrees: a standoff in front of the panel, then the
  pre-grasp, the grasp with the turn, and the retreat (as in the bundled ``bop`` mission). Only
  scenes with valves accept ``intervention > 0``.

A viewpoint (or start) that the validator (:func:`tpqp.simulation.check_against_scene`) rejects
is drawn again; :class:`GeneratedMissions` counts the redraws. Mission ``index`` of seed ``seed``
is drawn from its own stream ``numpy.random.default_rng([seed, index])``: the same seed gives
the same files, and mission ``k`` does not depend on how many are generated. Every file
written is read back and validated before the generator returns.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tpqp.errors import MissionError
from tpqp.mission import DEFAULT_WORKSPACE_MARGIN, load_mission, mission_from_dict
from tpqp.quaternions import rotation_to_quaternion
from tpqp.reference import rotation_about_local_z
from tpqp.robot import Robot
from tpqp.scenes import SCENES, Scene, resolve_scene

Range = tuple[float, float]

MAX_DRAWS = 200
"""Draws allowed for one viewpoint (or start) before the ranges are declared unusable."""

PANEL_STANDOFF = 2.0  # [m] tool in front of the handle tip, along the valve axis
PRE_GRASP = 0.18  # [m]
GRASP = 0.01  # [m]
RETREAT = 0.48  # [m]
YAW_SPAN_LIMIT = math.radians(690.0)
"""Largest yaw a tour may sweep (the start leg and the intervention up to 180 degrees each,
plus the steps between viewpoints): the base yaw joint spans 4 pi (720 degrees)."""


@dataclass(frozen=True)
class RandomMissionSpec:
    """Ranges of :func:`generate_missions` (module docstring); ``None`` = from the scene.

    Attributes:
        viewpoints: inclusive range of the number of inspection viewpoints per mission.
        radius: ring radius of the viewpoints (tool) about the structure's axis [m].
        depth: world z of the viewpoints (tool), NED [m].
        step_deg: bearing step between consecutive viewpoints [deg].
        start_radius: ring radius of the start (vehicle centre) [m].
        start_depth: world z of the start (vehicle centre) [m].
        intervention: probability that a mission ends by turning a valve.
        turn_deg: valve rotation [deg].
        speed: reference speed along the inspection legs [m/s].
        timeout: per-waypoint timeout of the inspection legs [s].
    """

    viewpoints: tuple[int, int] = (1, 3)
    radius: Range | None = None
    depth: Range | None = None
    step_deg: Range = (30.0, 90.0)
    start_radius: Range | None = None
    start_depth: Range | None = None
    intervention: float = 0.0
    turn_deg: Range = (45.0, 90.0)
    speed: float = 0.3
    timeout: float = 120.0

    def resolved(self, scene: Scene) -> RandomMissionSpec:
        """The spec with every ``None`` range derived from the scene, then checked.

        Raises:
            MissionError: an empty or reversed range, a negative radius, a probability outside
                [0, 1], an intervention asked of a scene without valves, or a tour that could
                turn the vehicle by more than its yaw joint allows.
        """
        lo, hi = (np.asarray(b, dtype=float) for b in scene.octree.bounds)
        half_diagonal = 0.5 * float(np.linalg.norm(hi[:2] - lo[:2]))
        radius = self.radius or (half_diagonal + 1.5, half_diagonal + 3.0)
        depth = self.depth or (float(lo[2]) + 0.5, float(hi[2]) - 1.0)
        spec = replace(
            self,
            radius=radius,
            depth=depth,
            start_radius=self.start_radius or (radius[1] + 1.0, radius[1] + 3.0),
            start_depth=self.start_depth or depth,
        )
        spec._check(scene)
        return spec

    def _check(self, scene: Scene) -> None:
        for name in ("viewpoints", "radius", "depth", "step_deg", "start_radius", "start_depth"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise MissionError(
                    f"random missions: {name} must be a range lo <= hi, got {low}, {high}"
                )
        if self.viewpoints[0] < 1:
            raise MissionError(f"random missions: viewpoints must be >= 1, got {self.viewpoints}")
        assert self.radius is not None and self.start_radius is not None
        if self.radius[0] <= 0.0 or self.start_radius[0] <= 0.0:
            raise MissionError("random missions: radius and start_radius must be > 0")
        if not 0.0 <= self.intervention <= 1.0:
            raise MissionError(
                f"random missions: intervention is a probability in [0, 1], got {self.intervention}"
            )
        if self.intervention > 0.0 and not scene_valves(scene):
            raise MissionError(
                f"random missions: scene {scene.name!r} has no valves, so intervention must be 0"
            )
        if not (0.0 < self.turn_deg[0] <= self.turn_deg[1] <= 360.0):
            raise MissionError(
                f"random missions: turn_deg must lie in (0, 360], got {self.turn_deg}"
            )
        if self.speed <= 0.0 or self.timeout <= 0.0:
            raise MissionError("random missions: speed and timeout must be > 0")
        sweep = math.radians(self.viewpoints[1] * max(abs(v) for v in self.step_deg) + 360.0)
        if sweep > YAW_SPAN_LIMIT:
            raise MissionError(
                f"random missions: {self.viewpoints[1]} viewpoints of up to "
                f"{max(self.step_deg)} deg may turn the vehicle by more than its yaw joint "
                "allows (690 deg with the start and intervention legs); lower viewpoints or "
                "step_deg"
            )


def spec_from_mapping(
    data: Mapping[str, Any], base: RandomMissionSpec | None = None
) -> RandomMissionSpec:
    """A spec from a mapping (a spec file or command-line options); unknown keys are errors.

    Ranges are two numbers ``[lo, hi]`` or one number (``lo = hi``).

    Raises:
        MissionError: an unknown key or a value of the wrong type.
    """
    base = base or RandomMissionSpec()
    known = {f.name for f in fields(RandomMissionSpec)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise MissionError(f"random missions: unknown field(s) {unknown}; allowed: {sorted(known)}")
    values: dict[str, Any] = {}
    for key, value in data.items():
        if value is None:
            continue
        default = getattr(RandomMissionSpec(), key)
        try:
            if key == "viewpoints":
                values[key] = _pair(value, int)
            elif key in ("intervention", "speed", "timeout"):
                values[key] = float(value)
            else:
                values[key] = _pair(value, float)
        except (TypeError, ValueError):
            kind = "a number" if isinstance(default, float) else "a range [lo, hi]"
            raise MissionError(f"random missions: {key} must be {kind}, got {value!r}") from None
    return replace(base, **values)


def _pair(value: Any, kind: type) -> tuple[Any, Any]:
    if isinstance(value, str):
        parts = [p for p in value.replace(" ", "").split(",") if p]
    elif isinstance(value, (list, tuple)):
        parts = list(value)
    else:
        parts = [value]
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2:
        raise ValueError(value)
    if kind is int and any(float(p) != int(float(p)) for p in parts):
        raise ValueError(value)
    return kind(float(parts[0])), kind(float(parts[1]))


def load_spec(path: str | Path) -> RandomMissionSpec:
    """Read a spec file: a YAML mapping with the fields of :class:`RandomMissionSpec`.

    Raises:
        MissionError: unreadable file, invalid YAML, or an invalid field.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise MissionError(f"{path}: cannot read the random-mission spec: {exc}") from None
    if not isinstance(data, Mapping):
        raise MissionError(f"{path}: a random-mission spec is a mapping of fields")
    try:
        return spec_from_mapping(data)
    except MissionError as exc:
        raise MissionError(f"{path}: {exc}") from None


@dataclass
class GeneratedMissions:
    """What :func:`generate_missions` wrote.

    Attributes:
        paths: the mission files, in order.
        viewpoint_redraws: viewpoints drawn again because the validator rejected them.
        start_redraws: starts drawn again because the validator rejected them.
        spec: the spec with the scene-derived ranges filled in.
    """

    paths: list[Path] = field(default_factory=list)
    viewpoint_redraws: int = 0
    start_redraws: int = 0
    spec: RandomMissionSpec | None = None


def scene_valves(scene: Scene) -> tuple[str, ...]:
    """Names of the valves of a scene (empty when it has none)."""
    return tuple(getattr(scene.layout, "valve_names", ()))


def generate_missions(
    scene: str | Scene,
    count: int,
    seed: int,
    out_dir: str | Path,
    spec: RandomMissionSpec | None = None,
    robot: Robot | None = None,
) -> GeneratedMissions:
    """Write ``count`` valid random missions on ``scene`` to ``out_dir``.

    ``scene`` is a registered scene name or an OctoMap ``.bt`` path
    (:func:`tpqp.scenes.resolve_scene`), or a built
    :class:`Scene` (for instance one read from an OctoMap ``.bt`` file); the missions' ``scene``
    field is its registered name, else the absolute path of its map file. Files are
    ``<scene>_s<seed>_<index>.yaml``; the mission names are the file stems.

    Raises:
        MissionError: bad count or spec, or ranges in which no valid viewpoint can be drawn.
        SceneError: unknown scene.
    """
    from tpqp.controller import workspace_box
    from tpqp.simulation import check_against_scene, robot_in_workspace

    if count < 1:
        raise MissionError(f"random missions: count must be >= 1, got {count}")
    built = scene if isinstance(scene, Scene) else resolve_scene(scene)
    # the robot a run of these missions gets: its base box is the map's bounds + the margin
    robot = robot or robot_in_workspace(workspace_box(built.bounds, DEFAULT_WORKSPACE_MARGIN))
    spec = (spec or RandomMissionSpec()).resolved(built)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene_field = _scene_field(scene, built)
    stem = Path(built.name).stem
    result = GeneratedMissions(spec=spec)
    for index in range(count):
        name = f"{stem}_s{seed}_{index:03d}"
        rng = np.random.default_rng([seed, index])
        document = _draw_mission(name, scene_field, built, spec, rng, robot, result)
        path = out / f"{name}.yaml"
        header = f"# Random mission {index} of seed {seed} on scene {built.name!r} (tpqp)\n"
        text = yaml.safe_dump(document, sort_keys=False, width=120, default_flow_style=None)
        path.write_text(header + text)
        mission = load_mission(path, nq=robot.nq)
        check_against_scene(mission, built, robot)
        result.paths.append(path)
    return result


def _scene_field(requested: str | Scene, scene: Scene) -> str:
    """What a generated mission's ``scene:`` says: the registered name, else the map file."""
    if isinstance(requested, str):
        return str(Path(requested).resolve()) if Path(requested).is_file() else requested
    if scene.name in SCENES:
        return scene.name
    source = Path(scene.octree.source)
    return str(source.resolve()) if source.is_file() else scene.name


def _draw_mission(
    name: str,
    scene_field: str,
    scene: Scene,
    spec: RandomMissionSpec,
    rng: np.random.Generator,
    robot: Robot,
    counts: GeneratedMissions,
) -> dict[str, Any]:
    from tpqp.simulation import check_against_scene

    assert spec.radius and spec.depth and spec.start_radius and spec.start_depth
    lo, hi = (np.asarray(b, dtype=float) for b in scene.octree.bounds)
    axis = 0.5 * (lo[:2] + hi[:2])
    n_viewpoints = int(rng.integers(spec.viewpoints[0], spec.viewpoints[1] + 1))
    direction = 1.0 if rng.random() < 0.5 else -1.0
    valves = scene_valves(scene)
    valve = None
    if spec.intervention > 0.0 and rng.random() < spec.intervention:
        valve = valves[int(rng.integers(len(valves)))]
    turn = float(rng.uniform(*spec.turn_deg))

    def check(start: list[float], waypoints: list[dict[str, Any]]) -> str | None:
        document = _document(name, scene_field, start, waypoints, spec)
        try:
            check_against_scene(mission_from_dict(document, nq=robot.nq), scene, robot)
        except MissionError as exc:
            return str(exc)
        return None

    start_draws = 0

    def draw_start() -> list[float]:
        nonlocal start_draws
        start_draws += 1
        if start_draws > MAX_DRAWS:
            raise MissionError(
                f"random missions: no collision-free start in {MAX_DRAWS} draws of start_radius "
                f"{spec.start_radius} and start_depth {spec.start_depth} on scene {scene.name!r}"
            )
        assert spec.start_radius and spec.start_depth
        start_bearing = float(rng.uniform(-math.pi, math.pi))
        r = float(rng.uniform(*spec.start_radius))
        position = axis + r * np.array([math.cos(start_bearing), math.sin(start_bearing)])
        z = float(rng.uniform(*spec.start_depth))
        return [float(position[0]), float(position[1]), z, _facing(start_bearing)] + [0.0] * (
            robot.nq - 4
        )

    start = draw_start()
    waypoints: list[dict[str, Any]] = []
    bearing = float(rng.uniform(-math.pi, math.pi))
    for index in range(n_viewpoints):
        if index > 0:
            bearing += direction * math.radians(float(rng.uniform(*spec.step_deg)))
        for attempt in range(MAX_DRAWS):
            candidate = _viewpoint(
                index,
                axis,
                bearing,
                float(rng.uniform(*spec.radius)),
                float(rng.uniform(*spec.depth)),
                spec,
            )
            error = check(start, [*waypoints, candidate])
            if error is None:
                waypoints.append(candidate)
                break
            if error.startswith("start"):  # checked after the waypoints: they passed
                start = draw_start()
                counts.start_redraws += 1
                continue
            counts.viewpoint_redraws += 1
            if attempt >= MAX_DRAWS // 2:  # the bearing itself may be blocked: move along
                bearing += direction * math.radians(5.0)
        else:
            raise MissionError(
                f"random missions: no valid viewpoint in {MAX_DRAWS} draws of radius "
                f"{spec.radius} and depth {spec.depth} on scene {scene.name!r}"
            )
    if valve is not None:
        waypoints += _intervention(scene, valve, turn)
        error = check(start, waypoints)
        if error is not None:
            raise MissionError(f"random missions: the intervention on {valve} is invalid: {error}")
    document = _document(name, scene_field, _center_yaw(start, waypoints), waypoints, spec)
    return document


def _facing(bearing: float) -> float:
    """Yaw of a vehicle at ``bearing`` on a ring that faces the ring's axis, in (-pi, pi]."""
    return math.atan2(-math.sin(bearing), -math.cos(bearing))


def _yaw_quaternion(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def _viewpoint(
    index: int,
    axis: np.ndarray,
    bearing: float,
    radius: float,
    depth: float,
    spec: RandomMissionSpec,
) -> dict[str, Any]:
    position = axis + radius * np.array([math.cos(bearing), math.sin(bearing)])
    return {
        "name": f"view{index}",
        "kind": "inspection",
        "position": [round(float(position[0]), 4), round(float(position[1]), 4), round(depth, 4)],
        "quaternion": _yaw_quaternion(_facing(bearing)),
    }


def _intervention(scene: Scene, valve: str, turn_deg: float) -> list[dict[str, Any]]:
    """Standoff, pre-grasp, grasp + turn and retreat in front of a valve, tool along -axis."""
    layout: Any = scene.layout
    pose = layout.valve_pose(valve)
    tip = np.asarray(layout.handle_tip(valve), dtype=float)
    axis = pose.rotation[:, 2]
    tool = pose.rotation @ np.diag([-1.0, 1.0, -1.0])  # tool z into the panel, x along -valve x
    approach = [float(v) for v in rotation_to_quaternion(tool)]
    turned = rotation_about_local_z(tool, math.radians(turn_deg))
    retreat = [float(v) for v in rotation_to_quaternion(turned)]

    def at(offset: float) -> list[float]:
        return [round(float(v), 4) for v in tip + offset * axis]

    return [
        {"name": "panel_standoff", "kind": "inspection", "position": at(PANEL_STANDOFF),
         "quaternion": approach},
        {"name": "pre_grasp", "kind": "intervention", "position": at(PRE_GRASP),
         "quaternion": list(approach), "speed": 0.1},
        {"name": "grasp", "kind": "intervention", "position": at(GRASP),
         "quaternion": list(approach),
         "speed": 0.05,
         "action": {"turn_valve": {"angle_deg": round(turn_deg, 2), "valve": valve,
                                   "angular_speed": 0.2}}},
        {"name": "retreat", "kind": "intervention", "position": at(RETREAT),
         "quaternion": retreat, "speed": 0.05},
    ]  # fmt: skip


def _waypoint_yaw(waypoint: Mapping[str, Any]) -> float:
    x, y, z, w = waypoint["quaternion"]
    rotation = _rotation(x, y, z, w)
    forward = rotation[:, 0] if abs(rotation[2, 2]) > 0.5 else rotation[:, 2]
    return math.atan2(forward[1], forward[0])


def _rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    from tpqp.quaternions import quaternion_to_rotation

    return quaternion_to_rotation([x, y, z, w])


def _center_yaw(start: list[float], waypoints: list[dict[str, Any]]) -> list[float]:
    """Shift the start yaw by 2 pi k so that the tour's yaw stays mid-range of the joint.

    The controller turns by the shortest rotation on every leg, so the yaw joint follows the
    unwrapped sequence of yaws; a tour that keeps going one way would otherwise run into the
    joint's +-2 pi limit.
    """
    yaws = np.unwrap([start[3], *(_waypoint_yaw(w) for w in waypoints)])
    middle = 0.5 * (float(np.min(yaws)) + float(np.max(yaws)))
    shift = -2.0 * math.pi * round(middle / (2.0 * math.pi))
    return [*start[:3], float(start[3] + shift), *start[4:]]


def _document(
    name: str,
    scene_field: str,
    start: list[float],
    waypoints: list[dict[str, Any]],
    spec: RandomMissionSpec,
) -> dict[str, Any]:
    return {
        "name": name,
        "scene": scene_field,
        "control_period": 0.1,
        "frame": "tool",
        "start": [round(float(v), 6) for v in start],
        "defaults": {
            "inspection": {"timeout": spec.timeout, "speed": spec.speed},
            "intervention": {"timeout": 90.0},
        },
        "waypoints": waypoints,
    }
