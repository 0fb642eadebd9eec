"""Command line: ``tpqp run``, ``tpqp replay``, ``tpqp compare``, ``tpqp export``, ``tpqp info``,
``tpqp missions random``, ``tpqp campaign`` (also ``python -m tpqp``).

Exit codes: 0 success, 1 a mission not completed (a waypoint missed or a collision), 2 bad
input (the message names it), 3 an internal error (a bug: its traceback is printed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tpqp.errors import TpqpError
from tpqp.mission import ROUTE_CHOICES

SOLVERS = ("recursive", "hqp")
ROS_DISTROS = ("humble", "jazzy")
"""Choices of ``--ros-distro``, the default first (``tpqp.ros.DISTROS``, not imported here: the
bag writer's imports are heavy)."""
EXIT_INTERNAL = 3
"""Exit code of an unexpected error (a bug); 1 is a mission not completed, 2 bad input."""


class _Progress:
    """Progress of a run on stderr, advanced on simulated time.

    On a terminal a ``tqdm`` bar (simulated seconds, the waypoint being tracked, the rate in
    simulated seconds per wall second); otherwise one line every :attr:`every` wall seconds and
    one per new waypoint, so that logs of batch runs show where a run is.
    """

    every = 10.0  # [s] wall time between two lines when stderr is not a terminal

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self._bar: Any = None
        self._last_line = -math.inf
        self._waypoint = -1
        self._t = 0.0

    def __call__(self, t: float, waypoint: int, total: int) -> None:
        if not self.enabled:
            return
        if self.tty:
            if self._bar is None:
                from tqdm import tqdm

                self._bar = tqdm(
                    total=None, unit="s sim", file=sys.stderr, dynamic_ncols=True, leave=True
                )
            if waypoint != self._waypoint:
                self._bar.set_description(f"waypoint {waypoint + 1}/{total}", refresh=False)
            self._bar.update(max(t - self._t, 0.0))
        else:
            now = time.monotonic()
            if waypoint != self._waypoint or now - self._last_line >= self.every:
                self._last_line = now
                print(f"tpqp: t = {t:8.1f} s  waypoint {waypoint + 1}/{total}", file=sys.stderr)
        self._waypoint = waypoint
        self._t = t

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _summary_table(summary: dict) -> str:
    rows = [
        ("mission", summary["mission"]),
        ("solver", summary["solver"]),
        ("seed", summary["seed"]),
        ("all reached", summary["all_reached"]),
        ("waypoints", f"{summary['waypoints_reached']}/{summary['waypoints_total']}"),
        ("collisions (true geometry)", summary["collisions"]),
        ("min clearance [m]", _clearance_text(summary)),
        ("valve turned [deg]", _fmt(summary.get("valve_turned_deg"))),
        ("steps", summary["steps"]),
        ("sim time [s]", f"{summary['sim_time_s']:.1f}"),
        ("wall time [s]", f"{summary['wall_s']:.2f}"),
        ("solver time median [ms]", f"{summary['solver_time_ms']['median']:.3f}"),
        ("random-noise steps", summary["random_noise_steps"]),
        ("activation toggles [1/s]", _fmt(summary.get("activation_toggles_per_s"))),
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


def _clearance_text(summary: dict) -> str:
    """The minimum clearance, or "> cap" when the robot never came within the cap."""
    if summary.get("clearance_capped"):
        return f"> {summary['clearance_cap_m']:.3f} (never within the cap)"
    return f"{summary['min_clearance_m']:.3f}"


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _cmd_run(args: argparse.Namespace) -> int:
    from tpqp.runs import check_run_dir
    from tpqp.simulation import simulate

    check_run_dir(args.out)  # before the run: an unusable --out fails at once
    if args.bag:
        from tpqp.ros.bag import check_destination

        check_destination(Path(args.out) / "bag", replace=True)
    bar = _Progress(not args.quiet)
    compare = None
    if args.compare:
        compare = "hqp" if args.solver == "recursive" else "recursive"
    settings = None
    if args.activation_hysteresis is not None:
        from dataclasses import replace

        from tpqp.controller import ControllerSettings

        settings = replace(ControllerSettings(), activation_hysteresis=args.activation_hysteresis)
    try:
        run = simulate(
            args.mission,
            solver=args.solver,
            seed=args.seed,
            random_noise=not args.no_random_noise,
            settings=settings,
            compare=compare,
            progress=bar,
            scene=args.scene,
            route=args.route,
            avoidance=not args.no_avoidance,
        )
    finally:
        bar.close()
    out = run.write(args.out)
    if not args.no_replay:
        from tpqp.viz import write_replay

        write_replay(out)
    if not args.no_report:
        from tpqp.report import write_report

        write_report(out)
    bag = None
    if args.bag:
        from tpqp.ros import write_bag

        bag = write_bag(
            out, out / "bag", distro=args.ros_distro, octree=run.scene.octree, replace=True
        )
    print(_summary_table(run.summary))
    if compare is not None:
        from tpqp.report import compare_verdict
        from tpqp.runs import load_run

        print(compare_verdict(load_run(out)))
    if bag is not None:
        print(_bag_line(bag))
    print(f"written to {out}/")
    return 0 if run.summary["all_reached"] and run.summary["collisions"] == 0 else 1


def _cmd_replay(args: argparse.Namespace) -> int:
    from tpqp.viz import write_replay

    path = write_replay(Path(args.run_dir))
    print(f"replay written to {path}")
    return 0


def _bag_line(bag: Any) -> str:
    return (
        f"ROS 2 bag ({bag.distro}) written to {bag.path}/: {sum(bag.messages.values())} "
        f"messages, {bag.size_bytes / 1e6:.2f} MB in {bag.seconds:.2f} s"
    )


def _cmd_export(args: argparse.Namespace) -> int:
    from tpqp.ros import write_bag

    bag = write_bag(args.run_dir, args.out, distro=args.ros_distro)
    width = max(len(topic) for topic in bag.messages)
    for topic, count in bag.messages.items():
        print(f"  {topic:<{width}}  {count}")
    print(_bag_line(bag))
    return 0


def _ros_distro_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--ros-distro",
        choices=ROS_DISTROS,
        default=ROS_DISTROS[0],
        help="ROS 2 distro of the bag's message definitions (default: %(default)s)",
    )


def _cmd_compare(args: argparse.Namespace) -> int:
    from tpqp.compare import write_compare

    path, table = write_compare(args.run_a, args.run_b, args.out)
    print(table)
    print(f"comparison written to {path}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    import dataclasses

    from tpqp.robot import Robot
    from tpqp.robot_section import build_robot, load_robot_section

    if args.robot is None:
        robot = Robot.girona500()
    else:
        section = load_robot_section(args.robot)
        if args.spheres is not None:
            spheres = "fit" if args.spheres == "fit" else Path(args.spheres).resolve()
            section = dataclasses.replace(section, spheres=spheres)
        robot = build_robot(section, require_tool=False)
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
            if robot.has_frame(name)
        },
        "robot": robot.name,
        "exempt_frames": list(robot.exempt_frames),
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
            for mode in robot.sphere_modes
        },
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(_info_table(info))
    if args.html:
        from tpqp.viz import robot_scene_html

        path = Path(args.html)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(robot_scene_html(robot, spheres_modes=robot.sphere_modes))
        print(f"robot with both sphere sets written to {path}")
    return 0


