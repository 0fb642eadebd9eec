"""Tests of tpqp.report: run-folder loading and the report figures.

The run folder is synthetic (:func:`write_synthetic_run`, also used by tests/test_viz.py): the
files `tpqp run ... --out DIR` writes (docs/run_format.md) with plausible arrays.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from tpqp.activity import KIND_JOINT_LIMIT, KIND_OBSTACLE, row_keys
from tpqp.report import (
    TRAJECTORY_ARRAYS,
    RunFileError,
    RunRecord,
    load_run,
    panel,
    plot_activation,
    plot_clearance,
    plot_compare,
    plot_residuals,
    plot_solver_time,
    plot_sphere_activity,
    plot_timeline,
    plot_toggles,
    plot_top_view,
    report_figure,
    write_report,
)

TEST_MAP = Path(__file__).parent / "data" / "iauv_testmap.bt"
LEVEL_NAMES = ["joint_limits", "obstacles", "tool_pose", "random_noise"]

# Mission near the test map (occupied x -3.05..3.75, y 2.25..4.05, z -4.45..-1.55, NED; a wall
# at y = 3.8): the intervention waypoint is 1.4 m from the wall, so mode 2 has cells.
MISSION_YAML = """\
name: synthetic
scene: testmap
control_period: 0.1
frame: tool
start: [-2.0, 1.0, -3.0, 0.0, 0.0, 0.3, -0.3, 0.0]
waypoints:
  - name: approach
    kind: inspection
    position: [-0.5, 1.6, -2.4]
    quaternion: [0.0, 0.0, 0.0, 1.0]
  - name: grasp
    kind: intervention
    position: [0.5, 2.4, -2.8]
    quaternion: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]
  - name: leave
    kind: inspection
    position: [1.5, 1.6, -2.6]
    quaternion: [0.0, 0.0, 0.0, 1.0]
