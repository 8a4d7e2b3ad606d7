"""Executors: where the independent runs of a sweep are computed.

One interface, three implementations:

* :class:`InProcessExecutor` (``--workers 1``): every task in the calling process, in order;
* :class:`PoolExecutor` (``--workers N``, the default of the command line with N the number
  of cores): a local pool of N worker processes (``multiprocessing`` forkserver on Linux);
* :class:`DaskExecutor` (``--scheduler tcp://HOST:PORT`` or ``--scheduler local``): the tasks
  go to a Dask distributed cluster (an existing one, or a local one started for the
  sweep and stopped after it).

An executor only computes: ``fn(context, task)`` for every task, the results streamed back
to the caller (in completion order) as :class:`Done` items. The caller (the runner) stays the
only process writing the results folder and its HDF5 store, so a lost worker never leaves
half a file behind.

Tasks are sent in *chunks* of tasks of the same ``group`` (the runner groups by algorithm
label), by a :class:`TaskQueue` that measures each group's cost from the chunks that come
back and sends the costliest work first, in chunks of about :data:`CHUNK_SECONDS`, single
tasks at the end: the workers finish together. Chunks go out as workers free up (two per
worker in flight). The ``context`` (suite, plant, configuration: what every task shares) is
pickled once per sweep and read once per worker process (the pool: a temporary file, cached by
its token; Dask: scattered to every worker).

A task that raised in a worker, or whose worker died, comes back as a :class:`Done` with
``error`` set: the runner turns it into an error row. The local pool retries the tasks of a
broken pool once on a fresh pool; Dask reschedules the tasks of a lost worker itself, and a
chunk that still fails is sent once more.
"""
from __future__ import annotations

import math
import multiprocessing
import os
import pickle
import tempfile
import threading
import time
import traceback
import uuid
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol

from .errors import UsageError

__all__ = ["Executor", "Done", "InProcessExecutor", "PoolExecutor", "DaskExecutor", "make_executor",
           "TaskQueue", "default_workers", "MAX_CHUNK"]

MAX_CHUNK = 16
"""Most tasks in one chunk (a chunk's results come back together; a lost worker loses one chunk)."""
CHUNK_SECONDS = 0.1
"""Target duration of a chunk of the local pool: long enough for the cost of sending one (about
a millisecond) not to count, short enough for the last chunks to finish together."""
IN_FLIGHT_PER_WORKER = 2
"""Chunks sent ahead per local worker: one running, one queued (the next goes out as soon as
one comes back)."""
TAIL_CHUNKS_PER_WORKER = 4
"""A chunk holds at most the remaining tasks over ``TAIL_CHUNKS_PER_WORKER * workers``: the
chunks shrink to one task as the sweep ends."""


@dataclass
class Done:
    """One finished task: its ``result``, or the ``error`` (one line) that prevented it."""

    task: Any
    result: Any = None
    error: str = ""
    worker: str = ""


class Executor(Protocol):
    """Computes ``fn(context, task)`` for every task; the results stream back as they finish."""

    name: str
    workers: int

    def run(self, fn: Callable[[Any, Any], Any], context: Any, tasks: Sequence[Any],
            group: Callable[[Any], str] = str, warm: Callable[[Any, Any], Any] | None = None) -> Iterator[Done]:
        """Yield one :class:`Done` per task (in completion order).

        ``group(task)`` names the tasks sent together (same compiled kernels); ``warm(context,
        task)``, optional, prepares a worker for a group (the local pool runs it once, before
        forking its workers; the others ignore it).
        """

    def close(self) -> None:
        """Release the workers (a cluster started by the executor is stopped)."""


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


