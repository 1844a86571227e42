"""Would cutting X0's mixed boxes in x, y and psi find pure cells? The sampled count, before any chain (issue 16).

``passing_pieces`` leaves out every grid cell of X0 whose true-loop runs pass some obstacle
on both sides (a "mixed" box: the margin around a split line). Its grid cuts x and psi
only, but a split line can run across y too (forest3-straddled's right side of obstacle 0
is pure only in cells that also cut y). For each forest (paper preset) this prints:

- the share of X0 in the pieces ``verify_region`` chains (after ``split_unposed``), in
  mixed boxes, and in the other boxes left out (pieces over ``max_pieces``, parts whose
  tubes cannot be posed);
- for the mixed boxes cut into their 2 x 2 x 2 octants (halves in x, y and psi), once and
  twice (the octants of mixed octants): the share of X0 in octants whose runs are pure
  (``opts.min_runs`` uniform runs and the 8 corners, the classification of
  ``passing_pieces``), in those whose tubes can also be posed (``pieces._posed``, the
  check of ``split_unposed``), the classes found among them, and the classes not among
  the pieces already chained (a new side of some obstacle);
- the time of the counts against the time of ``passing_pieces`` itself, measured in the
  same run.

A pure, posable octant is only a candidate: its chain would still have to be solved and
proved (1-3 min each). ``--chain``: then every posable candidate of a new class is chained
(``region.certify_piece``, 2 worker processes) and printed with the widest r_x [m] and
r_psi [rad] of its tubes per shape that can be posed, and its answer.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_mixed_cuts.py [--only forest3-straddled 3:1]
        [--depth 2] [--chain]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import scenario  # noqa: E402

from uavcert.campaign import process_imap  # noqa: E402
from uavcert.cells import CellOptions, Piece  # noqa: E402
from uavcert.obstruction import split_sides  # noqa: E402
from uavcert.pieces import _agree, _key, _posed, _sides, _unkey, octants, passing_pieces, split_unposed  # noqa: E402
from uavcert.region import certify_piece  # noqa: E402
from uavcert.scenario import Scenario  # noqa: E402
from uavcert.tubes import chain_faults, piece_corners, plan_tubes  # noqa: E402

FORESTS = ["forest3-straddled", "3:1", "3:2", "4:2", "4:5", "4:7", "5:3", "5:4", "6:4", "6:8", "6:9"]

Box = tuple[np.ndarray, np.ndarray]


def classify(sc: Scenario, box: Box, runs: int, rng: np.random.Generator) -> str | None:
    """The passing class of the box's runs (``passing_pieces``' key), or None when they are mixed or collide."""
    lo, hi = box
    res = split_sides(sc, np.concatenate([rng.uniform(lo, hi, size=(runs, 3)), piece_corners((lo, hi))]))
    sides = _sides(res.side) if res.side is not None else []
    if res.crash is not None or any(len(s) > 1 for s in sides):
        return None
    return _key(sides)


def widths(sc: Scenario, p: Piece, opts: CellOptions) -> str:
    """The widest r_x [m] / r_psi [rad] of the piece's tubes, per shape that can be posed."""
    tubes = plan_tubes(sc, p.box, opts.slab_length, opts.margin, opts.runs, np.random.default_rng([opts.seed, 11]),
                       opts.tubes)
    return ", ".join(f"{shape} {max(f.A[0][0] for f in fr):.2f} / {max(f.A[2][2] for f in fr):.3f}"
                     for shape, fr in tubes.items() if fr and not chain_faults(sc, fr, p.box)) or "-"


