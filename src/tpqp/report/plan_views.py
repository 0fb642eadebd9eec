"""The plan views of the report (north up, east right): the path of the frame and of the vehicle
over the scene's cells, the waypoints and the planned routes."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes

from tpqp.errors import TpqpError
from tpqp.report.panel import MODE_COLORS, TOP_VIEW_CELL, missing_note, panel, segments
from tpqp.runs import RunRecord


def route_legs(run: RunRecord) -> list[tuple[int, np.ndarray]]:
    """The planned routes of a run: (waypoint index, (n, 3) via-points of the frame) each."""
    points = np.asarray(run.extras.get("route_points", np.zeros((0, 3))), dtype=float)
    owners = np.asarray(run.extras.get("route_waypoint", np.zeros(0, int)), dtype=int)
    if points.ndim != 2 or points.shape[0] == 0 or owners.shape != (points.shape[0],):
        return []
    return [(int(w), points[owners == w]) for w in np.unique(owners)]


def draw_routes(ax: Axes, run: RunRecord) -> bool:
    """Draw every planned route's via-points in plan view (east right, north up); True if any."""
    legs = route_legs(run)
    for number, (waypoint, points) in enumerate(legs):
        label = "planned route (via-points)" if number == 0 else None
        ax.plot(points[:, 1], points[:, 0], "o--", color="#8E44AD", ms=3, lw=0.9, label=label)
        ax.annotate(str(waypoint), (points[-1, 1], points[-1, 0]), fontsize="x-small")
    return bool(legs)


@panel("path (plan view) and planned routes", needs=("tool_position",), size=(4.5, 4.5))
def plot_route(run: RunRecord, ax: Axes) -> None:
    """Plan view (north up, east right) of the frame's path, the waypoints and every planned
    route's via-points."""
    tool = np.asarray(run.arrays["tool_position"], dtype=float)
    modes = np.asarray(run.arrays.get("mode", np.ones(run.steps, int)), dtype=int)
    for mode in sorted(set(modes.tolist())):
        shown = np.where(modes == mode, tool[:, 0], np.nan)
        color = MODE_COLORS.get(mode, "0.4")
        ax.plot(tool[:, 1], shown, lw=1.0, color=color, label=f"frame, mode {mode}")
    draw_routes(ax, run)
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


@panel("top view: path over the scene", size=(5.0, 5.0))
def plot_top_view(run: RunRecord, ax: Axes) -> None:
    """Top view (north up, east right) of the tool and vehicle paths over the scene's cells.

    The cells are the run's ``scene.bt`` projected on the horizontal plane at the depth whose
    cells are at least :data:`TOP_VIEW_CELL` wide (shade: how many cells of the column).
    """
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
        for start, stop in segments(mode):
            color = MODE_COLORS.get(int(mode[start]), "0.3")
            ax.plot(tool[start : stop + 1, 1], tool[start : stop + 1, 0], color=color, lw=1.2)
        ax.plot([], [], color=MODE_COLORS[1], label="tool, mode 1")
        if np.any(mode == 2):
            ax.plot([], [], color=MODE_COLORS[2], label="tool, mode 2")
        drawn = True
    if draw_routes(ax, run):
        ax.set_title("top view: path over the scene and planned routes")
        drawn = True
    for entry in run.summary.get("waypoints", []):
        position = entry.get("position")
        if isinstance(position, list) and len(position) == 3:
            ax.plot(position[1], position[0], "o", ms=3.5, color="#C0392B")
    if not drawn:
        missing_note(ax, ["scene.bt", "q", "tool_position"])
        return
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.legend(fontsize="x-small", loc="best")
    ax.grid(True, alpha=0.3)
