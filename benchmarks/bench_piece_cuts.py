"""Does cutting an infeasible piece help? Chains of its cells in x and psi (issue 16).

For the first piece of a forest (``passing_pieces`` and ``split_unposed`` with the paper
preset, the pieces ``verify_region`` solves), the piece is cut into NX x NPSI equal cells
in (x, psi), and each cell's chain is planned, solved and proved as ``verify_region``
would (``region.certify_piece``, 2 worker processes): its slabs, its answer and its time,
then the time of all the cells against the uncut piece's chain solved first in the same
run.

``--tubes``: the tube shapes tried in turn (``CellOptions.tubes``; default ``fitted``, the shape of
the first table in docs/results.md).

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_piece_cuts.py [--only 6:8] [--cuts 2 1 2 2]
        [--tubes joined faces fitted]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import FITTED, first_piece, scenario  # noqa: E402

from uavcert.campaign import process_imap  # noqa: E402
from uavcert.cells import CellOptions, Piece  # noqa: E402
from uavcert.region import certify_piece  # noqa: E402
from uavcert.tubes import TUBE_SHAPES  # noqa: E402


def cut(p: Piece, nx: int, npsi: int) -> list[Piece]:
    """``p`` cut into ``nx`` x ``npsi`` equal cells in (x, psi), y kept."""
    xs, ps = np.linspace(p.lower[0], p.upper[0], nx + 1), np.linspace(p.lower[2], p.upper[2], npsi + 1)
    return [dataclasses.replace(p, lower=(float(a), p.lower[1], float(c)), upper=(float(b), p.upper[1], float(d)),
                                runs=p.runs // (nx * npsi))
            for a, b in zip(xs[:-1], xs[1:], strict=True) for c, d in zip(ps[:-1], ps[1:], strict=True)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["6:8"], help="forests: built-in names or K:SEED")
    ap.add_argument("--cuts", nargs="+", type=int, default=[2, 1, 2, 2], help="pairs NX NPSI")
    ap.add_argument("--tubes", nargs="+", default=list(FITTED), choices=TUBE_SHAPES, help="tube shapes, in turn")
    args = ap.parse_args()
    opts = CellOptions.paper(tubes=tuple(args.tubes))
    run = process_imap(2)
    print("| forest | cells (x x psi) | cell x [m] | cell psi [rad] | slabs | answer | time [s] |")
    print("|---|---|---|---|---|---|---|")
    for name in args.only:
        sc = scenario(name)
        piece = first_piece(sc, opts)
        if piece is None:
            print(f"| {sc.name} | - | - | - | - | no piece | - |", flush=True)
            continue
        t0 = time.perf_counter()
        whole = certify_piece((sc, piece, opts))
        base = time.perf_counter() - t0
        print(f"| {sc.name} | 1 x 1 | [{piece.lower[0]:.2f}, {piece.upper[0]:.2f}] | "
              f"[{piece.lower[2]:.3f}, {piece.upper[2]:.3f}] | {len(whole.slabs)} | {whole.why()[:70]} | {base:.0f} |",
              flush=True)
        for nx, npsi in zip(args.cuts[::2], args.cuts[1::2], strict=True):
            cells = cut(piece, nx, npsi)
            t0 = time.perf_counter()
            for c, r in zip(cells, run(certify_piece, [(sc, c, opts) for c in cells]), strict=True):
                print(f"| {sc.name} | {nx} x {npsi} | [{c.lower[0]:.2f}, {c.upper[0]:.2f}] | "
                      f"[{c.lower[2]:.3f}, {c.upper[2]:.3f}] | {len(r.slabs)} | {r.why()[:70]} | {r.seconds:.0f} |",
                      flush=True)
            print(f"| {sc.name} | {nx} x {npsi} | all {len(cells)} cells | | | | "
                  f"{time.perf_counter() - t0:.0f} ({(time.perf_counter() - t0) / base:.1f} x the uncut chain) |",
                  flush=True)


if __name__ == "__main__":
    main()
