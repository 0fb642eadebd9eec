"""Compiled kernels of the set-based recursion (:mod:`tpqp.solvers.recursive`).

A control step's recursion is many small operations (8 columns, a few to a few tens of rows,
about 30 passes of up to 5 levels): in numpy, the time goes into the calls between them, not
into the arithmetic. These kernels run whole loops in one compiled call: the pass over the
levels with its null-space updates (:func:`recurse_levels`), the sets test
(:func:`outside_sets`), the stages of the violated rows (:func:`violation_stages`), the
independence test (:func:`independent_rows`), the residuals (:func:`level_residuals`) and,
built on them, the whole activation search of a solve (:func:`activation_search`: the scans,
the letting go, the release tests, the exchanges and the settling, with their passes, in
place on the activity's arrays and a *packed* state). They take and return arrays; the
validation, the result and the DAQP fallbacks stay in :mod:`tpqp.solvers.recursive`.

A packed state is the six arrays :func:`recurse_levels` returns for every level: the
velocities after each level and at its entry ``(count, n)``, the transposed bases after it and
at its entry ``(count, n, n)`` and their widths ``(count,)``
(:meth:`tpqp.solvers.recursion_state.RecursionState.packed`).

Null-space bases are passed **transposed**: a basis :math:`Z` of shape ``(n, r)`` travels as
``Z^T`` of shape ``(r, n)``, C-contiguous, so that the ``r`` basis vectors of each level are
rows of one block and the recursion's ``Z.T`` views need no copy. A level without a basis yet
(the identity, ``None`` in :class:`~tpqp.solvers.recursion_state.RecursionState`) has width
``-1``.

The products are written as loops (the matrices are too small for BLAS to pay), the SVDs are
LAPACK's ``dgesdd`` through ``np.linalg.svd`` as in :mod:`tpqp.solvers.linalg`: with
``NUMBA_DISABLE_JIT=1`` the very same source runs as Python, the reference path
(``tests/test_recursion_kernels.py`` compares the two).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from tpqp.jit import kernel
from tpqp.levels import BoolArray, FloatArray

__all__ = [
    "activation_search",
    "independent_rows",
    "level_residuals",
    "lexicographically_better",
    "outside_sets",
    "recurse_into",
    "recurse_levels",
    "stranded_rows",
    "violation_stages",
]


@kernel
def _rank(singular: FloatArray, tolerance: float) -> int:
    """Singular values above ``tolerance``; LAPACK sorts them descending, so the count stops
    at the first one at or below it (as :func:`tpqp.solvers.linalg.numerical_rank`)."""
    rank = singular.size
    while rank and singular[rank - 1] <= tolerance:
        rank -= 1
    return rank


@kernel
def _step(
    J: FloatArray,
    error: FloatArray,
    basis_t: FloatArray,
    identity: bool,
    damping: float,
    tolerance: float,
) -> tuple[FloatArray, FloatArray]:
    """One level: the step ``Z (J Z)^+ e`` (or damped) and the next transposed basis
    ``(Z V_0)^T`` (:func:`tpqp.solvers.linalg.prioritized_step`; ``identity``: ``Z = I``, as
    :func:`tpqp.solvers.recursion_state.identity_step`)."""
    rows, n = J.shape
    width = n if identity else basis_t.shape[0]
    if rows == 0:
        if identity:  # numpy's SVD of an empty matrix: V = I
            return np.zeros(n), np.eye(n)
        return np.zeros(n), basis_t
    projected = np.empty((rows, width))
    if identity:
        projected[:, :] = J
    else:
        for i in range(rows):
            for j in range(width):
                total = 0.0
                for c in range(n):
                    total += J[i, c] * basis_t[j, c]
                projected[i, j] = total
    # a tall matrix needs no full U (its Vt and singular values are the same)
    U, s, Vt = np.linalg.svd(projected, rows <= width)
    k = s.size
    rank = _rank(s, tolerance)
    used = k if damping > 0.0 else rank
    # projections of the error on the left singular vectors, scaled
    gains = np.empty(used)
    for i in range(used):
        total = 0.0
        for r in range(rows):
            total += U[r, i] * error[r]
        if damping > 0.0:
            gains[i] = (s[i] / (s[i] * s[i] + damping * damping)) * total
        else:
            gains[i] = total / s[i]
    coordinates = np.zeros(width)
    for j in range(width):
        total = 0.0
        for i in range(used):
            total += Vt[i, j] * gains[i]
        coordinates[j] = total
    if identity:
        return coordinates, np.ascontiguousarray(Vt[rank:])
    delta = np.zeros(n)
    for c in range(n):
        total = 0.0
        for j in range(width):
            total += basis_t[j, c] * coordinates[j]
        delta[c] = total
    next_t = np.empty((width - rank, n))
    for i in range(width - rank):
        for c in range(n):
            total = 0.0
            for j in range(width):
                total += Vt[rank + i, j] * basis_t[j, c]
            next_t[i, c] = total
    return delta, next_t


@kernel
def _rows_and_errors(
    A: FloatArray, target: FloatArray, rows: NDArray[np.int64], dq: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The rows ``A[rows]`` and their errors ``target[rows] - A[rows] dq`` (the product as a
    loop, in column order)."""
    n = A.shape[1]
    J = np.empty((rows.size, n))
    error = np.empty(rows.size)
    for g in range(rows.size):
        J[g] = A[rows[g]]
        total = 0.0
        for c in range(n):
            total += J[g, c] * dq[c]
        error[g] = target[rows[g]] - total
    return J, error


