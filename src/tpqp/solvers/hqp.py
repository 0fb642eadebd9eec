"""Hierarchical QP: a lexicographic cascade of QPs with native inequalities at every level.

Level :math:`k` (rows :math:`l_k \\le A_k \\dot q \\le u_k`, :math:`m_k` rows) is solved over
:math:`x = (\\dot q, w)`, :math:`w \\in \\mathbb{R}^{m_k}`:

.. math::

    \\min_{\\dot q, w} \\; \\|w\\|^2 + \\lambda^2 \\|\\dot q - \\dot q_{k-1}\\|^2
    \\quad \\text{s.t.} \\quad l_k \\le A_k \\dot q + w \\le u_k, \\qquad
    l'_j \\le A_j \\dot q \\le u'_j \\;\\; (j < k),

where :math:`w` is the signed violation (0 for a row inside its set) and every higher level is
kept at its optimum through relaxed bounds :math:`l'_j = \\min(l_j, a_j)`,
:math:`u'_j = \\max(u_j, a_j)`, :math:`a_j = A_j \\dot q_j^*`. A met inequality keeps its bounds,
a violated one cannot get worse, an equality row is fixed at :math:`a_j` (equality block, rows
orthonormalised by an SVD so that rank-deficient stacks stay consistent and independent). The
optimal slack is unique, so the cascade does not depend on which minimiser a backend returns.

With :math:`\\lambda = 0` one last QP, :math:`\\min \\|\\dot q\\|^2` subject to every level's
relaxed bounds, picks the least-norm lexicographic optimum (the exact recursion's answer for
equality levels). With :math:`\\lambda > 0` the per-level regularisation is the damped recursion
and there is no final QP.

Backends: ``"proxsuite"`` uses ``proxsuite.proxqp.dense.QP`` objects cached per problem shape and
warm-started from their previous result; any other name goes through ``qpsolvers`` (two-sided
rows split into one-sided ones; backends that need a strictly convex Hessian get
``regularization`` :math:`\\epsilon \\|\\dot q - \\dot q_{k-1}\\|^2` added when
:math:`\\lambda = 0`).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tpqp.errors import UnknownBackendError
from tpqp.levels import FloatArray, Level, check_levels
from tpqp.solvers.base import Solver, SolveResult, build_result
from tpqp.solvers.linalg import row_space_basis
from tpqp.solvers.recursive import SolverSettingsError, check_nonnegative

__all__ = ["HQPSolver", "StageFailedError"]

NATIVE_BACKEND = "proxsuite"
# qpsolvers backends that accept a positive semi-definite Hessian; the others get regularised.
SEMIDEFINITE_BACKENDS = frozenset(
    {"proxsuite", "proxqp", "osqp", "clarabel", "piqp", "scs", "ecos", "cvxopt", "qpalm", "highs"}
)
DEFAULT_REGULARIZATION = 1e-8


class StageFailedError(Exception):
    """Internal: one QP of the cascade did not solve (caught by the solver, never escapes)."""


@dataclass
class _QP:
    """Dense QP: min 0.5 x^T H x + g^T x subject to E x = e and lower <= C x <= upper."""

    H: FloatArray
    g: FloatArray
    E: FloatArray
    e: FloatArray
    C: FloatArray
    lower: FloatArray
    upper: FloatArray


@dataclass
class _Fixed:
    """Constraints that keep the levels solved so far at their optimum."""

    equality_rows: list[FloatArray]
    equality_values: list[FloatArray]
    inequality_rows: list[FloatArray]
    inequality_lower: list[FloatArray]
    inequality_upper: list[FloatArray]

    def stacked(self, n: int, rank_tolerance: float) -> tuple[FloatArray, ...]:
        """``(E, e, C, l, u)`` over ``dq`` with the equality rows orthonormalised."""
        if self.equality_rows:
            E, e = row_space_basis(
                np.vstack(self.equality_rows),
                np.concatenate(self.equality_values),
                rank_tolerance,
            )
        else:
            E, e = np.zeros((0, n)), np.zeros(0)
        if self.inequality_rows:
            C = np.vstack(self.inequality_rows)
            lower = np.concatenate(self.inequality_lower)
            upper = np.concatenate(self.inequality_upper)
        else:
            C, lower, upper = np.zeros((0, n)), np.zeros(0), np.zeros(0)
        return E, e, C, lower, upper

    def keep(self, level: Level, reached: FloatArray) -> None:
        """Add ``level``'s rows held at the values ``reached = A dq*`` (relaxed bounds)."""
        equality = level.equality_mask
        if equality.any():
            self.equality_rows.append(level.A[equality])
            self.equality_values.append(reached[equality])
        inequality = level.inequality_mask & (np.isfinite(level.lower) | np.isfinite(level.upper))
        if inequality.any():
            self.inequality_rows.append(level.A[inequality])
            self.inequality_lower.append(np.minimum(level.lower[inequality], reached[inequality]))
            self.inequality_upper.append(np.maximum(level.upper[inequality], reached[inequality]))


