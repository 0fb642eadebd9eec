"""Seeded random inspection missions around the BOP whose legs cross the stack: with
``route: auto`` at least 19 of 20 complete with each solver, with no collision.

The missions come from ``scripts/random_bop_missions.py`` (which also measures ``--route
direct`` on the same missions for comparison).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from tpqp import simulate

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "random_bop_missions.py"
MISSIONS = 20


def _maker():
    spec = importlib.util.spec_from_file_location("random_bop_missions", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.random_bop_mission


def test_random_missions_are_seeded_and_cross_the_stack() -> None:
    make = _maker()
    first, again, other = make(3), make(3), make(4)
    assert [w.position.tolist() for w in first.waypoints] == [
        w.position.tolist() for w in again.waypoints
    ]
    assert [w.position.tolist() for w in first.waypoints] != [
        w.position.tolist() for w in other.waypoints
    ]
    for waypoint in first.waypoints:
        radius = float((waypoint.position[0] ** 2 + waypoint.position[1] ** 2) ** 0.5)
        assert 4.3 <= radius <= 6.5
        assert waypoint.route == "auto"


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["recursive", "hqp"])
def test_auto_routes_complete_random_bop_missions(solver: str) -> None:
    make = _maker()
    completed, collisions, planned = 0, 0, 0
    for seed in range(MISSIONS):
        summary = simulate(make(seed), solver=solver, route="auto").summary
        completed += bool(summary["all_reached"] and summary["collisions"] == 0)
        collisions += summary["collisions"]
        planned += summary["route_legs_planned"]
    assert collisions == 0
    assert completed >= MISSIONS - 1
    assert planned >= MISSIONS  # the legs cross the stack: about half of them are planned
