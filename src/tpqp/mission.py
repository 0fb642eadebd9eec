"""Mission files: a scene, a start configuration and ordered waypoints.

A mission is a YAML file (or a bundled one addressed by name, see :func:`bundled_missions` and
:func:`load_mission`)::

    name: bop
    scene: bop                      # a registered scene (tpqp.scenes.SCENES), or the path of an
                                    # OctoMap .bt file (relative to this file, or absolute)
    valves:                         # optional: intended contacts, for maps without a layout
      valve_a: {position: [x, y, z], handle_radius: 0.15}   # [m] ball around the handle
    mode_cell_size: [0.96, 0.12]    # optional [m]: obstacle cell sides of modes 1 and 2; the
                                    # octree depths whose cells are nearest (the default)
    workspace_margin: 8.0           # optional [m]: the base's workspace box is the map's
                                    # bounds grown by this margin (default 8 m)
    control_period: 0.1             # [s] the vehicle controller runs at 10 Hz (0.001..10)
    frame: tool                     # robot frame that tracks the waypoints
    start: [x, y, z, yaw, j1, j2, j3, j4]
    defaults:                       # optional, per kind (these are the built-in defaults)
      inspection:   {position_tolerance: 0.05, angle_tolerance_deg: 5, timeout: 150, route: auto}
      intervention: {position_tolerance: 0.01, angle_tolerance_deg: 1, timeout: 90}
    waypoints:
      - name: north
        kind: inspection            # inspection -> mode 1, intervention -> mode 2
        position: [x, y, z]         # [m] NED world
        quaternion: [x, y, z, w]    # orientation of `frame` in the world
        speed: 0.3                  # [m/s] optional reference speed along the leg
        route: auto                 # optional: direct | planned | auto (inspection legs)
      - name: east
        kind: inspection
        position: [...]
        yaw_deg: 90                 # instead of quaternion: a rotation about world z
      - name: grasp
        kind: intervention
        position: [...]
        rpy_deg: [r, p, y]          # instead of quaternion: R = Rz(y) Ry(p) Rx(r)
        action: {turn_valve: {angle_deg: 90, valve: valve2}}

A ``turn_valve`` names a valve of ``valves`` or, when the mission declares none of that name,
one of the scene's own (the ``bop`` panel's ``valve1`` .. ``valve4``).


Each waypoint gives its orientation exactly once, as ``quaternion``, ``yaw_deg`` or
``rpy_deg``. A quaternion whose norm is within :data:`QUATERNION_NORMALISE_TOLERANCE` of 1 (one
written with 4 decimals, say) is normalised, with a :class:`~tpqp.errors.TpqpWarning` when its
norm differed from 1 by more than :data:`QUATERNION_TOLERANCE`.

``route`` chooses how an inspection (mode-1) leg gets to its waypoint (:mod:`tpqp.routes`):
``direct`` is the straight leg (the paper's method), ``planned`` a route planned through the
mode-1 free space, ``auto`` (the default) a planned route only when the straight leg is
blocked. Intervention legs are always direct (``planned`` is refused there). A planned route
longer than the straight line gets that extra length, at the leg's speed, on top of the
waypoint's ``timeout``.

Every field is validated on load; an error names the field (``waypoints[3].quaternion``) and
what is wrong with it. YAML 1.1 reads a number in exponent notation as a number only with a dot
and a signed exponent: ``1.0e+3`` (``1e3`` and ``1.0e3`` are strings); a string that reads as a
number gets that advice in its error. Numbers have ranges (:data:`CONTROL_PERIOD_RANGE`,
:data:`MAX_TIMEOUT`, :data:`MAX_SPEED`, ...), and the whole mission is bounded in simulated
time and in control steps (:func:`check_run_budget`), so that no mission file can make a run
last forever. A mapping key written twice is an error naming the key and its line. Checks that
need the scene are done by :func:`tpqp.simulation.check_against_scene` before a run starts: a
map file that cannot be read, is empty or has no occupied cell (the error names the file), a
start or a waypoint outside the workspace box, a waypoint inside an obstacle, an unknown valve.

Why one module (about 750 lines): it is the mission file format and nothing else. Each field's
type, range, default and error message sit next to the data class that holds it and next to
:func:`mission_to_dict`, which writes it back; a field added or changed is changed in one
place, and splitting the classes from their parsing would put every field in two files.
"""

