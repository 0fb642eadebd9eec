"""Campaigns: every mission x solver x seed x route, on a process pool or a Dask cluster.

A campaign answers "how often does it work": it runs :func:`tpqp.simulate` (the
function behind ``tpqp run``, nothing else) for every combination and writes, in ``DIR``:

* ``runs/<mission>/<solver>_<route>_seed<seed>/``: what :meth:`MissionRun.write` writes, reduced
  to ``summary.json`` and ``trajectory.npz`` (``keep_runs``: the full ``tpqp run`` folder, with
  ``scene.bt``, ``mission.yaml``, ``replay.html`` and ``report.png``);
* ``results.csv``: one row per run (:data:`COLUMNS`), rewritten atomically after every run;
* ``summary.json``: per solver x route the success rate with its 95 % Wilson interval,
  collisions and clearance (:func:`summarize`), and the run counts;
* ``campaign.png``: :func:`plot_campaign`.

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

import csv
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tpqp.errors import CampaignError, CampaignInterruptedError, TpqpError
from tpqp.executors import (
    DaskExecutor,
    Executor,
    PoolExecutor,
    RunKey,
    RunOutcome,
    RunTask,
)
from tpqp.mission import ROUTE_CHOICES, Mission, load_mission
from tpqp.scenes import Scene, load_scene

COLUMNS: tuple[str, ...] = (
    "mission",
    "solver",
    "seed",
    "route",
    "status",
    "completed",
    "waypoints_reached",
    "waypoints_total",
    "collisions",
    "min_clearance_m",
    "sim_time_s",
    "wall_s",
    "random_noise_steps",
    "valve_turned_deg",
    "failure",
    "mission_file",
)
"""Columns of ``results.csv``; ``status`` is ``done`` or ``error`` (the run raised)."""

_INT_COLUMNS = {"seed", "waypoints_reached", "waypoints_total", "collisions", "random_noise_steps"}
_FLOAT_COLUMNS = {"min_clearance_m", "sim_time_s", "wall_s", "valve_turned_deg"}
_BOOL_COLUMNS = {"completed"}

ROUTES = ROUTE_CHOICES
"""Route names a campaign accepts (:data:`tpqp.mission.ROUTE_CHOICES`); :func:`tpqp.simulate`
decides what each one does."""

SOLVERS = ("recursive", "hqp")
"""Solver names a campaign accepts."""

KEEP_FILES = ("summary.json", "trajectory.npz")
"""Files a run folder keeps when the campaign does not keep full runs."""

Row = dict[str, Any]


# -- the plan -----------------------------------------------------------------------------------
def row_key(row: Row) -> RunKey:
    """The run a ``results.csv`` row belongs to."""
    return RunKey(str(row["mission"]), str(row["solver"]), int(row["seed"]), str(row["route"]))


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


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (E. B. Wilson, 1927; Newcombe, Stat. Med.
    17, 1998, method 3), computed by :meth:`scipy.stats.binomtest(...).proportion_ci`.

    .. math:: \\frac{\\hat p + \\frac{z^2}{2n} \\pm z \\sqrt{\\frac{\\hat p (1 - \\hat p)}{n}
              + \\frac{z^2}{4 n^2}}}{1 + \\frac{z^2}{n}}

    No trials: ``(0, 1)``.

    Raises:
        CampaignError: negative counts or more successes than trials.
    """
    from scipy.stats import binomtest

    if trials < 0 or successes < 0 or successes > trials:
        raise CampaignError(
            f"wilson_interval: need 0 <= successes <= trials, got {successes}/{trials}"
        )
    if trials == 0:
        return 0.0, 1.0
    interval = binomtest(successes, trials).proportion_ci(confidence, method="wilson")
    return float(interval.low), float(interval.high)


