"""SOS solve time: Drake's bundled Clarabel (QDLDL) against the clarabel package (faer).

Both solve the very same pydrake programs, one after the other in this process:
Drake's ``ClarabelSolver`` (solver name ``drake-clarabel``, the baseline) and
``uavcert._clarabel`` (solver name ``clarabel``, the default). Per program it prints the
size, each time, their ratio and how far the two barriers' coefficients differ. With
``--verify`` it also runs the default ``uavcert verify corridor`` both ways (2 worker
processes, as the CLI does) and prints the totals.

Run:  OPENBLAS_NUM_THREADS=1 python benchmarks/bench_solver.py [--verify]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from uavcert import load_scenario
from uavcert._sos import solve
from uavcert.barrier import _build
from uavcert.campaign import process_map
from uavcert.fit import fit_closed_loop
from uavcert.options import VerifyOptions
from uavcert.pipeline import verify
from uavcert.programs import barrier_problem
from uavcert.results import BarrierId


def _programs() -> list[tuple[str, object]]:
    corridor, forest3 = load_scenario("corridor"), load_scenario("forest3")
    trusted, paper = VerifyOptions.trusted(invariance="none"), VerifyOptions.paper()
    wall0, psi_max = BarrierId.of_obstacle(0), BarrierId.of_face("psi_max")
    m_trusted, _ = fit_closed_loop(corridor, trusted.fit, collar=trusted.collar)
    m_paper, _ = fit_closed_loop(corridor, paper.fit)
    m_forest, _ = fit_closed_loop(forest3, paper.fit)
    return [
        ("corridor trusted, wall 0", barrier_problem(corridor, m_trusted, wall0, trusted)),
        ("corridor trusted, psi guard", barrier_problem(corridor, m_trusted, psi_max, trusted)),
        ("corridor trusted, wall 0, volume", barrier_problem(
            corridor, m_trusted, wall0, trusted.updated(volume_objective=True))),
        ("corridor paper, wall 0", barrier_problem(corridor, m_paper, wall0, paper)),
        ("corridor paper degree 6, wall 0", barrier_problem(
            corridor, m_paper, wall0, paper.updated(barrier_degree=6))),
        ("forest3 paper, obstacle 0", barrier_problem(forest3, m_forest, wall0, paper)),
    ]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--verify", action="store_true", help="also time the default verify of corridor both ways")
    args = ap.parse_args()
    print(f"{'program':34s} {'vars':>6s} {'largest Gram':>12s} {'drake [s]':>9s} {'faer [s]':>8s} "
          f"{'x faster':>8s} {'status (drake / faer)':>28s} {'|dB| max':>9s}")
    for name, prob in _programs():
        prog, bar, _, _, _ = _build(prob)
        psd = max((b.evaluator().matrix_rows() for b in prog.positive_semidefinite_constraints()), default=0)
        r_drake, s_drake, t_drake = solve(prog, "drake-clarabel")
        r_fast, s_fast, t_fast = solve(prog, "clarabel")
        diff = float("nan")
        if s_drake == s_fast == "solved":
            a = {str(k): v.Evaluate() for k, v in r_drake.GetSolution(bar).monomial_to_coefficient_map().items()}
            b = {str(k): v.Evaluate() for k, v in r_fast.GetSolution(bar).monomial_to_coefficient_map().items()}
            diff = max(abs(a.get(k, 0.0) - b.get(k, 0.0)) for k in set(a) | set(b)) / max(map(abs, a.values()))
        print(f"{name:34s} {prog.num_vars():6d} {psd:12d} {t_drake:9.2f} {t_fast:8.2f} {t_drake / t_fast:8.2f} "
              f"{s_drake + ' / ' + s_fast:>28s} {diff:9.1e}", flush=True)
    if args.verify:
        corridor = load_scenario("corridor")
        out = {}
        for solver in ("drake-clarabel", "clarabel"):
            t0 = time.perf_counter()
            v = verify(corridor, VerifyOptions.trusted(solver=solver), mapper=process_map())
            out[solver] = (time.perf_counter() - t0, v)
            tight = np.nan if v.tightness is None else v.tightness
            print(f"verify corridor (trusted), {solver:14s}: {out[solver][0]:6.1f} s, {v.status.name}, "
                  f"certified {v.certified_fraction:.3f}, tightness {tight:.3f}, "
                  f"true-loop collisions {v.true_loop.collisions}/{v.true_loop.n}", flush=True)
        print(f"verify: {out['drake-clarabel'][0] / out['clarabel'][0]:.2f} x faster with faer")


if __name__ == "__main__":
    main()
