"""HQP closed-form stages (KKT-certified active-set guesses) against the pure QP cascade.

``HQPSolver(closed_form=True)`` (the default) solves a stage without a QP when a guessed
active set gives a certified KKT point; ``closed_form=False`` solves every stage with the QP
backends (DAQP, then ProxQP).
Both must give the same answer on random hierarchies whose inequalities bind (with and without
damping, with rank-deficient rows), and agree with an independent qpsolvers backend. The
counters in ``stage_counts`` show that the shortcuts do run on binding stages.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_solvers_inequality import N_DOF, random_set_level

from tpqp.levels import Level
from tpqp.solvers import HQPSolver

INF = np.inf


def binding_stack(seed: int, rank_deficient: bool = False) -> list[Level]:
    """A box and random set rows that the equality tasks below push against.

    Tasks pull ``dq`` far out of the box (targets ~3x its size), so rows of the box and of the
    set levels end up on their bounds; some set levels are violated at ``dq = 0`` (their
    centre is away from 0) and some cannot be met. ``rank_deficient`` repeats rows (with other
    bounds) inside a set level and builds low-rank task rows.
    """
    rng = np.random.default_rng(seed)
    bound = rng.uniform(0.2, 1.0, N_DOF)
    levels = [Level(np.eye(N_DOF), -bound, bound, name="box")]
    for index in range(int(rng.integers(2, 5))):
        m = int(rng.integers(1, 7))
        if rng.random() < 0.4:
            center = 0.5 * rng.standard_normal(N_DOF) if rng.random() < 0.7 else None
            level = random_set_level(rng, m, N_DOF, center=center, name=f"set{index}")
            if rank_deficient and m > 1:
                A = level.A.copy()
                A[-1] = A[0]  # the same row twice, other bounds
                level = Level(A, level.lower, level.upper, name=level.name)
            levels.append(level)
        else:
            if rank_deficient and m > 1:
                rank = int(rng.integers(1, m))
                A = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, N_DOF))
            else:
                A = rng.standard_normal((m, N_DOF))
            target = 3.0 * rng.standard_normal(m) * np.linalg.norm(A, axis=1)
            levels.append(Level.equality(A, target, name=f"eq{index}"))
    return levels


def assert_same(first: np.ndarray, second: np.ndarray, label: str) -> None:
    scale = max(1.0, float(np.linalg.norm(second)))
    np.testing.assert_allclose(first, second, atol=1e-6 * scale, err_msg=label)


@pytest.mark.parametrize("rank_deficient", [False, True])
@pytest.mark.parametrize("damping", [0.0, 0.1])
@pytest.mark.parametrize("seed", range(60))
def test_shortcuts_equal_the_qp_cascade(seed: int, damping: float, rank_deficient: bool) -> None:
    levels = binding_stack(seed, rank_deficient)
    fast = HQPSolver(damping=damping).solve(levels)
    pure = HQPSolver(damping=damping, closed_form=False).solve(levels)
    reference = HQPSolver(backend="daqp", damping=damping).solve(levels)
    for result in (fast, pure, reference):
        assert result.success, result.message
    assert_same(fast.dq, pure.dq, "closed form vs ProxQP cascade")
    assert_same(fast.dq, reference.dq, "closed form vs daqp cascade")
    np.testing.assert_allclose(fast.residuals, pure.residuals, atol=1e-6)


@pytest.mark.parametrize("damping", [0.0, 0.1])
def test_shortcuts_equal_the_qp_cascade_with_a_shared_solver(damping: float) -> None:
    """A solver shared over many stacks gives the answers of the pure QP cascade."""
    shared = HQPSolver(damping=damping)
    for seed in [*range(40), *range(20)]:
        levels = binding_stack(1000 + seed, rank_deficient=seed % 3 == 0)
        pure = HQPSolver(damping=damping, closed_form=False).solve(levels)
        result = shared.solve(levels)
        assert result.success and pure.success
        assert_same(result.dq, pure.dq, f"seed {seed}")
    assert shared.stage_counts["active_set"] > 0


def test_mixed_stacks_agree_with_shortcuts_off() -> None:
    from test_solvers_inequality import random_mixed_stack

    for seed in range(80):
        levels = random_mixed_stack(seed)
        fast = HQPSolver().solve(levels)
        pure = HQPSolver(closed_form=False).solve(levels)
        assert fast.success and pure.success
        assert_same(fast.dq, pure.dq, f"seed {seed}")


def box_and_task(seed: int) -> list[Level]:
    rng = np.random.default_rng(seed)
    bound = np.full(N_DOF, 0.3)
    box = Level(np.eye(N_DOF), -bound, bound, name="box")
    task = Level.equality(rng.standard_normal((6, N_DOF)), 2.0 * rng.standard_normal(6), "ee")
    return [box, task]


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_binding_box_is_solved_in_closed_form(seed: int) -> None:
    """A 6-D task that leaves the box: 4-7 box rows on their bounds, certified without a QP."""
    levels = box_and_task(seed)
    solver = HQPSolver()
    result = solver.solve(levels)
    assert result.success
    assert result.levels[0].active.sum() >= 4  # the box binds
    assert solver.stage_counts["qp"] == 0
    assert solver.stage_counts["active_set"] == 1
    pure = HQPSolver(closed_form=False)
    expected = pure.solve(levels)
    assert pure.stage_counts["closed_form"] == 0 and pure.stage_counts["qp"] >= 1
    assert_same(result.dq, expected.dq, "box")


@pytest.mark.parametrize("seed", [1, 2, 7])
def test_a_second_solve_repeats_the_first_bit_for_bit(seed: int) -> None:
    """After ``reset()`` nothing is remembered from earlier solves (warm starts): the same
    stages are taken the same way and give the same bits (what a run needs to be reproducible
    whatever its solver solved before)."""
    levels = box_and_task(seed)
    solver = HQPSolver()
    first = solver.solve(levels)
    counts = dict(solver.stage_counts)
    solver.solve(binding_stack(seed))  # something else in between
    solver.reset()
    between = dict(solver.stage_counts)
    second = solver.solve(levels)
    for key, value in solver.stage_counts.items():
        assert value - between[key] == counts[key], key
    assert second.dq.tobytes() == first.dq.tobytes()
    assert second.iterations == first.iterations


def test_qp_answers_are_polished_in_closed_form() -> None:
    """A stage the guesses cannot certify goes to DAQP (bit-reproducible); when DAQP breaks
    down and ProxQP answers, its active set is certified in closed form, so the answer does not
    carry ProxQP's last bits."""
    from tpqp.solvers.backends import QPOutcome
    from tpqp.solvers.backends import daqp as daqp_backend

    def broken(problem, settings):  # type: ignore[no-untyped-def]
        n_var, n_in = problem.H.shape[0], problem.C.shape[0]
        return QPOutcome(np.zeros(n_var), np.zeros(n_in), 1, False, "exitflag -4")

    polished = fallbacks = 0
    original = daqp_backend.solve
    daqp_backend.solve = broken
    try:
        for seed in range(40):
            levels = binding_stack(2000 + seed)
            solver = HQPSolver()
            result = solver.solve(levels)
            assert result.success, result.message
            polished += solver.stage_counts["polished"]
            fallbacks += len(result.fallbacks)
            assert all("solved by proxsuite" in entry for entry in result.fallbacks)
            assert solver.stage_counts["polished"] <= solver.stage_counts["qp"]
            expected = HQPSolver(closed_form=False).solve(levels)
            assert_same(result.dq, expected.dq, f"seed {seed}")
    finally:
        daqp_backend.solve = original
    assert polished > 0 and fallbacks > 0


def test_violated_feasible_set_level_is_solved_in_closed_form() -> None:
    """Set rows violated at dq = 0 that a point can all meet: a feasible point, no QP."""
    rng = np.random.default_rng(3)
    A = rng.standard_normal((4, N_DOF))
    lower = A @ (0.5 * rng.standard_normal(N_DOF)) - 0.1
    sets = Level(A, lower, np.full(4, INF), name="sets")
    assert (lower > 0.0).any()  # violated at 0
    task = Level.equality(np.eye(N_DOF), rng.standard_normal(N_DOF), name="posture")
    solver = HQPSolver()
    result = solver.solve([sets, task])
    assert solver.stage_counts["qp"] == 0
    assert result.levels[0].residual <= 1e-8
    assert_same(result.dq, HQPSolver(closed_form=False).solve([sets, task]).dq, "sets")


def test_qpsolvers_backends_never_take_shortcuts() -> None:
    solver = HQPSolver(backend="daqp")
    solver.solve(binding_stack(5))
    assert solver.stage_counts["closed_form"] == 0
