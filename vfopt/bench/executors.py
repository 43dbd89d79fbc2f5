"""Where tasks run: this process, a local process pool, or a Dask cluster, behind one seam.

The benchmark runner and the experiment scripts hand picklable tasks to a
``concurrent.futures.Executor`` and get their results back; which executor is a choice
(:class:`ExecutorSpec`, ``--executor local|dask`` on the command line):

==========================  ======================================================================
spec                        the executor
==========================  ======================================================================
``local``, ``jobs = 0``     this process (:class:`InlineExecutor`: ``submit`` runs the call)
``local``, ``jobs = J``     ``ProcessPoolExecutor(J)``; the workers ignore Ctrl-C (the parent stops them)
``dask``, no scheduler      a ``distributed.LocalCluster`` of J worker processes of one thread each,
                            listening on 127.0.0.1 only, with its dashboard on 127.0.0.1:8787 (or the
                            next free port when that one is taken)
``dask``, ``scheduler``     a ``distributed.Client`` connected to a running scheduler (``dask scheduler``
                            + ``dask worker``, or dask-jobqueue on SLURM); J is ignored, the cluster's
                            worker threads are the slots
==========================  ======================================================================

:func:`open_workers` opens one as a context manager (a :class:`Workers`), and closes it,
LocalCluster included, however the block ends. A :class:`Workers` also says how many
tasks can run at once (:meth:`Workers.slots`, to keep enough but not too many in flight)
and whether an exception means that the worker process running the task died
(:meth:`Workers.lost`): a crash in a local pool breaks the whole pool (every task in
flight is lost, :attr:`Workers.shared_fate`, and :meth:`Workers.restart` makes a new one);
on Dask the scheduler itself retries the tasks of a lost worker on the others and gives up
on a task (``KilledWorker``) only when it has killed ``distributed.scheduler.allowed-failures``
+ 1 workers.

Dask workers with more than one thread run several tasks in one process: the per-task
memory figures (``peak_rss_mb``) then mix those tasks, and CPU-bound Python
runs no faster. Start remote workers with ``--nthreads 1`` (docs/cluster.md); a warning
says so otherwise.
"""

from __future__ import annotations

import enum
import importlib.util
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Executor, Future, InvalidStateError, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from types import MappingProxyType
from typing import Any, Protocol

from vfopt.errors import ConfigError

logger = logging.getLogger(__name__)

LOCAL_DASHBOARD = "127.0.0.1:8787"
"""Where a LocalCluster serves its dashboard (Dask takes the next free port if this one is busy)."""


LOCAL_CLUSTER_CONFIG: Mapping[str, object] = MappingProxyType({
    # Dask's statistical profiler samples every worker thread's stack every 10 ms: CPU time and the GIL taken
    # from the runs, for a profile of the harness nobody asked for.
    "distributed.worker.profile.enabled": False,
    # Housekeeping timers of every server (the scheduler, each nanny, each worker): an event-loop tick every
    # 20 ms, psutil's system figures every 500 ms, the memory monitor every 100 ms. Idle, a 2-worker
    # LocalCluster took 0.12 CPU-s per s with them (6 % of a 2-core machine, taken from the runs), 0.016 with
    # these; the dashboard's CPU and memory plots update every 5 s instead, the memory limit is checked every
    # 1 s, and an event loop blocked for over 3 s (distributed.admin.tick.limit) is still reported.
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    # Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536: glibc then hands freed memory back to the system
    # at every free of 64 KiB, and takes it again for the next run's arrays; the same chunks of 20 runs took
    # 1.00 to 1.06 times as long in such a worker as in a local pool's, 0.93 to 1.00 times without it (one worker
    # each, alternating). The workers keep the allocator's default, as the local pool's do (Dask's
    # OMP_NUM_THREADS=1 and the like stay).
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
})
"""Dask settings of the LocalCluster :func:`open_workers` starts; ``docs/dask-workers.yaml`` holds the same for
the scheduler and workers of other clusters (``DASK_CONFIG``, docs/cluster.md; a test keeps the two equal)."""


class ExecutorKind(enum.Enum):
    """Which executor runs the tasks."""

    LOCAL = "local"
    DASK = "dask"


