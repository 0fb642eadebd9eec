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

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from tpqp.activity import KIND_NAMES, active_counts, decode_keys, toggles
from tpqp.errors import TpqpError
from tpqp.runs import OPTIONAL_ARRAYS as OPTIONAL_ARRAYS
from tpqp.runs import ROUTE_ARRAYS as ROUTE_ARRAYS
from tpqp.runs import TRAJECTORY_ARRAYS as TRAJECTORY_ARRAYS
from tpqp.runs import RunFileError, RunRecord, load_run

RESIDUAL_FLOOR = 1e-12  # [task units] residuals below this are drawn at this value (log axes)
ERROR_FLOOR = 1e-4  # [m] and [deg]: waypoint errors below this are drawn at this value
MODE_COLORS = {1: "#2E86C1", 2: "#E67E22"}
DOF_NAMES = ("x", "y", "z", "yaw", "j1", "j2", "j3", "j4")
TOP_VIEW_CELL = 0.1  # [m] smallest cell of the top view (coarser than 3 cm: fewer pixels)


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


def plot_toggles(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Chatter of the set-based rows: cumulative activation toggles per row kind (solid, left
    axis; the slope is the toggle rate) and active rows per kind (thin, right axis)."""
    run = _as_run(run)
    figure, ax = _target(ax)
    if not run.has("active_row_keys"):
        ax.set_title("set-based row activation toggles")
        _missing(ax, ["active_row_keys"])
        return figure
    keys = np.asarray(run.arrays["active_row_keys"]).reshape(run.steps, -1)
    span = float(run.t[-1] - run.t[0]) if run.steps > 1 else 0.0
    total = int(toggles(keys).sum())
    rate = total / span if span > 0 else 0.0
    kinds = decode_keys(keys).kind
    counts_axis = ax.twinx()
    parts = []
    for number, (kind, name) in enumerate(sorted(KIND_NAMES.items())):
        color = f"C{number}"
        switched = toggles(keys, kind)
        if not np.any(kinds == kind) and not switched.any():
            continue
        kind_rate = float(switched.sum()) / span if span > 0 else 0.0
        parts.append(f"{name} {kind_rate:.2f}/s")
        ax.step(run.t, np.cumsum(switched), where="post", lw=1.2, color=color,
                label=f"{name}: toggles (cumulative)")  # fmt: skip
        count = np.count_nonzero(kinds == kind, axis=1)
        counts_axis.step(run.t, count, where="post", lw=0.6, alpha=0.6, color=color,
                         label=f"{name}: active rows")  # fmt: skip
    ax.set_title(
        f"set-based row activation toggles: {rate:.2f} /s"
        + (f" ({', '.join(parts)})" if parts else "")
        + f", {total} in all"
    )
    ax.set_ylabel("toggles (cumulative)")
    counts_axis.set_ylabel("active rows")
    top = int(active_counts(keys).max(initial=0))
    counts_axis.set_ylim(0, max(1, top) * 2.2)  # keep the counts in the lower half
    if parts:
        handles, labels = ax.get_legend_handles_labels()
        more, more_labels = counts_axis.get_legend_handles_labels()
        ax.legend(handles + more, labels + more_labels, fontsize="x-small", loc="upper left",
                  ncol=2)  # fmt: skip
    ax.grid(True, alpha=0.3)
    return figure


def plot_sphere_activity(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Raster of the safety spheres with an active avoidance row (grey: mode not in use)."""
    run = _as_run(run)
    figure, ax = _target(ax)
    ax.set_title("safety spheres with an active avoidance row")
    mode = run.arrays["mode"] if run.has("mode") else None
    used = (1, 2) if mode is None else tuple(int(m) for m in np.unique(mode))
    # a mode the run never used has no row to show (a mode-1-only mission: no mode-2 block)
    present = [m for m in used if run.has(f"sphere_active_{m}")]
    if not present:
        _missing(ax, ["sphere_active_1", "sphere_active_2"])
        return figure
    names = run.summary.get("sphere_names", {})
    rows, labels, boundaries = [], [], []
    for m in present:
        flags = np.asarray(run.arrays[f"sphere_active_{m}"], dtype=bool).reshape(run.steps, -1)
        in_use = np.ones(run.steps, dtype=bool) if mode is None else mode == m
        # 0: mode not in use, 1: in use and inactive, 2: active
        codes = np.where(in_use[:, None], 1 + flags.astype(int), 0)
        rows.append(codes.T)
        mode_names = names.get(str(m), []) if isinstance(names, Mapping) else []
        labels += [
            f"{mode_names[j]} (m{m})" if j < len(mode_names) else f"m{m} s{j}"
            for j in range(flags.shape[1])
        ]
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
    """True clearance of the robot to the map over time, with the zero line and the minimum.

    Steps measured exactly (``clearance_exact``) are drawn as a line; the others hold a lower
    bound (the robot was farther than it), drawn dotted, and the cap of the run
    (``clearance_cap_m``) is drawn as a cap: a dashed line, never as a minimum.
    """
    run = _as_run(run)
    figure, ax = _target(ax)
    ax.set_title("true clearance (URDF geometry vs full map)")
    if not run.has("clearance"):
        _missing(ax, ["clearance"])
        return figure
    clearance = np.asarray(run.arrays["clearance"], dtype=float)
    finite = np.isfinite(clearance)
    exact = finite.copy()
    if run.has("clearance_exact"):
        exact &= np.asarray(run.arrays["clearance_exact"], dtype=bool)
    cap = run.summary.get("clearance_cap_m")
    cap = float(cap) if isinstance(cap, (int, float)) and math.isfinite(cap) else None
    ax.plot(run.t, np.where(exact, clearance, np.nan), lw=1.0, color="#1F618D", label="exact")
    if np.any(finite & ~exact):
        bound = np.where(finite & ~exact, clearance, np.nan)
        ax.plot(run.t, bound, lw=0.8, ls=":", color="0.5", label="lower bound (farther)")
    if cap is not None:
        ax.axhline(cap, color="0.35", lw=0.8, ls="--", label=f"cap {cap:.2f} m")
    ax.axhline(0.0, color="#C0392B", lw=1.0)
    if np.any(exact):
        index = int(np.argmin(np.where(exact, clearance, np.inf)))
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
        collisions = int(np.count_nonzero(clearance[exact] < 0.0))
        if collisions:
            ax.fill_between(run.t, clearance, 0.0, where=clearance < 0, color="#C0392B", alpha=0.3)
        top = float(np.nanpercentile(clearance[finite], 99))
        ax.set_ylim(min(-0.05, value - 0.05), max(0.1, 1.1 * top, 1.1 * (cap or 0.0)))
    elif np.any(finite):
        shown = f"{cap:.2f} m cap" if cap is not None else "measured range"
        ax.text(
            0.5,
            0.5,
            f"never within the {shown}: no minimum measured",
            transform=ax.transAxes,
            ha="center",
            fontsize="small",
            color="0.3",
        )
        ax.set_ylim(-0.05, 1.2 * float(np.nanmax(clearance[finite])))
    if np.any(finite & ~exact) or cap is not None:
        ax.legend(loc="upper right", fontsize="x-small")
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
        handles = ax.semilogy(run.t, error, color="k", lw=1.0, label="position error [m]")
        ax.set_ylim(bottom=ERROR_FLOOR)
        ax.set_ylabel("position error [m]")
        if run.has("angle_error"):
            # metres and degrees are different quantities: each gets its own (log) axis
            twin = ax.twinx()
            degrees = np.degrees(np.asarray(run.arrays["angle_error"], float))
            angle = np.maximum(degrees, ERROR_FLOOR)
            handles += twin.semilogy(
                run.t, angle, color="#7D3C98", lw=0.8, label="angle error [deg] (right)"
            )
            twin.set_ylim(bottom=ERROR_FLOOR)
            twin.set_ylabel("angle error [deg]", color="#7D3C98")
            twin.tick_params(axis="y", colors="#7D3C98")
        ax.legend(handles=handles, fontsize="x-small", loc="lower left")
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


def _draw_routes(ax: Axes, run: RunRecord) -> bool:
    """Draw every planned route's via-points in plan view (east right, north up); True if any."""
    legs = route_legs(run)
    for number, (waypoint, points) in enumerate(legs):
        label = "planned route (via-points)" if number == 0 else None
        ax.plot(points[:, 1], points[:, 0], "o--", color="#8E44AD", ms=3, lw=0.9, label=label)
        ax.annotate(str(waypoint), (points[-1, 1], points[-1, 0]), fontsize="x-small")
    return bool(legs)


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
    _draw_routes(ax, run)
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
        _log_ticks(ax, low, high)
    else:
        ax.hist(milliseconds, bins=40, color="#5D6D7E")
    for quantile, style in ((50, "-"), (95, "--")):
        value = float(np.percentile(milliseconds, quantile))
        ax.axvline(value, color="#C0392B", ls=style, lw=1.0, label=f"p{quantile} {value:.2f} ms")
    ax.set_xlabel("solve time [ms]")
    ax.set_ylabel("steps")
    ax.legend(fontsize="x-small")
    return figure


def _log_ticks(ax: Axes, low: float, high: float) -> None:
    """Readable labels on a log x axis: decades only, plus 2 and 5 when it spans < 2 decades;
    no labels on the minor ticks (they overlapped)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    decades = math.log10(high / low)
    subs = (1.0,) if decades >= 2.0 else (1.0, 2.0, 5.0)
    ax.xaxis.set_major_locator(LogLocator(base=10.0, subs=subs, numticks=12))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())


def plot_top_view(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
    """Top view (north up, east right) of the tool and vehicle paths over the scene's cells.

    The cells are the run's ``scene.bt`` projected on the horizontal plane at the depth whose
    cells are at least :data:`TOP_VIEW_CELL` wide (shade: how many cells of the column).
    """
    run = _as_run(run)
    figure, ax = _target(ax, size=(5.0, 5.0))
    ax.set_title("top view: path over the scene")
    drawn = False
    scene_path = run.directory / "scene.bt"
    if scene_path.is_file():
        from tpqp.octree import OctreeMap

        try:
            octree = OctreeMap.from_bt(scene_path)
            depth = 16 - max(0, math.ceil(math.log2(TOP_VIEW_CELL / octree.resolution)))
            cells = octree.cells(max(depth, 1))
        except TpqpError:
            cells = None
        if cells is not None and len(cells.centers):
            size = cells.size
            index = np.floor(cells.centers[:, :2] / size).astype(np.int64)
            low = index.min(axis=0)
            counts = np.zeros(tuple(index.max(axis=0) - low + 1), dtype=float)
            np.add.at(counts, tuple((index - low).T), 1.0)
            counts[counts == 0] = np.nan
            x0, y0 = low * size
            ax.imshow(
                counts,  # rows: north (x), columns: east (y)
                origin="lower",
                extent=(y0, y0 + counts.shape[1] * size, x0, x0 + counts.shape[0] * size),
                cmap="Greys",
                vmin=-0.5 * float(np.nanmax(counts)),  # a single cell is still clearly grey
                interpolation="nearest",
                alpha=0.8,
            )
            drawn = True
    if run.has("q"):
        base = np.asarray(run.arrays["q"], float)
        ax.plot(base[:, 1], base[:, 0], color="#5D6D7E", lw=0.8, ls="--", label="vehicle")
        drawn = True
    if run.has("tool_position"):
        tool = np.asarray(run.arrays["tool_position"], float)
        mode = np.asarray(run.arrays["mode"]) if run.has("mode") else np.ones(run.steps, int)
        for start, stop in _segments(mode):
            color = MODE_COLORS.get(int(mode[start]), "0.3")
            ax.plot(tool[start : stop + 1, 1], tool[start : stop + 1, 0], color=color, lw=1.2)
        ax.plot([], [], color=MODE_COLORS[1], label="tool, mode 1")
        if np.any(mode == 2):
            ax.plot([], [], color=MODE_COLORS[2], label="tool, mode 2")
        drawn = True
    if _draw_routes(ax, run):
        ax.set_title("top view: path over the scene and planned routes")
        drawn = True
    for entry in run.summary.get("waypoints", []):
        position = entry.get("position")
        if isinstance(position, list) and len(position) == 3:
            ax.plot(position[1], position[0], "o", ms=3.5, color="#C0392B")
    if not drawn:
        _missing(ax, ["scene.bt", "q", "tool_position"])
        return figure
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.legend(fontsize="x-small", loc="best")
    ax.grid(True, alpha=0.3)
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
    cap = summary.get("clearance_cap_m")
    if summary.get("clearance_capped") and isinstance(cap, (int, float)):
        lines.append(f"min clearance: > {cap:.3f} m (never within the cap)")
    elif isinstance(min_clearance, (int, float)) and math.isfinite(min_clearance):
        lines.append(f"min clearance: {min_clearance:.3f} m")
    depths = summary.get("mode_depths")
    sizes = summary.get("mode_cell_size_m")
    if isinstance(depths, Mapping) and isinstance(sizes, Mapping):
        lines.append(
            "obstacle cells: "
            + ", ".join(
                f"mode {mode} depth {depths[mode]} ({float(sizes[mode]):.3g} m)"
                for mode in sorted(depths)
                if mode in sizes
            )
        )
    lines.append(f"steps: {run.steps}   sim time: {float(run.t[-1]) if run.steps else 0:.1f} s")
    timing = summary.get("solver_time_ms")
    if isinstance(timing, Mapping):
        lines.append(
            "solve [ms]: median {:.2f}  p95 {:.2f}  max {:.2f}".format(
                *(float(timing.get(k, float("nan"))) for k in ("median", "p95", "max"))
            )
        )
    toggle_rate = summary.get("activation_toggles_per_s")
    if isinstance(toggle_rate, (int, float)):
        lines.append(f"activation toggles: {float(toggle_rate):.2f} /s")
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
    """The full report: six time panels sharing the time axis; solver time, top view of the
    path over the scene with the planned routes, and summary."""
    run = _as_run(run)
    figure = Figure(figsize=(16.0, 17.5), layout="constrained")
    title = f"tpqp run: {run.summary.get('mission', run.directory.name)}"
    figure.suptitle(title, fontsize="large")
    grid = figure.add_gridspec(6, 2, width_ratios=(3.2, 1.0), height_ratios=(1, 1, 0.9, 0.9, 1, 1))
    first = figure.add_subplot(grid[0, 0])
    time_axes = [first] + [figure.add_subplot(grid[row, 0], sharex=first) for row in range(1, 6)]
    plot_residuals(run, time_axes[0])
    plot_activation(run, time_axes[1])
    plot_toggles(run, time_axes[2])
    plot_sphere_activity(run, time_axes[3])
    plot_clearance(run, time_axes[4])
    plot_timeline(run, time_axes[5])
    for ax in time_axes[:-1]:
        ax.tick_params(labelbottom=False)
    for ax in (time_axes[0], time_axes[1], time_axes[2], time_axes[4]):
        _shade_modes(ax, run)
    plot_solver_time(run, figure.add_subplot(grid[0, 1]))
    plot_top_view(run, figure.add_subplot(grid[1:3, 1]))
    plot_summary_text(run, figure.add_subplot(grid[3:6, 1]))
    return figure


COMPARE_THRESHOLD = 1e-6  # [m/s or rad/s] a step differs when a dof differs by more than this


class SolverDifference(NamedTuple):
    """How far the other solver's command is from the run's (``dq`` vs ``dq_other``).

    Attributes:
        units: the unit of each dof's velocity (``"m/s"`` or ``"rad/s"``).
        per_unit_max: largest ``|dq_i - dq_other_i|`` over steps and dofs, per unit.
        steps: number of steps compared.
        share_above: share of steps where some dof differs by more than ``threshold``.
        threshold: the threshold [m/s or rad/s].
    """

    units: tuple[str, ...]
    per_unit_max: dict[str, float]
    steps: int
    share_above: float
    threshold: float


def dof_units(run: RunRecord, nv: int) -> tuple[str, ...]:
    """The velocity unit of each dof: ``summary.json``'s ``dof_units`` or, for runs written
    before it, the GIRONA 500 layout (x, y, z in m/s, the yaw and the arm in rad/s)."""
    units = run.summary.get("dof_units")
    if isinstance(units, list) and len(units) == nv:
        return tuple(str(unit) for unit in units)
    if nv == len(DOF_NAMES):
        return ("m/s",) * 3 + ("rad/s",) * (nv - 3)
    return ("dq units",) * nv


def _dof_labels(run: RunRecord, nv: int) -> list[str]:
    names = run.summary.get("dof_names")
    if isinstance(names, list) and len(names) == nv:
        return [str(name) for name in names]
    return [DOF_NAMES[i] if i < len(DOF_NAMES) else f"v{i}" for i in range(nv)]


def solver_difference(
    run: RunRecord | str | Path, threshold: float = COMPARE_THRESHOLD
) -> SolverDifference:
    """The difference between ``dq`` and ``dq_other`` of a ``--compare`` run, per unit.

    Raises:
        RunFileError: the run has no ``dq_other``, or ``dq`` and ``dq_other`` differ in shape.
    """
    run = _as_run(run)
    dq = np.asarray(run.array("dq"), dtype=float)
    other = np.asarray(run.array("dq_other"), dtype=float)
    if dq.shape != other.shape or dq.ndim != 2:
        raise RunFileError(
            f"{run.directory}: dq {dq.shape} and dq_other {other.shape} do not match"
        )
    difference = np.abs(dq - other)
    units = dof_units(run, dq.shape[1])
    per_unit = {
        unit: float(difference[:, [u == unit for u in units]].max(initial=0.0))
        for unit in dict.fromkeys(units)
    }
    above = np.any(difference > threshold, axis=1)
    share = float(np.mean(above)) if len(above) else 0.0
    return SolverDifference(units, per_unit, len(dq), share, threshold)


def compare_verdict(run: RunRecord | str | Path, threshold: float = COMPARE_THRESHOLD) -> str:
    """One line: the largest difference per unit and the share of steps above ``threshold``."""
    run = _as_run(run)
    found = solver_difference(run, threshold)
    largest = ", ".join(f"{value:.1e} {unit}" for unit, value in found.per_unit_max.items())
    return (
        f"{run.summary.get('solver', 'solver')} vs "
        f"{run.summary.get('compare_solver', 'the other solver')} on "
        f"{run.summary.get('mission', run.directory.name)}: largest |dq - dq_other| "
        f"{largest}; {100.0 * found.share_above:.1f}% of {found.steps} steps differ by more "
        f"than {threshold:g}"
    )


def plot_compare(run: RunRecord | str | Path) -> Figure:
    """Difference between the two solvers' commands, with m/s and rad/s on separate axes:
    per step the largest ``|dq_i - dq_other_i|`` among the dofs of each unit, and the RMS
    difference of every dof. Both commands had the same velocity handling (the controller's
    ``limit_velocity``), so the difference is that of the solvers.

    Raises:
        RunFileError: the run has no ``dq_other`` (it was not made with ``--compare``).
    """
    run = _as_run(run)
    found = solver_difference(run)
    dq = np.asarray(run.array("dq"), dtype=float)
    difference = np.abs(dq - np.asarray(run.array("dq_other"), dtype=float))
    labels = _dof_labels(run, dq.shape[1])
    units = list(dict.fromkeys(found.units))
    figure = Figure(figsize=(14.0, 3.6 * len(units) + 1.0), layout="constrained")
    figure.suptitle(compare_verdict(run), fontsize="medium")
    grid = figure.add_gridspec(len(units), 2, width_ratios=(3.0, 1.0))
    first: Axes | None = None
    for row, unit in enumerate(units):
        columns = [i for i, u in enumerate(found.units) if u == unit]
        ax = figure.add_subplot(grid[row, 0], sharex=first)
        first = first or ax
        largest = difference[:, columns].max(axis=1)
        ax.semilogy(run.t, np.maximum(largest, 1e-16), lw=1.0, color="#1F618D")
        ax.axhline(found.threshold, color="#C0392B", lw=0.8, ls="--",
                   label=f"{found.threshold:g} {unit}")  # fmt: skip
        ax.set_ylabel(f"max |dq - dq_other| [{unit}]")
        ax.set_title(
            f"{', '.join(labels[i] for i in columns)}: largest {found.per_unit_max[unit]:.2e} "
            f"{unit}"
        )
        ax.margins(x=0.0)
        _shade_modes(ax, run, alpha=0.1)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", loc="upper right")
        if row == len(units) - 1:
            ax.set_xlabel("time [s]")
        bars = figure.add_subplot(grid[row, 1])
        rms = np.sqrt(np.mean(difference[:, columns] ** 2, axis=0))
        bars.barh(range(len(columns)), rms, color="#5D6D7E")
        bars.set_yticks(range(len(columns)), [labels[i] for i in columns])
        bars.invert_yaxis()
        bars.set_xlabel(f"RMS difference [{unit}]")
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
