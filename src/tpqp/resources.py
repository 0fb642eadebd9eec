"""Locate files that ship with tpqp (the bundled robots' URDFs, missions and maps).

The URDFs live in ``urdf/`` in the source tree (``girona500_arm.urdf``, the GIRONA 500 I-AUV;
``bluerov2_alpha5.urdf``, a BlueROV2-Heavy-class vehicle with a Reach-Alpha-5-class arm); wheels
carry them as ``tpqp/urdf/`` (hatch ``force-include``). Editable installs find the source-tree
copy. :func:`bundled_robots` maps the names a mission's ``robot.urdf`` may use to the files.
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


def bluerov2_urdf() -> Path:
    """Path of ``bluerov2_alpha5.urdf``."""
    return urdf_dir() / "bluerov2_alpha5.urdf"


#: Bundled robot names (a mission's ``robot.urdf`` may give one instead of a path).
BUNDLED_ROBOTS = ("girona500_arm", "bluerov2_alpha5")


def bundled_robots() -> dict[str, Path]:
    """Bundled robot name -> URDF path."""
    folder = urdf_dir()
    return {name: folder / f"{name}.urdf" for name in BUNDLED_ROBOTS}


def missions_dir() -> Path:
    """Folder holding the bundled mission YAML files."""
    return _PACKAGE_DIR / "missions"


def maps_dir() -> Path:
    """Folder holding the bundled OctoMap files (``iauv_testmap.bt`` and its license)."""
    return _PACKAGE_DIR / "maps"