def _cmd_spheres_fit(args: argparse.Namespace) -> int:
    from tpqp.resources import bundled_robots
    from tpqp.sphere_fitting import FitSettings, fit_spheres, parse_plan
    from tpqp.spheres import sphere_file_text

    plans = {1: parse_plan(args.mode1, "--mode1"), 2: parse_plan(args.mode2, "--mode2")}
    defaults = FitSettings()
    settings = FitSettings(
        vehicle_spacing=args.vehicle_spacing or defaults.vehicle_spacing,
        arm_spacing=args.arm_spacing or defaults.arm_spacing,
        joint_step=args.joint_step or defaults.joint_step,
    )
    urdf = bundled_robots().get(args.urdf, Path(args.urdf))
    fit = fit_spheres(urdf, plans, args.exempt, settings, args.package_dir, log=True)
    print(fit.summary())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    header = (
        f"Safety spheres of {fit.robot} ({Path(urdf).name}), fitted by `tpqp spheres fit` "
        f"(--mode1 {args.mode1} --mode2 {args.mode2}, base {args.base}).\n"
        "Every point of every collision body lies inside the mode's spheres for every "
        "configuration\nwithin the joint limits (mode 2 leaves the exempt frames out)."
    )
    out.write_text(sphere_file_text(fit.sphere_file(), header), encoding="utf-8")
    print(f"spheres written to {out}")
    return 0