class TaskQueue:
    """The tasks of a sweep, handed out in chunks of one group, the costliest work first.

    The tasks of one group (the runner's groups are algorithms) are taken to cost alike; the
    queue learns that cost from the chunks that come back (:meth:`done`) and schedules the
    longest tasks first, so that the expensive runs never end up alone at the end of a sweep
    (on the 40-run bench workload one yk-fir run costs six observer runs).

    * Every group's first task goes out alone, in the order the groups come in: each group's
      cost is measured early.
    * Then the group of the highest cost per task is served next (longest processing time
      first); a group still unmeasured counts as costly as the costliest measured one.
    * A chunk is about ``chunk_s`` seconds of its group's tasks, at most ``max_chunk`` tasks
      and at most the remaining tasks over ``TAIL_CHUNKS_PER_WORKER * workers`` (at least one):
      the last chunks are single tasks.

    Parameters
    ----------
    tasks : sequence
        The tasks, each handed out exactly once (unless :meth:`put_back`).
    group : callable
        ``group(task)``: the name of the task's group.
    workers : int
        Number of workers served.
    max_chunk : int
        Most tasks per chunk.
    chunk_s : float
        Target seconds of work per chunk.
    """

    def __init__(self, tasks: Sequence[Any], group: Callable[[Any], str], workers: int,
                 max_chunk: int = MAX_CHUNK, chunk_s: float = CHUNK_SECONDS):
        self._groups: dict[str, list] = {}
        for task in tasks:
            self._groups.setdefault(group(task), []).append(task)
        self._group, self.workers, self.max_chunk, self.chunk_s = group, max(1, workers), max(1, max_chunk), chunk_s
        self._cost: dict[str, float] = {}       # measured seconds per task
        self._probed: set[str] = set()          # groups whose first task went out

    def __len__(self) -> int:
        return sum(len(items) for items in self._groups.values())

    def cost(self, name: str) -> float | None:
        """Measured seconds per task of group ``name`` (None until one of its chunks came back)."""
        return self._cost.get(name)

    def next_chunk(self) -> list:
        """The next chunk to send (empty when every task went out)."""
        waiting = [g for g, items in self._groups.items() if items]
        if not waiting:
            return []
        fresh = [g for g in waiting if g not in self._probed]
        if fresh:
            self._probed.add(fresh[0])
            return [self._groups[fresh[0]].pop(0)]
        known = max(self._cost.values(), default=1.0)
        name = max(waiting, key=lambda g: self._cost.get(g, known))   # first of the costliest
        cost = self._cost.get(name)
        size = 1 if cost is None else max(1, math.floor(self.chunk_s / cost)) if cost > 0 else self.max_chunk
        size = min(size, self.max_chunk, max(1, len(self) // (TAIL_CHUNKS_PER_WORKER * self.workers)))
        items = self._groups[name]
        chunk, self._groups[name] = items[:size], items[size:]
        return chunk

    def unprobed(self) -> int:
        """Groups with tasks left whose first task has not gone out yet."""
        return sum(1 for g, items in self._groups.items() if items and g not in self._probed)

    def measured(self) -> bool:
        """Whether every group with tasks left has a measured cost."""
        return all(g in self._cost for g, items in self._groups.items() if items)

    def done(self, chunk: Sequence[Any], elapsed_s: float) -> None:
        """A chunk came back after ``elapsed_s`` seconds of work: the cost of its group."""
        if chunk and elapsed_s >= 0 and math.isfinite(elapsed_s):
            name = self._group(chunk[0])
            per_task = elapsed_s / len(chunk)
            old = self._cost.get(name)
            self._cost[name] = per_task if old is None else 0.5 * (old + per_task)

    def put_back(self, chunk: Sequence[Any]) -> None:
        """Tasks that must go out again (their worker was lost), ahead of their group's others."""
        for task in reversed(list(chunk)):
            self._groups.setdefault(self._group(task), []).insert(0, task)


def _one_line(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" ({os.path.basename(tb[-1].filename)}:{tb[-1].lineno})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}".replace("\n", " ")


def _package_digest() -> str:
    """The digest of the package's source (what a Dask worker runs must be what the caller runs)."""
    from .runner import code_digest   # at call time: the runner imports this module

    return code_digest()


def _worker_id() -> str:
    return f"{os.uname().nodename}:{os.getpid()}"


def _watch_parent(pid: int, period_s: float = 0.5) -> None:
    """Pool-worker initializer: exit as soon as the sweep's process is gone (killed, crashed),
    never lingering as an orphan."""
    def watch():
        while True:
            time.sleep(period_s)
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass

    threading.Thread(target=watch, name="arb-bench-parent-watch", daemon=True).start()


def _run_chunk(fn, context, tasks) -> list[tuple[Any, str]]:
    """Run ``fn(context, task)`` for every task of a chunk; an exception is returned, not raised."""
    out = []
    for task in tasks:
        try:
            out.append((fn(context, task), ""))
        except Exception as exc:  # noqa: BLE001 - becomes the task's error row
            out.append((None, _one_line(exc)))
    return out


_CONTEXTS: OrderedDict[str, Any] = OrderedDict()


def _timed_chunk(fn, context, tasks) -> tuple[str, float, list[tuple[Any, str]]]:
    """The worker, the seconds of work and the results of one chunk."""
    t0 = time.perf_counter()
    results = _run_chunk(fn, context, tasks)
    return _worker_id(), time.perf_counter() - t0, results


def _run_chunk_file(fn, token: str, path: str, tasks) -> tuple[str, float, list[tuple[Any, str]]]:
    """In a pool worker: the context read from its file once per process (cached by token), then
    the chunk."""
    context = _CONTEXTS.get(token)
    if context is None:
        with open(path, "rb") as fh:
            context = pickle.load(fh)
        _CONTEXTS[token] = context
        while len(_CONTEXTS) > 2:
            _CONTEXTS.popitem(last=False)
    return _timed_chunk(fn, context, tasks)


def _run_chunk_dask(fn, context, tasks) -> tuple[str, float, list[tuple[Any, str]]]:
    """On a Dask worker: the context is the scattered object (deserialised once per worker)."""
    return _timed_chunk(fn, context, tasks)


class InProcessExecutor:
    """Every task in the calling process, in the given order (``--workers 1``)."""

    name = "in-process"
    workers = 1

    def run(self, fn, context, tasks, group=str, warm=None) -> Iterator[Done]:
        me = _worker_id()
        for task in tasks:
            (result, error), = _run_chunk(fn, context, [task])
            yield Done(task, result, error, me)

    def close(self) -> None:
        pass


class PoolExecutor:
    """A pool of ``workers`` local processes, kept for the executor's life (kernels stay compiled).

    Parameters
    ----------
    workers : int
        Number of worker processes (at least 1).
    max_chunk : int
        Most tasks per chunk.
    start_method : str, optional
        ``multiprocessing`` start method; default ``forkserver`` where available (the server
        imports the package once; workers start from it without the parent's threads), else
        ``spawn``.
    """

    name = "pool"

    def __init__(self, workers: int, max_chunk: int = MAX_CHUNK, start_method: str | None = None):
        if workers < 1:
            raise UsageError("--workers", str(workers), "a positive number of worker processes")
        self.workers, self.max_chunk = int(workers), int(max_chunk)
        methods = multiprocessing.get_all_start_methods()
        self.start_method = start_method or ("forkserver" if "forkserver" in methods else "spawn")
        self._pool: ProcessPoolExecutor | None = None
        self._warm_file = ""

    def _ensure_pool(self, warm=None, context=None, tasks=(), group=str) -> ProcessPoolExecutor:
        if self._pool is None:
            ctx = multiprocessing.get_context(self.start_method)
            if self.start_method == "forkserver":
                self._start_forkserver(ctx, warm, context, tasks, group)
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                             initializer=_watch_parent, initargs=(os.getpid(),))
        return self._pool

    def _start_forkserver(self, ctx, warm, context, tasks, group) -> None:
        """Start the fork server (once per process) with the package imported and, given ``warm``,
        ``warm(context, task)`` called there for one task of each group: the workers forked from
        it inherit what it compiled."""
        from multiprocessing import forkserver

        if getattr(getattr(forkserver, "_forkserver", None), "_forkserver_pid", None) is not None:
            return   # already running (an earlier pool of this process): its preload stays
        ctx.set_forkserver_preload(["benchmark.runner", "benchmark._warm"])
        if warm is None or not tasks:
            forkserver.ensure_running()
            return
        firsts = list({group(t): t for t in reversed(list(tasks))}.values())[::-1]
        fd, path = tempfile.mkstemp(prefix="arb-bench-warm-", suffix=".pkl")
        try:
            with os.fdopen(fd, "wb") as fh:
                pickle.dump((warm, context, firsts), fh, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # noqa: BLE001 - e.g. an unpicklable context: no head start
            os.unlink(path)
            forkserver.ensure_running()
            return
        os.environ["ARB_POOL_WARM"] = path
        try:
            forkserver.ensure_running()
        finally:
            del os.environ["ARB_POOL_WARM"]
        self._warm_file = path

    def run(self, fn, context, tasks, group=str, warm=None) -> Iterator[Done]:
        """See :class:`Executor`; ``warm(context, task)``, when given, is run once per group in the
        pool's fork server before the workers start (kernels compiled once for all workers).

        The context is pickled once to a temporary file that each worker process reads once; the
        chunks (:class:`TaskQueue`: costliest groups first, single tasks at the end) go out as
        workers free up, two per worker in flight.
        """
        if len(tasks) <= 1 and self._pool is None:   # not worth starting workers for
            yield from InProcessExecutor().run(fn, context, tasks, group)
            return
        token = uuid.uuid4().hex
        fd, path = tempfile.mkstemp(prefix="arb-bench-context-", suffix=".pkl")
        try:
            with os.fdopen(fd, "wb") as fh:
                pickle.dump(context, fh, protocol=pickle.HIGHEST_PROTOCOL)
            queue = TaskQueue(tasks, group, self.workers, self.max_chunk)
            retried = False
            while len(queue):
                pool = self._ensure_pool(warm, context, tasks, group)
                in_flight: dict = {}
                broken = False
                while in_flight or (len(queue) and not broken):
                    while not broken and len(queue) and len(in_flight) < IN_FLIGHT_PER_WORKER * self.workers:
                        chunk = queue.next_chunk()
                        in_flight[pool.submit(_run_chunk_file, fn, token, path, chunk)] = chunk
                    finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                    for future in finished:
                        chunk = in_flight.pop(future)
                        try:
                            worker, elapsed, results = future.result()
                            queue.done(chunk, elapsed)
                        except BrokenProcessPool as exc:
                            broken = True
                            if not retried:   # a worker died: its chunk (and the ones in flight) once more
                                queue.put_back(chunk)
                                continue
                            results, worker = [(None, f"worker process lost ({_one_line(exc)})")] * len(chunk), ""
                        except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be pickled
                            results, worker = [(None, f"worker failed ({_one_line(exc)})")] * len(chunk), ""
                        for task, (result, error) in zip(chunk, results):
                            yield Done(task, result, error, worker)
                if broken:
                    self._shutdown()
                    if retried:   # lost twice: what is left fails
                        while len(queue):
                            for task in queue.next_chunk():
                                yield Done(task, None, "worker process lost (twice)", "")
                    retried = True
        finally:
            os.unlink(path)

    def _shutdown(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._warm_file:
            try:
                os.unlink(self._warm_file)
            except OSError:
                pass
            self._warm_file = ""

    def close(self) -> None:
        self._shutdown()


def _local_cluster(n: int, local_cluster):
    """A Dask cluster of ``n`` single-threaded worker processes on this machine, its scheduler in
    a process of its own (``SubprocessCluster``: in the calling process, as ``LocalCluster`` puts
    it, the scheduler's event loop shares the sweep's interpreter lock; on the 40-run bench
    workload that cost +20 % over the pool against +5 %). ``LocalCluster`` where the former is
    not available (Windows, an older ``distributed``)."""
    try:
        from distributed.deploy.subprocess import SubprocessCluster
    except ImportError:  # pragma: no cover - distributed < 2023.2
        SubprocessCluster = None
    if SubprocessCluster is not None and os.name != "nt":
        return SubprocessCluster(n_workers=n, threads_per_worker=1, dashboard_address=None,
                                 worker_class="distributed.Worker", silence_logs=40,
                                 worker_kwargs={"dashboard": False})
    return local_cluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                         silence_logs=40)


class DaskExecutor:
    """Tasks sent to a Dask distributed cluster.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT`` of a running scheduler, or ``local`` for a cluster of ``workers``
        single-threaded worker processes and a scheduler process on this machine
        (:func:`_local_cluster`; stopped by :meth:`close`).
    workers : int, optional
        Workers of the local cluster (default: the number of cores).
    max_chunk : int
        Most tasks per chunk.
    timeout : float
        Seconds allowed to reach the scheduler.
    """

    name = "dask"

    def __init__(self, address: str, workers: int | None = None, max_chunk: int = MAX_CHUNK,
                 timeout: float = 10.0):
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - a dependency of the package
            raise UsageError("--scheduler", address, "the dask[distributed] package installed") from None
        self.address, self.max_chunk, self._cluster = address, int(max_chunk), None
        self.chunk_s = CHUNK_SECONDS
        try:
            if address == "local":
                n = workers or default_workers()
                self._cluster = _local_cluster(n, LocalCluster)
                self.client = Client(self._cluster, timeout=timeout)
                self.client.wait_for_workers(n, timeout=max(timeout, 60.0))   # they start in parallel
            elif address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
                self.client = Client(address, timeout=timeout)
            else:
                raise UsageError("--scheduler", address, "tcp://HOST:PORT of a Dask scheduler, or 'local'")
        except UsageError:
            raise
        except (OSError, TimeoutError) as exc:
            self.close()
            raise UsageError("--scheduler", address, f"a reachable Dask scheduler ({exc})") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {}))) if workers is None \
            else int(workers)
        self._check_same_code()

    def _check_same_code(self) -> None:
        """Refuse workers running another version of the package (their rows would not be these)."""
        here = _package_digest()
        theirs = self.client.run(_package_digest)
        other = {w: d for w, d in theirs.items() if d != here}
        if other:
            worker, digest = next(iter(other.items()))
            self.close()
            raise UsageError("--scheduler", self.address,
                              f"workers running this version of arb-bench (code digest {here}); worker {worker} "
                              f"runs {digest}")

    def run(self, fn, context, tasks, group=str, warm=None) -> Iterator[Done]:
        """See :class:`Executor`: the context is scattered to every worker once. The chunks come
        from a :class:`TaskQueue` in two waves: each group's first task, then, once every group
        is measured, all the others at once (the scheduler balances them; submitting chunk by
        chunk as results come back costs a client-scheduler-worker round trip per chunk). A
        chunk that fails (its worker lost for good, a cancelled future) is sent once more, on a
        fresh copy of the context; failing again, its tasks are error rows."""
        from distributed import as_completed

        scattered = [self.client.scatter(context, broadcast=True, hash=False)]
        n_workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        queue = TaskQueue(tasks, group, n_workers, self.max_chunk, self.chunk_s)
        futures: dict = {}
        retried: set[int] = set()
        completed = as_completed()

        def send(chunk: list) -> None:
            future = self.client.submit(_run_chunk_dask, fn, scattered[-1], chunk, pure=False)
            futures[future] = chunk
            completed.add(future)

        def submit(every: bool) -> None:
            while queue.unprobed() if not every else len(queue):
                send(queue.next_chunk())

        try:
            submit(every=False)          # the first task of every group
            for future in completed:
                chunk = futures.pop(future)
                try:
                    worker, elapsed, results = future.result()
                    queue.done(chunk, elapsed)
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker after the allowed retries
                    future.release()
                    if id(chunk) not in retried:   # once more (a lost worker can take a task, or the
                        retried.add(id(chunk))     # context's copy, with it): on a fresh copy of the context
                        scattered.append(self.client.scatter(context, broadcast=True, hash=False))
                        send(chunk)
                        continue
                    results, worker = [(None, f"dask task failed ({_one_line(exc)})")] * len(chunk), ""
                future.release()
                if queue.measured() or not futures:
                    submit(every=True)   # the rest, costliest first, sized by the measured costs
                for task, (result, error) in zip(chunk, results):
                    yield Done(task, result, error, worker)
        finally:
            for future in futures:
                future.cancel()
            for ctx in scattered:
                ctx.release()

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor of ``--workers`` / ``--scheduler``: Dask when a scheduler is given, else a
    local pool of ``workers`` processes (default the number of cores), in-process for one."""
    if workers is not None and workers < 1:
        raise UsageError("--workers", str(workers), "a positive number of worker processes")
    if scheduler:
        return DaskExecutor(scheduler, workers)
    n = default_workers() if workers is None else workers
    return InProcessExecutor() if n == 1 else PoolExecutor(n)

