"""pydrake glue: solver choice, result status, polynomials to and from exponent arrays.

Nothing here knows about barriers. The rest of uavcert talks to Drake through these
functions only, so the status vocabulary and the monomial conventions live in one place:

* a uavcert :class:`~uavcert.polynomial.Polynomial` is ``(m, k)`` int exponents plus
  ``(m,)`` coefficients, its variable ``j`` being ``variables[j]`` of a list of pydrake
  ``Variable`` objects given by the caller;
* a monomial basis is an ``(b, k)`` int exponent array; its Gram matrix ``G`` stands for
  the polynomial ``sum_ij G[i, j] * z^(basis[i] + basis[j])``;
* :func:`solve` reduces each solver's own result to ``"solved"``, ``"infeasible"``,
  ``"numerical"`` or ``"error"`` (cvxpy keeps these apart the same way).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydrake.solvers import (
    ClarabelSolver,
    CsdpSolver,
    MathematicalProgram,
    MathematicalProgramResult,
    MosekSolver,
    ScsSolver,
    SolutionResult,
    SolverOptions,
)
from pydrake.symbolic import Expression, Monomial, Variable
from pydrake.symbolic import Polynomial as DrakePolynomial

from . import _clarabel
from .errors import SolverError
from .polynomial import Polynomial
from .solvers import SOLVERS

__all__ = [
    "STATUSES",
    "available_solvers",
    "make_solver",
    "solve",
    "solve_with_fallback",
    "almost_solved",
    "solver_status_name",
    "make_variables",
    "to_drake",
    "from_drake",
    "monomial_basis",
    "basis_exponents",
    "gram_polynomial",
]

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

STATUSES = ("solved", "infeasible", "numerical", "error")
"""The status vocabulary of :func:`solve`."""

_CLASSES = {
    "clarabel": ClarabelSolver,
    "drake-clarabel": ClarabelSolver,
    "scs": ScsSolver,
    "csdp": CsdpSolver,
    "mosek": MosekSolver,
}

Result = MathematicalProgramResult | _clarabel.ConicResult
"""A solve's answer: pydrake's own, or :class:`uavcert._clarabel.ConicResult` (same methods)."""

_STATUS_OF_RESULT = {
    SolutionResult.kSolutionFound: "solved",
    SolutionResult.kInfeasibleConstraints: "infeasible",
    # A feasibility program (zero cost) cannot be unbounded, so "infeasible or unbounded"
    # can only be infeasible.
    SolutionResult.kInfeasibleOrUnbounded: "infeasible",
    # Dual infeasibility of a zero-cost program is not a meaningful verdict: treat it as
    # a numerical failure rather than an answer.
    SolutionResult.kDualInfeasible: "numerical",
    SolutionResult.kUnbounded: "numerical",
    SolutionResult.kIterationLimit: "numerical",
    SolutionResult.kSolverSpecificError: "numerical",
    SolutionResult.kInvalidInput: "error",
    SolutionResult.kSolutionResultNotSet: "error",
}


def _usable(name: str) -> bool:
    solver = _CLASSES[name]()
    return bool(solver.available() and solver.enabled())


def available_solvers() -> tuple[str, ...]:
    """Names from :data:`uavcert.solvers.SOLVERS` that are compiled in and usable here (licence included).

    Examples
    --------
    >>> "clarabel" in available_solvers()
    True
    """
    return tuple(n for n in SOLVERS if _usable(n))


def make_solver(name: str | None) -> Any:
    """A pydrake solver instance for ``name`` (``None`` means Clarabel).

    Raises
    ------
    SolverError
        The name is unknown, or the solver is not usable here (MOSEK without a licence).

    Examples
    --------
    >>> make_solver(None).solver_id().name()
    'Clarabel'
    >>> make_solver("CSDP").solver_id().name()
    'CSDP'
    """
    key = "clarabel" if name is None else str(name).strip().lower()
    if key not in _CLASSES:
        raise SolverError(
            f"unknown solver {name!r}: choose one of {', '.join(SOLVERS)} "
            f"(available here: {', '.join(available_solvers())})"
        )
    solver = _CLASSES[key]()
    if not solver.available():
        raise SolverError(
            f"solver {key!r} is not compiled into this pydrake; available here: {', '.join(available_solvers())}"
        )
    if not solver.enabled():
        hint = " (no MOSEK licence found: set MOSEKLM_LICENSE_FILE)" if key == "mosek" else ""
        raise SolverError(f"solver {key!r} is not enabled{hint}; available here: {', '.join(available_solvers())}")
    return solver


def almost_solved(result: Result | None) -> bool:
    """Whether the clarabel package stopped "AlmostSolved" (reported ``"numerical"``) with finite values.

    The tolerances were then met at a reduced level; such values can still be checked
    exactly.
    """
    return (isinstance(result, _clarabel.ConicResult) and result.status == "AlmostSolved"
            and bool(np.all(np.isfinite(result.get_x_val()))))


def solver_status_name(result: Result) -> str:
    """The solver's own verdict, e.g. ``"kSolverSpecificError (Clarabel: InsufficientProgress)"``."""
    name = result.get_solution_result().name
    try:
        details = result.get_solver_details()
    except Exception:  # noqa: BLE001 - details are optional decoration
        return name
    own = None
    for attr in ("status", "solution_status", "scs_status", "return_code", "rescode"):
        if hasattr(details, attr):
            value = getattr(details, attr)
            own = str(value) if attr == "status" else f"{attr}={value}"
            break
    solver = result.get_solver_id().name()
    return f"{name} ({solver}: {own})" if own is not None else f"{name} ({solver})"


