"""HQP off the happy path: the iteration budget, fallbacks and what each status means."""

from __future__ import annotations

import numpy as np
import pytest
from test_hqp_shortcuts import binding_stack, box_and_task

from tpqp.solvers import HQPSolver, SolverSettingsError
from tpqp.solvers.backends import QPOutcome, QPProblem, QPSettings
from tpqp.solvers.backends import daqp as daqp_backend
from tpqp.solvers.backends.proxqp import ProxQPBackend


def _broken(problem: QPProblem, *_: object, **__: object) -> QPOutcome:
    n_var, n_in = problem.H.shape[0], problem.C.shape[0]
    return QPOutcome(np.zeros(n_var), np.zeros(n_in), 3, False, "broken on purpose")


def qp_stack() -> list:
    """A stack whose box stage needs a QP (seed 1: the closed-form guesses run out)."""
    for seed in range(20):
        levels = box_and_task(seed)
        solver = HQPSolver()
        solver.solve(levels)
        if solver.stage_counts["qp"]:
            return levels
    raise AssertionError("no stack needing a QP")  # pragma: no cover


def test_budget_is_one_count_per_solve() -> None:
    levels = binding_stack(3)
    full = HQPSolver().solve(levels)
    assert full.success and full.iterations > 2
    small = HQPSolver(iteration_budget=2).solve(levels)
    assert small.status == "budget_exhausted" and not small.success
    assert "iteration budget of 2" in small.message
    assert np.isfinite(small.dq).all()
    # a stage may finish the guesses it started: the overshoot is bounded by one stage's guesses
    assert small.iterations <= 2 + 10


def test_budget_exhausted_keeps_the_levels_solved_before() -> None:
    levels = qp_stack()
    cascade = HQPSolver().solve(levels)
    for budget in range(1, cascade.iterations + 1):
        result = HQPSolver(iteration_budget=budget).solve(levels)
        assert result.status in ("budget_exhausted", "optimal")
        assert np.isfinite(result.dq).all()
        if result.status == "optimal":
            np.testing.assert_array_equal(result.dq, cascade.dq)


@pytest.mark.parametrize("budget", [0, -1, 2.5])
def test_bad_budget(budget: float) -> None:
    with pytest.raises(SolverSettingsError, match="iteration_budget"):
        HQPSolver(iteration_budget=budget)  # type: ignore[arg-type]


def test_a_daqp_breakdown_is_recovered_by_proxqp_and_reported(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    levels = qp_stack()
    expected = HQPSolver().solve(levels)
    monkeypatch.setattr(daqp_backend, "solve", _broken)
    solver = HQPSolver()
    result = solver.solve(levels)
    assert result.success, result.message
    assert result.fallbacks and all("solved by proxsuite" in f for f in result.fallbacks)
    assert "daqp status broken on purpose" in result.fallbacks[0]
    assert solver.stage_counts["fallback"] >= 1
    np.testing.assert_allclose(result.dq, expected.dq, atol=1e-6)


def test_every_backend_breaking_down_gives_inexact_not_failed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The stage is left where the levels above put dq; the cascade goes on."""
    levels = qp_stack()
    monkeypatch.setattr(daqp_backend, "solve", _broken)
    monkeypatch.setattr(
        ProxQPBackend, "solve", lambda self, problem, settings, **kw: _broken(problem)
    )
    result = HQPSolver().solve(levels)
    assert result.status == "inexact" and not result.success
    assert "level 1 'ee'" in result.message  # the box holds at dq = 0: no QP there
    assert any("stage left at the previous point" in entry for entry in result.fallbacks)
    assert np.isfinite(result.dq).all()
    assert result.levels[0].satisfied  # dq = 0 is inside the box
    pure = HQPSolver(closed_form=False).solve(levels)
    assert pure.status == "failed"  # the pure QP cascade (a reference) does not skip stages


def test_settings_reach_the_daqp_backend() -> None:
    problem = QPProblem(
        H=np.diag([1.0, 0.0]),
        g=np.array([-1.0, -1.0]),
        C=np.array([[1e6, 1e6]]),
        lower=np.array([-np.inf]),
        upper=np.array([1e6]),
    )
    outcome = daqp_backend.solve(problem, QPSettings(eps_abs=1e-9, duality_gap=1e-7, max_iter=50))
    assert outcome.found, outcome.status
    assert outcome.x[0] + outcome.x[1] == pytest.approx(1.0, abs=1e-9)
    assert outcome.z[0] > 0.0  # upper bound active: positive multiplier
