"""The report of a run folder: ``report.png`` (every panel in one figure) and, for a run made
with ``--compare``, ``compare.png``."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from tpqp.report.panel import as_run, shade_modes
from tpqp.report.plan_views import plot_top_view
from tpqp.report.solver_compare import plot_compare
from tpqp.report.text import plot_summary_text
from tpqp.report.time_panels import (
    plot_activation,
    plot_clearance,
    plot_residuals,
    plot_solver_time,
    plot_sphere_activity,
    plot_timeline,
    plot_toggles,
)
from tpqp.runs import RunRecord, load_run


def report_figure(run: RunRecord | str | Path) -> Figure:
    """The full report: six time panels sharing the time axis; solver time, top view of the
    path over the scene with the planned routes, and summary."""
    run = as_run(run)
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
        shade_modes(ax, run)
    plot_solver_time(run, figure.add_subplot(grid[0, 1]))
    plot_top_view(run, figure.add_subplot(grid[1:3, 1]))
    plot_summary_text(run, figure.add_subplot(grid[3:6, 1]))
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
