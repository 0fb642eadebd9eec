"""Sphere fitting for any URDF (tpqp.sphere_fitting, ``tpqp spheres fit``).

The guarantee is checked by independent random sampling: points drawn in and on every collision
body (boxes, cylinders, spheres and a mesh), at configurations drawn within the joint limits,
all lie inside the mode's spheres; the exempt jaw is left out in mode 2 only. The bundled
GIRONA 500 sets are reproduced exactly (slow: the fit at the bundled resolution takes minutes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from robot_factory import random_points, uncovered_depth, write_torpedo

from tpqp.cli import main
from tpqp.errors import SphereFileError, SphereFitError
from tpqp.resources import bluerov2_urdf, girona500_urdf
from tpqp.robot import Robot
from tpqp.sphere_fitting import FitSettings, fit_robot_spheres, fit_spheres, parse_plan
from tpqp.spheres import GIRONA500_SPHERES, SphereFile, read_sphere_file, sphere_file_text

COARSE = FitSettings(
    vehicle_spacing=0.02, arm_spacing=0.01, joint_step=0.02, kmeans_seeds=1, refine_rounds=4
)


@pytest.fixture(scope="module")
def torpedo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The test's own vehicle and its fitted sphere file (fitted once for the module)."""
    folder = tmp_path_factory.mktemp("torpedo")
    urdf = write_torpedo(folder)
    fit = fit_spheres(urdf, {1: (2, 1), 2: (4, 3)}, exempt=["gripper"], settings=COARSE)
    out = folder / "torpedo5.spheres.yaml"
    out.write_text(sphere_file_text(fit.sphere_file()), encoding="utf-8")
    return urdf, out


def worst_depth(
    robot: Robot, mode: int, seed: int, configurations: int = 150
) -> tuple[float, float]:
    """(worst depth of a wrapped point outside the spheres, worst of an exempt point) [m]."""
    spheres = robot.safety_spheres(mode)
    exempt = {robot.frame_id(f) for f in robot.exempt_frames} if mode == 2 else set()
    rng = np.random.default_rng(seed)
    objects = robot.collision_model.geometryObjects
    local = [random_points(obj.geometry, rng) for obj in objects]
    worst, worst_exempt = -np.inf, -np.inf
    for _ in range(configurations):
        state = robot.state(robot.random_configuration(rng))
        centers = state.sphere_centers(spheres)
        for obj, points, (_, _, placement) in zip(
            objects, local, state.collision_placements(), strict=True
        ):
            world = points @ placement.rotation.T + placement.translation
            depth = float(uncovered_depth(world, centers, spheres.radii).max())
            if obj.parentFrame in exempt:
                worst_exempt = max(worst_exempt, depth)
            else:
                worst = max(worst, depth)
    return worst, worst_exempt


@pytest.mark.parametrize("mode", [1, 2])
def test_fitted_spheres_wrap_every_body_of_a_new_vehicle(
    torpedo: tuple[Path, Path], mode: int
) -> None:
    urdf, sphere_file = torpedo
    robot = Robot.from_urdf(urdf, base="planar4", spheres=read_sphere_file(sphere_file))
    spheres = robot.safety_spheres(mode)
    assert len(spheres) == {1: 3, 2: 7}[mode]
    assert spheres.frames[:2] == ("hull", "hull")
    worst, worst_exempt = worst_depth(robot, mode, seed=10 + mode)
    assert worst <= 1e-12, f"mode {mode}: a point lies {worst * 1000:.2f} mm outside"
    assert worst > -0.06, f"mode {mode}: loose by {-worst * 1000:.1f} mm everywhere"
    if mode == 2:
        assert robot.exempt_frames == ("gripper",)
        assert worst_exempt > 0.0  # the gripper really is left out


def test_the_check_can_fail(torpedo: tuple[Path, Path]) -> None:
    """Spheres 5 cm smaller leave points outside: the sampling check sees a bad fit."""
    urdf, sphere_file = torpedo
    content = read_sphere_file(sphere_file)
    shrunk = {
        mode: tuple(type(s)(s.name, s.frame, s.offset, max(s.radius - 0.05, 1e-3)) for s in spheres)
        for mode, spheres in content.sets.items()
    }
    robot = Robot.from_urdf(urdf, spheres=type(content)(content.robot, shrunk, content.exempt))
    assert worst_depth(robot, 1, seed=3, configurations=20)[0] > 0.0


@pytest.mark.refit
def test_fitting_the_girona500_reproduces_the_bundled_sets() -> None:
    """The full-precision fit of the GIRONA 500 (over 20 minutes on 2 cores): deselected by
    default, run with `make refit-check` after a change to tpqp.sphere_fitting."""
    fit = fit_spheres(girona500_urdf(), exempt=["jaw"])
    for mode, spheres in GIRONA500_SPHERES.items():
        fitted = fit.sphere_file().sets[mode]
        assert [(s.name, s.frame) for s in fitted] == [(s.name, s.frame) for s in spheres]
        np.testing.assert_array_equal([s.radius for s in fitted], [s.radius for s in spheres])
        np.testing.assert_array_equal(
            np.round([s.offset for s in fitted], 3) + 0.0, [s.offset for s in spheres]
        )


@pytest.mark.parametrize("text", ["9", "9+", "a+b", "0+2", "2+0", "9+2+1", ""])
def test_bad_plans(text: str) -> None:
    with pytest.raises(SphereFitError, match="--mode2"):
        parse_plan(text, "--mode2")


