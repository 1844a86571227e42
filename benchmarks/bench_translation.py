"""Translating forest3's chain program into Clarabel's conic form: the library against a per-cone baseline.

``uavcert._clarabel`` reads a pydrake program's constraints into ``A x + s = b``. Before
2026-12-17 it built a sparse matrix per positive semidefinite cone (about 1,400 for
forest3's 19-slab chain) and converted every constraint through ``scipy.sparse.coo_matrix``;
now the cones of one kind share one block of rows and Drake's CSC matrices are read as
they are. The baseline here is that earlier translation, written out in this script and
run in the same process on the same program; the two must give the same data.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_translation.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from _common import FITTED  # noqa: E402
from pydrake.solvers import LinearEqualityConstraint, PositiveSemidefiniteConstraint  # noqa: E402

import uavcert._sos as sos  # noqa: E402
from uavcert import _clarabel  # noqa: E402
from uavcert.cells import CellOptions  # noqa: E402
from uavcert.chain import solve_chain  # noqa: E402
from uavcert.region import passing_pieces, plan_piece  # noqa: E402
from uavcert.scenario import load_scenario  # noqa: E402
from uavcert.tubes import slab_problem, slab_sets  # noqa: E402


class _Built(Exception):
    def __init__(self, prog):  # type: ignore[no-untyped-def]
        self.prog = prog


def chain_program():  # type: ignore[no-untyped-def]
    """forest3's chain program (paper preset), as solve_chain builds it, not solved."""
    sc = load_scenario("forest3")
    opts = CellOptions.paper(tubes=FITTED)
    box = passing_pieces(sc, opts)[0][0].box
    frames, slabs = plan_piece(sc, box, opts)
    sets = [slab_sets(sc, frames, k, box, opts.collar) for k in range(len(frames))]
    probs = [slab_problem(sc, slabs[k], sets[k], opts.degree, opts.trig_degrees, opts.gram_margin)
             for k in range(len(frames))]

    def stop(prog, *args, **kwargs):  # type: ignore[no-untyped-def]
        raise _Built(prog)

    real = sos.solve
    sos.solve = stop  # type: ignore[assignment]
    try:
        solve_chain(probs, sets)
    except _Built as built:
        return built.prog
    finally:
        sos.solve = real  # type: ignore[assignment]
    raise RuntimeError("solve_chain did not reach the solver")


def per_cone(prog):  # type: ignore[no-untyped-def]
    """The earlier translation (equalities and PSD cones, all a chain holds): a matrix per cone."""
    n = prog.num_vars()
    rows, cols, vals, rhs, count = [], [], [], [], 0
    blocks = []
    for binding in prog.GetAllConstraints():
        ev = binding.evaluator()
        idx = np.asarray(prog.FindDecisionVariableIndices(binding.variables()), dtype=np.int64)
        if isinstance(ev, LinearEqualityConstraint):
            coo = sp.coo_matrix(ev.get_sparse_A())
            rows.append(coo.row + count)
            cols.append(idx[coo.col])
            vals.append(coo.data)
            rhs.append(np.asarray(ev.upper_bound(), float))
            count += coo.shape[0]
        elif isinstance(ev, PositiveSemidefiniteConstraint):
            m = ev.matrix_rows()
            r, flat, w = _clarabel._psd_rows(m)
            blk = sp.coo_matrix((-w, (r, np.arange(len(r)))), shape=(m * (m + 1) // 2, len(r)))
            mat = sp.coo_matrix((blk.data, (blk.row, idx[flat][blk.col])), shape=(blk.shape[0], n)).tocsc()
            blocks.append((mat, np.zeros(blk.shape[0]), m))
        else:
            raise TypeError(f"not in a chain program: {type(ev).__name__}")
    zero = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(count, n))
    a = sp.vstack([zero.tocsc()] + [b for b, _, _ in blocks]).tocsc()
    return a, np.concatenate([np.concatenate(rhs)] + [z for _, z, _ in blocks]), [m for _, _, m in blocks]


def best_of(fn, prog, repeats):  # type: ignore[no-untyped-def]
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(prog)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    prog = chain_program()
    t_old, (a_old, b_old, dims) = best_of(per_cone, prog, args.repeats)
    t_new, (_, _, a_new, b_new, cones) = best_of(_clarabel._conic_data, prog, args.repeats)
    assert (a_old != a_new).nnz == 0 and np.array_equal(b_old, b_new), "the two translations differ"
    assert [repr(c) for c in cones[1:]] == [f"PyPSDTriangleConeT({m})" for m in dims], "the cones differ"
    print(f"forest3's chain program: {prog.num_vars()} variables, {a_new.shape[0]} rows, {len(cones) - 1} PSD cones")
    print(f"| translation | best of {args.repeats} [s] | x baseline |")
    print("|---|---|---|")
    print(f"| a matrix per cone (before 2026-12-17, the baseline) | {t_old:.2f} | 1.00 |")
    print(f"| uavcert._clarabel._conic_data | {t_new:.2f} | {t_new / t_old:.2f} |")


if __name__ == "__main__":
    main()
