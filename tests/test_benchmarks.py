"""Smoke test of benchmarks/solve_times.py: a --quick --json run writes every figure.

No timed assertions: only that the keys exist and the numbers are finite and positive.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

# runs benchmarks/solve_times.py --quick once (about a minute): in `make test`, not `make check`
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "solve_times.py"

pytest.importorskip("pink")


@pytest.fixture(scope="module")
def figures(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("bench") / "figures.json"
    completed = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        # a guard against a hang, not a speed test: about 35 s of CPU plus its JIT-cost probe (a
        # child that compiles every kernel into an empty cache, 75-105 s); a loaded 2-core
        # machine stretches that 2 to 5 times
        timeout=900,
        check=False,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "targets" in completed.stdout and "Pink" in completed.stdout
    return json.loads(out.read_text())


def _timed_leaves(node: object, path: str = "") -> list[tuple[str, float]]:
    """Every (path, value) of a median/p95 figure in the nested result."""
    found: list[tuple[str, float]] = []
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("median_us", "p95_us", "median_s", "max_s"):
                found.append((f"{path}.{key}", value))
            else:
                found.extend(_timed_leaves(value, f"{path}.{key}"))
    return found


SECTIONS = {
    "kinematics": ["state", "sphere_centers_mode1", "sphere_jacobians_mode2"],
    "proximity": ["mode1", "mode2"],
    "compile": ["recursive_mode1", "hqp_mode2"],
    "solve_default_stack": ["recursive_mode1", "recursive_mode2", "hqp_mode1", "hqp_mode2"],
    "control_step": ["recursive_mode1", "hqp_mode2"],
    "scaling_obstacle_rows": ["recursive_rows0", "hqp_rows200"],
    "scaling_levels": ["recursive_levels1", "hqp_levels6"],
    "issue3_four_levels": ["recursive", "hqp"],
    "hqp_backends": ["proxsuite_mode1", "proxsuite_mode2"],
    "octree": ["from_bt_and_coal_tree", "cells14_uncached", "cells14_cached"],
    "clearance_cap": ["per_step_band", "exact_to_cap", "mission_iauv_testmap"],
    "pink": ["solve_ik", "configuration_and_solve_ik"],
    "mission_wall": ["recursive", "hqp"],
    "worst_case_fuzz": ["recursive", "hqp"],
    "issue_control_step": [
        "bop_recursive_mode1", "bop_recursive_mode2", "bop_hqp_mode1", "bop_hqp_mode2",
        "random_recursive_mode1", "random_hqp_mode1",
    ],
    "issue_drifting_solve": ["recursive", "hqp", "recursive_paper"],
    "issue_clearance_monitor": ["recursive_monitor", "recursive_before_kernels", "hqp_monitor"],
    "issue_run_wall": ["recursive", "hqp"],
    "issue_jit_cost": ["first_process_empty_cache", "later_process_cached"],
}  # fmt: skip


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_sections_present(figures: dict, section: str) -> None:
    assert section in figures
    for key in SECTIONS[section]:
        assert key in figures[section], f"{section}.{key} missing"


def test_every_figure_finite_and_positive(figures: dict) -> None:
    leaves = _timed_leaves(figures)
    assert len(leaves) > 100
    for path, value in leaves:
        assert isinstance(value, float) and math.isfinite(value) and value > 0.0, path
    for name, ratio in figures["ratios"].items():
        assert math.isfinite(ratio) and ratio > 0.0, name


def test_step_parts_and_targets(figures: dict) -> None:
    step = figures["control_step"]["hqp_mode1"]
    for part in ("step", "clearance", "step_and_clearance", "state_and_step"):
        assert step[part]["p95_us"] >= step[part]["median_us"]
    assert {row["met"] for row in figures["targets"]} <= {True, False}
    # 9 of the earlier issues; the speed issue's: 4 control steps, 2 drifting solves, 4 fuzz
    # figures, 2 end-to-end walls
    assert len(figures["targets"]) == 21
    for row in figures["targets"]:
        assert row["met"] == (row["value"] <= row["limit"]), row["target"]


def test_speed_figures_are_ratios_to_pink_of_the_same_run(figures: dict) -> None:
    for section in ("issue_control_step", "issue_drifting_solve"):
        for key, entry in figures[section].items():
            if not isinstance(entry, dict):
                continue
            assert entry["pink_median_us"] > 0.0, key
            assert entry["ratio_to_pink"] == pytest.approx(
                entry["median_us"] / entry["pink_median_us"]
            )
            assert figures["ratios"][f"{section}_{key}"] == entry["ratio_to_pink"]
    assert figures["issue_drifting_solve"]["obstacle_rows"] == 20
    assert figures["issue_drifting_solve"]["levels"] == 4
    assert figures["issue_drifting_solve"]["recursive"]["binding_rows_median"] >= 1.0


def test_clearance_monitor_logs_the_values_of_the_judge_before_its_kernels(
    figures: dict,
) -> None:
    monitor = figures["issue_clearance_monitor"]
    assert monitor["recursive_same_values"] and monitor["hqp_same_values"]


def test_machine_and_versions(figures: dict) -> None:
    machine = figures["machine"]
    assert machine["cpu_count"] >= 1 and machine["python"] and machine["quick"] is True
    for package in ("numpy", "pin", "coal", "proxsuite", "qpsolvers", "pin-pink"):
        assert machine["packages"][package], package
