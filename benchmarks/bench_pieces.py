"""``pieces.split_unposed``: the posedness checks in this process against mapped over two workers.

For each forest, X0's pieces by passing class (``passing_pieces``, paper preset) are
halved and cut where their tubes cannot be posed; each check plans a piece's tubes from
its true-loop runs (about a second). The baseline makes them here one after another (as
before 2026-12-18), the other maps each level of halves or cells over two worker
processes. Alternately, best of ``--repeats``; the pieces and boxes left out must agree.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_pieces.py [--only forest3-straddled 5:3]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from _common import print_ratios, scenario  # noqa: E402

from uavcert.campaign import process_map  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402
from uavcert.pieces import passing_pieces, split_unposed  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["forest3-straddled", "5:3", "4:5", "3:1"])
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    opts = CellOptions.paper()
    for name in args.only:
        sc = scenario(name)
        pieces, _ = passing_pieces(sc, opts)
        runs = {"checks in this process (baseline)": None, "checks mapped over 2 workers": process_map(2)}
        best, answers = {k: float("inf") for k in runs}, {}
        for _ in range(args.repeats):
            for label, run in runs.items():
                t0 = time.perf_counter()
                answers[label] = split_unposed(sc, pieces, opts, run)
                best[label] = min(best[label], time.perf_counter() - t0)
        first = next(iter(answers.values()))
        assert all(a == first for a in answers.values()), "the answers differ"
        print(f"\n{sc.name}: {len(pieces)} pieces -> {len(first[0])} ({len(first[1])} boxes left out)")
        print_ratios("split_unposed", best)


if __name__ == "__main__":
    main()
