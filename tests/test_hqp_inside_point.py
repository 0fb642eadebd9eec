"""The HQP's least-norm inside point of a set-based stage, by DAQP and certified in closed form.

A set-based level without damping whose rows do not all hold at ``dq`` has objective 0 at any
point inside every row, held and own; the closed form looks for the least-norm such point by
active-set guesses. When they fail, DAQP solves ``min ||y||^2`` over those rows and the closed
form certifies its active set (:meth:`tpqp.solvers.hqp.shortcut.ClosedForm.polish_inside`)
before the stage's QP with slacks would be solved; the certified active set is the stage's warm
guess at the next solve. Properties: the path is taken on obstacle-like levels (many rows on a
few sphere Jacobians); the answers are those of the cascade without it (1e-9, same statuses);
warm answers over drifting stacks equal cold ones; the compiled and the plain-Python paths agree.
"""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np
import pytest
from jit_subprocess import run_script

from tpqp.levels import Level
from tpqp.solvers import HQPSolver

N_DOF = 8


def obstacle_stack(seed: int, step: int = 0, rate: float = 0.0) -> list[Level]:
    """A one-row box, 20 obstacle rows on 5 random sphere Jacobians (rank-deficient groups,
    bounds between a little approach and a little retreat), a 6-row pose task and a posture,
    its rows moved by ``rate * step`` (a control loop's consecutive stacks)."""
    rng = np.random.default_rng(seed)
    move = np.random.default_rng(seed + 10_000).standard_normal((5, 3, N_DOF))
    jacobians = rng.standard_normal((5, 3, N_DOF)) + rate * step * move
    sphere = rng.integers(0, 5, 20)
    normal = rng.standard_normal((20, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    A = np.einsum("pi,piv->pv", normal, jacobians[sphere])
    lower = rng.uniform(-0.005, 0.01, 20) * np.linalg.norm(A, axis=1)
    pose = rng.standard_normal((6, N_DOF))
    return [
        Level(np.eye(N_DOF)[:1], np.array([-0.01]), np.array([1.0]), name="box"),
        Level(A, lower, np.full(20, np.inf), name="obstacles"),
        Level.equality(pose, 0.05 * rng.standard_normal(6), name="pose"),
        Level.equality(np.eye(N_DOF)[4:], 0.01 * rng.standard_normal(4), name="posture"),
    ]


def drifting(seed: int, steps: int = 12) -> Iterator[list[Level]]:
    for step in range(steps):
        yield obstacle_stack(seed, step, rate=2e-3)


class _WithoutInsidePoint(HQPSolver):
    """The cascade as it was without the DAQP inside point (the stage QP with slacks)."""

    def _inside_point(self, search: object, budget: object) -> None:
        return None


@pytest.mark.parametrize("seed", range(60))
def test_the_inside_point_gives_the_answer_of_the_cascade_without_it(seed: int) -> None:
    """The same answers to the stage QP's accuracy: the QP with slacks leaves the obstacle
    rows by up to 8e-11 (DAQP's primal tolerance is 1e-9), which the stages below carry on
    (measured: 2.3e-9 in a ``dq`` of norm 2, 1.1e-8 in a pose residual of 5.1); the certified
    point is inside them to rounding."""
    levels = obstacle_stack(seed)
    result = HQPSolver().solve(levels)
    reference = _WithoutInsidePoint().solve(levels)
    assert result.status == reference.status
    np.testing.assert_allclose(result.dq, reference.dq, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(result.residuals, reference.residuals, rtol=1e-8, atol=1e-9)
    assert result.residuals[1] <= reference.residuals[1] + 1e-12


def test_the_inside_point_replaces_stage_qps() -> None:
    """On these stacks the path is taken (a polished QP stage each), cold."""
    solver = HQPSolver()
    for seed in range(60):
        solver.reset()
        solver.solve(obstacle_stack(seed))
    # measured: 7 of the 60 stacks
    assert solver.stage_counts["polished"] >= 5


def test_warm_inside_points_equal_cold_answers() -> None:
    """The certified active set is the next solve's warm guess of the stage: over drifting
    stacks warm inside points are taken, with the answers (and statuses) of cold solves."""
    warm = HQPSolver()
    taken = 0
    for seed in (1, 11, 18, 20, 44):
        for step, levels in enumerate(drifting(seed)):
            cold = HQPSolver().solve(levels)
            before = warm.stage_counts["warm"]
            result = warm.solve(levels)
            taken += warm.stage_counts["warm"] - before
            assert result.status == cold.status, (seed, step)
            np.testing.assert_allclose(result.dq, cold.dq, rtol=0.0, atol=1e-9)
    assert taken > 20


SCRIPT = """
import json, sys
sys.path.insert(0, {tests!r})
from test_hqp_inside_point import drifting, obstacle_stack
from tpqp.jit import JIT_DISABLED
from tpqp.solvers import HQPSolver
solver = HQPSolver()
rows = []
for seed in range(24):
    for levels in [obstacle_stack(seed), *drifting(seed, 4)]:
        result = solver.solve(levels)
        rows.append([result.status, result.dq.tolist()])
print(json.dumps({{"jit_disabled": JIT_DISABLED, "rows": rows, "counts": solver.stage_counts}}))
"""


def _run(disable_jit: bool) -> dict[str, object]:
    result: dict[str, object] = json.loads(run_script(SCRIPT, disable_jit))
    return result


def test_the_compiled_inside_points_agree_with_the_python_reference() -> None:
    compiled, reference = _run(False), _run(True)
    assert compiled["jit_disabled"] is False and reference["jit_disabled"] is True
    assert compiled["counts"] == reference["counts"]
    assert isinstance(compiled["counts"], dict) and compiled["counts"]["polished"] > 0
    rows, reference_rows = compiled["rows"], reference["rows"]
    assert isinstance(rows, list) and isinstance(reference_rows, list)
    for (status, dq), (reference_status, reference_dq) in zip(rows, reference_rows, strict=True):
        assert status == reference_status
        np.testing.assert_allclose(dq, reference_dq, rtol=0.0, atol=1e-9)
