"""The region pipeline: passing classes of X0, one slab chain per class, coverage and the true loop.

:func:`verify_region` is readable in one screen:

1. :func:`~uavcert.pieces.passing_pieces` (module :mod:`uavcert.pieces`): X0 is cut into
   strips in x (and, where they keep too little, a grid in x and psi); true-loop runs from
   each strip say on which side they pass every obstacle; neighbouring strips of one class
   form a piece, and a strip whose runs disagree is left out (the margin around a split
   line). :func:`~uavcert.pieces.split_unposed` halves a piece whose tubes would leave the
   guarded heading range, and cuts what is still not posed into cells.
   :func:`~uavcert.pieces.side_pieces` (``CellOptions.side_cells``) cuts the boxes left
   out in x, y and psi and makes pieces of cells of the passing classes no piece has; it
   runs beside the chains of X0's pieces (one more job beside them), and its cells are
   chained after them.
2. :func:`~uavcert.chainpiece.certify_piece` per piece (in parallel through ``mapper``; a single piece's proof
   goes through it slab by slab): tubes from the piece's true-loop runs, a psi' model (and
   band) per slab, the joint SOS program of all slabs (:func:`uavcert.chain.solve_chain`)
   and its exact proof (:func:`uavcert.chainproof.prove_chain`); a chain not proved is
   tried again with the next tube shape of ``CellOptions.tubes``.
   With ``CellOptions.join``, touching pieces of one class are first joined into one
   (:func:`~uavcert.pieces.join_classes`: one chain for their union); :func:`cut_failed`
   chains the boxes of a joined piece not proved one by one, and with
   ``CellOptions.cut_depth`` cuts each box not proved into 2 x 2 cells in x and psi and
   chains them the same way (smaller cells, narrower tubes). Every chain is solved as soon
   as a worker is free (:func:`_chain_tree`: a failed chain's cuts start while the other
   chains of its round still run); the answer is that of the rounds.
   With ``CellOptions.domain_rounds``, :func:`grow_domain` then seeds boxes of X0's size
   beside it, round after round, and chains them the same way (the certified set grows
   into the domain; the coverage of X0 counts X0 only).
3. The answer: coverage of X0 by the proved chains' cells (uniform samples, Wilson
   interval), the truly safe fraction of X0, the certified fraction of the domain, and
   true-loop runs from certified states (collisions and collar breaks counted); the runs
   of both go through ``mapper`` in one map (:func:`_true_loops`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.cells import (
    GROWTH_MAX_SLABS,
    MAX_CHAINS,
    CellOptions,
    ChainResult,
    Mapper,
    Piece,
    RegionVerification,
    first_overlap,
    in_process,
    queue_of,
    region_mask,
    region_status,
)
from uavcert.chainpiece import NO_TUBE, certify_piece, plan_piece
from uavcert.pieces import Box, join_classes, passing_pieces, quarters, side_pieces, split_unposed
from uavcert.scenario import Scenario
from uavcert.simulate import Outcome, SimulateOptions, simulate, wilson_interval
from uavcert.tubes import slab_edges

__all__ = ["passing_pieces", "split_unposed", "side_pieces", "plan_piece", "certify_piece", "cut_failed", "seed_boxes",
           "grow_domain", "verify_region", "sample_cells", "NO_TUBE"]

FloatArray = NDArray[np.float64]


def _room(scenario: Scenario, chains: Iterable[ChainResult], opts: CellOptions) -> int:
    """How many more chains fit in the region file beside the proved ``chains``.

    At most :data:`~uavcert.cells.GROWTH_MAX_SLABS` proved slabs and
    :data:`~uavcert.cells.MAX_CHAINS` proved chains.
    """
    proved = [c for c in chains if c.certified]
    per_chain = max(len(slab_edges(scenario, opts.slab_length)) - 1, 1)
    return max(min((GROWTH_MAX_SLABS - sum(len(c.slabs) for c in proved)) // per_chain, MAX_CHAINS - len(proved)), 0)


SAMPLE_ROUNDS = 8
"""Rounds of draws :func:`sample_cells` makes at most before it returns fewer states than asked."""


def sample_cells(scenario: Scenario, chains: Sequence[ChainResult], n: int, rng: np.random.Generator) -> FloatArray:
    """``n`` states drawn uniformly from the cells of the certified chains (each tube alike).

    Each round draws 4 states per wanted state, spread over the tubes, and keeps those in
    the cells; rounds repeat until ``n`` are kept, so thin cells get as many runs as thick
    ones. Fewer than ``n`` come back only when :data:`SAMPLE_ROUNDS` rounds do not find
    them (no certified chain: none).
    """
    proved = [ch for ch in chains if ch.certified]
    if not proved:
        return np.zeros((0, 3))
    pool, have = [], 0
    for _ in range(SAMPLE_ROUNDS):
        for ch in proved:
            for slab in ch.slabs:
                s = slab.frame.to_s(rng.uniform(-1, 1, size=(max(n // max(len(ch.slabs), 1), 50) * 4, 3)))
                pool.append(s[ch.mask(scenario, s)])
                have += len(pool[-1])
        if have >= n:
            break
    allp = np.concatenate(pool)
    return allp[rng.permutation(len(allp))[:n]]


def _true_loop(job: tuple[Scenario, FloatArray, float | None]) -> tuple[int, int]:
    """True-loop runs from ``starts`` (a picklable job): how many, and how many collided or broke the collar.

    ``collar`` None: collisions only (the truly safe fraction of X0; no clearance tracked).
    """
    scenario, starts, collar = job
    if not len(starts):
        return 0, 0
    res = simulate(scenario, starts, SimulateOptions(exit_through_heading=False, track_clearance=collar is not None))
    bad = res.outcome == Outcome.COLLIDED
    if collar is not None and res.clearance is not None:
        bad = bad | (res.clearance < collar)
    return len(starts), int(np.sum(bad))


SAFE_RUNS = 2000
"""True-loop runs from X0's coverage samples that measure its truly safe fraction."""


