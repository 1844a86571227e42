"""Engines: run independent tasks on local worker processes or a Dask distributed cluster."""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from uavcert.errors import ScenarioError

__all__ = ["default_workers", "process_map", "execute", "restore_malloc_thresholds"]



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


def process_map(workers: int | None = None) -> Callable[[Callable[[Any], Any], Sequence[Any]], list[Any]]:
    """A ``map``-like function that runs each call in a pool of worker processes.

    The pool is created per call and uses the ``fork`` start method where available, so
    the workers start with the parent's imports (pydrake, numba kernels) already loaded.
    With one job or one worker it runs in this process.

    Examples
    --------
    >>> process_map(2)(abs, [-1, -2, 3])
    [1, 2, 3]
    """
    n_workers = workers or default_workers()

    def run(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        jobs = list(items)
        if n_workers <= 1 or len(jobs) <= 1:
            return [fn(x) for x in jobs]
        with concurrent.futures.ProcessPoolExecutor(
            max_workers=min(n_workers, len(jobs)), mp_context=_mp_context(), initializer=_one_thread_per_worker
        ) as pool:
            return list(pool.map(fn, jobs))

    return run


def execute(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
) -> Iterator[tuple[int, Any, BaseException | None]]:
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
    if n_workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            try:
                yield i, fn(job), None
            except Exception as exc:  # recorded by the caller, the others go on
                yield i, None, exc
        return
    with concurrent.futures.ProcessPoolExecutor(
        max_workers=min(n_workers, len(jobs)), mp_context=_mp_context(), initializer=_one_thread_per_worker
    ) as pool:
        futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
        try:
            for fut in concurrent.futures.as_completed(futures):
                err = fut.exception()
                yield futures[fut], (None if err is not None else fut.result()), err
        finally:
            for fut in futures:
                fut.cancel()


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
