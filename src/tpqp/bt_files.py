"""OctoMap binary files (``.bt``): checks that name what is wrong before OctoMap reads one.

OctoMap reports every problem of a ``.bt`` file as one failed read. :func:`check_bt_file`
reads the text header itself (the first line ``# Octomap OcTree binary file``, then the
fields ``id OcTree``, ``size N``, ``res R`` up to the line ``data``) and raises an
:class:`~tpqp.errors.OctreeError` naming the file and the field at fault; the OctoMap library
then reads the tree (:meth:`tpqp.octree.OctreeMap.from_bt`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tpqp.errors import OctreeError

__all__ = ["BT_HEADER", "RESOLUTION_RANGE", "check_bt_file"]

#: First line of every OctoMap binary file.
BT_HEADER = b"# Octomap OcTree binary file"
RESOLUTION_RANGE = (1e-6, 1e3)
"""[m] resolutions a map may have: a micrometre to a kilometre (a map 65 536 km wide). Beyond,
cell centres and sizes are numbers no scene has (1e300 puts them near 1e304, next to the
largest float; a denormal one makes 1 / resolution infinite)."""


def check_bt_file(path: Path) -> None:
    """Raise :class:`OctreeError` unless ``path`` is a readable file with the OctoMap header."""
    if not path.exists():
        raise OctreeError(f"octomap file {path} not found")
    if not path.is_file():
        raise OctreeError(f"octomap path {path} is not a file")
    with path.open("rb") as stream:
        first_line = stream.readline(256)
    if not first_line:
        raise OctreeError(f"octomap file {path} is empty")
    if first_line.rstrip(b"\r\n") != BT_HEADER:
        shown = first_line[:60].rstrip(b"\r\n").decode("utf-8", errors="replace")
        raise OctreeError(
            f"{path} is not an OctoMap binary file: first line is {shown!r}, "
            f"expected {BT_HEADER.decode()!r}"
        )
    _check_header_fields(path)


def _check_header_fields(path: Path) -> None:
    """Name the bad field of a ``.bt`` header (``id``, ``size``, ``res``) before OctoMap reads it.

    OctoMap reports every header problem as one failed read; the header is text lines
    ``id OcTree``, ``size N``, ``res R`` up to the line ``data``.
    """
    fields: dict[str, str] = {}
    with path.open("rb") as stream:
        stream.readline(256)
        for _ in range(64):  # comment lines, fields, then "data"
            line = stream.readline(256)
            if not line:
                raise OctreeError(f"octomap file {path}: header ends before its 'data' line")
            text = line.decode("ascii", errors="replace").strip()
            if text == "data":
                break
            if not text or text.startswith("#"):
                continue
            name, _, value = text.partition(" ")
            fields[name] = value.strip()
        else:
            raise OctreeError(f"octomap file {path}: no 'data' line in its header")
    if fields.get("id", "OcTree") != "OcTree":
        raise OctreeError(f"octomap file {path}: header field id is {fields['id']!r}, not OcTree")
    if "res" not in fields:
        raise OctreeError(f"octomap file {path}: header has no 'res' (resolution) field")
    try:
        resolution = float(fields["res"])
    except ValueError:
        raise OctreeError(
            f"octomap file {path}: header field res (resolution) is {fields['res']!r}, not a number"
        ) from None
    if not (np.isfinite(resolution) and resolution > 0.0):
        raise OctreeError(
            f"octomap file {path}: header field res (resolution) is {fields['res']}; "
            "it must be a positive finite number of metres"
        )
    low, high = RESOLUTION_RANGE
    if not low <= resolution <= high:
        raise OctreeError(
            f"octomap file {path}: header field res (resolution) is {fields['res']} m; it must "
            f"be within {low:g}..{high:g} m"
        )
    size = fields.get("size", "0")
    if not size.isdigit():
        raise OctreeError(
            f"octomap file {path}: header field size is {size!r}, not a non-negative integer"
        )
