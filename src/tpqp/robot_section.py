"""The ``robot:`` section of a mission file: which I-AUV runs the mission.

::

    robot:
      urdf: robots/my_rov.urdf          # relative to the mission file, or a bundled robot name
      base: planar4                     # x, y, z, yaw (default); fixed
      tool_frame: tool                  # the frame the waypoints place
      valve_joint: wrist_roll           # optional: the joint that turns a valve
      spheres: robots/my_rov.spheres.yaml   # or `fit`: fitted at load, cached beside the URDF
      exempt: [jaw]                     # with `fit`: the links mode 2 leaves outside
      posture: {shoulder: 0.3, elbow: 0.9}  # optional: the arm's rest posture [rad]
      velocity_limits: {base_x: 0.3, slew: 0.4}  # optional: overrides [m/s or rad/s]

Without the section the GIRONA 500 runs the mission, as before. ``base: free`` is refused:
only planar4 and fixed bases run missions (a free-floating vehicle would need a task that holds
roll and pitch level, which the default hierarchy does not have). Without ``spheres`` a bundled
robot uses its bundled sets, any other URDF the file ``<urdf stem>.spheres.yaml`` beside it.

Every field is checked; an error names the field, its line in the mission file and, for a
frame or joint the URDF lacks, the names it has (:class:`~tpqp.errors.MissionError`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tpqp.errors import MissionError, TpqpError
from tpqp.resources import bundled_robots
from tpqp.robot import BaseKind, Robot, WorkspaceBox
from tpqp.spheres import read_sphere_file, sphere_file_text

__all__ = [
    "RobotSection",
    "parse_robot_section",
    "build_robot",
    "section_to_dict",
    "load_robot_section",
    "rest_configuration",
]

SECTION_KEYS = {
    "urdf",
    "base",
    "tool_frame",
    "valve_joint",
    "spheres",
    "exempt",
    "posture",
    "velocity_limits",
}
MISSION_BASES = ("planar4", "fixed")
#: [m/s or rad/s] fastest velocity limit a mission may set.
MAX_VELOCITY_LIMIT = 10.0


@dataclass(frozen=True)
class RobotSection:
    """A validated ``robot:`` section (hashable: one robot is built per section and box).

    Attributes:
        urdf: the URDF file (resolved).
        name: ``urdf`` as written (a bundled name or a path), for writing the mission back.
        base: ``"planar4"`` or ``"fixed"``.
        tool_frame: the frame the waypoints place.
        valve_joint: the joint that turns a valve (its axis is the tool's z), or None.
        spheres: the sphere file, ``"fit"``, or None (bundled sets / ``<stem>.spheres.yaml``).
        exempt: links mode 2 leaves outside when ``spheres`` is ``fit``.
        posture: (joint, angle) of the arm's rest posture for the posture task.
        velocity_limits: (dof, limit) overriding the defaults.
    """

    urdf: Path
    name: str = field(compare=False)
    base: BaseKind = "planar4"
    tool_frame: str = "tool"
    valve_joint: str | None = None
    spheres: Path | str | None = None
    exempt: tuple[str, ...] = ()
    posture: tuple[tuple[str, float], ...] = ()
    velocity_limits: tuple[tuple[str, float], ...] = ()


def _where(key: str, lines: Mapping[str, int]) -> str:
    line = lines.get(key)
    return f"robot.{key}" + (f" (line {line})" if line else "")


def _text(value: Any, key: str, lines: Mapping[str, int]) -> str:
    if not isinstance(value, str) or not value.strip():
        raise MissionError(f"{_where(key, lines)}: expected a name, got {value!r}")
    return value


def _numbers(value: Any, key: str, lines: Mapping[str, int]) -> tuple[tuple[str, float], ...]:
    if not isinstance(value, Mapping) or not value:
        raise MissionError(f"{_where(key, lines)}: expected a mapping of joint names to numbers")
    pairs = []
    for name, number in value.items():
        if not isinstance(name, str):
            raise MissionError(f"{_where(key, lines)}: {name!r} is not a joint name")
        if isinstance(number, bool) or not isinstance(number, (int, float)):
            raise MissionError(f"{_where(key, lines)}.{name}: expected a number, got {number!r}")
        if not math.isfinite(number):
            raise MissionError(f"{_where(key, lines)}.{name}: must be finite, got {number!r}")
        pairs.append((name, float(number)))
    return tuple(pairs)


def parse_robot_section(
    raw: Any, folder: Path | None, lines: Mapping[str, int] | None = None
) -> RobotSection:
    """Check the fields of a ``robot:`` section (not yet against the URDF: see
    :func:`build_robot`).

    Args:
        raw: the parsed section.
        folder: the mission file's folder (relative paths), or None (the working directory).
        lines: line of each key in the mission file, for messages.

    Raises:
        MissionError: naming the field and its line.
    """
    lines = lines or {}
    if not isinstance(raw, Mapping):
        raise MissionError(f"robot (line {lines.get('', '?')}): expected a mapping of fields")
    unknown = sorted(str(k) for k in raw if k not in SECTION_KEYS)
    if unknown:
        raise MissionError(f"robot: unknown fields {unknown}; allowed: {sorted(SECTION_KEYS)}")
    if "urdf" not in raw:
        raise MissionError("robot: missing field 'urdf' (a URDF path or a bundled robot name)")
    name = _text(raw["urdf"], "urdf", lines)
    bundled = bundled_robots()
    base_dir = folder if folder is not None else Path.cwd()
    urdf = bundled[name] if name in bundled else (base_dir / name).resolve()
    if not urdf.is_file():
        raise MissionError(
            f"{_where('urdf', lines)}: URDF file not found: {urdf} (nor a bundled robot: "
            f"{', '.join(sorted(bundled))})"
        )
    base = raw.get("base", "planar4")
    if base == "free":
        raise MissionError(
            f"{_where('base', lines)}: 'free' is refused: only planar4 and fixed bases run "
            "missions (no task of the default hierarchy holds roll and pitch level)"
        )
    if base not in MISSION_BASES:
        raise MissionError(f"{_where('base', lines)}: expected planar4 or fixed, got {base!r}")
    tool_frame = _text(raw.get("tool_frame", "tool"), "tool_frame", lines)
    valve_joint = raw.get("valve_joint")
    if valve_joint is not None:
        valve_joint = _text(valve_joint, "valve_joint", lines)
    spheres: Path | str | None = None
    if "spheres" in raw:
        value = _text(raw["spheres"], "spheres", lines)
        if value == "fit":
            spheres = "fit"
        else:
            spheres = (base_dir / value).resolve()
            if not spheres.is_file():
                raise MissionError(f"{_where('spheres', lines)}: sphere file not found: {spheres}")
    exempt = raw.get("exempt", [])
    if not isinstance(exempt, list) or not all(isinstance(e, str) for e in exempt):
        raise MissionError(f"{_where('exempt', lines)}: expected a list of link names")
    if exempt and spheres != "fit":
        raise MissionError(
            f"{_where('exempt', lines)}: only with spheres: fit (a sphere file records its own)"
        )
    posture = _numbers(raw["posture"], "posture", lines) if "posture" in raw else ()
    velocity = (
        _numbers(raw["velocity_limits"], "velocity_limits", lines)
        if "velocity_limits" in raw
        else ()
    )
    for dof, limit in velocity:
        if not 0.0 < limit <= MAX_VELOCITY_LIMIT:
            raise MissionError(
                f"{_where('velocity_limits', lines)}.{dof}: must be within 0 .. "
                f"{MAX_VELOCITY_LIMIT:g} (m/s or rad/s), got {limit:g}"
            )
    return RobotSection(
        urdf=urdf,
        name=name,
        base=base,
        tool_frame=tool_frame,
        valve_joint=valve_joint,
        spheres=spheres,
        exempt=tuple(exempt),
        posture=posture,
        velocity_limits=velocity,
    )


def section_to_dict(section: RobotSection) -> dict[str, Any]:
    """The section as written in a mission file (paths absolute)."""
    document: dict[str, Any] = {
        "urdf": section.name if section.name in bundled_robots() else str(section.urdf),
        "base": section.base,
        "tool_frame": section.tool_frame,
    }
    if section.valve_joint is not None:
        document["valve_joint"] = section.valve_joint
    if section.spheres is not None:
        document["spheres"] = str(section.spheres)
    if section.exempt:
        document["exempt"] = list(section.exempt)
    if section.posture:
        document["posture"] = dict(section.posture)
    if section.velocity_limits:
        document["velocity_limits"] = dict(section.velocity_limits)
    return document


def _names(names: list[str]) -> str:
    return ", ".join(names)


def _sphere_content(section: RobotSection) -> Any:
    """The sphere file of a section (fitted and cached beside the URDF for ``fit``)."""
    if section.spheres == "fit":
        from tpqp.sphere_fitting import fit_spheres

        cache = section.urdf.with_suffix(".spheres.fit.yaml")
        if cache.is_file() and cache.stat().st_mtime >= section.urdf.stat().st_mtime:
            content = read_sphere_file(cache)
            if tuple(content.exempt) == section.exempt:
                return content
        print(
            f"tpqp: fitting the safety spheres of {section.urdf.name} (robot.spheres: fit); "
            f"a full fit can take tens of minutes, once: it is cached in {cache.name} "
            "(or run `tpqp spheres fit` once and name its file in robot.spheres)",
            file=sys.stderr,
        )
        fit = fit_spheres(section.urdf, exempt=section.exempt)
        content = fit.sphere_file()
        partial = cache.with_name(f".{cache.name}.partial")
        partial.write_text(
            sphere_file_text(
                content, f"Fitted at load by a mission (robot.spheres: fit): {fit.robot}"
            ),
            encoding="utf-8",
        )
        partial.replace(cache)  # a killed fit leaves no half-written cache
        return content
    if isinstance(section.spheres, Path):
        return read_sphere_file(section.spheres)
    beside = section.urdf.with_suffix(".spheres.yaml")
    return read_sphere_file(beside) if beside.is_file() else None


@lru_cache(maxsize=8)
def build_robot(
    section: RobotSection, workspace: WorkspaceBox | None = None, require_tool: bool = True
) -> Robot:
    """The robot of a section, its base in ``workspace`` (built once per section and box).

    ``require_tool=False`` skips the tool-frame check (``tpqp info`` on a bare URDF).

    Raises:
        MissionError: the URDF, its spheres or a field does not fit the robot: a frame or a
            joint it lacks (the message lists those it has), a sphere file for another robot,
            a valve joint whose axis is not the tool's z.
    """
    try:
        content = _sphere_content(section)
        robot = Robot.from_urdf(
            section.urdf, base=section.base, workspace=workspace, spheres=content
        )
    except TpqpError as exc:
        raise MissionError(f"robot: {exc}") from exc
    frames = sorted({f.name for f in robot.model.frames})
    if require_tool and not robot.has_frame(section.tool_frame):
        raise MissionError(
            f"robot.tool_frame: '{section.tool_frame}' is not a frame of {robot.name}; its "
            f"frames: {_names(frames)}"
        )
    joints = [n for n in robot.dof_names]
    arm = [n for n in joints if not n.startswith("base_")]
    if section.valve_joint is not None:
        if section.valve_joint not in arm:
            raise MissionError(
                f"robot.valve_joint: '{section.valve_joint}' is not a joint of {robot.name}; "
                f"its joints: {_names(arm)}"
            )
        state = robot.state(robot.neutral())
        axis = _joint_axis(robot, section.valve_joint, state)
        if not robot.has_frame(section.tool_frame):
            raise MissionError(f"robot.valve_joint: needs the tool frame '{section.tool_frame}'")
        tool_z = state.frame_rotation(section.tool_frame)[:, 2]
        if abs(float(np.dot(axis, tool_z))) < 1.0 - 1e-6:
            raise MissionError(
                f"robot.valve_joint: the axis of '{section.valve_joint}' is not the z axis of "
                f"'{section.tool_frame}' (a valve is turned about the tool's z)"
            )
    for name, angle in section.posture:
        if name not in arm:
            raise MissionError(
                f"robot.posture.{name}: not a joint of {robot.name}; its joints: {_names(arm)}"
            )
        index = robot.coordinate_names.index(name)
        lower, upper = robot.position_lower[index], robot.position_upper[index]
        if not lower <= angle <= upper:
            raise MissionError(
                f"robot.posture.{name}: {angle:g} rad is outside the joint's range "
                f"[{lower:g}, {upper:g}]"
            )
    if section.velocity_limits:
        velocity = np.array(robot.velocity_limit, dtype=float)
        for name, limit in section.velocity_limits:
            if name not in joints:
                raise MissionError(
                    f"robot.velocity_limits.{name}: not a degree of freedom of {robot.name}; "
                    f"its dofs: {_names(joints)}"
                )
            velocity[joints.index(name)] = limit
        robot = Robot.from_urdf(
            section.urdf,
            base=section.base,
            workspace=workspace,
            velocity_limit=velocity,
            spheres=content,
        )
    if robot.sphere_modes == ():
        raise MissionError(
            f"robot.spheres: robot {robot.name} has no safety spheres: give a sphere file "
            f"(tpqp spheres fit {section.urdf} --out FILE.yaml) or spheres: fit"
        )
    return robot


def _joint_axis(robot: Robot, joint: str, state: Any) -> np.ndarray:
    """World axis of a revolute joint at ``state`` (its angular Jacobian column)."""
    column = robot.dof_names.index(joint)
    jacobian = (
        state.frame_jacobian(robot.model.frames[robot.frame_id(joint)].name)
        if robot.has_frame(joint)
        else None
    )
    if jacobian is None:
        raise MissionError(f"robot.valve_joint: '{joint}' has no frame")
    axis = jacobian[3:, column]
    return axis / max(float(np.linalg.norm(axis)), 1e-12)


def rest_posture(section: RobotSection | None, robot: Robot, start: np.ndarray) -> np.ndarray:
    """The posture task's nominal configuration: ``start`` with the section's posture joints."""
    q = np.array(start, dtype=float)
    if section is None:
        return q
    names = robot.coordinate_names
    for name, angle in section.posture:
        q[names.index(name)] = angle
    return q


def load_robot_section(robot: str | Path) -> RobotSection:
    """The robot a command names (``tpqp missions random --robot ROBOT``).

    ``robot`` is a bundled robot name (:func:`tpqp.resources.bundled_robots`), a URDF file, or
    a YAML file holding a ``robot:`` section (its fields as in a mission file, paths relative
    to that file). Checked as a mission's section is (:func:`parse_robot_section`; the URDF
    itself is checked by :func:`build_robot`).

    Raises:
        MissionError: neither a bundled name nor a file, an unreadable file or invalid YAML, a
            YAML file without a ``robot:`` mapping, or a bad field (the message names the file).
    """
    text = str(robot)
    bundled = bundled_robots()
    if text in bundled:
        return parse_robot_section({"urdf": text}, None)
    path = Path(text).expanduser()
    if not path.is_file():
        raise MissionError(
            f"robot {text!r} is neither a bundled robot ({', '.join(sorted(bundled))}) nor a "
            "URDF or YAML file"
        )
    try:
        content = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(f"{path}: cannot be read: {exc}") from None
    if path.suffix.lower() in (".urdf", ".xml") or content.lstrip().startswith("<"):
        return parse_robot_section({"urdf": str(path.resolve())}, None)
    try:
        data = yaml.safe_load(content)
    except yaml.YAMLError as exc:
        raise MissionError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, Mapping) or "robot" not in data:
        raise MissionError(
            f"{path}: expected a URDF, or a YAML file with a robot: section "
            "(urdf, base, tool_frame, ...: docs/robots.md)"
        )
    try:
        return parse_robot_section(data["robot"], path.resolve().parent, _robot_lines(content))
    except MissionError as exc:
        raise MissionError(f"{path}: {exc}") from None


def _robot_lines(text: str) -> dict[str, int]:
    """Line (1-based) of the ``robot`` key (key ``""``) and of each key inside it."""
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    lines: dict[str, int] = {}
    for key, value in root.value if isinstance(root, yaml.MappingNode) else ():
        if isinstance(key, yaml.ScalarNode) and key.value == "robot":
            lines[""] = key.start_mark.line + 1
            for sub_key, _ in value.value if isinstance(value, yaml.MappingNode) else ():
                lines[str(sub_key.value)] = sub_key.start_mark.line + 1
    return lines


def rest_configuration(robot: Robot, section: RobotSection | None = None) -> np.ndarray:
    """A configuration of ``robot`` with the arm at rest, inside its joint limits.

    The section's ``posture`` joints take their angles; every other arm coordinate keeps its
    neutral value (0) when that lies strictly inside the joint's limits, else takes the middle
    of its range (the Alpha 5's joints all start at 0, their lower limit). The base
    coordinates keep their neutral values.
    """
    q = robot.neutral()
    lower, upper = robot.position_lower, robot.position_upper
    for index, name in enumerate(robot.coordinate_names):
        if name.startswith("base_") or lower[index] < q[index] < upper[index]:
            continue
        if math.isfinite(lower[index]) and math.isfinite(upper[index]):
            q[index] = 0.5 * (lower[index] + upper[index])
    return rest_posture(section, robot, q)