@kernel
def recurse_levels(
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
    count: int,
    dq_start: FloatArray,
    basis_start_t: FloatArray,
    identity_start: bool,
) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray, FloatArray, np.ndarray]:
    """Levels ``start`` to ``count - 1`` of one recursion pass
    (:meth:`tpqp.solvers.recursive.RecursiveSolver._recurse_levels`), from the velocity and
    transposed basis before level ``start``.

    Returns, per level from ``start`` on: the velocity after it and at its entry (after the
    rows it holds for higher levels, before its own), and the transposed bases after it and at
    its entry (``(levels, n, n)``, the first ``width`` rows valid) with their widths (-1: the
    identity)."""
    n = A.shape[1]
    levels = count - start
    dq_after = np.zeros((levels, n))
    dq_entry = np.zeros((levels, n))
    basis_after = np.zeros((levels, n, n))
    basis_entry = np.zeros((levels, n, n))
    width_after = np.full(levels, -1, dtype=np.int64)
    width_entry = np.full(levels, -1, dtype=np.int64)
    dq = dq_start.copy()
    basis_t = basis_start_t.copy()
    identity = identity_start
    for index in range(start, count):
        slot = index - start
        if not identity and basis_t.shape[0] == 0:
            # null space exhausted: no lower level can move dq in this pass
            for later in range(slot, levels):
                dq_after[later] = dq
                dq_entry[later] = dq
                width_after[later] = 0
                width_entry[later] = 0
            break
        # rows held for the higher levels, in their priority order (one step per source level)
        first = bounds[index]
        row = 0
        while row < first:
            if stage[row] != index:
                row += 1
                continue
            if not identity and basis_t.shape[0] == 0:
                break
            source = row_level[row]
            group = [row]
            row += 1
            while row < bounds[source + 1]:
                if stage[row] == index:
                    group.append(row)
                row += 1
            rows = np.array(group)
            J, error = _rows_and_errors(A, target, rows, dq)
            scale = 0.0
            for r in rows:
                if norms[r] > scale:
                    scale = float(norms[r])
            delta, basis_t = _step(J, error, basis_t, identity, damping, rank_tolerance * scale)
            identity = False
            dq = dq + delta
        dq_entry[slot] = dq
        width_entry[slot] = -1 if identity else basis_t.shape[0]
        if not identity:
            basis_entry[slot, : basis_t.shape[0]] = basis_t
        last = bounds[index + 1]
        scale = level_scale[index]
        if mixed[index]:
            own = np.flatnonzero(stage[first:last] == index) + first
            if own.size < last - first:
                scale = 0.0
                for r in own:
                    if norms[r] > scale:
                        scale = float(norms[r])
        else:
            own = np.arange(first, last)
        exhausted = not identity and basis_t.shape[0] == 0
        if (own.size or not mixed[index]) and not exhausted:
            J, error = _rows_and_errors(A, target, own, dq)
            delta, basis_t = _step(J, error, basis_t, identity, damping, rank_tolerance * scale)
            identity = False
            dq = dq + delta
        dq_after[slot] = dq
        width_after[slot] = -1 if identity else basis_t.shape[0]
        if not identity:
            basis_after[slot, : basis_t.shape[0]] = basis_t
    return dq_after, dq_entry, basis_after, width_after, basis_entry, width_entry


