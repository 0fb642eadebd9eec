"""The recursion's time per solve on the ``bop`` mission's logged stacks, by passes.

Run ``python benchmarks/recursion_fixed_cost.py [--stride 1] [--repeat 5]``; it prints one JSON
line. The stacks are the compiled levels of every ``stride``-th logged control step of the
recursive run of ``bop`` (``solve_times.logged_run``), per mode. Each stack is solved
``repeat`` times in trajectory order, each round by a fresh ``RecursiveSolver`` after a warm-up
on the first 50 stacks; a stack's time is its fastest solve in thread CPU time (another
process on the machine does not count in it, a loaded machine still slows the caches), and the
figures are medians over the stacks: all of them, and those that end after each number of
passes (``iterations``). One pass is the fixed cost of a solve: the checks, the stacking, the
compiled search and the reports; each pass beyond adds its recursion and its scans.

For the part of the fixed cost that is the compiled call, ``search_us_one_pass`` is the median
time of the solver's call of ``recursion_search.activation_search`` alone
(``RecursiveSolver._activate`` on the first pass) on the one-pass stacks, with the stacked
arrays made beforehand; the one-pass ``median_us`` minus it is what the rest of a solve costs.

It explains ``solve_times.py``'s control-step figures rather than replacing them: nothing is
alternated with Pink here, so compare two versions by running this script with each in turn
(``PYTHONPATH`` at each one's ``src``; it runs on versions before the stack layouts too).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from typing import TypeVar

from solve_times import apply_tick, logged_run

from tpqp.levels import Level
from tpqp.solvers import RecursiveSolver, recursion_state
from tpqp.solvers.recursion_state import Activity, PackedState, StackedProblem

WARM_UP = 50  # stacks solved untimed first (the kernels' cache load)
T = TypeVar("T")


def logged_stacks(stride: int) -> dict[int, list[list[Level]]]:
    """The compiled levels of every ``stride``-th logged step of ``bop``, per mode."""
    run = logged_run("recursive")
    controller = run.controller
    stacks: dict[int, list[list[Level]]] = {}
    for mode in (1, 2):
        ticks = [tick for tick in run.ticks if tick.mode == mode][::stride]
        stacks[mode] = []
        for tick in ticks:
            apply_tick(controller, tick)
            state = controller.robot.state(tick.q)
            stacks[mode].append(list(controller.stack.compile(state).levels))
    return stacks


def _fastest(call: Callable[[T], object], argument: T, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.thread_time()
        call(argument)
        best = min(best, time.thread_time() - start)
    return best


def solve_figures(stacks: Sequence[list[Level]], repeat: int) -> dict[str, object]:
    """Median solve time [us] over ``stacks`` and per pass count, with the counts."""
    warm = RecursiveSolver()
    for levels in stacks[:WARM_UP]:
        warm.solve(levels)
    best = [float("inf")] * len(stacks)
    passes = [0] * len(stacks)
    for round_ in range(repeat):
        solver = RecursiveSolver()
        for index, levels in enumerate(stacks):
            start = time.thread_time()
            result = solver.solve(levels)
            best[index] = min(best[index], time.thread_time() - start)
            if round_ == 0:
                passes[index] = result.iterations
    groups: dict[int, list[float]] = defaultdict(list)
    for seconds, count in zip(best, passes, strict=True):
        groups[count].append(seconds)
    return {
        "stacks": len(stacks),
        "median_us": statistics.median(best) * 1e6,
        "by_passes": {
            str(count): {"stacks": len(times), "median_us": statistics.median(times) * 1e6}
            for count, times in sorted(groups.items())
        },
    }


def _arrays(levels: list[Level]) -> tuple[StackedProblem, Activity, PackedState]:
    """The stacked problem, the activity and the packed state of a solve of ``levels``, as
    the solver makes them (also before the layouts: the script runs on older versions)."""
    n = levels[0].A.shape[1]
    layout_class = getattr(recursion_state, "StackLayout", None)
    if layout_class is None:
        problem = StackedProblem(levels, n)
        return (
            problem,
            Activity.blank(problem.A.shape[0]),
            recursion_state.blank_packed(problem.count, n),
        )
    layout = layout_class(tuple(level.A.shape[0] for level in levels), n)
    problem = StackedProblem(levels, n, layout)
    return problem, Activity.blank(problem.A.shape[0], layout.activity), layout.packed


def search_us(stacks: Sequence[list[Level]], repeat: int) -> float:
    """Median time [us] of the compiled call alone on ``stacks`` (arrays made beforehand)."""
    solver = RecursiveSolver()
    prepared = [_arrays(levels) for levels in stacks]

    def call(entry: tuple[StackedProblem, Activity, PackedState]) -> None:
        problem, activity, packed = entry
        solver._activate(problem, activity, None, 0, packed, first_pass=True)

    return statistics.median(_fastest(call, entry, repeat) for entry in prepared) * 1e6


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stride", type=int, default=1, help="every stride-th logged step")
    parser.add_argument("--repeat", type=int, default=5, help="solves of each stack")
    arguments = parser.parse_args(argv)
    if arguments.stride < 1 or arguments.repeat < 1:
        parser.error("--stride and --repeat must be >= 1")
    stacks = logged_stacks(arguments.stride)
    figures: dict[str, object] = {"stride": arguments.stride, "repeat": arguments.repeat}
    solver = RecursiveSolver()
    for mode, mode_stacks in stacks.items():
        entry = solve_figures(mode_stacks, arguments.repeat)
        one_pass = [levels for levels in mode_stacks if solver.solve(levels).iterations == 1]
        entry["search_us_one_pass"] = (
            search_us(one_pass, 3 * arguments.repeat) if one_pass else None
        )
        figures[f"mode{mode}"] = entry
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
