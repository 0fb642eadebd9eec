"""What every panel of the report shares: the run it draws (a :class:`~tpqp.runs.RunRecord` or a
run folder), the axes it draws into (given, or a figure of its own), the note shown where an
array is missing, the mode colours and the step geometry of the time axis.

:func:`panel` makes a ``plot_*(run, ax=None) -> Figure`` function of a drawing function
``draw(run, ax)``: it reads the run, makes the figure when no axes are given, sets the title and
writes the "not in this run" note instead of drawing when a needed array is missing.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from tpqp.runs import RunRecord, load_run

RESIDUAL_FLOOR = 1e-12  # [task units] residuals below this are drawn at this value (log axes)
ERROR_FLOOR = 1e-4  # [m] and [deg]: waypoint errors below this are drawn at this value
MODE_COLORS = {1: "#2E86C1", 2: "#E67E22"}
DOF_NAMES = ("x", "y", "z", "yaw", "j1", "j2", "j3", "j4")
TOP_VIEW_CELL = 0.1  # [m] smallest cell of the top view (coarser than 3 cm: fewer pixels)
PANEL_SIZE = (9.0, 3.2)  # [in] a time panel drawn alone
SIDE_PANEL = (4.5, 3.2)  # [in] a side panel (solve times, summary text) drawn alone


class PanelPlot(Protocol):
    """A panel: draws a run into ``ax`` (or into a figure of its own) and returns the figure."""

    def __call__(self, run: RunRecord | str | Path, ax: Axes | None = None) -> Figure: ...


def panel(
    title: str | None, needs: Sequence[str] = (), size: tuple[float, float] = PANEL_SIZE
) -> Callable[[Callable[[RunRecord, Axes], None]], PanelPlot]:
    """Make a panel of ``draw(run, ax)``: the run read, the axes made, the title set and, when
    an array of ``needs`` is missing, the note drawn instead of the panel.

    Args:
        title: the panel's title (``draw`` may set another; None: no title).
        needs: arrays without which there is nothing to draw.
        size: the figure size [in] when the panel is drawn alone.
    """

    def wrap(draw: Callable[[RunRecord, Axes], None]) -> PanelPlot:
        @functools.wraps(draw)
        def plot(run: RunRecord | str | Path, ax: Axes | None = None) -> Figure:
            record = as_run(run)
            figure, axes = target(ax, size)
            if title is not None:
                axes.set_title(title)
            absent = [name for name in needs if not record.has(name)]
            if absent:
                missing_note(axes, absent)
            else:
                draw(record, axes)
            return figure

        return plot

    return wrap


def as_run(run: RunRecord | str | Path) -> RunRecord:
    """``run`` itself, or the run folder it names read (:func:`tpqp.runs.load_run`)."""
    return run if isinstance(run, RunRecord) else load_run(run)


def target(ax: Axes | None, size: tuple[float, float] = PANEL_SIZE) -> tuple[Figure, Axes]:
    """``ax`` and its figure, or a new figure of ``size`` [in] with one axes."""
    if ax is not None:
        figure = ax.get_figure()
        assert isinstance(figure, Figure)
        return figure, ax
    figure = Figure(figsize=size, layout="constrained")
    return figure, figure.add_subplot()


def missing_note(ax: Axes, names: Sequence[str]) -> None:
    """The note drawn in a panel instead of the arrays ``names``, missing from the run."""
    ax.text(
        0.5,
        0.5,
        "not in this run: " + ", ".join(names),
        transform=ax.transAxes,
        ha="center",
        va="center",
        color="0.4",
    )


def segments(values: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` index ranges over which ``values`` is constant."""
    if len(values) == 0:
        return []
    change = np.flatnonzero(values[1:] != values[:-1]) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [len(values)]])
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def step_edges(t: np.ndarray) -> np.ndarray:
    """Time edges (k+1,) of the steps: step i lasts [t_i, t_{i+1}), the last one a median dt."""
    if len(t) == 0:
        return np.zeros(1)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    return np.concatenate([t, [t[-1] + dt]])


def shade_modes(ax: Axes, run: RunRecord, alpha: float = 0.08) -> None:
    """Shade the time axis with the colour of the obstacle mode of each step."""
    if not run.has("mode"):
        return
    edges = step_edges(run.t)
    mode = run.arrays["mode"]
    for start, stop in segments(mode):
        color = MODE_COLORS.get(int(mode[start]), "0.5")
        ax.axvspan(edges[start], edges[stop], color=color, alpha=alpha, lw=0)