SPEC_OPTIONS = (
    ("viewpoints", "LO,HI", "viewpoints per mission (default 1,3)"),
    ("radius", "LO,HI", "viewpoint ring radius about the structure's axis [m]"),
    ("depth", "LO,HI", "viewpoint (tool) depth, world z NED [m]"),
    ("step_deg", "LO,HI", "bearing step between viewpoints [deg] (default 30,90)"),
    ("start_radius", "LO,HI", "start ring radius [m]"),
    ("start_depth", "LO,HI", "start (vehicle) depth [m]"),
    ("intervention", "P", "probability of ending with a valve turn (default 0)"),
    ("turn_deg", "LO,HI", "valve rotation [deg] (default 45,90)"),
    ("speed", "V", "reference speed of the inspection legs [m/s] (default 0.3, less if slower)"),
    ("timeout", "S", "per-waypoint timeout of the inspection legs [s] (default 120)"),
)


def _cmd_missions_random(args: argparse.Namespace) -> int:
    from tpqp.mission_gen import RandomMissionSpec, generate_missions, load_spec, spec_from_mapping

    base = load_spec(args.spec) if args.spec else RandomMissionSpec()
    spec = spec_from_mapping({name: getattr(args, name) for name, _, _ in SPEC_OPTIONS}, base)
    result = generate_missions(args.scene, args.count, args.seed, args.out, spec, args.robot)
    robot = ""
    if args.robot is not None and result.robot is not None:
        robot = f" for {result.robot.robot.name} (scale {result.robot.scale:.3f})"
    print(
        f"wrote {len(result.paths)} missions{robot} to {args.out}/ "
        f"({result.viewpoint_redraws} viewpoint redraws, {result.start_redraws} start redraws "
        "rejected by the validator)"
    )
    return 0


def _cmd_campaign(args: argparse.Namespace) -> int:
    from tpqp.campaign import parse_seeds, run_campaign
    from tpqp.errors import CampaignInterruptedError

    try:
        result = run_campaign(
            args.missions,
            args.out,
            solvers=args.solvers.split(","),
            seeds=parse_seeds(args.seeds),
            routes=args.routes.split(","),
            workers=args.workers,
            dask=args.dask,
            keep_runs=args.keep_runs,
            progress=not args.quiet,
            progress_interval=args.progress_interval,
            bags=args.bags,
            ros_distro=args.ros_distro,
        )
    except CampaignInterruptedError as exc:
        print(f"tpqp: {exc}", file=sys.stderr)
        return 1
    for group in result.summary["groups"]:
        lo, hi = group["ci95"]
        clearance = group["min_clearance_m"]
        worst = "-" if clearance["worst"] is None else f"{clearance['worst']:.3f}"
        print(
            f"{group['solver']:<10} {group['route']:<8} {group['completed']}/{group['runs']} "
            f"completed = {group['rate']:.0%} [{lo:.0%}, {hi:.0%}]"
            f"  collisions {group['collisions']}"
            f"  worst min clearance {worst} m"
        )
    return 0


def _info_table(info: dict[str, Any]) -> str:
    """``tpqp info`` for people: the robot's dofs, frames and safety spheres as tables."""
    lines = [f"robot   {info['urdf']}", f"nq, nv  {info['nq']}, {info['nv']}", "", "dofs:"]
    lines.append(f"  {'name':<20} {'lower':>9} {'upper':>9} {'v max':>8}")
    for dof in info["dofs"]:
        lines.append(
            f"  {dof['name']:<20} {dof['lower']:>9.3f} {dof['upper']:>9.3f} "
            f"{dof['velocity_limit']:>8.3f}"
        )
    lines += ["", "frames at the neutral configuration [m]:"]
    for name, position in info["frames"].items():
        lines.append(f"  {name:<20} " + " ".join(f"{v:>8.3f}" for v in position))
    for mode, spheres in info["safety_spheres"].items():
        lines += ["", f"safety spheres, mode {mode}:"]
        lines.append(f"  {'name':<24} {'frame':<22} {'radius':>7}  offset [m]")
        for sphere in spheres:
            offset = " ".join(f"{v:>7.3f}" for v in sphere["offset"])
            lines.append(
                f"  {sphere['name']:<24} {sphere['frame']:<22} {sphere['radius']:>7.3f}  {offset}"
            )
    return "\n".join(lines)


