"""Planned transit routes (tpqp.routes), the via-point reference and the route switches.

* A planned route keeps the swept mode-1 spheres clear of the mode-1 obstacles by the margin
  (within the motion resolution), checked densely and independently of the planner.
* The swept model is conservative: the robot's own mode-1 spheres at any yaw are at least as
  far from the obstacles.
* The same seed gives the same route, in one process and in two; no route is an error that
  names the leg.
* ``route`` in missions, ``simulate(route=..., avoidance=...)`` and the command line.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from tpqp.controller import ControllerSettings, mode_obstacles
from tpqp.errors import MissionError, RouteError, TpqpError
from tpqp.mission import load_mission, mission_from_dict, mission_to_dict
from tpqp.obstacles import ObstacleSet
from tpqp.quaternions import quaternion_to_rotation
from tpqp.reference import PathLeg
from tpqp.routes import RoutePlanner, RouteSettings, leg_seed
from tpqp.scenes import load_scene
from tpqp.simulation import default_robot, simulate

SOLVERS = ("recursive", "hqp")
NORTH_START = np.array([9.0, 0.0, 0.3, math.pi, 0.0, 0.0, 0.0, 0.0])
SOUTH_VIEW = np.array([-5.05, 0.0, 1.0])  # tool, facing north: across the stack from the start
SOUTH_QUATERNION = np.array([0.0, 0.0, 0.0, 1.0])


@cache
def bop_planner(margin: float = 0.3) -> RoutePlanner:
    robot = default_robot()
    obstacles = mode_obstacles(robot, load_scene("bop").octree, 1, ControllerSettings()).obstacles
    return RoutePlanner(robot, obstacles, NORTH_START, settings=RouteSettings(margin=margin))


@cache
def crossing_route(seed: int = 1):
    planner = bop_planner()
    start = default_robot().state(NORTH_START)
    goal = quaternion_to_rotation(SOUTH_QUATERNION)
    return planner.plan(start, SOUTH_VIEW, goal, seed=seed, leg="south")


def test_the_straight_crossing_is_blocked_and_the_route_goes_around() -> None:
    planner = bop_planner()
    start = default_robot().state(NORTH_START)
    rotation = quaternion_to_rotation(SOUTH_QUATERNION)
    assert planner.straight_clearance(start, SOUTH_VIEW, rotation) < -0.5
    route = crossing_route()
    np.testing.assert_allclose(route.tool_positions[0], start.frame_position("tool"))
    np.testing.assert_allclose(route.tool_positions[-1], SOUTH_VIEW)
    np.testing.assert_allclose(route.tool_rotations[-1], rotation)
    np.testing.assert_allclose(route.base_positions[0], NORTH_START[:3])
    assert len(route.tool_positions) >= 3
    assert route.clearance >= 0.75 * planner.settings.margin
    assert route.planning_time < 10.0


def test_the_route_keeps_its_margin_everywhere_along_the_base_path() -> None:
    planner = bop_planner()
    route = crossing_route()
    bases = route.base_positions
    dense = [a + t * (b - a) for a, b in zip(bases[:-1], bases[1:], strict=True)
             for t in np.linspace(0.0, 1.0, 200)]  # fmt: skip
    clearance = planner.swept_clearance(np.array(dense))
    # checks every margin/2 keep every point within margin/4 of the margin
    assert clearance.min() >= 0.75 * planner.settings.margin - 1e-9


def test_the_swept_spheres_bound_the_robot_at_every_yaw() -> None:
    robot = default_robot()
    planner = bop_planner()
    spheres = robot.safety_spheres(1)
    rng = np.random.default_rng(3)
    obstacles = planner.obstacles
    for _ in range(40):
        q = NORTH_START.copy()
        q[:3] = rng.uniform([-7, -7, -3], [7, 7, 3])
        q[3] = rng.uniform(-math.pi, math.pi)
        state = robot.state(q)
        centers = state.sphere_centers(spheres)
        offsets = centers[:, None, :] - obstacles.centers[None, :, :]
        exact = np.linalg.norm(offsets, axis=2) - obstacles.radius - spheres.radii[:, None]
        swept = planner.swept_clearance(q[:3])[0]
        assert exact.min() >= swept - 1e-9 or swept >= planner._cap - 1e-9


def test_the_same_seed_gives_the_same_route_and_another_seed_may_not() -> None:
    planner = bop_planner()
    start = default_robot().state(NORTH_START)
    goal = quaternion_to_rotation(SOUTH_QUATERNION)
    first = planner.plan(start, SOUTH_VIEW, goal, seed=leg_seed(0, 4))
    again = planner.plan(start, SOUTH_VIEW, goal, seed=leg_seed(0, 4))
    np.testing.assert_array_equal(first.tool_positions, again.tool_positions)
    np.testing.assert_array_equal(first.base_positions, again.base_positions)
    others = [planner.plan(start, SOUTH_VIEW, goal, seed=leg_seed(s, 4)) for s in (1, 2, 3)]
    assert any(
        other.base_positions.shape != first.base_positions.shape
        or not np.array_equal(other.base_positions, first.base_positions)
        for other in others
    )


_SUBPROCESS = """
import json, sys
import numpy as np
from tpqp import simulate
from tpqp.mission import mission_from_dict
document = json.loads(sys.argv[1])
run = simulate(mission_from_dict(document), solver="recursive", seed=5, route="planned")
print(json.dumps({"points": run.arrays["route_points"].tolist(),
                  "planned": run.summary["route_legs_planned"]}))
