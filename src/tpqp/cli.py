"""Command line: ``tpqp run``, ``tpqp replay``, ``tpqp info`` (also ``python -m tpqp``)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tpqp.errors import TpqpError

SOLVERS = ("recursive", "hqp")
ROUTES = ("direct", "planned", "auto")


class _ProgressBar:
    """A one-line progress bar on stderr (sim time and waypoint), throttled to 10 Hz."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self._last = 0.0

    def __call__(self, t: float, waypoint: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < 0.1:
            return
        self._last = now
        done = int(30 * waypoint / max(total, 1))
        bar = "#" * done + "-" * (30 - done)
        sys.stderr.write(f"\r[{bar}] waypoint {waypoint + 1}/{total}  t = {t:7.1f} s")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _summary_table(summary: dict) -> str:
    rows = [
        ("mission", summary["mission"]),
        ("solver", summary["solver"]),
        ("seed", summary["seed"]),
        ("all reached", summary["all_reached"]),
        ("waypoints", f"{summary['waypoints_reached']}/{summary['waypoints_total']}"),
        ("collisions (true geometry)", summary["collisions"]),
        ("min clearance [m]", f"{summary['min_clearance_m']:.3f}"),
        ("valve turned [deg]", _fmt(summary.get("valve_turned_deg"))),
        ("steps", summary["steps"]),
        ("sim time [s]", f"{summary['sim_time_s']:.1f}"),
        ("wall time [s]", f"{summary['wall_s']:.2f}"),
        ("solver time median [ms]", f"{summary['solver_time_ms']['median']:.3f}"),
        ("random-noise steps", summary["random_noise_steps"]),
        ("obstacle avoidance", summary.get("avoidance", True)),
        ("route legs planned", summary.get("route_legs_planned", 0)),
        ("planning time [s]", f"{summary.get('planning_time_s', 0.0):.2f}"),
        ("obstacle cells (mode: n)", summary["obstacle_cells"]),
    ]
    if summary.get("failure"):
        rows.append(("failure", summary["failure"]))
    width = max(len(name) for name, _ in rows)
    lines = [f"{name:<{width}}  {value}" for name, value in rows]
    waypoint_lines = [
        f"  {i:>2} {w['name']:<18} {w['kind']:<12} reached={w['reached']!s:<5} "
        f"err={1e3 * w['final_position_error_m']:.1f} mm / {w['final_angle_error_deg']:.2f} deg"
        f"{'  (planned route)' if w.get('route') == 'planned' else ''}"
        for i, w in enumerate(summary["waypoints"])
    ]
    return "\n".join(lines + ["waypoints:"] + waypoint_lines)


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _cmd_run(args: argparse.Namespace) -> int:
    from tpqp.simulate import simulate

    bar = _ProgressBar(not args.quiet)
    compare = None
    if args.compare:
        compare = "hqp" if args.solver == "recursive" else "recursive"
    run = simulate(
        args.mission,
        solver=args.solver,
        seed=args.seed,
        random_noise=not args.no_random_noise,
        compare=compare,
        progress=bar,
        route=args.route,
        avoidance=not args.no_avoidance,
    )
    bar.close()
    out = run.write(args.out)
    if not args.no_replay:
        from tpqp.viz import write_replay

        write_replay(out)
    if not args.no_report:
        from tpqp.report import write_report

        write_report(out)
    print(_summary_table(run.summary))
    print(f"written to {out}/")
    return 0 if run.summary["all_reached"] and run.summary["collisions"] == 0 else 1


def _cmd_replay(args: argparse.Namespace) -> int:
    from tpqp.viz import write_replay

    path = write_replay(Path(args.run_dir))
    print(f"replay written to {path}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from tpqp.robot import Robot

    robot = Robot.girona500()
    state = robot.state(robot.neutral())
    info = {
        "urdf": str(robot.urdf_path),
        "nq": robot.nq,
        "nv": robot.nv,
        "dofs": [
            {
                "name": name,
                "lower": float(lo),
                "upper": float(up),
                "velocity_limit": float(v),
            }
            for name, lo, up, v in zip(
                robot.dof_names,
                robot.position_lower,
                robot.position_upper,
                robot.velocity_limit,
                strict=True,
            )
        ],
        "frames": {
            name: np.round(state.frame_position(name), 4).tolist()
            for name in ("base_link", "end_effector", "tool")
        },
        "safety_spheres": {
            str(mode): [
                {
                    "name": s.name,
                    "frame": s.frame,
                    "offset": np.round(s.offset, 4).tolist(),
                    "radius": s.radius,
                }
                for s in robot.safety_spheres(mode).spheres
            ]
            for mode in (1, 2)
        },
    }
    print(json.dumps(info, indent=2))
    if args.html:
        from tpqp.viz import robot_scene_html

        path = Path(args.html)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(robot_scene_html(robot, spheres_modes=(1, 2)))
        print(f"robot with both sphere sets written to {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``tpqp`` command."""
    parser = argparse.ArgumentParser(
        prog="tpqp",
        description="Set-based task-priority control of the GIRONA 500 I-AUV.",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="simulate a mission and write its report")
    run.add_argument("mission", nargs="?", default="bop", help="bundled name or YAML file")
    run.add_argument("--solver", choices=SOLVERS, default="recursive")
    run.add_argument("--seed", type=int, default=0, help="seed of the random-noise task")
    run.add_argument("--no-random-noise", action="store_true", help="disable the escape task")
    run.add_argument(
        "--route",
        choices=ROUTES,
        default=None,
        help="inspection legs: straight (direct), planned with OMPL (planned), or planned only "
        "when the straight leg is blocked (auto); default: the mission's choice (auto)",
    )
    run.add_argument(
        "--no-avoidance",
        action="store_true",
        help="remove the obstacle-avoidance tasks from the hierarchy (the run is judged as usual)",
    )
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument(
        "--compare", action="store_true", help="also solve with the other solver at every state"
    )
    run.add_argument("--no-replay", action="store_true", help="skip replay.html")
    run.add_argument("--no-report", action="store_true", help="skip report.png")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)

    replay = commands.add_parser("replay", help="rebuild replay.html from a saved run")
    replay.add_argument("run_dir")
    replay.set_defaults(func=_cmd_replay)

    info = commands.add_parser("info", help="print the robot's joints, frames, limits, spheres")
    info.add_argument("--html", help="also write a MeshCat HTML page of the robot and spheres")
    info.set_defaults(func=_cmd_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tpqp`` command."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except TpqpError as exc:
        print(f"tpqp: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
