"""Set-based (inequality) levels: HQP lexicographic optimality, recursive set-based activation.

Independent checks: a brute-force active-set enumeration (small problems, unique optimum), the same
cascade solved by other QP backends (daqp, quadprog, proxqp through qpsolvers), and random
perturbations that must never give a lexicographically better residual vector. The differences
between the two solvers (docs/solvers.md) are pinned down by small worked examples.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from test_solvers_equality import solver

from tpqp.levels import Level
from tpqp.solvers import RecursiveSolver

PAPER = RecursiveSolver(activation="paper")

INF = np.inf
N_DOF = 8
FEASIBILITY = 1e-6


def residual_vector(levels: list[Level], dq: np.ndarray) -> np.ndarray:
    return np.array([np.linalg.norm(level.violation(dq)) for level in levels])


def random_set_level(
    rng: np.random.Generator, m: int, n: int, *, center: np.ndarray | None = None, name: str = ""
) -> Level:
    """Rows ``l <= A dq <= u`` around ``A center`` (feasible if ``center`` is given), some open."""
    A = rng.standard_normal((m, n))
    point = rng.standard_normal(n) if center is None else center
    value = A @ point
    lower = value - rng.uniform(0.05, 1.0, m)
    upper = value + rng.uniform(0.05, 1.0, m)
    open_side = rng.integers(0, 3, m)  # 0: two-sided, 1: no lower, 2: no upper
    lower[open_side == 1] = -INF
    upper[open_side == 2] = INF
    return Level(A, lower, upper, name=name)


# -- brute force --------------------------------------------------------------------------------
def brute_force_two_levels(top: Level, task_A: np.ndarray, task_b: np.ndarray) -> np.ndarray:
    """argmin ||task_A x - task_b|| s.t. top's rows, by enumerating active sets (unique optimum).

    ``task_A`` has full column rank, so every equality-constrained subproblem has one solution;
    the optimum is the best feasible one over all choices (free / at lower / at upper) per row.
    """
    n = task_A.shape[1]
    choices = [
        [None]
        + (["lower"] if np.isfinite(top.lower[r]) else [])
        + (["upper"] if np.isfinite(top.upper[r]) else [])
        for r in range(top.m)
    ]
    best, best_value = None, INF
    for assignment in itertools.product(*choices):
        rows = [r for r, side in enumerate(assignment) if side is not None]
        C = top.A[rows]
        d = np.array([top.lower[r] if assignment[r] == "lower" else top.upper[r] for r in rows])
        if rows and np.linalg.matrix_rank(C) < len(rows):
            continue
        k = len(rows)
        kkt = np.block([[2 * task_A.T @ task_A, C.T], [C, np.zeros((k, k))]])
        x = np.linalg.solve(kkt, np.concatenate((2 * task_A.T @ task_b, d)))[:n]
        if np.abs(top.violation(x)).max(initial=0.0) > 1e-9:
            continue
        value = float(np.linalg.norm(task_A @ x - task_b))
        if value < best_value:
            best, best_value = x, value
    assert best is not None
    return best


@pytest.mark.parametrize("backend", ["proxsuite", "daqp", "quadprog"])
@pytest.mark.parametrize("seed", range(40))
def test_hqp_matches_brute_force_active_sets(seed: int, backend: str) -> None:
    rng = np.random.default_rng(seed)
    n = 3
    top = random_set_level(rng, 4, n, center=0.3 * rng.standard_normal(n), name="sets")
    task_A = rng.standard_normal((4, n))
    task_b = 3.0 * rng.standard_normal(4)
    expected = brute_force_two_levels(top, task_A, task_b)
    result = solver(backend).solve([top, Level.equality(task_A, task_b, name="task")])
    assert result.success, result.message
    np.testing.assert_allclose(result.dq, expected, atol=1e-6)
    assert result.levels[0].satisfied


# -- random mixed stacks --------------------------------------------------------------------------
def random_mixed_stack(seed: int) -> list[Level]:
    """Up to 5 levels at n = 8 mixing set-based and equality rows; set levels may be infeasible."""
    rng = np.random.default_rng(seed)
    levels = []
    for index in range(int(rng.integers(2, 6))):
        m = int(rng.integers(1, 7))
        if rng.random() < 0.5:
            center = rng.standard_normal(N_DOF) if rng.random() < 0.7 else None
            levels.append(random_set_level(rng, m, N_DOF, center=center, name=f"set{index}"))
        else:
            A = rng.standard_normal((m, N_DOF))
            levels.append(Level.equality(A, 2.0 * rng.standard_normal(m), name=f"eq{index}"))
    return levels


@pytest.mark.parametrize("seed", range(60))
def test_hqp_backends_agree_on_mixed_stacks(seed: int) -> None:
    """The least-norm lexicographic optimum is unique: every backend must find the same dq."""
    levels = random_mixed_stack(seed)
    results = {
        backend: solver(backend).solve(levels) for backend in ("proxsuite", "daqp", "proxqp")
    }
    reference = results["proxsuite"]
    assert reference.success, reference.message
    scale = max(1.0, float(np.linalg.norm(reference.dq)))
    for backend, result in results.items():
        assert result.success, f"{backend}: {result.message}"
        np.testing.assert_allclose(result.dq, reference.dq, atol=1e-6 * scale, err_msg=backend)
        np.testing.assert_allclose(result.residuals, reference.residuals, atol=1e-6 * scale)


@pytest.mark.parametrize("seed", range(30))
def test_hqp_no_perturbation_is_lexicographically_better(seed: int) -> None:
    levels = random_mixed_stack(100 + seed)
    result = solver("proxsuite").solve(levels)
    assert result.success, result.message
    residuals = result.residuals
    rng = np.random.default_rng(seed)
    steps = rng.standard_normal((400, N_DOF)) * np.logspace(-4, -1, 400)[:, None]
    for step in steps:
        candidate = residual_vector(levels, result.dq + step)
        differs = np.flatnonzero(np.abs(candidate - residuals) > 1e-7)
        if differs.size:
            assert candidate[differs[0]] > residuals[differs[0]], (
                f"perturbation improves level {differs[0]} without hurting a higher one"
            )


@pytest.mark.parametrize("kind", ["recursive", "proxsuite", "daqp"])
@pytest.mark.parametrize("seed", range(25))
def test_feasible_higher_sets_are_kept(kind: str, seed: int) -> None:
    """Box on dq at the top, then a 6D task, a 1-row yaw task and an 8-row posture."""
    rng = np.random.default_rng(200 + seed)
    bound = rng.uniform(0.1, 1.0, N_DOF)
    box = Level(np.eye(N_DOF), -bound, bound, name="box")
    damper = random_set_level(rng, 2, N_DOF, center=np.zeros(N_DOF), name="damper")
    task = Level.equality(rng.standard_normal((6, N_DOF)), 3 * rng.standard_normal(6), name="ee")
    yaw = Level.equality(rng.standard_normal((1, N_DOF)), rng.standard_normal(1), name="yaw")
    posture = Level.equality(np.eye(N_DOF), rng.standard_normal(N_DOF), name="posture")
    for levels in ([box, task, yaw, posture], [box, damper, task, posture]):
        result = solver(kind).solve(levels)
        if levels[1] is damper and kind == "recursive":
            # the damper is feasible with the box (dq = 0): the recursion may miss it, but
            # then it says so
            assert result.success == (result.levels[1].residual <= FEASIBILITY), result.message
            assert result.status in ("optimal", "suboptimal")
        else:
            assert result.success, result.message
        assert np.all(np.abs(result.dq) <= bound + FEASIBILITY)
        assert result.levels[0].satisfied
        if levels[1] is damper and kind != "recursive":  # feasible with the box (dq = 0)
            assert result.levels[1].residual <= FEASIBILITY
        # rows of the box at their bound are reported active, the others not
        at_bound = np.abs(np.abs(result.dq) - bound) <= 1e-6
        np.testing.assert_array_equal(result.levels[0].active, at_bound)


@pytest.mark.parametrize("seed", range(25))
def test_single_set_row_on_top_recursive_equals_hqp(seed: int) -> None:
    """One set-based row above equality tasks: the paper's activation finds the QP optimum."""
    rng = np.random.default_rng(300 + seed)
    row = rng.standard_normal((1, N_DOF))
    limit = Level(row, [-INF], [rng.uniform(0.0, 0.5)], name="limit")
    task = Level.equality(rng.standard_normal((6, N_DOF)), 2 * rng.standard_normal(6), name="ee")
    posture = Level.equality(np.eye(N_DOF), rng.standard_normal(N_DOF), name="posture")
    levels = [limit, task, posture]
    recursive = solver("recursive").solve(levels)
    hqp = solver("proxsuite").solve(levels)
    np.testing.assert_allclose(recursive.dq, hqp.dq, atol=1e-6)
    assert recursive.levels[0].residual <= 1e-9


