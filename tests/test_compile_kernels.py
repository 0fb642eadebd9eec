"""The compiled control-step compile against references.

The stack compile of the BOP controller runs through numba kernels (sphere kinematics, the
proximity query, the obstacle rows, the level check). These tests hold it to

* a straightforward numpy reference of the obstacle rows (eqs. 6-12): sphere centres and
  Jacobians from Pinocchio's frame placements and Jacobians, every cell's distance, the nearest
  ``max_per_sphere`` within the activation distance (ties by cell index), rows
  :math:`n^T J` and bounds :math:`K(b - \\sigma)`, on many random states of both modes;
* the same source run as plain Python (``NUMBA_DISABLE_JIT=1`` in a subprocess): every level of
  the compile agrees to 1e-12, for tolerance spheres and exact boxes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tpqp.controller import Controller, ControllerSettings
from tpqp.mission import load_mission
from tpqp.robot import RobotState
from tpqp.simulation.run import (
    build_controller,
    mission_scene,
    mission_workspace,
    robot_in_workspace,
)
from tpqp.solvers import make_solver

TOLERANCE = 1e-12


def bop_controller(obstacle_model: str = "spheres") -> Controller:
    """The controller the ``bop`` mission runs (recursive solver)."""
    mission = load_mission("bop")
    scene = mission_scene(mission)
    robot = robot_in_workspace(mission_workspace(mission, scene))
    settings = ControllerSettings(obstacle_model=obstacle_model)  # type: ignore[arg-type]
    return build_controller(mission, scene, robot, make_solver("recursive"), settings)


def random_configurations(controller: Controller, count: int, seed: int) -> list[np.ndarray]:
    """Vehicle anywhere within 1.5 m of the intervention centre (close to the panel: many
    pairs in both modes), any yaw, arm inside its limits."""
    mission = load_mission("bop")
    robot = controller.robot
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    center = np.asarray(mission.intervention_center)
    result = []
    for _ in range(count):
        q = np.array(mission.start, dtype=float)
        q[:3] = center + rng.uniform(-1.5, 1.5, size=3)
        q[3] = rng.uniform(-np.pi, np.pi)
        q[4:] = rng.uniform(lower[4:], upper[4:])
        result.append(np.clip(q, lower, upper))
    return result


def reference_obstacle_rows(
    controller: Controller, mode: int, state: RobotState
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sphere index, cell index, A, lower) of the mode's obstacle rows, computed plainly."""
    data = controller.modes[mode]
    task = controller.obstacle_tasks[mode]
    spheres, query = data.spheres, data.query
    cells = data.obstacles.centers
    rho = data.obstacles.radius
    centers, jacobians = [], []
    for sphere in spheres:
        placement = state.frame_placement(sphere.frame)
        arm = placement.rotation @ np.asarray(sphere.offset)
        centers.append(placement.translation + arm)
        frame_jacobian = state.frame_jacobian(sphere.frame)
        jacobians.append(frame_jacobian[:3] - np.cross(arm, frame_jacobian[3:].T).T)
    radii = np.asarray(spheres.radii)
    sphere_rows, cell_rows, rows, lower = [], [], [], []
    for index, (center, jacobian) in enumerate(zip(centers, jacobians, strict=True)):
        sigma = np.linalg.norm(center - cells, axis=1)
        distance = sigma - rho - radii[index]
        near = np.flatnonzero(distance <= query.activation_distance)
        nearest = near[np.lexsort((near, distance[near]))][: query.max_per_sphere]
        for cell in nearest:
            normal = (center - cells[cell]) / sigma[cell]
            border = sigma[cell] - distance[cell]
            sphere_rows.append(index)
            cell_rows.append(cell)
            rows.append(normal @ jacobian)
            lower.append(task.gain * (border - sigma[cell]))
    nv = controller.robot.nv
    return (
        np.array(sphere_rows, dtype=int),
        np.array(cell_rows, dtype=int),
        np.array(rows).reshape(-1, nv),
        np.array(lower),
    )


