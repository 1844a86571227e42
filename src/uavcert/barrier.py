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
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Polynomial as DrakePolynomial
from pydrake.symbolic import Variable, Variables

from . import _sos
from .bases import ConditionBases, condition_bases
from .polynomial import Polynomial, vandermonde
from .problem import BarrierProblem, BarrierSolution, SearchStatus, SosCertificate

__all__ = [
    "search_barrier",
    "search_multiplier",
    "alternate_barrier",
    "Alternation",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


# ----------------------------------------------------------------------------- search


_STATUS = {
    "solved": SearchStatus.FOUND,
    "infeasible": SearchStatus.INFEASIBLE,
    "numerical": SearchStatus.NUMERICAL,
    "error": SearchStatus.ERROR,
}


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


def _mean_weights(exponents: IntArray, points: FloatArray | None) -> FloatArray:
    """Weights w_e with mean(B) = sum_e w_e c_e for B = sum_e c_e z^e.

    Over the box ``[-1, 1]^k`` (``points`` None): ``prod_j 1 / (e_j + 1)`` if every ``e_j``
    is even, else 0. Over ``(n, k)`` points: the mean of ``z^e`` over them.
    """
    if points is not None:
        return vandermonde(np.asarray(points, dtype=float).reshape(-1, exponents.shape[1]), exponents).mean(axis=0)
    even = np.all(exponents % 2 == 0, axis=1)
    return np.where(even, np.prod(1.0 / (exponents + 1.0), axis=1), 0.0)


def _barrier_polynomial(
    prog: MathematicalProgram,
    problem: BarrierProblem,
    x: list[Variable],
    fixed_barrier: Polynomial | None,
    multiplier_degree: int,
) -> tuple[DrakePolynomial, Any]:
    """B (free, or ``fixed_barrier``) and, with ``fixed_barrier``, the free ``(L, t)`` of the multiplier step."""
    # B: a polynomial in the present variables plus c_j z_j per invariant variable; L, too,
    # leaves the invariant variables out.
    xs = Variables(np.array([x[i] for i in problem.present_variables], dtype=object))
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
        for j in problem.invariant_variables:
            c_j = prog.NewContinuousVariables(1, f"Bdrift{j}")[0]
            bar += DrakePolynomial(c_j * x[j], Variables(np.array([x[j]], dtype=object)))
    return bar, free_l


def _derivative_target(
    prog: MathematicalProgram,
    problem: BarrierProblem,
    bar: DrakePolynomial,
    x: list[Variable],
    free_l: Any,
    multiplier_degree: int,
) -> tuple[DrakePolynomial, int, list[Variable]]:
    """The target of every derivative condition, its degree and the disturbance variables ``w``."""
    k = problem.n_vars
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
    return deriv, dd, w


def _add_sos(
    prog: MathematicalProgram, cond: _Condition, bases: ConditionBases, vars_: list[Variable], eps: float, slack: Any
) -> None:
    """Add the multipliers and the SOS constraint of ``cond`` over ``bases``.

    ``slack``: the ``t`` of the multiplier step (every Gram ``>= (eps + t) I``), or None.
    """
    remainder = cond.target
    for j, g in enumerate(cond.sets):
        mb = bases.multiplier_bases[j]
        if bases.dropped[j]:
            cond.mult_grams.append(None)
            cond.mult_bases.append(mb)
            continue
        mpoly, mgram = prog.NewSosPolynomial(
            _sos.monomial_basis(vars_, mb), gram_name=f"L_{cond.name}{cond.piece}_{j}"
        )
        mult = mpoly + _sos.to_drake(_sos.gram_polynomial(mb, eps * np.eye(len(mb))), vars_)
        remainder = remainder - mult * _sos.to_drake(g, vars_)
        cond.mult_grams.append(mgram)
        cond.mult_bases.append(mb)
    basis = bases.basis
    shift = _sos.to_drake(_sos.gram_polynomial(basis, eps * np.eye(len(basis))), vars_)
    if slack is not None:
        shift = shift + slack * _sos.to_drake(_sos.gram_polynomial(basis, np.eye(len(basis))), vars_)
    cond.gram = prog.AddSosConstraint(
        remainder - shift, _sos.monomial_basis(vars_, basis), gram_name=f"G_{cond.name}{cond.piece}"
    )
    cond.basis = basis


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
    is ``(L, t)`` then, else None. The bases of each condition are
    :func:`uavcert.bases.condition_bases`.
    """
    k = problem.n_vars
    prog = MathematicalProgram()
    x = _sos.make_variables(problem.variables)
    prog.AddIndeterminates(np.array(x, dtype=object))
    bar, free_l = _barrier_polynomial(prog, problem, x, fixed_barrier, multiplier_degree)
    if problem.volume_objective and fixed_barrier is None:
        # The mean of B over the box (or over objective_points): linear in B's coefficients.
        coef_map = bar.monomial_to_coefficient_map()
        monos = list(coef_map)
        expo = np.array([[int(m.degree(v)) for v in x] for m in monos], dtype=np.int64).reshape(-1, k)
        weights = _mean_weights(expo, objective_points)
        prog.AddLinearCost(sum((float(wt) * coef_map[m] for wt, m in zip(weights, monos, strict=True) if wt), 0.0))

    conds = [] if fixed_barrier is not None else [
        _Condition("initial", i, -bar - problem.initial_margin, piece, problem.degree)
        for i, piece in enumerate((problem.initial, *problem.extra_initial))
    ] + [
        _Condition("unsafe", i, bar - problem.unsafe_margin, piece, problem.degree)
        for i, piece in enumerate((problem.unsafe, *problem.extra_unsafe))
    ]
    deriv, dd, w = _derivative_target(prog, problem, bar, x, free_l, multiplier_degree)
    for i in range(len(problem.domain)):
        conds.append(_Condition("derivative", i, deriv, problem.derivative_sets(i), dd))
    if problem.volume_objective and fixed_barrier is None:
        conds.append(_Condition("lower", 0, bar + 1.0, problem.lower_sets(), problem.degree))

    slack = free_l[1] if free_l is not None else None
    for cond in conds:
        vars_ = x + w if cond.name == "derivative" and w else x
        in_target = {j: int(cond.target.Degree(x[j])) for j in problem.invariant_variables}
        bases = condition_bases(problem, cond.name, cond.piece, cond.sets, cond.degree, in_target)
        _add_sos(prog, cond, bases, vars_, problem.gram_margin, slack)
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
        One of :data:`uavcert.solvers.SOLVERS`; ``None`` is Clarabel.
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
