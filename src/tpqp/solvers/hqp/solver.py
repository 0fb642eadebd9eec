"""The stage cascade of :class:`HQPSolver`: one stage per level, then the least-norm stage.

Each stage is solved by the first of these that gives an answer:

1. the closed form (:mod:`~tpqp.solvers.hqp.shortcut`), native backend only; for a set-based
   stage without damping whose closed form found no point inside every row, DAQP's least-norm
   point inside them, certified in closed form (:meth:`HQPSolver._inside_point`);
2. the stage QP (:mod:`~tpqp.solvers.hqp.stage`). With the native backend (``"proxsuite"``)
   the QP goes to DAQP first (:mod:`~tpqp.solvers.backends.daqp`: deterministic to the bit,
   bounded by its iteration cap), then, on a breakdown (no solution, non-finite numbers, a held
   row left), to ProxQP and to ProxQP with 10x looser tolerances. The answer is then
   *polished*: its active set is certified in closed form when possible, so it is a function
   of the stage alone. Any other backend name is a pure qpsolvers reference (no fallback).

Every stage is feasible by construction (held bounds contain the current point, own rows have
slacks), so a breakdown is numerical; each recovery is reported in
:attr:`~tpqp.solvers.base.SolveResult.fallbacks`. A stage every backend breaks down on is left
at the point the levels above gave (status ``"inexact"``) and the cascade goes on. All stages
and attempts of one ``solve()`` share one iteration budget (each attempt but the last may use
half of what is left); when it runs out the cascade stops at the last completed stage (optimal
for the levels above) with status ``"budget_exhausted"``. Between solves the solver remembers the
active sets the closed form certified (or DAQP reported), per level: the next solve tries them
first (a warm start across control cycles, taken only when certified again, so the answer is
that of a cold solve up to the certificate tolerance); :meth:`HQPSolver.reset` forgets them.
ProxQP objects are kept too, re-initialised every time.

Why it stays whole (about 630 lines): the cascade, its one iteration budget and the
fallback chain share the budget and the notes of one ``solve()``; the stage QP, the closed
form and the backends are already modules of their own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from tpqp.errors import UnknownBackendError
from tpqp.levels import BoolArray, FloatArray, Level, check_levels
from tpqp.solvers.backends import (
    FALLBACK_BACKEND,
    NATIVE_BACKEND,
    QPOutcome,
    QPProblem,
    QPSettings,
    available_backends,
    daqp_kernels,
)
from tpqp.solvers.backends import daqp as daqp_backend
from tpqp.solvers.backends import qpsolvers_ as qpsolvers_backend
from tpqp.solvers.backends.proxqp import ProxQPBackend
from tpqp.solvers.base import (
    STATUS_BUDGET_EXHAUSTED,
    STATUS_INEXACT,
    Solver,
    SolveResult,
    build_result,
    check_flag,
    check_integer,
    check_nonnegative,
    stack_levels,
)
from tpqp.solvers.hqp import guess_kernels, kernels
from tpqp.solvers.hqp.shortcut import (
    PRIMAL_CHECK,
    Certified,
    ClosedForm,
    InsideSearch,
    Stage,
    guess_from_qp,
)
from tpqp.solvers.hqp.stage import HeldRows, LevelRows, least_norm_qp, level_qp
from tpqp.solvers.linalg import null_space_update, spectral_norm

__all__ = ["HQPSolver"]

# qpsolvers backends that accept a positive semi-definite Hessian; the others get regularised.
SEMIDEFINITE_BACKENDS = frozenset(
    {"proxsuite", "proxqp", "osqp", "clarabel", "piqp", "scs", "ecos", "cvxopt", "qpalm", "highs"}
)
DEFAULT_REGULARIZATION = 1e-6
DEFAULT_MARGIN = 0.0
DEFAULT_BUDGET = 600  # iterations per solve, in DAQP iterations (a closed-form guess: one)
PROXQP_COST = 3  # budget charged per ProxQP (inner) iteration
ACCEPT = 1e-6  # a stage may leave a held row by ACCEPT * (1 + |dq|) before it is a breakdown
POLISH_THRESHOLD = 1e-7  # multipliers / slacks above this are on a bound in a backend's answer
# the update after each stage (step, held bounds, fixed rows, next basis, held rows) in one
# compiled call (kernels.finish_stage); False: the Python statements of HQPSolver.solve (the
# reference the tests compare it with, bit for bit)
COMPILED_UPDATE = True
_EMPTY = np.zeros(0)  # (writable: the kernels' one array type)
_NO_MASK = np.zeros(0, dtype=np.bool_)


class StageFailedError(Exception):
    """Internal: nothing could be computed for one stage (never escapes the solver)."""


class BudgetExhaustedError(Exception):
    """Internal: the iteration budget of the solve ran out (never escapes the solver)."""


class _Budget:
    """Iterations left for one ``solve()``."""

    __slots__ = ("left", "used")

    def __init__(self, total: int) -> None:
        self.left = total
        self.used = 0

    def spend(self, count: int) -> None:
        self.used += count
        self.left = max(0, self.left - count)


def _stage_label(index: int | None, name: str = "") -> str:
    return "least-norm stage" if index is None else f"level {index} {name!r}"


class HQPSolver(Solver):
    """Lexicographic cascade of QPs (see :mod:`tpqp.solvers.hqp`).

    Args:
        backend: ``"proxsuite"`` (the native path: closed-form stages, stage QPs by DAQP with
            ProxQP as fallback, polished in closed form) or the name of an installed
            ``qpsolvers`` backend (``"daqp"``, ``"quadprog"``, ``"osqp"``, ``"proxqp"``...),
            used as a pure QP reference.
        damping: :math:`\\lambda \\ge 0`, weight of :math:`\\|\\dot q - \\dot q_{k-1}\\|` per level.
        eps_abs: Absolute accuracy asked of the backend (where it has such a setting).
        max_iter: Iteration cap of every single QP (where the backend has one); hitting it on
            every attempt of a stage gives status ``"failed"``.
        rank_tolerance: Absolute singular-value cut-off of the null-space bases of fixed rows.
        regularization: :math:`\\epsilon` added on ``dq`` when :math:`\\lambda = 0` for qpsolvers
            backends that need a strictly convex Hessian; None picks 0 for semi-definite-capable
            backends and ``1e-6`` for the others (daqp, quadprog...). Its bias is removed by up
            to ``proximal_steps`` proximal-point re-solves centred on the last ``dq``.
        tolerance: Residual below which a level counts as met (reports).
        cache_size: Kept for compatibility (ProxQP objects are kept one per shape).
        proximal_steps: Cap on proximal-point re-solves per level (regularised backends only).
        margin: Widening per stage of the relaxed inequality bounds that hold higher levels (a
            feasible higher set may then be left by at most ``L * margin``): keeps every stage
            strictly feasible for active-set backends.
        duality_gap: Absolute duality-gap tolerance of ProxQP (proxsuite and proxqp backends).
        freeze_tolerance: A set-based row whose multiplier exceeds this at the optimum of a stage
            is fixed as an equality (eliminated like equality rows) for the stages below. With
            ``damping == 0`` this is exact (such a row is active in every optimum of the stage);
            with damping it keeps binding rows on their border, as the recursion does.
        closed_form: Solve a stage without a QP when an active-set guess gives a certified KKT
            point, and polish QP answers the same way (native backend only). False solves every
            stage with ProxQP (a pure QP cascade, e.g. as a reference).
        iteration_budget: Iterations allowed per ``solve()`` over all stages, QP attempts and
            fallbacks (a closed-form guess counts one). Bounds the solve time; when it runs out
            the status is ``"budget_exhausted"``.

    Attributes:
        stage_counts: Counts since construction: ``"closed_form"`` (stages certified without a
            QP), ``"active_set"`` (of those, with rows on a bound), ``"warm"`` (of those, by the
            active set the previous solve certified for the level), ``"qp"`` (QP stages),
            ``"polished"`` (QP answers certified in closed form), ``"fallback"`` (stages solved
            by a fallback).

    Raises:
        UnknownBackendError: ``backend`` is neither proxsuite nor an installed qpsolvers backend.
        SolverSettingsError: a setting out of range or of the wrong type (a count that is not
            an integer, a ``closed_form`` that is not a bool).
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
        closed_form: bool = True,
        iteration_budget: int = DEFAULT_BUDGET,
    ) -> None:
        available = available_backends()
        if backend not in available:
            raise UnknownBackendError(
                f"unknown or uninstalled QP backend {backend!r}; available: {', '.join(available)}"
            )
        self.backend = backend
        self.damping = check_nonnegative("damping", damping)
        self.eps_abs = check_nonnegative("eps_abs", eps_abs, strict=True)
        self.rank_tolerance = check_nonnegative("rank_tolerance", rank_tolerance, strict=True)
        self.tolerance = check_nonnegative("tolerance", tolerance)
        self.max_iter = check_integer("max_iter", max_iter, 1)
        self.iteration_budget = check_integer("iteration_budget", iteration_budget, 1)
        if regularization is None:
            regularization = 0.0 if backend in SEMIDEFINITE_BACKENDS else DEFAULT_REGULARIZATION
        self.regularization = check_nonnegative("regularization", regularization)
        self.cache_size = check_integer("cache_size", cache_size, 1)
        self.proximal_steps = check_integer("proximal_steps", proximal_steps, 0)
        self.margin = check_nonnegative("margin", margin)
        self.duality_gap = check_nonnegative("duality_gap", duality_gap, strict=True)
        self.freeze_tolerance = check_nonnegative("freeze_tolerance", freeze_tolerance, strict=True)
        self.closed_form = check_flag("closed_form", closed_form)
        native = backend == NATIVE_BACKEND
        # qpsolvers backends are kept as pure QP references; a regularised cascade (a finite
        # number of proximal re-solves) is not the exact least-squares solution
        self._shortcuts = (
            self.closed_form and native and not (self.damping == 0.0 and self.regularization > 0.0)
        )
        self._fallbacks_enabled = native
        # a stage every backend breaks down on is left at y = 0 (status "inexact"), except in
        # the pure QP cascade (closed_form=False), a reference that reports "failed"
        self._skip_on_breakdown = self.closed_form
        self.stage_counts = {"closed_form": 0, "active_set": 0, "qp": 0, "polished": 0}
        self.stage_counts["fallback"] = 0
        self.stage_counts["warm"] = 0
        self._weight = self.damping * self.damping
        self._tol_primal = PRIMAL_CHECK * self.eps_abs
        if self._shortcuts:
            kernels.load()  # once per process: not in the first solve's time
            guess_kernels.load()
        if native:
            daqp_kernels.load()
        self._closed = ClosedForm(
            damping=self.damping,
            rank_tolerance=self.rank_tolerance,
            eps_abs=self.eps_abs,
            freeze_tolerance=self.freeze_tolerance,
            margin=self.margin,
            stage_counts=self.stage_counts,
        )
        self._proxqp = ProxQPBackend()

    @property
    def name(self) -> str:
        return f"hqp[{self.backend}]"

    def reset(self) -> None:
        """Forget the active sets of earlier solves: the next solve is a cold one (the same
        bits as a fresh solver's). ``stage_counts`` keep counting."""
        self._closed.forget()

    # -- cascade --------------------------------------------------------------------------------
    def solve(self, levels: Sequence[Level]) -> SolveResult:
        """Solve the hierarchy by the QP cascade (see :mod:`tpqp.solvers.hqp`)."""
        started = time.perf_counter()
        n = check_levels(levels)
        level_list = list(levels)
        stack = stack_levels(level_list, n)
        budget = _Budget(self.iteration_budget)
        self._closed.start()
        # the update after each stage in one compiled call (kernels.finish_stage) when the rows
        # have the layout numpy's products see in the Python statements below
        fused = (
            COMPILED_UPDATE
            and self._shortcuts
            and all(level.A.flags.c_contiguous for level in level_list)
        )
        norms = np.sqrt(np.einsum("ij,ij->i", stack[0], stack[0])) if fused else _EMPTY
        held, dq, basis, first, finished = self._plain_stages(
            level_list, n, stack, norms, budget, fused
        )
        notes: list[str] = []
        skipped: list[str] = []
        failure, status = "", ""
        try:
            for index in range(first, len(level_list)):
                level = level_list[index]
                if level.m == 0:
                    continue
                if fused and not basis.shape[1]:
                    dq, basis, held.count = self._finish_stage(
                        stack, norms, index, held, dq, basis, None
                    )
                    continue
                rows = LevelRows(level)
                A_set, l_set, u_set = rows.A_set, rows.l_set, rows.u_set
                if basis.shape[1]:
                    try:
                        stage = self._solve_level(index, rows, held, dq, basis, budget, notes)
                    except StageFailedError as error:
                        if not self._fallbacks_enabled or not self._skip_on_breakdown:
                            raise
                        # y = 0 is feasible (held bounds contain dq): the levels above stay at
                        # their optimum, this one is held where it is
                        skipped.append(str(error))
                        stage = Stage(np.zeros(basis.shape[1]), None, None, 0, None)
                    if fused and basis.flags.c_contiguous:
                        dq, basis, held.count = self._finish_stage(
                            stack, norms, index, held, dq, basis, stage
                        )
                        continue
                    dq = dq + basis @ stage.y
                    held.include(dq)
                    # rows with a non-zero multiplier are active in every optimum of this stage
                    # (complementarity): fix them like equalities from now on (with damping
                    # this is a choice, as in the recursion: lower levels may not move a binding
                    # row back inside its set; it removes degenerate stages)
                    fixed = [rows.A_eq] if rows.A_eq.shape[0] else []
                    if stage.held_binding is not None and np.count_nonzero(stage.held_binding):
                        fixed.append(held.release(stage.held_binding))
                    if stage.own_binding is not None and np.count_nonzero(stage.own_binding):
                        fixed.append(A_set[stage.own_binding])
                        free = ~stage.own_binding
                        A_set, l_set, u_set = A_set[free], l_set[free], u_set[free]
                    if stage.next_basis is not None:  # from the closed form's own SVDs
                        basis = stage.next_basis
                    elif fixed:
                        stacked = fixed[0] if len(fixed) == 1 else np.vstack(fixed)
                        basis = null_space_update(stacked, basis, self.rank_tolerance)
                if A_set.shape[0]:
                    held.keep(A_set, l_set, u_set, A_set @ dq, index)
            if not finished and self.damping == 0.0 and basis.shape[1]:
                try:
                    dq = self._least_norm(len(level_list), held, dq, basis, budget, notes)
                except StageFailedError as error:
                    if not self._fallbacks_enabled or not self._skip_on_breakdown:
                        raise
                    skipped.append(str(error))  # dq is a lexicographic optimum, not least-norm
        except StageFailedError as error:
            failure = str(error)
        except BudgetExhaustedError as error:
            failure, status = str(error), STATUS_BUDGET_EXHAUSTED
        if skipped:
            notes.extend(f"{entry}; stage left at the previous point" for entry in skipped)
            if not status:
                status = STATUS_INEXACT
                failure = "; ".join([*skipped, failure] if failure else skipped)
        return build_result(
            level_list,
            dq,
            solver=self.name,
            tolerance=self.tolerance,
            started=started,
            iterations=budget.used,
            failure=failure,
            status=status,
            fallbacks=notes,
            stacked=stack,
        )

    def _plain_stages(
        self,
        level_list: list[Level],
        n: int,
        stacked: tuple[FloatArray, FloatArray, FloatArray, BoolArray, list[int]],
        norms: FloatArray,
        budget: _Budget,
        contiguous: bool,
    ) -> tuple[HeldRows, FloatArray, FloatArray, int, bool]:
        """The first stages that need no active set, in one compiled call
        (:func:`tpqp.solvers.hqp.kernels.plain_cascade`, closed form only): ``(held, dq,
        basis, first, finished)``, ``first`` the level the cascade goes on from, ``finished``
        when the least-norm stage is done too. Each stage counts as a closed-form stage of one
        iteration, as :meth:`ClosedForm.level` counts it. ``norms``: the norm of every stacked
        row (when ``contiguous``, else computed here); ``contiguous``: the shortcuts are on
        and every level's rows are C-contiguous."""
        A, lower, upper, equality, bounds = stacked
        held = HeldRows(n, A.shape[0])
        # (rows in another layout would give the Python cascade's products other bits)
        if not self._shortcuts or not (
            contiguous or all(level.A.flags.c_contiguous for level in level_list)
        ):
            return held, np.zeros(n), np.eye(n), 0, False
        if not norms.size and A.shape[0]:
            norms = np.sqrt(np.einsum("ij,ij->i", A, A))  # as HeldRows.keep has them
        rows, held_bounds = held.storage
        try:
            dq, basis, held.count, first, stages, finished = kernels.plain_cascade(
                A,
                lower,
                upper,
                equality,
                norms,
                np.array(bounds, dtype=np.int64),
                rows,
                held_bounds,
                self._weight,
                self.rank_tolerance,
                self._tol_primal,
                self.margin,
                budget.left,
                self.damping == 0.0,
            )
        except np.linalg.LinAlgError:  # an SVD that did not converge: the Python cascade
            return HeldRows(n, A.shape[0]), np.zeros(n), np.eye(n), 0, False
        budget.spend(stages)
        self._closed.allowance -= stages
        self.stage_counts["closed_form"] += stages
        return held, dq, basis, first, finished

    def _finish_stage(
        self,
        stacked: tuple[FloatArray, FloatArray, FloatArray, BoolArray, list[int]],
        norms: FloatArray,
        index: int,
        held: HeldRows,
        dq: FloatArray,
        basis: FloatArray,
        stage: Stage | None,
    ) -> tuple[FloatArray, FloatArray, int]:
        """The update after the stage of level ``index`` (``stage`` None: no null-space column
        left, the level's set rows are only held) in one call of
        :func:`tpqp.solvers.hqp.kernels.finish_stage`: ``(dq, basis, count)``, the bits of the
        Python statements of :meth:`solve` (:data:`COMPILED_UPDATE` off)."""
        A, lower, upper, equality, bounds = stacked
        rows, held_bounds = held.storage
        if stage is None:
            y, next_basis, known, held_mask, own_mask = _EMPTY, basis, False, _NO_MASK, _NO_MASK
        else:
            y = stage.y
            known = stage.next_basis is not None
            next_basis = stage.next_basis if stage.next_basis is not None else basis
            held_mask = _NO_MASK if stage.held_binding is None else stage.held_binding
            own_mask = _NO_MASK if stage.own_binding is None else stage.own_binding
        return kernels.finish_stage(  # type: ignore[no-any-return]
            A,
            lower,
            upper,
            equality,
            norms,
            bounds[index],
            bounds[index + 1],
            float(index),
            dq,
            basis,
            y,
            next_basis,
            known,
            held_mask,
            own_mask,
            rows,
            held_bounds,
            held.count,
            self.rank_tolerance,
        )

    def _solve_level(
        self,
        index: int,
        rows: LevelRows,
        held: HeldRows,
        dq: FloatArray,
        basis: FloatArray,
        budget: _Budget,
        notes: list[str],
    ) -> Stage:
        """Optimum of one stage: closed form when certified, else the QP chain."""
        r = basis.shape[1]
        if budget.left <= 0:
            self._check_budget(budget, _stage_label(index, rows.name))
        if self._shortcuts:
            stage, tries = self._closed.level(index, rows, held, dq, basis)
            budget.spend(tries)
            if stage is not None:
                return stage
            if self._closed.inside is not None:
                stage = self._inside_point(self._closed.inside, budget)
                if stage is not None:
                    return stage
        label = _stage_label(index, rows.name)  # the QP path's notes and errors name the stage
        if not rows.A_set.shape[0]:
            projected = rows.A_eq @ basis
            if not projected.size or spectral_norm(projected) <= self.rank_tolerance:
                # the level lies in the span of the rows above: it cannot move dq (a zero QP
                # would be ill-posed for some backends)
                return Stage(np.zeros(r), None, None, 0, None)
        self.stage_counts["qp"] += 1
        weight = self._weight if self.damping > 0.0 else self.regularization

        def build(center: FloatArray | None) -> QPProblem:
            return level_qp(index, rows, held, dq, basis, weight, center, self.margin)

        x, z, exact = self._qp_chain(build, r, held, dq, basis, budget, label, notes)
        n_held = len(held)
        if self._shortcuts and exact:
            # DAQP's active set: the next solve's first guess for this level (certified there)
            self._closed.remember(
                index, rows, held, basis, guess_from_qp(x, z, r, n_held, POLISH_THRESHOLD)
            )
        if self._shortcuts and not exact:
            problem = self._closed.problem(index, rows, held, dq, basis)
            polished = self._polish(problem, basis, x, z, r, n_held, budget)
            if polished is not None:
                return polished
        binding = np.abs(z) > self.freeze_tolerance
        return Stage(x[:r], binding[:n_held], binding[n_held:], 0, None)

    def _inside_point(self, search: InsideSearch, budget: _Budget) -> Stage | None:
        """A set-based stage without damping whose closed form found no point inside every
        row: the least-norm such point by DAQP (``min ||y||^2`` over the rows of ``search``),
        its active set certified by the closed form (:meth:`ClosedForm.polish_inside`). None
        when DAQP finds no point (the rows may have none: the stage's QP with slacks follows)
        or its active set is not certified."""
        if budget.left <= 0:
            return None
        r = search.rows.shape[1]
        problem = QPProblem(
            np.eye(r),
            np.zeros(r),
            search.rows,
            search.lower - search.value,
            search.upper - search.value,
        )
        settings = QPSettings(
            eps_abs=self.eps_abs,
            duality_gap=self.duality_gap,
            max_iter=min(self.max_iter, max(1, budget.left // 2)),
            regularization=0.0,  # a unit Hessian: no proximal iterations
        )
        outcome = daqp_backend.solve(problem, settings)
        budget.spend(outcome.iterations)
        if not outcome.found or not np.isfinite(outcome.z).all():
            return None
        _, sign = guess_from_qp(outcome.x, outcome.z, r, outcome.z.size, POLISH_THRESHOLD)
        stage = self._closed.polish_inside(sign)
        if stage is not None:
            self.stage_counts["qp"] += 1
            self.stage_counts["polished"] += 1
        return stage

    def _least_norm(
        self,
        stage: int,
        held: HeldRows,
        dq: FloatArray,
        basis: FloatArray,
        budget: _Budget,
        notes: list[str],
    ) -> FloatArray:
        """Least-norm point ``dq + basis y`` that keeps every level at its optimum."""
        if len(held) == 0:
            # closed form: remove the component of dq in range(basis)
            return dq - basis @ (basis.T @ dq)
        label = _stage_label(None)
        self._check_budget(budget, label)
        r = basis.shape[1]
        if self._shortcuts:
            step, tries = self._closed.least_norm(stage, held, dq, basis)
            budget.spend(tries)
            if step is not None:
                return dq + basis @ step
        self.stage_counts["qp"] += 1

        def build(center: FloatArray | None) -> QPProblem:
            return least_norm_qp(stage, held, dq, basis, self.margin)

        x, z, exact = self._qp_chain(
            build, r, held, dq, basis, budget, label, notes, regularize=False
        )
        if self._shortcuts and not exact:
            problem = self._closed.least_norm_problem(stage, held, dq, basis)
            polished = self._polish(problem, basis, x, z, r, len(held), budget)
            if polished is not None:
                return dq + basis @ polished.y
        return dq + basis @ x[:r]

    def _polish(
        self,
        problem: Certified,
        basis: FloatArray,
        x: FloatArray,
        z: FloatArray,
        r: int,
        n_held: int,
        budget: _Budget,
    ) -> Stage | None:
        """The backend's active set certified in closed form (None: not certified)."""
        guess = guess_from_qp(x, z, r, n_held, POLISH_THRESHOLD)
        if guess[0].size != problem.set_value.size:  # least-norm stage: no own rows
            guess = (np.zeros(problem.set_value.size, dtype=np.int8), guess[1])
        found = self._closed.certify(problem, basis, guess)
        budget.spend(problem.tries)
        if found is not None:
            self.stage_counts["polished"] += 1
            self.stage_counts["closed_form"] -= 1  # counted as a QP stage
        return found

    # -- QP attempts and fallbacks --------------------------------------------------------------
    def _check_budget(self, budget: _Budget, label: str) -> None:
        if budget.left <= 0:
            raise BudgetExhaustedError(
                f"{label}: iteration budget of {self.iteration_budget} per solve exhausted"
            )

    def _qp_chain(
        self,
        build: Callable[[FloatArray | None], QPProblem],
        r: int,
        held: HeldRows,
        dq: FloatArray,
        basis: FloatArray,
        budget: _Budget,
        label: str,
        notes: list[str],
        *,
        regularize: bool = True,
    ) -> tuple[FloatArray, FloatArray, bool]:
        """Solve a stage QP with the backend, then its fallbacks: ``(x, z, reproducible)`` of
        the first attempt that is finite and keeps the held rows; ``reproducible`` is False
        for a ProxQP answer of the native path (its last bits depend on memory layout: it is
        polished).

        Raises:
            BudgetExhaustedError: the budget ran out before an attempt succeeded.
            StageFailedError: every attempt broke down.
        """
        problem = build(None)
        attempts: list[str] = [self.backend]
        if self._fallbacks_enabled:
            # DAQP first: deterministic and bounded by its iteration cap; ProxQP after it
            attempts = [FALLBACK_BACKEND, NATIVE_BACKEND, f"{NATIVE_BACKEND} (10x looser)"]
        tolerance = ACCEPT * (1.0 + float(np.abs(dq).max(initial=0.0)))
        statuses: list[str] = []
        capped = False  # an attempt failed at a cap the budget set below max_iter
        for attempt, name in enumerate(attempts):
            if budget.left <= 0:
                raise BudgetExhaustedError(
                    f"{label}: iteration budget of {self.iteration_budget} per solve exhausted "
                    f"({'; '.join(statuses) or 'no attempt finished'})"
                )
            settings = QPSettings(
                eps_abs=self.eps_abs,
                duality_gap=self.duality_gap,
                # every attempt but the last leaves half of the budget to the next ones
                max_iter=min(
                    self.max_iter,
                    budget.left if attempt == len(attempts) - 1 else max(1, budget.left // 2),
                ),
                regularization=max(self.regularization, DEFAULT_REGULARIZATION),
            )
            if not self._fallbacks_enabled:
                outcome = self._qpsolvers(build, problem, settings, r, budget, regularize)
            elif name == FALLBACK_BACKEND:
                outcome = daqp_backend.solve(problem, settings)
            else:
                # a ProxQP iteration costs about PROXQP_COST DAQP iterations: it gets that
                # much less of the budget and is charged that much more
                share = replace(settings, max_iter=max(1, settings.max_iter // PROXQP_COST))
                outcome = self._proxqp.solve(problem, share, loose=name != NATIVE_BACKEND)
                outcome.iterations *= PROXQP_COST
            budget.spend(outcome.iterations)
            reason = self._breakdown(outcome, held, dq, basis, r, tolerance)
            # a failed attempt that used its whole share of the budget
            capped = capped or (
                bool(reason)
                and settings.max_iter < self.max_iter
                and outcome.iterations >= settings.max_iter
            )
            if not reason:
                if attempt:
                    self.stage_counts["fallback"] += 1
                    notes.append(f"{label}: {'; '.join(statuses)}; solved by {name}")
                reproducible = not self._fallbacks_enabled or name == FALLBACK_BACKEND
                return outcome.x, outcome.z, reproducible
            statuses.append(f"{name} {reason}")
        if capped:
            raise BudgetExhaustedError(
                f"{label}: iteration budget of {self.iteration_budget} per solve exhausted "
                f"({'; '.join(statuses)})"
            )
        raise StageFailedError(
            f"{label}: {'; '.join(statuses)} (max_iter = {self.max_iter} per QP)"
        )

    def _breakdown(
        self,
        outcome: QPOutcome,
        held: HeldRows,
        dq: FloatArray,
        basis: FloatArray,
        r: int,
        tolerance: float,
    ) -> str:
        """Why a backend's answer cannot be used ("" when it can)."""
        if not outcome.found:
            return f"status {outcome.status} after {outcome.iterations} iterations"
        if not (np.isfinite(outcome.x).all() and np.isfinite(outcome.z).all()):
            return "returned a non-finite solution"
        left = held.violation(dq + basis @ outcome.x[:r])
        if left > tolerance:
            return f"left a held row by {left:.3g}"
        return ""

    def _qpsolvers(
        self,
        build: Callable[[FloatArray | None], QPProblem],
        problem: QPProblem,
        settings: QPSettings,
        r: int,
        budget: _Budget,
        regularize: bool,
    ) -> QPOutcome:
        """A qpsolvers backend, with proximal re-solves when it is regularised."""
        outcome = qpsolvers_backend.solve(self.backend, problem, settings)
        if regularize and outcome.found and self.damping == 0.0 and self.regularization > 0.0:
            # proximal-point re-solves centred on the last y remove the regularisation bias
            x = outcome.x
            for _ in range(self.proximal_steps):
                refined = qpsolvers_backend.solve(self.backend, build(x[:r]), settings)
                budget.spend(refined.iterations)
                if not refined.found:
                    return refined
                change = float(np.abs(refined.x - x).max(initial=0.0))
                x, outcome = refined.x, refined
                if change <= self.eps_abs:
                    break
        return outcome
