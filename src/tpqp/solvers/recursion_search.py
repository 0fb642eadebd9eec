"""The activation search of the set-based recursion as one compiled call
(:mod:`tpqp.solvers.recursive`).

:func:`activation_search` is :meth:`tpqp.solvers.recursive.RecursiveSolver._activate`: the
scans for violated rows with their stages and independence tests, the letting go of held rows
by their multipliers, the tangent-cone release tests, the exchanges of dependent rows and the
settling of the rows left outside, each followed by its pass, in the decision order of the
Python loop it replaced (:meth:`~tpqp.solvers.recursive.RecursiveSolver._activate_reference`,
which the tests compare it with bitwise). It is built on the step kernels of
:mod:`tpqp.solvers.recursion_kernels` and works in place on the activity's arrays (stages,
targets, sides, activation order, tested rows) and on a *packed* state: the six arrays
:func:`~tpqp.solvers.recursion_kernels.recurse_levels` returns for every level, the velocities
after each level and at its entry ``(count, n)``, the transposed bases after it and at its
entry ``(count, n, n)`` and their widths ``(count,)``, -1 for the identity
(:meth:`tpqp.solvers.recursion_state.RecursionState.packed`).

Within one search, the state of every activity recursed is kept (a full recursion whose
activity was met before takes that state again, the same numbers bitwise) until a pass keeps
levels computed with rows since dropped. With ``NUMBA_DISABLE_JIT=1`` the same source runs as
Python (``tests/test_recursion_kernels.py`` compares the two).
"""

from __future__ import annotations

import math

import numpy as np

from tpqp.jit import kernel
from tpqp.levels import BoolArray, FloatArray
from tpqp.solvers.recursion_kernels import (
    independent_rows,
    level_residuals,
    outside_sets,
    recurse_levels,
    row_facts,
    tangent_cone_candidates,
    violation_stages,
    wrong_signed_row,
)

__all__ = [
    "SEARCH_CAPPED",
    "SEARCH_DONE",
    "SEARCH_NONFINITE",
    "activation_search",
    "lexicographically_better",
    "recurse_into",
    "stranded_rows",
]

# outcomes of :func:`activation_search`
SEARCH_DONE = 0  # the search ended: no row to activate, let go, test or exchange
SEARCH_CAPPED = 1  # the pass cap was reached
SEARCH_NONFINITE = 2  # a pass gave a non-finite velocity


@kernel
def _finite(vector: FloatArray) -> bool:
    return bool(np.isfinite(vector).all())


@kernel
def _basis_of(basis: FloatArray, width: int, n: int) -> FloatArray:
    """The transposed basis of one slot of a packed state (an empty one for the identity)."""
    if width < 0:
        return np.zeros((0, n))
    return np.ascontiguousarray(basis[:width])


@kernel
def recurse_into(
    A: FloatArray,
    target: FloatArray,
    stage: np.ndarray,
    row_level: np.ndarray,
    bounds: np.ndarray,
    norms: FloatArray,
    level_scale: FloatArray,
    mixed: BoolArray,
    damping: float,
    rank_tolerance: float,
    start: int,
    dq_after: FloatArray,
    dq_entry: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
) -> None:
    """:func:`recurse_levels` from level ``start`` to the last on a packed state (the arrays
    it returns, one slot per level), in place: the levels before ``start`` are its input
    (:meth:`tpqp.solvers.recursive.RecursiveSolver._recurse_levels`)."""
    n = A.shape[1]
    count = bounds.size - 1
    if count <= start:
        return
    if start == 0:
        dq, basis_t, identity = np.zeros(n), np.zeros((0, n)), True
    else:
        width = width_after[start - 1]
        dq = dq_after[start - 1].copy()
        basis_t = _basis_of(basis_after[start - 1], width, n)
        identity = width < 0
    after, entry, basis, widths, basis_in, widths_in = recurse_levels(
        A,
        target,
        stage,
        row_level,
        bounds,
        norms,
        level_scale,
        mixed,
        damping,
        rank_tolerance,
        start,
        count,
        dq,
        basis_t,
        identity,
    )
    dq_after[start:] = after
    dq_entry[start:] = entry
    basis_after[start:] = basis
    width_after[start:] = widths
    basis_entry[start:] = basis_in
    width_entry[start:] = widths_in


# states kept per search for reuse (a full recursion whose activity was met before in the
# search takes that state again: the same numbers, bitwise, see RecursiveSolver._recurse)
MEMO_CAPACITY = 64


