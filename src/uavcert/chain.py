"""The chain certificate of one piece (of X0, or a seed): every slab's barrier in ONE SOS program, then its exact proof.

:mod:`uavcert.tubes` gives the slabs and their exact sets. Here all barriers B_0 ... B_n
are unknowns of a single program (their conditions are linear in all of them jointly,
the hand-over ``B_{k+1} <= B_k`` on the face included), so no slab is chosen greedily:
solved slab after slab, each zero sublevel set on the exit face is loose and the next
tube must grow (``benchmarks/bench_chain.py`` measures how that breaks chains). After the
solver returns, :func:`uavcert.chainproof.prove_chain` checks every SOS identity exactly
(:func:`uavcert.exact.exact_check_identity`, rounded and projected Gram matrices, exact
LDL^T), with the exact sets and targets of :mod:`uavcert.tubes`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Polynomial as DrakePolynomial
from pydrake.symbolic import Variables

from uavcert import _sos
from uavcert.barrier import _add_sos, _Condition, _derivative_target, _gram_value
from uavcert.bases import condition_bases
from uavcert.polynomial import Polynomial
from uavcert.problem import BarrierProblem, SosCertificate
from uavcert.rational import to_polynomial

__all__ = ["ChainSolution", "solve_chain"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ChainSolution:
    """What the solver returned for a chain: a barrier per slab and every SOS identity.

    ``certificates[k]``: slab k's identities (``condition`` ``"initial"`` (slab 0),
    ``"unsafe"`` (piece i), ``"derivative"``, ``"handover"``). ``status``: the solver's
    status word (``"solved"``, ``"infeasible"``, ``"numerical"``, ...). ``near``: the
    values come from a solve that stopped "almost solved" (reduced tolerances; ``status``
    is ``"solved"`` then, and :attr:`solver` names the stop): a candidate that only the exact
    proof can accept (:func:`uavcert.chainpiece.certify_piece` solves again from the next
    ``rung`` of the ladder if it does not). ``rung``: which attempt of :func:`_solve`'s
    ladder gave the values (0: the first). ``refined``: that attempt used Clarabel's iterative
    refinement (or a solver without the switch).
    """

    status: str
    barriers: tuple[Polynomial, ...] = ()
    certificates: tuple[tuple[SosCertificate, ...], ...] = ()
    solver: str = ""
    seconds: float = 0.0
    build_seconds: float = 0.0
    near: bool = False
    rung: int = 0
    refined: bool = True

    @property
    def found(self) -> bool:
        """The solver returned every barrier."""
        return self.status == "solved" and bool(self.barriers)


def _conditions(prog: MathematicalProgram, k: int, problem: BarrierProblem, sets: dict, bars: list, x: list,
                xs: Variables) -> tuple[list[_Condition], list]:
    bar = bars[k]
    conds = []
    if k == 0:
        for i, box in enumerate((problem.initial, *problem.extra_initial)):  # a joined piece: one per box
            conds.append(_Condition("initial", i, -bar - problem.initial_margin, box, problem.degree))
    for i, piece in enumerate((problem.unsafe, *problem.extra_unsafe)):
        conds.append(_Condition("unsafe", i, bar - problem.unsafe_margin, piece, problem.degree))
    deriv, dd, w = _derivative_target(prog, problem, bar, x, None, 0)
    conds.append(_Condition("derivative", 0, deriv, problem.derivative_sets(0), dd))
    if sets["handover"] is not None:
        lin = [to_polynomial(p) for p in sets["next"]]
        sub = {x[j]: sum((float(c) * _mono(x, e) for e, c in lin[j].terms().items()), 0.0) for j in range(3)}
        nxt = DrakePolynomial(bars[k + 1].ToExpression().Substitute(sub), xs)
        conds.append(_Condition("handover", 0, bar - nxt, tuple(to_polynomial(g) for g in sets["handover"]),
                                problem.degree))
    return conds, w


def _mono(x: list, exps: tuple[int, ...]):  # type: ignore[no-untyped-def]
    out = 1.0
    for xi, e in zip(x, exps, strict=True):
        if e:
            out = out * xi**e
    return out


NUMERICAL_FALLBACK = "drake-clarabel"
"""Where the first solve of a chain stops on a numerical error, it is solved again with Drake's own
Clarabel (QDLDL instead of faer): on a forest3 seed piece that faer stopped on after 110-127 s it
solved in 430-556 s, and the exact proof passed (docs/results.md, "Numerical errors of chain programs")."""


ITERATIVE_REFINEMENT = False
"""Whether the clarabel package refines each KKT solve of a chain program (Clarabel's default: on).
Off, forest3's chain solves 1.3-1.7 times faster in the same 19 iterations, and its exact proof
passes (docs/results.md, "Faster chain solves"; ``benchmarks/bench_chain_speed.py
--only refinement``). Nothing rests on the solver's accuracy: :func:`uavcert.chainproof.prove_chain`
checks the answer exactly. A solve that stops "almost solved" hands its values to the exact
proof first (random-k3-s2's chain did, and they passed); one that stops on another numerical
error, or whose values (almost solved, or solved without refinement) the proof refuses, is
solved again with refinement, then with :data:`NUMERICAL_FALLBACK` (:func:`_solve`,
:func:`uavcert.chainpiece.certify_piece`). An "infeasible" verdict without refinement is final:
random-k5-s3's and random-k6-s8's chains are infeasible with it and without. The global
barrier programs keep the refinement: without it the corridor's alternation ends at a
smaller certified set (0.485 of the domain against 0.501)."""


def _ladder(first: str) -> list[tuple[str, bool]]:
    """The attempts ``(solver, refinement)`` of a chain's solve, in order (see :func:`_solve`)."""
    tries = [(first, ITERATIVE_REFINEMENT if first == "clarabel" else True)]  # the switch is clarabel's only
    if first == "clarabel" and not ITERATIVE_REFINEMENT:
        tries.append(("clarabel", True))
    if NUMERICAL_FALLBACK is not None and NUMERICAL_FALLBACK != first:
        tries.append((NUMERICAL_FALLBACK, True))
    return tries


def _solve(prog: MathematicalProgram, first: str, near: bool,
           start: int = 0) -> tuple[_sos.Result | None, str, float, str, int]:
    """Solve with ``first``, and again after a numerical stop (the ladder of :func:`_ladder`).

    ``first`` with refinement :data:`ITERATIVE_REFINEMENT`; on a numerical stop, the
    clarabel package with refinement (if it was off), then :data:`NUMERICAL_FALLBACK`. With
    ``near``, an attempt that stops "almost solved" (:func:`uavcert._sos.almost_solved`) ends
    the ladder with status ``"near"``: its values go to the exact proof first. ``start``:
    the first rung to try (past the end: nothing is solved, status ``"numerical"``).

    Returns ``(result, status, seconds, solver, rung)``: the last attempt's result and
    status, the seconds of all attempts, the solver status names joined by ``"; then "``,
    and the last attempt's rung.
    """
    tries = _ladder(first)
    names: list[str] = []
    total = 0.0
    result: _sos.Result | None = None
    status, rung = "numerical", start
    for i in range(start, len(tries)):
        name, refine = tries[i]
        rung = i
        result, status, seconds = _sos.solve(prog, name, refine=refine)
        total += seconds
        tag = " without refinement" if name == "clarabel" and not refine else ""
        names.append((_sos.solver_status_name(result) if result else "exception") + tag)
        if status == "numerical" and near and _sos.almost_solved(result):
            status = "near"
        if status != "numerical":
            break
    return result, status, total, "; then ".join(names) or "no solver left to try", rung


def solve_chain(problems: list[BarrierProblem], sets: list[dict], solver: str | None = None, *,
                near: bool = True, start: int = 0) -> ChainSolution:
    """Build and solve the joint program of a chain; never claims anything (see :func:`uavcert.chainproof.prove_chain`).

    ``near``: accept the values of an "almost solved" stop as a candidate
    (:attr:`ChainSolution.near`) instead of solving again at once; on random-k3-s2 such values
    passed the exact proof (docs/results.md). ``start``: the first rung of the ladder
    (:func:`_solve`).

    A solve that ends ``"numerical"`` is retried (:func:`_solve`).

    ``problems[k]``, ``sets[k]``: :func:`uavcert.tubes.slab_problem` and
    :func:`uavcert.tubes.slab_sets` of slab k.
    """
    t0 = time.perf_counter()
    prog = MathematicalProgram()
    x = _sos.make_variables(("u", "t", "v"))
    prog.AddIndeterminates(np.array(x, dtype=object))
    xs = Variables(np.array(x, dtype=object))
    bars = [prog.NewFreePolynomial(xs, p.degree, f"B{k}") for k, p in enumerate(problems)]
    all_conds = []
    for k, problem in enumerate(problems):
        conds, w = _conditions(prog, k, problem, sets[k], bars, x, xs)
        for cond in conds:
            vars_ = x + w if cond.name == "derivative" and w else x
            name = "unsafe" if cond.name == "handover" else cond.name
            bases = condition_bases(problem, name, cond.piece, cond.sets, cond.degree, {})
            _add_sos(prog, cond, bases, vars_, problem.gram_margin, None)
        all_conds.append(conds)
    build = time.perf_counter() - t0
    first = "clarabel" if solver is None else str(solver).strip().lower()
    result, status, seconds, name, rung = _solve(prog, first, near, start)
    is_near = status == "near"
    status = "solved" if is_near else status
    if status != "solved" or result is None:
        return ChainSolution(status, solver=name, seconds=seconds, build_seconds=build, rung=rung)
    barriers = tuple(_sos.from_drake(result.GetSolution(b), x) for b in bars)
    certs = []
    for k, conds in enumerate(all_conds):
        eps = problems[k].gram_margin
        out = []
        for cond in conds:
            grams = tuple(_gram_value(result, g, eps) for g in cond.mult_grams)
            mults = tuple(_sos.gram_polynomial(b, g) for b, g in zip(cond.mult_bases, grams, strict=True))
            out.append(SosCertificate(condition=cond.name, piece=cond.piece, multipliers=mults,
                                      multiplier_grams=grams, multiplier_bases=tuple(cond.mult_bases),
                                      gram=_gram_value(result, cond.gram, eps), basis=np.asarray(cond.basis)))
        certs.append(tuple(out))
    values = [b.coefficients for b in barriers] + [c.gram for cs in certs for c in cs]
    if not all(np.all(np.isfinite(v)) for v in values):
        return ChainSolution("numerical", solver=name, seconds=seconds, build_seconds=build, rung=rung)
    refined = _ladder(first)[rung][1]
    return ChainSolution("solved", barriers, tuple(certs), name, seconds, build, near=is_near, rung=rung,
                         refined=refined)