TRUE_LOOP_CHUNKS = 2
"""The true-loop runs from certified states (and those from X0 for its truly safe fraction) go to
the mapper in this many chunks each (the runs are independent, so the counts are those of one
batch)."""


def _true_loops(scenario: Scenario, x0: FloatArray, starts: FloatArray, collar: float,
                run: Mapper) -> tuple[float, int, int]:
    """The truly safe fraction of the states ``x0`` and, from ``starts``, how many runs and how many bad ones.

    The safe fraction: the share [0, 1] of the runs from ``x0`` that do not collide (NaN
    without states). Bad: collided or closer than ``collar`` [m] to an obstacle. Both sets
    of runs go through ``run`` in one map, :data:`TRUE_LOOP_CHUNKS` chunks each.
    """
    x0_parts = [c for c in np.array_split(x0, TRUE_LOOP_CHUNKS) if len(c)]
    cert_parts = [c for c in np.array_split(starts, TRUE_LOOP_CHUNKS) if len(c)]
    jobs = [(scenario, c, None) for c in x0_parts] + [(scenario, c, collar) for c in cert_parts]
    counts = list(run(_true_loop, jobs))
    collided = sum(c[1] for c in counts[:len(x0_parts)])
    safe = (len(x0) - collided) / len(x0) if len(x0) else float("nan")
    rest = counts[len(x0_parts):]
    return safe, sum(c[0] for c in rest), sum(c[1] for c in rest)


def _solve_chains(scenario: Scenario, pieces: Sequence[Piece], opts: CellOptions, run: Mapper,
                  say: Callable[[str], None], kind: str = "chain") -> tuple[ChainResult, ...]:
    """:func:`certify_piece` for every piece through ``run``, saying each chain's answer as it comes.

    A single piece is solved here, and its proof's slabs go through ``run``: the solver
    uses one core, the proof can use them all. ``kind``: how the messages name a chain of X0.
    """
    jobs = [(scenario, p, opts) for p in pieces]
    one = len(jobs) == 1 and not isinstance(run, _Solved)
    return _report_chains(scenario, [certify_piece(jobs[0], run)] if one else run(certify_piece, jobs),
                          len(pieces), say, kind)


