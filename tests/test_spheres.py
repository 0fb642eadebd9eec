"""Safety spheres: counts, modes, tightness, and the wrapping property by random sampling."""

from __future__ import annotations

from collections.abc import Sequence

import coal
import numpy as np
import pytest

from tpqp.errors import SphereModeError
from tpqp.robot import Robot
from tpqp.spheres import (
    GIRONA500_JAW_FRAME,
    SafetySphere,
    SphereDefinitionError,
    SphereSet,
)

N_CONFIGURATIONS = 200
POINTS_PER_SHAPE = 400


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


def random_points(geometry: coal.CollisionGeometry, rng: np.random.Generator) -> np.ndarray:
    """Random points in the solid and on its surface, plus its extreme points (local frame)."""
    n = POINTS_PER_SHAPE // 2
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide)
        inside = rng.uniform(-half, half, size=(n, 3))
        surface = rng.uniform(-half, half, size=(n, 3))
        axis = rng.integers(0, 3, size=n)
        surface[np.arange(n), axis] = half[axis] * rng.choice([-1.0, 1.0], size=n)
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half
        return np.vstack([inside, surface, corners])
    assert isinstance(geometry, coal.Cylinder)
    radius, half_length = geometry.radius, geometry.halfLength
    angle = rng.uniform(0, 2 * np.pi, size=2 * n + 64)
    rho = np.concatenate(
        [radius * np.sqrt(rng.uniform(size=n)), np.full(n, radius), np.full(64, radius)]
    )
    z = np.concatenate(
        [
            rng.uniform(-half_length, half_length, size=2 * n),
            np.repeat([-half_length, half_length], 32),
        ]
    )
    return np.column_stack([rho * np.cos(angle), rho * np.sin(angle), z])


