"""Region certificates made of cells: the options, the per-piece chains and the region answer.

No pydrake here. A *cell* is one slab of one chain: the tube W_k (``|w| <= 1`` in its
:class:`~uavcert.tubes.Frame`) intersected with ``{B_k <= 0}``. A state is certified when
it lies in the domain's x-y box and in some cell of a chain whose every identity was
proved exactly (:func:`uavcert.chainproof.prove_chain`). :class:`RegionVerification` is the
answer of :func:`uavcert.region.verify_region`; ``print(r)`` shows what ``uavcert verify
--cells`` prints.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from uavcert.polynomial import Polynomial
from uavcert.problem import SosCertificate
from uavcert.scenario import Scenario
from uavcert.tubes import TUBE_SHAPES, Slab

__all__ = ["CellOptions", "Piece", "ChainResult", "RegionVerification", "region_mask", "region_status", "MAX_CHAINS",
           "Mapper", "in_process", "first_overlap", "Queue", "Follow", "queue_of"]

FloatArray = NDArray[np.float64]
Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], Iterable[Any]]
"""``map``-like: the results in the jobs' order, as a list or yielded one by one (then each chain is
reported as it is done); :func:`uavcert.campaign.process_imap` maps over worker processes."""


def in_process(fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]:
    """The :data:`Mapper` of the region stages when none is given: every job here, in order."""
    return [fn(j) for j in jobs]


Follow = Callable[[Any, Any], Sequence[Any]]
"""``follow(job, result)``: the jobs that a job's result makes (a failed chain's cuts); none: ``[]``."""

Queue = Callable[[Callable[[Any], Any], Sequence[Any], Follow], Iterator[tuple[Any, Any]]]
"""``queue(fn, jobs, follow)``: ``(job, fn(job))`` for the jobs and all that ``follow`` makes, as each is done."""


def queue_of(mapper: Mapper) -> Queue:
    """The :data:`Queue` of ``mapper``: its own ``queue`` method, else rounds of its maps.

    :func:`uavcert.campaign.process_imap` has one: a job made by ``follow`` starts on the
    next free worker. In rounds, the jobs that one round makes are the next round's map.
    """
    own = getattr(mapper, "queue", None)
    if own is not None:
        return cast(Queue, own)

    def rounds(fn: Callable[[Any], Any], jobs: Sequence[Any], follow: Follow) -> Iterator[tuple[Any, Any]]:
        level = list(jobs)
        while level:
            made: list[Any] = []
            results = iter(mapper(fn, level))
            try:
                for job, result in zip(level, results, strict=True):
                    made += follow(job, result)
                    yield job, result
            finally:  # left early: a lazy mapper stops its workers
                getattr(results, "close", lambda: None)()
            level = made

    return rounds

METHODS = ("paper", "trusted")

LIMITS: dict[str, tuple[float, float]] = {
    "slab_length": (0.25, 100.0), "collar": (0.0, 100.0), "gram_margin": (0.0, 1.0),
    "degree": (2, 12), "model_degree": (0, 8), "runs": (1, 20_000), "samples": (10, 200_000),
    "strips": (1, 64), "psi_strips": (1, 64), "max_pieces": (1, 64), "min_runs": (1, 20_000), "split_depth": (0, 6),
    "cut_depth": (0, 3), "side_cells": (0, 16), "true_loop": (0, 1_000_000), "coverage_samples": (1, 10_000_000),
    "seed": (0, 2**32 - 1), "domain_rounds": (0, 32), "domain_stop": (0.0, 1.0),
}
"""Ranges of the :class:`CellOptions` fields [inclusive]: outside them a program or a sample
array would not fit in memory (or the slabs would be too short for y to act as a clock)."""

GROWTH_MAX_SLABS = 380
"""Growth beyond X0 (:attr:`CellOptions.domain_rounds`) and cuts (:attr:`CellOptions.cut_depth`) chain
nothing that could take the proved slabs past this many: a proved slab of degree 6 takes about
0.55 MB of the region file (10.4 MB for forest3's 19 slabs), and ``uavcert check`` reads at most
256 MiB."""

MAX_CHAINS = 200
"""Nor past this many proved chains: ``uavcert check`` reads at most 200 (``cellcheck.MAX_SLABS``)."""


@dataclass(frozen=True)
class CellOptions:
    """Settings of a region certificate made of slab chains (:func:`uavcert.region.verify_region`).

    Attributes
    ----------
    method
        ``"trusted"`` (the default) or ``"paper"``. ``"paper"``: the certificate is about
        the local models (one psi' polynomial per slab, kinematics exact); ``"trusted"``:
        about the true loop, with psi' anywhere within the slab's band (a statistical
        bound, as the global trusted method's).
    slab_length
        Length of each slab along y [m] (the first also holds X0).
    degree
        Degree of every slab barrier.
    model_degree
        Degree of every slab's psi' model (a polynomial in the slab's w).
    margin
        Tube margins beyond the runs: across the flight [m] and in heading [rad]. Narrower
        tubes (0.3 m, 0.1 rad) broke chains where the runs draw together: the barriers'
        sublevel sets cannot shrink with the tube (docs/results.md, "Where infeasible
        chains break").
    tubes
        Tube shapes (:data:`uavcert.tubes.TUBE_SHAPES`), tried in this order: a piece whose
        chain is not proved with one shape is chained again with the next. ``"fitted"``:
        each slab's tube is the runs' sheared box in it plus ``margin``; ``"faces"``: those
        tubes widened so that each one's lower face holds the upper face of the tube below
        (:func:`uavcert.tubes.hold_faces`); ``"joined"``: tubes whose centre lines are
        continuous across the slab faces and whose widths never shrink, so that each lower
        face holds the face below without growing for a mismatch of centres.
    runs
        True-loop runs per piece that shape the tubes (plus the piece's 8 corners).
    samples
        Samples per slab for the model fit, and as many held out for the band.
    collar
        Obstacles are grown by this [m]; certified trajectories keep this clearance
        (1.5 m; the :meth:`paper` preset 0 m, as the global paper method).
    strips, psi_strips
        X0 is cut into ``strips`` strips in x; a strip whose runs pass every obstacle on the
        same sides joins its class's piece, a mixed strip is left out (the margin around a
        split line). Where the strips' pieces hold less than 90 % of X0 (split lines that
        run across x and psi mix every strip, as on ``forest3-straddled``), a grid of
        ``strips`` by ``psi_strips`` cells is classified too and kept unless the strips'
        pieces hold at least 90 % of what its pieces hold (it costs more pieces, one chain each);
        ``psi_strips=1``: strips only.
    max_pieces
        At most this many pieces (the largest) get a chain; the rest are left out. The cells
        cut from chains not proved (``cut_depth``) come on top.
    split_depth
        A piece whose tubes of no shape in ``tubes`` can be posed (their headings leave the
        guarded range, so y stops being a clock) is halved in x, up to this many times (2:
        quarters), and the halves that can be posed get chains; None (or 0): never split.
        Planning a piece's tubes takes about a second, so this costs chains only where it
        gains pieces.
    cut_depth
        A piece of X0 whose chain is not proved with any shape (infeasible, not posed, a
        numerical stop) is cut into 2 x 2 cells (halves in x and in psi), each chained like
        a piece; cells not proved are cut again, up to this many times. The parts that the
        ``split_depth`` halvings leave out (not posed) are cut the same way before any
        chain, and their cells that can be posed become pieces (``max_pieces`` still
        holds; such a cell's chain, if not proved, is cut again, so its cells can be up to
        twice this many cuts deep). Smaller cells' runs stay closer together, so their
        tubes are narrower. None (or 0): never cut. Each cut costs up to four chains (a
        cell that cannot be posed costs about a second).
    side_cells
        Where the runs of the boxes left out pass some obstacle on a side that no piece
        passes it on (a passing class no piece has: the other side of a straddled
        obstacle), those boxes are cut into octants in x, y and psi, up to
        :data:`uavcert.pieces.MIXED_CUTS` times, and up to this many pure octants of each
        such class whose tubes can be posed become pieces (:func:`uavcert.pieces.side_pieces`;
        one chain each, on top of ``max_pieces``). None (or 0): never. Forests whose boxes
        left out hold no run of a new class pay one classification of their octants
        (about 2 s per box on one core); where such runs are mixed in, the mixed octants
        are classified again (random-k4-s5: 55 s for 3 boxes, no pure octant of a new class).
    join
        Touching pieces of one passing class (a class that fills a staircase of X0's grid
        cells comes out as several boxes) are chained as one *joined* piece, the union of
        their boxes, where its tubes of the first shape of ``tubes`` can be posed
        (:func:`uavcert.pieces.join_classes`): one chain, of that shape, instead of one per
        box. A joined chain that is not proved is chained again box by box. False: one
        chain per box (the pieces before 2026-12-18).
    min_runs
        Runs a cell needs (of ``runs``, spread over the cells) to be classified.
    trig_degrees
        Degrees of the sin and cos interpolants of the kinematics.
    gram_margin
        Every Gram matrix >= this times I (the exact proof needs it strictly positive).
    true_loop
        True-loop runs from certified states after the proof (the honest check).
    coverage_samples
        Uniform samples of X0 for the coverage interval.
    seed
        Seed of every random draw.
    domain_rounds
        Grow the certified set beyond X0 (funnels seeded from the domain, as LQR-trees
        cover a state space): after X0's chains, up to this many rounds each seed the
        next box of X0's size to the left and to the right of what is seeded so far, in
        the domain's rows of X0's y and psi ranges, and classify and chain them like X0.
        A round whose proved cells add less than ``domain_stop`` of the domain (on
        uniform samples) ends the growth, and so do :data:`GROWTH_MAX_SLABS` proved slabs
        (the file's size). None or 0: X0 only. The X0 coverage counts the certified cells
        inside X0 (the seeds' too), the status and ``covered_volume`` the parts of proved
        pieces inside X0.
    domain_stop
        The smallest gain in the certified fraction of the domain that lets the growth go on.
    """

    method: str = "trusted"
    slab_length: float = 2.0
    degree: int = 6
    model_degree: int = 3
    margin: tuple[float, float] = (0.6, 0.2)
    tubes: tuple[str, ...] = ("joined", "faces", "fitted")
    runs: int = 300
    samples: int = 3000
    collar: float = 1.5
    strips: int = 8
    psi_strips: int = 4
    max_pieces: int = 6
    split_depth: int | None = 2
    cut_depth: int | None = 1
    side_cells: int | None = 2
    join: bool = True
    min_runs: int = 10
    trig_degrees: tuple[int, int] = (3, 2)
    gram_margin: float = 1e-6
    true_loop: int = 10000
    coverage_samples: int = 20000
    seed: int = 0
    domain_rounds: int | None = None
    domain_stop: float = 1e-3

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        for name in ("slab_length", "collar", "gram_margin", "domain_stop"):
            v = getattr(self, name)
            lo, hi = LIMITS[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} must be a number in [{lo:g}, {hi:g}], got {v!r}")
        for name in ("degree", "model_degree", "runs", "samples", "strips", "psi_strips", "max_pieces", "min_runs",
                     "true_loop", "coverage_samples", "seed"):
            v = getattr(self, name)
            lo, hi = LIMITS[name]
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")
        for name in ("split_depth", "cut_depth", "side_cells", "domain_rounds"):
            v = getattr(self, name)
            lo, hi = LIMITS[name]
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi):
                raise ValueError(f"{name} must be None or an integer in [{lo}, {hi}], got {v!r}")
        if not isinstance(self.join, bool):
            raise ValueError(f"join must be true or false, got {self.join!r}")
        if (isinstance(self.tubes, str) or not self.tubes or len(set(self.tubes)) != len(self.tubes)
                or any(t not in TUBE_SHAPES for t in self.tubes)):
            raise ValueError(f"tubes must be a list of distinct shapes of {TUBE_SHAPES}, got {self.tubes!r}")
        object.__setattr__(self, "tubes", tuple(self.tubes))
        if len(self.margin) != 2 or not all(isinstance(m, (int, float)) and math.isfinite(m) and 0 < m <= 10
                                            for m in self.margin):
            raise ValueError(f"margin must be two numbers in (0, 10] (m, rad), got {self.margin!r}")
        if len(self.trig_degrees) != 2 or not all(isinstance(d, int) and not isinstance(d, bool) and 1 <= d <= 8
                                                  for d in self.trig_degrees):
            raise ValueError(f"trig_degrees must be two integers in [1, 8], got {self.trig_degrees!r}")

    @classmethod
    def paper(cls, **changes: Any) -> CellOptions:
        """The certificate is about the per-slab fitted models (the seed paper's reading); collar 0 m."""
        return cls(**{"method": "paper", "collar": 0.0, **changes})

    @classmethod
    def trusted(cls, **changes: Any) -> CellOptions:
        """The certificate is about the true loop within each slab's statistical psi' band; collar 1.5 m."""
        return cls(**{"method": "trusted", **changes})

    @classmethod
    def preset(cls, method: str, **changes: Any) -> CellOptions:
        """:meth:`paper` or :meth:`trusted` by name."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        return cls.paper(**changes) if method == "paper" else cls.trusted(**changes)

    def updated(self, **changes: Any) -> CellOptions:
        """A copy with ``changes`` (checked again)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Piece:
    """A box of X0 or a seed beside it (``lower``, ``upper`` in m, m, rad); its runs share one passing class ``side``.

    ``side``: one letter per obstacle, ``L`` passed on the left, ``R`` on the right, ``-``
    missed (as :func:`uavcert.obstruction.split_sides` reads it). ``parts``: a *joined*
    piece, the union of these touching boxes of one class, chained as one
    (:func:`uavcert.pieces.join_classes`); ``lower`` and ``upper`` are then their bounding
    box, which may hold states of other classes. Empty: the piece is the box itself.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    side: str = ""
    runs: int = 0
    parts: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...] = ()

    @property
    def box(self) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)`` as arrays (the bounding box of a joined piece)."""
        return np.asarray(self.lower, dtype=float), np.asarray(self.upper, dtype=float)

    @property
    def boxes(self) -> tuple[tuple[FloatArray, FloatArray], ...]:
        """The boxes ``(lower, upper)`` whose union is the piece: its parts, or its one box."""
        if not self.parts:
            return (self.box,)
        return tuple((np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)) for lo, hi in self.parts)

    def split(self) -> tuple[Piece, ...]:
        """A joined piece's boxes as pieces of its class (runs shared by volume); a box: itself."""
        if not self.parts:
            return (self,)
        vols = [float(np.prod(np.subtract(hi, lo))) for lo, hi in self.parts]
        return tuple(Piece(tuple(lo), tuple(hi), self.side, max(int(round(self.runs * v / sum(vols))), 1))
                     for (lo, hi), v in zip(self.parts, vols, strict=True))

    @property
    def volume(self) -> float:
        """Volume [m^2 rad] (of the union, for a joined piece: its parts are disjoint)."""
        return float(sum(np.prod(hi - lo) for lo, hi in self.boxes))

    def within(self, other: Piece) -> bool:
        """Whether this box lies inside one of ``other``'s boxes (and is not ``other``): a cell or box of ``other``."""
        inside = any(bool(np.all(lo <= self.lower) and np.all(np.asarray(self.upper) <= hi)) for lo, hi in other.boxes)
        return inside and (self.lower, self.upper, self.parts) != (other.lower, other.upper, other.parts)

    def overlap(self, lower: FloatArray, upper: FloatArray) -> float:
        """Volume [m^2 rad] of the piece's intersection with the box [lower, upper] (0 for a seed beside X0)."""
        return float(sum(np.prod(np.clip(np.minimum(hi, upper) - np.maximum(lo, lower), 0.0, None))
                         for lo, hi in self.boxes))


def first_reason(why: str) -> str:
    """The first of the ``"; "``-separated reasons in ``why``, its brackets closed (for one-line summaries).

    >>> first_reason("joined tubes: no solution of the joint program (infeasible; kInfeasibleConstraints)")
    'joined tubes: no solution of the joint program (infeasible)'
    """
    head = why.split("; ")[0]
    return head + ")" * max(0, head.count("(") - head.count(")"))


@dataclass(frozen=True)
class ChainResult:
    """One piece's chain: the slabs, what the solver returned and the exact proof.

    ``certified``: the solver found every barrier and :func:`uavcert.chainproof.prove_chain`
    proved every identity exactly (``proof_reasons`` empty). ``tubes``: the tube shape of
    this chain; ``earlier``: why the chains of the shapes tried before it failed
    (``CellOptions.tubes``); ``seconds`` counts them all.
    """

    piece: Piece
    slabs: tuple[Slab, ...]
    status: str
    barriers: tuple[Polynomial, ...] = ()
    certificates: tuple[tuple[SosCertificate, ...], ...] = ()
    proved: bool = False
    proof_reasons: tuple[str, ...] = ()
    exact_grams: dict[tuple[int, str], Any] = field(default_factory=dict)
    solver: str = ""
    seconds: float = 0.0
    solve_seconds: float = 0.0
    proof_seconds: float = 0.0
    tubes: str = "fitted"
    earlier: tuple[str, ...] = ()

    @property
    def certified(self) -> bool:
        """Solved and exactly proved."""
        return self.status == "solved" and self.proved and bool(self.barriers)

    @property
    def max_band(self) -> float:
        """Largest psi' band of its slabs [rad/s]."""
        return max((s.band for s in self.slabs), default=0.0)

    def why(self) -> str:
        """One phrase: certified, or why not."""
        if self.certified:
            return "certified"
        if self.status.startswith(("not posed", "no tube")):
            return self.status
        if self.status != "solved":
            return f"no solution of the joint program ({self.status}; {self.solver})"
        return "exact proof failed: " + "; ".join(self.proof_reasons[:3])

    def mask(self, scenario: Scenario, states: FloatArray) -> NDArray[np.bool_]:
        """Which states lie in one of this chain's cells (and in the domain's x-y box)."""
        s = np.asarray(states, dtype=float).reshape(-1, 3)
        out = np.zeros(len(s), dtype=bool)
        if not self.certified:
            return out
        for slab, b in zip(self.slabs, self.barriers, strict=True):
            w = slab.frame.to_w(s)
            inside = np.all(np.abs(w) <= 1.0, axis=1)
            if np.any(inside):
                inside[inside] = b.evaluate(w[inside]) <= 0
            out |= inside
        dom = scenario.domain
        return out & (s[:, 0] >= dom.x[0]) & (s[:, 0] <= dom.x[1]) & (s[:, 1] >= dom.y[0]) & (s[:, 1] <= dom.y[1])


def first_overlap(boxes: Sequence[tuple[Any, Any]]) -> tuple[int, int] | None:
    """The first pair ``(i, j)``, ``i < j``, of ``boxes`` (lower, upper) that share a positive volume; None: none."""
    arr = [(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)) for lo, hi in boxes]
    for i, (alo, ahi) in enumerate(arr):
        for j in range(i + 1, len(arr)):
            if np.all(np.minimum(ahi, arr[j][1]) > np.maximum(alo, arr[j][0])):
                return i, j
    return None


def region_status(covered: float, coverage: float, method: str, collisions: int) -> str:
    """The answer's status from the X0 volume fraction in proved pieces and the sampled X0 coverage.

    ``verified``: the proved pieces cover X0; ``partial``: some of X0 is certified, by
    proved pieces or by other chains' cells (a seed's tube may reach into X0);
    ``failed``: none, or a trusted answer whose true-loop runs from certified states
    collided (its band assumption fails there).
    """
    if method == "trusted" and collisions:
        return "failed"
    return "verified" if covered >= 1.0 - 1e-12 else ("partial" if covered > 0 or coverage > 0 else "failed")


def region_mask(scenario: Scenario, chains: tuple[ChainResult, ...], states: FloatArray) -> NDArray[np.bool_]:
    """Which states some certified chain's cells contain."""
    s = np.asarray(states, dtype=float).reshape(-1, 3)
    out = np.zeros(len(s), dtype=bool)
    for ch in chains:
        out |= ch.mask(scenario, s)
    return out


@dataclass(frozen=True)
class RegionVerification:
    """The region answer: which part of X0 (and of the domain) the chains certify, and how it fares.

    Attributes
    ----------
    status
        ``"verified"``: every state of X0 is certified (the proved pieces cover X0);
        ``"partial"``: some are; ``"failed"``: none.
    coverage, coverage_interval, coverage_samples
        Fraction of X0 certified, from uniform samples of X0 (95 % Wilson interval).
    covered_volume
        Fraction of X0's volume in proved pieces (exact: the pieces are boxes; seeds beside
        X0 count for nothing here).
    safe_fraction
        Truly safe fraction of X0 (true-loop Monte Carlo, the same samples' runs).
    domain_fraction
        Certified fraction of the domain box (uniform samples).
    true_loop_runs, true_loop_collisions
        True-loop runs from certified states (uniform in the cells) and how many collided
        or came closer than the collar.
    """

    scenario: Scenario
    options: CellOptions
    chains: tuple[ChainResult, ...]
    dropped: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]
    status: str
    coverage: float
    coverage_interval: tuple[float, float]
    coverage_samples: int
    covered_volume: float
    safe_fraction: float
    domain_fraction: float
    true_loop_runs: int
    true_loop_collisions: int
    seconds: float
    reasons: tuple[str, ...] = ()

    @property
    def tightness(self) -> float:
        """Coverage of X0 over its truly safe fraction."""
        return self.coverage / self.safe_fraction if self.safe_fraction > 0 else float("nan")

    @property
    def seeded(self) -> tuple[bool, ...]:
        """Per chain: whether its piece was seeded beyond X0 by the growth (it shares no volume with X0)."""
        ini = self.scenario.initial_set
        return tuple(c.piece.overlap(ini.lower, ini.upper) == 0 for c in self.chains)

    def certified_mask(self, states: FloatArray) -> NDArray[np.bool_]:
        """Which ``(n, 3)`` states are certified."""
        return region_mask(self.scenario, self.chains, states)

    def summary_lines(self) -> list[str]:
        """What ``uavcert verify --cells`` prints."""
        o = self.options
        lines = [f"region certificate ({o.method} method, slabs of {o.slab_length:g} m, degree {o.degree}, "
                 f"collar {o.collar:g} m)"]
        ini = self.scenario.initial_set
        for i, (ch, seeded) in enumerate(zip(self.chains, self.seeded, strict=True)):
            p = ch.piece
            ys = "" if (p.lower[1], p.upper[1]) == tuple(ini.y) else f", y [{p.lower[1]:.2f}, {p.upper[1]:.2f}] m"
            parent = next((c.piece for c in self.chains[:i] if p.within(c.piece)), None)
            what = ("piece" if parent is None else "box of a joined piece" if (p.lower, p.upper) in parent.parts
                    else "cell")
            what += f" of {len(p.parts)} joined boxes" if p.parts else ""
            band = f", largest psi' band {ch.max_band:.2f} rad/s" if o.method == "trusted" else ""
            seed = " (seeded beside X0)" if seeded else ""
            before = " | ".join(first_reason(e) for e in ch.earlier)
            tubes = f" ({ch.tubes} tubes; before: {before})" if ch.earlier else (
                f", {ch.tubes} tubes" if len(o.tubes) > 1 else "")
            lines.append(f"  {what}{seed} x [{p.lower[0]:.2f}, {p.upper[0]:.2f}] m{ys}, psi [{p.lower[2]:.3f}, "
                         f"{p.upper[2]:.3f}] rad, class {p.side or 'none'}: "
                         f"{len(ch.slabs)} slabs{band}{tubes}: {ch.why()} ({ch.seconds:.0f} s)")
        proved = sorted({c.piece.side for c in self.chains if c.certified})
        if proved:
            lines.append(f"  passing classes of the proved chains (per obstacle L left, R right, - missed): "
                         f"{', '.join(proved)}")
        if self.dropped:
            vol = sum(float(np.prod(np.subtract(hi, lo))) for lo, hi in self.dropped) / self.scenario.initial_set.volume
            lines.append(f"  {len(self.dropped)} boxes of X0 ({vol:.0%} of its volume) left out: their runs pass some "
                         "obstacle on both sides, their flight turns beyond the guarded headings, or they are "
                         "beyond the largest pieces")
        lo, hi = self.coverage_interval
        lines.append(f"X0 coverage: {self.coverage:.3f} [{lo:.3f}, {hi:.3f}] ({self.coverage_samples} samples); "
                     f"truly safe fraction of X0: {self.safe_fraction:.3f}; tightness {self.tightness:.2f}")
        lines.append(f"certified fraction of the domain: {self.domain_fraction:.4f}")
        lines.append(f"true loop from the certified set: {self.true_loop_collisions} of {self.true_loop_runs} runs "
                     f"collided or broke the collar")
        lines += [f"note: {r}" for r in self.reasons]
        lines += [f"next: {t}" for t in self.next_steps()]
        lines.append(f"status: {self.status} ({self.seconds:.0f} s)")
        return lines

    def next_steps(self) -> list[str]:
        """What to try where X0 is not all certified (empty when verified), from why its chains failed."""
        if self.status == "verified":
            return []
        o = self.options
        x0 = [c for c, seeded in zip(self.chains, self.seeded, strict=True) if not seeded]
        # chains not proved whose piece was not cut into cells that were chained after them
        failed = [c for c in x0 if not c.certified and not any(d.piece.within(c.piece) for d in x0)]
        status = {c.status for c in failed}
        out = []
        if not x0:
            out.append("every box of X0 holds runs that pass some obstacle on both sides: a smaller initial set "
                       "on one side of the split")
        if "infeasible" in status and o.method == "trusted":
            band = max((c.max_band for c in failed), default=0.0)
            out.append(f"the trusted psi' bands (up to {band:.2f} rad/s here) may be wider than the chain tolerates "
                       "(on forests about 0.15-0.2 rad/s, docs/results.md); --method paper certifies about the "
                       "local models, and its answer is checked against the true loop")
        elif "infeasible" in status and set(o.tubes) != set(TUBE_SHAPES):
            out.append(f"infeasible chains: other tube shapes (--tubes {' '.join(CellOptions().tubes)}) may pass "
                       "where these break; joined tubes hold the face below without widening for a mismatch of "
                       "centres (docs/results.md)")
        elif "infeasible" in status:
            out.append("infeasible chains: on the random forests measured, 1 m slabs (--slab-length 1) and wider "
                       "tubes did not help (docs/results.md); a smaller initial set narrows the tubes where its "
                       "runs stay together")
        if any(c.status.startswith("not posed") for c in failed):
            out.append("some flight turns beyond the guarded headings or leaves its first tube: a smaller initial "
                       "set, or one whose headings point along the flight")
        depth, cuttable = o.cut_depth or 0, [c for c in failed if not c.status.startswith("no tube")]
        if cuttable and not depth:
            out.append("pieces not proved: --cut-failed 1 chains their 2 x 2 cells in x and psi, whose runs stay "
                       "closer together (narrower tubes)")
        elif cuttable and depth < LIMITS["cut_depth"][1]:
            out.append(f"cells not proved: --cut-failed {depth + 1} cuts them again (up to four more chains "
                       "each, 1-3 min per chain; docs/results.md)")
        if "numerical" in status:
            out.append("the solvers stopped on numerical errors (after the retry): --seed N draws other tubes")
        if self.dropped:
            side = "" if o.side_cells else ("; --side-cells 2 chains cells of them (cut in x, y and psi) for each "
                                            "passing class that no piece has")
            out.append("boxes of X0 were left out: the pieces of X0 are limited to max_pieces "
                       f"({o.max_pieces}; CellOptions in the Python API) and to boxes of one passing class{side}")
        if self.true_loop_collisions and o.method == "paper":
            out.append("true-loop runs from certified states collided: the local models miss the true loop there; "
                       "the trusted method bounds that miss")
        return out

    def __str__(self) -> str:
        return "\n".join(self.summary_lines())