def _report_chains(scenario: Scenario, results: Iterable[ChainResult], n: int, say: Callable[[str], None],
                   kind: str = "chain", note: str = "", number: int = 1) -> tuple[ChainResult, ...]:
    """The chains of ``results`` (``n`` of them), each answer said as it comes (a chain of X0 named ``kind``).

    ``note``: added to each line; ``number``: the first chain's number.
    """
    ini = scenario.initial_set
    chains: list[ChainResult] = []
    for i, ch in enumerate(results):
        chains.append(ch)
        answer = "proved" if ch.certified else ch.why()
        p = ch.piece
        in_x0 = p.overlap(ini.lower, ini.upper)
        share = in_x0 / ini.volume
        what, where = ((kind, f"{share:.1%} of X0" if share >= 1e-3 else f"{share:.3%} of X0") if in_x0 > 0 else
                       ("seeded chain", f"x [{p.lower[0]:.2f}, {p.upper[0]:.2f}] m, "
                                        f"psi [{p.lower[2]:.3f}, {p.upper[2]:.3f}] rad"))
        boxes = f", {len(p.parts)} boxes joined" if p.parts else ""
        say(f"{what} {number + i}/{n} (class {p.side}, {where}{boxes}): {answer} ({ch.seconds:.0f} s){note}")
    return tuple(chains)


ChainJob = tuple[Scenario, Piece, CellOptions]
"""A piece's chain as a job (:func:`certify_piece`)."""

SideSearch = tuple[Scenario, tuple[Box, ...], tuple[Piece, ...], CellOptions, int]
"""The side-cell search as a job: the boxes left out, X0's pieces, the options and the most pieces it may add."""

SideAnswer = tuple[tuple[Piece, ...], tuple[Box, ...]]
"""What the side-cell search returns: its pieces, and the boxes still left out."""


def _chain_or_side(job: ChainJob | SideSearch) -> ChainResult | SideAnswer:
    """A job of the chains' queue (a picklable job): a piece's chain, or the side-cell search (here, on one core).

    The search's cells come joined among themselves (:func:`join_classes`, with ``opts.join``):
    their classes are new, so none joins one of X0's pieces.
    """
    if isinstance(job[1], Piece):
        return certify_piece(job)
    scenario, left_out, pieces, opts, most = job
    side, left = side_pieces(scenario, left_out, pieces, opts, in_process, most)
    if side and opts.join:
        side = tuple(join_classes(scenario, list(side), opts, in_process))
    return side, left


def _cuts(piece: Piece, depth: int, opts: CellOptions) -> list[tuple[Piece, int]]:
    """What is chained after ``piece``'s chain is not proved, with each one's cut depth (see :func:`cut_failed`).

    A joined piece: its boxes, at its depth (no cut); a box: its 2 x 2 cells in x and psi,
    one cut deeper, while ``depth < opts.cut_depth``; else nothing.
    """
    if piece.parts:
        return [(q, depth) for q in piece.split()]
    return [(q, depth + 1) for q in quarters(piece)] if depth < (opts.cut_depth or 0) else []


def _say_side(side: Sequence[Piece], left: Sequence[Box], say: Callable[[str], None]) -> None:
    """The progress line of the side-cell search's answer."""
    if side:
        keys = sorted({p.side for p in side})
        n = sum(len(p.parts) or 1 for p in side)  # joined cells count as their boxes
        say(f"{n} cell{'' if n == 1 else 's'} of class{'' if len(keys) == 1 else 'es'} "
            f"{', '.join(keys)} that no piece has, chained after X0's pieces; {len(left)} box"
            f"{'' if len(left) == 1 else 'es'} of those left out still left out")


class _Solved:
    """A :data:`~uavcert.cells.Mapper` of :func:`certify_piece` jobs that answers with the chains already solved.

    A job whose piece is not among ``results`` goes through ``run``, its answer said as it
    comes (counted in ``solved``).
    """

    def __init__(self, scenario: Scenario, results: dict[Piece, ChainResult], run: Mapper,
                 say: Callable[[str], None]) -> None:
        self.scenario, self.results, self.run, self.say, self.solved = scenario, results, run, say, 0

    def __call__(self, fn: Callable[[Any], Any], jobs: Sequence[ChainJob]) -> list[ChainResult]:
        missing = [j for j in jobs if j[1] not in self.results]
        if missing:
            self.solved += len(missing)
            self.say(f"{len(missing)} more chain{'' if len(missing) == 1 else 's'} of the cuts' next round, which "
                     "waited for the region file's room")
            got = _report_chains(self.scenario, self.run(fn, missing), len(missing), self.say, "waiting chain")
            self.results.update(zip((j[1] for j in missing), got, strict=True))
        return [self.results[j[1]] for j in jobs]


