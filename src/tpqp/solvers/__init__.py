"""Hierarchical solvers: priority-ordered :class:`~tpqp.levels.Level` in, velocity out.

Two solvers share one interface (:class:`Solver`, :class:`SolveResult`):

- :class:`RecursiveSolver`: the set-based Siciliano-Slotine recursion of the paper (eq. 5),
  with the tangent-cone activation of Moe et al. 2016 (default) or the paper's
  (``activation="paper"``);
- :class:`HQPSolver`: a lexicographic cascade of QPs (proxsuite or any qpsolvers backend).

See ``docs/solvers.md`` for the theory and where the two differ.
"""

from __future__ import annotations

import difflib
import inspect
from typing import Any

from tpqp.errors import UnknownBackendError, UnknownSettingError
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
    "UnknownSettingError",
    "make_solver",
    "solver_settings",
]

_SOLVERS: dict[str, type[Solver]] = {"recursive": RecursiveSolver, "hqp": HQPSolver}
SOLVER_NAMES: tuple[str, ...] = tuple(_SOLVERS)


def solver_settings(name: str) -> tuple[str, ...]:
    """The settings (keyword arguments) that solver ``name`` takes, in signature order.

    Raises:
        UnknownBackendError: ``name`` is not a known solver.
    """
    parameters = inspect.signature(_solver_class(name).__init__).parameters
    return tuple(setting for setting in parameters if setting != "self")


def _key(name: str) -> str:
    """A solver name as :data:`SOLVER_NAMES` spells it (names are case-insensitive)."""
    return str(name).strip().lower()


def _solver_class(name: str) -> type[Solver]:
    if _key(name) not in _SOLVERS:
        raise UnknownBackendError(
            f"unknown solver {name!r}; valid solvers: {', '.join(SOLVER_NAMES)}"
        )
    return _SOLVERS[_key(name)]


def make_solver(name: str, **settings: Any) -> Solver:
    """Build a solver by name.

    Args:
        name: ``"recursive"`` or ``"hqp"`` (case-insensitive).
        **settings: Keyword arguments of the solver class (e.g. ``damping=0.05``,
            ``activation="paper"`` for ``"recursive"``, ``backend="daqp"`` for ``"hqp"``).

    Raises:
        UnknownBackendError: ``name`` is not a known solver (the message lists the valid ones),
            or ``backend`` is not an installed QP backend.
        UnknownSettingError: a setting that the solver does not take (also a ``TypeError``;
            the message suggests the nearest valid name and lists them all).
        SolverSettingsError: a setting out of range or of the wrong type.
    """
    solver_class = _solver_class(name)
    valid = solver_settings(name)
    unknown = [setting for setting in settings if setting not in valid]
    if unknown:
        close = difflib.get_close_matches(unknown[0], valid, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        plural = "s" if len(unknown) > 1 else ""
        raise UnknownSettingError(
            f"solver {_key(name)!r} has no setting{plural} {', '.join(map(repr, unknown))}"
            f"{hint}; valid settings: {', '.join(valid)}"
        )
    return solver_class(**settings)
