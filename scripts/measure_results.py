"""Measure the figures of docs/results.md and write them as JSON under results/.

Every figure comes from the project's own commands, run in this interpreter's environment
(``sys.executable -m tpqp``, with this tree's ``src`` first on ``PYTHONPATH``)::

    python scripts/measure_results.py                       # every part
    python scripts/measure_results.py --only missions --missions iauv_testmap
    python scripts/measure_results.py --only bench,random --results /tmp/results

Parts (``--only``, comma-separated; default: all):

* ``missions`` -> ``results/missions.json``: ``tpqp run MISSION --solver S --seed 0`` for every
  bundled mission (``src/tpqp/missions/*.yaml``) x both solvers, plus ``bop --no-avoidance``
  and ``trap --no-random-noise`` with both solvers; the fields of each run's ``summary.json``
  that the tables show. ``--missions`` restricts the missions (their variants follow them).
* ``bench`` -> ``results/solve_times.json``: ``benchmarks/solve_times.py --quick --json``
  (its JSON as written, see benchmarks/README.md).
* the random-mission campaigns (:data:`CAMPAIGNS`): ``tpqp missions random`` then ``tpqp
  campaign`` of those missions with both solvers (``--workers``, default 2); the campaign's
  ``summary.json`` as written, with the scene, the robot and the count on top:

  * ``random`` -> ``results/random20.json``: 20 missions on ``bop``, routes ``direct,auto``;
  * ``random1000`` -> ``results/random1000.json``: 1,000 missions on ``bop``, routes ``auto``
    (about 12 minutes on 2 cores);
  * ``random_bluerov2`` -> ``results/random_bluerov2.json``: 20 missions of the BlueROV2-class
    vehicle (``--robot bluerov2_alpha5``) on the manifold map, routes ``direct,auto``.

Every JSON also records ``commit`` (``git rev-parse HEAD``, ``-dirty`` when tracked files
other than the generated ones, results/, docs/results.md and README.md, differ from it),
``date`` (UTC, ISO 8601), ``machine`` (cores, Python, platform) and ``commands``, the exact
command lines run (``python`` is this interpreter, ``$TMP`` a temporary folder, removed after).
Then ``python scripts/write_results.py`` (``make results``) renders docs/results.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
MISSIONS_DIR = ROOT / "src" / "tpqp" / "missions"
SOLVERS = ("recursive", "hqp")


@dataclass(frozen=True)
class Campaign:
    """A random-mission campaign of the results: what ``tpqp missions random`` draws and how
    ``tpqp campaign`` runs it."""

    file: str  # under results/
    scene: str  # a registered scene or a map file relative to the checkout
    count: int
    routes: str
    robot: str | None = None  # ``--robot`` of ``tpqp missions random`` (None: the GIRONA 500)
    seed: int = 0


CAMPAIGNS = {
    "random": Campaign("random20.json", "bop", 20, "direct,auto"),
    "random1000": Campaign("random1000.json", "bop", 1000, "auto"),
    "random_bluerov2": Campaign(
        "random_bluerov2.json",
        "src/tpqp/maps/bluerov2_manifold.bt",
        20,
        "direct,auto",
        robot="bluerov2_alpha5",
    ),
}
PARTS = ("missions", "bench", *CAMPAIGNS)
#: Extra runs of a bundled mission, with both solvers: what the avoidance and the escape do.
VARIANTS: dict[str, tuple[tuple[str, ...], ...]] = {
    "bop": (("--no-avoidance",),),
    "trap": (("--no-random-noise",),),
}
SEED = 0
#: The fields of a run's summary.json copied into results/missions.json.
SUMMARY_FIELDS = (
    "mission",
    "scene",
    "solver",
    "seed",
    "random_noise",
    "avoidance",
    "route",
    "all_reached",
    "waypoints_reached",
    "waypoints_total",
    "failure",
    "collisions",
    "min_clearance_m",
    "clearance_cap_m",
    "clearance_capped",
    "steps",
    "sim_time_s",
    "wall_s",
    "valve_turned_deg",
    "random_noise_steps",
    "route_legs_planned",
    "planning_time_s",
    "activation_toggles_per_s",
    "solver_failures",
)
#: Files written by the measurement and the writer: changes to them do not make a tree dirty.
GENERATED = ("results", "docs/results.md", "README.md")


def bundled_missions() -> list[str]:
    """The bundled mission names, sorted (the files of src/tpqp/missions/)."""
    return sorted(path.stem for path in MISSIONS_DIR.glob("*.yaml"))


def commit_id() -> str:
    """``git rev-parse HEAD``, with ``-dirty`` when a tracked file that is not generated
    differs from it; ``unknown`` outside a git checkout."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        excludes = [f":(exclude){path}" for path in GENERATED]
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", *excludes],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{head}-dirty" if status else head