class _Ahead:
    """What :func:`_chain_tree` knows as the answers come: each piece's cut depth, kind and note; the counts."""

    def __init__(self, scenario: Scenario, opts: CellOptions, pieces: Sequence[Piece], kind: str) -> None:
        self.scenario, self.opts = scenario, opts
        self.depth = dict.fromkeys(pieces, 0)
        self.kind = dict.fromkeys(pieces, kind)
        self.results: dict[Piece, ChainResult] = {}
        self.answer: SideAnswer | None = None
        self.notes: dict[Piece, str] = {}
        self.total = dict.fromkeys((kind, "side chain", "box chain", "cut chain"), 0)
        self.total[kind] = len(pieces)
        self.done = dict.fromkeys(self.total, 0)
        self.round = dict.fromkeys(pieces, 0)  # the round of the rounds (cut_failed) each chain belongs to
        self.made: dict[int, int] = {}  # chains made ahead per round

    def _make(self, pieces: Sequence[Piece], depth: int, kind: str, round_: int) -> list[ChainJob]:
        self.depth.update(dict.fromkeys(pieces, depth))
        self.kind.update(dict.fromkeys(pieces, kind))
        self.round.update(dict.fromkeys(pieces, round_))
        self.total[kind] += len(pieces)
        self.made[round_] = self.made.get(round_, 0) + len(pieces)
        return [(self.scenario, p, self.opts) for p in pieces]

    def follow(self, job: ChainJob | SideSearch, result: Any) -> list[ChainJob]:
        """The jobs a job's answer makes: the search's cells, or the cuts of a chain not proved."""
        if not isinstance(job[1], Piece):  # the side-cell search: its cells are of the first round
            self.answer = result
            return self._make(result[0], 0, "side chain", 0)
        piece = job[1]
        self.results[piece] = result
        kids = [] if result.certified or result.status == NO_TUBE else _cuts(piece, self.depth[piece], self.opts)
        if not kids:
            return []
        later = self.round[piece] + 1
        if self.made.get(later, 0) + len(kids) > _room(self.scenario, self.results.values(), self.opts):
            self.notes[piece] = "; its cuts wait for their round (the region file may lack room)"
            return []
        depth = kids[0][1]
        self.notes[piece] = (f"; its {len(kids)} boxes chained one by one" if piece.parts else
                             f"; cut {depth}: its {len(kids)} cells (2 x 2 in x and psi) chained")
        return self._make([q for q, _ in kids], depth, "box chain" if piece.parts else "cut chain", later)

    def report(self, job: ChainJob | SideSearch, result: Any, say: Callable[[str], None]) -> None:
        """The progress line of one answer."""
        if not isinstance(job[1], Piece):
            _say_side(result[0], result[1], say)
            return
        kind = self.kind[job[1]]
        self.done[kind] += 1
        _report_chains(self.scenario, [result], self.total[kind], say, kind, self.notes.get(job[1], ""),
                       self.done[kind])


