"""One finiteness test for the arrays of the control step, and one vector norm.

``np.isfinite(x).all()`` makes a boolean temporary and a reduction (two numpy calls, a few
microseconds each on small arrays); the control step checks dozens of small arrays per tick.
A NaN or an infinity anywhere makes the sum of squares ``x . x`` NaN or infinite, so a finite
sum of squares proves every entry finite in one BLAS call; an infinite one is either a bad entry
or an overflow of large finite entries, which the exact test then tells apart.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from numpy.typing import NDArray


def all_finite(values: NDArray[np.floating]) -> bool:
    """Whether every entry of the float array ``values`` (any shape) is finite."""
    flat = values.reshape(-1)
    # vdot, not @: the same sum of squares, without numpy's overflow warning on huge entries
    return math.isfinite(np.vdot(flat, flat)) or bool(np.isfinite(flat).all())


def vector_norm(vector: NDArray[np.floating]) -> float:
    """The Euclidean norm of the float vector ``vector``: ``np.linalg.norm(vector)``, the same
    bits (the square root of ``vector.dot(vector)``, what numpy computes for a vector) without
    its generic dispatch (a few microseconds a call, several calls a control step)."""
    return math.sqrt(vector.dot(vector))


def is_real(value: Any) -> bool:
    """Whether ``value`` is one real number (int, float or a numpy scalar; not a bool, a string
    or a sequence): what a gain, a buffer, a time step or a radius must be."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
