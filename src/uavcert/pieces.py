"""The pieces of X0: passing classes, and the halves and cells of pieces whose tubes cannot be posed.

The first stage of the region pipeline (:func:`uavcert.region.verify_region`):

- :func:`passing_pieces`: X0 (or a seed box beside it) is cut into strips in x (and, where
  they keep too little, a grid in x and psi); true-loop runs from each cell say on which
  side they pass every obstacle; neighbouring cells of one class form a piece, and a cell
  whose runs disagree is left out (the margin around a split line).
- :func:`split_unposed`: a piece whose tubes would leave the guarded heading range is
  halved in x; the parts still not posed are cut into 2 x 2 cells in x and psi
  (:func:`quarters`, also used by :func:`uavcert.region.cut_failed`).
- :func:`side_pieces`: the boxes left out are cut into octants (halves in x, y and psi)
  in search of the passing classes no piece has (the other side of a straddled obstacle,
  where that side is a thin wedge of X0); pure octants of such a class become pieces.
- :func:`join_classes`: touching pieces of one class become one *joined* piece (a union
  of boxes, one chain), where the union's tubes of the first shape can be posed.

Boxes are ``(lower, upper)`` in (x [m], y [m], psi [rad]).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from uavcert.cells import CellOptions, Mapper, Piece, first_overlap, in_process
from uavcert.obstruction import split_sides
from uavcert.scenario import Scenario
from uavcert.tubes import chain_faults, piece_corners, plan_tubes

__all__ = ["Box", "passing_pieces", "split_unposed", "side_pieces", "join_classes", "touching", "quarters", "octants",
           "STRIPS_ENOUGH", "MIXED_CUTS"]


def _sides(side: NDArray[np.int8]) -> list[set[int]]:
    """Per obstacle, the sides (-1 left, +1 right) on which some run passes it (misses ignored)."""
    return [set(int(v) for v in side[:, k] if v) for k in range(side.shape[1])]


def _key(sides: list[set[int]]) -> str:
    return "".join("L" if s == {-1} else "R" if s == {1} else "-" if not s else "?" for s in sides)


def _agree(a: list[set[int]], b: list[set[int]]) -> bool:
    """Whether no obstacle is passed on both sides by the runs of ``a`` and ``b`` together."""
    return all(len(x | y) <= 1 for x, y in zip(a, b, strict=True))


Box = tuple[tuple[float, ...], tuple[float, ...]]

STRIPS_ENOUGH = 0.9
"""Strips in x whose pieces hold this fraction of X0 are the partition; below it the psi grid is tried
too, and the strips still win when they hold this fraction of what the grid's pieces hold."""


RUN_BATCHES = 2
"""The grid cells' true-loop runs go to the mapper in this many jobs (cells in order). A
simulation's time is mostly per integration step, not per run (about 0.2 s for 10 runs, 1.5 s
for 1,000 on random-k3-s1), so a few large batches beat a job per cell. Each run is simulated
on its own steps, so a cell's answer is that of its own runs, up to the last bits of the
BLAS products, which depend on a state's place in the batch (as for any chunking of runs)."""

RUN_BATCH_MOST = 2048
"""At most this many runs in one simulation of :func:`_batched_sides` (a larger group alone):
the runs' trajectories are recorded (tens of kB a run), so memory stays bounded whatever
``CellOptions.runs`` and the grid."""


def _batched_sides(scenario: Scenario, groups: Sequence[NDArray[np.float64]]) -> list[
        tuple[NDArray[np.int8] | None, NDArray[np.bool_] | None]]:
    """Per group of starts: its runs' sides ``(n, K)`` and whether each collided (None: not recorded).

    Consecutive groups are simulated together (:func:`~uavcert.obstruction.split_sides`),
    at most :data:`RUN_BATCH_MOST` runs at a time, a larger group alone.
    """
    out: list[tuple[NDArray[np.int8] | None, NDArray[np.bool_] | None]] = []
    i = 0
    while i < len(groups):
        j, n = i + 1, len(groups[i])
        while j < len(groups) and n + len(groups[j]) <= RUN_BATCH_MOST:
            n, j = n + len(groups[j]), j + 1
        res = split_sides(scenario, np.concatenate(groups[i:j]))
        at = 0
        for g in groups[i:j]:
            part = slice(at, at + len(g))
            at += len(g)
            out.append((None if res.side is None else res.side[part],
                        None if res.collided is None else res.collided[part]))
        i = j
    return out