def _chain_tree(scenario: Scenario, pieces: Sequence[Piece], search: SideSearch | None, opts: CellOptions,
                run: Mapper, say: Callable[[str], None], kind: str = "chain") -> tuple[
                    dict[Piece, ChainResult], SideAnswer | None]:
    """The chains the answer needs, each started as soon as a worker is free (:func:`~uavcert.cells.queue_of`).

    The jobs: the side-cell search (``search``, if any) and the chains of ``pieces`` (named
    ``kind`` in the progress lines); once the search is done, its cells' chains; and once a
    chain is not proved, its cuts (:func:`_cuts`), without waiting for the other chains of
    its round. A round's cuts are made ahead only while they fit in the room the region file
    has beside the chains proved so far (:func:`_room`), as a round of :func:`cut_failed`
    holds no more, so at most a round's room per round is solved ahead in vain; the others
    wait for :func:`_chain_pieces`'s rounds. A single piece without a search is solved
    here, its proof's slabs through ``run``. Returns the chains by piece, and the search's
    answer (None without one).
    """
    ahead = _Ahead(scenario, opts, pieces, kind)
    jobs: list[Any] = [(scenario, p, opts) for p in pieces]
    if search is None and len(jobs) == 1:  # one chain: its proof's slabs over the workers
        first = certify_piece(jobs[0], run)
        jobs = ahead.follow(jobs[0], first)
        ahead.report((scenario, pieces[0], opts), first, say)
    elif search is not None:
        jobs.insert(0, search)
    answers = iter(queue_of(run)(_chain_or_side, jobs, ahead.follow))
    try:
        for job, result in answers:
            ahead.report(job, result, say)
    finally:  # a generator left early (Ctrl-C, a raise) stops its workers
        getattr(answers, "close", lambda: None)()
    return ahead.results, ahead.answer


def _chain_pieces(scenario: Scenario, pieces: Sequence[Piece], left_out: Sequence[Box], opts: CellOptions,
                  run: Mapper, say: Callable[[str], None]) -> tuple[tuple[ChainResult, ...], tuple[Box, ...]]:
    """The chains of X0's ``pieces``, then the side cells' (:func:`side_pieces`), then the cuts; what stays left out.

    The answer is that of chaining X0's pieces and the side cells in one map and then the
    cuts round by round (:func:`cut_failed`, whose limits of the region file decide which
    chains count); the chains are solved first by :func:`_chain_tree`, each as soon as a
    worker is free. The side-cell search needs none of the chains' answers, so it is one more
    job beside them, on one core; it adds no more pieces than fit in the region file beside
    ``pieces`` (one chain each, so joined pieces count once). Without side cells
    (``opts.side_cells``) or boxes left out, no search; without pieces of X0, the search's
    own jobs go through ``run`` first.
    """
    search: SideSearch | None = None
    side: tuple[Piece, ...] = ()
    left = tuple(left_out)
    if opts.side_cells and left_out:
        say(f"looking for passing classes no piece has in the {len(left_out)} boxes left out (cut in x, y and psi)"
            + (", beside the chains" if pieces else ""))
        most = _room(scenario, (), opts) - len(pieces)
        if pieces:
            search = (scenario, tuple(left_out), tuple(pieces), opts, most)
        else:  # nothing to chain beside it: the search's own jobs go through ``run``
            side, left = side_pieces(scenario, left_out, pieces, opts, run, most)
            if side and opts.join:
                side = tuple(join_classes(scenario, list(side), opts, run))
            _say_side(side, left, say)
    results, answer = _chain_tree(scenario, [*pieces, *side], search, opts, run, say,
                                  "chain" if pieces or not side else "side chain")
    if answer is not None:
        side, left = answer
    solved = _Solved(scenario, results, run, say)
    quiet: Callable[[str], None] = lambda msg: None  # noqa: E731 - said as the chains were solved
    chains = _solve_chains(scenario, [*pieces, *side], opts, solved, quiet)
    chains += cut_failed(scenario, chains, opts, solved, quiet)
    unused = len(results) - len(chains)  # ``results`` holds those solved late too
    if unused:
        say(f"{unused} chain{' was' if unused == 1 else 's were'} solved ahead for cuts the region file has no room "
            "for: not counted")
    return chains, left


