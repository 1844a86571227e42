"""Exact proofs of the SOS identities in rational arithmetic (Peyrl & Parrilo, 2008).

The float checker of :mod:`uavcert.check` proves an identity up to the rounding of its
own eigenvalue computation. This module removes that last gap: every number involved is
taken as the exact rational it denotes (a binary64 value is a dyadic fraction, and
``Fraction(x)`` is exact), and for each identity

    target - sum_k lambda_k g_k  ==  b^T G b                                    (*)

it

1. recomputes ``target`` exactly from the barrier, the model and the margins, and the
   set polynomials ``g_k`` exactly from the scenario (:func:`exact_obstacle_sets`);
2. rounds the solver's float Gram matrix ``G`` to the nearest multiples of
   ``2^-denominator_bits`` (symmetrically);
3. projects the rounded matrix exactly onto the affine space ``{G : b^T G b == R}``,
   ``R`` the left-hand side of (*). The constraints match monomials, so ``A A^T`` is
   diagonal and the orthogonal projection adds ``r_a / N_a`` to each of the ``N_a``
   ordered Gram entries ``(i, j)`` with ``b_i + b_j = a`` (``r`` the exact coefficient
   residual); the result is symmetric and satisfies (*) exactly. A residual monomial
   that no Gram entry carries fails the check;
4. checks the projected rational matrix positive definite exactly: fraction-free
   symmetric Gaussian elimination (Bareiss) over the integers after clearing
   denominators, which yields every leading principal minor; all must be > 0, i.e.
   every LDL^T pivot is > 0. (python-flint integers are used when installed, Python
   integers otherwise; the arithmetic is exact either way.)

A passed check is a proof that ``R`` is a sum of squares, with nothing rounded: the
projected rational matrix ``G'`` *is* the proof. It can be stored (:func:`gram_to_json`,
numbers where they are binary64 values, strings ``"p/q"`` otherwise, as FORMATS.md
section 3 allows) and re-checked as it is (mode ``"stored"``): then the identity must
hold exactly with the stored ``G'``, nothing is rounded or projected, and any change of
the barrier, a multiplier or the model breaks the proof. Re-projecting the float Gram
matrix instead (mode ``"projected"``) proves the identity afresh for whatever polynomials
the file holds, which is also sound: with the wide margins of a typical solution a
slightly changed barrier is often still a valid one.

Each SOS multiplier ``lambda_k`` (stored as a float polynomial, taken exactly) gets the
same check against its own Gram matrix, and the model denominator ``q`` too
(:func:`exact_check_positive`): ``q = b^T Q b`` with ``Q`` positive definite and the
constant monomial in ``b`` gives ``q(z) >= lambda_min(Q) > 0`` everywhere.

**The sets.** :func:`exact_obstacle_sets` and :func:`exact_heading_sets` (both behind
:func:`exact_sets`) build the set polynomials of :func:`uavcert.pipeline.obstacle_problem`
and :func:`uavcert.pipeline.heading_problem` in exact rationals from the scenario's
floats and the float normalisation ``z = (s - center) / half_width`` (each an exact
rational): the initial box and the domain box from their exact bounds, each obstacle
edge from its exact (unnormalised) normal, moved out by at least the collar. The float
sets that the solver sees are these rounded to binary64 (:func:`to_polynomial`); the
exact check uses the exact ones, so the rounding of the set polynomials is absorbed in
the projection like any other residual. A disturbance band of the problem (extra
indeterminates ``w_j`` with ``delta_j^2 - w_j^2 >= 0``) is rebuilt exactly too
(:func:`exact_derivative_sets`, :func:`exact_barrier_targets`).

This module does not import pydrake itself: it uses only the barrier data structures,
the polynomials and the scenario.
"""

from __future__ import annotations

import itertools
import math
import re
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uavcert.polynomial import Polynomial
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus
from uavcert.scenario import Scenario

_INT: Any = int
try:  # optional: exact integer arithmetic in C (FLINT), faster on big entries
    from flint import fmpz as _fmpz

    _INT = _fmpz
except ImportError:  # pragma: no cover - python-flint is optional
    pass

__all__ = [
    "RationalPolynomial",
    "to_rational",
    "to_polynomial",
    "exact_obstacle_sets",
    "exact_heading_sets",
    "exact_sets",
    "exact_derivative_sets",
    "exact_problem_sets",
    "exact_barrier_targets",
    "round_gram",
    "project_gram",
    "positive_definite",
    "gram_rational_polynomial",
    "rational_to_json",
    "rational_from_json",
    "gram_to_json",
    "gram_from_json",
    "ExactCheck",
    "ExactBarrierCheck",
    "exact_check_identity",
    "exact_check_positive",
    "exact_check_barrier",
    "DENOMINATOR_BITS",
    "METHOD",
    "ARITHMETIC",
]

DENOMINATOR_BITS = 40
"""Default rounding of the Gram matrices: entries to the nearest multiple of ``2^-40``."""

