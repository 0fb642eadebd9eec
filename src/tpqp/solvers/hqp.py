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

Closed-form stages (native backend, ``closed_form=True``, not with a regularised cascade): before
a stage's QP is built, up to a few active-set guesses are solved in closed form and the first
one that is a certified KKT point of the stage QP is taken. A guess puts some held rows on one
of their bounds and pulls some of the level's set rows to a bound (their slack terms become
least-squares rows); the equality-constrained least squares is solved by SVD in null-space
coordinates (absolute rank tolerance for the objective; active rows must be well conditioned).
It is accepted only if every held row is within its widened bounds, every pulled row is on the
violated side of its bound and every other own row inside its set (to ``0.1 * eps_abs``), the
reduced gradient vanishes and every active row's multiplier has the sign of its bound: a KKT
point of a convex QP is its optimum, so the cascade is unchanged. Rows whose multiplier (or
slack) exceeds ``freeze_tolerance`` are frozen as after a QP. The guesses: the unconstrained
step (held rows free, own rows violated at :math:`\\dot q_{k-1}` pulled; for an equality level
the plain least-squares step), or the active set the same stage had in the previous solve
(remembered per stage and shape, also from a QP's multipliers); then the active rows with the
right sign plus the rows the last point violates (or only the worst of them). Without damping, a
set-based level whose rows do not all hold at :math:`\\dot q_{k-1}` first looks for any point
inside every row, held and own (least-norm guesses on those rows, rank-deficient ones allowed,
grown row by row when inconsistent): its objective 0 is then the optimum, all multipliers 0.
A set-based level whose rows hold at :math:`\\dot q_{k-1}` takes ``y = 0``. The least-norm
stage uses the same guesses. A stage counts one iteration per guess; ``stage_counts`` tallies
stages certified in closed form, those with rows on a bound, and QP stages.

Backends: ``"proxsuite"`` uses ``proxsuite.proxqp.dense.QP`` objects cached per stage and shape
and warm-started from their previous result (preconditioner kept from the first solve); any
other name goes through ``qpsolvers`` (two-sided rows split into one-sided ones).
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
# closed-form (KKT-certified) stages
MAX_GUESSES = 4  # active-set guesses tried per stage before the QP is solved
MAX_FEASIBLE = 6  # guesses for a point inside every row (set-based level, no damping)
GUESS_MEMORY = 256  # remembered active sets (one per stage key)
CONDITION_LIMIT = 1e6  # active rows whose singular values spread more than this: solve the QP
PRIMAL_CHECK = 0.1  # rows may exceed their (widened) bounds by PRIMAL_CHECK * eps_abs
DUAL_CHECK = 0.1  # multipliers may have the wrong sign by DUAL_CHECK * eps_abs (reduced gradient)
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)
_NO_INDEX = np.zeros(0, dtype=np.intp)
_NO_FLAGS = np.zeros(0, dtype=bool)
_NO_SIGNS = np.zeros(0, dtype=np.int8)
_UNDECIDED = np.zeros((0, 0))  # marker: the next null-space basis needs its own SVD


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


class _LevelRows:
    """One level split once into its equality rows and its set-based rows (finite bounds)."""

    __slots__ = ("name", "A_eq", "b_eq", "A_set", "l_set", "u_set")

    def __init__(self, level: Level) -> None:
        self.name = level.name
        equality = level.equality_mask
        if equality.all():
            self.A_eq, self.b_eq = level.A, level.lower
            self.A_set, self.l_set, self.u_set = level.A[:0], _EMPTY, _EMPTY
            return
        set_rows = ~equality & (np.isfinite(level.lower) | np.isfinite(level.upper))
        if equality.any():
            self.A_eq, self.b_eq = level.A[equality], level.lower[equality]
        else:
            self.A_eq, self.b_eq = level.A[:0], _EMPTY
        if set_rows.all():
            self.A_set, self.l_set, self.u_set = level.A, level.lower, level.upper
        else:
            self.A_set = level.A[set_rows]
            self.l_set, self.u_set = level.lower[set_rows], level.upper[set_rows]


@dataclass
class _Stage:
    """Outcome of one stage: step ``y``, rows to fix below (None: none), iterations, and the
    next null-space basis when the closed form has it from its own SVDs (else None)."""

    y: FloatArray
    held_binding: NDArray[np.bool_] | None
    own_binding: NDArray[np.bool_] | None
    iterations: int
    next_basis: FloatArray | None


