"""Forest names of the benchmarks: a built-in scenario name, or ``K:SEED`` for ``random_forest(K, seed=SEED)``."""

from __future__ import annotations

from uavcert.forests import random_forest
from uavcert.scenario import Scenario, load_scenario


def scenario(name: str) -> Scenario:
    """``"forest3"`` -> the built-in; ``"4:7"`` -> the random forest of 4 obstacles, seed 7."""
    if ":" in name:
        k, s = name.split(":")
        return random_forest(int(k), seed=int(s))
    return load_scenario(name)
