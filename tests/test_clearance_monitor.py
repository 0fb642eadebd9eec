"""The clearance monitor logs the same values as before its kernels, to the bit.

The clearance judges a run (its minimum, its collisions), so a faster monitor must not move a
single logged value: the reference is the pure-numpy judge of ``tests/clearance_reference.py``
(one geometry at a time, ``pin.SE3`` placements), run on the same states. The kernels of
:mod:`tpqp.clearance_kernels` also agree with their plain-Python run (``NUMBA_DISABLE_JIT=1``,
a subprocess).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from clearance_reference import ReferenceMonitor, ReferenceQuery, placement_displacement

from tpqp.clearance_kernels import cell_signed_distances, displacement_bound
from tpqp.errors import ObstacleError
from tpqp.map_clearance import PlacedGeometries, geometry_table
from tpqp.obstacles import ClearanceQuery, clearance
from tpqp.obstacles import placement_displacement as new_placement_displacement
from tpqp.robot import Robot
from tpqp.scenes import get_scene
from tpqp.scenes.bop import bop_layout
from tpqp.simulation.clearance_monitor import ClearanceMonitor
from tpqp.simulation.run import intended_contact, load_mission, simulate

ROOT = Path(__file__).resolve().parents[1]


def random_walk(robot: Robot, start: np.ndarray, steps: int, seed: int) -> list[np.ndarray]:
    """A slow random walk of the vehicle and the arm (a few cm and degrees per step)."""
    rng = np.random.default_rng(seed)
    q = np.array(start, dtype=float)
    lower, upper = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    velocity = np.zeros_like(q)
    walk = []
    for _ in range(steps):
        velocity = 0.9 * velocity + 0.1 * rng.normal(scale=[0.3, 0.3, 0.2, 0.3, 1, 1, 1, 1])
        q = np.clip(q + 0.1 * velocity, lower + 1e-3, upper - 1e-3)
        walk.append(q.copy())
    return walk


def monitor_pair(scene_name: str = "bop") -> tuple[ClearanceMonitor, ReferenceMonitor]:
    scene = get_scene(scene_name)
    contact = intended_contact(load_mission(scene_name), scene)
    return ClearanceMonitor(scene.octree, contact), ReferenceMonitor(scene.octree, contact)


@pytest.mark.parametrize(("seed", "standoff"), [(0, 1.3), (1, 1.3), (2, 2.5)])
def test_monitor_logs_the_reference_values_on_a_walk_by_the_panel(
    seed: int, standoff: float
) -> None:
    robot = Robot.girona500()
    start = np.array(load_mission("bop").start, dtype=float)  # facing the panel (yaw -pi)
    start[:3] = bop_layout().handle_tip("valve2") + np.array([standoff, 0.0, 0.0])
    monitor, reference = monitor_pair()
    exact_steps = 0
    for q in random_walk(robot, start, 250, seed):
        state = robot.state(q)
        value, exact = monitor.measure(state)
        expected = reference.measure(robot.state(q))
        assert (value, exact) == expected
        exact_steps += exact
    assert monitor.smallest == reference.smallest
    # near the panel (in contact: negative values too) every step is exact; a metre farther,
    # the motion bound and the nearest-cell bound stand in for many queries
    assert exact_steps == 250 if standoff < 1.5 else 0 < exact_steps < 200


def placed_primitives(rng: np.random.Generator, center: np.ndarray) -> list[tuple]:
    """A sphere, a box, a cylinder, a capsule and a convex mesh, placed at random near
    ``center``."""
    vertices = rng.uniform(-0.08, 0.08, size=(12, 3))
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(4, 12)
    for a, b, c in ((0, 1, 2), (0, 2, 3), (1, 2, 3), (0, 1, 3)):
        mesh.addTriangle(vertices[a], vertices[b], vertices[c])
    mesh.endModel()
    shapes = [
        coal.Sphere(0.1), coal.Box(0.2, 0.1, 0.3), coal.Cylinder(0.05, 0.4),
        coal.Capsule(0.04, 0.3), mesh,
    ]  # fmt: skip
    placements = []
    for index, shape in enumerate(shapes):
        rotation = pin.Quaternion(rng.normal(size=4) / 2.0).normalized().matrix()
        translation = center + rng.uniform(-0.6, 0.6, size=3)
        placements.append((f"g{index}", shape, pin.SE3(rotation, translation)))
    return placements


@pytest.mark.parametrize("seed", range(6))
def test_query_equals_the_reference_for_every_kind_of_geometry(seed: int) -> None:
    scene = get_scene("bop")
    contact = intended_contact(load_mission("bop"), scene)
    rng = np.random.default_rng(seed)
    center = np.asarray(scene.octree.full_resolution_centers).mean(axis=0)
    query, reference = ClearanceQuery(scene.octree), ReferenceQuery(scene.octree)
    for _ in range(5):
        placements = placed_primitives(rng, center + rng.uniform(-1.0, 1.0, size=3))
        for reach in (0.3, 2.0):  # 2 m: the k-NN tightening of a loose cap as well
            for exclude in ((), contact):
                got = query.query(placements, reach, exclude)
                expected = reference.query(placements, reach, exclude)
                assert got.distance == expected.distance
                assert got.lower_bound == expected.lower_bound
                assert got.in_range == expected.in_range and got.geometry == expected.geometry
                np.testing.assert_array_equal(got.point_on_geometry, expected.point_on_geometry)


def test_displacement_equals_the_reference_and_checks_its_lists() -> None:
    rng = np.random.default_rng(3)
    before = placed_primitives(rng, np.zeros(3))
    after = placed_primitives(np.random.default_rng(4), np.zeros(3))
    after = [(name, shape, moved[2]) for (name, shape, _), moved in zip(before, after, strict=True)]
    assert new_placement_displacement(after, before) == placement_displacement(after, before)
    with pytest.raises(ObstacleError, match="placements vs"):
        new_placement_displacement(after[:2], before)
    renamed = [("other", *after[0][1:]), *after[1:]]
    with pytest.raises(ObstacleError, match="geometry 'other'"):
        new_placement_displacement(renamed, before)


def test_geometry_table_is_built_once_per_set_of_geometries() -> None:
    robot = Robot.girona500()
    geometries = [geometry for _, geometry in robot.collision_objects]
    assert geometry_table(geometries) is geometry_table(list(geometries))
    table = geometry_table(geometries)
    assert table.kinds.shape == (len(geometries),) and not table.offset.any()


def test_placement_arrays_are_the_placements() -> None:
    robot = Robot.girona500()
    state = robot.state(np.array(load_mission("bop").start, dtype=float))
    rotations, translations = state.collision_placement_arrays()
    for index, (_, _, placement) in enumerate(state.collision_placements()):
        np.testing.assert_array_equal(rotations[index], placement.rotation)
        np.testing.assert_array_equal(translations[index], placement.translation)
    names, geometries = zip(*robot.collision_objects, strict=True)
    arrays = PlacedGeometries(names, geometries, rotations, translations)
    octree = get_scene("bop").octree
    for reach in (0.5, 3.0):
        from_arrays = clearance(octree, arrays, reach)
        from_se3 = clearance(octree, state.collision_placements(), reach)
        assert from_arrays.distance == from_se3.distance
        assert from_arrays.lower_bound == from_se3.lower_bound
        assert from_arrays.geometry == from_se3.geometry


_KERNEL_SCRIPT = """
import json, numpy as np
from tpqp.clearance_kernels import cell_signed_distances, displacement_bound
from tpqp.jit import JIT_DISABLED
rng = np.random.default_rng(0)
out = {"jit_disabled": JIT_DISABLED, "distances": [], "displacement": []}
cells = rng.uniform(-0.5, 0.5, size=(200, 3))
for kind in (0, 1, 2, 3, -1):
    rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    translation = rng.normal(size=3) * 0.1
    parameters = rng.uniform(0.05, 0.3, size=3)
    out["distances"].append(
        cell_signed_distances(cells, rotation, translation, kind, parameters).tolist()
    )
