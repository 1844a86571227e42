"""The tubes of each shape on a forest's first piece: their widths and headings (issue 16, tube shapes).

For the first piece of each forest (the pieces of fitted tubes, as in ``bench_chain_prefix.py``;
the draws of ``region.certify_piece``), the tubes of every shape of
``uavcert.tubes.TUBE_SHAPES`` from the same true-loop runs (``plan_tubes``): the slabs, the
first slab whose heading range leaves the guarded [-1.5, 1.5] rad (``-``: none), the range
of r_x [m] and r_psi [rad] over the slabs, the widths at ``--slab`` (default the last slab),
and the heading range over all slabs [rad]. No SOS program is solved (about a second per
forest).

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_tube_shapes.py [--only 6:8 5:3 forest3]
        [--slab K] [--margin 0.6 0.2]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import FITTED, add_margin, first_piece, margin, scenario  # noqa: E402

from uavcert.cells import CellOptions  # noqa: E402
from uavcert.tubes import HEADING_LIMIT, TUBE_SHAPES, heading_range, plan_tubes  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["6:8", "5:3", "forest3"])
    ap.add_argument("--slab", type=int, default=None, help="the slab whose widths are printed (default: the last)")
    add_margin(ap)
    args = ap.parse_args()
    opts = CellOptions.preset("paper", tubes=FITTED, **margin(args))
    print("| forest | tubes | slabs | first slab beyond the guard | r_x [m] | r_psi [rad] | r_x / r_psi at slab "
          "| heading range [rad] |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.only:
        sc = scenario(name)
        piece = first_piece(sc, opts)
        if piece is None:
            print(f"| {sc.name} | no piece |" + " - |" * 6)
            continue
        shapes = plan_tubes(sc, piece.box, opts.slab_length, opts.margin, opts.runs,
                            np.random.default_rng([opts.seed, 11]), TUBE_SHAPES)
        for shape, frames in shapes.items():
            rx = [f.A[0][0] for f in frames]
            rp = [f.A[2][2] for f in frames]
            heads = [heading_range(f) for f in frames]
            beyond = next((str(k) for k, h in enumerate(heads) if h[0] < -HEADING_LIMIT or h[1] > HEADING_LIMIT), "-")
            k = len(frames) - 1 if args.slab is None else min(args.slab, len(frames) - 1)
            print(f"| {sc.name} | {shape} | {len(frames)} | {beyond} | {min(rx):.2f} to {max(rx):.2f} | "
                  f"{min(rp):.3f} to {max(rp):.3f} | {k}: {rx[k]:.2f} / {rp[k]:.3f} | "
                  f"[{min(h[0] for h in heads):.2f}, {max(h[1] for h in heads):.2f}] |", flush=True)


if __name__ == "__main__":
    main()
