"""What each rule of the default recursion buys: every rule switched off in turn, measured.

Usage::

    python benchmarks/recursion_rules.py --count 2000 --missions bop,bop_corner,trap

The recursion runs on its Python reference path (``RecursiveSolver`` with ``_reference =
True``; ``tests/test_recursive_reuse.py`` checks that it takes the compiled search's decisions,
bit for bit), with one rule replaced by a no-op:

* ``let_go``: letting go of a held row whose multiplier has the wrong sign
  (``_wrong_signed_held_row``);
* ``exchanges``: exchanging a dependent violated row for a row it depends on (``_exchange``);
* ``settle``: activating the dependent rows still outside, each in its level (``_settle``'s
  trial; the stranded-row report stays);
* ``exact_active_set``: the exact (DAQP) active set of a stranded level (``_repair``);
* ``projection``: the last-resort projection on a first level's sets (``_project``).

``none`` is the default recursion, ``exact_active_set+projection`` both last resorts of a
stranded level off, and ``paper`` the paper's rule (no stages, no release test).
Per variant, on the random stacks of ``tests/fuzz_stacks.py`` (seeds 0 to count - 1): the
feasible first levels left by more than 1e-6, the solves whose residual vector is
lexicographically worse than the HQP's by more than 1e-6 at the first level where they
differ, the ``suboptimal`` statuses; and per bundled mission (seed 0): waypoints reached,
steps in collision and the minimum clearance. Results print as a Markdown table.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fuzz_stacks import first_level_violated, stack_from_seed  # noqa: E402

from tpqp.solvers import HQPSolver, RecursiveSolver  # noqa: E402

LEXICOGRAPHIC_TOLERANCE = 1e-6


def _no_let_go(self: RecursiveSolver, *args: Any) -> int:
    return -1


def _no_exchange(self: RecursiveSolver, *args: Any) -> tuple[bool, int]:
    return False, 0


def _no_settle(self: RecursiveSolver, problem: Any, activity: Any, state: Any) -> Any:
    return self._stranded(problem, state, np.zeros_like(activity.active)), 0


def _no_repair(
    self: RecursiveSolver, problem: Any, activity: Any, state: Any, passes: int, stranded: Any
) -> Any:
    return passes, activity, stranded


def _no_projection(self: RecursiveSolver, problem: Any, state: Any, stranded: Any) -> Any:
    return stranded, -1


RULES: dict[str, tuple[str, Callable[..., Any]] | None] = {
    "none": None,
    "let_go": ("_wrong_signed_held_row", _no_let_go),
    "exchanges": ("_exchange", _no_exchange),
    "settle": ("_settle", _no_settle),
    "exact_active_set": ("_repair", _no_repair),
    "projection": ("_project", _no_projection),
}


#: The variants measured: one rule off each, the two last resorts of a first level together,
#: and the paper's rule.
VARIANTS = (*RULES, "exact_active_set+projection", "paper")


def solver_without(variant: str) -> RecursiveSolver:
    """The reference recursion with the rules of ``variant`` switched off (``a+b``: both;
    ``paper``: the paper's rule)."""
    if variant == "paper":
        solver = RecursiveSolver(activation="paper")
    else:
        solver = RecursiveSolver()
        for rule in variant.split("+"):
            switch = RULES[rule]
            if switch is not None:
                method, replacement = switch
                setattr(solver, method, replacement.__get__(solver))
    solver._reference = True
    return solver


def lexicographically_worse(mine: np.ndarray, other: np.ndarray) -> bool:
    for a, b in zip(mine.tolist(), other.tolist(), strict=True):
        if abs(a - b) > LEXICOGRAPHIC_TOLERANCE * max(1.0, a, b):
            return a > b
    return False


def fuzz_figures(variants: Sequence[str], count: int) -> dict[str, dict[str, int]]:
    hqp = HQPSolver()
    figures = {rule: {"violated": 0, "worse": 0, "suboptimal": 0} for rule in variants}
    solvers = {rule: solver_without(rule) for rule in variants}
    for seed in range(count):
        stack = stack_from_seed(seed)
        reference = hqp.solve(stack.levels).residuals
        for rule, solver in solvers.items():
            result = solver.solve(stack.levels)
            figures[rule]["violated"] += first_level_violated(stack, result.dq)
            figures[rule]["worse"] += lexicographically_worse(result.residuals, reference)
            figures[rule]["suboptimal"] += result.status == "suboptimal"
    return figures


def mission_figures(variants: Sequence[str], missions: Sequence[str]) -> dict[str, list[str]]:
    from tpqp.simulation import simulate

    cells: dict[str, list[str]] = {rule: [] for rule in variants}
    for mission in missions:
        for rule in variants:
            summary = simulate(mission, solver=solver_without(rule), seed=0).summary
            cells[rule].append(
                f"{summary['waypoints_reached']}/{summary['waypoints_total']}, "
                f"{summary['collisions']}, {summary['min_clearance_m']:.3f} m"
            )
    return cells


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=2000, help="fuzz stacks (seeds 0..count-1)")
    parser.add_argument(
        "--missions", default="bop,bop_corner,trap", help="comma-separated bundled missions"
    )
    args = parser.parse_args(argv)
    variants = list(VARIANTS)
    missions = [name for name in args.missions.split(",") if name]
    fuzz = fuzz_figures(variants, args.count)
    runs = mission_figures(variants, missions)
    header = [
        "rule off",
        f"feasible first levels violated ({args.count} stacks)",
        "worse than the HQP",
        "suboptimal",
        *[f"`{name}`: waypoints, collisions, min clearance" for name in missions],
    ]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for rule in variants:
        row = [f"`{rule}`", *map(str, fuzz[rule].values()), *runs[rule]]
        print("| " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