@kernel
def outside_sets(
    A: FloatArray,
    dq: FloatArray,
    norms: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    lower_size: FloatArray,
    upper_size: FloatArray,
    inequality: BoolArray,
    tolerance: float,
) -> tuple[BoolArray, BoolArray, FloatArray]:
    """Set-based rows below / above their sets at ``dq`` beyond the relative margin
    ``tolerance max(|a_r| |dq|, |b_r|)`` and each row's distance outside (over its norm, 0
    inside or for a zero row): :meth:`tpqp.solvers.recursive.RecursiveSolver._outside`."""
    m, n = A.shape
    speed = math.sqrt(np.dot(dq, dq)) if n else 0.0
    below = np.zeros(m, dtype=np.bool_)
    above = np.zeros(m, dtype=np.bool_)
    distance = np.zeros(m)
    for r in range(m):
        if not inequality[r]:
            continue
        value = 0.0
        for c in range(n):
            value += A[r, c] * dq[c]
        size = norms[r] * speed
        below_by = lower[r] - value
        above_by = value - upper[r]
        # np.maximum: a NaN size stays NaN (and no comparison with it holds)
        low_margin = size if (size != size or size >= lower_size[r]) else lower_size[r]
        high_margin = size if (size != size or size >= upper_size[r]) else upper_size[r]
        is_below = below_by > tolerance * low_margin
        is_above = above_by > tolerance * high_margin
        below[r], above[r] = is_below, is_above
        excess = below_by if is_below else (above_by if is_above else 0.0)
        if norms[r] > 0.0:
            distance[r] = excess / norms[r]
    return below, above, distance


@kernel
def violation_stages(
    A: FloatArray,
    rows: np.ndarray,
    stages: np.ndarray,
    bound: FloatArray,
    upper_side: BoolArray,
    dq_after: FloatArray,
    count: int,
) -> np.ndarray:
    """Stage of each violated row: the level after the last one whose partial solution
    ``dq_after[level]`` keeps it in its set, at least its own level (``stages`` on entry):
    :meth:`tpqp.solvers.recursive.RecursiveSolver._stages`."""
    n = A.shape[1]
    result = stages.copy()
    lowest = count
    for stage in result:
        lowest = min(lowest, stage)
    for level in range(lowest, count - 1):
        for i in range(rows.size):
            if result[i] > level:
                continue
            value = 0.0
            for c in range(n):
                value += A[rows[i], c] * dq_after[level, c]
            if value <= bound[i] if upper_side[i] else value >= bound[i]:
                result[i] = level + 1
    return result


