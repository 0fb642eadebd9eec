"""The recursion's result in one compiled call, and its scratch arrays kept per stack layout.

``base.build_stacked_result`` (the recursion's usual end) must give ``build_result``'s result
bit for bit: the velocity and its flags, the status, the unmet level, every level's residual
and active mask, on rows with infinite bounds, empty levels, a non-finite velocity and
violations whose squares overflow (both of which it hands to ``build_result``). Its kernel
(``report_kernels.level_reports``) run as plain Python (``NUMBA_DISABLE_JIT=1``) agrees.

``RecursiveSolver`` keeps the scratch arrays of each stack layout between solves; a solver
that solved other stacks before gives the bits of a fresh one, and ``reset`` drops them.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fuzz_stacks import stack_from_seed
from jit_subprocess import run_script

from tpqp.levels import Level
from tpqp.solvers import RecursiveSolver
from tpqp.solvers import recursive as recursive_module
from tpqp.solvers.base import SolveResult, build_result, build_stacked_result
from tpqp.solvers.recursion_state import StackedProblem, StackLayout

TOLERANCE = 1e-6


def _levels(seed: int) -> list[Level]:
    """One to five levels of 6 columns, some empty, with one-sided, two-sided, equality and
    unbounded rows."""
    rng = np.random.default_rng(seed)
    levels = []
    for index in range(int(rng.integers(1, 6))):
        m = int(rng.integers(0, 7))
        A = rng.normal(size=(m, 6)) * 10.0 ** rng.integers(-3, 3)
        lower = rng.normal(size=m)
        upper = lower + rng.choice([0.0, 0.5, np.inf], size=m)
        lower[rng.random(m) < 0.2] = -np.inf
        upper[np.isinf(lower)] = np.maximum(upper[np.isinf(lower)], 0.0)
        levels.append(Level(A, lower, upper, name=f"level{index}"))
    return levels


def _fields(result: SolveResult) -> tuple[object, ...]:
    reports = tuple(
        (
            report.name,
            float(report.residual).hex(),
            type(report.residual),
            report.active.tobytes(),
            report.active.dtype.str,
            report.active.flags.writeable,
            report.satisfied,
        )
        for report in result.levels
    )
    return (
        result.dq.tobytes(),
        result.dq.flags.writeable,
        result.status,
        result.message,
        result.unmet_level,
        float(result.unmet_by).hex(),
        result.iterations,
        result.solver,
        result.fallbacks,
        reports,
    )


def _both(levels: list[Level], dq: np.ndarray) -> tuple[SolveResult, SolveResult]:
    n = levels[0].A.shape[1]
    layout = StackLayout(tuple(level.A.shape[0] for level in levels), n)
    problem = StackedProblem(levels, n, layout)
    settings = {"solver": "x", "tolerance": TOLERANCE, "started": 0.0, "iterations": 3}
    general = build_result(levels, dq, stacked=problem.stacked, **settings)  # type: ignore[arg-type]
    fast = build_stacked_result(
        levels,
        dq,
        stacked=problem.stacked,
        bounds_array=problem.bounds_array,
        residuals=layout.residuals,
        **settings,  # type: ignore[arg-type]
    )
    return general, fast


def _velocity(seed: int) -> np.ndarray:
    rng = np.random.default_rng(500 + seed)
    dq = rng.normal(size=6) * 10.0 ** rng.integers(-2, 2)
    kind = seed % 8
    if kind == 5:
        dq[int(rng.integers(6))] = np.nan
    elif kind == 6:
        dq[int(rng.integers(6))] = -np.inf
    elif kind == 7:
        dq *= 1e160  # squared violations beyond 1e300: the scaled norm
    return dq


@pytest.mark.parametrize("seed", range(60))
def test_the_stacked_result_is_build_results(seed: int) -> None:
    levels = _levels(seed)
    general, fast = _both(levels, _velocity(seed))
    assert _fields(fast) == _fields(general)


def test_a_non_finite_velocity_is_replaced_as_build_result_does() -> None:
    levels = _levels(3)
    general, fast = _both(levels, np.full(6, np.nan))
    assert _fields(fast) == _fields(general)
    assert fast.status == "failed" and not fast.dq.any()


_SCRIPT = """
import json, sys
sys.path.insert(0, {tests!r})
import numpy as np
from test_stacked_result import _levels, _velocity, TOLERANCE
from tpqp.jit import JIT_DISABLED
from tpqp.solvers.recursion_state import StackedProblem, StackLayout
from tpqp.solvers.report_kernels import level_reports
out = []
for seed in range(40):
    levels = _levels(seed)
    layout = StackLayout(tuple(level.A.shape[0] for level in levels), 6)
    problem = StackedProblem(levels, 6, layout)
    dq = _velocity(seed)
    active = np.zeros(problem.A.shape[0], dtype=bool)
    residuals = np.zeros(problem.count)
    ok = level_reports(dq, problem.A @ dq, problem.lower, problem.upper, problem.equality,
                       problem.bounds_array, TOLERANCE, active, residuals)
    out.append([bool(ok), active.tolist(), [value.hex() for value in residuals.tolist()]])
