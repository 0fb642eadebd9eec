"""docs/results.md is generated: scripts/write_results.py renders results/*.json, nothing else.

Synthetic JSON files (in tmp_path) go through the writer: the tables show their figures, the
header names each file's commit, date and machine, and a missing file gives "not measured on
this revision" instead of figures. The committed docs/results.md and the README's results block
must be what the writer makes of the committed results/ (skipped when results/ is absent, as in
an sdist).
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _writer() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "write_results", ROOT / "scripts" / "write_results.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("write_results", module)
    spec.loader.exec_module(module)
    return module


writer = _writer()
NOT_MEASURED = "not measured on this revision"


def _meta(commit: str, date: str, part: str) -> dict[str, Any]:
    return {
        "commit": commit,
        "date": date,
        "machine": {"cores": 3, "python": "3.99.1", "platform": "Plan9-x"},
        "measured_by": f"python scripts/measure_results.py --only {part}",
        "commands": [f"python -m tpqp {part} --out $TMP/x"],
    }


def _run(mission: str, solver: str, **fields: Any) -> dict[str, Any]:
    run: dict[str, Any] = {
        "mission": mission,
        "solver": solver,
        "options": "",
        "waypoints_reached": 12,
        "waypoints_total": 12,
        "collisions": 0,
        "min_clearance_m": 0.0123,
        "clearance_capped": False,
        "clearance_cap_m": 2.0,
        "valve_turned_deg": 90.46,
        "sim_time_s": 175.04,
        "wall_s": 7.61,
        "random_noise_steps": 0,
        "route_legs_planned": 0,
        "failure": None,
    }
    run.update(fields)
    return run


MISSIONS = {
    **_meta("1111111111111111111111111111111111111111", "2031-01-02T03:04:05+00:00", "missions"),
    "runs": [
        _run("bop", "recursive", random_noise_steps=72),
        _run("bop", "hqp", min_clearance_m=0.0061, sim_time_s=147.3, wall_s=6.12),
        _run(
            "bop",
            "hqp",
            options="--no-avoidance",
            waypoints_reached=8,
            collisions=1266,
            min_clearance_m=-0.1671,
            valve_turned_deg=None,
            failure="panel_standoff timed out",
        ),
        _run("iauv_testmap", "hqp", clearance_capped=True, valve_turned_deg=None),
    ],
}
BENCH = {
    "kinematics": {"state": {"median_us": 4.56, "p95_us": 5.01, "n": 60}},
    "solve_default_stack": {
        "recursive_mode1": {"median_us": 72.4, "p95_us": 90.0, "n": 60, "rows_median": 20.0},
        "hqp_mode1": {"median_us": 1987.6, "p95_us": 2500.0, "n": 60},
    },
    "control_step": {"recursive_mode1": {"state_and_step": {"median_us": 292.2, "p95_us": 1}}},
    "worst_case_fuzz": {"hqp": {"median_us": 840.0, "p99_us": 2500.0, "max_us": 3400.0, "n": 7}},
    "a_new_section": {"thing": {"median_us": 12345.0, "p95_us": 23456.0, "n": 5}},
    "pink": {"solve_ik": {"median_us": 139.0, "p95_us": 150.0, "n": 60}},
    "mission_wall": {"hqp": {"median_s": 1.61, "max_s": 1.7, "n": 1}},
    "ratios": {"solve_recursive_mode1": 0.5209, "solve_hqp_mode1": 14.3, "orphan_ratio": 9.87},
    "targets": [{"target": "hqp solve / Pink solve_ik <= 1.0", "value": 14.3, "limit": 1.0}],
    **_meta("2222222222222222222222222222222222222222-dirty", "2032-02-03T04:05:06+00:00", "bench"),
}
BENCH["machine"]["packages"] = {"numpy": "9.9.9"}
RANDOM = {
    **_meta("3333333333333333333333333333333333333333", "2033-03-04T05:06:07+00:00", "random"),
    "missions": 20,
    "solvers": ["recursive", "hqp"],
    "routes": ["direct", "auto"],
    "seeds": [0],
    "runs_total": 80,
    "runs_failed": 0,
    "executor": "a process pool of 2 worker(s)",
    "wall_s": 301.0,
    "groups": [
        {
            "solver": "recursive",
            "route": "direct",
            "runs": 20,
            "completed": 9,
            "rate": 0.45,
            "ci95": [0.2582, 0.6579],
            "collisions": 0,
            "collision_steps": 0,
            "errors": 0,
            "min_clearance_m": {"median": 0.843, "worst": 0.14},
            "sim_time_s_completed": {"median": 68.0, "max": 275.0},
        },
        {
            "solver": "hqp",
            "route": "auto",
            "runs": 20,
            "completed": 20,
            "rate": 1.0,
            "ci95": [0.8389, 1.0],
            "collisions": 1,
            "collision_steps": 16,
            "errors": 0,
            "min_clearance_m": {"median": 1.121, "worst": 0.1404},
            "sim_time_s_completed": {"median": 72.0, "max": 226.0},
        },
    ],
}


RANDOM1000 = {
    **RANDOM,
    "missions": 1000,
    "routes": ["auto"],
    "runs_total": 2000,
    "scene": "bop",
    "robot": "girona500",
    "groups": [
        {**group, "route": "auto", "runs": 1000, "completed": 997, "ci95": [0.9912, 0.999]}
        for group in RANDOM["groups"]
    ],
}
RANDOM_BLUEROV2 = {
    **RANDOM,
    "scene": "src/tpqp/maps/bluerov2_manifold.bt",
    "robot": "bluerov2_alpha5",
    "groups": [{**group, "route": "auto", "completed": 17} for group in RANDOM["groups"]],
}


def _results(folder: Path, **parts: dict[str, Any]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for part, data in parts.items():
        (folder / writer.SOURCES[part][0]).write_text(json.dumps(data, indent=2))
    return folder


def _section(doc: str, title: str) -> str:
    start = doc.index(f"## {title}\n")
    end = doc.find("\n## ", start + 1)
    return doc[start : end if end >= 0 else None]


@pytest.fixture
def full_doc(tmp_path: Path) -> str:
    folder = _results(
        tmp_path / "results",
        missions=MISSIONS,
        bench=BENCH,
        random=RANDOM,
        random1000=RANDOM1000,
        random_bluerov2=RANDOM_BLUEROV2,
    )
    return writer.render_doc(writer.load(folder))


def test_header_names_commit_date_and_machine_of_each_json(full_doc: str) -> None:
    assert (
        "| Bundled missions | `results/missions.json` | `111111111111` | 2031-01-02T03:04:05"
        in (full_doc)
    )
    assert "`222222222222-dirty` | 2032-02-03T04:05:06+00:00" in full_doc
    assert "`333333333333` | 2033-03-04T05:06:07+00:00" in full_doc
    assert full_doc.count("3 cores, Python 3.99.1, Plan9-x") == 5
    assert NOT_MEASURED not in full_doc.split("## Bundled missions")[1]


def test_mission_table_shows_each_run(full_doc: str) -> None:
    section = _section(full_doc, "Bundled missions")
    assert (
        "| `bop` | recursive | 12/12 | 0 | 0.012 m | 90.5° | 175.0 s | 7.6 s | "
        "random noise on for 72 steps |"
    ) in section
    assert "| `bop` | hqp | 12/12 | 0 | 0.006 m | 90.5° | 147.3 s | 6.1 s |  |" in section
    assert (
        "| `bop` `--no-avoidance` | hqp | 8/12 | 1266 | -0.167 m | - | 175.0 s | 7.6 s | "
        "panel_standoff timed out |"
    ) in section
    assert "| `iauv_testmap` | hqp | 12/12 | 0 | > 2.000 m (cap) |" in section
    assert "python -m tpqp missions --out $TMP/x" in section  # the recorded command
    assert "`python scripts/measure_results.py --only missions`" in section


def test_timing_table_renders_whatever_rows_the_json_holds(full_doc: str) -> None:
    section = _section(full_doc, "Solve times")
    assert "| `kinematics.state` | 4.6 µs | p95 5.0 µs | 60 |  |" in section
    # the JSON's ratios, attached to their rows
    assert "| `solve_default_stack.recursive_mode1` | 72.4 µs | p95 90.0 µs | 60 | 0.52 |" in (
        section
    )
    assert "| `solve_default_stack.hqp_mode1` | 1.99 ms | p95 2.50 ms | 60 | 14.30 |" in section
    assert "| `worst_case_fuzz.hqp` | 840.0 µs | p99 2.50 ms, max 3.40 ms | 7 |  |" in section
    assert "| `a_new_section.thing` | 12.35 ms | p95 23.46 ms | 5 |  |" in section  # a new row
    assert "| `mission_wall.hqp` | 1.61 s | max 1.70 s | 1 |  |" in section
    assert "| `orphan_ratio` | 9.87 |" in section  # a ratio without its row is still shown
    assert "| hqp solve / Pink solve_ik <= 1.0 | 14.30 | 1 | missed |" in section
    assert "numpy 9.9.9" in section
    # a row removed from the JSON is gone from the page
    trimmed = json.loads(json.dumps(BENCH))
    del trimmed["kinematics"], trimmed["ratios"]["orphan_ratio"]
    again = _section(writer.render_doc({"bench": trimmed}), "Solve times")
    assert "kinematics.state" not in again and "orphan_ratio" not in again
    assert "Other ratios" not in again


def test_random_campaign_table_has_rates_with_wilson_intervals(full_doc: str) -> None:
    section = _section(full_doc, "Random missions")
    assert (
        "| recursive | direct | 9/20 | 45 % [26 %, 66 %] | 0 (0 steps) | 0 | 0.843 m / 0.140 m | "
        "68.0 s / 275.0 s |"
    ) in section
    assert "| hqp | auto | 20/20 | 100 % [84 %, 100 %] | 1 (16 steps) | 0 |" in section
    assert "80 runs, 0 errors, 301 s of wall time" in section
    thousand = _section(full_doc, "1,000 random missions")
    assert "1000 random BOP inspections (scene `bop`, robot `girona500`)" in thousand
    assert "| hqp | auto | 997/1000 | 100 % [99 %, 100 %] |" in thousand
    rov = _section(full_doc, "Random BlueROV2 missions")
    assert "robot `bluerov2_alpha5`" in rov and "| hqp | auto | 17/20 |" in rov


def test_readme_block_shows_each_campaign(tmp_path: Path) -> None:
    folder = _results(
        tmp_path / "results", random=RANDOM, random1000=RANDOM1000, random_bluerov2=RANDOM_BLUEROV2
    )
    block = writer.render_readme_block(writer.load(folder))
    assert "| 1,000 random BOP missions, routes planned where blocked (`auto`): completed" in block
    assert "| 997/1000 [99 %, 100 %] |" in block
    assert (
        "| 20 random BlueROV2-class missions, `auto`: completed | 17/20 [26 %, 66 %] | "
        "17/20 [84 %, 100 %] |"
    ) in block


def test_missing_json_says_not_measured_and_shows_no_figures(tmp_path: Path) -> None:
    folder = _results(tmp_path / "results", bench=BENCH)  # missions and random missing
    doc = writer.render_doc(writer.load(folder))
    missions, random = _section(doc, "Bundled missions"), _section(doc, "Random missions")
    for section in (missions, random):
        assert NOT_MEASURED in section
        assert "|---" not in section and "$TMP" not in section  # no table, no command
    assert "| Bundled missions | `results/missions.json` | " + NOT_MEASURED in doc
    assert "72.4 µs" in doc  # the part that was measured is there
    for figure in ("175.0 s", "0.012 m", "9/20", "45 %", "111111111111"):
        assert figure not in doc
    nothing = writer.render_doc(writer.load(tmp_path / "empty"))
    assert nothing.count(NOT_MEASURED) >= 10 and "µs" not in nothing
    block = writer.render_readme_block(writer.load(tmp_path / "empty"))
    assert block.count(NOT_MEASURED) == 14 and " s /" not in block


def test_readme_block_is_replaced_and_cites_the_json(tmp_path: Path) -> None:
    folder = _results(tmp_path / "results", missions=MISSIONS, bench=BENCH, random=RANDOM)
    block = writer.render_readme_block(writer.load(folder))
    assert block.startswith(writer.BEGIN) and block.endswith(writer.END)
    assert "| `bop`: waypoints, steps in collision, min clearance | 12/12, 0, 0.012 m | " in block
    assert "| `bop`: simulated / wall time | 175.0 s / 7.6 s | 147.3 s / 6.1 s |" in block
    assert "| 9/20 [26 %, 66 %] | " + NOT_MEASURED in block  # hqp direct: not in the JSON
    assert "72.4 µs (0.52 × Pink)" in block and "292.2 µs" in block
    assert "`111111111111` (2031-01-02)" in block
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{writer.BEGIN}\nold 99 s\n{writer.END}\nrest\n", encoding="utf-8")
    doc = tmp_path / "docs" / "results.md"
    args = ["--results", str(folder), "--doc", str(doc), "--readme", str(readme)]
    assert writer.main([*args, "--check"]) == 1  # stale before the first write
    assert writer.main(args) == 0
    text = readme.read_text(encoding="utf-8")
    assert text == f"intro\n{block}\nrest\n" and "old 99 s" not in text
    assert doc.read_text(encoding="utf-8") == writer.render_doc(writer.load(folder))
    assert writer.main([*args, "--check"]) == 0
    (folder / "random20.json").unlink()  # the campaign's figures go with their file
    assert writer.main([*args, "--check"]) == 1
    assert writer.main(args) == 0
    assert "9/20" not in readme.read_text(encoding="utf-8")
    assert "9/20" not in doc.read_text(encoding="utf-8")


def test_output_is_deterministic(tmp_path: Path) -> None:
    folder = _results(tmp_path / "results", missions=MISSIONS, bench=BENCH, random=RANDOM)
    first = writer.render_doc(writer.load(folder)), writer.render_readme_block(writer.load(folder))
    second = writer.render_doc(writer.load(folder)), writer.render_readme_block(writer.load(folder))
    assert first == second


@pytest.mark.skipif(not (ROOT / "results").is_dir(), reason="no results/ folder (an sdist)")
def test_committed_doc_and_readme_block_are_generated_from_results() -> None:
    data = writer.load(ROOT / "results")
    doc = ROOT / "docs" / "results.md"
    if doc.is_file():
        assert doc.read_text(encoding="utf-8") == writer.render_doc(data), (
            "docs/results.md is not what results/ gives: run python scripts/write_results.py"
        )
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert writer.replace_block(readme, writer.render_readme_block(data)) == readme, (
        "README.md's results block is not what results/ gives: run scripts/write_results.py"
    )
