"""Engines: run independent tasks on local worker processes or a Dask distributed cluster."""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from typing import Any

from uavcert.errors import ScenarioError

__all__ = ["default_workers", "process_map", "process_imap", "ProcessImap", "ProcessMap", "execute",
           "restore_malloc_thresholds"]

def default_workers() -> int:
    """Number of usable cores (``os.sched_getaffinity`` where available)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _mp_context() -> Any:
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    return multiprocessing.get_context(method)


def _one_thread_per_worker() -> None:
    """Pool initializer: one BLAS / OpenMP thread in each worker process.

    The workers already share the cores; OpenBLAS's own threads on top of them
    (two per process here, unless ``OPENBLAS_NUM_THREADS`` says otherwise) made each SOS
    program of ``verify corridor`` take about 1.8x as long on 2 cores.
    """
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")  # for libraries loaded later in the worker
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_WATCHDOG_PERIOD = 0.5  # [s]


def _die_with_parent(parent: int, *, prctl: bool = True) -> str:
    """Make this worker process exit when its parent ``parent`` dies, even by SIGKILL.

    On Linux the kernel does it: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` sends the worker
    SIGKILL when the thread that forked it ends (the thread that submitted the first task,
    which holds the pool until it is shut down). The parent may already have died before
    the call, so ``os.getppid()`` is checked right after it. Elsewhere (or if prctl fails,
    or ``prctl=False``) a daemon thread polls ``os.getppid()`` every 0.5 s and ends the
    process with ``os._exit`` once the parent is gone. Returns ``"pdeathsig"`` or
    ``"watchdog"``.
    """
    if prctl and sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            ok = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            ok = False
        if ok:
            if os.getppid() != parent:  # died before the prctl call: nobody would signal us
                os._exit(1)
            return "pdeathsig"

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(_WATCHDOG_PERIOD)
        os._exit(1)

    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=watch, name="uavcert-parent-watchdog", daemon=True).start()
    return "watchdog"


def _init_worker(parent: int) -> None:
    """Pool initializer: die with the parent, leave Ctrl-C to the parent, one BLAS thread.

    A Ctrl-C in a terminal reaches every process of the foreground group; the workers
    ignore it so that the parent decides (:class:`_StopOnInterrupt`).
    """
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _one_thread_per_worker()


def _new_pool(n_workers: int) -> concurrent.futures.ProcessPoolExecutor:
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=n_workers, mp_context=_mp_context(), initializer=_init_worker, initargs=(os.getpid(),)
    )


def _quiet_cancelled(args: Any) -> None:
    """``threading.excepthook`` that drops one known error of a pool's manager thread, and passes the rest on.

    After a first Ctrl-C has cancelled the tasks not yet started, killing the workers makes
    the manager thread mark every pending task failed; on Python 3.11 it calls
    ``set_exception`` on the cancelled futures too, which raises ``InvalidStateError`` and
    printed a traceback after "interrupted". The pool is being torn down: nothing is lost.
    """
    manager = getattr(concurrent.futures.process, "_ExecutorManagerThread", ())
    if isinstance(args.exc_value, concurrent.futures.InvalidStateError) and isinstance(args.thread, manager):
        return
    _EXCEPTHOOK(args)


_EXCEPTHOOK = threading.excepthook
"""The hook :func:`_quiet_cancelled` passes the other errors on to (the one in place when it was installed)."""


def _kill_workers(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Stop a pool at once: SIGKILL its workers (running tasks are lost), cancel the rest."""
    global _EXCEPTHOOK
    if threading.excepthook is not _quiet_cancelled:  # once, in front of whatever hook is there now
        _EXCEPTHOOK, threading.excepthook = threading.excepthook, _quiet_cancelled
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(2.0)


STOP_MESSAGE = (
    "uavcert: stopping: the running tasks finish and are kept, the others are not started; "
    "Ctrl-C again to stop at once"
)


class _StopOnInterrupt:
    """Ctrl-C while local tasks run: the first asks for a clean stop, the second stops at once.

    Installed only in the main thread (where Python delivers signals). The first SIGINT
    prints :data:`STOP_MESSAGE` and sets :attr:`requested`; the caller then starts no new
    task, lets the running ones finish, yields their results, and raises
    ``KeyboardInterrupt``. The second raises ``KeyboardInterrupt`` at once, wherever the
    main thread is; the caller kills its workers.
    """

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None
        self._installed = False

    def _handler(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(f"\n{STOP_MESSAGE}", file=sys.stderr, flush=True)

    def __enter__(self) -> _StopOnInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
            self._installed = True
        return self

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
            self._installed = False


def process_map(workers: int | None = None) -> ProcessMap:
    """A ``map``-like function that runs each call in a pool of worker processes.

    The pool is created per call and uses the ``fork`` start method where available, so
    the workers start with the parent's imports (pydrake, numba kernels) already loaded.
    With one job or one worker it runs in this process. The workers die with this process
    (even by SIGKILL) and ignore Ctrl-C; a Ctrl-C here (or a task that raises) kills them
    at once, since a partial map is of no use.

    Examples
    --------
    >>> process_map(2)(abs, [-1, -2, 3])
    [1, 2, 3]
    """
    return ProcessMap(workers or default_workers())


def process_imap(workers: int | None = None) -> ProcessImap:
    """As :func:`process_map`, but the function yields each result, in order, as soon as it is done.

    So a caller can report progress while the later tasks still run (``verify_region``
    names each chain as it is proved). All tasks are submitted at once; leaving the
    iteration early, a Ctrl-C or a task that raises kills the workers at once. Its
    :meth:`ProcessImap.queue` runs jobs that make further jobs (a failed chain's cuts) over
    one pool.

    Examples
    --------
    >>> list(process_imap(2)(abs, [-1, -2, 3]))
    [1, 2, 3]
    >>> sorted(process_imap(2).queue(abs, [-3], lambda job, r: [job + 1] if job < -1 else []))
    [(-3, 3), (-2, 2), (-1, 1)]
    """
    return ProcessImap(workers or default_workers())


class ProcessImap:
    """The mapper of :func:`process_imap`: ``run(fn, jobs)`` maps, ``run.queue(fn, jobs, follow)`` queues."""

    def __init__(self, workers: int) -> None:
        self.workers = int(workers)

    def __call__(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``fn`` of every item, yielded in the items' order as each is done (see :func:`process_imap`)."""
        jobs = list(items)
        if self.workers <= 1 or len(jobs) <= 1:
            for x in jobs:
                yield fn(x)
            return
        pool = _new_pool(min(self.workers, len(jobs)))
        try:
            futures = [pool.submit(fn, x) for x in jobs]
            for fut in futures:
                yield fut.result()
        except BaseException:  # Ctrl-C, a task raised, or the caller stopped iterating
            _kill_workers(pool)
            raise
        pool.shutdown(wait=True)

    def queue(self, fn: Callable[[Any], Any], jobs: Sequence[Any],
              follow: Callable[[Any, Any], Sequence[Any]]) -> Iterator[tuple[Any, Any]]:
        """``(job, fn(job))`` for the jobs and every job ``follow(job, result)`` makes, yielded as each is done.

        ``follow`` runs here as each result comes (in the order the jobs were given among
        results that come together), and its jobs go to the next free worker at once: a
        job never waits for unrelated ones, as it would between the maps of
        :meth:`__call__`. Leaving the iteration early, a Ctrl-C or a task that raises kills
        the workers at once. With one worker: every job here, first in, first out.
        """
        if self.workers <= 1:
            todo = list(jobs)
            while todo:
                job = todo.pop(0)
                result = fn(job)
                todo += follow(job, result)
                yield job, result
            return
        pool = _new_pool(self.workers)
        try:
            order = itertools.count()
            running = {pool.submit(fn, j): (next(order), j) for j in jobs}
            while running:
                done, _ = concurrent.futures.wait(running, return_when=concurrent.futures.FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: running[f][0]):
                    _, job = running.pop(fut)
                    result = fut.result()
                    for nxt in follow(job, result):
                        running[pool.submit(fn, nxt)] = (next(order), nxt)
                    yield job, result
        except BaseException:  # Ctrl-C, a task raised, or the caller stopped iterating
            _kill_workers(pool)
            raise
        pool.shutdown(wait=True)


class ProcessMap(ProcessImap):
    """The mapper of :func:`process_map`: as :class:`ProcessImap`, the results of a map as one list."""

    def __call__(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:  # type: ignore[override]
        """``fn`` of every item, in order, as one list."""
        return list(super().__call__(fn, items))


def execute(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
) -> Generator[tuple[int, Any, BaseException | None], None, None]:
    """Run ``fn(item)`` for every item and yield ``(index, result, error)`` as each finishes.

    Parameters
    ----------
    fn
        A module-level (picklable) function of one argument.
    items
        Its arguments; keep them small (they travel to the workers).
    workers
        Local worker processes (default: every core); 1 runs in this process, one
        item after the other. Ignored with ``scheduler``.
    scheduler
        Address of a Dask distributed scheduler (``"tcp://host:8786"``); the items are
        submitted with ``Client.submit`` and collected with ``distributed.as_completed``.
        The workers must be able to import uavcert.

    Yields
    ------
    tuple
        ``(index into items, result or None, exception or None)``, in completion order.

    Raises
    ------
    KeyboardInterrupt
        Local tasks, called from the main thread: the first Ctrl-C is a clean stop (no
        new task starts, the running ones finish and are yielded, then this is raised if
        any task was left out); a second Ctrl-C raises it at once and kills the workers.
        The workers ignore Ctrl-C and die with this process, even when it is killed by
        SIGKILL (``prctl(PR_SET_PDEATHSIG)`` on Linux, else a watchdog thread). Close the
        generator (``contextlib.closing``) when not consuming it to the end: that kills
        the workers of the unfinished tasks.

    Examples
    --------
    >>> sorted(r for _, r, _ in execute(abs, [-1, -2], workers=1))
    [1, 2]
    """
    jobs = list(items)
    if scheduler is not None:
        yield from _execute_dask(fn, jobs, scheduler)
        return
    n_workers = workers or default_workers()
    with _StopOnInterrupt() as stop:
        if n_workers <= 1 or len(jobs) <= 1:
            for i, job in enumerate(jobs):
                if stop.requested:
                    raise KeyboardInterrupt
                try:
                    result, error = fn(job), None
                except Exception as exc:  # recorded by the caller, the others go on
                    result, error = None, exc
                yield i, result, error
            return
        yield from _execute_pool(fn, jobs, n_workers, stop)


def _execute_pool(
    fn: Callable[[Any], Any], jobs: list[Any], n_workers: int, stop: _StopOnInterrupt
) -> Iterator[tuple[int, Any, BaseException | None]]:
    pool = _new_pool(min(n_workers, len(jobs)))
    try:
        futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
        waiting = set(futures)
        cancelled = False
        while waiting:
            # A short timeout, so that a first Ctrl-C is acted on while every worker is busy.
            done, waiting = concurrent.futures.wait(waiting, timeout=0.2,
                                                    return_when=concurrent.futures.FIRST_COMPLETED)
            for fut in sorted(done, key=futures.__getitem__):
                if fut.cancelled():
                    continue
                err = fut.exception()
                yield futures[fut], (None if err is not None else fut.result()), err
            if stop.requested and waiting:
                # Not handed to a worker yet: never will be. The running ones (and the few
                # already queued for the workers) finish, and their results are yielded.
                cancelled = any([fut.cancel() for fut in waiting]) or cancelled
                waiting = {f for f in waiting if not f.cancelled()}
        if cancelled:
            raise KeyboardInterrupt  # a clean stop: tasks were left out
    except BaseException:  # a second Ctrl-C, a clean stop, or the caller gave up (GeneratorExit)
        _kill_workers(pool)
        raise
    pool.shutdown(wait=True)


_MALLOC_DONE = False


def restore_malloc_thresholds() -> bool:
    """Give glibc's allocator its dynamic thresholds back in a Dask worker (once per process).

    Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (to hand memory back
    to the OS). Setting that variable also switches off glibc's dynamic mmap threshold, so
    every numpy array over 128 kB is mmapped and unmapped afresh: the simulation's many
    mid-sized arrays then run about 1.45x slower (measured on the campaign tasks). When
    the variable is set this raises the mmap threshold to 32 MiB and the trim threshold to
    64 MiB with ``mallopt``. Returns True if it changed anything (Linux with glibc only).
    """
    global _MALLOC_DONE
    if _MALLOC_DONE or "MALLOC_TRIM_THRESHOLD_" not in os.environ or not sys.platform.startswith("linux"):
        return False
    _MALLOC_DONE = True
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        return bool(libc.mallopt(m_mmap_threshold, 32 * 2**20) and libc.mallopt(m_trim_threshold, 64 * 2**20))
    except (OSError, AttributeError):  # not glibc
        return False


def _execute_dask(
    fn: Callable[[Any], Any], jobs: list[Any], scheduler: str
) -> Iterator[tuple[int, Any, BaseException | None]]:
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the installation
        raise ScenarioError(
            "--scheduler", "", "dask.distributed is not installed (pip install 'uavcert[all]')"
        ) from None
    try:
        client = Client(scheduler, set_as_default=False, timeout="20s")
    except (OSError, TimeoutError) as failure:
        raise ScenarioError("--scheduler", scheduler, f"cannot reach the Dask scheduler ({failure})") from None
    with client:
        futures = [client.submit(fn, job, pure=False) for job in jobs]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures, loop=client.loop):
                try:
                    result, exc = fut.result(), None
                except Exception as e:  # the task raised on the worker, or the worker died
                    result, exc = None, e
                yield index[fut.key], result, exc
        finally:
            client.cancel(futures)
