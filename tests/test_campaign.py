"""Campaigns: plan size, equality with ``tpqp run``, pool vs Dask, resume, a killed worker,
bad missions, runs that raise, the Wilson interval.

The missions are short (one waypoint 0.5 m from the start, about 0.3 s of wall time each) so
that the whole file stays within a few tens of seconds on 2 cores.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from tpqp.campaign import (
    COLUMNS,
    CampaignProgress,
    parse_seeds,
    read_results,
    run_campaign,
    summarize,
    wilson_interval,
)
from tpqp.cli import main
from tpqp.errors import CampaignError, MissionError
from tpqp.simulation import default_robot, simulate

SOLVERS = ("recursive", "hqp")
SEEDS = (0, 1)
START = [8.0, 0.0, 0.3, -math.pi, 0.0, 0.0, 0.0, 0.0]
OFFSETS = {"short_a": (-0.5, 0.0, 0.0), "short_b": (-0.4, 0.3, 0.2)}


def _short_mission(folder: Path, name: str, offset: tuple[float, float, float]) -> Path:
    tool = default_robot().state(np.array(START)).frame_position("tool")
    document = {
        "name": name,
        "scene": "bop",
        "start": START,
        "waypoints": [
            {
                "name": "near",
                "kind": "inspection",
                "position": [float(v) for v in tool + np.array(offset)],
                "quaternion": [0.0, 0.0, 1.0, 0.0],
                "timeout": 40.0,
            }
        ],
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def missions(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("missions")
    return [_short_mission(folder, name, offset) for name, offset in OFFSETS.items()]


def _comparable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in rows]


def _read_all_rows_or_fail(path: Path) -> int:
    """Parse results.csv (a partial row raises CampaignError); the number of rows."""
    if not path.exists():
        return 0
    rows = read_results(path)
    for row in rows:
        assert row["status"] in ("done", "error")
    return len(rows)


def _children(pid: int) -> dict[int, int]:
    """pid -> parent pid of every descendant of ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            parents[int(entry.name)] = int(fields[1])
    found: dict[int, int] = {}
    frontier = [pid]
    while frontier:
        current = frontier.pop()
        for child, parent in parents.items():
            if parent == current and child not in found:
                found[child] = parent
                frontier.append(child)
    return found


