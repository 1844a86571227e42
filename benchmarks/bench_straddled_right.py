"""Can forest3-straddled's other side be chained? Its pure cells and their tubes' headings (issue 16, item 6).

Obstacle 0 of ``forest3-straddled`` is passed on the right from a thin wedge of X0 only.
This prints:

1. the share of 3,000 uniform runs from X0 that pass obstacle 0 on the right, and their
   bounding box;
2. the cells of a 16 x 8 x 8 grid of X0 (x, y, psi) inside that box's x and psi range
   whose runs (12 uniform ones and the 8 corners) all pass obstacle 0 on the right and
   every other obstacle on one side: their count and share of X0;
3. for the largest box of such cells (one x column, psi row and a run of y rows from X0's
   bottom), the tube headings per slab length, for two frame shapes: today's frame (psi
   affine in y, :func:`uavcert.tubes.plan_frames`) and a frame whose psi is also affine in
   u, the tube's cross coordinate (the runs' psi at one y correlates with x). Each: the
   slabs, how many leave the guarded [-1.5, 1.5] rad, the widest heading range, and the
   largest psi residual r_psi (margin included; the runs' psi not explained by the frame);
   and the headings the runs from that box reach themselves.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_straddled_right.py
"""

from __future__ import annotations

import os
from collections import Counter

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from uavcert.cells import CellOptions  # noqa: E402
from uavcert.obstruction import split_sides  # noqa: E402
from uavcert.scenario import Scenario, load_scenario  # noqa: E402
from uavcert.tubes import HEADING_LIMIT, _propagate, heading_range, piece_corners, plan_frames, slab_states  # noqa: E402

GRID = np.array([16, 8, 8])


def pure_right_cells(sc: Scenario, lo0: np.ndarray, hi0: np.ndarray, rng: np.random.Generator) -> list[tuple]:
    """Grid cells (i, j, k) of X0 within the x and psi range [lo0, hi0] whose runs pass obstacle 0 on the right."""
    ini = sc.initial_set
    w = (ini.upper - ini.lower) / GRID
    cells = []
    for i in range(int((lo0[0] - ini.lower[0]) // w[0]), GRID[0]):
        for j in range(GRID[1]):
            for k in range(int(np.ceil((hi0[2] - ini.lower[2]) / w[2]))):
                lo = ini.lower + np.array([i, j, k]) * w
                s = np.concatenate([rng.uniform(lo, lo + w, size=(12, 3)), piece_corners((lo, lo + w))])
                r = split_sides(sc, s)
                cols = [set(r.side[:, m].tolist()) - {0} for m in range(r.side.shape[1])]
                if r.crash is None and all(len(c) <= 1 for c in cols) and cols[0] == {1}:
                    cells.append((i, j, k))
    return cells


def largest_box(sc: Scenario, cells: list[tuple]) -> tuple[np.ndarray, np.ndarray]:
    """One x column and psi row of pure cells with the longest run of y rows from X0's bottom, as a box."""
    ini = sc.initial_set
    w = (ini.upper - ini.lower) / GRID
    have = set(cells)
    best = max({(i, k) for i, _, k in cells}, key=lambda ik: next(j for j in range(GRID[1] + 1)
                                                               if (ik[0], j, ik[1]) not in have))
    rows = next(j for j in range(GRID[1] + 1) if (best[0], j, best[1]) not in have)
    lo = ini.lower + np.array([best[0], 0, best[1]]) * w
    return lo, lo + w * np.array([1, max(rows, 1), 1])


def psi_on_u_ranges(sc: Scenario, box: tuple, length: float, opts: CellOptions) -> list[tuple[float, float, float]]:
    """Per slab: the heading range and r_psi of a frame with psi = c + s_psi t + g u + r_psi v (least squares),
    fitted to the states of :func:`uavcert.tubes.slab_states` (those of ``plan_frames``)."""
    out = []
    for a, b, st in slab_states(sc, box, length, opts.runs, np.random.default_rng([opts.seed, 11])):
        t = (st[:, 1] - (a + b) / 2) / ((b - a) / 2)
        design = np.column_stack([np.ones_like(t), t])
        ex = st[:, 0] - design @ np.linalg.lstsq(design, st[:, 0], rcond=None)[0]
        u = ex / (np.max(np.abs(ex)) + opts.margin[0])
        d3 = np.column_stack([design, u])
        cp = np.linalg.lstsq(d3, st[:, 2], rcond=None)[0]
        rp = float(np.max(np.abs(st[:, 2] - d3 @ cp))) + opts.margin[1]
        half = abs(cp[1]) + abs(cp[2]) + rp
        out.append((float(cp[0] - half), float(cp[0] + half), rp))
    return out


def main() -> None:
    sc = load_scenario("forest3-straddled")
    ini = sc.initial_set
    opts = CellOptions.paper()
    rng = np.random.default_rng(0)
    starts = rng.uniform(ini.lower, ini.upper, size=(3000, 3))
    side = split_sides(sc, starts).side
    right = side[:, 0] == 1
    lo0, hi0 = starts[right].min(axis=0), starts[right].max(axis=0)
    classes = Counter("".join("L-R"[v + 1] for v in row) for row in side[right])
    print(f"runs passing obstacle 0 on the right: {right.mean():.3f} of 3000 ({dict(classes)}); "
          f"their box x [{lo0[0]:.2f}, {hi0[0]:.2f}] m, y [{lo0[1]:.2f}, {hi0[1]:.2f}] m, "
          f"psi [{lo0[2]:.3f}, {hi0[2]:.3f}] rad")
    cells = pure_right_cells(sc, lo0, hi0, rng)
    print(f"pure cells of the 16 x 8 x 8 grid there: {len(cells)} ({len(cells) / GRID.prod():.4f} of X0)")
    if not cells:
        return
    box = largest_box(sc, cells)
    print(f"largest box: x [{box[0][0]:.3f}, {box[1][0]:.3f}] m, y [{box[0][1]:.2f}, {box[1][1]:.2f}] m, "
          f"psi [{box[0][2]:.4f}, {box[1][2]:.4f}] rad ({np.prod(box[1] - box[0]) / ini.volume:.4f} of X0)")
    seen, _ = _propagate(sc, np.random.default_rng(1).uniform(box[0], box[1], size=(300, 3)), sc.domain.y[1])
    print(f"the runs' own headings from it: [{seen[:, 2].min():.2f}, {seen[:, 2].max():.2f}] rad")
    print("| slab length [m] | frame | slabs | leaving +-1.5 rad | widest heading range [rad] | largest r_psi [rad] |")
    print("|---|---|---|---|---|---|")
    for length in (2.0, 1.0, 0.5):
        frames = plan_frames(sc, box, length, opts.margin, opts.runs, np.random.default_rng([opts.seed, 11]))
        today = [(*heading_range(f), float(f.matrix[2, 2])) for f in frames]
        for name, rows in (("psi affine in y (today)", today), ("psi affine in y and u", psi_on_u_ranges(
                sc, box, length, opts))):
            out = sum(lo < -HEADING_LIMIT or hi > HEADING_LIMIT for lo, hi, _ in rows)
            lo, hi, _ = max(rows, key=lambda r: r[1] - r[0])
            print(f"| {length:g} | {name} | {len(rows)} | {out} | [{lo:.2f}, {hi:.2f}] | "
                  f"{max(r[2] for r in rows):.2f} |", flush=True)


if __name__ == "__main__":
    main()