def cut_failed(scenario: Scenario, chains: Sequence[ChainResult], opts: CellOptions, run: Mapper,
               say: Callable[[str], None]) -> tuple[ChainResult, ...]:
    """Chains of the boxes of every joined piece not proved, and of the 2 x 2 cells of every other piece not proved.

    A joined piece's boxes are chained one by one (as without joining; that is no cut). A
    box whose chain is not proved is cut into its 2 x 2 cells in x and psi, and cells not
    proved are cut again, up to ``opts.cut_depth`` times (None or 0: never). Returns the
    new chains only. A piece with no tube at all (every run left the domain at once) is
    not cut: its cells' runs leave too. A round chains no more pieces than fit in the
    region file (:func:`_room`); the others are not chained.
    """
    most = opts.cut_depth or 0
    todo = [(c.piece, 0) for c in chains if not c.certified and c.status != NO_TUBE]
    out: list[ChainResult] = []
    while True:
        joined = [p for p, _ in todo if p.parts]
        cut = [(p, d) for p, d in todo if not p.parts and d < most]
        level = [kid for p, d in todo if p.parts for kid in _cuts(p, d, opts)]
        level += [kid for p, d in cut for kid in _cuts(p, d, opts)]
        if not level:
            break
        room = _room(scenario, [*chains, *out], opts)
        n_boxes = sum(len(p.parts) for p in joined)
        full = f"; {len(level) - room} more would outgrow the file" if len(level) > room else ""
        if joined:
            say(f"{min(n_boxes, room)} boxes of the {len(joined)} joined piece{'' if len(joined) == 1 else 's'} not "
                f"proved, chained one by one{'' if cut else full}")
        if cut:
            depths = "/".join(str(d) for d in sorted({d + 1 for _, d in cut}))
            say(f"cut {depths}: {max(min(len(level), room) - n_boxes, 0)} cells (2 x 2 in x and psi) of the "
                f"{len(cut)} chain{'' if len(cut) == 1 else 's'} not proved{full}")
        level = level[:room]
        if not level:
            break
        new = _solve_chains(scenario, [q for q, _ in level], opts, run, say)
        out += new
        todo = [(q, d) for (q, d), c in zip(level, new, strict=True) if not c.certified and c.status != NO_TUBE]
    return tuple(out)


GROWTH_PROBES = 50_000
"""Uniform samples of the domain on which each growth round's gain is measured."""


def seed_boxes(scenario: Scenario, round_: int) -> list[Box]:
    """The seeds of growth round ``round_`` (1, 2, ...): boxes (lower, upper) [m, m, rad] of X0's size beside it.

    Each has X0's y and psi ranges and X0's width in x, the ``round_``-th to the left and
    to the right of X0, clipped to the domain (a clipped box narrower than a quarter of X0's
    width is dropped).
    """
    ini, dom = scenario.initial_set, scenario.domain
    width = float(ini.x[1] - ini.x[0])
    out: list[Box] = []
    for a, b in ((ini.x[0] - round_ * width, ini.x[0] - (round_ - 1) * width),
                 (ini.x[1] + (round_ - 1) * width, ini.x[1] + round_ * width)):
        a, b = max(float(a), float(dom.x[0])), min(float(b), float(dom.x[1]))
        if b - a >= width / 4:
            out.append(((a, float(ini.y[0]), float(ini.psi[0])), (b, float(ini.y[1]), float(ini.psi[1]))))
    return out


def grow_domain(scenario: Scenario, chains: Sequence[ChainResult], opts: CellOptions, run: Mapper,
                say: Callable[[str], None]) -> tuple[ChainResult, ...]:
    """Chains seeded beside X0, round after round (:attr:`CellOptions.domain_rounds`); the seeds' chains only.

    Each round's boxes (:func:`seed_boxes`) are cut into pieces by passing class like X0
    (:func:`passing_pieces`, :func:`split_unposed`) and chained. The growth stops after
    a round whose proved cells add less than ``opts.domain_stop`` to the certified fraction
    of the domain (:data:`GROWTH_PROBES` uniform samples), or that has no piece; a round
    seeds no more chains than fit in the region file (:func:`_room`).
    """
    probe = scenario.domain.sample(np.random.default_rng([opts.seed, 17]), GROWTH_PROBES)
    have = region_mask(scenario, tuple(chains), probe)
    out: list[ChainResult] = []
    for r in range(1, (opts.domain_rounds or 0) + 1):
        seeds = seed_boxes(scenario, r)
        pieces = [p for box in seeds
                  for p in split_unposed(scenario, passing_pieces(scenario, opts, box, run)[0], opts, run)[0]]
        room = _room(scenario, [*chains, *out], opts)
        if not pieces or not room:
            proved = [c for c in (*chains, *out) if c.certified]
            why = ("the seeds reach past the domain's x range" if not seeds else
                   "no seed has a piece of one passing class" if not pieces else
                   f"{len(proved)} proved chains of {sum(len(c.slabs) for c in proved)} slabs: more would "
                   "outgrow the file")
            say(f"growth round {r}: {why}; the growth stops")
            break
        pieces = pieces[:room]
        say(f"growth round {r}: {len(pieces)} seeded piece{'' if len(pieces) == 1 else 's'} beside X0")
        new = _solve_chains(scenario, pieces, opts, run, say)
        out += new
        got = region_mask(scenario, new, probe)
        gain = float(np.mean(got & ~have))
        have |= got
        say(f"growth round {r}: {sum(c.certified for c in new)} of {len(new)} proved; the certified fraction "
            f"of the domain grew by {gain:.4f}")
        if gain < opts.domain_stop:
            break
    return tuple(out)


