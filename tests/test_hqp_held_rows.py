"""The held rows of the HQP cascade (:class:`tpqp.solvers.hqp.stage.HeldRows`), stored by the
compiled :func:`tpqp.solvers.hqp.kernels.hold_rows`, against the numpy statement of the same
rows: unit rows, bounds ``min(l, a) / |A_i|`` and ``max(u, a) / |A_i|``, zero rows dropped,
bitwise. The kernel's source as plain Python is compared with the compiled one by
``tests/test_hqp_kernels.py`` (whole cascades, which hold rows at every stage)."""

from __future__ import annotations

import numpy as np
import pytest

from tpqp.solvers.hqp.stage import HeldRows


def _reference(
    A: np.ndarray, lower: np.ndarray, upper: np.ndarray, reached: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    norms = np.sqrt(np.einsum("ij,ij->i", A, A))
    kept = norms > 0.0
    A, lower, upper, reached, norms = A[kept], lower[kept], upper[kept], reached[kept], norms[kept]
    return (
        A / norms[:, None],
        np.minimum(lower, reached) / norms,
        np.maximum(upper, reached) / norms,
    )


@pytest.mark.parametrize("seed", range(20))
def test_held_rows_are_the_numpy_statement_of_them(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 8
    held = HeldRows(n, 60)
    expected_rows, expected_lower, expected_upper, expected_stage = [], [], [], []
    for stage in range(3):
        m = int(rng.integers(0, 12))
        A = rng.normal(size=(m, n)) * rng.choice([1e-3, 1.0, 1e3], size=(m, 1))
        A[rng.random(m) < 0.2] = 0.0  # zero rows are dropped
        lower = rng.normal(size=m)
        upper = lower + rng.random(m)
        lower[rng.random(m) < 0.3] = -np.inf
        upper[rng.random(m) < 0.3] = np.inf
        reached = A @ rng.normal(size=n)
        if stage == 1:
            for array in (A, lower, upper):
                array.setflags(write=False)  # a level's read-only arrays
        held.keep(A, lower, upper, reached, stage)
        rows, low, high = _reference(A, lower, upper, reached)
        expected_rows.append(rows)
        expected_lower.append(low)
        expected_upper.append(high)
        expected_stage.append(np.full(rows.shape[0], float(stage)))
    rows = np.concatenate(expected_rows)
    assert len(held) == rows.shape[0]
    assert np.array_equal(held.rows, rows)
    C, low, high = held.stacked(2, 0.0)
    assert np.array_equal(C, rows)
    assert np.array_equal(low, np.concatenate(expected_lower))
    assert np.array_equal(high, np.concatenate(expected_upper))
    assert held.layout() == np.concatenate(expected_stage).tobytes()


def test_widened_bounds_are_the_numpy_statement_of_them() -> None:
    rng = np.random.default_rng(7)
    held = HeldRows(8, 20)
    for stage in range(3):
        A = rng.normal(size=(4, 8))
        lower = rng.normal(size=4) - 1.0
        upper = lower + rng.random(4)
        lower[0], upper[1] = -np.inf, np.inf
        held.keep(A, lower, upper, A @ rng.normal(size=8), stage)
    lower_before, upper_before = held.stacked(0, 0.0)[1:]  # margin 0: the bounds themselves
    dq = rng.normal(size=8) * 3.0
    value = held.rows @ dq
    held.include(dq)
    _, lower_after, upper_after = held.stacked(0, 0.0)
    assert np.array_equal(lower_after, np.minimum(lower_before, value))
    assert np.array_equal(upper_after, np.maximum(upper_before, value))
    margin = 1e-7
    stages = np.frombuffer(held.layout(), dtype=np.float64)
    widening = margin * (5 - stages)
    _, lower_wide, upper_wide = held.stacked(5, margin)
    assert np.array_equal(lower_wide, lower_after - widening)
    assert np.array_equal(upper_wide, upper_after + widening)