def _pure_sides(side: NDArray[np.int8] | None, collided: NDArray[np.bool_] | None) -> list[set[int]] | None:
    """The sides per obstacle of a group's runs (:func:`_batched_sides`); None where they are not pure.

    Not pure: a run collided, some obstacle is passed on both sides, or nothing was recorded.
    """
    if side is None or collided is None or np.any(collided):
        return None
    sides = _sides(side)
    return sides if all(len(x) <= 1 for x in sides) else None


def _cells_sides(job: tuple[Scenario, list[NDArray[np.float64]]]) -> list[list[set[int]] | None]:
    """The sides per obstacle of each cell's runs (a picklable ``(scenario, [starts, ...])``); None: mixed or a crash.

    The cells' runs are simulated in batches (:func:`_batched_sides`).
    """
    scenario, cells = job
    return [_pure_sides(side, collided) for side, collided in _batched_sides(scenario, cells)]


def _classify(scenario: Scenario, opts: CellOptions, box: Box,
              run: Mapper | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                  list[list[list[set[int]] | None]], int]:
    """The grid of ``box`` (``strips`` in x, ``psi_strips`` in psi) and each cell's sides (None: mixed).

    The starts are drawn here, cell after cell; their runs go through ``run`` (None: here), in
    :data:`RUN_BATCHES` batches of cells.
    """
    blo, bhi = np.asarray(box[0], dtype=float), np.asarray(box[1], dtype=float)
    rng = np.random.default_rng([opts.seed, 7])
    xe = np.linspace(blo[0], bhi[0], opts.strips + 1)
    pe = np.linspace(blo[2], bhi[2], opts.psi_strips + 1)
    per = max(opts.runs // (opts.strips * opts.psi_strips), opts.min_runs)
    cells: list[NDArray[np.float64]] = []
    for j in range(opts.psi_strips):
        for i in range(opts.strips):
            lo, hi = blo.copy(), bhi.copy()
            lo[0], hi[0], lo[2], hi[2] = xe[i], xe[i + 1], pe[j], pe[j + 1]
            cells.append(np.concatenate([rng.uniform(lo, hi, size=(per, 3)), piece_corners((lo, hi))]))
    batches = [list(b) for b in np.array_split(np.arange(len(cells)), min(RUN_BATCHES, len(cells)))]
    found = [f for part in (run or in_process)(_cells_sides, [(scenario, [cells[i] for i in b]) for b in batches])
             for f in part]
    grid = [found[j * opts.strips:(j + 1) * opts.strips] for j in range(opts.psi_strips)]
    return xe, pe, grid, per


def passing_pieces(scenario: Scenario, opts: CellOptions, box: Box | None = None,
                   run: Mapper | None = None) -> tuple[tuple[Piece, ...], tuple[Box, ...]]:
    """X0's pieces by passing class, and the boxes of X0 left out (mixed cells).

    ``box``: classify this box (lower, upper) instead of X0 (a seed of the domain).
    ``run``: how the cells' true-loop runs are mapped (None: here; the answer is the same).

    Strips in x come first; where their pieces hold less than :data:`STRIPS_ENOUGH` of X0
    (a split line that runs across x and psi, as on ``forest3-straddled``, mixes every
    strip), the grid of ``opts.psi_strips`` rows in psi is tried too, and the strips are
    kept when their pieces hold at least that fraction of what the grid's pieces hold
    (fewer chains to solve).
    """
    ini = scenario.initial_set
    whole: Box = box if box is not None else (tuple(ini.lower), tuple(ini.upper))
    strips = _grid_pieces(scenario, dataclasses.replace(opts, psi_strips=1), whole, run=run)
    held = sum(p.volume for p in strips[0])
    if opts.psi_strips == 1 or held >= STRIPS_ENOUGH * float(np.prod(np.subtract(whole[1], whole[0]))):
        return strips
    grid = _grid_pieces(scenario, opts, whole, run=run)
    return strips if held >= STRIPS_ENOUGH * sum(p.volume for p in grid[0]) else grid


def _grid_pieces(scenario: Scenario, opts: CellOptions, box: Box,
                 run: Mapper | None = None) -> tuple[tuple[Piece, ...], tuple[Box, ...]]:
    """The pieces of one grid partition (see :func:`passing_pieces`).

    The box (X0 or a seed) is cut into a grid of ``opts.strips`` (x) by ``opts.psi_strips`` (psi) cells, each
    with ``max(opts.runs // cells, opts.min_runs)`` uniform true-loop runs (seed
    ``opts.seed``) and runs from its 8 corners (the tubes are fitted to runs from the
    piece's corners too). A cell is kept when no run collides and no obstacle is passed on both
    sides by its runs (a run that misses an obstacle, e.g. because it left the domain
    first, agrees with either side). Kept cells join into boxes: first along x within a
    psi row while they agree, then such runs of equal x extent across neighbouring rows.
    At most ``opts.max_pieces`` pieces are kept, the largest first. A piece's ``side``
    names, per obstacle, L, R or - (missed).
    """
    ylo, yhi = float(box[0][1]), float(box[1][1])
    xe, pe, grid, per = _classify(scenario, opts, box, run)
    runs_: list[tuple[int, int, int, list[set[int]]]] = []  # (row, i0, i1, sides)
    dropped: list[Box] = []
    for j, row in enumerate(grid):
        i = 0
        while i < len(row):
            cur, k = row[i], i
            while cur is not None and k + 1 < len(row):
                nxt = row[k + 1]
                if nxt is None or not _agree(cur, nxt):
                    break
                cur = [x | y for x, y in zip(cur, nxt, strict=True)]
                k += 1
            if cur is None:
                dropped.append(((float(xe[i]), ylo, float(pe[j])), (float(xe[i + 1]), yhi, float(pe[j + 1]))))
            else:
                runs_.append((j, i, k + 1, cur))
            i = k + 1
    boxes: list[tuple[int, int, int, int, list[set[int]]]] = []  # (row0, row1, i0, i1, sides)
    for j, i0, i1, sides in runs_:
        for b, (r0, r1, a0, a1, bs) in enumerate(boxes):
            if r1 == j and (a0, a1) == (i0, i1) and _agree(bs, sides):
                boxes[b] = (r0, j + 1, a0, a1, [x | y for x, y in zip(bs, sides, strict=True)])
                break
        else:
            boxes.append((j, j + 1, i0, i1, sides))
    pieces = [Piece((float(xe[a0]), ylo, float(pe[r0])), (float(xe[a1]), yhi, float(pe[r1])),
                    _key(sides), per * (a1 - a0) * (r1 - r0)) for r0, r1, a0, a1, sides in boxes]
    pieces.sort(key=lambda p: -p.volume)
    for p in pieces[opts.max_pieces:]:
        dropped.append((p.lower, p.upper))
    return tuple(pieces[:opts.max_pieces]), tuple(dropped)


def _halves(piece: Piece) -> tuple[Piece, Piece]:
    """The two halves of ``piece`` in x (the same class; each half's runs are a subset of the piece's)."""
    mid = (piece.lower[0] + piece.upper[0]) / 2
    left = Piece(piece.lower, (mid,) + piece.upper[1:], piece.side, piece.runs // 2)
    right = Piece((mid,) + piece.lower[1:], piece.upper, piece.side, piece.runs - piece.runs // 2)
    return left, right


def quarters(piece: Piece) -> tuple[Piece, ...]:
    """``piece`` cut into 2 x 2 cells (halves in x [m] and in psi [rad]), y kept; each of the piece's class."""
    (x0, y0, p0), (x1, y1, p1) = piece.lower, piece.upper
    xm, pm = (x0 + x1) / 2, (p0 + p1) / 2
    runs = [piece.runs // 4 + (k < piece.runs % 4) for k in range(4)]
    return tuple(Piece((a, y0, c), (b, y1, d), piece.side, runs[2 * i + j])
                 for i, (a, b) in enumerate(((x0, xm), (xm, x1))) for j, (c, d) in enumerate(((p0, pm), (pm, p1))))


def _posed(scenario: Scenario, piece: Piece, opts: CellOptions) -> bool:
    """Whether the piece's tubes of some shape of ``opts.tubes`` pass :func:`uavcert.tubes.chain_faults`.

    The draws are those of :func:`certify_piece` (every shape is shaped by the same runs).
    """
    return _tube_width(scenario, piece, opts) is not None


def _tube_width(scenario: Scenario, piece: Piece, opts: CellOptions) -> float | None:
    """The narrowest, over the shapes whose tubes can be posed (:func:`_posed`), of their widest r_x [m]; None: none.

    About half a second (the piece's true-loop runs, as :func:`certify_piece` draws them).
    """
    first, *more = piece.boxes
    tubes = plan_tubes(scenario, first, opts.slab_length, opts.margin, opts.runs,
                       np.random.default_rng([opts.seed, 11]), opts.tubes, more=more)
    widths = [max(float(f.A[0][0]) for f in frames) for frames in tubes.values()
              if frames and not chain_faults(scenario, frames, first, more=more)]
    return min(widths) if widths else None


def _width_job(job: tuple[Scenario, Piece, CellOptions]) -> float | None:
    """:func:`_tube_width` of one picklable ``(scenario, piece, options)``."""
    return _tube_width(*job)


def _posed_job(job: tuple[Scenario, Piece, CellOptions]) -> bool:
    """:func:`_posed` of one picklable ``(scenario, piece, options)``."""
    return _posed(*job)


def split_unposed(scenario: Scenario, pieces: Sequence[Piece], opts: CellOptions,
                  run: Mapper | None = None) -> tuple[tuple[Piece, ...], tuple[Box, ...]]:
    """Halve in x every piece whose tubes cannot be posed, up to ``opts.split_depth`` times; then cut what is left.

    A flight that turns hard from one side of a piece makes the whole piece's tube leave
    the guarded heading range, while the other side's runs may stay well inside it. The
    halves that can be posed replace the piece. The parts still not posed are cut into
    their 2 x 2 cells in x and psi (:func:`_quarters`), up to ``opts.cut_depth`` times, and
    the cells that can be posed join them; the others are left out (returned as boxes).
    Where no half can be posed the piece stays as it is (its chain then says why, and
    :func:`cut_failed` cuts it). At most ``opts.max_pieces`` pieces are kept, the largest
    first. ``run``: how the posedness checks (about a second each) are mapped, a level of
    halves or cells at a time (None: here).
    """
    mapper = run or in_process
    memo: dict[tuple[tuple[float, ...], tuple[float, ...]], bool] = {}

    def check(ps: Sequence[Piece]) -> None:
        """Whether each piece of ``ps`` not checked yet can be posed, all in one map."""
        todo = list({(p.lower, p.upper): p for p in ps if (p.lower, p.upper) not in memo}.values())
        if not todo:
            return
        for p, ok in zip(todo, mapper(_posed_job, [(scenario, p, opts) for p in todo]), strict=True):
            memo[(p.lower, p.upper)] = bool(ok)

    def posed(p: Piece) -> bool:
        return memo[(p.lower, p.upper)]

    if opts.split_depth:
        check(pieces)
    out: list[Piece] = []
    dropped: list[Box] = []
    for piece in pieces:
        level, kept = [piece], []
        for _ in range(opts.split_depth or 0):
            check(level)
            kept += [p for p in level if posed(p)]
            level = [h for p in level if not posed(p) for h in _halves(p)]
            if not level:
                break
        if opts.split_depth:
            check(level)
        kept += [p for p in level if opts.split_depth and posed(p)]
        if not kept:
            out.append(piece)
            continue
        level = [p for p in level if p not in kept]
        for _ in range(opts.cut_depth or 0):
            cells = [q for p in level for q in quarters(p)]
            check(cells)
            kept += [q for q in cells if posed(q)]
            level = [q for q in cells if not posed(q)]
        out += kept
        dropped += [(p.lower, p.upper) for p in level]
    out.sort(key=lambda p: -p.volume)
    dropped += [(p.lower, p.upper) for p in out[opts.max_pieces:]]
    return tuple(out[:opts.max_pieces]), tuple(dropped)


MIXED_CUTS = 2
"""How many times :func:`side_pieces` cuts a box left out into its octants, at most."""


def octants(box: Box) -> tuple[Box, ...]:
    """``box`` cut into its 8 octants (halves in x [m], y [m] and psi [rad])."""
    lo, hi = np.asarray(box[0], dtype=float), np.asarray(box[1], dtype=float)
    mid = (lo + hi) / 2
    out = []
    for bits in np.ndindex(2, 2, 2):
        b = np.array(bits, dtype=bool)
        out.append((tuple(float(v) for v in np.where(b, mid, lo)), tuple(float(v) for v in np.where(b, hi, mid))))
    return tuple(out)


def _unkey(key: str) -> list[set[int]]:
    """The sides per obstacle of a class key (:func:`_key`): L {-1}, R {+1}, - (missed) {}."""
    return [{-1} if c == "L" else {1} if c == "R" else set() for c in key]


def _octant_keys(job: tuple[Scenario, Box, int, tuple[int, ...]]) -> list[tuple[str | None, list[str]]]:
    """Per octant of the box (a picklable job ``(scenario, box, runs, seed)``): its class key and its runs' keys.

    The class key is None where the octant is mixed, a run collides, or no side was
    recorded; the runs are ``runs`` uniform ones, then the 8 corners.
    """
    scenario, box, runs, seed = job
    rng = np.random.default_rng(list(seed))
    parts = [np.concatenate([rng.uniform(lo, hi, size=(runs, 3)), piece_corners((np.array(lo), np.array(hi)))])
             for lo, hi in octants(box)]
    out: list[tuple[str | None, list[str]]] = []
    for side, collided in _batched_sides(scenario, parts):  # together: the time is per step, not per run
        if side is None or collided is None:
            out.append((None, []))
            continue
        sides = _pure_sides(side, collided)
        run_keys = [_key(_sides(side[i:i + 1])) for i in range(len(side))]
        out.append((None if sides is None else _key(sides), run_keys))
    return out


@dataclasses.dataclass
class _Node:
    """A box of :func:`side_pieces`' search, with its class, the cut that made it and its octants.

    ``key`` None: mixed, or a box left out; ``depth`` 0: a box left out; ``chosen``: it
    became a piece.
    """

    box: Box
    key: str | None = None
    depth: int = 0
    children: list[_Node] = dataclasses.field(default_factory=list)
    chosen: bool = False

    def rest(self) -> list[Box]:
        """The boxes of this node's box not chosen: itself when nothing below it is chosen."""
        if self.chosen:
            return []
        if not self.any_chosen():
            return [self.box]
        return [b for c in self.children for b in c.rest()]

    def any_chosen(self) -> bool:
        return self.chosen or any(c.any_chosen() for c in self.children)


def side_pieces(scenario: Scenario, left_out: Sequence[Box], pieces: Sequence[Piece], opts: CellOptions,
                run: Mapper | None = None, most: int | None = None) -> tuple[tuple[Piece, ...], tuple[Box, ...]]:
    """Pieces of the passing classes that no piece has, cut from the boxes left out; and what stays left out.

    On a straddled forest the other side of an obstacle can be a thin wedge of X0 whose
    grid cells (cut in x and psi only) are all mixed: on ``forest3-straddled`` 3 % of X0
    passes obstacle 0 on the right, and only cells that also cut y are pure. Each box left
    out is cut into its octants (:func:`octants`), each with ``opts.min_runs`` uniform
    true-loop runs and its 8 corners (seed ``opts.seed``). A class is *new* when it
    disagrees with every piece's class on some obstacle (it passes that obstacle on a side
    no piece does). A pure octant of a new class is a candidate; a mixed octant with a run
    of a new class is cut again, up to :data:`MIXED_CUTS` times. With no pieces at all,
    every class is new. Per new class, up to ``opts.side_cells`` candidates whose tubes
    can be posed (the check of :func:`split_unposed`) become pieces: the first cut's
    before the second's, and within a cut those with the narrowest tubes
    (:func:`_tube_width`, about half a second each); ``most``: at most this many pieces in
    all (None: no limit). ``run``: how the octants' runs and the tube widths are mapped
    (None: here).

    Returns the new pieces and the boxes still left out (a box with a piece cut from it is
    replaced by its other octants, so pieces and boxes still partition what was left out).
    """
    if not opts.side_cells or not left_out:
        return (), tuple(left_out)
    have = [_unkey(p.side) for p in pieces]

    def new(key: str) -> bool:
        return all(not _agree(_unkey(key), h) for h in have)

    mapper = run or in_process
    roots = [_Node(b) for b in left_out]
    level, cands = roots, []
    for depth in range(MIXED_CUTS):
        jobs = [(scenario, n.box, opts.min_runs, (opts.seed, 19, depth, i)) for i, n in enumerate(level)]
        nxt = []
        for node, found in zip(level, mapper(_octant_keys, jobs), strict=True):
            node.children = [_Node(b, key, depth + 1) for b, (key, _) in zip(octants(node.box), found, strict=True)]
            for child, (key, run_keys) in zip(node.children, found, strict=True):
                if key is not None and new(key):
                    cands.append(child)
                elif key is None and any(new(k) for k in run_keys):
                    nxt.append(child)
        level = nxt
    out: list[Piece] = []
    for key in sorted({str(c.key) for c in cands}):
        room = opts.side_cells if most is None else min(opts.side_cells, most - len(out))
        if room <= 0:  # the file is full: no tube to plan
            break
        ranked: list[tuple[int, float, int, _Node, Piece]] = []
        mine = [(c, Piece(c.box[0], c.box[1], key, opts.min_runs)) for c in cands if c.key == key]
        widths = mapper(_width_job, [(scenario, piece, opts) for _, piece in mine])
        for (c, piece), width in zip(mine, widths, strict=True):
            if width is not None:  # by cut, not by volume: octants of one cut differ in volume by rounding
                ranked.append((c.depth, width, len(ranked), c, piece))
        for *_, c, piece in sorted(ranked)[:room]:
            c.chosen = True
            out.append(piece)
    return tuple(out), tuple(b for r in roots for b in r.rest())


def touching(a: Box, b: Box) -> bool:
    """Whether the closed boxes ``a`` and ``b`` meet in more than an edge: they overlap or share part of a face.

    (Their intersection has a positive extent in at least two of x, y and psi.)
    """
    extent = [min(a[1][j], b[1][j]) - max(a[0][j], b[0][j]) for j in range(3)]
    return min(extent) >= 0 and sum(e > 0 for e in extent) >= 2


def _groups(pieces: Sequence[Piece]) -> list[list[int]]:
    """The indices of ``pieces`` by class and touching (connected components), each group in the input's order."""
    parent = list(range(len(pieces)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, a in enumerate(pieces):
        for j in range(i + 1, len(pieces)):
            b = pieces[j]
            if a.side == b.side and not a.parts and not b.parts and touching((a.lower, a.upper), (b.lower, b.upper)):
                parent[root(j)] = root(i)
    out: dict[int, list[int]] = {}
    for i in range(len(pieces)):
        out.setdefault(root(i), []).append(i)
    return list(out.values())


def joined(group: Sequence[Piece]) -> Piece:
    """One piece of the union of ``group``'s disjoint boxes of one class: their bounding box, the largest part first.

    (Parts of equal volume in the order of their lower corners, so the piece is the same whatever ``group``'s order.)
    """
    members = sorted(group, key=lambda p: (-p.volume, p.lower, p.upper))
    pair = first_overlap([(p.lower, p.upper) for p in members])
    if pair is not None:
        a = members[pair[0]]
        raise ValueError(f"pieces overlap at {a.lower}, {a.upper}: a joined piece's boxes must be disjoint")
    lo = tuple(float(min(p.lower[j] for p in members)) for j in range(3))
    hi = tuple(float(max(p.upper[j] for p in members)) for j in range(3))
    return Piece(lo, hi, members[0].side, sum(p.runs for p in members), tuple((p.lower, p.upper) for p in members))


def join_classes(scenario: Scenario, pieces: Sequence[Piece], opts: CellOptions,
                 run: Mapper | None = None) -> tuple[Piece, ...]:
    """Pieces of one passing class that touch, joined into one piece each where the union's tubes can be posed.

    The grid of :func:`passing_pieces` makes a class that fills a staircase of X0's cells
    into several boxes, and each box cost a chain of its own (random-k3-s1: five LLL
    pieces, 84-90 s each). A joined piece is their union: one chain whose tubes hold the
    runs of every box and whose slab 0 barrier is at most 0 on each box
    (:class:`~uavcert.cells.Piece` ``parts``). A group whose union cannot be posed with
    the first tube shape of ``opts.tubes`` (:func:`_posed`, about a second each, mapped
    through ``run``; None: here) keeps its boxes: on random-k5-s3 a union posed with fitted
    tubes only was infeasible, and its 87 s were lost before its boxes were chained. A
    joined piece is chained with that shape alone, and where its chain is not proved its
    boxes are chained one by one after it (:func:`uavcert.region.cut_failed`), with every shape.
    Returns the pieces in their order, each joined piece in place of the first of its boxes
    (so nothing moves where nothing is joined).
    """
    groups = [g for g in _groups(pieces) if len(g) > 1]
    cands = [joined([pieces[i] for i in g]) for g in groups]
    first = dataclasses.replace(opts, tubes=opts.tubes[:1])
    ok = list((run or in_process)(_posed_job, [(scenario, c, first) for c in cands])) if cands else []
    at = {g[0]: c for g, c, posed in zip(groups, cands, ok, strict=True) if posed}
    gone = {i for g, posed in zip(groups, ok, strict=True) if posed for i in g[1:]}
    return tuple(at.get(i, p) for i, p in enumerate(pieces) if i not in gone)
