"""Smoke test of benchmarks/drifting_passes.py: every solver's breakdown is there and adds up.

No timed assertions: the statuses count the stacks, the pass counts are at least one and the
HQP reports its stage counts.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "drifting_passes.py"


def test_drifting_passes_reports_every_solver() -> None:
    completed = subprocess.run(
        [sys.executable, str(SCRIPT), "--count", "6"],
        capture_output=True,
        text=True,
        timeout=600,  # a guard against a hang (kernels may load or compile), not a speed test
        check=False,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    figures = json.loads(completed.stdout.strip().splitlines()[-1])
    assert figures["stacks"] == 6
    solvers = figures["solvers"]
    assert set(solvers) == {"recursive", "hqp", "recursive_paper"}
    for entry in solvers.values():
        assert sum(entry["statuses"].values()) == 6
        assert 1 <= entry["iterations_median"] <= entry["iterations_max"]
        assert math.isfinite(entry["median_us"]) and entry["median_us"] > 0
    assert solvers["recursive"]["us_per_pass"] > 0
    assert sum(solvers["hqp"]["stage_counts"].values()) > 0


def test_drifting_passes_refuses_no_stacks() -> None:
    completed = subprocess.run(
        [sys.executable, str(SCRIPT), "--count", "0"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert completed.returncode == 2
    assert "--count must be >= 1" in completed.stderr