@dataclass
class _Certified:
    """One stage in null-space coordinates ``y``, for the closed-form (KKT-certified) solve:

    ``min 0.5 ||E y - e||^2 + 0.5 sum_i dist(s_i + S_i y, [l_i, u_i])^2 + 0.5 lambda^2 ||y||^2``
    subject to ``l_H <= h + H y <= u_H``: ``E``, ``e`` the level's equality rows and errors,
    ``S``, ``s`` its set-based rows and their values at ``dq`` (the distance terms are their
    eliminated slacks), ``H``, ``h`` the held rows (widened bounds).
    """

    eq_rows: FloatArray
    eq_target: FloatArray
    set_rows: FloatArray
    set_value: FloatArray
    set_lower: FloatArray
    set_upper: FloatArray
    held_rows: FloatArray
    held_value: FloatArray
    held_lower: FloatArray
    held_upper: FloatArray
    tries: int = 0
    _norm: float = -1.0

    def norm_bound(self) -> float:
        """Upper bound of the spectral norm of every least-squares matrix of the guesses."""
        if self._norm < 0.0:
            self._norm = float(
                np.sqrt(np.sum(self.eq_rows * self.eq_rows) + np.sum(self.set_rows * self.set_rows))
            )
        return self._norm


_Guess = tuple[NDArray[np.int8], NDArray[np.int8]]  # sides of the own set rows and held rows


def _initial_guess(problem: _Certified) -> _Guess:
    """Held rows free; own set rows violated at ``dq`` pulled to the violated bound."""
    sign_S = np.zeros(problem.set_value.size, dtype=np.int8)
    if sign_S.size:
        sign_S[problem.set_value < problem.set_lower] = -1
        sign_S[problem.set_value > problem.set_upper] = 1
    return sign_S, np.zeros(problem.held_value.size, dtype=np.int8)


def _feasible_sides(
    sign: NDArray[np.int8], lower: FloatArray, upper: FloatArray
) -> NDArray[np.int8]:
    """Remembered sides with the rows whose side is an infinite bound (or gone) left free."""
    if sign.size != lower.size:
        return np.zeros(lower.size, dtype=np.int8)
    infinite = ((sign < 0) & np.isneginf(lower)) | ((sign > 0) & np.isposinf(upper))
    if infinite.any():
        sign = sign.copy()
        sign[infinite] = 0
    return sign


