"""The general engine: :func:`find_barrier` for any polynomial or rational vector field.

The same SOS search and independent checks as :func:`uavcert.pipeline.verify`, with the
sets given as polynomial inequalities ``g(x) >= 0`` in the caller's variables.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.barrier import search_barrier
from uavcert.check import BarrierCheck, check_barrier
from uavcert.exact import exact_check_barrier
from uavcert.parse import parse_polynomial
from uavcert.polynomial import Polynomial
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus
from uavcert.programs import sample_in
from uavcert.sets import exact_problem_sets

__all__ = ["BarrierResult", "BarrierStatus", "find_barrier"]

FloatArray = NDArray[np.float64]



class BarrierStatus(enum.Enum):
    """Outcome of :func:`find_barrier`; the value is the message for the user."""

    VERIFIED = "verified: a barrier was found and every check after the solve passed, in floats and exactly"
    FAILED_CHECK = "failed: the solver returned a barrier but the independent checks rejected it"
    INFEASIBLE = "no barrier: the solver reports the SOS program infeasible"
    NUMERICAL = "no barrier: the solver stopped on a numerical problem"
    ERROR = "no barrier: the solver failed"


@dataclass(frozen=True)
class BarrierResult:
    """What :func:`find_barrier` returns.

    Attributes
    ----------
    status
        :class:`BarrierStatus`.
    barrier
        The polynomial B (None when no candidate was found).
    solution
        The raw search result (solver status, Gram matrices).
    checks
        The independent checks.
    """

    status: BarrierStatus
    barrier: Polynomial | None
    solution: BarrierSolution
    checks: BarrierCheck

    @property
    def verified(self) -> bool:
        """True only when the status is VERIFIED."""
        return self.status is BarrierStatus.VERIFIED

    def evaluate(self, points: FloatArray) -> FloatArray:
        """B at ``(n, k)`` points (NaN if there is no barrier)."""
        p = np.asarray(points, dtype=float)
        if self.barrier is None:
            return np.full(p.reshape(-1, len(self.solution.problem.variables)).shape[0], np.nan)
        return self.barrier.evaluate(p)


def find_barrier(
    f: Sequence[Any],
    variables: Sequence[str],
    initial: Sequence[Any],
    unsafe: Sequence[Any],
    domain: Sequence[Any] | None = None,
    degree: int = 4,
    denominator: Any | None = None,
    *,
    solver: str | None = None,
    sample_bounds: Sequence[tuple[float, float]] | None = None,
    samples: int = 5000,
    seed: int = 0,
    **problem_options: Any,
) -> BarrierResult:
    """Search and independently check a polynomial barrier certificate for ``x' = f(x) [/ q(x)]``.

    The certificate proves: no trajectory starting in ``initial`` reaches ``unsafe`` while
    it stays in ``domain``. Conditions (each an SOS program constraint with SOS
    multipliers): ``B <= -initial_margin`` on ``initial``, ``B >= unsafe_margin`` on
    ``unsafe``, and ``dB/dt <= -derivative_rate * B`` on ``domain``.

    Parameters
    ----------
    f
        Components of the vector field (with ``denominator``: its numerator p), as sympy
        expressions, strings such as ``"x2"`` or ``"-x1 + x1^3/3 - x2"`` (read by a safe
        parser, never ``eval``), or :class:`~uavcert.polynomial.Polynomial`.
    variables
        Names of the state variables, in order.
    initial, unsafe, domain
        Lists of polynomial inequalities ``g(x) >= 0``; ``domain`` None means all of R^k.
    degree
        Degree of B (even).
    denominator
        Optional q with q > 0 on the domain (the caller must ensure it; it is not proved here).
    solver
        ``"clarabel"`` (default), ``"scs"``, ``"csdp"`` or ``"mosek"``.
    sample_bounds
        Box ``[(lo, hi)] * k`` in which the sets are sampled for the sample checks
        (default ``(-5, 5)`` per variable).
    samples, seed
        Size and seed of those samples.
    **problem_options
        Further :class:`~uavcert.barrier.BarrierProblem` fields: ``multiplier_degree``,
        ``unsafe_margin``, ``initial_margin``, ``derivative_rate``, ``gram_margin``.

    Returns
    -------
    BarrierResult
    """
    names = tuple(variables)
    allowed = {f.name for f in dataclasses.fields(BarrierProblem)} - {
        "variables", "field", "denominator", "initial", "unsafe", "domain", "degree"
    }
    unknown = set(problem_options) - allowed
    if unknown:
        raise TypeError(f"find_barrier() got unknown option(s) {sorted(unknown)}; allowed: {sorted(allowed)}")

    def polys(items: Sequence[Any]) -> tuple[Polynomial, ...]:
        return tuple(parse_polynomial(e, names) for e in items)

    problem = BarrierProblem(
        variables=names,
        field=polys(f),
        denominator=parse_polynomial(denominator, names) if denominator is not None else None,
        initial=polys(initial),
        unsafe=polys(unsafe),
        domain=(polys(domain) if domain is not None else (),),
        degree=degree,
        **problem_options,
    )
    solution = search_barrier(problem, solver=solver)
    bounds = np.array(sample_bounds if sample_bounds is not None else [(-5.0, 5.0)] * len(names), dtype=float)
    rng = np.random.default_rng(seed)
    pts = {
        "initial": sample_in(problem.initial, bounds, samples, rng),
        "unsafe": sample_in(problem.unsafe, bounds, samples, rng),
        "domain": sample_in(problem.domain[0], bounds, samples, rng),
    }
    checks = check_barrier(solution, pts)
    exact_ok = False
    if solution.status is SearchStatus.FOUND and checks.ok:
        exact = exact_check_barrier(solution, exact_problem_sets(problem))
        exact_ok = exact.ok
        if not exact.ok:
            checks = dataclasses.replace(checks, ok=False, reasons=checks.reasons + tuple(
                f"exact proof failed: {r}" for r in exact.reasons))
    if solution.status is SearchStatus.FOUND:
        status = BarrierStatus.VERIFIED if checks.ok and exact_ok else BarrierStatus.FAILED_CHECK
    else:
        status = {
            SearchStatus.INFEASIBLE: BarrierStatus.INFEASIBLE,
            SearchStatus.NUMERICAL: BarrierStatus.NUMERICAL,
        }.get(solution.status, BarrierStatus.ERROR)
    return BarrierResult(status=status, barrier=solution.barrier, solution=solution, checks=checks)
