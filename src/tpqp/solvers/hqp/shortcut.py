"""Closed-form stages: active-set guesses solved by SVD and certified as KKT points.

Before a stage's QP is built, a few active-set guesses are solved in closed form and the first
one that is a certified KKT point of the stage QP is taken. A guess puts some held rows on one
of their bounds and pulls some of the level's set rows to a bound (their slack terms become
least-squares rows); the equality-constrained least squares is solved by SVD in null-space
coordinates (absolute rank tolerance for the objective; active rows must be well conditioned),
each by :func:`tpqp.solvers.hqp.kernels.try_guess`. A stage's whole sequence of guesses (its
warm guess, an equality stage's least-squares step, the cold guesses and their certificates)
is one compiled call (:func:`~tpqp.solvers.hqp.guess_kernels.certify_stage`; a level's stage
is built in the same call, :func:`~tpqp.solvers.hqp.guess_kernels.level_guesses`);
:data:`COMPILED_GUESSES` off runs the same sequence as a Python loop of
:func:`~tpqp.solvers.hqp.kernels.try_guess` calls, the reference the tests compare it with
(the same bits).
It is accepted only if every held row is within its widened bounds, every pulled row is on the
violated side of its bound and every other own row inside its set (to ``0.1 * eps_abs``), the
reduced gradient vanishes and every active row's multiplier has the sign of its bound: a KKT
point of a convex QP is its optimum, so the cascade is unchanged. Rows whose multiplier (or
slack) exceeds ``freeze_tolerance`` are frozen as after a QP.

Warm start: from one control cycle to the next the active set rarely changes, so the first
guess of a stage is the active set that the previous ``solve()`` certified for the same level,
or that DAQP reported for it (same rows, held rows of the same layout; else none). It is one
extra solve, outside the allowance and the guess count (tried even once the allowance of
the solve is spent, then alone before the QP; when it is not certified, the next guess it
gives is tried too, once), taken only when certified like any guess and strictly
complementary (every row it puts on a bound frozen): the stage optimum is
unchanged up to the certificate tolerance, and a warm guess that fails leaves the cold sequence
exactly as it was. Warm and cold answers differ by at most 1.3e-12 in ``dq`` on the ``bop``
states in trajectory order, 1.4e-10 on drifting GIRONA 500 stacks and 2.4e-8 on the ``trap``
states (``docs/solvers.md``). The same sequence of solves gives the
same bits; :meth:`ClosedForm.forget` (``HQPSolver.reset()``) drops the history.

The cold guesses depend on the stage alone: the unconstrained step (held
rows free, own rows violated at :math:`\\dot q_{k-1}` pulled; for an equality level the plain
least-squares step), or the active set a QP backend reported for this stage (the *polish* of a
backend's answer: the certified point is a function of the active set only, so the answer does
not carry the backend's last bits); then the active rows with the right sign plus the rows the
last point violates (or only the worst of them). Without damping, a set-based level whose rows
do not all hold at :math:`\\dot q_{k-1}` first looks for any point inside every row, held and
own (least-norm guesses on those rows, rank-deficient ones allowed, grown row by row when
inconsistent): its objective 0 is then the optimum. When they find none, the solver has DAQP
solve ``min ||y||^2`` over those rows and certifies its active set the same way
(:meth:`ClosedForm.polish_inside`; the stage's warm guess at the next solve). A set-based
level whose rows hold at
:math:`\\dot q_{k-1}` takes ``y = 0``. A stage counts one iteration per guess.

Why it stays whole (about 830 lines): the guesses, their certificate, the allowance per
solve and the warm guesses are one procedure on one :class:`Certified` problem (the
arithmetic of one guess, the compiled sequence of guesses and the feasible-point loop are in
:mod:`tpqp.solvers.hqp.kernels`; the Python loop stays as their reference).
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tpqp.finite import all_finite
from tpqp.jit import JIT_DISABLED
from tpqp.levels import FloatArray
from tpqp.solvers.hqp import guess_kernels, kernels
from tpqp.solvers.hqp.stage import HeldRows, LevelRows
from tpqp.solvers.linalg import full_svd

__all__ = ["Certified", "ClosedForm", "InsideSearch", "Stage", "guess_from_qp"]

MAX_GUESSES = 4  # active-set guesses tried per stage before the QP is solved
MAX_FEASIBLE = 6  # guesses for a point inside every row (set-based level, no damping)
WARM_STEPS = 2  # solves of a warm guess: the remembered active set, then one step on from it
# linear solves the closed form may spend per solve() before every further stage goes straight
# to the QP (a guess costs about as much as a whole DAQP solve of a small stage; the bundled
# missions spend at most 12 and random stacks up to 35: over 1,200 of those, CPU p99 / max
# went from 2.4 / 3.2 ms to 1.8 / 2.4 ms with 8; the bop mission's solve times did not move)
SOLVE_GUESSES = 8
# the guesses of a stage in one compiled call (guess_kernels.certify_stage); False: the Python loop
# of certify() (the reference the tests compare the compiled guesses with)
COMPILED_GUESSES = True
PRIMAL_CHECK = 0.1  # rows may exceed their (widened) bounds by PRIMAL_CHECK * eps_abs
DUAL_CHECK = 0.1  # multipliers may have the wrong sign by DUAL_CHECK * eps_abs (reduced gradient)
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)
_NO_SIGNS = np.zeros(0, dtype=np.int8)


@dataclass
class Stage:
    """Outcome of one stage: step ``y``, rows to fix below (None: none), iterations, and the
    next null-space basis when the closed form has it from its own SVDs (else None)."""

    y: FloatArray
    held_binding: NDArray[np.bool_] | None
    own_binding: NDArray[np.bool_] | None
    iterations: int
    next_basis: FloatArray | None


@dataclass
class InsideSearch:
    """A set-based stage without damping as a search for a point inside every row:
    ``lower <= value + rows y <= upper`` over the held rows (the first ``n_held``) and the
    level's own rows, and the warm-start memory of the stage (its key and layout)."""

    rows: FloatArray
    value: FloatArray
    lower: FloatArray
    upper: FloatArray
    n_held: int
    memory: tuple[tuple[int, str], tuple[int, int, int, bytes]]


