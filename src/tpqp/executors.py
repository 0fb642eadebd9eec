"""Where the runs of a campaign execute: the worker side and the executors.

:func:`execute_run` is what every worker calls: :func:`tpqp.simulate` on the worker's
own robot and scene (:func:`worker_context`: built on first use, once per worker process or
Dask worker thread, then reused), returning the summary and arrays (:class:`RunOutcome`).
:class:`PoolExecutor` runs it on a local process pool, :class:`DaskExecutor` on a Dask
``distributed`` cluster (an existing scheduler, or a ``LocalCluster``).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import socket
import threading
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from tpqp.errors import CampaignError, CampaignInterruptedError
from tpqp.mission import Mission
from tpqp.robot import Robot, WorkspaceBox
from tpqp.robot_section import RobotSection, build_robot
from tpqp.scenes import SCENES, Scene, resolve_scene


@dataclass(frozen=True)
class RunKey:
    """One run of a campaign."""

    mission: str
    solver: str
    seed: int
    route: str

    @property
    def folder(self) -> str:
        """The run's folder under ``DIR/runs``."""
        return f"{self.mission}/{self.solver}_{self.route}_seed{self.seed}"


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run (picklable: the mission is sent, not re-read)."""

    key: RunKey
    mission: Mission


@dataclass
class RunOutcome:
    """What a worker sends back for one run.

    Attributes:
        key: the run.
        summary: the run's ``summary.json`` (``None`` when it raised).
        arrays: its ``trajectory.npz`` arrays.
        level_names: its hierarchy's level names.
        error: ``"<Exception>: <message>"`` when the run raised.
        worker: ``host:pid:thread`` of the worker that ran it.
        robot_builds: robots built by that worker so far (1: built once, reused).
        scene_builds: scenes built by that worker so far, by scene name.
    """

    key: RunKey
    summary: dict[str, Any] | None
    arrays: dict[str, np.ndarray]
    level_names: tuple[str, ...]
    error: str | None
    worker: str
    robot_builds: int
    scene_builds: dict[str, int]


# -- the worker side ----------------------------------------------------------------------------
class WorkerContext:
    """The robots and the scenes of one worker, built on first use and then reused.

    A scene is keyed by what the mission names, resolved against the mission file's folder
    (so two ``.bt`` files with the same relative name stay apart); a robot is keyed by its
    base workspace box, which :func:`tpqp.simulation.mission_workspace` derives from the scene.
    """

    def __init__(self) -> None:
        self._robots: dict[tuple[Any, ...], Robot] = {}
        self._scenes: dict[str, Scene] = {}
        self.robot_builds = 0
        self.scene_builds: dict[str, int] = {}

    @property
    def robot(self) -> Robot:
        """The GIRONA 500 with its default workspace box."""
        return self.robot_for(WorkspaceBox())

    def robot_for(self, box: WorkspaceBox, section: RobotSection | None = None) -> Robot:
        """The mission's robot (``section``; None: the GIRONA 500) with its base in ``box``."""
        key = (*box.lower, *box.upper, *box.yaw, section)
        if key not in self._robots:
            if section is None:
                self._robots[key] = Robot.girona500(workspace=box)
            else:
                self._robots[key] = build_robot(section, box)
            self.robot_builds += 1
        return self._robots[key]

    def scene(self, name: str, base_dir: str | Path | None = None) -> Scene:
        """The scene a mission names (a registered name or a ``.bt`` path from ``base_dir``)."""
        key = name if name in SCENES or base_dir is None else str(Path(base_dir) / name)
        if key not in self._scenes:
            self._scenes[key] = resolve_scene(name, base_dir)
            self.scene_builds[key] = self.scene_builds.get(key, 0) + 1
        return self._scenes[key]

    def mission_inputs(self, mission: Mission) -> tuple[Robot, Scene]:
        """The robot (in the mission's workspace box) and the scene of ``mission``."""
        from tpqp.simulation import mission_workspace

        scene = self.scene(mission.scene, mission.scene_dir)
        return self.robot_for(mission_workspace(mission, scene), mission.robot), scene


_LOCAL = threading.local()


def worker_context() -> WorkerContext:
    """This worker's context: one per thread, so threaded Dask workers never share a robot
    (its kinematics buffers are not thread-safe)."""
    context = getattr(_LOCAL, "context", None)
    if context is None:
        context = _LOCAL.context = WorkerContext()
    return context


def warm_worker(missions: Sequence[Mission]) -> None:
    """Build the robots and scenes of ``missions`` on this worker ahead of its first run."""
    context = worker_context()
    for mission in missions:
        context.mission_inputs(mission)