def test_fit_errors_name_the_problem(torpedo: tuple[Path, Path]) -> None:
    urdf, _ = torpedo
    robot = Robot.from_urdf(urdf, base="fixed")
    with pytest.raises(SphereFitError, match="'claw' is not in robot 'torpedo5'.*gripper"):
        fit_robot_spheres(robot, exempt=["claw"], settings=COARSE)
    with pytest.raises(SphereFitError, match="must ride on the last arm joint 'roll'"):
        fit_robot_spheres(robot, exempt=["l2"], settings=COARSE)
    with pytest.raises(SphereFitError, match="6 arm spheres need 7 arm joints.*has 5"):
        fit_robot_spheres(robot, {1: (2, 6)}, settings=COARSE)
    with pytest.raises(SphereFitError, match="base='fixed'"):
        fit_robot_spheres(Robot.from_urdf(urdf, base="planar4"), settings=COARSE)
    with pytest.raises(SphereFitError, match="vehicle_spacing"):
        FitSettings(vehicle_spacing=0.0)


def test_sphere_file_of_another_robot_is_refused(tmp_path: Path) -> None:
    girona_file = tmp_path / "girona.spheres.yaml"
    content = SphereFile("girona500_arm", dict(GIRONA500_SPHERES), ("jaw",))
    girona_file.write_text(sphere_file_text(content), encoding="utf-8")
    with pytest.raises(SphereFileError, match="frames \\['link2', 'link3'\\].*bluerov2_alpha5"):
        Robot.from_urdf(bluerov2_urdf(), spheres=read_sphere_file(girona_file))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("robot: x\nmodes: {1: []}\n", "modes.1 must be a non-empty list"),
        (
            "robot: x\nmodes: {one: [{name: a, frame: b, offset: [0, 0, 0], radius: 1}]}\n",
            "positive integer",
        ),
        (
            "robot: x\nmodes: {1: [{name: a, frame: b, offset: [0, 0], radius: 1}]}\n",
            "modes.1\\[0\\].offset",
        ),
        (
            "robot: x\nmodes: {1: [{name: a, frame: b, offset: [0, 0, 0], radius: -1}]}\n",
            "positive radius",
        ),
        ("robot: x\nmodes: {1: [{name: a, frame: b, offset: [0, 0, 0]}]}\n", "exactly"),
        ("robot: x\nmode: {}\n", "unknown keys \\['mode'\\]"),
        ("[1, 2]\n", "must be a mapping"),
        ("robot: [\n", "cannot be read as YAML"),
    ],
)
def test_bad_sphere_files(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SphereFileError, match=message):
        read_sphere_file(path)
    with pytest.raises(SphereFileError, match="not found"):
        read_sphere_file(tmp_path / "missing.yaml")


def test_cli_fit_writes_a_file_the_robot_reads(
    torpedo: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, _ = torpedo
    out = tmp_path / "fit" / "torpedo.yaml"
    code = main(
        [
            "spheres", "fit", str(urdf), "--mode1", "1+1", "--mode2", "3+2", "--exempt", "gripper",
            "--vehicle-spacing", "0.03", "--arm-spacing", "0.015", "--joint-step", "0.03",
            "--out", str(out),
        ]
    )  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 0
    assert "margin" in printed and "vehicle volume ratio mode 2 / mode 1" in printed
    content = read_sphere_file(out)
    assert [len(content.sets[m]) for m in (1, 2)] == [2, 5]
    assert content.exempt == ("gripper",)
    robot = Robot.from_urdf(urdf, spheres=content)
    assert robot.safety_spheres(2).names[-2:] == ("arm_upper", "arm_wrist")


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--mode1", "2"], "--mode1 must read V\\+A"),
        (["--exempt", "claw"], "exempt frame 'claw'"),
        (["--mode2", "3+9"], "9 arm spheres"),
    ],
)
def test_cli_fit_bad_input_exit_2(
    torpedo: tuple[Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    message: str,
) -> None:
    urdf, _ = torpedo
    code = main(["spheres", "fit", str(urdf), "--out", str(tmp_path / "x.yaml"), *extra])
    assert code == 2
    assert pytest.importorskip("re").search(message, capsys.readouterr().err)
    assert not (tmp_path / "x.yaml").exists()


def test_cli_fit_missing_urdf_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["spheres", "fit", str(tmp_path / "none.urdf"), "--out", str(tmp_path / "x.yaml")])
    assert code == 2
    assert "URDF file not found" in capsys.readouterr().err


@pytest.mark.parametrize("mode", [1, 2])
def test_bundled_bluerov2_spheres_wrap_its_bodies(mode: int) -> None:
    robot = Robot.bluerov2()
    assert robot.exempt_frames == ("jaw",)
    worst, worst_exempt = worst_depth(robot, mode, seed=20 + mode)
    assert worst <= 1e-12, f"mode {mode}: a point lies {worst * 1000:.2f} mm outside"
    assert worst > -0.03
    if mode == 2:
        assert worst_exempt > 0.0


def test_bluerov2_sphere_file_is_the_fit_of_its_urdf() -> None:
    """The bundled file records its fit: the mode-2 vehicle is tighter than mode 1's."""
    content = read_sphere_file(bluerov2_urdf().with_suffix(".spheres.yaml"))
    assert content.robot == "bluerov2_alpha5"
    ratio = content.fit["vehicle_volume_ratio_mode2_over_mode1"]
    assert 0.0 < ratio < 0.8
    assert [len(content.sets[m]) for m in (1, 2)] == [3, 11]