# the ten arrays of a stage as the guess kernel takes them (Certified.kernel_arrays)
_KernelArrays = tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
]


@dataclass
class Certified:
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
    _arrays: _KernelArrays | None = None

    def kernel_arrays(self) -> _KernelArrays:
        """The ten arrays in the kernel's one array type (:func:`_writable`), made once per
        stage rather than once per guess."""
        if self._arrays is None:
            self._arrays = (
                _writable(self.eq_rows),
                _writable(self.eq_target),
                _writable(self.set_rows),
                _writable(self.set_value),
                _writable(self.set_lower),
                _writable(self.set_upper),
                _writable(self.held_rows),
                _writable(self.held_value),
                _writable(self.held_lower),
                _writable(self.held_upper),
            )
        return self._arrays

    def norm_bound(self) -> float:
        """Upper bound of the spectral norm of every least-squares matrix of the guesses."""
        if self._norm < 0.0:
            self._norm = float(
                np.sqrt(np.sum(self.eq_rows * self.eq_rows) + np.sum(self.set_rows * self.set_rows))
            )
        return self._norm


Guess = tuple[NDArray[np.int8], NDArray[np.int8]]  # sides of the own set rows and held rows
# a stage of the cascade (level index, or the least-norm stage's index, and which closed form)
WarmKey = tuple[int, str]
# what a remembered guess fits: rows of the level (equality, set-based), null-space columns and
# the layout of the held rows (HeldRows.layout)
Layout = tuple[int, int, int, bytes]


def initial_guess(problem: Certified) -> Guess:
    """Held rows free; own set rows violated at ``dq`` pulled to the violated bound."""
    sign_S = np.zeros(problem.set_value.size, dtype=np.int8)
    if sign_S.size:
        sign_S[problem.set_value < problem.set_lower] = -1
        sign_S[problem.set_value > problem.set_upper] = 1
    return sign_S, np.zeros(problem.held_value.size, dtype=np.int8)