@pytest.mark.parametrize("kind", ["recursive", "proxsuite"])
@pytest.mark.parametrize("seed", range(15))
def test_lower_levels_never_break_feasible_higher_levels(kind: str, seed: int) -> None:
    rng = np.random.default_rng(400 + seed)
    top = Level.equality(rng.standard_normal((3, N_DOF)), rng.standard_normal(3), name="top")
    sets = random_set_level(rng, 3, N_DOF, center=np.zeros(N_DOF), name="sets")
    variants = [
        [top, sets],
        [top, sets, Level.equality(rng.standard_normal((4, N_DOF)), 5 * rng.standard_normal(4))],
        [top, sets, Level.equality(np.eye(N_DOF), 5 * rng.standard_normal(N_DOF))],
    ]
    values = []
    for levels in variants:
        result = solver(kind).solve(levels)
        assert result.success
        values.append(top.A @ result.dq)
        assert result.levels[1].residual <= FEASIBILITY  # set level feasible together with top
    for value in values[1:]:
        np.testing.assert_allclose(value, values[0], atol=1e-7)


# -- where the solvers legitimately differ -------------------------------------------------------
def test_difference_simultaneous_activation() -> None:
    """The paper's rule activates every violated row at once; the QP keeps only the binding one.

    Level 1: dq1 <= 1 and dq1 + dq2 <= 2.5; level 2: dq = (2, 1). The first pass predicts (2, 1),
    which leaves both sets, so both rows become equalities at their bounds: dq = (1, 1.5). The
    QP optimum is the projection of (2, 1) onto the polytope, (1, 1), where the second row is
    strictly inside (1 + 1 < 2.5) and the task error is smaller (1 < 1.118).
    """
    sets = Level(np.array([[1.0, 0.0], [1.0, 1.0]]), [-INF, -INF], [1.0, 2.5], name="sets")
    task = Level.equality(np.eye(2), [2.0, 1.0], name="task")
    recursive = PAPER.solve([sets, task])
    hqp = solver("proxsuite").solve([sets, task])
    np.testing.assert_allclose(recursive.dq, [1.0, 1.5], atol=1e-9)
    np.testing.assert_allclose(hqp.dq, [1.0, 1.0], atol=1e-7)
    assert recursive.iterations == 2  # one prediction pass, one recomputation
    np.testing.assert_array_equal(recursive.levels[0].active, [True, True])
    np.testing.assert_array_equal(hqp.levels[0].active, [True, False])
    assert hqp.levels[1].residual < recursive.levels[1].residual
    assert recursive.levels[0].satisfied and hqp.levels[0].satisfied