METHOD = (
    "Peyrl-Parrilo: each float Gram matrix rounded to the nearest multiples of 2^-d, projected exactly "
    "(rational arithmetic) onto {G : b^T G b = target - sum(multiplier*set)} by spreading each monomial's "
    "residual evenly over its Gram entries, then checked positive definite exactly (fraction-free LDL^T: "
    "every leading principal minor > 0); targets, multipliers and sets exact rationals (binary64 values "
    "taken exactly, set polynomials rebuilt from the scenario)"
)
"""What the exact check does, in words (stored in the certificate)."""

ARITHMETIC = "python int" if _INT is int else "python-flint fmpz"
"""The exact integer arithmetic in use."""

Exponent = tuple[int, ...]
Rational = Fraction | int


def to_rational(x: float | int | Fraction) -> Fraction:
    """The exact rational a finite binary64 value (or int, or Fraction) denotes.

    Examples
    --------
    >>> to_rational(0.1)
    Fraction(3602879701896397, 36028797018963968)
    """
    if isinstance(x, Fraction):
        return x
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return Fraction(int(x))
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"not a finite number: {x!r}")
    return Fraction(v)


# ----------------------------------------------------------------------------- polynomials


class RationalPolynomial:
    """A polynomial with exact rational coefficients: ``{exponent tuple: Fraction}``.

    Zero coefficients are never stored. Arithmetic (``+ - *``, with polynomials, ints and
    Fractions) is exact.

    Examples
    --------
    >>> z = RationalPolynomial.variable(0, 1)
    >>> p = (z - 1) * (z - 1)
    >>> sorted(p.terms.items())
    [((0,), Fraction(1, 1)), ((1,), Fraction(-2, 1)), ((2,), Fraction(1, 1))]
    >>> p.evaluate([Fraction(1, 2)])
    Fraction(1, 4)
    """

    __slots__ = ("n_vars", "terms")

    def __init__(self, terms: Mapping[Exponent, Rational], n_vars: int) -> None:
        self.n_vars = int(n_vars)
        out: dict[Exponent, Fraction] = {}
        for e, c in terms.items():
            key = tuple(int(x) for x in e)
            if len(key) != self.n_vars:
                raise ValueError(f"exponent {key} has {len(key)} entries, expected {self.n_vars}")
            cf = Fraction(c)
            if cf:
                out[key] = out.get(key, Fraction(0)) + cf
        self.terms: dict[Exponent, Fraction] = {e: c for e, c in out.items() if c}

    @classmethod
    def _raw(cls, terms: dict[Exponent, Fraction], n_vars: int) -> RationalPolynomial:
        obj = cls.__new__(cls)
        obj.n_vars = n_vars
        obj.terms = terms
        return obj

    @classmethod
    def from_polynomial(cls, p: Polynomial) -> RationalPolynomial:
        """The exact value of a float :class:`~uavcert.polynomial.Polynomial` (repeated monomials summed exactly)."""
        k = p.n_vars
        out: dict[Exponent, Fraction] = {}
        for row, c in zip(p.monomials.tolist(), p.coefficients.tolist(), strict=True):
            key = tuple(row)
            out[key] = out.get(key, Fraction(0)) + to_rational(c)
        return cls._raw({e: c for e, c in out.items() if c}, k)

    @classmethod
    def constant(cls, value: Rational | float, n_vars: int) -> RationalPolynomial:
        """The constant ``value`` (a float is taken exactly)."""
        return cls({(0,) * n_vars: to_rational(value)}, n_vars)

    @classmethod
    def variable(cls, index: int, n_vars: int) -> RationalPolynomial:
        """The polynomial ``z_index``."""
        e = [0] * n_vars
        e[index] = 1
        return cls._raw({tuple(e): Fraction(1)}, n_vars)

    @classmethod
    def zero(cls, n_vars: int) -> RationalPolynomial:
        """The zero polynomial."""
        return cls._raw({}, n_vars)

    @property
    def degree(self) -> int:
        """Total degree (-1 for zero)."""
        return max((sum(e) for e in self.terms), default=-1)

    def _coerce(self, other: RationalPolynomial | Rational | float) -> RationalPolynomial:
        if isinstance(other, RationalPolynomial):
            if other.n_vars != self.n_vars:
                raise ValueError(f"polynomials in {self.n_vars} and {other.n_vars} variables")
            return other
        if isinstance(other, Polynomial):
            return RationalPolynomial.from_polynomial(other)
        return RationalPolynomial.constant(other, self.n_vars)

    def __add__(self, other: RationalPolynomial | Rational | float) -> RationalPolynomial:
        o = self._coerce(other)
        out = dict(self.terms)
        for e, c in o.terms.items():
            s = out.get(e, 0) + c
            if s:
                out[e] = s
            else:
                out.pop(e, None)
        return RationalPolynomial._raw(out, self.n_vars)

    __radd__ = __add__

    def __neg__(self) -> RationalPolynomial:
        return RationalPolynomial._raw({e: -c for e, c in self.terms.items()}, self.n_vars)

    def __sub__(self, other: RationalPolynomial | Rational | float) -> RationalPolynomial:
        return self + (-self._coerce(other))

    def __rsub__(self, other: Rational | float) -> RationalPolynomial:
        return (-self) + other

    def __mul__(self, other: RationalPolynomial | Rational | float) -> RationalPolynomial:
        if not isinstance(other, (RationalPolynomial, Polynomial)):
            f = to_rational(other)
            if not f:
                return RationalPolynomial.zero(self.n_vars)
            return RationalPolynomial._raw({e: c * f for e, c in self.terms.items()}, self.n_vars)
        o = self._coerce(other)
        out: dict[Exponent, Fraction] = {}
        get = out.get
        for e1, c1 in self.terms.items():
            for e2, c2 in o.terms.items():
                key = tuple(a + b for a, b in zip(e1, e2))
                out[key] = get(key, 0) + c1 * c2
        return RationalPolynomial._raw({e: c for e, c in out.items() if c}, self.n_vars)

    __rmul__ = __mul__

    def __eq__(self, other: object) -> bool:
        if isinstance(other, RationalPolynomial):
            return self.n_vars == other.n_vars and self.terms == other.terms
        return NotImplemented

    def __hash__(self) -> int:
        return hash((self.n_vars, frozenset(self.terms.items())))

    def __repr__(self) -> str:
        return f"RationalPolynomial({self.terms!r}, n_vars={self.n_vars})"

    def derivative(self, var: int) -> RationalPolynomial:
        """Partial derivative with respect to variable ``var``."""
        out: dict[Exponent, Fraction] = {}
        for e, c in self.terms.items():
            if e[var]:
                key = e[:var] + (e[var] - 1,) + e[var + 1 :]
                out[key] = c * e[var]
        return RationalPolynomial._raw(out, self.n_vars)

    def evaluate(self, point: Sequence[Rational | float]) -> Fraction:
        """Exact value at one point (floats taken exactly)."""
        x = [to_rational(v) for v in point]
        if len(x) != self.n_vars:
            raise ValueError(f"point has {len(x)} coordinates, expected {self.n_vars}")
        total = Fraction(0)
        for e, c in self.terms.items():
            term = c
            for xi, k in zip(x, e):
                if k:
                    term *= xi**k
            total += term
        return total

    def to_polynomial(self) -> Polynomial:
        """The nearest float :class:`~uavcert.polynomial.Polynomial` (each coefficient rounded to nearest)."""
        if not self.terms:
            return Polynomial.zero(self.n_vars)
        keys = sorted(self.terms)
        return Polynomial(np.array(keys, dtype=np.int64).reshape(-1, self.n_vars),
                          np.array([float(self.terms[e]) for e in keys]))


