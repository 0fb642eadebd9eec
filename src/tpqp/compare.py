"""Two saved runs side by side (``tpqp compare DIR_A DIR_B [--out FILE.png]``).

The runs are read with :func:`tpqp.runs.load_run` (``trajectory.npz`` and ``summary.json``
are required here: the table needs the summaries) and drawn in one figure:

* the paths of the tracking frame from the top (x-y) and from the side (x-z), over the
  occupied cells of the scene (``scene.bt`` of each run, projected at depth
  :data:`SCENE_DEPTH`; two different maps are both drawn, a run without one is drawn
  without its cells), with the waypoints;
* the arrival time at each waypoint (``summary.json`` ``reached_at_s``);
* the true clearance over time;
* the active set-based rows over time, with the activation toggles per second;
* the time with the random-noise task on;
* the distributions of the per-step solve time;
* and :func:`summary_table`, the two summaries row by row (also printed by the command).

A run that lacks an array is drawn without it (a note in the panel); a missing run folder or a
missing or unreadable ``trajectory.npz``, ``summary.json`` or ``scene.bt`` raises
:class:`~tpqp.runs.RunFileError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from tpqp.activity import active_counts, toggles_per_s
from tpqp.errors import TpqpError
from tpqp.octree import OctreeMap
from tpqp.runs import RunFileError, RunRecord, load_run

__all__ = ["SCENE_DEPTH", "compare_figure", "load_compared_run", "summary_table", "write_compare"]

SCENE_DEPTH = 14
"""Octree depth at which the scene's cells are projected under the paths (0.12 m cells at the
default 0.03 m resolution)."""
RUN_COLORS = ("#1F618D", "#C0392B")
RUN_LABELS = ("A", "B")


def load_compared_run(run_dir: str | Path) -> RunRecord:
    """Read one run folder for the comparison.

    Raises:
        RunFileError: the folder does not exist, or its ``trajectory.npz`` or
            ``summary.json`` is missing or unreadable.
    """
    directory = Path(run_dir)
    if not directory.is_dir():
        raise RunFileError(f"{directory}: no such run folder")
    if not (directory / "summary.json").is_file():
        raise RunFileError(
            f"{directory / 'summary.json'}: missing (is '{directory}' a run folder?)"
        )
    return load_run(directory)


def _scene_cells(run: RunRecord) -> np.ndarray | None:
    """Centres of the occupied cells of the run's ``scene.bt`` at :data:`SCENE_DEPTH`."""
    path = run.directory / "scene.bt"
    if not path.is_file():
        return None
    try:
        octree = OctreeMap.from_bt(path)
        return np.asarray(octree.cells(SCENE_DEPTH).centers)
    except TpqpError as exc:
        raise RunFileError(f"{path}: {exc}") from None


def _label(index: int, run: RunRecord) -> str:
    summary = run.summary
    return (
        f"{RUN_LABELS[index]}: {run.directory.name} ({summary.get('solver', '?')}, "
        f"seed {summary.get('seed', '?')})"
    )


def _note(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}" if math.isfinite(value) else str(value)
    return str(value)


_ROWS: tuple[tuple[str, Callable[[dict[str, Any]], Any]], ...] = (
    ("mission", lambda s: s.get("mission")),
    ("scene", lambda s: s.get("scene")),
    ("solver", lambda s: s.get("solver")),
    ("seed", lambda s: s.get("seed")),
    ("all reached", lambda s: s.get("all_reached")),
    ("waypoints", lambda s: f"{s.get('waypoints_reached', '?')}/{s.get('waypoints_total', '?')}"),
    ("failure", lambda s: s.get("failure")),
    ("collisions (steps)", lambda s: s.get("collisions")),
    ("min clearance [m]", lambda s: s.get("min_clearance_m")),
    ("sim time [s]", lambda s: s.get("sim_time_s")),
    ("steps", lambda s: s.get("steps")),
    ("wall time [s]", lambda s: s.get("wall_s")),
    ("solve median [ms]", lambda s: (s.get("solver_time_ms") or {}).get("median")),
    ("solve p95 [ms]", lambda s: (s.get("solver_time_ms") or {}).get("p95")),
    ("solve max [ms]", lambda s: (s.get("solver_time_ms") or {}).get("max")),
    ("activation toggles [1/s]", lambda s: s.get("activation_toggles_per_s")),
    ("random-noise steps", lambda s: s.get("random_noise_steps")),
    ("solver failures", lambda s: s.get("solver_failures")),
    ("nan steps", lambda s: s.get("nan_steps")),
    ("valve turned [deg]", lambda s: s.get("valve_turned_deg")),
    ("velocity limits", lambda s: s.get("velocity_limits")),
)