@kernel
def _memo_new(m: int, count: int, n: int, capacity: int) -> tuple:  # type: ignore[type-arg]
    """An empty memo of ``capacity`` states: the activity (stages, targets) of each and its
    packed state."""
    return (
        np.empty((capacity, m), dtype=np.int64),
        np.empty((capacity, m)),
        np.empty((capacity, count, n)),
        np.empty((capacity, count, n)),
        np.empty((capacity, count, n, n)),
        np.empty((capacity, count), dtype=np.int64),
        np.empty((capacity, count, n, n)),
        np.empty((capacity, count), dtype=np.int64),
        np.zeros(1, dtype=np.int64),  # states stored
    )


@kernel
def _memo_recall(
    memo: tuple,  # type: ignore[type-arg]
    stage: np.ndarray,
    target: FloatArray,
    dq_after: FloatArray,
    dq_entry: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
) -> bool:
    """Copy the state stored for this activity (the same stages and the same target bits)
    into the packed state; False when none is stored."""
    stages, targets = memo[0], memo[1]
    for index in range(memo[8][0]):
        same = True
        for r in range(stage.size):
            stored = targets[index, r]
            if (
                stages[index, r] != stage[r]
                or stored != target[r]
                or np.signbit(stored) != np.signbit(target[r])
            ):
                same = False
                break
        if same:
            dq_after[:] = memo[2][index]
            dq_entry[:] = memo[3][index]
            basis_after[:] = memo[4][index]
            width_after[:] = memo[5][index]
            basis_entry[:] = memo[6][index]
            width_entry[:] = memo[7][index]
            return True
    return False


@kernel
def _memo_store(
    memo: tuple,  # type: ignore[type-arg]
    stage: np.ndarray,
    target: FloatArray,
    dq_after: FloatArray,
    dq_entry: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
) -> None:
    """Keep the packed state for this activity (nothing when the memo is full)."""
    index = memo[8][0]
    if index >= memo[0].shape[0]:
        return
    memo[0][index] = stage
    memo[1][index] = target
    memo[2][index] = dq_after
    memo[3][index] = dq_entry
    memo[4][index] = basis_after
    memo[5][index] = width_after
    memo[6][index] = basis_entry
    memo[7][index] = width_entry
    memo[8][0] = index + 1


@kernel
def _memo_start(
    m: int,
    count: int,
    n: int,
    capacity: int,
    stage: np.ndarray,
    target: FloatArray,
    dq_after: FloatArray,
    dq_entry: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
) -> tuple:  # type: ignore[type-arg]
    """A memo of ``capacity`` states holding the packed state of this activity."""
    memo = _memo_new(m, count, n, capacity)
    _memo_store(
        memo, stage, target, dq_after, dq_entry, basis_after, width_after, basis_entry, width_entry
    )
    return memo


@kernel
def _recurse_with_memo(
    A: FloatArray,
    target: FloatArray,
    stage: np.ndarray,
    row_level: np.ndarray,
    bounds: np.ndarray,
    norms: FloatArray,
    level_scale: FloatArray,
    mixed: BoolArray,
    damping: float,
    rank_tolerance: float,
    start: int,
    dq_after: FloatArray,
    dq_entry: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
    memo: tuple,  # type: ignore[type-arg]
    use_memo: bool,
) -> None:
    """:func:`recurse_into`, or the state stored for this activity when ``use_memo``
    (:meth:`tpqp.solvers.recursive.RecursiveSolver._recurse`)."""
    if use_memo and _memo_recall(
        memo, stage, target, dq_after, dq_entry, basis_after, width_after, basis_entry, width_entry
    ):
        return
    recurse_into(
        A,
        target,
        stage,
        row_level,
        bounds,
        norms,
        level_scale,
        mixed,
        damping,
        rank_tolerance,
        start,
        dq_after,
        dq_entry,
        basis_after,
        width_after,
        basis_entry,
        width_entry,
    )
    if use_memo:
        _memo_store(
            memo,
            stage,
            target,
            dq_after,
            dq_entry,
            basis_after,
            width_after,
            basis_entry,
            width_entry,
        )


@kernel
def _independent_of(
    A: FloatArray,
    norms: FloatArray,
    basis: FloatArray,
    width: int,
    fixed: np.ndarray,
    candidates: np.ndarray,
    rank_tolerance: float,
) -> np.ndarray:
    """:func:`independent_rows` in the null space of one slot of a packed state
    (:meth:`tpqp.solvers.recursive.RecursiveSolver._independent`)."""
    if width == 0:
        return np.zeros(0, dtype=np.int64)
    n = A.shape[1]
    return independent_rows(
        A, norms, _basis_of(basis, width, n), width < 0, fixed, candidates, rank_tolerance
    )


