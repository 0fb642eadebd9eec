"""Property-based fuzz of both solvers over random 8-column stacks (``fuzz_stacks.py``).

Hypothesis draws the seed of a :func:`fuzz_stacks.stack_from_seed` stack (derandomized: the
same examples every run). Properties: the HQP never fails on moderate stacks; neither solver
leaves a feasible first level of a moderate stack; the HQP's per-level residuals match an
independent lexicographic reference (a cascade of quadprog QPs over ``(dq, w)`` written here
from the definition); no NaN, inf or exception anywhere; a reused solver equals a fresh one
(after ``reset()`` bit for bit, without it within 1e-9).
"""

from __future__ import annotations

import numpy as np
import pytest
from fuzz_stacks import FuzzStack, first_level_violated, stack_from_seed
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from tpqp.levels import Level
from tpqp.solvers import HQPSolver, RecursiveSolver

qpsolvers = pytest.importorskip("qpsolvers")

SEEDS = st.integers(min_value=0, max_value=2**32 - 1)
FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
SHORT = settings(FUZZ, max_examples=60)


def moderate(seed: int) -> FuzzStack:
    return stack_from_seed(seed, moderate=True)


def describe(stack: FuzzStack) -> str:
    rows = [level.m for level in stack.levels]
    return f"kinds {stack.kinds}, structures {stack.structures}, rows {rows}"


# -- an independent lexicographic reference ----------------------------------------------------
def reference_residuals(levels: list[Level]) -> np.ndarray | None:
    """Per-level residuals of the lexicographic optimum, from the definition.

    Stage ``k``: ``min ||w||^2`` over ``(x, w)`` subject to ``l_k <= A_k x + w <= u_k`` and
    every higher level ``j`` held at its optimal violation,
    ``min(l_j, a_j) - tau <= A_j x <= max(u_j, a_j) + tau`` with ``a_j = A_j x_j*``. quadprog (a
    dual active-set method, unlike the HQP's backends) needs a strictly convex objective: each
    stage is solved with ``delta ||x - x_c||^2`` and re-solved with ``x_c`` the last solution
    (proximal point iterations, which converge to an exact minimiser). None if quadprog fails.
    """
    n = levels[0].n
    held_A: list[np.ndarray] = []
    held_l: list[np.ndarray] = []
    held_u: list[np.ndarray] = []
    residuals = []
    x = np.zeros(n)
    delta = 1e-6
    for level in levels:
        m = level.m
        if m == 0:
            residuals.append(0.0)
            continue
        P = np.zeros((n + m, n + m))
        P[:n, :n] = delta * np.eye(n)
        P[n:, n:] = np.eye(m)
        rows = [np.hstack((level.A, np.eye(m)))]
        lower, upper = [level.lower], [level.upper]
        for A, low, up in zip(held_A, held_l, held_u, strict=True):
            rows.append(np.hstack((A, np.zeros((A.shape[0], m)))))
            lower.append(low)
            upper.append(up)
        C = np.vstack(rows)
        lo, hi = np.concatenate(lower), np.concatenate(upper)
        G = np.vstack((C[np.isfinite(hi)], -C[np.isfinite(lo)]))
        h = np.concatenate((hi[np.isfinite(hi)], -lo[np.isfinite(lo)]))
        for _ in range(12):
            q = np.concatenate((-delta * x, np.zeros(m)))
            solution = qpsolvers.solve_qp(P, q, G, h, solver="quadprog")
            if solution is None or not np.isfinite(solution).all():
                return None
            step = float(np.abs(solution[:n] - x).max())
            x = solution[:n]
            if step <= 1e-13 * (1.0 + float(np.abs(x).max())):
                break
        reached = level.A @ x
        tau = 1e-10 * (1.0 + np.abs(reached))
        held_A.append(level.A)
        held_l.append(np.minimum(level.lower, reached) - tau)
        held_u.append(np.maximum(level.upper, reached) + tau)
        residuals.append(float(np.linalg.norm(level.violation(x))))
    return np.array(residuals)


# -- properties --------------------------------------------------------------------------------
@FUZZ
@given(seed=SEEDS)
def test_hqp_never_fails_on_moderate_stacks(seed: int) -> None:
    stack = moderate(seed)
    note(describe(stack))
    result = HQPSolver().solve(stack.levels)
    # "budget_exhausted" and "inexact" happen on rare ill-posed stacks (|dq| ~ 1e7) and say
    # so; "failed" (nothing computed) must not
    assert result.status != "failed", result.message
    assert result.status in ("optimal", "budget_exhausted", "inexact")


