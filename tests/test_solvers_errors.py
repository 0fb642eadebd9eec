"""Bad input gives clear errors; a solver never returns NaN and never hangs."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from tpqp.errors import LevelError, SolverError, UnknownBackendError
from tpqp.levels import Level
from tpqp.solvers import (
    SOLVER_NAMES,
    HQPSolver,
    RecursiveSolver,
    Solver,
    SolverSettingsError,
    make_solver,
)

INF = np.inf
N_DOF = 8


def all_solvers() -> list[Solver]:
    return [RecursiveSolver(), HQPSolver(), HQPSolver(backend="daqp"), HQPSolver(damping=0.1)]


def hierarchy(seed: int = 0) -> list[Level]:
    rng = np.random.default_rng(seed)
    return [
        Level(np.eye(N_DOF), -0.2 * np.ones(N_DOF), 0.2 * np.ones(N_DOF), name="box"),
        Level.equality(rng.standard_normal((6, N_DOF)), 3 * rng.standard_normal(6), name="ee"),
        Level.equality(np.eye(N_DOF), rng.standard_normal(N_DOF), name="posture"),
    ]


@pytest.mark.parametrize("solver", all_solvers(), ids=lambda solver: solver.name)
def test_dimension_mismatch_names_the_level(solver: Solver) -> None:
    levels = [Level.equality(np.ones((2, N_DOF)), [0.0, 1.0], name="ee")]
    levels.append(Level.equality(np.ones((1, N_DOF + 1)), [0.0], name="yaw"))
    with pytest.raises(LevelError, match=r"level 1 \('yaw'\) has n = 9 columns.*'ee'.*n = 8"):
        solver.solve(levels)


@pytest.mark.parametrize("solver", all_solvers(), ids=lambda solver: solver.name)
def test_not_levels_and_no_levels(solver: Solver) -> None:
    with pytest.raises(LevelError, match="not a Level"):
        solver.solve([np.eye(3)])  # type: ignore[list-item]
    with pytest.raises(LevelError, match="no levels"):
        solver.solve([])


def test_nan_and_inf_rejected_at_level_construction() -> None:
    with pytest.raises(LevelError, match="'ee'.*NaN in row 1"):
        Level.equality(np.array([[1.0, 0.0], [np.nan, 1.0]]), [0.0, 0.0], name="ee")
    with pytest.raises(LevelError, match="'ee'.*inf in row 0"):
        Level.equality(np.array([[np.inf, 0.0]]), [0.0], name="ee")
    with pytest.raises(LevelError, match="lower is NaN"):
        Level.equality(np.eye(2), [np.nan, 0.0], name="ee")


def test_unknown_backend_lists_the_available_ones() -> None:
    with pytest.raises(UnknownBackendError, match="'gurobi-nope'") as info:
        HQPSolver(backend="gurobi-nope")
    message = str(info.value)
    assert "proxsuite" in message
    for name in qpsolvers.available_solvers:
        assert name in message
    assert isinstance(info.value, SolverError) and isinstance(info.value, ValueError)


def test_make_solver() -> None:
    assert isinstance(make_solver("recursive", damping=0.05), RecursiveSolver)
    hqp = make_solver("HQP", backend="daqp")
    assert isinstance(hqp, HQPSolver) and hqp.name == "hqp[daqp]"
    assert SOLVER_NAMES == ("recursive", "hqp")
    with pytest.raises(UnknownBackendError, match="unknown solver 'sot'.*recursive, hqp"):
        make_solver("sot")
    with pytest.raises(UnknownBackendError, match="'nope'"):
        make_solver("hqp", backend="nope")
    with pytest.raises(TypeError):
        make_solver("recursive", backend="daqp")


@pytest.mark.parametrize(
    ("factory", "fragment"),
    [
        (lambda: RecursiveSolver(damping=-0.1), "damping"),
        (lambda: RecursiveSolver(damping=np.nan), "damping"),
        (lambda: RecursiveSolver(rank_tolerance=0.0), "rank_tolerance"),
        (lambda: RecursiveSolver(max_passes=0), "max_passes"),
        (lambda: HQPSolver(eps_abs=0.0), "eps_abs"),
        (lambda: HQPSolver(max_iter=0), "max_iter"),
        (lambda: HQPSolver(damping=-1.0), "damping"),
        (lambda: HQPSolver(margin=-1e-9), "margin"),
    ],
)
def test_bad_settings(factory: object, fragment: str) -> None:
    with pytest.raises(SolverSettingsError, match=fragment):
        factory()  # type: ignore[operator]


@pytest.mark.filterwarnings("ignore")  # osqp and qpsolvers warn about the cap and sparsity
@pytest.mark.parametrize("backend", ["proxsuite", "proxqp", "osqp"])
def test_iteration_cap_gives_failed_status_not_nan(backend: str) -> None:
    # closed_form=False: the native backend would solve this stack without any QP
    solver = HQPSolver(backend=backend, max_iter=1, closed_form=False)
    result = solver.solve(hierarchy())
    assert result.status == "failed" and not result.success
    assert "level 0 'box'" in result.message or "level 1 'ee'" in result.message
    assert np.isfinite(result.dq).all() and result.dq.shape == (N_DOF,)
    assert len(result.levels) == 3 and np.isfinite(result.residuals).all()


def test_failure_keeps_the_last_good_partial_solution() -> None:
    """quadprog needs a positive definite Hessian: without regularisation the level QP with a
    zero Hessian block is refused; dq is then the solution of the levels solved before."""
    top = Level.equality(np.eye(N_DOF)[:2], [0.5, -0.5], name="top")
    sets = Level(np.eye(N_DOF)[2:4], [-INF, -INF], [-1.0, 1.0], name="sets")
    solver = HQPSolver(backend="quadprog", regularization=0.0)
    result = solver.solve([top, sets])
    assert result.status == "failed"
    assert "quadprog" in result.message
    np.testing.assert_allclose(result.dq, np.zeros(N_DOF), atol=1e-12)
    regularised = HQPSolver(backend="quadprog").solve([top, sets])
    assert regularised.success, regularised.message
    np.testing.assert_allclose(regularised.dq[:4], [0.5, -0.5, -1.0, 0.0], atol=1e-6)


def test_recursive_pass_cap() -> None:
    """At the pass cap the velocity is projected on the sets of the leading set-based
    levels: status suboptimal, the cap named, the first level met."""
    result = RecursiveSolver(max_passes=1).solve(hierarchy())
    assert result.status == "suboptimal" and "max_passes = 1" in result.message
    assert "projected on the sets of levels 0 to 0" in result.message
    assert result.levels[0].residual <= 1e-9
    assert np.isfinite(result.dq).all()
    paper = RecursiveSolver(max_passes=1, activation="paper").solve(hierarchy())
    assert paper.status == "failed" and "max_passes = 1" in paper.message
    assert RecursiveSolver().solve(hierarchy()).success


def _scaled_stack(scale: float) -> list[Level]:
    A = np.random.default_rng(1).standard_normal((6, N_DOF)) * scale
    return [
        Level(A[:2], [-INF, -1.0], [1.0, INF], name="sets"),
        Level.equality(A[2:], np.ones(4), name="task"),
        Level.equality(np.eye(N_DOF), 1e3 * np.ones(N_DOF), name="posture"),
    ]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflow inside numpy at 1e-200
@pytest.mark.parametrize("scale", [1e-200, 1e-12, 1e12, 1e149])
@pytest.mark.parametrize("solver", all_solvers(), ids=lambda solver: solver.name)
def test_extreme_scales_never_give_nan(solver: Solver, scale: float) -> None:
    # entries up to about 3.5 * scale: 1e149 is the largest scale within MAX_MAGNITUDE
    result = solver.solve(_scaled_stack(scale))
    assert result.status in ("optimal", "failed")
    assert np.isfinite(result.dq).all()
    assert np.isfinite(result.residuals).all() or result.status == "failed"


@pytest.mark.parametrize("scale", [1e150, 1e300])
def test_scales_whose_squares_overflow_are_refused_at_the_level(scale: float) -> None:
    with pytest.raises(LevelError, match=r"level 'sets': A\[0, \d\] = .* is beyond \+-1e\+150"):
        _scaled_stack(scale)


@pytest.mark.parametrize("solver", all_solvers(), ids=lambda solver: solver.name)
def test_nearly_singular_stack_stays_bounded(solver: Solver) -> None:
    """Two tasks whose rows differ by 1e-10: the exact recursion sees a rank drop (zero step,
    not a 1e10 amplification); the damped and QP solvers stay bounded too."""
    rng = np.random.default_rng(4)
    row = rng.standard_normal((1, N_DOF))
    first = Level.equality(row, [1.0], name="first")
    second = Level.equality(row + 1e-10 * rng.standard_normal((1, N_DOF)), [2.0], name="second")
    result = solver.solve([first, second])
    assert result.success, result.message
    assert np.linalg.norm(result.dq) < 10.0
    if getattr(solver, "damping", 0.0) == 0.0:
        assert result.levels[0].residual < 1e-6


@pytest.mark.parametrize("damping", [0.0, 0.1])
def test_cached_warm_started_qps_give_the_same_answer_as_fresh_ones(damping: float) -> None:
    """ProxQP objects are cached per stage and shape and warm-started: results must not depend
    on what was solved before."""
    shared = HQPSolver(damping=damping)
    stacks = [hierarchy(seed) for seed in (1, 2, 1, 3, 2)]
    for levels in stacks:
        reused = shared.solve(levels)
        fresh = HQPSolver(damping=damping).solve(levels)
        assert reused.success and fresh.success
        np.testing.assert_allclose(reused.dq, fresh.dq, atol=1e-7)