def test_difference_activation_can_exhaust_the_null_space() -> None:
    """Box at the top, a feasible 2-row damper below, then a 6D task and a posture.

    The paper's rule activates every box row that the first prediction violates (here all 8),
    which uses up the null space: the damper, compatible with the box (dq = 0 satisfies
    both), is then violated. The QP cascade activates only the rows it needs and keeps both,
    and so does the tangent-cone rule, which releases the box rows it does not need.
    """
    rng = np.random.default_rng(207)
    bound = rng.uniform(0.1, 1.0, N_DOF)
    box = Level(np.eye(N_DOF), -bound, bound, name="box")
    damper = random_set_level(rng, 2, N_DOF, center=np.zeros(N_DOF), name="damper")
    task = Level.equality(rng.standard_normal((6, N_DOF)), 3 * rng.standard_normal(6), name="ee")
    posture = Level.equality(np.eye(N_DOF), rng.standard_normal(N_DOF), name="posture")
    levels = [box, damper, task, posture]
    recursive = PAPER.solve(levels)
    hqp = solver("proxsuite").solve(levels)
    assert recursive.levels[0].active.all() and recursive.levels[0].satisfied
    assert recursive.unmet_level == 1 and recursive.unmet_by > 1.0
    assert hqp.levels[0].satisfied and hqp.levels[1].residual <= FEASIBILITY
    assert hqp.levels[0].active.sum() == 4
    released = solver("recursive").solve(levels)
    assert released.success, released.message
    assert released.levels[0].satisfied and released.levels[1].residual <= FEASIBILITY
    assert released.levels[0].active.sum() < N_DOF