print(json.dumps({{"jit_disabled": JIT_DISABLED, "rows": out}}))
"""


def test_the_report_kernel_agrees_with_its_python_source() -> None:
    compiled, reference = (
        json.loads(run_script(_SCRIPT, disable).strip().splitlines()[-1]) for disable in (0, 1)
    )
    assert compiled["jit_disabled"] is False and reference["jit_disabled"] is True
    assert compiled["rows"] == reference["rows"]


def _stacks() -> list[list[Level]]:
    return [stack_from_seed(seed).levels for seed in range(40)]


def test_a_solver_that_kept_layouts_gives_a_fresh_solvers_bits() -> None:
    stacks = _stacks()
    shared = RecursiveSolver()
    for levels in stacks + stacks[::-1]:  # layouts met again, in another order
        assert _fields(shared.solve(levels)) == _fields(RecursiveSolver().solve(levels))
    assert shared._layouts  # kept between solves
    shared.reset()
    assert not shared._layouts


def test_the_layouts_kept_are_bounded() -> None:
    solver = RecursiveSolver()
    for size in range(1, recursive_module.MAX_LAYOUTS + 5):
        solver.solve([Level.equality(np.eye(3)[:1].repeat(size, axis=0), np.zeros(size))])
        assert len(solver._layouts) <= recursive_module.MAX_LAYOUTS


def test_a_solve_inside_a_solve_of_the_same_layout_takes_its_own_arrays() -> None:
    # a solve running while another of the same layout is not finished (another thread) does
    # not write the first one's arrays: the layout is taken out of the solver meanwhile
    levels = stack_from_seed(7).levels
    expected = _fields(RecursiveSolver().solve(levels))
    solver = RecursiveSolver()
    solver.solve(levels)
    key = next(iter(solver._layouts))
    taken = solver._layouts.pop(key)  # as a running solve holds it
    assert _fields(solver.solve(levels)) == expected
    assert solver._layouts[key] is not taken


def test_a_solve_boxes_no_array_in_its_compiled_calls() -> None:
    # numba rebuilds the Python type of every array a kernel returns (one _numba_unpickle
    # call each): the search and the reports return numbers only, their arrays are written
    # in place
    import cProfile
    import pstats

    # a box, a task and a posture: several passes, and the solve ends in its compiled call
    # (no stranded row: the fallbacks, which unpack the state into Python objects, box arrays)
    rng = np.random.default_rng(3)
    levels = [
        Level(np.eye(6), -0.2 * np.ones(6), 0.2 * np.ones(6), name="box"),
        Level.equality(rng.normal(size=(3, 6)), 3.0 * rng.normal(size=3), name="task"),
        Level.equality(np.eye(6), rng.normal(size=6), name="posture"),
    ]
    solver = RecursiveSolver()
    solved = solver.solve(levels)  # (loads the kernels)
    assert solved.success and solved.iterations > 1
    profile = cProfile.Profile()
    profile.enable()
    for _ in range(3):
        solver.solve(levels)
    profile.disable()
    names = [function for (_, _, function) in pstats.Stats(profile).stats]  # type: ignore[attr-defined]
    assert "_numba_unpickle" not in names
