"""Random missions around a scene's structure, for any I-AUV: ``tpqp missions random``.

A generated mission is an inspection tour on a ring around the structure, optionally ending
with turning a valve. Every quantity is drawn uniformly from a range of
:class:`RandomMissionSpec`; ranges left at ``None`` are derived from the scene (the bounding
box of its occupied cells) and from the robot (:class:`RobotMeasures`). The distances below are
written in metres of the GIRONA 500 (the default robot); for another robot each is multiplied
by the robot's **scale** ``s``:

* **robot length** ``L``: the radius of the smallest ball about the vehicle centre that holds
  every mode-1 safety sphere with the arm at rest (the body that must clear the structure
  while inspecting): 1.60 m for the GIRONA 500, 0.70 m for the bundled BlueROV2. The scale is
  ``s = L / L_GIRONA`` (0.435 for the BlueROV2; exactly 1 for the GIRONA 500).
* **start**: the vehicle on a ring of radius ``start_radius`` [m] about the structure's vertical
  axis, at vehicle depth ``start_depth`` (world z, NED), facing the axis, arm at rest (the
  ``robot:`` section's posture; any other joint at 0 when 0 lies inside its limits, else at
  mid-range: :func:`tpqp.robot_section.rest_configuration`). Default radius: ``radius``
  upper end + 1 s .. 3 s; default depth: ``depth``.
* **viewpoints**: ``viewpoints`` (lo, hi) inspection waypoints per mission. The tool is placed on
  a ring of radius ``radius`` [m] about the axis (default: half the horizontal diagonal of the
  structure + 1.5 s .. 3 s) at tool depth ``depth`` (default: top of the structure + 0.5 s ..
  bottom - 1 s), the vehicle facing the axis with the arm at rest: the tool's orientation is
  its rest orientation on the vehicle turned by the vehicle's yaw (a pure yaw for the GIRONA
  500, whose stowed tool is aligned with the vehicle). The first viewpoint's bearing is
  uniform; each next one is ``step_deg`` degrees further around the ring, all in one direction
  (drawn once per mission).
* **intervention**: with probability ``intervention``, the mission ends by turning a valve of
  the scene drawn at random by ``turn_deg`` degrees: a standoff 2 s in front of the handle tip,
  then the pre-grasp at 0.18 s, the grasp with the turn at 0.01 m and the retreat to 0.48 s,
  the tool's z along the valve axis into the panel (as in the bundled ``bop`` mission; for a
  tool not aligned with the vehicle, the roll about that axis nearest its rest orientation).
  Only scenes with a valve layout accept ``intervention > 0``: the registered ``bop`` scene.
  A scene read from a ``.bt`` file has none (a mission declares valves on it in ``valves:``,
  as a ball around each handle without its axis, which a generator cannot approach).
* **yaw**: the tour's yaw sweep (the steps between viewpoints, plus 360 degrees for the start
  and intervention legs) must stay 30 degrees inside the span of the robot's yaw joint (690
  degrees for the +-2 pi base yaw); a robot without yaw limits has no bound.
* **robot-sized map cells and speeds**: when ``s < 1`` the files set ``mode_cell_size`` to the
  paper's 0.96 m and 0.12 m times ``s`` (the octree depths nearest to those are used:
  0.4 m and 0.05 m for the BlueROV2 on a 0.05 m map) and ``intervention_radius`` to 2 s; a
  larger robot keeps the defaults (a coarser cell only swallows more of the structure). When
  the robot's base velocity limits are below the GIRONA 500's (0.5, 0.25, 0.4 m/s, 0.3 rad/s),
  the default ``speed`` (0.3 m/s), the intervention speeds and the valve turn's rate are
  multiplied by the smallest ratio ``f`` (and the default ``timeout``, 120 s, divided by it).

A robot other than the default is written into every file as its ``robot:`` section (a
bundled name, or absolute paths), so the files load from wherever they are. A viewpoint (or
start) that the validator (:func:`tpqp.simulation.check_against_scene`, with the mission's
robot) rejects is drawn again; :class:`GeneratedMissions` counts the redraws. Mission ``index``
of seed ``seed`` is drawn from its own stream ``numpy.random.default_rng([seed, index])``: the
same seed gives the same files, and mission ``k`` does not depend on how many are generated.
Every file written is read back and validated before the generator returns.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tpqp.errors import MissionError
from tpqp.mission import (
    DEFAULT_ANGULAR_SPEED,
    DEFAULT_WORKSPACE_MARGIN,
    MAX_TIMEOUT,
    load_mission,
    mission_from_dict,
)
from tpqp.octree import DEFAULT_INTERVENTION_RADIUS, MODE_CELL_SIZES
from tpqp.quaternions import rotation_to_quaternion
from tpqp.reference import rotation_about_local_z
from tpqp.robot import GIRONA500_BASE_VELOCITY, Robot
from tpqp.robot_section import (
    RobotSection,
    build_robot,
    load_robot_section,
    rest_configuration,
    section_to_dict,
)
from tpqp.scenes import SCENES, Scene, resolve_scene

Range = tuple[float, float]

MAX_DRAWS = 200
"""Draws allowed for one viewpoint (or start) before the ranges are declared unusable."""

# Distances in metres of the GIRONA 500; multiplied by the robot's scale (module docstring).
PANEL_STANDOFF = 2.0  # [m] tool in front of the handle tip, along the valve axis
PRE_GRASP = 0.18  # [m]
GRASP = 0.01  # [m] the intervention tolerance off the handle tip, for every robot
RETREAT = 0.48  # [m]
RING_OFFSET = (1.5, 3.0)  # [m] viewpoint ring beyond half the structure's diagonal
START_OFFSET = (1.0, 3.0)  # [m] start ring beyond the viewpoint ring
DEPTH_MARGINS = (0.5, 1.0)  # [m] viewpoints below the structure's top, above its bottom
SPEED = 0.3  # [m/s] default reference speed of the inspection legs
TIMEOUT = 120.0  # [s] default per-waypoint timeout of the inspection legs
INTERVENTION_SPEEDS = (0.1, 0.05, 0.05)  # [m/s] pre-grasp, grasp, retreat legs
TURN_RATE = 0.2  # [rad/s] the valve turn
YAW_MARGIN_DEG = 30.0
"""[deg] the tour's yaw sweep stays this far inside the span of the yaw joint."""
YAW_SPAN_LIMIT = math.radians(690.0)
"""Largest yaw a tour of the GIRONA 500 may sweep (the start leg and the intervention up to 180
degrees each, plus the steps between viewpoints): its base yaw joint spans 4 pi (720 degrees),
less :data:`YAW_MARGIN_DEG`. Other robots: :attr:`RobotMeasures.yaw_span_deg`."""
_UNBOUNDED = 1e10  # [rad] a joint limit beyond this is "no limit" (Pinocchio's +-max float)


