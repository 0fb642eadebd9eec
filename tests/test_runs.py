"""The run record (tpqp.runs): schema, writing and reading of a run folder, and the import path
of the simulation (the module tpqp.simulation, the function tpqp.simulate)."""

from __future__ import annotations

import importlib.util
import json
import math
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

import tpqp
from tpqp.runs import (
    TRAJECTORY_ARRAYS,
    TRAJECTORY_SCHEMA,
    RunFileError,
    load_run,
    prepare_run_dir,
    schema_problems,
    write_record,
)
from tpqp.simulation import MissionRun

# a short run of the trap scene: the start and one waypoint 2 m ahead (about 70 steps)
SHORT_MISSION = {
    "name": "short",
    "scene": "trap",
    "control_period": 0.1,
    "frame": "tool",
    "start": [-6.18, 0.0, -0.79, 0.0, 0.0, 0.0, 0.0, 0.0],
    "waypoints": [
        {
            "name": "ahead",
            "kind": "inspection",
            "position": [-4.0, 0.0, -0.6],
            "quaternion": [0.0, 0.0, 0.0, 1.0],
            "speed": 0.3,
            "timeout": 60.0,
            "route": "direct",
        }
    ],
}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[MissionRun, Path]:
    folder = tmp_path_factory.mktemp("short")
    mission = folder / "short.yaml"
    mission.write_text(yaml.safe_dump(SHORT_MISSION))
    run = tpqp.simulate(mission, seed=1)
    return run, run.write(folder / "run")


def test_the_module_and_the_function_have_their_own_names() -> None:
    import tpqp.simulation as module

    assert isinstance(module, types.ModuleType)
    assert isinstance(tpqp.simulate, types.FunctionType)
    assert tpqp.simulate is module.simulate
    assert importlib.util.find_spec("tpqp.simulation.run") is not None
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("tpqp.simulate")


def test_a_run_follows_the_schema(short_run: tuple[MissionRun, Path]) -> None:
    run, _ = short_run
    assert run.summary["all_reached"]
    assert schema_problems(run.arrays) == []
    steps = run.summary["steps"]
    assert steps > 10
    for spec in TRAJECTORY_SCHEMA:
        if spec.per_step and spec.name in run.arrays:
            assert len(run.arrays[spec.name]) == steps, spec.name


def test_written_record_reads_back_the_same(short_run: tuple[MissionRun, Path]) -> None:
    run, folder = short_run
    record = load_run(folder)
    read = {**record.arrays, **record.extras}
    assert set(read) == set(run.arrays)
    for name, value in run.arrays.items():
        assert read[name].dtype == value.dtype, name
        assert read[name].shape == value.shape, name
        assert read[name].tobytes() == value.tobytes(), name
    assert set(TRAJECTORY_ARRAYS) <= set(record.arrays)
    assert record.summary == json.loads(json.dumps(run.summary))
    assert record.level_names == list(run.level_names)


def test_non_finite_figures_read_back_as_null_with_their_flag(tmp_path: Path) -> None:
    steps = 4
    arrays = {"t": np.arange(steps) * 0.1, "clearance": np.array([0.5, np.nan, np.inf, 0.2])}
    summary = {"min_clearance_m": math.inf, "solver_time_ms": {"max": math.nan, "median": 1.0}}
    out = prepare_run_dir(tmp_path / "run")
    write_record(out, summary, arrays)
    text = (out / "summary.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    record = load_run(out)
    assert record.summary["min_clearance_m"] is None
    assert record.summary["solver_time_ms"] == {"max": None, "median": 1.0}
    assert record.summary["non_finite"] == ["min_clearance_m", "solver_time_ms.max"]
    np.testing.assert_array_equal(record.arrays["clearance"], arrays["clearance"])


def test_schema_problems_name_the_array_and_the_size() -> None:
    steps = 5
    arrays = {
        spec.name: np.zeros(
            tuple(steps if d == "k" else (d if isinstance(d, int) else 2) for d in spec.shape),
            dtype={"f": float, "i": np.int64, "b": bool, "U": "<U4"}[spec.kind],
        )
        for spec in TRAJECTORY_SCHEMA
    }
    assert schema_problems(arrays) == []
    wrong_kind = {**arrays, "mode": np.ones(steps)}
    assert schema_problems(wrong_kind) == ["'mode': dtype float64, expected kind 'i'"]
    short = {**arrays, "clearance": np.zeros(steps - 1)}
    assert schema_problems(short) == ["'clearance': k = 4, but 't' has k = 5"]
    levels = {**arrays, "level_rows": np.zeros((steps, 3), dtype=np.int64)}
    assert schema_problems(levels) == ["'level_rows': L = 3, but 'level_residual' has L = 2"]
    missing = {k: v for k, v in arrays.items() if k != "q"}
    assert schema_problems(missing) == ["'q': missing"]
    flat = {**arrays, "tool_position": np.zeros(steps)}
    assert schema_problems(flat) == ["'tool_position': shape (5,), expected ('k', 3)"]


def test_a_record_without_time_is_refused(tmp_path: Path) -> None:
    out = prepare_run_dir(tmp_path / "run")
    write_record(out, {}, {"q": np.zeros((3, 8))})
    with pytest.raises(RunFileError, match="no time array 't'"):
        load_run(out)


def test_the_kernel_load_is_its_own_field(short_run: tuple[MissionRun, Path]) -> None:
    run, folder = short_run
    summary = run.summary
    assert summary["kernel_load_s"] >= 0.0 and isinstance(summary["kernel_compiles"], int)
    assert json.loads((folder / "summary.json").read_text())["kernel_load_s"] >= 0.0


def test_wall_s_excludes_the_kernel_load(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import time

    import tpqp.simulation.run as run_module
    from tpqp.jit import KernelLoad, load_cached_kernels

    def slow_load() -> KernelLoad:
        start = time.perf_counter()
        load_cached_kernels()
        time.sleep(0.5)
        return KernelLoad(time.perf_counter() - start, 0)

    monkeypatch.setattr(run_module, "load_cached_kernels", slow_load)
    mission = tmp_path / "short.yaml"
    mission.write_text(yaml.safe_dump(SHORT_MISSION))
    start = time.perf_counter()
    summary = tpqp.simulate(mission, seed=1).summary
    elapsed = time.perf_counter() - start
    assert summary["kernel_load_s"] >= 0.5
    # the load and the clock of wall_s are disjoint parts of the call
    assert summary["wall_s"] + summary["kernel_load_s"] <= elapsed


def test_the_cached_kernels_load_once() -> None:
    from tpqp.jit import load_cached_kernels

    load_cached_kernels()
    again = load_cached_kernels()
    assert again.loaded == 0 and again.seconds >= 0.0


def test_a_recursion_run_loads_the_kernel_of_its_solve_before_the_clock() -> None:
    # the recursion's solve is one call of activation_search: its module must be among those
    # whose cached kernels a run loads before wall_s starts, with every kernel a solve calls
    import subprocess
    import sys

    probe = (
        "import sys\n"
        "from tpqp.simulation.run import load_run_kernels\n"
        "from tpqp.solvers import RecursiveSolver\n"
        "load_run_kernels(RecursiveSolver())\n"
        "names = ('tpqp.solvers.recursion_search', 'tpqp.solvers.recursion_kernels',\n"
        "         'tpqp.solvers.report_kernels', 'tpqp.clearance_kernels')\n"
        "print(','.join(name for name in names if name not in sys.modules))\n"
    )
    completed = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, check=True
    )
    assert completed.stdout.strip() == "", f"modules not loaded: {completed.stdout.strip()}"
