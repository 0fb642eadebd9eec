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
import shutil
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from tpqp.errors import RunError, RunFileError


class ArraySpec(NamedTuple):
    """One array of ``trajectory.npz``.

    Attributes:
        name: the array's name in the archive.
        kind: its numpy dtype kind: ``"f"`` float64, ``"i"`` int64, ``"b"`` bool, ``"U"`` str.
        shape: its dimensions: ``"k"`` the steps, ``"nq"`` / ``"nv"`` the configuration and
            velocity sizes, ``"L"`` the levels, ``"S1"`` / ``"S2"`` the safety spheres of each
            mode, ``"R"`` the most rows active at a step, ``"m"`` the via-points of the planned
            routes, an int a fixed size.
        required: every run writes it (else: only some runs, e.g. ``dq_other``).
    """

    name: str
    kind: str
    shape: tuple[str | int, ...]
    required: bool = True

    @property
    def per_step(self) -> bool:
        """Whether the array has one row per step."""
        return bool(self.shape) and self.shape[0] == "k"


TRAJECTORY_SCHEMA: tuple[ArraySpec, ...] = (
    ArraySpec("t", "f", ("k",)),
    ArraySpec("q", "f", ("k", "nq")),
    ArraySpec("dq", "f", ("k", "nv")),
    ArraySpec("mode", "i", ("k",)),
    ArraySpec("waypoint", "i", ("k",)),
    ArraySpec("tool_position", "f", ("k", 3)),
    ArraySpec("target_position", "f", ("k", 3)),
    ArraySpec("position_error", "f", ("k",)),
    ArraySpec("angle_error", "f", ("k",)),
    ArraySpec("clearance", "f", ("k",)),
    ArraySpec("clearance_exact", "b", ("k",), required=False),
    ArraySpec("level_residual", "f", ("k", "L")),
    ArraySpec("level_rows", "i", ("k", "L")),
    ArraySpec("level_active", "i", ("k", "L")),
    ArraySpec("obstacle_rows", "i", ("k",)),
    ArraySpec("sphere_active_1", "b", ("k", "S1")),
    ArraySpec("sphere_active_2", "b", ("k", "S2")),
    ArraySpec("random_noise", "b", ("k",)),
    ArraySpec("solver_time", "f", ("k",)),
    ArraySpec("solver_ok", "b", ("k",), required=False),
    ArraySpec("active_row_keys", "i", ("k", "R"), required=False),
    ArraySpec("dq_other", "f", ("k", "nv"), required=False),
    ArraySpec("level_names", "U", ("L",), required=False),
    ArraySpec("route_points", "f", ("m", 3), required=False),
    ArraySpec("route_waypoint", "i", ("m",), required=False),
)
"""Every array of ``trajectory.npz`` (docs/run_format.md), in the order a run writes them."""

#: Per-step arrays every run writes (what the report reads).
TRAJECTORY_ARRAYS = tuple(s.name for s in TRAJECTORY_SCHEMA if s.per_step and s.required)
#: Per-step arrays some runs write: the other solver's command, the active rows, exactness.
OPTIONAL_ARRAYS = ("dq_other", "active_row_keys", "clearance_exact")
ROUTE_ARRAYS = ("route_points", "route_waypoint")
"""Not per step: via-points of the planned routes (m, 3) and the waypoint of each (m,)."""


def schema_problems(arrays: Mapping[str, np.ndarray]) -> list[str]:
    """What in ``arrays`` departs from :data:`TRAJECTORY_SCHEMA`: a required array missing, a
    dtype of another kind, a number of dimensions other than the schema's, a fixed size or a
    size shared by several arrays (``k``, ``L``, ``nv``...) that does not match. Empty when the
    arrays follow the schema; arrays the schema does not name are not judged."""
    problems: list[str] = []
    sizes: dict[str, tuple[int, str]] = {}
    for spec in TRAJECTORY_SCHEMA:
        if spec.name not in arrays:
            if spec.required:
                problems.append(f"'{spec.name}': missing")
            continue
        value = np.asarray(arrays[spec.name])
        if value.dtype.kind != spec.kind:
            problems.append(f"'{spec.name}': dtype {value.dtype}, expected kind '{spec.kind}'")
        if value.ndim != len(spec.shape):
            problems.append(f"'{spec.name}': shape {value.shape}, expected {spec.shape}")
            continue
        for size, dim in zip(value.shape, spec.shape, strict=True):
            if isinstance(dim, int):
                if size != dim:
                    problems.append(f"'{spec.name}': shape {value.shape}, expected {spec.shape}")
                continue
            seen = sizes.setdefault(dim, (size, spec.name))
            if seen[0] != size:
                problems.append(
                    f"'{spec.name}': {dim} = {size}, but '{seen[1]}' has {dim} = {seen[0]}"
                )
    return problems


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