from __future__ import annotations

import math
import numbers
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

from tpqp.errors import MissionError, RunError, TpqpWarning
from tpqp.octree import DEFAULT_INTERVENTION_RADIUS
from tpqp.quaternions import rotation_to_quaternion
from tpqp.resources import missions_dir
from tpqp.robot_section import RobotSection, build_robot, parse_robot_section, section_to_dict

KINDS = ("inspection", "intervention")
MODE_OF_KIND = {"inspection": 1, "intervention": 2}

# Tolerances of the mission issue: inspection within 5 cm and 5 degrees, intervention within
# 1 cm and 1 degree.
DEFAULT_TOLERANCES: dict[str, dict[str, float]] = {
    "inspection": {"position_tolerance": 0.05, "angle_tolerance_deg": 5.0, "timeout": 150.0},
    "intervention": {"position_tolerance": 0.01, "angle_tolerance_deg": 1.0, "timeout": 90.0},
}
QUATERNION_TOLERANCE = 1e-6
DEFAULT_HANDLE_RADIUS = 0.15  # [m] radius of a declared valve's intended-contact ball
DEFAULT_WORKSPACE_MARGIN = 8.0  # [m] the base's workspace box: the map's bounds grown by this
"""A quaternion norm closer than this to 1 is taken as unit without comment."""
QUATERNION_NORMALISE_TOLERANCE = 1e-3
"""A quaternion norm within this of 1 is normalised (with a warning); farther is an error."""
CONTROL_PERIOD_RANGE = (1e-3, 10.0)
"""[s] allowed control periods: 1 ms (1 kHz) to 10 s."""
MAX_TIMEOUT = 3600.0
"""[s] longest timeout of one waypoint."""
MAX_SPEED = 5.0
"""[m/s] fastest reference speed along a leg (the GIRONA 500 cruises below 1 m/s)."""
MAX_ANGULAR_SPEED = 2.0 * math.pi
"""[rad/s] fastest reference rotation speed along a leg or a valve turn."""
MAX_POSITION_TOLERANCE = 10.0
"""[m] loosest position tolerance of a waypoint."""
MAX_ANGLE_TOLERANCE_DEG = 180.0
"""[deg] loosest angle tolerance of a waypoint (180 accepts any orientation)."""
MAX_INTERVENTION_RADIUS = 50.0
"""[m] largest radius of the mode-2 obstacle region."""
MAX_MISSION_TIME = 4.0 * 3600.0
"""[s] longest simulated time of a whole mission (the sum of its waypoints' timeouts)."""
MAX_STEPS = 400_000
"""Most control steps of a whole mission (sum of timeouts / control period)."""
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
class Valve:
    """A valve declared by the mission: an intended contact of the tool.

    Attributes:
        name: the name ``turn_valve`` refers to.
        position: centre of the handle [m], NED world, shape (3,).
        handle_radius: cells centred within this distance of ``position`` are the handle: they
            are removed from the mode-2 obstacles and from the clearance judge [m].
    """

    name: str
    position: np.ndarray
    handle_radius: float = DEFAULT_HANDLE_RADIUS

    @property
    def region(self) -> tuple[np.ndarray, float]:
        """The intended-contact ball (centre, radius)."""
        return self.position, self.handle_radius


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
        valves: valves declared by the mission, by name (intended contacts).
        mode_cell_size: obstacle cell sides (mode 1, mode 2) [m]; None: the paper's 0.96 m and
            0.12 m (:func:`tpqp.octree.mode_depths`).
        workspace_margin: margin around the map's bounds of the base's workspace box [m].
        robot: the ``robot:`` section (None: the GIRONA 500), :mod:`tpqp.robot_section`.
    """

    name: str
    scene: str
    start: np.ndarray
    waypoints: tuple[Waypoint, ...]
    control_period: float = 0.1
    frame: str = "tool"
    intervention_radius: float = DEFAULT_INTERVENTION_RADIUS
    source: Path | None = field(default=None, compare=False)
    valves: Mapping[str, Valve] = field(default_factory=dict)
    mode_cell_size: tuple[float, float] | None = None
    workspace_margin: float = DEFAULT_WORKSPACE_MARGIN
    robot: RobotSection | None = None

    @property
    def scene_dir(self) -> Path | None:
        """Folder a relative ``scene`` path is read from: the mission file's folder."""
        return None if self.source is None else self.source.parent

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


