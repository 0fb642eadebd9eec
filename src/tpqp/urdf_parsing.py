"""URDF files: locate, check and parse them into Pinocchio models.

What :meth:`tpqp.robot.Robot.from_urdf` does before it has a robot: :func:`check_urdf_file`
reads the XML itself and names the joint and line of what Pinocchio would only call "not a
valid URDF model" (an unknown type, a missing link, ``lower > upper``...);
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
    """Raise :class:`ModelFileError` unless ``path`` is a readable XML file with a <robot>."""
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
    _check_urdf_joints(path, root)


_URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


def _joint_lines(path: Path) -> list[int]:
    """Line numbers of the top-level ``<joint>`` elements (not those inside transmissions)."""
    lines: list[int] = []
    depth = 0
    parser = expat.ParserCreate()

    def start(name: str, _attrs: dict[str, str]) -> None:
        nonlocal depth
        depth += 1
        if depth == 2 and name == "joint":
            lines.append(parser.CurrentLineNumber)

    def end(_name: str) -> None:
        nonlocal depth
        depth -= 1

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.ParseFile(path.open("rb"))
    return lines


def _check_urdf_joints(path: Path, root: ET.Element) -> None:
    """Name the joint and line of what Pinocchio would only call "not a valid URDF model".

    Checks each top-level ``<joint>``: a name, a known type, parent and child links that exist,
    and a ``<limit>`` whose numbers parse and have ``lower <= upper``.
    """
    links = {link.get("name") for link in root.findall("link")}
    joints = root.findall("joint")
    lines = _joint_lines(path)
    for index, joint in enumerate(joints):
        line = lines[index] if index < len(lines) else 0
        name = joint.get("name")
        where = f"URDF file {path}, line {line}: joint"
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
        limit = joint.find("limit")
        if limit is None:
            continue
        values = {}
        for attribute in ("lower", "upper", "velocity", "effort"):
            text = limit.get(attribute)
            if text is None:
                continue
            try:
                values[attribute] = float(text)
            except ValueError:
                raise ModelFileError(
                    f"{where}: <limit {attribute}={text!r}> is not a number"
                ) from None
            if math.isnan(values[attribute]):
                raise ModelFileError(f"{where}: <limit {attribute}> is NaN")
        if kind in ("revolute", "prismatic") and values.get("lower", 0.0) > values.get(
            "upper", 0.0
        ):
            raise ModelFileError(
                f"{where}: <limit> has lower {values.get('lower', 0.0):g} > upper "
                f"{values.get('upper', 0.0):g}"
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