@dataclass(frozen=True, slots=True)
class ExecutorSpec:
    """Which executor and how big: ``--executor``, ``--jobs``, ``--scheduler``.

    ``jobs``: local worker processes (0: this process), or the LocalCluster's workers
    (``dask`` without a scheduler; at least 1). ``scheduler``: the address of a running
    Dask scheduler (``dask`` only). ``dashboard``: the LocalCluster's dashboard address
    (None: no dashboard). ``connect_timeout_s``: how long to try to reach the scheduler.
    """

    kind: ExecutorKind = ExecutorKind.LOCAL
    jobs: int = field(default_factory=lambda: os.cpu_count() or 1)
    scheduler: str | None = None
    dashboard: str | None = LOCAL_DASHBOARD
    connect_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        if not isinstance(self.kind, ExecutorKind):
            raise ConfigError(f"expected an executor kind, found {self.kind!r}", source="--executor")
        if isinstance(self.jobs, bool) or not isinstance(self.jobs, int) or self.jobs < 0:
            raise ConfigError(f"expected an integer number of jobs >= 0, found {self.jobs!r}", source="--jobs")
        if self.kind is ExecutorKind.DASK and self.scheduler is None and self.jobs < 1:
            raise ConfigError(f"expected at least 1 job for a Dask LocalCluster, found {self.jobs}", source="--jobs")
        if self.scheduler is not None and self.kind is not ExecutorKind.DASK:
            raise ConfigError(f"expected --executor dask with a scheduler address, found --executor "
                              f"{self.kind.value}", source="--scheduler")
        if self.scheduler is not None and not self.scheduler.strip():
            raise ConfigError("expected a scheduler address (tcp://HOST:PORT), found an empty one",
                              source="--scheduler")
        if not (math.isfinite(self.connect_timeout_s) and self.connect_timeout_s > 0):
            raise ConfigError(f"expected a timeout > 0 s, found {self.connect_timeout_s!r}", source="<api>")

    @classmethod
    def parse(cls, executor: str, jobs: int, scheduler: str | None = None) -> ExecutorSpec:
        """From the command-line spellings: ``--executor local|dask``, ``--jobs``, ``--scheduler``."""
        try:
            kind = ExecutorKind(executor)
        except ValueError:
            names = "|".join(k.value for k in ExecutorKind)
            raise ConfigError(f"expected {names}, found {executor!r}", source="--executor") from None
        return cls(kind, jobs, scheduler)


class Workers(Protocol):
    """An open executor and what the runner needs to know about it."""

    executor: Executor
    description: str  # for messages: "2 local worker processes", "Dask scheduler tcp://..."
    dashboard_link: str | None  # the Dask dashboard, when there is one
    shared_fate: bool  # a lost worker loses every task in flight (a broken process pool)

    def slots(self) -> int:
        """How many tasks can run at the same time now (at least 1)."""
        ...

    def dispatch_s(self) -> float | None:
        """The executor's own cost of one task: sending it and getting its result back, in seconds;
        None: not known beforehand (a Dask cluster), the runner measures it on the chunks it sends."""
        ...

    def lost(self, exc: BaseException) -> bool:
        """Whether ``exc``, raised by a task's future, means its worker process died."""
        ...

    def restart(self) -> None:
        """After a loss with shared fate: a fresh executor in place of the broken one."""
        ...

    def stop(self) -> None:
        """Stop now (Ctrl-C): cancel what is queued, end what runs where that is possible."""
        ...


class InlineExecutor(Executor):
    """Runs each call in ``submit``, in this process (``--jobs 0``: debugging, tests).

    An exception of the call is the future's; KeyboardInterrupt (and other BaseExceptions
    that are not Exceptions) propagate from ``submit``.
    """

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        future: Future[Any] = Future()
        future.set_running_or_notify_cancel()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:
            future.set_exception(exc)
        return future


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C reaches the parent, which stops the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def dask_setup(worker: object) -> None:
    """Dask preload of the LocalCluster's workers (this module): they ignore Ctrl-C, as the local pool's do,
    and import what a benchmark's tasks run (:mod:`vfopt.bench.worker`, the planners, numpy) while they start.

    Ctrl-C in a terminal signals the whole process group; the parent closes the cluster. A local pool's
    workers are forked from a parent that has imported all of it; a Dask worker starts bare, and its
    first chunk waited 0.5 to 1 s for the imports inside the timed run loop.
    """
    _ignore_sigint()
    importlib.import_module("vfopt.bench.worker")


class _InProcess:
    shared_fate = False

    def __init__(self) -> None:
        self.executor: Executor = InlineExecutor()
        self.description = "this process"
        self.dashboard_link: str | None = None

    def slots(self) -> int:
        return 1

    def dispatch_s(self) -> float:
        return 0.0

    def lost(self, exc: BaseException) -> bool:
        return False

    def restart(self) -> None:
        pass

    def stop(self) -> None:
        pass


class _LocalPool:
    shared_fate = True

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self.dashboard_link: str | None = None
        self.description = f"{jobs} local worker process{'es' if jobs != 1 else ''}"
        self.executor: Executor = self._new()

    def _new(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.jobs, initializer=_ignore_sigint)

    def slots(self) -> int:
        return self.jobs

    def dispatch_s(self) -> float:
        return 0.0  # a pipe to a forked process: 0.4 ms for an empty chunk, negligible next to a run

    def lost(self, exc: BaseException) -> bool:
        return isinstance(exc, BrokenProcessPool)

    def restart(self) -> None:
        self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = self._new()

    def stop(self) -> None:
        pool = self.executor
        manager = getattr(pool, "_executor_manager_thread", None)
        previous = threading.excepthook
        threading.excepthook = partial(_quiet_cancelled_race, previous)
        try:
            terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
            if callable(terminate):
                terminate()
            else:
                for process in list((getattr(pool, "_processes", None) or {}).values()):
                    process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            if isinstance(manager, threading.Thread):
                manager.join(timeout=5.0)  # it marks the pool broken and ends, inside the quiet window
        finally:
            threading.excepthook = previous


