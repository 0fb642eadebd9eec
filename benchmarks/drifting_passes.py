"""What a solve of the drifting stacks is made of: passes, statuses, stages and time.

Run ``python benchmarks/drifting_passes.py [--count 100]``; it prints one JSON line. The stacks
are those of ``solve_times.drifting_stacks`` (4 levels, 20 binding obstacle rows, drifting
slowly), solved in order by one solver of each kind after a warm-up of 5 stacks on another,
as the benchmark's ``issue_drifting_solve`` does. Per solver: the median solve time [us],
the median and largest ``iterations`` (recursion passes; HQP stages and attempts), the count
of each status and, for the HQP, its ``stage_counts``; for the recursion, the median time per
pass [us] (the solve's median over its median pass count).

It explains the benchmark's figure rather than replacing it: the times here are not
alternated with Pink's, so read them as a breakdown on the same machine, not as ratios.
"""

from __future__ import annotations

import argparse
import gc
import json
import time
from collections.abc import Callable, Sequence

import numpy as np
from solve_times import drifting_stacks

from tpqp.simulation import default_robot
from tpqp.solvers import HQPSolver, RecursiveSolver, Solver


def drifting_passes(count: int) -> dict[str, dict[str, object]]:
    """The per-solver figures described in the module docstring."""
    stacks = drifting_stacks(default_robot(), count)
    factories: dict[str, Callable[[], Solver]] = {
        "recursive": RecursiveSolver,
        "hqp": HQPSolver,
        "recursive_paper": lambda: RecursiveSolver(activation="paper"),
    }
    figures: dict[str, dict[str, object]] = {}
    for name, factory in factories.items():
        warm = factory()
        for levels in stacks[:5]:
            warm.solve(levels)
        solver = factory()
        times, iterations, statuses = [], [], {}
        gc.disable()
        try:
            for levels in stacks:
                start = time.perf_counter_ns()
                result = solver.solve(levels)
                times.append(time.perf_counter_ns() - start)
                iterations.append(result.iterations)
                statuses[result.status] = statuses.get(result.status, 0) + 1
        finally:
            gc.enable()
        median_us = float(np.median(times)) / 1e3
        entry: dict[str, object] = {
            "median_us": median_us,
            "iterations_median": float(np.median(iterations)),
            "iterations_max": int(max(iterations)),
            "statuses": statuses,
        }
        if isinstance(solver, RecursiveSolver):
            entry["us_per_pass"] = median_us / max(float(np.median(iterations)), 1.0)
        if isinstance(solver, HQPSolver):
            entry["stage_counts"] = dict(solver.stage_counts)
        figures[name] = entry
    return figures


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=100, help="drifting stacks (default 100)")
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error("--count must be >= 1")
    print(json.dumps({"stacks": args.count, "solvers": drifting_passes(args.count)}))


if __name__ == "__main__":
    main()
