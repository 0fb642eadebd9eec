"""Set-based Siciliano-Slotine recursion (eq. 5 of Simoni et al.; Moe, Antonelli et al. 2016).

For levels :math:`i = 1..N` with active rows :math:`J_i` and targets :math:`\\dot x_i`:

.. math::

    \\dot q_i = \\dot q_{i-1} + (J_i P_{A,i-1})^{\\dagger} (\\dot x_i - J_i \\dot q_{i-1}),
    \\qquad P_{A,i} = I - J_{A,i}^{\\dagger} J_{A,i},

with :math:`\\dot q_0 = 0`, :math:`P_0 = I` and :math:`J_{A,i}` the stack of every active row of
levels :math:`1..i`. Equality rows are always active. Set-based rows (inequalities) start
inactive; a row whose predicted value :math:`a_r \\dot q` leaves its set is *activated*: it
becomes an equality at the bound it violates and the recursion is recomputed from its level.
Two activation rules choose which rows are active (``activation``):

``"tangent_cone"`` (default; Moe, Antonelli, Teel, Pettersen, Schrimpf 2016)
    A row is activated only while the solution without it leaves its set, and an activated row
    is released as soon as the solution with it released keeps it inside its set or moves it
    inward (the tangent-cone test). A violated row of level ``j`` gets a *stage* ``k >= j``: the
    level after the last one whose partial solution :math:`\\dot q_{k-1}` still keeps it in its
    set. It is held from level ``k`` on (in a block solved just before level ``k``'s own rows,
    one step per source level, in priority order), so the levels between ``j`` and ``k`` keep
    the freedom they did not use to push it out. Each pass activates the rows of the
    highest-priority stage, ranked by distance outside their sets
    :math:`(a_r \\dot q - b_r) / \\|a_r\\|`; activating rows drops the rows held further down,
    which the next passes find again. When no row is violated, a row held for a higher level
    whose multiplier for the first unmet level at or below its stage has the wrong sign is let
    go (that level would move it back inside; see :meth:`RecursiveSolver._wrong_signed_held_row`);
    then one activated row is tested for release, the lowest stage first and within it the
    most recently activated; every row is tested at most once between two activations.
``"paper"``
    The rule of Simoni et al.: every pass activates every row that the final prediction
    violates, in its own level, and rows stay active. An activated row also forbids moving away
    from its border.

Both rules activate a consistent set of rows: a candidate whose row lies (within the rank
tolerance) in the span of the rows already fixed in its block, projected on the null space of
the rows before it, is not activated: its value is decided by them. When such a dependent row
is still violated, it is exchanged for one of the rows it depends on if that gives a
lexicographically smaller residual vector (at most ``MAX_EXCHANGES`` per solve);
rows still outside after that are activated in their level when that is lexicographically
better (the least violation of an infeasible level). No search over the :math:`2^k` modes is
made. A set-based row left outside its set beyond ``tolerance`` although the levels above
leave it freedom to move gives status ``"suboptimal"``: the recursion could not find a
consistent active set there (or the level is infeasible, which it cannot prove).

Before it says so (``"tangent_cone"`` only), the highest level with such rows takes its active
set from an exact dual active-set solve (DAQP) of its own rows in the null space of the rows
above it: with those rows held at their bounds, the recursion's pseudo-inverse step is that
QP's minimiser, and the activation rule then runs again for the levels below. If rows of the
first level are still left outside, the final velocity is replaced by its nearest point inside
the first level's sets (one DAQP solve; status ``"suboptimal"``, the levels below keep what is
left of their solution). Each is kept only when it gives a lexicographically smaller residual
vector, so a feasible first level is met.

The projectors are kept as orthonormal null-space bases (see :mod:`tpqp.solvers.linalg`); the
rank cut-off of each level is relative to the largest norm among its rows, so scaling rows does
not change the result. ``damping > 0`` replaces the pseudo-inverse of the projected Jacobian by
damped least squares :math:`\\bar J^T(\\bar J \\bar J^T + \\lambda^2 I)^{-1}`.

The activation search of a solve (the scans, the stages, the independence tests, the letting
go, the release tests, the exchanges and the settling of dependent rows, with every pass) is
one compiled call (:func:`tpqp.solvers.recursion_search.activation_search`, numba, imported
on the first solve), on the stacked arrays passed once; it makes the rows' norms and scales and
the first pass too, so that a solve is that one call and the report's
(:func:`tpqp.solvers.base.build_result`). What stays here: the validation, the result, and
the rare fallbacks that call DAQP (the exact active set of a stranded level, the projections),
which re-enter the compiled search; the state of the recursion is unpacked into Python objects
only for them. The Python loop over the step kernels that the search replaced is kept as the
reference (:meth:`RecursiveSolver._activate_reference`, private switch ``_reference = True``):
the tests compare the two bitwise. The passes a solve reports are bounded by its rows
(:func:`iteration_bound`).

Why one module of about 1,000 lines: the activation rule, the release tests, the letting go by
multipliers, the exchanges and the exact active set of a stranded level are one algorithm on
one ``(problem, activity, state)``; each step calls the others (a release recomputes, a
repair re-runs the activation). Split across modules they would reach into each other's
private methods. The bookkeeping it runs on lives in :mod:`tpqp.solvers.recursion_state`.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import time
from collections.abc import Sequence
from types import ModuleType

import numpy as np

from tpqp.errors import SolverSettingsError
from tpqp.finite import all_finite
from tpqp.levels import BoolArray, FloatArray, Level, check_levels
from tpqp.solvers.backends import QPProblem, QPSettings
from tpqp.solvers.backends import daqp as daqp_backend
from tpqp.solvers.base import (
    STATUS_SUBOPTIMAL,
    Solver,
    SolveResult,
    build_result,
    build_stacked_result,
    check_integer,
    check_nonnegative,
)
from tpqp.solvers.recursion_state import (
    Activity,
    PackedState,
    RecursionState,
    StackedProblem,
    StackLayout,
    vector_norm,
)

__all__ = ["ACTIVATIONS", "RecursiveSolver", "SolverSettingsError", "iteration_bound"]

ACTIVATIONS: tuple[str, ...] = ("tangent_cone", "paper")
# exchanges of a dependent violated row per solve, and rows tried per exchange (bounded time)
MAX_EXCHANGES = 3
MAX_EXCHANGE_TRIALS = 3
# a held row is let go when its multiplier is wrong-signed by more than this (relative to the
# gradient of its stage's level)
MULTIPLIER_TOLERANCE = 1e-6
MAX_LET_GO = 3  # times per solve a held row may be let go by its multiplier (bounded time)
# iteration cap of the exact active-set solve of a stranded level (DAQP: one per change of set)
REPAIR_ITERATIONS = 200
CAP_PREFIX = "max_passes"  # how a failure at the pass cap begins
MAX_LAYOUTS = 16  # stack layouts a solver keeps (forgotten all at once beyond)
_NO_ROWS = np.zeros(0, dtype=np.intp)  # (read-only: shared by every solve)
_NO_ROWS.setflags(write=False)
EXACT_QP = QPSettings(
    eps_abs=1e-12, duality_gap=1e-12, max_iter=REPAIR_ITERATIONS, regularization=0.0
)


def iteration_bound(max_passes: int, count: int) -> int:
    """The most passes (``SolveResult.iterations``) a solve of ``count`` levels can report with
    the pass cap ``max_passes`` (``5 m_inequality + 1`` or ``3 m_inequality + 1`` by default).

    The activation search stops at the cap (an activation or a release test beyond it gives
    the cap's failure; letting go needs ``2 passes < max_passes``). After it come at most
    ``MAX_EXCHANGES`` exchanges of ``MAX_EXCHANGE_TRIALS`` passes each and one pass that
    settles the rows left outside; a stranded level is repaired at most once, with one pass
    for its exact active set and a new search (which stops at the cap at once when the passes
    are past it), exchanges and settling. Every pass is one sweep over at most ``count``
    levels, so a solve's work is bounded by its rows, never by luck."""
    after_search = MAX_EXCHANGES * MAX_EXCHANGE_TRIALS + 1
    return max_passes + after_search + count * (1 + after_search)


@functools.cache
def _search() -> ModuleType:
    """:mod:`tpqp.solvers.recursion_search`, imported on the first solve (as :func:`_kernels`)."""
    return importlib.import_module("tpqp.solvers.recursion_search")


@functools.cache
def _kernels() -> ModuleType:
    """:mod:`tpqp.solvers.recursion_kernels`, imported on the first solve: it imports numba
    (0.5 to 1 s), which a process that never runs the recursion need not pay."""
    return importlib.import_module("tpqp.solvers.recursion_kernels")


def nearest_inside(problem: StackedProblem, dq: FloatArray, last: int) -> FloatArray | None:
    """The nearest point to ``dq`` inside the sets of every row of levels ``0..last`` (one
    DAQP solve), or None when they have no common point."""
    rows = slice(0, problem.bounds[last + 1])
    outcome = daqp_backend.solve(
        QPProblem(
            np.eye(problem.n), -dq, problem.A[rows], problem.lower[rows], problem.upper[rows]
        ),
        EXACT_QP,
    )
    if not outcome.found or not all_finite(outcome.x):
        return None
    return np.asarray(outcome.x, dtype=np.float64)


class RecursiveSolver(Solver):
    """Set-based task-priority recursion with exact null-space projectors.

    Args:
        damping: :math:`\\lambda \\ge 0`; 0 gives the exact pseudo-inverse.
        rank_tolerance: Relative singular-value cut-off of the projected Jacobians: on a level
            whose largest row norm is :math:`\\rho`, directions with :math:`\\sigma \\le`
            ``rank_tolerance`` :math:`\\rho` are treated as exhausted (zero step, kept in the
            null space). The same cut-off decides whether a set-based row is independent of
            the rows fixed above it when it is activated.
        max_passes: Cap on recursion passes; None means ``5 m_inequality + 1`` for
            ``"tangent_cone"`` and ``3 m_inequality + 1`` for ``"paper"`` (activations, one
            release test per row and the exchanges). Hitting the cap gives status
            ``"failed"``.
        activation_tolerance: A set-based row is activated when its predicted value leaves its
            set by more than this times :math:`\\max(\\|a_r\\| \\|\\dot q\\|, |b_r|)` (relative,
            so that scaling a row does not change the result); the release test uses the same
            margin.
        tolerance: Residual below which a level counts as met (reports).
        activation: ``"tangent_cone"`` (default: rows are activated and released by the
            tangent-cone test) or ``"paper"`` (every violated row is activated and stays
            active); see the module docstring and ``docs/solvers.md``.

    Raises:
        SolverSettingsError: a setting out of range or of the wrong type, or an unknown
            activation rule.
    """

    def __init__(
        self,
        damping: float = 0.0,
        rank_tolerance: float = 1e-9,
        max_passes: int | None = None,
        activation_tolerance: float = 1e-9,
        tolerance: float = 1e-6,
        activation: str = "tangent_cone",
    ) -> None:
        self.damping = check_nonnegative("damping", damping)
        self.rank_tolerance = check_nonnegative("rank_tolerance", rank_tolerance, strict=True)
        self.activation_tolerance = check_nonnegative("activation_tolerance", activation_tolerance)
        self.tolerance = check_nonnegative("tolerance", tolerance)
        self.max_passes = None if max_passes is None else check_integer("max_passes", max_passes, 1)
        if activation not in ACTIVATIONS:
            raise SolverSettingsError(
                f"activation must be one of {', '.join(map(repr, ACTIVATIONS))}, got {activation!r}"
            )
        self.activation = activation
        # private switch: True recomputes every pass and every sets test (the straightforward
        # path the tests compare the reuse with)
        self._reference = False
        # the layouts of the stacks solved (scratch arrays per level sizes; no history: every
        # solve writes them from scratch)
        self._layouts: dict[tuple[int, ...], StackLayout] = {}

    @property
    def name(self) -> str:
        return "recursive" if self.activation == "tangent_cone" else "recursive[paper]"

    def reset(self) -> None:
        """Forget the history of earlier solves. The recursion keeps none: every solve starts
        cold, from no active set-based row, so the same stack gives the same bits whatever was
        solved before. There is no warm start across control cycles: the greedy activation's
        end point depends on its path (which row is activated, released or let go first, each
        tested once per solve), so the previous cycle's active set cannot be checked to be
        where a cold search would end without running that search. (The scratch arrays kept
        per stack layout, which every solve writes from scratch, are dropped too.)"""
        self._layouts.clear()

    # -- the recursion for one choice of active rows ------------------------------------------
    def _recurse(
        self,
        problem: StackedProblem,
        activity: Activity,
        start: int,
        state: RecursionState,
        stop: int | None = None,
    ) -> None:
        """Recompute ``state`` for levels ``start`` to ``stop`` (default: the last level).

        The state of every level is a function of the activity alone (the stage and target of
        each row; the held blocks follow from the stages), so a full recursion whose activity
        was met before in the solve takes that state again: the same numbers, bitwise. (Until
        an activation drops a row held above the level it recomputes from: see ``_activate``.)
        """
        key = b""
        memo = problem.memo
        if memo is not None and stop is None and not self._reference:
            key = activity.stage.tobytes() + activity.target.tobytes()
            known = memo.get(key)
            if known is not None:
                state.assign(known.copy())
                return
        self._recurse_levels(problem, activity, start, state, stop)
        if key and problem.memo is not None:
            problem.memo[key] = state.copy()

    def _first_pass(
        self, problem: StackedProblem, activity: Activity, state: RecursionState
    ) -> PackedState | None:
        """The first pass (no set-based row active): as the kernels' arrays, which the
        activation search then works on, or into ``state`` on the reference path (None)."""
        if self._reference:
            self._recurse(problem, activity, 0, state)
            return None
        packed: PackedState = _kernels().recurse_levels(
            problem.A,
            activity.target,
            activity.stage,
            problem.row_level,
            problem.bounds_array,
            problem.norms,
            problem.level_scale_array,
            problem.mixed_array,
            self.damping,
            self.rank_tolerance,
            0,
            problem.count,
            np.zeros(problem.n),
            problem.no_basis,
            True,
        )
        return packed

    def _recurse_levels(
        self,
        problem: StackedProblem,
        activity: Activity,
        start: int,
        state: RecursionState,
        stop: int | None = None,
    ) -> None:
        """One pass over levels ``start`` to ``stop`` in one compiled call
        (:func:`tpqp.solvers.recursion__kernels().recurse_levels`): rows held for higher levels
        first (one step per source level), then each level's own active rows; a level whose
        null space is exhausted keeps the velocity it enters with."""
        if start == 0:
            dq, basis = np.zeros(problem.n), None
        else:
            dq, basis = state.dq_after[start - 1], state.basis_after[start - 1]
        count = problem.count if stop is None else stop + 1
        if count <= start:
            return
        dq_after, dq_entry, basis_after, width_after, basis_entry, width_entry = (
            _kernels().recurse_levels(
                problem.A,
                activity.target,
                activity.stage,
                problem.row_level,
                problem.bounds_array,
                problem.norms,
                problem.level_scale_array,
                problem.mixed_array,
                self.damping,
                self.rank_tolerance,
                start,
                count,
                dq,
                problem.no_basis if basis is None else basis.T,
                basis is None,
            )
        )
        after_widths, entry_widths = width_after.tolist(), width_entry.tolist()
        for slot, index in enumerate(range(start, count)):
            state.dq_after[index], state.dq_entry[index] = dq_after[slot], dq_entry[slot]
            width = after_widths[slot]
            state.basis_after[index] = None if width < 0 else basis_after[slot, :width].T
            width = entry_widths[slot]
            state.basis_entry[index] = None if width < 0 else basis_entry[slot, :width].T

    # -- set-based rows ---------------------------------------------------------------------
    def _outside(
        self, problem: StackedProblem, dq: FloatArray, tolerance: float
    ) -> tuple[BoolArray, BoolArray, FloatArray]:
        """Set-based rows below / above their sets at ``dq`` beyond the relative margin, and
        each row's distance outside its set (over its norm, 0 inside). The answer for the
        velocity last tested (the same array) is reused: callers only read it."""
        if not self._reference:
            known = problem.outside.get(tolerance)
            if known is not None and known[0] is dq:
                return known[1]
        below, above, distance = _kernels().outside_sets(
            problem.A,
            dq,
            problem.norms,
            problem.lower,
            problem.upper,
            problem.lower_size,
            problem.upper_size,
            problem.inequality,
            tolerance,
        )
        problem.outside[tolerance] = (dq, (below, above, distance))
        return below, above, distance

    def _independent(
        self,
        problem: StackedProblem,
        basis: FloatArray | None,
        fixed: list[int],
        candidates: list[int],
    ) -> list[int]:
        """The ``candidates`` (taken in their order) whose rows, projected on the null space
        ``basis``, are independent of the ``fixed`` rows and of the candidates taken before them
        (Gram-Schmidt against an SVD basis of the fixed rows, relative rank tolerance)."""
        if basis is not None and basis.shape[1] == 0:
            return []
        chosen = _kernels().independent_rows(
            problem.A,
            problem.norms,
            problem.no_basis if basis is None else basis.T,
            basis is None,
            np.array(fixed, dtype=np.int64),
            np.array(candidates, dtype=np.int64),
            self.rank_tolerance,
        )
        return [int(row) for row in chosen.tolist()]

    def _level_residuals(self, problem: StackedProblem, dq: FloatArray) -> list[float]:
        values: list[float] = (
            _kernels()
            .level_residuals(problem.A, dq, problem.lower, problem.upper, problem.bounds_array)
            .tolist()
        )
        return values

    def _better(self, problem: StackedProblem, first: FloatArray, second: FloatArray) -> bool:
        """Whether ``first`` has a lexicographically smaller residual vector than ``second``."""
        for a, b in zip(
            self._level_residuals(problem, first),
            self._level_residuals(problem, second),
            strict=True,
        ):
            margin = self.tolerance * self.tolerance * max(1.0, a, b)
            if abs(a - b) > margin:
                return a < b
        return False

    # -- the solve ----------------------------------------------------------------------------
    def solve(self, levels: Sequence[Level]) -> SolveResult:
        """Solve the hierarchy by the set-based recursion (see module docstring)."""
        started = time.perf_counter()
        n = check_levels(levels)
        level_list = list(levels)
        key = (n, *[level.A.shape[0] for level in level_list])
        # this solve's layout, not shared with another solve running meanwhile (put back at
        # the end of the solve)
        layout = self._layouts.pop(key, None)
        if layout is None:
            layout = StackLayout(key[1:], n)
        problem = StackedProblem(level_list, n, layout)
        passes, failure, stranded = 0, "", _NO_ROWS
        projected = -1  # 0 when the first level was met by the last-resort projection
        capped = -1  # after the pass cap: the deepest level of the sets projected on
        cap_note = ""
        state: RecursionState | None = None  # None: the solve ended in its one compiled call
        try:
            if self._reference:
                activity = Activity(problem)
                state = RecursionState.start(n, problem.count)
                self._recurse(problem, activity, 0, state)
                passes = 1
                if not all_finite(state.dq):
                    failure = "non-finite velocity in pass 1"
                elif problem.any_inequality:
                    passes, failure, stranded = self._activate_reference(
                        problem, activity, state, passes
                    )
            else:
                # the first pass and the search in one compiled call
                activity = Activity.blank(problem.A.shape[0], layout.activity)
                packed = layout.packed
                try:
                    passes, failure, stranded = self._activate(
                        problem, activity, None, 0, packed, first_pass=True
                    )
                except np.linalg.LinAlgError:
                    # name the pass that failed as the two calls it fuses do: the first pass
                    # alone (the same bits) fails again, or the search did
                    state = RecursionState.start(n, problem.count)
                    self._first_pass(problem, Activity(problem), state)
                    passes = 1
                    state = RecursionState.from_packed(packed)
                    raise
                if failure or stranded.size:
                    state = RecursionState.from_packed(packed)
                    activity.rebuild_held(problem)
            if failure.startswith(CAP_PREFIX) and self.activation == "tangent_cone":
                assert state is not None
                capped = self._safe_projection(problem, state)
                if capped >= 0:
                    cap_note, failure = failure, ""
                    stranded = _NO_ROWS
            if not failure and stranded.size and self.activation == "tangent_cone":
                assert state is not None
                passes, activity, stranded = self._repair(
                    problem, activity, state, passes, stranded
                )
                if stranded.size:
                    stranded, projected = self._project(problem, state, stranded)
        except np.linalg.LinAlgError as error:
            failure = f"SVD failed in pass {passes + 1}: {error}"
        if state is None:  # the usual end: the velocity is all the result needs
            dq = packed[0][-1]
        else:
            dq = state.dq
            if failure and not np.isfinite(dq).all():
                finite = [step for step in state.dq_after if np.isfinite(step).all()]
                dq = finite[-1] if finite else np.zeros(n)
        if failure:
            result = build_result(
                level_list,
                dq,
                solver=self.name,
                tolerance=self.tolerance,
                started=started,
                iterations=passes,
                failure=failure,
                stacked=problem.stacked,
            )
        else:
            result = build_stacked_result(
                level_list,
                dq,
                solver=self.name,
                tolerance=self.tolerance,
                started=started,
                iterations=passes,
                stacked=problem.stacked,
                bounds_array=problem.bounds_array,
                residuals=layout.residuals,
            )
        if len(self._layouts) >= MAX_LAYOUTS:
            self._layouts.clear()
        self._layouts[key] = layout
        if capped >= 0:
            result = dataclasses.replace(
                result,
                status=STATUS_SUBOPTIMAL,
                message=f"{cap_note}; the velocity was projected on the sets of levels 0 to "
                f"{capped}, the levels below are what is left of their solution",
            )
        if not failure and projected >= 0 and not stranded.size:
            result = dataclasses.replace(
                result,
                status=STATUS_SUBOPTIMAL,
                message="the first level was met by projecting the recursion's velocity on its "
                "sets; the levels below are what is left of their solution",
            )
        if not failure and stranded.size:
            names = ", ".join(
                f"row {row - problem.bounds[problem.level_of(row)]} of level "
                f"{problem.level_of(row)} ({level_list[problem.level_of(row)].name!r})"
                for row in stranded[:5].tolist()
            )
            result = dataclasses.replace(
                result,
                status=STATUS_SUBOPTIMAL,
                message=f"set-based rows left outside their sets with freedom to move: {names}",
            )
        return result

    def _candidates(
        self, problem: StackedProblem, activity: Activity, state: RecursionState, skipped: BoolArray
    ) -> tuple[int, list[int], BoolArray]:
        """The stage and the rows to activate next (empty: none), and which rows are below
        their sets. ``"paper"``: every independent row that the final prediction violates, each
        in its own level. ``"tangent_cone"``: the first stage ``k`` whose solution
        ``dq_after[k]`` leaves the set of a row of levels ``<= k``; rows of higher levels first
        (held by level ``k``), then level ``k``'s own."""
        tolerance = self.activation_tolerance
        inactive = ~activity.active & ~skipped
        if self.activation == "paper":
            below, above, distance = self._outside(problem, state.dq, tolerance)
            candidates = (below | above) & inactive
            chosen: list[int] = []
            for level in np.unique(problem.row_level[candidates]).tolist():
                rows = problem.slices[level]
                local = np.flatnonzero(candidates[rows]) + rows.start
                ranked = local[np.argsort(-distance[local], kind="stable")].tolist()
                fixed = (np.flatnonzero(activity.stage[rows] == level) + rows.start).tolist()
                taken = self._independent(problem, state.basis_entry[level], fixed, ranked)
                skipped[[row for row in ranked if row not in taken]] = True
                chosen.extend(taken)
            return (problem.level_of(chosen[0]) if chosen else -1), chosen, below
        # the sets test, the stages and the ranking in one kernel call
        stage, ranked_rows, below, above, distance = _kernels().tangent_cone_candidates(
            problem.A,
            problem.norms,
            problem.lower,
            problem.upper,
            problem.lower_size,
            problem.upper_size,
            problem.inequality,
            problem.row_level,
            activity.stage,
            skipped,
            np.stack(state.dq_after),
            tolerance,
        )
        problem.outside[tolerance] = (state.dq, (below, above, distance))
        if stage < 0:
            return -1, [], below
        ranked = ranked_rows.tolist()
        higher = [row for row in ranked if problem.row_level_list[row] < stage]
        own = [row for row in ranked if problem.row_level_list[row] == stage]
        picked: list[int] = []
        if higher:
            # the highest-priority source level first, against the rows held for it and above
            source = int(problem.row_level_list[higher[0]])
            for row in higher:
                source = min(source, problem.row_level_list[row])
            first = [row for row in higher if problem.row_level_list[row] == source]
            fixed = [
                row for row in activity.held.get(stage, []) if problem.row_level_list[row] <= source
            ]
            picked = self._independent(problem, state.basis_after[stage - 1], fixed, first)
            if not picked:
                skipped[first] = True
        if not picked and own:
            level_rows = problem.slices[stage]
            fixed = (
                np.flatnonzero(activity.stage[level_rows] == stage) + level_rows.start
            ).tolist()
            picked = self._independent(problem, state.basis_entry[stage], fixed, own)
            if not picked:
                skipped[own] = True
        if not picked:
            return self._candidates(problem, activity, state, skipped)
        return stage, picked, below

    def _stages(
        self,
        problem: StackedProblem,
        state: RecursionState,
        rows: np.ndarray,
        upper_side: BoolArray,
    ) -> np.ndarray:
        """Stage of each violated row: the level after the last one whose partial solution
        keeps it in its set, at least its own level (``"paper"``: its own level)."""
        stages = problem.row_level[rows].copy()
        if self.activation == "paper":
            return stages
        bound = np.where(upper_side, problem.upper[rows], problem.lower[rows])
        return _kernels().violation_stages(
            problem.A,
            np.ascontiguousarray(rows, dtype=np.int64),
            stages,
            bound,
            np.ascontiguousarray(upper_side),
            np.stack(state.dq_after),
            problem.count,
        )

    def _exchange(
        self, problem: StackedProblem, activity: Activity, state: RecursionState
    ) -> tuple[bool, int]:
        """One exchange for the most violated row left outside because it depends on the rows
        of the block it would join: activate it instead of one of the set-based rows it depends
        on (the largest coefficient first), and keep the first exchange that gives a
        lexicographically smaller residual vector. Returns (exchanged, passes)."""
        below, above, distance = self._outside(problem, state.dq, self.activation_tolerance)
        outside = np.flatnonzero((below | above) & ~activity.active)
        if outside.size == 0:
            return False, 0
        row = int(outside[np.argmax(distance[outside])])
        level = problem.level_of(row)
        stage = int(self._stages(problem, state, np.array([row]), above[[row]])[0])
        if level < stage:
            block = [r for r in activity.held.get(stage, []) if problem.row_level_list[r] <= level]
            basis = state.basis_after[stage - 1]
        else:
            rows = problem.slices[stage]
            block = (np.flatnonzero(activity.stage[rows] == stage) + rows.start).tolist()
            basis = state.basis_entry[stage]
        if not block or (basis is not None and basis.shape[1] == 0):
            return False, 0
        A = problem.A
        M = A[block] if basis is None else A[block] @ basis
        vector = A[row] if basis is None else A[row] @ basis
        coefficients = np.linalg.lstsq(M.T, vector, rcond=None)[0]
        size = np.abs(coefficients) * problem.norms[block]
        order = np.argsort(-size, kind="stable").tolist()
        passes = 0
        for index in order[:MAX_EXCHANGE_TRIALS]:
            drop = block[index]
            if problem.equality[drop] or size[index] <= self.rank_tolerance * problem.norms[row]:
                continue
            trial_activity = activity.copy()
            trial_activity.release(problem, drop)
            trial_activity.activate(problem, [row], below, stage)
            trial = state.copy()
            self._recurse(problem, trial_activity, min(stage, int(activity.stage[drop])), trial)
            passes += 1
            if all_finite(trial.dq) and self._better(problem, trial.dq, state.dq):
                activity.__dict__.update(trial_activity.__dict__)
                state.assign(trial)
                return True, passes
        return False, passes

    def _pass_cap(self, problem: StackedProblem) -> int:
        """``max_passes``, or by default ``5 m_inequality + 1`` (``"tangent_cone"``) and
        ``3 m_inequality + 1`` (``"paper"``)."""
        if self.max_passes is not None:
            return self.max_passes
        m_inequality = int(problem.inequality.sum())
        return (5 if self.activation == "tangent_cone" else 3) * m_inequality + 1

    def _activate(
        self,
        problem: StackedProblem,
        activity: Activity,
        state: RecursionState | None,
        passes: int,
        packed: PackedState | None = None,
        *,
        first_pass: bool = False,
    ) -> tuple[int, str, np.ndarray]:
        """Run the activation rule on ``state`` in place; return the passes, a failure message
        and the set-based rows left outside their sets that their level could still move.

        The search with its exchanges is one compiled call
        (:func:`tpqp.solvers.recursion_search.activation_search`, on the state ``packed``
        when given, else on ``state``'s), its end (:meth:`_settle`) included. With
        ``first_pass`` it is the whole solve: the call writes ``activity`` and ``packed``
        from scratch and makes the first pass before the search; ``state`` is then None and
        not set (the caller unpacks ``packed`` only when it needs more than the velocity).
        :meth:`_activate_reference` is the same loop in Python (``_reference = True``; the
        tests compare the two bitwise)."""
        if self._reference:
            assert state is not None
            return self._activate_reference(problem, activity, state, passes)
        search = _search()
        if packed is None:
            assert state is not None
            packed = state.packed()
        try:
            outcome, passes, counter, rows, history, found = search.activation_search(
                problem.A,
                problem.lower,
                problem.upper,
                problem.equality,
                problem.bounds_array,
                activity.stage,
                activity.target,
                activity.side,
                activity.order,
                activity.tested,
                *packed,
                self.activation == "tangent_cone",
                self.damping,
                self.rank_tolerance,
                self.activation_tolerance,
                MULTIPLIER_TOLERANCE,
                MAX_LET_GO,
                activity.counter,
                passes,
                -1 if self.max_passes is None else self.max_passes,  # -1: the default cap
                problem.memo is not None,
                self.tolerance,
                MAX_EXCHANGES,  # (at most one per set-based row)
                MAX_EXCHANGE_TRIALS,
                first_pass,
                problem.stranded_out,
            )
        finally:
            # the kernel wrote the activity's arrays and the packed state in place
            if state is not None:
                state.assign(RecursionState.from_packed(packed))
                activity.rebuild_held(problem)
        activity.counter = counter
        if history:
            problem.memo = None  # the state depends on the history (see _activate_reference)
        if outcome == search.SEARCH_DONE:
            # (a copy: the next search writes the same array)
            return passes, "", problem.stranded_out[:found].copy() if found else _NO_ROWS
        if outcome == search.SEARCH_CAPPED:
            return passes, self._cap_message(self._pass_cap(problem), rows), _NO_ROWS
        return passes, f"non-finite velocity in pass {passes}", _NO_ROWS

    def _activate_reference(
        self,
        problem: StackedProblem,
        activity: Activity,
        state: RecursionState,
        passes: int,
    ) -> tuple[int, str, np.ndarray]:
        """:meth:`_activate` as a Python loop over the kernels of its steps (the reference the
        compiled search is compared with)."""
        m_inequality = int(problem.inequality.sum())
        tangent = self.activation == "tangent_cone"
        max_passes = self._pass_cap(problem)
        tolerance = self.activation_tolerance
        skipped = np.zeros(problem.A.shape[0], dtype=bool)  # dependent rows, until dq changes
        exchanges = min(m_inequality, MAX_EXCHANGES)  # budget of exchanges of dependent rows
        none = np.zeros(0, dtype=np.intp)
        kept = False  # the last release test kept its row: nothing the scan reads changed
        let_go_count = np.zeros(problem.A.shape[0], dtype=np.int64)  # times each row was let go
        while True:
            chosen: list[int] = []
            unchanged = kept  # a kept release trial leaves the state as the last scan saw it
            if not kept:
                stage, chosen, below = self._candidates(problem, activity, state, skipped)
            kept = False
            if chosen:
                if passes >= max_passes:
                    return passes, self._cap_message(max_passes, len(chosen)), none
                if tangent:
                    activity.activate(problem, chosen, below, stage)
                else:  # the paper's rule: each row in its own level
                    for row in chosen:
                        activity.activate(problem, [row], below, problem.level_of(row))
                # rows held by lower stages were chosen in a null space that shrinks now: let
                # the next scans find them again
                source = int(problem.row_level_list[chosen[0]])
                for later in sorted(activity.held):
                    for row in list(activity.held.get(later, [])):
                        if later > stage or problem.row_level_list[row] > source:
                            activity.release(problem, row)
                            if later < stage:
                                # the pass below starts at ``stage`` and keeps levels ``later``
                                # to ``stage - 1`` as they were: the state now depends on the
                                # history, not on the activity alone, so nothing more is memoized
                                problem.memo = None
                self._recurse(problem, activity, stage, state)
                passes += 1
                skipped[:] = False
                if not all_finite(state.dq):
                    return passes, f"non-finite velocity in pass {passes}", none
                continue
            if not tangent:
                exchanged, used = self._exchange(problem, activity, state) if exchanges else (0, 0)
                passes += used
                if exchanged:
                    exchanges -= 1
                    skipped[:] = False
                    continue
                break
            # a held row that its stage's level pulls inward (wrong-signed multiplier) is let go
            # first, the highest-priority stage first and each row once per solve
            # (only in the first half of the pass budget: the rest is left to the activations
            # and release tests that follow, so that letting go never exhausts it)
            row = (
                self._wrong_signed_held_row(problem, activity, state, let_go_count)
                if 2 * passes < max_passes and not unchanged
                else -1
            )
            if row >= 0:
                let_go_count[row] += 1
                row_stage = int(activity.stage[row])
                activity.release(problem, row)
                self._recurse(problem, activity, row_stage, state)
                passes += 1
                skipped[:] = False
                if not all_finite(state.dq):
                    return passes, f"non-finite velocity in pass {passes}", none
                continue
            # tangent-cone test of one activated row that has not been tested yet, the lowest
            # stage first and, within it, the most recently activated
            testable = np.flatnonzero(activity.active & problem.inequality & ~activity.tested)
            if testable.size == 0:
                exchanged, used = self._exchange(problem, activity, state) if exchanges else (0, 0)
                passes += used
                if exchanged:
                    exchanges -= 1
                    skipped[:] = False
                    continue
                break
            row = int(
                testable[np.lexsort((-activity.order[testable], -activity.stage[testable]))[0]]
            )
            if passes >= max_passes:
                return passes, self._cap_message(max_passes, 0), none
            activity.tested[row] = True
            row_stage = int(activity.stage[row])
            side, bound = int(activity.side[row]), float(activity.target[row])
            trial_activity = activity.copy()
            trial_activity.release(problem, row)
            trial = state.copy()
            self._recurse(problem, trial_activity, row_stage, trial)
            passes += 1
            dq = trial.dq
            value = float(problem.A[row] @ dq)
            margin = tolerance * max(float(problem.norms[row]) * vector_norm(dq), abs(bound))
            inward = value <= bound + margin if side > 0 else value >= bound - margin
            if inward and all_finite(dq):
                activity.release(problem, row)
                state.assign(trial)
                skipped[:] = False
            else:
                kept = True
        stranded, extra = self._settle(problem, activity, state)
        return passes + extra, "", stranded

    def _wrong_signed_held_row(
        self, problem: StackedProblem, activity: Activity, state: RecursionState, let_go: np.ndarray
    ) -> int:
        """An activated set-based row whose multiplier for a lower level has the wrong sign:
        that level would move it back inside its set, so holding it on its border only costs
        that level residual (-1: none).

        For level ``k`` with active rows ``J_k`` and residual ``r_k`` after its step, the
        gradient ``g = J_k^T r_k`` of its squared residual lies in the row space of the rows
        fixed before its own rows (the step made it orthogonal to their null space), so
        ``C^T lambda = -g`` holds for the multipliers ``lambda`` of those rows ``C``. A row
        of ``C`` held on its upper bound needs ``lambda >= 0``, on its lower bound
        ``lambda <= 0``. Levels are taken in priority order, and the first one with a
        wrong-signed set-based row (by more than ``MULTIPLIER_TOLERANCE`` relative to
        ``|g|``) gives its most wrong-signed row; each row at most ``MAX_LET_GO`` times per
        solve. The tangent-cone test, which releases one row at a time and judges it by the
        final velocity, cannot swap rows (activate one, release two); this can."""
        A, stage, level_of = problem.A, activity.stage, problem.row_level
        # rows held for a higher level only: an own row of a level was activated because that
        # level's own solution leaves its set, and the level outranks those below it
        active_set = problem.inequality & (stage > level_of) & (let_go < MAX_LET_GO)
        if not active_set.any():
            return -1
        return int(
            _kernels().wrong_signed_row(
                A,
                problem.norms,
                stage,
                level_of,
                activity.target,
                activity.side,
                active_set,
                np.stack(state.dq_after),
                problem.bounds_array,
                problem.level_scale_array,
                self.rank_tolerance,
                MULTIPLIER_TOLERANCE,
            )
        )

    def _repair(
        self,
        problem: StackedProblem,
        activity: Activity,
        state: RecursionState,
        passes: int,
        stranded: np.ndarray,
    ) -> tuple[int, Activity, np.ndarray]:
        """When rows of a level are stranded (the greedy choice found no consistent active set
        there), take that level's active set from an exact dual active-set solve (DAQP) of

        .. math::  \\min_x \\tfrac12 \\|x\\|^2 \\;\\text{s.t.}\\;
                   l \\le A (\\dot q_{entry} + Z x) \\le u

        in the null space ``Z`` of the rows above it, then run the activation rule again for
        the levels below. The velocity is still the recursion's: with the QP's active rows
        held at their bounds, the pseudo-inverse step is the QP's minimiser. The highest
        stranded level first, each level once; the result is kept only when it is
        lexicographically better (``state`` is updated in place)."""
        repaired: set[int] = set()
        while stranded.size:
            level = int(min(problem.level_of(int(row)) for row in stranded))
            if level in repaired:
                break
            repaired.add(level)
            trial_activity = activity.copy()
            trial_activity.tested = activity.tested.copy()
            trial = state.copy()
            if not self._adopt_exact_active_set(problem, trial_activity, trial, level):
                break
            used, failure, trial_stranded = self._activate(
                problem, trial_activity, trial, passes + 1
            )
            if failure or not all_finite(trial.dq):
                break
            if not self._better(problem, trial.dq, state.dq):
                break
            passes, activity, stranded = used, trial_activity, trial_stranded
            state.assign(trial)
        return passes, activity, stranded

    def _project(
        self, problem: StackedProblem, state: RecursionState, stranded: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """Last resort for a first level whose rows are still stranded: replace the final
        velocity by its nearest point inside the first level's sets (one DAQP solve), when
        such a point exists and it is lexicographically better; the levels below get what is
        left of their solution. Only the first level: doing the same for a deeper level (the
        obstacle rows under the joint limits) held the robot at the corner post of
        ``bop_corner`` (7 of 11 waypoints instead of 11). Returns the rows still stranded and
        0 when the projection was made (-1: not made)."""
        if not stranded.size or int(problem.level_of(int(stranded.min()))) != 0:
            return stranded, -1
        velocity = nearest_inside(problem, state.dq, 0)
        if velocity is None or not self._better(problem, velocity, state.dq):
            return stranded, -1
        state.dq_after[-1] = velocity
        return self._stranded(problem, state, np.zeros_like(problem.equality)), 0

    def _adopt_exact_active_set(
        self, problem: StackedProblem, activity: Activity, state: RecursionState, level: int
    ) -> bool:
        """Activate exactly the rows of ``level`` that the QP of :meth:`_repair` holds at a
        bound (and release its other set-based rows and every row held further down), then
        recompute ``state`` from ``level``. False when the QP has no solution (an infeasible
        level) or the null space is exhausted."""
        basis = state.basis_entry[level]
        if basis is not None and basis.shape[1] == 0:
            return False
        rows = problem.slices[level]
        A = problem.A[rows]
        C = A if basis is None else A @ basis
        value = A @ state.dq_entry[level]
        width = C.shape[1]
        outcome = daqp_backend.solve(
            QPProblem(
                np.eye(width),
                np.zeros(width),
                C,
                problem.lower[rows] - value,
                problem.upper[rows] - value,
            ),
            EXACT_QP,
        )
        if not outcome.found or not all_finite(outcome.x):
            return False
        multipliers = outcome.z
        size = np.abs(multipliers) * problem.norms[rows]
        inequality = problem.inequality[rows]
        candidates = np.flatnonzero(
            inequality & (size > self.rank_tolerance * max(float(size.max(initial=0.0)), 1e-300))
        )
        ranked = (candidates[np.argsort(-size[candidates], kind="stable")] + rows.start).tolist()
        # release this level's set-based rows and every row held below it
        for row in (np.flatnonzero(inequality & (activity.stage[rows] >= 0)) + rows.start).tolist():
            activity.release(problem, row)
        for later in sorted(activity.held):
            if later > level:
                for row in list(activity.held.get(later, [])):
                    activity.release(problem, row)
        equalities = (np.flatnonzero(problem.equality[rows]) + rows.start).tolist()
        chosen = self._independent(problem, basis, equalities, ranked)
        below = np.zeros(problem.A.shape[0], dtype=bool)
        below[rows] = multipliers < 0.0
        activity.activate(problem, chosen, below, level)
        activity.tested[chosen] = True  # the exact choice is not tested for release again
        problem.memo = None  # the state depends on this choice, not on the stages alone
        self._recurse(problem, activity, level, state)
        return True

    def _settle(
        self, problem: StackedProblem, activity: Activity, state: RecursionState
    ) -> tuple[np.ndarray, int]:
        """Rows still outside their sets are dependent on the fixed ones: activate them too,
        each in its level, if that is lexicographically better (an infeasible level's least
        violation); then return those left outside although the higher levels leave them
        freedom to move (and the number of passes this took)."""
        below, above, _ = self._outside(problem, state.dq, self.activation_tolerance)
        outside = (below | above) & ~activity.active
        if not outside.any():
            return self._stranded(problem, state, np.zeros_like(outside)), 0
        rows = np.flatnonzero(outside).tolist()
        trial_activity = activity.copy()
        for row in rows:
            trial_activity.activate(problem, [row], below, problem.level_of(row))
        trial = state.copy()
        self._recurse(problem, trial_activity, problem.level_of(rows[0]), trial)
        if all_finite(trial.dq) and self._better(problem, trial.dq, state.dq):
            state.assign(trial)
            activity.stage[:] = trial_activity.stage
        # the recursion cannot tell an infeasible level from a missed consistent choice: any
        # row still outside with freedom to move is reported
        return self._stranded(problem, state, np.zeros_like(activity.active)), 1

    def _stranded(
        self, problem: StackedProblem, state: RecursionState, exempt: BoolArray
    ) -> np.ndarray:
        """Set-based rows (not ``exempt``) outside their sets beyond the reporting tolerance
        although the levels above leave them freedom to move. An active row that is still
        outside is one the recursion could not fix consistently (its block lost rank)."""
        if self.tolerance >= self.activation_tolerance:
            # a row outside beyond the larger margin is outside beyond the smaller one (the
            # products round monotonically): none outside at the activation margin, none here
            below, above, _ = self._outside(problem, state.dq, self.activation_tolerance)
            if not (below.any() or above.any()):
                return np.zeros(0, dtype=np.intp)
        below, above, _ = self._outside(problem, state.dq, self.tolerance)
        stranded = []
        for row in np.flatnonzero((below | above) & ~exempt).tolist():
            level = problem.level_of(row)
            basis = None if level == 0 else state.basis_after[level - 1]
            vector = problem.A[row] if basis is None else problem.A[row] @ basis
            if vector_norm(vector) > self.rank_tolerance * float(problem.norms[row]):
                stranded.append(row)
        return np.array(stranded, dtype=np.intp)

    def _safe_projection(self, problem: StackedProblem, state: RecursionState) -> int:
        """After the pass cap: replace the velocity by its nearest point inside the sets of
        the leading set-based levels (those before the first level with an equality row, e.g.
        the limits and the obstacles), or of the first level alone when they conflict.
        Returns the deepest level so met, -1 when not even the first one could be."""
        leading = 0
        while leading < problem.count and not problem.equality[problem.slices[leading]].any():
            leading += 1
        for last in dict.fromkeys((max(leading - 1, 0), 0)):
            velocity = nearest_inside(problem, state.dq, last)
            if velocity is not None:
                state.dq_after[-1] = velocity
                return last
        return -1

    @staticmethod
    def _cap_message(max_passes: int, violated: int) -> str:
        return (
            f"{CAP_PREFIX} = {max_passes} reached with "
            f"{violated} set-based rows still leaving their sets"
        )
