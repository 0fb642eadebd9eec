"""Whole missions, both solvers: what the mission issue says must hold.

* ``bop``: every waypoint reached within its tolerances, the valve turned by 90 degrees, zero
  collisions of the true URDF geometry with the full 0.03 m map at every step, no NaN, modes
  switched where the mission says, the same file and seed giving the same trajectory.
* ``bop`` needs its avoidance: without the obstacle tasks (``avoidance=False``) the robot
  collides with the structure, with both solvers, on legs the avoiding run clears; in particular
  the lateral approach to the panel clips the north-west frame post.
* ``trap``: the random-noise task gets the robot to the goal for at least 18 of 20 seeds; without
  it the robot stays trapped in front of the cup.
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import yaml

from tpqp.errors import MissionError, SceneError, SolverError
from tpqp.mission import load_mission, mission_from_dict
from tpqp.scenes import load_scene
from tpqp.simulation import MissionRun, simulate

SOLVERS = ("recursive", "hqp")


@cache
def bop_run(solver: str) -> MissionRun:
    return simulate("bop", solver=solver, seed=0)


@cache
def bop_run_without_avoidance(solver: str) -> MissionRun:
    return simulate("bop", solver=solver, seed=0, avoidance=False)


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_bop_reaches_every_waypoint_without_collision(solver: str) -> None:
    run = bop_run(solver)
    summary, arrays = run.summary, run.arrays
    mission = load_mission("bop")
    assert summary["all_reached"], summary["failure"]
    assert summary["waypoints_reached"] == summary["waypoints_total"] == len(mission.waypoints)
    assert summary["collisions"] == 0
    assert summary["min_clearance_m"] > 0.0
    assert np.all(arrays["clearance"] > 0.0)
    assert summary["nan_steps"] == 0 and np.all(np.isfinite(arrays["q"]))
    assert summary["solver_failures"] == 0
    assert summary["valve_turned_deg"] == pytest.approx(90.0, abs=1.0)
    for result, waypoint in zip(summary["waypoints"], mission.waypoints, strict=True):
        assert result["reached"]
        assert result["final_position_error_m"] <= waypoint.position_tolerance
        assert math.radians(result["final_angle_error_deg"]) <= waypoint.angle_tolerance


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_bop_modes_follow_the_waypoint_kinds(solver: str) -> None:
    run = bop_run(solver)
    mission = load_mission("bop")
    modes = np.array([w.mode for w in mission.waypoints])
    np.testing.assert_array_equal(run.arrays["mode"], modes[run.arrays["waypoint"]])
    assert set(np.unique(run.arrays["mode"])) == {1, 2}
    # obstacle rows only ever come from the active mode's spheres
    assert not run.arrays["sphere_active_2"][run.arrays["mode"] == 1].any()
    assert not run.arrays["sphere_active_1"][run.arrays["mode"] == 2].any()
    # cell counts per mode are what the scene gives (about 200 at depth 11)
    scene = load_scene("bop")
    cells_1 = scene.octree.cells(11)
    assert run.summary["obstacle_cells"]["1"] == len(cells_1.centers)
    assert 150 <= len(cells_1.centers) <= 250
    center = mission.intervention_center
    cells_2 = scene.octree.cells(14, center=center, radius=mission.intervention_radius)
    handle_center, handle_radius = scene.handle_region("valve2")
    outside = np.linalg.norm(cells_2.centers - handle_center, axis=1) > handle_radius
    assert run.summary["obstacle_cells"]["2"] == int(outside.sum())
    assert 0 < int(outside.sum()) < len(cells_2.centers)  # the handle's cells are excluded


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_bop_without_avoidance_collides(solver: str) -> None:
    run = bop_run_without_avoidance(solver)
    summary, arrays = run.summary, run.arrays
    assert summary["avoidance"] is False
    assert not arrays["obstacle_rows"].any()
    assert summary["collisions"] > 0
    assert summary["min_clearance_m"] < 0.0
    assert not summary["all_reached"]
    # the legs on which it collides are cleared by the run with the obstacle tasks
    avoiding = bop_run(solver).arrays
    colliding_legs = np.unique(arrays["waypoint"][arrays["clearance"] < 0.0])
    assert colliding_legs.size > 0
    for leg in colliding_legs:
        assert avoiding["clearance"][avoiding["waypoint"] == leg].min() > 0.0


def bop_approach(solver: str) -> dict:
    """``bop`` from the state in which its avoiding run starts the approach (panel_standoff
    reached): the approach, pre-grasp, grasp with the turn, and the retreat."""
    data = _bop_dict()
    names = [w["name"] for w in data["waypoints"]]
    first = names.index("pre_grasp")
    arrays = bop_run(solver).arrays
    step = int(np.flatnonzero(arrays["waypoint"] == first)[0])
    data["start"] = arrays["q"][step].tolist()
    data["waypoints"] = data["waypoints"][first:]
    return data


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_bop_approach_needs_its_avoidance(solver: str) -> None:
    data = bop_approach(solver)
    without = simulate(mission_from_dict(data), solver=solver, seed=0, avoidance=False)
    # the straight approach clips the north-west frame post
    on_approach = without.arrays["waypoint"] == 0
    assert without.summary["collisions"] > 0
    assert (without.arrays["clearance"][on_approach] < 0.0).any()
    avoiding = simulate(mission_from_dict(data), solver=solver, seed=0)
    assert avoiding.summary["all_reached"], avoiding.summary["failure"]
    assert avoiding.summary["collisions"] == 0
    assert avoiding.arrays["obstacle_rows"][avoiding.arrays["waypoint"] == 0].any()


@pytest.mark.slow
def test_bop_is_deterministic_and_solvers_agree_on_the_outcome() -> None:
    first = bop_run("recursive")
    again = simulate("bop", solver="recursive", seed=0)
    np.testing.assert_array_equal(first.arrays["q"], again.arrays["q"])
    np.testing.assert_array_equal(first.arrays["t"], again.arrays["t"])
    assert bop_run("hqp").summary["waypoints_reached"] == first.summary["waypoints_reached"]


def trap_outcomes(solver: str, random_noise: bool, seeds: range) -> list[dict]:
    return [
        simulate("trap", solver=solver, seed=seed, random_noise=random_noise).summary
        for seed in seeds
    ]


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_trap_random_noise_escapes(solver: str) -> None:
    outcomes = trap_outcomes(solver, True, range(20))
    reached = [s["seed"] for s in outcomes if s["all_reached"] and s["collisions"] == 0]
    assert len(reached) >= 18, f"reached for seeds {reached}"
    assert all(s["random_noise_steps"] > 0 for s in outcomes)
    assert all(s["collisions"] == 0 for s in outcomes)


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_trap_without_random_noise_stays_trapped(solver: str) -> None:
    run = simulate("trap", solver=solver, seed=0, random_noise=False)
    assert not run.summary["all_reached"]
    assert "timed out" in run.summary["failure"]
    assert run.summary["random_noise_steps"] == 0
    assert run.summary["collisions"] == 0
    # it ends where it got stuck: in front of the cup's mouth, on the straight line
    tool = run.arrays["tool_position"]
    layout = load_scene("trap").layout
    assert np.linalg.norm(tool[-1] - layout.mouth_center) < 2.5
    assert np.ptp(tool[-300:], axis=0).max() < 0.3  # no progress over the last 30 s


# -- rejected before the run ----------------------------------------------------------------------
def _bop_dict() -> dict:
    path = load_mission("bop").source
    assert path is not None
    return yaml.safe_load(Path(path).read_text())


def test_waypoint_inside_an_obstacle_is_rejected() -> None:
    data = _bop_dict()
    data["waypoints"][0]["position"] = [2.2, 2.2, 1.0]  # inside a frame post
    with pytest.raises(MissionError, match=r"waypoints\[0\].*inside an obstacle"):
        simulate(mission_from_dict(data))


def test_start_in_collision_is_rejected() -> None:
    data = _bop_dict()
    data["start"][:3] = [2.2, 2.2, 1.0]
    with pytest.raises(MissionError, match="start: the robot is in collision"):
        simulate(mission_from_dict(data))


def test_unknown_scene_valve_and_solver_are_rejected() -> None:
    data = copy.deepcopy(_bop_dict())
    data["scene"] = "atlantis"
    with pytest.raises(SceneError, match="atlantis"):
        simulate(mission_from_dict(data))
    data = copy.deepcopy(_bop_dict())
    data["waypoints"][10]["action"]["turn_valve"]["valve"] = "valve9"
    with pytest.raises(MissionError, match="valve9"):
        simulate(mission_from_dict(data))
    with pytest.raises(SolverError, match="simplex"):
        simulate("trap", solver="simplex")


# -- command line ---------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_run_writes_the_run_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    command = [sys.executable, "-m", "tpqp", "run", "trap", "--solver", "hqp", "--seed", "1"]
    done = subprocess.run(
        [*command, "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert "all reached" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "all_reached",
        "waypoints_reached",
        "waypoints_total",
        "collisions",
        "min_clearance_m",
        "steps",
        "sim_time_s",
        "wall_s",
        "solver",
        "seed",
    ):
        assert key in summary
    assert summary["seed"] == 1 and summary["solver"].startswith("hqp")
    with np.load(out / "trajectory.npz", allow_pickle=False) as trajectory:
        assert trajectory["t"].shape == (summary["steps"],)
        assert trajectory["q"].shape == (summary["steps"], 8)
    from tpqp.octree import OctreeMap

    scene = OctreeMap.from_bt(out / "scene.bt")
    assert scene.num_occupied_leaves == load_scene("trap").octree.num_occupied_leaves
    assert (out / "replay.html").stat().st_size > 100_000
    assert (out / "report.png").stat().st_size > 10_000


def test_cli_reports_bad_input_clearly(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    data = _bop_dict()
    data["waypoints"][1]["quaternion"] = [0.0, 0.0, 0.5, 0.5]
    bad.write_text(yaml.safe_dump(data))
    done = subprocess.run(
        [sys.executable, "-m", "tpqp", "run", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "waypoints[1].quaternion" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.slow
def test_bop_corner_shows_where_the_solvers_differ() -> None:
    """A leg aimed at a convex corner of the frame: the HQP's native inequalities and the
    default (tangent-cone) recursion slide around it. The paper's activation, with the
    consistent activation of dependent rows, gets there too (after the random-noise task has
    freed it from the corner cells); all stay safe."""
    from tpqp.solvers import RecursiveSolver

    hqp = simulate("bop_corner", solver="hqp", seed=0).summary
    recursive = simulate("bop_corner", solver="recursive", seed=0).summary
    paper = simulate("bop_corner", solver=RecursiveSolver(activation="paper"), seed=0).summary
    assert hqp["all_reached"] and hqp["collisions"] == 0
    assert recursive["all_reached"] and recursive["collisions"] == 0
    assert recursive["nan_steps"] == 0 and recursive["solver_failures"] == 0
    assert paper["collisions"] == 0 and paper["nan_steps"] == 0
    assert paper["random_noise_steps"] > recursive["random_noise_steps"]


@pytest.mark.slow
def test_bop_with_exact_cell_boxes() -> None:
    """The exact-cell obstacle model (signed sphere-box distances) also completes the mission."""
    from dataclasses import replace

    from tpqp.controller import ControllerSettings

    settings = replace(ControllerSettings(), obstacle_model="boxes")
    summary = simulate("bop", solver="hqp", seed=0, settings=settings).summary
    assert summary["all_reached"] and summary["collisions"] == 0
