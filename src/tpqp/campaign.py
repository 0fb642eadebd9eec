"""Campaigns: every mission x solver x seed x route, on a process pool or a Dask cluster.

A campaign answers "how often does it work": it runs :func:`tpqp.simulate` (the
function behind ``tpqp run``, nothing else) for every combination and writes, in ``DIR``:

* ``runs/<mission>/<solver>_<route>_seed<seed>/``: what :meth:`MissionRun.write` writes, reduced
  to ``summary.json`` and ``trajectory.npz`` (``keep_runs``: the full ``tpqp run`` folder, with
  ``scene.bt``, ``mission.yaml``, ``replay.html`` and ``report.png``; ``bags``: also ``bag/``,
  the run as a ROS 2 bag, :func:`tpqp.ros.write_bag`);
* ``results.csv``: one row per run (:data:`COLUMNS`), rewritten atomically after every run;
* ``summary.json``: per solver x route the success rate with its 95 % Wilson interval,
  collisions and clearance (:func:`summarize`), and the run counts;
* ``campaign.png``: :func:`plot_campaign`.

The rows, their summary and the figure are :mod:`tpqp.campaign_results` (imported here too);
this module plans, runs and resumes the campaign.

A run is *completed* when every waypoint was reached without a collision (the test behind the
exit status 0 of ``tpqp run``). A run that raises is recorded with ``status`` ``error``, not
completed, its error text in ``failure``; the campaign goes on.

Resuming: the rows of ``results.csv``, and the run folders whose ``summary.json`` was written
before the row was (an interruption between the two), are reused; only the other runs execute.
An interruption loses at most the runs in flight.

Executors (:mod:`tpqp.executors`) run :func:`tpqp.executors.execute_run` on the workers. Each
worker (process, or thread of a Dask worker) builds the robot and each scene once and reuses
them for all its runs. The worker sends back the summary and arrays; the campaign process writes
``DIR`` alone, so Dask workers need no shared filesystem.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tpqp.campaign_results import (
    COLUMNS,
    Row,
    error_row,
    plot_campaign,
    read_results,
    row_from_summary,
    row_key,
    summarize,
    wilson_interval,
    write_results,
)
from tpqp.errors import CampaignError, CampaignInterruptedError, TpqpError
from tpqp.executors import (
    DaskExecutor,
    Executor,
    PoolExecutor,
    RunKey,
    RunOutcome,
    RunTask,
    WorkerContext,
)
from tpqp.mission import ROUTE_CHOICES, Mission, load_mission
from tpqp.scenes import Scene

ROUTES = ROUTE_CHOICES
"""Route names a campaign accepts (:data:`tpqp.mission.ROUTE_CHOICES`); :func:`tpqp.simulate`
decides what each one does."""

SOLVERS = ("recursive", "hqp")
"""Solver names a campaign accepts."""

KEEP_FILES = ("summary.json", "trajectory.npz")
"""Files a run folder keeps when the campaign does not keep full runs."""
BAG_FOLDER = "bag"
"""The folder of a run's ROS 2 bag (``bags``), kept with the files above."""


