"""Random forests: reproducible scenarios of non-overlapping convex polygonal obstacles.

:func:`random_forest` keeps a base scenario's aircraft, sensor, controller, domain and
initial set and places new obstacles ahead of the initial set; the result is validated
like any scenario file (:func:`uavcert.scenario.scenario_from_dict`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from uavcert.geometry import ConvexPolygon, polygon_problem, polygons_overlap
from uavcert.scenario import Scenario, load_scenario, scenario_from_dict

__all__ = ["random_forest"]


def random_forest(
    n_obstacles: int,
    seed: int,
    *,
    base: Scenario | None = None,
    radius: tuple[float, float] = (1.0, 2.5),
    gap: float = 1.0,
) -> Scenario:
    """A reproducible random forest of non-overlapping convex polygons.

    Each obstacle has 3 to 8 vertices at sorted random angles on a circle of random
    radius, so it is convex by construction; circumscribed circles stay ``gap`` metres
    apart and clear of the initial set, and centres lie in the domain ahead of it.

    Parameters
    ----------
    n_obstacles
        Number of obstacles K (>= 0).
    seed
        Seed of ``numpy.random.default_rng``; the same seed gives the same forest.
    base
        Scenario whose aircraft, sensor, controller, domain and initial set are kept
        (default: the built-in ``forest3``).
    radius
        Range of circumradii [m].
    gap
        Clearance between obstacles and around the initial set [m].

    Examples
    --------
    >>> f = random_forest(4, seed=1)
    >>> len(f.obstacles), f.name
    (4, 'random-k4-s1')
    >>> random_forest(4, seed=1) == f
    True
    """
    if n_obstacles < 0:
        raise ValueError(f"n_obstacles must be >= 0, got {n_obstacles}")
    base = base if base is not None else load_scenario("forest3")
    rng = np.random.default_rng(seed)
    dom, ini = base.domain, base.initial_set
    x_lo, x_hi = dom.x[0] + 1.0, dom.x[1] - 1.0
    y_lo, y_hi = ini.y[1] + radius[1] + gap, dom.y[1] - 1.0
    circles: list[tuple[float, float, float]] = []
    obstacles: list[dict[str, Any]] = []
    tries = 0
    while len(obstacles) < n_obstacles:
        tries += 1
        if tries > 20000:
            raise ValueError(f"could not place {n_obstacles} obstacles in the domain (try fewer)")
        cx, cy = rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)
        rad = rng.uniform(*radius)
        if any(math.hypot(cx - ox, cy - oy) < rad + orad + gap for ox, oy, orad in circles):
            continue
        m = int(rng.integers(3, 9))
        angles = np.sort(rng.uniform(0, 2 * np.pi, size=m))
        gaps = np.diff(np.append(angles, angles[0] + 2 * np.pi))
        if np.min(gaps) < 0.35 or np.max(gaps) > np.pi * 0.9:
            continue
        verts = [[round(cx + rad * math.cos(t), 4), round(cy + rad * math.sin(t), 4)] for t in angles]
        if polygon_problem(verts) is not None:
            continue
        poly = ConvexPolygon.from_vertices(verts)
        grown = ConvexPolygon.from_vertices(
            [[ini.x[0] - gap, ini.y[0] - gap], [ini.x[1] + gap, ini.y[0] - gap],
             [ini.x[1] + gap, ini.y[1] + gap], [ini.x[0] - gap, ini.y[1] + gap]]
        )
        if polygons_overlap(poly, grown):
            continue
        circles.append((cx, cy, rad))
        obstacles.append({"vertices": verts})
    d = base.to_dict()
    d["name"] = f"random-k{n_obstacles}-s{seed}"
    d["obstacles"] = obstacles
    return scenario_from_dict(d, source=f"{d['name']}.toml")
