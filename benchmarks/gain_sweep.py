"""How the built-in controller gains were chosen: crash rate over a grid of gains.

For each (c1, c2, c3) on a small grid, simulate the true closed loop from states drawn
uniformly in the domain, outside obstacles, on forest3 and on random forests with
6 obstacles, and print the crash fraction (collisions among states that start clear).

Run:  python benchmarks/gain_sweep.py [--n 400]
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from uavcert.forests import random_forest
from uavcert.scenario import load_scenario
from uavcert.simulate import in_any_obstacle, simulate


def crash_rate(scenario, n: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    s = scenario.domain.sample(rng, 3 * n)
    s = s[~in_any_obstacle(scenario, s)][:n]
    return float(np.mean(simulate(scenario, s).collided))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=400)
    args = ap.parse_args()
    bases = [load_scenario("forest3")] + [random_forest(6, seed=k) for k in range(3)]
    print("c1     c2     c3    crash(forest3)  crash(random6, mean of 3)")
    for c1, c2, c3 in itertools.product([0.5, 1.0, 2.0, 4.0], [0.5, 1.0, 2.0], [6.0, 12.0]):
        rates = []
        for b in bases:
            d = b.to_dict()
            d["controller"].update(c1=c1, c2=c2, c3=c3)
            rates.append(crash_rate(b.replace(controller=d["controller"]), args.n, seed=7))
        print(f"{c1:<6} {c2:<6} {c3:<5} {rates[0]:<15.3f} {np.mean(rates[1:]):.3f}", flush=True)


if __name__ == "__main__":
    main()
