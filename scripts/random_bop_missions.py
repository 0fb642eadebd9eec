"""Seeded random inspection missions around the BOP, and their success with each route choice.

A mission has ``viewpoints`` viewpoints of the tool (arm stowed, vehicle facing the stack) at
random azimuths, 4.3 to 6.5 m from the stack axis and 0 to 2 m deep; consecutive viewpoints
lie 90 to 170 degrees apart around the stack, so most legs cross it. A viewpoint is drawn again
while the robot there (arm stowed) would have its mode-1 spheres within ``VIEWPOINT_CLEARANCE``
of the mode-1 obstacle model: the obstacle task's velocity dampers slow the final approach to
such a viewpoint to a crawl or hold the robot out, whatever the route (measured: 1 of 20
missions timed out 0.17 m short of one, 4.4 m from the axis towards a frame corner). The steps
alternate their sense of turn: the vehicle's yaw joint stops at +-2 pi, and a mission that
winds further round the stack than that cannot be followed on any route (measured: 2 of 20
missions with random senses timed out at the yaw limit).

    python scripts/random_bop_missions.py --missions 20 --routes direct auto
    python scripts/random_bop_missions.py --routes direct --solvers recursive paper hqp

prints, per solver and route choice, how many missions completed with no collision. Solvers:
``recursive`` (the default tangent-cone activation), ``paper`` (the paper's activation,
``RecursiveSolver(activation="paper")``) and ``hqp``.
"""

from __future__ import annotations

import argparse
import math
import time
from functools import cache

import numpy as np

from tpqp.mission import Mission, mission_from_dict
from tpqp.solvers import RecursiveSolver, Solver
from tpqp.solvers import make_solver as tpqp_make_solver

START = [9.0, 0.0, 0.3, math.pi, 0.0, 0.0, 0.0, 0.0]
VIEWPOINT_CLEARANCE = 0.3  # [m] mode-1 sphere clearance a viewpoint needs (half the activation)


@cache
def _mode1_clearance():
    """Clearance of the stowed robot's mode-1 spheres to the BOP's mode-1 obstacles at a tool
    viewpoint facing the stack."""
    from tpqp.controller import ControllerSettings, mode_obstacles
    from tpqp.scenes import load_scene
    from tpqp.simulation import default_robot

    robot = default_robot()
    data = mode_obstacles(robot, load_scene("bop").octree, 1, ControllerSettings())
    tool_offset = robot.state(np.zeros(robot.nq)).frame_position("tool")

    def clearance(tool: np.ndarray, yaw: float) -> float:
        rotation = np.array(
            [[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0, 0, 1]]
        )
        q = np.zeros(robot.nq)
        q[:3], q[3] = tool - rotation @ tool_offset, yaw
        centers = robot.state(q).sphere_centers(data.spheres)
        pairs = data.query.query(centers, data.spheres.radii)
        return float(pairs.distance.min()) if pairs.num_pairs else math.inf

    return clearance


def random_bop_mission(seed: int, viewpoints: int = 4) -> Mission:
    """A seeded random inspection mission around the BOP (see the module docstring)."""
    rng = np.random.default_rng(seed)
    clearance = _mode1_clearance()
    azimuth = 0.0
    waypoints = []
    sense = rng.choice([-1.0, 1.0])
    for index in range(viewpoints):
        step = rng.uniform(math.pi / 2.0, math.radians(170.0))
        while True:
            radius = rng.uniform(4.3, 6.5)
            depth = rng.uniform(0.0, 2.0)
            yaw = azimuth + sense * step + math.pi  # facing the stack
            heading = azimuth + sense * step
            tool = np.array([radius * math.cos(heading), radius * math.sin(heading), depth])
            if clearance(tool, yaw) >= VIEWPOINT_CLEARANCE:
                break
        azimuth += sense * step
        sense = -sense
        waypoints.append(
            {
                "name": f"view{index}",
                "kind": "inspection",
                "position": [radius * math.cos(azimuth), radius * math.sin(azimuth), depth],
                "quaternion": [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)],
            }
        )
    document = {
        "name": f"random_bop_{seed}",
        "scene": "bop",
        "start": START,
        "defaults": {"inspection": {"timeout": 120.0, "speed": 0.3}},
        "waypoints": waypoints,
    }
    return mission_from_dict(document)


def make_solver(name: str) -> Solver:
    """``recursive``, ``paper`` (the recursion with the paper's activation) or ``hqp``."""
    if name == "paper":
        return RecursiveSolver(activation="paper")
    if name in ("recursive", "hqp"):
        return tpqp_make_solver(name)
    raise SystemExit(f"unknown solver {name!r}: choose recursive, paper or hqp")


def main() -> None:
    from tpqp import simulate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--solvers", nargs="+", default=["recursive", "hqp"])
    parser.add_argument("--routes", nargs="+", default=["direct", "auto"])
    parser.add_argument("--verbose", action="store_true", help="one line per mission")
    args = parser.parse_args()
    for solver in args.solvers:
        for route in args.routes:
            completed, collided, clock = 0, 0, time.perf_counter()
            failures = []
            for seed in range(args.first_seed, args.first_seed + args.missions):
                mission = random_bop_mission(seed)
                summary = simulate(mission, solver=make_solver(solver), route=route).summary
                ok = summary["all_reached"] and summary["collisions"] == 0
                completed += ok
                collided += summary["collisions"] > 0
                if not ok:
                    failures.append((seed, summary["failure"], summary["collisions"]))
                if args.verbose:
                    print(
                        f"  seed {seed}: ok={ok} planned={summary['route_legs_planned']} "
                        f"collisions={summary['collisions']} sim={summary['sim_time_s']:.0f} s",
                        flush=True,
                    )
            print(
                f"{solver:9s} route={route:6s} completed {completed}/{args.missions} "
                f"collided {collided}  ({time.perf_counter() - clock:.0f} s)  failures: {failures}",
                flush=True,
            )


if __name__ == "__main__":
    main()
