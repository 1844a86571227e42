"""Running many independent jobs: local worker processes (and, later, a distributed engine).

The rest of the package never starts processes itself; it takes a ``mapper`` (a function
like ``map``) and this module supplies real ones.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

__all__ = ["process_map", "default_workers"]


def default_workers() -> int:
    """Number of usable cores (``os.sched_getaffinity`` where available)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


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
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        ctx = multiprocessing.get_context(method)
        with ProcessPoolExecutor(max_workers=min(n_workers, len(jobs)), mp_context=ctx) as pool:
            return list(pool.map(fn, jobs))

    return run
