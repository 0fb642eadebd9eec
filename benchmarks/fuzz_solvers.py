"""Seeded fuzz of both solvers on random 8-column stacks (``tests/fuzz_stacks.py``).

Usage::

    python benchmarks/fuzz_solvers.py --count 10000 --seed 0

Prints, per solver: status counts (all stacks, moderate ones), median / p99 / max solve time
and solves over 5 ms (wall clock, and process CPU time, which a loaded machine disturbs less;
after an untimed warm-up that loads the kernels),
feasible first levels violated (above 1e-6, absolute and relative; all and moderate stacks)
and non-finite results; for the HQP also stacks solved with a fallback and stacks where a
solver reused across the run differs from a fresh one (above 1e-9 or status).
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fuzz_stacks import first_level_violated, stack_from_seed  # noqa: E402

from tpqp.jit import load_cached_kernels  # noqa: E402
from tpqp.solvers import HQPSolver, RecursiveSolver  # noqa: E402

SLOW = 5e-3  # [s]
WARM_UP = 20  # stacks solved untimed first, from a seed range the timed stacks never use
WARM_UP_SEED = 10**12


def warm_up() -> None:
    """Load every cached kernel and run the solvers' code paths once, with throwaway solvers:
    the first calls in a process pay the kernels' cache load (or their compile on an empty
    cache), which is not a solve time."""
    load_cached_kernels()
    for index in range(WARM_UP):
        levels = stack_from_seed(WARM_UP_SEED + index).levels
        RecursiveSolver().solve(levels)
        HQPSolver().solve(levels)


def run(count: int, seed: int) -> dict[str, dict[str, object]]:
    warm_up()
    solvers = {"recursive": RecursiveSolver(), "hqp": HQPSolver()}
    figures: dict[str, dict[str, object]] = {}
    times: dict[str, list[float]] = {name: [] for name in solvers}
    cpu: dict[str, list[float]] = {name: [] for name in solvers}  # less sensitive to load
    status: dict[str, collections.Counter[str]] = {n: collections.Counter() for n in solvers}
    moderate_status: dict[str, collections.Counter[str]] = {
        n: collections.Counter() for n in solvers
    }
    violated = {name: [0, 0] for name in solvers}  # all, moderate
    nonfinite = dict.fromkeys(solvers, 0)
    fallbacks = 0
    history = [0, 0]  # dq differs, status differs
    feasible = moderate = 0
    for index in range(count):
        stack = stack_from_seed(seed * 1_000_003 + index)
        feasible += stack.first_feasible
        moderate += stack.moderate
        for name, solver in solvers.items():
            started, started_cpu = time.perf_counter(), time.process_time()
            try:
                result = solver.solve(stack.levels)
            except Exception as error:  # counted, never expected
                status[name][f"exception {type(error).__name__}"] += 1
                continue
            times[name].append(time.perf_counter() - started)
            cpu[name].append(time.process_time() - started_cpu)
            status[name][result.status] += 1
            if stack.moderate:
                moderate_status[name][result.status] += 1
            if not (np.isfinite(result.dq).all() and np.isfinite(result.residuals).all()):
                nonfinite[name] += 1
            if first_level_violated(stack, result.dq):
                violated[name][0] += 1
                violated[name][1] += stack.moderate
            if name == "hqp":
                fallbacks += bool(getattr(result, "fallbacks", ()))
                fresh = HQPSolver().solve(stack.levels)
                history[0] += bool(np.abs(fresh.dq - result.dq).max() > 1e-9)
                history[1] += fresh.status != result.status
    for name in solvers:
        values = np.array(times[name]) * 1e3
        cpu_values = np.array(cpu[name]) * 1e3
        figures[name] = {
            "status": dict(sorted(status[name].items())),
            "status (moderate)": dict(sorted(moderate_status[name].items())),
            "median / p99 / max [ms]": (
                f"{np.median(values):.2f} / {np.percentile(values, 99):.2f} / {values.max():.2f}"
            ),
            "solves over 5 ms": int(np.count_nonzero(values > SLOW * 1e3)),
            "CPU median / p99 / max [ms]": (
                f"{np.median(cpu_values):.2f} / {np.percentile(cpu_values, 99):.2f} / "
                f"{cpu_values.max():.2f}"
            ),
            "CPU over 5 ms": int(np.count_nonzero(cpu_values > SLOW * 1e3)),
            "feasible first level violated (all / moderate)": tuple(violated[name]),
            "non-finite": nonfinite[name],
        }
    figures["hqp"]["stacks with a fallback"] = fallbacks
    figures["hqp"]["reused vs fresh: dq > 1e-9 / status"] = tuple(history)
    figures["stacks"] = {"count": count, "moderate": moderate, "first level feasible": feasible}
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=10_000, help="number of random stacks")
    parser.add_argument("--seed", type=int, default=0, help="seed of the stack sequence")
    args = parser.parse_args(argv)
    figures = run(args.count, args.seed)
    for name, table in figures.items():
        print(f"[{name}]")
        for key, value in table.items():
            print(f"  {key:48s} {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