def summary_table(run_a: RunRecord, run_b: RunRecord) -> str:
    """The two summaries row by row (``-`` for a figure a run does not have), then the
    arrival time of each waypoint."""
    rows = [("", RUN_LABELS[0], RUN_LABELS[1]), ("run", run_a.directory.name, run_b.directory.name)]
    for name, get in _ROWS:
        rows.append((name, _fmt(get(dict(run_a.summary))), _fmt(get(dict(run_b.summary)))))
    waypoints_a = list(run_a.summary.get("waypoints", []))
    waypoints_b = list(run_b.summary.get("waypoints", []))
    for index in range(max(len(waypoints_a), len(waypoints_b))):
        cells = []
        name = ""
        for waypoints in (waypoints_a, waypoints_b):
            entry = waypoints[index] if index < len(waypoints) else {}
            name = name or str(entry.get("name", ""))
            reached = entry.get("reached_at_s") if entry.get("reached") else None
            cells.append("not reached" if reached is None else f"{float(reached):.1f}")
        rows.append((f"waypoint {index} {name} [s]", cells[0], cells[1]))
    widths = [max(len(str(row[column])) for row in rows) for column in range(3)]
    return "\n".join(
        f"{row[0]:<{widths[0]}}  {row[1]:>{widths[1]}}  {row[2]:>{widths[2]}}" for row in rows
    )


# -- panels -------------------------------------------------------------------------------------
def _draw_cells(ax: Axes, cells: Sequence[np.ndarray], axes: tuple[int, int]) -> None:
    """Occupied cells projected along the third axis: a grey image, darker where deeper."""
    size = 0.03 * 2.0 ** (16 - SCENE_DEPTH)
    for number, centers in enumerate(cells):
        if len(centers) == 0:
            continue
        u, v = centers[:, axes[0]], centers[:, axes[1]]
        u_edges = np.arange(u.min() - size / 2, u.max() + size, size)
        v_edges = np.arange(v.min() - size / 2, v.max() + size, size)
        counts, _, _ = np.histogram2d(u, v, bins=(u_edges, v_edges))
        image = np.ma.masked_equal(counts.T, 0.0)
        ax.pcolormesh(u_edges, v_edges, image, cmap="Greys" if number == 0 else "Purples",
                      vmin=0.0, vmax=float(counts.max()) * 1.6, shading="flat",
                      rasterized=True)  # fmt: skip


