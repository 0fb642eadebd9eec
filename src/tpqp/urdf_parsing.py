"""URDF files: locate, check and parse them into Pinocchio models.

What :meth:`tpqp.robot.Robot.from_urdf` does before it has a robot: :func:`check_urdf_file`
reads the XML itself and names the joint or link and the line of what Pinocchio would only
call "not a valid URDF model", would report without a name (a negative velocity or effort
limit) or would accept (a zero joint axis, a shape with a negative or zero dimension): an
unknown type, a missing link, ``lower > upper``...;
:func:`build_models` parses the file with Pinocchio into the kinematic model and its collision
and visual geometry under one root joint (:func:`root_joint`: the GIRONA 500's x, y, z, yaw
composite, a free-flyer, or none), and turns what the C++ URDF parser writes to stderr into
the message of a :class:`~tpqp.errors.ModelFileError`. :func:`example_robot_urdf` finds the
URDFs of the ``example-robot-data`` wheel.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any
from xml.parsers import expat

import pinocchio as pin

from tpqp.errors import ConfigurationError, ModelFileError

__all__ = [
    "BASE_KINDS",
    "ROOT_JOINT_NAME",
    "build_models",
    "check_urdf_file",
    "example_robot_urdf",
    "root_joint",
]

#: Base kinds a URDF can be loaded with (see :class:`tpqp.robot.Robot`).
BASE_KINDS = ("planar4", "fixed", "free")
#: Name of the base joint added at the URDF root (not for a fixed base).
ROOT_JOINT_NAME = "base"


def _site_package_dirs() -> list[Path]:
    """Folders where pip-installed packages live (for the example-robot-data wheel)."""
    folders: list[Path] = []
    spec = importlib.util.find_spec("pinocchio")
    if spec is not None and spec.origin is not None:
        # .../site-packages/cmeel.prefix/lib/pythonX.Y/site-packages/pinocchio/__init__.py
        for parent in Path(spec.origin).resolve().parents:
            if parent.name == "cmeel.prefix":
                folders.append(parent.parent)
                break
    folders += [Path(p) for p in sys.path if p.endswith("site-packages")]
    return folders


def example_robot_urdf(name: str) -> tuple[Path, Path]:
    """Locate a URDF shipped by the ``example-robot-data`` wheel.

    The wheel installs ``<site-packages>/cmeel.prefix/share/example-robot-data/robots`` and no
    Python loader. URDF ``package://example-robot-data/...`` URIs resolve with the ``share``
    folder as package dir.

    Args:
        name: ``"panda"``, ``"ur5"`` (and the other names below) or ``"<folder>/<file>"`` relative
            to the ``robots`` folder, e.g. ``"ur_description/urdf/ur10_robot.urdf"``.

    Returns:
        ``(urdf_path, package_dir)``.

    Raises:
        ModelFileError: If the wheel or the URDF cannot be found.
    """
    known = {
        "panda": "panda_description/urdf/panda.urdf",
        "ur3": "ur_description/urdf/ur3_robot.urdf",
        "ur5": "ur_description/urdf/ur5_robot.urdf",
        "ur10": "ur_description/urdf/ur10_robot.urdf",
    }
    relative = known.get(name, name)
    for folder in _site_package_dirs():
        share = folder / "cmeel.prefix" / "share"
        candidate = share / "example-robot-data" / "robots" / relative
        if candidate.is_file():
            return candidate, share
    raise ModelFileError(
        f"example-robot-data URDF {relative!r} (robot {name!r}) not found; known short names: "
        f"{sorted(known)}; is the example-robot-data wheel installed?"
    )


def check_urdf_file(path: Path) -> None:
    """Raise :class:`ModelFileError` unless ``path`` is a readable XML file with a <robot>
    whose joints (:func:`_check_urdf_joints`) and link shapes (:func:`_check_urdf_shapes`)
    make sense; the message names the joint or link, the field and the line."""
    if not path.is_file():
        raise ModelFileError(f"URDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"URDF file {path} is not valid XML: {exc}") from exc
    if root.tag != "robot":
        raise ModelFileError(f"URDF file {path} has root element <{root.tag}>, expected <robot>")
    if root.find("link") is None:
        raise ModelFileError(f"URDF file {path} declares no <link>")
    lines = _element_lines(path, root)
    _check_urdf_joints(path, root, lines)
    _check_urdf_shapes(path, root, lines)


_URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
#: Joint types that move along or about their ``<axis>`` (which must then be a direction).
_AXIS_JOINT_TYPES = ("revolute", "continuous", "prismatic")
#: An ``<axis xyz>`` shorter than this is no direction (Pinocchio would divide by its norm).
MIN_AXIS_NORM = 1e-9
#: The dimensions of each URDF shape, each a positive finite length [m].
_SHAPE_DIMENSIONS = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",)}


def _element_lines(path: Path, root: ET.Element) -> dict[ET.Element, int]:
    """Line number of every element of the parsed tree ``root`` of ``path``.

    Expat meets the start tags in document order, the order of ``root.iter()``.
    """
    lines: list[int] = []
    parser = expat.ParserCreate()

    def start(_name: str, _attrs: dict[str, str]) -> None:
        lines.append(parser.CurrentLineNumber)

    parser.StartElementHandler = start
    with path.open("rb") as stream:
        parser.ParseFile(stream)
    return dict(zip(root.iter(), lines, strict=False))


def _numbers(element: ET.Element, field: str, where: str) -> list[float]:
    """The whitespace-separated numbers of attribute ``field`` of ``element``, NaN refused."""
    text = str(element.get(field))
    try:
        values = [float(part) for part in text.split()]
    except ValueError:
        raise ModelFileError(f"{where}: <{element.tag} {field}={text!r}> is not a number") from None
    if any(math.isnan(value) for value in values):
        raise ModelFileError(f"{where}: <{element.tag} {field}={text!r}> holds NaN")
    return values


def _check_axis(joint: ET.Element, kind: str, where: str) -> None:
    """A moving joint's ``<axis xyz>``: three finite numbers, not the zero vector."""
    axis = joint.find("axis")
    if kind not in _AXIS_JOINT_TYPES or axis is None or axis.get("xyz") is None:
        return  # URDF's default axis is (1, 0, 0)
    text = str(axis.get("xyz"))
    values = _numbers(axis, "xyz", where)
    if len(values) != 3 or not all(map(math.isfinite, values)):
        raise ModelFileError(f"{where}: <axis xyz={text!r}> must be 3 finite numbers")
    if math.hypot(*values) < MIN_AXIS_NORM:
        raise ModelFileError(
            f"{where}: <axis xyz={text!r}> is the zero vector; a {kind} joint moves along or "
            "about a direction (e.g. xyz='0 0 1')"
        )


