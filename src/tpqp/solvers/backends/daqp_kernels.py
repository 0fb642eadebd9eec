"""Compiled kernel of the DAQP backend: the problem scaled as DAQP gets it, in one call.

:func:`tpqp.solvers.backends.daqp.solve` scales the constraint rows to unit norm and the
objective to a unit Hessian entry before DAQP sees them. Those are a dozen small numpy calls
per stage QP; :func:`scaled_problem` makes them one, with the same operations entry by entry
(divisions, a maximum: the same bits; the row norms come in from numpy's ``einsum``). With
``NUMBA_DISABLE_JIT=1`` the same source runs as Python (``tests/test_daqp_kernels.py``).
"""

from __future__ import annotations

import numpy as np

from tpqp.jit import kernel
from tpqp.levels import FloatArray

__all__ = ["NO_BOUND", "load", "scaled_problem"]

NO_BOUND = 1e30  # DAQP's "no bound" (it wants finite bounds)


@kernel
def scaled_problem(
    H: FloatArray,
    g: FloatArray,
    C: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    norms: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """``(H / s, g / s, C_i / |C_i|, l_i / |C_i|, u_i / |C_i|, s)``: ``s`` the largest
    ``|H_ij|`` (1 when H is zero), ``norms`` the row norms (a zero norm is changed to 1 in
    place), infinite bounds as :data:`NO_BOUND` of their sign."""
    n_in, n_var = C.shape
    for i in range(n_in):
        if norms[i] == 0.0:
            norms[i] = 1.0
    rows = np.empty((n_in, n_var))
    low = np.empty(n_in)
    high = np.empty(n_in)
    for i in range(n_in):
        for j in range(n_var):
            rows[i, j] = C[i, j] / norms[i]
        low[i] = lower[i] / norms[i] if np.isfinite(lower[i]) else -NO_BOUND
        high[i] = upper[i] / norms[i] if np.isfinite(upper[i]) else NO_BOUND
    scale = 0.0
    for value in H.ravel():
        size = abs(value)
        if size > scale or size != size:  # (numpy's maximum: a NaN wins)
            scale = size
            if size != size:
                break
    if scale == 0.0:
        scale = 1.0
    return H / scale, g / scale, rows, low, high, scale


_loaded = [False]


def load() -> None:
    """Compile (or load from the cache) :func:`scaled_problem` once per process, so that the
    first stage QP costs what the others cost."""
    if _loaded[0]:
        return
    scaled_problem(
        np.ones((1, 1)), np.zeros(1), np.ones((1, 1)), np.zeros(1), np.ones(1), np.ones(1)
    )
    _loaded[0] = True
