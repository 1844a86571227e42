"""Exact proofs of the SOS identities in rational arithmetic (Peyrl & Parrilo, 2008).

The float checker of :mod:`uavcert.check` proves an identity up to the rounding of its
own eigenvalue computation. This module removes that last gap: every number involved is
taken as the exact rational it denotes (a binary64 value is a dyadic fraction, and
``Fraction(x)`` is exact), and for each identity

    target - sum_k lambda_k g_k  ==  b^T G b                                    (*)

it

1. recomputes ``target`` exactly from the barrier, the model and the margins, and the
   set polynomials ``g_k`` exactly from the scenario (:mod:`uavcert.sets`);
2. rounds the solver's float Gram matrix ``G`` to the nearest multiples of
   ``2^-denominator_bits`` (symmetrically; :func:`~uavcert.rational.round_gram`);
3. projects the rounded matrix exactly onto the affine space ``{G : b^T G b == R}``,
   ``R`` the left-hand side of (*). The constraints match monomials, so ``A A^T`` is
   diagonal and the orthogonal projection adds ``r_a / N_a`` to each of the ``N_a``
   ordered Gram entries ``(i, j)`` with ``b_i + b_j = a`` (``r`` the exact coefficient
   residual); the result is symmetric and satisfies (*) exactly. A residual monomial
   that no Gram entry carries fails the check (:func:`~uavcert.rational.project_gram`);
4. checks the projected rational matrix positive definite exactly: fraction-free
   symmetric Gaussian elimination (Bareiss) over the integers after clearing
   denominators, which yields every leading principal minor; all must be > 0, i.e.
   every LDL^T pivot is > 0 (:func:`~uavcert.rational.positive_definite`; python-flint
   integers when installed, Python integers otherwise; exact either way).

A passed check is a proof that ``R`` is a sum of squares, with nothing rounded: the
projected rational matrix ``G'`` *is* the proof. It can be stored
(:func:`~uavcert.rational.gram_to_json`: numbers where they are binary64 values, strings
``"p/q"`` otherwise, the certificate's ``gram_exact`` entries of docs/format-additions.md)
and re-checked as it is (mode ``"stored"``): then the identity must
hold exactly with the stored ``G'``, nothing is rounded or projected, and any change of
the barrier, a multiplier or the model breaks the proof. Re-projecting the float Gram
matrix instead (mode ``"projected"``) proves the identity afresh for whatever polynomials
the file holds, which is also sound: with the wide margins of a typical solution a
slightly changed barrier is often still a valid one.

Each SOS multiplier ``lambda_k`` (stored as a float polynomial, taken exactly) gets the
same check against its own Gram matrix, and the model denominator ``q`` too
(:func:`exact_check_positive`): ``q = b^T Q b`` with ``Q`` positive definite and the
constant monomial in ``b`` gives ``q(z) >= lambda_min(Q) > 0`` everywhere.

**The sets.** :mod:`uavcert.sets` rebuilds the set polynomials exactly from the scenario;
the float sets that the solver sees are these rounded to binary64, so the rounding of the
set polynomials is absorbed in the projection like any other residual. A disturbance
band of the problem (extra indeterminates ``w_j`` with ``delta_j^2 - w_j^2 >= 0``) is
rebuilt exactly here (:func:`exact_derivative_sets`, :func:`exact_barrier_targets`).

No pydrake here: this module uses only the problem data (:mod:`uavcert.problem`), the
polynomials and :mod:`uavcert.rational`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.polynomial import Polynomial
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus
from uavcert.rational import (
    DENOMINATOR_BITS,
    RationalMatrix,
    RationalPolynomial,
    _exact,
    gram_rational_polynomial,
    positive_definite,
    project_gram,
    round_gram,
    to_rational,
)

__all__ = [
    "exact_derivative_sets",
    "exact_barrier_targets",
    "ExactCheck",
    "ExactBarrierCheck",
    "exact_check_identity",
    "exact_check_positive",
    "exact_check_barrier",
    "METHOD",
]

METHOD = (
    "Peyrl-Parrilo: each float Gram matrix rounded to the nearest multiples of 2^-d, projected exactly "
    "(rational arithmetic) onto {G : b^T G b = target - sum(multiplier*set)} by spreading each monomial's "
    "residual evenly over its Gram entries, then checked positive definite exactly (fraction-free LDL^T: "
    "every leading principal minor > 0); targets, multipliers and sets exact rationals (binary64 values "
    "taken exactly, set polynomials rebuilt from the scenario)"
)
"""What the exact check does, in words (stored in the certificate)."""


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
    (:attr:`~uavcert.problem.BarrierProblem.derivative_variables`). Every float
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

    As :meth:`~uavcert.problem.BarrierProblem.derivative_sets`, with ``delta_j^2`` exact.
    """
    k = problem.n_vars
    dist = _disturbed(problem)
    n = k + len(dist)
    out = [_lift(_exact(g), n) for g in piece]
    for i, (_, d) in enumerate(dist):
        w = RationalPolynomial.variable(k + i, n)
        out.append(RationalPolynomial.constant(d * d, n) - w * w)
    return tuple(out)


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
        projection failed). Not part of :meth:`to_dict`: see :func:`~uavcert.rational.gram_to_json`.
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

    Without ``exact_gram``, ``G'`` is the float ``gram`` rounded
    (:func:`~uavcert.rational.round_gram`) and projected
    (:func:`~uavcert.rational.project_gram`). With ``exact_gram`` (a stored exact proof),
    ``G'`` is that matrix as it is: the identity must hold exactly with it, and ``gram``
    is not used. Float polynomials are taken exactly. This proves the main identity only; each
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
        :func:`~uavcert.sets.exact_sets` or :func:`~uavcert.sets.exact_problem_sets`; these, not the problem's float
        sets, enter the identities. Derivative pieces are in the ``k`` state variables;
        with a disturbance in the problem they are lifted and the boxes
        ``delta_j^2 - w_j^2`` appended (:func:`exact_derivative_sets`), and the derivative
        target is the disturbed one (:func:`exact_barrier_targets`).
    denominator_bits
        Rounding of the float Gram matrices (:func:`~uavcert.rational.round_gram`).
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
