"""The exact proof of a chain: its slabs in this process against two worker processes (issue 16's 120 s target).

For forest3's piece under the paper preset (``--tubes``: the tube shape), the
chain is solved once (``uavcert.chain.solve_chain``); then its exact proof
(``uavcert.chainproof.prove_chain``) runs with the slabs one after the other in this
process (the baseline, as inside a worker before 2026-12-17) and through
``uavcert.campaign.process_imap(2)`` (as ``verify_region`` runs a single piece's proof
now), alternating, ``--repeat`` times each. Every proof must accept the chain with the same
exact Gram matrices (asserted). Printed: the best time of each, and its ratio to the baseline.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_chain_proof.py [--repeat 2] [--tubes faces]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from uavcert.campaign import process_imap  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402
from uavcert.chain import solve_chain  # noqa: E402
from uavcert.chainproof import prove_chain  # noqa: E402
from uavcert.region import passing_pieces, plan_piece  # noqa: E402
from uavcert.scenario import load_scenario  # noqa: E402
from uavcert.tubes import TUBE_SHAPES, slab_problem, slab_sets  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=2, help="proofs of each kind (alternating); the best is printed")
    ap.add_argument("--tubes", choices=TUBE_SHAPES, default=None, help="tube shape (default the preset's)")
    args = ap.parse_args()
    sc = load_scenario("forest3")
    opts = CellOptions.paper(**({"tubes": (args.tubes,)} if args.tubes else {}))
    pieces, _ = passing_pieces(sc, opts)
    box = pieces[0].box
    frames, slabs = plan_piece(sc, box, opts)
    sets = [slab_sets(sc, frames, k, box, opts.collar) for k in range(len(frames))]
    probs = [slab_problem(sc, slabs[k], sets[k], opts.degree, opts.trig_degrees, opts.gram_margin)
             for k in range(len(frames))]
    t0 = time.perf_counter()
    sol = solve_chain(probs, sets)
    print(f"forest3 ({opts.tubes[0]} tubes): {len(frames)} slabs, {sol.status} in {time.perf_counter() - t0:.0f} s")
    assert sol.found, sol.status
    kinds = {"slabs one after the other, in this process (baseline)": None,
             "slabs through 2 worker processes": process_imap(2)}
    best: dict[str, float] = {}
    grams = None
    for _ in range(args.repeat):
        for name, mapper in kinds.items():
            t0 = time.perf_counter()
            proof = prove_chain(probs, sets, sol.barriers, sol.certificates, mapper=mapper)
            best[name] = min(best.get(name, float("inf")), time.perf_counter() - t0)
            assert proof.ok, proof.reasons[:3]
            assert grams is None or proof.grams == grams, "the proofs differ"
            grams = proof.grams
    base = best[next(iter(kinds))]
    print(f"| exact proof | best of {args.repeat} [s] | x baseline |")
    print("|---|---|---|")
    for name, sec in best.items():
        print(f"| {name} | {sec:.1f} | {sec / base:.2f} |")


if __name__ == "__main__":
    main()