def _exact(p: Polynomial | RationalPolynomial) -> RationalPolynomial:
    return p if isinstance(p, RationalPolynomial) else RationalPolynomial.from_polynomial(p)


def to_polynomial(exact: RationalPolynomial) -> Polynomial:
    """Float form of an exact polynomial, each coefficient rounded to the nearest binary64."""
    return exact.to_polynomial()


def gram_rational_polynomial(gram: Sequence[Sequence[Fraction]], basis: NDArray[np.int64]) -> RationalPolynomial:
    """``b^T G b`` exactly, for a symmetric rational ``G`` (the upper triangle is read)."""
    b = [tuple(int(x) for x in row) for row in np.asarray(basis, dtype=np.int64).tolist()]
    k = np.asarray(basis).shape[1] if np.asarray(basis).ndim == 2 else 0
    out: dict[Exponent, Fraction] = {}
    for i, bi in enumerate(b):
        row = gram[i]
        for j in range(i, len(b)):
            g = row[j]
            if not g:
                continue
            key = tuple(x + y for x, y in zip(bi, b[j]))
            out[key] = out.get(key, 0) + (g if i == j else 2 * g)
    return RationalPolynomial._raw({e: c for e, c in out.items() if c}, k)


# ----------------------------------------------------------------------------- the sets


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
    """The sets of :func:`uavcert.pipeline.obstacle_problem` for obstacle ``index``, exactly.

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
    (:func:`to_polynomial`); the exact check uses these.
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
    """The sets of :func:`uavcert.pipeline.heading_problem` (the guard of psi face ``side``), exactly.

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

    The pipeline's numbering of :class:`~uavcert.pipeline.ObstacleResult`; see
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
    """The sets of a :class:`~uavcert.barrier.BarrierProblem` with its float coefficients taken exactly.

    For problems whose sets are given as floats in the first place (e.g. from
    :func:`uavcert.pipeline.find_barrier`); same keys as :func:`exact_obstacle_sets`.
    """
    return {
        "initial": tuple(_exact(g) for g in problem.initial),
        "unsafe": tuple(_exact(g) for g in problem.unsafe),
        "domain": tuple(tuple(_exact(g) for g in piece) for piece in problem.domain),
    }


