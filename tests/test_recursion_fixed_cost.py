"""Smoke test of benchmarks/recursion_fixed_cost.py: its figures are there and add up.

No timed assertions: the stacks of each pass count add up to the stacks of the mode, and
every median is a positive finite number.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "recursion_fixed_cost.py"


@pytest.mark.slow
def test_recursion_fixed_cost_reports_both_modes() -> None:
    completed = subprocess.run(
        [sys.executable, str(SCRIPT), "--stride", "25", "--repeat", "1"],
        capture_output=True,
        text=True,
        timeout=900,  # a guard against a hang (the mission runs, kernels load), not a speed test
        check=False,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    figures = json.loads(completed.stdout.strip().splitlines()[-1])
    for mode in ("mode1", "mode2"):
        entry = figures[mode]
        assert entry["stacks"] > 0
        assert sum(group["stacks"] for group in entry["by_passes"].values()) == entry["stacks"]
        medians = [entry["median_us"]] + [g["median_us"] for g in entry["by_passes"].values()]
        assert all(math.isfinite(value) and value > 0 for value in medians)
        search = entry["search_us_one_pass"]
        assert search is None or (math.isfinite(search) and search > 0)


def test_recursion_fixed_cost_refuses_a_zero_stride() -> None:
    completed = subprocess.run(
        [sys.executable, str(SCRIPT), "--stride", "0"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert completed.returncode == 2
    assert "--stride and --repeat must be >= 1" in completed.stderr
