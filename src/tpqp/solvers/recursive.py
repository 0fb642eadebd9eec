"""Set-based Siciliano-Slotine recursion (eq. 5 of Simoni et al.; Moe, Antonelli et al. 2016).

For levels :math:`i = 1..N` with active rows :math:`J_i` and targets :math:`\\dot x_i`:

.. math::

    \\dot q_i = \\dot q_{i-1} + (J_i P_{A,i-1})^{\\dagger} (\\dot x_i - J_i \\dot q_{i-1}),
    \\qquad P_{A,i} = I - J_{A,i}^{\\dagger} J_{A,i},

with :math:`\\dot q_0 = 0`, :math:`P_0 = I` and :math:`J_{A,i}` the stack of every active row of
levels :math:`1..i`. Equality rows are always active. Set-based rows (inequalities) start
inactive; after each pass the predicted :math:`A \\dot q` is checked and every inactive row that
would leave its set is activated as an equality at the bound it violates, and the recursion is
recomputed from the first level that gained a row. Rows stay active within a solve, so the loop
ends after at most ``m_inequality + 1`` passes.

The projectors are kept as orthonormal null-space bases (see :mod:`tpqp.solvers.linalg`), exact
with an absolute rank tolerance; ``damping > 0`` replaces the pseudo-inverse of the projected
Jacobian by damped least squares :math:`\\bar J^T(\\bar J \\bar J^T + \\lambda^2 I)^{-1}`.
"""

from __future__ import annotations

import bisect
import numbers
import time
from collections.abc import Sequence

import numpy as np

from tpqp.errors import SolverError
from tpqp.finite import all_finite
from tpqp.levels import FloatArray, Level, check_levels
from tpqp.solvers.base import Solver, SolveResult, build_result, per_level, stack_levels
from tpqp.solvers.linalg import full_svd, numerical_rank, prioritized_step

__all__ = ["RecursiveSolver", "SolverSettingsError"]


class SolverSettingsError(SolverError, ValueError):
    """A solver setting out of range (negative damping, non-positive tolerance...)."""