def execute_run(task: RunTask) -> RunOutcome:
    """Run one task with :func:`tpqp.simulate` on this worker's robot and scene.

    An exception of the run is returned as ``error`` (the campaign records it and goes on).
    """
    from tpqp.simulation import simulate

    context = worker_context()
    key = task.key
    summary: dict[str, Any] | None = None
    arrays: dict[str, np.ndarray] = {}
    level_names: tuple[str, ...] = ()
    error = None
    try:
        robot, scene = context.mission_inputs(task.mission)
        run = simulate(
            task.mission,
            solver=key.solver,
            seed=key.seed,
            route=key.route,
            robot=robot,
            scene=scene,
        )
        summary, arrays, level_names = run.summary, run.arrays, run.level_names
    except Exception as exc:  # a run that raises is a result, not the end of the campaign
        error = f"{type(exc).__name__}: {exc}"
    return RunOutcome(
        key=key,
        summary=summary,
        arrays=arrays,
        level_names=level_names,
        error=error,
        worker=f"{socket.gethostname()}:{os.getpid()}:{threading.get_ident()}",
        robot_builds=context.robot_builds,
        scene_builds=dict(context.scene_builds),
    )


# -- executors ----------------------------------------------------------------------------------
class Executor(Protocol):
    """Where runs execute: submit, wait for some, close."""

    description: str

    def slots(self) -> int: ...

    def submit(self, task: RunTask) -> Any: ...

    def wait(self, handles: Sequence[Any], timeout: float) -> list[Any]: ...

    def result(self, handle: Any) -> RunOutcome: ...

    def close(self, cancel: bool) -> None: ...


def _pool_context() -> Any:
    """Forkserver where available (workers fork from a server that imported tpqp once, never
    from this possibly multi-threaded process), else spawn."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["tpqp.executors", "tpqp.simulation"])
        return context
    return multiprocessing.get_context("spawn")


class PoolExecutor:
    """A local :class:`concurrent.futures.ProcessPoolExecutor` (forkserver or spawn workers)."""

    def __init__(self, workers: int, warm: Sequence[Mission]) -> None:
        self.workers = workers
        self.description = f"a process pool of {workers} worker(s)"
        self._pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=_pool_context(),
            initializer=warm_worker,
            initargs=(tuple(warm),),
        )

    def slots(self) -> int:
        return self.workers

    def submit(self, task: RunTask) -> Any:
        try:
            return self._pool.submit(execute_run, task)
        except BrokenProcessPool as exc:
            raise CampaignInterruptedError(f"a worker process died ({exc})") from None

    def wait(self, handles: Sequence[Any], timeout: float) -> list[Any]:
        done, _ = wait_futures(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, handle: Any) -> RunOutcome:
        try:
            return handle.result()  # type: ignore[no-any-return]
        except BrokenProcessPool as exc:
            raise CampaignInterruptedError(
                f"a worker process died ({exc}); the runs in flight are lost"
            ) from None

    def close(self, cancel: bool) -> None:
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)
        if cancel:  # runs in flight are abandoned: stop their workers now
            for process in processes:
                if process.is_alive():
                    process.terminate()


class DaskExecutor:
    """A Dask ``distributed`` client: an existing scheduler's address, or ``"local"`` for a
    :class:`distributed.LocalCluster` of ``workers`` single-threaded workers."""

    def __init__(
        self, address: str, workers: int, warm: Sequence[Mission], processes: bool = True
    ) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise CampaignError(
                "--dask needs the 'distributed' package: pip install 'tpqp[cluster]'"
            ) from None
        self._cluster = None
        if address == "local":
            self._cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=processes,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self._client = Client(self._cluster)
            self.description = f"a Dask LocalCluster of {workers} worker(s)"
        else:
            try:
                self._client = Client(address, timeout=30)
            except (OSError, TimeoutError) as exc:
                raise CampaignError(
                    f"--dask {address}: cannot reach the scheduler: {exc}"
                ) from None
            self.description = f"the Dask scheduler at {address}"

    def slots(self) -> int:
        threads = sum(self._client.nthreads().values())
        return max(1, 2 * threads)  # keep every worker thread fed while results come back

    def submit(self, task: RunTask) -> Any:
        return self._client.submit(execute_run, task, pure=False)

    def wait(self, handles: Sequence[Any], timeout: float) -> list[Any]:
        from distributed import wait

        with contextlib.suppress(TimeoutError):
            wait(list(handles), timeout=timeout, return_when="FIRST_COMPLETED")
        return [h for h in handles if h.done()]

    def result(self, handle: Any) -> RunOutcome:
        return handle.result()  # type: ignore[no-any-return]

    def close(self, cancel: bool) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()