@kernel
def _rows_where(mask: BoolArray) -> np.ndarray:
    return np.flatnonzero(mask).astype(np.int64)


@kernel
def _tangent_cone_pick(
    A: FloatArray,
    norms: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    lower_size: FloatArray,
    upper_size: FloatArray,
    inequality: BoolArray,
    row_level: np.ndarray,
    bounds: np.ndarray,
    stage: np.ndarray,
    skipped: BoolArray,
    dq_after: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
    tolerance: float,
    rank_tolerance: float,
) -> tuple[int, np.ndarray, BoolArray]:
    """The ``"tangent_cone"`` branch of
    :meth:`tpqp.solvers.recursive.RecursiveSolver._candidates`: the stage and the rows to
    activate (none: stage -1) and which rows are below their sets; marks the dependent
    candidates in ``skipped``."""
    while True:
        first_stage, ranked, below, _, _ = tangent_cone_candidates(
            A,
            norms,
            lower,
            upper,
            lower_size,
            upper_size,
            inequality,
            row_level,
            stage,
            skipped,
            dq_after,
            tolerance,
        )
        if first_stage < 0:
            return -1, np.zeros(0, dtype=np.int64), below
        levels = row_level[ranked]
        higher = ranked[levels < first_stage]
        own = ranked[levels == first_stage]
        picked = np.zeros(0, dtype=np.int64)
        if higher.size:
            # the highest-priority source level first, against the rows held for it and above
            source = row_level[higher].min()
            first = higher[row_level[higher] == source]
            fixed = _rows_where(
                (stage == first_stage) & (row_level < first_stage) & (row_level <= source)
            )
            picked = _independent_of(
                A,
                norms,
                basis_after[first_stage - 1],
                width_after[first_stage - 1],
                fixed,
                first,
                rank_tolerance,
            )
            if picked.size == 0:
                skipped[first] = True
        if picked.size == 0 and own.size:
            start, stop = bounds[first_stage], bounds[first_stage + 1]
            fixed = _rows_where(stage[start:stop] == first_stage) + start
            picked = _independent_of(
                A,
                norms,
                basis_entry[first_stage],
                width_entry[first_stage],
                fixed,
                own,
                rank_tolerance,
            )
            if picked.size == 0:
                skipped[own] = True
        if picked.size:
            return first_stage, picked, below


@kernel
def _paper_pick(
    A: FloatArray,
    norms: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    lower_size: FloatArray,
    upper_size: FloatArray,
    inequality: BoolArray,
    row_level: np.ndarray,
    bounds: np.ndarray,
    stage: np.ndarray,
    skipped: BoolArray,
    dq: FloatArray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
    tolerance: float,
    rank_tolerance: float,
) -> tuple[int, np.ndarray, BoolArray]:
    """The ``"paper"`` branch of :meth:`tpqp.solvers.recursive.RecursiveSolver._candidates`:
    every independent row that the final prediction violates, level by level, each ranked by
    distance outside (stage: the level of the first; -1 when none)."""
    below, above, distance = outside_sets(
        A, dq, norms, lower, upper, lower_size, upper_size, inequality, tolerance
    )
    candidate = (below | above) & (stage < 0) & ~skipped
    chosen = np.zeros(0, dtype=np.int64)
    for level in range(bounds.size - 1):
        start, stop = bounds[level], bounds[level + 1]
        local = _rows_where(candidate[start:stop]) + start
        if local.size == 0:
            continue
        ranked = local[np.argsort(-distance[local], kind="mergesort")]
        fixed = _rows_where(stage[start:stop] == level) + start
        taken = _independent_of(
            A, norms, basis_entry[level], width_entry[level], fixed, ranked, rank_tolerance
        )
        for row in ranked:
            if not (taken == row).any():
                skipped[row] = True
        chosen = np.concatenate((chosen, taken))
    if chosen.size == 0:
        return -1, chosen, below
    return int(row_level[chosen[0]]), chosen, below


@kernel
def lexicographically_better(
    A: FloatArray,
    first: FloatArray,
    second: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    bounds: np.ndarray,
    tolerance: float,
) -> bool:
    """Whether ``first`` has a lexicographically smaller residual vector than ``second``
    (:func:`level_residuals`; levels within ``tolerance^2 max(1, a, b)`` tie):
    :meth:`tpqp.solvers.recursive.RecursiveSolver._better`."""
    ours = level_residuals(A, first, lower, upper, bounds)
    theirs = level_residuals(A, second, lower, upper, bounds)
    for level in range(ours.size):
        a, b = ours[level], theirs[level]
        margin = tolerance * tolerance * max(1.0, max(a, b))
        if abs(a - b) > margin:
            return a < b
    return False