def uncovered_depth(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """For each point: min over spheres of (distance to centre - radius); <= 0 means covered."""
    gaps = np.linalg.norm(points[:, None, :] - centers[None, :, :], axis=2) - radii[None, :]
    return gaps.min(axis=1)


def wrapped_points(robot: Robot, mode: int, seed: int) -> tuple[list, list]:
    """Per configuration: world points of the shapes the mode wraps, and of those it excludes."""
    rng = np.random.default_rng(seed)
    jaw_frame = robot.frame_id(GIRONA500_JAW_FRAME)
    objects = robot.collision_model.geometryObjects
    local = [random_points(obj.geometry, rng) for obj in objects]
    excluded = [mode == 2 and obj.parentFrame == jaw_frame for obj in objects]
    wrapped_sets, excluded_sets = [], []
    for _ in range(N_CONFIGURATIONS):
        state = robot.state(robot.random_configuration(rng))
        world = [
            points @ placement.rotation.T + placement.translation
            for points, (_, _, placement) in zip(local, state.collision_placements(), strict=True)
        ]
        wrapped = np.vstack([w for w, out in zip(world, excluded, strict=True) if not out])
        outside = [w for w, out in zip(world, excluded, strict=True) if out]
        wrapped_sets.append((state, wrapped))
        excluded_sets.append((state, np.vstack(outside) if outside else np.zeros((0, 3))))
    return wrapped_sets, excluded_sets


def test_sphere_counts(robot: Robot) -> None:
    for mode, (n_vehicle, n_arm) in {1: (2, 1), 2: (9, 2)}.items():
        spheres = robot.safety_spheres(mode)
        on_vehicle = sum(f == "base_link" for f in spheres.frames)
        assert (on_vehicle, len(spheres) - on_vehicle) == (n_vehicle, n_arm)
        assert spheres.mode == mode
        assert spheres.radii.shape == (len(spheres),)
        assert spheres.offsets.shape == (len(spheres), 3)
        assert [s.radius for s in spheres] == spheres.radii.tolist()
        assert robot.safety_spheres(mode) is spheres  # cached


@pytest.mark.parametrize("mode", [0, 3, -1, True, "1"])
def test_unknown_mode(robot: Robot, mode: object) -> None:
    with pytest.raises(SphereModeError, match="mode"):
        robot.safety_spheres(mode)  # type: ignore[arg-type]


def test_mode2_vehicle_much_tighter(robot: Robot) -> None:
    mode1 = robot.safety_spheres(1).subset_volume(["base_link"])
    mode2 = robot.safety_spheres(2).subset_volume(["base_link"])
    assert mode2 <= 0.6 * mode1
    # and each mode-2 sphere is smaller than each mode-1 vehicle sphere
    mode1_vehicle = robot.safety_spheres(1).radii[:2]
    assert robot.safety_spheres(1).frames[:2] == ("base_link", "base_link")
    assert robot.safety_spheres(2).radii.max() < mode1_vehicle.min()


@pytest.mark.parametrize("mode", [1, 2])
def test_spheres_wrap_the_geometry(robot: Robot, mode: int) -> None:
    spheres = robot.safety_spheres(mode)
    wrapped_sets, excluded_sets = wrapped_points(robot, mode, seed=100 + mode)
    worst = max(
        uncovered_depth(points, state.sphere_centers(spheres), spheres.radii).max()
        for state, points in wrapped_sets
    )
    assert worst <= 1e-12, f"mode {mode}: a point lies {worst * 1000:.2f} mm outside the spheres"
    # tight, and the check can fail: spheres 3 cm smaller leave points out
    assert worst > -0.03, f"mode {mode}: spheres are loose by {-worst * 1000:.1f} mm everywhere"
    assert (
        max(
            uncovered_depth(points, state.sphere_centers(spheres), spheres.radii - 0.03).max()
            for state, points in wrapped_sets[:20]
        )
        > 0.0
    )
    if mode == 2:  # only the jaw (beyond end_effector) is left out, and it really is out
        names = {
            obj.name
            for obj in robot.collision_model.geometryObjects
            if obj.parentFrame == robot.frame_id(GIRONA500_JAW_FRAME)
        }
        assert names == {"jaw_0", "jaw_1", "jaw_2"}
        outside = 0.0
        for state, points in excluded_sets:
            ee = state.frame_placement("end_effector")
            in_ee = (points - ee.translation) @ ee.rotation
            assert in_ee[:, 2].min() >= -1e-12  # all beyond the end_effector plane
            depth = uncovered_depth(points, state.sphere_centers(spheres), spheres.radii)
            outside = max(outside, depth.max())
        assert outside > 0.05  # fingertips poke out by several centimetres


def test_mode1_wraps_the_jaw_tip(robot: Robot) -> None:
    spheres = robot.safety_spheres(1)
    rng = np.random.default_rng(9)
    for _ in range(100):
        state = robot.state(robot.random_configuration(rng))
        tip = state.frame_position("tool")[None, :]
        assert uncovered_depth(tip, state.sphere_centers(spheres), spheres.radii)[0] < 0.0


def test_sphere_definition_errors() -> None:
    with pytest.raises(SphereDefinitionError, match="radius"):
        SafetySphere("a", "base_link", (0, 0, 0), -1.0)
    with pytest.raises(SphereDefinitionError, match="offset"):
        SafetySphere("a", "base_link", (0, np.nan, 0), 1.0)
    with pytest.raises(SphereDefinitionError, match="empty"):
        SphereSet(1, [])
    sphere = SafetySphere("a", "base_link", (0, 0, 0), 1.0)
    with pytest.raises(SphereDefinitionError, match="repeats"):
        SphereSet(1, [sphere, sphere])
    spheres = SphereSet(5, [sphere, SafetySphere("b", "tool", (0, 0, 1), 0.5)])
    assert spheres.volume == pytest.approx(4 / 3 * np.pi * (1 + 0.125))
    assert spheres.unique_frames == ("base_link", "tool")


@pytest.mark.parametrize("mode", [1, 2])
def test_sphere_set_is_a_sequence_of_spheres(robot: Robot, mode: int) -> None:
    spheres = robot.safety_spheres(mode)
    assert isinstance(spheres, Sequence)
    listed = list(spheres)
    assert len(listed) == len(spheres) == {1: 3, 2: 11}[mode]
    assert all(isinstance(sphere, SafetySphere) for sphere in listed)
    assert [sphere.name for sphere in listed] == list(spheres.names)
    assert spheres[0] is listed[0] and spheres[-1] is listed[-1]
    assert spheres[1:] == tuple(listed[1:])
    assert spheres[::-1][0].name == listed[-1].name
    assert listed[0] in spheres
    assert spheres.index(listed[-1]) == len(spheres) - 1
    assert [s.radius for s in reversed(spheres)] == spheres.radii[::-1].tolist()
    with pytest.raises(IndexError):
        spheres[len(spheres)]
