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


def test_progress_lines_when_not_a_terminal(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from tpqp import cli

    clock = iter([0.0, 1.0, 2.0, 12.5, 13.0])
    monkeypatch.setattr(cli.time, "monotonic", lambda: next(clock))
    progress = cli._Progress(enabled=True)
    for t, waypoint in ((0.0, 0), (0.1, 0), (0.2, 1), (5.0, 1), (5.1, 1)):
        progress(t, waypoint, 2)
    progress.close()
    lines = capsys.readouterr().err.splitlines()
    # one line per new waypoint, and one when 10 s of wall time have passed
    assert lines == [
        "tpqp: t =      0.0 s  waypoint 1/2",
        "tpqp: t =      0.2 s  waypoint 2/2",
        "tpqp: t =      5.0 s  waypoint 2/2",
    ]


def test_progress_bar_advances_on_simulated_time(monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    from tpqp import cli

    stream = io.StringIO()
    stream.isatty = lambda: True  # type: ignore[method-assign]
    monkeypatch.setattr(cli.sys, "stderr", stream)
    progress = cli._Progress(enabled=True)
    for step in range(51):
        progress(0.1 * step, step // 30, 2)
    bar = progress._bar
    assert bar is not None and bar.n == pytest.approx(5.0)
    assert bar.desc.startswith("waypoint 2/2")
    progress.close()
    assert "s sim" in stream.getvalue()
