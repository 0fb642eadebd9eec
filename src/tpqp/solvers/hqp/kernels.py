"""Compiled kernels of the HQP's closed form: the plain stages, a feasible point, a guess.

A stage's closed form is a few small SVDs and a few tens of small products (8 columns, up to
a few tens of rows): in numpy the time goes into the calls between them. These kernels run
whole procedures in one compiled call each and return arrays; the Python side keeps the
bookkeeping (counters, the warm-start memory, the QP fallbacks):

- :func:`plain_cascade`: the leading stages of a solve that need no active set (set levels
  met at ``dq``, equality levels whose least-squares step keeps the held rows, the least-norm
  stage without held rows), from the first level until the first stage of another kind;
- :func:`least_squares_step`: the least-squares step of an equality stage and the held rows
  it would leave (the first active-set guess when there are some);
- :func:`feasible_point`: a point inside every row of a set-based stage, by least-norm
  active-set guesses (:meth:`tpqp.solvers.hqp.shortcut.ClosedForm._feasible_point`);
- :func:`try_guess`: one active-set guess of a stage solved and KKT-checked
  (:meth:`tpqp.solvers.hqp.shortcut.ClosedForm._try_guess`); a stage's whole sequence of
  guesses is one call of :mod:`tpqp.solvers.hqp.guess_kernels`, which calls it;
- :func:`finish_stage`: the update after a stage of the Python cascade (the step, the held
  bounds widened, the rows fixed, the next null-space basis, the level's rows held), the
  Python statements of :meth:`tpqp.solvers.hqp.HQPSolver.solve` with their bits
  (``tests/test_hqp_fused_update.py``).

The SVDs are LAPACK's ``dgesdd`` through ``np.linalg.svd`` as in
:func:`tpqp.solvers.linalg.full_svd`. :func:`plain_cascade`, :func:`least_squares_step` and
:func:`feasible_point` take
numpy's own products (BLAS, on operands of the layouts numpy sees in the Python statement of
the same step; a vector goes in as a column, :func:`_times`): their answers are the bits of
those Python statements (``tests/test_hqp_plain_stages.py``). :func:`try_guess` writes its
products as loops. With ``NUMBA_DISABLE_JIT=1`` the very same source runs as Python, the
reference path (``tests/test_hqp_kernels.py`` compares the two). :func:`hold_rows` appends a
stage's rows to the held rows of the cascade in one pass, :func:`widen_bounds` and
:func:`widened_bounds` widen their bounds.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tpqp.jit import kernel
from tpqp.levels import FloatArray

__all__ = [
    "CERTIFIED",
    "FAILED",
    "LEAST_SQUARES",
    "NEXT_GUESS",
    "WARM",
    "feasible_point",
    "finish_stage",
    "hold_rows",
    "least_squares_step",
    "load",
    "plain_cascade",
    "release_rows",
    "try_guess",
    "widen_bounds",
    "widened_bounds",
]

CERTIFIED = 0  # the guess is a KKT point of the stage
NEXT_GUESS = 1  # not certified: the next guess (and maybe a cautious one) returned
FAILED = -1  # not solvable reliably, or it leads nowhere
WARM = 2  # (feasible_point, certify_stage) the previous solve's active set, certified again
LEAST_SQUARES = 3  # (certify_stage) an equality stage's least-squares step keeps the held rows
CONDITION_LIMIT = 1e6  # active rows whose singular values spread more than this: solve the QP
# what the null space of the rows fixed by a certified guess is, in stage coordinates
BASIS_NONE = 0  # no rows fixed by this solve (None)
BASIS_KNOWN = 1  # the returned coordinates
BASIS_UNDECIDED = 2  # (internal) a singular value near the cut: the caller's SVD decides

_Outcome = tuple[
    int,
    FloatArray,
    NDArray[np.bool_],
    NDArray[np.bool_],
    FloatArray,
    int,
    NDArray[np.int8],
    NDArray[np.int8],
    NDArray[np.int8],
    bool,
]


@kernel
def _all_finite(matrix: FloatArray) -> bool:
    for value in matrix.ravel():  # noqa: SIM110 (a loop: numba compiles no generators)
        if not np.isfinite(value):
            return False
    return True


@kernel
def _failed(
    y: FloatArray,
    held_binding: NDArray[np.bool_],
    own_binding: NDArray[np.bool_],
    coordinates: FloatArray,
    next_S: NDArray[np.int8],
    next_H: NDArray[np.int8],
    cautious_H: NDArray[np.int8],
) -> _Outcome:
    """The outcome of a guess that leads nowhere (:data:`FAILED`), with the arrays as they are."""
    return (
        FAILED,
        y,
        held_binding,
        own_binding,
        coordinates,
        BASIS_NONE,
        next_S,
        next_H,
        cautious_H,
        False,
    )


@kernel
def try_guess(
    eq_rows: FloatArray,
    eq_target: FloatArray,
    set_rows: FloatArray,
    set_value: FloatArray,
    set_lower: FloatArray,
    set_upper: FloatArray,
    held_rows: FloatArray,
    held_value: FloatArray,
    held_lower: FloatArray,
    held_upper: FloatArray,
    sign_S: NDArray[np.int8],
    sign_H: NDArray[np.int8],
    weight: float,
    tol: float,
    tol_dual: float,
    rank_tolerance: float,
    freeze_tolerance: float,
    norm_bound: float,
) -> _Outcome:
    """One guess (``sign_S``: own set rows pulled to a bound, ``sign_H``: held rows on a bound)
    of the stage ``min 0.5 ||E y - e||^2 + 0.5 sum dist(s + S y, [l, u])^2 + 0.5 w ||y||^2``
    subject to ``l_H <= h + H y <= u_H`` (:class:`~tpqp.solvers.hqp.shortcut.Certified`).

    Returns ``(code, y, held_binding, own_binding, coordinates, basis, next_S, next_H,
    cautious_H, cautious)``: ``code`` :data:`CERTIFIED` with the step, the frozen rows and the
    next null space in stage coordinates when ``basis`` is ``BASIS_KNOWN`` (``BASIS_NONE``:
    the caller finds it, or no row was fixed);
    :data:`NEXT_GUESS` with the next guess and, when ``cautious``, the one with only the worst
    violated held row added; or :data:`FAILED`.
    """
    r = eq_rows.shape[1]
    n_set, n_held = sign_S.size, sign_H.size
    y = np.zeros(r)
    held_binding = np.zeros(n_held, dtype=np.bool_)
    own_binding = np.zeros(n_set, dtype=np.bool_)
    coordinates = np.zeros((0, 0))
    next_S = sign_S.copy()
    next_H = sign_H.copy()
    cautious_H = sign_H.copy()
    # the least-squares rows: equality rows, then the pulled own rows on their bounds
    n_pulled = 0
    for i in range(n_set):
        if sign_S[i] != 0:
            n_pulled += 1
    pulled = np.empty(n_pulled, dtype=np.int64)
    j = 0
    for i in range(n_set):
        if sign_S[i] != 0:
            pulled[j] = i
            j += 1
    m_eq = eq_rows.shape[0]
    m = m_eq + n_pulled
    M = np.empty((m, r))
    t = np.empty(m)
    M[:m_eq] = eq_rows
    t[:m_eq] = eq_target
    for j in range(n_pulled):
        i = pulled[j]
        M[m_eq + j] = set_rows[i]
        bound = set_upper[i] if sign_S[i] > 0 else set_lower[i]
        t[m_eq + j] = bound - set_value[i]
    k = 0
    for i in range(n_held):
        if sign_H[i] != 0:
            k += 1
    if k > r:
        return _failed(y, held_binding, own_binding, coordinates, next_S, next_H, cautious_H)
    active = np.empty(k, dtype=np.int64)
    j = 0
    for i in range(n_held):
        if sign_H[i] != 0:
            active[j] = i
            j += 1
    # the active held rows on their bounds: y = particular + free u
    s_N = np.zeros(0)
    U_N = np.zeros((0, 0))
    Vt_N = np.zeros((0, 0))
    free_t = np.zeros((0, r))  # rows: directions that keep the active rows on their bounds
    particular = np.zeros(r)
    if k:
        N = np.empty((k, r))
        d = np.empty(k)
        for j in range(k):
            i = active[j]
            N[j] = held_rows[i]
            d[j] = (held_upper[i] if sign_H[i] > 0 else held_lower[i]) - held_value[i]
        if not _all_finite(N):
            return _failed(y, held_binding, own_binding, coordinates, next_S, next_H, cautious_H)
        U_N, s_N, Vt_N = np.linalg.svd(N, True)
        if not s_N[k - 1] > max(rank_tolerance, s_N[0] / CONDITION_LIMIT):
            return _failed(y, held_binding, own_binding, coordinates, next_S, next_H, cautious_H)
        free_t = np.ascontiguousarray(Vt_N[k:])
        scaled = np.empty(k)
        for i in range(k):
            total = 0.0
            for row in range(k):
                total += U_N[row, i] * d[row]
            scaled[i] = total / s_N[i]
        for c in range(r):
            total = 0.0
            for i in range(k):
                total += Vt_N[i, c] * scaled[i]
            particular[c] = total
        columns = r - k
        reduced = np.empty((m, columns))
        target = np.empty(m)
        for row in range(m):
            for col in range(columns):
                total = 0.0
                for c in range(r):
                    total += M[row, c] * free_t[col, c]
                reduced[row, col] = total
            total = 0.0
            for c in range(r):
                total += M[row, c] * particular[c]
            target[row] = t[row] - total
    else:
        columns = r
        reduced = M
        target = t
    # least squares of the reduced rows (truncated or damped SVD)
    u = np.zeros(columns)
    basis = BASIS_NONE
    inner_t = np.zeros((0, columns))  # rows: null space of the reduced rows
    if m and columns:
        if not _all_finite(reduced):
            return _failed(y, held_binding, own_binding, coordinates, next_S, next_H, cautious_H)
        U_R, s_R, Vt_R = np.linalg.svd(reduced, True)
        q = s_R.size
        rank = 0
        for i in range(q):
            if s_R[i] > rank_tolerance:
                rank += 1
        used = q if weight > 0.0 else rank
        gains = np.empty(used)
        for i in range(used):
            total = 0.0
            for row in range(m):
                total += U_R[row, i] * target[row]
            if weight > 0.0:
                gains[i] = (s_R[i] / (s_R[i] * s_R[i] + weight)) * total
            else:
                gains[i] = total / s_R[i]
        for col in range(columns):
            total = 0.0
            for i in range(used):
                total += Vt_R[i, col] * gains[i]
            u[col] = total
        inner_t = np.ascontiguousarray(Vt_R[rank:])
        basis = BASIS_KNOWN
        if k and rank and s_R[rank - 1] <= 2.0 * rank_tolerance * (1.0 + norm_bound / s_N[k - 1]):
            basis = BASIS_UNDECIDED  # a kept singular value near the cut
    if k:
        for c in range(r):
            total = 0.0
            for col in range(columns):
                total += free_t[col, c] * u[col]
            y[c] = particular[c] + total
    else:
        y[:] = u
    if not _all_finite(y):
        return _failed(y, held_binding, own_binding, coordinates, next_S, next_H, cautious_H)
    # stationarity: the reduced gradient vanishes; the active rows' multipliers from it
    stationary = True
    multipliers = np.zeros(k)
    if k or n_pulled:
        residual = np.empty(m)
        for row in range(m):
            total = 0.0
            for c in range(r):
                total += M[row, c] * y[c]
            residual[row] = total - t[row]
        gradient = np.empty(r)
        for c in range(r):
            total = 0.0
            for row in range(m):
                total += M[row, c] * residual[row]
            gradient[c] = total + weight * y[c]
        if k:
            for col in range(columns):
                total = 0.0
                for c in range(r):
                    total += free_t[col, c] * gradient[c]
                if not abs(total) <= tol_dual:
                    stationary = False
            scaled = np.empty(k)
            for i in range(k):
                total = 0.0
                for c in range(r):
                    total += Vt_N[i, c] * gradient[c]
                scaled[i] = total / s_N[i]
            for row in range(k):
                total = 0.0
                for i in range(k):
                    total += U_N[row, i] * scaled[i]
                multipliers[row] = -total
        else:
            for c in range(r):
                if not abs(gradient[c]) <= tol_dual:
                    stationary = False
    # primal feasibility of the held rows, multiplier signs, own rows on their pieces
    below_H = np.empty(n_held)
    above_H = np.empty(n_held)
    feasible = True
    for i in range(n_held):
        total = 0.0
        for c in range(r):
            total += held_rows[i, c] * y[c]
        value = held_value[i] + total
        below_H[i] = held_lower[i] - value
        above_H[i] = value - held_upper[i]
        if not (below_H[i] <= tol and above_H[i] <= tol):
            feasible = False
    wrong_sign = np.zeros(k, dtype=np.bool_)
    any_wrong = False
    for j in range(k):
        if sign_H[active[j]] > 0:
            wrong_sign[j] = multipliers[j] < -tol_dual
        else:
            wrong_sign[j] = multipliers[j] > tol_dual
        any_wrong = any_wrong or wrong_sign[j]
    from_lower = np.empty(n_set)
    from_upper = np.empty(n_set)
    bad_S = np.zeros(n_set, dtype=np.bool_)
    any_bad = False
    for i in range(n_set):
        total = 0.0
        for c in range(r):
            total += set_rows[i, c] * y[c]
        value = set_value[i] + total
        from_lower[i] = value - set_lower[i]
        from_upper[i] = value - set_upper[i]
        if sign_S[i] == 0:
            bad_S[i] = from_lower[i] < -tol or from_upper[i] > tol
        elif sign_S[i] < 0:
            bad_S[i] = from_lower[i] > tol
        else:
            bad_S[i] = from_upper[i] < -tol
        any_bad = any_bad or bad_S[i]
    if stationary and feasible and not any_wrong and not any_bad:
        all_fixed = True
        for j in range(k):
            frozen = abs(multipliers[j]) > freeze_tolerance
            held_binding[active[j]] = frozen
            all_fixed = all_fixed and frozen
        for j in range(n_pulled):
            i = pulled[j]
            violation = from_upper[i] if sign_S[i] > 0 else from_lower[i]
            frozen = abs(violation) > freeze_tolerance
            own_binding[i] = frozen
            all_fixed = all_fixed and frozen
        kind = BASIS_NONE
        if all_fixed and basis != BASIS_UNDECIDED:
            # the rows fixed for the stages below are exactly those of this solve: their null
            # space is free @ null(reduced), from the SVDs above
            if basis == BASIS_NONE:
                if k:
                    coordinates = np.ascontiguousarray(free_t.T)
                    kind = BASIS_KNOWN
            elif k:
                width = inner_t.shape[0]
                coordinates = np.empty((r, width))
                for c in range(r):
                    for col in range(width):
                        total = 0.0
                        for i in range(columns):
                            total += free_t[i, c] * inner_t[col, i]
                        coordinates[c, col] = total
                kind = BASIS_KNOWN
            else:
                coordinates = np.ascontiguousarray(inner_t.T)
                kind = BASIS_KNOWN
        return (
            CERTIFIED,
            y,
            held_binding,
            own_binding,
            coordinates,
            kind,
            next_S,
            next_H,
            cautious_H,
            False,
        )
    # the next guess: wrong-signed rows leave, violated held rows enter, own rows re-classified
    for j in range(k):
        if wrong_sign[j]:
            next_H[active[j]] = 0
    cautious = False
    if n_held:
        entering = 0
        worst = -1
        for i in range(n_held):
            violated = max(below_H[i], above_H[i])
            if violated > tol:
                entering += 1
                if worst < 0 or violated > max(below_H[worst], above_H[worst]):
                    worst = i
        if entering > 1:
            # in case adding every violated row overshoots: only the worst one
            cautious_H[:] = next_H
            cautious_H[worst] = -1 if below_H[worst] > tol else 1
            cautious = True
        for i in range(n_held):
            if below_H[i] > tol:
                next_H[i] = -1
            if above_H[i] > tol:
                next_H[i] = 1
    if any_bad:
        for i in range(n_set):
            if bad_S[i]:
                if from_lower[i] < 0.0:
                    next_S[i] = -1
                elif from_upper[i] > 0.0:
                    next_S[i] = 1
                else:
                    next_S[i] = 0
    same_H = True
    for i in range(n_held):
        if next_H[i] != sign_H[i]:
            same_H = False
    if same_H and not any_bad:
        return _failed(y, held_binding, own_binding, coordinates, next_S, next_H, cautious_H)
    return (
        NEXT_GUESS,
        y,
        held_binding,
        own_binding,
        coordinates,
        BASIS_NONE,
        next_S,
        next_H,
        cautious_H,
        cautious,
    )


@kernel
def _times(matrix: FloatArray, vector: FloatArray) -> FloatArray:
    """``matrix @ vector`` as numpy computes it (BLAS, the same bits: the vector as a column)."""
    return (matrix @ vector.reshape((vector.size, 1))).ravel()


@kernel
def _rows(A: FloatArray, index: NDArray[np.int64], count: int) -> FloatArray:
    """Rows ``index[:count]`` of ``A``, a C-contiguous copy (numpy's ``A[mask]``)."""
    rows = np.empty((count, A.shape[1]))
    for j in range(count):
        rows[j] = A[index[j]]
    return rows


@kernel
def _entries(values: FloatArray, index: NDArray[np.int64], count: int) -> FloatArray:
    entries = np.empty(count)
    for j in range(count):
        entries[j] = values[index[j]]
    return entries


@kernel
def _svd_step(
    U: FloatArray,
    singular: FloatArray,
    Vt: FloatArray,
    target: FloatArray,
    r: int,
    weight: float,
    rank_tolerance: float,
) -> tuple[int, FloatArray]:
    """The rank of an SVD ``U diag(singular) Vt`` (singular values above ``rank_tolerance``)
    and its least-squares step towards ``target`` in ``r`` columns: damped by ``weight`` over
    every singular value when ``weight > 0``, else the pseudo-inverse over the rank."""
    k = singular.size
    rank = 0
    for i in range(k):
        if singular[i] > rank_tolerance:
            rank += 1
    used = k if weight > 0.0 else rank
    step = np.zeros(r)
    if used:
        along = _times(np.ascontiguousarray(U[:, :used].T), target)
        if weight > 0.0:
            along = (singular / (singular * singular + weight)) * along
        else:
            along = along / singular[:rank]
        step = _times(np.ascontiguousarray(Vt[:used].T), along)
    return rank, step


@kernel
def plain_cascade(
    A: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    equality: NDArray[np.bool_],
    norms: FloatArray,
    bounds: NDArray[np.int64],
    held_rows: FloatArray,
    held_bounds: FloatArray,
    weight: float,
    rank_tolerance: float,
    tol: float,
    margin: float,
    budget: int,
    least_norm: bool,
) -> tuple[FloatArray, FloatArray, int, int, int, bool]:
    """The first stages of the cascade that need no active set, in one call.

    Level ``i`` is the rows ``bounds[i]:bounds[i + 1]`` of the stacked ``A``, ``lower``,
    ``upper``, ``equality`` (``norms``: the norm of each row). From the first level on, a stage
    is solved here while it is one of the two one-solve closed forms of
    :meth:`tpqp.solvers.hqp.shortcut.ClosedForm.level`: a set-based level whose rows hold at
    ``dq`` (``y = 0``), or an equality level whose least-squares step (truncated or damped SVD)
    keeps every held row within its widened bounds. The held rows (``held_rows``, and
    ``held_bounds``: the lower and upper bound and the stage of each row) are kept as
    :class:`~tpqp.solvers.hqp.stage.HeldRows` keeps them; with ``least_norm`` and no held row
    the least-norm stage's closed form ends the cascade. The first stage of any other kind (or
    with the ``budget`` spent) is left to the Python cascade, which goes on from there.

    The products are numpy's own (BLAS on operands of the same layouts, the SVD LAPACK's
    ``dgesdd`` as :func:`tpqp.solvers.linalg.full_svd` calls it): the same bits as the Python
    cascade.

    Returns ``(dq, basis, held, level, stages, finished)``: the point and the null-space basis
    after the stages solved here, the number of held rows, the index of the first level not
    solved (the number of levels when all were), the stages solved (one iteration each) and
    whether the least-norm stage was too (nothing is left to the Python cascade).
    """
    n = A.shape[1]
    dq = np.zeros(n)
    basis = np.eye(n)
    count = 0
    stages = 0
    levels = bounds.shape[0] - 1
    eq_index = np.empty(A.shape[0], dtype=np.int64)
    set_index = np.empty(A.shape[0], dtype=np.int64)
    for level in range(levels):
        start, stop = bounds[level], bounds[level + 1]
        if stop == start:
            continue
        n_eq = 0
        n_set = 0
        for i in range(start, stop):
            if equality[i]:
                eq_index[n_eq] = i
                n_eq += 1
            elif np.isfinite(lower[i]) or np.isfinite(upper[i]):
                set_index[n_set] = i
                n_set += 1
        A_set = _rows(A, set_index, n_set)
        r = basis.shape[1]
        if r:
            if budget <= 0 or (n_eq == 0) == (n_set == 0):
                return dq, basis, count, level, stages, False
            if n_set:
                # a set-based level: y = 0 when every row holds at dq
                value = _times(A_set, dq)
                for j in range(n_set):
                    i = set_index[j]
                    if not (value[j] >= lower[i] and value[j] <= upper[i]):
                        return dq, basis, count, level, stages, False
                step = np.zeros(r)
                following = basis
            else:
                # an equality level: its least-squares step, if it keeps the held rows
                A_eq = _rows(A, eq_index, n_eq)
                projected = A_eq @ basis
                target = _entries(lower, eq_index, n_eq) - _times(A_eq, dq)
                if not _all_finite(projected):
                    return dq, basis, count, level, stages, False
                U, singular, Vt = np.linalg.svd(projected, True)
                rank, step = _svd_step(U, singular, Vt, target, r, weight, rank_tolerance)
                if not _all_finite(step):
                    return dq, basis, count, level, stages, False
                if count:
                    C_held = np.ascontiguousarray(held_rows[:count])
                    value = _times(C_held, dq) + _times(C_held @ basis, step)
                    for j in range(count):
                        widening = margin * (float(level) - held_bounds[2, j])
                        below = (held_bounds[0, j] - widening) - value[j]
                        above = value[j] - (held_bounds[1, j] + widening)
                        if below > tol or above > tol:
                            return dq, basis, count, level, stages, False
                following = basis @ np.ascontiguousarray(Vt[rank:].T)
            dq = dq + _times(basis, step)
            basis = following
            stages += 1
            budget -= 1
            if count:  # the held bounds widened to contain dq
                value = _times(np.ascontiguousarray(held_rows[:count]), dq)
                for j in range(count):
                    held_bounds[0, j] = np.minimum(held_bounds[0, j], value[j])
                    held_bounds[1, j] = np.maximum(held_bounds[1, j], value[j])
        if n_set:  # the level's set rows held, normalised (zero rows dropped)
            reached = _times(A_set, dq)
            for j in range(n_set):
                i = set_index[j]
                norm = norms[i]
                if not norm > 0.0:
                    continue
                for c in range(n):
                    held_rows[count, c] = A[i, c] / norm
                held_bounds[0, count] = np.minimum(lower[i], reached[j]) / norm
                held_bounds[1, count] = np.maximum(upper[i], reached[j]) / norm
                held_bounds[2, count] = float(level)
                count += 1
    finished = not (least_norm and basis.shape[1])
    if not finished and count == 0:
        # the least-norm stage without held rows: dq less its component in range(basis)
        dq = dq - _times(basis, _times(basis.T, dq))
        finished = True
    return dq, basis, count, levels, stages, finished


@kernel
def least_squares_step(
    eq_rows: FloatArray,
    eq_target: FloatArray,
    held_rows: FloatArray,
    held_value: FloatArray,
    held_lower: FloatArray,
    held_upper: FloatArray,
    weight: float,
    rank_tolerance: float,
    tol: float,
) -> tuple[int, FloatArray, FloatArray, NDArray[np.int8]]:
    """The least-squares step of an equality stage (truncated or damped SVD of ``eq_rows``,
    at least one row) and whether it keeps the held rows (the first closed form of
    :meth:`tpqp.solvers.hqp.shortcut.ClosedForm.level`, the same products).

    Returns ``(code, step, null, sign_H)``: ``code`` :data:`CERTIFIED` when every held row is
    within its bounds at ``step`` (``null``: the null space of ``eq_rows`` in stage
    coordinates, C-contiguous), :data:`NEXT_GUESS` when some are not (``sign_H``: those rows
    on the bound they violate, the first active-set guess), :data:`FAILED` when the SVD fails
    or the step is not finite.
    """
    r = eq_rows.shape[1]
    n_held = held_value.size
    sign_H = np.zeros(n_held, dtype=np.int8)
    empty = np.zeros((r, 0))
    if not _all_finite(eq_rows):
        return FAILED, np.zeros(r), empty, sign_H
    try:
        U, singular, Vt = np.linalg.svd(eq_rows, True)
    except Exception:  # an SVD that did not converge  # noqa: BLE001
        return FAILED, np.zeros(r), empty, sign_H
    rank, step = _svd_step(U, singular, Vt, eq_target, r, weight, rank_tolerance)
    if not _all_finite(step):
        return FAILED, step, empty, sign_H
    code = CERTIFIED
    if n_held:
        value = held_value + _times(held_rows, step)
        below = held_lower - value
        above = value - held_upper
        if _largest_violation(value, held_lower, held_upper) > tol:
            code = NEXT_GUESS
            for i in range(n_held):
                if below[i] > tol:
                    sign_H[i] = -1
                if above[i] > tol:
                    sign_H[i] = 1
    return code, step, np.ascontiguousarray(Vt[rank:].T), sign_H


@kernel
def _on_bounds(
    rows: FloatArray,
    value: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    sign: NDArray[np.int8],
    rank_tolerance: float,
    tol: float,
) -> tuple[int, FloatArray, FloatArray, int, int]:
    """Least-norm ``y`` with the rows that ``sign`` picks on their bounds (the other rows
    free): ``(code, y, multipliers, worst, active)``, ``code`` :data:`FAILED` when ``y`` is
    not finite (or the rows are not), else :data:`CERTIFIED`; ``worst`` the most violated
    active row when they cannot all be on their bounds (else -1), ``active`` their number
    (:meth:`tpqp.solvers.hqp.shortcut.ClosedForm._on_bounds`, the same products)."""
    r = rows.shape[1]
    count = 0
    for i in range(sign.size):
        if sign[i] != 0:
            count += 1
    if not count:
        return CERTIFIED, np.zeros(r), np.zeros(0), -1, 0
    active = np.empty(count, dtype=np.int64)
    j = 0
    for i in range(sign.size):
        if sign[i] != 0:
            active[j] = i
            j += 1
    N = _rows(rows, active, count)
    d = np.empty(count)
    for j in range(count):
        i = active[j]
        d[j] = (upper[i] if sign[i] > 0 else lower[i]) - value[i]
    if not _all_finite(N):
        return FAILED, np.zeros(r), np.zeros(0), -1, count
    try:
        U, singular, Vt = np.linalg.svd(N, True)
    except Exception:  # an SVD that did not converge  # noqa: BLE001
        return FAILED, np.zeros(r), np.zeros(0), -1, count
    cut = max(rank_tolerance, singular[0] / CONDITION_LIMIT)
    rank = 0
    for i in range(singular.size):
        if singular[i] > cut:
            rank += 1
    if rank:
        along = _times(np.ascontiguousarray(U[:, :rank].T), d) / singular[:rank]
        y = _times(np.ascontiguousarray(Vt[:rank].T), along)
    else:
        y = np.zeros(r)
    if not _all_finite(y):
        return FAILED, y, np.zeros(0), -1, count
    residual = _times(N, y) - d
    largest = np.abs(residual).max()
    if largest > tol:
        worst = 0
        for j in range(count):  # numpy's argmax: the first largest
            if abs(d[j]) > abs(d[worst]):
                worst = j
        return CERTIFIED, y, np.zeros(0), active[worst], count
    if rank:
        inner = _times(np.asfortranarray(Vt[:rank]), y) / singular[:rank]
        multipliers = -_times(np.asfortranarray(U[:, :rank]), inner)
    else:
        multipliers = -np.zeros(count)
    return CERTIFIED, y, multipliers, -1, count


@kernel
def feasible_point(
    rows: FloatArray,
    value: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    n_held: int,
    warm: NDArray[np.int8],
    rank_tolerance: float,
    tol: float,
    tol_dual: float,
    max_tries: int,
) -> tuple[int, FloatArray, NDArray[np.int8], int, int]:
    """A step ``y`` with ``lower <= value + rows y <= upper`` (every row), by active-set
    guesses on ``min ||y||^2`` over that polytope (the loop of
    :meth:`tpqp.solvers.hqp.shortcut.ClosedForm._feasible_point`, which keeps the counters
    and the memory): the rows violated at ``y = 0`` first (own rows, from ``n_held`` on), on
    their violated bound; rows whose multiplier has the wrong sign leave, violated rows enter
    (one at a time once a guess could not put all its rows on their bounds), at most
    ``max_tries`` solves. ``warm`` (the signs the previous solve found, or empty) is tried
    first, taken only as a KKT point of ``min ||y||^2``.

    Returns ``(code, y, sign, tries, active)``: ``code`` :data:`WARM` when the warm signs gave
    the point,
    :data:`CERTIFIED` when a guess did, else :data:`FAILED`; ``sign`` the rows on their bounds
    there, ``tries`` the solves of the cold guesses, ``active`` the rows on a bound.
    """
    m = value.size
    sign = np.zeros(m, dtype=np.int8)
    for i in range(n_held, m):
        if value[i] < lower[i]:
            sign[i] = -1
        if value[i] > upper[i]:
            sign[i] = 1
    if warm.size == m:
        same = True
        for i in range(m):
            if warm[i] != sign[i]:
                same = False
        if not same:
            code, y, multipliers, worst, count = _on_bounds(
                rows, value, lower, upper, warm, rank_tolerance, tol
            )
            if code == CERTIFIED and worst < 0:
                reached = value + _times(rows, y)
                right_signs = True
                j = 0
                for i in range(m):
                    if warm[i] != 0:
                        wrong = (
                            multipliers[j] < -tol_dual if warm[i] > 0 else multipliers[j] > tol_dual
                        )
                        right_signs = right_signs and not wrong
                        j += 1
                if right_signs and _largest_violation(reached, lower, upper) <= tol:
                    return WARM, y, warm.copy(), 0, count
    tries = 0
    cautious = False
    while tries < max_tries:
        tries += 1
        code, y, multipliers, worst, count = _on_bounds(
            rows, value, lower, upper, sign, rank_tolerance, tol
        )
        if code == FAILED:
            break
        if worst >= 0:
            # the guessed rows cannot all be on their bounds: grow the guess from its most
            # violated row instead, one row at a time
            if cautious:
                break
            cautious = True
            for i in range(m):
                if i != worst:
                    sign[i] = 0
            continue
        reached = value + _times(rows, y)
        if _largest_violation(reached, lower, upper) <= tol:
            return CERTIFIED, y, sign, tries, count
        following = sign.copy()
        j = 0
        for i in range(m):
            if sign[i] != 0:
                wrong = multipliers[j] < -tol_dual if sign[i] > 0 else multipliers[j] > tol_dual
                if wrong:
                    following[i] = 0
                j += 1
        if cautious:
            entering = 0
            largest = -np.inf
            for i in range(m):  # numpy's argmax of max(below, above): the first largest
                below = lower[i] - reached[i]
                above = reached[i] - upper[i]
                violated = np.maximum(below, above)
                if violated > largest or i == 0:
                    largest = violated
                    entering = i
            below = lower[entering] - reached[entering]
            above = reached[entering] - upper[entering]
            following[entering] = -1 if below > above else 1
        else:
            for i in range(m):
                if lower[i] - reached[i] > tol:
                    following[i] = -1
                if reached[i] - upper[i] > tol:
                    following[i] = 1
        same = True
        for i in range(m):
            if following[i] != sign[i]:
                same = False
        if same:
            break
        sign = following
    return FAILED, np.zeros(rows.shape[1]), sign, tries, 0


@kernel
def _largest_violation(reached: FloatArray, lower: FloatArray, upper: FloatArray) -> float:
    """``max(float((lower - reached).max()), float((reached - upper).max()))``."""
    below = (lower - reached).max()
    above = (reached - upper).max()
    return above if above > below else below


@kernel
def hold_rows(
    rows: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    stages: FloatArray,
    start: int,
    A: FloatArray,
    A_lower: FloatArray,
    A_upper: FloatArray,
    reached: FloatArray,
    norms: FloatArray,
    stage: float,
) -> int:
    """Append the rows of ``A`` with a norm > 0 to the held rows from row ``start`` on, as
    :meth:`tpqp.solvers.hqp.stage.HeldRows.keep` states them: ``A_i / |A_i|`` with bounds
    ``min(l_i, a_i) / |A_i|`` and ``max(u_i, a_i) / |A_i|`` (the same operations per entry as
    the numpy expressions); returns the new number of held rows."""
    count = start
    for i in range(A.shape[0]):
        norm = norms[i]
        if not norm > 0.0:
            continue  # a zero row cannot change: dropped
        for j in range(A.shape[1]):
            rows[count, j] = A[i, j] / norm
        lower[count] = np.minimum(A_lower[i], reached[i]) / norm
        upper[count] = np.maximum(A_upper[i], reached[i]) / norm
        stages[count] = stage
        count += 1
    return count


@kernel
def release_rows(
    rows: FloatArray, bounds: FloatArray, count: int, mask: NDArray[np.bool_]
) -> tuple[FloatArray, int]:
    """Drop the first ``count`` held rows that ``mask`` picks, in place (the others moved up
    in order, with their bounds and stages: the columns of ``bounds``); returns the dropped
    rows (a C-contiguous copy, ``rows[:count][mask]``) and the number of rows kept
    (:meth:`tpqp.solvers.hqp.stage.HeldRows.release`)."""
    dropped = 0
    for i in range(count):
        if mask[i]:
            dropped += 1
    released = np.empty((dropped, rows.shape[1]))
    j = 0
    kept = 0
    for i in range(count):
        if mask[i]:
            released[j] = rows[i]
            j += 1
            continue
        if kept != i:
            rows[kept] = rows[i]
            for side in range(bounds.shape[0]):
                bounds[side, kept] = bounds[side, i]
        kept += 1
    return released, kept


@kernel
def widen_bounds(lower: FloatArray, upper: FloatArray, value: FloatArray) -> None:
    """Widen the first ``value.size`` held bounds in place so that they contain ``value``:
    ``lower = min(lower, value)``, ``upper = max(upper, value)`` (numpy's minimum and maximum
    per entry, :meth:`tpqp.solvers.hqp.stage.HeldRows.include`)."""
    for i in range(value.shape[0]):
        lower[i] = np.minimum(lower[i], value[i])
        upper[i] = np.maximum(upper[i], value[i])


@kernel
def widened_bounds(
    lower: FloatArray,
    upper: FloatArray,
    stages: FloatArray,
    count: int,
    stage: float,
    margin: float,
) -> tuple[FloatArray, FloatArray]:
    """The first ``count`` held bounds widened for ``stage`` by ``margin * (stage - j)``, ``j``
    the stage each row came from (:meth:`tpqp.solvers.hqp.stage.HeldRows.stacked`)."""
    widened_lower = np.empty(count)
    widened_upper = np.empty(count)
    for i in range(count):
        widening = margin * (stage - stages[i])
        widened_lower[i] = lower[i] - widening
        widened_upper[i] = upper[i] + widening
    return widened_lower, widened_upper


@kernel
def finish_stage(
    A: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    equality: NDArray[np.bool_],
    norms: FloatArray,
    start: int,
    stop: int,
    level: float,
    dq: FloatArray,
    basis: FloatArray,
    y: FloatArray,
    next_basis: FloatArray,
    basis_known: bool,
    held_mask: NDArray[np.bool_],
    own_mask: NDArray[np.bool_],
    held_rows: FloatArray,
    held_bounds: FloatArray,
    count: int,
    rank_tolerance: float,
) -> tuple[FloatArray, FloatArray, int]:
    """What the cascade does after a stage of level ``level`` (rows ``start:stop`` of the
    stacked ``A``, ``lower``, ``upper``, ``equality``, ``norms`` as
    :func:`plain_cascade` takes them), in one call.

    With null-space columns left (``basis``), the step ``y`` is taken (``dq + basis y``), the
    held bounds are widened to contain the new point, the held rows that ``held_mask`` picks
    are released, and the level's equality rows, those released rows and its own set rows that
    ``own_mask`` picks are fixed: the next basis is ``next_basis`` when ``basis_known`` (the
    closed form's), else the null space of those rows over ``basis`` (an empty mask picks
    none). The level's remaining set rows are then held. The operations and products are those
    of the Python statements of :meth:`tpqp.solvers.hqp.HQPSolver.solve`,
    :meth:`~tpqp.solvers.hqp.stage.HeldRows.include`, ``release``, ``keep`` and
    :func:`tpqp.solvers.linalg.null_space_update` (numpy's BLAS on operands of the same
    layouts, LAPACK's ``dgesdd``): the same bits.

    Returns ``(dq, basis, count)``, ``count`` the new number of held rows.
    """
    n = A.shape[1]
    n_eq = 0
    n_set = 0
    eq_index = np.empty(stop - start, dtype=np.int64)
    set_index = np.empty(stop - start, dtype=np.int64)
    for i in range(start, stop):
        if equality[i]:
            eq_index[n_eq] = i
            n_eq += 1
        elif np.isfinite(lower[i]) or np.isfinite(upper[i]):
            set_index[n_set] = i
            n_set += 1
    if basis.shape[1]:
        dq = dq + _times(basis, y)
        if count:  # the held bounds widened to contain dq
            value = _times(np.ascontiguousarray(held_rows[:count]), dq)
            for j in range(count):
                held_bounds[0, j] = np.minimum(held_bounds[0, j], value[j])
                held_bounds[1, j] = np.maximum(held_bounds[1, j], value[j])
        released = np.zeros((0, n))
        if held_mask.size and np.count_nonzero(held_mask):
            released, count = release_rows(held_rows, held_bounds, count, held_mask)
        n_own = 0
        if own_mask.size:
            for j in range(n_set):
                if own_mask[j]:
                    n_own += 1
        n_fixed = n_eq + released.shape[0] + n_own
        if basis_known:
            basis = next_basis
        elif n_fixed:
            fixed = np.empty((n_fixed, n))
            row = 0
            for j in range(n_eq):
                fixed[row] = A[eq_index[j]]
                row += 1
            for j in range(released.shape[0]):
                fixed[row] = released[j]
                row += 1
            for j in range(n_set):
                if n_own and own_mask[j]:
                    fixed[row] = A[set_index[j]]
                    row += 1
            _, singular, Vt = np.linalg.svd(fixed @ basis, True)
            rank = singular.size
            while rank and singular[rank - 1] <= rank_tolerance:
                rank -= 1
            basis = basis @ np.ascontiguousarray(Vt[rank:].T)
        if n_own:  # the rows fixed leave the set rows
            kept = 0
            for j in range(n_set):
                if not own_mask[j]:
                    set_index[kept] = set_index[j]
                    kept += 1
            n_set = kept
    if n_set:  # the level's set rows held, normalised (zero rows dropped)
        reached = _times(_rows(A, set_index, n_set), dq)
        for j in range(n_set):
            i = set_index[j]
            norm = norms[i]
            if not norm > 0.0:
                continue
            for c in range(n):
                held_rows[count, c] = A[i, c] / norm
            held_bounds[0, count] = np.minimum(lower[i], reached[j]) / norm
            held_bounds[1, count] = np.maximum(upper[i], reached[j]) / norm
            held_bounds[2, count] = level
            count += 1
    return dq, basis, count


_loaded = [False]


def load() -> None:
    """Compile (or load from the cache) the kernels the closed form calls now, once per
    process: a solver's first closed-form stage then costs what the others cost, not the load
    of the kernels (about 0.5 s, more on a first compile)."""
    if _loaded[0]:
        return
    rows = np.zeros((0, 1))
    empty = np.zeros(0)
    signs = np.zeros(0, dtype=np.int8)
    try_guess(
        np.ones((1, 1)), np.ones(1), rows, empty, empty, empty, rows, empty, empty, empty,
        signs, signs, 0.0, 1e-10, 1e-10, 1e-9, 1e-7, 0.0,
    )  # fmt: skip
    # a stage's rows as a level holds them (read-only) and as a selection of them (fresh)
    for read_only in (True, False):
        A, bound = np.ones((1, 1)), np.zeros(1)
        A.setflags(write=not read_only)
        bound.setflags(write=not read_only)
        held, values = np.empty((1, 1)), np.empty(1)
        hold_rows(held, values, values, values, 0, A, bound, bound, np.zeros(1), np.ones(1), 0.0)
    A, bounds = np.ones((1, 1)), np.zeros(1)
    plain_cascade(
        A, bounds, bounds, np.ones(1, dtype=np.bool_), np.ones(1), np.array([0, 1]),
        np.empty((1, 1)), np.empty((3, 1)), 0.0, 1e-9, 1e-10, 0.0, 1, True,
    )  # fmt: skip
    least_squares_step(A, np.ones(1), A, np.ones(1), bounds, np.ones(1), 0.0, 1e-9, 1e-10)
    least_squares_step(A, np.ones(1), rows, empty, empty, empty, 0.0, 1e-9, 1e-10)
    signs = np.zeros(1, dtype=np.int8)
    feasible_point(A, np.ones(1), bounds, np.ones(1), 0, signs, 1e-9, 1e-10, 1e-10, 6)
    feasible_point(A, np.ones(1), bounds, np.ones(1), 0, signs[:0], 1e-9, 1e-10, 1e-10, 6)
    values = np.zeros(1)
    release_rows(np.ones((2, 1)), np.zeros((3, 2)), 2, np.array([True, False]))
    widen_bounds(values, values, values)
    widened_bounds(values, values, values, 1, 0.0, 0.0)
    mask = np.zeros(1, dtype=np.bool_)
    finish_stage(
        A, bounds, bounds, mask, np.ones(1), 0, 1, 0.0, np.zeros(1), np.eye(1), np.zeros(1),
        np.eye(1), False, mask, mask, np.empty((1, 1)), np.empty((3, 1)), 0, 1e-9,
    )  # fmt: skip
    _loaded[0] = True
