"""The control step's bookkeeping after the solve (tpqp.step_kernels) against numpy references.

:meth:`Controller.step` keys the active obstacle and joint-limit rows and scales the command
into the velocity box with compiled kernels. These tests hold them to

* the numpy expressions they replace (``row_keys``, ``np.unique``, ``np.max(|dq| / v_max)``),
  bit for bit, on random inputs and on the steps of the ``bop`` controller at random states of
  both modes;
* their own source run as plain Python (the dispatcher's ``py_func``, what
  ``NUMBA_DISABLE_JIT=1`` runs).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_compile_kernels import bop_controller, random_configurations

from tpqp.activity import KIND_JOINT_LIMIT, KIND_OBSTACLE, row_keys
from tpqp.controller import Controller, StepOutput
from tpqp.errors import TpqpError
from tpqp.jit import JIT_DISABLED
from tpqp.step_kernels import (
    joint_limit_keys,
    obstacle_keys,
    unique_keys,
    unique_keys_of_two,
    velocity_ratio,
)
from tpqp.tasks import JointLimits, ObstacleAvoidance


def _python(kernel: object) -> object:
    """The plain-Python source of a kernel (the kernel itself when the JIT is off)."""
    return kernel if JIT_DISABLED else kernel.py_func  # type: ignore[attr-defined]


def reference_keys(controller: Controller, output: StepOutput) -> np.ndarray:
    """The active row keys of ``output``, computed in numpy as :func:`row_keys` defines them."""
    compiled, result = output.compiled, output.result
    reports = [report for report in result.levels]
    nonempty = [index for index, level in enumerate(compiled.levels) if level.m]
    parts = []
    for position, index in enumerate(nonempty[: len(reports)]):
        level = compiled.levels[index]
        active = np.asarray(reports[position].active, dtype=bool)
        for task_rows in compiled.rows[index]:
            task = controller.stack.tasks[task_rows.task]
            rows = slice(task_rows.start, task_rows.stop)
            on = active[rows]
            if not on.any():
                continue
            if isinstance(task, ObstacleAvoidance):
                assert task.last_rows is not None
                pairs = task.last_rows.pairs
                mode = int(task.name[-1])
                sphere = np.asarray(pairs.sphere_index)[on]
                parts.append(row_keys(KIND_OBSTACLE, mode, sphere, pairs.obstacle_index[on]))
            elif isinstance(task, JointLimits):
                value = level.A[rows] @ result.dq
                upper = np.abs(value - level.upper[rows]) < np.abs(value - level.lower[rows])
                dof = np.argmax(level.A[rows] != 0.0, axis=1)
                parts.append(row_keys(KIND_JOINT_LIMIT, 0, dof[on], upper[on].astype(int)))
    return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)


@pytest.mark.parametrize("mode", [1, 2])
def test_step_keys_and_spheres_equal_the_numpy_reference(mode: int) -> None:
    controller = bop_controller()
    controller.set_mode(mode)
    robot = controller.robot
    limit = controller.settings.velocity_scale * np.asarray(robot.velocity_limit)
    with_keys = 0
    for q in random_configurations(controller, 60, seed=20 + mode):
        output = controller.step(robot.state(q))
        expected = reference_keys(controller, output)
        assert output.active_rows.dtype == np.int64
        np.testing.assert_array_equal(output.active_rows, expected)
        np.testing.assert_array_equal(
            controller.active_row_keys(output.compiled, output.result), expected
        )
        with_keys += bool(expected.size)
        # the spheres with an active obstacle row
        spheres = np.zeros(len(controller.modes[mode].spheres.radii), dtype=bool)
        task = controller.obstacle_tasks[mode]
        level = output.compiled.levels[1]
        if level.m:
            position = [lv.m > 0 for lv in output.compiled.levels][:2].count(True) - 1
            on = np.asarray(output.result.levels[position].active)
            assert task.last_rows is not None
            spheres[np.asarray(task.last_rows.pairs.sphere_index)[on]] = True
        np.testing.assert_array_equal(output.sphere_active, spheres)
        # the command: zeros when not finite, scaled uniformly into the box
        ratio = float(np.max(np.abs(output.result.dq) / limit))
        command = output.result.dq / ratio if ratio > 1.0 else output.result.dq
        assert output.dq.tobytes() == command.tobytes()
    assert with_keys >= 10, "too few states with active rows to test anything"


def test_velocity_ratio_equals_numpy() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(1, 12))
        command = rng.normal(size=n) * rng.choice([0.1, 1.0, 10.0])
        limit = rng.uniform(0.1, 2.0, size=n)
        expected = float(np.max(np.abs(command) / limit))
        assert velocity_ratio(command, limit) == expected
        assert _python(velocity_ratio)(command, limit) == expected  # type: ignore[operator]
    for bad in (np.nan, np.inf, -np.inf):
        command = np.array([0.5, bad, 0.1])
        assert velocity_ratio(command, np.ones(3)) == -1.0
        assert _python(velocity_ratio)(command, np.ones(3)) == -1.0  # type: ignore[operator]


def test_obstacle_and_joint_limit_keys_equal_row_keys() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        count = int(rng.integers(0, 30))
        start = int(rng.integers(0, 5))
        active = rng.random(start + count + 3) < 0.4
        sphere = rng.integers(0, 20, size=count)
        cell = rng.integers(0, 100000, size=count)
        on = active[start : start + count]
        expected = row_keys(KIND_OBSTACLE, 2, sphere[on], cell[on])
        touched = np.zeros(20, dtype=bool)
        touched[sphere[on]] = True
        for function in (obstacle_keys, _python(obstacle_keys)):
            keys, spheres, in_range = function(  # type: ignore[operator]
                active, start, start + count, KIND_OBSTACLE, 2, sphere, cell, 20
            )
            assert in_range
            np.testing.assert_array_equal(keys, expected)
            np.testing.assert_array_equal(spheres, touched)
        # joint-limit rows: selectors of random dofs, bounds around dq
        nv = 8
        dof = rng.integers(0, nv, size=count)
        A = np.zeros((start + count + 3, nv))
        A[start + np.arange(count), dof] = 1.0
        dq = rng.normal(size=nv)
        lower = dq[np.argmax(A != 0.0, axis=1)] - rng.uniform(0.0, 1.0, size=A.shape[0])
        upper = np.where(
            rng.random(A.shape[0]) < 0.2, np.inf, lower + rng.uniform(0, 2, A.shape[0])
        )
        rows = slice(start, start + count)
        value = A[rows] @ dq
        side = np.abs(value - upper[rows]) < np.abs(value - lower[rows])
        expected = row_keys(KIND_JOINT_LIMIT, 0, dof[on], side[on].astype(int))
        for function in (joint_limit_keys, _python(joint_limit_keys)):
            keys = function(  # type: ignore[operator]
                active, start, start + count, KIND_JOINT_LIMIT, A, lower, upper, dq
            )
            np.testing.assert_array_equal(keys, expected)


def test_obstacle_keys_out_of_range_fall_back_to_the_named_error() -> None:
    active = np.ones(2, dtype=bool)
    cell = np.array([3, 1 << 32])
    _, _, in_range = obstacle_keys(active, 0, 2, KIND_OBSTACLE, 1, np.array([0, 1]), cell, 4)
    assert not in_range
    with pytest.raises(TpqpError, match="field b out of range"):
        row_keys(KIND_OBSTACLE, 1, np.array([0, 1]), cell)


def test_unique_keys_equal_np_unique() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        first = rng.integers(0, 50, size=int(rng.integers(0, 20))).astype(np.int64)
        second = rng.integers(0, 50, size=int(rng.integers(0, 20))).astype(np.int64)
        for function in (unique_keys, _python(unique_keys)):
            np.testing.assert_array_equal(function(first), np.unique(first))  # type: ignore[operator]
        for function in (unique_keys_of_two, _python(unique_keys_of_two)):
            np.testing.assert_array_equal(
                function(first, second),  # type: ignore[operator]
                np.unique(np.concatenate([first, second])),
            )
