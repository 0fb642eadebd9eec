"""The kernel cache (tpqp.jit): compiled once per install, loaded by later processes.

Each test copies the package into a temporary tree and runs a kernel in two fresh processes:
the first compiles and writes the cache, the second must load it (numba's own counters of
cache hits and misses say which happened). An editable install caches beside the source; a
read-only tree (a wheel in a system site-packages) falls back to the user cache directory.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import tpqp

pytestmark = pytest.mark.slow

PACKAGE = Path(tpqp.__file__).resolve().parent
PROBE = """
import json
import numpy as np
from tpqp.jit import JIT_DISABLED
from tpqp.level_kernels import rows_valid
ok, equality = rows_valid(np.zeros((2, 3)), np.zeros(2), np.array([0.0, 1.0]), 1e150)
stats = rows_valid.stats
print(json.dumps({"ok": bool(ok), "equality": equality.tolist(), "disabled": JIT_DISABLED,
                  "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""


def _tree(tmp_path: Path) -> Path:
    tree = tmp_path / "site"
    shutil.copytree(PACKAGE, tree / "tpqp", ignore=shutil.ignore_patterns("__pycache__"))
    return tree


def _probe(tree: Path, cache_home: Path, **extra: str) -> dict[str, object]:
    env = {
        key: value
        for key, value in os.environ.items()
        if not key.startswith("NUMBA_") and key != "PYTHONPATH"
    }
    env.update(PYTHONPATH=str(tree), XDG_CACHE_HOME=str(cache_home), **extra)
    done = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr[-3000:]
    result: dict[str, object] = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["ok"] is True and result["equality"] == [True, False]
    assert result["disabled"] is False
    return result


def _cached(folder: Path) -> list[Path]:
    return sorted(folder.rglob("level_kernels.rows_valid-*.nbi")) if folder.exists() else []


def test_an_editable_tree_caches_beside_the_source(tmp_path: Path) -> None:
    tree, cache_home = _tree(tmp_path), tmp_path / "cache"
    first = _probe(tree, cache_home)
    assert first["misses"] == 1 and first["hits"] == 0  # compiled, then written
    assert _cached(tree / "tpqp" / "__pycache__")
    assert not _cached(cache_home)
    second = _probe(tree, cache_home)
    assert second["hits"] == 1 and second["misses"] == 0  # loaded, not compiled


def test_a_read_only_tree_falls_back_to_the_user_cache(tmp_path: Path) -> None:
    """The tree is made read-only. A process running as root may still write there, so as
    root the in-tree locator is left out by numba's own setting (the locators tried when the
    tree cannot be written to); any other user gets the real fallback."""
    tree, cache_home = _tree(tmp_path), tmp_path / "cache"
    for path in [tree, *tree.rglob("*")]:
        path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    extra = {}
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        extra["NUMBA_CACHE_LOCATOR_CLASSES"] = "UserProvidedCacheLocator,UserWideCacheLocator"
    try:
        first = _probe(tree, cache_home, **extra)
        assert first["misses"] == 1
        assert not _cached(tree / "tpqp" / "__pycache__")
        assert _cached(cache_home / "numba")
        second = _probe(tree, cache_home, **extra)
        assert second["hits"] == 1 and second["misses"] == 0
    finally:
        for path in [tree, *tree.rglob("*")]:
            path.chmod(path.stat().st_mode | stat.S_IWUSR)


def test_a_cache_dir_setting_is_honoured(tmp_path: Path) -> None:
    """``NUMBA_CACHE_DIR`` (a Dask worker's or a container's cache) takes the cache."""
    tree, cache_home, chosen = _tree(tmp_path), tmp_path / "cache", tmp_path / "chosen"
    first = _probe(tree, cache_home, NUMBA_CACHE_DIR=str(chosen))
    assert first["misses"] == 1 and _cached(chosen)
    assert not _cached(tree / "tpqp" / "__pycache__")
    second = _probe(tree, cache_home, NUMBA_CACHE_DIR=str(chosen))
    assert second["hits"] == 1 and second["misses"] == 0
