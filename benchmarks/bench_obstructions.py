"""Why forests do not verify: the obstructions of `uavcert.obstruction`, per scenario.

For forest3, corridor and the five random forests of `bench_tightness.py`, prints from N
states of the initial set (the states `verify` uses, seed 0):

* straddled: obstacles that the true loop passes on both sides (a continuous model that
  follows it must fly some start into them);
* bisection: for a straddled obstacle, the true loop bisected between the closest pair of
  starts passing on opposite sides (`split_search`): "crash" if a start collides (the
  initial set is not safe), else how far apart the last pair is (1e-13: along that segment
  the true loop jumps sides, to simulation precision) and its closest approach [m];
* clearance: the true loop's smallest distance to any obstacle [m], against the trusted
  collar of 1.5 m;
* model hits: how many of the fitted model's own trajectories reach an obstacle (grown by
  the method's collar), for the paper's fit (p5/q4) and the trusted one (p5/q2, exact
  kinematics, collar 1.5 m; on the corridor the sparse default's p5/q4 in x and psi and
  0.5 m, as `verify` runs it), and the trusted psi' error band [rad/s];
* the time of the tests, as a ratio to the fit of the same scenario in the same process.

Run:  python benchmarks/bench_obstructions.py [--n 500]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from uavcert import load_scenario, random_forest  # noqa: E402
from uavcert.fit import fit_closed_loop  # noqa: E402
from uavcert.obstruction import initial_samples, model_collisions, split_search, split_sides  # noqa: E402
from uavcert.options import VerifyOptions, resolve, true_loop_options  # noqa: E402

RANDOM = [(3, 1), (4, 2), (5, 3), (6, 4), (4, 5)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=500, help="states of the initial set")
    args = ap.parse_args()
    named = [("forest3", load_scenario("forest3")), ("corridor", load_scenario("corridor"))]
    named += [(f"random-k{k}-s{s}", random_forest(k, seed=s)) for k, s in RANDOM]
    print(f"{'scenario':14s} {'straddled':>10s} {'bisection':>16s} {'clearance':>9s} {'paper hits':>10s} "
          f"{'trusted hits':>12s} "
          f"{'band':>6s} {'fit [s]':>7s} {'tests [s]':>9s} {'x fit':>6s}")
    for name, sc in named:
        starts = initial_samples(sc, args.n, 0)
        trusted, paper = resolve(sc, VerifyOptions.trusted()), VerifyOptions.paper()
        t0 = time.perf_counter()
        m_trusted, _ = fit_closed_loop(sc, trusted.fit, collar=trusted.collar)
        t_fit = time.perf_counter() - t0
        m_paper, _ = fit_closed_loop(sc, paper.fit)
        t1 = time.perf_counter()
        sides = split_sides(sc, starts, true_loop_options(trusted))
        search = split_search(sc, sides, starts, true_loop_options(trusted))
        hits_t = model_collisions(sc, m_trusted, starts, collar=trusted.collar, exit_through_heading=False)
        hits_p = model_collisions(sc, m_paper, starts)
        t_tests = time.perf_counter() - t1
        band = float(m_trusted.info.get("psi_rate_band", np.nan))
        if search is None:
            cut = "-"
        elif search.crash is not None:
            cut = f"crash ({search.runs} runs)"
        else:
            cut = ", ".join(f"{w:.0e} / {c:.2f} m" for w, c in zip(search.width, search.clearance, strict=True))
        print(f"{name:14s} {str(sides.straddled() or '-'):>10s} {cut:>16s} {float(np.min(sides.clearance)):9.2f} "
              f"{hits_p.n_collided:>6d}/{args.n:<3d} {hits_t.n_collided:>8d}/{args.n:<3d} {band:6.2f} "
              f"{t_fit:7.2f} {t_tests:9.2f} {t_tests / t_fit:6.2f}", flush=True)


if __name__ == "__main__":
    main()