@pytest.mark.parametrize("mode", [1, 2])
def test_obstacle_rows_equal_the_plain_reference(mode: int) -> None:
    controller = bop_controller()
    controller.set_mode(mode)
    task = controller.obstacle_tasks[mode]
    with_pairs = 0
    for q in random_configurations(controller, 150, seed=mode):
        state = controller.robot.state(q)
        level = controller.stack.compile(state).levels[1]  # the obstacles level
        assert level.name == "obstacles"
        assert task.last_rows is not None
        pairs = task.last_rows.pairs
        spheres, cells, rows, lower = reference_obstacle_rows(controller, mode, state)
        np.testing.assert_array_equal(pairs.sphere_index, spheres)
        np.testing.assert_array_equal(pairs.obstacle_index, cells)
        assert level.m == len(spheres)
        if level.m:
            with_pairs += 1
            np.testing.assert_allclose(level.A, rows, rtol=0.0, atol=TOLERANCE)
            np.testing.assert_allclose(level.lower, lower, rtol=0.0, atol=TOLERANCE)
            assert np.all(level.upper == np.inf)
    assert with_pairs >= 30, "too few states near the panel to test anything"


_DUMP_SCRIPT = """
import json, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_compile_kernels import bop_controller, random_configurations
out = []
for model in ("spheres", "boxes"):
    controller = bop_controller(model)
    for mode in (1, 2):
        controller.set_mode(mode)
        for q in random_configurations(controller, 12, seed=10 + mode):
            compiled = controller.stack.compile(controller.robot.state(q))
            out.append([[lv.name, lv.A.tolist(), lv.lower.tolist(), lv.upper.tolist()]
                        for lv in compiled.levels])
print(json.dumps(out))
"""


def _compiled_levels(disable_jit: bool) -> list:  # type: ignore[type-arg]
    environment = dict(os.environ)
    environment["NUMBA_DISABLE_JIT"] = "1" if disable_jit else "0"
    script = _DUMP_SCRIPT.format(tests=str(Path(__file__).parent))
    done = subprocess.run(
        [sys.executable, "-c", script],
        env=environment,
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def test_kernels_agree_with_their_python_source() -> None:
    """The compile with the kernels compiled and as plain Python (NUMBA_DISABLE_JIT=1)."""
    compiled = _compiled_levels(disable_jit=False)
    reference = _compiled_levels(disable_jit=True)
    assert len(compiled) == len(reference) == 48
    obstacle_rows = 0
    for levels, expected in zip(compiled, reference, strict=True):
        assert [level[0] for level in levels] == [level[0] for level in expected]
        for (name, A, lower, upper), (_, A_ref, lower_ref, upper_ref) in zip(
            levels, expected, strict=True
        ):
            A, A_ref = np.array(A).reshape(-1, 8), np.array(A_ref).reshape(-1, 8)
            assert A.shape == A_ref.shape, name
            np.testing.assert_allclose(A, A_ref, rtol=0.0, atol=TOLERANCE)
            np.testing.assert_allclose(lower, lower_ref, rtol=0.0, atol=TOLERANCE)
            np.testing.assert_allclose(upper, upper_ref, rtol=0.0, atol=TOLERANCE)
            if name == "obstacles":
                obstacle_rows += A.shape[0]
    assert obstacle_rows > 20


def test_kernel_arrays_take_the_levels_fast_path() -> None:
    """Arrays made by a kernel (numba's float64 dtype object is equal to numpy's, not the same
    object) are accepted by the level's one-pass check, not sent to the validating
    constructor (which the control step would then pay for every tick)."""
    from tpqp.levels import Level
    from tpqp.tasks.damper_kernels import damper_bounds

    value = np.array([0.0, 0.95, -0.95])
    rows, lower, upper = damper_bounds(value, np.full(3, -1.0), np.full(3, 1.0), 0.1, 2.0)
    np.testing.assert_array_equal(rows, [1, 2])
    level = Level.try_finite_rows(np.eye(3)[rows], lower, upper, "limits", fresh=True)
    assert level is not None
    np.testing.assert_array_equal(level.lower, 2.0 * (np.array([-1.0, -1.0]) - value[rows]))
    np.testing.assert_array_equal(level.upper, 2.0 * (np.array([1.0, 1.0]) - value[rows]))