def _quiet_cancelled_race(previous: Callable[[Any], object], args: Any) -> None:
    """The excepthook while a pool is stopped: CPython < 3.12's pool manager, finding its workers
    gone, sets BrokenProcessPool on futures Ctrl-C already cancelled and dies printing an
    InvalidStateError traceback; that one is expected and dropped, any other is reported."""
    if isinstance(args.exc_value, InvalidStateError) and "CANCELLED" in str(args.exc_value):
        return
    previous(args)


class _Dask:
    """A distributed.Client (on a LocalCluster it started, or on a running scheduler)."""

    shared_fate = False
    _REFRESH_S = 2.0

    def __init__(self, client: Any, description: str, dashboard_link: str | None) -> None:
        from distributed import KilledWorker

        self.client = client
        self._killed = KilledWorker
        self.description = description
        self.dashboard_link = dashboard_link
        # pure=False: every submission is a new task, also a retry with the arguments of a failed one.
        self.executor: Executor = client.get_executor(pure=False)
        self._slots = 1
        self._checked = -math.inf
        self._warned = False

    def slots(self) -> int:
        now = time.monotonic()
        if now - self._checked >= self._REFRESH_S:  # workers come and go (dask-jobqueue, adaptive clusters)
            self._checked = now
            threads = dict(self.client.nthreads())
            self._slots = max(1, sum(threads.values()))
            if not self._warned and any(n > 1 for n in threads.values()):
                self._warned = True
                logger.warning("%s: workers with more than one thread (%s): per-run memory figures mix the runs "
                               "of one process; start workers with --nthreads 1", self.description,
                               ", ".join(f"{a} {n}" for a, n in sorted(threads.items()) if n > 1))
        return self._slots

    def dispatch_s(self) -> float | None:
        """Unknown here: 15 to 35 ms through a LocalCluster on this project's 2-core machine, against 0.4 ms
        for the local pool; the runner measures it on its chunks and makes them large enough to spread it
        (:mod:`vfopt.bench.runner`)."""
        return None

    def lost(self, exc: BaseException) -> bool:
        return isinstance(exc, self._killed)

    def restart(self) -> None:
        pass

    def stop(self) -> None:
        self.executor.shutdown(wait=False)  # cancels this client's futures; running tasks end on their own


@contextmanager
def open_workers(spec: ExecutorSpec) -> Iterator[Workers]:
    """The executor of ``spec``, open for the ``with`` block and closed after it.

    Raises :class:`ConfigError` when Dask is not installed (naming the extra) or the
    scheduler cannot be reached within ``spec.connect_timeout_s`` (naming the address).
    """
    if spec.kind is ExecutorKind.LOCAL:
        if spec.jobs == 0:
            yield _InProcess()
            return
        pool = _LocalPool(spec.jobs)
        try:
            yield pool
        except BaseException:
            pool.stop()
            raise
        pool.executor.shutdown(wait=True)
        return
    with _dask_client(spec) as workers:
        try:
            yield workers
        except BaseException:
            workers.stop()
            raise


@contextmanager
def _dask_client(spec: ExecutorSpec) -> Iterator[_Dask]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("Dask is not installed: pip install 'vfopt[cluster]'", source="--executor") from None
    timeout = f"{spec.connect_timeout_s}s"
    if spec.scheduler is not None:
        try:
            client = Client(spec.scheduler, timeout=timeout, set_as_default=False)
        except Exception as exc:  # OSError (refused, timed out), ValueError (a malformed address), ...
            raise ConfigError(f"expected a Dask scheduler at {spec.scheduler!r} within {spec.connect_timeout_s:g} s, "
                              f"found none ({type(exc).__name__}: {exc})", source="--scheduler") from None
        try:
            yield _Dask(client, f"Dask scheduler {spec.scheduler}", client.dashboard_link)
        finally:
            client.close()
        return
    import dask

    # The nannies hand this config to the workers; the scheduler and the nannies run in this process.
    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        cluster = LocalCluster(
            n_workers=spec.jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=spec.dashboard, silence_logs=logging.ERROR, preload=[__name__],
        )
    try:
        client = Client(cluster, set_as_default=False)
        try:
            served = spec.dashboard is not None and importlib.util.find_spec("bokeh") is not None
            link = client.dashboard_link if served else None  # without bokeh, Dask serves no dashboard
            yield _Dask(client, f"Dask LocalCluster of {spec.jobs} worker{'s' if spec.jobs != 1 else ''} "
                                f"({cluster.scheduler_address})", link)
        finally:
            client.close()
    finally:
        cluster.close()