def check_nonnegative(name: str, value: float, *, strict: bool = False) -> float:
    """Return ``value`` as float if finite and >= 0 (> 0 when ``strict``), else raise."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise SolverSettingsError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not np.isfinite(number) or number < 0.0 or (strict and number == 0.0):
        relation = "> 0" if strict else ">= 0"
        raise SolverSettingsError(f"{name} must be finite and {relation}, got {value!r}")
    return number


def _identity_step(
    J: FloatArray, error: FloatArray, *, damping: float, rank_tolerance: float
) -> tuple[FloatArray, FloatArray]:
    """:func:`prioritized_step` with the identity as null-space basis, without its products.

    With :math:`Z = I` the projected Jacobian is ``J`` itself, the step is the coordinates and
    the next basis is :math:`V_0` (the same numbers: products with the identity are exact).
    """
    U, s, Vt = full_svd(J)
    rank = numerical_rank(s, rank_tolerance)
    if damping > 0.0:
        k = s.size
        gains = s / (s * s + damping * damping)
        coordinates = Vt[:k].T @ (gains * (U[:, :k].T @ error))
    else:
        coordinates = Vt[:rank].T @ ((U[:, :rank].T @ error) / s[:rank])
    return coordinates, Vt[rank:].T


class RecursiveSolver(Solver):
    """Set-based task-priority recursion with exact null-space projectors.

    Args:
        damping: :math:`\\lambda \\ge 0`; 0 gives the exact pseudo-inverse.
        rank_tolerance: Absolute singular-value cut-off of the projected Jacobians: directions
            with :math:`\\sigma \\le` tol are treated as exhausted (zero step, kept in the null
            space).
        max_passes: Cap on recursion passes; None means ``m_inequality + 1`` (always enough,
            as activation is monotone). Hitting a smaller cap gives status ``"failed"``.
        activation_tolerance: A set-based row is activated when the predicted value leaves its
            set by more than this.
        tolerance: Residual below which a level counts as met (reports).

    Raises:
        SolverSettingsError: a setting out of range.
    """

    def __init__(
        self,
        damping: float = 0.0,
        rank_tolerance: float = 1e-9,
        max_passes: int | None = None,
        activation_tolerance: float = 1e-9,
        tolerance: float = 1e-6,
    ) -> None:
        self.damping = check_nonnegative("damping", damping)
        self.rank_tolerance = check_nonnegative("rank_tolerance", rank_tolerance, strict=True)
        self.activation_tolerance = check_nonnegative("activation_tolerance", activation_tolerance)
        self.tolerance = check_nonnegative("tolerance", tolerance)
        if max_passes is not None and (int(max_passes) != max_passes or max_passes < 1):
            raise SolverSettingsError(f"max_passes must be an integer >= 1, got {max_passes!r}")
        self.max_passes = None if max_passes is None else int(max_passes)

    @property
    def name(self) -> str:
        return "recursive"

    def solve(self, levels: Sequence[Level]) -> SolveResult:
        """Solve the hierarchy by the set-based recursion (see module docstring)."""
        started = time.perf_counter()
        n = check_levels(levels)
        level_list = list(levels)
        stacked = stack_levels(level_list, n)
        A_all, lower_all, upper_all, equality_all, bounds = stacked
        slices = [slice(bounds[i], bounds[i + 1]) for i in range(len(level_list))]
        inequality_all = ~equality_all
        any_inequality = bool(inequality_all.any())
        # levels of equality rows only are always fully active: no per-pass row selection
        if any_inequality:
            mixed = [bool(flag) for flag in per_level(np.logical_or, inequality_all, bounds)]
        else:
            mixed = [False] * len(level_list)
        active = equality_all.copy()
        target = np.where(equality_all, lower_all, 0.0)
        # activation is monotone: m_inequality + 1 passes always suffice
        max_passes = self.max_passes or (int(inequality_all.sum()) + 1 if any_inequality else 1)

        count = len(level_list)
        # null-space basis after each level; None stands for the identity (nothing active yet),
        # so that the products with it are skipped (exact: they would reproduce their operand)
        dq_after: list[FloatArray] = [np.zeros(n)] * count
        basis_after: list[FloatArray | None] = [None] * count
        dq = np.zeros(n)
        start, passes, failure = 0, 0, ""
        try:
            while True:
                dq = np.zeros(n) if start == 0 else dq_after[start - 1]
                basis = None if start == 0 else basis_after[start - 1]
                for index in range(start, count):
                    if basis is not None and basis.shape[1] == 0:
                        # null space exhausted: no lower level can move dq in this pass
                        dq_after[index:] = [dq] * (count - index)
                        basis_after[index:] = [basis] * (count - index)
                        break
                    rows = slices[index]
                    selected = active[rows] if mixed[index] else None
                    if selected is None or selected.all():
                        J = A_all[rows]
                        error = target[rows] - J @ dq
                    elif selected.any():
                        J = A_all[rows][selected]
                        error = target[rows][selected] - J @ dq
                    else:
                        dq_after[index], basis_after[index] = dq, basis
                        continue
                    if basis is None:
                        delta, basis = _identity_step(
                            J, error, damping=self.damping, rank_tolerance=self.rank_tolerance
                        )
                    else:
                        delta, basis = prioritized_step(
                            J,
                            error,
                            basis,
                            damping=self.damping,
                            rank_tolerance=self.rank_tolerance,
                        )
                    dq = dq + delta
                    dq_after[index], basis_after[index] = dq, basis
                passes += 1
                if not all_finite(dq):
                    failure = f"non-finite velocity in pass {passes}"
                    break
                if not any_inequality:
                    break
                candidates = inequality_all & ~active
                if not candidates.any():
                    break
                value = A_all @ dq
                below = candidates & (value < lower_all - self.activation_tolerance)
                above = candidates & (value > upper_all + self.activation_tolerance)
                violated = below | above
                if not violated.any():
                    break
                if passes >= max_passes:
                    failure = (
                        f"max_passes = {max_passes} reached with "
                        f"{int(violated.sum())} set-based rows still leaving their sets"
                    )
                    break
                active |= violated
                target[below] = lower_all[below]
                target[above] = upper_all[above]
                first_row = int(np.flatnonzero(violated)[0])
                start = bisect.bisect_right(bounds, first_row) - 1
        except np.linalg.LinAlgError as error:
            failure = f"SVD failed in pass {passes + 1}: {error}"
        if failure and not np.isfinite(dq).all():
            finite = [step for step in dq_after if np.isfinite(step).all()]
            dq = finite[-1] if finite else np.zeros(n)
        return build_result(
            level_list,
            dq,
            solver=self.name,
            tolerance=self.tolerance,
            started=started,
            iterations=passes,
            failure=failure,
            stacked=stacked,
        )
