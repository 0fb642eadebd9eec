"""How far the other solver's command is from the run's (a run made with ``--compare``): the
figures (:func:`solver_difference`), the verdict line and ``compare.png``."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from tpqp.report.panel import DOF_NAMES, as_run, shade_modes
from tpqp.runs import RunFileError, RunRecord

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
    run = as_run(run)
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
    run = as_run(run)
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
    run = as_run(run)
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
        shade_modes(ax, run, alpha=0.1)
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
