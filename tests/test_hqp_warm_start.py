"""HQP warm starts across control cycles: the previous solve's active sets, tried first.

From one 10 Hz step to the next the active set rarely changes; the HQP's closed form tries the
active set that the previous ``solve()`` certified (or that DAQP reported) for a level first,
and takes it only when it is certified again. Properties: on slowly drifting stacks the warm
answers equal cold ones (a fresh solver per stack) to 1e-9 with the same status, and warm
guesses do replace guesses and QPs; the same sequence of solves gives the same bits (in any
process); ``reset()`` forgets the history (then the bits of a fresh solver); a run starts its
solver cold.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_hqp_shortcuts import binding_stack

from tpqp.levels import Level
from tpqp.solvers import HQPSolver, RecursiveSolver


def drifting_stacks(seed: int, steps: int = 30, rate: float = 2e-3) -> Iterator[list[Level]]:
    """``binding_stack(seed)`` with its rows and bounds moved a little further at each step
    (a control loop's consecutive stacks: the same rows, slowly changing)."""
    base = binding_stack(seed)
    rng = np.random.default_rng(seed + 10_000)
    moves = [(rng.standard_normal(level.A.shape), rng.standard_normal(level.m)) for level in base]
    for step in range(steps):
        stack = []
        for level, (dA, db) in zip(base, moves, strict=True):
            shift = rate * step * db
            stack.append(
                Level(
                    level.A + rate * step * dA,
                    level.lower + shift,
                    level.upper + shift,
                    name=level.name,
                )
            )
        yield stack


@pytest.mark.parametrize("damping", [0.0, 0.1])
@pytest.mark.parametrize("seed", range(12))
def test_warm_answers_equal_cold_ones_on_drifting_stacks(seed: int, damping: float) -> None:
    warm = HQPSolver(damping=damping)
    for step, levels in enumerate(drifting_stacks(seed)):
        cold = HQPSolver(damping=damping).solve(levels)
        result = warm.solve(levels)
        assert result.status == cold.status, step
        np.testing.assert_allclose(result.dq, cold.dq, rtol=0.0, atol=1e-9, err_msg=str(step))
        np.testing.assert_allclose(result.residuals, cold.residuals, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("damping", [0.0, 0.1])
def test_warm_guesses_replace_cold_guesses_and_qps(damping: float) -> None:
    """Over drifting stacks warm guesses are taken, and the warm solver spends fewer
    iterations (closed-form guesses and QP iterations) than cold solves of the same stacks."""
    warm = HQPSolver(damping=damping)
    cold = HQPSolver(damping=damping)
    warm_iterations = cold_iterations = 0
    for seed in range(12):
        for levels in drifting_stacks(seed):
            cold.reset()
            cold_iterations += cold.solve(levels).iterations
            warm_iterations += warm.solve(levels).iterations
    # measured: 339 / 392 warm stages, iterations 1337 / 4020 and 908 / 3360, QP stages
    # 28 / 136 and 4 / 103 (damping 0 / 0.1)
    assert cold.stage_counts["warm"] == 0
    assert warm.stage_counts["warm"] > 200
    assert warm_iterations < 0.5 * cold_iterations
    assert warm.stage_counts["qp"] < 0.5 * cold.stage_counts["qp"]


def test_the_same_sequence_gives_the_same_bits() -> None:
    first, second = HQPSolver(), HQPSolver()
    for seed in (0, 3):
        for levels in drifting_stacks(seed):
            assert first.solve(levels).dq.tobytes() == second.solve(levels).dq.tobytes()
    assert first.stage_counts == second.stage_counts


def test_reset_forgets_the_history() -> None:
    """After ``reset()`` a solver gives the bits (and takes the stages) of a fresh one."""
    stacks = list(drifting_stacks(5))
    solver = HQPSolver()
    for levels in stacks[:-1]:
        solver.solve(levels)
    assert solver.stage_counts["warm"] > 0
    before = dict(solver.stage_counts)
    solver.reset()
    result = solver.solve(stacks[-1])
    fresh_solver = HQPSolver()
    fresh = fresh_solver.solve(stacks[-1])
    assert result.dq.tobytes() == fresh.dq.tobytes()
    assert result.iterations == fresh.iterations
    assert {key: solver.stage_counts[key] - before[key] for key in before} == (
        fresh_solver.stage_counts
    )


def test_a_level_with_other_rows_gets_no_warm_guess() -> None:
    """A remembered active set is only tried on a level with the same rows (and held rows of
    the same layout): one more row in every level, and no warm guess is taken."""
    stacks = list(drifting_stacks(2, steps=2))
    solver = HQPSolver()
    solver.solve(stacks[0])
    grown = [
        Level(
            np.vstack((level.A, level.A[:1])),
            np.append(level.lower, level.lower[0]),
            np.append(level.upper, level.upper[0]),
            name=level.name,
        )
        for level in stacks[1]
    ]
    warm_before = solver.stage_counts["warm"]
    result = solver.solve(grown)
    assert solver.stage_counts["warm"] == warm_before
    assert result.dq.tobytes() == HQPSolver().solve(grown).dq.tobytes()


def test_the_recursion_reset_is_a_no_op() -> None:
    levels = next(drifting_stacks(1))
    solver = RecursiveSolver()
    first = solver.solve(levels)
    solver.reset()
    assert solver.solve(levels).dq.tobytes() == first.dq.tobytes()


class _StartedError(Exception):
    pass


class _RecordingSolver(HQPSolver):
    def reset(self) -> None:
        raise _StartedError


def test_a_run_starts_its_solvers_cold() -> None:
    """``simulate`` resets the solver (and the compared one) before the first step, so a
    solver shared by runs carries no history from one into the other."""
    from tpqp.simulation.run import simulate

    with pytest.raises(_StartedError):
        simulate("bop", solver=_RecordingSolver())
    with pytest.raises(_StartedError):
        simulate("bop", solver="hqp", compare=_RecordingSolver())


SEQUENCE = """
import sys
sys.path.insert(0, {tests!r})
from test_hqp_warm_start import drifting_stacks
from tpqp.solvers import HQPSolver
solver = HQPSolver()
for seed in range(4):
    for levels in drifting_stacks(seed, 10):
        print(solver.solve(levels).dq.tobytes().hex())
print(solver.stage_counts["warm"])
"""


def test_a_warm_sequence_gives_the_same_bits_in_any_process() -> None:
    """Two processes (other hash seeds) solve the same drifting sequence with one solver each:
    the same warm guesses are taken and every ``dq`` has the same bits."""
    tests = Path(__file__).resolve().parent
    outputs = []
    for hash_seed in ("0", "4321"):
        env = dict(os.environ)
        env["PYTHONHASHSEED"] = hash_seed
        env["PYTHONPATH"] = os.pathsep.join([str(tests.parent / "src"), env.get("PYTHONPATH", "")])
        completed = subprocess.run(
            [sys.executable, "-c", SEQUENCE.format(tests=str(tests))],
            env=env,
            capture_output=True,
            text=True,
            check=True,
            timeout=300,
        )
        outputs.append(completed.stdout.split())
    assert outputs[0] == outputs[1]
    assert len(outputs[0]) == 41 and int(outputs[0][-1]) > 0


@pytest.mark.parametrize("damping", [0.0, 0.1])
def test_warm_guesses_are_tried_once_the_allowance_is_spent(
    damping: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A warm guess is outside the allowance of closed-form guesses: with no allowance at all
    (every cold stage goes to the QP), the active sets DAQP reported are still tried on the
    next solve and taken when certified, with the answers of cold solves."""
    from tpqp.solvers.hqp import shortcut

    monkeypatch.setattr(shortcut, "SOLVE_GUESSES", 0)
    warm = HQPSolver(damping=damping)
    for seed in range(4):
        for step, levels in enumerate(drifting_stacks(seed)):
            cold = HQPSolver(damping=damping).solve(levels)
            result = warm.solve(levels)
            assert result.status == cold.status, step
            np.testing.assert_allclose(result.dq, cold.dq, rtol=0.0, atol=1e-9, err_msg=str(step))
    assert warm.stage_counts["warm"] > 20


def test_an_equality_stage_with_held_rows_on_a_bound_tries_its_warm_guess_first(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """When the previous solve put held rows on a bound in an equality stage, its warm guess is
    tried before the least-squares step (which frees every held row): certified warm stages
    then spend no least-squares step, and the answers are those of cold solves."""
    from tpqp.solvers.hqp import guess_kernels, kernels, shortcut

    calls = [0]
    step = kernels.least_squares_step
    certify_stage = guess_kernels.certify_stage

    def counted(*args: object) -> object:
        calls[0] += 1
        return step(*args)

    level_guesses = guess_kernels.level_guesses

    # the compiled guesses: an equality stage's first solve is its least-squares step
    def counted_stage(*args: Any) -> Any:
        outcome = certify_stage(*args)
        calls[0] += bool(args[16] and outcome[6] >= 1)  # (argument 16: an equality stage)
        return outcome

    def counted_level(*args: Any) -> Any:
        outcome = level_guesses(*args)
        calls[0] += bool(args[2].shape[0] == 0 and outcome[6] >= 1)  # (no set rows)
        return outcome

    monkeypatch.setattr(shortcut.kernels, "least_squares_step", counted)
    monkeypatch.setattr(shortcut.guess_kernels, "certify_stage", counted_stage)
    monkeypatch.setattr(shortcut.guess_kernels, "level_guesses", counted_level)
    warm, cold = HQPSolver(), HQPSolver()
    cold_calls = warm_calls = 0
    for seed in range(12):
        for levels in drifting_stacks(seed):
            calls[0] = 0
            cold.reset()
            reference = cold.solve(levels)
            cold_calls += calls[0]
            calls[0] = 0
            result = warm.solve(levels)
            warm_calls += calls[0]
            np.testing.assert_allclose(result.dq, reference.dq, rtol=0.0, atol=1e-9)
    # measured: 50 / 360 least-squares steps
    assert warm_calls < 0.6 * cold_calls


@pytest.mark.parametrize("damping", [0.0, 0.1])
def test_a_warm_guess_whose_active_set_moved_takes_one_step_on(
    damping: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A warm guess that is not certified any more gives the next guess of the cold sequence
    (the rows with the wrong sign leave, the violated rows enter); that one is tried too, as a
    free extra solve taken only when certified and strictly complementary: over drifting stacks
    more stages are warm and fewer go to the QP than with the remembered set alone, with the
    answers of cold solves."""
    from tpqp.solvers.hqp import shortcut

    counts = {}
    for steps in (1, 2):
        monkeypatch.setattr(shortcut, "WARM_STEPS", steps)
        warm = HQPSolver(damping=damping)
        for seed in range(12):
            for levels in drifting_stacks(seed):
                result = warm.solve(levels)
                if steps == 2:
                    cold = HQPSolver(damping=damping).solve(levels)
                    assert result.status == cold.status
                    np.testing.assert_allclose(result.dq, cold.dq, rtol=0.0, atol=1e-9)
        counts[steps] = warm.stage_counts
    # measured: warm 334 -> 350, QP stages 21 -> 10 (damping 0); 421 -> 434, 4 -> 4 (0.1)
    assert counts[2]["warm"] > counts[1]["warm"]
    assert counts[2]["qp"] <= counts[1]["qp"]