@dataclass(frozen=True)
class RobotMeasures:
    """What the generator takes from the robot (module docstring).

    Attributes:
        robot: the robot the missions are validated against (its base in the missions' box).
        section: its ``robot:`` section, written into the files (None: the default GIRONA 500,
            no section).
        frame: the frame the waypoints place (the section's ``tool_frame``).
        rest: the start configuration with the base at the origin, the arm at rest (nq,).
        length: radius of the ball about the vehicle centre holding the mode-1 spheres at
            rest [m].
        scale: ``length`` over the GIRONA 500's.
        tool_rotation: the frame's orientation in the vehicle's at rest (3, 3).
        yaw_span_deg: span of the yaw joint [deg], None when unlimited.
        speed_factor: the smallest ratio of the base velocity limits to the GIRONA 500's,
            at most 1.
    """

    robot: Robot
    section: RobotSection | None
    frame: str
    rest: np.ndarray
    length: float
    scale: float
    tool_rotation: np.ndarray
    yaw_span_deg: float | None
    speed_factor: float

    @property
    def tool_aligned(self) -> bool:
        """Whether the tool at rest is aligned with the vehicle (the GIRONA 500's stowed arm)."""
        return bool(np.allclose(self.tool_rotation, np.eye(3), atol=1e-9))

    @property
    def yaw_middle(self) -> float:
        """Middle of the yaw joint's range [rad] (0 when unlimited)."""
        if self.yaw_span_deg is None:
            return 0.0
        return 0.5 * float(self.robot.position_lower[3] + self.robot.position_upper[3])

    def cell_sizes(self) -> tuple[float, float] | None:
        """``mode_cell_size`` of the files: the defaults times the scale when it is < 1."""
        if self.scale >= 1.0:
            return None
        mode1, mode2 = (round(size * self.scale, 3) for size in MODE_CELL_SIZES)
        return mode1, mode2

    def intervention_radius(self) -> float | None:
        """``intervention_radius`` of the files: the default times the scale when it is < 1."""
        if self.scale >= 1.0:
            return None
        return round(DEFAULT_INTERVENTION_RADIUS * self.scale, 3)


