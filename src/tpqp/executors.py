"""Where the runs of a campaign execute: the worker side and the executors.

:func:`execute_run` is what every worker calls: :func:`tpqp.simulate.simulate` on the worker's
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
from typing import Any, Protocol

import numpy as np

from tpqp.errors import CampaignError, CampaignInterruptedError
from tpqp.mission import Mission
from tpqp.robot import Robot
from tpqp.scenes import Scene, load_scene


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
    """The robot and the scenes of one worker, built on first use and then reused."""

    def __init__(self) -> None:
        self._robot: Robot | None = None
        self._scenes: dict[str, Scene] = {}
        self.robot_builds = 0
        self.scene_builds: dict[str, int] = {}

    @property
    def robot(self) -> Robot:
        if self._robot is None:
            self._robot = Robot.girona500()
            self.robot_builds += 1
        return self._robot

    def scene(self, name: str) -> Scene:
        if name not in self._scenes:
            self._scenes[name] = load_scene(name)
            self.scene_builds[name] = self.scene_builds.get(name, 0) + 1
        return self._scenes[name]


_LOCAL = threading.local()


def worker_context() -> WorkerContext:
    """This worker's context: one per thread, so threaded Dask workers never share a robot
    (its kinematics buffers are not thread-safe)."""
    context = getattr(_LOCAL, "context", None)
    if context is None:
        context = _LOCAL.context = WorkerContext()
    return context


def warm_worker(scenes: Sequence[str]) -> None:
    """Build the robot and scenes of this worker ahead of its first run."""
    context = worker_context()
    _ = context.robot
    for name in scenes:
        context.scene(name)


def execute_run(task: RunTask) -> RunOutcome:
    """Run one task with :func:`tpqp.simulate.simulate` on this worker's robot and scene.

    An exception of the run is returned as ``error`` (the campaign records it and goes on).
    """
    from tpqp.simulate import simulate

    context = worker_context()
    key = task.key
    summary: dict[str, Any] | None = None
    arrays: dict[str, np.ndarray] = {}
    level_names: tuple[str, ...] = ()
    error = None
    try:
        run = simulate(
            task.mission,
            solver=key.solver,
            seed=key.seed,
            route=key.route,
            robot=context.robot,
            scene=context.scene(task.mission.scene),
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
        context.set_forkserver_preload(["tpqp.executors", "tpqp.simulate"])
        return context
    return multiprocessing.get_context("spawn")


class PoolExecutor:
    """A local :class:`concurrent.futures.ProcessPoolExecutor` (forkserver or spawn workers)."""

    def __init__(self, workers: int, scenes: Sequence[str]) -> None:
        self.workers = workers
        self.description = f"a process pool of {workers} worker(s)"
        self._pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=_pool_context(),
            initializer=warm_worker,
            initargs=(tuple(scenes),),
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
        self, address: str, workers: int, scenes: Sequence[str], processes: bool = True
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
        self._scenes = tuple(scenes)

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