def _lift(p: RationalPolynomial, n: int) -> RationalPolynomial:
    """``p`` as a polynomial in ``n >= p.n_vars`` variables (the extra ones last, exponent 0)."""
    pad = (0,) * (n - p.n_vars)
    return RationalPolynomial._raw({e + pad: c for e, c in p.terms.items()}, n)


def _disturbed(problem: BarrierProblem) -> list[tuple[int, Fraction]]:
    """``(j, delta_j)`` for every rate with a disturbance bound ``delta_j > 0`` (exact)."""
    return [(j, to_rational(d)) for j, d in enumerate(problem.disturbance) if d > 0]


def exact_barrier_targets(problem: BarrierProblem, barrier: Polynomial | RationalPolynomial) -> dict[
    str, RationalPolynomial
]:
    """The targets of :func:`uavcert.check.barrier_targets`, in exact arithmetic.

    ``initial``: ``-B - initial_margin``; ``unsafe``: ``B - unsafe_margin``;
    ``derivative``: ``-(sum_j dB/dz_j (p_j + q w_j)) - derivative_rate * B * q + L B q``
    (q = 1 without a denominator; L the problem's ``derivative_multiplier``), in the
    variables ``z`` then one ``w_j`` per disturbed rate
    (:attr:`~uavcert.barrier.BarrierProblem.derivative_variables`). Every float
    (coefficients, margins, rate) is taken exactly.
    """
    k = problem.n_vars
    bar = _exact(barrier)
    lie = RationalPolynomial.zero(k)
    for j, pj in enumerate(problem.field):
        dj = bar.derivative(j)
        if dj.terms:
            lie = lie + dj * _exact(pj)
    deriv = -lie
    q = _exact(problem.denominator) if problem.denominator is not None else RationalPolynomial.constant(1, k)
    rate = to_rational(problem.derivative_rate)
    if rate:
        deriv = deriv - (bar * q) * rate
    if problem.derivative_multiplier is not None:
        deriv = deriv + bar * q * _exact(problem.derivative_multiplier)
    dist = _disturbed(problem)
    n = k + len(dist)
    deriv = _lift(deriv, n)
    for i, (j, _) in enumerate(dist):
        deriv = deriv - _lift(bar.derivative(j) * q, n) * RationalPolynomial.variable(k + i, n)
    return {
        "initial": -bar - to_rational(problem.initial_margin),
        "unsafe": bar - to_rational(problem.unsafe_margin),
        "derivative": deriv,
        "lower": bar + 1,
    }


def exact_derivative_sets(problem: BarrierProblem, piece: Sequence[RationalPolynomial | Polynomial]) -> tuple[
    RationalPolynomial, ...
]:
    """Set polynomials of one derivative piece: the piece (lifted), then ``delta_j^2 - w_j^2`` per disturbance.

    As :meth:`~uavcert.barrier.BarrierProblem.derivative_sets`, with ``delta_j^2`` exact.
    """
    k = problem.n_vars
    dist = _disturbed(problem)
    n = k + len(dist)
    out = [_lift(_exact(g), n) for g in piece]
    for i, (_, d) in enumerate(dist):
        w = RationalPolynomial.variable(k + i, n)
        out.append(RationalPolynomial.constant(d * d, n) - w * w)
    return tuple(out)


# ----------------------------------------------------------------------------- Gram matrices


def round_gram(gram: NDArray[np.float64], bits: int | None = DENOMINATOR_BITS) -> list[list[Fraction]]:
    """Symmetric rational rounding of a float Gram matrix.

    Entry ``(i, j)`` becomes the nearest multiple of ``2^-bits`` to ``(G_ij + G_ji)/2``
    (computed exactly); ``bits=None`` keeps the exact binary64 values (symmetrised).

    Examples
    --------
    >>> round_gram(np.array([[1.0, 0.3], [0.3, 2.0]]), bits=2)
    [[Fraction(1, 1), Fraction(1, 4)], [Fraction(1, 4), Fraction(2, 1)]]
    """
    g = np.asarray(gram, dtype=float)
    n = g.shape[0]
    if g.shape != (n, n) or not np.all(np.isfinite(g)):
        raise ValueError("Gram matrix must be square and finite")
    out = [[Fraction(0)] * n for _ in range(n)]
    scale = None if bits is None else 1 << int(bits)
    gl = g.tolist()
    for i in range(n):
        for j in range(i, n):
            v = (Fraction(gl[i][j]) + Fraction(gl[j][i])) / 2
            if scale is not None:
                v = Fraction(round(v * scale), scale)
            out[i][j] = v
            out[j][i] = v
    return out


def _pairs(basis: NDArray[np.int64]) -> dict[Exponent, list[tuple[int, int]]]:
    b = [tuple(int(x) for x in row) for row in np.asarray(basis, dtype=np.int64).tolist()]
    pairs: dict[Exponent, list[tuple[int, int]]] = {}
    for i, bi in enumerate(b):
        for j in range(i, len(b)):
            pairs.setdefault(tuple(x + y for x, y in zip(bi, b[j])), []).append((i, j))
    return pairs


