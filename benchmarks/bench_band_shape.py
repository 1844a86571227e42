"""What the psi' error of a slab model looks like, and how far degree and slab length bring it down (issue 16).

The trusted chain's band per slab is the largest held-out error of the slab's psi' model.
This prints, for the first passing piece of each forest (the tubes and models of
``region.plan_piece``, trusted preset), two tables.

Per slab whose band is at least 0.5 rad/s: the quantiles of the model's |error| on 6,000
fresh samples of the tube (outside the obstacles grown by the collar), and the largest
*jump* of the true field there, ``|psi'(s + h) - psi'(s)|``, for steps h of 1 cm in x or
1e-4 rad in psi, and again for steps ten times smaller (1 mm, 1e-5 rad). A jump that stays
when the step shrinks tenfold is a discontinuity (a ray passing an obstacle's
silhouette): no continuous model, of any degree, can have an error below half of it on
both sides. "share with a jump": the fraction of samples with a jump above 0.05 rad/s at
the smaller steps.

Then per forest, the largest band over the slabs and the median error of the worst slab
for models of degree 3, 5 and 7 on slabs of 2 m and 1 m (the frames of ``plan_frames``
with certify_piece's seed, but the fits drawn with a seed of their own, so the degree-3,
2 m bands differ a little from those of the first table; 3,000 fit and 3,000 held-out
samples per slab), with the time of the fits over the degree-3, 2 m fits in the same
process.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_band_shape.py [--only forest3 3:2]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import FITTED, first_piece, scenario  # noqa: E402

from uavcert.cells import CellOptions  # noqa: E402
from uavcert.region import plan_piece  # noqa: E402
from uavcert.scenario import Scenario  # noqa: E402
from uavcert.simulate import closed_loop_field  # noqa: E402
from uavcert.tubes import Slab, fit_slab, plan_frames, tube_samples  # noqa: E402

STEPS = ((0, 1e-2), (2, 1e-4))
"""(state index, step): 1 cm in x, 1e-4 rad in psi (and, divided by ``shrink``, smaller ones)."""


def largest_jump(sc: Scenario, s: np.ndarray, shrink: float = 1.0) -> np.ndarray:
    """Per state [m, m, rad], the largest change of the true psi' [rad/s] over the :data:`STEPS` / ``shrink``."""
    f0 = closed_loop_field(sc, s)[:, 2]
    out = np.zeros(len(s))
    for j, h in STEPS:
        d = np.zeros(3)
        d[j] = h / shrink
        out = np.maximum(out, np.abs(closed_loop_field(sc, s + d)[:, 2] - f0))
    return out


def shape_rows(sc: Scenario, slabs: tuple[Slab, ...], collar: float) -> None:
    """One row per slab with a band of at least 0.5 rad/s: error quantiles and the largest jump."""
    rng = np.random.default_rng(5)
    for k, sl in enumerate(slabs):
        if sl.band < 0.5:
            continue
        w, s = tube_samples(sc, sl.frame, 6000, rng, collar)
        err = np.abs(closed_loop_field(sc, s)[:, 2] - sl.model.evaluate(w))
        q = np.quantile(err, [0.5, 0.9, 0.99, 1.0])
        coarse, fine = largest_jump(sc, s), largest_jump(sc, s, 10.0)
        print(f"| {sc.name} | {k} | {sl.band:.2f} | " + " | ".join(f"{v:.2f}" for v in q) +
              f" | {coarse.max():.2f} | {fine.max():.2f} | {np.mean(fine > 0.05):.3f} |", flush=True)


def degree_rows(sc: Scenario, box: tuple[np.ndarray, np.ndarray], opts: CellOptions) -> None:
    """The largest band and the worst slab's median error for model degrees 3, 5, 7 and slabs of 2 and 1 m."""
    base = float("nan")
    for length in (2.0, 1.0):
        frames = plan_frames(sc, box, length, opts.margin, opts.runs, np.random.default_rng([opts.seed, 11]))
        for degree in (3, 5, 7):
            rng = np.random.default_rng(3)
            t0 = time.perf_counter()
            slabs = [fit_slab(sc, f, degree, opts.samples, opts.collar, rng, True) for f in frames]
            sec = time.perf_counter() - t0
            base = sec if np.isnan(base) else base
            med = 0.0
            for sl in slabs:
                w, s = tube_samples(sc, sl.frame, opts.samples, rng, opts.collar)
                med = max(med, float(np.median(np.abs(closed_loop_field(sc, s)[:, 2] - sl.model.evaluate(w)))))
            print(f"| {sc.name} | {length:g} | {len(frames)} | {degree} | {max(s.band for s in slabs):.2f} | "
                  f"{med:.3f} | {sec / base:.2f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["forest3", "3:2"])
    args = ap.parse_args()
    opts = CellOptions.trusted(tubes=FITTED)
    posed = {}
    for name in args.only:
        sc = scenario(name)
        piece = first_piece(sc, opts)
        posed[name] = (sc, piece.box) if piece is not None else None
    print("| forest | slab | band [rad/s] | median error | 90 % | 99 % | largest | largest jump, 1 cm / 1e-4 rad "
          "[rad/s] | largest jump, 1 mm / 1e-5 rad | share with a jump > 0.05 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for got in posed.values():
        if got is not None:
            _, slabs = plan_piece(got[0], got[1], opts)
            shape_rows(got[0], slabs, opts.collar)
    print()
    print("| forest | slab length [m] | slabs | model degree | largest band [rad/s] | worst slab's median error | "
          "time / degree 3, 2 m |")
    print("|---|---|---|---|---|---|---|")
    for got in posed.values():
        if got is not None:
            degree_rows(got[0], got[1], opts)


if __name__ == "__main__":
    main()
