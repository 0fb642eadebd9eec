"""Which set-based rows are active, by identity, and how often they switch (chatter).

A set-based row is *active* at a step when the solver's report marks it binding or activated
(:attr:`tpqp.solvers.LevelReport.active`). Rows are identified by what they constrain, not by
their index in the level (which changes whenever the proximity query returns other pairs):

* an obstacle row by its mode and its (safety sphere, obstacle cell) pair: the sphere's index in
  the mode's :class:`~tpqp.spheres.SphereSet`, the cell's index in the mode's
  :class:`~tpqp.obstacles.ObstacleSet`;
* a joint-limit row by its (dof, side) pair: the dof's velocity index and the bound it presses
  against (0 lower, 1 upper).

Each identity is packed into one non-negative ``int64`` key (:func:`row_keys`), so a run logs
one small sorted integer vector per step; :func:`pad_keys` stacks them into a ``(k, R)`` array
padded with :data:`NO_ROW` (``trajectory.npz`` array ``active_row_keys``). :func:`toggles`
counts, between consecutive steps, the rows that became active plus those that stopped being
active (the size of the symmetric difference of the two sets); :func:`toggles_per_s` divides
their total by the simulated time spanned (``summary.json`` field
``activation_toggles_per_s``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tpqp.errors import TpqpError

IntArray = NDArray[np.int64]

KIND_JOINT_LIMIT = 1
"""Key kind of a joint-limit row: ``group`` 0, ``a`` the dof's velocity index, ``b`` the side."""
KIND_OBSTACLE = 2
"""Key kind of an obstacle row: ``group`` the mode, ``a`` the sphere, ``b`` the cell."""
KIND_NAMES = {KIND_JOINT_LIMIT: "joint limit", KIND_OBSTACLE: "obstacle"}
NO_ROW = -1
"""Padding of :func:`pad_keys` (keys are >= 0)."""

_B_BITS, _A_BITS, _GROUP_BITS, _KIND_BITS = 32, 16, 8, 7  # 63 bits: keys stay positive


class RowIdentity(NamedTuple):
    """The fields of keys (arrays of the same shape)."""

    kind: IntArray
    group: IntArray
    a: IntArray
    b: IntArray


def row_keys(kind: int, group: ArrayLike, a: ArrayLike, b: ArrayLike) -> IntArray:
    """Pack row identities into ``int64`` keys (broadcast over ``group``, ``a``, ``b``).

    Raises:
        TpqpError: a field that is negative or does not fit its bits (kind < 128, group < 256,
            a < 65536, b < 2**32).
    """
    fields = [np.asarray(value, dtype=np.int64) for value in (kind, group, a, b)]
    for name, value, bits in zip(
        ("kind", "group", "a", "b"),
        fields,
        (_KIND_BITS, _GROUP_BITS, _A_BITS, _B_BITS),
        strict=True,
    ):
        if value.ndim == 0:  # the kind and the group of a control step: one number each
            number = int(value)
            if number < 0 or number >= (1 << bits):
                raise TpqpError(f"row identity field {name} out of range [0, {1 << bits}): {value}")
        elif value.size and (value.min() < 0 or value.max() >= (1 << bits)):
            raise TpqpError(f"row identity field {name} out of range [0, {1 << bits}): {value}")
    kind_v, group_v, a_v, b_v = fields
    keys = (
        (kind_v << (_GROUP_BITS + _A_BITS + _B_BITS))
        | (group_v << (_A_BITS + _B_BITS))
        | (a_v << _B_BITS)
        | b_v
    )
    return np.asarray(keys, dtype=np.int64).reshape(-1)


