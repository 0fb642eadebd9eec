"""The DAQP backend's compiled scaling (:mod:`tpqp.solvers.backends.daqp_kernels`).

:func:`scaled_problem` replaces the numpy expressions that scaled a stage QP for DAQP (rows to
unit norm, objective to a unit Hessian entry, infinite bounds as +-1e30): it must give their
bits, compiled and as plain Python (``NUMBA_DISABLE_JIT=1``, in a subprocess).
"""

from __future__ import annotations

import numpy as np
import pytest
from jit_subprocess import run_script

from tpqp.solvers.backends.daqp_kernels import scaled_problem


def random_problem(seed: int) -> tuple[np.ndarray, ...]:
    """A stage-like QP: a PSD Hessian, rows of all scales (some zero), bounds with infinities."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 12)), int(rng.integers(0, 30))
    M = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-4, 4)
    H = M.T @ M if seed % 5 else np.zeros((n, n))
    g = rng.standard_normal(n)
    C = rng.standard_normal((m, n)) * 10.0 ** rng.uniform(-6, 6, (m, 1))
    if m:
        C[rng.random(m) < 0.2] = 0.0
    lower = rng.standard_normal(m)
    upper = lower + rng.uniform(0.0, 2.0, m)
    lower[rng.random(m) < 0.3] = -np.inf
    upper[rng.random(m) < 0.3] = np.inf
    return H, g, C, lower, upper


def numpy_scaling(
    H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, ...]:
    """The numpy expressions the kernel replaces (the backend's former code)."""
    norms = np.sqrt(np.einsum("ij,ij->i", C, C))
    norms[norms == 0.0] = 1.0
    scale = float(np.abs(H).max(initial=0.0)) or 1.0
    return (
        H / scale,
        g / scale,
        C / norms[:, None],
        np.where(np.isfinite(lower), lower / norms, -1e30),
        np.where(np.isfinite(upper), upper / norms, 1e30),
        np.array([scale]),
        norms,
    )


def kernel_scaling(
    H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, ...]:
    norms = np.sqrt(np.einsum("ij,ij->i", C, C))
    H_s, g_s, C_s, l_s, u_s, scale = scaled_problem(H, g, C, lower, upper, norms)
    return H_s, g_s, C_s, l_s, u_s, np.array([scale]), norms


@pytest.mark.parametrize("seed", range(40))
def test_the_kernel_gives_the_bits_of_the_numpy_scaling(seed: int) -> None:
    problem = random_problem(seed)
    for ours, theirs in zip(kernel_scaling(*problem), numpy_scaling(*problem), strict=True):
        assert ours.shape == theirs.shape
        assert ours.tobytes() == theirs.tobytes()


SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from test_daqp_kernels import kernel_scaling, random_problem
from tpqp.jit import JIT_DISABLED
print(JIT_DISABLED)
for seed in range(40):
    print("".join(array.tobytes().hex() for array in kernel_scaling(*random_problem(seed))))
"""


def _run(disable_jit: bool) -> list[str]:
    return run_script(SCRIPT, disable_jit, timeout=300).split()


def test_the_compiled_scaling_agrees_with_the_python_reference() -> None:
    compiled, reference = _run(False), _run(True)
    assert compiled[0] == "False" and reference[0] == "True"
    assert compiled[1:] == reference[1:]
