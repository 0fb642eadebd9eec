"""Test-session hooks and helpers shared by every test module.

Jacobians are tested against central finite differences taken along ``pin.integrate`` (so a
free-flyer's quaternion stays on the manifold): test modules import
:func:`finite_difference` and :func:`finite_difference_rotation` from here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pinocchio as pin
import pytest

from tpqp.robot import Robot, RobotState

#: Finite-difference step along each velocity direction [m or rad]; central differences have
#: an error of order STEP^2 times the third derivative.
FD_STEP = 1e-6


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the tests marked ``slow`` first (a stable sort keeps every other order), so that with
    ``pytest -n 2`` the long mission runs start at once and the other worker takes the many short
    tests meanwhile, instead of one long test running alone at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


def _perturbed_pairs(
    robot: Robot, q: np.ndarray, step: float
) -> Iterator[tuple[RobotState, RobotState]]:
    """For each velocity direction i: the states at q (+) step e_i and q (+) -step e_i."""
    for i in range(robot.nv):
        direction = np.zeros(robot.nv)
        direction[i] = step
        yield (
            robot.state(pin.integrate(robot.model, q, direction)),
            robot.state(pin.integrate(robot.model, q, -direction)),
        )


def finite_difference(
    robot: Robot,
    q: np.ndarray,
    value: Callable[[RobotState], np.ndarray | float],
    step: float = FD_STEP,
) -> np.ndarray:
    """Central differences of ``value(state)`` along each velocity direction.

    Returns:
        ``value``'s shape (a scalar as ``(1,)``) with one more, last, axis of size nv:
        ``(m, nv)`` for a vector value, ``(k, 3, nv)`` for ``(k, 3)`` sphere centres.
    """
    columns = [
        (np.atleast_1d(value(plus)) - np.atleast_1d(value(minus))) / (2.0 * step)
        for plus, minus in _perturbed_pairs(robot, q, step)
    ]
    return np.stack(columns, axis=-1)


def finite_difference_rotation(
    robot: Robot, q: np.ndarray, frame: str, step: float = FD_STEP
) -> np.ndarray:
    """(3, nv) world angular-velocity Jacobian of ``frame``: :math:`\\log_3(R_+ R_-^T) / 2h`."""
    columns = [
        pin.log3(plus.frame_rotation(frame) @ minus.frame_rotation(frame).T) / (2.0 * step)
        for plus, minus in _perturbed_pairs(robot, q, step)
    ]
    return np.column_stack(columns)