def row(name: str, opts: CellOptions, depth: int, chain: list[tuple[Scenario, Piece]]) -> str:
    sc = scenario(name)
    ini = sc.initial_set
    vol = ini.volume
    t0 = time.perf_counter()
    pieces, dropped = passing_pieces(sc, opts)
    base = time.perf_counter() - t0
    every, mixed_ = passing_pieces(sc, opts.updated(max_pieces=64))  # the same grid, no piece dropped by the cap
    mixed = [(np.asarray(a, float), np.asarray(b, float)) for a, b in mixed_]
    over = [(p.lower, p.upper) for p in every[opts.max_pieces:]]
    chained, more = split_unposed(sc, pieces, opts)
    share = lambda boxes: sum(float(np.prod(np.asarray(b) - np.asarray(a))) for a, b in boxes) / vol  # noqa: E731
    have = [_unkey(p.side) for p in chained]
    rng = np.random.default_rng([opts.seed, 17])
    t1 = time.perf_counter()
    level, cols = mixed, []
    for _ in range(depth):
        cells = [(np.asarray(a, float), np.asarray(b, float)) for box in level for a, b in octants(box)]
        keys = [classify(sc, c, opts.min_runs, rng) for c in cells]
        pure = [(c, k) for c, k in zip(cells, keys, strict=True) if k is not None]
        posed = [(c, k) for c, k in pure if _posed(sc, Piece(tuple(c[0]), tuple(c[1]), k, opts.min_runs), opts)]
        classes = sorted({k for _, k in posed})
        new = [k for k in classes if all(not _agree(_unkey(k), h) for h in have)]  # side_pieces' rule
        chain += [(sc, Piece(tuple(c[0]), tuple(c[1]), k, opts.min_runs)) for c, k in posed if k in new]
        cols.append(f"{share([c for c, _ in pure]):.3f} / {share([c for c, _ in posed]):.3f} "
                    f"({len(posed)} cells; {', '.join(classes) or '-'}; new: {', '.join(new) or '-'})")
        level = [c for c, k in zip(cells, keys, strict=True) if k is None]
    spent = time.perf_counter() - t1
    return (f"| {sc.name} | {sum(p.volume for p in chained) / vol:.3f} | {share(mixed):.3f} ({len(mixed)}) | "
            f"{share(over) + share(more):.3f} | " + " | ".join(cols) + f" | {base:.1f} | {spent / base:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=FORESTS, help="forests: built-in names or K:SEED")
    ap.add_argument("--depth", type=int, default=2, help="cuts of the mixed boxes (1 or 2)")
    ap.add_argument("--chain", action="store_true", help="chain every posable candidate of a new class")
    args = ap.parse_args()
    opts = CellOptions.paper()
    cuts = [f"cut {d + 1}: pure / posable share of X0" for d in range(args.depth)]
    print("| forest | pieces chained | mixed boxes (count) | other boxes left out | " + " | ".join(cuts)
          + " | passing_pieces [s] | cuts / passing_pieces |")
    print("|---" * (6 + args.depth) + "|")
    chain: list[tuple[Scenario, Piece]] = []
    for name in args.only:
        print(row(name, opts, args.depth, chain), flush=True)
    if not args.chain or not chain:
        return
    print("\n| forest | class | cell x [m] | y [m] | psi [rad] | tubes that can be posed: widest r_x [m] / r_psi "
          "[rad] | answer | time [s] |")
    print("|---" * 8 + "|")
    for (sc, p), ch in zip(chain, process_imap(2)(certify_piece, [(sc, p, opts) for sc, p in chain]), strict=True):
        print(f"| {sc.name} | {p.side} | [{p.lower[0]:.4f}, {p.upper[0]:.4f}] | [{p.lower[1]:.2f}, {p.upper[1]:.2f}] | "
              f"[{p.lower[2]:.4f}, {p.upper[2]:.4f}] | {widths(sc, p, opts)} | "
              f"{'; '.join(e[:60] for e in ch.earlier) + '; ' if ch.earlier else ''}"
              f"{ch.tubes} tubes: {'certified' if ch.certified else ch.why()[:60]} | {ch.seconds:.0f} |",
              flush=True)


if __name__ == "__main__":
    main()