# a number in exponent notation that YAML 1.1 (PyYAML) reads as text: no dot, or no exponent sign
_TEXT_EXPONENT = re.compile(r"([-+]?)([0-9][0-9_]*)(?:\.([0-9_]*))?[eE]([-+]?)([0-9]+)")


def _text_number_hint(value: Any) -> str:
    """What to write instead of a YAML string that reads as a finite number ("" otherwise).

    YAML 1.1 reads ``1e308`` and ``1.0e308`` as strings: its floats need a dot and a signed
    exponent (``1.0e+308``). A quoted number (``'3'``) is a string too.
    """
    if not isinstance(value, str):
        return ""
    text = value.strip()
    try:
        number = float(text)
    except ValueError:
        return ""
    if not math.isfinite(number):
        return ""
    match = _TEXT_EXPONENT.fullmatch(text)
    if match is None or (match.group(3) is not None and match.group(4)):  # a YAML float
        return f"; {value!r} is a string (quoted?): write the number without quotes"
    sign, whole, fraction, exponent_sign, exponent = match.groups()
    written = f"{sign}{whole}.{fraction or '0'}e{exponent_sign or '+'}{exponent}"
    return (
        f"; YAML reads {value!r} as text (its floats need a dot and a signed exponent): "
        f"write {written}"
    )


def _vector(value: Any, size: int, where: str) -> np.ndarray:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise MissionError(f"{where}: expected a list of {size} numbers, got {value!r}")
    if len(value) != size:
        raise MissionError(f"{where}: expected {size} numbers, got {len(value)}")
    if any(isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real) for v in value):
        hints = [hint for hint in map(_text_number_hint, value) if hint]
        hint = hints[0] if hints else ""
        raise MissionError(f"{where}: expected numbers, got {value!r}{hint}")
    array = np.array([float(v) for v in value], dtype=float)
    if not np.all(np.isfinite(array)):
        raise MissionError(f"{where}: entries must be finite, got {value!r}")
    array.flags.writeable = False
    return array


def _number(value: Any, where: str) -> float:
    """A finite real number (YAML int or float; not a string, a bool or a list)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise MissionError(f"{where}: expected a number, got {value!r}{_text_number_hint(value)}")
    number = float(value)
    if not math.isfinite(number):
        raise MissionError(f"{where}: must be a finite number, got {value!r}")
    return number


def _positive(value: Any, where: str, upper: float = math.inf, unit: str = "") -> float:
    """A number in (0, upper]."""
    number = _number(value, where)
    if number <= 0.0:
        raise MissionError(f"{where}: must be a positive finite number, got {value!r}")
    if number > upper:
        raise MissionError(f"{where}: must be at most {upper:g}{unit}, got {value!r}")
    return number


def _unit_quaternion(value: Any, where: str) -> np.ndarray:
    """A quaternion (x, y, z, w) of norm within the tolerance of 1, returned normalised."""
    quaternion = _vector(value, 4, where)
    norm = float(np.linalg.norm(quaternion))
    if abs(norm - 1.0) > QUATERNION_NORMALISE_TOLERANCE:
        raise MissionError(
            f"{where}: quaternion (x, y, z, w) must have unit norm, got norm {norm:.9f} "
            f"(tolerance {QUATERNION_NORMALISE_TOLERANCE:g})"
        )
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        warnings.warn(
            f"{where}: quaternion norm {norm:.6f} is not 1; normalised",
            TpqpWarning,
            stacklevel=2,
        )
    normalised = quaternion / norm
    normalised.flags.writeable = False
    return normalised


def _rpy_quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll) (``pin.rpy``), radians."""
    quaternion = rotation_to_quaternion(pin.rpy.rpyToMatrix(roll, pitch, yaw))
    quaternion.flags.writeable = False
    return quaternion


