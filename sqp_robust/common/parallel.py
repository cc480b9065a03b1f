"""Where chunks run: this process, a pool of worker processes, or a Dask distributed cluster.

Every backend is a *map-like callable* ``mapper(func, tasks)`` (SciPy's ``workers``
convention) that yields ``func(task)`` for every task **in task order**, lazily: at most
``window`` tasks are in flight, so a caller that folds the results as they come
(:func:`sqp_robust.analysis.montecarlo.aggregate`) holds O(window) results, never all of them.

* ``workers=1``: the built-in :func:`map`, in this process.
* ``workers=N`` (``-1``: every core): :class:`ProcessMap`, a
  :class:`concurrent.futures.ProcessPoolExecutor` on the ``forkserver`` context (``spawn``
  where there is none; never ``fork``, which would copy the caller's threads and locks).
* ``DaskMap(address)``: a Dask ``distributed`` cluster started by the user
  (``dask scheduler`` / ``dask worker``; docs/scale-out.md).  Needs the optional extra
  ``pip install 'sqp-robust[distributed]'``.

Lost workers: results are keyed by task index and each index is yielded exactly once.  A
process pool whose worker dies is replaced and every task that was in flight is submitted
again; Dask reschedules the tasks of a dead worker itself (``distributed.scheduler.
allowed-failures``), and a task it gives up on (``KilledWorker``) is resubmitted here.  After
``retries`` lost attempts of one task the run stops with :class:`BackendError`.  An exception
raised *by* a task is not a lost worker: it is re-raised at once.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import uuid
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator, Optional

from sqp_robust.common.version import VERSION

RETRIES = 3                   # lost-worker attempts of one task before giving up
WINDOW_PER_WORKER = 2         # tasks in flight per worker


class BackendError(RuntimeError):
    """A backend cannot be used or keeps losing a task (one line, names the option)."""


def worker_count(workers) -> int:
    """Number of workers of a ``workers`` argument: an int ≥ 1, −1 (every core), or a
    map-like callable (its ``n_workers`` attribute if it has one, else 1)."""
    if callable(workers):
        return int(getattr(workers, "n_workers", 1))
    if isinstance(workers, bool) or not isinstance(workers, int) or \
            not (workers >= 1 or workers == -1):
        raise ValueError(f"workers must be a positive integer, -1 (every core) or a map-like "
                         f"callable, got {workers!r}")
    return (os.cpu_count() or 1) if workers == -1 else workers


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the platform has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def describe(workers) -> str:
    """Where ``workers`` runs chunks, for the log line."""
    if callable(workers):
        return getattr(workers, "description", "the given map")
    n = worker_count(workers)
    return "this process" if n == 1 else f"{n} worker processes"


@contextmanager
def executor(workers=1, scheduler: Optional[str] = None):
    """The map-like callable for ``workers`` (or a Dask cluster at ``scheduler``), closed on
    exit.  A callable ``workers`` is used as it is (and not closed)."""
    if scheduler is not None:
        with DaskMap(scheduler) as mapper:
            yield mapper
        return
    if callable(workers):
        yield workers
        return
    n = worker_count(workers)
    if n == 1:
        yield map
        return
    with ProcessMap(n) as mapper:
        yield mapper


# ---------------------------------------------------------------------------------------
# the ordered, bounded stream shared by the backends

def ordered_stream(backend, func: Callable, tasks: Iterable, window: int,
                   retries: int = RETRIES) -> Iterator:
    """Yield ``func(task)`` for each task in order, with at most ``window`` submitted and not
    yet yielded.  ``backend`` has ``submit(func, task, index)``, ``wait_any(futures)``,
    ``is_lost(exc)`` and ``recover()`` → True if every task in flight must be resubmitted."""
    source = enumerate(tasks)
    flight: dict[int, list] = {}          # index → [task, future, lost attempts]
    ready: dict[int, object] = {}
    head, exhausted = 0, False
    while True:
        while not exhausted and len(flight) + len(ready) < max(window, 1):
            item = next(source, None)
            if item is None:
                exhausted = True
                break
            flight[item[0]] = [item[1], backend.submit(func, item[1], item[0]), 0]
        if head in ready:
            yield ready.pop(head)
            head += 1
            continue
        if not flight:
            return
        backend.wait_any([entry[1] for entry in flight.values()])
        lost = _collect(backend, flight, ready)
        if lost:
            _resubmit(backend, func, flight, lost, retries)


def _collect(backend, flight: dict, ready: dict) -> list[int]:
    """Move finished tasks to ``ready``; return the indices whose worker was lost."""
    lost = []
    for index, (task, future, _) in list(flight.items()):
        if not future.done():
            continue
        exc = future.exception()
        if exc is None:
            ready[index] = future.result()
            del flight[index]
        elif backend.is_lost(exc):
            lost.append(index)
        else:
            raise exc
    return lost


def _resubmit(backend, func, flight: dict, lost: list[int], retries: int) -> None:
    again = list(flight) if backend.recover() else lost
    for index in again:
        entry = flight[index]
        entry[2] += index in lost
        if entry[2] > retries:
            raise BackendError(f"task {index} lost its worker {entry[2]} times; giving up")
        entry[1] = backend.submit(func, entry[0], index)


# ---------------------------------------------------------------------------------------
# worker processes on this machine

def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the coordinator (which shuts them down)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def process_context():
    """forkserver where the platform has it, else spawn (never fork)."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