# -- the plan -----------------------------------------------------------------------------------
def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0,1,2"``, ``"0-9"`` or a mix (``"0-4,10"``), in order, without repeats.

    Raises:
        CampaignError: an empty list, a non-integer or a reversed range.
    """
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        try:
            if "-" in part:
                lo_text, hi_text = part.split("-", 1)
                lo, hi = int(lo_text), int(hi_text)
                if hi < lo:
                    raise CampaignError(f"--seeds: reversed range {part!r}")
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise CampaignError(
                f"--seeds: expected integers such as 0,1,2 or a range 0-9, got {text!r}"
            ) from None
    unique = list(dict.fromkeys(seeds))
    if not unique:
        raise CampaignError(f"--seeds: no seed in {text!r}")
    return unique


def _write_json(path: Path, document: Any) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(json.dumps(document, indent=2) + "\n")
    os.replace(temporary, path)


# -- progress -----------------------------------------------------------------------------------
class CampaignProgress:
    """A tqdm bar of runs (done, running, failed); lines every ``interval`` s off a terminal."""

    def __init__(self, total: int, initial: int, enabled: bool, interval: float = 10.0) -> None:
        from tqdm import tqdm

        self.total, self.done, self.running, self.failed = total, initial, 0, 0
        self.enabled = enabled
        self.interval = interval
        self._start = time.perf_counter()
        self._last_line = -math.inf
        self._tty = sys.stderr.isatty()
        self._bar = None
        if enabled and self._tty:
            self._bar = tqdm(
                total=total, initial=initial, unit="run", desc="campaign", file=sys.stderr
            )
        self._format = tqdm.format_meter

    def update(self, done: int, running: int, failed: int) -> None:
        if not self.enabled:
            return
        advanced = done - self.done
        self.done, self.running, self.failed = done, running, failed
        postfix = f"running={running}, failed={failed}"
        if self._bar is not None:
            self._bar.set_postfix_str(postfix, refresh=False)
            if advanced:
                self._bar.update(advanced)
            else:
                self._bar.refresh()
            return
        now = time.perf_counter()
        if now - self._last_line >= self.interval or done == self.total:
            self._last_line = now
            line = self._format(
                done, self.total, now - self._start, prefix="campaign", unit="run", postfix=postfix
            )
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


# -- the campaign -------------------------------------------------------------------------------
@dataclass
class CampaignResult:
    """What :func:`run_campaign` did.

    Attributes:
        out: the campaign folder.
        rows: the rows of ``results.csv`` (the plan's order).
        summary: the content of ``summary.json``.
        outcomes: the outcomes of the runs executed this time (diagnostics: worker, builds).
    """

    out: Path
    rows: list[Row]
    summary: dict[str, Any]
    outcomes: list[RunOutcome] = field(default_factory=list)


@dataclass(frozen=True)
class _Mission:
    mission: Mission
    scene: Scene
    file: str


def load_campaign_missions(paths: Sequence[str | Path]) -> list[_Mission]:
    """Load and validate every mission (fields and scene) before anything runs.

    Raises:
        CampaignError: no mission, two missions with one name, or a bad mission (the message
            names its file).
    """
    from tpqp.simulation import check_against_scene, default_robot, mission_robot

    if not paths:
        raise CampaignError("a campaign needs at least one mission")
    robot = default_robot()
    # the workers' scene cache: a registered name or a .bt path from the mission's folder
    scenes = WorkerContext()
    loaded: dict[str, _Mission] = {}
    for path in paths:
        try:
            mission = load_mission(path, nq=robot.nq)
            scene = scenes.scene(mission.scene, mission.scene_dir)
            check_against_scene(mission, scene, mission_robot(mission))
        except TpqpError as exc:
            text = str(exc)
            raise CampaignError(text if str(path) in text else f"{path}: {text}") from None
        if mission.name in loaded:
            raise CampaignError(
                f"{path}: mission name {mission.name!r} is also the name of "
                f"{loaded[mission.name].file}"
            )
        loaded[mission.name] = _Mission(mission, scene, str(mission.source or path))
    return list(loaded.values())


def _check_names(kind: str, names: Sequence[str], known: Sequence[str] | None = None) -> list[str]:
    unique = list(dict.fromkeys(n.strip() for n in names if n.strip()))
    if not unique:
        raise CampaignError(f"--{kind}: empty list")
    if known is not None:
        unknown = [n for n in unique if n not in known]
        if unknown:
            raise CampaignError(f"--{kind}: unknown {unknown}; known: {', '.join(known)}")
    return unique


def _recover(out: Path, key: RunKey, mission_file: str) -> Row | None:
    """The row of a run whose folder was written but whose row was not (an interruption)."""
    path = out / "runs" / key.folder / "summary.json"
    try:
        summary = json.loads(path.read_text())
        return row_from_summary(key, summary, mission_file)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _remove_leftovers(out: Path) -> None:
    """Staging folders and temporary files of a campaign process that was killed outright."""
    for path in [*out.glob(".results-*.csv"), *out.glob("runs/*/.*")]:
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


def _write_run(
    out: Path,
    outcome: RunOutcome,
    entry: _Mission,
    keep_runs: bool,
    bags: bool = False,
    ros_distro: str = "humble",
) -> None:
    """Write a run folder next to its final place, then move it there (never half a folder).

    With ``bags``, the run's ROS 2 bag is written from the full folder (it reads ``scene.bt`` and
    ``mission.yaml``, the map taken from memory) before the folder is reduced."""
    from tpqp.simulation import MissionRun

    assert outcome.summary is not None
    final = out / "runs" / outcome.key.folder
    final.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{final.name}-", dir=final.parent))
    try:
        run = MissionRun(
            entry.mission,
            entry.scene,
            outcome.summary,
            outcome.arrays,
            outcome.level_names,
        )
        run.write(staging)
        if keep_runs:
            from tpqp.report import write_report
            from tpqp.viz import write_replay

            write_replay(staging)
            write_report(staging)
        if bags:
            from tpqp.ros import write_bag

            write_bag(staging, staging / BAG_FOLDER, distro=ros_distro, octree=entry.scene.octree)
        if not keep_runs:
            for child in staging.iterdir():
                if child.name not in KEEP_FILES and child.name != BAG_FOLDER:
                    child.unlink()
        if final.exists():
            shutil.rmtree(final)
        os.replace(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def run_campaign(
    missions: Sequence[str | Path],
    out: str | Path,
    solvers: Sequence[str] = ("recursive", "hqp"),
    seeds: Sequence[int] = (0,),
    routes: Sequence[str] = ("direct",),
    workers: int | None = None,
    dask: str | None = None,
    keep_runs: bool = False,
    progress: bool = True,
    progress_interval: float = 10.0,
    dask_processes: bool = True,
    log: Callable[[str], None] | None = None,
    bags: bool = False,
    ros_distro: str = "humble",
) -> CampaignResult:
    """Run every mission x solver x seed x route; write ``results.csv``, ``summary.json``,
    ``campaign.png`` and the run folders in ``out`` (module docstring).

    Args:
        missions: bundled mission names or YAML files.
        out: the campaign folder; rerunning on it resumes.
        solvers, seeds, routes: the other axes of the plan.
        workers: process-pool size or LocalCluster size (default: the number of cores).
        dask: ``None`` (process pool), a scheduler address, or ``"local"`` (LocalCluster).
        keep_runs: keep the full ``tpqp run`` folder of every run.
        progress: show the progress bar (or lines) on stderr.
        progress_interval: seconds between progress lines when stderr is not a terminal.
        dask_processes: LocalCluster workers are processes (``False``: threads of this process).
        log: where messages go (default: print to stderr).
        bags: also write each executed run's ROS 2 bag into its folder (``bag/``); runs reused
            from an earlier call keep what they have.
        ros_distro: the bags' ROS 2 distro (``"humble"`` or ``"jazzy"``).

    Raises:
        CampaignError: a bad mission (named), axis or executor, before anything runs.
        CampaignInterruptedError: Ctrl-C or a dead worker; the finished runs are saved.
    """
    say = log or (lambda text: print(text, file=sys.stderr, flush=True))
    if bags:
        from tpqp.ros import DISTROS

        if ros_distro not in DISTROS:
            raise CampaignError(f"unknown ROS 2 distro {ros_distro!r}; choose one of {DISTROS}")
    solvers = _check_names("solvers", solvers, SOLVERS)
    routes = _check_names("routes", routes, ROUTES)
    seeds = list(dict.fromkeys(int(s) for s in seeds))
    if not seeds:
        raise CampaignError("--seeds: empty list")
    workers = workers if workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {workers}")
    entries = load_campaign_missions(missions)
    by_name = {entry.mission.name: entry for entry in entries}
    plan = [
        RunKey(entry.mission.name, solver, seed, route)
        for entry in entries
        for solver in solvers
        for seed in seeds
        for route in routes
    ]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(out)
    results_path = out / "results.csv"
    rows: dict[RunKey, Row] = {}
    if results_path.exists():
        planned = set(plan)
        for row in read_results(results_path):
            if row_key(row) in planned:
                rows[row_key(row)] = row
    for key in plan:
        if key not in rows:
            recovered = _recover(out, key, by_name[key.mission].file)
            if recovered is not None:
                rows[key] = recovered
    reused = len(rows)
    pending = [key for key in plan if key not in rows]

    def ordered() -> list[Row]:
        return [rows[key] for key in plan if key in rows]

    write_results(results_path, ordered())
    start = time.perf_counter()
    outcomes: list[RunOutcome] = []
    interrupted: str | None = None
    executor: Executor | None = None
    if pending:
        to_run = (by_name[key.mission].mission for key in pending)
        warm = list({(m.scene, str(m.scene_dir)): m for m in to_run}.values())
        if dask is None:
            executor = PoolExecutor(min(workers, len(pending)), warm)
        else:
            executor = DaskExecutor(dask, workers, warm, processes=dask_processes)
        say(
            f"campaign: {len(plan)} runs, {reused} reused from {results_path}, "
            f"{len(pending)} to run on {executor.description}"
        )
    else:
        say(f"campaign: all {len(plan)} runs already in {results_path}; nothing to run")
    failed = sum(1 for r in rows.values() if r["status"] == "error")
    bar = CampaignProgress(len(plan), reused, progress and bool(pending), progress_interval)
    in_flight: dict[Any, RunKey] = {}
    queue: Iterator[RunKey] = iter(pending)
    try:
        if executor is not None:
            exhausted = False
            while True:
                while not exhausted and len(in_flight) < executor.slots():
                    upcoming = next(queue, None)
                    if upcoming is None:
                        exhausted = True
                        break
                    task = RunTask(upcoming, by_name[upcoming.mission].mission)
                    in_flight[executor.submit(task)] = upcoming
                if not in_flight:
                    break
                bar.update(len(rows), len(in_flight), failed)
                for handle in executor.wait(list(in_flight), timeout=min(1.0, progress_interval)):
                    key = in_flight.pop(handle)
                    entry = by_name[key.mission]
                    try:
                        outcome = executor.result(handle)
                    except CampaignInterruptedError:
                        raise
                    except Exception as exc:  # the executor lost the run (e.g. KilledWorker)
                        rows[key] = error_row(
                            key, f"{type(exc).__name__}: {exc}", entry.mission, entry.file
                        )
                        failed += 1
                    else:
                        outcomes.append(outcome)
                        if outcome.error is not None:
                            rows[key] = error_row(key, outcome.error, entry.mission, entry.file)
                            failed += 1
                        else:
                            assert outcome.summary is not None
                            _write_run(out, outcome, entry, keep_runs, bags, ros_distro)
                            rows[key] = row_from_summary(key, outcome.summary, entry.file)
                    write_results(results_path, ordered())
                bar.update(len(rows), len(in_flight), failed)
    except KeyboardInterrupt:
        interrupted = "interrupted"
    except CampaignInterruptedError as exc:
        interrupted = str(exc)
    finally:
        bar.close()
        if executor is not None:
            executor.close(cancel=interrupted is not None or bool(in_flight))
    final_rows = ordered()
    write_results(results_path, final_rows)
    summary = {
        "runs_total": len(plan),
        "runs_executed": len(rows) - reused,
        "runs_reused": reused,
        "runs_failed": sum(1 for r in final_rows if r["status"] == "error"),
        "runs_missing": len(plan) - len(rows),
        "missions": len(entries),
        "solvers": solvers,
        "seeds": seeds,
        "routes": routes,
        "executor": executor.description if executor is not None else None,
        "wall_s": time.perf_counter() - start,
        "groups": summarize(final_rows),
    }
    _write_json(out / "summary.json", summary)
    if final_rows:
        plot_campaign(final_rows, out / "campaign.png")
    if interrupted is not None:
        raise CampaignInterruptedError(
            f"campaign {interrupted}: {len(rows)} of {len(plan)} runs done and saved in "
            f"{results_path}; rerun the same command to run the other {len(plan) - len(rows)}"
        )
    say(
        f"campaign: {summary['runs_executed']} executed, {reused} reused, "
        f"{summary['runs_failed']} failed; written to {out}/"
    )
    return CampaignResult(out, final_rows, summary, outcomes)


__all__ = [
    "COLUMNS",
    "CampaignProgress",
    "CampaignResult",
    "KEEP_FILES",
    "ROUTES",
    "Row",
    "SOLVERS",
    "error_row",
    "load_campaign_missions",
    "parse_seeds",
    "plot_campaign",
    "read_results",
    "row_from_summary",
    "row_key",
    "run_campaign",
    "summarize",
    "wilson_interval",
    "write_results",
]
