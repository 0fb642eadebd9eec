"""Compiled kernels of the set-based recursion (:mod:`tpqp.solvers.recursive`).

A control step's recursion is many small operations (8 columns, a few to a few tens of rows,
about 30 passes of up to 5 levels): in numpy, the time goes into the calls between them, not
into the arithmetic. These kernels run whole loops in one compiled call: the pass over the
levels with its null-space updates (:func:`recurse_levels`), the sets test
(:func:`outside_sets`), the stages of the violated rows (:func:`violation_stages`), the
independence test (:func:`independent_rows`), the residuals (:func:`level_residuals`), the
multiplier test (:func:`wrong_signed_row`) and the scan of the tangent-cone rule
(:func:`tangent_cone_candidates`). They take and return arrays; the activation search built on
them is :mod:`tpqp.solvers.recursion_search`.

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
    "independent_rows",
    "level_residuals",
    "outside_sets",
    "recurse_levels",
    "row_facts",
    "tangent_cone_candidates",
    "violation_stages",
    "wrong_signed_row",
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