ORIENTATION_FIELDS = ("quaternion", "yaw_deg", "rpy_deg")
"""The ways a waypoint can give its orientation (exactly one of them)."""


def _orientation(raw: Mapping[str, Any], where: str) -> np.ndarray:
    """The waypoint's orientation from ``quaternion``, ``yaw_deg`` or ``rpy_deg``."""
    given = [name for name in ORIENTATION_FIELDS if name in raw]
    if len(given) != 1:
        raise MissionError(
            f"{where}: give the orientation exactly once, as one of {list(ORIENTATION_FIELDS)}; "
            f"got {given or 'none'}"
        )
    if given[0] == "quaternion":
        return _unit_quaternion(raw["quaternion"], f"{where}.quaternion")
    if given[0] == "yaw_deg":
        yaw = _number(raw["yaw_deg"], f"{where}.yaw_deg")
        return _rpy_quaternion(0.0, 0.0, math.radians(yaw))
    roll, pitch, yaw = _vector(raw["rpy_deg"], 3, f"{where}.rpy_deg")
    return _rpy_quaternion(math.radians(roll), math.radians(pitch), math.radians(yaw))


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
    angle_deg = _number(_require(params, "angle_deg", where), f"{where}.angle_deg")
    if angle_deg == 0.0 or abs(angle_deg) > 360.0:
        raise MissionError(f"{where}.angle_deg: must be non-zero and within +-360, got {angle_deg}")
    valve = _require(params, "valve", where)
    if not isinstance(valve, str):
        raise MissionError(f"{where}.valve: expected a valve name, got {valve!r}")
    speed = _positive(
        params.get("angular_speed", 0.2), f"{where}.angular_speed", MAX_ANGULAR_SPEED, " rad/s"
    )
    return TurnValve(angle=math.radians(angle_deg), valve=valve, angular_speed=speed)


def _parse_waypoint(raw: Any, index: int, defaults: Mapping[str, Mapping[str, float]]) -> Waypoint:
    where = f"waypoints[{index}]"
    if not isinstance(raw, Mapping):
        raise MissionError(f"{where}: expected a mapping, got {raw!r}")
    allowed = {
        "name",
        "kind",
        "position",
        *ORIENTATION_FIELDS,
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
        quaternion=_orientation(raw, where),
        position_tolerance=_positive(
            merged["position_tolerance"],
            f"{where}.position_tolerance",
            MAX_POSITION_TOLERANCE,
            " m",
        ),
        angle_tolerance=math.radians(
            _positive(
                merged["angle_tolerance_deg"],
                f"{where}.angle_tolerance_deg",
                MAX_ANGLE_TOLERANCE_DEG,
                " deg",
            )
        ),
        timeout=_positive(merged["timeout"], f"{where}.timeout", MAX_TIMEOUT, " s"),
        speed=_positive(merged.get("speed", DEFAULT_SPEED), f"{where}.speed", MAX_SPEED, " m/s"),
        angular_speed=_positive(
            merged.get("angular_speed", DEFAULT_ANGULAR_SPEED),
            f"{where}.angular_speed",
            MAX_ANGULAR_SPEED,
            " rad/s",
        ),
        action=action,
        route=_route(merged.get("route", DEFAULT_ROUTE), kind, f"{where}.route"),
    )


def _parse_valves(raw: Any) -> dict[str, Valve]:
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise MissionError(
            "valves: expected a mapping NAME: {position: [x, y, z], handle_radius: r}"
        )
    valves = {}
    for name, params in raw.items():
        where = f"valves.{name}"
        if not isinstance(name, str) or not name:
            raise MissionError(f"valves: valve names must be non-empty strings, got {name!r}")
        if not isinstance(params, Mapping):
            raise MissionError(f"{where}: expected a mapping with position and handle_radius")
        _check_keys(params, {"position", "handle_radius"}, where)
        valves[name] = Valve(
            name=name,
            position=_vector(_require(params, "position", where), 3, f"{where}.position"),
            handle_radius=_positive(
                params.get("handle_radius", DEFAULT_HANDLE_RADIUS), f"{where}.handle_radius"
            ),
        )
    return valves