class ClosedForm:
    """Closed-form (KKT-certified) stage solves of one :class:`~tpqp.solvers.HQPSolver`.

    Args:
        damping: :math:`\\lambda \\ge 0` of the cascade.
        rank_tolerance: Absolute singular-value cut-off.
        eps_abs: Accuracy of the certificates (primal and dual checks at ``0.1 * eps_abs``).
        freeze_tolerance: Multiplier (or slack) above which a row is fixed for the stages below.
        margin: Widening per stage of the held bounds.
        stage_counts: Counters shared with the solver (``"closed_form"``, ``"active_set"``).
    """

    def __init__(
        self,
        *,
        damping: float,
        rank_tolerance: float,
        eps_abs: float,
        freeze_tolerance: float,
        margin: float,
        stage_counts: dict[str, int],
    ) -> None:
        self.damping = damping
        self.rank_tolerance = rank_tolerance
        self.freeze_tolerance = freeze_tolerance
        self.margin = margin
        self.stage_counts = stage_counts
        self._weight = damping * damping
        self._tol_primal = PRIMAL_CHECK * eps_abs
        self._tol_dual = DUAL_CHECK * eps_abs
        self._last_tries = 0
        # the search for a point inside every row of the last stage, when it failed (else None)
        self.inside: InsideSearch | None = None
        self.allowance = SOLVE_GUESSES  # linear solves left in this solve(): see start()
        # active sets certified by the previous solve() (warm guesses of this one) and by this
        # one, per stage, with the layout they fit
        self._previous: dict[WarmKey, tuple[Layout, Guess]] = {}
        self._certified: dict[WarmKey, tuple[Layout, Guess]] = {}

    def start(self) -> None:
        """A new solve(): the allowance of closed-form guesses is full again, and the active
        sets the last solve certified become this one's warm guesses."""
        self.allowance = SOLVE_GUESSES
        self._previous, self._certified = self._certified, {}

    def forget(self) -> None:
        """Drop every remembered active set: the next solve is a cold one."""
        self._previous, self._certified = {}, {}

    def remember(
        self, index: int, rows: LevelRows, held: HeldRows, basis: FloatArray, guess: Guess
    ) -> None:
        """Remember ``guess`` (a QP backend's active set of level ``index``) as the level's warm
        guess for the next solve (it is certified there before it is used)."""
        layout = (rows.A_eq.shape[0], rows.A_set.shape[0], basis.shape[1], held.layout())
        self._certified[(index, "kkt")] = (layout, guess)

    def _recall(self, key: WarmKey, layout: Layout) -> Guess | None:
        remembered = self._previous.get(key)
        if remembered is None or remembered[0] != layout:
            return None
        return remembered[1]

    def problem(
        self, index: int, rows: LevelRows, held: HeldRows, dq: FloatArray, basis: FloatArray
    ) -> Certified:
        """The stage of level ``index`` in null-space coordinates (see :class:`Certified`)."""
        r = basis.shape[1]
        A_set = rows.A_set
        n_set = A_set.shape[0]
        if held.count:
            C_held, held_lower, held_upper = held.stacked(index, self.margin)
            held_rows, held_value = C_held @ basis, C_held @ dq
        else:
            held_rows, held_value = np.zeros((0, r)), _EMPTY
            held_lower = held_upper = _EMPTY
        return Certified(
            eq_rows=rows.A_eq @ basis,
            eq_target=rows.b_eq - rows.A_eq @ dq,
            set_rows=A_set @ basis if n_set else np.zeros((0, r)),
            set_value=A_set @ dq if n_set else _EMPTY,
            set_lower=rows.l_set,
            set_upper=rows.u_set,
            held_rows=held_rows,
            held_value=held_value,
            held_lower=held_lower,
            held_upper=held_upper,
        )

    def least_norm(
        self, stage: int, held: HeldRows, dq: FloatArray, basis: FloatArray
    ) -> tuple[FloatArray | None, int]:
        """The least-norm stage's step ``y`` in closed form, when certified (None: solve the
        QP), and the linear solves spent, taken from the allowance of the solve (once it is
        spent, only the warm guess is tried)."""
        problem = self.least_norm_problem(stage, held, dq, basis)
        layout = (basis.shape[1], 0, 0, held.layout())
        # once the allowance is spent only the warm guess is tried (outside it), then the QP
        found = self.certify(
            problem, basis, None, ((stage, "kkt"), layout), cold=self.allowance > 0
        )
        self.allowance -= problem.tries
        return (None if found is None else found.y), problem.tries

    def least_norm_problem(
        self, stage: int, held: HeldRows, dq: FloatArray, basis: FloatArray
    ) -> Certified:
        """``min ||y + Z^T dq||^2`` under the held rows: least squares with ``E = I``."""
        r = basis.shape[1]
        C_held, l_held, u_held = held.stacked(stage, self.margin)
        return Certified(
            eq_rows=np.eye(r),
            eq_target=-(basis.T @ dq),
            set_rows=np.zeros((0, r)),
            set_value=_EMPTY,
            set_lower=_EMPTY,
            set_upper=_EMPTY,
            held_rows=C_held @ basis,
            held_value=C_held @ dq,
            held_lower=l_held,
            held_upper=u_held,
        )

    def level(
        self, index: int, rows: LevelRows, held: HeldRows, dq: FloatArray, basis: FloatArray
    ) -> tuple[Stage | None, int]:
        """The stage's optimum without a QP, when a closed-form KKT point is certified.

        Returns ``(stage, tries)``: ``stage`` is None when nothing was certified (the QP is
        solved), ``tries`` the number of linear solves spent (taken from the allowance of the
        solve: once it is spent, only the one-solve closed forms and the warm guesses are
        tried).
        """
        self.inside = None
        stage, tries = self._level(index, rows, held, dq, basis)
        self.allowance -= tries
        return stage, tries

    def _level(
        self, index: int, rows: LevelRows, held: HeldRows, dq: FloatArray, basis: FloatArray
    ) -> tuple[Stage | None, int]:
        r = basis.shape[1]
        A_set = rows.A_set
        n_set, n_eq = A_set.shape[0], rows.A_eq.shape[0]
        set_value = A_set @ dq if n_set else _EMPTY
        if (
            n_set
            and not n_eq
            and np.count_nonzero((set_value >= rows.l_set) & (set_value <= rows.u_set)) == n_set
        ):
            # a set-based level whose rows hold at dq: y = 0 has objective 0 and keeps every
            # held row where it is (within its bounds)
            self.stage_counts["closed_form"] += 1
            return Stage(np.zeros(r), None, None, 1, None), 1
        layout = (n_eq, n_set, r, held.layout())
        if COMPILED_GUESSES and (n_eq or self.damping > 0.0) and basis.flags.c_contiguous:
            # no search for a point inside every row: the stage's products and guesses in one
            # compiled call
            return self._compiled_level(index, rows, held, dq, basis, layout)
        problem = self.problem(index, rows, held, dq, basis)
        n_held = held.count
        stage_tries = 0
        if not n_eq and self.damping == 0.0:
            # set-based level, some rows violated at dq: objective 0 (the optimum) at any point
            # inside every row, held and own; look for one as the least-norm point of
            # that polytope (active-set guesses, own rows as hard constraints; once the
            # allowance is spent, the warm guess alone)
            search = InsideSearch(
                _writable(np.vstack((problem.held_rows, problem.set_rows))),
                _writable(np.concatenate((problem.held_value, set_value))),
                _writable(np.concatenate((problem.held_lower, rows.l_set))),
                _writable(np.concatenate((problem.held_upper, rows.u_set))),
                n_held,
                ((index, "inside"), layout),
            )
            with np.errstate(all="ignore"):  # overflow at extreme scales: non-finite, dropped
                stage = self._feasible_point(search, MAX_FEASIBLE if self.allowance > 0 else 0)
            stage_tries = self._last_tries
            if stage is not None:
                return stage, stage_tries
            self.inside = search
        start: Guess | None = None
        tried: Guess | None = None
        if not n_set and n_eq and COMPILED_GUESSES:
            # the warm guess, the least-squares step and the guesses in one compiled call
            found = self._compiled(
                problem,
                basis,
                None,
                ((index, "kkt"), layout),
                self.allowance - stage_tries,
                equality=True,
            )
            if found is not None:
                found.iterations += stage_tries
            return found, problem.tries + stage_tries
        if not n_set and n_eq:
            warm = self._recall((index, "kkt"), layout)
            if warm is not None and np.count_nonzero(warm[1]):
                # held rows were on a bound at the previous solve: their warm guess first
                # (the least-squares step below frees them all)
                tried = warm
                stage = self._warm_guess(problem, basis, ((index, "kkt"), layout), warm)
                if stage is not None:
                    return stage, stage_tries
            # least squares of the equality rows: the optimum when the held rows allow it
            problem.tries = 1
            arrays = problem.kernel_arrays()
            code, step, null, sign_H = kernels.least_squares_step(
                arrays[0],
                arrays[1],
                *arrays[6:],
                self._weight,
                self.rank_tolerance,
                self._tol_primal,
            )
            if code == kernels.FAILED:
                return None, 1 + stage_tries
            if code == kernels.CERTIFIED:
                self.stage_counts["closed_form"] += 1
                return Stage(step, None, None, 1, basis @ null), 1 + stage_tries
            start = (_NO_SIGNS, sign_H)
        elif not n_set:
            # (a level of free rows only: the least squares of no rows)
            problem.tries = 1
            try:
                U, singular, Vt = full_svd(problem.eq_rows)
            except np.linalg.LinAlgError:
                return None, 1 + stage_tries
            k = singular.size
            rank = int(np.count_nonzero(singular > self.rank_tolerance))
            target = problem.eq_target
            if self.damping > 0.0:
                gains = singular / (singular * singular + self._weight)
                step = Vt[:k].T @ (gains * (U[:, :k].T @ target))
            else:
                step = Vt[:rank].T @ ((U[:, :rank].T @ target) / singular[:rank])
            if not all_finite(step):
                return None, 1 + stage_tries
            if n_held:
                value = problem.held_value + problem.held_rows @ step
                below, above = problem.held_lower - value, value - problem.held_upper
                tol = self._tol_primal
                if max(float(below.max()), float(above.max())) > tol:
                    sign_H = np.zeros(n_held, dtype=np.int8)
                    sign_H[below > tol] = -1
                    sign_H[above > tol] = 1
                    start = (_NO_SIGNS, sign_H)
            if start is None:
                self.stage_counts["closed_form"] += 1
                return Stage(step, None, None, 1, basis @ Vt[rank:].T), 1 + stage_tries
        # once the allowance is spent only the warm guess is tried (outside it), then the QP
        cold = self.allowance > problem.tries + stage_tries
        found = self.certify(
            problem, basis, start, ((index, "kkt"), layout), cold=cold, tried=tried
        )
        if found is not None:
            found.iterations += stage_tries
        return found, problem.tries + stage_tries

    def certify(
        self,
        problem: Certified,
        basis: FloatArray,
        start: Guess | None,
        memory: tuple[WarmKey, Layout] | None = None,
        *,
        cold: bool = True,
        tried: Guess | None = None,
    ) -> Stage | None:
        """KKT-certified active-set guesses for one stage (see :class:`Certified`).

        With ``memory`` (the stage and its layout), the active set the previous solve certified
        for it is tried first, as a free extra solve (not in ``problem.tries``; taken when
        strictly complementary), and the one certified now is remembered for the next solve.
        The first cold guess is ``start`` (e.g. a backend's active set), else the
        unconstrained one (held rows free, own set rows violated at ``dq`` pulled to their
        bounds). Each next
        guess keeps the active rows whose multipliers have the right sign and adds the rows the
        last point violates (own rows are re-classified by their value), at most
        ``MAX_GUESSES`` solves in all (counted in ``problem.tries``). A guess whose active rows
        are too many, rank-deficient or ill-conditioned is dropped; after a ``start`` that
        leads nowhere the unconstrained guess is tried. Without ``cold`` (the allowance of the
        solve is spent) only the warm guess is tried; ``tried``: the warm guess was tried
        already (not again). Returns None when nothing was certified.
        """
        if COMPILED_GUESSES and tried is None:
            return self._compiled(problem, basis, start, memory, 1 if cold else 0)
        spare: Guess | None = initial_guess(problem) if start is not None else None
        guess = start if start is not None else initial_guess(problem)
        warm = None if memory is None else self._recall(*memory)
        # (a warm guess equal to the first cold one is tried as that one)
        if warm is not None and warm is not tried and (not cold or not _same_guess(warm, guess)):
            assert memory is not None
            stage = self._warm_guess(problem, basis, memory, warm)
            if stage is not None:
                return stage
        if not cold:
            return None
        cautious: Guess | None = None
        limit = problem.tries + MAX_GUESSES
        while problem.tries < limit:
            with np.errstate(all="ignore"):  # overflow at extreme scales: caught as non-finite
                outcome = self._try_guess(problem, guess)
            if isinstance(outcome, Stage):
                return self._certified_stage(outcome, basis, memory, guess)
            if outcome is None:
                if cautious is not None:
                    guess, cautious = cautious, None
                elif spare is not None:
                    guess, spare = spare, None
                else:
                    break
                continue
            guess, cautious = outcome
        return None

    def _compiled(
        self,
        problem: Certified,
        basis: FloatArray,
        start: Guess | None,
        memory: tuple[WarmKey, Layout] | None,
        allowance: int,
        *,
        equality: bool = False,
    ) -> Stage | None:
        """:meth:`certify` (``equality``: the equality stage of :meth:`level` from its warm
        guess on) in one call of :func:`tpqp.solvers.hqp.guess_kernels.certify_stage`: the same
        guesses, counts and bits; cold guesses while ``allowance`` exceeds the solves spent."""
        warm = None if memory is None else self._recall(*memory)
        arrays = problem.kernel_arrays()
        n_set = problem.set_value.size
        start_S, start_H = (_NO_SIGNS, _NO_SIGNS) if start is None else start
        warm_S, warm_H = (_NO_SIGNS, _NO_SIGNS) if warm is None else warm
        with _quiet():  # overflow at extreme scales: caught as non-finite
            code, y, binding, signs, coordinates, kind, tries, iterations, parts = (
                guess_kernels.certify_stage(
                    *arrays,
                    start_S,
                    start_H,
                    start is not None,
                    warm_S,
                    warm_H,
                    warm is not None,
                    equality,
                    allowance,
                    MAX_GUESSES,
                    WARM_STEPS,
                    self._weight,
                    self._tol_primal,
                    self._tol_dual,
                    self.rank_tolerance,
                    self.freeze_tolerance,
                    problem.norm_bound() if problem.held_value.size else 0.0,
                )
            )
        problem.tries += tries
        return self._outcome(
            (code, y, binding, signs, coordinates, kind, tries, iterations, parts),
            basis,
            memory,
            n_set,
        )

    def _compiled_level(
        self,
        index: int,
        rows: LevelRows,
        held: HeldRows,
        dq: FloatArray,
        basis: FloatArray,
        layout: Layout,
    ) -> tuple[Stage | None, int]:
        """The stage of level ``index`` (equality rows, or set rows with damping) built and
        solved by its guesses in one call of :func:`tpqp.solvers.hqp.guess_kernels.level_guesses`:
        the products of :meth:`problem` and the guesses of :meth:`certify` (an equality stage:
        its warm guess first, then its least-squares step) with the same bits."""
        memory = ((index, "kkt"), layout)
        warm = self._recall(*memory)
        warm_S, warm_H = (_NO_SIGNS, _NO_SIGNS) if warm is None else warm
        storage, bounds = held.storage
        with _quiet():  # overflow at extreme scales: caught as non-finite
            outcome = guess_kernels.level_guesses(
                _writable(rows.A_eq),
                _writable(rows.b_eq),
                _writable(rows.A_set),
                _writable(rows.l_set),
                _writable(rows.u_set),
                storage,
                bounds,
                held.count,
                dq,
                basis,
                float(index),
                float(self.margin),
                warm_S,
                warm_H,
                warm is not None,
                self.allowance,
                MAX_GUESSES,
                WARM_STEPS,
                self._weight,
                self._tol_primal,
                self._tol_dual,
                self.rank_tolerance,
                self.freeze_tolerance,
            )
        return self._outcome(outcome, basis, memory, rows.A_set.shape[0]), outcome[6]

    def _outcome(
        self,
        outcome: tuple[
            int, FloatArray, NDArray[np.bool_], NDArray[np.int8], FloatArray, int, int, int, int
        ],
        basis: FloatArray,
        memory: tuple[WarmKey, Layout] | None,
        n_set: int,
    ) -> Stage | None:
        """The stage of a compiled guess outcome (None: not certified), counted, its next
        basis over ``dq``, its active set remembered."""
        code, y, binding, signs, coordinates, kind, _, iterations, parts = outcome
        if code == kernels.FAILED:
            return None
        self.stage_counts["closed_form"] += 1
        if code == kernels.LEAST_SQUARES:
            return Stage(y, None, None, 1, basis @ coordinates)
        if parts & 1:
            self.stage_counts["active_set"] += 1
        if code == kernels.WARM:
            self.stage_counts["warm"] += 1
        if memory is not None:
            self._certified[memory[0]] = (memory[1], (signs[:n_set], signs[n_set:]))
        return Stage(
            y,
            binding[n_set:] if parts & 1 else None,
            binding[:n_set] if parts & 2 else None,
            iterations,
            basis @ coordinates if kind == kernels.BASIS_KNOWN else None,
        )

    def _warm_guess(
        self, problem: Certified, basis: FloatArray, memory: tuple[WarmKey, Layout], warm: Guess
    ) -> Stage | None:
        """The stage by the active set the previous solve certified for it, or by the next
        guess that set gives when it is not certified any more (``WARM_STEPS`` solves in all),
        when certified and strictly complementary (None: not taken). Free extra solves:
        ``problem.tries`` is unchanged, so the cold sequence after them is too."""
        tries = problem.tries
        guess = warm
        for _ in range(WARM_STEPS):
            with np.errstate(all="ignore"):
                outcome = self._try_guess(problem, guess)
            problem.tries = tries  # outside the guess count: the cold sequence is unchanged
            if outcome is None:
                return None
            if not isinstance(outcome, Stage):
                guess = outcome[0]  # the active set moved: one step on from it
                continue
            if _strictly_complementary(outcome, guess):
                self.stage_counts["warm"] += 1
                return self._certified_stage(outcome, basis, memory, guess)
            if outcome.held_binding is not None:  # counted by _try_guess, not taken
                self.stage_counts["active_set"] -= 1
            return None
        return None

    def _certified_stage(
        self,
        stage: Stage,
        basis: FloatArray,
        memory: tuple[WarmKey, Layout] | None,
        guess: Guess,
    ) -> Stage:
        """Count a certified stage, its next basis over ``dq``, its active set remembered."""
        self.stage_counts["closed_form"] += 1
        if stage.next_basis is not None:
            stage.next_basis = basis @ stage.next_basis
        if memory is not None:
            self._certified[memory[0]] = (memory[1], guess)
        return stage

    def _feasible_point(self, search: InsideSearch, max_tries: int) -> Stage | None:
        """A step ``y`` with ``lower <= value + rows y <= upper`` (every row of ``search``), or
        None.

        Active-set guesses on ``min ||y||^2`` over that polytope, starting from the rows
        violated at ``y = 0`` on their violated bound. Each guess is the least-norm solution of
        its rows on their bounds (truncated SVD: rank-deficient guesses are fine as long as
        they are consistent); the first one
        inside every row is returned, as such a point is optimal. Rows whose multiplier has the
        wrong sign leave, violated rows enter, at most ``max_tries`` cold guesses.
        ``self._last_tries`` counts the solves. The rows on their bounds at the point the
        previous solve found for this stage are tried first (a free extra solve), and the ones
        found now are remembered.
        """
        memory = search.memory
        warm = self._recall(*memory)
        code, y, sign, tries, active = kernels.feasible_point(
            search.rows,
            search.value,
            search.lower,
            search.upper,
            search.n_held,
            _NO_SIGNS if warm is None else warm[1],
            self.rank_tolerance,
            self._tol_primal,
            self._tol_dual,
            max_tries,
        )
        if code == kernels.FAILED:
            self._last_tries = tries
            return None
        self.stage_counts["closed_form"] += 1
        if active:
            self.stage_counts["active_set"] += 1
        if code == kernels.WARM:
            assert warm is not None
            self.stage_counts["warm"] += 1
            self._certified[memory[0]] = (memory[1], warm)
            self._last_tries = 0
            return Stage(y, None, None, 0, None)
        self._certified[memory[0]] = (memory[1], (_NO_SIGNS, sign))
        self._last_tries = tries
        return Stage(y, None, None, tries, None)

    def polish_inside(self, sign: NDArray[np.int8]) -> Stage | None:
        """The least-norm point inside every row of the last failed search (:attr:`inside`)
        with the rows ``sign`` puts on their bounds (a QP backend's active set), when it is
        certified (inside every row, multipliers of the right signs: the point is the
        polytope's least-norm point, a function of the stage alone); its active set is
        remembered as the stage's warm guess. None: not certified (or no failed search)."""
        search = self.inside
        if search is None or sign.size != search.value.size:
            return None
        with np.errstate(all="ignore"):
            code, y, _, _, active = kernels.feasible_point(
                search.rows,
                search.value,
                search.lower,
                search.upper,
                search.n_held,
                sign,
                self.rank_tolerance,
                self._tol_primal,
                self._tol_dual,
                0,
            )
        if code != kernels.WARM:
            return None
        if active:
            self.stage_counts["active_set"] += 1
        memory = search.memory
        self._certified[memory[0]] = (memory[1], (_NO_SIGNS, sign.copy()))
        return Stage(y, None, None, 0, None)

    def _try_guess(self, p: Certified, guess: Guess) -> Stage | tuple[Guess, Guess | None] | None:
        """Solve one active-set guess in closed form and check the KKT conditions (one call
        of :func:`tpqp.solvers.hqp.kernels.try_guess`).

        Returns the stage (``next_basis`` in null-space coordinates, or None) when certified,
        else the next guess and a cautious alternative (only the most violated row added), or
        None when the guess cannot be solved reliably or leads nowhere.
        """
        p.tries += 1
        sign_S, sign_H = guess
        norm = p.norm_bound() if np.count_nonzero(sign_H) else 0.0
        try:
            code, y, held, own, coordinates, basis, next_S, next_H, cautious_H, cautious = (
                kernels.try_guess(
                    *p.kernel_arrays(),
                    sign_S,
                    sign_H,
                    self._weight,
                    self._tol_primal,
                    self._tol_dual,
                    self.rank_tolerance,
                    self.freeze_tolerance,
                    norm,
                )
            )
        except np.linalg.LinAlgError:  # an SVD that did not converge
            return None
        if code == kernels.FAILED:
            return None
        if code == kernels.CERTIFIED:
            k = np.count_nonzero(sign_H) > 0
            if k:
                self.stage_counts["active_set"] += 1
            return Stage(
                y,
                held if k else None,
                own if np.count_nonzero(sign_S) else None,
                p.tries,
                coordinates if basis == kernels.BASIS_KNOWN else None,
            )
        return (next_S, next_H), ((sign_S, cautious_H) if cautious else None)


