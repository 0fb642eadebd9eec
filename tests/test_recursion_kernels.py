"""The recursion's compiled kernels give the numbers of the same source run as Python.

``tpqp.solvers.recursion_kernels`` is compiled by numba; ``NUMBA_DISABLE_JIT=1`` runs the very
same source as plain Python (the reference path). A few random stacks of ``fuzz_stacks.py``
(moderate magnitudes, so that LAPACK builds with different rounding cannot flip a rank
decision), GIRONA 500 stacks like the ``bop`` control step (joint limits, 20 obstacle rows
of which some bind, the tool pose, the yaw, the posture) and box stacks whose rows are held,
let go and released (the whole activation search is one kernel) are solved here, compiled, and in a
subprocess with the JIT disabled: the velocities agree to 1e-9 (relative to their size) and
the statuses, passes and messages are the same, for both activation rules and with damping.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from tpqp.levels import Level

SETTINGS: list[dict[str, object]] = [
    {},
    {"activation": "paper"},
    {"damping": 0.05},
]
FUZZ_SEEDS = [seed for seed in range(40) if seed % 5 in (0, 3)]  # filtered to moderate below
GIRONA_SEEDS = range(4)
OBSTACLE_ROWS = 20
HELD_ROW_STACKS = 4


def fuzz_stacks() -> list[list[Level]]:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from fuzz_stacks import stack_from_seed

    stacks = [stack_from_seed(seed) for seed in FUZZ_SEEDS]
    return [stack.levels for stack in stacks if stack.moderate][:6]


def girona_stacks() -> list[list[Level]]:
    from tpqp.robot import Robot
    from tpqp.tasks import EndEffectorPose, JointLimits, Posture, VehicleYaw

    robot = Robot.girona500()
    stacks = []
    for seed in GIRONA_SEEDS:
        rng = np.random.default_rng(seed)
        q = robot.neutral().copy()
        q[:3] = rng.uniform(-2.0, 2.0, size=3)
        q[3] = rng.uniform(-np.pi, np.pi)
        state = robot.state(q)
        spheres = robot.safety_spheres(2)
        jacobians = state.sphere_jacobians(spheres)
        sphere = rng.integers(0, len(spheres.radii), size=OBSTACLE_ROWS)
        normal = rng.normal(size=(OBSTACLE_ROWS, 3))
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        obstacles = Level(
            np.einsum("pi,piv->pv", normal, jacobians[sphere]),
            -2.0 * rng.uniform(-0.05, 0.5, size=OBSTACLE_ROWS),  # some rows must move away
            np.full(OBSTACLE_ROWS, np.inf),
            name="obstacles",
        )
        pose = EndEffectorPose("tool", gain=1.0, name="pose")
        placement = state.frame_placement("tool")
        import pinocchio as pin

        quaternion = np.array(pin.Quaternion(placement.rotation).coeffs())
        pose.set_target(placement.translation + rng.uniform(-0.3, 0.3, 3), quaternion)
        levels = [
            JointLimits(robot, buffer=0.1, gain=2.0).compile(state),
            obstacles,
            pose.compile(state),
            VehicleYaw(target_yaw=float(q[3]) + 0.3, gain=1.0).compile(state),
            Posture(robot, robot.neutral(), gain=0.3).compile(state),
        ]
        stacks.append([level for level in levels if level.m > 0])
    return stacks


def held_row_stacks() -> list[list[Level]]:
    """Box rows of a high level that the lower tasks push out: held rows, letting go by
    multipliers and release tests, many passes of the activation search
    (:func:`tpqp.solvers.recursion_search.activation_search`)."""
    rng = np.random.default_rng(7)
    stacks = []
    for _ in range(HELD_ROW_STACKS):
        n = 6
        stacks.append(
            [
                Level(np.eye(n), -0.2 * np.ones(n), 0.2 * np.ones(n), name="box"),
                Level(rng.normal(size=(4, n)), -rng.uniform(0, 0.5, 4), np.full(4, np.inf)),
                Level.equality(rng.normal(size=(3, n)), 3.0 * rng.normal(size=3), name="task"),
                Level.equality(np.eye(n), rng.normal(size=n), name="posture"),
            ]
        )
    return stacks


def solve_all() -> dict[str, object]:
    """Every stack under every setting: velocities, statuses, passes and messages."""
    from tpqp.jit import JIT_DISABLED
    from tpqp.solvers import RecursiveSolver

    results: list[dict[str, object]] = []
    for settings in SETTINGS:
        solver = RecursiveSolver(**settings)  # type: ignore[arg-type]
        for levels in fuzz_stacks() + girona_stacks() + held_row_stacks():
            result = solver.solve(levels)
            results.append(
                {
                    "dq": result.dq.tolist(),
                    "status": result.status,
                    "iterations": result.iterations,
                    "message": result.message,
                }
            )
    return {"jit_disabled": JIT_DISABLED, "results": results}


def test_compiled_kernels_match_the_python_reference() -> None:
    compiled = solve_all()
    environment = dict(os.environ, NUMBA_DISABLE_JIT="1")
    completed = subprocess.run(
        [sys.executable, __file__],
        env=environment,
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    reference = json.loads(completed.stdout.strip().splitlines()[-1])
    assert compiled["jit_disabled"] is False
    assert reference["jit_disabled"] is True
    pairs = list(zip(compiled["results"], reference["results"], strict=True))  # type: ignore[call-overload]
    assert len(pairs) == len(SETTINGS) * (10 + HELD_ROW_STACKS)
    for index, (fast, slow) in enumerate(pairs):
        assert fast["status"] == slow["status"], index
        assert fast["iterations"] == slow["iterations"], index
        assert fast["message"] == slow["message"], index
        dq, reference_dq = np.array(fast["dq"]), np.array(slow["dq"])
        scale = max(1.0, float(np.abs(reference_dq).max()))
        np.testing.assert_allclose(dq, reference_dq, rtol=0.0, atol=1e-9 * scale, err_msg=index)
    # the stacks exercise activations, not only single passes
    assert max(fast["iterations"] for fast, _ in pairs) >= 4


def test_reset_and_history_do_not_change_a_solve() -> None:
    """A solver that solved other stacks before, or was reset, gives the bits of a fresh one."""
    from tpqp.solvers import RecursiveSolver

    stacks = fuzz_stacks()[:3] + girona_stacks()[:2]
    used = RecursiveSolver()
    for levels in stacks:
        used.solve(levels)
    for levels in stacks:
        fresh = RecursiveSolver().solve(levels)
        after_history = used.solve(levels)
        used.reset()
        after_reset = used.solve(levels)
        for result in (after_history, after_reset):
            np.testing.assert_array_equal(result.dq, fresh.dq)
            assert (result.status, result.iterations) == (fresh.status, fresh.iterations)


if __name__ == "__main__":
    print(json.dumps(solve_all()))
