"""Same levels, same bits: in fresh processes under different hash seeds and memory layouts.

Two subprocesses with different ``PYTHONHASHSEED`` (one of them allocating differently sized
arrays in between, which shifts memory layout) solve the same fuzz stacks with the HQP and the
recursion and print a digest of every ``dq``; the digests must be equal. A whole mission run
(``tpqp run bop --solver hqp --seed 3``) must give identical ``trajectory.npz`` arrays.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"

SCRIPT = """
import json, sys
import numpy as np
sys.path.insert(0, {tests!r})
from fuzz_stacks import stack_from_seed
from tpqp.solvers import HQPSolver, RecursiveSolver
shift = int(sys.argv[1])
junk = []
rows = []
solvers = {{"hqp": HQPSolver(), "recursive": RecursiveSolver()}}
for seed in range({count}):
    junk.append(np.empty(1 + (seed * shift) % 13))  # shifts where the next arrays land
    levels = stack_from_seed(seed).levels
    for name, solver in solvers.items():
        result = solver.solve(levels)
        proxqp = any("solved by proxsuite" in entry for entry in result.fallbacks)
        rows.append([name, seed, result.status, result.dq.tobytes().hex(), proxqp])
print(json.dumps(rows))
"""


def _env(hash_seed: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONHASHSEED"] = hash_seed
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    return env


def test_two_processes_give_the_same_dq_bytes() -> None:
    """Bit-identical, except a stage that DAQP broke down on and ProxQP solved without a
    closed-form certificate (ProxQP's last bits follow memory layout): within 1e-9 there."""
    code = SCRIPT.format(tests=str(TESTS), count=150)
    outputs = [
        json.loads(
            subprocess.run(
                [sys.executable, "-c", code, shift],
                env=_env(hash_seed),
                capture_output=True,
                text=True,
                check=True,
                timeout=300,
            ).stdout
        )
        for hash_seed, shift in (("0", "0"), ("12345", "7"))
    ]
    first, second = outputs
    assert len(first) == len(second) == 300
    inexact = 0
    for one, other in zip(first, second, strict=True):
        assert one[:3] == other[:3]
        if one[4] or other[4]:
            inexact += 1
            a = np.frombuffer(bytes.fromhex(one[3]))
            b = np.frombuffer(bytes.fromhex(other[3]))
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, err_msg=str(one[:2]))
        else:
            assert one[3] == other[3], one[:2]
    assert inexact <= 15  # the ProxQP path is rare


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
