"""The README's code examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _example(marker: str) -> str:
    text = README.read_text(encoding="utf-8")
    match = re.search(
        rf"<!-- readme-example: {re.escape(marker)} -->\s*```python\n(.*?)```", text, re.S
    )
    assert match, f"README has no example marked {marker!r}"
    return match.group(1)


def test_another_robot_example_reaches_its_target(capsys: pytest.CaptureFixture[str]) -> None:
    namespace: dict[str, object] = {}
    exec(compile(_example("another-robot"), "README.md", "exec"), namespace)  # noqa: S102
    robot = namespace["robot"]
    state = namespace["state"]
    assert robot.nq == 9 and robot.base == "fixed"  # type: ignore[attr-defined]
    assert float(namespace["error"]) < 1e-3  # type: ignore[arg-type]
    # within the joint limits all along, and the orientation held
    q = state.q  # type: ignore[attr-defined]
    assert np.all(q >= robot.position_lower - 1e-9) and np.all(q <= robot.position_upper + 1e-9)  # type: ignore[attr-defined]
    rotation = state.frame_rotation("panda_hand")  # type: ignore[attr-defined]
    start = robot.state(namespace["q_home"]).frame_rotation("panda_hand")  # type: ignore[attr-defined]
    angle = np.degrees(np.arccos(np.clip((np.trace(start.T @ rotation) - 1.0) / 2.0, -1.0, 1.0)))
    assert angle < 0.1
    assert "mm from the target" in capsys.readouterr().out


def test_run_a_mission_example_writes_and_reads_back_a_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {}
    exec(compile(_example("run-a-mission"), "README.md", "exec"), namespace)  # noqa: S102
    run, record = namespace["run"], namespace["record"]
    assert run.summary["all_reached"]  # type: ignore[attr-defined]
    assert record.steps == run.summary["steps"]  # type: ignore[attr-defined]
    for name in ("summary.json", "trajectory.npz", "scene.bt", "mission.yaml", "report.png"):
        assert (tmp_path / "out" / "bop-hqp" / name).is_file(), name
    assert capsys.readouterr().out.startswith("True 0 ")


def test_relative_links_of_the_readme_and_docs_resolve() -> None:
    """Every relative Markdown link of README.md and docs/*.md names a file that exists, and
    the README links every page of docs/."""
    root = README.parent
    pages = [README, *sorted((root / "docs").glob("*.md"))]
    missing = []
    for page in pages:
        text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if "://" in target or target.startswith("#"):
                continue
            if not (page.parent / target.split("#")[0]).exists():
                missing.append(f"{page.relative_to(root)} -> {target}")
    assert not missing, missing
    linked = set(re.findall(r"\]\((docs/[^)#\s]+\.md)\)", README.read_text(encoding="utf-8")))
    pages_of_docs = {f"docs/{page.name}" for page in pages[1:]}
    assert pages_of_docs <= linked, sorted(pages_of_docs - linked)
