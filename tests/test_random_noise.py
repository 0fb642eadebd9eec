"""Random-noise task (eqs. 13-15): seeded draws, Jacobian; and the trap detector that drives it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from tpqp.errors import TaskError
from tpqp.robot import Robot
from tpqp.tasks.random_noise import RandomNoise, TrapDetector

DT = 0.1  # [s] synthetic control period


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.girona500()


def feed(detector: TrapDetector, times, positions, active) -> list[bool]:
    return [detector.update(t, p, a) for t, p, a in zip(times, positions, active, strict=True)]


def drive(detector: TrapDetector, task: RandomNoise, t, p, a) -> bool:
    """What the controller does each step: feed the detector, redraw when it asks."""
    enabled = detector.update(t, p, a)
    if detector.redraw_due:
        task.draw()
    return enabled


def trapped_series(duration: float, start: float = 0.0):
    """Stationary end effector (1 mm jitter) with the obstacle task always active."""
    times = start + DT * np.arange(round(duration / DT))
    rng = np.random.default_rng(0)
    positions = np.array([1.0, 2.0, 3.0]) + 1e-3 * rng.uniform(-1, 1, size=(times.size, 3))
    return times, positions, np.ones(times.size, dtype=bool)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jacobian_matches_finite_differences(robot: Robot, seed: int) -> None:
    task = RandomNoise(seed=seed)
    state = robot.state(robot.random_configuration(np.random.default_rng(seed)))
    direction = task.direction
    expected = np.zeros(robot.nv)
    for k in range(robot.nv):
        step = np.zeros(robot.nv)
        step[k] = 1e-6
        plus = robot.state(pin.integrate(robot.model, state.q, step))
        minus = robot.state(pin.integrate(robot.model, state.q, -step))
        value = [direction @ s.frame_position("end_effector") for s in (plus, minus)]
        expected[k] = (value[0] - value[1]) / 2e-6
    np.testing.assert_allclose(task.compute_jacobian(state)[0], expected, atol=1e-6)
    level = task.compile(state)
    assert (level.m, level.n) == (1, robot.nv)
    assert level.lower[0] == level.upper[0] == pytest.approx(task.speed)


def test_draws_are_in_range_and_reproducible() -> None:
    times, positions, active = trapped_series(30.0)

    def history(seed: int) -> list[tuple[float, ...]]:
        task = RandomNoise(seed=seed, rand_min=0.3, rand_max=0.6)
        detector = TrapDetector()
        draws = []
        for t, p, a in zip(times, positions, active, strict=True):
            drive(detector, task, t, p, a)
            draws.append((task.speed, *task.direction))
        return draws

    first, again, other = history(3), history(3), history(4)
    assert first == again
    assert first != other
    speeds = np.array([d[0] for d in first])
    directions = np.array([d[1:] for d in first])
    assert np.all((speeds >= 0.3) & (speeds <= 0.6))
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0)
    assert len(set(speeds.tolist())) > 5  # redrawn while trapped


def test_trapped_enables_after_a_full_window_and_redraws_every_hold() -> None:
    detector = TrapDetector(window=5.0, hold=2.0, trap_distance=0.3, active_fraction=0.8)
    task = RandomNoise()
    times, positions, active = trapped_series(12.0)
    steps = zip(times, positions, active, strict=True)
    enabled = np.array([drive(detector, task, t, p, a) for t, p, a in steps])
    first_on = times[np.argmax(enabled)]
    assert first_on == pytest.approx(5.0)  # the window [0, 5] is full at t = 5
    assert not enabled[times < 5.0 - 1e-9].any()
    assert enabled[times >= 5.0 - 1e-9].all()
    state = detector.state
    assert state.enabled and state.enabled_at == pytest.approx(5.0)
    # asked: 1 at t = 5, then every 2 s (7, 9, 11); drawn: those and 1 at reset
    assert state.redraws == 4
    assert task.draws == 5
    assert state.drawn_at == pytest.approx(11.0)


def test_free_robot_disables_and_needs_a_new_window() -> None:
    detector = TrapDetector(window=5.0, trap_distance=0.3, release_time=1.0)
    times, positions, active = trapped_series(6.0)
    assert feed(detector, times, positions, active)[-1]
    # the noise moves the end effector away at 0.4 m/s: free once 0.3 m from where it started
    start = positions[-1]
    later = times[-1] + DT * np.arange(1, 21)
    moved = start + np.outer(0.4 * (later - times[-1]), [1.0, 0.0, 0.0])
    states = feed(detector, later, moved, np.ones(later.size, dtype=bool))
    off_at = later[states.index(False)]
    assert off_at == pytest.approx(times[-1] + 0.8)  # 0.32 m >= 0.3 m (0.28 m at +0.7 s)
    # the history was cleared when freed: it now starts at off_at
    assert detector.state.window_span == pytest.approx(later[-1] - off_at)
    # trapped again at the new place: needs a whole new window
    again_times, again_positions, again_active = trapped_series(6.0, start=later[-1] + DT)
    again = feed(detector, again_times, again_positions + [0.8, 0.0, 0.0], again_active)
    assert again.index(True) > 0
    assert again_times[again.index(True)] - off_at >= 5.0 - 1e-9


def test_obstacle_inactive_for_release_time_disables() -> None:
    detector = TrapDetector(window=5.0, release_time=1.0)
    times, positions, active = trapped_series(6.0)
    assert feed(detector, times, positions, active)[-1]
    later = times[-1] + DT * np.arange(1, 16)
    states = feed(detector, later, np.repeat(positions[-1:], later.size, 0), np.zeros(15, bool))
    # inactive from the first later sample on; free 1 s after that
    assert later[states.index(False)] == pytest.approx(later[0] + 1.0)


@pytest.mark.parametrize(
    ("fraction_active", "speed", "expected"),
    [(1.0, 0.0, True), (0.5, 0.0, False), (1.0, 0.1, False), (0.9, 0.05, True)],
)
def test_trap_conditions(fraction_active: float, speed: float, expected: bool) -> None:
    """Trapped only when active long enough and the net displacement over 5 s is < 0.3 m."""
    detector = TrapDetector(window=5.0, trap_distance=0.3, active_fraction=0.8)
    times = DT * np.arange(61)
    positions = np.outer(speed * times, [0.0, 1.0, 0.0])
    period = 10
    active = (np.arange(times.size) % period) < round(fraction_active * period)
    assert any(feed(detector, times, positions, active)) is expected


def test_reset_and_validation() -> None:
    task = RandomNoise(seed=5)
    detector = TrapDetector()
    initial = (task.speed, *task.direction)
    times, positions, active = trapped_series(8.0)
    for t, p, a in zip(times, positions, active, strict=True):
        drive(detector, task, t, p, a)
    assert detector.enabled and task.draws > 1
    detector.reset()
    task.reset()
    assert not detector.enabled and detector.state.redraws == 0 and task.draws == 1
    assert (task.speed, *task.direction) == initial
    with pytest.raises(TaskError, match="backwards"):
        detector.update(1.0, [0, 0, 0], True)
        detector.update(0.5, [0, 0, 0], True)
    with pytest.raises(TaskError, match="finite"):
        detector.update(2.0, [0, np.nan, 0], True)
    with pytest.raises(TaskError, match="random_noise"):
        RandomNoise(rand_min=0.7, rand_max=0.6)
    for kwargs in (
        {"window": 0.0},
        {"trap_distance": -1.0},
        {"active_fraction": 1.5},
        {"hold": np.inf},
    ):
        with pytest.raises(
            TaskError, match=f"trap detector of task 'random_noise': {next(iter(kwargs))}"
        ):
            TrapDetector(**kwargs)


def test_the_task_holds_no_detector() -> None:
    """The task is a task: enabling it is its owner's decision, on the detector's word."""
    task = RandomNoise()
    assert not hasattr(task, "update")
    assert set(task.parameters) == {"rand_min", "rand_max", "seed"}
