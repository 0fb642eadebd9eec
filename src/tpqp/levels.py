"""Priority levels: the numbers a solver consumes.

A :class:`Level` holds the rows of one priority level of a task hierarchy,

.. math::

    l \\le A\\,\\dot q \\le u, \\qquad A \\in \\mathbb{R}^{m \\times n},\\;
    l, u \\in (\\mathbb{R} \\cup \\{\\pm\\infty\\})^m,

where a row with :math:`l_r = u_r` is an equality (an ordinary task, :math:`J \\dot q = \\dot x`)
and any other row is set-based (an inequality, e.g. a velocity damper keeping a task value in its
valid set, Moe, Antonelli et al. 2016). Levels know nothing about robots or tasks; a solver sees
only these numbers. Levels are immutable and cheap to build (they are rebuilt every control step):
validation is a handful of vectorised numpy checks.

Entries of :math:`A` and finite bounds are at most :data:`MAX_MAGNITUDE` in magnitude, so that
the squares the solvers form (row norms, residuals, Gram matrices) stay finite in float64.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tpqp.errors import LevelError
from tpqp.level_kernels import equality_rows_valid, rows_valid, stacked_rows

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
_FLOAT64 = np.dtype(np.float64)  # native float64 (== is False for other byte orders, which take
# the validating path; ``is`` would also send the equal dtype objects of numba's arrays there)

__all__ = ["Level", "MAX_MAGNITUDE", "check_levels"]

MAX_MAGNITUDE = 1e150
"""Largest magnitude of an entry of ``A`` and of a finite bound. Its square, 1e300, is still a
float64 (at most 1.8e308); rows near 1e300 overflow in the solvers' squares, which then report
wrong residuals (1e284 for a solved level) and steps that differ between the recursion and the
QP cascade, without an error. No task comes near it."""
_MAX_SQUARE = MAX_MAGNITUDE * MAX_MAGNITUDE


def _moderate(values: FloatArray) -> bool:
    """Whether every entry of ``values`` is finite and at most :data:`MAX_MAGNITUDE` in
    magnitude: a sum of squares within the bound squared proves both in one BLAS call (the
    control step's case); a larger one (or NaN) looks at the entries."""
    flat = values.reshape(-1)
    if np.vdot(flat, flat) <= _MAX_SQUARE:
        return True
    return bool(np.isfinite(flat).all()) and float(np.abs(flat).max()) <= MAX_MAGNITUDE


def _bounds_valid(lower: FloatArray, upper: FloatArray) -> bool:
    """Whether ``lower <= upper`` row by row, each bound finite within :data:`MAX_MAGNITUDE` or
    infinite on its own side (``-inf`` below, ``+inf`` above). False for NaN.

    A sum of squares within the bound squared proves a whole side finite and moderate in one
    BLAS call; the usual levels (two finite sides, or one finite side and no bound on the
    other) need nothing more than that and one comparison.
    """
    lower_moderate = np.vdot(lower, lower) <= _MAX_SQUARE
    upper_moderate = np.vdot(upper, upper) <= _MAX_SQUARE
    if lower_moderate and upper_moderate:
        return bool((lower <= upper).all())
    if lower_moderate and (upper == np.inf).all():
        return True
    if upper_moderate and (lower == -np.inf).all():
        return True
    return bool(
        (
            (lower <= upper)
            & ((np.abs(lower) <= MAX_MAGNITUDE) | (lower == -np.inf))
            & ((np.abs(upper) <= MAX_MAGNITUDE) | (upper == np.inf))
        ).all()
    )


def _frozen_copy(values: ArrayLike) -> FloatArray:
    """Return a read-only float64 copy of ``values``."""
    array = np.array(values, dtype=np.float64, copy=True)
    array.setflags(write=False)
    return array


def _numeric_copy(values: ArrayLike, label: str, what: str) -> FloatArray:
    """:func:`_frozen_copy`, with a ragged, non-numeric or string input named as such."""
    if isinstance(values, (str, bytes)):
        raise LevelError(f"{label}: {what} must be numbers, got the string {values!r}")
    try:
        return _frozen_copy(values)
    except (TypeError, ValueError) as exc:
        raise LevelError(f"{label}: {what} is not a rectangular array of numbers ({exc})") from None


def _read_only(array: FloatArray, fresh: bool) -> FloatArray:
    """``array`` itself when it is a read-only float64 array owning its data, or ``fresh`` (a
    temporary nobody else holds: frozen in place); otherwise a read-only copy."""
    if array.dtype == np.float64 and array.flags.owndata and (fresh or not array.flags.writeable):
        array.setflags(write=False)
        return array
    return _frozen_copy(array)


def _first(mask: BoolArray) -> int:
    """Index of the first True entry (row index for 1-D masks, row of the entry for 2-D)."""
    flat = int(np.flatnonzero(mask)[0])
    return flat // mask.shape[1] if mask.ndim == 2 else flat


@dataclass(frozen=True, eq=False)
class Level:
    """Rows of one priority level, :math:`l \\le A \\dot q \\le u`.

    Args:
        A: Row matrix, shape ``(m, n)``; finite, entries at most :data:`MAX_MAGNITUDE` in
            magnitude. ``m = 0`` is allowed (an empty level).
        lower: Lower bounds ``l``, shape ``(m,)``; ``-inf`` for no lower bound.
        upper: Upper bounds ``u``, shape ``(m,)``; ``+inf`` for no upper bound.
        name: Name used in reports and error messages.

    Raises:
        LevelError: ``A`` not 2-D or with inf, bounds of the wrong shape, NaN anywhere,
            ``lower > upper``, ``lower = +inf``, ``upper = -inf``, an infinite equality target,
            or an entry of ``A`` or a finite bound beyond :data:`MAX_MAGNITUDE`. The message
            names the level and the first bad row.
    """

    A: FloatArray
    lower: FloatArray
    upper: FloatArray
    name: str = ""
    _equality_mask: BoolArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        label = f"level {self.name!r}" if self.name else "level"
        A = _numeric_copy(self.A, label, "A")
        lower = _numeric_copy(self.lower, label, "lower")
        upper = _numeric_copy(self.upper, label, "upper")
        if not isinstance(self.name, str):
            raise LevelError(f"level name must be a string, got {self.name!r}")
        if A.ndim != 2:
            raise LevelError(f"{label}: A must be 2-D (m, n), got shape {A.shape}")
        m = A.shape[0]
        for bound_name, bound in (("lower", lower), ("upper", upper)):
            if bound.shape != (m,):
                raise LevelError(
                    f"{label}: {bound_name} must have shape ({m},) to match A {A.shape}, "
                    f"got {bound.shape}"
                )
        if m and not self._values_valid(A, lower, upper):
            self._validate_values(label, A, lower, upper)
        equality_mask = lower == upper
        equality_mask.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "_equality_mask", equality_mask)

    @staticmethod
    def _values_valid(A: FloatArray, lower: FloatArray, upper: FloatArray) -> bool:
        """Fast path of :meth:`_validate_values`: True when every check passes.

        ``l <= u`` is False for NaN and for crossed bounds; a bound must be moderate or infinite
        on its own side, which excludes ``l = +inf``, ``u = -inf`` and so also infinite equality
        targets.
        """
        return _moderate(A) and _bounds_valid(lower, upper)

    @staticmethod
    def _validate_values(label: str, A: FloatArray, lower: FloatArray, upper: FloatArray) -> None:
        """Vectorised value checks; raise LevelError naming the first bad row."""
        if not np.isfinite(A).all():
            bad = ~np.isfinite(A)
            kind = "NaN" if np.isnan(A).any() else "inf"
            raise LevelError(f"{label}: A has {kind} in row {_first(bad)}")
        for bound_name, bound in (("lower", lower), ("upper", upper)):
            nan = np.isnan(bound)
            if nan.any():
                raise LevelError(f"{label}: {bound_name} is NaN in row {_first(nan)}")
        infinite_equality = (lower == upper) & np.isinf(lower)
        if infinite_equality.any():
            raise LevelError(
                f"{label}: equality row {_first(infinite_equality)} has an infinite target "
                f"({lower[_first(infinite_equality)]})"
            )
        crossed = lower > upper
        if crossed.any():
            row = _first(crossed)
            raise LevelError(f"{label}: row {row} has lower {lower[row]} > upper {upper[row]}")
        if (lower == np.inf).any():
            raise LevelError(f"{label}: row {_first(lower == np.inf)} has lower bound +inf")
        if (upper == -np.inf).any():
            raise LevelError(f"{label}: row {_first(upper == -np.inf)} has upper bound -inf")
        Level._validate_magnitudes(label, A, lower, upper)

    @staticmethod
    def _validate_magnitudes(
        label: str, A: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> None:
        """Raise LevelError naming the first entry of ``A`` or finite bound beyond
        :data:`MAX_MAGNITUDE` (``A`` and the bounds are known free of NaN)."""
        huge = np.abs(A) > MAX_MAGNITUDE
        if huge.any():
            row, column = (int(i) for i in np.argwhere(huge)[0])
            raise LevelError(
                f"{label}: A[{row}, {column}] = {A[row, column]:g} is beyond +-{MAX_MAGNITUDE:g}; "
                "the solvers' squares of it would overflow (scale the row)"
            )
        for bound_name, bound, none in (("lower", lower, "-inf"), ("upper", upper, "+inf")):
            huge = np.isfinite(bound) & (np.abs(bound) > MAX_MAGNITUDE)
            if huge.any():
                row = _first(huge)
                what = "target" if lower[row] == upper[row] else f"{bound_name} bound"
                advice = "scale the row" if what == "target" else f"{none} for no bound"
                raise LevelError(
                    f"{label}: row {row} has {what} {bound[row]:g}, beyond +-{MAX_MAGNITUDE:g}; "
                    f"the solvers' squares of it would overflow ({advice})"
                )

    # -- constructors -------------------------------------------------------------------------
    @classmethod
    def _assemble(
        cls, A: FloatArray, lower: FloatArray, upper: FloatArray, name: str, equality: BoolArray
    ) -> Level:
        """A level from read-only arrays known valid, bypassing :meth:`__post_init__`."""
        level = object.__new__(cls)
        # one dict update instead of five frozen-dataclass setattrs (a level per task per step)
        level.__dict__.update(A=A, lower=lower, upper=upper, name=name, _equality_mask=equality)
        return level

    @classmethod
    def stack(cls, parts: Sequence[Level], name: str = "") -> Level:
        """The rows of ``parts`` stacked in order, as one level called ``name``.

        Every check of a level is row-wise, so stacked levels are valid once they share their
        number of columns: the rows are not checked again (a task stack builds its levels this
        way every control step). A single part's read-only arrays are shared, not copied.

        .. math:: A = \\begin{bmatrix} A_1 \\\\ \\vdots \\\\ A_k \\end{bmatrix}, \\quad
            l = [l_1; \\dots; l_k], \\quad u = [u_1; \\dots; u_k].

        Raises:
            LevelError: no parts, a part that is not a :class:`Level`, parts of different
                widths, or a name that is not a string.
        """
        if not isinstance(name, str):
            raise LevelError(f"level name must be a string, got {name!r}")
        if not parts:
            raise LevelError(f"level {name!r}: nothing to stack (the number of columns is unknown)")
        n = -1
        for index, part in enumerate(parts):
            if not isinstance(part, Level):
                raise LevelError(
                    f"level {name!r}: part {index} is a {type(part).__name__}, not a Level"
                )
            if n < 0:
                n = part.A.shape[1]
            elif part.A.shape[1] != n:
                raise LevelError(
                    f"level {name!r}: part {index} ({part.name!r}) has n = {part.A.shape[1]} "
                    f"columns, part 0 ({parts[0].name!r}) has n = {n}"
                )
        if len(parts) == 1:
            part = parts[0]
            return cls._assemble(part.A, part.lower, part.upper, name, part.equality_mask)
        return cls._stack_valid(parts, name)

    @classmethod
    def _stack_valid(cls, parts: Sequence[Level], name: str) -> Level:
        """:meth:`stack` of two or more levels known to share their width (a task stack's
        compile has checked each part's), without the checks."""
        if len(parts) == 2:
            # a task stack's usual case (the velocity and joint limits): one compiled call
            first, second = parts
            A, lower, upper, equality_mask = stacked_rows(
                first.A,
                first.lower,
                first.upper,
                first._equality_mask,
                second.A,
                second.lower,
                second.upper,
                second._equality_mask,
            )
            for array in (A, lower, upper, equality_mask):
                array.setflags(write=False)
            return cls._assemble(A, lower, upper, name, equality_mask)
        A = np.concatenate([part.A for part in parts], axis=0)
        lower = np.concatenate([part.lower for part in parts])
        upper = np.concatenate([part.upper for part in parts])
        equality_mask = np.concatenate([part.equality_mask for part in parts])
        for array in (A, lower, upper, equality_mask):
            array.setflags(write=False)
        return cls._assemble(A, lower, upper, name, equality_mask)

    def renamed(self, name: str) -> Level:
        """The same rows (shared read-only arrays) under the name ``name``.

        Raises:
            LevelError: ``name`` is not a string.
        """
        if not isinstance(name, str):
            raise LevelError(f"level name must be a string, got {name!r}")
        return self._assemble(self.A, self.lower, self.upper, name, self._equality_mask)

    @classmethod
    def from_finite_rows(
        cls,
        A: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        name: str = "",
        *,
        fresh: bool = False,
        matrix_checked: bool = False,
    ) -> Level:
        """A level from the float64 arrays a task has just computed, with the fewest copies.

        What a task compiles every control step: ``A`` a 2-D float64 array (its Jacobian rows,
        usually checked finite already), ``lower`` and ``upper`` float64 arrays of shape
        ``(m,)``. One vectorised check each (a sum of squares for ``A``, finite and within
        :data:`MAX_MAGNITUDE`; the bound order and magnitudes for ``lower``/``upper``) accepts
        them; anything else goes through the validating constructor, which raises the usual
        :class:`LevelError` naming the row, so the level is as valid as one built by
        ``Level(A, lower, upper, name)``.

        Read-only arrays owning their data are shared, others copied and frozen. With
        ``fresh`` the caller guarantees that nobody else holds ``lower`` and ``upper``
        (temporaries of the compile): they are frozen in place without a copy. ``lower is
        upper`` (an equality task's target) is checked as one finite, moderate vector. With
        ``matrix_checked`` the caller guarantees that it has found every entry of ``A`` finite
        itself (a task checks its Jacobian to name itself in the error); ``A`` is checked
        against :data:`MAX_MAGNITUDE` in any case, by the one sum of squares that would also
        have proved it finite.

        Raises:
            LevelError: as the constructor, for anything that fails these checks.
        """
        level = cls.try_finite_rows(A, lower, upper, name, fresh=fresh)
        if level is None:
            return cls(A, lower, upper, name)  # raises the LevelError naming the row
        return level

    @classmethod
    def try_finite_rows(
        cls,
        A: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        name: str = "",
        *,
        fresh: bool = False,
    ) -> Level | None:
        """The level of :meth:`from_finite_rows` when its fast checks accept the arrays, else
        ``None`` (the caller then names what is wrong: a task its NaN, the constructor the
        row). What a task tries first every control step, before any check of its own."""
        if not (
            isinstance(A, np.ndarray)
            and isinstance(lower, np.ndarray)
            and isinstance(upper, np.ndarray)
            and A.dtype == _FLOAT64
            and lower.dtype == _FLOAT64
            and upper.dtype == _FLOAT64
            and isinstance(name, str)
        ):
            return None
        m = A.shape[0] if A.ndim else 0
        if A.ndim != 2 or lower.shape != (m,) or upper.shape != (m,):
            return None
        if A.flags.c_contiguous and lower.flags.c_contiguous and upper.flags.c_contiguous:
            # the control step's case: one compiled pass over the rows (tpqp.level_kernels)
            valid, equality_mask = rows_valid(A, lower, upper, MAX_MAGNITUDE)
            if not valid:
                return None
            A = _read_only(A, fresh=False)
            if lower is upper:
                lower = upper = _read_only(lower, fresh)
            else:
                lower, upper = _read_only(lower, fresh), _read_only(upper, fresh)
            equality_mask.setflags(write=False)
            return cls._assemble(A, lower, upper, name, equality_mask)
        if not _moderate(A):
            return None
        if lower is upper:
            # equality rows: valid exactly when every target is finite and moderate
            if not _moderate(lower):
                return None
        elif not _bounds_valid(lower, upper):
            return None
        A = _read_only(A, fresh=False)
        if lower is upper:
            lower = upper = _read_only(lower, fresh)
            equality_mask = np.ones(m, dtype=bool)
        else:
            lower, upper = _read_only(lower, fresh), _read_only(upper, fresh)
            equality_mask = lower == upper
        equality_mask.setflags(write=False)
        return cls._assemble(A, lower, upper, name, equality_mask)

    @classmethod
    def _try_equality_rows(cls, A: FloatArray, target: FloatArray, name: str) -> Level | None:
        """:meth:`try_finite_rows` for ``A`` and ``lower = upper = target`` with ``fresh``, for
        the caller that knows ``A`` a C-contiguous 2-D float64 array, ``target`` a float64
        array of shape ``(m,)`` that nobody else holds and ``name`` a string (an equality
        task's compile): one compiled check (:func:`~tpqp.level_kernels.equality_rows_valid`),
        and every row an equality (one shared read-only mask per ``m``)."""
        if not (target.flags.c_contiguous and equality_rows_valid(A, target, MAX_MAGNITUDE)):
            return None
        m = A.shape[0]
        mask = _ALL_EQUALITY.get(m)
        if mask is None:
            mask = _ALL_EQUALITY[m] = np.ones(m, dtype=bool)
            mask.setflags(write=False)
        target = _read_only(target, True)
        return cls._assemble(_read_only(A, False), target, target, name, mask)

    @classmethod
    def _checked_equality_rows(cls, A: FloatArray, target: FloatArray, name: str) -> Level:
        """The level ``A dq = target`` from fresh float64 arrays that nobody else holds and that
        :func:`~tpqp.level_kernels.equality_rows_valid` accepted (an equality task's one-call
        compile): both frozen in place, every row an equality (one shared mask per ``m``)."""
        m = A.shape[0]
        mask = _ALL_EQUALITY.get(m)
        if mask is None:
            mask = _ALL_EQUALITY[m] = np.ones(m, dtype=bool)
            mask.setflags(write=False)
        A.setflags(write=False)
        target.setflags(write=False)
        return cls._assemble(A, target, target, name, mask)

    @classmethod
    def empty(cls, n: int, name: str = "") -> Level:
        """The level with no rows and ``n`` columns (immutable, so one per ``(n, name)`` is
        built and shared: tasks and stacks return it every step a level has no rows)."""
        key = (n, name)
        level = _EMPTY_LEVELS.get(key)
        if level is None:
            level = _EMPTY_LEVELS[key] = cls(np.zeros((0, n)), np.zeros(0), np.zeros(0), name)
        return level

    @classmethod
    def equality(cls, A: ArrayLike, b: ArrayLike, name: str = "") -> Level:
        """Level of equality rows :math:`A \\dot q = b` (``lower = upper = b``)."""
        label = f"level {name!r}" if name else "level"
        target = _numeric_copy(b, label, "b")
        return cls(_numeric_copy(A, label, "A"), target, target, name)

    # -- shape and row kinds ------------------------------------------------------------------
    @property
    def m(self) -> int:
        """Number of rows."""
        return int(self.A.shape[0])

    @property
    def n(self) -> int:
        """Number of variables (size of ``dq``)."""
        return int(self.A.shape[1])

    @property
    def equality_mask(self) -> BoolArray:
        """Rows with ``lower == upper`` (read-only boolean array, shape ``(m,)``)."""
        return self._equality_mask

    @property
    def inequality_mask(self) -> BoolArray:
        """Rows with ``lower < upper`` (set-based rows), shape ``(m,)``."""
        return ~self._equality_mask

    @property
    def is_equality(self) -> bool:
        """True when every row is an equality (also for an empty level)."""
        return int(np.count_nonzero(self._equality_mask)) == self._equality_mask.size

    # -- evaluation ---------------------------------------------------------------------------
    def violation(self, dq: ArrayLike) -> FloatArray:
        """Signed amount by which :math:`A \\dot q` leaves :math:`[l, u]`.

        .. math::

            v_r = \\min(a_r - l_r, 0) + \\max(a_r - u_r, 0), \\qquad a = A \\dot q,

        so ``v < 0`` below the lower bound, ``v > 0`` above the upper bound, ``0`` inside.

        Raises:
            LevelError: ``dq`` does not have shape ``(n,)``.
        """
        velocity = np.asarray(dq, dtype=np.float64)
        if velocity.shape != (self.n,):
            raise LevelError(
                f"level {self.name!r}: dq must have shape ({self.n},), got {velocity.shape}"
            )
        value = self.A @ velocity
        return np.minimum(value - self.lower, 0.0) + np.maximum(value - self.upper, 0.0)

    def __repr__(self) -> str:
        kinds = f"{int(self._equality_mask.sum())} eq, {int((~self._equality_mask).sum())} ineq"
        return f"Level(name={self.name!r}, m={self.m}, n={self.n}, {kinds})"


_EMPTY_LEVELS: dict[tuple[int, str], Level] = {}
_ALL_EQUALITY: dict[int, BoolArray] = {}


def check_levels(levels: object) -> int:
    """Check a priority-ordered sequence of levels and return their common ``n``.

    Raises:
        LevelError: an entry is not a :class:`Level`, the sequence is empty, or the levels do
            not all have the same number of columns (the message names the level).
    """
    try:
        entries = list(levels)  # type: ignore[call-overload]
    except TypeError as error:
        raise LevelError(f"levels must be a sequence of Level, got {type(levels)}") from error
    if not entries:
        raise LevelError("no levels given: the size n of dq is unknown")
    n = -1
    for index, level in enumerate(entries):
        if not isinstance(level, Level):
            raise LevelError(f"level {index} is a {type(level).__name__}, not a Level")
        width = level.A.shape[1]
        if n < 0:
            n = width
        elif width != n:
            raise LevelError(
                f"level {index} ({level.name!r}) has n = {width} columns, "
                f"but level 0 ({entries[0].name!r}) has n = {n}"
            )
    return n
