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
    assert main(["info", "--json", "--html", str(page)]) == 0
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


def test_info_prints_a_readable_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info"]) == 0
    text = capsys.readouterr().out
    assert "{" not in text
    row = next(line for line in text.splitlines() if line.strip().startswith("joint1"))
    assert row.split()[1:] == ["-0.430", "1.540", "0.800"]
    assert "safety spheres, mode 2:" in text


def test_version_and_run_help(capsys: pytest.CaptureFixture[str]) -> None:
    import tpqp

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert tpqp.__version__ in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: recursive)" in text
    listed = text.split("bundled missions:")[1].replace(",", " ").split()
    assert {"bop", "trap"} <= set(listed)
