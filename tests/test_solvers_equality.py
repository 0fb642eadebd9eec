"""Equality-only hierarchies: both solvers agree with an independent lexicographic reference.

The reference computes the lexicographic least-norm solution from scratch at every level:
``N_{k-1} = scipy.linalg.null_space(stack of A_1..A_{k-1})`` (not the solvers' incremental
bases) and ``z_k`` by ``scipy.linalg.lstsq`` (undamped, absolute singular-value cut-off) or by
the augmented least-squares system ``[M; lambda I] z = [e; 0]`` (damped), ``x = sum N_{k-1} z_k``.

:func:`assert_solvers_agree` takes a list of ``(A, b)`` pairs so that real task Jacobians (e.g. the
GIRONA 500 + arm stack) can be checked the same way.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
import scipy.linalg

from tpqp.levels import Level
from tpqp.solvers import HQPSolver, RecursiveSolver, Solver

N_DOF = 8
RANK_TOLERANCE = 1e-9
DAMPINGS = (0.0, 0.1)
Pair = tuple[np.ndarray, np.ndarray]

_SOLVERS: dict[tuple[str, float], Solver] = {}


def solver(kind: str, damping: float = 0.0) -> Solver:
    """Solvers shared by the tests of this module (the HQP caches its QP objects)."""
    key = (kind, damping)
    if key not in _SOLVERS:
        if kind == "recursive":
            _SOLVERS[key] = RecursiveSolver(damping=damping)
        else:
            _SOLVERS[key] = HQPSolver(backend=kind, damping=damping)
    return _SOLVERS[key]


def lexicographic_reference(pairs: Sequence[Pair], damping: float = 0.0) -> np.ndarray:
    """Lexicographic least-norm (damping 0) or per-level damped solution, computed independently."""
    n = pairs[0][0].shape[1]
    x = np.zeros(n)
    higher: list[np.ndarray] = []
    for A, b in pairs:
        N = scipy.linalg.null_space(np.vstack(higher)) if higher else np.eye(n)
        higher.append(A)
        if N.shape[1] == 0 or A.shape[0] == 0:
            continue
        M = A @ N
        error = b - A @ x
        if damping > 0.0:
            augmented = np.vstack((M, damping * np.eye(N.shape[1])))
            z = scipy.linalg.lstsq(augmented, np.concatenate((error, np.zeros(N.shape[1]))))[0]
        else:
            largest = np.linalg.norm(M, 2)
            if largest <= RANK_TOLERANCE:
                continue
            z = scipy.linalg.lstsq(M, error, cond=RANK_TOLERANCE / largest)[0]
        x = x + N @ z
    return x


def smallest_projected_singular_value(pairs: Sequence[Pair]) -> float:
    """Smallest singular value above the rank tolerance of any ``A_k N_{k-1}``."""
    n = pairs[0][0].shape[1]
    smallest = np.inf
    higher: list[np.ndarray] = []
    for A, _ in pairs:
        N = scipy.linalg.null_space(np.vstack(higher)) if higher else np.eye(n)
        higher.append(A)
        if N.shape[1] == 0:
            break
        values = np.linalg.svd(A @ N, compute_uv=False)
        kept = values[values > RANK_TOLERANCE]
        if kept.size:
            smallest = min(smallest, float(kept.min()))
    return smallest


def random_pairs(seed: int, n: int = N_DOF) -> list[Pair]:
    """1-5 levels of 1-6 rows: generic, rank-deficient, conflicting (copied rows, new target).

    Draws again (deterministically) until every non-zero projected singular value is >= 1e-2,
    so that an absolute tolerance of 1e-6 is meaningful; near-singular stacks are tested apart.
    """
    rng = np.random.default_rng(seed)
    while True:
        pairs: list[Pair] = []
        for _ in range(int(rng.integers(1, 6))):
            m = int(rng.integers(1, 7))
            kind = rng.random()
            if kind < 0.25:  # rank-deficient level
                rank = int(rng.integers(1, m + 1))
                A = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, n))
            elif kind < 0.4 and pairs:  # conflicts with a higher level: same rows, other target
                source = pairs[int(rng.integers(len(pairs)))][0]
                A = np.vstack((source, rng.standard_normal((m, n))))[:m]
            else:
                A = rng.standard_normal((m, n))
            pairs.append((A, rng.standard_normal(m)))
        if smallest_projected_singular_value(pairs) >= 1e-2:
            return pairs


def assert_solvers_agree(
    pairs: Sequence[Pair],
    damping: float = 0.0,
    atol: float = 1e-6,
    backends: Sequence[str] = ("proxsuite",),
) -> np.ndarray:
    """Check RecursiveSolver, HQPSolver(backends) and the reference on equality levels ``pairs``.

    The tolerance is absolute for ``|dq| <= 1`` and relative beyond. Returns the reference dq.
    """
    levels = [Level.equality(A, b, name=f"L{k}") for k, (A, b) in enumerate(pairs)]
    expected = lexicographic_reference(pairs, damping)
    scale = max(1.0, float(np.linalg.norm(expected)))
    results = {"recursive": solver("recursive", damping).solve(levels)}
    results.update({backend: solver(backend, damping).solve(levels) for backend in backends})
    for name, result in results.items():
        assert result.success, f"{name}: {result.message}"
        assert np.isfinite(result.dq).all()
        error = float(np.abs(result.dq - expected).max())
        assert error <= atol * scale, f"{name} differs from the reference by {error:.3e}"
        reference_residuals = [np.linalg.norm(A @ expected - b) for A, b in pairs]
        np.testing.assert_allclose(result.residuals, reference_residuals, atol=atol * scale)
    return expected


@pytest.mark.parametrize("damping", DAMPINGS)
@pytest.mark.parametrize("seed", range(250))
def test_random_equality_stacks_agree(seed: int, damping: float) -> None:
    assert_solvers_agree(random_pairs(seed), damping)


@pytest.mark.parametrize("damping", DAMPINGS)
@pytest.mark.parametrize("seed", range(1000, 1030))
def test_random_equality_stacks_agree_other_backends(seed: int, damping: float) -> None:
    assert_solvers_agree(random_pairs(seed), damping, backends=("daqp", "quadprog", "proxqp"))


def test_reference_is_lexicographically_optimal_by_perturbation() -> None:
    """The reference itself: no perturbation improves a level without hurting one above."""
    rng = np.random.default_rng(7)
    pairs = random_pairs(11)
    expected = lexicographic_reference(pairs)
    residuals = np.array([np.linalg.norm(A @ expected - b) for A, b in pairs])
    for _ in range(200):
        candidate = expected + 1e-3 * rng.standard_normal(N_DOF)
        values = np.array([np.linalg.norm(A @ candidate - b) for A, b in pairs])
        first_change = np.flatnonzero(np.abs(values - residuals) > 1e-12)
        assert first_change.size and values[first_change[0]] > residuals[first_change[0]]


@pytest.mark.parametrize("damping", DAMPINGS)
@pytest.mark.parametrize("seed", range(20))
def test_lower_level_never_changes_higher_task_values(seed: int, damping: float) -> None:
    rng = np.random.default_rng(500 + seed)
    top = (rng.standard_normal((3, N_DOF)), rng.standard_normal(3))
    middle = (rng.standard_normal((2, N_DOF)), rng.standard_normal(2))
    variants = [
        [top, middle],
        [top, middle, (rng.standard_normal((6, N_DOF)), rng.standard_normal(6))],
        [top, middle, (rng.standard_normal((8, N_DOF)), rng.standard_normal(8))],
    ]
    for kind in ("recursive", "proxsuite"):
        values = []
        for pairs in variants:
            levels = [Level.equality(A, b) for A, b in pairs]
            dq = solver(kind, damping).solve(levels).dq
            values.append(np.concatenate((top[0] @ dq, middle[0] @ dq)))
        for value in values[1:]:
            np.testing.assert_allclose(value, values[0], atol=1e-7)


@pytest.mark.parametrize("kind", ["recursive", "proxsuite", "daqp"])
def test_exhausted_null_space_gives_zero_step(kind: str) -> None:
    """A level inside the span of the levels above (up to 1e-12) must not move dq at all."""
    rng = np.random.default_rng(3)
    A_top = rng.standard_normal((N_DOF, N_DOF))
    top = Level.equality(A_top, rng.standard_normal(N_DOF))
    duplicate = A_top[:3] + 1e-12 * rng.standard_normal((3, N_DOF))
    alone = solver(kind, 0.0).solve([top]).dq
    result = solver(kind, 0.0).solve([top, Level.equality(duplicate, [5.0, -5.0, 5.0])])
    np.testing.assert_allclose(result.dq, alone, atol=1e-8)
    assert result.unmet_level == 1


@pytest.mark.parametrize("kind", ["recursive", "proxsuite", "daqp"])
def test_empty_levels(kind: str) -> None:
    empty = Level.equality(np.zeros((0, N_DOF)), np.zeros(0), name="empty")
    result = solver(kind, 0.0).solve([empty, empty])
    assert result.success
    np.testing.assert_array_equal(result.dq, np.zeros(N_DOF))
    task = Level.equality(np.eye(N_DOF)[:2], [1.0, 2.0], name="task")
    result = solver(kind, 0.0).solve([empty, task, empty])
    np.testing.assert_allclose(result.dq, [1.0, 2.0, 0, 0, 0, 0, 0, 0], atol=1e-8)
    assert [report.name for report in result.levels] == ["empty", "task", "empty"]
    assert result.unmet_level is None and result.unmet_by == 0.0


def test_damped_step_formula_single_level() -> None:
    """Damped least squares: dq = A^T (A A^T + lambda^2 I)^-1 b (closed form)."""
    rng = np.random.default_rng(5)
    A, b = rng.standard_normal((3, N_DOF)), rng.standard_normal(3)
    expected = A.T @ np.linalg.solve(A @ A.T + 0.01 * np.eye(3), b)
    for kind in ("recursive", "proxsuite"):
        dq = solver(kind, 0.1).solve([Level.equality(A, b)]).dq
        np.testing.assert_allclose(dq, expected, atol=1e-7)


def test_report_fields() -> None:
    rng = np.random.default_rng(2)
    pairs = [(rng.standard_normal((6, N_DOF)), rng.standard_normal(6)) for _ in range(2)]
    levels = [
        Level.equality(A, b, name=name)
        for (A, b), name in zip(pairs, ["ee", "posture"], strict=True)
    ]
    for kind in ("recursive", "proxsuite"):
        result = solver(kind, 0.0).solve(levels)
        assert result.status == "optimal" and result.success and result.message == ""
        assert result.solver in ("recursive", "hqp[proxsuite]")
        assert result.unmet_level == 1 and result.unmet_by == pytest.approx(result.residuals[1])
        assert result.levels[0].satisfied and not result.levels[1].satisfied
        assert not result.levels[0].active.any()  # equality rows are never "active"
        assert result.iterations >= 1 and result.solve_time > 0.0
        with pytest.raises(ValueError):
            result.dq[0] = 1.0
