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

import time
from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar

import numba
import numba.core.config

__all__ = ["JIT_DISABLED", "KernelLoad", "compiles_so_far", "kernel", "load_cached_kernels"]

F = TypeVar("F", bound=Callable[..., Any])

JIT_DISABLED: bool = bool(getattr(numba.core.config, "DISABLE_JIT", False))
"""True when ``NUMBA_DISABLE_JIT=1``: every kernel runs as plain Python (the reference path)."""


_KERNELS: list[Any] = []
"""Every kernel defined so far (the dispatchers of the imported kernel modules)."""


def kernel(function: F) -> F:
    """Compile ``function`` with ``numba.njit(cache=True)`` (lazily, on its first call)."""
    compiled: Any = numba.njit(cache=True)(function)
    if not JIT_DISABLED:
        _KERNELS.append(compiled)
    return compiled  # type: ignore[no-any-return]


class KernelLoad(NamedTuple):
    """What :func:`load_cached_kernels` did.

    Attributes:
        seconds: Wall time of the load [s].
        loaded: Compiled versions (one per argument-type signature) loaded from the cache.
    """

    seconds: float
    loaded: int


def load_cached_kernels() -> KernelLoad:
    """Load from numba's cache every compiled version of every kernel imported so far.

    The first call of a kernel in a process otherwise loads it from the cache then (about a
    second in all for a mission's kernels, in the middle of its first control steps). A run
    calls this before it starts its clock, so that its ``wall_s`` holds the mission alone.
    Only the versions in the cache are loaded: on an empty cache (a fresh install) nothing is,
    and each kernel compiles at its first call (:func:`compiles_so_far` counts them). Versions
    of another source of the kernel, or for another CPU, are skipped as numba skips them.
    """
    start = time.perf_counter()
    loaded = 0
    for dispatcher in _KERNELS:
        loaded += _load_cached_versions(dispatcher)
    return KernelLoad(time.perf_counter() - start, loaded)


def _load_cached_versions(dispatcher: Any) -> int:
    """Load every cached signature of one kernel that numba would load at a call (its index
    key for this source and CPU); numba's own ``compile(signature)`` loads it from the cache."""
    try:
        cache = dispatcher._cache
        index = cache._cache_file._load_index()
        codegen = dispatcher.targetctx.codegen()
    except (AttributeError, OSError, EOFError, ValueError):  # another numba, an unreadable index
        return 0
    count = 0
    for key in index:
        signature = key[0]
        if tuple(signature) in dispatcher.overloads:
            continue
        if cache._index_key(signature, codegen) != key:
            continue  # another source of the function or another CPU: not loadable
        dispatcher.compile(signature)
        count += 1
    return count


def compiles_so_far() -> int:
    """How many kernel versions this process has compiled (not found in the cache) so far."""
    return sum(sum(getattr(dispatcher, "_cache_misses", {}).values()) for dispatcher in _KERNELS)
