"""The sets of the barrier programs in exact rational arithmetic, rebuilt from the scenario.

:func:`exact_obstacle_sets` and :func:`exact_heading_sets` (both behind :func:`exact_sets`)
build the set polynomials of the obstacles' and the heading guards' programs
(:func:`uavcert.programs.barrier_problem`) in exact rationals from the scenario's floats and
the float normalisation ``z = (s - center) / half_width`` (each an exact rational): the
initial box and the domain box from their exact bounds, each obstacle edge from its exact
(unnormalised) normal, moved out by at least the collar. The float sets that the solver
sees are these rounded to binary64 (:func:`uavcert.rational.to_polynomial`); the exact
check of :mod:`uavcert.exact` uses the exact ones, so the rounding of the set polynomials
is absorbed in its projection like any other residual.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from uavcert.problem import BarrierProblem
from uavcert.rational import Exponent, RationalPolynomial, _exact, to_rational
from uavcert.scenario import Scenario

__all__ = [
    "exact_obstacle_sets",
    "exact_heading_sets",
    "exact_sets",
    "exact_problem_sets",
    "GUARD_PIECES_MAX",
]


def _linear(coeffs: Sequence[Fraction], const: Fraction) -> RationalPolynomial:
    k = len(coeffs)
    terms: dict[Exponent, Fraction] = {(0,) * k: const}
    for j, c in enumerate(coeffs):
        e = [0] * k
        e[j] = 1
        terms[tuple(e)] = c
    return RationalPolynomial(terms, k)


def _interval(j: int, lo: Fraction, hi: Fraction, k: int = 3) -> RationalPolynomial:
    """``(z_j - lo)(hi - z_j) / ((hi - lo)/2)^2`` exactly: ``>= 0`` iff ``lo <= z_j <= hi``."""
    zj = RationalPolynomial.variable(j, k)
    scale = ((hi - lo) / 2) ** 2
    return ((zj - lo) * (hi - zj)) * (1 / scale)


def _box(lower: Iterable[float], upper: Iterable[float], c: Sequence[Fraction], h: Sequence[Fraction]) -> tuple[
    RationalPolynomial, ...
]:
    out = []
    for j, (lo, hi) in enumerate(zip(lower, upper)):
        a = (to_rational(lo) - c[j]) / h[j]
        b = (to_rational(hi) - c[j]) / h[j]
        out.append(_interval(j, a, b))
    return tuple(out)


def _sqrt_upper(x: Fraction, bits: int = 64) -> Fraction:
    """A rational ``r >= sqrt(x)``, exact where ``x`` is the square of a rational, else within ``2^-bits`` relative."""
    num, den = x.numerator, x.denominator
    rn, rd = math.isqrt(num), math.isqrt(den)
    if rn * rn == num and rd * rd == den:
        return Fraction(rn, rd)
    scale = 1 << (2 * bits)
    m = num * den * scale
    r = math.isqrt(m)
    if r * r != m:
        r += 1
    return Fraction(r, den << bits)


def exact_obstacle_sets(
    scenario: Scenario,
    center: ArrayLike,
    half_width: ArrayLike,
    index: int,
    *,
    collar: float = 0.0,
    derivative_region: str = "box",
) -> dict[str, Any]:
    """The sets of :func:`uavcert.programs.barrier_problem` for obstacle ``index``, exactly.

    Everything is in the normalised coordinates ``z = (s - center) / half_width``, with
    ``center`` and ``half_width`` (floats) taken as exact rationals, as are the
    scenario's vertices and bounds and ``collar``.

    Returns
    -------
    dict
        ``"initial"``: one polynomial per coordinate, ``(z_j - a)(b - z_j)/((b - a)/2)^2``
        with ``a = (lo_j - c_j)/h_j``, ``b = (hi_j - c_j)/h_j`` exact (the initial box);
        ``"unsafe"``: per edge ``k`` of the polygon, ``offset - n . (c + h z)`` with the
        exact unnormalised outward normal ``n = (e_y, -e_x)`` of the edge vector ``e``
        and ``offset = n . v_k + collar * |n|^ + r (|n_x| + |n_y|)`` (``r`` the obstacle's
        ``position_uncertainty``: the union over its translations), divided by the 1-norm of its linear part
        (positive, so ``{g >= 0}`` is exactly a closed half-plane). ``|n|^`` is ``|n|``
        where that is rational (axis-aligned edges, Pythagorean directions) and a rational
        upper bound within ``2^-64`` relative otherwise, so each edge moves out by at
        least ``collar`` metres. Then the domain's x and y intervals where the (grown)
        polygon reaches beyond the domain (as the pipeline decides it), and always the
        domain's psi interval;
        ``"domain"``: the derivative pieces in the ``k = 3`` state variables: the domain
        box (three such intervals) for ``derivative_region="box"``; for ``"outside"``
        one piece per edge whose outer half-plane ``-g >= 0`` meets the domain box, "box
        and ``-g >= 0``" (the same ``g`` as in ``"unsafe"``, so the pieces and the grown
        obstacle cover the box exactly), or the box alone if there is none.
        Domain intervals come from the scenario's exact bounds; with the normalisation
        ``center = (lo + hi)/2``, ``half_width = (hi - lo)/2`` exact in binary64 (the usual
        case) they are exactly ``1 - z_j^2``.

    The float sets the solver works with are these rounded coefficient-wise
    (:func:`~uavcert.rational.to_polynomial`); the exact check uses these.
    """
    if derivative_region not in ("box", "outside"):
        raise ValueError(f"derivative_region must be 'box' or 'outside', got {derivative_region!r}")
    c, h = _normalisation(center, half_width)
    grow = to_rational(collar)
    if grow < 0:
        raise ValueError(f"collar must be >= 0, got {collar}")
    dom, ini = scenario.domain, scenario.initial_set
    verts = [(to_rational(x), to_rational(y)) for x, y in scenario.obstacles[index].vertices]
    unc = to_rational(scenario.obstacles[index].position_uncertainty)
    corners = [(to_rational(x), to_rational(y)) for x in dom.x for y in dom.y]
    unsafe: list[RationalPolynomial] = []
    outer: list[RationalPolynomial] = []
    m = len(verts)
    for k in range(m):
        (x0, y0), (x1, y1) = verts[k], verts[(k + 1) % m]
        nx, ny = y1 - y0, -(x1 - x0)
        offset = nx * x0 + ny * y0
        if grow:
            offset += grow * _sqrt_upper(nx * nx + ny * ny)
        if unc:
            # Every translation in [-r, r]^2: the Minkowski sum with the square, whose
            # support in direction n is r (|n_x| + |n_y|).
            offset += unc * (abs(nx) + abs(ny))
        lin = [-nx * h[0], -ny * h[1], Fraction(0)]
        const = offset - nx * c[0] - ny * c[1]
        s = abs(lin[0]) + abs(lin[1])
        g = _linear([a / s for a in lin], const / s)
        unsafe.append(g)
        if max(nx * px + ny * py for px, py in corners) > offset:  # the outer half-plane meets the domain
            outer.append(-g)
    domain_box = _box(dom.lower, dom.upper, c, h)
    xs = [x for x, _ in verts]
    ys = [y for _, y in verts]
    lo_x, hi_x, lo_y, hi_y = (to_rational(v) for v in (*dom.x, *dom.y))
    if min(xs) - grow - unc < lo_x or max(xs) + grow + unc > hi_x:
        unsafe.append(domain_box[0])
    if min(ys) - grow - unc < lo_y or max(ys) + grow + unc > hi_y:
        unsafe.append(domain_box[1])
    unsafe.append(domain_box[2])
    if derivative_region == "outside":
        pieces = tuple(domain_box + (g,) for g in outer) or (domain_box,)
    else:
        pieces = (domain_box,)
    return {
        "initial": _box(ini.lower, ini.upper, c, h),
        "unsafe": tuple(unsafe),
        "domain": pieces,
    }


GUARD_PIECES_MAX = 16
"""Most derivative pieces a heading guard gets with ``guard_region="outside"``; beyond, the box."""


def exact_heading_sets(
    scenario: Scenario,
    center: ArrayLike,
    half_width: ArrayLike,
    side: int,
    *,
    heading_slab: float = 0.05,
    guard_region: str = "box",
    collar: float = 0.0,
) -> dict[str, Any]:
    """The sets of :func:`uavcert.programs.barrier_problem` for a heading guard (psi face ``side``), exactly.

    ``"unsafe"``: the slab ``(side * z_psi - (1 - w)) / w >= 0`` (``w = heading_slab``,
    exact), then the domain's x, y and psi intervals; ``"initial"``: the initial box;
    ``"domain"``: the domain box (``guard_region="box"``), or with ``"outside"`` the
    part of it outside every obstacle grown by ``collar``: one piece per choice of one
    outer edge half-plane of each obstacle (the ``"outside"`` pieces of
    :func:`exact_obstacle_sets`), "box and those half-planes". That is enough for the
    max-combination argument (a trajectory from the certified set is outside every grown
    obstacle until it first touches one). Beyond :data:`GUARD_PIECES_MAX` pieces the box
    is kept. Keys and forms as in :func:`exact_obstacle_sets`.
    """
    if guard_region not in ("box", "outside"):
        raise ValueError(f"guard_region must be 'box' or 'outside', got {guard_region!r}")
    if side not in (1, -1):
        raise ValueError(f"side must be +1 or -1, got {side}")
    c, h = _normalisation(center, half_width)
    w = to_rational(heading_slab)
    if not 0 < w <= 2:
        raise ValueError(f"heading_slab must be in (0, 2], got {heading_slab}")
    dom, ini = scenario.domain, scenario.initial_set
    zp = RationalPolynomial.variable(2, 3)
    slab = (zp * side - (1 - w)) * (1 / w)
    domain_box = _box(dom.lower, dom.upper, c, h)
    pieces: tuple[tuple[RationalPolynomial, ...], ...] = (domain_box,)
    if guard_region == "outside" and scenario.obstacles:
        # Each obstacle's outside pieces are "box and one outer half-plane": keep the half-planes.
        outer = [
            [piece[len(domain_box):] for piece in
             exact_obstacle_sets(scenario, center, half_width, i, collar=collar, derivative_region="outside")["domain"]]
            for i in range(len(scenario.obstacles))
        ]
        if math.prod(len(o) for o in outer) <= GUARD_PIECES_MAX:
            pieces = tuple(domain_box + tuple(g for part in combo for g in part) for combo in itertools.product(*outer))
    return {
        "initial": _box(ini.lower, ini.upper, c, h),
        "unsafe": (slab, *domain_box),
        "domain": pieces,
    }


def exact_sets(
    scenario: Scenario,
    center: ArrayLike,
    half_width: ArrayLike,
    index: int,
    *,
    collar: float = 0.0,
    derivative_region: str = "box",
    heading_slab: float = 0.05,
    guard_region: str = "box",
) -> dict[str, Any]:
    """Exact sets of barrier ``index``: an obstacle (``>= 0``) or a heading guard (``-1``: psi_max, ``-2``: psi_min).

    The numbering of :attr:`uavcert.results.BarrierId.index`; see
    :func:`exact_obstacle_sets` and :func:`exact_heading_sets`.
    """
    if index >= 0:
        return exact_obstacle_sets(scenario, center, half_width, index, collar=collar,
                                   derivative_region=derivative_region)
    if index in (-1, -2):
        return exact_heading_sets(scenario, center, half_width, 1 if index == -1 else -1, heading_slab=heading_slab,
                                  guard_region=guard_region, collar=collar)
    raise ValueError(f"barrier index must be >= 0 (obstacle) or -1 / -2 (heading guard), got {index}")


def _normalisation(center: ArrayLike, half_width: ArrayLike) -> tuple[list[Fraction], list[Fraction]]:
    c = [to_rational(x) for x in np.asarray(center, dtype=float).reshape(-1).tolist()]
    h = [to_rational(x) for x in np.asarray(half_width, dtype=float).reshape(-1).tolist()]
    if len(c) != 3 or len(h) != 3 or any(x <= 0 for x in h):
        raise ValueError("center and half_width must have 3 entries, half_width > 0")
    return c, h


def exact_problem_sets(problem: BarrierProblem) -> dict[str, Any]:
    """The sets of a :class:`~uavcert.problem.BarrierProblem` with its float coefficients taken exactly.

    For problems whose sets are given as floats in the first place (e.g. from
    :func:`uavcert.engine.find_barrier`); same keys as :func:`exact_obstacle_sets`.
    """
    return {
        "initial": tuple(_exact(g) for g in problem.initial),
        "unsafe": tuple(_exact(g) for g in problem.unsafe),
        "domain": tuple(tuple(_exact(g) for g in piece) for piece in problem.domain),
    }