def _rest_length(robot: Robot, rest: np.ndarray) -> float:
    """Radius of the ball about the vehicle centre that holds the mode-1 spheres at ``rest``."""
    if 1 not in robot.sphere_modes:
        raise MissionError(f"random missions: robot {robot.name} has no mode-1 safety spheres")
    state = robot.state(rest)
    spheres = robot.safety_spheres(1)
    centres = state.sphere_centers(spheres)
    radii = np.array([s.radius for s in spheres.spheres], dtype=float)
    centre = np.asarray(rest[:3], dtype=float)
    return float(np.max(np.linalg.norm(centres - centre, axis=1) + radii))


@functools.lru_cache(maxsize=1)
def _girona_length() -> float:
    robot = Robot.girona500()
    return _rest_length(robot, rest_configuration(robot))


def robot_measures(robot: Robot, section: RobotSection | None = None) -> RobotMeasures:
    """The robot-derived quantities of the generator (module docstring).

    Raises:
        MissionError: a robot without a mobile (planar4) base or without mode-1 spheres, or
            whose tracking frame is missing.
    """
    if robot.base != "planar4":
        raise MissionError(
            f"random missions: robot {robot.name} has a {robot.base!r} base; the tours need a "
            "planar4 base (x, y, z, yaw)"
        )
    frame = "tool" if section is None else section.tool_frame
    if not robot.has_frame(frame):
        raise MissionError(f"random missions: robot {robot.name} has no frame {frame!r}")
    rest = rest_configuration(robot, section)
    rest[:4] = 0.0
    length = _rest_length(robot, rest)
    state = robot.state(rest)
    lower, upper = float(robot.position_lower[3]), float(robot.position_upper[3])
    bounded = math.isfinite(lower) and math.isfinite(upper) and max(-lower, upper) < _UNBOUNDED
    ratios = np.asarray(robot.velocity_limit[:4], dtype=float) / GIRONA500_BASE_VELOCITY
    tool_rotation = np.array(state.frame_rotation(frame), dtype=float)
    for array in (rest, tool_rotation):
        array.flags.writeable = False
    return RobotMeasures(
        robot=robot,
        section=section,
        frame=frame,
        rest=rest,
        length=length,
        scale=length / _girona_length(),
        tool_rotation=tool_rotation,
        yaw_span_deg=round(math.degrees(upper - lower), 6) if bounded else None,
        speed_factor=min(1.0, float(np.min(ratios))),
    )


