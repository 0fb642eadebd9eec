"""The one way tpqp compiles a kernel: ``@kernel`` is numba's ``njit(cache=True)``.

Kernels live in a module of their own per area (``tpqp.solvers.recursion_kernels``, ...), take
and return arrays, and keep the arithmetic of the Python code they replace, so that
``NUMBA_DISABLE_JIT=1`` runs the very same source as plain Python: the reference path that the
tests compare the compiled one with.

Cache: the first process after an install compiles each kernel and writes it to the
``__pycache__`` beside its source (an editable install: the source tree); later processes load
it. Where that folder is not writable (a wheel in a read-only site-packages) numba falls back
to a user cache directory, which ``NUMBA_CACHE_DIR`` sets; Dask workers do the same. No
``fastmath``: the kernels must give the same bits for the same inputs in any process.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numba.core.config

__all__ = ["JIT_DISABLED", "kernel"]

F = TypeVar("F", bound=Callable[..., Any])

JIT_DISABLED: bool = bool(getattr(numba.core.config, "DISABLE_JIT", False))
"""True when ``NUMBA_DISABLE_JIT=1``: every kernel runs as plain Python (the reference path)."""


def kernel(function: F) -> F:
    """Compile ``function`` with ``numba.njit(cache=True)`` (lazily, on its first call)."""
    compiled: Any = numba.njit(cache=True)(function)
    return compiled  # type: ignore[no-any-return]
