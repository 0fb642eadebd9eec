"""Compiled kernels of the control step's bookkeeping after the solve (:mod:`tpqp.controller`).

After each solve :meth:`tpqp.controller.Controller.step` scales the command into the velocity
box and keys the set-based rows that the solution holds active (:mod:`tpqp.activity`). In numpy
each of these is a handful of calls on arrays of a few dozen entries (a few microseconds per
call); the kernels here make the same decisions in one pass each, with the same scalar
operations (so the same bits), and ``NUMBA_DISABLE_JIT=1`` runs the same source as plain Python.

Keys are packed as :func:`tpqp.activity.row_keys` packs them: 7 bits of kind, 8 of group, 16 of
``a`` and 32 of ``b``. A kernel that meets a field out of range says so (``in_range`` False),
and the caller lets :func:`~tpqp.activity.row_keys` raise its error.
"""

from __future__ import annotations

import math

import numpy as np

from tpqp.jit import kernel

__all__ = [
    "joint_limit_keys",
    "obstacle_keys",
    "unique_keys",
    "unique_keys_of_two",
    "velocity_ratio",
]

_B_SHIFT = 0
_A_SHIFT = 32
_GROUP_SHIFT = 48
_KIND_SHIFT = 56
_A_LIMIT = 1 << 16
_B_LIMIT = 1 << 32


@kernel
def velocity_ratio(command: np.ndarray, limit: np.ndarray) -> float:
    """``max_i |command_i| / limit_i``, or -1.0 when an entry of ``command`` is NaN or inf
    (``limit`` positive: compiled, a zero division raises)."""
    for index in range(command.shape[0]):
        if not math.isfinite(command[index]):
            return -1.0
    ratio = 0.0
    for index in range(command.shape[0]):
        quotient = abs(command[index]) / limit[index]
        if index == 0 or quotient > ratio:
            ratio = quotient
    return ratio


@kernel
def obstacle_keys(
    active: np.ndarray,
    start: int,
    stop: int,
    kind: int,
    group: int,
    sphere_index: np.ndarray,
    obstacle_index: np.ndarray,
    spheres: int,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Keys ``(kind, group, sphere, obstacle)`` of the task rows ``r`` (level rows ``start + r``
    below ``stop``) with ``active[start + r]``, in row order; the spheres (of ``spheres``) that
    have such a row; and whether every field fits its bits."""
    count = 0
    for row in range(start, stop):
        if active[row]:
            count += 1
    keys = np.empty(count, dtype=np.int64)
    touched = np.zeros(spheres, dtype=np.bool_)
    prefix = (np.int64(kind) << _KIND_SHIFT) | (np.int64(group) << _GROUP_SHIFT)
    in_range = True
    position = 0
    for row in range(stop - start):
        if not active[start + row]:
            continue
        sphere = np.int64(sphere_index[row])
        obstacle = np.int64(obstacle_index[row])
        if sphere < 0 or sphere >= _A_LIMIT or obstacle < 0 or obstacle >= _B_LIMIT:
            in_range = False
        else:
            keys[position] = prefix | (sphere << _A_SHIFT) | (obstacle << _B_SHIFT)
        if 0 <= sphere < spheres:
            touched[sphere] = True
        position += 1
    return keys, touched, in_range


@kernel
def joint_limit_keys(
    active: np.ndarray,
    start: int,
    stop: int,
    kind: int,
    A: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    dq: np.ndarray,
) -> np.ndarray:
    """Keys ``(kind, 0, dof, side)`` of the joint-limit rows ``start:stop`` of a level that
    are ``active``, in row order.

    The rows are selectors :math:`e_i` (:class:`~tpqp.tasks.JointLimits`): the dof is the
    column of the first non-zero entry, the row's velocity :math:`A_r \\dot q` is exactly
    :math:`\\dot q_i` in any order of summation, and the side is 1 (upper) when it is nearer to
    the upper bound than to the lower one, else 0. The dof is below ``A.shape[1]``, so a
    robot of fewer than 65536 dofs keeps every field in range.
    """
    count = 0
    for row in range(start, stop):
        if active[row]:
            count += 1
    keys = np.empty(count, dtype=np.int64)
    prefix = np.int64(kind) << _KIND_SHIFT
    position = 0
    columns = A.shape[1]
    for level_row in range(start, stop):
        if not active[level_row]:
            continue
        value = 0.0
        dof = 0
        found = False
        for column in range(columns):
            entry = A[level_row, column]
            value += entry * dq[column]
            if not found and entry != 0.0:
                dof = column
                found = True
        side = 1 if abs(value - upper[level_row]) < abs(value - lower[level_row]) else 0
        keys[position] = prefix | (np.int64(dof) << _A_SHIFT) | np.int64(side)
        position += 1
    return keys


@kernel
def unique_keys(keys: np.ndarray) -> np.ndarray:
    """The distinct entries of ``keys``, sorted (what ``np.unique`` returns)."""
    return _sorted_distinct(np.sort(keys))


@kernel
def unique_keys_of_two(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The distinct entries of ``first`` and ``second`` together, sorted (``np.unique`` of
    their concatenation)."""
    return _sorted_distinct(np.sort(np.concatenate((first, second))))


@kernel
def _sorted_distinct(ordered: np.ndarray) -> np.ndarray:
    """The distinct entries of the sorted array ``ordered`` (overwritten), in order."""
    count = 0
    for index in range(ordered.shape[0]):
        if index == 0 or ordered[index] != ordered[index - 1]:
            ordered[count] = ordered[index]
            count += 1
    return ordered[:count].copy()