def machine() -> dict[str, Any]:
    return {
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


class Recorder:
    """Runs commands in this environment and keeps their printable command lines."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.commands: list[str] = []
        self.env = dict(os.environ)
        paths = [str(ROOT / "src"), *filter(None, [self.env.get("PYTHONPATH")])]
        self.env["PYTHONPATH"] = os.pathsep.join(paths)

    def shown(self, argv: Sequence[str]) -> str:
        words = ["python" if word == sys.executable else word for word in argv]
        return shlex.join(words).replace(str(self.tmp), "$TMP")

    def run(self, argv: Sequence[str], ok: Sequence[int] = (0,)) -> int:
        line = self.shown(argv)
        self.commands.append(line)
        print(f"$ {line}", file=sys.stderr, flush=True)
        completed = subprocess.run(
            list(argv), cwd=ROOT, env=self.env, capture_output=True, text=True, check=False
        )
        if completed.returncode not in ok:
            raise SystemExit(
                f"measure_results: exit code {completed.returncode} from\n  {line}\n"
                f"{completed.stderr[-4000:]}"
            )
        return completed.returncode


def header(stamp: dict[str, str], commands: list[str], part: str) -> dict[str, Any]:
    """What every JSON records: the commit, the date, the machine and the commands."""
    return {
        "commit": stamp["commit"],
        "date": stamp["date"],
        "machine": machine(),
        "measured_by": stamp[part],
        "commands": commands,
    }


def tpqp(*args: str) -> list[str]:
    return [sys.executable, "-m", "tpqp", *args]


def measure_missions(tmp: Path, stamp: dict[str, str], missions: Sequence[str]) -> dict[str, Any]:
    recorder = Recorder(tmp)
    runs = []
    plan = [(mission, ()) for mission in missions]
    plan += [(mission, extra) for mission in missions for extra in VARIANTS.get(mission, ())]
    for mission, extra in plan:
        for solver in SOLVERS:
            folder = tmp / "_".join([mission, solver, *[e.lstrip("-") for e in extra]])
            argv = tpqp("run", mission, "--solver", solver, "--seed", str(SEED), *extra)
            argv += ["--out", str(folder), "--no-replay", "--no-report", "--quiet"]
            start = time.perf_counter()
            # exit code 1: a waypoint missed or a collision, an outcome to record
            code = recorder.run(argv, ok=(0, 1))
            summary = json.loads((folder / "summary.json").read_text())
            entry: dict[str, Any] = {"options": " ".join(extra), "exit_code": code}
            entry.update({key: summary.get(key) for key in SUMMARY_FIELDS})
            entry["solver_name"], entry["solver"] = entry["solver"], solver  # hqp[proxsuite], hqp
            scene = str(entry["scene"])
            if scene.startswith(str(ROOT) + os.sep):  # a map file of this tree: no machine path
                entry["scene"] = Path(scene).relative_to(ROOT).as_posix()
            entry["process_wall_s"] = time.perf_counter() - start
            runs.append(entry)
    return {**header(stamp, recorder.commands, "missions"), "runs": runs}


def measure_bench(tmp: Path, stamp: dict[str, str]) -> dict[str, Any]:
    recorder = Recorder(tmp)
    out = tmp / "solve_times.json"
    script = "benchmarks/solve_times.py"  # relative: every command runs in the tree
    recorder.run([sys.executable, script, "--quick", "--json", str(out)])
    figures = json.loads(out.read_text())
    meta = header(stamp, recorder.commands, "bench")
    # the benchmark's own machine record (package versions, ...) is kept, with ours on top
    meta["machine"] = {**figures.get("machine", {}), **meta["machine"]}
    return {**figures, **meta}


def measure_random(tmp: Path, stamp: dict[str, str], part: str, workers: int) -> dict[str, Any]:
    campaign_spec = CAMPAIGNS[part]
    recorder = Recorder(tmp)
    missions, campaign = tmp / "m", tmp / "c"
    robot = ["--robot", campaign_spec.robot] if campaign_spec.robot else []
    recorder.run(
        tpqp("missions", "random", "--scene", campaign_spec.scene)
        + ["--count", str(campaign_spec.count), "--seed", str(campaign_spec.seed), *robot]
        + ["--out", str(missions)]
    )
    files = sorted(str(path) for path in missions.glob("*.yaml"))
    recorder.run(
        tpqp("campaign", *files, "--solvers", ",".join(SOLVERS), "--routes", campaign_spec.routes)
        + ["--workers", str(workers), "--out", str(campaign), "--quiet"]
    )
    summary = json.loads((campaign / "summary.json").read_text())
    drawn = {
        "scene": campaign_spec.scene,
        "robot": campaign_spec.robot or "girona500",
        "count": campaign_spec.count,
    }
    return {**header(stamp, recorder.commands, part), **drawn, **summary}


def write(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {path}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only", default=",".join(PARTS), help="comma-separated: " + ", ".join(PARTS)
    )
    parser.add_argument("--missions", help="comma-separated bundled missions (default: all)")
    parser.add_argument("--workers", type=int, default=2, help="campaign workers (default 2)")
    parser.add_argument("--results", type=Path, default=ROOT / "results", help="output folder")
    args = parser.parse_args(argv)
    parts = [part.strip() for part in args.only.split(",") if part.strip()]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown or not parts:
        parser.error(f"--only: unknown part {', '.join(unknown) or '(none)'}; choose from {PARTS}")
    missions = bundled_missions()
    if args.missions:
        chosen = [name.strip() for name in args.missions.split(",") if name.strip()]
        bad = [name for name in chosen if name not in missions]
        if bad:
            parser.error(f"--missions: not bundled: {', '.join(bad)} (bundled: {missions})")
        missions = chosen
    # taken before anything is written, so that our own output cannot make the tree dirty
    stamp = {
        "commit": commit_id(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "missions": "python scripts/measure_results.py --only missions"
        + (f" --missions {','.join(missions)}" if args.missions else ""),
        "bench": "python scripts/measure_results.py --only bench",
        **{
            part: f"python scripts/measure_results.py --only {part} --workers {args.workers}"
            for part in CAMPAIGNS
        },
    }
    tmp = Path(tempfile.mkdtemp(prefix="tpqp-results-"))
    try:
        for part in PARTS:
            if part in parts:
                (tmp / part).mkdir()
        if "missions" in parts:
            data = measure_missions(tmp / "missions", stamp, missions)
            write(args.results / "missions.json", data)
        if "bench" in parts:
            write(args.results / "solve_times.json", measure_bench(tmp / "bench", stamp))
        for part, campaign in CAMPAIGNS.items():
            if part in parts:
                data = measure_random(tmp / part, stamp, part, args.workers)
                write(args.results / campaign.file, data)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
