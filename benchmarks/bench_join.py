"""Joined pieces (``CellOptions.join``): one chain per touching passing class against one chain per box.

For each forest, :func:`uavcert.region.verify_region` with the paper preset and two
worker processes, first with ``join=False`` (one chain per box, as before 2026-12-18: the
baseline), then with the default ``join=True``, in the same process. Prints per run the
status, the X0 coverage with its 95 % interval, chains proved / chained, the chains'
worker time and the whole verification's time, and the time as a ratio to the baseline.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_join.py [--only 3:1 4:5] [--true-loop 10000]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from _common import scenario  # noqa: E402

from uavcert.campaign import process_map  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402
from uavcert.region import verify_region  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["3:1", "4:5"], help="forests: built-in names or K:SEED")
    ap.add_argument("--true-loop", type=int, default=10000, help="true-loop runs from the certified set")
    args = ap.parse_args()
    print("| forest | pieces | status | X0 coverage [95 %] | chains proved | chains' worker time [s] | time [s] | "
          "x baseline |\n|---|---|---|---|---|---|---|---|")
    for name in args.only:
        sc = scenario(name)
        base = None
        for join in (False, True):
            r = verify_region(sc, CellOptions.paper(join=join, true_loop=args.true_loop), mapper=process_map(2))
            base = base or r.seconds
            lo, hi = r.coverage_interval
            joined = sum(1 for c in r.chains if c.piece.parts)
            what = f"joined ({joined} joined chain{'s' * (joined != 1)})" if join else "a chain per box (baseline)"
            print(f"| {sc.name} | {what} | {r.status} | {r.coverage:.3f} [{lo:.3f}, {hi:.3f}] | "
                  f"{sum(c.certified for c in r.chains)}/{len(r.chains)} | {sum(c.seconds for c in r.chains):.0f} | "
                  f"{r.seconds:.0f} | {r.seconds / base:.2f} |", flush=True)


if __name__ == "__main__":
    main()
