"""The time panels of the report: what the hierarchy did step after step (residuals, set-based
rows, activation toggles, safety spheres), the clearance, the waypoints with their errors, and
the solve times."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap

from tpqp.activity import KIND_NAMES, active_counts, decode_keys, toggles
from tpqp.report.panel import (
    ERROR_FLOOR,
    MODE_COLORS,
    RESIDUAL_FLOOR,
    SIDE_PANEL,
    missing_note,
    panel,
    segments,
    step_edges,
)
from tpqp.runs import RunRecord


@panel("task residual per level", needs=("level_residual",))
def plot_residuals(run: RunRecord, ax: Axes) -> None:
    """Residual norm of each priority level over time (log scale)."""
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


@panel("set-based rows")
def plot_activation(run: RunRecord, ax: Axes) -> None:
    """Active set-based rows per level, obstacle rows compiled, random-noise periods (and
    solver failures when the run records ``solver_ok``)."""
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
        edges = step_edges(run.t)
        noise = np.asarray(run.arrays["random_noise"], dtype=bool)
        for number, (start, stop) in enumerate(segments(noise)):
            if noise[start]:
                label = "random noise on" if number < 2 else None
                ax.axvspan(edges[start], edges[stop], color="#8E44AD", alpha=0.2, lw=0, label=label)
        drawn = True
    if run.has("solver_ok") and not np.all(run.arrays["solver_ok"]):
        failed = run.t[~np.asarray(run.arrays["solver_ok"], dtype=bool)]
        ax.plot(failed, np.zeros_like(failed), "x", color="#C0392B", label="solver failure")
        drawn = True
    if not drawn:
        missing_note(ax, ["level_active", "obstacle_rows", "random_noise"])
        return
    ax.set_ylabel("rows")
    ax.legend(fontsize="x-small", loc="upper right", ncol=2)
    ax.grid(True, alpha=0.3)


@panel("set-based row activation toggles", needs=("active_row_keys",))
def plot_toggles(run: RunRecord, ax: Axes) -> None:
    """Chatter of the set-based rows: cumulative activation toggles per row kind (solid, left
    axis; the slope is the toggle rate) and active rows per kind (thin, right axis)."""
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


@panel("safety spheres with an active avoidance row")
def plot_sphere_activity(run: RunRecord, ax: Axes) -> None:
    """Raster of the safety spheres with an active avoidance row (grey: mode not in use)."""
    mode = run.arrays["mode"] if run.has("mode") else None
    used = (1, 2) if mode is None else tuple(int(m) for m in np.unique(mode))
    # a mode the run never used has no row to show (a mode-1-only mission: no mode-2 block)
    present = [m for m in used if run.has(f"sphere_active_{m}")]
    if not present:
        missing_note(ax, ["sphere_active_1", "sphere_active_2"])
        return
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
    edges = step_edges(run.t)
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


@panel("true clearance (URDF geometry vs full map)", needs=("clearance",))
def plot_clearance(run: RunRecord, ax: Axes) -> None:
    """True clearance of the robot to the map over time, with the zero line and the minimum.

    Steps measured exactly (``clearance_exact``) are drawn as a line; the others hold a lower
    bound (the robot was farther than it), drawn dotted, and the cap of the run
    (``clearance_cap_m``) is drawn as a cap: a dashed line, never as a minimum.
    """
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


@panel("waypoints (bands coloured by mode) and position error", needs=("waypoint",))
def plot_timeline(run: RunRecord, ax: Axes) -> None:
    """Waypoint and obstacle-mode bands, with the position error to the waypoint (log)."""
    edges = step_edges(run.t)
    waypoint = np.asarray(run.arrays["waypoint"])
    mode = np.asarray(run.arrays["mode"]) if run.has("mode") else np.ones(run.steps, int)
    described = list(run.summary.get("waypoints", []))
    span = float(edges[-1] - edges[0]) or 1.0
    for number, (start, stop) in enumerate(segments(waypoint)):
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


@panel("solver time", needs=("solver_time",), size=SIDE_PANEL)
def plot_solver_time(run: RunRecord, ax: Axes) -> None:
    """Histogram of the per-step solve time [ms] with its median and 95th percentile."""
    ax.set_title(f"solver time ({run.summary.get('solver', 'solver')})")
    milliseconds = 1e3 * np.asarray(run.arrays["solver_time"], dtype=float)
    milliseconds = milliseconds[np.isfinite(milliseconds)]
    if milliseconds.size == 0:
        missing_note(ax, ["finite solver_time"])
        return
    low, high = float(milliseconds.min()), float(milliseconds.max())
    if low > 0.0 and high > 3.0 * low:
        # long tails (a few slow solves) would squash a linear histogram into one bar
        ax.hist(milliseconds, bins=np.geomspace(low, high, 41).tolist(), color="#5D6D7E")
        ax.set_xscale("log")
        log_ticks(ax, low, high)
    else:
        ax.hist(milliseconds, bins=40, color="#5D6D7E")
    for quantile, style in ((50, "-"), (95, "--")):
        value = float(np.percentile(milliseconds, quantile))
        ax.axvline(value, color="#C0392B", ls=style, lw=1.0, label=f"p{quantile} {value:.2f} ms")
    ax.set_xlabel("solve time [ms]")
    ax.set_ylabel("steps")
    ax.legend(fontsize="x-small")


def log_ticks(ax: Axes, low: float, high: float) -> None:
    """Readable labels on a log x axis: decades only, plus 2 and 5 when it spans < 2 decades;
    no labels on the minor ticks (they overlapped)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    decades = math.log10(high / low)
    subs = (1.0,) if decades >= 2.0 else (1.0, 2.0, 5.0)
    ax.xaxis.set_major_locator(LogLocator(base=10.0, subs=subs, numticks=12))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