@kernel
def _exchange_dependent_row(
    A: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    inequality: BoolArray,
    norms: FloatArray,
    lower_size: FloatArray,
    upper_size: FloatArray,
    row_level: np.ndarray,
    bounds: np.ndarray,
    level_scale: FloatArray,
    mixed: BoolArray,
    stage: np.ndarray,
    target: FloatArray,
    side: np.ndarray,
    order: np.ndarray,
    counter: int,
    dq_after: FloatArray,
    dq_entry: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
    tangent: bool,
    damping: float,
    rank_tolerance: float,
    tolerance: float,
    report_tolerance: float,
    max_trials: int,
    memo: tuple,  # type: ignore[type-arg]
    use_memo: bool,
) -> tuple[bool, int, int]:
    """One exchange for the most violated inactive row outside its set:
    :meth:`tpqp.solvers.recursive.RecursiveSolver._exchange` (activate it instead of one of
    the set-based rows of its block it depends on, the largest least-squares coefficient
    first, up to ``max_trials`` rows; keep the first lexicographically better one). The
    activity and the packed state are updated in place when it is kept. Returns
    ``(exchanged, passes, counter)``."""
    count = bounds.size - 1
    dq = dq_after[count - 1]
    below, above, distance = outside_sets(
        A, dq, norms, lower, upper, lower_size, upper_size, inequality, tolerance
    )
    outside = _rows_where((below | above) & (stage < 0))
    if outside.size == 0:
        return False, 0, counter
    row = int(outside[np.argmax(distance[outside])])
    level = row_level[row]
    row_stage = level
    if tangent:
        upper_side = above[row]
        bound = upper[row] if upper_side else lower[row]
        row_stage = violation_stages(
            A,
            np.array([row], dtype=np.int64),
            np.array([level], dtype=np.int64),
            np.array([bound]),
            np.array([upper_side]),
            dq_after,
            count,
        )[0]
    if level < row_stage:
        block = _rows_where((stage == row_stage) & (row_level < row_stage) & (row_level <= level))
        basis, width = basis_after[row_stage - 1], width_after[row_stage - 1]
    else:
        start = bounds[row_stage]
        block = _rows_where(stage[start : bounds[row_stage + 1]] == row_stage) + start
        basis, width = basis_entry[row_stage], width_entry[row_stage]
    if block.size == 0 or width == 0:
        return False, 0, counter
    rows = A[block]
    if width < 0:
        M, vector = rows, A[row].copy()
    else:
        Z = np.ascontiguousarray(basis[:width]).T  # the basis, (n, width)
        M, vector = np.dot(rows, Z), np.dot(A[row], Z)
    transposed = M.T
    rcond = np.finfo(np.float64).eps * max(transposed.shape[0], transposed.shape[1])
    coefficients = np.linalg.lstsq(transposed, vector, rcond)[0]
    size = np.abs(coefficients) * norms[block]
    ranking = np.argsort(-size, kind="mergesort")
    passes = 0
    for index in ranking[:max_trials]:
        drop = block[index]
        if not inequality[drop] or size[index] <= rank_tolerance * norms[row]:
            continue
        trial_stage, trial_target = stage.copy(), target.copy()
        trial_side, trial_order = side.copy(), order.copy()
        trial_stage[drop], trial_side[drop], trial_target[drop] = -1, 0, 0.0
        low = below[row]
        trial_stage[row] = row_stage
        trial_side[row] = -1 if low else 1
        trial_target[row] = lower[row] if low else upper[row]
        trial_counter = counter + 1
        trial_order[row] = trial_counter
        trial_after, trial_entry = dq_after.copy(), dq_entry.copy()
        trial_basis, trial_width = basis_after.copy(), width_after.copy()
        trial_basis_in, trial_width_in = basis_entry.copy(), width_entry.copy()
        _recurse_with_memo(
            A,
            trial_target,
            trial_stage,
            row_level,
            bounds,
            norms,
            level_scale,
            mixed,
            damping,
            rank_tolerance,
            min(row_stage, stage[drop]),
            trial_after,
            trial_entry,
            trial_basis,
            trial_width,
            trial_basis_in,
            trial_width_in,
            memo,
            use_memo,
        )
        passes += 1
        trial_dq = trial_after[count - 1]
        if _finite(trial_dq) and lexicographically_better(
            A, trial_dq, dq, lower, upper, bounds, report_tolerance
        ):
            stage[:] = trial_stage
            target[:] = trial_target
            side[:] = trial_side
            order[:] = trial_order
            dq_after[:] = trial_after
            dq_entry[:] = trial_entry
            basis_after[:] = trial_basis
            width_after[:] = trial_width
            basis_entry[:] = trial_basis_in
            width_entry[:] = trial_width_in
            return True, passes, trial_counter
    return False, passes, counter


