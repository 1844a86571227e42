"""Solve a pydrake ``MathematicalProgram`` with the ``clarabel`` package directly.

Why: Drake's bundled Clarabel factors the KKT system with QDLDL, a sparse LDL written for
sparse matrices. An SOS program's KKT system holds dense blocks (a 47 x 47 Gram matrix is
a dense 1128 x 1128 block), where the supernodal ``faer`` factorisation of the
``clarabel`` Python package is several times faster per iteration
(``benchmarks/bench_solver.py``). Drake does not pass ``direct_solve_method`` through, so
this module reads the program's constraints and costs into Clarabel's conic form
``min 1/2 x'Px + q'x  s.t.  Ax + s = b, s in K`` itself.

Only what uavcert's programs use is translated: linear equalities and inequalities,
bounding boxes, positive semidefinite matrices, Lorentz and rotated Lorentz cones, linear
and quadratic costs. Anything else raises :class:`Unsupported` and the caller uses Drake.

The answer comes back as a :class:`ConicResult`, which has the part of pydrake's
``MathematicalProgramResult`` interface that uavcert reads (``is_success``,
``GetSolution`` of variables and polynomials, the solver's own status). Nothing here is
trusted: every certificate is checked after the solve, whatever solved it.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from pydrake.solvers import (
    LinearConstraint,
    LinearCost,
    LinearEqualityConstraint,
    LorentzConeConstraint,
    MathematicalProgram,
    PositiveSemidefiniteConstraint,
    QuadraticCost,
    RotatedLorentzConeConstraint,
    SolutionResult,
    SolverId,
)
from pydrake.symbolic import DecomposeAffineExpressions, Expression, Variable
from pydrake.symbolic import Polynomial as DrakePolynomial

FloatArray = NDArray[np.float64]

__all__ = ["Unsupported", "ConicResult", "available", "solve"]

# Clarabel's status name -> Drake's SolutionResult (as Drake's own Clarabel wrapper maps them).
_RESULT = {
    "Solved": SolutionResult.kSolutionFound,
    "PrimalInfeasible": SolutionResult.kInfeasibleConstraints,
    "DualInfeasible": SolutionResult.kDualInfeasible,
    "MaxIterations": SolutionResult.kIterationLimit,
}


_SOLVER_ID = SolverId("Clarabel-faer")


class Unsupported(Exception):
    """The program holds a constraint or cost this module does not translate."""


def available() -> bool:
    """True when the ``clarabel`` package is importable."""
    try:
        import clarabel  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class _Rows:
    """Rows of ``A x + s = b`` for one cone kind, in COO form."""

    rows: list[NDArray[np.int64]] = field(default_factory=list)
    cols: list[NDArray[np.int64]] = field(default_factory=list)
    vals: list[FloatArray] = field(default_factory=list)
    rhs: list[FloatArray] = field(default_factory=list)
    count: int = 0

    def add(self, a: Any, cols: NDArray[np.int64], b: FloatArray) -> None:
        """Append the rows ``a x[cols] + s = b`` (``a`` dense or sparse, ``len(b)`` rows)."""
        if sp.issparse(a) and a.format == "csc":  # what Drake's get_sparse_A gives: read it as it is
            row, col, data = a.indices, np.repeat(np.arange(a.shape[1]), np.diff(a.indptr)), a.data
            n_rows = a.shape[0]
        else:
            coo = sp.coo_matrix(a)
            row, col, data, n_rows = coo.row, coo.col, coo.data, coo.shape[0]
        self.rows.append(row.astype(np.int64) + self.count)
        self.cols.append(cols[col])
        self.vals.append(data.astype(float))
        self.rhs.append(np.asarray(b, dtype=float).reshape(-1))
        self.count += n_rows

    def add_coo(self, rows: NDArray[np.int64], cols: NDArray[np.int64], vals: FloatArray, b: FloatArray) -> None:
        """Append ``len(b)`` rows given as COO triplets (row numbers within the new rows)."""
        self.rows.append(rows + self.count)
        self.cols.append(cols)
        self.vals.append(vals)
        self.rhs.append(b)
        self.count += len(b)

    def matrix(self, n: int) -> tuple[sp.csc_matrix, FloatArray]:
        if not self.count:
            return sp.csc_matrix((0, n)), np.zeros(0)
        a = sp.coo_matrix(
            (np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))), shape=(self.count, n)
        )
        return a.tocsc(), np.concatenate(self.rhs)


@functools.lru_cache(maxsize=64)
def _psd_rows(m: int) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]:
    """For an ``m x m`` matrix stored column-major: (row, flat index, weight) of Clarabel's svec.

    Clarabel's ``PSDTriangleConeT(m)`` holds the upper triangle column by column, the
    off-diagonal entries scaled by sqrt(2). Each off-diagonal entry is read as the mean
    of ``X[i, j]`` and ``X[j, i]``, so a matrix given with two variables per pair is
    symmetrised rather than misread.
    """
    rows, flat, w = [], [], []
    r = 0
    for j in range(m):
        for i in range(j + 1):
            if i == j:
                rows.append(r)
                flat.append(j * m + i)
                w.append(1.0)
            else:
                rows += [r, r]
                flat += [j * m + i, i * m + j]
                w += [math.sqrt(2.0) / 2.0] * 2
            r += 1
    out = (np.array(rows), np.array(flat), np.array(w))
    for arr in out:
        arr.setflags(write=False)  # cached: shared by every call with this m
    return out


def _conic_data(prog: MathematicalProgram) -> tuple[Any, ...]:
    import clarabel

    n = prog.num_vars()
    zero, nonneg = _Rows(), _Rows()
    # The cones of one kind share one block of rows, in the order they come (a matrix per
    # cone took seconds for a chain's 1,400 Gram matrices).
    soc_rows, socs = _Rows(), []
    psd_rows, psds = _Rows(), []
    for binding in prog.GetAllConstraints():
        ev = binding.evaluator()
        cols = np.asarray(prog.FindDecisionVariableIndices(binding.variables()), dtype=np.int64)
        if isinstance(ev, LinearEqualityConstraint):
            zero.add(ev.get_sparse_A(), cols, ev.upper_bound())
        elif isinstance(ev, LinearConstraint):  # bounding boxes too (a subclass)
            a = sp.csr_matrix(ev.get_sparse_A())
            lo, hi = np.asarray(ev.lower_bound(), float), np.asarray(ev.upper_bound(), float)
            both = np.isfinite(lo) & np.isfinite(hi) & (lo == hi)
            if np.any(both):
                zero.add(a[both], cols, hi[both])
            up = np.isfinite(hi) & ~both
            if np.any(up):
                nonneg.add(a[up], cols, hi[up])  # a x + s = hi, s >= 0
            down = np.isfinite(lo) & ~both
            if np.any(down):
                nonneg.add(-a[down], cols, -lo[down])  # -a x + s = -lo, s >= 0
        elif isinstance(ev, PositiveSemidefiniteConstraint):
            m = ev.matrix_rows()
            r, flat, w = _psd_rows(m)
            psd_rows.add_coo(r, cols[flat], -w, np.zeros(m * (m + 1) // 2))
            psds.append(m)
        elif isinstance(ev, RotatedLorentzConeConstraint):
            # z = A x + b with z0 z1 >= |z[2:]|^2, z0, z1 >= 0  <=>  |(z0 - z1, 2 z[2:])| <= z0 + z1.
            a, b = sp.csr_matrix(ev.A()), np.asarray(ev.b(), float)
            t = sp.lil_matrix((a.shape[0], a.shape[0]))
            t[0, 0], t[0, 1], t[1, 0], t[1, 1] = 1.0, 1.0, 1.0, -1.0
            for k in range(2, a.shape[0]):
                t[k, k] = 2.0
            t = sp.csr_matrix(t)
            soc_rows.add(-(t @ a), cols, t @ b)
            socs.append(a.shape[0])
        elif isinstance(ev, LorentzConeConstraint):
            soc_rows.add(-sp.csr_matrix(ev.A()), cols, np.asarray(ev.b(), float))
            socs.append(ev.A().shape[0])
        else:
            raise Unsupported(type(ev).__name__)
    p = sp.coo_matrix((n, n))
    q = np.zeros(n)
    for cost in prog.GetAllCosts():
        fn = cost.evaluator()
        cols = np.asarray(prog.FindDecisionVariableIndices(cost.variables()), dtype=np.int64)
        if isinstance(fn, LinearCost):
            np.add.at(q, cols, np.asarray(fn.a(), float))
        elif isinstance(fn, QuadraticCost):
            qq = sp.coo_matrix(fn.Q())
            p = p + sp.coo_matrix((qq.data, (cols[qq.row], cols[qq.col])), shape=(n, n))
            np.add.at(q, cols, np.asarray(fn.b(), float))
        else:
            raise Unsupported(type(fn).__name__)
    parts: list[tuple[sp.csc_matrix, FloatArray]] = []
    cones: list[Any] = []
    for rows, cone in ((zero, clarabel.ZeroConeT), (nonneg, clarabel.NonnegativeConeT)):
        if rows.count:
            parts.append(rows.matrix(n))
            cones.append(cone(rows.count))
    if socs:
        parts.append(soc_rows.matrix(n))
        cones += [clarabel.SecondOrderConeT(dim) for dim in socs]
    if psds:
        parts.append(psd_rows.matrix(n))
        cones += [clarabel.PSDTriangleConeT(m) for m in psds]
    a_mat = sp.vstack([a for a, _ in parts]).tocsc() if parts else sp.csc_matrix((0, n))
    b_vec = np.concatenate([b for _, b in parts]) if parts else np.zeros(0)
    return sp.triu(sp.csc_matrix(p)).tocsc(), q, a_mat, b_vec, cones


class ConicResult:
    """A solve's answer, with the part of pydrake's ``MathematicalProgramResult`` uavcert reads."""

    def __init__(self, prog: MathematicalProgram, x: FloatArray, status: str, iterations: int, seconds: float) -> None:
        self._prog = prog
        self._x = np.asarray(x, dtype=float)
        self.status = status
        self._details = SimpleNamespace(status=status, iterations=iterations, solve_time=seconds)

    def is_success(self) -> bool:
        return self.status == "Solved"

    def get_solution_result(self) -> SolutionResult:
        return _RESULT.get(self.status, SolutionResult.kSolverSpecificError)

    def get_solver_id(self) -> SolverId:
        return _SOLVER_ID

    def get_solver_details(self) -> SimpleNamespace:
        return self._details

    def get_x_val(self) -> FloatArray:
        return self._x.copy()

    def _values(self, variables: Any) -> FloatArray:
        flat = np.asarray(variables, dtype=object).reshape(-1)
        idx = self._prog.FindDecisionVariableIndices(list(flat))
        return self._x[np.asarray(idx, dtype=np.int64)]

    def GetSolution(self, item: Any) -> Any:  # noqa: N802 - pydrake's name
        """The value of a decision variable, an array of them, or a polynomial's coefficients."""
        if isinstance(item, Variable):
            return float(self._values([item])[0])
        if isinstance(item, DrakePolynomial):
            mapping = item.monomial_to_coefficient_map()
            monos = list(mapping)
            exprs = np.array([mapping[m] for m in monos], dtype=object)
            a, b, vs = DecomposeAffineExpressions(exprs)
            vals = a @ self._values(vs) + b if len(vs) else b
            return DrakePolynomial({m: Expression(float(v)) for m, v in zip(monos, vals, strict=True)})
        arr = np.asarray(item, dtype=object)
        if arr.size and all(isinstance(v, Variable) for v in arr.reshape(-1)):
            return self._values(arr).reshape(arr.shape)
        raise TypeError(f"GetSolution of {type(item).__name__} is not supported here")


def solve(prog: MathematicalProgram, *, threads: int = 1, refine: bool = True) -> ConicResult:
    """Solve ``prog`` with the ``clarabel`` package (faer factorisation, ``threads`` threads).

    ``refine``: Clarabel's iterative refinement of each KKT solve (its default, on).

    Raises
    ------
    Unsupported
        The program holds a constraint or cost that is not translated.
    ImportError
        The ``clarabel`` package is missing.
    """
    import clarabel

    p, q, a, b, cones = _conic_data(prog)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.direct_solve_method = "faer"
    settings.max_threads = int(threads)
    settings.iterative_refinement_enable = bool(refine)
    t0 = time.perf_counter()
    sol = clarabel.DefaultSolver(p, q, a, b, cones, settings).solve()
    seconds = time.perf_counter() - t0
    status = str(sol.status).split(".")[-1]
    return ConicResult(prog, np.asarray(sol.x, dtype=float), status, int(sol.iterations), seconds)
