"""How often can a random forest be verified at all? A survey of the obstructions.

For each obstacle count K (3 to 6) and each of N seeds (default 40, seeds 1000 on), builds
`random_forest(K, seed)` (what `uavcert scenario random` writes) and runs the true loop
from 500 states of the initial set (`obstruction.split_sides`, the trusted method's
reading of the exits), then bisects across every straddled split (`split_search`).
Counts, per K, the forests in the first of these classes that applies to them (so the four
counts add up to N):

* crash: a sampled or bisected start of the initial set collides: the initial set is not
  safe, and no correct certificate exists;
* straddled: the true loop passes some obstacle on both sides. No certificate built from
  a continuous model and one polynomial barrier per obstacle can contain such an initial set
  (docs/method.md, "Why a piecewise model does not escape the straddle");
* < collar: some run comes closer than the trusted collar (1.5 m) to an obstacle, so no
  trusted certificate can hold (the paper method's could);
* open: none of these: a certificate is not ruled out.

1 - (crash or straddled) bounds the verified rate of every method of this family from
above, whatever its model, degree or solver. Also prints the time per forest as a ratio
to the first forest's.

Run:  python benchmarks/bench_straddle.py [--n 40] [--starts 500]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from uavcert import random_forest  # noqa: E402
from uavcert.obstruction import initial_samples, obstruction_class, split_search, split_sides  # noqa: E402
from uavcert.options import VerifyOptions, true_loop_options  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=40, help="forests per obstacle count")
    ap.add_argument("--starts", type=int, default=500, help="states of the initial set per forest")
    ap.add_argument("--first-seed", type=int, default=1000)
    args = ap.parse_args()
    opts = VerifyOptions.trusted()
    sim = true_loop_options(opts)
    print(f"{'K':>2s} {'forests':>7s} {'crash':>6s} {'straddled':>9s} {'< collar':>8s} {'open':>5s} "
          f"{'bound on verified rate':>23s} {'s/forest':>9s} {'x first':>8s}")
    first = None
    for k in (3, 4, 5, 6):
        counts = dict.fromkeys(("crash", "straddled", "collar", "none"), 0)
        t0 = time.perf_counter()
        for seed in range(args.first_seed, args.first_seed + args.n):
            sc = random_forest(k, seed=seed)
            t1 = time.perf_counter()
            starts = initial_samples(sc, args.starts, 0)
            sides = split_sides(sc, starts, sim)
            search = split_search(sc, sides, starts, sim)
            first = first if first is not None else time.perf_counter() - t1
            counts[obstruction_class(sides, search, collar=opts.collar)] += 1
        per = (time.perf_counter() - t0) / args.n
        bound = 1 - (counts["crash"] + counts["straddled"]) / args.n
        print(f"{k:2d} {args.n:7d} {counts['crash']:6d} {counts['straddled']:9d} {counts['collar']:8d} "
              f"{counts['none']:5d} {bound:23.2f} {per:9.2f} "
              f"{per / first:8.2f}", flush=True)


if __name__ == "__main__":
    main()
