"""The ``tpqp`` command line outside of missions: ``info`` and argument errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tpqp.cli import main


def test_info_prints_the_robot_and_writes_its_page(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "robot.html"
    assert main(["info", "--html", str(page)]) == 0
    text = capsys.readouterr().out
    info = json.loads(text[: text.rindex("}") + 1])
    assert info["nq"] == info["nv"] == 8
    assert [dof["name"] for dof in info["dofs"]][:4] == ["base_x", "base_y", "base_z", "base_yaw"]
    assert len(info["safety_spheres"]["1"]) == 3 and len(info["safety_spheres"]["2"]) == 11
    assert info["frames"]["end_effector"][0] == pytest.approx(1.183, abs=0.02)
    html = page.read_text()
    assert "<script" in html and "<script src=" not in html  # self-contained


def test_unknown_solver_is_an_argument_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "bop", "--solver", "simplex", "--out", "x"])
    assert exit_info.value.code == 2
    assert "simplex" in capsys.readouterr().err