def decode_keys(keys: ArrayLike) -> RowIdentity:
    """The ``(kind, group, a, b)`` fields of keys (padding entries decode to all ``-1``)."""
    values = np.asarray(keys, dtype=np.int64)
    valid = values >= 0
    safe = np.where(valid, values, 0)

    def field(shift: int, bits: int) -> IntArray:
        return np.where(valid, (safe >> shift) & ((1 << bits) - 1), -1)

    return RowIdentity(
        kind=field(_GROUP_BITS + _A_BITS + _B_BITS, _KIND_BITS),
        group=field(_A_BITS + _B_BITS, _GROUP_BITS),
        a=field(_B_BITS, _A_BITS),
        b=field(0, _B_BITS),
    )


def pad_keys(per_step: Sequence[ArrayLike]) -> IntArray:
    """Stack per-step key vectors into ``(k, R)``, each row sorted, unique, padded with -1.

    ``R`` is the largest number of active rows at any step (0 when none was ever active).
    """
    rows = [np.unique(np.asarray(keys, dtype=np.int64).reshape(-1)) for keys in per_step]
    width = max((len(row) for row in rows), default=0)
    out = np.full((len(rows), width), NO_ROW, dtype=np.int64)
    for index, row in enumerate(rows):
        out[index, : len(row)] = row
    return out


def _check(keys: ArrayLike) -> IntArray:
    values = np.asarray(keys)
    if values.ndim != 2 or not np.issubdtype(values.dtype, np.integer):
        raise TpqpError(
            f"active row keys must be a 2-D integer array (steps, rows), got {values.dtype} "
            f"with shape {values.shape}"
        )
    return values.astype(np.int64, copy=False)


def active_counts(keys: ArrayLike) -> IntArray:
    """Number of active rows per step, ``(k,)``."""
    return np.count_nonzero(_check(keys) >= 0, axis=1).astype(np.int64)


def toggles(keys: ArrayLike, kind: int | None = None) -> IntArray:
    """Per step, rows that switched between inactive and active since the previous step.

    Entry ``i`` is :math:`|S_i \\triangle S_{i-1}|`, :math:`S_i` the active keys of step
    ``i`` (a row that appears and one that disappears count one each); entry 0 is 0.

    Args:
        keys: ``(k, R)`` keys, padded with negatives (as :func:`pad_keys` writes them); keys
            repeated within a step count once.
        kind: count only rows of this kind (:data:`KIND_OBSTACLE`, :data:`KIND_JOINT_LIMIT`).
    """
    values = _check(keys)
    steps = values.shape[0]
    valid = values >= 0
    if kind is not None:
        valid &= decode_keys(values).kind == kind
    step_index, column = np.nonzero(valid)
    entries = np.unique(np.stack([step_index, values[step_index, column]], axis=1), axis=0)
    counts = np.bincount(entries[:, 0], minlength=steps) if len(entries) else np.zeros(steps, int)
    result = np.zeros(steps, dtype=np.int64)
    if steps < 2:
        return result
    # a key at step s and at step s + 1: the entry (s + 1, key) shifted to (s, key) repeats one
    shifted = entries - np.array([1, 0])
    both = np.concatenate([entries, shifted[shifted[:, 0] >= 0]])
    rows, multiplicity = np.unique(both, axis=0, return_counts=True)
    kept = np.bincount(rows[multiplicity == 2, 0], minlength=steps)[: steps - 1]
    result[1:] = counts[:-1] + counts[1:] - 2 * kept
    return result


def toggles_per_s(keys: ArrayLike, t: ArrayLike, kind: int | None = None) -> float:
    """Total :func:`toggles` divided by the simulated time spanned, ``t[-1] - t[0]`` [1/s].

    0.0 for fewer than two steps.
    """
    time = np.asarray(t, dtype=float).reshape(-1)
    values = _check(keys)
    if values.shape[0] != time.shape[0]:
        raise TpqpError(f"{values.shape[0]} steps of active row keys for {time.shape[0]} times")
    if time.shape[0] < 2 or not time[-1] > time[0]:
        return 0.0
    return float(toggles(values, kind).sum()) / float(time[-1] - time[0])
