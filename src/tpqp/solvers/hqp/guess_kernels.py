"""Compiled kernels of the HQP's closed form: a stage's whole sequence of active-set guesses.

:func:`certify_stage` runs the guesses of one stage as
:meth:`tpqp.solvers.hqp.shortcut.ClosedForm.certify` runs them in Python (that loop stays as
the reference): the warm guess of the previous solve and one step on from it, an equality
stage's least-squares step, the cold guesses, each solved and KKT-checked by
:func:`tpqp.solvers.hqp.kernels.try_guess`. :func:`level_guesses` builds a level's stage in
null-space coordinates first (the products of
:meth:`~tpqp.solvers.hqp.shortcut.ClosedForm.problem`, numpy's own on C-contiguous operands,
and the norm bound by numpy's pairwise sum, :func:`sum_of_squares`), so a closed-form stage is
one call. The counters and the warm-start memory (keys and layouts) stay in Python; the
kernels return the certified active set to remember. Same bits as the Python loop, compiled
or with ``NUMBA_DISABLE_JIT=1`` (``tests/test_hqp_compiled_guesses.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tpqp.jit import kernel
from tpqp.levels import FloatArray
from tpqp.solvers.hqp.kernels import (
    BASIS_KNOWN,
    BASIS_NONE,
    CERTIFIED,
    FAILED,
    LEAST_SQUARES,
    NEXT_GUESS,
    WARM,
    _failed,
    _Outcome,
    _times,
    least_squares_step,
    try_guess,
    widened_bounds,
)

__all__ = ["StageOutcome", "certify_stage", "level_guesses", "load", "sum_of_squares"]

# a stage's outcome: (code, y, binding, signs, coordinates, kind, tries, iterations, parts)
StageOutcome = tuple[
    int, FloatArray, NDArray[np.bool_], NDArray[np.int8], FloatArray, int, int, int, int
]


@kernel
def _count(signs: NDArray[np.int8]) -> int:
    """``np.count_nonzero(signs)``."""
    count = 0
    for value in signs:
        if value != 0:
            count += 1
    return count


@kernel
def _same_signs(
    first_S: NDArray[np.int8],
    first_H: NDArray[np.int8],
    second_S: NDArray[np.int8],
    second_H: NDArray[np.int8],
) -> bool:
    """Both guesses put the same rows on the same bounds (``_same_guess`` of the shortcut)."""
    if first_S.size != second_S.size or first_H.size != second_H.size:
        return False
    for i in range(first_S.size):
        if first_S[i] != second_S[i]:
            return False
    for i in range(first_H.size):  # noqa: SIM110 (a loop: numba compiles no generators)
        if first_H[i] != second_H[i]:
            return False
    return True


@kernel
def _guess(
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
    """:func:`try_guess`, :data:`FAILED` when an SVD does not converge (``_try_guess`` of the
    shortcut catches ``LinAlgError`` so)."""
    try:
        return try_guess(
            eq_rows, eq_target, set_rows, set_value, set_lower, set_upper,
            held_rows, held_value, held_lower, held_upper, sign_S, sign_H,
            weight, tol, tol_dual, rank_tolerance, freeze_tolerance, norm_bound,
        )  # fmt: skip
    except Exception:  # an SVD that did not converge  # noqa: BLE001
        empty = np.zeros(0, dtype=np.int8)
        return _failed(
            np.zeros(0),
            np.zeros(0, dtype=np.bool_),
            np.zeros(0, dtype=np.bool_),
            np.zeros((0, 0)),
            empty,
            empty,
            empty,
        )


@kernel
def certify_stage(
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
    start_S: NDArray[np.int8],
    start_H: NDArray[np.int8],
    has_start: bool,
    warm_S: NDArray[np.int8],
    warm_H: NDArray[np.int8],
    has_warm: bool,
    equality: bool,
    allowance: int,
    max_guesses: int,
    warm_steps: int,
    weight: float,
    tol: float,
    tol_dual: float,
    rank_tolerance: float,
    freeze_tolerance: float,
    norm_bound: float,
) -> StageOutcome:
    """The closed-form guesses of one stage in one call: the procedure of
    :meth:`tpqp.solvers.hqp.shortcut.ClosedForm.certify` (``equality``: of the equality stage
    of :meth:`~tpqp.solvers.hqp.shortcut.ClosedForm.level`, its warm guess when it has held
    rows on a bound, then the least-squares step, then the guesses), each guess by
    :func:`try_guess` as the shortcut's Python loop calls it.

    ``start_S``, ``start_H`` (``has_start``): the first cold guess, else the unconstrained one;
    ``warm_S``, ``warm_H`` (``has_warm``): the active set the previous solve certified for the
    stage, tried first as a free extra solve of at most ``warm_steps`` guesses, taken when
    strictly complementary; ``allowance``: linear solves left in the solve (cold guesses only
    while it exceeds the solves spent), at most ``max_guesses`` cold guesses.

    Returns ``(code, y, binding, signs, coordinates, kind, tries, iterations, parts)``:
    ``code`` :data:`CERTIFIED` (a cold guess), :data:`WARM` (the warm guess),
    :data:`LEAST_SQUARES` (the least-squares step keeps the held rows: ``coordinates`` the null
    space of ``eq_rows``) or :data:`FAILED`; ``binding`` the frozen own rows then held rows,
    ``signs`` the certified guess (own rows then held rows), ``coordinates`` the next null space
    in stage coordinates when ``kind`` is :data:`BASIS_KNOWN`, ``tries`` the cold solves spent,
    ``iterations`` the stage's, ``parts`` bit 1: the guess put held rows on a bound, bit 2:
    it pulled own rows.
    """
    n_set, n_held = set_value.size, held_value.size
    r = eq_rows.shape[1]
    tries = 0
    warm_tried = False
    initial_S = np.zeros(n_set, dtype=np.int8)
    for i in range(n_set):
        if set_value[i] < set_lower[i]:
            initial_S[i] = -1
        if set_value[i] > set_upper[i]:
            initial_S[i] = 1
    initial_H = np.zeros(n_held, dtype=np.int8)
    nothing = (np.zeros(r), np.zeros(n_set + n_held, dtype=np.bool_), np.zeros((r, 0)))
    if equality:
        if has_warm and _count(warm_H):
            # held rows were on a bound at the previous solve: their warm guess first (the
            # least-squares step below frees them all)
            warm_tried = True
            found = _warm_guess(
                eq_rows, eq_target, set_rows, set_value, set_lower, set_upper,
                held_rows, held_value, held_lower, held_upper, warm_S, warm_H, warm_steps, tries,
                weight, tol, tol_dual, rank_tolerance, freeze_tolerance, norm_bound,
            )  # fmt: skip
            if found[0] == WARM:
                return found
        tries = 1
        code, step, null, sign_H = least_squares_step(
            eq_rows, eq_target, held_rows, held_value, held_lower, held_upper,
            weight, rank_tolerance, tol,
        )  # fmt: skip
        if code == FAILED:
            return FAILED, nothing[0], nothing[1], initial_H, nothing[2], BASIS_NONE, 1, 1, 0
        if code == CERTIFIED:
            return LEAST_SQUARES, step, nothing[1], initial_H, null, BASIS_KNOWN, 1, 1, 0
        start_S, start_H, has_start = initial_S, sign_H, True
    cold = allowance > tries
    guess_S, guess_H = initial_S, initial_H
    spare_S, spare_H = initial_S, initial_H
    has_spare = False
    if has_start:
        guess_S, guess_H = start_S, start_H
        has_spare = True
    # (a warm guess equal to the first cold one is tried as that one)
    if (
        has_warm
        and not warm_tried
        and (not cold or not _same_signs(warm_S, warm_H, guess_S, guess_H))
    ):
        found = _warm_guess(
            eq_rows, eq_target, set_rows, set_value, set_lower, set_upper,
            held_rows, held_value, held_lower, held_upper, warm_S, warm_H, warm_steps, tries,
            weight, tol, tol_dual, rank_tolerance, freeze_tolerance, norm_bound,
        )  # fmt: skip
        if found[0] == WARM:
            return found
    if not cold:
        return FAILED, nothing[0], nothing[1], initial_H, nothing[2], BASIS_NONE, tries, tries, 0
    cautious_S, cautious_H = guess_S, guess_H
    has_cautious = False
    limit = tries + max_guesses
    while tries < limit:
        tries += 1
        code, y, held, own, coordinates, kind, next_S, next_H, careful_H, careful = _guess(
            eq_rows, eq_target, set_rows, set_value, set_lower, set_upper,
            held_rows, held_value, held_lower, held_upper, guess_S, guess_H,
            weight, tol, tol_dual, rank_tolerance, freeze_tolerance, norm_bound,
        )  # fmt: skip
        if code == CERTIFIED:
            return _certified(
                CERTIFIED, y, held, own, coordinates, kind, guess_S, guess_H, tries, tries
            )
        if code == FAILED:
            if has_cautious:
                guess_S, guess_H = cautious_S, cautious_H
                has_cautious = False
            elif has_spare:
                guess_S, guess_H = spare_S, spare_H
                has_spare = False
            else:
                break
            continue
        if careful:
            cautious_S, cautious_H = guess_S, careful_H
        has_cautious = careful
        guess_S, guess_H = next_S, next_H
    return FAILED, nothing[0], nothing[1], initial_H, nothing[2], BASIS_NONE, tries, tries, 0


@kernel
def _certified(
    code: int,
    y: FloatArray,
    held: NDArray[np.bool_],
    own: NDArray[np.bool_],
    coordinates: FloatArray,
    kind: int,
    guess_S: NDArray[np.int8],
    guess_H: NDArray[np.int8],
    tries: int,
    iterations: int,
) -> StageOutcome:
    """The outcome of :func:`certify_stage` for a certified guess (own rows, then held rows)."""
    n_set = guess_S.size
    binding = np.empty(n_set + guess_H.size, dtype=np.bool_)
    binding[:n_set] = own
    binding[n_set:] = held
    signs = np.empty(n_set + guess_H.size, dtype=np.int8)
    signs[:n_set] = guess_S
    signs[n_set:] = guess_H
    parts = 0
    if _count(guess_H):
        parts += 1
    if _count(guess_S):
        parts += 2
    if kind != BASIS_KNOWN:
        coordinates = np.zeros((y.size, 0))
    return code, y, binding, signs, coordinates, kind, tries, iterations, parts


@kernel
def _warm_guess(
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
    warm_S: NDArray[np.int8],
    warm_H: NDArray[np.int8],
    warm_steps: int,
    tries: int,
    weight: float,
    tol: float,
    tol_dual: float,
    rank_tolerance: float,
    freeze_tolerance: float,
    norm_bound: float,
) -> StageOutcome:
    """The warm guess of a stage (``_warm_guess`` of the shortcut): the remembered active set,
    or the next guess it gives when it is not certified any more (``warm_steps`` solves in
    all), :data:`WARM` when certified and strictly complementary (every row it puts on a bound
    frozen), else :data:`FAILED`; ``tries`` (the cold solves so far) is unchanged."""
    r = eq_rows.shape[1]
    guess_S, guess_H = warm_S, warm_H
    for _ in range(warm_steps):
        code, y, held, own, coordinates, kind, next_S, next_H, _careful_H, _careful = _guess(
            eq_rows, eq_target, set_rows, set_value, set_lower, set_upper,
            held_rows, held_value, held_lower, held_upper, guess_S, guess_H,
            weight, tol, tol_dual, rank_tolerance, freeze_tolerance, norm_bound,
        )  # fmt: skip
        if code == FAILED:
            break
        if code == NEXT_GUESS:
            guess_S, guess_H = next_S, next_H  # the active set moved: one step on from it
            continue
        strict = True
        for i in range(guess_H.size):
            if guess_H[i] != 0 and not held[i]:
                strict = False
        for i in range(guess_S.size):
            if guess_S[i] != 0 and not own[i]:
                strict = False
        if strict:
            return _certified(
                WARM, y, held, own, coordinates, kind, guess_S, guess_H, tries, tries + 1
            )
        break
    n = set_value.size + held_value.size
    return (
        FAILED,
        np.zeros(r),
        np.zeros(n, dtype=np.bool_),
        np.zeros(n, dtype=np.int8),
        np.zeros((r, 0)),
        BASIS_NONE,
        tries,
        tries,
        0,
    )


@kernel
def _block_sum(values: FloatArray, start: int, count: int) -> float:
    """numpy's sum of at most 128 contiguous float64 values: in order below 8, else eight
    partial sums (every eighth value) added pairwise, then the values left over."""
    if count < 8:
        total = 0.0
        for i in range(count):
            total += values[start + i]
        return total
    partial = np.empty(8)
    for j in range(8):
        partial[j] = values[start + j]
    i = 8
    while i < count - count % 8:
        for j in range(8):
            partial[j] += values[start + i + j]
        i += 8
    total = ((partial[0] + partial[1]) + (partial[2] + partial[3])) + (
        (partial[4] + partial[5]) + (partial[6] + partial[7])
    )
    while i < count:
        total += values[start + i]
        i += 1
    return total


@kernel
def _pairwise_sum(values: FloatArray) -> float:
    """``np.sum`` of a contiguous float64 vector with numpy's bits: its pairwise summation,
    blocks of at most 128 values (:func:`_block_sum`) added as halves (the first a multiple
    of 8 long), written with a stack (numba caches no recursive kernel)."""
    if values.size <= 128:
        return _block_sum(values, 0, values.size)
    node_start = np.empty(192, dtype=np.int64)
    node_count = np.empty(192, dtype=np.int64)
    combine = np.zeros(192, dtype=np.bool_)
    sums = np.empty(96)
    n_sums = 0
    node_start[0], node_count[0] = 0, values.size
    top = 1
    while top:
        top -= 1
        first, count = node_start[top], node_count[top]
        if combine[top]:  # both halves done: left + right
            n_sums -= 1
            sums[n_sums - 1] = sums[n_sums - 1] + sums[n_sums]
        elif count <= 128:
            sums[n_sums] = _block_sum(values, first, count)
            n_sums += 1
        else:
            half = count // 2
            half -= half % 8
            combine[top] = True  # after both halves (the left one first)
            top += 1
            node_start[top], node_count[top], combine[top] = first + half, count - half, False
            top += 1
            node_start[top], node_count[top], combine[top] = first, half, False
            top += 1
    return sums[0]


@kernel
def sum_of_squares(matrix: FloatArray) -> float:
    """``np.sum(matrix * matrix)`` of a C-contiguous matrix, with numpy's bits."""
    return _pairwise_sum((matrix * matrix).ravel())