@FUZZ
@given(seed=SEEDS)
def test_hqp_keeps_a_feasible_first_level(seed: int) -> None:
    stack = moderate(seed)
    note(describe(stack))
    result = HQPSolver().solve(stack.levels)
    assert not first_level_violated(stack, result.dq), result.levels[0]


@FUZZ
@given(seed=SEEDS)
def test_recursion_keeps_a_feasible_first_level(seed: int) -> None:
    stack = moderate(seed)
    note(describe(stack))
    result = RecursiveSolver().solve(stack.levels)
    assert not first_level_violated(stack, result.dq), result.levels[0]


@pytest.mark.parametrize("seed", [4, 18, 22, 24, 33, 130, 146, 350, 587, 737])
def test_recursion_meets_first_levels_its_greedy_activation_missed(seed: int) -> None:
    """Moderate stacks whose feasible first level the greedy activation alone left (status
    ``suboptimal``): the exact active set of the stranded level, or the last-resort projection,
    meets it."""
    stack = stack_from_seed(seed, moderate=True)
    assert stack.first_feasible
    result = RecursiveSolver().solve(stack.levels)
    assert not first_level_violated(stack, result.dq), result.message
    assert np.isfinite(result.dq).all()


@SHORT
@given(seed=SEEDS)
def test_hqp_residuals_match_a_lexicographic_reference(seed: int) -> None:
    """Nearly parallel levels (condition numbers up to 1e9) are left out here: their
    lexicographic optimum moves by more than 1e-6 within the reference's own tolerances."""
    stack = stack_from_seed(seed, moderate=True, exclude=("nearly_parallel",))
    note(describe(stack))
    expected = reference_residuals(stack.levels)
    if expected is None:  # quadprog broke down: no reference for this stack
        return
    result = HQPSolver().solve(stack.levels)
    assert result.success, result.message
    note(f"hqp {result.residuals}, reference {expected}")
    np.testing.assert_allclose(result.residuals, expected, atol=1e-6, rtol=1e-6)


@FUZZ
@given(seed=SEEDS)
def test_no_nan_inf_or_exception(seed: int) -> None:
    stack = stack_from_seed(seed)  # moderate or not, magnitudes 1e-8..1e6
    note(describe(stack))
    for solver in (HQPSolver(), RecursiveSolver()):
        result = solver.solve(stack.levels)
        assert np.isfinite(result.dq).all(), solver.name
        assert np.isfinite(result.residuals).all(), solver.name
        # "suboptimal": the recursion left a set-based row outside its set with freedom to move
        assert result.status in ("optimal", "failed", "budget_exhausted", "inexact", "suboptimal")


_SHARED = {"hqp": HQPSolver(), "recursive": RecursiveSolver()}


@SHORT
@given(seed=SEEDS)
@pytest.mark.parametrize("name", ["hqp", "recursive"])
def test_a_reused_solver_equals_a_fresh_one(name: str, seed: int) -> None:
    """The shared solver has solved every earlier example (of every test run so far).

    Without ``reset()`` it may start from the active sets of the last stack (the HQP's warm
    start): the same status and ``dq`` within 1e-9. After ``reset()``: the same bits, or
    within 1e-9 for a stage solved by the ProxQP fallback.
    """
    stack = stack_from_seed(seed)
    note(describe(stack))
    fresh = (HQPSolver() if name == "hqp" else RecursiveSolver()).solve(stack.levels)
    shared = _SHARED[name]
    warm = shared.solve(stack.levels)
    assert warm.status == fresh.status
    np.testing.assert_allclose(warm.dq, fresh.dq, rtol=1e-9, atol=1e-9)
    shared.solve(stack_from_seed(seed + 1).levels)  # some history to forget
    shared.reset()
    reused = shared.solve(stack.levels)
    assert reused.status == fresh.status
    if name == "recursive" or not any("solved by proxsuite" in f for f in fresh.fallbacks):
        assert reused.dq.tobytes() == fresh.dq.tobytes()
        np.testing.assert_array_equal(reused.residuals, fresh.residuals)
    else:  # a ProxQP fallback answer (its last bits follow memory layout)
        np.testing.assert_allclose(reused.dq, fresh.dq, rtol=1e-9, atol=1e-9)
