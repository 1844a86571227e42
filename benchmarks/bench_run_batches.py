"""The classification's true-loop runs in a few batches against a simulation per grid cell and per octant.

For each forest, with the paper preset and two worker processes: ``passing_pieces`` (X0's
grid cells) and ``side_pieces`` (the octants of the boxes left out), first as before
2026-12-18 (the baseline: one simulation per cell, ``pieces.RUN_BATCHES`` as large as the
grid, and one per octant, this module's :func:`octants_one_by_one`), then batched (two
batches of cells, one simulation per box's eight octants), in the same process. Best of
``--repeats``; the pieces and boxes left out must agree.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_run_batches.py [--only 3:1 4:5 forest3-straddled]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import print_ratios, scenario  # noqa: E402

from uavcert import pieces  # noqa: E402
from uavcert.campaign import process_map  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402

BATCHED = (pieces.RUN_BATCHES, pieces._octant_keys)


def octants_one_by_one(job):  # noqa: ANN001, ANN201
    """The baseline's octant classification: one simulation per octant (the same draws)."""
    scenario, box, runs, seed = job
    rng = np.random.default_rng(list(seed))
    out = []
    for lo, hi in pieces.octants(box):
        corners = pieces.piece_corners((np.array(lo), np.array(hi)))
        starts = np.concatenate([rng.uniform(lo, hi, size=(runs, 3)), corners])
        res = pieces.split_sides(scenario, starts)
        sides = pieces._sides(res.side)
        keys = [pieces._key(pieces._sides(res.side[i:i + 1])) for i in range(len(starts))]
        pure = res.crash is None and all(len(x) <= 1 for x in sides)
        out.append((pieces._key(sides) if pure else None, keys))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["3:1", "4:5", "forest3-straddled"])
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    opts, pool = CellOptions.paper(), process_map(2)
    for name in args.only:
        sc = scenario(name)
        ways = {"a simulation per cell and octant (baseline)": (10**6, octants_one_by_one), "batched": BATCHED}
        best = {f"{w} {k}": float("inf") for k in ways for w in ("passing_pieces", "side_pieces")}
        answers = {}
        for _ in range(args.repeats):
            for label, (batches, octant_keys) in ways.items():
                pieces.RUN_BATCHES, pieces._octant_keys = batches, octant_keys
                try:
                    t0 = time.perf_counter()
                    found, left = pieces.passing_pieces(sc, opts, run=pool)
                    t1 = time.perf_counter()
                    side = pieces.side_pieces(sc, left, found, opts, pool)
                    t2 = time.perf_counter()
                finally:
                    pieces.RUN_BATCHES, pieces._octant_keys = BATCHED
                answers[label] = (found, left, side)
                best[f"passing_pieces {label}"] = min(best[f"passing_pieces {label}"], t1 - t0)
                best[f"side_pieces {label}"] = min(best[f"side_pieces {label}"], t2 - t1)
        first = next(iter(answers.values()))
        assert all(a == first for a in answers.values()), f"{sc.name}: the answers differ"
        print(f"\n{sc.name}: {len(first[0])} pieces, {len(first[1])} boxes left out, {len(first[2][0])} side pieces")
        print_ratios("passing_pieces", {k.split(" ", 1)[1]: v for k, v in best.items() if k.startswith("passing")})
        print_ratios("side_pieces", {k.split(" ", 1)[1]: v for k, v in best.items() if k.startswith("side")})


if __name__ == "__main__":
    main()
