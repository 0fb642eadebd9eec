"""Obstacle-avoidance task (eqs. 6-12): Jacobian by finite differences, sign, rows per pair."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
import pytest
from conftest import finite_difference

from tpqp.errors import TaskError
from tpqp.robot import Robot, RobotState
from tpqp.spheres import SafetySphere, SphereSet
from tpqp.tasks.obstacle_avoidance import ObstacleAvoidance

STEP = 1e-6
FD_TOLERANCE = 1e-6
RHO = 0.06  # tolerance-sphere radius of the test obstacles [m]


class Pairs(NamedTuple):
    sphere_index: np.ndarray
    obstacle_index: np.ndarray
    distance: np.ndarray
    center_distance: np.ndarray
    point_on_sphere: np.ndarray
    point_on_obstacle: np.ndarray
    normal: np.ndarray
    threshold: np.ndarray


class BruteForceSphereQuery:
    """Stand-in for tpqp.obstacles.ProximityQuery over spherical obstacles (all pairs)."""

    def __init__(
        self, centers: np.ndarray, radii: np.ndarray, activation: float, max_per_sphere: int
    ) -> None:
        self.centers = np.asarray(centers, dtype=float).reshape(-1, 3)
        self.radii = np.asarray(radii, dtype=float)
        self.activation = activation
        self.max_per_sphere = max_per_sphere

    def query(self, sphere_centers: np.ndarray, sphere_radii: np.ndarray) -> Pairs:
        rows = []
        for j, (center, radius) in enumerate(zip(sphere_centers, sphere_radii, strict=True)):
            found = []
            for i, (obstacle, rho) in enumerate(zip(self.centers, self.radii, strict=True)):
                gap = center - obstacle
                center_distance = float(np.linalg.norm(gap))
                distance = center_distance - radius - rho
                if distance <= self.activation:
                    found.append((distance, i, center_distance, gap / center_distance))
            found.sort()
            for distance, i, center_distance, normal in found[: self.max_per_sphere]:
                rows.append(
                    (j, i, distance, center_distance, center - radius * normal,
                     self.centers[i] + self.radii[i] * normal, normal, radius + self.radii[i])
                )  # fmt: skip
        if not rows:
            empty = np.zeros(0)
            return Pairs(
                np.zeros(0, dtype=int), np.zeros(0, dtype=int), empty, empty,
                np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), empty,
            )  # fmt: skip
        columns = list(zip(*rows, strict=True))
        return Pairs(
            np.array(columns[0]), np.array(columns[1]), np.array(columns[2]),
            np.array(columns[3]), np.array(columns[4]), np.array(columns[5]),
            np.array(columns[6]), np.array(columns[7]),
        )  # fmt: skip


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


@pytest.fixture(scope="module")
def spheres() -> SphereSet:
    return SphereSet(
        1,
        [
            SafetySphere("hull", "base_link", (0.0, 0.0, 0.2), 0.7),
            SafetySphere("forearm", "link3", (0.05, 0.0, 0.1), 0.15),
            SafetySphere("wrist", "end_effector", (0.0, 0.0, 0.05), 0.12),
        ],
    )


def obstacles_near(
    state: RobotState, spheres: SphereSet, gaps: list[float], seed: int
) -> np.ndarray:
    """One obstacle per sphere, at a random direction with surface gap ``gaps[j]``."""
    rng = np.random.default_rng(seed)
    centers = state.sphere_centers(spheres)
    directions = rng.normal(size=(len(spheres), 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    gaps_array = np.asarray(gaps)[:, None]
    return centers + directions * (spheres.radii[:, None] + RHO + gaps_array)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_rows_match_finite_differences_of_sigma(robot: Robot, spheres: SphereSet, seed: int):
    state = robot.state(robot.random_configuration(np.random.default_rng(seed)))
    obstacles = obstacles_near(state, spheres, [0.05, 0.1, -0.02], seed)
    query = BruteForceSphereQuery(obstacles, np.full(3, RHO), activation=0.3, max_per_sphere=4)
    task = ObstacleAvoidance(spheres, query, gain=1.0)
    level = task.compile(state)
    pairs = task.last_rows.pairs
    assert level.m == pairs.sphere_index.size >= 3
    for row, (j, i) in enumerate(zip(pairs.sphere_index, pairs.obstacle_index, strict=True)):
        jacobian_fd = finite_difference(
            robot,
            state.q,
            lambda s, j=j, i=i: np.linalg.norm(s.sphere_centers(spheres)[j] - obstacles[i]),
            STEP,
        )
        np.testing.assert_allclose(level.A[row], jacobian_fd[0], atol=FD_TOLERANCE)
        sigma_now = np.linalg.norm(state.sphere_centers(spheres)[j] - obstacles[i])
        assert level.lower[row] == pytest.approx(spheres.radii[j] + RHO - sigma_now)
        assert level.upper[row] == np.inf
    np.testing.assert_allclose(task.compute_jacobian(state), level.A)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_step_from_penetration_increases_sigma(robot: Robot, spheres: SphereSet, seed: int):
    state = robot.state(robot.random_configuration(np.random.default_rng(10 + seed)))
    obstacles = obstacles_near(state, spheres, [-0.1, -0.05, -0.03], seed)
    query = BruteForceSphereQuery(obstacles, np.full(3, RHO), activation=0.2, max_per_sphere=1)
    task = ObstacleAvoidance(spheres, query, gain=2.0)
    level = task.compile(state)
    before = task.last_rows.value
    assert level.m == 3
    assert np.all(level.lower > 0.0)  # penetrating: the damper demands sigma to grow
    dq = np.linalg.pinv(level.A) @ level.lower  # least-norm dq meeting every lower bound
    np.testing.assert_allclose(level.A @ dq, level.lower, atol=1e-9)
    after = task.compute_value(state.integrate(dq, 0.05))
    assert np.all(after > before)
    plus, minus = (task.compute_value(state.integrate(dq, h)) for h in (1e-5, -1e-5))
    np.testing.assert_allclose((plus - minus) / 2e-5, level.lower, rtol=1e-5)  # sigma rate


def test_rows_follow_the_query(robot: Robot, spheres: SphereSet) -> None:
    state = robot.state(robot.neutral())
    far = BruteForceSphereQuery(
        state.sphere_centers(spheres) + 5.0, np.full(3, RHO), activation=0.2, max_per_sphere=3
    )
    task = ObstacleAvoidance(spheres, far, name="obstacles_mode1")
    level = task.compile(state)
    assert (level.m, level.n) == (0, robot.nv)
    assert level.name == "obstacles_mode1"
    assert task.last_rows is not None and task.last_rows.value.size == 0
    # two obstacles near the wrist, max 1 per sphere: 1 row, the nearer one
    wrist = state.sphere_centers(spheres)[2]
    near = BruteForceSphereQuery(
        [wrist + [0.0, 0.0, 0.25], wrist + [0.0, 0.3, 0.0]], [RHO, RHO], 0.2, max_per_sphere=1
    )
    wrist_only = SphereSet(2, [spheres.spheres[2]])
    rows = ObstacleAvoidance(wrist_only, near).compile(state)
    assert rows.m == 1
    # the obstacle is below the wrist (+z, NED): the normal from obstacle to sphere is -z
    np.testing.assert_allclose(rows.A[0], -state.sphere_jacobians(spheres)[2][2])


def test_signed_measure_uses_distance_and_zero_border(robot: Robot, spheres: SphereSet):
    state = robot.state(robot.neutral())
    obstacles = obstacles_near(state, spheres, [0.05, 0.1, -0.02], 4)
    query = BruteForceSphereQuery(obstacles, np.full(3, RHO), activation=0.3, max_per_sphere=1)
    center = ObstacleAvoidance(spheres, query, gain=1.5)
    signed = ObstacleAvoidance(spheres, query, gain=1.5, measure="signed")
    level_center, level_signed = center.compile(state), signed.compile(state)
    np.testing.assert_allclose(level_signed.A, level_center.A)
    np.testing.assert_allclose(level_signed.lower, level_center.lower)  # same numbers for spheres
    np.testing.assert_allclose(signed.last_rows.border, 0.0)
    pairs = signed.last_rows.pairs
    np.testing.assert_allclose(signed.last_rows.value, pairs.distance)
    np.testing.assert_allclose(center.last_rows.value, pairs.center_distance)
    np.testing.assert_allclose(center.last_rows.border, pairs.threshold)
    own = pairs.sphere_index == pairs.obstacle_index  # each sphere's own obstacle
    np.testing.assert_allclose(
        signed.last_rows.value[own], np.array([0.05, 0.1, -0.02])[pairs.sphere_index[own]]
    )
    np.testing.assert_allclose(
        signed.compute_error(state), np.maximum(0.0, -pairs.distance), atol=1e-12
    )


def test_bad_inputs(robot: Robot, spheres: SphereSet) -> None:
    query = BruteForceSphereQuery(np.zeros((1, 3)), [RHO], 0.2, 1)
    with pytest.raises(TaskError, match="measure"):
        ObstacleAvoidance(spheres, query, measure="euclid")  # type: ignore[arg-type]

    class NaNQuery(BruteForceSphereQuery):
        def query(self, sphere_centers, sphere_radii):
            pairs = super().query(sphere_centers, sphere_radii)
            return pairs._replace(center_distance=np.full_like(pairs.center_distance, np.nan))

    state = robot.state(robot.neutral())
    wrist = state.sphere_centers(spheres)[2]
    task = ObstacleAvoidance(spheres, NaNQuery([wrist + 0.2], [RHO], 0.3, 1), name="oa")
    with pytest.raises(TaskError, match="'oa'.*distances"):
        task.compile(state)

    class NaNNormalQuery(BruteForceSphereQuery):
        def query(self, sphere_centers, sphere_radii):
            pairs = super().query(sphere_centers, sphere_radii)
            return pairs._replace(normal=np.full_like(pairs.normal, np.nan))

    task = ObstacleAvoidance(spheres, NaNNormalQuery([wrist + 0.2], [RHO], 0.3, 1), name="oa")
    with pytest.raises(TaskError, match="'oa'.*normals"):
        task.compile(state)

    class StraySphereQuery(BruteForceSphereQuery):
        def query(self, sphere_centers, sphere_radii):
            pairs = super().query(sphere_centers, sphere_radii)
            return pairs._replace(sphere_index=np.full_like(pairs.sphere_index, 7))

    task = ObstacleAvoidance(spheres, StraySphereQuery([wrist + 0.2], [RHO], 0.3, 1), name="oa")
    with pytest.raises(TaskError, match="'oa'.*sphere index is outside 0..2"):
        task.compile(state)

    class FlatNormalQuery(BruteForceSphereQuery):
        def query(self, sphere_centers, sphere_radii):
            pairs = super().query(sphere_centers, sphere_radii)
            return pairs._replace(normal=pairs.normal[:, :2])

    task = ObstacleAvoidance(spheres, FlatNormalQuery([wrist + 0.2], [RHO], 0.3, 1), name="oa")
    with pytest.raises(TaskError, match="'oa'.*normals of shape"):
        task.compile(state)


@pytest.mark.parametrize("kind", ["spheres", "boxes"])
@pytest.mark.parametrize("seed", [0, 1])
def test_rows_with_the_real_query(robot: Robot, spheres: SphereSet, kind: str, seed: int):
    """With tpqp.obstacles: each row is the derivative of the pair's signed distance (and, for
    tolerance spheres, of the centre distance), and the lower bound is -gain * distance."""
    obstacles_module = pytest.importorskip("tpqp.obstacles")
    state = robot.state(robot.random_configuration(np.random.default_rng(20 + seed)))
    centers = obstacles_near(state, spheres, [0.04, 0.08, -0.03], seed)
    grid = np.array([[dx, dy, 0.0] for dx in (-0.1, 0.0, 0.1) for dy in (-0.1, 0.0, 0.1)])
    cells = (centers[:, None, :] + grid[None]).reshape(-1, 3)
    obstacle_set = obstacles_module.ObstacleSet(cells, 0.1, kind)
    query = obstacles_module.ProximityQuery(
        obstacle_set, activation_distance=0.3, max_per_sphere=50
    )
    task = ObstacleAvoidance(spheres, query, gain=1.5, measure="signed")
    level = task.compile(state)
    pairs = task.last_rows.pairs
    assert level.m == len(pairs.sphere_index) > 0
    np.testing.assert_allclose(level.lower, -1.5 * pairs.distance)
    key = list(zip(pairs.sphere_index.tolist(), pairs.obstacle_index.tolist(), strict=True))
    jacobian_fd = np.zeros((level.m, robot.nv))
    center_fd = np.zeros((level.m, robot.nv))
    for k in range(robot.nv):
        step = np.zeros(robot.nv)
        step[k] = STEP
        values = []
        for sign in (1.0, -1.0):
            moved = robot.state(pin.integrate(robot.model, state.q, sign * step))
            other = query.query(moved.sphere_centers(spheres), spheres.radii)
            index = {
                pair: r
                for r, pair in enumerate(
                    zip(other.sphere_index.tolist(), other.obstacle_index.tolist(), strict=True)
                )
            }
            rows = [index[pair] for pair in key]
            values.append((other.distance[rows], other.center_distance[rows]))
        jacobian_fd[:, k] = (values[0][0] - values[1][0]) / (2 * STEP)
        center_fd[:, k] = (values[0][1] - values[1][1]) / (2 * STEP)
    np.testing.assert_allclose(level.A, jacobian_fd, atol=1e-5)
    if kind == "spheres":
        np.testing.assert_allclose(level.A, center_fd, atol=1e-5)
        center = ObstacleAvoidance(spheres, query, gain=1.5).compile(state)
        np.testing.assert_allclose(center.lower, level.lower)


@pytest.mark.parametrize(
    ("solver_name", "with_pull"),
    [
        ("recursive", False),
        ("hqp", False),
        ("hqp", True),
    ],
)
def test_solver_step_from_penetration_increases_sigma(
    robot: Robot, spheres: SphereSet, solver_name: str, with_pull: bool
) -> None:
    """Velocity limits > obstacle rows (> a position task pulling the wrist further into its
    obstacle): one step of the solver moves every penetrating pair back out."""
    from tpqp.stack import TaskStack
    from tpqp.tasks.end_effector import EndEffectorPosition
    from tpqp.tasks.velocity_limits import VelocityLimits

    solvers = pytest.importorskip("tpqp.solvers")
    state = robot.state(robot.random_configuration(np.random.default_rng(31)))
    obstacles = obstacles_near(state, spheres, [-0.05, -0.04, -0.03], 3)
    query = BruteForceSphereQuery(obstacles, np.full(3, RHO), activation=0.2, max_per_sphere=1)
    avoid = ObstacleAvoidance(spheres, query, gain=2.0)
    levels = [[VelocityLimits(robot)], [avoid]]
    if with_pull:
        levels.append([EndEffectorPosition("end_effector", obstacles[2], gain=1.0)])
    result = solvers.make_solver(solver_name).solve(TaskStack(levels).levels(state))
    before = avoid.last_rows.value
    after = avoid.compute_value(state.integrate(result.dq, 0.1))
    assert before.size == 3
    assert np.all(after > before)


def test_recursive_velocity_box_on_top_gives_up_the_obstacle_rows(
    robot: Robot, spheres: SphereSet
) -> None:
    """The pinned difference behind the controller's velocity-limit mode "scale".

    With the velocity box as the top level and a position task pulling the wrist further into
    its obstacle, the recursion activates the box rows that the *pull* would exceed as
    equalities at full speed; the obstacle rows below then lack the null space to push out and
    one distance shrinks. The HQP keeps every distance growing (test above), and so does the
    recursion when the same command is scaled into the box instead (no box rows).
    """
    from tpqp.solvers import RecursiveSolver
    from tpqp.stack import TaskStack
    from tpqp.tasks.end_effector import EndEffectorPosition
    from tpqp.tasks.velocity_limits import VelocityLimits

    state = robot.state(robot.random_configuration(np.random.default_rng(31)))
    obstacles = obstacles_near(state, spheres, [-0.05, -0.04, -0.03], 3)
    query = BruteForceSphereQuery(obstacles, np.full(3, RHO), activation=0.2, max_per_sphere=1)
    avoid = ObstacleAvoidance(spheres, query, gain=2.0)
    pull = EndEffectorPosition("end_effector", obstacles[2], gain=1.0)
    boxed_levels = TaskStack([[VelocityLimits(robot)], [avoid], [pull]]).levels(state)
    boxed = RecursiveSolver(activation="paper").solve(boxed_levels)
    rows = avoid.compile(state)  # the penetrating pairs: lower bound > 0 (push out)
    assert rows.m == 3 and np.all(rows.lower > 0.0)
    assert np.any(rows.A @ boxed.dq < 0.0)  # the box-clamped step drives one pair further in
    # the tangent-cone activation releases the box rows the pull does not need at their bound
    released = RecursiveSolver(activation="tangent_cone").solve(boxed_levels)
    assert np.all(rows.A @ released.dq > 0.0)

    scaled = RecursiveSolver().solve(TaskStack([[avoid], [pull]]).levels(state)).dq
    ratio = max(1.0, float(np.max(np.abs(scaled) / robot.velocity_limit)))
    assert ratio > 1.0  # the pull does ask for more than the limits
    # scaling keeps the direction: every pair still moves out, within the velocity box
    assert np.all(rows.A @ (scaled / ratio) > 0.0)
    assert np.all(np.abs(scaled / ratio) <= robot.velocity_limit + 1e-12)