@dataclass(frozen=True)
class RandomMissionSpec:
    """Ranges of :func:`generate_missions` (module docstring); ``None`` = from the scene and
    the robot.

    Attributes:
        viewpoints: inclusive range of the number of inspection viewpoints per mission.
        radius: ring radius of the viewpoints (tool) about the structure's axis [m].
        depth: world z of the viewpoints (tool), NED [m].
        step_deg: bearing step between consecutive viewpoints [deg].
        start_radius: ring radius of the start (vehicle centre) [m].
        start_depth: world z of the start (vehicle centre) [m].
        intervention: probability that a mission ends by turning a valve.
        turn_deg: valve rotation [deg].
        speed: reference speed along the inspection legs [m/s] (default 0.3, lower for a
            slower robot).
        timeout: per-waypoint timeout of the inspection legs [s] (default 120, longer for a
            slower robot).
    """

    viewpoints: tuple[int, int] = (1, 3)
    radius: Range | None = None
    depth: Range | None = None
    step_deg: Range = (30.0, 90.0)
    start_radius: Range | None = None
    start_depth: Range | None = None
    intervention: float = 0.0
    turn_deg: Range = (45.0, 90.0)
    speed: float | None = None
    timeout: float | None = None

    def resolved(self, scene: Scene, robot: RobotMeasures | None = None) -> RandomMissionSpec:
        """The spec with every ``None`` range derived from the scene and the robot, checked.

        Args:
            scene: the scene.
            robot: the robot's measures (None: the GIRONA 500).

        Raises:
            MissionError: an empty or reversed range, a negative radius, a probability outside
                [0, 1], an intervention asked of a scene without valves, or a tour that could
                turn the vehicle by more than its yaw joint allows.
        """
        measures = robot or _default_measures()
        s, f = measures.scale, measures.speed_factor
        lo, hi = (np.asarray(b, dtype=float) for b in scene.octree.bounds)
        half_diagonal = 0.5 * float(np.linalg.norm(hi[:2] - lo[:2]))
        radius = self.radius or (
            half_diagonal + RING_OFFSET[0] * s,
            half_diagonal + RING_OFFSET[1] * s,
        )
        depth = self.depth or (
            float(lo[2]) + DEPTH_MARGINS[0] * s,
            float(hi[2]) - DEPTH_MARGINS[1] * s,
        )
        spec = replace(
            self,
            radius=radius,
            depth=depth,
            start_radius=self.start_radius
            or (radius[1] + START_OFFSET[0] * s, radius[1] + START_OFFSET[1] * s),
            start_depth=self.start_depth or depth,
            speed=self.speed if self.speed is not None else SPEED * f,
            timeout=self.timeout if self.timeout is not None else min(TIMEOUT / f, MAX_TIMEOUT),
        )
        spec._check(scene, measures)
        return spec

    def _check(self, scene: Scene, robot: RobotMeasures) -> None:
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
                " (only a registered scene with a valve layout, bop, has valves to turn; a .bt "
                "map has none)"
            )
        if not (0.0 < self.turn_deg[0] <= self.turn_deg[1] <= 360.0):
            raise MissionError(
                f"random missions: turn_deg must lie in (0, 360], got {self.turn_deg}"
            )
        assert self.speed is not None and self.timeout is not None
        if not (self.speed > 0.0 and self.timeout > 0.0):
            raise MissionError("random missions: speed and timeout must be > 0")
        if robot.yaw_span_deg is None:
            return
        limit = robot.yaw_span_deg - YAW_MARGIN_DEG
        if self.viewpoints[1] * max(abs(v) for v in self.step_deg) + 360.0 > limit:
            raise MissionError(
                f"random missions: {self.viewpoints[1]} viewpoints of up to "
                f"{max(self.step_deg)} deg may turn the vehicle by more than its yaw joint "
                f"allows ({limit:g} deg with the start and intervention legs); lower viewpoints "
                "or step_deg"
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
        number = key in ("intervention", "speed", "timeout")
        try:
            if key == "viewpoints":
                values[key] = _pair(value, int)
            elif number:
                values[key] = float(value)
            else:
                values[key] = _pair(value, float)
        except (TypeError, ValueError):
            kind = "a number" if number else "a range [lo, hi]"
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
        spec: the spec with the scene- and robot-derived ranges filled in.
        robot: the robot's measures (scale, rest posture, ...).
    """

    paths: list[Path] = field(default_factory=list)
    viewpoint_redraws: int = 0
    start_redraws: int = 0
    spec: RandomMissionSpec | None = None
    robot: RobotMeasures | None = None


def scene_valves(scene: Scene) -> tuple[str, ...]:
    """Names of the valves of a scene (empty when it has none)."""
    return tuple(getattr(scene.layout, "valve_names", ()))


RobotArgument = RobotSection | str | Path | Robot | None
"""What :func:`generate_missions` takes as ``robot``."""


def _robot_inputs(robot: RobotArgument, scene: Scene) -> RobotMeasures:
    """The measures of the missions' robot, its base in the box the runs will give it."""
    from tpqp.controller import workspace_box
    from tpqp.simulation import robot_in_workspace

    box = workspace_box(scene.bounds, DEFAULT_WORKSPACE_MARGIN)
    if isinstance(robot, Robot):
        if robot.name != "girona500_arm":
            raise MissionError(
                f"random missions: pass robot {robot.name} as a robot: section, a bundled name "
                "or a file, so that the missions can name it"
            )
        return robot_measures(robot)
    if robot is None:
        return robot_measures(robot_in_workspace(box))
    section = robot if isinstance(robot, RobotSection) else load_robot_section(robot)
    return robot_measures(build_robot(section, box), section)


@functools.lru_cache(maxsize=1)
def _default_measures() -> RobotMeasures:
    return robot_measures(Robot.girona500())


def generate_missions(
    scene: str | Scene,
    count: int,
    seed: int,
    out_dir: str | Path,
    spec: RandomMissionSpec | None = None,
    robot: RobotArgument = None,
) -> GeneratedMissions:
    """Write ``count`` valid random missions on ``scene`` to ``out_dir``.

    ``scene`` is a registered scene name or an OctoMap ``.bt`` path
    (:func:`tpqp.scenes.resolve_scene`), or a built
    :class:`Scene` (for instance one read from an OctoMap ``.bt`` file); the missions' ``scene``
    field is its registered name, else the absolute path of its map file. Files are
    ``<scene>_s<seed>_<index>.yaml``; the mission names are the file stems.

    ``robot`` is the I-AUV that runs the missions: a :class:`RobotSection`, a bundled robot
    name, a URDF file or a YAML file with a ``robot:`` section
    (:func:`tpqp.robot_section.load_robot_section`); None (or a GIRONA 500 :class:`Robot`) is
    the GIRONA 500, whose files carry no ``robot:`` section.

    Raises:
        MissionError: bad count, spec or robot, or ranges in which no valid viewpoint can be
            drawn.
        SceneError: unknown scene.
    """
    from tpqp.simulation import check_against_scene

    if count < 1:
        raise MissionError(f"random missions: count must be >= 1, got {count}")
    built = scene if isinstance(scene, Scene) else resolve_scene(scene)
    measures = _robot_inputs(robot, built)
    spec = (spec or RandomMissionSpec()).resolved(built, measures)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene_field = _scene_field(scene, built)
    stem = Path(built.name).stem
    result = GeneratedMissions(spec=spec, robot=measures)
    for index in range(count):
        name = f"{stem}_s{seed}_{index:03d}"
        rng = np.random.default_rng([seed, index])
        document = _draw_mission(name, scene_field, built, spec, rng, measures, result)
        path = out / f"{name}.yaml"
        header = f"# Random mission {index} of seed {seed} on scene {built.name!r} (tpqp)\n"
        text = yaml.safe_dump(document, sort_keys=False, width=120, default_flow_style=None)
        path.write_text(header + text)
        mission = load_mission(path, nq=measures.robot.nq)
        check_against_scene(mission, built, measures.robot)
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
    measures: RobotMeasures,
    counts: GeneratedMissions,
) -> dict[str, Any]:
    from tpqp.simulation import check_against_scene

    assert spec.radius and spec.depth and spec.start_radius and spec.start_depth
    robot = measures.robot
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
        document = _document(name, scene_field, start, waypoints, spec, measures)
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
        return [float(position[0]), float(position[1]), z, _facing(start_bearing)] + [
            float(v) for v in measures.rest[4:]
        ]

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
                measures,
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
        waypoints += _intervention(scene, valve, turn, measures)
        error = check(start, waypoints)
        if error is not None:
            raise MissionError(f"random missions: the intervention on {valve} is invalid: {error}")
    start = _center_yaw(start, waypoints, measures)
    return _document(name, scene_field, start, waypoints, spec, measures)


