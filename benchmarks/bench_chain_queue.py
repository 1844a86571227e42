"""Chains started on the next free worker (the chains' queue) against rounds of maps.

For each forest, :func:`uavcert.region.verify_region` with the paper preset and two
worker processes: first through a map-only mapper (the baseline: ``process_imap(2)``
without its queue, so the chains go in rounds, X0's pieces and the side-cell search in
one map, then each round of side chains and cuts in the next), then through
``process_imap(2)`` itself (each chain, cut or side chain starts as soon as a worker is
free), in the same process. The answers must agree (status, coverage, safe fraction,
chains in order with their answers, true-loop counts, boxes left out).

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_chain_queue.py [--only 3:1 5:3]
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from _common import region_answer, scenario  # noqa: E402

from uavcert import region  # noqa: E402
from uavcert.campaign import process_imap  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402


def map_only(workers: int) -> Callable[[Callable[[Any], Any], Sequence[Any]], Iterator[Any]]:
    """``process_imap(workers)`` as a plain function: no ``queue``, so the region stages go in rounds of maps."""
    lazy = process_imap(workers)

    def run(fn: Callable[[Any], Any], jobs: Sequence[Any]) -> Iterator[Any]:
        return lazy(fn, jobs)

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["3:1", "5:3"], help="forests: built-in names or K:SEED")
    args = ap.parse_args()
    print("| forest | chains | status | X0 coverage [95 %] | chains proved | time [s] | x baseline |\n"
          "|---|---|---|---|---|---|---|")
    for name in args.only:
        sc = scenario(name)
        answers, base = [], None
        for label, mapper in (("rounds of maps (baseline)", map_only(2)), ("queue", process_imap(2))):
            r = region.verify_region(sc, CellOptions.paper(), mapper=mapper)
            base = base or r.seconds
            lo, hi = r.coverage_interval
            answers.append(region_answer(r))
            print(f"| {sc.name} | {label} | {r.status} | {r.coverage:.3f} [{lo:.3f}, {hi:.3f}] | "
                  f"{sum(c.certified for c in r.chains)}/{len(r.chains)} | {r.seconds:.0f} | "
                  f"{r.seconds / base:.2f} |", flush=True)
        assert answers[0] == answers[1], f"{sc.name}: the answers differ"


if __name__ == "__main__":
    main()
