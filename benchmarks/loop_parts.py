"""Where a run's wall time goes: set-up, control steps, clearance monitor and the rest of the loop.

Run ``python benchmarks/loop_parts.py [--mission bop] [--solver recursive] [--runs 3]``; it
prints one JSON line: the medians over the runs (after one untimed run that loads every
kernel) of ``wall_s`` (the summary's, as ``tpqp run`` reports it), ``setup_s`` (``wall_s``
less the loop: loading the mission, the checks against the scene, the controller, the
summary), and, per control step in microseconds, ``step_us`` (``Controller.step``),
``clearance_us`` (``ClearanceMonitor.measure``) and ``rest_us`` (everything else the loop does
each step: the state, the reference, the trap detector, the log, the integration). The parts
are thread CPU times (``time.thread_time_ns``): on a shared machine they wait less on the other
processes than wall times do; ``wall_s`` and ``setup_s`` are wall times.

The three timed methods are wrapped for the script's runs only. To compare two versions of the
code, run the script alternately with each on ``PYTHONPATH`` (in separate processes), a few
times each: timings on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence
from typing import Any

import tpqp
from tpqp.controller import Controller
from tpqp.robot import RobotState
from tpqp.simulation import run as simulate_module
from tpqp.simulation.clearance_monitor import ClearanceMonitor
from tpqp.simulation.loop import MissionLoop


def loop_parts(mission: str, solver: str, runs: int) -> dict[str, float]:
    """The medians described in the module docstring."""
    clock = time.thread_time_ns
    totals = {"step": 0, "clearance": 0, "loop": 0, "loop_wall": 0, "steps": 0}
    step, measure, run = Controller.step, ClearanceMonitor.measure, MissionLoop.run

    def timed_step(self: Controller, state: RobotState) -> Any:
        start = clock()
        output = step(self, state)
        totals["step"] += clock() - start
        totals["steps"] += 1
        return output

    def timed_measure(self: ClearanceMonitor, state: RobotState) -> tuple[float, bool]:
        start = clock()
        answer = measure(self, state)
        totals["clearance"] += clock() - start
        return answer

    def timed_run(self: MissionLoop) -> None:
        start, wall_start = clock(), time.perf_counter_ns()
        run(self)
        totals["loop"] += clock() - start
        totals["loop_wall"] += time.perf_counter_ns() - wall_start

    samples: dict[str, list[float]] = {}
    Controller.step = timed_step  # type: ignore[method-assign]
    ClearanceMonitor.measure = timed_measure  # type: ignore[method-assign]
    MissionLoop.run = timed_run  # type: ignore[method-assign]
    try:
        simulate_module.simulate(mission, solver=solver)  # loads the kernels, untimed
        for _ in range(runs):
            totals.update(step=0, clearance=0, loop=0, loop_wall=0, steps=0)
            wall = simulate_module.simulate(mission, solver=solver).summary["wall_s"]
            steps = max(totals["steps"], 1)
            rest = totals["loop"] - totals["step"] - totals["clearance"]
            for key, value in (
                ("wall_s", wall),
                ("setup_s", wall - totals["loop_wall"] / 1e9),
                ("steps", float(totals["steps"])),
                ("step_us", totals["step"] / steps / 1e3),
                ("clearance_us", totals["clearance"] / steps / 1e3),
                ("rest_us", rest / steps / 1e3),
            ):
                samples.setdefault(key, []).append(value)
    finally:
        Controller.step = step  # type: ignore[method-assign]
        ClearanceMonitor.measure = measure  # type: ignore[method-assign]
        MissionLoop.run = run  # type: ignore[method-assign]
    return {key: float(statistics.median(values)) for key, values in samples.items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default="bop", help="bundled mission name or YAML path")
    parser.add_argument("--solver", default="recursive", choices=["recursive", "hqp"])
    parser.add_argument("--runs", type=int, default=3, help="timed runs of the mission")
    args = parser.parse_args(argv)
    figures = loop_parts(args.mission, args.solver, max(args.runs, 1))
    rounded = {key: round(value, 3 if key.endswith("_s") else 1) for key, value in figures.items()}
    print(json.dumps({"tpqp": tpqp.__file__, "solver": args.solver, **rounded}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
