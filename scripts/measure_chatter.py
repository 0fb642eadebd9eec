"""Activation chatter of the bundled missions, without and with the obstacle rows' hysteresis.

Runs every bundled mission with both solvers, once with ``activation_hysteresis = 0`` and once
with the band given (default 0.2 m), prints a Markdown table of the outcome and of
``activation_toggles_per_s`` (the numbers of docs/solvers.md, "Activation chatter") and writes
a figure of the cumulative toggles over time (before dashed, after solid)::

    python scripts/measure_chatter.py [--band 0.2] [--out chatter.png]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from matplotlib.figure import Figure

from tpqp import simulate
from tpqp.activity import toggles
from tpqp.controller import ControllerSettings

MISSIONS = ("bop", "bop_corner", "trap")
SOLVERS = ("recursive", "hqp")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--band", type=float, default=0.2, help="hysteresis band [m]")
    parser.add_argument("--out", default="chatter.png", help="figure to write")
    args = parser.parse_args()
    bands = (0.0, args.band)
    figure = Figure(figsize=(15.0, 7.0), layout="constrained")
    axes = figure.subplots(len(SOLVERS), len(MISSIONS), squeeze=False)
    print(f"| mission | solver | waypoints (h = 0 / {args.band:g} m) | collisions | "
          f"toggles/s (h = 0 / {args.band:g} m) |")  # fmt: skip
    print("|---|---|---|---|---|")
    for column, mission in enumerate(MISSIONS):
        for row, solver in enumerate(SOLVERS):
            ax = axes[row, column]
            cells = []
            for band in bands:
                settings = replace(ControllerSettings(), activation_hysteresis=band)
                run = simulate(mission, solver=solver, settings=settings)
                summary, arrays = run.summary, run.arrays
                cells.append(summary)
                switched = np.cumsum(toggles(arrays["active_row_keys"]))
                ax.step(arrays["t"], switched, where="post", ls="--" if band == 0 else "-",
                        label=f"h = {band:g} m: {summary['activation_toggles_per_s']:.2f}/s, "
                        f"{summary['waypoints_reached']}/{summary['waypoints_total']}")  # fmt: skip
            ax.set_title(f"{mission}, {cells[0]['solver']}")
            ax.set_xlabel("time [s]")
            ax.set_ylabel("toggles (cumulative)")
            ax.legend(fontsize="small", loc="upper left")
            ax.grid(True, alpha=0.3)
            before, after = cells
            print(
                f"| {mission} | {solver} | {before['waypoints_reached']}/"
                f"{before['waypoints_total']} / {after['waypoints_reached']}/"
                f"{after['waypoints_total']} | {before['collisions']} / {after['collisions']} | "
                f"{before['activation_toggles_per_s']:.2f} / "
                f"{after['activation_toggles_per_s']:.2f} |"
            )
    figure.suptitle("set-based row activation toggles, without (dashed) and with (solid) the "
                    "activation hysteresis of the obstacle rows")  # fmt: skip
    figure.savefig(args.out, dpi=90)
    print(f"figure written to {args.out}")


if __name__ == "__main__":
    main()
