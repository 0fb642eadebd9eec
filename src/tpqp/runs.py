"""The run record: what a run folder holds, written and read in one place.

A run folder (docs/run_format.md) holds ``summary.json`` (the run's figures, strict JSON) and
``trajectory.npz`` (per-step arrays, :data:`TRAJECTORY_SCHEMA`), plus ``scene.bt``,
``mission.yaml`` and the pictures drawn from them. :func:`write_record` writes the record,
:func:`load_run` reads it back as a :class:`RunRecord` (what the report, the replay and the
comparison draw from).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from tpqp.errors import RunError

RUN_FILES = (
    "summary.json",
    "trajectory.npz",
    "scene.bt",
    "mission.yaml",
    "report.png",
    "compare.png",
    "replay.html",
)
"""Files a run folder can hold (docs/run_format.md); a new run into the folder removes them."""


def check_run_dir(out_dir: str | Path) -> Path:
    """Check, before a run, that ``out_dir`` can become its run folder (nothing is changed).

    Raises:
        RunError: the path is a file, or its nearest existing parent is not a writable folder.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise RunError(f"output folder {out} exists and is not a folder")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise RunError(f"output folder {out} cannot be created: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunError(f"output folder {out} cannot be written: no write permission on {parent}")
    return out


def prepare_run_dir(out_dir: str | Path) -> Path:
    """Create the run folder ``out_dir`` (or empty it of an earlier run's files) and return it.

    Only the files of :data:`RUN_FILES` are removed: a ``compare.png`` or ``replay.html`` of an
    earlier run never sits next to the new run's record. Call it before a run to fail at once.

    Raises:
        RunError: the path exists and is not a folder, or the folder cannot be created.
    """
    out = check_run_dir(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name in RUN_FILES:
            stale = out / name
            if stale.is_file() or stale.is_symlink():
                stale.unlink()
    except OSError as exc:
        raise RunError(f"output folder {out} cannot be prepared: {exc}") from None
    return out


def json_safe(value: Any) -> tuple[Any, list[str]]:
    """``value`` with every non-finite float replaced by ``None``, and the paths replaced.

    Returns:
        The cleaned value (dicts, lists and tuples rebuilt; numpy scalars made Python) and the
        JSON paths (``solver_time_ms.max``) of the numbers that were not finite.
    """
    replaced: list[str] = []

    def clean(item: Any, path: str) -> Any:
        if isinstance(item, dict):
            return {key: clean(v, f"{path}.{key}" if path else str(key)) for key, v in item.items()}
        if isinstance(item, (list, tuple)):
            return [clean(v, f"{path}[{i}]") for i, v in enumerate(item)]
        if isinstance(item, np.ndarray):
            return clean(item.tolist(), path)
        if isinstance(item, (bool, np.bool_)):
            return bool(item)
        if isinstance(item, (np.integer,)):
            return int(item)
        if isinstance(item, (float, np.floating)):
            if not math.isfinite(float(item)):
                replaced.append(path)
                return None
            return float(item)
        return item

    return clean(value, ""), replaced


def summary_json(summary: dict[str, Any]) -> str:
    """``summary.json`` text: valid JSON always.

    A number that is not finite (a run whose clearance or solve time was NaN or infinite) is
    written as ``null``, and the field ``non_finite`` lists where that happened.
    """
    cleaned, replaced = json_safe(summary)
    if replaced:
        cleaned["non_finite"] = sorted(set(cleaned.get("non_finite") or []) | set(replaced))
    return json.dumps(cleaned, indent=2, allow_nan=False) + "\n"


def write_record(
    out_dir: str | Path, summary: dict[str, Any], arrays: dict[str, np.ndarray]
) -> None:
    """Write ``summary.json`` (:func:`summary_json`) and ``trajectory.npz`` into a run folder.

    The folder must exist (:func:`prepare_run_dir` makes it and clears an earlier run's files).
    """
    out = Path(out_dir)
    (out / "summary.json").write_text(summary_json(summary))
    np.savez_compressed(out / "trajectory.npz", allow_pickle=False, **arrays)