@kernel
def independent_rows(
    A: FloatArray,
    norms: FloatArray,
    basis_t: FloatArray,
    identity: bool,
    fixed: np.ndarray,
    candidates: np.ndarray,
    rank_tolerance: float,
) -> np.ndarray:
    """The ``candidates`` (in their order) whose rows, projected on the null space of
    ``basis_t`` (transposed), are independent of the ``fixed`` rows and of the candidates taken
    before them: :meth:`tpqp.solvers.recursive.RecursiveSolver._independent`."""
    n = A.shape[1]
    width = n if identity else basis_t.shape[0]
    if width == 0:
        return np.zeros(0, dtype=np.int64)
    projected = np.empty((fixed.size + candidates.size, width))
    for i in range(fixed.size + candidates.size):
        row = fixed[i] if i < fixed.size else candidates[i - fixed.size]
        if identity:
            projected[i] = A[row]
        else:
            for j in range(width):
                total = 0.0
                for c in range(n):
                    total += A[row, c] * basis_t[j, c]
                projected[i, j] = total
    span = np.zeros((width + candidates.size, width))
    spanned = 0
    if fixed.size:
        scale = 0.0
        for row in fixed:
            if norms[row] > scale:
                scale = norms[row]
        _, s, Vt = np.linalg.svd(np.ascontiguousarray(projected[: fixed.size]), True)
        spanned = _rank(s, rank_tolerance * scale)
        span[:spanned] = Vt[:spanned]
    chosen = np.zeros(candidates.size, dtype=np.int64)
    taken = 0
    for i in range(candidates.size):
        vector = projected[fixed.size + i].copy()
        if spanned:
            weights = np.zeros(spanned)
            for k in range(spanned):
                total = 0.0
                for j in range(width):
                    total += span[k, j] * vector[j]
                weights[k] = total
            for j in range(width):
                total = 0.0
                for k in range(spanned):
                    total += span[k, j] * weights[k]
                vector[j] -= total
        size = math.sqrt(np.dot(vector, vector))
        if size > rank_tolerance * norms[candidates[i]]:
            chosen[taken] = candidates[i]
            taken += 1
            span[spanned] = vector / size
            spanned += 1
    return chosen[:taken]


@kernel
def level_residuals(
    A: FloatArray, dq: FloatArray, lower: FloatArray, upper: FloatArray, bounds: np.ndarray
) -> FloatArray:
    """Squared distance of ``A dq`` to the sets of each level's rows (the residual vector the
    lexicographic comparisons read)."""
    n = A.shape[1]
    count = bounds.size - 1
    result = np.zeros(count)
    for level in range(count):
        total = 0.0
        for r in range(bounds[level], bounds[level + 1]):
            value = 0.0
            for c in range(n):
                value += A[r, c] * dq[c]
            violation = min(value - lower[r], 0.0) + max(value - upper[r], 0.0)
            total += violation * violation
        result[level] = total
    return result


