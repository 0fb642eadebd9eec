"""ProxQP backend: ``proxsuite.proxqp.dense.QP`` objects kept per shape, cold-started every time.

A QP object is allocated once per ``(variables, constraints)`` shape and re-initialised with
each problem (no warm start from an earlier problem: the answer must not depend on history).
ProxQP's last bits depend on memory layout, so the cascade polishes its answer in closed form
(:mod:`tpqp.solvers.hqp.shortcut`) before using it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tpqp.solvers.backends import QPOutcome, QPProblem, QPSettings

__all__ = ["ProxQPBackend"]

INNER_ITERATIONS = 10  # ProxQP inner iterations per outer one
CACHE_SIZE = 64  # QP objects kept (one per shape)


class ProxQPBackend:
    """Dense ProxQP with one QP object per shape (allocated once, re-initialised per solve)."""

    def __init__(self) -> None:
        self._objects: dict[tuple[int, int], Any] = {}

    def solve(self, problem: QPProblem, settings: QPSettings, *, loose: bool = False) -> QPOutcome:
        """Solve ``problem`` from a cold start; ``loose`` asks 10x looser accuracy."""
        from proxsuite import proxqp

        n_var, n_in = problem.H.shape[0], problem.C.shape[0]
        key = (n_var, n_in)
        qp = self._objects.get(key)
        if qp is None:
            if len(self._objects) >= CACHE_SIZE:
                self._objects.clear()
            qp = self._objects[key] = proxqp.dense.QP(n_var, 0, n_in)
            qp.settings.verbose = False
            qp.settings.compute_timings = False
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter_in = INNER_ITERATIONS
            # without the duality-gap test ProxQP may stop with a nearly-active row off by ~mu_in
            qp.settings.check_duality_gap = True
            qp.settings.eps_duality_gap_rel = 0.0
            qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        factor = 10.0 if loose else 1.0
        qp.settings.eps_abs = factor * settings.eps_abs
        qp.settings.eps_duality_gap_abs = factor * settings.duality_gap
        # ProxQP caps outer iterations; each runs up to INNER_ITERATIONS inner ones, and
        # info.iter counts the inner ones: the cap keeps their total within max_iter
        qp.settings.max_iter = max(1, settings.max_iter // INNER_ITERATIONS)
        C = problem.C if n_in else None
        lower = problem.lower if n_in else None
        upper = problem.upper if n_in else None
        qp.init(problem.H, problem.g, None, None, C, lower, upper)
        qp.solve()
        info = qp.results.info
        found = info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
        x = np.array(qp.results.x, dtype=np.float64)
        z = np.array(qp.results.z, dtype=np.float64) if n_in else np.zeros(0)
        return QPOutcome(x, z, int(info.iter), bool(found), str(info.status.name))