def _seed(text: str) -> int:
    """argparse type of ``--seed``: a non-negative integer."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    import tpqp

    try:
        return version("tpqp")
    except PackageNotFoundError:
        return tpqp.__version__


def _bundled_mission_names() -> str:
    from tpqp.mission import bundled_missions

    return ", ".join(bundled_missions())


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``tpqp`` command."""
    parser = argparse.ArgumentParser(
        prog="tpqp",
        description="Set-based task-priority control of an I-AUV (the GIRONA 500, a "
        "BlueROV2-class vehicle, or your own URDF).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser(
        "run",
        help="simulate a mission and write its report",
        description="Simulate a mission and write its run folder (docs/run_format.md).",
        epilog=f"bundled missions: {_bundled_mission_names()}",
    )
    run.add_argument(
        "mission",
        nargs="?",
        default="bop",
        help="bundled mission name or YAML file (default: %(default)s)",
    )
    run.add_argument(
        "--solver",
        choices=SOLVERS,
        default="recursive",
        help="hierarchy solver: %(choices)s (default: %(default)s)",
    )
    run.add_argument(
        "--seed", type=_seed, default=0, help="seed of the random-noise task (default: 0)"
    )
    run.add_argument("--no-random-noise", action="store_true", help="disable the escape task")
    run.add_argument(
        "--scene",
        help="replace the mission's scene: a bundled scene name or an OctoMap .bt file",
    )
    run.add_argument(
        "--route",
        choices=ROUTE_CHOICES,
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
        "--compare",
        action="store_true",
        help="also solve with the other solver at every state (same velocity handling); "
        "writes compare.png and prints a verdict",
    )
    run.add_argument(
        "--activation-hysteresis",
        type=float,
        metavar="M",
        help="hysteresis band on the activation of the obstacle rows [m] "
        "(default: ControllerSettings.activation_hysteresis)",
    )
    run.add_argument("--no-replay", action="store_true", help="skip replay.html")
    run.add_argument("--no-report", action="store_true", help="skip report.png")
    run.add_argument(
        "--bag", action="store_true", help="also write OUT/bag/, a ROS 2 bag (docs/ros.md)"
    )
    _ros_distro_option(run)
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)

    replay = commands.add_parser("replay", help="rebuild replay.html from a saved run")
    replay.add_argument("run_dir")
    replay.set_defaults(func=_cmd_replay)

    compare = commands.add_parser("compare", help="two saved runs side by side")
    compare.add_argument("run_a", metavar="DIR_A", help="first run folder")
    compare.add_argument("run_b", metavar="DIR_B", help="second run folder")
    compare.add_argument(
        "--out", metavar="FILE.png", help="image (default: compare_<A>_vs_<B>.png here)"
    )
    compare.set_defaults(func=_cmd_compare)

    export = commands.add_parser(
        "export",
        help="write a saved run in another format (a ROS 2 bag)",
        description="Write a run folder as a ROS 2 bag: a rosbag2 folder (metadata.yaml and "
        "one MCAP file) for RViz and Foxglove (docs/ros.md).",
    )
    export.add_argument("run_dir", metavar="RUN_DIR", help="run folder (tpqp run --out DIR)")
    formats = export.add_mutually_exclusive_group(required=True)
    formats.add_argument("--bag", action="store_true", help="a rosbag2 folder, MCAP storage")
    export.add_argument(
        "--out",
        metavar="PATH",
        help="the bag folder to create (default: RUN_DIR/bag); must not exist",
    )
    _ros_distro_option(export)
    export.set_defaults(func=_cmd_export)

    info = commands.add_parser("info", help="print the robot's joints, frames, limits, spheres")
    info.add_argument(
        "--robot",
        metavar="FILE",
        help="a bundled robot name, a URDF file, or a YAML file with a robot: section "
        "(default: the GIRONA 500)",
    )
    info.add_argument(
        "--spheres",
        metavar="FILE.yaml",
        help="its sphere file (default: the bundled sets, or <urdf stem>.spheres.yaml beside it)",
    )
    info.add_argument("--json", action="store_true", help="print JSON (for programs)")
    info.add_argument("--html", help="also write a MeshCat HTML page of the robot and spheres")
    info.set_defaults(func=_cmd_info)

    spheres = commands.add_parser("spheres", help="safety spheres: fit them to a URDF")
    sphere_commands = spheres.add_subparsers(dest="spheres_command", required=True)
    fit = sphere_commands.add_parser(
        "fit",
        help="fit the safety spheres of both modes to a URDF's collision bodies",
        description="Fit the mode-1 and mode-2 safety spheres to every collision body of URDF "
        "(boxes, cylinders, spheres, meshes) over the joint ranges, print their margins and "
        "volumes and write a YAML file that a mission's robot.spheres reads "
        "(tpqp.sphere_fitting, docs/robots.md).",
    )
    fit.add_argument("urdf", metavar="URDF", help="URDF file, or a bundled robot name")
    fit.add_argument(
        "--base",
        choices=("planar4", "free", "fixed"),
        default="planar4",
        help="the base the robot will run with (the fit itself is on the URDF's root link)",
    )
    fit.add_argument("--mode1", default="2+1", help="vehicle+arm spheres of mode 1 (2+1)")
    fit.add_argument("--mode2", default="9+2", help="vehicle+arm spheres of mode 2 (9+2)")
    fit.add_argument(
        "--exempt",
        nargs="*",
        default=[],
        metavar="LINK",
        help="links mode 2 leaves outside: the parts beyond the tool frame that may touch a valve",
    )
    fit.add_argument("--vehicle-spacing", type=float, default=None, help="lattice cell [m] (0.01)")
    fit.add_argument("--arm-spacing", type=float, default=None, help="lattice cell [m] (0.005)")
    fit.add_argument("--joint-step", type=float, default=None, help="joint grid step [rad] (0.005)")
    fit.add_argument(
        "--package-dir", action="append", default=None, help="folder for package:// meshes"
    )
    fit.add_argument("--out", required=True, metavar="FILE.yaml", help="sphere file to write")
    fit.set_defaults(func=_cmd_spheres_fit)

    missions = commands.add_parser("missions", help="mission generators")
    generators = missions.add_subparsers(dest="generator", required=True)
    random = generators.add_parser(
        "random",
        help="write N valid random missions on a scene (ranges: tpqp.mission_gen)",
        description="Viewpoints on a ring around the structure, facing it; a random start; "
        "optionally a valve turn. Ranges come from --spec FILE (YAML with the option names) and "
        "the options below (which win); unset ranges are derived from the scene and the robot.",
    )
    random.add_argument("--scene", required=True, help="scene name (or file) to generate on")
    random.add_argument("--count", type=int, required=True, help="number of missions")
    random.add_argument("--seed", type=int, default=0, help="seed (same seed, same files)")
    random.add_argument("--out", required=True, help="output folder")
    random.add_argument("--spec", help="YAML file with the ranges below")
    random.add_argument(
        "--robot",
        help="the I-AUV: a bundled robot (girona500_arm, the default; bluerov2_alpha5), a URDF, "
        "or a YAML file with a robot: section (docs/robots.md)",
    )
    for name, metavar, text in SPEC_OPTIONS:
        random.add_argument("--" + name.replace("_", "-"), dest=name, metavar=metavar, help=text)
    random.set_defaults(func=_cmd_missions_random)

    campaign = commands.add_parser(
        "campaign", help="run missions x solvers x seeds x routes and write success rates"
    )
    campaign.add_argument("missions", nargs="+", metavar="MISSION", help="bundled names or files")
    campaign.add_argument("--solvers", default="recursive,hqp", help="comma-separated")
    campaign.add_argument("--seeds", default="0", help="0,1,2 or 0-9")
    campaign.add_argument("--routes", default="direct", help="comma-separated: direct,auto")
    campaign.add_argument("--workers", type=int, help="workers (default: the number of cores)")
    campaign.add_argument(
        "--dask", metavar="ADDRESS", help="a Dask scheduler address, or 'local' (LocalCluster)"
    )
    campaign.add_argument(
        "--keep-runs", action="store_true", help="keep each run's full tpqp-run folder"
    )
    campaign.add_argument(
        "--bags",
        action="store_true",
        help="also write a ROS 2 bag in each run folder executed (runs/.../bag/, docs/ros.md)",
    )
    _ros_distro_option(campaign)
    campaign.add_argument("--out", required=True, help="campaign folder (rerun to resume)")
    campaign.add_argument("--quiet", action="store_true", help="no progress bar")
    campaign.add_argument(
        "--progress-interval",
        type=float,
        default=10.0,
        help="seconds between progress lines when stderr is not a terminal",
    )
    campaign.set_defaults(func=_cmd_campaign)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tpqp`` command."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except TpqpError as exc:
        print(f"tpqp: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the file system refused (permissions, disk full): not a bug
        print(f"tpqp: error: {exc}", file=sys.stderr)
        return 2
    except Exception:  # a bug of tpqp: show it, and keep exit 1 for "mission not completed"
        traceback.print_exc()
        print(f"tpqp: internal error (exit {EXIT_INTERNAL}); please report it", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
