"""Would a perfect model help? The sampled LP test with the true field instead of the fit.

For the forests that the true loop does not straddle (random k4-s2, k5-s3, k6-s4; pass
others with --only), builds the paper method's barrier problems with the derivative
condition outside each obstacle (no collar, no band) at each degree, draws 12,000 states
per set (seed 0; the derivative samples also get 2,000 of the initial ones, and lose those
inside any obstacle), and runs
`barrier.sampled_feasibility` twice on the same states: with the fitted model p/q, and
with the true ray-casting field (`simulate.closed_loop_field`) given as `field_values`.
With --rates it repeats the true-field test for `dB/dt <= lambda B`. With --alternate R it
also tries Prajna's form `dB/dt <= L(z) B` (L sign-free, of degree 2, as the pipeline's
alternation) on the true field: an LP alternation on the same samples between B (L fixed)
and L (B fixed), each step maximising the smallest slack `s` of `-dB/dt + L B >= s`, with
`B <= 0` on the initial samples and `B >= 1` on the unsafe ones, for up to R rounds from
L = 0 (skipped where the plain true-field test already passes: L = 0 is a special case),
with coefficients within 1e6. Each step keeps the previous point feasible, so `s` never falls; "yes" where it
exceeds 1e-7, "?" where an LP ran out of its --time-limit, else "no" and the slack (in
the units of B, scaled by B >= 1 on the unsafe samples) where it stalled. This search is local: a "no"
there is evidence, not a proof.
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
from uavcert.fit import fit_closed_loop  # noqa: E402
from uavcert.options import VerifyOptions  # noqa: E402
from uavcert.polynomial import gradient_vandermonde, monomial_exponents, vandermonde  # noqa: E402
from uavcert.precheck import SampledTest, sampled_feasibility  # noqa: E402
from uavcert.programs import model_problems, sample_barrier_sets  # noqa: E402
from uavcert.simulate import closed_loop_field, in_any_obstacle  # noqa: E402

DEFAULT = ["random-k4-s2", "random-k5-s3", "random-k6-s4"]
TOL = 1e-7
"""Slack above which the alternation counts as a success (as ``sampled_feasibility``'s tolerance)."""
COEF = 1e6
"""Bound on the alternation's coefficients of B and L. With ``B >= 1`` on the unsafe samples
it must be far looser than the margin test's 1e3 (whose ``B >= t`` lets t be small): with
1e3 the alternation said "no" where the plain test, a special case (L = 0), said "yes"."""


def scenario(name: str):  # noqa: ANN201 - a Scenario
    if name.startswith("random-k"):
        k, s = name.removeprefix("random-k").split("-s")
        return random_forest(int(k), seed=int(s))
    return load_scenario(name)


def alternate_on_samples(
    problem, pts: dict[str, np.ndarray], field: np.ndarray, rounds: int, degree: int = 2, time_limit: float = 120.0
) -> tuple[float, bool]:
    """Largest slack s reached by the LP alternation of the module docstring (B, then L; each round both).

    Returns ``(s, settled)``; ``settled`` is False where an LP stopped without an answer (its
    time limit): then a negative ``s`` rules nothing out.
    """
    from scipy.optimize import linprog

    mons, lm = monomial_exponents(3, problem.degree), monomial_exponents(3, degree)
    dom = pts["domain"]
    vd, wd = vandermonde(dom, mons), vandermonde(dom, lm)
    # rows: grad B . f at each domain sample, linear in B's coefficients
    lie = sum(g * field[:, j : j + 1] for j, g in enumerate(gradient_vandermonde(dom, mons)))
    v0, vu = vandermonde(pts["initial"], mons), vandermonde(pts["unsafe"], mons)
    m, n = len(mons), len(dom)
    mult = np.zeros(len(lm))
    best = -np.inf
    opts = {"time_limit": time_limit}
    for _ in range(rounds):
        lk = wd @ mult  # B-step, variables (B, s): grad B . f - L B + s <= 0, B <= 0 on X0, B >= 1 on Xu
        a = np.vstack([np.hstack([lie - lk[:, None] * vd, np.ones((n, 1))]),
                       np.hstack([v0, np.zeros((len(v0), 1))]), np.hstack([-vu, np.zeros((len(vu), 1))])])
        b = np.concatenate([np.zeros(n + len(v0)), -np.ones(len(vu))])
        cost = np.zeros(m + 1)
        cost[-1] = -1.0
        res = linprog(cost, A_ub=a, b_ub=b, bounds=[(-COEF, COEF)] * m + [(None, 1.0)], method="highs", options=opts)
        if res.status != 0:
            return best, False
        coef, best = res.x[:m], max(best, -res.fun)
        if best > TOL:
            break
        bk = vd @ coef  # L-step, variables (L, s): -B L + s <= -grad B . f
        cost = np.zeros(len(lm) + 1)
        cost[-1] = -1.0
        res = linprog(cost, A_ub=np.hstack([-bk[:, None] * wd, np.ones((n, 1))]), b_ub=-(lie @ coef),
                      bounds=[(-COEF, COEF)] * len(lm) + [(None, 1.0)], method="highs", options=opts)
        if res.status != 0:
            return best, False
        mult, best = res.x[: len(lm)], max(best, -res.fun)
        if best > TOL:
            break
    return best, True


def word(test: SampledTest) -> str:
    """"yes" (a barrier exists on the samples), "no" (none exists), "?" (the LP ran out of time).

    A "yes" whose margin is below 0.01 carries it, e.g. "yes (3e-05)": such a barrier exists
    only with coefficients far larger than its values on the unsafe set.
    """
    if not test.settled:
        return "?"
    if not test.feasible_on_samples:
        return "no"
    return "yes" if test.margin >= 0.01 else f"yes ({test.margin:.0e})"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default=",".join(DEFAULT), help="comma-separated scenarios")
    ap.add_argument("--degrees", default="4,6", help="barrier degrees")
    ap.add_argument("--rates", default="", help="lambda values for dB/dt <= lambda B (true field only)")
    ap.add_argument("--samples", type=int, default=12000, help="states per set")
    ap.add_argument("--alternate", type=int, default=0, help="rounds of the L(z) B alternation (0: not run)")
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds per LP ('?' when it runs out)")
    args = ap.parse_args()
    rates = [float(r) for r in args.rates.split(",") if r]
    print(f"{'scenario':14s} {'deg':>3s} {'obstacle':>8s} {'model':>12s} {'true':>12s} "
          + "".join(f"{f'true, {r:g} B':>13s}" for r in rates)
          + (f" {'true, L(z) B':>14s}" if args.alternate else "") + f" {'model [s]':>9s} {'x model':>8s}")
    for name in args.only.split(","):
        sc = scenario(name)
        for degree in (int(d) for d in args.degrees.split(",")):
            opts = VerifyOptions.paper(barrier_degree=degree, derivative_region="outside")
            model, _ = fit_closed_loop(sc, opts.fit)
            nz = model.normalization
            problems = model_problems(sc, model, opts)
            rng = np.random.default_rng(0)
            for i, (bid, problem) in enumerate(problems):
                pts = sample_barrier_sets(sc, nz, bid, args.samples, rng, problem)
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
                if args.alternate and by_true.settled and by_true.feasible_on_samples:
                    cells.append("yes (L = 0)")  # the plain form is the special case L = 0
                elif args.alternate:
                    slack, settled = alternate_on_samples(problem, pts, true, args.alternate,
                                                          time_limit=args.time_limit)
                    cells.append("yes" if slack > TOL else f"no ({slack:.2g})" if settled else "?")
                print(f"{name:14s} {degree:3d} {i:8d} {word(by_model):>12s} {word(by_true):>12s} "
                      + "".join(f"{c:>13s}" for c in cells[: len(rates)])
                      + (f" {cells[-1]:>14s}" if args.alternate else "")
                      + f" {t_model:9.1f} {t_true / t_model:8.2f}", flush=True)


if __name__ == "__main__":
    main()
