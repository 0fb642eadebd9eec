"""The clearance monitor validates its exclusion balls once per list, and measures the same.

A run measures with the same exclusion balls (the intended contact) every step: the monitor
turns them into :class:`tpqp.obstacles.ExclusionBalls` once, and a query given those gives the
answer it gives for the raw ``(centre, radius)`` list, to the bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from clearance_reference import ReferenceMonitor
from test_clearance_monitor import placed_primitives, random_walk

from tpqp.errors import ObstacleError
from tpqp.obstacles import ClearanceQuery, ExclusionBalls, exclusion_balls
from tpqp.robot import Robot
from tpqp.scenes import get_scene
from tpqp.scenes.bop import bop_layout
from tpqp.simulation.clearance_monitor import ClearanceMonitor
from tpqp.simulation.run import intended_contact, load_mission


def test_exclusion_balls_are_validated_read_only_copies() -> None:
    center = np.array([1.0, 2.0, 3.0])
    balls = exclusion_balls([(center, 0.5)])
    assert isinstance(balls, ExclusionBalls)
    np.testing.assert_array_equal(balls.centers, [[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(balls.radii, [0.5])
    center[0] = 9.0  # a copy: the caller's array may change
    assert balls.centers[0, 0] == 1.0
    with pytest.raises(ValueError):
        balls.centers[0, 0] = 9.0
    assert exclusion_balls(balls) is balls
    assert exclusion_balls([]).radii.shape == (0,)
    with pytest.raises(ObstacleError, match="radii must be >= 0"):
        exclusion_balls([(np.zeros(3), -1.0)])
    with pytest.raises(ObstacleError, match="finite"):
        exclusion_balls([(np.array([0.0, np.nan, 0.0]), 1.0)])
    with pytest.raises(ObstacleError, match="finite"):
        exclusion_balls([(np.zeros(2), 1.0)])


@pytest.mark.parametrize("seed", range(3))
def test_query_with_validated_balls_answers_as_with_the_list(seed: int) -> None:
    scene = get_scene("bop")
    contact = intended_contact(load_mission("bop"), scene)
    assert contact  # the valve handle of the bop mission
    balls = exclusion_balls(contact)
    rng = np.random.default_rng(seed)
    center = np.asarray(scene.octree.full_resolution_centers).mean(axis=0)
    validated, listed = ClearanceQuery(scene.octree), ClearanceQuery(scene.octree)
    for _ in range(5):
        placements = placed_primitives(rng, center + rng.uniform(-1.0, 1.0, size=3))
        for reach in (0.3, 2.0):
            got = validated.query(placements, reach, balls)
            expected = listed.query(placements, reach, contact)
            assert got.distance == expected.distance
            assert got.lower_bound == expected.lower_bound
            assert got.in_range == expected.in_range and got.geometry == expected.geometry
            np.testing.assert_array_equal(got.point_on_geometry, expected.point_on_geometry)
            np.testing.assert_array_equal(got.point_on_map, expected.point_on_map)
            np.testing.assert_array_equal(got.cell_center, expected.cell_center)
    # the mask of the validated balls is the one of the same balls given as a list
    assert validated._excluded(balls) is validated._excluded(balls)
    np.testing.assert_array_equal(
        validated._excluded(balls), listed._excluded((balls.centers.copy(), balls.radii.copy()))
    )


def test_monitor_validates_its_balls_once_per_list() -> None:
    scene = get_scene("bop")
    contact = intended_contact(load_mission("bop"), scene)
    robot = Robot.girona500()
    start = np.array(load_mission("bop").start, dtype=float)
    start[:3] = bop_layout().handle_tip("valve2") + np.array([1.3, 0.0, 0.0])
    walk = random_walk(robot, start, 20, seed=5)
    monitor = ClearanceMonitor(scene.octree, contact)
    reference = ReferenceMonitor(scene.octree, contact)
    balls = monitor.balls()
    for q in walk:
        assert monitor.measure(robot.state(q)) == reference.measure(robot.state(q))
        assert monitor.balls() is balls  # the same list: validated once
    np.testing.assert_array_equal(balls.centers, exclusion_balls(contact).centers)
    # a new list is validated again, and a bad ball is an ObstacleError of the step
    monitor.exclude = []
    assert monitor.balls().radii.shape == (0,)
    monitor.exclude = [(np.zeros(3), -0.1)]
    monitor.queried = None
    with pytest.raises(ObstacleError, match="radii must be >= 0"):
        monitor.measure(robot.state(walk[0]))
