"""Run a test's script in a fresh Python process, compiled or as plain Python.

The kernel tests compare a compiled run with the same source under ``NUMBA_DISABLE_JIT=1``;
numba reads that variable at import, so each run is a process of its own. The script may
write ``{tests}`` where the tests folder goes (to import the test module's helpers).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"


def run_script(script: str, disable_jit: bool, timeout: float = 600.0) -> str:
    """The standard output of ``script`` run with ``src`` first on ``PYTHONPATH``, with the
    kernels compiled or (``disable_jit``) as plain Python; a failing script fails the test."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    env.pop("NUMBA_DISABLE_JIT", None)
    if disable_jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    completed = subprocess.run(
        [sys.executable, "-c", script.format(tests=str(TESTS))],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=timeout,  # a guard against a hang (plain Python is slow), not a speed test
    )
    return completed.stdout
