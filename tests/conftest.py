"""Canonical small scenarios and the shared corridor verifications of the tests.

``scenario_dict(...)`` builds a valid ``uavcert.scenario/1`` dictionary (the parsed TOML)
with every table present; keyword arguments replace whole tables or top-level keys, so a
test can break exactly one field. The fixtures wrap the usual scenes built from it.

The corridor verifications (seconds to tens of seconds each) run once per test session,
one per configuration, with their certificate files: ``corridor_paper`` (the paper method
at the ``FAST`` sample counts), ``corridor_trusted`` (the trusted method with the dense
programs) and ``corridor_sparse`` (the trusted default on the corridor, sparse bases). A
test that needs other settings runs its own verification.
"""

from __future__ import annotations

import copy
import os
from typing import Any

import numpy as np
import pytest
from hypothesis import settings

from uavcert import load_scenario
from uavcert.campaign import process_map
from uavcert.certificate import write_certificate
from uavcert.model import FitOptions
from uavcert.options import VerifyOptions
from uavcert.pipeline import verify
from uavcert.scenario import Scenario, scenario_from_dict

# Property tests draw the same examples on every run (a test lane must not flake); set
# UAVCERT_HYPOTHESIS=explore to draw fresh ones when hunting for new failures.
settings.register_profile("lane", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("explore" if os.environ.get("UAVCERT_HYPOTHESIS") == "explore" else "lane")

# A 2 m x 2 m square 4 m straight ahead of the origin (the shape of forest3-straddled's square).
SQUARE = [[-1.0, 4.0], [1.0, 4.0], [1.0, 6.0], [-1.0, 6.0]]

BASE: dict[str, Any] = {
    "format": "uavcert.scenario/1",
    "name": "test",
    "aircraft": {"speed": 10.0},
    "sensor": {"rays": 101, "fov_deg": 100.0, "max_range": 25.0},
    "controller": {"kind": "reactive", "c1": 1.0, "c2": 1.0, "c3": 12.0, "goal_heading": 0.0},
    "domain": {"x": [-12.0, 12.0], "y": [-12.0, 30.0], "psi": [-1.3, 1.3]},
    "initial_set": {"x": [-1.0, 1.0], "y": [-10.0, -8.0], "psi": [-0.1, 0.1]},
    "obstacles": [],
}


def scenario_dict(
    obstacles: list[list[list[float]]] | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """A valid scenario dictionary; ``obstacles`` is a list of vertex lists.

    Every other keyword replaces a top-level key (``sensor={...}``) or, written as
    ``table__key=value`` (``sensor__rays=3``), one key of a table.
    """
    d = copy.deepcopy(BASE)
    if obstacles is not None:
        d["obstacles"] = [{"vertices": [list(map(float, v)) for v in o]} for o in obstacles]
    for key, value in changes.items():
        if "__" in key:
            table, sub = key.split("__", 1)
            d[table][sub] = value
        else:
            d[key] = value
    return d


def make(obstacles: list[list[list[float]]] | None = None, **changes: Any) -> Scenario:
    """``scenario_from_dict(scenario_dict(obstacles, **changes))``."""
    return scenario_from_dict(scenario_dict(obstacles, **changes))


def mirror_scenario(scenario: Scenario) -> Scenario:
    """The scenario reflected in the y axis (x -> -x, psi -> -psi), vertices kept CCW."""
    d = scenario.to_dict()
    for box in ("domain", "initial_set"):
        lo, hi = d[box]["x"]
        d[box]["x"] = [-hi, -lo]
        plo, phi = d[box]["psi"]
        d[box]["psi"] = [-phi, -plo]
    d["controller"]["goal_heading"] = -d["controller"]["goal_heading"]
    d["obstacles"] = [{"vertices": [[-x, y] for x, y in reversed(o["vertices"])]} for o in d["obstacles"]]
    return scenario_from_dict(d)


@pytest.fixture
def make_scenario_dict():
    """The :func:`scenario_dict` helper, as a fixture."""
    return scenario_dict


@pytest.fixture
def make_scenario():
    """The :func:`make` helper, as a fixture."""
    return make


@pytest.fixture
def mirror():
    """The :func:`mirror_scenario` helper, as a fixture."""
    return mirror_scenario


@pytest.fixture
def empty_scene() -> Scenario:
    """No obstacles at all."""
    return make([])


@pytest.fixture
def square_scene() -> Scenario:
    """One 2 m square from y = 4 to y = 6, |x| <= 1."""
    return make([SQUARE])


@pytest.fixture
def forest_scene() -> Scenario:
    """The three forest3-straddled obstacles (square moved to x = -1..1, triangle, pentagon)."""
    return make(
        [
            SQUARE,
            [[-7.5, 13.0], [-4.0, 12.0], [-5.0, 16.0]],
            [[4.0, 17.0], [6.5, 16.5], [7.5, 19.0], [5.5, 21.0], [3.5, 19.5]],
        ]
    )


@pytest.fixture
def corridor_scene() -> Scenario:
    """Two long walls at |x| >= 5 m."""
    return make(
        [
            [[-8.0, -100.0], [-5.0, -100.0], [-5.0, 100.0], [-8.0, 100.0]],
            [[5.0, -100.0], [8.0, -100.0], [8.0, 100.0], [5.0, 100.0]],
        ],
        domain={"x": [-6.0, 6.0], "y": [-10.0, 10.0], "psi": [-1.3, 1.3]},
        initial_set={"x": [-1.0, 1.0], "y": [-9.0, -7.0], "psi": [-0.2, 0.2]},
    )


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator (each test gets a fresh one)."""
    return np.random.default_rng(20240611)


# ----------------------------------------------------------------------------- shared corridor verifications

FAST = VerifyOptions.paper(
    fit=FitOptions(samples=4000), check_samples=3000, volume_samples=20000, true_loop_samples=150, safe_set_samples=200
)


@pytest.fixture(scope="session")
def corridor_paper(tmp_path_factory):
    """The corridor verified by the paper method at the ``FAST`` sample counts: ``(v, certificate path)``."""
    v = verify(load_scenario("corridor"), FAST)
    path = write_certificate(v, tmp_path_factory.mktemp("paper") / "certificate.json")
    return v, path


@pytest.fixture(scope="session")
def corridor_trusted(tmp_path_factory):
    """The corridor verified by the trusted method, dense: ``(v, certificate path)``."""
    # All three variables (the dense programs, 1.5 m collar); the sparse corridor default
    # is ``corridor_sparse``.
    opts = VerifyOptions.trusted(
        fit_changes={"samples": 6000, "holdout": 6000}, check_samples=2000, volume_samples=20000,
        true_loop_samples=300, safe_set_samples=1000, refine_rounds=0, alternation_rounds=0, invariance="none",
    )
    v = verify(load_scenario("corridor"), opts, mapper=process_map(2))
    path = write_certificate(v, tmp_path_factory.mktemp("trusted") / "certificate.json")
    return v, path


@pytest.fixture(scope="session")
def corridor_sparse(tmp_path_factory):
    """The corridor verified by the trusted default there (sparse bases): ``(v, certificate path)``."""
    # The default on the corridor (sparse, p5/q4, 0.5 m collar), with fewer samples and the
    # convex programs only: the sparse alternation (its multipliers' affine bases in y) and its
    # file's re-check run in the e2e lane (test_bases.test_cli_says_when_it_uses_the_sparse_bases).
    opts = VerifyOptions.trusted(
        fit_changes={"samples": 6000, "holdout": 6000}, check_samples=2000, volume_samples=20000,
        true_loop_samples=300, safe_set_samples=500, refine_rounds=0, alternation_rounds=0,
    )
    v = verify(load_scenario("corridor"), opts, mapper=process_map(2))
    return v, write_certificate(v, tmp_path_factory.mktemp("sparse") / "certificate.json")


@pytest.fixture
def coarse_figures(monkeypatch):
    """``uavcert.report``'s level-set and fit figures on coarser grids, for this test only.

    For tests of what :func:`uavcert.report.write_report` writes (the files, their names, the
    page's words), not of the pictures: the level sets on 61 points across x instead of 241,
    their true-loop shading on 21 instead of 81 (about 15 times fewer simulations) and the
    fit figure on 41 instead of 121. The defaults are patched in place, so ``write_report``
    is called as usual.
    """
    from uavcert import report

    coarse = ((report.plot_level_sets, {"grid": 61, "truth_grid": 21}), (report.plot_fit_quality, {"grid": 41}))
    for func, grids in coarse:
        for name, value in grids.items():
            assert name in func.__kwdefaults__, (func.__name__, name)  # a renamed option must not go unnoticed
            monkeypatch.setitem(func.__kwdefaults__, name, value)