@kernel
def level_guesses(
    A_eq: FloatArray,
    b_eq: FloatArray,
    A_set: FloatArray,
    l_set: FloatArray,
    u_set: FloatArray,
    held_storage: FloatArray,
    held_bounds: FloatArray,
    count: int,
    dq: FloatArray,
    basis: FloatArray,
    stage: float,
    margin: float,
    warm_S: NDArray[np.int8],
    warm_H: NDArray[np.int8],
    has_warm: bool,
    allowance: int,
    max_guesses: int,
    warm_steps: int,
    weight: float,
    tol: float,
    tol_dual: float,
    rank_tolerance: float,
    freeze_tolerance: float,
) -> StageOutcome:
    """A level's stage built in null-space coordinates (the products of
    :meth:`tpqp.solvers.hqp.shortcut.ClosedForm.problem`, numpy's own: C-contiguous operands)
    and its guesses (:func:`certify_stage`; an equality stage when the level has no set rows),
    in one call. ``held_storage``, ``held_bounds`` and ``count``: the held rows as
    :class:`~tpqp.solvers.hqp.stage.HeldRows` stores them, widened for ``stage``."""
    r = basis.shape[1]
    n_eq, n_set = A_eq.shape[0], A_set.shape[0]
    if count:
        C_held = np.ascontiguousarray(held_storage[:count])
        held_lower, held_upper = widened_bounds(
            held_bounds[0], held_bounds[1], held_bounds[2], count, stage, margin
        )
        held_rows = C_held @ basis
        held_value = _times(C_held, dq)
    else:
        held_rows = np.zeros((0, r))
        held_value = np.zeros(0)
        held_lower = held_value
        held_upper = held_value
    if n_eq:
        eq_rows = A_eq @ basis
        eq_target = b_eq - _times(A_eq, dq)
    else:
        eq_rows = np.zeros((0, r))
        eq_target = np.zeros(0)
    if n_set:
        set_rows = A_set @ basis
        set_value = _times(A_set, dq)
    else:
        set_rows = np.zeros((0, r))
        set_value = np.zeros(0)
    norm_bound = 0.0
    if count:
        norm_bound = np.sqrt(sum_of_squares(eq_rows) + sum_of_squares(set_rows))
    no_signs = np.zeros(0, dtype=np.int8)
    return certify_stage(
        eq_rows, eq_target, set_rows, set_value, l_set, u_set,
        held_rows, held_value, held_lower, held_upper,
        no_signs, no_signs, False, warm_S, warm_H, has_warm, n_set == 0, allowance,
        max_guesses, warm_steps, weight, tol, tol_dual, rank_tolerance, freeze_tolerance,
        norm_bound,
    )  # fmt: skip


_loaded = [False]


def load() -> None:
    """Compile (or load from the cache) the guess kernels, once per process (as
    :func:`tpqp.solvers.hqp.kernels.load`)."""
    if _loaded[0]:
        return
    rows = np.zeros((0, 1))
    empty = np.zeros(0)
    signs = np.zeros(1, dtype=np.int8)
    A, bounds = np.ones((1, 1)), np.zeros(1)
    for equality in (True, False):
        certify_stage(
            A, np.ones(1), rows, empty, empty, empty, A, np.ones(1), bounds, np.ones(1),
            signs[:0], signs, not equality, signs[:0], signs, True, equality, 8, 4, 2,
            0.0, 1e-10, 1e-10, 1e-9, 1e-7, 1.0,
        )  # fmt: skip
        level_guesses(
            A, np.ones(1), rows if equality else A, empty if equality else bounds,
            empty if equality else np.ones(1), np.ones((1, 1)), np.zeros((3, 1)), 1,
            np.zeros(1), np.eye(1), 1.0, 0.0, signs[:0], signs, True, 8, 4, 2,
            0.0, 1e-10, 1e-10, 1e-9, 1e-7,
        )  # fmt: skip
    _loaded[0] = True
