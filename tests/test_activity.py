"""Chatter measured and the two solvers side by side: tpqp.activity, the logged active rows,
``activation_toggles_per_s``, the obstacle rows' activation hysteresis, ``tpqp run --compare``
and ``tpqp compare``.

One short mission run (``trap``, recursive, with ``--compare``) through the command line is
shared by the tests that need a real run (module fixture).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_obstacle_task import RHO, BruteForceSphereQuery
from test_report import write_synthetic_run

from tpqp.activity import (
    KIND_JOINT_LIMIT,
    KIND_OBSTACLE,
    NO_ROW,
    active_counts,
    decode_keys,
    pad_keys,
    row_keys,
    toggles,
    toggles_per_s,
)
from tpqp.cli import main
from tpqp.compare import summary_table
from tpqp.errors import TaskError, TpqpError
from tpqp.mission import load_mission, mission_from_dict
from tpqp.report import compare_verdict, load_run, solver_difference
from tpqp.robot import Robot
from tpqp.simulation import default_robot, simulate
from tpqp.solvers import RecursiveSolver
from tpqp.spheres import SafetySphere, SphereSet
from tpqp.tasks import ObstacleAvoidance

# -- the keys and the toggle count ------------------------------------------------------------
A = row_keys(KIND_OBSTACLE, 1, 2, 40)[0]
B = row_keys(KIND_OBSTACLE, 1, 2, 41)[0]  # same sphere, the neighbouring cell: another row
C = row_keys(KIND_JOINT_LIMIT, 0, 5, 1)[0]


def test_keys_round_trip_and_reject_fields_out_of_range() -> None:
    keys = row_keys(KIND_OBSTACLE, 2, [0, 10, 65535], [0, 123456, 2**32 - 1])
    identity = decode_keys(keys)
    assert identity.kind.tolist() == [KIND_OBSTACLE] * 3
    assert identity.group.tolist() == [2] * 3
    assert identity.a.tolist() == [0, 10, 65535]
    assert identity.b.tolist() == [0, 123456, 2**32 - 1]
    assert np.all(keys >= 0) and len(set(keys.tolist())) == 3
    assert decode_keys([NO_ROW]).kind.tolist() == [-1]
    with pytest.raises(TpqpError, match="field a"):
        row_keys(KIND_OBSTACLE, 1, 70000, 0)
    with pytest.raises(TpqpError, match="field b"):
        row_keys(KIND_JOINT_LIMIT, 0, 1, -1)


def test_toggles_of_a_constructed_sequence_are_counted_exactly() -> None:
    # S0 = {}, S1 = {A}, S2 = {A, B}, S3 = {B}, S4 = {B} (B given twice), S5 = {}, S6 = {A, C},
    # S7 = {C}: 0, 1, 1, 1, 0, 1, 2, 1 toggles (appear or disappear: one each)
    per_step = [[], [A], [B, A], [B], [B, B], [], [C, A], [C]]
    keys = pad_keys(per_step)
    assert keys.shape == (8, 2) and keys[0].tolist() == [NO_ROW, NO_ROW]
    assert active_counts(keys).tolist() == [0, 1, 2, 1, 1, 0, 2, 1]
    assert toggles(keys).tolist() == [0, 1, 1, 1, 0, 1, 2, 1]
    assert toggles(keys, KIND_OBSTACLE).tolist() == [0, 1, 1, 1, 0, 1, 1, 1]
    assert toggles(keys, KIND_JOINT_LIMIT).tolist() == [0, 0, 0, 0, 0, 0, 1, 0]
    t = 0.1 * np.arange(8)
    assert toggles_per_s(keys, t) == pytest.approx(7 / 0.7, rel=1e-12)
    assert toggles_per_s(keys, t, KIND_JOINT_LIMIT) == pytest.approx(1 / 0.7, rel=1e-12)
    # a row that stays active, a permutation of the same set and nothing at all: no toggles
    assert toggles(pad_keys([[A, C], [C, A], [A, C]])).tolist() == [0, 0, 0]
    assert toggles(pad_keys([[], []])).tolist() == [0, 0]
    assert toggles_per_s(pad_keys([[A]]), [0.0]) == 0.0


def test_toggles_reject_bad_arrays() -> None:
    with pytest.raises(TpqpError, match="2-D integer"):
        toggles(np.zeros((3, 2)))
    with pytest.raises(TpqpError, match="3 steps"):
        toggles_per_s(pad_keys([[A], [A], []]), [0.0, 0.1])


# -- the hysteresis band of the obstacle rows ---------------------------------------------------
def test_hysteresis_moves_the_border_of_held_pairs_only() -> None:
    robot = Robot.girona500()
    state = robot.state(robot.neutral())
    spheres = SphereSet(1, [SafetySphere("hull", "base_link", (0.0, 0.0, 0.2), 0.7)])
    center = state.sphere_centers(spheres)[0]
    obstacles = [center + [1.0, 0.0, 0.0], center + [0.0, 1.1, 0.0]]
    query = BruteForceSphereQuery(obstacles, np.full(2, RHO), activation=1.0, max_per_sphere=2)
    plain = ObstacleAvoidance(spheres, query, gain=2.0).compile(state)
    task = ObstacleAvoidance(spheres, query, gain=2.0, hysteresis=0.15)
    np.testing.assert_array_equal(task.compile(state).lower, plain.lower)  # nothing held yet
    held_obstacle = int(query.query(center[None], spheres.radii).obstacle_index[1])
    task.hold(np.array([0]), np.array([held_obstacle]))
    held = task.compile(state)
    shift = held.lower - plain.lower
    expected = np.zeros(2)
    expected[1] = 2.0 * 0.15  # K h on the held pair's row
    np.testing.assert_allclose(shift, expected, atol=1e-15)
    task.hold(np.zeros(0, int), np.zeros(0, int))
    np.testing.assert_array_equal(task.compile(state).lower, plain.lower)
    with pytest.raises(TaskError, match="hysteresis"):
        ObstacleAvoidance(spheres, query, hysteresis=-0.1)


# -- one real run through the command line ----------------------------------------------------
@pytest.fixture(scope="module")
def trap_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("trap") / "run"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["run", "trap", "--compare", "--out", str(out), "--no-replay", "--quiet"])
    assert code == 0, stdout.getvalue()
    return out, stdout.getvalue()


@pytest.mark.slow
def test_logged_active_rows_are_the_solver_reports_by_identity(trap_run) -> None:
    run = load_run(trap_run[0])
    keys = run.arrays["active_row_keys"]
    identity = decode_keys(keys)
    valid = keys >= 0
    assert valid.any()
    names = run.level_names
    limits, obstacles = names.index("limits"), names.index("obstacles")
    level_active = run.arrays["level_active"]
    # the default recursion holds the velocity box as rows of "limits": every active row of
    # "obstacles" is an obstacle row; "limits" holds the joint-limit rows and the velocity
    # rows, which are not set-based and carry no identity
    assert run.summary["velocity_limits"] == "level"
    np.testing.assert_array_equal(
        np.count_nonzero(identity.kind == KIND_OBSTACLE, axis=1), level_active[:, obstacles]
    )
    joint_rows = np.count_nonzero(identity.kind == KIND_JOINT_LIMIT, axis=1)
    assert np.all(joint_rows <= level_active[:, limits])
    obstacle = valid & (identity.kind == KIND_OBSTACLE)
    assert set(identity.group[obstacle].tolist()) == {1}  # trap: inspection only
    assert identity.a[obstacle].max() < len(default_robot().safety_spheres(1).radii)
    assert identity.b[obstacle].max() < run.summary["obstacle_cells"]["1"]
    joint = valid & (identity.kind == KIND_JOINT_LIMIT)
    assert set(identity.b[joint].tolist()) <= {0, 1}
    assert set(identity.a[joint].tolist()) <= set(range(8))
    # the obstacle rows of the spheres flagged in sphere_active_1 and only those
    flagged = np.zeros_like(run.arrays["sphere_active_1"])
    steps, columns = np.nonzero(obstacle)
    flagged[steps, identity.a[steps, columns]] = True
    np.testing.assert_array_equal(flagged, run.arrays["sphere_active_1"])


@pytest.mark.slow
def test_summary_toggle_rate_is_the_recount_of_the_log(trap_run) -> None:
    run = load_run(trap_run[0])
    keys, t = run.arrays["active_row_keys"], run.t
    sets = [set(row[row >= 0].tolist()) for row in keys]
    recount = sum(len(now ^ before) for before, now in zip(sets, sets[1:], strict=False))
    assert recount > 0
    rate = run.summary["activation_toggles_per_s"]
    assert rate == pytest.approx(recount / (t[-1] - t[0]), rel=1e-12)
    assert rate == toggles_per_s(keys, t)
    assert "activation toggles" in trap_run[1]
    assert (trap_run[0] / "report.png").stat().st_size > 10_000


@pytest.mark.slow
def test_compare_gives_the_other_solver_the_runs_velocity_handling(trap_run) -> None:
    run = load_run(trap_run[0])
    limit = np.asarray(default_robot().velocity_limit)
    for name in ("dq", "dq_other"):
        assert np.all(np.abs(run.arrays[name]) <= limit * (1.0 + 1e-12)), name
    found = solver_difference(run)
    assert found.units == ("m/s",) * 3 + ("rad/s",) * 5
    difference = np.abs(run.arrays["dq"] - run.arrays["dq_other"])
    assert found.per_unit_max["m/s"] == difference[:, :3].max()
    assert found.per_unit_max["rad/s"] == difference[:, 3:].max()
    assert found.share_above == pytest.approx(np.mean(difference.max(axis=1) > 1e-6))
    verdict = compare_verdict(run)
    assert verdict in trap_run[1]  # printed by tpqp run --compare
    assert f"{100 * found.share_above:.1f}% of {run.steps} steps" in verdict
    assert (trap_run[0] / "compare.png").is_file()


def test_verdict_of_a_constructed_difference(tmp_path: Path) -> None:
    directory = write_synthetic_run(tmp_path / "run", steps=100, compare=True)
    with np.load(directory / "trajectory.npz") as archive:
        arrays = dict(archive)
    arrays["dq_other"] = arrays["dq"].copy()
    arrays["dq_other"][10, 1] += 3e-6  # m/s
    arrays["dq_other"][20:30, 6] -= 2e-3  # rad/s
    np.savez(directory / "trajectory.npz", **arrays)
    found = solver_difference(directory)
    assert found.per_unit_max["m/s"] == pytest.approx(3e-6)
    assert found.per_unit_max["rad/s"] == pytest.approx(2e-3)
    assert found.share_above == pytest.approx(11 / 100)
    assert "3.0e-06 m/s, 2.0e-03 rad/s; 11.0% of 100 steps" in compare_verdict(directory)


# -- tpqp compare ---------------------------------------------------------------------------
@pytest.mark.slow
def test_compare_command_puts_two_runs_side_by_side(
    trap_run, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = write_synthetic_run(tmp_path / "synthetic")
    image = tmp_path / "side_by_side.png"
    assert main(["compare", str(trap_run[0]), str(other), "--out", str(image)]) == 0
    printed = capsys.readouterr().out
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary_a = json.loads((trap_run[0] / "summary.json").read_text())
    table = summary_table(load_run(trap_run[0]), load_run(other))
    assert table in printed
    lines = {line.split("  ")[0].strip(): line for line in table.splitlines()}
    assert summary_a["solver"] in lines["solver"] and "hqp" in lines["solver"]
    assert f"{summary_a['activation_toggles_per_s']:.3f}" in lines["activation toggles [1/s]"]
    arrival = summary_a["waypoints"][0]["reached_at_s"]
    assert f"{arrival:.1f}" in lines["waypoint 0 goal [s]"]


@pytest.mark.parametrize("damage", ["no_dir", "no_summary", "bad_npz", "bad_summary", "bad_bt"])
def test_compare_command_rejects_bad_runs(
    damage: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = write_synthetic_run(tmp_path / "good", steps=50)
    bad = write_synthetic_run(tmp_path / "bad", steps=50)
    if damage == "no_dir":
        bad = tmp_path / "missing"
    elif damage == "no_summary":
        (bad / "summary.json").unlink()
    elif damage == "bad_npz":
        (bad / "trajectory.npz").write_bytes(b"PK\x03\x04 truncated")
    elif damage == "bad_summary":
        (bad / "summary.json").write_text("{not json")
    else:
        (bad / "scene.bt").write_bytes(b"# Octomap OcTree binary file\nnonsense")
    out = tmp_path / "out.png"
    assert main(["compare", str(good), str(bad), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("tpqp: error:") and str(bad) in error
    assert not out.exists()


def test_run_rejects_a_negative_hysteresis_band(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["run", "trap", "--activation-hysteresis", "-0.1", "--out", str(out)]) == 2
    assert "hysteresis must be finite and >= 0" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_on_bop_the_recursion_and_the_hqp_give_the_same_command() -> None:
    """With the same velocity handling (uniform scaling, as the paper's activation runs), the two
    commands on ``bop``'s inspection lap agree to round-off (about 3e-9) at every step; an
    unscaled HQP command against the recursion's scaled one would show the scaling, not the
    solvers. (On the approach past the north-west post the paper's rule holds the jaw at the
    post where the HQP slides along it, as on ``bop_corner``.)"""
    document = yaml.safe_load(Path(str(load_mission("bop").source)).read_text())
    names = [w["name"] for w in document["waypoints"]]
    document["waypoints"] = document["waypoints"][: names.index("panel_standoff")]
    lap = mission_from_dict(document)
    run = simulate(lap, solver=RecursiveSolver(activation="paper"), compare="hqp")
    difference = np.abs(run.arrays["dq"] - run.arrays["dq_other"])
    assert run.summary["all_reached"]
    assert difference.max() < 1e-7
    assert not np.any(difference > 1e-6)