def test_difference_damped_activation_stops_short_of_the_border() -> None:
    """With damping, an activated row is tracked by damped least squares (recursive): it ends
    inside its set at s^2 / (s^2 + lambda^2) of the border. The QP keeps a met set as a hard
    constraint for lower levels, so the lower task pushes dq exactly onto the border.
    """
    damping = 0.5
    limit = Level(np.array([[1.0, 0.0]]), [-INF], [0.1], name="limit")
    task = Level.equality(np.eye(2), [1.0, 0.0], name="task")
    recursive = solver("recursive", damping).solve([limit, task])
    hqp = solver("proxsuite", damping).solve([limit, task])
    np.testing.assert_allclose(recursive.dq, [0.1 / (1.0 + damping**2), 0.0], atol=1e-9)
    np.testing.assert_allclose(hqp.dq, [0.1, 0.0], atol=1e-7)
    assert recursive.levels[0].satisfied and hqp.levels[0].satisfied


def test_infeasible_set_level_gives_least_violation() -> None:
    """Conflicting sets (x >= 1 and x <= -1): both solvers settle at x = 0, violation sqrt(2)."""
    sets = Level(np.array([[1.0, 0.0], [1.0, 0.0]]), [1.0, -INF], [INF, -1.0], name="sets")
    task = Level.equality(np.array([[0.0, 1.0]]), [3.0], name="task")
    for kind in ("recursive", "paper", "proxsuite", "daqp", "quadprog"):
        result = (PAPER if kind == "paper" else solver(kind)).solve([sets, task])
        if kind in ("recursive", "paper"):  # it cannot prove the level infeasible: it says so
            assert result.status == "suboptimal" and "level 0" in result.message
        else:
            assert result.success, f"{kind}: {result.message}"
        np.testing.assert_allclose(result.dq, [0.0, 3.0], atol=1e-6, err_msg=kind)
        assert result.unmet_level == 0
        assert result.unmet_by == pytest.approx(np.sqrt(2.0), abs=1e-6)
        np.testing.assert_array_equal(result.levels[0].active, [True, True])
        assert result.levels[1].satisfied


def test_state_outside_its_set_is_brought_back_to_the_border() -> None:
    """A set already violated at dq = 0 (lower bound > 0) activates at that bound."""
    recover = Level(np.array([[1.0, 0.0, 0.0]]), [0.3], [0.8], name="recover")
    task = Level.equality(np.array([[1.0, 1.0, 0.0]]), [-1.0], name="task")
    for kind in ("recursive", "proxsuite"):
        result = solver(kind).solve([recover, task])
        np.testing.assert_allclose(result.dq, [0.3, -1.3, 0.0], atol=1e-7, err_msg=kind)


def test_difference_near_singular_task() -> None:
    """sigma = 1e-6 is above the rank tolerance: the exact recursion and ProxQP invert it (a
    1e6 step); a regularised backend (daqp, epsilon = 1e-6) behaves like a small damping there;
    damping gives the same bounded answer in both solvers."""
    A = np.array([[1.0, 0.0, 0.0], [1.0, 1e-6, 0.0]])
    task = [Level.equality(A, [1.0, 2.0], name="task")]
    exact = [solver("recursive").solve(task).dq, solver("proxsuite").solve(task).dq]
    for dq in exact:
        np.testing.assert_allclose(dq, [1.0, 1e6, 0.0], rtol=1e-6)
    regularised = solver("daqp").solve(task)
    assert regularised.success and np.linalg.norm(regularised.dq) < 10.0
    damped = [solver(kind, 0.01).solve(task).dq for kind in ("recursive", "proxsuite")]
    np.testing.assert_allclose(damped[0], damped[1], atol=1e-7)
    assert np.linalg.norm(damped[0]) < 2.0
