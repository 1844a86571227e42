"""The true-loop slice behind every figure (uavcert.report.true_outcome_slice): one process against two.

On forest3 at psi = 0 with the region figure's settings (81 points across x, headings not
an exit), the slice's true-loop runs are made here in this process (the baseline) and
split over two worker processes (``mapper=process_map(2)``, what ``uavcert verify --cells``
passes since 2026-12-17), alternately, best of ``--repeats``; the two masks must agree.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_outcome_slice.py [--repeats 2]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from uavcert.campaign import process_map  # noqa: E402
from uavcert.report import true_outcome_slice  # noqa: E402
from uavcert.scenario import load_scenario  # noqa: E402
from uavcert.simulate import SimulateOptions  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--grid", type=int, default=81)
    args = ap.parse_args()
    sc = load_scenario("forest3")
    opts = SimulateOptions(exit_through_heading=False)
    best = {"one process (baseline)": np.inf, "two worker processes": np.inf}
    masks = {}
    for _ in range(args.repeats):
        for name, mapper in (("one process (baseline)", None), ("two worker processes", process_map(2))):
            t0 = time.perf_counter()
            masks[name] = true_outcome_slice(sc, 0.0, args.grid, opts, mapper=mapper)[2]
            best[name] = min(best[name], time.perf_counter() - t0)
    a, b = masks.values()
    assert np.array_equal(a, b), "the two slices differ"
    base = best["one process (baseline)"]
    print(f"forest3, psi = 0, {a.size} true-loop runs ({int(a.sum())} unsafe), best of {args.repeats}")
    print("| runs made in | time [s] | x baseline |")
    print("|---|---|---|")
    for name, sec in best.items():
        print(f"| {name} | {sec:.1f} | {sec / base:.2f} |")


if __name__ == "__main__":
    main()