@kernel
def stranded_rows(
    A: FloatArray,
    dq: FloatArray,
    norms: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    lower_size: FloatArray,
    upper_size: FloatArray,
    inequality: BoolArray,
    row_level: np.ndarray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    tolerance: float,
    report_tolerance: float,
    rank_tolerance: float,
) -> np.ndarray:
    """Set-based rows outside their sets at ``dq`` beyond ``report_tolerance`` although the
    levels above leave them freedom to move (their projection on the null space after the
    level above is not zero): :meth:`tpqp.solvers.recursive.RecursiveSolver._stranded` with
    no row exempt."""
    m = A.shape[0]
    if report_tolerance >= tolerance:
        # a row outside beyond the larger margin is outside beyond the smaller one
        below, above, _ = outside_sets(
            A, dq, norms, lower, upper, lower_size, upper_size, inequality, tolerance
        )
        if not (below.any() or above.any()):
            return np.zeros(0, dtype=np.int64)
    below, above, _ = outside_sets(
        A, dq, norms, lower, upper, lower_size, upper_size, inequality, report_tolerance
    )
    stranded = np.zeros(m, dtype=np.int64)
    found = 0
    for row in range(m):
        if not (below[row] or above[row]):
            continue
        level = row_level[row]
        width = -1 if level == 0 else width_after[level - 1]
        if width < 0:
            vector = A[row].copy()
        else:
            vector = np.dot(A[row], np.ascontiguousarray(basis_after[level - 1, :width]).T)
        if math.sqrt(np.dot(vector, vector)) > rank_tolerance * norms[row]:
            stranded[found] = row
            found += 1
    return stranded[:found]


@kernel
def _settle_dependent_rows(
    A: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    inequality: BoolArray,
    norms: FloatArray,
    lower_size: FloatArray,
    upper_size: FloatArray,
    row_level: np.ndarray,
    bounds: np.ndarray,
    level_scale: FloatArray,
    mixed: BoolArray,
    stage: np.ndarray,
    target: FloatArray,
    dq_after: FloatArray,
    dq_entry: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
    damping: float,
    rank_tolerance: float,
    tolerance: float,
    report_tolerance: float,
    memo: tuple,  # type: ignore[type-arg]
    use_memo: bool,
) -> tuple[np.ndarray, int]:
    """:meth:`tpqp.solvers.recursive.RecursiveSolver._settle`: the inactive rows still outside
    their sets are activated each in its own level when that is lexicographically better (the
    stages are kept then, as there, with the state); returns the stranded rows
    (:func:`stranded_rows`) and the passes this took (0 or 1)."""
    count = bounds.size - 1
    dq = dq_after[count - 1]
    below, above, _ = outside_sets(
        A, dq, norms, lower, upper, lower_size, upper_size, inequality, tolerance
    )
    outside = _rows_where((below | above) & (stage < 0))
    extra = 0
    if outside.size:
        trial_stage, trial_target = stage.copy(), target.copy()
        for row in outside:
            trial_stage[row] = row_level[row]
            trial_target[row] = lower[row] if below[row] else upper[row]
        trial_after, trial_entry = dq_after.copy(), dq_entry.copy()
        trial_basis, trial_width = basis_after.copy(), width_after.copy()
        trial_basis_in, trial_width_in = basis_entry.copy(), width_entry.copy()
        _recurse_with_memo(
            A,
            trial_target,
            trial_stage,
            row_level,
            bounds,
            norms,
            level_scale,
            mixed,
            damping,
            rank_tolerance,
            row_level[outside[0]],
            trial_after,
            trial_entry,
            trial_basis,
            trial_width,
            trial_basis_in,
            trial_width_in,
            memo,
            use_memo,
        )
        trial_dq = trial_after[count - 1]
        if _finite(trial_dq) and lexicographically_better(
            A, trial_dq, dq, lower, upper, bounds, report_tolerance
        ):
            stage[:] = trial_stage  # (the stages only, as _settle)
            dq_after[:] = trial_after
            dq_entry[:] = trial_entry
            basis_after[:] = trial_basis
            width_after[:] = trial_width
            basis_entry[:] = trial_basis_in
            width_entry[:] = trial_width_in
        extra = 1
    stranded = stranded_rows(
        A,
        dq_after[count - 1],
        norms,
        lower,
        upper,
        lower_size,
        upper_size,
        inequality,
        row_level,
        basis_after,
        width_after,
        tolerance,
        report_tolerance,
        rank_tolerance,
    )
    return stranded, extra