def _check_limit(limit: ET.Element, kind: str, where: str) -> None:
    """A ``<limit>``: numbers, ``lower <= upper``, and no negative ``velocity`` or ``effort``
    (Pinocchio would report only that "min_velocity is greater than max_velocity")."""
    values = {}
    for attribute in ("lower", "upper", "velocity", "effort"):
        text = limit.get(attribute)
        if text is None:
            continue
        try:
            values[attribute] = float(text)
        except ValueError:
            raise ModelFileError(f"{where}: <limit {attribute}={text!r}> is not a number") from None
        if math.isnan(values[attribute]):
            raise ModelFileError(f"{where}: <limit {attribute}> is NaN")
    for attribute in ("velocity", "effort"):
        if values.get(attribute, 0.0) < 0.0:
            raise ModelFileError(
                f"{where}: <limit {attribute}={limit.get(attribute)!r}> is negative; it must be "
                f">= 0 (a bound on the joint's |{attribute}|)"
            )
    lower, upper = values.get("lower", 0.0), values.get("upper", 0.0)
    if kind in ("revolute", "prismatic") and lower > upper:
        raise ModelFileError(f"{where}: <limit> has lower {lower:g} > upper {upper:g}")


def _check_urdf_joints(path: Path, root: ET.Element, lines: dict[ET.Element, int]) -> None:
    """Name the joint and line of what Pinocchio would only call "not a valid URDF model".

    Checks each top-level ``<joint>``: a name, a known type, parent and child links that exist,
    an ``<axis>`` that is a direction (:func:`_check_axis`) and a ``<limit>`` whose numbers
    parse and make sense (:func:`_check_limit`).
    """
    links = {link.get("name") for link in root.findall("link")}
    for index, joint in enumerate(root.findall("joint")):
        name = joint.get("name")
        where = f"URDF file {path}, line {lines.get(joint, 0)}: joint"
        if not name:
            raise ModelFileError(f"{where} #{index + 1} has no name attribute")
        where = f"{where} {name!r}"
        kind = joint.get("type")
        if kind not in _URDF_JOINT_TYPES:
            raise ModelFileError(
                f"{where} has type {kind!r}; URDF types: {list(_URDF_JOINT_TYPES)}"
            )
        for tag in ("parent", "child"):
            element = joint.find(tag)
            link = None if element is None else element.get("link")
            if link is None:
                raise ModelFileError(f"{where} has no <{tag} link=...>")
            if link not in links:
                raise ModelFileError(f"{where}: its {tag} link {link!r} is not declared")
        _check_axis(joint, kind, where)
        limit = joint.find("limit")
        if limit is not None:
            _check_limit(limit, kind, where)


