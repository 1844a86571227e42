"""``pieces.side_pieces`` on the forests that leave boxes out: tube widths in the workers against in this process.

The search classifies octants through the mapper in both runs; the baseline plans the
candidates' tubes (``_tube_width``, about 0.5 s each) here, one after another, as before
2026-12-18, the other maps them over the same two workers. Alternately, best of
``--repeats``; the pieces and boxes left out must agree.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_side_cells.py [--only 4:5 forest3-straddled]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from _common import print_ratios, scenario  # noqa: E402

from uavcert.campaign import process_map  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402
from uavcert.pieces import _width_job, passing_pieces, side_pieces, split_unposed  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["4:5", "forest3-straddled"])
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    opts, pool = CellOptions.paper(), process_map(2)

    def widths_here(fn, jobs):  # noqa: ANN001, ANN202
        return list(map(fn, jobs)) if fn is _width_job else pool(fn, jobs)

    for name in args.only:
        sc = scenario(name)
        pieces, left = passing_pieces(sc, opts)
        pieces, _ = split_unposed(sc, pieces, opts)
        runs = {"tube widths in this process (baseline)": widths_here, "tube widths in the 2 workers": pool}
        best, answers = {k: float("inf") for k in runs}, {}
        for _ in range(args.repeats):
            for label, run in runs.items():
                t0 = time.perf_counter()
                answers[label] = side_pieces(sc, left, pieces, opts, run)
                best[label] = min(best[label], time.perf_counter() - t0)
        first = next(iter(answers.values()))
        assert all(a[0] == first[0] and len(a[1]) == len(first[1]) for a in answers.values()), "the answers differ"
        print(f"\n{sc.name}: {len(left)} boxes left out, {len(first[0])} side pieces")
        print_ratios("side_pieces", best)


if __name__ == "__main__":
    main()