def solve(
    prog: MathematicalProgram,
    solver_name: str | None,
    options: SolverOptions | None = None,
    *,
    refine: bool = True,
) -> tuple[Result | None, str, float]:
    """Solve ``prog``; return ``(result, status, seconds)``.

    ``refine``: the clarabel package's iterative refinement of each KKT solve (see
    :func:`uavcert._clarabel.solve`; Drake's solvers ignore it).

    ``status`` is one of :data:`STATUSES`; ``result`` is ``None`` only when the solver
    raised (status ``"error"``). ``seconds`` is wall-clock time of the solve alone.

    Raises
    ------
    SolverError
        ``solver_name`` is unknown or unusable (see :func:`make_solver`).
    """
    solver = make_solver(solver_name)
    start = time.perf_counter()
    fast = solver_name is None or str(solver_name).strip().lower() == "clarabel"
    direct = _direct(prog, options, refine) if fast else None
    if direct is not None:
        result: Result = direct
    else:
        try:
            result = solver.Solve(prog, None, options)
        except (RuntimeError, ValueError):
            return None, "error", time.perf_counter() - start
    seconds = time.perf_counter() - start
    if result.is_success():
        return result, "solved", seconds
    return result, _STATUS_OF_RESULT.get(result.get_solution_result(), "error"), seconds


def _direct(prog: MathematicalProgram, options: SolverOptions | None,
            refine: bool = True) -> _clarabel.ConicResult | None:
    """The ``clarabel`` package's answer, or None where Drake's Clarabel must answer instead.

    None when the package is missing, solver options were given (they are Drake's), the
    program holds a part :mod:`uavcert._clarabel` does not translate, or the package
    raised; the caller then solves the same program through Drake.
    """
    if options is not None or not _clarabel.available():
        return None
    try:
        return _clarabel.solve(prog, refine=refine)
    except _clarabel.Unsupported:
        return None
    except Exception as exc:  # noqa: BLE001 - any failure of the fast path falls back to Drake's solver
        # Not expected: say so (Python shows each distinct message once per process); the
        # answer then comes from Drake's Clarabel, whose status reads "Clarabel", not "Clarabel-faer".
        warnings.warn(f"uavcert: the clarabel package's solve failed ({type(exc).__name__}: {exc}); "
                      "solving with Drake's Clarabel instead", RuntimeWarning, stacklevel=2)
        return None


def solve_with_fallback(
    prog: MathematicalProgram,
    solver_name: str | None,
    fallback: str | None = "csdp",
    options: SolverOptions | None = None,
) -> tuple[Result | None, str, float, list[tuple[str, str, str, float]]]:
    """:func:`solve`, retried once with ``fallback`` when the first try ends ``"numerical"``.

    Returns ``(result, status, seconds, attempts)`` where ``result`` and ``status`` come
    from the last attempt, ``seconds`` is the total, and ``attempts`` lists
    ``(solver, status, solver_status_name, seconds)`` for every try.
    """
    first = "clarabel" if solver_name is None else str(solver_name).strip().lower()
    result, status, seconds = solve(prog, first, options)
    attempts = [(first, status, solver_status_name(result) if result else "exception", seconds)]
    if status == "numerical" and fallback is not None and fallback.strip().lower() != first:
        fb = fallback.strip().lower()
        result, status, more = solve(prog, fb, options)
        attempts.append((fb, status, solver_status_name(result) if result else "exception", more))
        seconds += more
    return result, status, seconds, attempts


