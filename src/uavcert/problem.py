"""The data of one barrier search: the problem, the SOS identities and the solver's result.

:class:`BarrierProblem` states the program that :func:`uavcert.barrier.search_barrier`
solves; :class:`SosCertificate` and :class:`BarrierSolution` hold what it returns. No
pydrake here: the checkers (:mod:`uavcert.check`, :mod:`uavcert.exact`) read these
without the solver.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import numbers
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uavcert.parse import parse_polynomial
from uavcert.polynomial import Polynomial, monomial_exponents

__all__ = [
    "BarrierProblem",
    "SosCertificate",
    "SearchStatus",
    "BarrierSolution",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_NAME = re.compile(r"[A-Za-z_][A-Za-z_0-9]*\Z")


# ----------------------------------------------------------------------------- problem


def _check_polys(name: str, polys: Any, k: int) -> tuple[Polynomial, ...]:
    if isinstance(polys, Polynomial) or isinstance(polys, str):
        raise ValueError(f"{name}: expected a sequence of Polynomials, got one {type(polys).__name__}")
    out = tuple(polys)
    for i, p in enumerate(out):
        if not isinstance(p, Polynomial):
            raise ValueError(
                f"{name}[{i}]: expected a uavcert Polynomial, got {type(p).__name__} "
                "(convert it with parse_polynomial or BarrierProblem.from_expressions)"
            )
        if p.n_vars != k:
            raise ValueError(f"{name}[{i}]: polynomial in {p.n_vars} variables, expected {k}")
        if not np.all(np.isfinite(p.coefficients)):
            raise ValueError(f"{name}[{i}]: coefficients must be finite")
    return out


def _involves(poly: Polynomial, variables: tuple[int, ...]) -> bool:
    """Whether a nonzero term of ``poly`` has a positive exponent of one of ``variables``."""
    live = poly.coefficients != 0
    return bool(np.any(poly.monomials[live][:, list(variables)] > 0)) if variables else False


def _check_number(name: str, value: Any, *, positive: bool = False, signed: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: must be a real number, got {value!r}")
    v = float(value)
    if signed:
        if not math.isfinite(v):
            raise ValueError(f"{name}: must be finite, got {value!r}")
        return v
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise ValueError(f"{name}: must be finite and {'> 0' if positive else '>= 0'}, got {value!r}")
    return v


@dataclass(frozen=True, kw_only=True)
class BarrierProblem:
    """One barrier search: the field, the three sets and the program's degrees and margins.

    Sets are semi-algebraic: ``initial`` is X0 = {z : g(z) >= 0 for every g in initial},
    likewise ``unsafe``; ``domain`` is a union of pieces, each an intersection of the same
    kind (an empty piece ``()`` is all of R^k). The derivative condition
    ``grad B . p + derivative_rate * B * q <= 0`` is imposed on every piece.

    A negative ``derivative_rate = -lambda`` gives ``dB/dt <= lambda B``: B may grow where
    it is positive, but ``{B <= 0}`` is still invariant. Along a trajectory,
    ``d/dt (B e^{-lambda t}) <= 0``, so ``B(t) <= B(0) e^{lambda t} <= 0`` (Gronwall).
    The condition is then needed in full only near and below the zero level set, not in
    the uncertified region in front of an obstacle.

    Parameters
    ----------
    variables
        Names of the ``k`` variables, in the column order of every polynomial.
    field
        ``p``: ``k`` polynomials, the numerator of ``z' = p / q`` (``f`` if no denominator).
    denominator
        ``q`` (positive, proved elsewhere) or ``None`` for ``q = 1``.
    initial, unsafe, domain
        The sets, as above.
    degree
        Total degree of ``B``.
    multiplier_degree
        Degree of every multiplier (even), or ``None``: each condition's degree ``d`` is
        rounded up to even ``D`` and each multiplier of set polynomial ``g`` gets the
        largest even degree with ``deg L + deg g <= D``.
    unsafe_margin
        ``B >= unsafe_margin`` on Xu; also fixes the scale of ``B``.
    initial_margin
        ``B <= -initial_margin`` on X0.
    derivative_rate
        ``r`` in ``dB/dt <= -r B`` [1/s]; ``r > 0`` asks for decay, ``r < 0`` allows growth
        at rate ``-r`` (see above); 0: the paper's ``dB/dt <= 0``.
    gram_margin
        Every Gram matrix is constrained ``>= gram_margin * I``.
    disturbance
        Optional bounds ``delta_j >= 0``, one per variable: the derivative condition must
        hold for every field ``z_j' = p_j / q + w_j`` with ``|w_j| <= delta_j`` (bounded
        model error, the seed paper's section VI-C). Each ``delta_j > 0`` adds an
        indeterminate ``w_j`` to the derivative condition, with the set
        ``delta_j^2 - w_j^2 >= 0``; ``()`` (the default) or zeros: no disturbance.
    volume_objective
        Minimise the integral of ``B`` over the box ``[-1, 1]^k`` instead of solving for
        feasibility only: a convex surrogate for making ``{B <= 0}`` large (``B >=
        unsafe_margin`` on Xu fixes its scale). A fourth condition, ``"lower"``:
        ``B >= -1`` on that box (:meth:`lower_sets`), keeps the integral bounded.
    derivative_multiplier
        ``L(z)`` (any sign) in ``dB/dt <= (L(z) - derivative_rate) B``: Prajna's non-convex
        form, with ``L`` fixed here (:func:`uavcert.barrier.alternate_barrier` searches over
        it). By Gronwall, ``B(t) <= B(0) exp(int (L - r) dt) <= 0``: ``{B <= 0}`` stays
        invariant, while away from the zero level set the condition is loose wherever
        ``L B`` is large. None: ``L = 0``.
    disturbance_degree
        Half-degree ``r`` of the Gram block ``w_j * m_r(z)`` that carries the terms linear
        in ``w_j``; None: the smallest that covers them.
    invariant_variables
        Indices ``j`` of variables that the field does not depend on (a sparse monomial
        basis). Every ``p_i`` and the denominator must not involve them (checked). ``B``
        is then a polynomial in the other variables plus one linear term ``c_j z_j`` per
        such variable: along a trajectory ``c_j z_j`` changes at the rate ``c_j p_j / q``,
        which does not involve ``z_j`` either, so it acts like a clock (in a corridor
        along y the aircraft keeps flying up it, and ``c_y < 0`` lets B fall as it does).
        Each condition whose target does not involve these variables (the derivative
        condition without a multiplier ``L``), and whose sets involve them only in set
        polynomials of these variables alone (the domain's y interval), gets multipliers
        and a Gram basis in the other variables only; those set polynomials are dropped
        (a multiplier of 0 with an empty basis): the condition then holds on a larger set,
        which is sound, and the SOS identity holds as it is in all ``k`` variables. A
        condition of degree at most 2 in them (target and sets) gets multipliers in the
        other variables and a Gram basis of degree at most 1 in them; any other keeps the
        dense form.
    extra_initial, extra_unsafe
        Further pieces of a union X0 (or Xu): X0 is ``initial`` united with each piece,
        each an intersection ``g >= 0`` like ``initial``. Each piece ``i`` adds the
        condition ``("initial", i + 1)`` (``("unsafe", i + 1)``) to the program, the same
        condition on another set. The checkers of :mod:`uavcert.check` and
        :mod:`uavcert.exact` know one piece each: :func:`uavcert.engine.find_barrier`
        checks one piece at a time (a problem with that piece as ``initial`` and no extra
        pieces). Default ``()``: no union.

    Examples
    --------
    >>> prob = BarrierProblem.from_expressions(
    ...     variables=("x",), field=("-x",), initial=("0.25 - x^2",),
    ...     unsafe=("x - 2",), domain=((),), degree=2)
    >>> prob.degree, len(prob.unsafe)
    (2, 1)
    """

    variables: tuple[str, ...]
    field: tuple[Polynomial, ...]
    denominator: Polynomial | None = None
    initial: tuple[Polynomial, ...]
    unsafe: tuple[Polynomial, ...]
    domain: tuple[tuple[Polynomial, ...], ...]
    degree: int = 4
    multiplier_degree: int | None = None
    unsafe_margin: float = 1.0
    initial_margin: float = 0.0
    derivative_rate: float = 0.0
    gram_margin: float = 1e-6
    disturbance: tuple[float, ...] = ()
    disturbance_degree: int | None = None
    volume_objective: bool = False
    derivative_multiplier: Polynomial | None = None
    invariant_variables: tuple[int, ...] = ()
    extra_initial: tuple[tuple[Polynomial, ...], ...] = ()
    extra_unsafe: tuple[tuple[Polynomial, ...], ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.variables, str):
            raise ValueError(f"variables: expected a tuple of names, got the string {self.variables!r}")
        names = tuple(self.variables)
        if not names:
            raise ValueError("variables: at least one variable is needed")
        for n in names:
            if not isinstance(n, str) or not _NAME.match(n):
                raise ValueError(f"variables: {n!r} is not a valid name (letters, digits, _)")
        if len(set(names)) != len(names):
            raise ValueError(f"variables: names must be distinct, got {names}")
        k = len(names)
        fld = _check_polys("field", self.field, k)
        if len(fld) != k:
            raise ValueError(f"field: {len(fld)} polynomials for {k} variables {names}")
        if self.denominator is not None:
            (den,) = _check_polys("denominator", (self.denominator,), k)
        if self.derivative_multiplier is not None:
            _check_polys("derivative_multiplier", (self.derivative_multiplier,), k)
        if isinstance(self.domain, (str, Polynomial)):
            raise ValueError("domain: expected a tuple of pieces, each a tuple of Polynomials")
        domain = tuple(self.domain)
        if not domain:
            raise ValueError("domain: needs at least one piece; use ((),) for all of R^k")
        pieces = tuple(_check_polys(f"domain[{i}]", piece, k) for i, piece in enumerate(domain))
        for fname, value in (("degree", self.degree), ("multiplier_degree", self.multiplier_degree)):
            if value is None and fname == "multiplier_degree":
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
                raise ValueError(f"{fname}: must be an integer >= 0, got {value!r}")
        if self.multiplier_degree is not None and self.multiplier_degree % 2:
            raise ValueError(
                f"multiplier_degree: must be even (an SOS polynomial has even degree), got {self.multiplier_degree}"
            )
        set_ = object.__setattr__
        set_(self, "variables", names)
        set_(self, "field", fld)
        set_(self, "initial", _check_polys("initial", self.initial, k))
        set_(self, "unsafe", _check_polys("unsafe", self.unsafe, k))
        set_(self, "domain", pieces)
        for fname in ("extra_initial", "extra_unsafe"):
            extra = getattr(self, fname)
            if isinstance(extra, (str, Polynomial)):
                raise ValueError(f"{fname}: expected a tuple of pieces, each a tuple of Polynomials")
            set_(self, fname, tuple(_check_polys(f"{fname}[{i}]", pc, k) for i, pc in enumerate(extra)))
        set_(self, "degree", int(self.degree))
        if self.multiplier_degree is not None:
            set_(self, "multiplier_degree", int(self.multiplier_degree))
        for fname in ("unsafe_margin", "initial_margin", "gram_margin"):
            set_(self, fname, _check_number(fname, getattr(self, fname), positive=fname == "unsafe_margin"))
        set_(self, "derivative_rate", _check_number("derivative_rate", self.derivative_rate, signed=True))
        dist = tuple(_check_number("disturbance", d) for d in self.disturbance)
        if dist and len(dist) != k:
            raise ValueError(f"disturbance: {len(dist)} bounds for {k} variables {names}")
        set_(self, "disturbance", dist)
        if self.disturbance_degree is not None and (
            isinstance(self.disturbance_degree, bool) or int(self.disturbance_degree) < 0
        ):
            raise ValueError(f"disturbance_degree: must be an integer >= 0, got {self.disturbance_degree!r}")
        inv = tuple(self.invariant_variables)
        if any(isinstance(i, bool) or not isinstance(i, numbers.Integral) or not 0 <= i < k for i in inv) or (
            len(set(inv)) != len(inv) or len(inv) >= k
        ):
            raise ValueError(f"invariant_variables: distinct indices in [0, {k}), fewer than {k}, got {inv!r}")
        inv = tuple(sorted(int(i) for i in inv))
        set_(self, "invariant_variables", inv)
        if inv:
            named = [(f"field[{j}]", pj) for j, pj in enumerate(fld)] + [("denominator", self.denominator)]
            for label, poly in named:
                if poly is not None and _involves(poly, inv):
                    raise ValueError(
                        f"{label}: depends on {', '.join(names[i] for i in inv)}, which invariant_variables leaves out"
                    )

    @classmethod
    def from_expressions(cls, **kwargs: Any) -> BarrierProblem:
        """Build from strings or sympy expressions, each read by :func:`uavcert.parse.parse_polynomial`."""
        names = tuple(kwargs["variables"])

        def one(e: Any) -> Polynomial:
            return parse_polynomial(e, names)

        for key in ("field", "initial", "unsafe"):
            if key in kwargs:
                kwargs[key] = tuple(one(e) for e in kwargs[key])
        if kwargs.get("denominator") is not None:
            kwargs["denominator"] = one(kwargs["denominator"])
        if "domain" in kwargs:
            kwargs["domain"] = tuple(tuple(one(e) for e in piece) for piece in kwargs["domain"])
        return cls(**kwargs)

    @property
    def n_vars(self) -> int:
        """Number of variables ``k``."""
        return len(self.variables)

    def in_domain(self, points: FloatArray) -> NDArray[np.bool_]:
        """``(n,)`` mask: which of the ``(n, k)`` points lie in some piece of :attr:`domain`.

        That is where the derivative condition is imposed.
        """
        points = np.asarray(points, dtype=float).reshape(-1, self.n_vars)
        keep = np.zeros(len(points), dtype=bool)
        for piece in self.domain:
            ok = np.ones(len(points), dtype=bool)
            for g in piece:
                ok &= g.evaluate(points) >= 0
            keep |= ok
        return keep

    @property
    def present_variables(self) -> tuple[int, ...]:
        """Indices of the variables that B and the multipliers may use (all but :attr:`invariant_variables`)."""
        return tuple(j for j in range(self.n_vars) if j not in self.invariant_variables)

    def barrier_monomials(self) -> IntArray:
        """``(m, k)`` exponents of every monomial of B.

        All monomials of degree ``<= degree``; with :attr:`invariant_variables`, those in
        :attr:`present_variables` and one ``z_j`` per invariant variable.
        """
        if not self.invariant_variables:
            return monomial_exponents(self.n_vars, self.degree)
        dense = monomial_exponents(self.n_vars, self.degree, variables=self.present_variables)
        return np.concatenate([dense, np.eye(self.n_vars, dtype=np.int64)[list(self.invariant_variables)]])

    @property
    def disturbed(self) -> tuple[int, ...]:
        """Indices ``j`` of the variables whose rate carries a disturbance ``w_j``."""
        return tuple(j for j, d in enumerate(self.disturbance) if d > 0)

    @property
    def derivative_variables(self) -> tuple[str, ...]:
        """Variables of the derivative condition: ``variables`` then one ``w_<name>`` per disturbance."""
        return self.variables + tuple(f"w_{self.variables[j]}" for j in self.disturbed)

    def lift(self, poly: Polynomial) -> Polynomial:
        """``poly`` (in the ``k`` variables) as a polynomial of :attr:`derivative_variables`."""
        extra = len(self.disturbed)
        if extra == 0:
            return poly
        pad = np.zeros((poly.monomials.shape[0], extra), dtype=np.int64)
        return Polynomial(np.concatenate([poly.monomials, pad], axis=1), poly.coefficients)

    def derivative_sets(self, piece: int) -> tuple[Polynomial, ...]:
        """Set polynomials of derivative piece ``piece``: the domain piece, then ``delta_j^2 - w_j^2``."""
        k, n = self.n_vars, len(self.derivative_variables)
        sets = [self.lift(g) for g in self.domain[piece]]
        for i, j in enumerate(self.disturbed):
            w = Polynomial.variable(k + i, n)
            sets.append(Polynomial.constant(self.disturbance[j] ** 2, n) - w * w)
        return tuple(sets)

    def lower_sets(self) -> tuple[Polynomial, ...]:
        """The box ``[-1, 1]^k`` as ``1 - z_j^2 >= 0``: where ``B >= -1`` is imposed (``volume_objective``)."""
        k = self.n_vars
        return tuple(
            Polynomial.constant(1.0, k) - Polynomial.variable(j, k) * Polynomial.variable(j, k) for j in range(k)
        )

    def conditions(self) -> tuple[tuple[str, int], ...]:
        """The (condition, piece) pairs of the program: initial, unsafe, each derivative piece, lower."""
        out = [("initial", 0), ("unsafe", 0)] + [("derivative", i) for i in range(len(self.domain))]
        if self.volume_objective:
            out.append(("lower", 0))
        return tuple(out)

    def derivative_target(self, barrier: Polynomial) -> Polynomial:
        """``-(sum_j dB/dz_j (p_j + q w_j)) - derivative_rate * B * q + L * B * q`` in :attr:`derivative_variables`.

        This is the polynomial the derivative condition requires to be nonnegative; it is
        ``-q (dB/dt + rate * B)`` for the disturbed field, so with ``q > 0`` it says
        ``dB/dt <= -rate * B`` for every disturbance in the box.
        """
        k, n = self.n_vars, len(self.derivative_variables)
        q = self.denominator if self.denominator is not None else Polynomial.constant(1.0, k)
        lie = Polynomial.zero(k)
        for j, pj in enumerate(self.field):
            lie = lie + barrier.derivative(j) * pj
        out = self.lift(-lie - (barrier * q) * self.derivative_rate)
        if self.derivative_multiplier is not None:
            out = out + self.lift(barrier * q * self.derivative_multiplier)
        for i, j in enumerate(self.disturbed):
            out = out - self.lift(barrier.derivative(j) * q) * Polynomial.variable(k + i, n)
        return out


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True, kw_only=True)
class SosCertificate:
    """One SOS identity: target - sum_k multipliers[k] * sets[k] == basis^T gram basis, each multiplier SOS.

    ``multipliers[k] == multiplier_bases[k]^T multiplier_grams[k] multiplier_bases[k]``
    exactly (the polynomial is built from the stored Gram). The main identity holds up to
    the solver's equality tolerance. Every stored Gram already includes the
    ``gram_margin * I`` shift, so ``eigvalsh(gram) >= gram_margin`` up to solver tolerance.
    """

    condition: str
    piece: int
    multipliers: tuple[Polynomial, ...]
    multiplier_grams: tuple[np.ndarray, ...]
    multiplier_bases: tuple[np.ndarray, ...]
    gram: np.ndarray
    basis: np.ndarray


class SearchStatus(enum.Enum):
    """Outcome of :func:`uavcert.barrier.search_barrier`; each value is the message for the user."""

    FOUND = "the solver returned a candidate barrier (not yet checked)"
    INFEASIBLE = "the solver reports the SOS program infeasible as posed (this degree, form and margins)"
    NUMERICAL = "the solver stopped on a numerical problem (often infeasibility in disguise)"
    ERROR = "the solver failed"
    OBSTRUCTED = "not searched: no barrier exists, the fitted model's own trajectories from the initial set collide"


@dataclass(frozen=True)
class BarrierSolution:
    """What the solver returned for one :class:`BarrierProblem` (a candidate, unchecked).

    ``seconds`` is solver time (all attempts); ``build_seconds`` the time spent building
    the program. ``solver`` is the solver name, ``"clarabel+csdp"`` after a fallback.
    """

    status: SearchStatus
    problem: BarrierProblem
    barrier: Polynomial | None
    sos: tuple[SosCertificate, ...]
    solver: str
    solver_status: str
    seconds: float
    build_seconds: float = dataclasses.field(default=0.0)

    def evaluate(self, points: ArrayLike) -> FloatArray:
        """``B`` at ``(n, k)`` points, shape ``(n,)``.

        Raises
        ------
        ValueError
            No barrier was returned (``status`` is not ``FOUND``).
        """
        if self.barrier is None:
            raise ValueError(f"no barrier to evaluate: {self.status.value}")
        return self.barrier.evaluate(points)
