"""The run's headline figures as text: the lines of :func:`summary_lines` (also shown by the
replay) and the report's summary panel."""

from __future__ import annotations

import math
from collections.abc import Mapping

from matplotlib.axes import Axes

from tpqp.report.panel import SIDE_PANEL, panel
from tpqp.runs import RunRecord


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


@panel(None, size=SIDE_PANEL)
def plot_summary_text(run: RunRecord, ax: Axes) -> None:
    """The headline figures of ``summary.json`` as text."""
    ax.set_axis_off()
    reached = run.summary.get("all_reached")
    verdict = {True: "ALL WAYPOINTS REACHED", False: "MISSION NOT COMPLETED"}.get(bool(reached), "")
    if reached is None:
        verdict = ""
    ax.text(0.0, 1.0, verdict, transform=ax.transAxes, va="top", fontsize="medium",
            color="#196F3D" if reached else "#C0392B", fontweight="bold")  # fmt: skip
    ax.text(0.0, 0.9, "\n".join(summary_lines(run)), transform=ax.transAxes, va="top",
            fontsize="small", family="monospace", linespacing=1.5)  # fmt: skip
