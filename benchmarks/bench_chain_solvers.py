"""Chains that Clarabel's faer factorisation stops on: do other solvers finish them? (NUMERICAL_FALLBACK)

For pieces whose joint chain program ended ``"numerical"`` (by default the two seeds of
forest3's growth, paper preset, that did), the same program (``region.plan_piece``'s
draws, ``uavcert.chain.solve_chain``) is solved with each solver named, one after the
other in one process, without the fallback (and with Clarabel's iterative refinement, as
when the table was measured, so that no retry runs, and an "almost solved" stop counts as
numerical). Printed per piece and solver: the status,
whether the solution is proved exactly (``chainproof.prove_chain``), the time and its
ratio to the first solver's.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_chain_solvers.py
        [--solvers clarabel drake-clarabel] [--piece XLO YLO PSILO XHI YHI PSIHI]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import FITTED  # noqa: E402

import uavcert.chain as chain  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402
from uavcert.chainproof import prove_chain  # noqa: E402
from uavcert.region import plan_piece  # noqa: E402
from uavcert.scenario import load_scenario  # noqa: E402
from uavcert.tubes import slab_problem, slab_sets  # noqa: E402

PIECES = (((1.0, -10.0, -0.05), (2.75, -8.0, 0.0)), ((3.0, -10.0, 0.0), (3.25, -8.0, 0.05)))
"""forest3's seeds (x [m], y [m], psi [rad] boxes) whose chains stopped on faer's numerical errors."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--solvers", nargs="+", default=["clarabel", "drake-clarabel"])
    ap.add_argument("--piece", nargs=6, type=float, action="append", metavar="V",
                    help="a piece lower (x, y, psi) then upper; repeatable (default: forest3's two seeds)")
    args = ap.parse_args()
    sc, opts = load_scenario("forest3"), CellOptions.paper(tubes=FITTED)
    chain.NUMERICAL_FALLBACK = None  # type: ignore[assignment]  # each solver on its own
    chain.ITERATIVE_REFINEMENT = True  # as measured (2026-12-17): no retry with refinement either
    pieces = [(tuple(p[:3]), tuple(p[3:])) for p in args.piece] if args.piece else list(PIECES)
    print("| piece (x, psi) | solver | status | proved | time [s] | time / first |")
    print("|---|---|---|---|---|---|")
    for lo, hi in pieces:
        box = (np.array(lo), np.array(hi))
        frames, slabs = plan_piece(sc, box, opts)
        sets = [slab_sets(sc, frames, k, box, opts.collar) for k in range(len(frames))]
        probs = [slab_problem(sc, slabs[k], sets[k], opts.degree, opts.trig_degrees, opts.gram_margin)
                 for k in range(len(frames))]
        first = float("nan")
        for name in args.solvers:
            t0 = time.perf_counter()
            sol = chain.solve_chain(probs, sets, solver=name, near=False)
            ok = sol.found and prove_chain(probs, sets, sol.barriers, sol.certificates).ok
            sec = time.perf_counter() - t0
            first = sec if np.isnan(first) else first
            print(f"| x [{lo[0]:g}, {hi[0]:g}] m, psi [{lo[2]:g}, {hi[2]:g}] rad | {name} | {sol.status} | "
                  f"{'yes' if ok else 'no'} | {sec:.0f} | {sec / first:.2f} |", flush=True)


if __name__ == "__main__":
    main()