class ProcessMap:
    """Map-like over ``n_workers`` worker processes (ordered, bounded, lost workers re-run)."""

    def __init__(self, n_workers: int, window: Optional[int] = None, retries: int = RETRIES):
        self.n_workers = int(n_workers)
        self.window = window or WINDOW_PER_WORKER * self.n_workers
        self.retries = retries
        self.description = f"{self.n_workers} worker processes"
        self._pool: Optional[cf.ProcessPoolExecutor] = None

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.n_workers, mp_context=process_context(),
                                      initializer=_ignore_sigint)

    # backend protocol ---------------------------------------------------------------
    def submit(self, func, task, index):
        if self._pool is None:
            self._pool = self._new_pool()
        return self._pool.submit(func, task)

    @staticmethod
    def wait_any(futures) -> None:
        cf.wait(futures, return_when=cf.FIRST_COMPLETED)

    @staticmethod
    def is_lost(exc: BaseException) -> bool:
        return isinstance(exc, cf.process.BrokenProcessPool)

    def recover(self) -> bool:
        """A broken pool fails every task in it: replace it and resubmit them all."""
        self.close()
        return True

    # map-like ----------------------------------------------------------------------
    def __call__(self, func: Callable, tasks: Iterable) -> Iterator:
        return ordered_stream(self, func, tasks, self.window, self.retries)

    def close(self) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:          # do not wait for chunks nobody will read
            if proc.is_alive():
                proc.terminate()
        for proc in processes:
            proc.join(timeout=5)

    def __enter__(self) -> "ProcessMap":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------------------------
# a Dask distributed cluster

def _distributed():
    try:
        import distributed
    except ImportError:
        raise BackendError("--scheduler needs Dask distributed: pip install "
                           "'sqp-robust[distributed]'") from None
    return distributed


def _worker_version() -> str:
    return VERSION


class DaskMap:
    """Map-like on a Dask distributed cluster: a scheduler address (``tcp://host:8786``) or
    an existing ``distributed.Client`` (not closed here)."""

    def __init__(self, scheduler, window: Optional[int] = None, retries: int = RETRIES,
                 timeout: Optional[float] = None):
        from sqp_robust.common.scheduler import (
            SchedulerError,
            probe_scheduler,
            scheduler_address,
            scheduler_timeout,
        )

        dist = _distributed()
        self._dist, self.retries, self._own = dist, retries, isinstance(scheduler, str)
        self.client = None
        if self._own:
            try:
                timeout = scheduler_timeout() if timeout is None else timeout
                address = scheduler_address(scheduler)
                probe_scheduler(dist, address, timeout)
            except SchedulerError as exc:
                raise BackendError(str(exc)) from None
            try:
                self.client = dist.Client(address, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise BackendError(f"--scheduler: cannot connect to {address}: "
                                   f"{' '.join(str(exc).split())}") from None
        else:
            self.client = scheduler
        self._check_workers()
        self.n_workers = max(1, sum(self.client.nthreads().values()))
        self.window = window or WINDOW_PER_WORKER * self.n_workers
        self.description = f"the Dask cluster at {self.client.scheduler.address} " \
                           f"({self.n_workers} worker threads)"
        self._run = uuid.uuid4().hex[:8]

    def _check_workers(self) -> None:

        try:
            versions = self.client.run(_worker_version)
        except Exception as exc:  # noqa: BLE001 - a worker without sqp_robust, say so
            self.close()
            raise BackendError(f"--scheduler: a worker cannot run sqp_robust (install it on "
                               f"every worker): {type(exc).__name__}: {exc}") from None
        if not versions:
            self.close()
            raise BackendError("--scheduler: the cluster has no workers (start `dask worker "
                               "ADDRESS`)")
        wrong = {w: v for w, v in versions.items() if v != VERSION}
        if wrong:
            self.close()
            raise BackendError(f"--scheduler: workers run other sqp_robust versions "
                               f"{sorted(set(wrong.values()))} than {VERSION}")

    # backend protocol ---------------------------------------------------------------
    def submit(self, func, task, index):
        return self.client.submit(func, task, key=f"sqp-robust-{self._run}-{index}", pure=False)

    def wait_any(self, futures) -> None:
        with self.client.as_current():
            self._dist.wait(futures, return_when="FIRST_COMPLETED")

    def is_lost(self, exc: BaseException) -> bool:
        return isinstance(exc, self._dist.KilledWorker)

    def recover(self) -> bool:
        """Dask replaces dead workers itself; only the tasks it gave up on are resubmitted."""
        self._run = uuid.uuid4().hex[:8]          # fresh keys for the resubmitted tasks
        return False

    # map-like ----------------------------------------------------------------------
    def __call__(self, func: Callable, tasks: Iterable) -> Iterator:
        stream = ordered_stream(self, func, tasks, self.window, self.retries)
        while True:
            try:
                item = next(stream)
            except StopIteration:
                return
            except Exception as exc:
                if self.lost(exc):
                    raise BackendError(f"--scheduler: lost the Dask scheduler at "
                                       f"{self.address} mid-run (its tasks were cancelled)"
                                       ) from None
                raise
            yield item

    @property
    def address(self) -> str:
        scheduler = getattr(self.client, "scheduler", None)
        return getattr(scheduler, "address", None) or "the given client"

    def lost(self, exc: BaseException) -> bool:
        """Whether ``exc`` means the cluster went away (tasks cancelled, the connection
        closed), not that a task raised it.  A closed comm says so by itself: the client may
        not have noticed yet (its status still "running" — a race that a scheduler killed
        mid-sweep hit, exit 3 instead of 2)."""
        if isinstance(exc, (cf.CancelledError, self._dist.comm.CommClosedError)):
            return True
        return isinstance(exc, (OSError, TimeoutError)) and \
            getattr(self.client, "status", "running") != "running"

    def close(self) -> None:
        if self._own and self.client is not None:
            client, self.client = self.client, None
            try:
                client.close(timeout=2)
            except Exception:  # noqa: BLE001 - a cluster already gone: nothing to close
                pass

    def __enter__(self) -> "DaskMap":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
