"""Hierarchical QP: a lexicographic cascade of QPs with native inequalities at every level.

Level :math:`k` (rows :math:`l_k \\le A_k \\dot q \\le u_k`) is the QP

.. math::

    \\min_{\\dot q, w} \\; \\|w\\|^2 + \\lambda^2 \\|\\dot q - \\dot q_{k-1}\\|^2
    \\quad \\text{s.t.} \\quad l_k \\le A_k \\dot q + w \\le u_k, \\qquad
    l'_j \\le A_j \\dot q \\le u'_j \\;\\; (j < k),

where :math:`w` is the signed violation (0 for a row inside its set) and every higher level is
kept at its optimum through relaxed bounds :math:`l'_j = \\min(l_j, a_j)`,
:math:`u'_j = \\max(u_j, a_j)`, :math:`a_j = A_j \\dot q_j^*`: a met inequality keeps its bounds,
a violated one cannot get worse, an equality row is fixed at :math:`a_j`. The optimal slack is
unique, so the cascade does not depend on which minimiser a backend returns.

Implementation (same optimum, better conditioned): the equality rows fixed so far are not passed
as constraints but eliminated, :math:`\\dot q = \\dot q_{k-1} + Z_{k-1} y` with :math:`Z_{k-1}` an
orthonormal basis of their null space (exact SVD, absolute rank tolerance, as in the recursion),
which keeps them at :math:`a_j` by construction even for rank-deficient stacks; the slack of an
equality row is eliminated too (:math:`w = b - A \\dot q`). Each QP is then

.. math::

    \\min_{y, w_I} \\; \\|\\bar A_E y - e_E\\|^2 + \\|w_I\\|^2 + \\lambda^2 \\|y\\|^2
    \\quad \\text{s.t.} \\quad l_I \\le A_I \\dot q_{k-1} + \\bar A_I y + w_I \\le u_I,
    \\quad \\text{relaxed higher inequality rows},

with :math:`\\bar A = A Z_{k-1}`, only inequality constraints. When the null space is exhausted
(:math:`Z` empty) no QP is solved: the level cannot move :math:`\\dot q`.

With :math:`\\lambda = 0` one last QP, :math:`\\min \\|\\dot q\\|^2` subject to every level's
relaxed bounds, picks the least-norm lexicographic optimum (the exact recursion's answer for
equality levels). With :math:`\\lambda > 0` the per-level regularisation is the damped recursion
and there is no final QP.

Numerics: relaxed inequality bounds kept since stage :math:`j` are widened by
``margin * (k - j)`` at stage :math:`k` (default ``1e-9``) so that every stage is strictly
feasible at the previous solution (active-set backends, and at times ProxQP, report exactly tight
degenerate constraint sets as infeasible). Backends that need a strictly convex Hessian (daqp,
quadprog) get :math:`\\epsilon \\|y - y_c\\|^2` when :math:`\\lambda = 0`, with proximal-point
re-solves (:math:`y_c` = last solution) that remove its bias.

Stages without active constraints are solved in closed form (native backend, unless
regularised): a set-based level whose rows already hold at :math:`\\dot q_{k-1}` (step 0), an
equality level whose least-squares step keeps the held rows within their bounds, and the
least-norm stage when the projection of :math:`\\dot q` keeps them too. A convex QP whose
unconstrained minimiser is feasible has it as its optimum, so the cascade is unchanged; each
such stage counts as one iteration.

Backends: ``"proxsuite"`` uses ``proxsuite.proxqp.dense.QP`` objects cached per stage and shape
and warm-started from their previous result; any other name goes through ``qpsolvers``
(two-sided rows split into one-sided ones).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tpqp.errors import UnknownBackendError
from tpqp.levels import FloatArray, Level, check_levels
from tpqp.solvers.base import Solver, SolveResult, build_result
from tpqp.solvers.linalg import full_svd, null_space_update, spectral_norm
from tpqp.solvers.recursive import SolverSettingsError, check_nonnegative

__all__ = ["HQPSolver"]

NATIVE_BACKEND = "proxsuite"
# qpsolvers backends that accept a positive semi-definite Hessian; the others get regularised.
SEMIDEFINITE_BACKENDS = frozenset(
    {"proxsuite", "proxqp", "osqp", "clarabel", "piqp", "scs", "ecos", "cvxopt", "qpalm", "highs"}
)
DEFAULT_REGULARIZATION = 1e-6
DEFAULT_MARGIN = 1e-9
INNER_ITERATIONS = 50  # ProxQP inner iterations per outer one (bounds the solve time)


class StageFailedError(Exception):
    """Internal: one QP of the cascade did not solve (caught by the solver, never escapes)."""


@dataclass
class _QP:
    """Dense QP: min 0.5 x^T H x + g^T x subject to lower <= C x <= upper."""

    H: FloatArray
    g: FloatArray
    C: FloatArray
    lower: FloatArray
    upper: FloatArray


class _HeldRows:
    """Inequality rows of the levels solved so far, with their relaxed bounds."""

    def __init__(self, n: int) -> None:
        self.rows = np.zeros((0, n))
        self.lower = np.zeros(0)
        self.upper = np.zeros(0)
        self.stage = np.zeros(0, dtype=np.int_)

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    def keep(
        self, A: FloatArray, lower: FloatArray, upper: FloatArray, reached: FloatArray, stage: int
    ) -> None:
        """Hold rows ``lower <= A dq <= upper`` solved at ``stage`` with ``reached = A dq*``."""
        if A.shape[0]:
            self.rows = np.vstack((self.rows, A))
            self.lower = np.concatenate((self.lower, np.minimum(lower, reached)))
            self.upper = np.concatenate((self.upper, np.maximum(upper, reached)))
            self.stage = np.concatenate((self.stage, np.full(A.shape[0], stage)))

    def release(self, mask: NDArray[np.bool_]) -> FloatArray:
        """Drop the rows in ``mask`` (they become fixed equalities); return them."""
        released = self.rows[mask]
        keep = ~mask
        self.rows, self.lower = self.rows[keep], self.lower[keep]
        self.upper, self.stage = self.upper[keep], self.stage[keep]
        return released

    def stacked(self, stage: int, margin: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(C, l, u)`` over ``dq`` for ``stage``, widened by ``margin * (stage - j)``."""
        widening = margin * (stage - self.stage)
        return self.rows, self.lower - widening, self.upper + widening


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
        rank_tolerance: Absolute singular-value cut-off of the null-space bases of fixed rows.
        regularization: :math:`\\epsilon` added on ``dq`` when :math:`\\lambda = 0` for backends
            that need a strictly convex Hessian; None picks 0 for semi-definite-capable backends
            and ``1e-6`` for the others (daqp, quadprog...). Its bias is removed by up to
            ``proximal_steps`` proximal-point re-solves centred on the last ``dq``.
        tolerance: Residual below which a level counts as met (reports).
        cache_size: Number of proxsuite QP objects kept (one per stage and shape).
        proximal_steps: Cap on proximal-point re-solves per level (regularised backends only):
            each contracts the regularisation error by
            :math:`\\epsilon / (\\sigma^2 + \\epsilon)`.
        margin: Widening per stage of the relaxed inequality bounds that hold higher levels (a
            feasible higher set may then be left by at most ``L * margin``). It keeps every
            stage strictly feasible: exactly tight, degenerate constraint sets are reported as
            infeasible by active-set backends (daqp, quadprog) and at times by ProxQP.
        duality_gap: Absolute duality-gap tolerance of ProxQP (proxsuite and proxqp backends).
            Without a gap test ProxQP may stop with a nearly active row off by ~1e-5; a gap
            tolerance of ``eps_abs`` cannot be met on degenerate stages (tight, nearly
            parallel rows), hence the separate, looser default.
        freeze_tolerance: A set-based row whose multiplier exceeds this at the optimum of a stage
            is fixed as an equality (eliminated like equality rows) for the stages below. With
            ``damping == 0`` this is exact (such a row is active in every optimum of the stage);
            with damping it keeps binding rows on their border, as the recursion does.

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
        proximal_steps: int = 10,
        margin: float = DEFAULT_MARGIN,
        duality_gap: float = 1e-7,
        freeze_tolerance: float = 1e-7,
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
        self.margin = check_nonnegative("margin", margin)
        self.duality_gap = check_nonnegative("duality_gap", duality_gap, strict=True)
        self.freeze_tolerance = check_nonnegative("freeze_tolerance", freeze_tolerance, strict=True)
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
        held = _HeldRows(n)
        dq = np.zeros(n)
        basis = np.eye(n)
        iterations, failure = 0, ""
        try:
            for index, level in enumerate(level_list):
                if level.m == 0:
                    continue
                set_rows = level.inequality_mask & (
                    np.isfinite(level.lower) | np.isfinite(level.upper)
                )
                fixed = level.A[level.equality_mask]
                if basis.shape[1]:
                    y, multipliers, used, closed_basis = self._solve_level(
                        index, level, held, dq, basis
                    )
                    iterations += used
                    dq = dq + basis @ y
                    if multipliers.size:
                        # rows with a non-zero multiplier are active in every optimum of this
                        # stage (complementarity): fix them like equalities from now on (with
                        # damping this is a choice, as in the recursion: lower levels may not
                        # move a binding row back inside its set; it removes degenerate stages)
                        binding = np.abs(multipliers) > self.freeze_tolerance
                        frozen_held = held.release(binding[: len(held)])
                        own_binding = binding[binding.size - int(set_rows.sum()) :]
                        own = np.zeros(level.m, dtype=bool)
                        own[np.flatnonzero(set_rows)[own_binding]] = True
                        set_rows = set_rows & ~own
                        fixed = np.vstack((fixed, frozen_held, level.A[own]))
                    if closed_basis is not None:  # closed-form equality stage: same SVD
                        basis = closed_basis
                    elif fixed.shape[0]:
                        basis = null_space_update(fixed, basis, self.rank_tolerance)
                reached = level.A[set_rows] @ dq
                held.keep(
                    level.A[set_rows], level.lower[set_rows], level.upper[set_rows], reached, index
                )
            if self.damping == 0.0 and basis.shape[1]:
                dq, used = self._least_norm(len(level_list), held, dq, basis)
                iterations += used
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

    def _solve_level(
        self, index: int, level: Level, held: _HeldRows, dq: FloatArray, basis: FloatArray
    ) -> tuple[FloatArray, FloatArray, int, FloatArray | None]:
        """Step ``y`` (null-space coordinates), constraint multipliers, iterations and, for a
        closed-form equality stage, the next null-space basis (else None)."""
        label = f"level {index} {level.name!r}"
        r = basis.shape[1]
        set_rows = level.inequality_mask & (np.isfinite(level.lower) | np.isfinite(level.upper))
        closed = self._unconstrained_step(index, level, set_rows, held, dq, basis)
        if closed is not None:  # closed form: counted as one iteration
            return closed[0], np.zeros(len(held) + int(set_rows.sum())), 1, closed[1]
        if not set_rows.any():
            projected = level.A[level.equality_mask] @ basis
            if not projected.size or spectral_norm(projected) <= self.rank_tolerance:
                # the level lies in the span of the rows above: it cannot move dq (a zero QP
                # would be ill-posed for some backends)
                return np.zeros(r), np.zeros(len(held)), 0, None
        weight = self.damping**2 if self.damping > 0.0 else self.regularization
        problem = self._level_qp(index, level, set_rows, held, dq, basis, weight, np.zeros(r))
        x, multipliers, iterations = self._solve_qp(("level", index), problem, label)
        if self.damping == 0.0 and weight > 0.0:
            # proximal-point re-solves centred on the last y remove the regularisation bias
            for _ in range(self.proximal_steps):
                problem = self._level_qp(index, level, set_rows, held, dq, basis, weight, x[:r])
                refined, multipliers, used = self._solve_qp(("level", index), problem, label)
                iterations += used
                change = float(np.abs(refined - x).max(initial=0.0))
                x = refined
                if change <= self.eps_abs:
                    break
        return x[:r], multipliers, iterations, None

    def _unconstrained_step(
        self,
        index: int,
        level: Level,
        set_rows: NDArray[np.bool_],
        held: _HeldRows,
        dq: FloatArray,
        basis: FloatArray,
    ) -> tuple[FloatArray, FloatArray | None] | None:
        """The level's optimum without a QP when its constraints turn out to be inactive.

        Native backend only. A convex QP whose unconstrained minimiser is feasible has it as
        optimum (all multipliers 0). Two cases are tried: a level of set-based rows only whose
        rows already lie in their sets at ``dq`` (``y = 0``, ``w = 0``: objective 0), and a
        level of equality rows only (:math:`y = \\bar A_E^{\\dagger} e_E`, least-norm with the
        absolute rank tolerance, or :math:`\\bar A_E^T(\\bar A_E \\bar A_E^T + \\lambda^2 I)^{-1}
        e_E` with damping: the damped QP's optimum). Either is returned only when the held rows
        of the stage stay within their (widened) bounds; otherwise ``None`` and the QP is solved.

        Returns:
            ``(y, next_basis)``: for an equality level ``next_basis`` is the null-space basis of
            its rows from the same SVD (what :func:`null_space_update` computes), else None.
        """
        if self.backend != NATIVE_BACKEND or (self.damping == 0.0 and self.regularization > 0.0):
            # qpsolvers backends are kept as pure QP references; a regularised cascade (a
            # finite number of proximal re-solves) is not the exact least-squares solution
            return None
        equality = level.equality_mask
        if set_rows.any():
            if equality.any():
                return None
            value = level.A[set_rows] @ dq
            if not ((value >= level.lower[set_rows]) & (value <= level.upper[set_rows])).all():
                return None
            step = np.zeros(basis.shape[1])
            next_basis = None
        else:
            projected = level.A[equality] @ basis
            error = level.lower[equality] - level.A[equality] @ dq
            try:
                U, singular, Vt = full_svd(projected)
            except np.linalg.LinAlgError:
                return None
            k = singular.size
            rank = int(np.count_nonzero(singular > self.rank_tolerance))
            if self.damping > 0.0:
                gains = singular / (singular * singular + self.damping**2)
                step = Vt[:k].T @ (gains * (U[:, :k].T @ error))
            else:
                step = Vt[:rank].T @ ((U[:, :rank].T @ error) / singular[:rank])
            next_basis = basis @ Vt[rank:].T
            if not np.isfinite(step).all():
                return None
        if len(held):
            C_held, l_held, u_held = held.stacked(index, self.margin)
            held_value = C_held @ (dq + basis @ step)
            if not ((held_value >= l_held) & (held_value <= u_held)).all():
                return None
        return step, next_basis

    def _level_qp(
        self,
        index: int,
        level: Level,
        set_rows: NDArray[np.bool_],
        held: _HeldRows,
        dq: FloatArray,
        basis: FloatArray,
        weight: float,
        center: FloatArray,
    ) -> _QP:
        """QP of one level over ``x = (y, w_I)``, ``dq_k = dq + basis y``.

        Constraint rows: the held rows first, then the level's own set-based rows.
        """
        r = basis.shape[1]
        equality = level.equality_mask
        m_in = int(set_rows.sum())
        value = level.A @ dq
        A_eq = level.A[equality] @ basis
        error_eq = level.lower[equality] - value[equality]
        H = np.zeros((r + m_in, r + m_in))
        H[:r, :r] = A_eq.T @ A_eq + weight * np.eye(r)
        H[r:, r:] = np.eye(m_in)
        g = np.concatenate((-(A_eq.T @ error_eq) - weight * center, np.zeros(m_in)))
        C_held, l_held, u_held = held.stacked(index, self.margin)
        held_value = C_held @ dq
        n_held = C_held.shape[0]
        C = np.zeros((n_held + m_in, r + m_in))
        C[:n_held, :r] = C_held @ basis
        C[n_held:, :r] = level.A[set_rows] @ basis
        C[n_held:, r:] = np.eye(m_in)
        lower = np.concatenate((l_held - held_value, level.lower[set_rows] - value[set_rows]))
        upper = np.concatenate((u_held - held_value, level.upper[set_rows] - value[set_rows]))
        return _QP(H, g, C, lower, upper)

    def _least_norm(
        self, stage: int, held: _HeldRows, dq: FloatArray, basis: FloatArray
    ) -> tuple[FloatArray, int]:
        """Least-norm point ``dq + basis y`` that keeps every level at its optimum."""
        # closed form: remove the component of dq in range(basis); optimal when it keeps the
        # held rows within their bounds (always when there are none)
        closed_form = dq - basis @ (basis.T @ dq)
        if len(held) == 0:
            return closed_form, 0
        C_held, l_held, u_held = held.stacked(stage, self.margin)
        if self.backend == NATIVE_BACKEND:
            closed_value = C_held @ closed_form
            if ((closed_value >= l_held) & (closed_value <= u_held)).all():
                return closed_form, 1
        held_value = C_held @ dq
        r = basis.shape[1]
        problem = _QP(
            np.eye(r), basis.T @ dq, C_held @ basis, l_held - held_value, u_held - held_value
        )
        y, _, used = self._solve_qp(("least-norm",), problem, "least-norm stage")
        return dq + basis @ y, used

    # -- backends -------------------------------------------------------------------------------
    def _solve_qp(
        self, stage: tuple[object, ...], problem: _QP, label: str
    ) -> tuple[FloatArray, FloatArray, int]:
        """Solve one QP: ``(x, multipliers of the C rows, iterations)``.

        Raises:
            StageFailedError: the backend failed (message names the stage and the status).
        """
        if self.backend == NATIVE_BACKEND:
            x, multipliers, used = self._solve_proxsuite(stage, problem, label)
        else:
            x, multipliers, used = self._solve_qpsolvers(problem, label)
        if not (np.isfinite(x).all() and np.isfinite(multipliers).all()):
            raise StageFailedError(f"{label}: {self.backend} returned a non-finite solution")
        return x, multipliers, used

    def _solve_proxsuite(
        self, stage: tuple[object, ...], problem: _QP, label: str
    ) -> tuple[FloatArray, FloatArray, int]:
        from proxsuite import proxqp

        n_var, n_in = problem.H.shape[0], problem.C.shape[0]
        key = (*stage, n_var, n_in)
        C = problem.C if n_in else None
        lower = problem.lower if n_in else None
        upper = problem.upper if n_in else None
        qp = self._cache.get(key)
        warm = qp is not None
        if qp is None:
            qp = proxqp.dense.QP(n_var, 0, n_in)
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.max_iter_in = INNER_ITERATIONS
            qp.settings.verbose = False
            qp.settings.compute_timings = False
            # without the duality-gap test ProxQP may stop with a nearly-active row off by ~mu_in
            qp.settings.check_duality_gap = True
            qp.settings.eps_duality_gap_abs = self.duality_gap
            qp.settings.eps_duality_gap_rel = 0.0
            qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            qp.init(problem.H, problem.g, None, None, C, lower, upper)
            qp.solve()
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._cache[key] = qp
            if len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
            qp.update(problem.H, problem.g, None, None, C, lower, upper, update_preconditioner=True)
            qp.solve()
        info = qp.results.info
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            if warm:
                # a stale warm start can stall ProxQP: retry once from scratch before failing
                qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.solve()
                qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                info = qp.results.info
            if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
                # Degenerate stages (many frozen rows) can make ProxQP report a feasible QP as
                # primal infeasible or stall at the strict accuracy: one cold solve with 10x
                # looser tolerances before the stage counts as failed (seen on the bop mission
                # at the posture level, where daqp and quadprog solve the same stage).
                qp = self._loose_proxsuite(problem, n_var, n_in)
                info = qp.results.info
            if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
                raise StageFailedError(
                    f"{label}: proxsuite status {info.status.name} after {info.iter} iterations "
                    f"(max_iter = {self.max_iter})"
                )
        x = np.array(qp.results.x, dtype=np.float64)
        multipliers = np.array(qp.results.z, dtype=np.float64) if n_in else np.zeros(0)
        return x, multipliers, int(info.iter)

    def _loose_proxsuite(self, problem: _QP, n_var: int, n_in: int) -> Any:
        """A fresh ProxQP solve of ``problem`` with 10x looser accuracy and duality gap."""
        from proxsuite import proxqp

        qp = proxqp.dense.QP(n_var, 0, n_in)
        qp.settings.eps_abs = 10.0 * self.eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = self.max_iter
        qp.settings.max_iter_in = INNER_ITERATIONS
        qp.settings.verbose = False
        qp.settings.check_duality_gap = True
        qp.settings.eps_duality_gap_abs = 10.0 * self.duality_gap
        qp.settings.eps_duality_gap_rel = 0.0
        qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        C = problem.C if n_in else None
        lower = problem.lower if n_in else None
        upper = problem.upper if n_in else None
        qp.init(problem.H, problem.g, None, None, C, lower, upper)
        qp.solve()
        return qp

    def _solve_qpsolvers(self, problem: _QP, label: str) -> tuple[FloatArray, FloatArray, int]:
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
        )
        try:
            solution = qpsolvers.solve_problem(qp, solver=self.backend, **self._backend_settings())
        except Exception as error:  # backends raise their own types (ValueError, ...)
            raise StageFailedError(
                f"{label}: {self.backend} raised {type(error).__name__}: {error}"
            ) from None
        if not solution.found or solution.x is None:
            raise StageFailedError(f"{label}: {self.backend} found no solution")
        multipliers = np.zeros(problem.C.shape[0])
        if solution.z is not None and np.size(solution.z) == G.shape[0]:
            z = np.asarray(solution.z, dtype=np.float64)
            count = int(upper_rows.sum())
            multipliers[upper_rows] += z[:count]
            multipliers[lower_rows] -= z[count:]
        return np.asarray(solution.x, dtype=np.float64), multipliers, 1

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
            return {
                "max_iter": self.max_iter,
                "eps_abs": self.eps_abs,
                "eps_rel": 0.0,
                "check_duality_gap": True,
                "eps_duality_gap_abs": self.duality_gap,
                "eps_duality_gap_rel": 0.0,
            }
        return {}
