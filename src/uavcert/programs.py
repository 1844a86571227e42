"""The barrier programs of a scenario: one :class:`~uavcert.problem.BarrierProblem` per barrier.

Every barrier (:class:`~uavcert.results.BarrierId`: an obstacle, or a psi face with heading
guards on) gets its sets from :func:`barrier_sets`, the exact rational sets of
:mod:`uavcert.sets` under the options that shape them. The solver's programs, the exact
check after the solve and the re-check of a file all take their sets from there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.model import RationalModel
from uavcert.options import VerifyOptions
from uavcert.polynomial import Normalization, Polynomial
from uavcert.problem import BarrierProblem
from uavcert.rational import to_polynomial
from uavcert.results import FACES, BarrierId
from uavcert.scenario import Scenario
from uavcert.sets import exact_sets

__all__ = ["barrier_ids", "barrier_problem", "barrier_sets", "model_problems", "sample_barrier_sets", "sample_in"]

FloatArray = NDArray[np.float64]


def barrier_ids(scenario: Scenario, options: VerifyOptions) -> tuple[BarrierId, ...]:
    """One id per obstacle, then the two heading guards if ``options.guards`` is on."""
    ids = tuple(BarrierId.of_obstacle(i) for i in range(len(scenario.obstacles)))
    return ids + (tuple(BarrierId.of_face(f) for f in FACES) if options.guards is not None else ())


def barrier_sets(
    scenario: Scenario, normalization: Normalization, bid: BarrierId, options: VerifyOptions
) -> dict[str, Any]:
    """The exact sets of barrier ``bid`` under ``options``: :func:`uavcert.sets.exact_sets`.

    Keys ``"initial"``, ``"unsafe"``, ``"domain"`` (pieces), in exact rationals. Only the
    collar, the derivative region and the guards' slab and region shape them.
    """
    guards = options.guards
    return exact_sets(scenario, normalization.center, normalization.half_width, bid.index, collar=options.collar,
                      derivative_region=options.barrier.region,
                      heading_slab=guards.slab if guards is not None else 0.05,
                      guard_region=guards.region if guards is not None else "box")


def _gram_margin(options: VerifyOptions) -> float:
    """The Gram margin of the programs.

    With an objective the optimum sits on the cone's boundary, where solver tolerances
    (about 1e-6) would eat a margin of 1e-6, so it is raised to 1e-4.
    """
    b = options.barrier
    return max(b.gram_margin, 1e-4) if b.volume_objective else b.gram_margin


def barrier_problem(scenario: Scenario, model: RationalModel, bid: BarrierId, options: VerifyOptions) -> BarrierProblem:
    """Barrier ``bid`` as SOS program data, in normalised coordinates.

    Obstacle i: initial set the initial box (one product inequality per coordinate);
    unsafe set the polygon as the intersection of its edge half-planes, each moved out by
    the collar, with psi in the domain's range (clipped to the domain's x-y box where the
    polygon reaches beyond it); derivative condition on the whole domain box (the paper's
    convex form, ``barrier.region="box"``) or only outside the grown obstacle
    (``"outside"``: one piece per edge whose outer half-plane meets the domain).
    A heading guard: unsafe set the slab ``1 - slab <= side * z_psi <= 1`` over the domain's
    x-y box. Why these conditions certify the max of the barriers: docs/method.md.
    """
    ex = barrier_sets(scenario, model.normalization, bid, options)

    def fl(polys: Sequence[Any]) -> tuple[Polynomial, ...]:
        return tuple(to_polynomial(g) for g in polys)

    b = options.barrier
    return BarrierProblem(
        variables=("z_x", "z_y", "z_psi"),
        field=tuple(model.p),
        denominator=model.q,
        initial=fl(ex["initial"]),
        unsafe=fl(ex["unsafe"]),
        domain=tuple(fl(p) for p in ex["domain"]),
        degree=b.degree,
        multiplier_degree=b.multiplier_degree,
        unsafe_margin=b.unsafe_margin,
        initial_margin=b.initial_margin,
        gram_margin=_gram_margin(options),
        disturbance=tuple(model.disturbance) if options.robust else (),
        volume_objective=b.volume_objective,
        invariant_variables=tuple(model.invariant_variables),
    )


def model_problems(
    scenario: Scenario, model: RationalModel, options: VerifyOptions
) -> list[tuple[BarrierId, BarrierProblem]]:
    """:func:`barrier_problem` for every id of :func:`barrier_ids`, in that order."""
    return [(bid, barrier_problem(scenario, model, bid, options)) for bid in barrier_ids(scenario, options)]


def sample_in(
    sets: Sequence[Polynomial], bounds: FloatArray, n: int, rng: np.random.Generator,
    transform: Callable[[FloatArray], None] | None = None,
) -> FloatArray:
    """Up to ``n`` points uniform in ``{g >= 0 for every g in sets}`` within the box ``bounds`` ``(k, 2)``.

    Rejection sampling, 50 tries of ``20 n`` candidates at most; fewer points come back
    where the set is a very small part of the box. ``transform`` (optional) rewrites each
    batch of candidates in place before the sets are tested.
    """
    k = bounds.shape[0]
    keep = np.zeros((0, k))
    for _ in range(50):
        cand = rng.uniform(bounds[:, 0], bounds[:, 1], size=(20 * n, k))
        if transform is not None:
            transform(cand)
        ok = np.ones(len(cand), dtype=bool)
        for g in sets:
            ok &= g.evaluate(cand) >= 0
        keep = np.concatenate([keep, cand[ok]])
        if len(keep) >= n:
            break
    return keep[:n]


def sample_barrier_sets(
    scenario: Scenario,
    nz: Normalization,
    bid: BarrierId,
    n: int,
    rng: np.random.Generator,
    problem: BarrierProblem,
) -> dict[str, FloatArray]:
    """Normalised sample points of barrier ``bid``'s three sets, for the sample checks.

    ``initial``: uniform in the initial box; ``unsafe``: uniform in ``problem.unsafe`` (for
    an obstacle drawn from its bounding box grown by 5 m plus its position uncertainty,
    clipped to the domain; for a guard from the whole domain); ``domain``: uniform in the
    domain box, kept where some derivative piece holds.
    """
    dom = scenario.domain
    lo, hi = dom.lower.copy(), dom.upper.copy()
    if bid.obstacle is not None:
        obstacle = scenario.obstacles[bid.obstacle]
        v = np.asarray(obstacle.vertices)
        pad = 5.0 + obstacle.position_uncertainty  # room for a collar; the sets decide
        lo[:2] = np.maximum(v.min(axis=0) - pad, lo[:2])
        hi[:2] = np.minimum(v.max(axis=0) + pad, hi[:2])
    unsafe = np.zeros((0, 3))
    if np.all(hi > lo):
        bounds = np.stack([nz.to_z(lo[None])[0], nz.to_z(hi[None])[0]], axis=1)
        unsafe = sample_in(problem.unsafe, bounds, n, rng)
    domain = nz.to_z(dom.sample(rng, 2 * n))
    return {
        "initial": nz.to_z(scenario.initial_set.sample(rng, n)),
        "unsafe": unsafe,
        "domain": domain[problem.in_domain(domain)][:n],
    }
