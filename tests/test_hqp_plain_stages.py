"""The HQP's first stages in one compiled call (:func:`tpqp.solvers.hqp.kernels.plain_cascade`)
against the Python cascade, bit for bit.

The kernel solves the leading stages that need no active set (set-based levels met at ``dq``,
equality levels whose least-squares step keeps the held rows) and hands the rest to the Python
cascade. With the kernel replaced by one that solves nothing, the Python cascade solves every
stage: both must give the same bits, statuses, iterations and stage counts on random stacks in
sequence (warm guesses included), with and without damping, and the kernel must have solved
stages (else the comparison proves nothing).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fuzz_stacks import stack_from_seed
from test_hqp_shortcuts import binding_stack
from test_hqp_warm_start import drifting_stacks

from tpqp.levels import Level
from tpqp.solvers import HQPSolver
from tpqp.solvers.hqp import kernels

N = 8
INF = np.inf


def _nothing_solved(A: np.ndarray, *_: Any) -> tuple[Any, ...]:
    """What the kernel returns when it solves no stage: the Python cascade does them all."""
    n = A.shape[1]
    return np.zeros(n), np.eye(n), 0, 0, 0, False


def control_stacks(seed: int) -> Iterator[list[Level]]:
    """Stacks like a control step's: a joint box, a pose and a posture task (the posture
    exhausting the null space or not), sometimes an empty level, a free row or a box the
    tasks push against."""
    rng = np.random.default_rng(seed)
    for step in range(12):
        bound = rng.uniform(0.5, 2.0, N) * (0.05 if step % 4 == 3 else 1.0)
        lower, upper = -bound, bound.copy()
        if step % 5 == 2:
            lower[0], upper[0] = -INF, INF  # a free row: neither held nor solved
        stack = [Level(np.eye(N), lower, upper, name="limits")]
        if step % 3 == 1:
            stack.append(Level.empty(N, "obstacles"))
        pose = rng.standard_normal((6, N))
        stack.append(Level.equality(pose, 0.1 * rng.standard_normal(6), "pose"))
        posture = 2 if step % 2 else 4
        A = rng.standard_normal((posture, N))
        stack.append(Level.equality(A, 0.1 * rng.standard_normal(posture), "posture"))
        yield stack


def _sequence(damping: float) -> list[list[Level]]:
    stacks: list[list[Level]] = []
    for seed in range(6):
        stacks.extend(control_stacks(seed))
        stacks.append(binding_stack(seed, rank_deficient=seed % 2 == 1))
        stacks.extend(drifting_stacks(seed, 6))
    stacks.extend(stack_from_seed(seed).levels for seed in range(120))
    return stacks


def _solve_all(stacks: list[list[Level]], damping: float) -> tuple[list[Any], dict[str, int]]:
    solver = HQPSolver(damping=damping)
    rows = []
    for levels in stacks:
        result = solver.solve(levels)
        rows.append((result.status, result.dq, result.iterations, result.message, result.fallbacks))
    return rows, dict(solver.stage_counts)


@pytest.mark.parametrize("damping", [0.0, 0.1])
def test_the_compiled_stages_give_the_python_cascades_bits(
    damping: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    stacks = _sequence(damping)
    solved: list[int] = []
    kernel = kernels.plain_cascade

    def counting(*args: Any) -> Any:
        outcome = kernel(*args)
        solved.append(outcome[4])
        return outcome

    monkeypatch.setattr(kernels, "plain_cascade", counting)
    compiled = _solve_all(stacks, damping)
    monkeypatch.setattr(kernels, "plain_cascade", _nothing_solved)
    python = _solve_all(stacks, damping)
    assert compiled[1] == python[1]
    for index, (one, other) in enumerate(zip(compiled[0], python[0], strict=True)):
        assert one[0] == other[0] and one[2:] == other[2:], index
        if one[4]:  # a ProxQP answer taken unpolished (a fallback): bits of the memory layout
            np.testing.assert_allclose(one[1], other[1], rtol=0.0, atol=1e-6, err_msg=str(index))
        else:
            assert one[1].tobytes() == other[1].tobytes(), index
    # the kernel did solve stages: every one of most control stacks
    assert sum(count >= 3 for count in solved) >= 40, solved


def test_rows_in_another_layout_take_the_python_cascade(monkeypatch: pytest.MonkeyPatch) -> None:
    levels = next(control_stacks(0))
    pose = levels[1]
    fortran = Level(np.asfortranarray(pose.A), pose.lower, pose.upper, name=pose.name)
    if not fortran.A.flags.c_contiguous:  # (a level may copy its rows to C order)
        calls: list[int] = []
        monkeypatch.setattr(kernels, "plain_cascade", lambda *args: calls.append(1))
        result = HQPSolver().solve([levels[0], fortran, levels[2]])
        assert result.success and not calls


def test_a_small_budget_stops_the_compiled_stages_too() -> None:
    levels = next(control_stacks(1))
    full = HQPSolver().solve(levels)
    assert full.success and full.iterations == 3
    small = HQPSolver(iteration_budget=2).solve(levels)
    assert small.status == "budget_exhausted" and small.iterations == 2
    assert "iteration budget of 2" in small.message