# -- rows ---------------------------------------------------------------------------------------
def row_from_summary(key: RunKey, summary: dict[str, Any], mission_file: str) -> Row:
    """The ``results.csv`` row of a finished run, from its ``summary.json``."""
    completed = bool(summary["all_reached"]) and int(summary["collisions"]) == 0
    return {
        "mission": key.mission,
        "solver": key.solver,
        "seed": key.seed,
        "route": key.route,
        "status": "done",
        "completed": completed,
        "waypoints_reached": int(summary["waypoints_reached"]),
        "waypoints_total": int(summary["waypoints_total"]),
        "collisions": int(summary["collisions"]),
        "min_clearance_m": float(summary["min_clearance_m"]),
        "sim_time_s": float(summary["sim_time_s"]),
        "wall_s": float(summary["wall_s"]),
        "random_noise_steps": int(summary["random_noise_steps"]),
        "valve_turned_deg": summary.get("valve_turned_deg"),
        "failure": summary.get("failure")
        or (f"{summary['collisions']} steps in collision" if not completed else None),
        "mission_file": mission_file,
    }


def error_row(key: RunKey, error: str, mission: Mission, mission_file: str) -> Row:
    """The row of a run that raised."""
    return {
        "mission": key.mission,
        "solver": key.solver,
        "seed": key.seed,
        "route": key.route,
        "status": "error",
        "completed": False,
        "waypoints_reached": 0,
        "waypoints_total": len(mission.waypoints),
        "collisions": None,
        "min_clearance_m": None,
        "sim_time_s": None,
        "wall_s": None,
        "random_noise_steps": None,
        "valve_turned_deg": None,
        "failure": error,
        "mission_file": mission_file,
    }


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _parse(column: str, text: str) -> Any:
    if text == "":
        return None
    if column in _BOOL_COLUMNS:
        return text == "true"
    if column in _INT_COLUMNS:
        return int(text)
    if column in _FLOAT_COLUMNS:
        return float(text)
    return text


