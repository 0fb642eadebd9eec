"""The compiled row checks of a solution (:mod:`tpqp.solvers.report_kernels`) against numpy.

``build_result`` computes every row's activity and every level's sum of squared violations in
one compiled pass; the numpy expressions it replaces (``tpqp.solvers.base._row_violations_numpy``
and the per-level ``np.add.reduceat`` / ``np.add.reduce`` of ``per_level``) must give the same
bits, on rows with infinite bounds, equality rows, values exactly at the binding tolerance,
empty levels and levels longer than numpy's pairwise-summation blocks. The kernels' source run
as plain Python (``NUMBA_DISABLE_JIT=1``, a subprocess) agrees too, and a whole ``build_result``
gives the same reports on both paths.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from jit_subprocess import run_script

from tpqp.levels import Level
from tpqp.solvers.base import _row_violations_numpy, build_result, per_level
from tpqp.solvers.report_kernels import level_violations, pairwise_sum, row_violations

TOLERANCE = 1e-6


def _rows(seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    m = int(rng.integers(0, 40))
    value = rng.normal(size=m)
    lower = value + rng.choice([-1.0, 0.0, 1.0, TOLERANCE, -TOLERANCE], size=m) * rng.random(m)
    upper = lower + rng.choice([0.0, 1.0, 1e-7], size=m) * rng.random(m)
    lower[rng.random(m) < 0.2] = -np.inf
    upper[rng.random(m) < 0.2] = np.inf
    at = rng.random(m) < 0.2  # exactly at the tolerance from a bound
    lower[at] = value[at] - TOLERANCE
    equality = lower == upper
    return value, lower, upper, equality


@pytest.mark.parametrize("seed", range(40))
def test_the_kernel_gives_the_bits_of_the_numpy_expressions(seed: int) -> None:
    value, lower, upper, equality = _rows(seed)
    compiled = row_violations(value, lower, upper, equality, TOLERANCE)
    reference = _row_violations_numpy(value, lower, upper, equality, TOLERANCE)
    for got, expected in zip(compiled, reference, strict=True):
        assert got.dtype == expected.dtype
        assert np.array_equal(got, expected)


def _levels_of(seed: int, m: int) -> list[int]:
    """Level bounds over ``m`` rows: one to five levels, some of them empty."""
    rng = np.random.default_rng(1000 + seed)
    cuts = np.sort(rng.integers(0, m + 1, size=int(rng.integers(0, 5)))).tolist()
    return [0, *cuts, m]


@pytest.mark.parametrize("seed", range(40))
def test_the_level_sums_have_the_bits_of_numpys_reductions(seed: int) -> None:
    value, lower, upper, equality = _rows(seed)
    bounds = _levels_of(seed, value.size)
    _, squares, active = _row_violations_numpy(value, lower, upper, equality, TOLERANCE)
    compiled_active, totals = level_violations(
        value, lower, upper, equality, np.array(bounds, dtype=np.int64), TOLERANCE
    )
    assert np.array_equal(compiled_active, active)
    expected = np.array(per_level(np.add, squares, bounds), dtype=np.float64)
    assert np.array_equal(totals.view(np.int64), expected.view(np.int64))


@pytest.mark.parametrize("size", [*range(0, 140), 255, 256, 257, 300, 513, 1000, 4099])
def test_the_pairwise_sum_is_numpys(size: int) -> None:
    rng = np.random.default_rng(size)
    values = rng.random(size + 3) ** 2 * 10.0 ** rng.integers(-8, 8, size + 3)
    expected = np.add.reduce(values[3:])
    assert pairwise_sum(values, 3, size).hex() == float(expected).hex()
    if size:
        first = np.add.reduceat(values[3:], [0])[0]
        assert (values[3] + pairwise_sum(values, 4, size - 1)).hex() == float(first).hex()


def test_build_result_takes_the_numpy_path_for_other_layouts() -> None:
    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    levels = [
        Level(A[:2], np.array([-1.0, 0.5]), np.array([1.0, 0.5]), "a"),
        Level(A[2:], np.array([0.0]), np.array([np.inf]), "b"),
    ]
    dq = np.array([1.0, 0.25])
    stacked_rows = np.concatenate([level.A for level in levels])
    lower = np.concatenate([level.lower for level in levels])
    upper = np.concatenate([level.upper for level in levels])
    equality = np.concatenate([level.equality_mask for level in levels])
    fast = build_result(levels, dq, solver="x", tolerance=TOLERANCE, started=0.0, iterations=0)
    # a strided lower bound: not the kernel's array type, the same reports
    strided = np.repeat(lower, 2)[::2]
    slow = build_result(
        levels,
        dq,
        solver="x",
        tolerance=TOLERANCE,
        started=0.0,
        iterations=0,
        stacked=(stacked_rows, strided, upper, equality, [0, 2, 3]),
    )
    for first, second in zip(fast.levels, slow.levels, strict=True):
        assert first.residual == second.residual
        assert np.array_equal(first.active, second.active)
        assert not first.active.flags.writeable
    assert fast.levels[0].active.tolist() == [True, False]  # dq[0] on its upper bound
    assert fast.unmet_level == 0 and fast.levels[0].residual == pytest.approx(0.25)


_SCRIPT = """
import json, sys
sys.path.insert(0, {tests!r})
from test_report_kernels import _rows, TOLERANCE
from tpqp.jit import JIT_DISABLED
from test_report_kernels import _levels_of
import numpy as np
from tpqp.solvers.report_kernels import level_violations, row_violations
out = []
for seed in range(40):
    rows = _rows(seed)
    violation, squares, active = row_violations(*rows, TOLERANCE)
    bounds = np.array(_levels_of(seed, rows[0].size), dtype=np.int64)
    level_active, totals = level_violations(*rows, bounds, TOLERANCE)
    out.append([violation.tolist(), squares.tolist(), active.tolist(), level_active.tolist(),
                [value.hex() for value in totals.tolist()]])
print(json.dumps({{"jit_disabled": JIT_DISABLED, "rows": out}}))
"""


def _run(disable_jit: bool) -> dict[str, object]:
    return json.loads(run_script(_SCRIPT, disable_jit).strip().splitlines()[-1])  # type: ignore[no-any-return]


def test_the_kernel_agrees_with_its_python_source() -> None:
    compiled, reference = _run(disable_jit=False), _run(disable_jit=True)
    assert compiled["jit_disabled"] is False and reference["jit_disabled"] is True
    assert compiled["rows"] == reference["rows"]
