"""Reference legs: the reference reaches the goal at the leg's speed, and bad legs are named."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tpqp
from tpqp.errors import PathError
from tpqp.reference import Leg, PathLeg, rotation_about_local_z


def straight_leg(**changes: object) -> Leg:
    arguments: dict[str, object] = {
        "start_position": np.zeros(3),
        "goal_position": np.array([1.0, 0.0, 0.0]),
        "start_rotation": np.eye(3),
        "goal_rotation": np.eye(3),
        "speed": 0.5,
        "angular_speed": 0.3,
    }
    arguments.update(changes)
    return Leg(**arguments)  # type: ignore[arg-type]


def test_leg_reaches_its_goal_at_its_speed() -> None:
    leg = straight_leg()
    assert leg.duration == pytest.approx(2.0)  # 1 m at 0.5 m/s
    steps = 0
    while not leg.done:
        position, _, twist = leg.reference()
        leg.advance(0.1, position)  # a frame that follows the reference exactly
        steps += 1
    assert steps == 20
    position, rotation, twist = leg.reference()
    np.testing.assert_allclose(position, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(twist, 0.0)


def test_turning_leg_is_paced_by_its_angular_speed() -> None:
    goal = rotation_about_local_z(np.eye(3), math.pi / 2)
    leg = straight_leg(goal_position=np.zeros(3), goal_rotation=goal, angular_speed=0.25)
    assert leg.duration == pytest.approx(math.pi / 2 / 0.25)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"speed": 0.0}, "positive finite speed"),
        ({"speed": -1.0}, "positive finite speed"),
        ({"angular_speed": math.inf}, "positive finite angular_speed"),
        ({"speed": "fast"}, "positive finite speed"),
        ({"max_lag": 0.0}, "positive finite max_lag"),
        ({"goal_position": np.array([1.0, np.nan, 0.0])}, "goal_position"),
        ({"start_position": [0.0, 0.0]}, "start_position"),
        ({"goal_rotation": np.eye(4)}, "goal_rotation"),
        ({"start_rotation": "identity"}, "start_rotation"),
    ],
)
def test_bad_leg_is_named(changes: dict[str, object], match: str) -> None:
    with pytest.raises(PathError, match=match):
        straight_leg(**changes)


def test_bad_path_leg_is_named() -> None:
    with pytest.raises(PathError, match="via-points"):
        PathLeg(np.zeros((1, 3)), np.stack([np.eye(3)]), 0.1, 0.1)
    with pytest.raises(PathError, match="rotation per via-point"):
        PathLeg(np.zeros((2, 3)), np.stack([np.eye(3)]), 0.1, 0.1)
    with pytest.raises(PathError, match="numeric"):
        PathLeg([[0, 0, "a"], [1, 1, 1]], np.stack([np.eye(3)] * 2), 0.1, 0.1)
    with pytest.raises(PathError, match="positive finite speed"):
        PathLeg(np.array([[0.0, 0, 0], [1, 0, 0]]), np.stack([np.eye(3)] * 2), 0.0, 0.1)
    assert issubclass(tpqp.PathError, tpqp.TpqpError)