# ----------------------------------------------------------------------------- polynomials


def make_variables(names: Sequence[str]) -> list[Variable]:
    """Return fresh pydrake ``Variable`` objects, one per name, in order."""
    return [Variable(str(n)) for n in names]


def _monomial(variables: Sequence[Variable], exponents: Sequence[int]) -> Monomial:
    powers = {v: int(e) for v, e in zip(variables, exponents, strict=True) if e}
    return Monomial(powers) if powers else Monomial()


def monomial_basis(variables: Sequence[Variable], exponents: ArrayLike) -> NDArray[np.object_]:
    """Return the pydrake ``Monomial`` vector for the rows of an ``(b, k)`` exponent array."""
    exps = np.asarray(exponents, dtype=np.int64).reshape(-1, len(variables))
    return np.array([_monomial(variables, row) for row in exps.tolist()], dtype=object)


def basis_exponents(basis: Sequence[Monomial], variables: Sequence[Variable]) -> IntArray:
    """``(b, k)`` int exponents of a pydrake ``Monomial`` vector, columns in ``variables`` order.

    Raises
    ------
    ValueError
        A monomial contains a variable not in ``variables``.
    """
    index = {v.get_id(): j for j, v in enumerate(variables)}
    out = np.zeros((len(basis), len(variables)), dtype=np.int64)
    for i, mono in enumerate(basis):
        for var, power in mono.get_powers().items():
            if var.get_id() not in index:
                raise ValueError(f"monomial {mono} has variable {var} outside {list(variables)}")
            out[i, index[var.get_id()]] = power
    return out


def to_drake(poly: Polynomial, variables: Sequence[Variable]) -> DrakePolynomial:
    """Return a pydrake ``Polynomial`` equal to ``poly``, variable ``j`` being ``variables[j]``."""
    if poly.n_vars != len(variables):
        raise ValueError(f"polynomial has {poly.n_vars} variables, {len(variables)} given")
    terms = poly.simplified().terms()
    if not terms:
        return DrakePolynomial()
    return DrakePolynomial({_monomial(variables, e): Expression(c) for e, c in terms.items()})


def from_drake(poly: DrakePolynomial, variables: Sequence[Variable]) -> Polynomial:
    """Return the uavcert ``Polynomial`` of a pydrake ``Polynomial`` with constant coefficients.

    Raises
    ------
    ValueError
        A coefficient is not a constant (e.g. still contains decision variables), or a
        monomial has a variable outside ``variables``.
    """
    mapping = poly.monomial_to_coefficient_map()
    k = len(variables)
    if not mapping:
        return Polynomial.zero(k)
    monos = list(mapping)
    exps = basis_exponents(monos, variables)
    coefs = []
    for mono in monos:
        expr = mapping[mono]
        if expr.GetVariables().size() != 0:
            raise ValueError(f"coefficient of {mono} is not a number: {expr}")
        coefs.append(float(expr.Evaluate()))
    return Polynomial(exps, np.array(coefs)).simplified()


def gram_polynomial(basis: ArrayLike, gram: ArrayLike) -> Polynomial:
    """The polynomial ``m(z)^T G m(z)`` for an ``(b, k)`` exponent basis ``m``, numpy only.

    Examples
    --------
    >>> p = gram_polynomial([[0], [1]], [[1.0, 2.0], [2.0, 3.0]])   # 1 + 4 z + 3 z^2
    >>> sorted(p.terms().items())
    [((0,), 1.0), ((1,), 4.0), ((2,), 3.0)]
    """
    m = np.asarray(basis, dtype=np.int64)
    g = np.asarray(gram, dtype=float)
    b, k = m.shape
    if g.shape != (b, b):
        raise ValueError(f"gram must be ({b}, {b}) for a basis of {b} monomials, got {g.shape}")
    mons = (m[:, None, :] + m[None, :, :]).reshape(-1, k)
    uniq, inv = np.unique(mons, axis=0, return_inverse=True)
    summed = np.zeros(uniq.shape[0])
    np.add.at(summed, inv.reshape(-1), g.reshape(-1))
    return Polynomial(uniq, summed).simplified()