def _quiet() -> AbstractContextManager[object]:
    """numpy's floating-point warnings off for a kernel that runs as Python
    (``NUMBA_DISABLE_JIT=1``); compiled kernels raise none (nothing to switch)."""
    return np.errstate(all="ignore") if JIT_DISABLED else nullcontext()


def _writable(array: FloatArray) -> FloatArray:
    """``array`` as the kernels' one array type (C-contiguous, writable): one compiled
    signature, whatever views and read-only constants the stage was built from."""
    if array.flags.c_contiguous and array.flags.writeable:
        return array
    return np.array(array, order="C")


def _all(mask: NDArray[np.bool_]) -> bool:
    """``bool(mask.all())`` for a small boolean vector (one C call instead of a reduction)."""
    return int(np.count_nonzero(mask)) == mask.size


def _same_guess(first: Guess, second: Guess) -> bool:
    """``np.array_equal`` of both sign vectors (int8: equal bytes are equal entries)."""
    return all(
        one.shape == other.shape and one.tobytes() == other.tobytes()
        for one, other in zip(first, second, strict=True)
    )


def _strictly_complementary(stage: Stage, guess: Guess) -> bool:
    """Every row the guess puts on a bound is frozen: its multiplier (held row) or slack (own
    row) exceeds ``freeze_tolerance``. A certified warm guess is only taken then: a row on its
    bound with a multiplier near 0 is degenerate (the stage is certified with or without it,
    at points up to ``eps_abs``-sized residuals apart, which the rows fixed for the stages
    below carry on, and an ill-conditioned stage below can magnify: 0.025 in ``dq`` on one
    ``bop`` state), and the cold sequence may settle on the other point."""
    sign_S, sign_H = guess
    held, own = stage.held_binding, stage.own_binding
    if np.count_nonzero(sign_H) and (held is None or not _all(held[sign_H != 0])):
        return False
    return not (np.count_nonzero(sign_S) and (own is None or not _all(own[sign_S != 0])))


def guess_from_qp(x: FloatArray, z: FloatArray, r: int, n_held: int, threshold: float) -> Guess:
    """Active set of a backend's answer: held rows by the sign of their multiplier, own rows by
    the sign of their slack ``w = x[r:]`` (``w > 0``: pulled up to the lower bound)."""
    sign_H = np.zeros(n_held, dtype=np.int8)
    sign_H[z[:n_held] > threshold] = 1
    sign_H[z[:n_held] < -threshold] = -1
    slack = x[r:]
    sign_S = np.zeros(slack.size, dtype=np.int8)
    sign_S[slack > threshold] = -1
    sign_S[slack < -threshold] = 1
    return sign_S, sign_H
