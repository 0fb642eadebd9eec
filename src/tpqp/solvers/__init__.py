"""Hierarchical solvers: priority-ordered :class:`~tpqp.levels.Level` in, velocity out.

Two solvers share one interface (:class:`Solver`, :class:`SolveResult`):

- :class:`RecursiveSolver`: the set-based Siciliano-Slotine recursion of the paper (eq. 5),
  with the tangent-cone activation of Moe et al. 2016 (default) or the paper's
  (``activation="paper"``);
- :class:`HQPSolver`: a lexicographic cascade of QPs (proxsuite or any qpsolvers backend).

See ``docs/solvers.md`` for the theory and where the two differ.
"""

from __future__ import annotations

from typing import Any

from tpqp.errors import UnknownBackendError
from tpqp.solvers.base import LevelReport, Solver, SolveResult
from tpqp.solvers.hqp import HQPSolver
from tpqp.solvers.recursive import RecursiveSolver, SolverSettingsError

__all__ = [
    "HQPSolver",
    "LevelReport",
    "RecursiveSolver",
    "SOLVER_NAMES",
    "SolveResult",
    "Solver",
    "SolverSettingsError",
    "make_solver",
]

_SOLVERS: dict[str, type[Solver]] = {"recursive": RecursiveSolver, "hqp": HQPSolver}
SOLVER_NAMES: tuple[str, ...] = tuple(_SOLVERS)


def make_solver(name: str, **settings: Any) -> Solver:
    """Build a solver by name.

    Args:
        name: ``"recursive"`` or ``"hqp"`` (case-insensitive).
        **settings: Keyword arguments of the solver class (e.g. ``damping=0.05``,
            ``activation="paper"`` for ``"recursive"``, ``backend="daqp"`` for ``"hqp"``).

    Raises:
        UnknownBackendError: ``name`` is not a known solver (the message lists the valid ones),
            or ``backend`` is not an installed QP backend.
        TypeError: a setting that the solver does not take.
    """
    key = str(name).strip().lower()
    if key not in _SOLVERS:
        raise UnknownBackendError(
            f"unknown solver {name!r}; valid solvers: {', '.join(SOLVER_NAMES)}"
        )
    return _SOLVERS[key](**settings)