for _ in range(5):
    rotations = np.array([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(6)])
    before = np.array([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(6)])
    out["displacement"].append(displacement_bound(
        rotations, rng.normal(size=(6, 3)), before, rng.normal(size=(6, 3)),
        rng.normal(size=(6, 3)) * 0.1, rng.uniform(0.1, 0.5, size=6)))
print(json.dumps(out))
"""


def _kernel_figures(disable_jit: bool) -> dict:
    environment = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    environment["NUMBA_DISABLE_JIT"] = "1" if disable_jit else "0"
    completed = subprocess.run(
        [sys.executable, "-c", _KERNEL_SCRIPT],
        capture_output=True,
        text=True,
        env=environment,
        timeout=300,
        check=True,
    )
    return json.loads(completed.stdout)


def test_kernels_agree_with_their_plain_python_run() -> None:
    compiled, plain = _kernel_figures(False), _kernel_figures(True)
    assert not compiled["jit_disabled"] and plain["jit_disabled"]
    for got, expected in zip(compiled["distances"][:4], plain["distances"][:4], strict=True):
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert all(np.isnan(compiled["distances"][4])) and all(np.isnan(plain["distances"][4]))
    np.testing.assert_allclose(compiled["displacement"], plain["displacement"], rtol=0, atol=1e-12)


def test_kernels_measure_a_sphere_and_a_robot_held_still() -> None:
    """A point's distance to a sphere is its norm less the radius; no motion bounds no motion."""
    rng = np.random.default_rng(1)
    cells = rng.uniform(-0.5, 0.5, size=(50, 3))
    sphere = cell_signed_distances(cells, np.eye(3), np.zeros(3), 0, np.array([0.1, 0.0, 0.0]))
    np.testing.assert_allclose(sphere, np.linalg.norm(cells, axis=1) - 0.1, rtol=0, atol=1e-15)
    still = displacement_bound(
        np.tile(np.eye(3), (2, 1, 1)), np.ones((2, 3)), np.tile(np.eye(3), (2, 1, 1)),
        np.ones((2, 3)), np.zeros((2, 3)), np.ones(2),
    )  # fmt: skip
    assert still == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["recursive", "hqp"])
