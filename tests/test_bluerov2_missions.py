"""The bundled BlueROV2-class missions (an inspection around a manifold, a valve turn on a
panel): each completes with both solvers, without a collision of the robot's own collision
bodies, and collides when the obstacle tasks are removed."""

from __future__ import annotations

import pytest

from tpqp.mission import load_mission
from tpqp.simulation import mission_robot, simulate

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("solver", ["recursive", "hqp"])
def test_manifold_inspection_completes(solver: str) -> None:
    mission = load_mission("bluerov2_manifold")
    assert mission_robot(mission).name == "bluerov2_alpha5"
    summary = simulate(mission, solver=solver).summary
    assert summary["all_reached"], summary["failure"]
    assert summary["waypoints_reached"] == summary["waypoints_total"] == 2
    assert summary["collisions"] == 0 and summary["min_clearance_m"] > 0.05
    assert summary["solver_failures"] == 0 and summary["nan_steps"] == 0


def test_manifold_inspection_collides_without_avoidance() -> None:
    summary = simulate(load_mission("bluerov2_manifold"), avoidance=False).summary
    assert summary["collisions"] > 0 and summary["min_clearance_m"] < 0.0


@pytest.mark.parametrize("solver", ["recursive", "hqp"])
def test_valve_turn_completes(solver: str) -> None:
    mission = load_mission("bluerov2_valve")
    assert mission.robot is not None and mission.robot.valve_joint == "wrist_roll"
    summary = simulate(mission, solver=solver).summary
    assert summary["all_reached"], summary["failure"]
    assert summary["collisions"] == 0 and summary["min_clearance_m"] > 0.05
    assert summary["valve_turned_deg"] == pytest.approx(90.0, abs=1.0)
    assert summary["solver_failures"] == 0 and summary["nan_steps"] == 0


def test_valve_turn_collides_without_avoidance() -> None:
    summary = simulate(load_mission("bluerov2_valve"), avoidance=False).summary
    assert summary["collisions"] > 0 and summary["min_clearance_m"] < 0.0