@kernel
def wrong_signed_row(
    A: FloatArray,
    norms: FloatArray,
    stage: np.ndarray,
    row_level: np.ndarray,
    target: FloatArray,
    side: np.ndarray,
    judged_rows: BoolArray,
    dq_after: FloatArray,
    bounds: np.ndarray,
    level_scale: FloatArray,
    rank_tolerance: float,
    multiplier_tolerance: float,
) -> int:
    """The held row whose least-squares multiplier for the first unmet level at or below its
    stage is the most wrong-signed (by more than ``multiplier_tolerance`` relative to that
    level's gradient), -1 when none: the loop of
    :meth:`tpqp.solvers.recursive.RecursiveSolver._wrong_signed_held_row` over the levels, with
    ``judged_rows`` the rows it may let go."""
    m, n = A.shape
    count = bounds.size - 1
    judged = count
    for r in range(m):
        if judged_rows[r] and stage[r] < judged:
            judged = stage[r]
    for index in range(judged, count):
        own = np.flatnonzero(stage[bounds[index] : bounds[index + 1]] == index) + bounds[index]
        if own.size == 0:
            continue
        # gradient J^T r of the level's squared residual after its step
        gradient = np.zeros(n)
        for r in own:
            value = 0.0
            for c in range(n):
                value += A[r, c] * dq_after[index, c]
            residual = value - target[r]
            for c in range(n):
                gradient[c] += A[r, c] * residual
        size = math.sqrt(np.dot(gradient, gradient))
        if size <= rank_tolerance * level_scale[index] or not math.isfinite(size):
            continue  # a met level: its held rows are judged by the next unmet one
        fixed_count = 0
        for r in range(m):
            if stage[r] >= 0 and (stage[r] < index or (stage[r] == index and row_level[r] < index)):
                fixed_count += 1
        fixed = np.empty(fixed_count, dtype=np.int64)
        k = 0
        for r in range(m):
            if stage[r] >= 0 and (stage[r] < index or (stage[r] == index and row_level[r] < index)):
                fixed[k] = r
                k += 1
        first, judged = judged, index + 1
        if fixed.size == 0:
            continue
        any_candidate = False
        for candidate in fixed:
            if judged_rows[candidate] and stage[candidate] >= first:
                any_candidate = True
        if not any_candidate:
            continue
        # least-squares multipliers by the SVD of C^T (the rank cut relative to its rows)
        transposed = np.empty((n, fixed.size))
        scale = 0.0
        for j in range(fixed.size):
            for c in range(n):
                transposed[c, j] = A[fixed[j], c]
            if norms[fixed[j]] > scale:
                scale = norms[fixed[j]]
        U, s, Vt = np.linalg.svd(transposed, True)
        rank = _rank(s, rank_tolerance * scale)
        projections = np.empty(rank)
        for i in range(rank):
            total = 0.0
            for c in range(n):
                total += U[c, i] * -gradient[c]
            projections[i] = total / s[i]
        worst, lowest = -1, np.inf
        for j in range(fixed.size):
            row = fixed[j]
            if not (judged_rows[row] and stage[row] >= first):
                continue
            multiplier = 0.0
            for i in range(rank):
                multiplier += Vt[i, j] * projections[i]
            signed = side[row] * multiplier * norms[row] / size
            if signed < lowest:
                worst, lowest = j, signed
        if worst >= 0 and lowest < -multiplier_tolerance:
            return int(fixed[worst])
    return -1