def write_results(path: Path, rows: Iterable[Row]) -> None:
    """Write ``results.csv`` atomically: a temporary file in the same folder, then a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=".results-", suffix=".csv", dir=path.parent)
    try:
        with os.fdopen(handle, "w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(COLUMNS)
            for row in rows:
                writer.writerow([_cell(row.get(column)) for column in COLUMNS])
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def read_results(path: str | Path) -> list[Row]:
    """The rows of a ``results.csv``, typed (bools, ints, floats; empty cells are ``None``).

    Raises:
        CampaignError: a file whose header is not :data:`COLUMNS` or a row of the wrong length.
    """
    path = Path(path)
    with path.open(newline="") as stream:
        reader = csv.reader(stream)
        header = next(reader, None)
        if header is None:
            return []
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise CampaignError(f"{path}: not a campaign results file (missing columns {missing})")
        rows = []
        for number, cells in enumerate(reader, start=2):
            if len(cells) != len(header):
                raise CampaignError(
                    f"{path}:{number}: expected {len(header)} cells, got {len(cells)}"
                )
            rows.append({c: _parse(c, v) for c, v in zip(header, cells, strict=True)})
    return rows


def _write_json(path: Path, document: Any) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(json.dumps(document, indent=2) + "\n")
    os.replace(temporary, path)


# -- summary and figure -------------------------------------------------------------------------
def summarize(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """Per solver x route (in order of appearance): runs, completions, the rate and its 95 %
    Wilson interval, runs with collisions, errors, the median and worst minimum clearance, and
    the simulated time of the completed runs."""
    groups: dict[tuple[str, str], list[Row]] = {}
    for row in rows:
        groups.setdefault((row["solver"], row["route"]), []).append(row)
    out = []
    for (solver, route), members in groups.items():
        completed = sum(1 for r in members if r["completed"])
        clearances = [r["min_clearance_m"] for r in members if r["min_clearance_m"] is not None]
        times = [r["sim_time_s"] for r in members if r["completed"]]
        lo, hi = wilson_interval(completed, len(members))
        out.append(
            {
                "solver": solver,
                "route": route,
                "runs": len(members),
                "completed": completed,
                "rate": completed / len(members),
                "ci95": [lo, hi],
                "collisions": sum(1 for r in members if (r["collisions"] or 0) > 0),
                "collision_steps": sum(r["collisions"] or 0 for r in members),
                "errors": sum(1 for r in members if r["status"] == "error"),
                "min_clearance_m": {
                    "median": float(np.median(clearances)) if clearances else None,
                    "worst": float(np.min(clearances)) if clearances else None,
                },
                "sim_time_s_completed": {
                    "median": float(np.median(times)) if times else None,
                    "max": float(np.max(times)) if times else None,
                },
            }
        )
    return out


def plot_campaign(rows: Sequence[Row], path: str | Path | None = None) -> Any:
    """Success rate per solver x route with its 95 % interval, the distribution of the minimum
    clearance, and the time to complete. Returns the matplotlib ``Figure`` (saved if ``path``)."""
    from matplotlib.figure import Figure

    groups = summarize(rows)
    labels = [f"{g['solver']}\n{g['route']}" for g in groups]
    figure = Figure(figsize=(12.0, 3.8), layout="constrained")
    rate_ax, clearance_ax, time_ax = figure.subplots(1, 3)
    x = np.arange(len(groups))
    rates = np.array([g["rate"] for g in groups])
    errors = np.array([[g["rate"] - g["ci95"][0], g["ci95"][1] - g["rate"]] for g in groups]).T
    rate_ax.bar(x, rates, color="tab:blue", alpha=0.7)
    if len(groups):
        rate_ax.errorbar(x, rates, yerr=errors, fmt="none", ecolor="black", capsize=5)
    for xi, g in zip(x, groups, strict=True):
        rate_ax.text(xi, 0.02, f"{g['completed']}/{g['runs']}", ha="center", va="bottom")
    rate_ax.set(xticks=x, xticklabels=labels, ylim=(0.0, 1.05), ylabel="completed (95 % Wilson)")
    rate_ax.set_title("success rate")

    def by_group(column: str, completed_only: bool = False) -> list[np.ndarray]:
        values = []
        for g in groups:
            members = [
                r[column]
                for r in rows
                if (r["solver"], r["route"]) == (g["solver"], g["route"])
                and r[column] is not None
                and (r["completed"] or not completed_only)
            ]
            values.append(np.asarray(members, dtype=float))
        return values

    for ax, values, title, unit in (
        (clearance_ax, by_group("min_clearance_m"), "minimum clearance", "[m]"),
        (time_ax, by_group("sim_time_s", completed_only=True), "time to complete (sim)", "[s]"),
    ):
        shown = [v if v.size else np.array([np.nan]) for v in values]
        ax.boxplot(shown, positions=x, widths=0.5, showfliers=False)
        rng = np.random.default_rng(0)
        for xi, v in zip(x, values, strict=True):
            ax.scatter(xi + rng.uniform(-0.15, 0.15, v.size), v, s=8, alpha=0.6)
        ax.set(xticks=x, xticklabels=labels, ylabel=unit)
        ax.set_title(title)
    clearance_ax.axhline(0.0, color="tab:red", linewidth=1.0)
    if path is not None:
        figure.savefig(path, dpi=110)
    return figure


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
    from tpqp.simulation import check_against_scene, default_robot

    if not paths:
        raise CampaignError("a campaign needs at least one mission")
    robot = default_robot()
    scenes: dict[str, Scene] = {}
    loaded: dict[str, _Mission] = {}
    for path in paths:
        try:
            mission = load_mission(path, nq=robot.nq)
            if mission.scene not in scenes:
                scenes[mission.scene] = load_scene(mission.scene)
            check_against_scene(mission, scenes[mission.scene], robot)
        except TpqpError as exc:
            text = str(exc)
            raise CampaignError(text if str(path) in text else f"{path}: {text}") from None
        if mission.name in loaded:
            raise CampaignError(
                f"{path}: mission name {mission.name!r} is also the name of "
                f"{loaded[mission.name].file}"
            )
        loaded[mission.name] = _Mission(mission, scenes[mission.scene], str(mission.source or path))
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


def _write_run(out: Path, outcome: RunOutcome, entry: _Mission, keep_runs: bool) -> None:
    """Write a run folder next to its final place, then move it there (never half a folder)."""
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
        else:
            for child in staging.iterdir():
                if child.name not in KEEP_FILES:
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

    Raises:
        CampaignError: a bad mission (named), axis or executor, before anything runs.
        CampaignInterruptedError: Ctrl-C or a dead worker; the finished runs are saved.
    """
    say = log or (lambda text: print(text, file=sys.stderr, flush=True))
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
                            _write_run(out, outcome, entry, keep_runs)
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
