"""Per-task compile times of the control step on the logged ticks of a mission.

Run ``python benchmarks/compile_parts.py [--mission bop] [--solver recursive] [--rounds 3]``;
it prints one JSON line of medians in microseconds: ``state.modeM`` (``robot.state(q)``),
``<task>.modeM`` (each enabled task's ``compile``, the obstacle tasks as ``obstacles``),
``compile.modeM`` (``TaskStack.compile``) and ``step.modeM`` (``Controller.step`` with a fresh
solver, in trajectory order). The ticks are those of a run of the mission (see
``solve_times.logged_run``), each set up untimed with ``solve_times.apply_tick``; the garbage
collector is off while timing.

To compare two versions of the code, run the script alternately with each on ``PYTHONPATH``
(in separate processes), a few times each: timings on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import gc
import json
import time
from collections.abc import Sequence

import numpy as np
from solve_times import apply_tick, logged_run, solver_factories

import tpqp


def compile_parts(mission: str, solver: str, rounds: int) -> dict[str, float]:
    """The medians (us) described in the module docstring."""
    run = logged_run(solver, mission)
    controller = run.controller
    robot = controller.robot
    stack = controller.stack
    clock = time.perf_counter_ns
    samples: dict[str, list[int]] = {}

    def add(key: str, nanoseconds: int) -> None:
        samples.setdefault(key, []).append(nanoseconds)

    gc.disable()
    try:
        for _ in range(rounds):
            for tick in run.ticks:
                apply_tick(controller, tick)
                mode = tick.mode
                start = clock()
                state = robot.state(tick.q)
                add(f"state.mode{mode}", clock() - start)
                for name, task in stack.tasks.items():
                    if not stack.is_enabled(name):
                        continue
                    start = clock()
                    task.compile(state)
                    key = "obstacles" if name.startswith("obstacles") else name
                    add(f"{key}.mode{mode}", clock() - start)
                start = clock()
                stack.compile(state)
                add(f"compile.mode{mode}", clock() - start)
            controller.solver = solver_factories()[solver]()
            for tick in run.ticks:
                apply_tick(controller, tick)
                start = clock()
                controller.step(robot.state(tick.q))
                add(f"step.mode{tick.mode}", clock() - start)
    finally:
        gc.enable()
    return {key: float(np.median(values)) / 1e3 for key, values in sorted(samples.items())}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default="bop", help="bundled mission name or YAML path")
    parser.add_argument("--solver", default="recursive", choices=["recursive", "hqp"])
    parser.add_argument("--rounds", type=int, default=3, help="passes over the ticks")
    args = parser.parse_args(argv)
    figures = compile_parts(args.mission, args.solver, args.rounds)
    print(json.dumps({"tpqp": tpqp.__file__, **{k: round(v, 2) for k, v in figures.items()}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