def project_gram(
    gram: list[list[Fraction]], basis: NDArray[np.int64], target: RationalPolynomial
) -> tuple[list[list[Fraction]] | None, str]:
    """Exact orthogonal projection of ``gram`` onto ``{G symmetric : b^T G b == target}``.

    The residual ``r_a`` of each monomial ``a`` is spread evenly over the ``N_a`` ordered
    Gram entries ``(i, j)`` with ``b_i + b_j = a``. Returns ``(projected, "")``, or
    ``(None, reason)`` when a monomial of the residual has no Gram entry (then no Gram
    matrix over this basis represents ``target``). ``gram`` is not modified.
    """
    n = len(gram)
    g = [list(row) for row in gram]
    residual = target - gram_rational_polynomial(g, basis)
    if not residual.terms:
        return g, ""
    pairs = _pairs(basis)
    for mono, r in residual.terms.items():
        where = pairs.get(mono)
        if not where:
            return None, f"monomial {list(mono)} (coefficient {float(r):.3g}) is not carried by any Gram entry"
        n_ordered = sum(1 if i == j else 2 for i, j in where)
        delta = r / n_ordered
        for i, j in where:
            g[i][j] += delta
            if i != j:
                g[j][i] += delta
    assert len(g) == n
    return g, ""


def positive_definite(gram: list[list[Fraction]]) -> tuple[bool, Fraction | None, int]:
    """Exact positive-definiteness test of a symmetric rational matrix.

    Clears denominators (``M = D G`` with ``D`` the least common denominator) and runs
    fraction-free symmetric Gaussian elimination (Bareiss), whose pivots are the leading
    principal minors ``Delta_k`` of ``M``; ``G`` is positive definite iff all are > 0.
    The LDL^T pivots of ``G`` are ``d_k = Delta_k / (D Delta_{k-1})``.

    Returns
    -------
    (ok, min_pivot, index)
        ``ok``; the smallest LDL^T pivot computed (exact; ``None`` for an empty matrix);
        ``index`` of the first non-positive pivot (``-1`` when ``ok``).

    Examples
    --------
    >>> F = Fraction
    >>> positive_definite([[F(2), F(1)], [F(1), F(2)]])
    (True, Fraction(3, 2), -1)
    >>> positive_definite([[F(1), F(1)], [F(1), F(1)]])[0]
    False
    """
    n = len(gram)
    if n == 0:
        return True, None, -1
    den = 1
    for row in gram:
        for v in row:
            den = math.lcm(den, v.denominator)
    m = [[_INT(v.numerator * (den // v.denominator)) for v in row] for row in gram]
    prev = _INT(1)
    prev_int = 1
    min_pivot: Fraction | None = None
    for k in range(n):
        piv = m[k][k]
        piv_int = int(piv)
        d_k = Fraction(piv_int, prev_int * den)
        if min_pivot is None or d_k < min_pivot:
            min_pivot = d_k
        if piv_int <= 0:
            return False, min_pivot, k
        rk = m[k]
        for i in range(k + 1, n):
            mik = rk[i]
            ri = m[i]
            if mik:
                for j in range(i, n):
                    ri[j] = (ri[j] * piv - mik * rk[j]) // prev
            else:
                for j in range(i, n):
                    ri[j] = (ri[j] * piv) // prev
        # Only the upper triangle (j >= i) is updated and read; M stays symmetric, so
        # M[k][i] stands for M[i][k].
        prev, prev_int = piv, piv_int
    return True, min_pivot, -1


# ----------------------------------------------------------------------------- JSON form

RationalMatrix = Sequence[Sequence[Fraction]]

_RATIONAL = re.compile(r"-?[0-9]+(/[0-9]+)?\Z")


def rational_to_json(x: Fraction) -> float | str:
    """A JSON value for an exact rational: the number itself where it is a binary64 value, else ``"p/q"``.

    Examples
    --------
    >>> rational_to_json(Fraction(3, 4)), rational_to_json(Fraction(1, 3))
    (0.75, '1/3')
    """
    f = float(x)
    if math.isfinite(f) and Fraction(f) == x:
        return f
    return f"{x.numerator}/{x.denominator}"


def rational_from_json(v: Any) -> Fraction:
    """Inverse of :func:`rational_to_json`: a JSON number (exactly) or a string ``"p/q"`` / ``"p"``.

    Raises
    ------
    ValueError
        Anything else (booleans, other strings, non-finite numbers).
    """
    if isinstance(v, bool):
        raise ValueError(f"not a rational: {v!r}")
    if isinstance(v, (int, float)):
        return to_rational(v)
    if isinstance(v, str) and _RATIONAL.match(v.strip()):
        q = Fraction(v.strip())
        return q
    raise ValueError(f"not a rational (a number or a string 'p/q'): {v!r}")


def gram_to_json(gram: RationalMatrix) -> list[list[float | str]]:
    """Upper-triangle rows ``[[G_00, G_01, ..], [G_11, ..], ..]`` of a symmetric rational matrix."""
    n = len(gram)
    return [[rational_to_json(gram[i][j]) for j in range(i, n)] for i in range(n)]


def gram_from_json(rows: Any) -> list[list[Fraction]]:
    """Inverse of :func:`gram_to_json` (the full symmetric matrix); ValueError if malformed."""
    if not isinstance(rows, list):
        raise ValueError("exact Gram matrix: expected a list of upper-triangle rows")
    n = len(rows)
    g = [[Fraction(0)] * n for _ in range(n)]
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != n - i:
            raise ValueError(f"exact Gram matrix: row {i} must have {n - i} entries (upper triangle)")
        for off, v in enumerate(row):
            g[i][i + off] = g[i + off][i] = rational_from_json(v)
    return g


# ----------------------------------------------------------------------------- checks


@dataclass(frozen=True)
class ExactCheck:
    """Result of one exact SOS-identity check.

    Attributes
    ----------
    ok
        Whether the identity is proved in exact arithmetic.
    reason
        Why not (empty when ``ok``).
    min_pivot
        Smallest LDL^T pivot of the rational Gram matrix, as a float (an upper bound on
        nothing in particular, but > 0 exactly when the matrix is positive definite;
        ``nan`` when no matrix was tested; ``inf`` for an empty basis).
    seconds
        Time of this check [s].
    name
        What was checked, e.g. ``"derivative[0]"`` or ``"unsafe.multiplier[3]"``.
    size
        Size of the Gram matrix.
    denominator_bits
        Rounding of the float Gram matrix (``None``: taken exactly, or mode ``"stored"``).
    mode
        ``"projected"``: the float Gram matrix was rounded and projected onto the
        identity's affine space; ``"stored"``: a given exact Gram matrix was checked as it
        is (the identity must hold exactly with it, nothing is adjusted).
    gram
        The rational Gram matrix that was tested (the exact proof; ``None`` when the
        projection failed). Not part of :meth:`to_dict`: see :func:`gram_to_json`.
    """

    ok: bool
    reason: str
    min_pivot: float
    seconds: float
    name: str = ""
    size: int = 0
    denominator_bits: int | None = DENOMINATOR_BITS
    mode: str = "projected"
    gram: tuple[tuple[Fraction, ...], ...] | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (without the Gram matrix)."""
        return {
            "name": self.name,
            "ok": self.ok,
            "reason": self.reason,
            "min_pivot": self.min_pivot,
            "size": self.size,
            "mode": self.mode,
            "denominator_bits": self.denominator_bits,
            "seconds": self.seconds,
        }


@dataclass(frozen=True)
class ExactBarrierCheck:
    """All exact checks of one barrier: every identity and every multiplier.

    Attributes
    ----------
    ok
        Every identity and multiplier proved exactly, and every needed identity present.
    reasons
        Why not, in words.
    checks
        One :class:`ExactCheck` per identity and per multiplier, named
        ``"initial"``, ``"initial.multiplier[0]"``, ..., ``"derivative[0]"``, ...
    seconds
        Total time [s].
    """

    ok: bool
    reasons: tuple[str, ...]
    checks: tuple[ExactCheck, ...] = field(default_factory=tuple)
    seconds: float = 0.0

    @property
    def min_pivot(self) -> float:
        """Smallest pivot over all checks (``nan`` if none)."""
        vals = [c.min_pivot for c in self.checks if not math.isnan(c.min_pivot)]
        return min(vals) if vals else float("nan")

    def by_name(self) -> dict[str, ExactCheck]:
        """The checks by name."""
        return {c.name: c for c in self.checks}

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (without the Gram matrices)."""
        return {
            "ok": self.ok,
            "reasons": list(self.reasons),
            "seconds": self.seconds,
            "min_pivot": self.min_pivot,
            "checks": [c.to_dict() for c in self.checks],
        }


def _fail(name: str, why: str, t0: float, size: int, bits: int | None, mode: str) -> ExactCheck:
    return ExactCheck(False, why, math.nan, time.perf_counter() - t0, name, size, bits, mode)


def _check_gram(
    name: str,
    lhs: RationalPolynomial,
    gram: NDArray[np.float64] | None,
    basis: NDArray[np.int64],
    bits: int | None,
    t0: float,
    exact_gram: RationalMatrix | None = None,
) -> ExactCheck:
    b = np.asarray(basis, dtype=np.int64)
    mode = "projected" if exact_gram is None else "stored"
    bits = bits if exact_gram is None else None
    size = int(b.shape[0]) if b.ndim == 2 else 0
    if b.ndim != 2 or (size and b.shape[1] != lhs.n_vars):
        return _fail(name, f"Gram basis of shape {b.shape} does not fit {lhs.n_vars} variables", t0, size, bits, mode)
    if exact_gram is None:
        g = np.asarray(gram, dtype=float)
        if g.shape != (size, size):
            return _fail(name, f"Gram matrix {g.shape} does not fit the basis ({size})", t0, size, bits, mode)
        if not np.all(np.isfinite(g)):
            return _fail(name, "Gram matrix has non-finite entries", t0, size, bits, mode)
        projected, why = project_gram(round_gram(g, bits), b, lhs)
        if projected is None:
            return _fail(name, why, t0, size, bits, mode)
    else:
        projected = [list(row) for row in exact_gram]
        if len(projected) != size or any(len(row) != size for row in projected):
            return _fail(name, f"exact Gram matrix does not fit the basis ({size})", t0, size, bits, mode)
        if any(projected[i][j] != projected[j][i] for i in range(size) for j in range(i)):
            return _fail(name, "exact Gram matrix is not symmetric", t0, size, bits, mode)
        residual = lhs - gram_rational_polynomial(projected, b)
        if residual.terms:
            worst = max(abs(float(r)) for r in residual.terms.values())
            return _fail(name, f"the stored exact Gram matrix does not give the identity: nonzero residual on "
                         f"{len(residual.terms)} monomials (largest {worst:.3g})", t0, size, bits, mode)
    if size == 0:
        ok = not lhs.terms
        return ExactCheck(ok, "" if ok else "nonzero polynomial with an empty Gram basis", math.inf,
                          time.perf_counter() - t0, name, 0, bits, mode, ())
    ok, pivot, index = positive_definite(projected)
    min_pivot = float(pivot) if pivot is not None else math.inf
    reason = "" if ok else f"{mode} Gram matrix not positive definite (pivot {index} is {min_pivot:.3g} <= 0)"
    return ExactCheck(ok, reason, min_pivot, time.perf_counter() - t0, name, size, bits, mode,
                      tuple(tuple(row) for row in projected))


def exact_check_identity(
    target_exact: RationalPolynomial | Polynomial,
    multipliers: Sequence[RationalPolynomial | Polynomial],
    sets_exact: Sequence[RationalPolynomial | Polynomial],
    gram: NDArray[np.float64] | None,
    basis: NDArray[np.int64],
    *,
    denominator_bits: int | None = DENOMINATOR_BITS,
    name: str = "",
    exact_gram: RationalMatrix | None = None,
) -> ExactCheck:
    """Prove ``target - sum_k multipliers[k] * sets[k] = b^T G' b`` with ``G'`` positive definite, exactly.

    Without ``exact_gram``, ``G'`` is the float ``gram`` rounded (:func:`round_gram`) and
    projected (:func:`project_gram`). With ``exact_gram`` (a stored exact proof), ``G'``
    is that matrix as it is: the identity must hold exactly with it, and ``gram`` is not
    used. Float polynomials are taken exactly. This proves the main identity only; each
    multiplier's own SOS proof is a separate call (with no multipliers), as
    :func:`exact_check_barrier` does.

    Examples
    --------
    ``2 - 2z + z^2 = [1 z] [[2, -1], [-1, 1]] [1 z]^T``:

    >>> t = RationalPolynomial({(0,): 2, (1,): -2, (2,): 1}, 1)
    >>> exact_check_identity(t, (), (), np.array([[2.0, -1.0], [-1.0, 1.0]]), np.array([[0], [1]])).ok
    True
    >>> exact_check_identity(t - 1, (), (), np.array([[1.0, -1.0], [-1.0, 1.0]]), np.array([[0], [1]])).ok
    False
    """
    t0 = time.perf_counter()
    lhs = _exact(target_exact)
    if len(multipliers) != len(sets_exact):
        return _fail(name, f"{len(multipliers)} multipliers for {len(sets_exact)} set polynomials", t0, 0,
                     denominator_bits, "projected" if exact_gram is None else "stored")
    for lam, g in zip(multipliers, sets_exact, strict=True):
        lhs = lhs - _exact(lam) * _exact(g)
    return _check_gram(name, lhs, gram, basis, denominator_bits, t0, exact_gram)


def exact_check_positive(
    q_poly: RationalPolynomial | Polynomial,
    gram: NDArray[np.float64] | None,
    basis: NDArray[np.int64],
    *,
    denominator_bits: int | None = DENOMINATOR_BITS,
    name: str = "q",
    exact_gram: RationalMatrix | None = None,
) -> ExactCheck:
    """Prove ``q > 0`` everywhere: ``q = b^T Q' b`` exactly, ``Q'`` positive definite, constant monomial in ``b``.

    Then ``q(z) >= lambda_min(Q') |b(z)|^2 >= lambda_min(Q') > 0``. ``Q'`` as in
    :func:`exact_check_identity`.

    Examples
    --------
    >>> q = RationalPolynomial({(0,): 1, (2,): 1}, 1)           # 1 + z^2
    >>> exact_check_positive(q, np.eye(2), np.array([[0], [1]])).ok
    True
    >>> exact_check_positive(q, np.eye(1), np.array([[1]])).ok   # no constant monomial
    False
    """
    t0 = time.perf_counter()
    b = np.asarray(basis, dtype=np.int64)
    mode = "projected" if exact_gram is None else "stored"
    if b.ndim != 2 or not np.any(np.all(b == 0, axis=1)):
        return _fail(name, "the Gram basis lacks the constant monomial (q > 0 does not follow)", t0,
                     int(b.shape[0]) if b.ndim else 0, denominator_bits, mode)
    return _check_gram(name, _exact(q_poly), gram, b, denominator_bits, t0, exact_gram)


def exact_check_barrier(
    solution: BarrierSolution,
    exact_sets: Mapping[str, Any],
    *,
    denominator_bits: int | None = DENOMINATOR_BITS,
    exact_grams: Mapping[str, RationalMatrix] | None = None,
) -> ExactBarrierCheck:
    """Exact proof of every SOS identity of one barrier search result.

    Parameters
    ----------
    solution
        The search result; its problem supplies the field, the denominator, the margins
        and the rate (taken exactly), its SOS certificates the Gram matrices.
    exact_sets
        ``{"initial": (...), "unsafe": (...), "domain": ((...), ...)}`` as returned by
        :func:`exact_sets` or :func:`exact_problem_sets`; these, not the problem's float
        sets, enter the identities. Derivative pieces are in the ``k`` state variables;
        with a disturbance in the problem they are lifted and the boxes
        ``delta_j^2 - w_j^2`` appended (:func:`exact_derivative_sets`), and the derivative
        target is the disturbed one (:func:`exact_barrier_targets`).
    denominator_bits
        Rounding of the float Gram matrices (:func:`round_gram`).
    exact_grams
        Stored exact proofs by check name (``"initial"``, ``"initial.multiplier[0]"``,
        ``"derivative[0]"``, ...; see :meth:`ExactBarrierCheck.by_name`). When given,
        every identity is checked against its stored matrix as it is (mode
        ``"stored"``: nothing is rounded or projected) and a missing one fails.

    Returns
    -------
    ExactBarrierCheck
        Initial, unsafe and every derivative piece (each needed exactly once), and every
        multiplier ``lambda_k = b_k^T G_k b_k``.
    """
    t0 = time.perf_counter()
    problem = solution.problem
    if solution.status is not SearchStatus.FOUND or solution.barrier is None:
        return ExactBarrierCheck(False, (f"no candidate to check: {solution.status.value}",), (),
                                 time.perf_counter() - t0)
    targets = exact_barrier_targets(problem, solution.barrier)
    domain = tuple(exact_sets["domain"])
    reasons: list[str] = []
    checks: list[ExactCheck] = []
    needed = {("initial", 0), ("unsafe", 0)} | {("derivative", i) for i in range(len(domain))}
    if problem.volume_objective:
        needed.add(("lower", 0))
    seen: set[tuple[str, int]] = set()

    def one(name: str, lhs: RationalPolynomial, mults: Sequence[RationalPolynomial],
            sets: Sequence[RationalPolynomial], gram: NDArray[np.float64], basis: NDArray[np.int64]) -> ExactCheck:
        stored = None
        if exact_grams is not None:
            stored = exact_grams.get(name)
            if stored is None:
                return _fail(name, "no stored exact Gram matrix", time.perf_counter(), 0, None, "stored")
        return exact_check_identity(lhs, mults, sets, gram, basis, denominator_bits=denominator_bits, name=name,
                                    exact_gram=stored)

    for cert in solution.sos:
        key = (cert.condition, cert.piece)
        label = cert.condition if cert.condition != "derivative" else f"derivative[{cert.piece}]"
        if key not in needed:
            reasons.append(f"{label}: not a condition of this problem")
            continue
        if key in seen:
            reasons.append(f"{label}: more than one SOS identity supplied")
            continue
        seen.add(key)
        if cert.condition == "derivative":
            sets = exact_derivative_sets(problem, domain[cert.piece])
        elif cert.condition == "lower":
            k = problem.n_vars
            one_ = RationalPolynomial.constant(1, k)
            sets = tuple(one_ - RationalPolynomial.variable(j, k) * RationalPolynomial.variable(j, k) for j in range(k))
        else:
            sets = tuple(exact_sets[cert.condition])
        n_m = len(cert.multipliers)
        if not (n_m == len(sets) == len(cert.multiplier_grams) == len(cert.multiplier_bases)):
            reasons.append(f"{label}: {n_m} multipliers for {len(sets)} set polynomials")
            continue
        mults = tuple(_exact(m) for m in cert.multipliers)
        main = one(label, targets[cert.condition], mults, sets, cert.gram, cert.basis)
        checks.append(main)
        if not main.ok:
            reasons.append(f"{label}: {main.reason}")
        for idx, (m, mg, mb) in enumerate(zip(mults, cert.multiplier_grams, cert.multiplier_bases, strict=True)):
            chk = one(f"{label}.multiplier[{idx}]", m, (), (), mg, mb)
            checks.append(chk)
            if not chk.ok:
                reasons.append(f"{chk.name}: multiplier not proved SOS: {chk.reason}")
    for cond, piece in sorted(needed - seen):
        reasons.append(f"{cond}[{piece}]: no SOS identity supplied")
    return ExactBarrierCheck(not reasons, tuple(reasons), tuple(checks), time.perf_counter() - t0)
