"""The price and the payoff of soundness: the paper's method next to the trusted default.

For forest3, corridor and five random forests (3 to 6 obstacles, `uavcert scenario random`
seeds 1-5), run `verify` with method "paper" and with method "trusted" and print status,
certified fraction, tightness (certified / empirical safe fraction of the true loop),
true-loop collisions in --sims simulations started uniformly in the certified set of
every verified certificate, and the time of each. Ratios of the trusted method's time and
certified fraction are against the paper method run in the same process.

Run:  python benchmarks/bench_trust.py [--sims 10000] [--only corridor]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from uavcert import load_scenario, random_forest  # noqa: E402
from uavcert.campaign import process_map  # noqa: E402
from uavcert.options import VerifyOptions  # noqa: E402
from uavcert.pipeline import verify  # noqa: E402

RANDOM = [(3, 1), (4, 2), (5, 3), (6, 4), (4, 5)]


def scenarios(only: str | None):
    named = [("forest3", load_scenario("forest3")), ("corridor", load_scenario("corridor"))]
    named += [(f"random-k{k}-s{s}", random_forest(k, seed=s)) for k, s in RANDOM]
    return [(n, s) for n, s in named if only is None or n == only]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sims", type=int, default=10_000)
    ap.add_argument("--only", default=None)
    args = ap.parse_args()
    print(f"{'scenario':16s} {'method':8s} {'status':9s} {'certified':>9s} {'safe':>6s} {'tight':>6s} "
          f"{'collisions':>12s} {'time [s]':>9s} {'x paper':>8s}")
    for name, sc in scenarios(args.only):
        base_time = None
        for method in ("paper", "trusted"):
            opts = VerifyOptions.preset(method, true_loop_samples=args.sims, safe_set_samples=2000)
            t = time.perf_counter()
            v = verify(sc, opts, mapper=process_map())
            dt = time.perf_counter() - t
            base_time = base_time or dt
            tl = v.true_loop
            coll = f"{tl['collisions']}/{tl['n']}" if tl["n"] else "-"
            tight = "-" if v.tightness is None else f"{v.tightness:.3f}"
            safe = "-" if v.safe is None else f"{v.safe.fraction:.3f}"
            print(f"{name:16s} {method:8s} {v.status.name.lower():9s} {v.certified_fraction:9.3f} {safe:>6s} "
                  f"{tight:>6s} {coll:>12s} {dt:9.1f} {dt / base_time:8.2f}", flush=True)


if __name__ == "__main__":
    main()