def _plot_paths(ax: Axes, runs: Sequence[RunRecord], cells: list[np.ndarray],
                axes: tuple[int, int], title: str) -> None:  # fmt: skip
    names = "xyz"
    ax.set_title(title)
    _draw_cells(ax, cells, axes)
    drawn = False
    for index, run in enumerate(runs):
        color = RUN_COLORS[index]
        if run.has("tool_position"):
            path = np.asarray(run.arrays["tool_position"], dtype=float)
            ax.plot(path[:, axes[0]], path[:, axes[1]], color=color, lw=1.2,
                    label=_label(index, run))  # fmt: skip
            ax.plot(path[0, axes[0]], path[0, axes[1]], "o", color=color, ms=5)
            drawn = True
        for number, waypoint in enumerate(run.summary.get("waypoints", [])):
            position = waypoint.get("position")
            if index == 0 and isinstance(position, list) and len(position) == 3:
                ax.plot(position[axes[0]], position[axes[1]], "k+", ms=8)
                ax.annotate(str(number), (position[axes[0]], position[axes[1]]), fontsize=7,
                            xytext=(3, 3), textcoords="offset points")  # fmt: skip
    if not drawn:
        _note(ax, "no tool_position in either run")
    if not cells:
        ax.text(0.01, 0.01, "no scene.bt: cells not drawn", transform=ax.transAxes,
                fontsize="x-small", color="0.4")  # fmt: skip
    ax.set_xlabel(f"{names[axes[0]]} [m]")
    ax.set_ylabel(f"{names[axes[1]]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    if drawn:
        ax.legend(fontsize="x-small", loc="best")


def _plot_arrivals(ax: Axes, runs: Sequence[RunRecord]) -> None:
    ax.set_title("waypoint arrival time (x: not reached)")
    count = max(len(run.summary.get("waypoints", [])) for run in runs)
    if count == 0:
        _note(ax, "no waypoints in the summaries")
        return
    width = 0.38
    for index, run in enumerate(runs):
        waypoints = list(run.summary.get("waypoints", []))
        positions = np.arange(len(waypoints)) + (index - 0.5) * width
        times = [
            float(w["reached_at_s"]) if w.get("reached") and w.get("reached_at_s") is not None
            else np.nan
            for w in waypoints
        ]  # fmt: skip
        ax.bar(positions, times, width=width, color=RUN_COLORS[index], label=_label(index, run))
        missed = [p for p, t in zip(positions, times, strict=True) if not np.isfinite(t)]
        ax.plot(missed, np.zeros(len(missed)), "x", color=RUN_COLORS[index], ms=8, mew=2)
    ax.set_xticks(range(count))
    ax.set_xlabel("waypoint")
    ax.set_ylabel("reached at [s]")
    ax.legend(fontsize="x-small")
    ax.grid(True, axis="y", alpha=0.3)


def _plot_series(ax: Axes, runs: Sequence[RunRecord], name: str, title: str, ylabel: str,
                 values: Callable[[RunRecord], np.ndarray], extra: Callable[[RunRecord], str]
                 ) -> None:  # fmt: skip
    ax.set_title(title)
    drawn = False
    for index, run in enumerate(runs):
        if not run.has(name):
            continue
        label = f"{RUN_LABELS[index]}: {extra(run)}"
        ax.step(run.t, values(run), where="post", lw=1.0, color=RUN_COLORS[index], label=label)
        drawn = True
    if not drawn:
        _note(ax, f"not in either run: {name}")
        return
    ax.set_ylabel(ylabel)
    ax.set_xlabel("time [s]")
    ax.legend(fontsize="x-small", loc="upper right")
    ax.grid(True, alpha=0.3)


def _clearance(run: RunRecord) -> np.ndarray:
    return np.asarray(run.arrays["clearance"], dtype=float)


def _active_rows(run: RunRecord) -> np.ndarray:
    return active_counts(run.arrays["active_row_keys"])


def _clearance_note(run: RunRecord) -> str:
    clearance = np.asarray(run.arrays["clearance"], dtype=float)
    return f"min {np.nanmin(clearance):.3f} m, {int(np.count_nonzero(clearance < 0))} collisions"


def _toggles_note(run: RunRecord) -> str:
    rate = toggles_per_s(run.arrays["active_row_keys"], run.t)
    return f"{rate:.2f} toggles/s"


def _plot_noise(ax: Axes, runs: Sequence[RunRecord]) -> None:
    ax.set_title("random-noise task on")
    drawn = False
    for index, run in enumerate(runs):
        if not run.has("random_noise"):
            continue
        noise = np.asarray(run.arrays["random_noise"], dtype=bool)
        dt = float(np.median(np.diff(run.t))) if run.steps > 1 else 0.0
        on = noise.nonzero()[0]
        ax.broken_barh([(float(run.t[i]), dt) for i in on], (index - 0.35, 0.7),
                       color=RUN_COLORS[index])  # fmt: skip
        ax.text(float(run.t[-1]) if run.steps else 0.0, index + 0.42,
                f"{dt * len(on):.1f} s of {float(run.t[-1] - run.t[0]) + dt:.1f} s",
                ha="right", va="bottom", fontsize="x-small")  # fmt: skip
        drawn = True
    if not drawn:
        _note(ax, "not in either run: random_noise")
        return
    ax.set_yticks(range(len(runs)), RUN_LABELS[: len(runs)])
    ax.set_ylim(-0.6, len(runs) - 0.1)
    ax.set_xlabel("time [s]")
    ax.grid(True, axis="x", alpha=0.3)


def _plot_solve_times(ax: Axes, runs: Sequence[RunRecord]) -> None:
    ax.set_title("per-step solve time")
    samples = []
    for run in runs:
        values = 1e3 * np.asarray(run.arrays.get("solver_time", np.zeros(0)), dtype=float)
        samples.append(values[np.isfinite(values) & (values > 0)])
    every = np.concatenate(samples)
    if every.size == 0:
        _note(ax, "not in either run: solver_time")
        return
    low, high = float(every.min()), float(every.max())
    bins = np.geomspace(low, high * 1.0001, 50) if high > low else np.array([low * 0.9, low * 1.1])
    for index, values in enumerate(samples):
        if values.size == 0:
            continue
        median = float(np.median(values))
        ax.hist(values, bins=bins.tolist(), histtype="step", lw=1.2, color=RUN_COLORS[index],
                label=f"{RUN_LABELS[index]}: median {median:.2f} ms, p95 "
                f"{float(np.percentile(values, 95)):.2f} ms")  # fmt: skip
        ax.axvline(median, color=RUN_COLORS[index], lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel("solve time [ms]")
    ax.set_ylabel("steps")
    ax.legend(fontsize="x-small")


def compare_figure(run_a: RunRecord, run_b: RunRecord) -> Figure:
    """The side-by-side figure of two runs (see the module docstring).

    Raises:
        RunFileError: a ``scene.bt`` that cannot be read.
    """
    runs = (run_a, run_b)
    cells: list[np.ndarray] = []
    scenes: list[str] = []
    for run in runs:
        centers = _scene_cells(run)  # each run's map is read: a broken one is an error
        if centers is None or any(np.array_equal(centers, known) for known in cells):
            continue
        scenes.append(str(run.summary.get("scene", run.directory.name)))
        cells.append(centers)
    figure = Figure(figsize=(18.0, 21.0), layout="constrained")
    figure.suptitle(f"{_label(0, run_a)}   vs   {_label(1, run_b)}", fontsize="large")
    grid = figure.add_gridspec(4, 2, height_ratios=(1.5, 1.0, 1.0, 1.2))
    scene_names = ", ".join(scenes) or "no scene"
    _plot_paths(figure.add_subplot(grid[0, 0]), runs, cells, (0, 1),
                f"tool path from the top, over the cells of {scene_names}")  # fmt: skip
    _plot_paths(figure.add_subplot(grid[0, 1]), runs, cells, (0, 2),
                f"tool path from the side, over the cells of {scene_names}")  # fmt: skip
    clearance_ax = figure.add_subplot(grid[1, 0])
    _plot_series(clearance_ax, runs, "clearance", "true clearance", "clearance [m]",
                 _clearance, _clearance_note)  # fmt: skip
    clearance_ax.axhline(0.0, color="k", lw=0.8)
    _plot_arrivals(figure.add_subplot(grid[1, 1]), runs)
    _plot_series(figure.add_subplot(grid[2, 0]), runs, "active_row_keys",
                 "active set-based rows (obstacle and joint-limit)", "active rows",
                 _active_rows, _toggles_note)  # fmt: skip
    _plot_noise(figure.add_subplot(grid[2, 1]), runs)
    _plot_solve_times(figure.add_subplot(grid[3, 0]), runs)
    table_ax = figure.add_subplot(grid[3, 1])
    table_ax.set_axis_off()
    table_ax.text(0.0, 1.0, summary_table(run_a, run_b), transform=table_ax.transAxes, va="top",
                  family="monospace", fontsize="small")  # fmt: skip
    return figure


def write_compare(
    dir_a: str | Path, dir_b: str | Path, out: str | Path | None = None, dpi: int = 100
) -> tuple[Path, str]:
    """Write the side-by-side figure of two run folders.

    Args:
        dir_a, dir_b: the run folders.
        out: the image file (default ``compare_<A>_vs_<B>.png`` in the current folder).
        dpi: resolution of the image.

    Returns:
        The path written and the :func:`summary_table`.

    Raises:
        RunFileError: see :func:`load_compared_run` and :func:`compare_figure`.
    """
    run_a, run_b = load_compared_run(dir_a), load_compared_run(dir_b)
    path = Path(out) if out is not None else Path(
        f"compare_{run_a.directory.name}_vs_{run_b.directory.name}.png"
    )  # fmt: skip
    figure = compare_figure(run_a, run_b)
    if path.parent and not path.parent.is_dir():
        raise RunFileError(f"{path}: the folder {path.parent} does not exist")
    figure.savefig(path, dpi=dpi)
    return path, summary_table(run_a, run_b)
