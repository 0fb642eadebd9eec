"""The HQP's active-set guesses in one compiled call per stage
(:func:`tpqp.solvers.hqp.guess_kernels.level_guesses`, which builds the stage, and
:func:`~tpqp.solvers.hqp.guess_kernels.certify_stage`) against the Python loop of
:meth:`tpqp.solvers.hqp.shortcut.ClosedForm.certify`, bit for bit.

The kernels run a stage's products in null-space coordinates, its warm guess (the active set
the previous solve certified, and one step on from it), the least-squares step of an equality
stage and the cold guesses with their certificates. With ``shortcut.COMPILED_GUESSES`` off
the same guesses go through the Python loop, one
:func:`~tpqp.solvers.hqp.kernels.try_guess` call each: both must give the same bits,
statuses, iterations, notes and stage counts on stacks solved in sequence (warm guesses
included), with and without damping, and the kernels must have certified warm and cold
stages (else the comparison proves nothing). Under ``NUMBA_DISABLE_JIT=1`` the kernels run as
Python and give the compiled bits.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from jit_subprocess import run_script
from test_hqp_plain_stages import _sequence
from test_hqp_warm_start import drifting_stacks

from tpqp.levels import Level
from tpqp.solvers import HQPSolver
from tpqp.solvers.hqp import guess_kernels, kernels, shortcut


def _solve_all(stacks: list[list[Level]], damping: float) -> tuple[list[Any], dict[str, int]]:
    solver = HQPSolver(damping=damping)
    rows = []
    for levels in stacks:
        result = solver.solve(levels)
        rows.append((result.status, result.dq, result.iterations, result.message, result.fallbacks))
    return rows, dict(solver.stage_counts)


def _compare(compiled: tuple[list[Any], dict[str, int]], python: Any) -> None:
    assert compiled[1] == python[1]
    for index, (one, other) in enumerate(zip(compiled[0], python[0], strict=True)):
        assert one[0] == other[0] and one[2:] == other[2:], index
        if one[4]:  # a ProxQP answer taken unpolished (a fallback): bits of the memory layout
            assert abs(one[1] - other[1]).max() <= 1e-6, index
        else:
            assert one[1].tobytes() == other[1].tobytes(), index


def _recording(kernel: Any, codes: list[int]) -> Any:
    def recorded(*args: Any) -> Any:
        outcome = kernel(*args)
        codes.append(outcome[0])
        return outcome

    return recorded


@pytest.mark.parametrize("damping", [0.0, 0.1])
def test_the_compiled_guesses_give_the_python_loops_bits(
    damping: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    stacks = _sequence(damping)
    for seed in range(6, 12):
        stacks.extend(drifting_stacks(seed, 12))
    codes: list[int] = []
    for name in ("certify_stage", "level_guesses"):
        kernel = _recording(getattr(guess_kernels, name), codes)
        monkeypatch.setattr(guess_kernels, name, kernel)
    compiled = _solve_all(stacks, damping)
    monkeypatch.setattr(shortcut, "COMPILED_GUESSES", False)
    python = _solve_all(stacks, damping)
    _compare(compiled, python)
    # the kernel did certify stages: warm, cold and by the least-squares step
    assert codes.count(kernels.WARM) >= 20, codes
    assert codes.count(kernels.CERTIFIED) >= 20, codes
    assert codes.count(kernels.LEAST_SQUARES) >= 5, codes


@pytest.mark.parametrize("steps", [1, 2])
def test_the_compiled_guesses_take_the_warm_steps_and_allowance_of_the_shortcut(
    steps: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``WARM_STEPS`` and ``SOLVE_GUESSES`` are read at each call, as the Python loop reads
    them (one warm step; no allowance: warm guesses alone before the QP)."""
    stacks = [levels for seed in range(4) for levels in drifting_stacks(seed, 10)]
    monkeypatch.setattr(shortcut, "WARM_STEPS", steps)
    monkeypatch.setattr(shortcut, "SOLVE_GUESSES", 0 if steps == 1 else 3)
    compiled = _solve_all(stacks, 0.0)
    monkeypatch.setattr(shortcut, "COMPILED_GUESSES", False)
    _compare(compiled, _solve_all(stacks, 0.0))


SEQUENCE = """
import sys
sys.path.insert(0, {tests!r})
from test_hqp_warm_start import drifting_stacks
from tpqp.solvers import HQPSolver
for damping in (0.0, 0.1):
    solver = HQPSolver(damping=damping)
    for seed in range(3):
        for levels in drifting_stacks(seed, 6):
            result = solver.solve(levels)
            print(result.status, result.iterations, result.dq.tobytes().hex())
    print(sorted(solver.stage_counts.items()))
"""


def test_the_guess_kernel_gives_the_same_bits_as_plain_python() -> None:
    compiled = run_script(SEQUENCE, disable_jit=False).split("\n")
    plain = run_script(SEQUENCE, disable_jit=True).split("\n")
    assert compiled == plain
    assert len(compiled) > 30 and "('warm', 0)" not in compiled[-2]


def test_the_sum_of_squares_has_numpys_bits() -> None:
    """The norm bound of a stage's guesses is ``sqrt(sum(E * E) + sum(S * S))`` by numpy's
    pairwise summation in the Python loop: the kernel's sum gives the same bits, past the
    128 values of one block and the halves above."""
    rng = np.random.default_rng(7)
    for rows in [0, 1, 3, 15, 16, 17, 40, 100, 200]:
        for columns in (1, 5, 8):
            matrix = rng.standard_normal((rows, columns)) * 10.0 ** rng.uniform(-3, 3)
            assert guess_kernels.sum_of_squares(matrix) == np.sum(matrix * matrix), (rows, columns)
