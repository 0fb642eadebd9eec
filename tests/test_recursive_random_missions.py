"""The random BOP missions of ``scripts/random_bop_missions.py`` (the recursion's evaluation)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from tpqp.quaternions import quaternion_to_rotation
from tpqp.scenes import load_scene
from tpqp.simulation import check_against_scene, default_robot

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "random_bop_missions.py"


def load_script():
    spec = importlib.util.spec_from_file_location("random_bop_missions", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("seed", [0, 7])
def test_random_viewpoints_face_the_stack_at_the_drawn_distance(seed: int) -> None:
    script = load_script()
    mission = script.random_bop_mission(seed)
    assert [w.name for w in mission.waypoints] == [f"view{i}" for i in range(4)]
    for waypoint in mission.waypoints:
        position = np.asarray(waypoint.position)
        assert 4.3 <= math.hypot(position[0], position[1]) <= 6.5
        heading = quaternion_to_rotation(waypoint.quaternion)[:, 0]  # body x: forward
        inward = -position[:2] / np.linalg.norm(position[:2])
        np.testing.assert_allclose(heading[:2], inward, atol=1e-9)
    again = script.random_bop_mission(seed).waypoints
    for first, second in zip(again, mission.waypoints, strict=True):  # seeded: the same draw
        np.testing.assert_array_equal(first.position, second.position)
    check_against_scene(mission, load_scene(mission.scene), default_robot())


def test_solver_names_of_the_script() -> None:
    script = load_script()
    assert script.make_solver("paper").name == "recursive[paper]"
    assert script.make_solver("recursive").name == "recursive"
    with pytest.raises(SystemExit, match="unknown solver"):
        script.make_solver("nope")