def _available_backends() -> list[str]:
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        return [NATIVE_BACKEND]
    return [NATIVE_BACKEND, *qpsolvers.available_solvers]


class HQPSolver(Solver):
    """Lexicographic cascade of QPs (see module docstring).

    Args:
        backend: ``"proxsuite"`` (native dense ProxQP, cached and warm-started) or the name of an
            installed ``qpsolvers`` backend (``"daqp"``, ``"quadprog"``, ``"osqp"``,
            ``"proxqp"``...).
        damping: :math:`\\lambda \\ge 0`, weight of :math:`\\|\\dot q - \\dot q_{k-1}\\|` per level.
        eps_abs: Absolute accuracy asked of the backend (where it has such a setting).
        max_iter: Iteration cap of every QP (where the backend has one).
        rank_tolerance: Singular-value cut-off used to orthonormalise the fixed equality rows.
        regularization: :math:`\\epsilon` added on ``dq`` when :math:`\\lambda = 0` for backends
            that need a strictly convex Hessian; None picks 0 for semi-definite-capable backends
            and ``1e-8`` for the others (daqp, quadprog...). Its bias is removed by up to
            ``proximal_steps`` proximal-point re-solves centred on the last ``dq``.
        tolerance: Residual below which a level counts as met (reports).
        cache_size: Number of proxsuite QP objects kept (one per stage and shape).
        proximal_steps: Cap on proximal-point re-solves per level (regularised backends only):
            each contracts the regularisation error by
            :math:`\\epsilon / (\\sigma^2 + \\epsilon)`.

    Raises:
        UnknownBackendError: ``backend`` is neither proxsuite nor an installed qpsolvers backend.
        SolverSettingsError: a setting out of range.
    """

    def __init__(
        self,
        backend: str = NATIVE_BACKEND,
        damping: float = 0.0,
        eps_abs: float = 1e-9,
        max_iter: int = 1000,
        rank_tolerance: float = 1e-9,
        regularization: float | None = None,
        tolerance: float = 1e-6,
        cache_size: int = 64,
        proximal_steps: int = 5,
    ) -> None:
        available = _available_backends()
        if backend not in available:
            raise UnknownBackendError(
                f"unknown or uninstalled QP backend {backend!r}; available: {', '.join(available)}"
            )
        self.backend = backend
        self.damping = check_nonnegative("damping", damping)
        self.eps_abs = check_nonnegative("eps_abs", eps_abs, strict=True)
        self.rank_tolerance = check_nonnegative("rank_tolerance", rank_tolerance, strict=True)
        self.tolerance = check_nonnegative("tolerance", tolerance)
        if int(max_iter) != max_iter or max_iter < 1:
            raise SolverSettingsError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        self.max_iter = int(max_iter)
        if regularization is None:
            regularization = 0.0 if backend in SEMIDEFINITE_BACKENDS else DEFAULT_REGULARIZATION
        self.regularization = check_nonnegative("regularization", regularization)
        self.cache_size = max(1, int(cache_size))
        self.proximal_steps = max(0, int(proximal_steps))
        self._cache: OrderedDict[tuple[object, ...], Any] = OrderedDict()

    @property
    def name(self) -> str:
        return f"hqp[{self.backend}]"

    # -- cascade --------------------------------------------------------------------------------
    def solve(self, levels: Sequence[Level]) -> SolveResult:
        """Solve the hierarchy by the QP cascade (see module docstring)."""
        started = time.perf_counter()
        n = check_levels(levels)
        level_list = list(levels)
        fixed = _Fixed([], [], [], [], [])
        dq = np.zeros(n)
        iterations, failure = 0, ""
        weight = self.damping**2 if self.damping > 0.0 else self.regularization
        try:
            for index, level in enumerate(level_list):
                if level.m == 0:
                    continue
                label = f"level {index} {level.name!r}"
                problem = self._level_qp(level, fixed, dq, weight)
                x, used = self._solve_qp(("level", index), problem, label)
                iterations += used
                if self.damping == 0.0 and weight > 0.0:
                    # proximal-point refinement removes the bias of the regularisation
                    for _ in range(self.proximal_steps):
                        problem = self._level_qp(level, fixed, x[:n], weight)
                        refined, used = self._solve_qp(("level", index), problem, label)
                        iterations += used
                        change = float(np.abs(refined - x).max())
                        x = refined
                        if change <= self.eps_abs:
                            break
                dq = x[:n]
                fixed.keep(level, level.A @ dq)
            if self.damping == 0.0 and (fixed.equality_rows or fixed.inequality_rows):
                E, e, C, lower, upper = fixed.stacked(n, self.rank_tolerance)
                problem = _QP(np.eye(n), np.zeros(n), E, e, C, lower, upper)
                x, used = self._solve_qp(("least-norm",), problem, "least-norm stage")
                iterations += used
                dq = x
        except StageFailedError as error:
            failure = str(error)
        return build_result(
            level_list,
            dq,
            solver=self.name,
            tolerance=self.tolerance,
            started=started,
            iterations=iterations,
            failure=failure,
        )

    def _level_qp(self, level: Level, fixed: _Fixed, previous: FloatArray, weight: float) -> _QP:
        """QP of one level over ``x = (dq, w)``."""
        n, m = level.n, level.m
        E_fixed, e_fixed, C_fixed, l_fixed, u_fixed = fixed.stacked(n, self.rank_tolerance)
        equality = level.equality_mask
        inequality = ~equality
        slack = np.eye(m)
        H = np.diag(np.concatenate((np.full(n, weight), np.ones(m))))
        g = np.concatenate((-weight * previous, np.zeros(m)))
        E = np.block(
            [[E_fixed, np.zeros((E_fixed.shape[0], m))], [level.A[equality], slack[equality]]]
        )
        e = np.concatenate((e_fixed, level.lower[equality]))
        C = np.block(
            [[C_fixed, np.zeros((C_fixed.shape[0], m))], [level.A[inequality], slack[inequality]]]
        )
        lower = np.concatenate((l_fixed, level.lower[inequality]))
        upper = np.concatenate((u_fixed, level.upper[inequality]))
        return _QP(H, g, E, e, C, lower, upper)

    # -- backends -------------------------------------------------------------------------------
    def _solve_qp(
        self, stage: tuple[object, ...], problem: _QP, label: str
    ) -> tuple[FloatArray, int]:
        """Solve one QP; return ``(x, iterations)`` or raise StageFailedError naming the stage."""
        if self.backend == NATIVE_BACKEND:
            x, used = self._solve_proxsuite(stage, problem, label)
        else:
            x, used = self._solve_qpsolvers(problem, label)
        if not np.isfinite(x).all():
            raise StageFailedError(f"{label}: {self.backend} returned a non-finite solution")
        return x, used

    def _solve_proxsuite(
        self, stage: tuple[object, ...], problem: _QP, label: str
    ) -> tuple[FloatArray, int]:
        from proxsuite import proxqp

        n_var, n_eq, n_in = problem.H.shape[0], problem.E.shape[0], problem.C.shape[0]
        key = (*stage, n_var, n_eq, n_in)
        E = problem.E if n_eq else None
        e = problem.e if n_eq else None
        C = problem.C if n_in else None
        lower = problem.lower if n_in else None
        upper = problem.upper if n_in else None
        qp = self._cache.get(key)
        if qp is None:
            qp = proxqp.dense.QP(n_var, n_eq, n_in)
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.max_iter_in = self.max_iter
            qp.settings.verbose = False
            qp.settings.compute_timings = False
            qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            qp.init(problem.H, problem.g, E, e, C, lower, upper)
            qp.solve()
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._cache[key] = qp
            if len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
            qp.update(problem.H, problem.g, E, e, C, lower, upper, update_preconditioner=True)
            qp.solve()
        info = qp.results.info
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            if qp.settings.initial_guess == proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT:
                # a stale warm start can stall ProxQP: retry once from scratch before failing
                qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.solve()
                qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                info = qp.results.info
            if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
                raise StageFailedError(
                    f"{label}: proxsuite status {info.status.name} after {info.iter} iterations "
                    f"(max_iter = {self.max_iter})"
                )
        return np.array(qp.results.x, dtype=np.float64), int(info.iter)

    def _solve_qpsolvers(self, problem: _QP, label: str) -> tuple[FloatArray, int]:
        import qpsolvers

        upper_rows = np.isfinite(problem.upper)
        lower_rows = np.isfinite(problem.lower)
        G = np.vstack((problem.C[upper_rows], -problem.C[lower_rows]))
        h = np.concatenate((problem.upper[upper_rows], -problem.lower[lower_rows]))
        qp = qpsolvers.Problem(
            problem.H,
            problem.g,
            G if G.shape[0] else None,
            h if G.shape[0] else None,
            problem.E if problem.E.shape[0] else None,
            problem.e if problem.E.shape[0] else None,
        )
        try:
            solution = qpsolvers.solve_problem(qp, solver=self.backend, **self._backend_settings())
        except Exception as error:  # backends raise their own types (ValueError, ...)
            raise StageFailedError(
                f"{label}: {self.backend} raised {type(error).__name__}: {error}"
            ) from None
        if not solution.found or solution.x is None:
            raise StageFailedError(f"{label}: {self.backend} found no solution")
        return np.asarray(solution.x, dtype=np.float64), 1

    def _backend_settings(self) -> dict[str, Any]:
        """Accuracy and iteration caps in each qpsolvers backend's own vocabulary."""
        if self.backend == "daqp":
            return {"iter_limit": self.max_iter, "eps_prox": 0.0}
        if self.backend == "osqp":
            return {
                "max_iter": self.max_iter,
                "eps_abs": self.eps_abs,
                "eps_rel": 0.0,
                "polishing": True,
            }
        if self.backend == "proxqp":
            return {"max_iter": self.max_iter, "eps_abs": self.eps_abs, "eps_rel": 0.0}
        return {}
