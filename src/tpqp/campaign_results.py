"""The results of a campaign: one row per run in ``results.csv`` (:data:`COLUMNS`), written
atomically and read back typed, and what they sum up to: per solver x route the success rate
with its 95 % Wilson interval (:func:`summarize`) and ``campaign.png`` (:func:`plot_campaign`).

Also imported from :mod:`tpqp.campaign`, which runs the campaign and writes them.
"""

from __future__ import annotations

import csv
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tpqp.errors import CampaignError
from tpqp.executors import RunKey
from tpqp.mission import Mission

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

Row = dict[str, Any]


def row_key(row: Row) -> RunKey:
    """The run a ``results.csv`` row belongs to."""
    return RunKey(str(row["mission"]), str(row["solver"]), int(row["seed"]), str(row["route"]))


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