@kernel
def activation_search(
    A: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    equality: BoolArray,
    bounds: np.ndarray,
    stage: np.ndarray,
    target: FloatArray,
    side: np.ndarray,
    order: np.ndarray,
    tested: BoolArray,
    dq_after: FloatArray,
    dq_entry: FloatArray,
    basis_after: FloatArray,
    width_after: np.ndarray,
    basis_entry: FloatArray,
    width_entry: np.ndarray,
    tangent: bool,
    damping: float,
    rank_tolerance: float,
    tolerance: float,
    multiplier_tolerance: float,
    max_let_go: int,
    counter: int,
    passes: int,
    max_passes: int,
    use_memo: bool,
    report_tolerance: float,
    max_exchanges: int,
    max_trials: int,
    first_pass: bool,
    stranded_out: np.ndarray,
) -> tuple[int, int, int, int, bool, int]:
    """:meth:`tpqp.solvers.recursive.RecursiveSolver._activate` in one call: activations (the
    scan, the stages, the independence test), the letting go by multipliers and the release
    tests, each followed by its pass (:func:`recurse_into`), the exchanges of dependent rows
    (at most ``max_exchanges`` of ``max_trials`` trials each, and at most one per set-based
    row) and the settling of the rows still outside, in the decision order of the Python loop
    (:meth:`~tpqp.solvers.recursive.RecursiveSolver._activate_reference`).

    The rows' norms, levels and scales are computed here (:func:`row_facts`) from the stacked
    rows ``A, lower, upper, equality`` and the level ``bounds``. With ``first_pass``, a whole
    solve is this one call: the activity arrays and the packed state are written from scratch
    (no set-based row active, the first pass) before the search, which is skipped when the
    first pass is not finite or no row is set-based; ``max_passes < 0`` stands for the default
    cap (``5 m_inequality + 1``, ``3 m_inequality + 1`` for the paper's rule,
    :meth:`tpqp.solvers.recursive.RecursiveSolver._pass_cap`). Otherwise the search starts
    from the activity and the packed state given.

    The activity (``stage``, ``target``, ``side``, ``order``, ``tested``) and the packed
    state are updated in place (the times each row was let go start at 0). Returns
    ``(outcome, passes, counter, rows, history, stranded)``: the outcome (``SEARCH_*``), the
    passes, the activation counter, the rows that were to be activated when the cap was
    reached, whether a pass kept levels computed with rows since dropped (the state then
    depends on the history, not on the activity alone: from then on, and with ``use_memo``
    False, no state is reused) and, at ``SEARCH_DONE``, how many rows are stranded
    (:func:`stranded_rows`): they are written to the first entries of ``stranded_out``
    (``(m,)`` int64; no array is returned, so that numba boxes none: each boxed array costs a
    rebuild of its Python type, ``_numba_unpickle``)."""
    norms, row_level, level_scale, mixed, lower_size, upper_size = row_facts(
        A, lower, upper, equality, bounds
    )
    inequality = ~equality
    m_inequality = 0
    for r in range(inequality.size):
        if inequality[r]:
            m_inequality += 1
    if max_passes < 0:
        max_passes = (5 if tangent else 3) * m_inequality + 1
    max_exchanges = min(max_exchanges, m_inequality)  # of dependent rows
    let_go_count = np.zeros(A.shape[0], dtype=np.int64)  # times each row was let go
    if first_pass:
        for r in range(stage.size):
            stage[r] = row_level[r] if equality[r] else -1
            target[r] = lower[r] if equality[r] else 0.0
            side[r], order[r], tested[r] = 0, 0, False
        recurse_into(
            A,
            target,
            stage,
            row_level,
            bounds,
            norms,
            level_scale,
            mixed,
            damping,
            rank_tolerance,
            0,
            dq_after,
            dq_entry,
            basis_after,
            width_after,
            basis_entry,
            width_entry,
        )
        passes += 1
        if not _finite(dq_after[dq_after.shape[0] - 1]):
            return SEARCH_NONFINITE, passes, counter, 0, False, 0
        if m_inequality == 0:
            return SEARCH_DONE, passes, counter, 0, False, 0
    m = A.shape[0]
    count = bounds.size - 1
    n = A.shape[1]
    capacity = min(max(max_passes - passes, 0) + 1, MEMO_CAPACITY) if use_memo else 0
    # the memo is made before the first pass of the search that may use it (a search that
    # makes none, the usual case, makes none); it starts with the state the search starts
    # from, which is the one of its activity and stays in the packed arrays until that pass
    memo = _memo_new(m, count, n, 0)
    memo_pending = use_memo
    start_stage, start_target = stage.copy(), target.copy()
    history = False
    exchanges = max_exchanges
    while True:  # the search, then an exchange of a dependent row and the search again
        skipped = np.zeros(m, dtype=np.bool_)  # dependent rows, until dq changes
        kept = False  # the last release test kept its row: nothing the scan reads changed
        while True:
            unchanged = kept
            chosen = np.zeros(0, dtype=np.int64)
            next_stage = -1
            below = skipped  # (unread when nothing is chosen)
            if not kept:
                if tangent:
                    next_stage, chosen, below = _tangent_cone_pick(
                        A,
                        norms,
                        lower,
                        upper,
                        lower_size,
                        upper_size,
                        inequality,
                        row_level,
                        bounds,
                        stage,
                        skipped,
                        dq_after,
                        basis_after,
                        width_after,
                        basis_entry,
                        width_entry,
                        tolerance,
                        rank_tolerance,
                    )
                else:
                    next_stage, chosen, below = _paper_pick(
                        A,
                        norms,
                        lower,
                        upper,
                        lower_size,
                        upper_size,
                        inequality,
                        row_level,
                        bounds,
                        stage,
                        skipped,
                        dq_after[count - 1],
                        basis_entry,
                        width_entry,
                        tolerance,
                        rank_tolerance,
                    )
            kept = False
            if chosen.size:
                if passes >= max_passes:
                    return SEARCH_CAPPED, passes, counter, chosen.size, history, 0
                for index in range(chosen.size):
                    row = int(chosen[index])
                    low = below[row]
                    # the paper's rule: each row in its own level (its stage is its level)
                    stage[row] = next_stage if tangent else row_level[row]
                    side[row] = -1 if low else 1
                    target[row] = lower[row] if low else upper[row]
                    counter += 1
                    order[row] = counter
                # rows held by lower stages were chosen in a null space that shrinks now: let the
                # next scans find them again
                source = row_level[chosen[0]]
                for row in range(m):
                    held = stage[row]
                    if held > row_level[row] and (held > next_stage or row_level[row] > source):
                        stage[row], side[row], target[row] = -1, 0, 0.0
                        if held < next_stage:
                            history = True
                if memo_pending and not history:
                    memo = _memo_start(
                        m,
                        count,
                        n,
                        capacity,
                        start_stage,
                        start_target,
                        dq_after,
                        dq_entry,
                        basis_after,
                        width_after,
                        basis_entry,
                        width_entry,
                    )
                    memo_pending = False
                _recurse_with_memo(
                    A,
                    target,
                    stage,
                    row_level,
                    bounds,
                    norms,
                    level_scale,
                    mixed,
                    damping,
                    rank_tolerance,
                    next_stage,
                    dq_after,
                    dq_entry,
                    basis_after,
                    width_after,
                    basis_entry,
                    width_entry,
                    memo,
                    use_memo and not history,
                )
                passes += 1
                skipped[:] = False
                if not _finite(dq_after[count - 1]):
                    return SEARCH_NONFINITE, passes, counter, 0, history, 0
                continue
            if not tangent:
                break
            # a held row that its stage's level pulls inward (wrong-signed multiplier) is let go
            # first, in the first half of the pass budget
            row = -1
            if 2 * passes < max_passes and not unchanged:
                judged = inequality & (stage > row_level) & (let_go_count < max_let_go)
                if judged.any():
                    row = wrong_signed_row(
                        A,
                        norms,
                        stage,
                        row_level,
                        target,
                        side,
                        judged,
                        dq_after,
                        bounds,
                        level_scale,
                        rank_tolerance,
                        multiplier_tolerance,
                    )
            if row >= 0:
                let_go_count[row] += 1
                row_stage = stage[row]
                stage[row], side[row], target[row] = -1, 0, 0.0
                if memo_pending and not history:
                    memo = _memo_start(
                        m,
                        count,
                        n,
                        capacity,
                        start_stage,
                        start_target,
                        dq_after,
                        dq_entry,
                        basis_after,
                        width_after,
                        basis_entry,
                        width_entry,
                    )
                    memo_pending = False
                _recurse_with_memo(
                    A,
                    target,
                    stage,
                    row_level,
                    bounds,
                    norms,
                    level_scale,
                    mixed,
                    damping,
                    rank_tolerance,
                    row_stage,
                    dq_after,
                    dq_entry,
                    basis_after,
                    width_after,
                    basis_entry,
                    width_entry,
                    memo,
                    use_memo and not history,
                )
                passes += 1
                skipped[:] = False
                if not _finite(dq_after[count - 1]):
                    return SEARCH_NONFINITE, passes, counter, 0, history, 0
                continue
            # tangent-cone test of one activated row not tested yet: the largest stage first and,
            # within it, the most recently activated
            row = -1
            for r in range(m):
                testable = stage[r] >= 0 and inequality[r] and not tested[r]
                if testable and (
                    row < 0
                    or stage[r] > stage[row]
                    or (stage[r] == stage[row] and order[r] > order[row])
                ):
                    row = r
            if row < 0:
                break
            if passes >= max_passes:
                return SEARCH_CAPPED, passes, counter, 0, history, 0
            tested[row] = True
            row_stage = stage[row]
            row_side, bound = side[row], target[row]
            trial_stage, trial_target = stage.copy(), target.copy()
            trial_stage[row], trial_target[row] = -1, 0.0
            trial_after, trial_entry = dq_after.copy(), dq_entry.copy()
            trial_basis, trial_width = basis_after.copy(), width_after.copy()
            trial_basis_in, trial_width_in = basis_entry.copy(), width_entry.copy()
            if memo_pending and not history:
                memo = _memo_start(
                    m,
                    count,
                    n,
                    capacity,
                    start_stage,
                    start_target,
                    dq_after,
                    dq_entry,
                    basis_after,
                    width_after,
                    basis_entry,
                    width_entry,
                )
                memo_pending = False
            _recurse_with_memo(
                A,
                trial_target,
                trial_stage,
                row_level,
                bounds,
                norms,
                level_scale,
                mixed,
                damping,
                rank_tolerance,
                row_stage,
                trial_after,
                trial_entry,
                trial_basis,
                trial_width,
                trial_basis_in,
                trial_width_in,
                memo,
                use_memo and not history,
            )
            passes += 1
            dq = trial_after[count - 1]
            value = np.dot(A[row], dq)
            margin = tolerance * max(norms[row] * math.sqrt(np.dot(dq, dq)), abs(bound))
            inward = value <= bound + margin if row_side > 0 else value >= bound - margin
            if inward and _finite(dq):
                stage[row], side[row], target[row] = -1, 0, 0.0
                dq_after[:] = trial_after
                dq_entry[:] = trial_entry
                basis_after[:] = trial_basis
                width_after[:] = trial_width
                basis_entry[:] = trial_basis_in
                width_entry[:] = trial_width_in
                skipped[:] = False
            else:
                kept = True
        # the exchange and the settling start from the inactive rows outside their sets:
        # with none, the search ends with the stranded rows
        below, above, _ = outside_sets(
            A,
            dq_after[count - 1],
            norms,
            lower,
            upper,
            lower_size,
            upper_size,
            inequality,
            tolerance,
        )
        if not ((below | above) & (stage < 0)).any():
            stranded = stranded_rows(
                A,
                dq_after[count - 1],
                norms,
                lower,
                upper,
                lower_size,
                upper_size,
                inequality,
                row_level,
                basis_after,
                width_after,
                tolerance,
                report_tolerance,
                rank_tolerance,
            )
            stranded_out[: stranded.size] = stranded
            return SEARCH_DONE, passes, counter, 0, history, stranded.size
        if memo_pending and not history:
            memo = _memo_start(
                m,
                count,
                n,
                capacity,
                start_stage,
                start_target,
                dq_after,
                dq_entry,
                basis_after,
                width_after,
                basis_entry,
                width_entry,
            )
            memo_pending = False
        if exchanges > 0:
            exchanged, used, counter = _exchange_dependent_row(
                A,
                lower,
                upper,
                inequality,
                norms,
                lower_size,
                upper_size,
                row_level,
                bounds,
                level_scale,
                mixed,
                stage,
                target,
                side,
                order,
                counter,
                dq_after,
                dq_entry,
                basis_after,
                width_after,
                basis_entry,
                width_entry,
                tangent,
                damping,
                rank_tolerance,
                tolerance,
                report_tolerance,
                max_trials,
                memo,
                use_memo and not history,
            )
            passes += used
            if exchanged:
                exchanges -= 1
                continue
        stranded, extra = _settle_dependent_rows(
            A,
            lower,
            upper,
            inequality,
            norms,
            lower_size,
            upper_size,
            row_level,
            bounds,
            level_scale,
            mixed,
            stage,
            target,
            dq_after,
            dq_entry,
            basis_after,
            width_after,
            basis_entry,
            width_entry,
            damping,
            rank_tolerance,
            tolerance,
            report_tolerance,
            memo,
            use_memo and not history,
        )
        stranded_out[: stranded.size] = stranded
        return SEARCH_DONE, passes + extra, counter, 0, history, stranded.size