"""


def _crossing_document() -> dict:
    return {
        "name": "crossing",
        "scene": "bop",
        "start": NORTH_START.tolist(),
        "defaults": {"inspection": {"timeout": 150.0, "speed": 0.5}},
        "waypoints": [
            {"name": "south", "kind": "inspection", "position": SOUTH_VIEW.tolist(),
             "quaternion": SOUTH_QUATERNION.tolist()},
        ],
    }  # fmt: skip


@pytest.mark.slow
def test_a_seeded_route_repeats_across_processes() -> None:
    document = json.dumps(_crossing_document())
    outputs = []
    for _ in range(2):
        done = subprocess.run(
            [sys.executable, "-c", _SUBPROCESS, document],
            capture_output=True,
            text=True,
            timeout=300,
            check=True,
        )
        outputs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    assert outputs[0]["planned"] == outputs[1]["planned"] == 1
    assert len(outputs[0]["points"]) >= 3
    assert outputs[0]["points"] == outputs[1]["points"]
    assert "leaked" not in done.stderr


def test_a_planned_leg_is_followed_and_recorded() -> None:
    run = simulate(mission_from_dict(_crossing_document()), solver="hqp", seed=5, route="planned")
    summary, arrays = run.summary, run.arrays
    assert summary["all_reached"], summary["failure"]
    assert summary["collisions"] == 0
    assert summary["route_legs_planned"] == 1
    assert summary["waypoints"][0]["route"] == "planned"
    assert 0.0 < summary["planning_time_s"] < 30.0
    points = arrays["route_points"]
    assert points.ndim == 2 and points.shape[1] == 3 and len(points) >= 3
    np.testing.assert_array_equal(arrays["route_waypoint"], np.zeros(len(points), dtype=int))
    # the tool passed near every via-point (it tracks the reference along them)
    tool = arrays["tool_position"]
    gaps = np.linalg.norm(tool[:, None, :] - points[None, :, :], axis=2).min(axis=0)
    assert gaps.max() < 0.3
    # and went around the stack, not through it: the true clearance stayed positive
    assert np.all(arrays["clearance"] > 0.0)


def test_direct_and_auto_on_a_clear_leg_do_not_plan() -> None:
    document = _crossing_document()
    document["waypoints"][0]["position"] = [6.0, 1.0, 1.0]
    document["waypoints"][0]["quaternion"] = [0.0, 0.0, 1.0, 0.0]
    for route in ("direct", "auto"):
        run = simulate(mission_from_dict(document), solver="recursive", route=route)
        assert run.summary["route_legs_planned"] == 0
        assert run.arrays["route_points"].shape == (0, 3)
        assert run.summary["waypoints"][0]["route"] == "direct"


def test_no_route_is_an_error_naming_the_leg() -> None:
    settings = RouteSettings(time_limit=1e-6)
    with pytest.raises(RouteError, match=r"waypoint 0 \(south\).*no route found"):
        simulate(
            mission_from_dict(_crossing_document()),
            route="planned",
            route_settings=settings,
        )


def test_an_enclosed_start_has_no_route() -> None:
    robot = default_robot()
    directions = np.random.default_rng(0).normal(size=(4000, 3))
    shell = NORTH_START[:3] + 4.0 * directions / np.linalg.norm(directions, axis=1)[:, None]
    planner = RoutePlanner(
        robot,
        ObstacleSet(shell, 0.3),
        NORTH_START,
        settings=RouteSettings(time_limit=0.3, box_margin=2.0),
    )
    start = robot.state(NORTH_START)
    with pytest.raises(RouteError, match="shell leg: no route found within 0.3 s"):
        planner.plan(start, [0.0, 8.0, 1.0], np.eye(3), seed=1, leg="shell leg")


@pytest.mark.parametrize(
    "field, value",
    [("margin", 0.0), ("time_limit", -1.0), ("ring_samples", 2), ("blocked_clearance", math.nan)],
)
def test_bad_route_settings_are_named(field: str, value: float) -> None:
    with pytest.raises(TpqpError, match=field):
        RouteSettings(**{field: value})


# -- the via-point reference ----------------------------------------------------------------------
def test_a_path_leg_runs_through_its_via_points_at_its_speed() -> None:
    positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    rotations = np.stack([np.eye(3)] * 3)
    leg = PathLeg(positions, rotations, speed=0.5, angular_speed=0.5)
    seen = []
    steps = 0
    while not leg.done and steps < 1000:
        position, _, twist = leg.reference()
        leg.advance(0.1, position)  # the frame is on the reference
        seen.append(leg.reference()[0])
        steps += 1
    assert leg.done
    np.testing.assert_allclose(leg.goal_position, positions[-1])
    assert steps == pytest.approx(2.0 / 0.5 / 0.1, abs=2)
    seen_array = np.array(seen)
    assert np.min(np.linalg.norm(seen_array - positions[1], axis=1)) < 1e-9


def test_a_path_leg_needs_two_via_points_and_their_rotations() -> None:
    with pytest.raises(TpqpError, match="via-points"):
        PathLeg(np.zeros((1, 3)), np.stack([np.eye(3)]), 0.1, 0.1)
    with pytest.raises(TpqpError, match="rotation per via-point"):
        PathLeg(np.zeros((2, 3)), np.stack([np.eye(3)]), 0.1, 0.1)


# -- missions and switches ------------------------------------------------------------------------
def test_route_is_read_from_defaults_and_waypoints() -> None:
    document = _crossing_document()
    document["defaults"]["inspection"]["route"] = "direct"
    document["waypoints"].append(
        {"name": "b", "kind": "inspection", "position": [6.0, 0.0, 1.0],
         "quaternion": [0.0, 0.0, 1.0, 0.0], "route": "planned"}
    )  # fmt: skip
    mission = mission_from_dict(document)
    assert [w.route for w in mission.waypoints] == ["direct", "planned"]
    again = mission_from_dict(mission_to_dict(mission))
    assert [w.route for w in again.waypoints] == ["direct", "planned"]
    assert {w.route for w in load_mission("bop").waypoints} == {"auto"}
    assert load_mission("trap").waypoints[0].route == "direct"  # the random-noise escape demo


@pytest.mark.parametrize(
    "where, value, message",
    [
        ("waypoint", "around", r"waypoints\[0\].route: must be one of"),
        ("defaults", 3, r"waypoints\[0\].route: must be one of"),
        ("intervention", "planned", r"intervention legs are direct"),
    ],
)
def test_bad_routes_are_named(where: str, value: object, message: str) -> None:
    document = _crossing_document()
    if where == "waypoint":
        document["waypoints"][0]["route"] = value
    elif where == "defaults":
        document["defaults"]["inspection"]["route"] = value
    else:
        document["waypoints"][0]["kind"] = "intervention"
        document["waypoints"][0]["route"] = value
    with pytest.raises(MissionError, match=message):
        mission_from_dict(document)


def test_simulate_refuses_an_unknown_route() -> None:
    with pytest.raises(MissionError, match="route: must be one of"):
        simulate(mission_from_dict(_crossing_document()), route="straight")


def test_without_avoidance_no_obstacle_row_is_compiled() -> None:
    document = _crossing_document()
    document["waypoints"][0]["position"] = [6.0, 1.0, 1.0]
    document["waypoints"][0]["quaternion"] = [0.0, 0.0, 1.0, 0.0]
    run = simulate(mission_from_dict(document), avoidance=False)
    assert run.summary["avoidance"] is False
    assert np.all(run.arrays["obstacle_rows"] == 0)
    assert not run.arrays["sphere_active_1"].any()


@pytest.mark.slow
def test_the_command_line_takes_route_and_no_avoidance(tmp_path, capsys) -> None:
    from tpqp.cli import main

    path = tmp_path / "crossing.yaml"
    import yaml

    path.write_text(yaml.safe_dump(_crossing_document()))
    code = main(["run", str(path), "--route", "planned", "--no-avoidance", "--quiet",
                 "--no-replay", "--out", str(tmp_path / "out")])  # fmt: skip
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["route_legs_planned"] == 1 and summary["avoidance"] is False
    assert code == (0 if summary["all_reached"] and summary["collisions"] == 0 else 1)
    assert (tmp_path / "out" / "report.png").is_file()
    assert "route legs planned" in capsys.readouterr().out
    with pytest.raises(SystemExit) as error:
        main(["run", "bop", "--route", "around", "--out", str(tmp_path / "x")])
    assert error.value.code == 2