def _facing(bearing: float) -> float:
    """Yaw of a vehicle at ``bearing`` on a ring that faces the ring's axis, in (-pi, pi]."""
    return math.atan2(-math.sin(bearing), -math.cos(bearing))


def _yaw_quaternion(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def _yaw_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _tool_quaternion(yaw: float, measures: RobotMeasures) -> list[float]:
    """Orientation of the tool at rest on a vehicle of heading ``yaw``."""
    if measures.tool_aligned:
        return _yaw_quaternion(yaw)
    rotation = _yaw_rotation(yaw) @ measures.tool_rotation
    return [float(v) for v in rotation_to_quaternion(rotation)]


def _viewpoint(
    index: int,
    axis: np.ndarray,
    bearing: float,
    radius: float,
    depth: float,
    measures: RobotMeasures,
) -> dict[str, Any]:
    position = axis + radius * np.array([math.cos(bearing), math.sin(bearing)])
    return {
        "name": f"view{index}",
        "kind": "inspection",
        "position": [round(float(position[0]), 4), round(float(position[1]), 4), round(depth, 4)],
        "quaternion": _tool_quaternion(_facing(bearing), measures),
    }


def _approach_rotation(valve_rotation: np.ndarray, measures: RobotMeasures) -> np.ndarray:
    """The tool's orientation at a valve: z along the valve axis into the panel.

    A tool aligned with the vehicle at rest (the GIRONA 500's, pointing down) gets its x along
    the valve's -x (the bundled ``bop`` mission's orientation). Any other tool gets the roll
    about the axis nearest its rest orientation on a vehicle facing the panel: the smallest
    rotation that takes its rest z onto the axis.
    """
    if measures.tool_aligned:
        return valve_rotation @ np.diag([-1.0, 1.0, -1.0])
    into = -valve_rotation[:, 2]
    heading = math.atan2(into[1], into[0]) if math.hypot(into[0], into[1]) > 1e-6 else 0.0
    rest = _yaw_rotation(heading) @ measures.tool_rotation
    return _rotation_between(rest[:, 2], into) @ rest


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation that takes unit vector ``a`` onto unit vector ``b``."""
    import pinocchio as pin

    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    sine, cosine = float(np.linalg.norm(axis)), float(np.dot(a, b))
    if sine < 1e-12:
        if cosine > 0.0:
            return np.eye(3)
        other = np.eye(3)[int(np.argmin(np.abs(a)))]  # a half turn about any axis normal to a
        axis = np.cross(a, other)
        return np.asarray(pin.exp3(math.pi * axis / np.linalg.norm(axis)))
    return np.asarray(pin.exp3(axis / sine * math.atan2(sine, cosine)))


def _intervention(
    scene: Scene, valve: str, turn_deg: float, measures: RobotMeasures
) -> list[dict[str, Any]]:
    """Standoff, pre-grasp, grasp + turn and retreat in front of a valve, tool along -axis."""
    layout: Any = scene.layout
    pose = layout.valve_pose(valve)
    tip = np.asarray(layout.handle_tip(valve), dtype=float)
    axis = pose.rotation[:, 2]
    tool = _approach_rotation(pose.rotation, measures)
    approach = [float(v) for v in rotation_to_quaternion(tool)]
    turned = rotation_about_local_z(tool, math.radians(turn_deg))
    retreat = [float(v) for v in rotation_to_quaternion(turned)]
    s, f = measures.scale, measures.speed_factor
    pre_speed, grasp_speed, retreat_speed = (v * f for v in INTERVENTION_SPEEDS)

    def at(offset: float) -> list[float]:
        return [round(float(v), 4) for v in tip + offset * axis]

    return [
        {"name": "panel_standoff", "kind": "inspection", "position": at(PANEL_STANDOFF * s),
         "quaternion": approach},
        {"name": "pre_grasp", "kind": "intervention", "position": at(PRE_GRASP * s),
         "quaternion": list(approach), "speed": pre_speed},
        {"name": "grasp", "kind": "intervention", "position": at(GRASP),
         "quaternion": list(approach),
         "speed": grasp_speed,
         "action": {"turn_valve": {"angle_deg": round(turn_deg, 2), "valve": valve,
                                   "angular_speed": TURN_RATE * f}}},
        {"name": "retreat", "kind": "intervention", "position": at(RETREAT * s),
         "quaternion": retreat, "speed": retreat_speed},
    ]  # fmt: skip


def _waypoint_yaw(waypoint: Mapping[str, Any], measures: RobotMeasures) -> float:
    """The vehicle's heading at a waypoint (that of the arm at rest, for a tool not aligned
    with the vehicle; else the tool's forward axis: its x, or its z when that is horizontal)."""
    x, y, z, w = waypoint["quaternion"]
    rotation = _rotation(x, y, z, w)
    if not measures.tool_aligned:
        rotation = rotation @ measures.tool_rotation.T
        return math.atan2(rotation[1, 0], rotation[0, 0])
    forward = rotation[:, 0] if abs(rotation[2, 2]) > 0.5 else rotation[:, 2]
    return math.atan2(forward[1], forward[0])


def _rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    from tpqp.quaternions import quaternion_to_rotation

    return quaternion_to_rotation([x, y, z, w])


def _center_yaw(
    start: list[float], waypoints: list[dict[str, Any]], measures: RobotMeasures
) -> list[float]:
    """Shift the start yaw by 2 pi k so that the tour's yaw stays mid-range of the joint.

    The controller turns by the shortest rotation on every leg, so the yaw joint follows the
    unwrapped sequence of yaws; a tour that keeps going one way would otherwise run into the
    joint's limits.
    """
    yaws = np.unwrap([start[3], *(_waypoint_yaw(w, measures) for w in waypoints)])
    middle = 0.5 * (float(np.min(yaws)) + float(np.max(yaws))) - measures.yaw_middle
    shift = -2.0 * math.pi * round(middle / (2.0 * math.pi))
    return [*start[:3], float(start[3] + shift), *start[4:]]


def _document(
    name: str,
    scene_field: str,
    start: list[float],
    waypoints: list[dict[str, Any]],
    spec: RandomMissionSpec,
    measures: RobotMeasures,
) -> dict[str, Any]:
    document: dict[str, Any] = {"name": name, "scene": scene_field}
    if measures.section is not None:
        document["robot"] = section_to_dict(measures.section)
    cells, region = measures.cell_sizes(), measures.intervention_radius()
    if cells is not None:
        document["mode_cell_size"] = list(cells)
    if region is not None:
        document["intervention_radius"] = region
    inspection: dict[str, Any] = {"timeout": spec.timeout, "speed": spec.speed}
    intervention: dict[str, Any] = {"timeout": 90.0}
    factor = measures.speed_factor
    if factor < 1.0:  # a slower robot: slower turns, longer intervention legs
        inspection["angular_speed"] = round(DEFAULT_ANGULAR_SPEED * factor, 6)
        intervention["angular_speed"] = round(DEFAULT_ANGULAR_SPEED * factor, 6)
        intervention["timeout"] = min(round(90.0 / factor, 3), MAX_TIMEOUT)
    document.update(
        {
            "control_period": 0.1,
            "frame": measures.frame,
            "start": [round(float(v), 6) for v in start],
            "defaults": {"inspection": inspection, "intervention": intervention},
            "waypoints": waypoints,
        }
    )
    return document