class _HeldRows:
    """Inequality rows of the levels solved so far, with their relaxed bounds.

    Storage is allocated once per solve (``capacity`` rows) and filled in place; released rows
    are compacted out, so the first ``count`` rows are the held ones, in the order kept.
    """

    def __init__(self, n: int, capacity: int) -> None:
        self._rows = np.empty((capacity, n))
        self._lower = np.empty(capacity)
        self._upper = np.empty(capacity)
        self._stage = np.empty(capacity)
        self.count = 0

    def __len__(self) -> int:
        return self.count

    @property
    def rows(self) -> FloatArray:
        return self._rows[: self.count]

    def keep(
        self, A: FloatArray, lower: FloatArray, upper: FloatArray, reached: FloatArray, stage: int
    ) -> None:
        """Hold rows ``lower <= A dq <= upper`` solved at ``stage`` with ``reached = A dq*``."""
        m = A.shape[0]
        if m:
            start, stop = self.count, self.count + m
            self._rows[start:stop] = A
            np.minimum(lower, reached, out=self._lower[start:stop])
            np.maximum(upper, reached, out=self._upper[start:stop])
            self._stage[start:stop] = stage
            self.count = stop

    def release(self, mask: NDArray[np.bool_]) -> FloatArray:
        """Drop the rows in ``mask`` (they become fixed equalities); return them."""
        count = self.count
        released = self._rows[:count][mask]
        keep = np.flatnonzero(~mask)
        kept = keep.size
        if kept < count:
            self._rows[:kept] = self._rows[keep]
            self._lower[:kept] = self._lower[keep]
            self._upper[:kept] = self._upper[keep]
            self._stage[:kept] = self._stage[keep]
            self.count = kept
        return released

    def stacked(self, stage: int, margin: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(C, l, u)`` over ``dq`` for ``stage``, widened by ``margin * (stage - j)``."""
        count = self.count
        widening = margin * (stage - self._stage[:count])
        return self._rows[:count], self._lower[:count] - widening, self._upper[:count] + widening


def _stage_label(label: tuple[object, ...]) -> str:
    """``("level", index, name)`` -> ``"level 2 'pose'"``; ``("least-norm",)`` -> its name."""
    if label[0] == "level":
        return f"level {label[1]} {label[2]!r}"
    return "least-norm stage"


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
        closed_form: Solve a stage without a QP when an active-set guess gives a certified KKT
            point (see module docstring); the answer is the QP's (to the solver tolerances).
            False solves every stage with ProxQP (a pure QP cascade, e.g. as a reference).
            Only the native backend takes shortcuts; qpsolvers backends are pure references.

    Attributes:
        stage_counts: Counts since construction: ``"closed_form"`` (stages certified without a
            QP), ``"active_set"`` (of those, with held rows on a bound), ``"qp"`` (QP stages).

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
        closed_form: bool = True,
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
        self.closed_form = bool(closed_form)
        # qpsolvers backends are kept as pure QP references; a regularised cascade (a finite
        # number of proximal re-solves) is not the exact least-squares solution
        self._shortcuts = (
            self.closed_form
            and backend == NATIVE_BACKEND
            and not (self.damping == 0.0 and self.regularization > 0.0)
        )
        self.stage_counts = {"closed_form": 0, "active_set": 0, "qp": 0}
        self._weight = self.damping * self.damping
        self._last_tries = 0
        self._tol_primal = PRIMAL_CHECK * self.eps_abs
        self._tol_dual = DUAL_CHECK * self.eps_abs
        self._cache: OrderedDict[tuple[object, ...], Any] = OrderedDict()
        self._guesses: dict[tuple[object, ...], _Guess] = {}

    @property
    def name(self) -> str:
        return f"hqp[{self.backend}]"

    # -- cascade --------------------------------------------------------------------------------
    def solve(self, levels: Sequence[Level]) -> SolveResult:
        """Solve the hierarchy by the QP cascade (see module docstring)."""
        started = time.perf_counter()
        n = check_levels(levels)
        level_list = list(levels)
        held = _HeldRows(n, sum(level.m for level in level_list))
        dq = np.zeros(n)
        basis = np.eye(n)
        iterations, failure = 0, ""
        try:
            for index, level in enumerate(level_list):
                if level.m == 0:
                    continue
                rows = _LevelRows(level)
                A_set, l_set, u_set = rows.A_set, rows.l_set, rows.u_set
                if basis.shape[1]:
                    stage = self._solve_level(index, rows, held, dq, basis)
                    iterations += stage.iterations
                    dq = dq + basis @ stage.y
                    # rows with a non-zero multiplier are active in every optimum of this stage
                    # (complementarity): fix them like equalities from now on (with damping
                    # this is a choice, as in the recursion: lower levels may not move a binding
                    # row back inside its set; it removes degenerate stages)
                    fixed = [rows.A_eq] if rows.A_eq.shape[0] else []
                    if stage.held_binding is not None and stage.held_binding.any():
                        fixed.append(held.release(stage.held_binding))
                    if stage.own_binding is not None and stage.own_binding.any():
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
        self, index: int, rows: _LevelRows, held: _HeldRows, dq: FloatArray, basis: FloatArray
    ) -> _Stage:
        """Optimum of one stage: closed form when certified, else the QP."""
        r = basis.shape[1]
        tries = 0
        if self._shortcuts:
            stage, tries = self._closed_form_level(index, rows, held, dq, basis)
            if stage is not None:
                return stage
        if not rows.A_set.shape[0]:
            projected = rows.A_eq @ basis
            if not projected.size or spectral_norm(projected) <= self.rank_tolerance:
                # the level lies in the span of the rows above: it cannot move dq (a zero QP
                # would be ill-posed for some backends)
                return _Stage(np.zeros(r), None, None, tries, None)
        self.stage_counts["qp"] += 1
        label = ("level", index, rows.name)
        weight = self.damping**2 if self.damping > 0.0 else self.regularization
        problem = self._level_qp(index, rows, held, dq, basis, weight, None)
        x, multipliers, iterations = self._solve_qp(("level", index), problem, label)
        if self.damping == 0.0 and weight > 0.0:
            # proximal-point re-solves centred on the last y remove the regularisation bias
            for _ in range(self.proximal_steps):
                problem = self._level_qp(index, rows, held, dq, basis, weight, x[:r])
                refined, multipliers, used = self._solve_qp(("level", index), problem, label)
                iterations += used
                change = float(np.abs(refined - x).max(initial=0.0))
                x = refined
                if change <= self.eps_abs:
                    break
        n_held = len(held)
        if self._shortcuts:
            # the QP's active set is the next solve's first guess for this stage
            sign_H = np.zeros(n_held, dtype=np.int8)
            sign_H[multipliers[:n_held] > self.eps_abs] = 1
            sign_H[multipliers[:n_held] < -self.eps_abs] = -1
            slack = x[r:]  # w > 0: the row is pulled up to its lower bound
            sign_S = np.zeros(slack.size, dtype=np.int8)
            sign_S[slack > self.eps_abs] = -1
            sign_S[slack < -self.eps_abs] = 1
            key = ("level", index, rows.A_eq.shape[0], rows.A_set.shape[0], n_held, r)
            self._remember(key, (sign_S, sign_H))
        binding = np.abs(multipliers) > self.freeze_tolerance
        return _Stage(x[:r], binding[:n_held], binding[n_held:], tries + iterations, None)

    def _closed_form_level(
        self, index: int, rows: _LevelRows, held: _HeldRows, dq: FloatArray, basis: FloatArray
    ) -> tuple[_Stage | None, int]:
        """The stage's optimum without a QP, when a closed-form KKT point is certified.

        Returns ``(stage, tries)``: ``stage`` is None when nothing was certified (the QP is
        solved), ``tries`` the number of linear solves spent.
        """
        r = basis.shape[1]
        A_set = rows.A_set
        n_set, n_eq = A_set.shape[0], rows.A_eq.shape[0]
        set_value = A_set @ dq if n_set else _EMPTY
        if (
            n_set
            and not n_eq
            and bool(((set_value >= rows.l_set) & (set_value <= rows.u_set)).all())
        ):
            # a set-based level whose rows hold at dq: y = 0 has objective 0 and keeps every
            # held row where it is (within its bounds)
            self.stage_counts["closed_form"] += 1
            return _Stage(np.zeros(r), None, None, 1, None), 0
        n_held = held.count
        if n_held:
            C_held, held_lower, held_upper = held.stacked(index, self.margin)
            held_rows, held_value = C_held @ basis, C_held @ dq
        else:
            held_rows, held_value = np.zeros((0, r)), _EMPTY
            held_lower = held_upper = _EMPTY
        set_rows = A_set @ basis if n_set else np.zeros((0, r))
        if not n_eq and self.damping == 0.0:
            # set-based level, some rows violated at dq: objective 0 (the optimum) at any point
            # inside every row, held and own; look for one as the least-norm point of
            # that polytope (active-set guesses, own rows as hard constraints)
            stage = self._feasible_point(
                ("feasible", index, n_set, n_held, r),
                np.vstack((held_rows, set_rows)),
                np.concatenate((held_value, set_value)),
                np.concatenate((held_lower, rows.l_set)),
                np.concatenate((held_upper, rows.u_set)),
                n_held,
            )
            if stage is not None:
                return stage, 0
            stage_tries = self._last_tries
        else:
            stage_tries = 0
        eq_rows = rows.A_eq @ basis
        eq_target = rows.b_eq - rows.A_eq @ dq
        key = ("level", index, n_eq, n_set, n_held, r)
        remembered = self._guesses.get(key)
        start: _Guess | None = None
        tries = 0
        if not n_set and (remembered is None or not remembered[1].any()):
            # least squares of the equality rows: the optimum when the held rows allow it
            tries = 1
            try:
                U, singular, Vt = full_svd(eq_rows)
            except np.linalg.LinAlgError:
                return None, tries
            k = singular.size
            rank = int(np.count_nonzero(singular > self.rank_tolerance))
            if self.damping > 0.0:
                gains = singular / (singular * singular + self._weight)
                step = Vt[:k].T @ (gains * (U[:, :k].T @ eq_target))
            else:
                step = Vt[:rank].T @ ((U[:, :rank].T @ eq_target) / singular[:rank])
            if not np.isfinite(step).all():
                return None, tries
            if n_held:
                value = held_value + held_rows @ step
                below, above = held_lower - value, value - held_upper
                tol = self._tol_primal
                if max(float(below.max()), float(above.max())) > tol:
                    sign_H = np.zeros(n_held, dtype=np.int8)
                    sign_H[below > tol] = -1
                    sign_H[above > tol] = 1
                    start = (_NO_SIGNS, sign_H)
            if start is None:
                self.stage_counts["closed_form"] += 1
                return _Stage(step, None, None, tries, basis @ Vt[rank:].T), 0
        problem = _Certified(
            eq_rows=eq_rows,
            eq_target=eq_target,
            set_rows=set_rows,
            set_value=set_value,
            set_lower=rows.l_set,
            set_upper=rows.u_set,
            held_rows=held_rows,
            held_value=held_value,
            held_lower=held_lower,
            held_upper=held_upper,
            tries=tries,
        )
        found = self._certify(key, problem, basis, start, remembered)
        if found is not None:
            found.iterations += stage_tries
        return found, problem.tries + stage_tries

    def _certify(
        self,
        key: tuple[object, ...],
        problem: _Certified,
        basis: FloatArray,
        start: _Guess | None,
        remembered: _Guess | None,
    ) -> _Stage | None:
        """KKT-certified active-set guesses for one stage (see :class:`_Certified`).

        The first guess is the active set this stage had in the previous solve (when the
        shapes match), else ``start``, else the unconstrained one (held rows free, own set rows
        violated at ``dq`` pulled to their bounds). Each next guess keeps the active rows whose
        multipliers have the right sign and adds the rows the last point violates (own rows are
        re-classified by their value), at most ``MAX_GUESSES`` solves in all. A guess whose
        active rows are too many, rank-deficient or ill-conditioned is dropped. Returns None
        when nothing was certified.
        """
        spare: _Guess | None = None
        if remembered is not None:
            guess = (
                _feasible_sides(remembered[0], problem.set_lower, problem.set_upper),
                _feasible_sides(remembered[1], problem.held_lower, problem.held_upper),
            )
            spare = start if start is not None else _initial_guess(problem)
        else:
            guess = start if start is not None else _initial_guess(problem)
        cautious: _Guess | None = None
        while problem.tries < MAX_GUESSES:
            outcome = self._try_guess(problem, guess)
            if isinstance(outcome, _Stage):
                self._remember(key, guess)
                self.stage_counts["closed_form"] += 1
                if outcome.next_basis is not None:
                    outcome.next_basis = basis @ outcome.next_basis
                return outcome
            if outcome is None:
                if cautious is not None:
                    guess, cautious = cautious, None
                elif spare is not None:
                    guess, spare = spare, None
                else:
                    break
                continue
            guess, cautious = outcome
        self._remember(key, guess)  # where the guesses were heading: the next solve's start
        return None

    def _feasible_point(
        self,
        key: tuple[object, ...],
        rows: FloatArray,
        value: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        n_held: int,
    ) -> _Stage | None:
        """A step ``y`` with ``lower <= value + rows y <= upper`` (every row), or None.

        Active-set guesses on ``min ||y||^2`` over that polytope, starting from the rows
        violated at ``y = 0`` on their violated bound (or the sides remembered from the last
        solve). Each guess is the least-norm solution of its rows on their bounds (truncated
        SVD: rank-deficient guesses are fine as long as they are consistent); the first one
        inside every row is returned, as such a point is optimal. Rows whose multiplier has the
        wrong sign leave, violated rows enter. ``self._last_tries`` counts the solves.
        """
        r = rows.shape[1]
        tol, tol_dual = self._tol_primal, self._tol_dual
        remembered = self._guesses.get(key)
        if remembered is not None:
            sign = _feasible_sides(remembered[1], lower, upper)
        else:
            sign = np.zeros(value.size, dtype=np.int8)
            own = slice(n_held, None)
            sign[own][value[own] < lower[own]] = -1
            sign[own][value[own] > upper[own]] = 1
        tries = 0
        cautious = False
        found: _Stage | None = None
        while tries < MAX_FEASIBLE:
            tries += 1
            active = np.flatnonzero(sign)
            if active.size:
                N = rows[active]
                on_upper = sign[active] > 0
                d = np.where(on_upper, upper[active], lower[active]) - value[active]
                try:
                    U, s, Vt = full_svd(N)
                except np.linalg.LinAlgError:
                    break
                rank = int(np.count_nonzero(s > max(self.rank_tolerance, s[0] / CONDITION_LIMIT)))
                y = Vt[:rank].T @ ((U[:, :rank].T @ d) / s[:rank])
                if not np.isfinite(y).all():
                    break
                if float(np.abs(N @ y - d).max()) > tol:
                    # the guessed rows cannot all be on their bounds: grow the guess from its
                    # most violated row instead, one row at a time
                    if cautious:
                        break
                    cautious = True
                    worst = int(active[np.argmax(np.abs(d))])
                    sign = np.where(np.arange(sign.size) == worst, sign, 0).astype(np.int8)
                    continue
                multipliers = -(U[:, :rank] @ ((Vt[:rank] @ y) / s[:rank]))
            else:
                y = np.zeros(r)
            reached = value + rows @ y
            below, above = lower - reached, reached - upper
            if max(float(below.max()), float(above.max())) <= tol:
                found = _Stage(y, None, None, tries, None)
                self._remember(key, (_NO_SIGNS, sign))
                self.stage_counts["closed_form"] += 1
                if active.size:
                    self.stage_counts["active_set"] += 1
                break
            following = sign.copy()
            if active.size:
                wrong = np.where(on_upper, multipliers < -tol_dual, multipliers > tol_dual)
                following[active[wrong]] = 0
            if cautious:
                entering = int(np.argmax(np.maximum(below, above)))
                following[entering] = -1 if below[entering] > above[entering] else 1
            else:
                following[below > tol] = -1
                following[above > tol] = 1
            if np.array_equal(following, sign):
                break
            sign = following
        self._last_tries = tries
        return found

    def _remember(self, key: tuple[object, ...], guess: _Guess) -> None:
        if len(self._guesses) >= GUESS_MEMORY:
            self._guesses.clear()
        self._guesses[key] = guess

    def _try_guess(
        self, p: _Certified, guess: _Guess
    ) -> _Stage | tuple[_Guess, _Guess | None] | None:
        """Solve one active-set guess in closed form and check the KKT conditions.

        Returns the stage (``next_basis`` in null-space coordinates, or None) when certified,
        else the next guess and a cautious alternative (only the most violated row added), or
        None when the guess cannot be solved reliably or leads nowhere.
        """
        p.tries += 1
        sign_S, sign_H = guess
        weight, tol, tol_dual = self._weight, self._tol_primal, self._tol_dual
        r = p.eq_rows.shape[1]
        M, t = p.eq_rows, p.eq_target
        pulled = np.flatnonzero(sign_S) if sign_S.size else _NO_INDEX
        if pulled.size:
            pulled_up = sign_S[pulled] > 0
            bounds = np.where(pulled_up, p.set_upper[pulled], p.set_lower[pulled])
            M = np.vstack((M, p.set_rows[pulled]))
            t = np.concatenate((t, bounds - p.set_value[pulled]))
        active = np.flatnonzero(sign_H) if sign_H.size else _NO_INDEX
        k = active.size
        if k > r:
            return None
        if k:
            N = p.held_rows[active]
            on_upper = sign_H[active] > 0
            d = np.where(on_upper, p.held_upper[active], p.held_lower[active])
            d = d - p.held_value[active]
            try:
                U_N, s_N, Vt_N = full_svd(N)
            except np.linalg.LinAlgError:
                return None
            if not s_N[-1] > max(self.rank_tolerance, s_N[0] / CONDITION_LIMIT):
                return None
            free = Vt_N[k:].T  # directions that keep the active rows on their bounds
            particular = Vt_N[:k].T @ ((U_N.T @ d) / s_N)
            reduced, target = M @ free, t - M @ particular
        else:
            reduced, target = M, t
        columns = reduced.shape[1]
        inner: FloatArray | None = None  # null space of the reduced rows (None: all of it)
        if reduced.shape[0] and columns:
            try:
                U_R, s_R, Vt_R = full_svd(reduced)
            except np.linalg.LinAlgError:
                return None
            q = s_R.size
            rank = int(np.count_nonzero(s_R > self.rank_tolerance))
            if weight > 0.0:
                u = Vt_R[:q].T @ ((s_R / (s_R * s_R + weight)) * (U_R[:, :q].T @ target))
            else:
                u = Vt_R[:rank].T @ ((U_R[:, :rank].T @ target) / s_R[:rank])
            inner = Vt_R[rank:].T
            if (
                k
                and rank
                and s_R[rank - 1] <= 2.0 * self.rank_tolerance * (1.0 + p.norm_bound() / s_N[-1])
            ):
                # a kept singular value near the cut: the SVD of the stacked rows decides
                inner = _UNDECIDED
        else:
            u = np.zeros(columns)
        y = particular + free @ u if k else u
        if not np.isfinite(y).all():
            return None
        # stationarity: the reduced gradient vanishes; the active rows' multipliers from it
        stationary = True
        multipliers = _EMPTY
        if k or pulled.size:
            gradient = M.T @ (M @ y - t) + weight * y
            if k:
                if columns:
                    stationary = float(np.abs(free.T @ gradient).max()) <= tol_dual
                multipliers = -(U_N @ ((Vt_N[:k] @ gradient) / s_N))
            else:
                stationary = float(np.abs(gradient).max()) <= tol_dual
        # primal feasibility of the held rows, multiplier signs, own rows on their pieces
        feasible = True
        if sign_H.size:
            value_H = p.held_value + p.held_rows @ y
            below_H, above_H = p.held_lower - value_H, value_H - p.held_upper
            feasible = max(float(below_H.max()), float(above_H.max())) <= tol
        wrong_sign = _NO_FLAGS
        if k:
            wrong_sign = np.where(on_upper, multipliers < -tol_dual, multipliers > tol_dual)
        bad_S = _NO_FLAGS
        if sign_S.size:
            value_S = p.set_value + p.set_rows @ y
            from_lower, from_upper = value_S - p.set_lower, value_S - p.set_upper
            bad_S = np.where(
                sign_S == 0,
                (from_lower < -tol) | (from_upper > tol),
                np.where(sign_S < 0, from_lower > tol, from_upper < -tol),
            )
        if stationary and feasible and not wrong_sign.any() and not bad_S.any():
            held_binding = own_binding = None
            all_fixed = True
            if k:
                frozen = np.abs(multipliers) > self.freeze_tolerance
                held_binding = np.zeros(sign_H.size, dtype=bool)
                held_binding[active] = frozen
                all_fixed = bool(frozen.all())
            if pulled.size:
                pulled_violation = np.where(pulled_up, from_upper[pulled], from_lower[pulled])
                frozen = np.abs(pulled_violation) > self.freeze_tolerance
                own_binding = np.zeros(sign_S.size, dtype=bool)
                own_binding[pulled] = frozen
                all_fixed = all_fixed and bool(frozen.all())
            next_coordinates = None
            if all_fixed and inner is not _UNDECIDED:
                # the rows fixed for the stages below are exactly those of this solve: their
                # null space is free @ null(reduced), from the SVDs above
                if inner is None:
                    next_coordinates = free if k else None
                else:
                    next_coordinates = free @ inner if k else inner
            if k:
                self.stage_counts["active_set"] += 1
            return _Stage(y, held_binding, own_binding, p.tries, next_coordinates)
        next_H = sign_H.copy()
        if k:
            next_H[active[wrong_sign]] = 0
        cautious: _Guess | None = None
        if sign_H.size:
            violated = np.maximum(below_H, above_H)
            entering = np.flatnonzero(violated > tol)
            if entering.size > 1:
                # in case adding every violated row overshoots: only the worst one
                worst = int(entering[np.argmax(violated[entering])])
                cautious_H = next_H.copy()
                cautious_H[worst] = -1 if below_H[worst] > tol else 1
                cautious = (sign_S, cautious_H)
            next_H[below_H > tol] = -1
            next_H[above_H > tol] = 1
        next_S = sign_S
        if bad_S.any():
            next_S = sign_S.copy()
            next_S[bad_S] = np.where(
                from_lower[bad_S] < 0.0, -1, np.where(from_upper[bad_S] > 0.0, 1, 0)
            )
        if np.array_equal(next_H, sign_H) and next_S is sign_S:
            return None
        return (next_S, next_H), cautious

    def _level_qp(
        self,
        index: int,
        rows: _LevelRows,
        held: _HeldRows,
        dq: FloatArray,
        basis: FloatArray,
        weight: float,
        center: FloatArray | None,
    ) -> _QP:
        """QP of one level over ``x = (y, w_I)``, ``dq_k = dq + basis y``.

        Constraint rows: the held rows first, then the level's own set-based rows.
        """
        r = basis.shape[1]
        A_eq, A_set = rows.A_eq, rows.A_set
        m_in = A_set.shape[0]
        projected = A_eq @ basis
        error_eq = rows.b_eq - A_eq @ dq
        value_set = A_set @ dq
        H = np.zeros((r + m_in, r + m_in))
        H[:r, :r] = projected.T @ projected
        H[:r, :r] += weight * np.eye(r)
        H[r:, r:] = np.eye(m_in)
        g = np.zeros(r + m_in)
        g[:r] = -(projected.T @ error_eq)
        if center is not None:
            g[:r] -= weight * center
        C_held, l_held, u_held = held.stacked(index, self.margin)
        held_value = C_held @ dq
        n_held = C_held.shape[0]
        C = np.zeros((n_held + m_in, r + m_in))
        C[:n_held, :r] = C_held @ basis
        C[n_held:, :r] = A_set @ basis
        C[n_held:, r:] = np.eye(m_in)
        lower = np.concatenate((l_held - held_value, rows.l_set - value_set))
        upper = np.concatenate((u_held - held_value, rows.u_set - value_set))
        return _QP(H, g, C, lower, upper)

    def _least_norm(
        self, stage: int, held: _HeldRows, dq: FloatArray, basis: FloatArray
    ) -> tuple[FloatArray, int]:
        """Least-norm point ``dq + basis y`` that keeps every level at its optimum."""
        r = basis.shape[1]
        coordinates = basis.T @ dq
        if len(held) == 0:
            # closed form: remove the component of dq in range(basis)
            return dq - basis @ coordinates, 0
        C_held, l_held, u_held = held.stacked(stage, self.margin)
        tries = 0
        if self._shortcuts:
            # min ||y + Z^T dq||^2 under the held rows: least squares with E = I
            problem = _Certified(
                eq_rows=np.eye(r),
                eq_target=-coordinates,
                set_rows=np.zeros((0, r)),
                set_value=_EMPTY,
                set_lower=_EMPTY,
                set_upper=_EMPTY,
                held_rows=C_held @ basis,
                held_value=C_held @ dq,
                held_lower=l_held,
                held_upper=u_held,
            )
            key = ("least-norm", len(held), r)
            found = self._certify(key, problem, basis, None, self._guesses.get(key))
            if found is not None:
                return dq + basis @ found.y, problem.tries
            tries = problem.tries
        self.stage_counts["qp"] += 1
        held_value = C_held @ dq
        qp = _QP(np.eye(r), coordinates, C_held @ basis, l_held - held_value, u_held - held_value)
        y, _, used = self._solve_qp(("least-norm",), qp, ("least-norm",))
        return dq + basis @ y, tries + used

    # -- backends -------------------------------------------------------------------------------
    def _solve_qp(
        self, stage: tuple[object, ...], problem: _QP, label: tuple[object, ...]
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
            raise StageFailedError(
                f"{_stage_label(label)}: {self.backend} returned a non-finite solution"
            )
        return x, multipliers, used

    def _solve_proxsuite(
        self, stage: tuple[object, ...], problem: _QP, label: tuple[object, ...]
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
            qp.update(
                problem.H, problem.g, None, None, C, lower, upper, update_preconditioner=False
            )
            qp.solve()
        info = qp.results.info
        used = int(info.iter)  # summed over the attempts below
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            if warm:
                # a stale warm start can stall ProxQP: retry once from scratch before failing
                qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.solve()
                qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                info = qp.results.info
                used += int(info.iter)
            if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
                # Degenerate stages (many frozen rows) can make ProxQP report a feasible QP as
                # primal infeasible or stall at the strict accuracy: one cold solve with 10x
                # looser tolerances before the stage counts as failed (seen on the bop mission
                # at the posture level, where daqp and quadprog solve the same stage).
                qp = self._loose_proxsuite(problem, n_var, n_in)
                info = qp.results.info
                used += int(info.iter)
            if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
                raise StageFailedError(
                    f"{_stage_label(label)}: proxsuite status {info.status.name} after "
                    f"{used} iterations over its attempts (max_iter = {self.max_iter} each)"
                )
        x = np.array(qp.results.x, dtype=np.float64)
        multipliers = np.array(qp.results.z, dtype=np.float64) if n_in else np.zeros(0)
        return x, multipliers, used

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

    def _solve_qpsolvers(
        self, problem: _QP, label: tuple[object, ...]
    ) -> tuple[FloatArray, FloatArray, int]:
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
                f"{_stage_label(label)}: {self.backend} raised {type(error).__name__}: {error}"
            ) from None
        if not solution.found or solution.x is None:
            raise StageFailedError(f"{_stage_label(label)}: {self.backend} found no solution")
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
