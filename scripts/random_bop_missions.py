"""Seeded random BOP missions with straight legs: how often each solver completes them.

Each mission starts where ``bop`` starts and visits four random inspection viewpoints, each
4.3-6.5 m from the stack centre (uniform radius and bearing, the tool at the depth of the
``bop`` viewpoints) with the vehicle facing the centre, in the order drawn, on straight legs;
``--intervention`` appends the intervention of the bundled ``bop`` (panel stand-off, pre-grasp,
grasp and valve turn, retreat). The same mission and random-noise seed is run with every solver:

    python scripts/random_bop_missions.py --missions 20
    python scripts/random_bop_missions.py --missions 5 --intervention --solvers recursive hqp

Solvers: ``recursive`` (the default tangent-cone activation), ``paper`` (the paper's activation,
``RecursiveSolver(activation="paper")``) and ``hqp``. Prints one line per mission and, per
solver, the missions completed (every waypoint reached) and the steps in collision.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np
import yaml

from tpqp.mission import Mission, mission_from_dict
from tpqp.resources import missions_dir
from tpqp.simulate import simulate
from tpqp.solvers import HQPSolver, RecursiveSolver, Solver

RADIUS_RANGE = (4.3, 6.5)  # [m] viewpoint distance from the stack centre (horizontal)
VIEWPOINTS = 4


def make_solver(name: str) -> Solver:
    if name == "recursive":
        return RecursiveSolver()
    if name == "paper":
        return RecursiveSolver(activation="paper")
    if name == "hqp":
        return HQPSolver()
    raise SystemExit(f"unknown solver {name!r}: choose recursive, paper or hqp")


def random_mission(seed: int, intervention: bool) -> Mission:
    """The bundled ``bop`` with its inspection viewpoints replaced by four random ones."""
    base: dict[str, Any] = yaml.safe_load((missions_dir() / "bop.yaml").read_text())
    inspection = [w for w in base["waypoints"] if w["kind"] == "inspection"]
    depth = float(np.median([w["position"][2] for w in inspection]))
    rng = np.random.default_rng(seed)
    waypoints = []
    for index in range(VIEWPOINTS):
        radius = rng.uniform(*RADIUS_RANGE)
        bearing = rng.uniform(-math.pi, math.pi)
        x, y = radius * math.cos(bearing), radius * math.sin(bearing)
        yaw = math.atan2(-y, -x)  # facing the centre (NED: yaw about z down)
        waypoints.append(
            {
                "name": f"view{index}",
                "kind": "inspection",
                "position": [x, y, depth],
                "quaternion": [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)],
            }
        )
    if intervention:
        names = [w["name"] for w in base["waypoints"]]
        waypoints += base["waypoints"][names.index("panel_standoff") :]
    data = dict(base, name=f"random_bop_{seed}", waypoints=waypoints)
    data["description"] = f"random BOP mission, seed {seed}"
    return mission_from_dict(data)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", type=int, default=20, help="number of missions")
    parser.add_argument("--first-seed", type=int, default=0, help="seed of the first mission")
    parser.add_argument("--intervention", action="store_true", help="append bop's intervention")
    parser.add_argument("--solvers", nargs="+", default=["recursive", "paper", "hqp"])
    args = parser.parse_args(argv)
    totals = {name: [0, 0] for name in args.solvers}
    for seed in range(args.first_seed, args.first_seed + args.missions):
        mission = random_mission(seed, args.intervention)
        cells = []
        for name in args.solvers:
            summary = simulate(mission, solver=make_solver(name), seed=seed).summary
            done = bool(summary["all_reached"])
            totals[name][0] += done
            totals[name][1] += int(summary["collisions"])
            reached = f"{summary['waypoints_reached']}/{summary['waypoints_total']}"
            cells.append(f"{name} {reached} coll {summary['collisions']}")
        print(f"seed {seed:3d}: " + " | ".join(cells), flush=True)
    print(f"\n{args.missions} missions (seeds {args.first_seed}..{seed}):")
    for name, (done, collisions) in totals.items():
        print(f"  {name:10s} completed {done:3d}   collision steps {collisions}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