RUN_FOLDERS = ("bag",)
"""Folders a run folder can hold: the ROS 2 bag of ``tpqp run --bag`` (docs/ros.md). A new run
into the folder removes them when they are rosbag2 folders (they hold ``metadata.yaml``)."""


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

    Only the files of :data:`RUN_FILES` and the bag folders of :data:`RUN_FOLDERS` are removed:
    a ``compare.png``, ``replay.html`` or ``bag/`` of an earlier run never sits next to the new
    run's record. Call it before a run to fail at once.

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
        for name in RUN_FOLDERS:
            stale = out / name
            if stale.is_dir() and not stale.is_symlink() and (stale / "metadata.yaml").is_file():
                shutil.rmtree(stale)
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


# -- reading ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunRecord:
    """The files of one run folder, read once.

    Attributes:
        directory: the run folder.
        summary: the content of ``summary.json`` (empty if the file is absent).
        arrays: the per-step arrays of ``trajectory.npz``, each with ``len(t)`` rows.
        extras: other arrays of ``trajectory.npz`` that are not per step (e.g. names).
    """

    directory: Path
    summary: Mapping[str, Any]
    arrays: Mapping[str, np.ndarray] = field(repr=False)
    extras: Mapping[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def t(self) -> np.ndarray:
        """Time of each step [s]."""
        return self.arrays["t"]

    @property
    def steps(self) -> int:
        """Number of recorded steps."""
        return len(self.t)

    @property
    def level_names(self) -> list[str]:
        """Names of the priority levels (``summary.json``), ``level i`` when not given."""
        count = self.arrays["level_residual"].shape[1] if "level_residual" in self.arrays else 0
        names = [
            str(n) for n in self.summary.get("level_names", self.extras.get("level_names", []))
        ]
        return names[:count] + [f"level {i}" for i in range(len(names), count)]

    @property
    def has_compare(self) -> bool:
        """Whether the run holds the other solver's ``dq_other``."""
        return "dq_other" in self.arrays

    def has(self, *names: str) -> bool:
        """Whether every named array is present."""
        return all(name in self.arrays for name in names)

    def array(self, name: str) -> np.ndarray:
        """One array by name.

        Raises:
            RunFileError: the run has no such array.
        """
        if name not in self.arrays:
            raise RunFileError(
                f"{self.directory / 'trajectory.npz'}: no array '{name}' "
                f"(present: {sorted(self.arrays)})"
            )
        return self.arrays[name]


def _read_trajectory(path: Path) -> dict[str, np.ndarray]:
    """The arrays of ``trajectory.npz``; a zero-byte, truncated or non-npz file is named."""
    if path.stat().st_size == 0:
        raise RunFileError(f"{path}: empty file (zero bytes), not a trajectory archive")
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise RunFileError(f"{path}: a single .npy array, not an .npz archive of arrays")
        with loaded as archive:
            return {name: np.asarray(archive[name]) for name in archive.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise RunFileError(f"{path}: cannot be read (truncated or not an .npz): {exc}") from None


def _check_run_values(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Reject values no run writes: an empty, non-finite or unordered ``t`` (every run records
    at least one step), a ``mode`` other than 1 or 2, a negative ``waypoint`` index, a ``q``
    that is not one row per step."""
    t = arrays["t"]
    if t.ndim != 1 or not np.issubdtype(t.dtype, np.number):
        raise RunFileError(f"{path}: 't' must be a 1-D numeric array, got shape {t.shape}")
    if t.size == 0:
        raise RunFileError(f"{path}: 't' is empty (no step recorded); a run records at least one")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0.0):
        raise RunFileError(f"{path}: 't' must be finite and non-decreasing")
    if "mode" in arrays:
        mode = arrays["mode"]
        bad = ~np.isin(mode, (1, 2))
        if np.any(bad):
            step = int(np.flatnonzero(bad.reshape(-1))[0])
            raise RunFileError(
                f"{path}: 'mode' = {mode.reshape(-1)[step].item()!r} at step {step}; modes are 1 "
                "(inspection) and 2 (intervention)"
            )
    if "waypoint" in arrays:
        waypoint = arrays["waypoint"]
        if not np.issubdtype(waypoint.dtype, np.integer) or np.any(waypoint < 0):
            raise RunFileError(f"{path}: 'waypoint' must hold non-negative integer indices")
    if "q" in arrays:
        q = arrays["q"]
        if q.ndim != 2 or not np.issubdtype(q.dtype, np.number) or not np.all(np.isfinite(q)):
            raise RunFileError(f"{path}: 'q' must be a finite (steps, nq) array, got {q.shape}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_summary(path: Path, summary: dict[str, Any]) -> None:
    """Reject ``summary.json`` fields of a type no run writes (the plots read them)."""

    def bad(field: str, expected: str) -> RunFileError:
        return RunFileError(f"{path}: field {field} must be {expected}")

    waypoints = summary.get("waypoints", [])
    if not isinstance(waypoints, list) or not all(isinstance(w, dict) for w in waypoints):
        raise bad("waypoints", "a list of objects")
    for index, entry in enumerate(waypoints):
        for key, size in (("position", 3), ("quaternion", 4)):
            value = entry.get(key)
            if value is not None and not (
                isinstance(value, list) and len(value) == size and all(map(_is_number, value))
            ):
                raise bad(f"waypoints[{index}].{key}", f"a list of {size} numbers")
        if "mode" in entry and entry["mode"] not in (1, 2):
            raise bad(f"waypoints[{index}].mode", "1 or 2")
    for key in ("level_names",):
        if key in summary and not isinstance(summary[key], list):
            raise bad(key, "a list of names")
    names = summary.get("sphere_names", {})
    if not isinstance(names, dict) or not all(isinstance(v, list) for v in names.values()):
        raise bad("sphere_names", "an object of name lists")
    timing = summary.get("solver_time_ms", {})
    if not isinstance(timing, dict) or not all(v is None or _is_number(v) for v in timing.values()):
        raise bad("solver_time_ms", "an object of numbers")
    for key in ("valve_turned_deg", "min_clearance_m"):
        if summary.get(key) is not None and not _is_number(summary[key]):
            raise bad(key, "a number or null")


def load_run(run_dir: str | Path) -> RunRecord:
    """Read ``trajectory.npz`` (required) and ``summary.json`` (optional) of a run folder.

    Raises:
        RunFileError: the folder or ``trajectory.npz`` is missing or unreadable, ``t`` is
            missing or empty, a documented array has a first dimension other than ``len(t)``, or
            ``summary.json`` is not a JSON object. Undocumented arrays that are not per step
            are kept in :attr:`RunRecord.extras`.
    """
    directory = Path(run_dir)
    trajectory_path = directory / "trajectory.npz"
    if not trajectory_path.is_file():
        raise RunFileError(f"{trajectory_path}: missing (is '{directory}' a run folder?)")
    arrays = _read_trajectory(trajectory_path)
    if "t" not in arrays:
        raise RunFileError(f"{trajectory_path}: no time array 't'")
    _check_run_values(trajectory_path, arrays)
    steps = len(arrays["t"])
    per_step = {}
    extras = {}
    for name, values in arrays.items():
        if name in ROUTE_ARRAYS:
            extras[name] = values
        elif values.ndim > 0 and len(values) == steps:
            per_step[name] = values
        elif name in TRAJECTORY_ARRAYS or name in OPTIONAL_ARRAYS:
            raise RunFileError(
                f"{trajectory_path}: array '{name}' has shape {values.shape}, expected "
                f"{steps} rows (one per step of 't')"
            )
        else:
            extras[name] = values
    summary: dict[str, Any] = {}
    summary_path = directory / "summary.json"
    if summary_path.is_file():
        try:
            summary = json.loads(summary_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise RunFileError(f"{summary_path}: not valid JSON: {exc}") from None
        except UnicodeDecodeError as exc:
            raise RunFileError(f"{summary_path}: not UTF-8 text: {exc}") from None
        if not isinstance(summary, dict):
            raise RunFileError(f"{summary_path}: expected a JSON object")
        _check_summary(summary_path, summary)
    return RunRecord(directory=directory, summary=summary, arrays=per_step, extras=extras)