def test_bop_run_logs_the_reference_clearance_on_every_step(solver: str) -> None:
    run = simulate("bop", solver=solver)
    robot = Robot.girona500()
    _, reference = monitor_pair()
    logged = [reference.measure(robot.state(q)) for q in np.asarray(run.arrays["q"])]
    np.testing.assert_array_equal(run.arrays["clearance"], [value for value, _ in logged])
    np.testing.assert_array_equal(run.arrays["clearance_exact"], [exact for _, exact in logged])
    assert run.summary["min_clearance_m"] == min(value for value, _ in logged)
    assert run.summary["collisions"] == 0
    assert run.summary["min_clearance_m"] == pytest.approx(
        {"recursive": 0.010, "hqp": 0.006}[solver], abs=6e-4
    )


_WALK_SCRIPT = """
import json, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_clearance_monitor import monitor_pair, panel_walk
monitor, _ = monitor_pair()
print(json.dumps([monitor.measure(state) for state in panel_walk(80)]))
"""


def panel_walk(steps: int) -> list:
    """States of a slow walk 1.3 m in front of the valve-2 handle (in and out of contact)."""
    robot = Robot.girona500()
    start = np.array(load_mission("bop").start, dtype=float)
    start[:3] = bop_layout().handle_tip("valve2") + np.array([1.3, 0.0, 0.0])
    return [robot.state(q) for q in random_walk(robot, start, steps, 5)]


def _walk_values(disable_jit: bool) -> list:
    environment = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    environment["NUMBA_DISABLE_JIT"] = "1" if disable_jit else "0"
    completed = subprocess.run(
        [sys.executable, "-c", _WALK_SCRIPT.format(tests=str(ROOT / "tests"))],
        capture_output=True,
        text=True,
        env=environment,
        timeout=600,
        check=True,
    )
    values: list = json.loads(completed.stdout.strip().splitlines()[-1])
    return values


def test_monitor_logs_the_same_values_with_its_kernels_run_as_plain_python() -> None:
    """Both walks run in a fresh process: Coal's signed distances depend on what the process
    measured before (one penetrating sphere-box distance beforehand moves the walk's first
    value, an EPA depth, from -0.04548807341257661 to ...668), so the walk in a test worker
    after other tests is no reference."""
    assert _walk_values(disable_jit=True) == _walk_values(disable_jit=False)
