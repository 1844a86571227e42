"""Speed of the joint chain program: solver threads and barrier degrees per slab (issue 16's 120 s target).

For forest3's piece under the paper preset (or ``--margin``), the same slabs are solved as
one joint SOS program (``uavcert.chain.solve_chain``) in these variants, in one process:
degree 6 in every slab with Clarabel's faer factorisation on 1 thread (the baseline, with
Clarabel's iterative refinement as it was before 2026-12-17) and on 2 threads; the baseline
without iterative refinement (the default for chains since, ``uavcert.chain.ITERATIVE_REFINEMENT``);
degree 4 in every slab; degree 6 only in the slabs around a turn (a slab whose heading slope
|s_psi| exceeds 0.05 rad per half slab, and its neighbours), 4 elsewhere. Printed: the
status, whether a solution is proved exactly, the solve time (the program's build and its
translation included), its ratio to the baseline, and the solver's verdict of every attempt
(a retry after a numerical stop would show there, and its time is in the row).
``--only refinement`` runs the first variant and the one without refinement, twice each.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_chain_speed.py [--margin 0.3 0.1]
        [--only refinement]
"""

from __future__ import annotations

import argparse
import functools
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from _common import FITTED, add_margin, margin  # noqa: E402

import uavcert._sos as sos  # noqa: E402
from uavcert import _clarabel, chain  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402
from uavcert.chain import solve_chain  # noqa: E402
from uavcert.chainproof import prove_chain  # noqa: E402
from uavcert.region import passing_pieces, plan_piece  # noqa: E402
from uavcert.scenario import load_scenario  # noqa: E402
from uavcert.tubes import slab_problem, slab_sets  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_margin(ap)
    ap.add_argument("--only", choices=["refinement"], default=None, help="the refinement variants only, twice")
    args = ap.parse_args()
    sc = load_scenario("forest3")
    opts = CellOptions.paper(tubes=FITTED, **margin(args))
    pieces, _ = passing_pieces(sc, opts)
    box = pieces[0].box
    frames, slabs = plan_piece(sc, box, opts)
    sets = [slab_sets(sc, frames, k, box, opts.collar) for k in range(len(frames))]
    turn = [abs(f.matrix[2, 1]) > 0.05 for f in frames]
    around = [6 if any(turn[max(0, k - 1):k + 2]) else 4 for k in range(len(frames))]
    six = [6] * len(frames)
    base_v = ("degree 6 in every slab, 1 thread", six, 1, True)
    lean_v = ("the same without iterative refinement", six, 1, False)
    variants = [base_v, ("degree 6 in every slab, 2 threads", six, 2, True), lean_v,
                ("degree 4 in every slab", [4] * len(frames), 1, True),
                ("degree 6 around the turns, 4 elsewhere", around, 1, True)]
    if args.only == "refinement":
        variants = [base_v, lean_v, base_v, lean_v]
    solve, lean = _clarabel.solve, chain.ITERATIVE_REFINEMENT
    print("| variant | joint program | exact proof | solve [s] | x baseline | solver (every attempt) |")
    print("|---|---|---|---|---|---|")
    base = float("nan")
    try:
        for name, degrees, threads, refine in variants:
            sos._clarabel.solve = functools.partial(solve, threads=threads)  # type: ignore[assignment]
            chain.ITERATIVE_REFINEMENT = refine
            probs = [slab_problem(sc, slabs[k], sets[k], degrees[k], opts.trig_degrees, opts.gram_margin)
                     for k in range(len(frames))]
            t0 = time.perf_counter()
            sol = solve_chain(probs, sets)
            seconds = time.perf_counter() - t0
            base = seconds if name.endswith("1 thread") else base
            proved = prove_chain(probs, sets, sol.barriers, sol.certificates).ok if sol.found else None
            print(f"| {name} | {sol.status} | {'-' if proved is None else ('proved' if proved else 'failed')} | "
                  f"{seconds:.0f} | {seconds / base:.2f} | {sol.solver} |", flush=True)
    finally:
        sos._clarabel.solve = solve  # type: ignore[assignment]
        chain.ITERATIVE_REFINEMENT = lean


if __name__ == "__main__":
    main()
