"""The run loop's glue as rewritten at 2026-12-20, against the code it replaced, in one process.

Run ``python benchmarks/loop_glue_before_after.py [--reps 20]``; it prints one line per part:
the median of the replaced code (kept here, verbatim in its arithmetic) and of the current one,
timed alternately call by call on the same inputs (200 states near ``bop``'s start, random
commands, rotations and positions). Before timing it checks that both give the same bits.

Parts: ``RobotState.collision_placement_arrays`` (the clearance monitor's placements),
``RobotState.integrate``, ``tpqp.controller.pose_error``, ``rotation_to_quaternion``,
``Leg.advance``, ``OctreeMap.bounds`` and ``StepLog.add``.
"""

from __future__ import annotations

import argparse
import copy
import gc
import math
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from tpqp.controller import pose_error
from tpqp.finite import is_real
from tpqp.mission import load_mission
from tpqp.quaternions import rotation_to_quaternion
from tpqp.reference import Leg
from tpqp.robot import Robot, RobotState, _as_vector
from tpqp.scenes import get_scene
from tpqp.simulation.loop import StepLog


def _old_placements(state: RobotState) -> tuple[np.ndarray, np.ndarray]:
    placements = state._placed_geometry_data().oMg
    rotations = np.array([p.rotation for p in placements], dtype=np.float64)
    translations = np.array([p.translation for p in placements], dtype=np.float64)
    return rotations.reshape(-1, 3, 3), translations.reshape(-1, 3)


def _old_integrate(state: RobotState, dq: np.ndarray, dt: float) -> RobotState:
    robot = state.robot
    velocity = _as_vector(dq, robot.nv, f"velocity dq of robot '{robot.name}'")
    if not is_real(dt) or not math.isfinite(dt):
        raise ValueError(dt)
    return RobotState(robot, pin.integrate(robot.model, state.q, velocity * dt))


def _old_pose_error(
    state: RobotState, frame: str, position: np.ndarray, rotation: np.ndarray
) -> tuple[float, float]:
    placement = state.frame_placement(frame)
    return (
        float(np.linalg.norm(np.asarray(position) - placement.translation)),
        float(np.linalg.norm(pin.log3(rotation @ placement.rotation.T))),
    )


def _old_rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    R = np.asarray(rotation, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ValueError(R)
    eigen = pin.Quaternion(R)
    quaternion = np.array([eigen.x, eigen.y, eigen.z, eigen.w])
    quaternion /= np.linalg.norm(quaternion)
    return -quaternion if quaternion[3] < 0.0 else quaternion


def _old_advance(leg: Leg, dt: float, frame_position: np.ndarray) -> None:
    position, rotation, _ = leg.reference()
    if float(np.linalg.norm(position - frame_position)) > leg.max_lag:
        leg.start_position = np.array(frame_position, dtype=float)
        leg.start_rotation = rotation
        leg.progress = 0.0
        leg._plan()
    leg.progress = min(1.0, leg.progress + dt / leg.duration)


def _old_add(log: StepLog, **values: Any) -> None:
    for key, value in values.items():
        log.rows.setdefault(key, []).append(value)


def _bits(value: Any) -> Any:
    """What two answers must share: the bytes of every array (a state: its q)."""
    if isinstance(value, RobotState):
        return value.q.tobytes()
    if isinstance(value, Leg):
        return (value.progress, value.start_position.tobytes(), value.start_rotation.tobytes())
    if isinstance(value, tuple):
        return tuple(np.asarray(item).tobytes() for item in value)
    return None if value is None else np.asarray(value).tobytes()


def cases(count: int = 200) -> dict[str, tuple[Callable[[int], Any], Callable[[int], Any]]]:
    """Per part, (replaced code, current code) as functions of an input index."""
    robot = Robot.girona500()
    rng = np.random.default_rng(0)
    start = np.array(load_mission("bop").start, dtype=float)
    states = [robot.state(start + rng.normal(scale=0.1, size=robot.nq)) for _ in range(count)]
    for state in states:
        state.collision_placement_arrays()  # the geometry placements computed, untimed
    commands = [rng.normal(scale=0.1, size=robot.nv) for _ in range(count)]
    rotations = [np.asarray(pin.exp3(rng.normal(size=3))) for _ in range(count)]
    positions = [rng.normal(size=3) for _ in range(count)]
    leg = Leg(np.zeros(3), np.array([3.0, 0.0, 0.0]), np.eye(3), rotations[0], 0.3, 0.3)
    legs = [copy.deepcopy(leg), copy.deepcopy(leg)]
    octree = get_scene("bop").octree
    half = octree.leaf_sizes[:, None] / 2.0
    logs = [StepLog(), StepLog()]
    row = {f"value{index}": index for index in range(20)}  # a step logs 20 values

    def old_advance(i: int) -> Leg:
        _old_advance(legs[0], 0.1, positions[i] * 0.1)
        return legs[0]

    def new_advance(i: int) -> Leg:
        legs[1].advance(0.1, positions[i] * 0.1)
        return legs[1]

    return {
        "collision_placement_arrays": (
            lambda i: _old_placements(states[i]),
            lambda i: states[i].collision_placement_arrays(),
        ),
        "integrate": (
            lambda i: _old_integrate(states[i], commands[i], 0.1),
            lambda i: states[i].integrate(commands[i], 0.1),
        ),
        "pose_error": (
            lambda i: _old_pose_error(states[i], "tool", positions[i], rotations[i]),
            lambda i: pose_error(states[i], "tool", positions[i], rotations[i]),
        ),
        "rotation_to_quaternion": (
            lambda i: _old_rotation_to_quaternion(rotations[i]),
            lambda i: rotation_to_quaternion(rotations[i]),
        ),
        "Leg.advance": (old_advance, new_advance),
        "OctreeMap.bounds": (
            lambda i: (
                (octree.leaf_centers - half).min(axis=0),
                (octree.leaf_centers + half).max(axis=0),
            ),
            lambda i: octree.bounds,
        ),
        "StepLog.add": (lambda i: _old_add(logs[0], **row), lambda i: logs[1].add(**row)),
    }


def before_after(reps: int) -> dict[str, tuple[float, float]]:
    """Per part, the medians (us) of the replaced and the current code."""
    figures: dict[str, tuple[float, float]] = {}
    clock = time.perf_counter_ns
    for name, (old, new) in cases().items():
        count = 5 if name == "OctreeMap.bounds" else 200  # a pass over the map: ~10 ms
        for index in range(count):
            if _bits(old(index)) != _bits(new(index)):
                raise SystemExit(f"{name}: the two versions differ at input {index}")
        before: list[int] = []
        after: list[int] = []
        gc.disable()
        try:
            for _ in range(reps):
                for index in range(count):
                    start = clock()
                    old(index)
                    before.append(clock() - start)
                    start = clock()
                    new(index)
                    after.append(clock() - start)
        finally:
            gc.enable()
        figures[name] = (statistics.median(before) / 1e3, statistics.median(after) / 1e3)
    return figures


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20, help="passes over the inputs")
    args = parser.parse_args(argv)
    for name, (before, after) in before_after(max(args.reps, 1)).items():
        print(f"{name}: replaced {before:.2f} us, current {after:.2f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
