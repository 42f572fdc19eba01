"""Where sweeps and campaigns run their tasks: this machine's process pool or a Dask cluster.

    with open_executor(scheduler=None, workers=2) as ex:          # testbed.pool.LocalPool
    with open_executor(scheduler="local", workers=2) as ex:       # a Dask LocalCluster here
    with open_executor(scheduler="tcp://10.0.0.5:8786") as ex:    # an existing Dask cluster
        for index, result in ex.run(function, tasks, window=4):
            ...

Every executor has one contract (:class:`testbed.pool.LocalPool` is the reference):

* ``run(function, tasks, window=None)`` calls ``function(*args)`` for each ``args`` of ``tasks``
  somewhere and yields ``(index, result)`` in completion order; ``window`` bounds the tasks submitted
  and not yet handed out (``tasks`` is then read lazily); leaving the loop early cancels the rest.
* ``workers``: how many tasks run at once; ``shares_files``: whether a task sees this machine's
  files (False for Dask: a task gets everything it needs as arguments and returns everything it
  made, and the caller writes it).
* Leaving the ``with`` block on an exception (Ctrl-C, SIGTERM raised as ``KeyboardInterrupt``) stops
  the work at once: queued tasks are cancelled, the pool's workers (or the LocalCluster's) stopped.

:class:`DaskPool` runs on ``dask.distributed`` (``pip install "dask[distributed]"``; the scheduler and
workers must run the same testbed version). A worker lost mid-run loses nothing that was handed out:
results are moved to the client as they complete, and the scheduler runs a lost worker's tasks again
elsewhere (up to ``distributed.scheduler.allowed-failures`` times, then :class:`WorkerLost`).
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import signal
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from testbed.errors import InputError
from testbed.pool import LocalPool, WorkerLost

#: how long connecting to a scheduler may take before it is called unreachable, s.
CONNECT_TIMEOUT_S = 5.0
#: how long to wait for a scheduler's first worker, s.
WORKER_WAIT_S = 60.0
SCHEDULER_RULE = "'local' (a Dask LocalCluster on this machine) or a scheduler address such as tcp://HOST:8786"
#: what every Dask worker imports when the pool opens: the modules of the task functions (about 1.5 s
#: of CPU per worker, which the first task would otherwise spend; the local pool's workers are forks
#: of this process and have them). A worker that cannot is a clear error before any task runs.
PRELOAD = ("testbed.campaign.evaluate", "testbed.sweep")


def open_executor(scheduler: str | None = None, workers: int | None = None, restarts: int = 0, log=None):
    """The executor for ``--scheduler`` (None: this machine's process pool of ``workers``, which
    replaces a pool whose worker died ``restarts`` times, telling ``log``; Dask reschedules a lost
    worker's tasks itself)."""
    if scheduler is None:
        return LocalPool(workers or 1, restarts=restarts, log=log)
    if not isinstance(scheduler, str) or not (scheduler == "local" or "://" in scheduler):
        raise InputError(f"--scheduler = {scheduler!r}; accepted: {SCHEDULER_RULE}", "scheduler")
    return DaskPool(scheduler, workers)


class DaskPool:
    """Tasks on a Dask cluster: ``"local"`` starts a ``LocalCluster`` of ``workers`` processes with
    one thread each (stopped with the pool); an address connects to a running scheduler (``workers``
    is then what the cluster has). Unreachable within :data:`CONNECT_TIMEOUT_S`: InputError."""

    shares_files = False

    def __init__(self, scheduler: str, workers: int | None = None, connect_timeout: float | None = None):
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise InputError(f"workers must be a positive integer, got {workers!r}", "workers")
        self.scheduler = scheduler
        self.connect_timeout = CONNECT_TIMEOUT_S if connect_timeout is None else connect_timeout
        self.workers = workers or 1
        self._cluster = self._client = None

    def __enter__(self) -> DaskPool:
        try:
            from dask.distributed import Client, LocalCluster  # heavy: only when asked for
        except ImportError as exc:
            raise InputError(
                f"--scheduler needs dask.distributed ({exc}): pip install 'dask[distributed]'", "scheduler"
            ) from None

        try:
            if self.scheduler == "local":
                import dask

                # Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which hands freed memory
                # back to the OS at once: the lockstep batch's per-chunk arrays are then mapped again
                # every time, and a draw cost 30-40 % more CPU than in the local pool (measured,
                # benchmarks/bench_campaign.py). None unsets it (the other variables stay). The
                # workers' profiler, which samples the running task every 10 ms, is off too.
                environ = dask.config.get("distributed.nanny.pre-spawn-environ") | {"MALLOC_TRIM_THRESHOLD_": None}
                quiet = {"distributed.worker.profile.enabled": False, "distributed.nanny.pre-spawn-environ": environ}
                with dask.config.set(quiet):
                    self._cluster = LocalCluster(
                        n_workers=self.workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        silence_logs=logging.CRITICAL,
                    )
            self._client = Client(self._cluster or self.scheduler, timeout=self.connect_timeout)
            if self._cluster is not None:
                self._client.register_plugin(_own_workers_plugin())
        except OSError as exc:
            self.__exit__(None, None, None)
            raise InputError(
                f"cannot reach the Dask scheduler at {self.scheduler} within {self.connect_timeout:g} s ({exc}); "
                f"start one with `dask scheduler` and its workers with `dask worker {self.scheduler}`",
                "scheduler",
            ) from None
        except BaseException:
            self.__exit__(None, None, None)
            raise
        self.workers = self._wait_for_workers()
        self._preload()
        return self

    def _preload(self) -> None:
        try:
            self._client.run(_import_modules, PRELOAD)
        except Exception as exc:  # noqa: BLE001 (whatever a worker raised: it cannot run the tasks)
            self.__exit__(None, None, None)
            raise InputError(
                f"the Dask workers at {self.scheduler} cannot import the testbed ({type(exc).__name__}: {exc}); "
                "install this project, the same version, on every worker",
                "scheduler",
            ) from None

    def _wait_for_workers(self) -> int:
        try:
            self._client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            self.__exit__(None, None, None)
            raise InputError(
                f"the Dask scheduler at {self.scheduler} has no worker after {WORKER_WAIT_S:g} s; start one with "
                f"`dask worker {self.scheduler} --nthreads 1`",
                "scheduler",
            ) from None
        info = self._client.scheduler_info()
        return max(1, sum(w.get("nthreads", 1) for w in info["workers"].values()))

    @property
    def client(self):
        """The ``dask.distributed.Client`` (tests use it to find the workers)."""
        return self._client

    def run(
        self, function: Callable[..., Any], tasks: Iterable[tuple], window: int | None = None
    ) -> Iterator[tuple[int, Any]]:
        """As :meth:`testbed.pool.LocalPool.run`; a task's result is released on the cluster once read."""
        from dask.distributed import as_completed
        from distributed.scheduler import KilledWorker

        source = enumerate(tasks)
        futures: dict = {}
        queue = as_completed()
        limit = window or float("inf")

        def fill() -> None:
            while len(futures) < limit:
                item = next(source, None)
                if item is None:
                    return
                fut = self._client.submit(function, *item[1], pure=False)
                futures[fut] = item[0]
                queue.add(fut)

        fill()
        try:
            for fut in queue:
                index = futures.pop(fut)
                try:
                    result = fut.result()
                except KilledWorker as exc:
                    raise WorkerLost(
                        f"the Dask workers running task {index} kept dying ({exc}); the finished results are kept, "
                        "and running it again does the rest",
                        "workers",
                    ) from exc
                fut.release()
                yield index, result
                fill()
        finally:
            for fut in futures:
                fut.cancel()

    def __exit__(self, kind, exc, tb) -> None:
        client, cluster, self._client, self._cluster = self._client, self._cluster, None, None
        with contextlib.suppress(Exception):
            if client is not None:
                client.close(timeout=5)
        with contextlib.suppress(Exception):
            if cluster is not None:
                cluster.close(timeout=10)


def _import_modules(names: tuple[str, ...]) -> None:
    """In a worker: import ``names`` (:data:`PRELOAD`)."""
    for name in names:
        importlib.import_module(name)


def _ignore_ctrl_c() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _own_workers_plugin():
    """A worker plugin for the LocalCluster's own workers: Ctrl-C reaches the whole process group,
    and the client stops its cluster itself, so its workers ignore it (instead of each printing a
    traceback). Workers of a cluster started elsewhere are left as they are."""
    from distributed import WorkerPlugin

    class OwnWorkers(WorkerPlugin):
        name = "testbed-own-workers"

        def setup(self, worker):
            worker.loop.add_callback(_ignore_ctrl_c)

    return OwnWorkers()
