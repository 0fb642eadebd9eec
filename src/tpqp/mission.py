"""Mission files: a scene, a start configuration and ordered waypoints.

A mission is a YAML file (or a bundled one addressed by name, see :func:`bundled_missions`)::

    name: bop
    scene: bop                      # a registered scene (tpqp.scenes.SCENES)
    control_period: 0.1             # [s] the vehicle controller runs at 10 Hz
    frame: tool                     # robot frame that tracks the waypoints
    start: [x, y, z, yaw, j1, j2, j3, j4]
    defaults:                       # optional, per kind
      inspection:   {position_tolerance: 0.05, angle_tolerance_deg: 5, timeout: 120, route: auto}
      intervention: {position_tolerance: 0.01, angle_tolerance_deg: 1, timeout: 120}
    waypoints:
      - name: north
        kind: inspection            # inspection -> mode 1, intervention -> mode 2
        position: [x, y, z]         # [m] NED world
        quaternion: [x, y, z, w]    # unit, orientation of `frame` in the world
        speed: 0.3                  # [m/s] optional reference speed along the leg
        route: auto                 # optional: direct | planned | auto (inspection legs)
      - name: grasp
        kind: intervention
        position: [...]
        quaternion: [...]
        action: {turn_valve: {angle_deg: 90, valve: valve2}}

``route`` chooses how an inspection (mode-1) leg gets to its waypoint (:mod:`tpqp.routes`):
``direct`` is the straight leg (the paper's method), ``planned`` a route planned through the
mode-1 free space, ``auto`` (the default) a planned route only when the straight leg is
blocked. Intervention legs are always direct (``planned`` is refused there). A planned route
longer than the straight line gets that extra length, at the leg's speed, on top of the
waypoint's ``timeout``.

Every field is validated on load; an error names the field (``waypoints[3].quaternion``) and
what is wrong with it. Checks that need the scene (a waypoint inside an obstacle) are done by
:func:`check_against_scene` before a run starts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tpqp.errors import MissionError
from tpqp.resources import missions_dir

KINDS = ("inspection", "intervention")
MODE_OF_KIND = {"inspection": 1, "intervention": 2}

# Tolerances of the mission issue: inspection within 5 cm and 5 degrees, intervention within
# 1 cm and 1 degree.
DEFAULT_TOLERANCES: dict[str, dict[str, float]] = {
    "inspection": {"position_tolerance": 0.05, "angle_tolerance_deg": 5.0, "timeout": 150.0},
    "intervention": {"position_tolerance": 0.01, "angle_tolerance_deg": 1.0, "timeout": 90.0},
}
QUATERNION_TOLERANCE = 1e-6
DEFAULT_SPEED = 0.25  # [m/s] reference speed along a leg
DEFAULT_ANGULAR_SPEED = 0.25  # [rad/s] reference rotation speed along a leg
ROUTE_CHOICES = ("direct", "planned", "auto")
DEFAULT_ROUTE = "auto"


@dataclass(frozen=True)
class TurnValve:
    """Rotate the tool about its own z axis by ``angle`` once the waypoint is reached.

    Attributes:
        angle: rotation [rad], positive about +z of the tracking frame.
        valve: name of the valve being turned (its handle is intended contact).
        angular_speed: reference rotation speed [rad/s].
    """

    angle: float
    valve: str
    angular_speed: float = 0.2


@dataclass(frozen=True)
class Waypoint:
    """One waypoint of a mission.

    Attributes:
        name: label used in logs and reports.
        kind: ``"inspection"`` (mode 1) or ``"intervention"`` (mode 2).
        position: target position of the tracking frame [m], NED world, shape (3,).
        quaternion: target orientation (x, y, z, w), unit norm, shape (4,).
        position_tolerance: reached when the position error is below this [m].
        angle_tolerance: reached when the orientation error is below this [rad].
        timeout: the mission fails if the waypoint is not reached within this time [s].
        speed: reference speed along the leg [m/s].
        angular_speed: reference rotation speed along the leg [rad/s].
        action: optional action executed once the waypoint is reached.
        route: how the leg to this waypoint is found: ``"direct"``, ``"planned"`` or
            ``"auto"`` (see the module docstring; intervention legs are always direct).
    """

    name: str
    kind: str
    position: np.ndarray
    quaternion: np.ndarray
    position_tolerance: float
    angle_tolerance: float
    timeout: float
    speed: float = DEFAULT_SPEED
    angular_speed: float = DEFAULT_ANGULAR_SPEED
    action: TurnValve | None = None
    route: str = DEFAULT_ROUTE

    @property
    def mode(self) -> int:
        """Obstacle-avoidance mode of this waypoint (1 navigation/inspection, 2 intervention)."""
        return MODE_OF_KIND[self.kind]


@dataclass(frozen=True)
class Mission:
    """A validated mission.

    Attributes:
        name: mission name.
        scene: registered scene name.
        start: start configuration (nq,).
        waypoints: ordered waypoints.
        control_period: integration step [s].
        frame: robot frame that tracks the waypoints.
        intervention_radius: mode-2 obstacles are the depth-14 cells within this radius of the
            intervention waypoint [m] (the paper: 2 m).
        source: file the mission was read from, if any.
    """

    name: str
    scene: str
    start: np.ndarray
    waypoints: tuple[Waypoint, ...]
    control_period: float = 0.1
    frame: str = "tool"
    intervention_radius: float = 2.0
    source: Path | None = field(default=None, compare=False)

    @property
    def intervention_center(self) -> np.ndarray | None:
        """Position of the first intervention waypoint (centre of the mode-2 obstacle region)."""
        for waypoint in self.waypoints:
            if waypoint.kind == "intervention":
                return waypoint.position
        return None


# -- parsing helpers ------------------------------------------------------------------------------
def _require(mapping: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in mapping:
        raise MissionError(f"{where}: missing required field '{key}'")
    return mapping[key]


def _vector(value: Any, size: int, where: str) -> np.ndarray:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise MissionError(f"{where}: expected a list of {size} numbers, got {value!r}")
    if len(value) != size:
        raise MissionError(f"{where}: expected {size} numbers, got {len(value)}")
    try:
        array = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError) as exc:
        raise MissionError(f"{where}: expected numbers, got {value!r}") from exc
    if not np.all(np.isfinite(array)):
        raise MissionError(f"{where}: entries must be finite, got {value!r}")
    array.flags.writeable = False
    return array


def _positive(value: Any, where: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise MissionError(f"{where}: expected a number, got {value!r}") from exc
    if not math.isfinite(number) or number <= 0.0:
        raise MissionError(f"{where}: must be a positive finite number, got {value!r}")
    return number


def _unit_quaternion(value: Any, where: str) -> np.ndarray:
    quaternion = _vector(value, 4, where)
    norm = float(np.linalg.norm(quaternion))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise MissionError(
            f"{where}: quaternion (x, y, z, w) must have unit norm, got norm {norm:.9f} "
            f"(tolerance {QUATERNION_TOLERANCE:g})"
        )
    return quaternion


def _check_keys(mapping: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(mapping) - allowed)
    if unknown:
        raise MissionError(f"{where}: unknown field(s) {unknown}; allowed: {sorted(allowed)}")


def _parse_action(raw: Any, where: str) -> TurnValve:
    if not isinstance(raw, Mapping) or len(raw) != 1:
        raise MissionError(f"{where}: expected one action such as {{turn_valve: {{...}}}}")
    (kind, params), *_ = raw.items()
    if kind != "turn_valve":
        raise MissionError(f"{where}: unknown action '{kind}'; known: ['turn_valve']")
    where = f"{where}.turn_valve"
    if not isinstance(params, Mapping):
        raise MissionError(f"{where}: expected a mapping with angle_deg and valve")
    _check_keys(params, {"angle_deg", "valve", "angular_speed"}, where)
    angle_deg = float(_require(params, "angle_deg", where))
    if not math.isfinite(angle_deg) or angle_deg == 0.0 or abs(angle_deg) > 360.0:
        raise MissionError(f"{where}.angle_deg: must be non-zero and within +-360, got {angle_deg}")
    valve = _require(params, "valve", where)
    if not isinstance(valve, str):
        raise MissionError(f"{where}.valve: expected a valve name, got {valve!r}")
    speed = _positive(params.get("angular_speed", 0.2), f"{where}.angular_speed")
    return TurnValve(angle=math.radians(angle_deg), valve=valve, angular_speed=speed)


def _parse_waypoint(raw: Any, index: int, defaults: Mapping[str, Mapping[str, float]]) -> Waypoint:
    where = f"waypoints[{index}]"
    if not isinstance(raw, Mapping):
        raise MissionError(f"{where}: expected a mapping, got {raw!r}")
    allowed = {
        "name",
        "kind",
        "position",
        "quaternion",
        "position_tolerance",
        "angle_tolerance_deg",
        "timeout",
        "speed",
        "angular_speed",
        "action",
        "route",
    }
    _check_keys(raw, allowed, where)
    kind = _require(raw, "kind", where)
    if kind not in KINDS:
        raise MissionError(f"{where}.kind: must be one of {list(KINDS)}, got {kind!r}")
    merged = {**DEFAULT_TOLERANCES[kind], **defaults.get(kind, {}), **raw}
    action = _parse_action(raw["action"], f"{where}.action") if "action" in raw else None
    if action is not None and kind != "intervention":
        raise MissionError(f"{where}.action: turn_valve is only allowed on intervention waypoints")
    return Waypoint(
        name=str(raw.get("name", f"wp{index}")),
        kind=kind,
        position=_vector(_require(raw, "position", where), 3, f"{where}.position"),
        quaternion=_unit_quaternion(_require(raw, "quaternion", where), f"{where}.quaternion"),
        position_tolerance=_positive(merged["position_tolerance"], f"{where}.position_tolerance"),
        angle_tolerance=math.radians(
            _positive(merged["angle_tolerance_deg"], f"{where}.angle_tolerance_deg")
        ),
        timeout=_positive(merged["timeout"], f"{where}.timeout"),
        speed=_positive(merged.get("speed", DEFAULT_SPEED), f"{where}.speed"),
        angular_speed=_positive(
            merged.get("angular_speed", DEFAULT_ANGULAR_SPEED), f"{where}.angular_speed"
        ),
        action=action,
        route=_route(merged.get("route", DEFAULT_ROUTE), kind, f"{where}.route"),
    )


def _route(value: Any, kind: str, where: str) -> str:
    if value not in ROUTE_CHOICES:
        raise MissionError(f"{where}: must be one of {list(ROUTE_CHOICES)}, got {value!r}")
    if kind == "intervention" and value == "planned":
        raise MissionError(f"{where}: intervention legs are direct; 'planned' is for inspection")
    return str(value)


def mission_from_dict(data: Any, source: Path | None = None, nq: int = 8) -> Mission:
    """Validate a parsed mission document.

    Args:
        data: the parsed YAML document.
        source: file it came from (for messages).
        nq: size of the robot configuration the start vector must have.

    Raises:
        MissionError: naming the first invalid field.
    """
    origin = f"{source}: " if source is not None else ""
    try:
        if not isinstance(data, Mapping):
            raise MissionError("mission: the document must be a mapping of fields")
        allowed = {
            "name",
            "scene",
            "start",
            "waypoints",
            "control_period",
            "frame",
            "defaults",
            "intervention_radius",
            "description",
        }
        _check_keys(data, allowed, "mission")
        scene = _require(data, "scene", "mission")
        if not isinstance(scene, str):
            raise MissionError(f"scene: expected a scene name, got {scene!r}")
        defaults = data.get("defaults", {}) or {}
        if not isinstance(defaults, Mapping) or set(defaults) - set(KINDS):
            raise MissionError(f"defaults: expected a mapping with keys among {list(KINDS)}")
        for kind, values in defaults.items():
            if not isinstance(values, Mapping):
                raise MissionError(f"defaults.{kind}: expected a mapping")
            _check_keys(
                values,
                {
                    "position_tolerance",
                    "angle_tolerance_deg",
                    "timeout",
                    "speed",
                    "angular_speed",
                    "route",
                },
                f"defaults.{kind}",
            )
        raw_waypoints = _require(data, "waypoints", "mission")
        if not isinstance(raw_waypoints, Sequence) or isinstance(raw_waypoints, str):
            raise MissionError("waypoints: expected a list of waypoints")
        if len(raw_waypoints) == 0:
            raise MissionError("waypoints: a mission needs at least one waypoint")
        waypoints = tuple(_parse_waypoint(raw, i, defaults) for i, raw in enumerate(raw_waypoints))
        frame = data.get("frame", "tool")
        if not isinstance(frame, str):
            raise MissionError(f"frame: expected a frame name, got {frame!r}")
        return Mission(
            name=str(data.get("name", source.stem if source else "mission")),
            scene=scene,
            start=_vector(_require(data, "start", "mission"), nq, "start"),
            waypoints=waypoints,
            control_period=_positive(data.get("control_period", 0.1), "control_period"),
            frame=frame,
            intervention_radius=_positive(
                data.get("intervention_radius", 2.0), "intervention_radius"
            ),
            source=source,
        )
    except MissionError as exc:
        if origin:
            raise MissionError(f"{origin}{exc}") from None
        raise


def mission_to_dict(mission: Mission) -> dict[str, Any]:
    """The mission as a document that :func:`mission_from_dict` reads back to an equal mission."""
    waypoints = []
    for waypoint in mission.waypoints:
        entry: dict[str, Any] = {
            "name": waypoint.name,
            "kind": waypoint.kind,
            "position": [float(v) for v in waypoint.position],
            "quaternion": [float(v) for v in waypoint.quaternion],
            "position_tolerance": waypoint.position_tolerance,
            "angle_tolerance_deg": math.degrees(waypoint.angle_tolerance),
            "timeout": waypoint.timeout,
            "speed": waypoint.speed,
            "angular_speed": waypoint.angular_speed,
            "route": waypoint.route,
        }
        if waypoint.action is not None:
            entry["action"] = {
                "turn_valve": {
                    "angle_deg": math.degrees(waypoint.action.angle),
                    "valve": waypoint.action.valve,
                    "angular_speed": waypoint.action.angular_speed,
                }
            }
        waypoints.append(entry)
    return {
        "name": mission.name,
        "scene": mission.scene,
        "control_period": mission.control_period,
        "frame": mission.frame,
        "intervention_radius": mission.intervention_radius,
        "start": [float(v) for v in mission.start],
        "waypoints": waypoints,
    }


def bundled_missions() -> dict[str, Path]:
    """Names and paths of the missions that ship with tpqp."""
    return {path.stem: path for path in sorted(missions_dir().glob("*.yaml"))}


def load_mission(name_or_path: str | Path, nq: int = 8) -> Mission:
    """Load a bundled mission by name (``"bop"``, ``"trap"``) or a YAML file by path.

    Raises:
        MissionError: unknown name, unreadable file, invalid YAML or an invalid field.
    """
    bundled = bundled_missions()
    text_name = str(name_or_path)
    if text_name in bundled:
        path = bundled[text_name]
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise MissionError(
                f"mission '{text_name}' is neither a bundled mission {sorted(bundled)} "
                "nor an existing file"
            )
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise MissionError(f"{path}: not valid YAML: {exc}") from None
    except OSError as exc:
        raise MissionError(f"{path}: cannot be read: {exc}") from None
    return mission_from_dict(data, source=path, nq=nq)