def _covered(chains: Sequence[ChainResult], lower: FloatArray, upper: FloatArray) -> float:
    """Volume [m^2 rad] of the box [lower, upper] in proved pieces: the sum of their parts in it.

    The pieces, halves and cells of one answer are disjoint boxes by construction; a sum over
    overlapping ones would count a volume twice, so that is refused (a programming error).
    """
    proved = [c.piece for c in chains if c.certified]
    owner = [p for p in proved for _ in p.boxes]
    pair = first_overlap([b for p in proved for b in p.boxes])
    if pair is not None:
        a = owner[pair[0]]
        raise RuntimeError(f"proved pieces overlap ({a.lower}, {a.upper}): their volume would count twice")
    return float(sum(p.overlap(lower, upper) for p in proved))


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
    run = mapper or in_process
    t0 = time.perf_counter()
    pieces, dropped = passing_pieces(scenario, opts, run=run)
    pieces, more = split_unposed(scenario, pieces, opts, run)
    if opts.join:
        pieces = join_classes(scenario, pieces, opts, run)
    joined = [p for p in pieces if p.parts]
    joins = (f", {len(joined)} of them joined from {sum(len(p.parts) for p in joined)} touching boxes of one class"
             if joined else "")
    say(f"{len(pieces)} piece{'' if len(pieces) == 1 else 's'} of X0 by passing class{joins} "
        f"({len(dropped) + len(more)} box{'' if len(dropped) + len(more) == 1 else 'es'} of X0 left out); solving a "
        "chain per piece, one joint SOS program each (1-3 min per chain on one core)")
    chains, dropped = _chain_pieces(scenario, pieces, dropped, opts, run, say)
    dropped += more
    if opts.domain_rounds:
        chains += grow_domain(scenario, chains, opts, run, say)
    rng = np.random.default_rng([opts.seed, 13])
    x0 = scenario.initial_set.sample(rng, opts.coverage_samples)
    inside = region_mask(scenario, chains, x0)
    cov = float(np.mean(inside))
    dom = scenario.domain.sample(rng, 200_000)
    dom_frac = float(np.mean(region_mask(scenario, chains, dom)))
    say("true loop from X0 and from the certified set")
    starts = sample_cells(scenario, chains, opts.true_loop, rng)
    safe, runs, bad = _true_loops(scenario, x0[:SAFE_RUNS], starts, opts.collar, run)
    ini = scenario.initial_set
    covered = _covered(chains, ini.lower, ini.upper) / ini.volume
    reasons = []
    if bad and opts.method == "paper":
        reasons.append(f"{bad} true-loop runs from certified states collided or came closer than the collar: the "
                       "certificate is about the local models, which miss the true loop there")
    elif bad:
        reasons.append(f"{bad} true-loop runs from certified states collided or came closer than the collar: "
                       "the band assumption fails there")
    status = region_status(covered, cov, opts.method, bad)
    if status != "verified" and not any(c.certified for c in chains):
        reasons.append("no piece certified: " + "; ".join(sorted({c.why() for c in chains})) if chains
                       else "no piece of X0 has runs that all pass every obstacle on the same sides")
    return RegionVerification(scenario, opts, chains, dropped, status, cov, wilson_interval(int(inside.sum()), len(x0)),
                              len(x0), covered, safe, dom_frac, runs, bad, time.perf_counter() - t0, tuple(reasons))