"""


def synthetic_arrays(steps: int = 300, dt: float = 0.1, compare: bool = True) -> dict:
    """Plausible per-step arrays of a three-waypoint run (deterministic)."""
    rng = np.random.default_rng(7)
    t = dt * np.arange(steps)
    s = np.linspace(0.0, 1.0, steps)
    q = np.zeros((steps, 8))
    q[:, 0] = -2.0 + 3.0 * s  # base moves north
    q[:, 1] = 1.0 + 0.2 * np.sin(2 * np.pi * s)
    q[:, 2] = -3.0 + 0.2 * s
    q[:, 3] = 0.3 * np.sin(np.pi * s)
    q[:, 4] = 0.5 + 0.4 * np.sin(3 * np.pi * s)
    q[:, 5] = 0.3 + 0.3 * s
    q[:, 6] = -0.3 - 0.4 * s
    q[:, 7] = 2.0 * s
    dq = np.gradient(q, dt, axis=0)
    waypoint = np.minimum((3 * s).astype(int), 2)
    mode = np.where(waypoint == 1, 2, 1)
    tool = q[:, :3] + np.array([1.2, 0.0, 0.6])
    targets = np.array([[-0.5, 1.6, -2.4], [0.5, 2.4, -2.8], [1.5, 1.6, -2.6]])
    position_error = np.linalg.norm(tool - targets[waypoint], axis=1)

    def at(step: int) -> int:  # a step of the 300-step run, scaled to ``steps``
        return step * steps // 300

    clearance = 0.6 + 0.5 * np.cos(4 * np.pi * s)
    clearance[at(150)] = -0.01  # one colliding step
    residual = np.abs(rng.normal(size=(steps, 4))) * np.array([0.0, 1e-3, 1e-2, 1e-1])
    level_rows = np.tile([8, 6, 6, 8], (steps, 1))
    level_active = np.zeros((steps, 4), dtype=int)
    level_active[at(100) : at(140), 0] = 1
    level_active[at(130) : at(200), 1] = (rng.random(at(200) - at(130)) < 0.5).astype(int) + 1
    sphere_1 = np.zeros((steps, 3), dtype=bool)
    sphere_1[at(40) : at(80), 0] = True
    sphere_1[at(220) : at(240), 2] = True
    sphere_2 = np.zeros((steps, 11), dtype=bool)
    sphere_2[at(120) : at(170), 5] = True
    sphere_2[at(133), 9] = True  # a single-step activation, kept by pooling
    arrays = {
        "t": t,
        "q": q,
        "dq": dq,
        "mode": mode,
        "waypoint": waypoint,
        "tool_position": tool,
        "target_position": tool + 0.02,
        "position_error": position_error,
        "angle_error": 0.1 * (1 - s),
        "clearance": clearance,
        "level_residual": residual,
        "level_rows": level_rows,
        "level_active": level_active,
        "obstacle_rows": np.where(mode == 2, 11, 3),
        "sphere_active_1": sphere_1,
        "sphere_active_2": sphere_2,
        "random_noise": (s > 0.8) & (s < 0.9),
        "solver_time": 1e-3 * (1.0 + rng.gamma(2.0, 0.5, steps)),
    }
    # one obstacle row (mode 1, sphere 0, cell 7) active over steps 40..79 and a joint-limit
    # row (dof 5, upper side) over 100..139: 4 toggles
    keys = np.full((steps, 2), -1, dtype=np.int64)
    keys[at(40) : at(80), 0] = row_keys(KIND_OBSTACLE, 1, 0, 7)[0]
    keys[at(100) : at(140), 1] = row_keys(KIND_JOINT_LIMIT, 0, 5, 1)[0]
    arrays["active_row_keys"] = keys
    if compare:
        arrays["dq_other"] = dq + 1e-7 * rng.normal(size=dq.shape)
    return arrays


def write_synthetic_run(
    directory: Path, steps: int = 300, dt: float = 0.1, compare: bool = True
) -> Path:
    """Write summary.json, trajectory.npz, scene.bt and mission.yaml into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    arrays = synthetic_arrays(steps, dt, compare)
    np.savez_compressed(directory / "trajectory.npz", **arrays)
    shutil.copyfile(TEST_MAP, directory / "scene.bt")
    (directory / "mission.yaml").write_text(MISSION_YAML)
    t = arrays["t"]
    reached_at = [float(t[steps // 3]), float(t[2 * steps // 3]), float(t[-1])]
    summary = {
        "all_reached": True,
        "waypoints_reached": 3,
        "waypoints_total": 3,
        "collisions": 1,
        "min_clearance_m": float(arrays["clearance"].min()),
        "steps": steps,
        "sim_time_s": float(t[-1]),
        "wall_s": 1.5,
        "solver": "hqp",
        "seed": 0,
        "mission": "synthetic",
        "scene": "testmap",
        "random_noise": True,
        "control_period_s": dt,
        "valve_turned_deg": None,
        "level_names": LEVEL_NAMES,
        "waypoints": [
            {
                "name": name,
                "kind": kind,
                "mode": mode,
                "position": position,
                "quaternion": [0.0, 0.0, 0.0, 1.0],
                "reached": True,
                "reached_at_s": at,
                "final_position_error_m": 0.004,
                "final_angle_error_deg": 0.3,
            }
            for name, kind, mode, position, at in zip(
                ["approach", "grasp", "leave"],
                ["inspection", "intervention", "inspection"],
                [1, 2, 1],
                [[-0.5, 1.6, -2.4], [0.5, 2.4, -2.8], [1.5, 1.6, -2.6]],
                reached_at,
                strict=True,
            )
        ],
        "obstacle_cells": {"1": 40, "2": 300},
        "solver_time_ms": {"median": 1.9, "p95": 3.4, "max": 6.0},
        "nan_steps": 0,
        "solver_failures": 0,
        "random_noise_steps": int(arrays["random_noise"].sum()),
    }
    (directory / "summary.json").write_text(json.dumps(summary, indent=2))
    return directory


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_run(tmp_path_factory.mktemp("run"))


@pytest.fixture(scope="module")
def run_dir_no_compare(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_run(tmp_path_factory.mktemp("run_plain"), compare=False)


def _png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return int.from_bytes(header[16:20], "big"), int.from_bytes(header[20:24], "big")


def test_load_run_reads_every_documented_array(run_dir: Path) -> None:
    run = load_run(run_dir)
    assert set(TRAJECTORY_ARRAYS) <= set(run.arrays)
    assert run.has_compare
    assert run.steps == 300
    assert run.level_names == LEVEL_NAMES
    assert run.summary["mission"] == "synthetic"


def test_load_run_names_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(RunFileError, match="trajectory.npz"):
        load_run(tmp_path / "nowhere")


def test_load_run_rejects_inconsistent_lengths(tmp_path: Path) -> None:
    np.savez(tmp_path / "trajectory.npz", t=np.arange(5.0), clearance=np.zeros(4))
    with pytest.raises(RunFileError, match="'clearance'"):
        load_run(tmp_path)


def test_load_run_keeps_other_arrays_as_extras(tmp_path: Path) -> None:
    names = np.array(["a", "b"])
    np.savez(tmp_path / "trajectory.npz", t=np.arange(5.0), level_residual=np.ones((5, 2)),
             level_names=names)  # fmt: skip
    run = load_run(tmp_path)
    assert "level_names" not in run.arrays
    np.testing.assert_array_equal(run.extras["level_names"], names)
    assert run.level_names == ["a", "b"]  # no summary.json: names from the archive


def test_load_run_rejects_bad_summary(tmp_path: Path) -> None:
    np.savez(tmp_path / "trajectory.npz", t=np.arange(5.0))
    (tmp_path / "summary.json").write_text("[1, 2")
    with pytest.raises(RunFileError, match="summary.json"):
        load_run(tmp_path)


def test_write_report_with_compare(run_dir: Path) -> None:
    written = write_report(run_dir)
    assert [p.name for p in written] == ["report.png", "compare.png"]
    for path in written:
        width, height = _png_size(path)
        assert width > 800 and height > 500
        assert path.stat().st_size > 20_000


def test_write_report_without_dq_other(run_dir_no_compare: Path) -> None:
    written = write_report(run_dir_no_compare)
    assert [p.name for p in written] == ["report.png"]
    assert not (run_dir_no_compare / "compare.png").exists()


def test_report_figure_panels(run_dir: Path) -> None:
    figure = report_figure(run_dir)
    titles = [ax.get_title() for ax in figure.axes]
    # six time panels (the toggles one and the last with a second y axis), solver time,
    # top view, summary text
    assert len(figure.axes) == 11
    for expected in (
        "task residual",
        "set-based rows",
        "activation toggles",
        "safety spheres",
        "clearance",
        "waypoints",
        "top view",
    ):
        assert any(expected in title for title in titles), (expected, titles)
    residual_axis = figure.axes[0]
    assert residual_axis.get_yscale() == "log"
    assert len(residual_axis.get_lines()) == len(LEVEL_NAMES)


def test_clearance_panel_marks_the_minimum(run_dir: Path) -> None:
    run = load_run(run_dir)
    figure = plot_clearance(run)
    ax = figure.axes[0]
    marker = [line for line in ax.get_lines() if line.get_marker() == "v"]
    assert len(marker) == 1
    x, y = marker[0].get_data()
    index = int(np.argmin(run.arrays["clearance"]))
    assert float(np.asarray(x)[0]) == pytest.approx(run.t[index])
    assert float(np.asarray(y)[0]) == pytest.approx(run.arrays["clearance"].min())
    zero_lines = [line for line in ax.get_lines() if np.allclose(line.get_ydata(), 0.0)]
    assert zero_lines, "the zero-clearance line is drawn"


def test_sphere_raster_codes(run_dir: Path) -> None:
    run = load_run(run_dir)
    figure = plot_sphere_activity(run)
    raster = figure.axes[0].get_images()[0].get_array()
    assert raster.shape == (14, run.steps)
    mode = run.arrays["mode"]
    # mode-1 sphere 0 is active on steps 40..79 (mode 1 there): code 2
    assert np.all(raster[0, 40:80] == 2)
    # mode-2 rows are "not in use" (code 0) wherever mode 1 is active
    assert np.all(raster[3:, mode == 1] == 0)
    assert raster[3 + 9, 133] == 2


@pytest.mark.parametrize(
    "plot",
    [
        plot_residuals,
        plot_activation,
        plot_toggles,
        plot_sphere_activity,
        plot_clearance,
        plot_timeline,
    ],
)
def test_panels_survive_missing_arrays(tmp_path: Path, plot) -> None:
    np.savez(tmp_path / "trajectory.npz", t=np.arange(10.0))
    figure = plot(load_run(tmp_path))
    assert isinstance(figure, Figure)
    texts = [text.get_text() for text in figure.axes[0].texts]
    assert any("not in this run" in text for text in texts)


def test_activation_marks_solver_failures(tmp_path: Path) -> None:
    ok = np.ones(10, dtype=bool)
    ok[[2, 7]] = False
    np.savez(tmp_path / "trajectory.npz", t=np.arange(10.0), solver_ok=ok)
    ax = plot_activation(load_run(tmp_path)).axes[0]
    (marks,) = [line for line in ax.get_lines() if line.get_marker() == "x"]
    np.testing.assert_array_equal(marks.get_xdata(), [2.0, 7.0])


def test_solver_time_histogram_counts_every_step(run_dir: Path) -> None:
    run = load_run(run_dir)
    figure = plot_solver_time(run)
    patches = figure.axes[0].patches
    assert sum(patch.get_height() for patch in patches) == run.steps


def test_compare_needs_dq_other(run_dir_no_compare: Path) -> None:
    with pytest.raises(RunFileError, match="dq_other"):
        plot_compare(run_dir_no_compare)


def test_compare_difference_matches(run_dir: Path) -> None:
    run = load_run(run_dir)
    figure = plot_compare(run)
    assert len(figure.axes) == 4  # m/s and rad/s: a time panel and a bar chart each
    difference = np.abs(run.arrays["dq"] - run.arrays["dq_other"])
    for ax, columns, unit in (
        (figure.axes[0], slice(0, 3), "m/s"),
        (figure.axes[2], slice(3, 8), "rad/s"),
    ):
        np.testing.assert_allclose(
            ax.get_lines()[0].get_ydata(), difference[:, columns].max(axis=1), rtol=1e-12
        )
        assert unit in ax.get_ylabel()


def test_toggles_panel_counts_the_synthetic_switches(run_dir: Path) -> None:
    run = load_run(run_dir)
    ax = plot_toggles(run).axes[0]
    span = float(run.t[-1] - run.t[0])
    assert f"{4 / span:.2f} /s" in ax.get_title() and "4 in all" in ax.get_title()
    cumulative = [line.get_ydata()[-1] for line in ax.get_lines()]
    assert sorted(cumulative) == [2, 2]  # one obstacle row and one joint-limit row, on and off


def test_sphere_rows_are_named_and_unused_modes_left_out(tmp_path: Path) -> None:
    steps = 20
    np.savez(
        tmp_path / "trajectory.npz",
        t=0.1 * np.arange(steps),
        mode=np.ones(steps, dtype=int),
        sphere_active_1=np.zeros((steps, 3), dtype=bool),
        sphere_active_2=np.zeros((steps, 11), dtype=bool),
    )
    names = {"1": ["vehicle_0", "vehicle_1", "arm"], "2": [f"s{i}" for i in range(11)]}
    (tmp_path / "summary.json").write_text(json.dumps({"sphere_names": names}))
    ax = plot_sphere_activity(load_run(tmp_path)).axes[0]
    labels = [label.get_text() for label in ax.get_yticklabels()]
    assert labels == ["vehicle_0 (m1)", "vehicle_1 (m1)", "arm (m1)"]  # no mode-2 block
    assert ax.get_images()[0].get_array().shape == (3, steps)


def test_position_and_angle_errors_have_their_own_axes(run_dir: Path) -> None:
    figure = plot_timeline(load_run(run_dir))
    ax, twin = figure.axes
    assert ax.get_ylabel() == "position error [m]" and twin.get_ylabel() == "angle error [deg]"
    assert len(ax.get_lines()) >= 1 and len(twin.get_lines()) == 1
    assert twin.get_yscale() == "log"


def test_solver_time_log_ticks_do_not_crowd(tmp_path: Path) -> None:
    times = np.geomspace(8e-5, 2.5e-2, 500)  # 0.08 .. 25 ms: 2.5 decades
    np.savez(tmp_path / "trajectory.npz", t=0.1 * np.arange(500), solver_time=times)
    figure = plot_solver_time(load_run(tmp_path))
    figure.canvas.draw()
    ax = figure.axes[0]
    low, high = ax.get_xlim()
    shown = [t for t in ax.get_xticklabels() if t.get_text() and low <= t.get_position()[0] <= high]
    assert [t.get_text() for t in shown] == ["0.1", "1", "10"]
    assert not any(t.get_text() for t in ax.xaxis.get_minorticklabels())
    boxes = [t.get_window_extent() for t in shown]
    assert all(a.x1 < b.x0 for a, b in zip(boxes[:-1], boxes[1:], strict=True))  # no overlap


def test_top_view_draws_the_cells_and_the_paths(run_dir: Path) -> None:
    run = load_run(run_dir)
    ax = plot_top_view(run).axes[0]
    (image,) = ax.get_images()
    occupied = np.isfinite(np.asarray(image.get_array(), dtype=float))
    assert occupied.any()
    left, right, bottom, top = image.get_extent()
    # the test map spans x -3.05..3.75 (north: vertical), y 2.25..4.05 (east: horizontal)
    assert left == pytest.approx(2.25, abs=0.2) and right == pytest.approx(4.05, abs=0.2)
    assert bottom == pytest.approx(-3.05, abs=0.2) and top == pytest.approx(3.75, abs=0.2)
    tool = run.arrays["tool_position"]
    drawn = np.concatenate(
        [line.get_xdata() for line in ax.get_lines()[1:] if line.get_xdata().size > 1]
    )
    assert np.allclose(np.sort(drawn)[[0, -1]], [tool[:, 1].min(), tool[:, 1].max()])


def test_the_plan_view_draws_the_planned_routes(run_dir: Path) -> None:
    from tpqp.report import plot_route, route_legs

    trajectory = dict(np.load(run_dir / "trajectory.npz", allow_pickle=False))
    trajectory["route_points"] = np.array([[6.0, 0.0, 1.0], [4.0, 4.0, 0.0], [0.0, 6.0, 1.0]])
    trajectory["route_waypoint"] = np.array([2, 2, 2])
    np.savez(run_dir / "trajectory.npz", **trajectory)
    run = load_run(run_dir)
    legs = route_legs(run)
    assert [w for w, _ in legs] == [2] and legs[0][1].shape == (3, 3)
    ax = plot_route(run).axes[0]
    route_lines = [line for line in ax.get_lines() if line.get_label().startswith("planned")]
    assert len(route_lines) == 1
    np.testing.assert_allclose(route_lines[0].get_xdata(), [0.0, 4.0, 6.0])  # east
    np.testing.assert_allclose(route_lines[0].get_ydata(), [6.0, 4.0, 0.0])  # north

    top = plot_top_view(run).axes[0]
    assert "planned routes" in top.get_title()
    assert any(line.get_label().startswith("planned") for line in top.get_lines())


def test_panel_helper_reads_the_run_titles_and_notes_missing_arrays(run_dir: Path) -> None:
    drawn: list[int] = []

    @panel("a test panel", needs=("clearance",))
    def plot_test(run: RunRecord, ax: Axes) -> None:
        drawn.append(run.steps)
        ax.plot(run.t, run.arrays["clearance"])

    figure = plot_test(run_dir)  # a folder is read; a figure of its own is made
    assert isinstance(figure, Figure)
    ax = figure.axes[0]
    assert ax.get_title() == "a test panel" and drawn == [load_run(run_dir).steps]
    assert len(ax.lines) == 1

    @panel("needs more", needs=("clearance", "no_such_array"))
    def plot_more(run: RunRecord, ax: Axes) -> None:
        raise AssertionError("not drawn without its arrays")

    target = Figure().add_subplot()
    assert plot_more(load_run(run_dir), ax=target) is target.get_figure()
    assert [t.get_text() for t in target.texts] == ["not in this run: no_such_array"]
