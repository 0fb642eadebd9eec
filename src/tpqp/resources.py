"""Locate files that ship with tpqp (the GIRONA 500 URDF, bundled missions and maps).

The URDF lives at ``urdf/girona500_arm.urdf`` in the source tree; wheels carry it as
``tpqp/urdf/girona500_arm.urdf`` (hatch ``force-include``). Editable installs find the
source-tree copy.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent
_SOURCE_ROOT = _PACKAGE_DIR.parents[1]


def urdf_dir() -> Path:
    """Folder holding the bundled URDF files."""
    for candidate in (_PACKAGE_DIR / "urdf", _SOURCE_ROOT / "urdf"):
        if (candidate / "girona500_arm.urdf").is_file():
            return candidate
    raise FileNotFoundError(
        "bundled URDF folder not found: expected tpqp/urdf (wheel) or urdf/ (source tree)"
    )


def girona500_urdf() -> Path:
    """Path of ``girona500_arm.urdf``."""
    return urdf_dir() / "girona500_arm.urdf"


def missions_dir() -> Path:
    """Folder holding the bundled mission YAML files."""
    return _PACKAGE_DIR / "missions"


def maps_dir() -> Path:
    """Folder holding the bundled OctoMap files (``iauv_testmap.bt`` and its license)."""
    return _PACKAGE_DIR / "maps"
