"""Smoke tests of benchmarks/loop_parts.py (a run's wall time split into its parts) and
benchmarks/loop_glue_before_after.py (the loop's glue against the code it replaced).

No timed assertions: the parts are there, finite and positive, and the set-up is a part of the
wall time.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "loop_parts.py"


def test_loop_parts_splits_a_run() -> None:
    completed = subprocess.run(
        [sys.executable, str(SCRIPT), "--mission", "bop", "--runs", "1"],
        capture_output=True,
        text=True,
        timeout=600,  # a guard against a hang (kernels may load or compile), not a speed test
        check=False,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    figures = json.loads(completed.stdout.strip().splitlines()[-1])
    assert figures["solver"] == "recursive"
    assert figures["steps"] > 100  # bop's run is some 1,750 steps
    for key in ("wall_s", "setup_s", "step_us", "clearance_us", "rest_us"):
        assert math.isfinite(figures[key]) and figures[key] > 0, key
    assert figures["setup_s"] < figures["wall_s"]


def test_loop_glue_before_after_gives_the_same_bits() -> None:
    """The script checks that the replaced code and the current one give the same bits before
    it times them (it exits with the name of the part otherwise)."""
    completed = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "loop_glue_before_after.py"), "--reps", "1"],
        capture_output=True,
        text=True,
        timeout=600,  # a guard against a hang, not a speed test
        check=False,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    lines = completed.stdout.strip().splitlines()
    assert len(lines) == 7 and all("replaced" in line and "current" in line for line in lines)
