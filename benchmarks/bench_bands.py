"""The psi' band per slab against the global band (issue 16, item 4).

For each forest, the tubes of the region pipeline (``uavcert.tubes.plan_frames`` on the
first passing piece of X0, slabs of 2 m or ``--slab-length``, the preset's margins or
``--margin``) get a local psi' model of degree 3 and of degree 5 (``fit_slab``, 3,000 fit
and 3,000 held-out samples outside the obstacles grown by 1.5 m); the band is the largest held-out error. Printed
per forest: the bands of every slab (degree 3; y of the slab's bottom), their median and
largest, the same for degree 5, and the global trusted fit's band (``fit_closed_loop``
with the trusted FitOptions: one rational model on the whole domain, outside the 1.5 m
collar). The last column is the time of the per-slab fits over the global fit's time in
the same process.

With ``--pieces``: for forest3 only, the largest band of the tubes of smaller pieces of
X0 (the corner piece, X0 cut into NX parts in x and NPSI in psi), with cubic and quintic
models: whether smaller tubes bring the band down.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_bands.py [--only forest3 4:7] [--pieces]
        [--slab-length 1] [--margin 0.3 0.1]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import add_margin, margin, scenario  # noqa: E402

from uavcert.cells import CellOptions  # noqa: E402
from uavcert.fit import fit_closed_loop  # noqa: E402
from uavcert.options import VerifyOptions  # noqa: E402
from uavcert.region import passing_pieces  # noqa: E402
from uavcert.scenario import load_scenario  # noqa: E402
from uavcert.tubes import fit_slab, plan_frames  # noqa: E402


def smaller_pieces(opts: CellOptions) -> None:
    """The bands of the corner piece of forest3's X0 cut NX x NPSI, degrees 3 and 5 (``--pieces``)."""
    sc = load_scenario("forest3")
    ini = sc.initial_set
    print("| piece of X0 (forest3) | largest r_x [m] / r_psi [rad] of its tubes | model degree "
          "| largest band [rad/s] |")
    print("|---|---|---|---|")
    for nx, npsi, degree in ((1, 1, 3), (4, 1, 3), (4, 4, 3), (8, 4, 3), (4, 4, 5)):
        lo, hi = ini.lower.copy(), ini.upper.copy()
        hi[0] = lo[0] + (hi[0] - lo[0]) / nx
        hi[2] = lo[2] + (hi[2] - lo[2]) / npsi
        rng = np.random.default_rng(0)
        frames = plan_frames(sc, (lo, hi), opts.slab_length, opts.margin, opts.runs, rng)
        bands = [fit_slab(sc, f, degree, opts.samples, opts.collar, rng, True).band for f in frames]
        rx, rp = max(f.matrix[0, 0] for f in frames), max(f.matrix[2, 2] for f in frames)
        print(f"| 1/{nx} in x, 1/{npsi} in psi | {rx:.2f} / {rp:.2f} | {degree} | {max(bands):.2f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["forest3", "3:2", "4:7", "5:4"])
    ap.add_argument("--pieces", action="store_true", help="the bands of smaller pieces of forest3's X0")
    ap.add_argument("--slab-length", type=float, default=None, help="slab length [m] (default the preset's, 2 m)")
    add_margin(ap)
    args = ap.parse_args()
    opts = CellOptions.trusted(**({"slab_length": args.slab_length} if args.slab_length else {}),
                               **margin(args))
    if args.pieces:
        smaller_pieces(opts)
        return
    print("| forest | bands per slab, degree 3 [rad/s] (y of the slab's bottom) | median / largest, degree 3 "
          "| median / largest, degree 5 | global band [rad/s] | per-slab fits / global fit (time) |")
    print("|---|---|---|---|---|---|")
    for name in args.only:
        sc = scenario(name)
        t0 = time.perf_counter()
        model, _ = fit_closed_loop(sc, VerifyOptions.trusted().fit, collar=opts.collar)
        t_global = time.perf_counter() - t0
        pieces, _ = passing_pieces(sc, opts)
        if not pieces:
            print(f"| {sc.name} | no piece | - | - | {model.info['psi_rate_band']:.2f} | - |")
            continue
        rng = np.random.default_rng(0)
        frames = plan_frames(sc, pieces[0].box, opts.slab_length, opts.margin, opts.runs, rng)
        t0 = time.perf_counter()
        b3 = [fit_slab(sc, f, 3, opts.samples, opts.collar, rng, True).band for f in frames]
        b5 = [fit_slab(sc, f, 5, opts.samples, opts.collar, rng, True).band for f in frames]
        t_local = time.perf_counter() - t0
        per = " ".join(f"{b:.2f}@{f.center[1] - f.matrix[1, 1]:.0f}" for b, f in zip(b3, frames, strict=True))
        print(f"| {sc.name} | {per} | {np.median(b3):.2f} / {max(b3):.2f} | {np.median(b5):.2f} / {max(b5):.2f} "
              f"| {model.info['psi_rate_band']:.2f} | {t_local / t_global:.2f} |", flush=True)


if __name__ == "__main__":
    main()
