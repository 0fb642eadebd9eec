"""Plots of one run folder (``summary.json`` + ``trajectory.npz``, see docs/run_format.md).

:func:`write_report` writes ``report.png`` (one figure, several panels) and, when the run was
made with ``--compare`` (``dq_other`` present), ``compare.png``. Every panel is also available
as a ``plot_*`` function returning a matplotlib ``Figure`` (or drawing into a given ``Axes``),
for notebooks.

Figures are built with ``matplotlib.figure.Figure`` directly (the Agg canvas, no pyplot), so
the module never changes the global backend and is safe in headless runs and in notebooks.
Arrays missing from a run are shown as a note inside their panel rather than failing.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from tpqp.errors import TpqpError

#: Arrays of ``trajectory.npz`` documented in docs/run_format.md (``dq_other`` is optional).
TRAJECTORY_ARRAYS = (
    "t",
    "q",
    "dq",
    "mode",
    "waypoint",
    "tool_position",
    "target_position",
    "position_error",
    "angle_error",
    "clearance",
    "level_residual",
    "level_rows",
    "level_active",
    "obstacle_rows",
    "sphere_active_1",
    "sphere_active_2",
    "random_noise",
    "solver_time",
)
OPTIONAL_ARRAYS = ("dq_other",)
ROUTE_ARRAYS = ("route_points", "route_waypoint")
"""Not per step: via-points of the planned routes (m, 3) and the waypoint of each (m,)."""
RESIDUAL_FLOOR = 1e-12  # [task units] residuals below this are drawn at this value (log axes)
ERROR_FLOOR = 1e-4  # [m] and [deg]: waypoint errors below this are drawn at this value
MODE_COLORS = {1: "#2E86C1", 2: "#E67E22"}
DOF_NAMES = ("x", "y", "z", "yaw", "j1", "j2", "j3", "j4")


class RunFileError(TpqpError, ValueError):
    """A run folder with a missing or unreadable file, or arrays of inconsistent length."""


@dataclass(frozen=True)
class RunRecord:
    """The files of one run folder, read once.

    Attributes:
        directory: the run folder.
        summary: the content of ``summary.json`` (empty if the file is absent).
        arrays: the per-step arrays of ``trajectory.npz``, each with ``len(t)`` rows.
        extras: other arrays of ``trajectory.npz`` that are not per step (e.g. names).
    """

    directory: Path
    summary: Mapping[str, Any]
    arrays: Mapping[str, np.ndarray] = field(repr=False)
    extras: Mapping[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def t(self) -> np.ndarray:
        """Time of each step [s]."""
        return self.arrays["t"]

    @property
    def steps(self) -> int:
        """Number of recorded steps."""
        return len(self.t)

    @property
    def level_names(self) -> list[str]:
        """Names of the priority levels (``summary.json``), ``level i`` when not given."""
        count = self.arrays["level_residual"].shape[1] if "level_residual" in self.arrays else 0
        names = [
            str(n) for n in self.summary.get("level_names", self.extras.get("level_names", []))
        ]
        return names[:count] + [f"level {i}" for i in range(len(names), count)]

    @property
    def has_compare(self) -> bool:
        """Whether the run holds the other solver's ``dq_other``."""
        return "dq_other" in self.arrays

    def has(self, *names: str) -> bool:
        """Whether every named array is present."""
        return all(name in self.arrays for name in names)

    def array(self, name: str) -> np.ndarray:
        """One array by name.

        Raises:
            RunFileError: the run has no such array.
        """
        if name not in self.arrays:
            raise RunFileError(
                f"{self.directory / 'trajectory.npz'}: no array '{name}' "
                f"(present: {sorted(self.arrays)})"
            )
        return self.arrays[name]


