"""The wheel carries what an installed (non-editable) tpqp needs: the URDF and the missions."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_holds_the_urdf_and_the_missions(tmp_path: Path) -> None:
    pytest.importorskip("hatchling")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-build-isolation",
            "--no-deps",
            "--quiet",
            str(ROOT),
            "-w",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    (wheel,) = tmp_path.glob("tpqp-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "tpqp/urdf/girona500_arm.urdf" in names
    assert {"tpqp/missions/bop.yaml", "tpqp/missions/trap.yaml"} <= names
    assert {"tpqp/missions/iauv_testmap.yaml", "tpqp/maps/iauv_testmap.bt"} <= names
    assert "tpqp/maps/iauv_testmap.LICENSE" in names
    assert "tpqp/py.typed" in names
    assert {"tpqp/ros/foxglove_layout.json", "tpqp/ros/tpqp.rviz"} <= names
    # an installed wheel resolves the URDF inside the package
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target)]
        + [str(wheel)],
        check=True,
        timeout=300,
    )
    probe = (
        "import tpqp, tpqp.resources as r; "
        "print(tpqp.__file__); print(r.girona500_urdf()); print(tpqp.Robot.girona500().nq); "
        "from tpqp.mission import load_mission; from tpqp.simulation import mission_scene; "
        "print(mission_scene(load_mission('iauv_testmap')).name)"
    )
    env_path = f"{target}"
    shown = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        timeout=300,
        env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
        cwd=tmp_path,
    )
    assert shown.returncode == 0, shown.stderr
    lines = shown.stdout.split()
    assert lines[0].startswith(str(target)) and lines[1].startswith(str(target))
    assert lines[2] == "8"
    # the bundled mission on a map file reads the map inside the installed package
    assert lines[3].startswith(str(target)) and lines[3].endswith("tpqp/maps/iauv_testmap.bt")
