"""The update after each stage of the HQP cascade in one compiled call
(:func:`tpqp.solvers.hqp.kernels.finish_stage`: the step, the held bounds widened, the rows
released and fixed, the next null-space basis, the level's rows held) against the Python
statements of :meth:`tpqp.solvers.HQPSolver.solve` (``solver.COMPILED_UPDATE`` off), bit for
bit: velocities, statuses, iterations, notes and stage counts on stacks solved in sequence
(warm guesses included), with and without damping, with the compiled guesses and with their
Python loop. Under ``NUMBA_DISABLE_JIT=1`` the kernel runs as Python and gives the compiled
bits.
"""

from __future__ import annotations

from typing import Any

import pytest
from jit_subprocess import run_script
from test_hqp_compiled_guesses import _compare, _solve_all
from test_hqp_plain_stages import _sequence
from test_hqp_warm_start import drifting_stacks

from tpqp.solvers.hqp import kernels, shortcut
from tpqp.solvers.hqp import solver as hqp_solver


def _counting(kernel: Any, calls: list[tuple[bool, bool, bool]]) -> Any:
    def counted(*args: Any) -> Any:
        # (a stage step taken, a basis of the closed form, rows fixed by a mask)
        calls.append((args[9].shape[1] > 0, bool(args[12]), bool(args[13].size or args[14].size)))
        return kernel(*args)

    return counted


@pytest.mark.parametrize("damping", [0.0, 0.1])
@pytest.mark.parametrize("guesses", [True, False])
def test_the_compiled_update_gives_the_python_statements_bits(
    damping: float, guesses: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    stacks = _sequence(damping)
    for seed in range(6, 12):
        stacks.extend(drifting_stacks(seed, 12))
    monkeypatch.setattr(shortcut, "COMPILED_GUESSES", guesses)
    calls: list[tuple[bool, bool, bool]] = []
    monkeypatch.setattr(kernels, "finish_stage", _counting(kernels.finish_stage, calls))
    compiled = _solve_all(stacks, damping)
    monkeypatch.setattr(hqp_solver, "COMPILED_UPDATE", False)
    python = _solve_all(stacks, damping)
    _compare(compiled, python)
    # the kernel did run: stages with a basis of the closed form, with its own SVD after
    # rows fixed by a mask, and levels only held
    assert sum(1 for call in calls if call[0] and call[1]) >= 20, len(calls)
    assert sum(1 for call in calls if call[0] and not call[1] and call[2]) >= 5, len(calls)
    assert sum(1 for call in calls if not call[0]) >= 5, len(calls)


SEQUENCE = """
import sys
sys.path.insert(0, {tests!r})
from test_hqp_warm_start import drifting_stacks
from tpqp.solvers import HQPSolver
from tpqp.solvers.hqp import solver as hqp_solver
hqp_solver.COMPILED_UPDATE = {compiled}
for damping in (0.0, 0.1):
    solver = HQPSolver(damping=damping)
    for seed in range(3):
        for levels in drifting_stacks(seed, 6):
            result = solver.solve(levels)
            print(result.status, result.iterations, result.dq.tobytes().hex())
    print(sorted(solver.stage_counts.items()))
"""


def test_the_update_kernel_gives_the_same_bits_as_plain_python() -> None:
    compiled = run_script(SEQUENCE.replace("{compiled}", "True"), disable_jit=False)
    plain = run_script(SEQUENCE.replace("{compiled}", "True"), disable_jit=True)
    reference = run_script(SEQUENCE.replace("{compiled}", "False"), disable_jit=False)
    assert compiled.split("\n") == plain.split("\n") == reference.split("\n")
    assert len(compiled.split("\n")) > 30
