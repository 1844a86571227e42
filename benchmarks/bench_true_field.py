"""Would a perfect model help? The sampled LP test with the true field instead of the fit.

For the forests that the true loop does not straddle (random k4-s2, k5-s3, k6-s4; pass
others with --only), builds the paper method's barrier problems with the derivative
condition outside each obstacle (no collar, no band) at each degree, draws 12,000 states
per set (seed 0; the derivative samples also get 2,000 of the initial ones, and lose those
inside any obstacle), and runs
`barrier.sampled_feasibility` twice on the same states: with the fitted model p/q, and
with the true ray-casting field (`simulate.closed_loop_field`) given as `field_values`.
With --rates it repeats the true-field test for `dB/dt <= lambda B`.
Prints per obstacle whether an LP solution exists ("yes": a barrier exists on the samples,
"no": none exists, of that degree and form, even on them, "?": the LP ran out of its
--time-limit) and the time of the true-field test as a ratio to the model's test in the
same process.

Run:  python benchmarks/bench_true_field.py [--only random-k6-s4] [--degrees 4,6] [--rates 2,8]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from uavcert import load_scenario, random_forest  # noqa: E402
from uavcert.barrier import SampledTest, sampled_feasibility  # noqa: E402
from uavcert.fit import fit_closed_loop  # noqa: E402
from uavcert.pipeline import model_problems, sample_barrier_sets, verify_options  # noqa: E402
from uavcert.simulate import closed_loop_field, in_any_obstacle  # noqa: E402

DEFAULT = ["random-k4-s2", "random-k5-s3", "random-k6-s4"]


def scenario(name: str):  # noqa: ANN201 - a Scenario
    if name.startswith("random-k"):
        k, s = name.removeprefix("random-k").split("-s")
        return random_forest(int(k), seed=int(s))
    return load_scenario(name)


def word(test: SampledTest) -> str:
    """"yes" (a barrier exists on the samples), "no" (none exists), "?" (the LP ran out of time)."""
    return "?" if not test.settled else "yes" if test.feasible_on_samples else "no"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default=",".join(DEFAULT), help="comma-separated scenarios")
    ap.add_argument("--degrees", default="4,6", help="barrier degrees")
    ap.add_argument("--rates", default="", help="lambda values for dB/dt <= lambda B (true field only)")
    ap.add_argument("--samples", type=int, default=12000, help="states per set")
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds per LP ('?' when it runs out)")
    args = ap.parse_args()
    rates = [float(r) for r in args.rates.split(",") if r]
    print(f"{'scenario':14s} {'deg':>3s} {'obstacle':>8s} {'model':>6s} {'true':>6s} "
          + "".join(f"{f'true, {r:g} B':>11s}" for r in rates) + f" {'model [s]':>9s} {'x model':>8s}")
    for name in args.only.split(","):
        sc = scenario(name)
        for degree in (int(d) for d in args.degrees.split(",")):
            opts = verify_options("paper", barrier_degree=degree, derivative_region="outside")
            model, _ = fit_closed_loop(sc, opts.fit)
            nz = model.normalization
            problems = model_problems(sc, model, opts)
            rng = np.random.default_rng(0)
            for i, problem in enumerate(problems):
                pts = sample_barrier_sets(sc, nz, i, args.samples, rng, problem)
                # The derivative condition holds on the initial set too, but uniform domain
                # samples put only a handful there, where B < 0 and a rate bites hardest: add
                # the initial samples that lie in the derivative region (still a necessary test).
                x0 = pts["initial"][: args.samples // 6]
                dom = np.concatenate([pts["domain"], x0[problem.in_domain(x0)]])
                # The argument needs the condition only outside every obstacle (a trajectory
                # ends at its first contact), so no state inside one is asked about.
                pts = {**pts, "domain": dom[~in_any_obstacle(sc, nz.from_z(dom)[:, :2])]}
                t0 = time.perf_counter()
                by_model = sampled_feasibility(problem, pts, time_limit=args.time_limit)
                t_model = time.perf_counter() - t0
                # dz/dt of the true loop at the domain samples, in the normalised coordinates.
                true = closed_loop_field(sc, nz.from_z(pts["domain"])) / nz.half_width
                t1 = time.perf_counter()
                by_true = sampled_feasibility(problem, pts, field_values=true, time_limit=args.time_limit)
                t_true = time.perf_counter() - t1
                cells = []
                for r in rates:
                    rated = dataclasses.replace(problem, derivative_rate=-r)
                    cells.append(word(sampled_feasibility(rated, pts, field_values=true, time_limit=args.time_limit)))
                print(f"{name:14s} {degree:3d} {i:8d} {word(by_model):>6s} {word(by_true):>6s} "
                      + "".join(f"{c:>11s}" for c in cells)
                      + f" {t_model:9.1f} {t_true / t_model:8.2f}", flush=True)


if __name__ == "__main__":
    main()