def _parse_cell_sizes(raw: Any) -> tuple[float, float] | None:
    if raw is None:
        return None
    if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence) or len(raw) != 2:
        raise MissionError(
            f"mode_cell_size: expected two sizes [mode 1, mode 2] in metres, got {raw!r}"
        )
    first = _positive(raw[0], "mode_cell_size[0]")
    second = _positive(raw[1], "mode_cell_size[1]")
    return first, second


def _control_period(value: Any) -> float:
    period = _number(value, "control_period")
    low, high = CONTROL_PERIOD_RANGE
    if not low <= period <= high:
        raise MissionError(f"control_period: must be within {low:g}..{high:g} s, got {value!r}")
    return period


def _check_budget(mission: Mission, error: type[MissionError] | type[RunError]) -> None:
    low, high = CONTROL_PERIOD_RANGE
    period = mission.control_period
    if not (isinstance(period, numbers.Real) and low <= period <= high):
        raise error(f"control_period: must be within {low:g}..{high:g} s, got {period!r}")
    total = 0.0
    for index, waypoint in enumerate(mission.waypoints):
        timeout = waypoint.timeout
        if not (isinstance(timeout, numbers.Real) and 0.0 < timeout <= MAX_TIMEOUT):
            raise error(
                f"waypoints[{index}].timeout: must be within (0, {MAX_TIMEOUT:g}] s, "
                f"got {timeout!r}"
            )
        total += float(timeout)
    if total > MAX_MISSION_TIME:
        raise error(
            f"mission: the waypoints' timeouts add up to {total:g} s of simulated time, more "
            f"than the bound of {MAX_MISSION_TIME:g} s"
        )
    steps = total / period
    if steps > MAX_STEPS:
        raise error(
            f"mission: {total:g} s of timeouts at control_period {period:g} s is up to "
            f"{steps:.0f} control steps, more than the bound of {MAX_STEPS}; use a longer "
            "control_period or shorter timeouts"
        )


def check_run_budget(mission: Mission) -> None:
    """Check that a run of ``mission`` is bounded, also for a :class:`Mission` built in code.

    A run ends at the latest when every waypoint has timed out, so its simulated time is
    bounded by the sum of the timeouts; that sum must be at most :data:`MAX_MISSION_TIME` and
    take at most :data:`MAX_STEPS` control steps, and the control period must lie within
    :data:`CONTROL_PERIOD_RANGE`.

    Raises:
        RunError: naming the bound that the mission exceeds.
    """
    _check_budget(mission, RunError)


def _route(value: Any, kind: str, where: str) -> str:
    if value not in ROUTE_CHOICES:
        raise MissionError(f"{where}: must be one of {list(ROUTE_CHOICES)}, got {value!r}")
    if kind == "intervention" and value == "planned":
        raise MissionError(f"{where}: intervention legs are direct; 'planned' is for inspection")
    return str(value)


