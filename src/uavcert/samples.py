"""Samples of the true closed-loop field, and the exact kinematics' interpolants (numpy only).

The fit (:mod:`uavcert.fit`) and the re-check of a file (:mod:`uavcert.recheck`) draw the
true field the same way: uniform states of the free domain, optionally farther than a
clearance from every obstacle, spread over translated environments where obstacles carry
a position uncertainty. ``x' = -v sin psi`` and ``y' = v cos psi`` enter the trusted model
as Chebyshev interpolants of sin and cos with a rigorous error bound.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.geometry import distance_to_polygon
from uavcert.polynomial import Polynomial
from uavcert.scenario import Scenario
from uavcert.simulate import closed_loop_field, in_any_obstacle

__all__ = ["UNCERTAIN_VARIANTS", "sample_field", "translated_variants", "trig_interpolant"]

FloatArray = NDArray[np.float64]


UNCERTAIN_VARIANTS = 8
"""Environments drawn when obstacles carry a position uncertainty (see :func:`sample_field`)."""


def translated_variants(scenario: Scenario, count: int, rng: np.random.Generator) -> list[Scenario]:
    """``count`` copies of ``scenario``, each obstacle moved uniformly within its position uncertainty."""
    out = []
    for _ in range(count):
        obstacles = []
        for o in scenario.obstacles:
            r = o.position_uncertainty
            d = rng.uniform(-r, r, size=2) if r else np.zeros(2)
            obstacles.append({"vertices": [[x + d[0], y + d[1]] for x, y in o.vertices]})
        out.append(scenario.replace(obstacles=obstacles))
    return out


def sample_field(
    scenario: Scenario, n: int, seed: Any, clearance: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """Sample the true closed-loop field at ``n`` states of the free part of the domain.

    States are drawn uniformly (independently) from the domain box with
    ``numpy.random.default_rng(seed)``; those whose ``(x, y)`` lies in a closed obstacle are
    discarded and more are drawn until ``n`` are kept, so the kept states are uniform on the
    domain minus the obstacles.

    Parameters
    ----------
    scenario
        The scenario.
    n
        Number of states kept (>= 1).
    seed
        Anything ``numpy.random.default_rng`` accepts (an int, or a list of ints).
    clearance
        Also leave out states closer than this [m] to an obstacle.

    With obstacles that carry a ``position_uncertainty``, the samples are spread over
    :data:`UNCERTAIN_VARIANTS` environments with the obstacles translated uniformly within
    their boxes, so that the fit (and its error band) covers the translations.

    Returns
    -------
    states : ndarray
        ``(n, 3)`` states ``(x [m], y [m], psi [rad])``.
    ds_dt : ndarray
        ``(n, 3)`` true field: ``x'`` [m/s], ``y'`` [m/s], ``psi'`` [rad/s].

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> s, f = sample_field(load_scenario("corridor"), 5, seed=0)
    >>> s.shape, f.shape, bool(np.all(np.abs(s[:, 0]) < 5.0))
    ((5, 3), (5, 3), True)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if any(o.position_uncertainty for o in scenario.obstacles):
        # Uncertain obstacles: the samples are spread evenly over UNCERTAIN_VARIANTS
        # environments, each with every obstacle translated uniformly within its box.
        rng = np.random.default_rng(seed)
        parts = [n // UNCERTAIN_VARIANTS + (1 if i < n % UNCERTAIN_VARIANTS else 0) for i in range(UNCERTAIN_VARIANTS)]
        out = [
            sample_field(env, m, rng.integers(2**32), clearance)
            for env, m in zip(translated_variants(scenario, UNCERTAIN_VARIANTS, rng), parts, strict=True)
            if m > 0
        ]
        return np.concatenate([a for a, _ in out]), np.concatenate([b for _, b in out])
    rng = np.random.default_rng(seed)
    kept: list[FloatArray] = []
    count, empty_rounds = 0, 0
    while count < n:
        draw = scenario.domain.sample(rng, max(2 * (n - count), 256))
        free = draw[~in_any_obstacle(scenario, draw)]
        if clearance > 0:
            near = np.zeros(len(free), dtype=bool)
            for poly in scenario.polygons:
                near |= distance_to_polygon(free[:, :2], poly) < clearance
            free = free[~near]
        if free.shape[0] == 0:
            empty_rounds += 1
            if empty_rounds >= 50:
                raise ValueError(f"{scenario.name}: obstacles cover the domain; nothing to sample")
            continue
        kept.append(free[: n - count])
        count += kept[-1].shape[0]
    states = np.concatenate(kept)
    return states, closed_loop_field(scenario, states)


def trig_interpolant(func: str, center: float, half_width: float, degree: int) -> tuple[Polynomial, float]:
    """Chebyshev interpolant of ``sin`` or ``cos`` of ``psi = center + half_width * z`` on z in [-1, 1].

    Returns the polynomial in ``z`` (as a polynomial in 3 variables, in the last one) and a
    rigorous bound on ``|f - P|`` over [-1, 1]: the largest error on a grid of spacing h
    plus ``h / 2`` times a Lipschitz bound of ``f - P`` (``half_width`` plus the sum of the
    absolute coefficients of ``P'``).

    Examples
    --------
    >>> p, err = trig_interpolant("sin", 0.0, 1.3, 3)
    >>> bool(err < 5e-3 and abs(float(p.evaluate([[0, 0, 0.5]])[0]) - np.sin(0.65)) <= err)
    True
    """
    f = {"sin": np.sin, "cos": np.cos}[func]
    coef_cheb: Any = np.polynomial.chebyshev.chebinterpolate(
        lambda z: f(center + half_width * z), degree  # type: ignore[type-var]
    )
    power: FloatArray = np.array(np.polynomial.chebyshev.cheb2poly(coef_cheb), dtype=np.float64)
    grid = np.linspace(-1.0, 1.0, 200_001)
    h = grid[1] - grid[0]
    err_grid = float(np.max(np.abs(f(center + half_width * grid) - np.polynomial.polynomial.polyval(grid, power))))
    lipschitz = half_width + float(np.sum(np.abs(np.arange(1, len(power)) * power[1:])))
    bound = err_grid + 0.5 * h * lipschitz + 1e-15
    terms: dict[tuple[int, ...], float] = {(0, 0, d): float(c) for d, c in enumerate(power) if c != 0.0}
    return Polynomial.from_terms(terms, 3), bound
