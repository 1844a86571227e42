"""Tightness of each verification option: certified fraction / empirical safe fraction.

For forest3, corridor and five random forests (3 to 6 obstacles, seeds 1-5), runs `verify`
with the paper's method and with each option of the tightness issue, and prints status,
tightness, time (with its ratio to the paper method in the same process) and true-loop
collisions from the certified set; for the trusted options also the fraction of the domain
whose true runs keep the collar, and the certified share of it. Writes
`out/tightness/<scenario>-paper-vs-default.png`, the certified sets of the paper method and
of the default (trusted) side by side at psi = 0.

Run:  python benchmarks/bench_tightness.py [--only corridor] [--degrees 4,6] [--figures-only]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from uavcert import load_scenario, random_forest  # noqa: E402
from uavcert.campaign import process_map  # noqa: E402
from uavcert.options import VerifyOptions  # noqa: E402
from uavcert.pipeline import verify  # noqa: E402
from uavcert.report import plot_level_sets  # noqa: E402

RANDOM = [(3, 1), (4, 2), (5, 3), (6, 4), (4, 5)]
OPTIONS = {
    "paper": ("paper", {}),
    "outside": ("paper", {"derivative_region": "outside"}),
    "volume": ("paper", {"volume_objective": True}),
    "outside+volume": ("paper", {"derivative_region": "outside", "volume_objective": True}),
    "alternation (L const)": ("paper", {"alternation_rounds": 3, "alternation_multiplier_degree": 0}),
    "outside+alternation": ("paper", {"derivative_region": "outside", "alternation_rounds": 3,
                                      "alternation_multiplier_degree": 0}),
    "paper, sparse bases": ("paper", {"invariance": "auto"}),
    "trusted, dense (old default)": ("trusted", {"invariance": "none"}),
    "trusted, convex only": ("trusted", {"alternation_rounds": 0}),
    "default (trusted)": ("trusted", {}),
}

def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default=None, help="comma-separated scenario names (default: all)")
    ap.add_argument("--degrees", default="4", help="barrier degrees for the paper method, e.g. 4,6")
    ap.add_argument("--sims", type=int, default=2000)
    ap.add_argument("--figures-only", action="store_true",
                    help="run only the paper method and the default, for the side-by-side figures")
    args = ap.parse_args()
    named = [("forest3", load_scenario("forest3")), ("corridor", load_scenario("corridor"))]
    named += [(f"random-k{k}-s{s}", random_forest(k, seed=s)) for k, s in RANDOM]
    options = dict(OPTIONS)
    if args.figures_only:
        options = {k: options[k] for k in ("paper", "default (trusted)")}
    for d in (int(x) for x in args.degrees.split(",")):
        if d != 4:
            options[f"paper, degree {d}"] = ("paper", {"barrier_degree": d})
    out = Path("out/tightness")
    print(f"{'scenario':14s} {'option':28s} {'status':9s} {'certified':>9s} {'tightness':>9s} {'collisions':>11s} "
          f"{'time [s]':>8s} {'x paper':>7s} {'collar-safe':>11s} {'of it':>6s}")
    for name, sc in named:
        if args.only and name not in args.only.split(","):
            continue
        base = None
        runs = {}
        for label, (method, changes) in options.items():
            opts = VerifyOptions.preset(method, true_loop_samples=args.sims, safe_set_samples=2000, **changes)
            t = time.perf_counter()
            v = verify(sc, opts, mapper=process_map())
            dt = time.perf_counter() - t
            base = base or dt
            runs[label] = v
            tl = v.true_loop
            coll = f"{tl['collisions']}/{tl['n']}" if tl["n"] else "-"
            tight = "-" if v.tightness is None else f"{v.tightness:.3f}"
            # With a collar: the fraction whose true runs keep it, and the certified share of that.
            cs = "-" if v.collar_safe_fraction is None else f"{v.collar_safe_fraction:.3f}"
            ct = "-" if v.collar_tightness is None else f"{v.collar_tightness:.3f}"
            print(f"{name:14s} {label:28s} {v.status.name.lower():9s} {v.certified_fraction:9.3f} {tight:>9s} "
                  f"{coll:>11s} {dt:8.1f} {dt / base:7.2f} {cs:>11s} {ct:>6s}", flush=True)
        plot_level_sets(runs["paper"], out / f"{name}-paper-vs-default.png", others=runs["default (trusted)"],
                        labels=("paper method", "default: trusted"))


if __name__ == "__main__":
    main()
