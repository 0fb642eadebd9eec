"""The HQP's compiled closed form (:mod:`tpqp.solvers.hqp.kernels`) against its reference.

With ``NUMBA_DISABLE_JIT=1`` the kernel's very source runs as Python (the reference path). A
subprocess of each kind solves the same stacks (binding boxes and set rows with damping and
without, drifting stacks in sequence, so that warm guesses run too) and prints every ``dq``;
the two must agree to 1e-9 with the same statuses and the same stage counts (the same stages
certified the same way).
"""

from __future__ import annotations

import json

import numpy as np
from jit_subprocess import run_script

SCRIPT = """
import json, sys
sys.path.insert(0, {tests!r})
from test_hqp_shortcuts import binding_stack
from test_hqp_warm_start import drifting_stacks
from tpqp.jit import JIT_DISABLED
from tpqp.solvers import HQPSolver
rows = []
counts = []
for damping in (0.0, 0.1):
    solver = HQPSolver(damping=damping)
    for seed in range(8):
        deficient = seed % 2 == 1
        for levels in [binding_stack(seed, rank_deficient=deficient), *drifting_stacks(seed, 6)]:
            result = solver.solve(levels)
            rows.append([result.status, result.dq.tolist()])
    counts.append(solver.stage_counts)
print(json.dumps({{"jit_disabled": JIT_DISABLED, "rows": rows, "counts": counts}}))
"""


def _run(disable_jit: bool) -> dict[str, object]:
    result: dict[str, object] = json.loads(run_script(SCRIPT, disable_jit))
    return result


def test_the_kernel_agrees_with_its_python_reference() -> None:
    compiled, reference = _run(False), _run(True)
    assert compiled["jit_disabled"] is False and reference["jit_disabled"] is True
    assert compiled["counts"] == reference["counts"]
    assert isinstance(compiled["rows"], list) and isinstance(reference["rows"], list)
    assert len(compiled["rows"]) == len(reference["rows"]) == 2 * 8 * 7
    for index, (one, other) in enumerate(zip(compiled["rows"], reference["rows"], strict=True)):
        assert one[0] == other[0], index
        np.testing.assert_allclose(one[1], other[1], rtol=0.0, atol=1e-9, err_msg=str(index))
