"""Lexicographic comparison of the two solvers on the states a mission visits.

Runs a bundled mission with the recursion, compiles the default hierarchy at every
``--stride``-th control step of each mode (the controller set up as the mission had it, see
``benchmarks/solve_times.py``), solves each with ``RecursiveSolver()`` and ``HQPSolver()`` and
counts the states where the recursion's residual vector is lexicographically worse, better or
equal (first level whose residuals differ by more than ``1e-6`` relative), with the level
where they part::

    python scripts/compare_on_logged_states.py [--stride 3]
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import solve_times  # noqa: E402

from tpqp.solvers import HQPSolver, RecursiveSolver  # noqa: E402

TOLERANCE = 1e-6


def first_difference(first: np.ndarray, second: np.ndarray) -> int:
    """Index of the first level whose residuals differ (relative), -1 when none does."""
    for index, (a, b) in enumerate(zip(first, second, strict=True)):
        if abs(a - b) > TOLERANCE * max(1.0, a, b):
            return index
    return -1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stride", type=int, default=3, help="every n-th control step")
    args = parser.parse_args()
    run = solve_times.logged_run("recursive")
    robot = run.controller.robot
    recursion, hqp = RecursiveSolver(), HQPSolver()
    for mode in (1, 2):
        levels = solve_times.prepare(run, robot, mode, args.stride).levels
        outcome: collections.Counter[str] = collections.Counter()
        parting: collections.Counter[str] = collections.Counter()
        gaps = []
        for stack in levels:
            a = np.array(recursion.solve(stack).residuals)
            b = np.array(hqp.solve(stack).residuals)
            index = first_difference(a, b)
            if index < 0:
                outcome["equal"] += 1
                continue
            worse = a[index] > b[index]
            outcome["recursion worse" if worse else "recursion better"] += 1
            parting[stack[index].name] += 1
            if worse:
                gaps.append(a[index] - b[index])
        gap = f", median gap {np.median(gaps):.3g}" if gaps else ""
        print(
            f"mode {mode}: {len(levels)} states, {dict(outcome)}{gap}; parting at {dict(parting)}"
        )


if __name__ == "__main__":
    main()
