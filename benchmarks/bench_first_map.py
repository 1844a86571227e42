"""The side-cell search beside X0's chains, and the safe fraction's runs in the workers, against both before them.

For each forest, :func:`uavcert.region.verify_region` with the paper preset and two
worker processes (``process_imap``, as ``uavcert verify`` maps), first as before
2026-12-18 (the baseline: the side-cell search through the workers, then every chain; the
2,000 true-loop runs that measure X0's truly safe fraction in this process), then as now
(the search one job of the chains' map, the safe fraction's runs in the map of the
certified set's runs), in the same process. Since 2026-12-18 "now" also solves every chain
as soon as a worker is free (the chains' queue, ``bench_chain_queue.py``), so its table in
docs/results.md is no longer reproduced by this script alone. The baseline is this module's
:func:`searched_first` and :func:`safe_here`, put in place of the region module's
functions for its run (X0's pieces are joined before the search in both). The answers must
agree (status, coverage, safe fraction, chains, true-loop counts, boxes left out).

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_first_map.py [--only 4:5 3:1]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import region_answer, scenario  # noqa: E402

from uavcert import region  # noqa: E402
from uavcert.campaign import process_imap  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402
from uavcert.pieces import join_classes, side_pieces  # noqa: E402
from uavcert.simulate import Outcome, SimulateOptions, simulate  # noqa: E402


def searched_first(scenario, pieces, left_out, opts, run, say):  # noqa: ANN001, ANN201
    """The baseline's chains: the side-cell search through ``run``, then one map of every piece, then the cuts'
    rounds."""
    side, left = side_pieces(scenario, left_out, pieces, opts, run, region._room(scenario, (), opts) - len(pieces))
    if side and opts.join:
        side = tuple(join_classes(scenario, list(side), opts, run))
    chains = region._solve_chains(scenario, [*pieces, *side], opts, run, say)
    return chains + region.cut_failed(scenario, chains, opts, run, say), left


TRUE_LOOPS = region._true_loops
"""Today's true-loop map (the baseline's runs from the certified set go through it)."""


def safe_here(scenario, x0, starts, collar, run):  # noqa: ANN001, ANN201
    """The baseline's true-loop runs: X0's in this process, the certified set's through ``run``."""
    res = simulate(scenario, x0, SimulateOptions(exit_through_heading=False))
    _, n, bad = TRUE_LOOPS(scenario, x0[:0], starts, collar, run)
    return float(np.mean(res.outcome != Outcome.COLLIDED)), n, bad


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["4:5", "3:1"], help="forests: built-in names or K:SEED")
    args = ap.parse_args()
    now = (region._chain_pieces, region._true_loops)
    print("| forest | first map | status | X0 coverage [95 %] | safe X0 | chains proved | time [s] | x baseline |\n"
          "|---|---|---|---|---|---|---|---|")
    for name in args.only:
        sc = scenario(name)
        answers, base = [], None
        for label, (first, loops) in (("search, then chains (baseline)", (searched_first, safe_here)),
                                      ("search beside the chains", now)):
            region._chain_pieces, region._true_loops = first, loops
            try:
                r = region.verify_region(sc, CellOptions.paper(), mapper=process_imap(2))
            finally:
                region._chain_pieces, region._true_loops = now
            base = base or r.seconds
            lo, hi = r.coverage_interval
            answers.append(region_answer(r))
            print(f"| {sc.name} | {label} | {r.status} | {r.coverage:.3f} [{lo:.3f}, {hi:.3f}] | "
                  f"{r.safe_fraction:.3f} | {sum(c.certified for c in r.chains)}/{len(r.chains)} | {r.seconds:.0f} | "
                  f"{r.seconds / base:.2f} |", flush=True)
        assert answers[0] == answers[1], f"{sc.name}: the answers differ"


if __name__ == "__main__":
    main()