def load_run(run_dir: str | Path) -> RunRecord:
    """Read ``trajectory.npz`` (required) and ``summary.json`` (optional) of a run folder.

    Raises:
        RunFileError: the folder or ``trajectory.npz`` is missing or unreadable, ``t`` is
            missing, a documented array has a first dimension other than ``len(t)``, or
            ``summary.json`` is not a JSON object. Undocumented arrays that are not per step
            are kept in :attr:`RunRecord.extras`.
    """
    directory = Path(run_dir)
    trajectory_path = directory / "trajectory.npz"
    if not trajectory_path.is_file():
        raise RunFileError(f"{trajectory_path}: missing (is '{directory}' a run folder?)")
    try:
        with np.load(trajectory_path, allow_pickle=False) as archive:
            arrays = {name: np.asarray(archive[name]) for name in archive.files}
    except (OSError, ValueError) as exc:
        raise RunFileError(f"{trajectory_path}: cannot be read: {exc}") from None
    if "t" not in arrays:
        raise RunFileError(f"{trajectory_path}: no time array 't'")
    steps = len(arrays["t"])
    per_step = {}
    extras = {}
    for name, values in arrays.items():
        if name in ROUTE_ARRAYS:
            extras[name] = values
        elif values.ndim > 0 and len(values) == steps:
            per_step[name] = values
        elif name in TRAJECTORY_ARRAYS or name in OPTIONAL_ARRAYS:
            raise RunFileError(
                f"{trajectory_path}: array '{name}' has shape {values.shape}, expected "
                f"{steps} rows (one per step of 't')"
            )
        else:
            extras[name] = values
    summary: dict[str, Any] = {}
    summary_path = directory / "summary.json"
    if summary_path.is_file():
        try:
            summary = json.loads(summary_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise RunFileError(f"{summary_path}: not valid JSON: {exc}") from None
        if not isinstance(summary, dict):
            raise RunFileError(f"{summary_path}: expected a JSON object")
    return RunRecord(directory=directory, summary=summary, arrays=per_step, extras=extras)


# -- helpers ------------------------------------------------------------------------------------
def _as_run(run: RunRecord | str | Path) -> RunRecord:
    return run if isinstance(run, RunRecord) else load_run(run)


def _target(ax: Axes | None, size: tuple[float, float] = (9.0, 3.2)) -> tuple[Figure, Axes]:
    if ax is not None:
        figure = ax.get_figure()
        assert isinstance(figure, Figure)
        return figure, ax
    figure = Figure(figsize=size, layout="constrained")
    return figure, figure.add_subplot()


def _missing(ax: Axes, names: Sequence[str]) -> None:
    ax.text(
        0.5,
        0.5,
        "not in this run: " + ", ".join(names),
        transform=ax.transAxes,
        ha="center",
        va="center",
        color="0.4",
    )


def _segments(values: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` index ranges over which ``values`` is constant."""
    if len(values) == 0:
        return []
    change = np.flatnonzero(values[1:] != values[:-1]) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [len(values)]])
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _step_edges(t: np.ndarray) -> np.ndarray:
    """Time edges (k+1,) of the steps: step i lasts [t_i, t_{i+1}), the last one a median dt."""
    if len(t) == 0:
        return np.zeros(1)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    return np.concatenate([t, [t[-1] + dt]])


def _shade_modes(ax: Axes, run: RunRecord, alpha: float = 0.08) -> None:
    if not run.has("mode"):
        return
    edges = _step_edges(run.t)
    mode = run.arrays["mode"]
    for start, stop in _segments(mode):
        color = MODE_COLORS.get(int(mode[start]), "0.5")
        ax.axvspan(edges[start], edges[stop], color=color, alpha=alpha, lw=0)


# -- panels -------------------------------------------------------------------------------------
def plot_residuals(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Residual norm of each priority level over time (log scale)."""
    run = _as_run(run)
    figure, ax = _target(ax)
    ax.set_title("task residual per level")
    if not run.has("level_residual"):
        _missing(ax, ["level_residual"])
        return figure
    residual = np.asarray(run.arrays["level_residual"], dtype=float)
    for index, name in enumerate(run.level_names):
        ax.semilogy(run.t, np.maximum(residual[:, index], RESIDUAL_FLOOR), lw=1.0, label=name)
    positive = residual[np.isfinite(residual) & (residual > RESIDUAL_FLOOR)]
    if positive.size:
        # levels solved exactly (zero residual) sit on the lower edge instead of at 1e-12
        ax.set_ylim(bottom=max(RESIDUAL_FLOOR, 0.3 * float(positive.min())))
    ax.set_ylabel("residual norm")
    ax.legend(fontsize="x-small", ncol=min(4, max(1, residual.shape[1])), loc="upper right")
    ax.grid(True, which="major", alpha=0.3)
    return figure


def plot_activation(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Active set-based rows per level, obstacle rows compiled, random-noise periods (and
    solver failures when the run records ``solver_ok``)."""
    run = _as_run(run)
    figure, ax = _target(ax)
    ax.set_title("set-based rows")
    drawn = False
    if run.has("level_active"):
        active = np.asarray(run.arrays["level_active"])
        for index, name in enumerate(run.level_names):
            if active.ndim == 2 and np.any(active[:, index] > 0):
                ax.step(run.t, active[:, index], where="post", lw=1.0, label=f"active: {name}")
                drawn = True
    if run.has("obstacle_rows"):
        ax.step(
            run.t,
            run.arrays["obstacle_rows"],
            where="post",
            lw=1.0,
            ls="--",
            color="k",
            label="obstacle rows compiled",
        )
        drawn = True
    if run.has("random_noise") and np.any(run.arrays["random_noise"]):
        edges = _step_edges(run.t)
        noise = np.asarray(run.arrays["random_noise"], dtype=bool)
        for number, (start, stop) in enumerate(_segments(noise)):
            if noise[start]:
                label = "random noise on" if number < 2 else None
                ax.axvspan(edges[start], edges[stop], color="#8E44AD", alpha=0.2, lw=0, label=label)
        drawn = True
    if run.has("solver_ok") and not np.all(run.arrays["solver_ok"]):
        failed = run.t[~np.asarray(run.arrays["solver_ok"], dtype=bool)]
        ax.plot(failed, np.zeros_like(failed), "x", color="#C0392B", label="solver failure")
        drawn = True
    if not drawn:
        _missing(ax, ["level_active", "obstacle_rows", "random_noise"])
        return figure
    ax.set_ylabel("rows")
    ax.legend(fontsize="x-small", loc="upper right", ncol=2)
    ax.grid(True, alpha=0.3)
    return figure


def plot_sphere_activity(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Raster of the safety spheres with an active avoidance row (grey: mode not in use)."""
    run = _as_run(run)
    figure, ax = _target(ax)
    ax.set_title("safety spheres with an active avoidance row")
    present = [m for m in (1, 2) if run.has(f"sphere_active_{m}")]
    if not present:
        _missing(ax, ["sphere_active_1", "sphere_active_2"])
        return figure
    mode = run.arrays["mode"] if run.has("mode") else None
    rows, labels, boundaries = [], [], []
    for m in present:
        flags = np.asarray(run.arrays[f"sphere_active_{m}"], dtype=bool).reshape(run.steps, -1)
        in_use = np.ones(run.steps, dtype=bool) if mode is None else mode == m
        # 0: mode not in use, 1: in use and inactive, 2: active
        codes = np.where(in_use[:, None], 1 + flags.astype(int), 0)
        rows.append(codes.T)
        labels += [f"m{m} s{j}" for j in range(flags.shape[1])]
        boundaries.append(sum(len(r) for r in rows))
    raster = np.concatenate(rows, axis=0)
    edges = _step_edges(run.t)
    ax.imshow(
        raster,
        aspect="auto",
        interpolation="nearest",
        cmap=ListedColormap(["#E5E7E9", "#FFFFFF", "#E74C3C"]),
        vmin=0,
        vmax=2,
        extent=(float(edges[0]), float(edges[-1]), len(raster) - 0.5, -0.5),
    )
    for boundary in boundaries[:-1]:
        ax.axhline(boundary - 0.5, color="k", lw=0.8)
    ax.set_yticks(range(len(labels)), labels, fontsize="x-small")
    return figure


def plot_clearance(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """True clearance of the robot to the map over time, with the zero line and the minimum."""
    run = _as_run(run)
    figure, ax = _target(ax)
    ax.set_title("true clearance (URDF geometry vs full map)")
    if not run.has("clearance"):
        _missing(ax, ["clearance"])
        return figure
    clearance = np.asarray(run.arrays["clearance"], dtype=float)
    finite = np.isfinite(clearance)
    ax.plot(run.t, clearance, lw=1.0, color="#1F618D")
    ax.axhline(0.0, color="#C0392B", lw=1.0)
    if np.any(finite):
        index = int(np.nanargmin(np.where(finite, clearance, np.inf)))
        value = float(clearance[index])
        ax.plot(run.t[index], value, "v", color="#C0392B", ms=7)
        ax.annotate(
            f"min {value:.3f} m at {run.t[index]:.1f} s",
            (run.t[index], value),
            xytext=(6, 8),
            textcoords="offset points",
            fontsize="small",
            color="#C0392B",
            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1.5},
        )
        collisions = int(np.count_nonzero(clearance[finite] < 0.0))
        if collisions:
            ax.fill_between(run.t, clearance, 0.0, where=clearance < 0, color="#C0392B", alpha=0.3)
        top = float(np.nanpercentile(clearance[finite], 99))
        ax.set_ylim(min(-0.05, value - 0.05), max(0.1, 1.1 * top))
    ax.set_ylabel("clearance [m]")
    ax.grid(True, alpha=0.3)
    return figure


def plot_timeline(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Waypoint and obstacle-mode bands, with the position error to the waypoint (log)."""
    run = _as_run(run)
    figure, ax = _target(ax)
    ax.set_title("waypoints (bands coloured by mode) and position error")
    if not run.has("waypoint"):
        _missing(ax, ["waypoint"])
        return figure
    edges = _step_edges(run.t)
    waypoint = np.asarray(run.arrays["waypoint"])
    mode = np.asarray(run.arrays["mode"]) if run.has("mode") else np.ones(run.steps, int)
    described = list(run.summary.get("waypoints", []))
    span = float(edges[-1] - edges[0]) or 1.0
    for number, (start, stop) in enumerate(_segments(waypoint)):
        color = MODE_COLORS.get(int(mode[start]), "0.5")
        ax.axvspan(edges[start], edges[stop], color=color, alpha=0.12 + 0.08 * (number % 2), lw=0)
        index = int(waypoint[start])
        name = described[index].get("name", str(index)) if 0 <= index < len(described) else index
        wide = (edges[stop] - edges[start]) / span > 0.08  # room for the name
        ax.text(
            0.5 * (edges[start] + edges[stop]),
            0.97 - 0.07 * (number % 2),
            f"{index}: {name}" if wide else f"{index}",
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize="x-small",
            clip_on=True,
        )
    for entry in described:
        reached_at = entry.get("reached_at_s")
        if entry.get("reached") and reached_at is not None:
            ax.axvline(float(reached_at), color="#196F3D", lw=0.8, ls=":")
    if run.has("position_error"):
        error = np.maximum(np.asarray(run.arrays["position_error"], float), ERROR_FLOOR)
        ax.semilogy(run.t, error, color="k", lw=1.0, label="position error [m]")
        if run.has("angle_error"):
            degrees = np.degrees(np.asarray(run.arrays["angle_error"], float))
            angle = np.maximum(degrees, ERROR_FLOOR)
            ax.semilogy(run.t, angle, color="0.45", lw=0.8, label="angle error [deg]")
        ax.set_ylim(bottom=ERROR_FLOOR)
        ax.legend(fontsize="x-small", loc="lower left")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    return figure


def route_legs(run: RunRecord) -> list[tuple[int, np.ndarray]]:
    """The planned routes of a run: (waypoint index, (n, 3) via-points of the frame) each."""
    points = np.asarray(run.extras.get("route_points", np.zeros((0, 3))), dtype=float)
    owners = np.asarray(run.extras.get("route_waypoint", np.zeros(0, int)), dtype=int)
    if points.ndim != 2 or points.shape[0] == 0 or owners.shape != (points.shape[0],):
        return []
    return [(int(w), points[owners == w]) for w in np.unique(owners)]


def plot_route(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Plan view (north up, east right) of the frame's path, the waypoints and every planned
    route's via-points."""
    run = _as_run(run)
    figure, ax = _target(ax, size=(4.5, 4.5))
    ax.set_title("path (plan view) and planned routes")
    if not run.has("tool_position"):
        _missing(ax, ["tool_position"])
        return figure
    tool = np.asarray(run.arrays["tool_position"], dtype=float)
    modes = np.asarray(run.arrays.get("mode", np.ones(run.steps, int)), dtype=int)
    for mode in sorted(set(modes.tolist())):
        shown = np.where(modes == mode, tool[:, 0], np.nan)
        color = MODE_COLORS.get(mode, "0.4")
        ax.plot(tool[:, 1], shown, lw=1.0, color=color, label=f"frame, mode {mode}")
    for number, (waypoint, points) in enumerate(route_legs(run)):
        label = "planned route (via-points)" if number == 0 else None
        ax.plot(points[:, 1], points[:, 0], "o--", color="#8E44AD", ms=3, lw=0.9, label=label)
        ax.annotate(str(waypoint), (points[-1, 1], points[-1, 0]), fontsize="x-small")
    described = run.summary.get("waypoints") or []
    positions = [w["position"] for w in described if isinstance(w, Mapping) and "position" in w]
    if positions:
        marks = np.asarray(positions, dtype=float)
        ax.plot(marks[:, 1], marks[:, 0], "k+", ms=7, label="waypoints")
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize="x-small", loc="best")
    ax.grid(True, alpha=0.3)
    return figure


def plot_solver_time(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Histogram of the per-step solve time [ms] with its median and 95th percentile."""
    run = _as_run(run)
    figure, ax = _target(ax, size=(4.5, 3.2))
    ax.set_title(f"solver time ({run.summary.get('solver', 'solver')})")
    if not run.has("solver_time"):
        _missing(ax, ["solver_time"])
        return figure
    milliseconds = 1e3 * np.asarray(run.arrays["solver_time"], dtype=float)
    milliseconds = milliseconds[np.isfinite(milliseconds)]
    if milliseconds.size == 0:
        _missing(ax, ["finite solver_time"])
        return figure
    low, high = float(milliseconds.min()), float(milliseconds.max())
    if low > 0.0 and high > 3.0 * low:
        # long tails (a few slow solves) would squash a linear histogram into one bar
        ax.hist(milliseconds, bins=np.geomspace(low, high, 41).tolist(), color="#5D6D7E")
        ax.set_xscale("log")
    else:
        ax.hist(milliseconds, bins=40, color="#5D6D7E")
    for quantile, style in ((50, "-"), (95, "--")):
        value = float(np.percentile(milliseconds, quantile))
        ax.axvline(value, color="#C0392B", ls=style, lw=1.0, label=f"p{quantile} {value:.2f} ms")
    ax.set_xlabel("solve time [ms]")
    ax.set_ylabel("steps")
    ax.legend(fontsize="x-small")
    return figure


def summary_lines(run: RunRecord) -> list[str]:
    """Short text lines of the run's headline figures (``summary.json``)."""
    summary = run.summary
    lines = [
        f"mission: {summary.get('mission', '?')}   scene: {summary.get('scene', '?')}",
        *([f"failure: {summary['failure']}"] if summary.get("failure") else []),
        f"solver: {summary.get('solver', '?')}   seed: {summary.get('seed', '?')}",
        *([] if summary.get("avoidance", True) else ["obstacle avoidance: OFF"]),
        f"waypoints reached: {summary.get('waypoints_reached', '?')}"
        f" / {summary.get('waypoints_total', '?')}",
        f"collisions (steps): {summary.get('collisions', '?')}",
    ]
    min_clearance = summary.get("min_clearance_m")
    if isinstance(min_clearance, (int, float)) and math.isfinite(min_clearance):
        lines.append(f"min clearance: {min_clearance:.3f} m")
    lines.append(f"steps: {run.steps}   sim time: {float(run.t[-1]) if run.steps else 0:.1f} s")
    timing = summary.get("solver_time_ms")
    if isinstance(timing, Mapping):
        lines.append(
            "solve [ms]: median {:.2f}  p95 {:.2f}  max {:.2f}".format(
                *(float(timing.get(k, float("nan"))) for k in ("median", "p95", "max"))
            )
        )
    if "route_legs_planned" in summary:
        lines.append(
            f"route legs planned: {summary['route_legs_planned']}"
            f"   planning: {float(summary.get('planning_time_s', 0.0)):.2f} s"
        )
    for key in ("nan_steps", "solver_failures", "random_noise_steps"):
        if key in summary:
            lines.append(f"{key.replace('_', ' ')}: {summary[key]}")
    if summary.get("valve_turned_deg") is not None:
        lines.append(f"valve turned: {float(summary['valve_turned_deg']):.1f} deg")
    return lines


def plot_summary_text(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """The headline figures of ``summary.json`` as text."""
    run = _as_run(run)
    figure, ax = _target(ax, size=(4.5, 3.2))
    ax.set_axis_off()
    reached = run.summary.get("all_reached")
    verdict = {True: "ALL WAYPOINTS REACHED", False: "MISSION NOT COMPLETED"}.get(bool(reached), "")
    if reached is None:
        verdict = ""
    ax.text(0.0, 1.0, verdict, transform=ax.transAxes, va="top", fontsize="medium",
            color="#196F3D" if reached else "#C0392B", fontweight="bold")  # fmt: skip
    ax.text(0.0, 0.9, "\n".join(summary_lines(run)), transform=ax.transAxes, va="top",
            fontsize="small", family="monospace", linespacing=1.5)  # fmt: skip
    return figure


def report_figure(run: RunRecord | str | Path) -> Figure:
    """The full report: five time panels sharing the time axis, solver time, the plan view
    with the planned routes, and the summary."""
    run = _as_run(run)
    figure = Figure(figsize=(16.0, 15.0), layout="constrained")
    title = f"tpqp run: {run.summary.get('mission', run.directory.name)}"
    figure.suptitle(title, fontsize="large")
    grid = figure.add_gridspec(5, 2, width_ratios=(3.2, 1.0), height_ratios=(1, 1, 0.9, 1, 1))
    first = figure.add_subplot(grid[0, 0])
    time_axes = [first] + [figure.add_subplot(grid[row, 0], sharex=first) for row in range(1, 5)]
    plot_residuals(run, time_axes[0])
    plot_activation(run, time_axes[1])
    plot_sphere_activity(run, time_axes[2])
    plot_clearance(run, time_axes[3])
    plot_timeline(run, time_axes[4])
    for ax in time_axes[:-1]:
        ax.tick_params(labelbottom=False)
    for ax in (time_axes[0], time_axes[1], time_axes[3]):
        _shade_modes(ax, run)
    plot_solver_time(run, figure.add_subplot(grid[0, 1]))
    plot_route(run, figure.add_subplot(grid[1:3, 1]))
    plot_summary_text(run, figure.add_subplot(grid[3:5, 1]))
    return figure


def plot_compare(run: RunRecord | str | Path) -> Figure:
    """Difference between the two solvers' steps: ``||dq - dq_other||`` and per-DOF RMS.

    Raises:
        RunFileError: the run has no ``dq_other`` (it was not made with ``--compare``).
    """
    run = _as_run(run)
    dq = np.asarray(run.array("dq"), dtype=float)
    other = np.asarray(run.array("dq_other"), dtype=float)
    difference = dq - other
    norm = np.linalg.norm(difference, axis=1)
    scale = np.maximum(np.linalg.norm(dq, axis=1), 1e-12)
    figure = Figure(figsize=(14.0, 8.0), layout="constrained")
    figure.suptitle(
        f"solver comparison: {run.summary.get('solver', 'solver')} vs "
        f"{run.summary.get('compare_solver', 'the other solver')} "
        f"({run.summary.get('mission', run.directory.name)})"
    )
    grid = figure.add_gridspec(2, 2, width_ratios=(3.0, 1.0))
    ax_norm = figure.add_subplot(grid[0, 0])
    ax_rel = figure.add_subplot(grid[1, 0], sharex=ax_norm)
    ax_dof = figure.add_subplot(grid[:, 1])
    ax_norm.semilogy(run.t, np.maximum(norm, 1e-16), lw=1.0, color="#1F618D")
    ax_norm.set_ylabel("||dq - dq_other||")
    ax_norm.set_title("per-step difference of the commanded velocity")
    ax_rel.semilogy(run.t, np.maximum(norm / scale, 1e-16), lw=1.0, color="#7D3C98")
    ax_rel.set_ylabel("relative to ||dq||")
    ax_rel.set_xlabel("time [s]")
    for ax in (ax_norm, ax_rel):
        ax.margins(x=0.0)
        _shade_modes(ax, run, alpha=0.1)
        ax.grid(True, alpha=0.3)
    rms = np.sqrt(np.mean(difference**2, axis=0))
    labels = [DOF_NAMES[i] if i < len(DOF_NAMES) else f"v{i}" for i in range(len(rms))]
    ax_dof.barh(range(len(rms)), rms, color="#5D6D7E")
    ax_dof.set_yticks(range(len(rms)), labels)
    ax_dof.invert_yaxis()
    ax_dof.set_xlabel("RMS difference per DOF")
    ax_dof.set_title(f"max {norm.max():.2e}, median {np.median(norm):.2e}")
    return figure


def write_report(run_dir: str | Path, dpi: int = 110) -> list[Path]:
    """Write ``report.png`` (and ``compare.png`` if ``dq_other`` is present) into the run folder.

    Returns:
        the paths written.

    Raises:
        RunFileError: the run folder cannot be read (see :func:`load_run`).
    """
    run = load_run(run_dir)
    written = [run.directory / "report.png"]
    report_figure(run).savefig(written[0], dpi=dpi)
    if run.has_compare:
        written.append(run.directory / "compare.png")
        plot_compare(run).savefig(written[1], dpi=dpi)
    return written
