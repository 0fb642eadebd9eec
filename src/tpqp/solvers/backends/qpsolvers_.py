"""Any installed ``qpsolvers`` backend (two-sided rows split into one-sided ones)."""

from __future__ import annotations

from typing import Any

import numpy as np

from tpqp.solvers.backends import QPOutcome, QPProblem, QPSettings

__all__ = ["backend_settings", "solve"]


def backend_settings(backend: str, settings: QPSettings) -> dict[str, Any]:
    """Accuracy and iteration caps in each qpsolvers backend's own vocabulary."""
    if backend == "daqp":
        return {"iter_limit": settings.max_iter, "eps_prox": 0.0, "primal_tol": settings.eps_abs}
    if backend == "osqp":
        return {
            "max_iter": settings.max_iter,
            "eps_abs": settings.eps_abs,
            "eps_rel": 0.0,
            "polishing": True,
        }
    if backend == "proxqp":
        return {
            "max_iter": settings.max_iter,
            "eps_abs": settings.eps_abs,
            "eps_rel": 0.0,
            "check_duality_gap": True,
            "eps_duality_gap_abs": settings.duality_gap,
            "eps_duality_gap_rel": 0.0,
        }
    return {}


def solve(backend: str, problem: QPProblem, settings: QPSettings) -> QPOutcome:
    """Solve ``problem`` with the qpsolvers backend ``backend`` (one iteration counted)."""
    import qpsolvers

    n_var, n_in = problem.H.shape[0], problem.C.shape[0]
    upper_rows = np.isfinite(problem.upper)
    lower_rows = np.isfinite(problem.lower)
    G = np.vstack((problem.C[upper_rows], -problem.C[lower_rows]))
    h = np.concatenate((problem.upper[upper_rows], -problem.lower[lower_rows]))
    qp = qpsolvers.Problem(
        problem.H, problem.g, G if G.shape[0] else None, h if G.shape[0] else None
    )
    try:
        solution = qpsolvers.solve_problem(
            qp, solver=backend, **backend_settings(backend, settings)
        )
    except Exception as error:  # backends raise their own types (ValueError, ...)
        status = f"raised {type(error).__name__}: {error}"
        return QPOutcome(np.zeros(n_var), np.zeros(n_in), 1, False, status)
    if not solution.found or solution.x is None:
        return QPOutcome(np.zeros(n_var), np.zeros(n_in), 1, False, "found no solution")
    z_rows = np.zeros(n_in)
    if solution.z is not None and np.size(solution.z) == G.shape[0]:
        z = np.asarray(solution.z, dtype=np.float64)
        count = int(upper_rows.sum())
        z_rows[upper_rows] += z[:count]
        z_rows[lower_rows] -= z[count:]
    return QPOutcome(np.asarray(solution.x, dtype=np.float64), z_rows, 1, True, "solved")
