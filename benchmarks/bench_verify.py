"""Time of each stage of `verify` on a built-in scenario (default forest3), 2-core machine.

Prints sampling + fit, each barrier (solved in worker processes on all cores, as the CLI
does; ``barriers_wall`` is their wall time together), the checks and the rest, with each stage's ratio to
the issue's budget (whole verification 30 s; fit and barriers together 10 s), and as an
in-process baseline the time of one plain least-squares fit (1 pass, no re-weighting).

Run:  python benchmarks/bench_verify.py [forest3|corridor|FILE]
"""

from __future__ import annotations

import sys
import time

from uavcert import load_scenario
from uavcert.campaign import process_map
from uavcert.fit import fit_closed_loop
from uavcert.model import FitOptions
from uavcert.options import VerifyOptions
from uavcert.pipeline import verify


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "forest3"
    s = load_scenario(name)
    t = time.perf_counter()
    fit_closed_loop(s, FitOptions(passes=1))
    baseline = time.perf_counter() - t
    v = verify(s, VerifyOptions.paper(), mapper=process_map())
    sec = v.seconds
    # The obstacles' programs run in worker processes; the sampled LP test is part of the search.
    barriers = sec["barriers_wall"] + sec.get("precheck", 0.0)
    print(f"{name}: status {v.status.name}, certified fraction {v.certified_fraction:.3f}, "
          f"true-loop collisions {v.true_loop.collisions}/{v.true_loop.n}")
    print(f"{'stage':22s} {'seconds':>8s} {'x baseline':>11s}")
    print(f"{'baseline: 1-pass fit':22s} {baseline:8.2f} {1.0:11.2f}")
    for k, t in sec.items():
        print(f"{k:22s} {t:8.2f} {t / baseline:11.2f}")
    print(f"fit + barriers: {sec['fit'] + barriers:.1f} s (budget 10 s: {(sec['fit'] + barriers) / 10:.2f} of it); "
          f"total {sec['total']:.1f} s (budget 30 s: {sec['total'] / 30:.2f} of it)")


if __name__ == "__main__":
    main()