def _check_urdf_shapes(path: Path, root: ET.Element, lines: dict[ET.Element, int]) -> None:
    """Name the link, shape and field of a ``<box>``, ``<cylinder>`` or ``<sphere>`` of a
    ``<visual>`` or ``<collision>`` whose dimensions are not positive finite lengths (urdfdom
    accepts a negative radius; the collision checks would then measure nonsense)."""
    for link in root.findall("link"):
        name = link.get("name")
        for part in ("visual", "collision"):
            for shape in link.findall(f"{part}/geometry/*"):
                dimensions = _SHAPE_DIMENSIONS.get(shape.tag)
                if dimensions is None:
                    continue  # a mesh, or a tag urdfdom reports itself
                where = f"URDF file {path}, line {lines.get(shape, 0)}: link {name!r}, <{part}>"
                for field in dimensions:
                    _check_dimension(shape, field, where)


def _check_dimension(shape: ET.Element, field: str, where: str) -> None:
    """One dimension attribute of a shape: a positive finite length (3 for a box's size)."""
    if shape.get(field) is None:
        raise ModelFileError(f"{where}: <{shape.tag}> has no {field} attribute")
    values = _numbers(shape, field, where)
    count = 3 if field == "size" else 1
    if len(values) != count or not all(math.isfinite(v) and v > 0.0 for v in values):
        expected = "3 positive finite lengths" if count == 3 else "a positive finite length"
        raise ModelFileError(
            f"{where}: <{shape.tag} {field}={shape.get(field)!r}> must be {expected} [m]"
        )


@contextlib.contextmanager
def _parser_messages() -> Iterator[list[str]]:
    """Collect what the C++ URDF parser writes to stderr (its only account of a failure)."""
    messages: list[str] = []
    stderr_fd = 2  # the C++ parser writes to the process's stderr, whatever sys.stderr is
    try:
        sys.stderr.flush()
        saved = os.dup(stderr_fd)
    except (AttributeError, OSError, ValueError):
        yield messages
        return
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), stderr_fd)
        try:
            yield messages
        finally:
            os.dup2(saved, stderr_fd)
            os.close(saved)
            captured.seek(0)
            text = captured.read().decode("utf-8", errors="replace")
            messages += [
                line.strip().removeprefix("Error:").strip()
                for line in text.splitlines()
                if line.strip().startswith("Error:")
            ]


def root_joint(base: str) -> Any:
    """The Pinocchio root joint of a base kind (None for a fixed base)."""
    if base == "planar4":
        composite = pin.JointModelComposite()
        for axis_joint in (
            pin.JointModelPX(),
            pin.JointModelPY(),
            pin.JointModelPZ(),
            pin.JointModelRZ(),
        ):
            composite.addJoint(axis_joint)
        return composite
    if base == "free":
        return pin.JointModelFreeFlyer()
    if base == "fixed":
        return None
    raise ConfigurationError(f"unknown base kind {base!r}; expected one of {list(BASE_KINDS)}")


def build_models(
    path: Path, base: str, package_dirs: Sequence[str | Path] | None
) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """Parse the URDF into a model and its collision and visual geometry (same root joint)."""
    joint = root_joint(base)
    dirs = [str(d) for d in package_dirs] if package_dirs is not None else []
    try:
        with _parser_messages() as messages:
            if joint is None:
                model = pin.buildModelFromUrdf(str(path))
            else:
                model = pin.buildModelFromUrdf(str(path), joint, ROOT_JOINT_NAME)
            geometry = pin.GeometryType.COLLISION
            collision = pin.buildGeomFromUrdf(model, str(path), geometry, None, dirs)
            visual = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL, None, dirs)
    except (ValueError, RuntimeError, OSError, IndexError) as exc:
        detail = f" (URDF parser: {'; '.join(messages)})" if messages else ""
        raise ModelFileError(f"Pinocchio could not parse URDF {path}: {exc}{detail}") from exc
    if messages:  # urdfdom skipped part of the file and went on: the model is not the file's
        reported = "; ".join(dict.fromkeys(messages))
        raise ModelFileError(f"URDF file {path}: the URDF parser reported {reported}")
    return model, collision, visual
