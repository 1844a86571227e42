"""Region certificates on forests: status, X0 coverage, tightness and the true loop (issue 16's table).

For the built-in ``forest3``, ``forest3-straddled`` and 10 random forests
(``random_forest(k, seed)``, 3 to 6 obstacles, fixed seeds), with the paper and the
trusted presets of :class:`uavcert.cells.CellOptions` (slabs of 2 m, degree 6, psi'
models of degree 3; collar 0 m for paper, 1.5 m for trusted), runs :func:`uavcert.region.verify_region` and
prints: whether the true loop straddles X0 (``split_sides`` on 500 starts), the status,
the X0 coverage with its 95 % interval, the truly safe fraction of X0 (true-loop Monte
Carlo), the X0 tightness (coverage / safe fraction), the certified fraction of the
domain, chains certified / chains (pieces, then the cells cut from pieces not proved),
the passing classes of the proved chains (per obstacle L left, R right, - missed),
slabs, the largest psi' band of a slab (trusted), true-loop collisions (or collar
breaks) in the runs from the certified set, the time, and why the first uncertified
chain was not certified.
The last column is the time over a baseline solved in the same process: slab 0's SOS
program alone (:func:`uavcert.barrier.search_barrier` on the first piece's first slab).

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_forests.py [--quick] [--markdown]
        [--methods paper trusted] [--workers 2] [--true-loop 10000] [--margin 0.6 0.2] [--slab-length 2]
        [--max-pieces 6] [--tubes fitted faces] [--cut-depth 1] [--side-cells 2] [--no-join]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import add_margin, margin, scenario  # noqa: E402

from uavcert.barrier import search_barrier  # noqa: E402
from uavcert.campaign import process_map  # noqa: E402
from uavcert.cells import CellOptions, RegionVerification  # noqa: E402
from uavcert.obstruction import initial_samples, split_sides  # noqa: E402
from uavcert.region import passing_pieces, verify_region  # noqa: E402
from uavcert.scenario import Scenario  # noqa: E402
from uavcert.tubes import TUBE_SHAPES, fit_slab, plan_frames, slab_problem, slab_sets  # noqa: E402

RANDOM = [(3, 1), (3, 2), (4, 2), (4, 5), (4, 7), (5, 3), (5, 4), (6, 4), (6, 8), (6, 9)]
QUICK = ["forest3", "3:2"]


def baseline_seconds(sc: Scenario, opts: CellOptions) -> float:
    """Slab 0 of the first piece, solved alone (the unit of the last column)."""
    pieces, _ = passing_pieces(sc, opts)
    if not pieces:
        return float("nan")
    rng = np.random.default_rng([opts.seed, 11])
    frames = plan_frames(sc, pieces[0].box, opts.slab_length, opts.margin, opts.runs, rng, opts.tubes[0])
    slab = fit_slab(sc, frames[0], opts.model_degree, opts.samples, opts.collar, rng, opts.method == "trusted")
    sets = slab_sets(sc, frames[:1], 0, pieces[0].box, opts.collar)
    t0 = time.perf_counter()
    search_barrier(slab_problem(sc, slab, sets, opts.degree, opts.trig_degrees, opts.gram_margin))
    return time.perf_counter() - t0


def print_chains(r: RegionVerification) -> None:
    """Each chain of an answer: class, share of X0, the tube shape it ended with, answer and seconds."""
    vol = r.scenario.initial_set.volume
    print("\n| chain | class | share of X0 | tubes | answer | slabs | solve [s] | proof [s] | all [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for i, c in enumerate(r.chains):
        joined = f" ({len(c.piece.parts)} boxes joined)" if c.piece.parts else ""
        print(f"| {i + 1} | {c.piece.side}{joined} | {c.piece.volume / vol:.3f} | {c.tubes} | "
              f"{'proved' if c.certified else c.status[:60]} | {len(c.slabs)} | {c.solve_seconds:.0f} | "
              f"{c.proof_seconds:.0f} | {c.seconds:.0f} |")
    spent = sum(c.seconds for c in r.chains)
    lost = sum(c.seconds for c in r.chains if not c.certified)
    print(f"\nchains: {spent:.0f} s in all ({lost:.0f} s, {lost / max(spent, 1e-9):.0%}, in chains not proved); "
          f"verify_region {r.seconds:.0f} s\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    ap.add_argument("--only", nargs="+", help="forests: built-in names or K:SEED")
    ap.add_argument("--methods", nargs="+", default=["paper", "trusted"], choices=["paper", "trusted"])
    ap.add_argument("--workers", type=int, default=2, help="processes for the pieces' chains")
    ap.add_argument("--true-loop", type=int, default=10000, help="true-loop runs from the certified set")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--slab-length", type=float, default=None, help="slab length along y [m] (default the preset's)")
    ap.add_argument("--max-pieces", type=int, default=None, help="pieces of X0 at most (default the preset's)")
    ap.add_argument("--tubes", nargs="+", choices=TUBE_SHAPES, default=None,
                    help="tube shapes, tried in this order per piece (default the preset's)")
    ap.add_argument("--cut-depth", type=int, default=None,
                    help="cut pieces not proved into 2 x 2 cells up to this many times, 0: never (default the "
                         "preset's)")
    ap.add_argument("--side-cells", type=int, default=None,
                    help="cells chained per passing class no piece has, 0: never (default the preset's)")
    ap.add_argument("--no-join", action="store_true",
                    help="one chain per box of a passing class (default: touching boxes of one class joined)")
    ap.add_argument("--chains", action="store_true",
                    help="after each row, the time of each chain and how much went to chains not proved")
    add_margin(ap)
    args = ap.parse_args()
    extra = margin(args) | {k: v for k, v in (("slab_length", args.slab_length), ("max_pieces", args.max_pieces),
                                              ("tubes", args.tubes and tuple(args.tubes)),
                                              ("cut_depth", args.cut_depth), ("side_cells", args.side_cells),
                                              ("join", False if args.no_join else None))
                            if v is not None}
    names = args.only or (QUICK if args.quick else ["forest3", "forest3-straddled"] + [f"{k}:{s}" for k, s in RANDOM])
    head = ("forest", "straddled", "method", "status", "X0 coverage [95 %]", "safe X0", "tightness", "domain",
            "chains", "classes proved", "slabs", "band [rad/s]", "collisions", "time [s]", "time / baseline",
            "why not (first piece)")
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
    for name in names:
        sc = scenario(name)
        st = split_sides(sc, initial_samples(sc, 500, 0)).straddled()
        for method in args.methods:
            opts = CellOptions.preset(method, true_loop=args.true_loop, **extra)
            base = baseline_seconds(sc, opts)
            r = verify_region(sc, opts, mapper=process_map(args.workers))
            lo, hi = r.coverage_interval
            cert = sum(c.certified for c in r.chains)
            band = max((c.max_band for c in r.chains), default=0.0)
            row = (sc.name, ",".join(map(str, st)) or "no", method, r.status, f"{r.coverage:.3f} [{lo:.3f}, {hi:.3f}]",
                   f"{r.safe_fraction:.3f}", f"{r.tightness:.2f}", f"{r.domain_fraction:.4f}",
                   f"{cert}/{len(r.chains)}", " ".join(sorted({c.piece.side for c in r.chains if c.certified})) or "-",
                   "/".join(str(len(c.slabs)) for c in r.chains) or "-",
                   f"{band:.2f}" if method == "trusted" else "-", f"{r.true_loop_collisions}/{r.true_loop_runs}",
                   f"{r.seconds:.0f}", f"{r.seconds / base:.0f}",
                   next((c.why()[:90] for c in r.chains if not c.certified), "-" if r.chains else "no piece"))
            print(("| " + " | ".join(row) + " |") if args.markdown else "  ".join(row), flush=True)
            if args.chains:
                print_chains(r)


if __name__ == "__main__":
    main()
