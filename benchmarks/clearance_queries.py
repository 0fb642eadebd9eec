"""Time the clearance monitor's queries of a mission run, replayed on the same placements.

Runs the mission once, records every ``clearance`` call of its clearance monitor (placements,
reach, exclusion balls and the answer), then replays them through a fresh
:class:`tpqp.obstacles.ClearanceQuery` several times, checking that each answer is the one
recorded. Run it with ``PYTHONPATH`` set to one source tree, then another (alternately, on a
shared machine) to compare two versions of the judge on the same queries::

    PYTHONPATH=src .venv/bin/python benchmarks/clearance_queries.py bop --solver recursive
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

import tpqp
import tpqp.simulation.clearance_monitor as monitor_module
from tpqp.obstacles import ClearanceQuery, PlacedGeometries
from tpqp.simulation.run import load_mission, mission_scene, simulate


def record_queries(mission: str, solver: str) -> list[tuple[Any, ...]]:
    """The monitor's clearance calls of one run: (placements, reach, exclude, answer)."""
    calls: list[tuple[Any, ...]] = []
    measured = monitor_module.clearance

    def recorded(octree: Any, placements: Any, max_distance: float, exclude: Any) -> Any:
        answer = measured(octree, placements, max_distance=max_distance, exclude=exclude)
        copied = PlacedGeometries(
            placements.names, placements.geometries,
            placements.rotations.copy(), placements.translations.copy(),
        )  # fmt: skip
        calls.append((copied, max_distance, exclude, answer))
        return answer

    monitor_module.clearance = recorded  # type: ignore[assignment]
    try:
        simulate(mission, solver=solver)
    finally:
        monitor_module.clearance = measured  # type: ignore[assignment]
    return calls


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", nargs="?", default="bop")
    parser.add_argument("--solver", default="recursive", choices=["recursive", "hqp"])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    calls = record_queries(args.mission, args.solver)
    query = ClearanceQuery(mission_scene(load_mission(args.mission)).octree)
    for placements, reach, exclude, _ in calls[:20]:  # warm-up
        query.query(placements, reach, exclude)
    different = 0
    for placements, reach, exclude, answer in calls:
        got = query.query(placements, reach, exclude)
        different += not (
            got.distance == answer.distance
            and got.lower_bound == answer.lower_bound
            and got.in_range == answer.in_range
            and got.geometry == answer.geometry
            and np.array_equal(got.point_on_geometry, answer.point_on_geometry, equal_nan=True)
        )
    per_query = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        for placements, reach, exclude, _ in calls:
            query.query(placements, reach, exclude)
        per_query.append((time.perf_counter() - start) / len(calls) * 1e6)
    print(
        f"{tpqp.__file__}: {args.mission} {args.solver}, {len(calls)} monitor queries, "
        f"{different} answers differ from the run's; us per query: "
        f"{' '.join(f'{value:.0f}' for value in per_query)} (min {min(per_query):.0f})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