@kernel
def tangent_cone_candidates(
    A: FloatArray,
    norms: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    lower_size: FloatArray,
    upper_size: FloatArray,
    inequality: BoolArray,
    row_level: np.ndarray,
    stage: np.ndarray,
    skipped: BoolArray,
    dq_after: FloatArray,
    tolerance: float,
) -> tuple[int, np.ndarray, BoolArray, BoolArray, FloatArray]:
    """The scan of the ``"tangent_cone"`` rule in one call: the sets test at the final
    velocity (:func:`outside_sets`), the inactive rows not ``skipped`` that leave their sets,
    their stages (:func:`violation_stages`) and those of the first stage ranked by distance
    outside (largest first, ties in row order). Returns ``(stage, ranked rows, below, above,
    distance)``, stage -1 when no row is a candidate."""
    count = dq_after.shape[0]
    below, above, distance = outside_sets(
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
    candidate = (below | above) & (stage < 0) & ~skipped
    rows = np.flatnonzero(candidate)
    if rows.size == 0:
        return -1, rows, below, above, distance
    upper_side = above[rows]
    bound = np.where(upper_side, upper[rows], lower[rows])
    stages = violation_stages(A, rows, row_level[rows], bound, upper_side, dq_after, count)
    first = stages.min()
    ranked = rows[stages == first]
    order = np.argsort(-distance[ranked], kind="mergesort")  # stable: ties in row order
    return int(first), ranked[order], below, above, distance


@kernel
def row_facts(
    A: FloatArray, lower: FloatArray, upper: FloatArray, equality: BoolArray, bounds: np.ndarray
) -> tuple[FloatArray, np.ndarray, FloatArray, BoolArray, FloatArray, FloatArray]:
    """What every pass of a solve reuses about its rows, in one call: each row's norm
    (divided by its largest magnitude first, as :func:`tpqp.solvers.linalg.row_norms`, so that
    rows from 1e-300 to 1e300 neither overflow nor underflow), its level, each level's largest
    row norm, whether a level has set-based rows, and the magnitudes of the finite bounds
    (0 for infinite ones) that the relative margins of the sets test read."""
    m, n = A.shape
    count = bounds.size - 1
    norms = np.zeros(m)
    row_level = np.zeros(m, dtype=np.int64)
    level_scale = np.zeros(count)
    mixed = np.zeros(count, dtype=np.bool_)
    lower_size = np.zeros(m)
    upper_size = np.zeros(m)
    for level in range(count):
        for r in range(bounds[level], bounds[level + 1]):
            row_level[r] = level
            largest = 0.0
            for c in range(n):
                largest = max(largest, abs(A[r, c]))
            if largest > 0.0:
                total = 0.0
                for c in range(n):
                    unit = A[r, c] / largest
                    total += unit * unit
                norms[r] = largest * math.sqrt(total)
            level_scale[level] = max(level_scale[level], norms[r])
            if not equality[r]:
                mixed[level] = True
            if math.isfinite(lower[r]):
                lower_size[r] = abs(lower[r])
            if math.isfinite(upper[r]):
                upper_size[r] = abs(upper[r])
    return norms, row_level, level_scale, mixed, lower_size, upper_size


# -- the activation search: one compiled call per solve --------------------------------------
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
    tested: BoolArray,
    let_go_count: np.ndarray,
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
) -> tuple[int, int, int, int, bool, np.ndarray]:
    """:meth:`tpqp.solvers.recursive.RecursiveSolver._activate` in one call: activations (the
    scan, the stages, the independence test), the letting go by multipliers and the release
    tests, each followed by its pass (:func:`recurse_into`), the exchanges of dependent rows
    (at most ``max_exchanges`` of ``max_trials`` trials each) and the settling of the rows
    still outside, in the decision order of the Python loop
    (:meth:`~tpqp.solvers.recursive.RecursiveSolver._activate_reference`).

    The activity (``stage``, ``target``, ``side``, ``order``, ``tested``, ``let_go_count``)
    and the packed state are updated in place. Returns ``(outcome, passes, counter, rows,
    history, stranded)``: the outcome (``SEARCH_*``), the passes, the activation counter, the
    rows that were to be activated when the cap was reached, whether a pass kept levels
    computed with rows since dropped (the state then depends on the history, not on the
    activity alone: from then on, and with ``use_memo`` False, no state is reused) and, at
    ``SEARCH_DONE``, the stranded rows (:func:`stranded_rows`)."""
    m = A.shape[0]
    count = bounds.size - 1
    n = A.shape[1]
    capacity = min(max(max_passes - passes, 0) + 1, MEMO_CAPACITY) if use_memo else 0
    memo = _memo_new(m, count, n, capacity)
    if use_memo:  # the state it starts from is the one of its activity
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
    history = False
    exchanges = max_exchanges
    none = np.zeros(0, dtype=np.int64)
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
                    return SEARCH_CAPPED, passes, counter, chosen.size, history, none
                for index in range(chosen.size):
                    row = int(chosen[index])
                    low = below[row]
                    stage[row] = next_stage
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
                    return SEARCH_NONFINITE, passes, counter, 0, history, none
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
                    return SEARCH_NONFINITE, passes, counter, 0, history, none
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
                return SEARCH_CAPPED, passes, counter, 0, history, none
            tested[row] = True
            row_stage = stage[row]
            row_side, bound = side[row], target[row]
            trial_stage, trial_target = stage.copy(), target.copy()
            trial_stage[row], trial_target[row] = -1, 0.0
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
        return SEARCH_DONE, passes + extra, counter, 0, history, stranded
