"""The region pipeline: passing classes of X0, one slab chain per class, coverage and the true loop.

:func:`verify_region` is readable in one screen:

1. :func:`passing_pieces`: X0 is cut into strips in x (and, where they keep too little, a
   grid in x and psi); true-loop runs from each strip say on which side they pass every
   obstacle; neighbouring strips of one class form a piece, and a strip whose runs
   disagree is left out (the margin around a split line).
   :func:`split_unposed` halves a piece whose tubes would leave the guarded heading range.
2. :func:`certify_piece` per piece (in parallel through ``mapper``): tubes from the
   piece's true-loop runs, a psi' model (and band) per slab, the joint SOS program of all
   slabs (:func:`uavcert.chain.solve_chain`) and its exact proof
   (:func:`uavcert.chainproof.prove_chain`).
3. The answer: coverage of X0 by the proved chains' cells (uniform samples, Wilson
   interval), the truly safe fraction of X0, the certified fraction of the domain, and
   true-loop runs from certified states (collisions and collar breaks counted).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.cells import CellOptions, ChainResult, Piece, RegionVerification, region_mask
from uavcert.chain import solve_chain
from uavcert.chainproof import prove_chain
from uavcert.obstruction import split_sides
from uavcert.scenario import Scenario
from uavcert.simulate import Outcome, SimulateOptions, simulate, wilson_interval
from uavcert.tubes import Frame, Slab, chain_faults, fit_slab, piece_corners, plan_frames, slab_problem, slab_sets

__all__ = ["passing_pieces", "split_unposed", "plan_piece", "certify_piece", "verify_region", "sample_cells"]

FloatArray = NDArray[np.float64]
Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], Iterable[Any]]
"""``map``-like: the results in the jobs' order, as a list or yielded one by one (then each chain is
reported as it is done)."""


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


def _classify(scenario: Scenario, opts: CellOptions) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                              list[list[list[set[int]] | None]], int]:
    """The grid of X0 (``strips`` in x, ``psi_strips`` in psi) and each cell's sides (None: mixed)."""
    ini = scenario.initial_set
    rng = np.random.default_rng([opts.seed, 7])
    xe = np.linspace(ini.x[0], ini.x[1], opts.strips + 1)
    pe = np.linspace(ini.psi[0], ini.psi[1], opts.psi_strips + 1)
    per = max(opts.runs // (opts.strips * opts.psi_strips), opts.min_runs)
    grid: list[list[list[set[int]] | None]] = []
    for j in range(opts.psi_strips):
        row: list[list[set[int]] | None] = []
        for i in range(opts.strips):
            lo, hi = ini.lower.copy(), ini.upper.copy()
            lo[0], hi[0], lo[2], hi[2] = xe[i], xe[i + 1], pe[j], pe[j + 1]
            starts = np.concatenate([rng.uniform(lo, hi, size=(per, 3)), piece_corners((lo, hi))])
            res = split_sides(scenario, starts)
            sides = _sides(res.side) if res.side is not None else []
            ok = res.crash is None and all(len(x) <= 1 for x in sides)
            row.append(sides if ok else None)
        grid.append(row)
    return xe, pe, grid, per


def passing_pieces(scenario: Scenario, opts: CellOptions) -> tuple[tuple[Piece, ...], tuple[Box, ...]]:
    """X0's pieces by passing class, and the boxes of X0 left out (mixed cells).

    Strips in x come first; where their pieces hold less than :data:`STRIPS_ENOUGH` of X0
    (a split line that runs across x and psi, as on ``forest3-straddled``, mixes every
    strip), the grid of ``opts.psi_strips`` rows in psi is tried too, and the strips are
    kept when their pieces hold at least that fraction of what the grid's pieces hold
    (fewer chains to solve).
    """
    strips = _grid_pieces(scenario, dataclasses.replace(opts, psi_strips=1))
    held = sum(p.volume for p in strips[0])
    if opts.psi_strips == 1 or held >= STRIPS_ENOUGH * scenario.initial_set.volume:
        return strips
    grid = _grid_pieces(scenario, opts)
    return strips if held >= STRIPS_ENOUGH * sum(p.volume for p in grid[0]) else grid


def _grid_pieces(scenario: Scenario, opts: CellOptions) -> tuple[tuple[Piece, ...], tuple[Box, ...]]:
    """The pieces of one grid partition (see :func:`passing_pieces`).

    X0 is cut into a grid of ``opts.strips`` (x) by ``opts.psi_strips`` (psi) cells, each
    with ``max(opts.runs // cells, opts.min_runs)`` uniform true-loop runs (seed
    ``opts.seed``) and runs from its 8 corners (the tubes are fitted to runs from the
    piece's corners too). A cell is kept when no run collides and no obstacle is passed on both
    sides by its runs (a run that misses an obstacle, e.g. because it left the domain
    first, agrees with either side). Kept cells join into boxes: first along x within a
    psi row while they agree, then such runs of equal x extent across neighbouring rows.
    At most ``opts.max_pieces`` pieces are kept, the largest first. A piece's ``side``
    names, per obstacle, L, R or - (missed).
    """
    ini = scenario.initial_set
    xe, pe, grid, per = _classify(scenario, opts)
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
                dropped.append(((float(xe[i]), float(ini.y[0]), float(pe[j])),
                                (float(xe[i + 1]), float(ini.y[1]), float(pe[j + 1]))))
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
    pieces = [Piece((float(xe[a0]), float(ini.y[0]), float(pe[r0])), (float(xe[a1]), float(ini.y[1]), float(pe[r1])),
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


def _posed(scenario: Scenario, piece: Piece, opts: CellOptions) -> bool:
    """Whether the piece's tubes (the draws of :func:`certify_piece`) pass :func:`uavcert.tubes.chain_faults`."""
    frames = plan_frames(scenario, piece.box, opts.slab_length, opts.margin, opts.runs,
                         np.random.default_rng([opts.seed, 11]))
    return bool(frames) and not chain_faults(scenario, frames, piece.box)


def split_unposed(scenario: Scenario, pieces: Sequence[Piece], opts: CellOptions) -> tuple[tuple[Piece, ...],
                                                                                        tuple[Box, ...]]:
    """Halve in x every piece whose tubes cannot be posed, up to ``opts.split_depth`` times.

    A flight that turns hard from one side of a piece makes the whole piece's tube leave
    the guarded heading range, while the other side's runs may stay well inside it. The
    halves that can be posed replace the piece and the others are left out (returned as
    boxes); where no part can be posed the piece stays as it is (its chain then says
    why). At most ``opts.max_pieces`` pieces are kept, the largest first.
    """
    memo: dict[tuple[tuple[float, ...], tuple[float, ...]], bool] = {}

    def posed(p: Piece) -> bool:
        if (p.lower, p.upper) not in memo:
            memo[(p.lower, p.upper)] = _posed(scenario, p, opts)
        return memo[(p.lower, p.upper)]

    out: list[Piece] = []
    dropped: list[Box] = []
    for piece in pieces:
        level, kept = [piece], []
        for _ in range(opts.split_depth or 0):
            kept += [p for p in level if posed(p)]
            level = [h for p in level if not posed(p) for h in _halves(p)]
            if not level:
                break
        kept += [p for p in level if opts.split_depth and posed(p)]
        if not kept:
            out.append(piece)
            continue
        out += kept
        dropped += [(p.lower, p.upper) for p in level if p not in kept]
    out.sort(key=lambda p: -p.volume)
    dropped += [(p.lower, p.upper) for p in out[opts.max_pieces:]]
    return tuple(out[:opts.max_pieces]), tuple(dropped)


def plan_piece(scenario: Scenario, box: tuple[FloatArray, FloatArray],
               opts: CellOptions) -> tuple[tuple[Frame, ...], tuple[Slab, ...]]:
    """The tubes of a piece ``box`` of X0 and each slab's psi' model (with its band for the trusted method).

    The draws (seed ``opts.seed``) are those of :func:`certify_piece`, so a benchmark that
    calls this sees the chain that ``verify_region`` solves.
    """
    rng = np.random.default_rng([opts.seed, 11])
    frames = plan_frames(scenario, box, opts.slab_length, opts.margin, opts.runs, rng)
    slabs = tuple(fit_slab(scenario, f, opts.model_degree, opts.samples, opts.collar, rng, opts.method == "trusted")
                  for f in frames)
    return frames, slabs


def certify_piece(job: tuple[Scenario, Piece, CellOptions]) -> ChainResult:
    """Tubes, local models, the joint program and its exact proof for one piece (a picklable job)."""
    scenario, piece, opts = job
    t0 = time.perf_counter()
    box = piece.box
    frames, slabs = plan_piece(scenario, box, opts)
    if not frames:
        return ChainResult(piece, (), "no tube: every run left the domain at once", seconds=time.perf_counter() - t0)
    faults = chain_faults(scenario, frames, box)
    if faults:
        return ChainResult(piece, slabs, "not posed: " + "; ".join(faults), seconds=time.perf_counter() - t0)
    sets = [slab_sets(scenario, frames, k, box, opts.collar) for k in range(len(frames))]
    try:
        problems = [slab_problem(scenario, slabs[k], sets[k], opts.degree, opts.trig_degrees, opts.gram_margin)
                    for k in range(len(frames))]
    except ValueError as exc:
        return ChainResult(piece, slabs, f"not posed: {exc}", seconds=time.perf_counter() - t0)
    sol = solve_chain(problems, sets)
    if not sol.found:
        return ChainResult(piece, slabs, sol.status, solver=sol.solver, seconds=time.perf_counter() - t0,
                           solve_seconds=sol.seconds)
    proof = prove_chain(problems, sets, sol.barriers, sol.certificates)
    return ChainResult(piece, slabs, sol.status, sol.barriers, sol.certificates, proof.ok, proof.reasons,
                       proof.grams, sol.solver, time.perf_counter() - t0, sol.seconds, proof.seconds)


def sample_cells(scenario: Scenario, chains: Sequence[ChainResult], n: int, rng: np.random.Generator) -> FloatArray:
    """Up to ``n`` states drawn uniformly from the cells of the certified chains (each tube alike)."""
    pool = []
    for ch in chains:
        if not ch.certified:
            continue
        for slab in ch.slabs:
            s = slab.frame.to_s(rng.uniform(-1, 1, size=(max(n // max(len(ch.slabs), 1), 50) * 4, 3)))
            pool.append(s[ch.mask(scenario, s)])
    if not pool:
        return np.zeros((0, 3))
    allp = np.concatenate(pool)
    return allp[rng.permutation(len(allp))[:n]]


def _true_loop(job: tuple[Scenario, FloatArray, float]) -> tuple[int, int]:
    """True-loop runs from ``starts`` (a picklable job): how many, and how many collided or broke the collar."""
    scenario, starts, collar = job
    if not len(starts):
        return 0, 0
    res = simulate(scenario, starts, SimulateOptions(exit_through_heading=False, track_clearance=True))
    bad = (res.outcome == Outcome.COLLIDED) | (res.clearance is not None and res.clearance < collar)
    return len(starts), int(np.sum(bad))


TRUE_LOOP_CHUNKS = 2
"""The true-loop runs from certified states go to the mapper in this many chunks (the runs are
independent, so the counts are those of one batch)."""


def _solve_chains(scenario: Scenario, pieces: Sequence[Piece], opts: CellOptions, run: Mapper,
                  say: Callable[[str], None]) -> tuple[ChainResult, ...]:
    """:func:`certify_piece` for every piece through ``run``, saying each chain's answer as it comes."""
    chains: list[ChainResult] = []
    for ch in run(certify_piece, [(scenario, p, opts) for p in pieces]):
        chains.append(ch)
        answer = "proved" if ch.certified else ch.why()
        say(f"chain {len(chains)}/{len(pieces)} (class {ch.piece.side}, "
            f"{ch.piece.volume / scenario.initial_set.volume:.1%} of X0): {answer} ({ch.seconds:.0f} s)")
    return tuple(chains)


def verify_region(scenario: Scenario, options: CellOptions | None = None, *, mapper: Mapper | None = None,
                  progress: Callable[[str], None] | None = None) -> RegionVerification:
    """Certify the region of X0 that slab chains can prove safe; see the module docstring.

    Examples
    --------
    >>> from uavcert.cells import CellOptions
    >>> r = verify_region(load_scenario("forest3"), CellOptions.paper())  # doctest: +SKIP
    >>> r.status, round(r.coverage, 2)  # doctest: +SKIP
    ('verified', 1.0)
    """
    opts = options or CellOptions()
    if any(o.position_uncertainty > 0 for o in scenario.obstacles):
        raise ValueError(f"{scenario.name}: region certificates do not support obstacles with position_uncertainty "
                         "yet (the per-slab models and bands are fitted at the nominal positions); use uavcert "
                         "verify without --cells")
    say = progress or (lambda msg: None)
    run = mapper or (lambda fn, jobs: [fn(j) for j in jobs])
    t0 = time.perf_counter()
    pieces, dropped = passing_pieces(scenario, opts)
    pieces, more = split_unposed(scenario, pieces, opts)
    dropped += more
    say(f"{len(pieces)} piece{'' if len(pieces) == 1 else 's'} of X0 by passing class ({len(dropped)} "
        f"box{'' if len(dropped) == 1 else 'es'} of X0 left out); solving a chain per piece, one joint SOS program "
        "each (1.5-6 min per chain on one core)")
    chains = _solve_chains(scenario, pieces, opts, run, say)
    rng = np.random.default_rng([opts.seed, 13])
    x0 = scenario.initial_set.sample(rng, opts.coverage_samples)
    inside = region_mask(scenario, chains, x0)
    cov = float(np.mean(inside))
    n_safe = min(2000, len(x0))
    res = simulate(scenario, x0[:n_safe], SimulateOptions(exit_through_heading=False))
    safe = float(np.mean(res.outcome != Outcome.COLLIDED))
    dom = scenario.domain.sample(rng, 200_000)
    dom_frac = float(np.mean(region_mask(scenario, chains, dom)))
    say("true loop from the certified set")
    starts = sample_cells(scenario, chains, opts.true_loop, rng)
    chunks = [c for c in np.array_split(starts, TRUE_LOOP_CHUNKS) if len(c)]
    parts = list(run(_true_loop, [(scenario, c, opts.collar) for c in chunks]))
    runs, bad = sum(p[0] for p in parts), sum(p[1] for p in parts)
    covered = sum(c.piece.volume for c in chains if c.certified) / scenario.initial_set.volume
    reasons = []
    if bad and opts.method == "paper":
        reasons.append(f"{bad} true-loop runs from certified states collided or came closer than the collar: the "
                       "certificate is about the local models, which miss the true loop there")
    elif bad:
        reasons.append(f"{bad} true-loop runs from certified states collided or came closer than the collar: "
                       "the band assumption fails there")
    status = "verified" if covered >= 1.0 - 1e-12 else ("partial" if covered > 0 else "failed")
    if opts.method == "trusted" and bad:
        status = "failed"
    if status != "verified" and not any(c.certified for c in chains):
        reasons.append("no piece certified: " + "; ".join(sorted({c.why() for c in chains})) if chains
                       else "no piece of X0 has runs that all pass every obstacle on the same sides")
    return RegionVerification(scenario, opts, chains, dropped, status, cov, wilson_interval(int(inside.sum()), len(x0)),
                              len(x0), covered, safe, dom_frac, runs, bad, time.perf_counter() - t0, tuple(reasons))
