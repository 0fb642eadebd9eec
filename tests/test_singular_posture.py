"""The stowed arm (every arm joint at 0) is a singular configuration of the tool pose.

The bundled missions start stowed and their posture task pulls the arm back there, so the
mode-1 states of a mission sit at or near this singularity (on ``bop`` the smallest singular
value of the tool Jacobian has a median of about 2e-5 over the mode-1 states). Undamped, the
pose stage is then ill-conditioned: solvers that agree on every level's residual to 1e-5 can
return velocities far apart (docs/solvers.md, "Near singularities"). These tests pin the
singularity and that a small damping makes the QP backends agree there.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from tpqp.robot import Robot
from tpqp.solvers import HQPSolver
from tpqp.tasks import EndEffectorPose, Posture, VelocityLimits


@pytest.fixture(scope="module")
def girona() -> Robot:
    return Robot.girona500()


def smallest_singular_values(robot: Robot, q: np.ndarray) -> np.ndarray:
    return np.linalg.svd(robot.state(q).frame_jacobian("tool"), compute_uv=False)[-2:]


def test_stowed_arm_is_singular_for_the_tool_pose(girona: Robot) -> None:
    stowed = np.zeros(8)
    second, smallest = smallest_singular_values(girona, stowed)
    assert smallest < 1e-12 < 0.5 < second
    bent = stowed.copy()
    bent[girona.dof_names.index("joint2")] = 0.2  # the elbow bent off the singularity
    assert smallest_singular_values(girona, bent)[1] > 0.1


def near_stowed_levels(girona: Robot, seed: int) -> list:
    """Velocity box, a tool pose 90 degrees pitched away (as towards the panel), posture."""
    rng = np.random.default_rng(seed)
    q = np.zeros(8)
    q[:4] = rng.uniform(-1.0, 1.0, 4)
    q[girona.dof_names.index("joint2")] = 10.0 ** rng.uniform(-6, -4)
    state = girona.state(q)
    placement = state.frame_placement("tool")
    pitched = placement.rotation @ pin.rpy.rpyToMatrix(0.0, np.pi / 2, 0.0)
    pose = EndEffectorPose("tool", gain=1.0, name="pose")
    pose.set_target(
        placement.translation + rng.uniform(-0.3, 0.3, 3),
        pin.Quaternion(pitched).coeffs(),
    )
    tasks = [VelocityLimits(girona), pose, Posture(girona, np.zeros(8), gain=0.3)]
    return [task.compile(state) for task in tasks]


@pytest.mark.parametrize("seed", range(6))
def test_damped_solvers_agree_near_the_stowed_arm(girona: Robot, seed: int) -> None:
    levels = near_stowed_levels(girona, seed)
    assert np.linalg.svd(levels[1].A, compute_uv=False)[-1] < 1e-4  # near singular
    results = [
        HQPSolver(damping=0.02).solve(levels),
        HQPSolver(damping=0.02, closed_form=False).solve(levels),
        HQPSolver(damping=0.02, backend="daqp").solve(levels),
    ]
    for result in results:
        assert result.success
        assert result.levels[0].satisfied  # the velocity box holds
    for result in results[1:]:
        np.testing.assert_allclose(result.dq, results[0].dq, atol=1e-6)


@pytest.mark.parametrize("seed", range(6))
def test_undamped_solvers_meet_the_box_near_the_stowed_arm(girona: Robot, seed: int) -> None:
    """Undamped, every QP solver keeps the box and reaches the same pose residual to 1e-5
    (their velocities may differ: that is what the damped test above removes)."""
    levels = near_stowed_levels(girona, seed)
    hqp = [
        HQPSolver().solve(levels),
        HQPSolver(closed_form=False).solve(levels),
        HQPSolver(backend="daqp").solve(levels),
    ]
    for result in hqp:
        assert result.success and result.levels[0].satisfied
        assert result.levels[1].residual == pytest.approx(hqp[0].levels[1].residual, abs=1e-5)