def mission_from_dict(
    data: Any,
    source: Path | None = None,
    nq: int = 8,
    robot_lines: Mapping[str, int] | None = None,
) -> Mission:
    """Validate a parsed mission document.

    Args:
        data: the parsed YAML document.
        source: file it came from (for messages).
        nq: size of the robot configuration the start vector must have (without a ``robot:``
            section; with one, the robot's own ``nq``).
        robot_lines: line of each key of the ``robot:`` section (for messages).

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
            "valves",
            "mode_cell_size",
            "workspace_margin",
            "robot",
        }
        _check_keys(data, allowed, "mission")
        section = None
        frame_default = "tool"
        if "robot" in data:
            folder = source.parent if source is not None else None
            section = parse_robot_section(data["robot"], folder, robot_lines)
            nq = build_robot(section).nq
            frame_default = section.tool_frame
        scene = _require(data, "scene", "mission")
        if not isinstance(scene, str) or not scene.strip():
            raise MissionError(f"scene: expected a scene name or a .bt file path, got {scene!r}")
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
        frame = data.get("frame", frame_default)
        if not isinstance(frame, str):
            raise MissionError(f"frame: expected a frame name, got {frame!r}")
        mission = Mission(
            name=str(data.get("name", source.stem if source else "mission")),
            scene=scene,
            start=_vector(_require(data, "start", "mission"), nq, _start_label(section, nq)),
            waypoints=waypoints,
            control_period=_control_period(data.get("control_period", 0.1)),
            frame=frame,
            intervention_radius=_positive(
                data.get("intervention_radius", DEFAULT_INTERVENTION_RADIUS),
                "intervention_radius",
                MAX_INTERVENTION_RADIUS,
                " m",
            ),
            source=source,
            valves=_parse_valves(data.get("valves")),
            mode_cell_size=_parse_cell_sizes(data.get("mode_cell_size")),
            workspace_margin=_positive(
                data.get("workspace_margin", DEFAULT_WORKSPACE_MARGIN), "workspace_margin"
            ),
            robot=section,
        )
        _check_budget(mission, MissionError)
        return mission
    except MissionError as exc:
        if origin:
            raise MissionError(f"{origin}{exc}") from None
        raise


def _start_label(section: RobotSection | None, nq: int) -> str:
    if section is None:
        return "start"
    return f"start (robot {section.name}: {nq} coordinates)"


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
    document: dict[str, Any] = {
        "name": mission.name,
        "scene": mission.scene,
        "control_period": mission.control_period,
        "frame": mission.frame,
        "intervention_radius": mission.intervention_radius,
        "workspace_margin": mission.workspace_margin,
    }
    if mission.valves:
        document["valves"] = {
            name: {
                "position": [float(v) for v in valve.position],
                "handle_radius": valve.handle_radius,
            }
            for name, valve in mission.valves.items()
        }
    if mission.mode_cell_size is not None:
        document["mode_cell_size"] = [float(v) for v in mission.mode_cell_size]
    if mission.robot is not None:
        document["robot"] = section_to_dict(mission.robot)
    document["start"] = [float(v) for v in mission.start]
    document["waypoints"] = waypoints
    return document


def bundled_missions() -> dict[str, Path]:
    """Names and paths of the missions that ship with tpqp."""
    return {path.stem: path for path in sorted(missions_dir().glob("*.yaml"))}


def load_mission(name_or_path: str | Path, nq: int = 8) -> Mission:
    """Load a bundled mission by name or a YAML file by path.

    Bundled: ``"bop"``, ``"bop_corner"``, ``"trap"`` (scenes generated in code) and
    ``"iauv_testmap"`` (six viewpoints around the wall of the real 0.1 m OctoMap of the public
    iauv_demo, read from ``tpqp/maps/iauv_testmap.bt``).

    Raises:
        MissionError: unknown name, unreadable file, invalid YAML or an invalid field.
    """
    if not isinstance(name_or_path, (str, Path)):
        raise MissionError(f"a mission is a bundled name or a path, got {name_or_path!r}")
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
        raw = path.read_bytes()
    except OSError as exc:
        raise MissionError(f"{path}: cannot be read: {exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MissionError(
            f"{path}: not UTF-8 text (byte {raw[exc.start]:#04x} at offset {exc.start})"
        ) from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        raise MissionError(f"{path}: not valid YAML: {exc}") from None
    except MissionError as exc:
        raise MissionError(f"{path}: {exc}") from None
    return mission_from_dict(data, source=path, nq=nq, robot_lines=_section_lines(text, "robot"))


def _section_lines(text: str, section: str) -> dict[str, int]:
    """Line (1-based) of ``section`` (key ``""``) and of each key inside it."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return {}
    lines: dict[str, int] = {}
    if isinstance(root, yaml.MappingNode):
        for key, value in root.value:
            if isinstance(key, yaml.ScalarNode) and key.value == section:
                lines[""] = key.start_mark.line + 1
                if isinstance(value, yaml.MappingNode):
                    for sub_key, _ in value.value:
                        if isinstance(sub_key, yaml.ScalarNode):
                            lines[str(sub_key.value)] = sub_key.start_mark.line + 1
    return lines


class _UniqueKeyLoader(yaml.SafeLoader):
    """The safe YAML loader, except that a mapping key written twice is an error."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)  # type: ignore[no-untyped-call]
            line = key_node.start_mark.line + 1
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: SafeLoader itself reports it
                break
            if first is not None:
                raise MissionError(
                    f"duplicate key {key!r} on line {line} (first given on line {first})"
                )
            seen[key] = line
        return super().construct_mapping(node, deep=deep)
