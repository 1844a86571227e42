"""Search for a polynomial barrier certificate with one SOS program (paper section IV-B).

For ``z' = p(z) / q(z)`` (``q > 0``, proved elsewhere) the program looks for a polynomial
``B`` of a given degree and SOS multipliers ``L`` such that each of

* initial:    ``-B - initial_margin           - sum_j L0_j g0_j``   (``g0`` in ``initial``)
* unsafe:     `` B - unsafe_margin            - sum_j Lu_j gu_j``   (``gu`` in ``unsafe``)
* derivative: ``-grad B . p - rate * B * q    - sum_j Ld_j gd_j``   (one per domain piece)

is a sum of squares ``m^T G m`` with ``G >= gram_margin * I`` (multiplier Grams too). That
gives ``B <= -initial_margin`` on X0, ``B >= unsafe_margin`` on Xu and
``dB/dt <= -rate * B`` on the domain. This module only *searches*: a returned candidate is
no certificate until the separate checker has re-verified it with numpy.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import numbers
import re
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Polynomial as DrakePolynomial
from pydrake.symbolic import Variable, Variables

from . import _sos
from .polynomial import Polynomial, gradient_vandermonde, monomial_exponents, vandermonde

__all__ = [
    "BarrierProblem",
    "SosCertificate",
    "SearchStatus",
    "BarrierSolution",
    "search_barrier",
    "search_multiplier",
    "alternate_barrier",
    "Alternation",
    "parse_polynomial",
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


def _degree_in(poly: Polynomial, variable: int) -> int:
    """The highest exponent of ``variable`` in a nonzero term of ``poly`` (0 if none)."""
    live = poly.coefficients != 0
    return int(poly.monomials[live][:, variable].max(initial=0))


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
        form, with ``L`` fixed here (:func:`alternate_barrier` searches over it). By
        Gronwall, ``B(t) <= B(0) exp(int (L - r) dt) <= 0``: ``{B <= 0}`` stays invariant,
        while away from the zero level set the condition is loose wherever ``L B`` is
        large. None: ``L = 0``.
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
        """Build from strings or sympy expressions, each read by :func:`parse_polynomial`."""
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
    """Outcome of :func:`search_barrier`; each value is the message for the user."""

    FOUND = "the solver returned a candidate barrier (not yet checked)"
    INFEASIBLE = "the solver reports the SOS program infeasible: no barrier of this form and degree"
    NUMERICAL = "the solver stopped on a numerical problem (often infeasibility in disguise)"
    ERROR = "the solver failed"
    OBSTRUCTED = "not searched: no barrier exists, the fitted model's own trajectories from the initial set collide"


_STATUS = {
    "solved": SearchStatus.FOUND,
    "infeasible": SearchStatus.INFEASIBLE,
    "numerical": SearchStatus.NUMERICAL,
    "error": SearchStatus.ERROR,
}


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


# ----------------------------------------------------------------------------- search


def _even_up(d: int) -> int:
    return d + (d % 2)


@dataclass
class _Condition:
    name: str
    piece: int
    target: DrakePolynomial
    sets: tuple[Polynomial, ...]
    degree: int  # degree of the target (from the problem's degrees, not the solution)
    mult_grams: list[Any] = dataclasses.field(default_factory=list)
    mult_bases: list[IntArray] = dataclasses.field(default_factory=list)
    gram: Any = None
    basis: IntArray | None = None


def _pad(exponents: IntArray, n: int) -> IntArray:
    """Exponent rows padded with zero columns to ``n`` variables."""
    out = np.zeros((exponents.shape[0], n), dtype=np.int64)
    out[:, : exponents.shape[1]] = exponents
    return out


def _mean_weights(exponents: IntArray, points: FloatArray | None) -> FloatArray:
    """Weights w_e with mean(B) = sum_e w_e c_e for B = sum_e c_e z^e.

    Over the box ``[-1, 1]^k`` (``points`` None): ``prod_j 1 / (e_j + 1)`` if every ``e_j``
    is even, else 0. Over ``(n, k)`` points: the mean of ``z^e`` over them.
    """
    if points is not None:
        return vandermonde(np.asarray(points, dtype=float).reshape(-1, exponents.shape[1]), exponents).mean(axis=0)
    even = np.all(exponents % 2 == 0, axis=1)
    return np.where(even, np.prod(1.0 / (exponents + 1.0), axis=1), 0.0)


def _build(
    problem: BarrierProblem,
    fixed_barrier: Polynomial | None = None,
    multiplier_degree: int = 0,
    objective_points: FloatArray | None = None,
) -> tuple[MathematicalProgram, DrakePolynomial, list[_Condition], list[Variable], Any]:
    """The SOS program of ``problem``: B free, or (``fixed_barrier``) B fixed and L free.

    With ``fixed_barrier`` only the derivative conditions are built; the multiplier ``L``
    of ``dB/dt <= L B`` is a free polynomial of ``multiplier_degree`` and a slack ``t``
    (every derivative Gram ``>= (gram_margin + t) I``) is maximised. The last item returned
    is ``(L, t)`` then, else None.
    """
    k = problem.n_vars
    eps = problem.gram_margin
    prog = MathematicalProgram()
    x = _sos.make_variables(problem.variables)
    prog.AddIndeterminates(np.array(x, dtype=object))
    invariant = problem.invariant_variables
    present = problem.present_variables
    # B: a polynomial in the present variables plus c_j z_j per invariant variable; L, too,
    # leaves the invariant variables out.
    xs = Variables(np.array([x[i] for i in present], dtype=object))

    def mono(half: int, sparse: bool) -> IntArray:
        return monomial_exponents(k, half, variables=present if sparse else None)

    def affine_basis(half: int, linear: tuple[int, ...]) -> IntArray:
        # A target of degree <= 2 in each z_j of ``linear``: the monomials of the present
        # variables, and z_j times those of one degree less.
        blocks = [mono(half, True)]
        for j in linear:
            if half >= 1:
                blk = mono(half - 1, True)
                blk[:, j] += 1
                blocks.append(blk)
        return np.concatenate(blocks)

    free_l: Any = None
    if fixed_barrier is not None:
        bar = _sos.to_drake(fixed_barrier, x)
        l_free = prog.NewFreePolynomial(xs, multiplier_degree, "Lcoef")
        slack = prog.NewContinuousVariables(1, "t")[0]
        prog.AddBoundingBoxConstraint(0.0, 1.0, slack)
        prog.AddLinearCost(-slack)
        free_l = (l_free, slack)
    else:
        bar = prog.NewFreePolynomial(xs, problem.degree, "Bcoef")
        for j in invariant:
            c_j = prog.NewContinuousVariables(1, f"Bdrift{j}")[0]
            bar += DrakePolynomial(c_j * x[j], Variables(np.array([x[j]], dtype=object)))
    if problem.volume_objective and fixed_barrier is None:
        # The mean of B over the box (or over objective_points): linear in B's coefficients.
        coef_map = bar.monomial_to_coefficient_map()
        monos = list(coef_map)
        expo = np.array([[int(m.degree(v)) for v in x] for m in monos], dtype=np.int64).reshape(-1, k)
        weights = _mean_weights(expo, objective_points)
        prog.AddLinearCost(sum((float(wt) * coef_map[m] for wt, m in zip(weights, monos, strict=True) if wt), 0.0))

    conds = [] if fixed_barrier is not None else [
        _Condition("initial", 0, -bar - problem.initial_margin, problem.initial, problem.degree),
        _Condition("unsafe", 0, bar - problem.unsafe_margin, problem.unsafe, problem.degree),
    ]
    field_deg = max((p.degree for p in problem.field), default=-1)
    q_deg = max(problem.denominator.degree, 0) if problem.denominator is not None else 0
    n_all = len(problem.derivative_variables)
    w = _sos.make_variables(problem.derivative_variables[k:])
    if w:
        prog.AddIndeterminates(np.array(w, dtype=object))
    xw = x + w
    deriv = DrakePolynomial()
    for j, pj in enumerate(problem.field):
        if pj.degree >= 0:
            deriv -= bar.Differentiate(x[j]) * _sos.to_drake(pj, x)
    dd = problem.degree - 1 + field_deg if (problem.degree >= 1 and field_deg >= 0) else 0
    one = _sos.to_drake(Polynomial.constant(1.0, k), x)
    q_drake = _sos.to_drake(problem.denominator, x) if problem.denominator is not None else one
    # dB/dt <= (L - rate) B: the term (L - rate) B q, with L free (the multiplier step), given, or 0.
    growth: DrakePolynomial | None = None
    l_deg = 0
    if free_l is not None:
        growth, l_deg = free_l[0], multiplier_degree
    elif problem.derivative_multiplier is not None:
        growth = _sos.to_drake(problem.derivative_multiplier, x)
        l_deg = max(problem.derivative_multiplier.degree, 0)
    if problem.derivative_rate != 0:
        growth = (growth if growth is not None else DrakePolynomial()) - problem.derivative_rate * one
    if growth is not None:
        deriv += bar * q_drake * growth
        dd = max(dd, problem.degree + l_deg + q_deg)
    for i, j in enumerate(problem.disturbed):
        w_i = _sos.to_drake(Polynomial.variable(k + i, n_all), xw)
        deriv -= bar.Differentiate(x[j]) * q_drake * w_i
    for i in range(len(problem.domain)):
        conds.append(_Condition("derivative", i, deriv, problem.derivative_sets(i), dd))
    if problem.volume_objective and fixed_barrier is None:
        conds.append(_Condition("lower", 0, bar + 1.0, problem.lower_sets(), problem.degree))

    # Half-degree of the w_j * m_r(z) Gram blocks: cover the z-degree of q dB/dz_j.
    r_w = problem.disturbance_degree
    for cond in conds:
        lifted = cond.name == "derivative" and bool(w)
        vars_ = xw if lifted else x
        # Sparse where the target leaves every invariant variable out and the sets involve
        # them only alone (the domain's y interval, then dropped; dropping a slanted edge
        # would widen the set in x). Affine where target and sets are of degree <= 2 in
        # them (B's clock terms times L): multipliers in the present variables, a Gram
        # basis of degree <= 1 in the invariant ones. Else dense.
        in_target = {j: int(cond.target.Degree(x[j])) for j in invariant}
        mixed = [g for g in cond.sets if _involves(g, invariant) and _involves(g, present)]
        sparse = bool(invariant) and all(d == 0 for d in in_target.values()) and not mixed
        in_sets = {j: max((_degree_in(g, j) for g in cond.sets), default=0) for j in invariant}
        affine = bool(invariant) and not sparse and all(max(in_target[j], in_sets[j]) <= 2 for j in invariant)
        lean = sparse or affine
        top = _even_up(max(cond.degree, 0))
        remainder = cond.target
        reach = top
        z_basis_half = None
        for j, g in enumerate(cond.sets):
            gdeg = max(g.degree, 0)
            is_w_box = lifted and j >= len(problem.domain[cond.piece])
            if sparse and _involves(g, invariant):
                # Dropped: multiplier 0 (empty basis); the condition then holds on a larger set.
                cond.mult_grams.append(None)
                cond.mult_bases.append(np.zeros((0, len(vars_)), dtype=np.int64))
                continue
            if is_w_box:
                # delta^2 - w^2: its multiplier mu(z) carries the w^2 block of the Gram.
                half_w = r_w if r_w is not None else max(0, q_deg + problem.degree - 1 - top // 2)
                mb = _pad(mono(half_w, lean), n_all)
                mdeg = 2 * half_w
            else:
                if problem.multiplier_degree is not None:
                    mdeg = problem.multiplier_degree
                else:
                    mdeg = max(0, 2 * ((top - gdeg) // 2))
                mb = mono(mdeg // 2, lean)
                if lifted:
                    mb = _pad(mb, n_all)
            mpoly, mgram = prog.NewSosPolynomial(
                _sos.monomial_basis(vars_, mb), gram_name=f"L_{cond.name}{cond.piece}_{j}"
            )
            mult = mpoly + _sos.to_drake(_sos.gram_polynomial(mb, eps * np.eye(len(mb))), vars_)
            remainder = remainder - mult * _sos.to_drake(g, vars_)
            cond.mult_grams.append(mgram)
            cond.mult_bases.append(mb)
            if not is_w_box:
                reach = max(reach, mdeg + gdeg)
        z_basis_half = _even_up(reach) // 2
        if affine:
            basis = affine_basis(z_basis_half, tuple(j for j in invariant if in_target[j] or in_sets[j]))
        else:
            basis = mono(z_basis_half, sparse)
        if lifted:
            half_w = r_w if r_w is not None else max(0, q_deg + problem.degree - 1 - z_basis_half)
            blocks = [_pad(basis, n_all)]
            for i in range(len(w)):
                blk = _pad(mono(half_w, lean), n_all)
                blk[:, k + i] = 1
                blocks.append(blk)
            basis = np.concatenate(blocks)
        shift = _sos.to_drake(_sos.gram_polynomial(basis, eps * np.eye(len(basis))), vars_)
        if free_l is not None:
            shift = shift + free_l[1] * _sos.to_drake(_sos.gram_polynomial(basis, np.eye(len(basis))), vars_)
        cond.gram = prog.AddSosConstraint(
            remainder - shift, _sos.monomial_basis(vars_, basis), gram_name=f"G_{cond.name}{cond.piece}"
        )
        cond.basis = basis
    return prog, bar, conds, x, free_l


def _gram_value(result: Any, gram_vars: Any, eps: float) -> FloatArray:
    if gram_vars is None:  # a dropped set polynomial: multiplier 0, empty basis
        return np.zeros((0, 0))
    g = np.asarray(result.GetSolution(np.asarray(gram_vars)), dtype=float)
    g = g.reshape(len(gram_vars), len(gram_vars))
    return 0.5 * (g + g.T) + eps * np.eye(g.shape[0])


def search_barrier(
    problem: BarrierProblem,
    solver: str | None = None,
    *,
    fallback: str | None = None,
    objective_points: FloatArray | None = None,
) -> BarrierSolution:
    """Build and solve the SOS program of ``problem``; never claims verification.

    Parameters
    ----------
    problem
        The search.
    solver
        One of :data:`uavcert._sos.SOLVERS`; ``None`` is Clarabel.
    objective_points
        With ``problem.volume_objective``: minimise the mean of B over these ``(n, k)``
        points instead of over the box (e.g. where the other barriers are already <= 0).
    fallback
        A second solver tried once if the first stops on a numerical problem
        (e.g. ``"csdp"``, which gives a clean infeasibility verdict where Clarabel often
        does not). ``None``: no retry.

    Returns
    -------
    BarrierSolution
        ``status`` FOUND with ``barrier`` and every SOS identity, or another status with
        ``barrier=None`` and ``sos=()``.

    Raises
    ------
    SolverError
        ``solver`` or ``fallback`` is unknown or unusable here.

    Examples
    --------
    >>> prob = BarrierProblem.from_expressions(
    ...     variables=("x",), field=("-x",), initial=("0.25 - x^2",),
    ...     unsafe=("x - 2",), domain=((),), degree=2, derivative_rate=0.5)
    >>> sol = search_barrier(prob)
    >>> sol.status is SearchStatus.FOUND, bool(sol.evaluate([[0.0]])[0] <= 0)
    (True, True)
    """
    first = "clarabel" if solver is None else str(solver).strip().lower()
    _sos.make_solver(first)
    if fallback is not None:
        _sos.make_solver(fallback)
    t0 = time.perf_counter()
    prog, bar, conds, x, _ = _build(problem, objective_points=objective_points)
    build_seconds = time.perf_counter() - t0
    result, status, seconds, attempts = _sos.solve_with_fallback(prog, first, fallback)
    names = "+".join(a[0] for a in attempts)
    own = "; ".join(f"{a[0]}: {a[2]}" for a in attempts) if len(attempts) > 1 else attempts[0][2]

    def failed(st: SearchStatus, why: str = "") -> BarrierSolution:
        return BarrierSolution(st, problem, None, (), names, own + why, seconds, build_seconds)

    if status != "solved" or result is None:
        return failed(_STATUS[status])
    eps = problem.gram_margin
    b_poly = _sos.from_drake(result.GetSolution(bar), x)
    certs = []
    for cond in conds:
        grams = tuple(_gram_value(result, g, eps) for g in cond.mult_grams)
        mults = tuple(_sos.gram_polynomial(b, g) for b, g in zip(cond.mult_bases, grams, strict=True))
        gram = _gram_value(result, cond.gram, eps)
        certs.append(
            SosCertificate(
                condition=cond.name,
                piece=cond.piece,
                multipliers=mults,
                multiplier_grams=grams,
                multiplier_bases=tuple(cond.mult_bases),
                gram=gram,
                basis=np.asarray(cond.basis),
            )
        )
    values = [b_poly.coefficients] + [c.gram for c in certs]
    values += [g for c in certs for g in c.multiplier_grams]
    if not all(np.all(np.isfinite(v)) for v in values):
        return failed(SearchStatus.NUMERICAL, " (non-finite values in the solution)")
    return BarrierSolution(SearchStatus.FOUND, problem, b_poly, tuple(certs), names, own, seconds, build_seconds)


# ----------------------------------------------------------------------------- bilinear alternation


def search_multiplier(
    problem: BarrierProblem, barrier: Polynomial, degree: int, solver: str | None = None
) -> tuple[Polynomial | None, float, str]:
    """The multiplier step: for a fixed ``barrier``, the ``L`` of ``dB/dt <= L B`` with the most slack.

    Solves for a free polynomial ``L(z)`` of ``degree`` (any sign) and the largest
    ``t in [0, 1]`` such that every derivative condition of ``problem`` (with
    ``derivative_multiplier = L``) holds with every Gram matrix ``>= (gram_margin + t) I``.

    Returns
    -------
    (L, t, solver status)
        ``L`` is None where the program was not solved.
    """
    name = "clarabel" if solver is None else solver
    prog, _bar, _conds, x, free = _build(problem, fixed_barrier=barrier, multiplier_degree=degree)
    result, status, _seconds, _attempts = _sos.solve_with_fallback(prog, name, None)
    if status != "solved" or result is None:
        return None, 0.0, status
    mult = _sos.from_drake(result.GetSolution(free[0]), x)
    return mult, float(result.GetSolution(free[1])), status


@dataclass(frozen=True)
class Alternation:
    """Result of :func:`alternate_barrier`.

    Attributes
    ----------
    solution
        The barrier with the largest sampled volume found (its ``problem`` carries the
        multiplier ``L`` it was solved with).
    volumes
        Fraction of the volume samples with ``B <= 0`` after the first solve and after
        each B-step (the real volume, not the surrogate).
    slacks
        The slack ``t`` of each multiplier step.
    stopped
        Why the loop ended.
    """

    solution: BarrierSolution
    volumes: tuple[float, ...]
    slacks: tuple[float, ...]
    stopped: str


def alternate_barrier(
    problem: BarrierProblem,
    volume_points: FloatArray,
    *,
    rounds: int = 4,
    multiplier_degree: int = 2,
    solver: str | None = None,
    min_gain: float = 0.01,
    start: BarrierSolution | None = None,
) -> Alternation:
    """Grow ``{B <= 0}`` by alternating between B and the multiplier L of ``dB/dt <= L B``.

    The seed paper's section VI-D (and Prajna's non-convex form): the derivative condition
    ``dB/dt <= L B`` with a sign-free polynomial ``L`` asks for ``dB/dt <= 0`` only on the
    zero level set; elsewhere ``L B`` loosens it. The program is bilinear in ``(B, L)``.

    1. Solve ``problem`` as given (``L = 0``: the convex form).
    2. Multiplier step (:func:`search_multiplier`): B fixed, the L with the most slack.
    3. B-step: L fixed, minimise the mean of B over ``volume_points`` with ``B >= -1`` on
       the box (the volume surrogate; ``B >= unsafe_margin`` on the unsafe set stops the trivial
       scaling of B that the paper warns of). The previous B is feasible for the new L,
       so each step can only improve the surrogate.
    4. Repeat 2-3 until the real volume (the fraction of ``volume_points`` with ``B <= 0``)
       grows by less than ``min_gain`` (relative), a step fails, or after ``rounds``.

    ``volume_points`` serve both as the real volume and as the surrogate's points: the
    B-step minimises the mean of B over them. Pass the samples of the domain where the
    other barriers are already <= 0, and both follow the certified set (the intersection)
    rather than this barrier's own sublevel set. ``start``: a solution of step 1 already
    at hand.

    Returns the solution of largest real volume. Nothing here is a proof: the caller checks
    the returned solution like any other (its problem holds the L it used).
    """
    first = start if start is not None else search_barrier(problem, solver)
    if first.status is not SearchStatus.FOUND or first.barrier is None:
        return Alternation(first, (), (), "the convex program (L = 0) has no solution")
    pts = np.asarray(volume_points, dtype=float)

    def volume(sol: BarrierSolution) -> float:
        assert sol.barrier is not None
        return float(np.mean(sol.barrier.evaluate(pts) <= 0.0))

    best, best_vol = first, volume(first)
    volumes, slacks = [best_vol], []
    stopped = f"after {rounds} rounds"
    seconds = first.seconds
    for _ in range(rounds):
        assert best.barrier is not None
        t0 = time.perf_counter()
        mult, slack, status = search_multiplier(best.problem, best.barrier, multiplier_degree, solver)
        seconds += time.perf_counter() - t0
        if mult is None:
            stopped = f"multiplier step failed ({status})"
            break
        slacks.append(slack)
        step = dataclasses.replace(
            problem, derivative_multiplier=mult, volume_objective=True, gram_margin=max(problem.gram_margin, 1e-4)
        )
        sol = search_barrier(step, solver, objective_points=volume_points)
        seconds += sol.seconds
        if sol.status is not SearchStatus.FOUND or sol.barrier is None:
            stopped = f"B-step failed ({sol.status.name})"
            break
        vol = volume(sol)
        volumes.append(vol)
        if vol > best_vol:
            gain = vol / max(best_vol, 1e-12) - 1.0
            best, best_vol = sol, vol
            if gain < min_gain:
                stopped = f"volume grew by {100 * gain:.2g} % < {100 * min_gain:g} %"
                break
        else:
            stopped = "volume stopped growing"
            break
    best = dataclasses.replace(best, seconds=seconds)
    return Alternation(best, tuple(volumes), tuple(slacks), stopped)


# ----------------------------------------------------------------------------- parsing


_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^()]))"
)
_MAX_POWER = 64


class _Parser:
    """Recursive descent over ``+ - * / ^ ** ( )``, numbers and variable names."""

    def __init__(self, text: str, variables: tuple[str, ...]) -> None:
        self.text = text
        self.index = {n: i for i, n in enumerate(variables)}
        self.k = len(variables)
        self.tokens: list[tuple[str, str, int]] = []
        pos = 0
        stripped = text.rstrip()
        while pos < len(stripped):
            m = _TOKEN.match(stripped, pos)
            if m is None or m.end() == pos:
                at = pos + len(stripped[pos:]) - len(stripped[pos:].lstrip())
                raise self.error(f"unexpected character {stripped[at]!r} at position {at}")
            kind = m.lastgroup or ""
            self.tokens.append((kind, m.group(kind), m.start(kind)))
            pos = m.end()
        self.pos = 0

    def error(self, why: str) -> ValueError:
        shown = self.text if len(self.text) <= 80 else self.text[:77] + "..."
        return ValueError(f"cannot read polynomial {shown!r}: {why}")

    def peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def take(self, *ops: str) -> str | None:
        tok = self.peek()
        if tok is not None and tok[0] == "op" and tok[1] in ops:
            self.pos += 1
            return tok[1]
        return None

    def parse(self) -> Polynomial:
        if not self.tokens:
            raise self.error("empty expression")
        out = self.expr()
        tok = self.peek()
        if tok is not None:
            raise self.error(f"unexpected {tok[1]!r} at position {tok[2]}")
        return out

    def expr(self) -> Polynomial:
        out = self.term()
        while (op := self.take("+", "-")) is not None:
            rhs = self.term()
            out = out + rhs if op == "+" else out - rhs
        return out

    def term(self) -> Polynomial:
        out = self.unary()
        while (op := self.take("*", "/")) is not None:
            rhs = self.unary()
            if op == "*":
                out = out * rhs
            else:
                c = self.constant(rhs, "division is only by a nonzero constant")
                if c == 0.0:
                    raise self.error("division by zero")
                out = out * (1.0 / c)
        return out

    def unary(self) -> Polynomial:
        if self.take("-") is not None:
            return -self.unary()
        if self.take("+") is not None:
            return self.unary()
        return self.power()

    def power(self) -> Polynomial:
        base = self.atom()
        if self.take("^", "**") is None:
            return base
        e = self.constant(self.unary(), "exponents must be constant")
        if e != int(e) or e < 0:
            raise self.error(f"exponent must be a non-negative integer, got {e:g}")
        if e > _MAX_POWER:
            raise self.error(f"exponent {int(e)} exceeds {_MAX_POWER}")
        out = Polynomial.constant(1.0, self.k)
        for _ in range(int(e)):
            out = out * base
        return out

    def atom(self) -> Polynomial:
        tok = self.peek()
        if tok is None:
            raise self.error("unexpected end of expression")
        kind, text, at = tok
        self.pos += 1
        if kind == "num":
            value = float(text)
            if not math.isfinite(value):
                raise self.error(f"number {text} at position {at} is not finite in double precision")
            return Polynomial.constant(value, self.k)
        if kind == "name":
            if text not in self.index:
                known = ", ".join(self.index)
                raise self.error(f"unknown name {text!r} at position {at} (variables: {known})")
            return Polynomial.variable(self.index[text], self.k)
        if text == "(":
            out = self.expr()
            if self.take(")") is None:
                raise self.error(f"missing ')' for '(' at position {at}")
            return out
        raise self.error(f"unexpected {text!r} at position {at}")

    def constant(self, p: Polynomial, why: str) -> float:
        p = p.simplified()
        if p.degree > 0:
            raise self.error(why)
        return float(p.coefficients.sum()) if p.coefficients.size else 0.0


def _from_sympy(expr: Any, variables: tuple[str, ...]) -> Polynomial:
    import sympy

    k = len(variables)
    by_name: dict[str, Any] = {}
    for s in expr.free_symbols:
        name = str(s)
        if name not in variables:
            raise ValueError(
                f"cannot read polynomial {expr}: unknown name {name!r} (variables: {', '.join(variables)})"
            )
        if name in by_name and by_name[name] != s:
            raise ValueError(f"cannot read polynomial {expr}: two different symbols named {name!r}")
        by_name[name] = s
    gens = [by_name.get(n, sympy.Symbol(n)) for n in variables]
    try:
        poly = sympy.Poly(expr, *gens)
    except sympy.PolynomialError as exc:
        raise ValueError(f"cannot read polynomial {expr}: not a polynomial in {variables} ({exc})") from None
    terms: dict[tuple[int, ...], float] = {}
    for mono, coef in poly.terms():
        try:
            c = float(coef)
        except (TypeError, ValueError):
            raise ValueError(f"cannot read polynomial {expr}: coefficient {coef} is not a number") from None
        if c != 0.0:
            terms[tuple(int(e) for e in mono)] = c
    return Polynomial.from_terms(terms, k) if terms else Polynomial.zero(k)


def parse_polynomial(expr: Any, variables: tuple[str, ...]) -> Polynomial:
    """Read ``expr`` as a polynomial in ``variables`` (column ``j`` is ``variables[j]``).

    ``expr`` is a uavcert :class:`Polynomial` (returned as is), a real number, a sympy
    expression, or a string over numbers, the variable names, ``+ - * / ^ **`` and
    parentheses. Strings are read by a small parser that evaluates nothing else
    (no ``eval``); division is only by a nonzero constant, powers only by non-negative
    integer constants.

    Raises
    ------
    ValueError
        An unknown name, a non-polynomial (``1/x``, ``sqrt(x)``), a syntax error, or a
        Polynomial with the wrong number of variables.

    Examples
    --------
    >>> sorted(parse_polynomial("(x - 1)^2 + 3*y/2", ("x", "y")).terms().items())
    [((0, 0), 1.0), ((0, 1), 1.5), ((1, 0), -2.0), ((2, 0), 1.0)]
    >>> parse_polynomial("1/x", ("x",))
    Traceback (most recent call last):
    ...
    ValueError: cannot read polynomial '1/x': division is only by a nonzero constant
    """
    names = tuple(variables)
    k = len(names)
    if isinstance(expr, Polynomial):
        if expr.n_vars != k:
            raise ValueError(f"polynomial has {expr.n_vars} variables, expected {k} {names}")
        return expr
    if isinstance(expr, str):
        parser = _Parser(expr, names)
        try:
            return parser.parse().simplified()
        except RecursionError:
            raise parser.error("nested too deeply") from None
    if isinstance(expr, numbers.Real) and not isinstance(expr, bool):
        return Polynomial.constant(float(expr), k).simplified()
    if type(expr).__module__.split(".")[0] == "sympy":
        return _from_sympy(expr, names)
    raise ValueError(
        f"cannot read polynomial {expr!r}: expected a Polynomial, a number, a string or a "
        f"sympy expression, got {type(expr).__name__}"
    )


# ----------------------------------------------------------------------------- a sampled necessary test


@dataclass(frozen=True)
class SampledTest:
    """Result of :func:`sampled_feasibility`: the best margin ``t`` of a linear program.

    Attributes
    ----------
    margin
        ``t*``: the largest ``t`` (at most 1) such that some B of the degree, with
        coefficients in [-1e3, 1e3], has ``B <= 0`` on the initial samples, ``B >= t`` on
        the unsafe samples and the derivative condition on the domain samples (at the two
        extremes of the largest disturbance). ``t* <= 0`` proves that the SOS program, whose
        conditions imply these, is infeasible (B may be rescaled, so any SOS solution
        gives ``t* > 0``).
    feasible_on_samples
        ``margin > tol``; also True when the LP was not settled (nothing is ruled out).
    settled
        False when the LP solver stopped without an answer (its time limit, or a
        numerical failure); then ``margin`` is nan.
    seconds
        Wall time [s].
    n
        Sample counts per set.
    """

    margin: float
    feasible_on_samples: bool
    seconds: float
    n: dict[str, int]
    settled: bool = True


def sampled_feasibility(
    problem: BarrierProblem,
    samples: dict[str, FloatArray],
    *,
    tol: float = 1e-7,
    coef_bound: float = 1e3,
    field_values: FloatArray | None = None,
    time_limit: float | None = None,
) -> SampledTest:
    """A cheap necessary test for :func:`search_barrier`: an LP on sampled states (scipy HiGHS).

    Parameters
    ----------
    problem
        The barrier problem.
    samples
        ``(n, k)`` points of the initial set, the unsafe set and the derivative region
        (keys ``"initial"``, ``"unsafe"``, ``"domain"``).
    field_values
        ``(n, k)`` values of the vector field at ``samples["domain"]``, used instead of
        ``problem.field / problem.denominator`` (with q = 1), e.g. the true closed loop's
        field to ask whether any model could do better. None: the problem's field.
        The problem's disturbance band, if any, is still added on top.
    time_limit
        Seconds the LP solver may take (None: no limit). An LP stopped by it is not
        settled: ``feasible_on_samples`` is then True, as nothing was ruled out.

    Returns
    -------
    SampledTest
        If ``feasible_on_samples`` is False, no barrier of this degree (over
        :meth:`BarrierProblem.barrier_monomials`: with ``invariant_variables``, of the
        sparse form only) exists: the SOS search can be skipped.
    """
    from itertools import product

    from scipy.optimize import linprog

    t0 = time.perf_counter()
    k = problem.n_vars
    mons = problem.barrier_monomials()
    x0 = np.asarray(samples.get("initial", np.zeros((0, k))), dtype=float).reshape(-1, k)
    xu = np.asarray(samples.get("unsafe", np.zeros((0, k))), dtype=float).reshape(-1, k)
    xd = np.asarray(samples.get("domain", np.zeros((0, k))), dtype=float).reshape(-1, k)
    rows: list[FloatArray] = []
    rhs: list[FloatArray] = []
    m = len(mons)
    # Variables: B's coefficients (m), then t. linprog minimises, so the cost is -t.
    if len(x0):
        v0 = vandermonde(x0, mons)
        rows.append(np.hstack([v0, np.zeros((len(x0), 1))]))
        rhs.append(-problem.initial_margin * np.ones(len(x0)))
    if len(xu):
        vu = vandermonde(xu, mons)
        rows.append(np.hstack([-vu, np.ones((len(xu), 1))]))  # t - B <= 0
        rhs.append(np.zeros(len(xu)))
    if len(xd):
        if field_values is not None:
            p = np.asarray(field_values, dtype=float)
            if p.shape != xd.shape:
                raise ValueError(f"field_values: expected shape {xd.shape} (the domain samples), got {p.shape}")
            q = np.ones(len(xd))
        else:
            p = np.stack([pj.evaluate(xd) for pj in problem.field], axis=1)
            q = problem.denominator.evaluate(xd) if problem.denominator is not None else np.ones(len(xd))
        grads = gradient_vandermonde(xd, mons)
        base = sum(grads[j] * p[:, j : j + 1] for j in range(k))
        base = base + problem.derivative_rate * vandermonde(xd, mons) * q[:, None]
        # Only the corners over the largest disturbance (the others held at 0): fewer
        # constraints than the full box, so the test stays a necessary condition.
        dist = problem.disturbed
        if dist:
            dist = (max(dist, key=lambda j: problem.disturbance[j] * float(np.max(np.abs(q)))),)
        corners = list(product(*[(-problem.disturbance[j], problem.disturbance[j]) for j in dist])) or [()]
        for corner in corners:
            extra = sum((grads[j] * (q * w)[:, None] for j, w in zip(dist, corner, strict=True)), np.zeros_like(base))
            rows.append(np.hstack([base + extra, np.zeros((len(xd), 1))]))
            rhs.append(np.zeros(len(xd)))
    a_ub = np.vstack(rows) if rows else np.zeros((0, m + 1))
    b_ub = np.concatenate(rhs) if rhs else np.zeros(0)
    scale = np.maximum(np.abs(a_ub[:, :m]).max(axis=1, initial=0.0), 1e-12)
    a_ub, b_ub = a_ub / scale[:, None], b_ub / scale
    cost = np.zeros(m + 1)
    cost[-1] = -1.0
    bounds = [(-coef_bound, coef_bound)] * m + [(None, 1.0)]
    res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs",
                  options={} if time_limit is None else {"time_limit": float(time_limit)})
    margin = float(-res.fun) if res.status == 0 else float("nan")
    return SampledTest(
        margin=margin,
        feasible_on_samples=bool(not (res.status == 0 and margin <= tol)),
        seconds=time.perf_counter() - t0,
        n={"initial": len(x0), "unsafe": len(xu), "domain": len(xd)},
        settled=res.status == 0,
    )
