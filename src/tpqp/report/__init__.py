"""Plots of one run folder (``summary.json`` + ``trajectory.npz``, see docs/run_format.md).

:func:`write_report` writes ``report.png`` (one figure, several panels) and, when the run was
made with ``--compare`` (``dq_other`` present), ``compare.png``. Every panel is also available
as a ``plot_*`` function returning a matplotlib ``Figure`` (or drawing into a given ``Axes``),
for notebooks.

Figures are built with ``matplotlib.figure.Figure`` directly (the Agg canvas, no pyplot), so
the module never changes the global backend and is safe in headless runs and in notebooks.
Arrays missing from a run are shown as a note inside their panel rather than failing.

The modules: :mod:`~tpqp.report.panel` (what every panel shares, :func:`~tpqp.report.panel.panel`),
:mod:`~tpqp.report.time_panels`, :mod:`~tpqp.report.plan_views`, :mod:`~tpqp.report.text`,
:mod:`~tpqp.report.solver_compare` (``--compare`` runs) and :mod:`~tpqp.report.figures`
(``report.png``, ``compare.png``). The run folder is read by :mod:`tpqp.runs`; its reader
:func:`load_run` (with :class:`RunRecord`, :class:`RunFileError` and the array names) is also
importable from here.
"""

from tpqp.report.figures import report_figure, write_report
from tpqp.report.panel import (
    DOF_NAMES,
    ERROR_FLOOR,
    MODE_COLORS,
    RESIDUAL_FLOOR,
    TOP_VIEW_CELL,
    PanelPlot,
    panel,
)
from tpqp.report.plan_views import plot_route, plot_top_view, route_legs
from tpqp.report.solver_compare import (
    COMPARE_THRESHOLD,
    SolverDifference,
    compare_verdict,
    dof_units,
    plot_compare,
    solver_difference,
)
from tpqp.report.text import plot_summary_text, summary_lines
from tpqp.report.time_panels import (
    plot_activation,
    plot_clearance,
    plot_residuals,
    plot_solver_time,
    plot_sphere_activity,
    plot_timeline,
    plot_toggles,
)
from tpqp.runs import (
    OPTIONAL_ARRAYS,
    ROUTE_ARRAYS,
    TRAJECTORY_ARRAYS,
    RunFileError,
    RunRecord,
    load_run,
)

__all__ = [
    "COMPARE_THRESHOLD",
    "DOF_NAMES",
    "ERROR_FLOOR",
    "MODE_COLORS",
    "OPTIONAL_ARRAYS",
    "RESIDUAL_FLOOR",
    "ROUTE_ARRAYS",
    "TOP_VIEW_CELL",
    "TRAJECTORY_ARRAYS",
    "PanelPlot",
    "RunFileError",
    "RunRecord",
    "SolverDifference",
    "compare_verdict",
    "dof_units",
    "load_run",
    "panel",
    "plot_activation",
    "plot_clearance",
    "plot_compare",
    "plot_residuals",
    "plot_route",
    "plot_solver_time",
    "plot_sphere_activity",
    "plot_summary_text",
    "plot_timeline",
    "plot_toggles",
    "plot_top_view",
    "report_figure",
    "route_legs",
    "solver_difference",
    "summary_lines",
    "write_report",
]
