"""The obstacle task's one-call compile against the three calls it fuses.

:meth:`ObstacleAvoidance.compile` runs the sphere kinematics, the proximity query and the rows
in one kernel (:func:`tpqp.tasks.obstacle_kernels.obstacle_step`) when its parts allow it. These
tests hold it to the general path (:meth:`RobotState.sphere_kinematics`, then
:meth:`ProximityQuery.query`, then the rows) bit for bit, levels and records, in both measures,
both obstacle kinds, with and without held pairs, and the kernels to their plain-Python source
(what ``NUMBA_DISABLE_JIT=1`` runs).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from tpqp.errors import ObstacleError
from tpqp.jit import JIT_DISABLED
from tpqp.levels import MAX_MAGNITUDE, Level
from tpqp.obstacles import ObstacleSet, ProximityQuery
from tpqp.robot import _LWA, Robot, RobotState
from tpqp.sphere_kernels import frame_jacobians
from tpqp.spheres import SphereSet
from tpqp.tasks.obstacle_avoidance import ObstacleAvoidance
from tpqp.tasks.obstacle_kernels import held_pairs, obstacle_step


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


def _python(kernel: Any) -> Any:
    return kernel if JIT_DISABLED else kernel.py_func


def same_arrays(array: np.ndarray, reference: np.ndarray) -> None:
    assert array.dtype == reference.dtype
    assert array.shape == reference.shape
    assert array.tobytes() == reference.tobytes()


def same_level(level: Level, expected: Level) -> None:
    assert level.name == expected.name
    for array, reference in (
        (level.A, expected.A),
        (level.lower, expected.lower),
        (level.upper, expected.upper),
        (level.equality_mask, expected.equality_mask),
    ):
        same_arrays(array, reference)
        assert not array.flags.writeable


class GeneralState:
    """The state without its frame data: the task takes the general path."""

    def __init__(self, state: RobotState) -> None:
        self._state = state

    def __getattr__(self, name: str) -> Any:
        if name == "sphere_frame_data":
            raise AttributeError(name)
        return getattr(self._state, name)


def scene(state: RobotState, spheres: SphereSet, kind: str, seed: int) -> ProximityQuery:
    """A grid of cells beside each sphere, some of them inside it."""
    rng = np.random.default_rng(seed)
    centers = state.sphere_centers(spheres)
    grid = np.array([[dx, dy, 0.0] for dx in (-0.1, 0.0, 0.1) for dy in (-0.1, 0.0, 0.1)])
    near = centers + rng.normal(size=centers.shape) * (spheres.radii[:, None] * 0.8)
    cells = (near[:, None, :] + grid[None]).reshape(-1, 3)
    return ProximityQuery(ObstacleSet(cells, 0.1, kind), activation_distance=0.4, max_per_sphere=6)


@pytest.mark.parametrize("mode", [1, 2])
@pytest.mark.parametrize("kind", ["spheres", "boxes"])
@pytest.mark.parametrize("measure", ["center", "signed"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_call_compile_is_the_general_one(
    robot: Robot, mode: int, kind: str, measure: str, seed: int
) -> None:
    spheres = robot.safety_spheres(mode)
    state = robot.state(robot.random_configuration(np.random.default_rng(40 + seed)))
    query = scene(state, spheres, kind, seed)
    fused = ObstacleAvoidance(spheres, query, gain=1.5, measure=measure, hysteresis=0.02)  # type: ignore[arg-type]
    general = ObstacleAvoidance(spheres, query, gain=1.5, measure=measure, hysteresis=0.02)  # type: ignore[arg-type]
    for held in (False, True):
        level = fused.compile(state)
        expected = general.compile(GeneralState(state))  # type: ignore[arg-type]
        assert level.m > 0
        same_level(level, expected)
        record, reference = fused.last_rows, general.last_rows
        assert record is not None and reference is not None
        same_arrays(record.value, reference.value)
        same_arrays(record.border, reference.border)
        for field in reference.pairs._fields:  # type: ignore[attr-defined]
            same_arrays(getattr(record.pairs, field), getattr(reference.pairs, field))
        if not held:
            pairs = reference.pairs
            fused.hold(pairs.sphere_index[::2], pairs.obstacle_index[::2])
            general.hold(pairs.sphere_index[::2], pairs.obstacle_index[::2])
    # the held pairs changed the bounds of every other row
    assert np.count_nonzero(
        level.lower != ObstacleAvoidance(spheres, query, 1.5, measure).compile(state).lower
    )  # type: ignore[arg-type]


def test_no_pairs_and_no_obstacles(robot: Robot) -> None:
    spheres = robot.safety_spheres(1)
    state = robot.state(robot.neutral())
    far = ProximityQuery(ObstacleSet(np.array([[50.0, 50.0, 50.0]]), 0.1, "spheres"))
    empty = ProximityQuery(ObstacleSet(np.zeros((0, 3)), 0.1, "spheres"))
    for query in (far, empty):
        task = ObstacleAvoidance(spheres, query)  # type: ignore[arg-type]
        general = ObstacleAvoidance(spheres, query)  # type: ignore[arg-type]
        level = task.compile(state)
        assert level is general.compile(GeneralState(state))  # type: ignore[arg-type]
        assert level.m == 0
        assert task.last_rows is not None and general.last_rows is not None
        assert task.last_rows.pairs is general.last_rows.pairs
        same_arrays(task.last_rows.value, general.last_rows.value)
        same_arrays(task.last_rows.border, general.last_rows.border)


class NanState:
    """A state whose frames are not finite (what a broken model would give)."""

    def __init__(self, state: RobotState) -> None:
        self._state = state

    def sphere_frame_data(self, spheres: SphereSet) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        homogeneous, jacobians, support = self._state.sphere_frame_data(spheres)
        homogeneous[0, 0, 3] = np.nan
        return homogeneous, jacobians, support

    def sphere_kinematics(self, spheres: SphereSet) -> tuple[np.ndarray, np.ndarray]:
        centers, jacobians = self._state.sphere_kinematics(spheres)
        centers[0, 0] = np.nan
        return centers, jacobians

    def __getattr__(self, name: str) -> Any:
        return getattr(self._state, name)


def test_a_nan_centre_is_named(robot: Robot) -> None:
    spheres = robot.safety_spheres(1)
    state = robot.state(robot.neutral())
    task = ObstacleAvoidance(spheres, scene(state, spheres, "spheres", 0))  # type: ignore[arg-type]
    with pytest.raises(ObstacleError, match="NaN or inf"):
        task.compile(NanState(state))  # type: ignore[arg-type]


@pytest.mark.parametrize("mode", [1, 2])
@pytest.mark.parametrize("kind", ["spheres", "boxes"])
def test_obstacle_step_kernel_matches_its_python_source(robot: Robot, mode: int, kind: str) -> None:
    spheres = robot.safety_spheres(mode)
    state = robot.state(robot.random_configuration(np.random.default_rng(7)))
    query = scene(state, spheres, kind, 3)
    arguments = query.scan_arguments()
    assert arguments is not None
    homogeneous, joint_jacobians, support = state.sphere_frame_data(spheres)
    held = np.array([(0 << 32) | 1, (1 << 32) | 5], dtype=np.int64)
    for signed in (False, True):
        call = (
            homogeneous,
            joint_jacobians,
            support,
            np.ascontiguousarray(spheres.frame_index, dtype=np.int64),
            spheres.offsets,
            spheres.radii,
            *arguments,
            signed,
            held,
            0.05,
            1.5,
            MAX_MAGNITUDE,
        )
        compiled = obstacle_step(*call)
        plain = _python(obstacle_step)(*call)
        assert len(compiled) == len(plain)
        for ours, reference in zip(compiled, plain, strict=True):
            if isinstance(reference, np.ndarray):
                assert ours.shape == reference.shape
                np.testing.assert_allclose(ours, reference, rtol=0.0, atol=1e-9)
            else:
                assert ours == reference


def test_held_pairs_is_isin() -> None:
    rng = np.random.default_rng(0)
    sphere_index = rng.integers(0, 11, 40).astype(np.int64)
    obstacle_index = rng.integers(0, 3000, 40).astype(np.int64)
    keys = (sphere_index << 32) | obstacle_index
    held = np.unique(np.concatenate([keys[::3], [(20 << 32) | 4]]))
    expected = np.isin(keys, held)
    for kernel in (held_pairs, _python(held_pairs)):
        same_arrays(kernel(sphere_index, obstacle_index, held), expected)
    assert not held_pairs(sphere_index, obstacle_index, np.zeros(0, dtype=np.int64)).any()


@pytest.mark.parametrize("name", ["girona500", "bluerov2", "fixed"])
def test_frame_jacobians_are_pinocchios_byte_for_byte(name: str) -> None:
    """The frames' LOCAL_WORLD_ALIGNED Jacobians from data.J equal getFrameJacobian's bytes
    (signed zeros included), for every frame of both robots and of a fixed-base arm, compiled
    and plain Python."""
    if name == "girona500":
        robot = Robot.girona500()
    elif name == "bluerov2":
        robot = Robot.bluerov2()
    else:
        robot = Robot.from_urdf(Robot.girona500().urdf_path, base="fixed")
    model = robot.model
    ids = tuple(range(len(model.frames)))
    rng = np.random.default_rng(11)
    for _ in range(20):
        state = robot.state(robot.random_configuration(rng))
        data = state._data
        homogeneous = np.array([data.oMf[i].homogeneous for i in ids])
        joint_jacobians = np.array(data.J)
        support = robot._frame_support(ids)
        expected = np.array([pin.getFrameJacobian(model, data, i, _LWA) for i in ids])
        for kernel in (frame_jacobians, _python(frame_jacobians)):
            assert kernel(homogeneous, joint_jacobians, support).tobytes() == expected.tobytes()


def test_sphere_frame_data_is_fresh(robot: Robot) -> None:
    spheres = robot.safety_spheres(2)
    state = robot.state(robot.neutral())
    homogeneous, joint_jacobians, support = state.sphere_frame_data(spheres)
    assert homogeneous.flags.owndata and joint_jacobians.flags.owndata
    assert homogeneous.shape == (len(spheres.unique_frames), 4, 4)
    assert support.shape == (len(spheres.unique_frames), robot.nv)
    assert not support.flags.writeable
