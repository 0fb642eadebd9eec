"""Same levels, same bits: in fresh processes under different hash seeds and memory layouts.

Two subprocesses with different ``PYTHONHASHSEED`` (one of them allocating differently sized
arrays in between, which shifts memory layout) solve the same fuzz stacks with the HQP and the
recursion and print a digest of every ``dq``; the digests must be equal. A whole mission run
(``tpqp run bop --solver hqp --seed 3``) must give identical ``trajectory.npz`` arrays.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"

SCRIPT = """
import hashlib, sys
import numpy as np
sys.path.insert(0, {tests!r})
from fuzz_stacks import stack_from_seed
from tpqp.solvers import HQPSolver, RecursiveSolver
shift = int(sys.argv[1])
junk = []
digest = {{"hqp": hashlib.sha256(), "recursive": hashlib.sha256()}}
solvers = {{"hqp": HQPSolver(), "recursive": RecursiveSolver()}}
for seed in range({count}):
    junk.append(np.empty(1 + (seed * shift) % 13))  # shifts where the next arrays land
    levels = stack_from_seed(seed).levels
    for name, solver in solvers.items():
        result = solver.solve(levels)
        digest[name].update(result.dq.tobytes())
        digest[name].update(result.status.encode())
print(digest["hqp"].hexdigest(), digest["recursive"].hexdigest())
"""


def _env(hash_seed: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONHASHSEED"] = hash_seed
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    return env


def test_two_processes_give_the_same_dq_bytes() -> None:
    code = SCRIPT.format(tests=str(TESTS), count=150)
    outputs = [
        subprocess.run(
            [sys.executable, "-c", code, shift],
            env=_env(hash_seed),
            capture_output=True,
            text=True,
            check=True,
            timeout=300,
        ).stdout.split()
        for hash_seed, shift in (("0", "0"), ("12345", "7"))
    ]
    assert outputs[0] == outputs[1]
    assert len(outputs[0]) == 2


@pytest.mark.slow
def test_bop_hqp_runs_are_identical(tmp_path: Path) -> None:
    """Two ``tpqp run bop --solver hqp --seed 3`` in fresh processes, different hash seeds."""
    folders = []
    for hash_seed in ("1", "2"):
        out = tmp_path / f"run{hash_seed}"
        subprocess.run(
            [sys.executable, "-m", "tpqp", "run", "bop", "--solver", "hqp", "--seed", "3"]
            + ["--out", str(out), "--no-replay", "--no-report", "--quiet"],
            env=_env(hash_seed),
            capture_output=True,
            check=True,
            timeout=600,
        )
        folders.append(out)
    first = np.load(folders[0] / "trajectory.npz")
    second = np.load(folders[1] / "trajectory.npz")
    assert sorted(first.files) == sorted(second.files)
    differing = [
        name
        for name in first.files
        if not (name.startswith("time") or name.endswith("_time"))
        and hashlib.sha256(np.ascontiguousarray(first[name]).tobytes()).digest()
        != hashlib.sha256(np.ascontiguousarray(second[name]).tobytes()).digest()
    ]
    assert not differing, differing


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