@pytest.fixture(scope="module")
def pool_campaign(missions: list[Path], tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A campaign killed mid-way (a worker gets SIGKILL), then resumed, then resumed again."""
    if not Path("/proc").is_dir():
        pytest.skip("finds the pool's worker processes in /proc")
    out = tmp_path_factory.mktemp("pool")
    command = [sys.executable, "-m", "tpqp", "campaign", *map(str, missions)]
    command += ["--solvers", ",".join(SOLVERS), "--seeds", "0-1", "--workers", "2"]
    command += ["--out", str(out), "--progress-interval", "0.5"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    results = out / "results.csv"
    killed = None
    deadline = time.monotonic() + 240.0
    try:
        while process.poll() is None and time.monotonic() < deadline:
            done = _read_all_rows_or_fail(results)
            if done >= 1 and killed is None:
                workers = [
                    p for p, parent in _children(process.pid).items() if parent != process.pid
                ]
                if workers:
                    killed = workers[0]
                    os.kill(killed, signal.SIGKILL)
            time.sleep(0.02)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    first_rows = read_results(results)
    resumed = run_campaign(missions, out, SOLVERS, SEEDS, workers=1, progress=False)
    again = run_campaign(missions, out, SOLVERS, SEEDS, workers=1, progress=False)
    return {
        "out": out,
        "returncode": process.returncode,
        "stderr": stderr.decode(),
        "killed": killed,
        "first_rows": first_rows,
        "resumed": resumed,
        "again": again,
    }


@pytest.mark.slow
def test_killed_worker_loses_only_runs_in_flight_and_a_rerun_completes(pool_campaign: dict) -> None:
    total = len(OFFSETS) * len(SOLVERS) * len(SEEDS)
    assert pool_campaign["killed"] is not None, "no worker was found to kill"
    assert pool_campaign["returncode"] == 1, pool_campaign["stderr"]
    assert "rerun the same command" in pool_campaign["stderr"]
    first = pool_campaign["first_rows"]
    assert 1 <= len(first) < total
    resumed = pool_campaign["resumed"]
    assert resumed.summary["runs_reused"] == len(first)
    assert resumed.summary["runs_executed"] == total - len(first)
    assert len(resumed.rows) == total


@pytest.mark.slow
def test_rows_cover_the_plan_and_a_second_run_executes_nothing(pool_campaign: dict) -> None:
    again = pool_campaign["again"]
    total = len(OFFSETS) * len(SOLVERS) * len(SEEDS)
    assert again.summary["runs_total"] == total
    assert again.summary["runs_executed"] == 0 and again.summary["runs_reused"] == total
    assert again.outcomes == []
    rows = read_results(pool_campaign["out"] / "results.csv")
    assert len(rows) == total
    assert {(r["mission"], r["solver"], r["seed"], r["route"]) for r in rows} == {
        (m, s, seed, "direct") for m in OFFSETS for s in SOLVERS for seed in SEEDS
    }
    assert all(r["status"] == "done" and r["completed"] for r in rows)
    header = (pool_campaign["out"] / "results.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == COLUMNS
    summary = json.loads((pool_campaign["out"] / "summary.json").read_text())
    assert summary["runs_total"] == total and summary["runs_executed"] == 0
    for group in summary["groups"]:
        assert group["runs"] == len(OFFSETS) * len(SEEDS)
        assert group["rate"] == 1.0 and group["ci95"] == pytest.approx(
            list(wilson_interval(group["runs"], group["runs"]))
        )
    assert (pool_campaign["out"] / "campaign.png").stat().st_size > 10_000
    run_dir = pool_campaign["out"] / "runs" / "short_a" / "hqp_direct_seed1"
    assert sorted(p.name for p in run_dir.iterdir()) == ["summary.json", "trajectory.npz"]


@pytest.mark.slow
def test_workers_build_robot_and_scene_once(pool_campaign: dict) -> None:
    outcomes = pool_campaign["resumed"].outcomes
    assert outcomes
    per_worker: dict[str, int] = {}
    for outcome in outcomes:
        assert outcome.robot_builds == 1 and outcome.scene_builds == {"bop": 1}
        per_worker[outcome.worker] = per_worker.get(outcome.worker, 0) + 1
    assert len(per_worker) == 1 and max(per_worker.values()) >= 2


@pytest.mark.slow
def test_a_row_equals_what_tpqp_run_gives(pool_campaign: dict, tmp_path: Path) -> None:
    rows = read_results(pool_campaign["out"] / "results.csv")
    row = next(r for r in rows if (r["mission"], r["solver"], r["seed"]) == ("short_b", "hqp", 1))
    args = ["run", row["mission_file"], "--solver", "hqp", "--seed", "1", "--route", row["route"]]
    args += ["--out", str(tmp_path / "run"), "--no-replay", "--no-report", "--quiet"]
    assert main(args) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    for column in COLUMNS:
        if column in summary and column not in ("wall_s", "solver"):
            assert row[column] == summary[column], column
    assert summary["solver"].startswith(row["solver"])  # "hqp[proxsuite]": solver and backend
    assert row["completed"] == (summary["all_reached"] and summary["collisions"] == 0)
    run_dir = pool_campaign["out"] / "runs" / "short_b" / "hqp_direct_seed1"
    saved = json.loads((run_dir / "summary.json").read_text())
    timing = {"wall_s", "solver_time_ms", "kernel_load_s", "kernel_compiles"}
    assert {k: v for k, v in saved.items() if k not in timing} == {
        k: v for k, v in summary.items() if k not in timing
    }
    with (
        np.load(run_dir / "trajectory.npz") as ours,
        np.load(tmp_path / "run" / "trajectory.npz") as theirs,
    ):
        assert np.array_equal(ours["q"], theirs["q"])


@pytest.mark.slow
def test_dask_local_cluster_gives_the_pool_results(
    pool_campaign: dict, missions: list[Path], tmp_path: Path
) -> None:
    pytest.importorskip("distributed")
    result = run_campaign(
        missions,
        tmp_path,
        SOLVERS,
        SEEDS,
        workers=2,
        dask="local",
        dask_processes=False,
        progress=False,
    )
    assert result.summary["runs_executed"] == len(result.rows)
    assert _comparable(result.rows) == _comparable(
        read_results(pool_campaign["out"] / "results.csv")
    )
    workers = {outcome.worker for outcome in result.outcomes}
    assert 1 <= len(workers) <= 2
    assert all(o.robot_builds == 1 for o in result.outcomes)


@pytest.mark.slow
def test_a_run_that_raises_is_recorded_and_the_campaign_goes_on(
    missions: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("distributed")
    module = importlib.import_module("tpqp.simulation")
    real = module.simulate

    def flaky(mission, **kwargs):  # type: ignore[no-untyped-def]
        if kwargs["seed"] == 1:
            raise RuntimeError("solver exploded")
        return real(mission, **kwargs)

    monkeypatch.setattr(module, "simulate", flaky)
    result = run_campaign(
        missions[:1], tmp_path, ["recursive"], SEEDS, workers=1, dask="local",
        dask_processes=False, progress=False, keep_runs=True,
    )  # fmt: skip
    by_seed = {row["seed"]: row for row in result.rows}
    assert by_seed[0]["status"] == "done" and by_seed[0]["completed"]
    assert by_seed[1]["status"] == "error" and not by_seed[1]["completed"]
    assert by_seed[1]["failure"] == "RuntimeError: solver exploded"
    assert result.summary["runs_failed"] == 1
    assert result.summary["groups"][0]["errors"] == 1
    assert not (tmp_path / "runs" / "short_a" / "recursive_direct_seed1").exists()
    kept = tmp_path / "runs" / "short_a" / "recursive_direct_seed0"  # --keep-runs: tpqp run's files
    assert sorted(p.name for p in kept.iterdir()) == sorted(
        ["summary.json", "trajectory.npz", "scene.bt", "mission.yaml", "replay.html", "report.png"]
    )


def test_a_bad_mission_file_stops_the_campaign_before_it_starts(
    missions: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    document = yaml.safe_load(missions[0].read_text())
    document["name"] = "bad"
    document["waypoints"][0]["position"] = [0.0, 0.0, 2.0]  # inside the ram preventers
    bad.write_text(yaml.safe_dump(document))
    out = tmp_path / "campaign"
    args = ["campaign", str(missions[0]), str(bad), "--out", str(out), "--quiet"]
    assert main(args) == 2
    error = capsys.readouterr().err
    assert str(bad) in error and "inside an obstacle" in error
    assert not out.exists()
    broken = tmp_path / "broken.yaml"
    broken.write_text("scene: bop\nstart: [1, 2]\n")
    with pytest.raises(CampaignError, match="broken.yaml"):
        run_campaign([missions[0], broken], out)
    with pytest.raises(CampaignError, match="also the name"):
        run_campaign([missions[0], missions[0]], out)


def test_bad_axes_are_named() -> None:
    with pytest.raises(CampaignError, match="--solvers"):
        run_campaign(["trap"], "unused", solvers=["simplex"])
    with pytest.raises(CampaignError, match="--routes"):
        run_campaign(["trap"], "unused", routes=["scenic"])
    assert parse_seeds("0-3,7,2") == [0, 1, 2, 3, 7]
    for text in ("", "a", "3-1", "1.5"):
        with pytest.raises(CampaignError, match="--seeds"):
            parse_seeds(text)


@pytest.mark.parametrize(
    ("successes", "trials", "low", "high"),
    [  # Newcombe (1998), table I, method 3 (Wilson score interval without correction)
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
        (29, 29, 0.8830, 1.0),
        (0, 0, 0.0, 1.0),
    ],
)
def test_wilson_interval_known_values(successes: int, trials: int, low: float, high: float) -> None:
    assert wilson_interval(successes, trials) == pytest.approx((low, high), abs=5e-5)


def test_summary_counts_rates_collisions_and_clearance() -> None:
    def row(solver: str, completed: bool, collisions: int | None, clearance: float | None) -> dict:
        return {
            "solver": solver, "route": "direct", "completed": completed,
            "collisions": collisions, "min_clearance_m": clearance, "sim_time_s": 10.0,
            "status": "done" if collisions is not None else "error",
        }  # fmt: skip

    rows = [
        row("hqp", True, 0, 0.3),
        row("hqp", False, 2, -0.01),
        row("hqp", False, None, None),
        row("hqp", True, 0, 0.1),
    ]
    (group,) = summarize(rows)
    assert (group["runs"], group["completed"], group["rate"]) == (4, 2, 0.5)
    assert group["ci95"] == pytest.approx(list(wilson_interval(2, 4)))
    assert (group["collisions"], group["collision_steps"], group["errors"]) == (1, 2, 1)
    assert group["min_clearance_m"] == {"median": 0.1, "worst": -0.01}


def test_progress_prints_lines_when_not_a_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    progress = CampaignProgress(total=5, initial=1, enabled=True, interval=3600.0)
    progress.update(2, running=2, failed=1)  # the first line comes at once
    progress.update(3, running=2, failed=1)  # within the interval: no line
    progress.update(5, running=0, failed=1)  # the last one always
    progress.close()
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2
    assert "2/5" in lines[0] and "running=2, failed=1" in lines[0]
    assert "5/5" in lines[1] and "running=0, failed=1" in lines[1]


def test_simulate_names_an_unknown_route() -> None:
    with pytest.raises(MissionError, match=r"route: must be one of .*'scenic'"):
        simulate("trap", route="scenic")


def test_missions_on_a_bt_map_load_into_a_campaign(tmp_path: Path) -> None:
    """Random missions written for a ``.bt`` map name that file as their scene: the campaign
    reads it as ``tpqp run`` does (it once knew only the registered scene names)."""
    from tpqp.campaign import load_campaign_missions
    from tpqp.cli import main

    bt = Path(__file__).parent / "data" / "iauv_testmap.bt"
    out = tmp_path / "missions"
    assert main(["missions", "random", "--scene", str(bt), "--count", "1", "--out", str(out)]) == 0
    entries = load_campaign_missions(sorted(out.glob("*.yaml")))
    assert len(entries) == 1
    assert entries[0].mission.scene == str(bt)
    octree = entries[0].scene.octree
    assert octree.cell_count(octree.depth) > 0
