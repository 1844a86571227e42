"""Tubes along the flight: the slabs, frames, local models and exact sets of a chain certificate.

A *chain* certifies one box ``piece`` of the initial set X0 (the states of one passing
class), or of a seed beside X0 when the certified set is grown, or a union of touching
boxes of one class (``more``: the boxes after the first). The flight is cut into
slabs in y (the aircraft's heading stays in the guarded range, so y grows along every
trajectory and acts as a clock). Slab k has a *tube* W_k,
a sheared box given by an affine :class:`Frame` ``s = A w + c`` with w in ``[-1, 1]^3``::

    x   = c_x + r_x u + s_x t        (u: across the flight)
    y   = c_y + h_y t                (t: along it, -1 at the slab's bottom, +1 at its top)
    psi = c_psi + r_psi v + s_psi t  (v: heading offset)

so the tube follows the runs' centre lines ``x_c(y)``, ``psi_c(y)``. Every entry of ``A``
and ``c`` is a binary fraction (``c_y`` and ``h_y``, the half sum and half difference of
slab edges on the 1/64 grid, multiples of 1/128; every other entry a multiple of 1/64), and
every set below is exact in rationals (:class:`~uavcert.rational.RationalPolynomial`, in
w). The proof of a chain (:mod:`uavcert.chain`) imposes on each slab's barrier B_k:

* slab 0: ``B_0 <= 0`` on the piece, on each of its boxes (``"initial"``, ``"initial[i]"``);
* ``B_k >= 1`` on each *unsafe piece*: the four sideways faces ``u = +-1``, ``v = +-1``
  (where they lie inside the domain's x range: leaving the x-y box is a safe exit), the
  part of the top face ``t = 1`` outside the next tube (the whole top face for a last
  slab that ends below the domain's top), and every obstacle grown by the collar that
  comes near the tube (its edge half-planes, in w);
* ``dB_k/dt <= 0`` on the tube, for the slab's field with its disturbances;
* hand-over to slab k+1: ``B_{k+1} <= B_k`` on the part of the top face inside the next
  tube (``"handover"``), with B_{k+1} rewritten exactly in slab k's frame.

The field in w is ``w' = A^-1 s'`` with ``s' = (-v sin psi, v cos psi, psi')``: sin and
cos as Chebyshev interpolants over the tube's psi range with rigorous error bounds, psi'
the slab's local model (a polynomial in w fitted to the true field on the tube); the
interpolation errors, the psi' band (the trusted method; 0 for the paper method) and a
bound on the rounding of the rates to binary64 enter as disturbances of the w rates.
Why these conditions certify the chain: docs/method.md, "Chain certificates". No pydrake
here: the checker (:mod:`uavcert.cellcheck`) rebuilds every set from these functions.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from numpy.typing import NDArray

from uavcert.geometry import distance_to_polygon
from uavcert.polynomial import Polynomial, monomial_exponents, vandermonde
from uavcert.problem import BarrierProblem
from uavcert.rational import RationalPolynomial, to_polynomial, to_rational
from uavcert.samples import trig_interpolant
from uavcert.scenario import Scenario
from uavcert.sets import exact_obstacle_sets
from uavcert.simulate import _rk4_step, closed_loop_field

__all__ = ["Frame", "Slab", "slab_edges", "slab_states", "plan_frames", "plan_tubes", "fit_slab", "substitute",
           "frame_map", "slab_problem", "slab_sets", "handover_target", "tube_samples", "piece_corners", "chain_faults",
           "heading_range", "QUANTUM"]

FloatArray = NDArray[np.float64]
RP = RationalPolynomial

QUANTUM = 1.0 / 64
"""Every frame entry is a multiple of this (so it is exact in binary64 and in the file)."""

ROUNDING_SLACK = 1e-12
"""Added to every disturbance bound: covers the rounding of the exact w rates to binary64."""


def _q(x: float) -> float:
    return float(np.round(x / QUANTUM) * QUANTUM)


def _var(i: int) -> RP:
    return RP.variable(i, 3)


def _unit(i: int) -> RP:
    """``1 - w_i^2 >= 0``."""
    return RP.constant(1, 3) - _var(i) * _var(i)


def _face(i: int, value: int) -> list[RP]:
    """``w_i = value`` as two inequalities."""
    return [_var(i) - value, RP.constant(value, 3) - _var(i)]


@dataclass(frozen=True)
class Frame:
    """The affine frame ``s = A w + c`` of one tube (``A``, ``c`` binary fractions: module docstring).

    ``A = [[r_x, s_x, 0], [0, h_y, 0], [0, s_psi, r_psi]]`` in metres and radians per unit
    of w; ``c`` the tube's centre (m, m, rad).
    """

    A: tuple[tuple[float, ...], ...]
    c: tuple[float, ...]

    def __post_init__(self) -> None:
        a = np.asarray(self.A, dtype=float)
        if a.shape != (3, 3) or not np.all(np.isfinite(a)) or len(self.c) != 3:
            raise ValueError("frame: A must be 3 x 3 and c of length 3, finite")
        if a[1, 0] or a[1, 2] or a[0, 2] or a[2, 0]:
            raise ValueError("frame: A must have the form [[r_x, s_x, 0], [0, h_y, 0], [0, s_psi, r_psi]]")
        if not (a[0, 0] > 0 and a[1, 1] > 0 and a[2, 2] > 0):
            raise ValueError("frame: r_x, h_y and r_psi must be > 0")

    @property
    def matrix(self) -> FloatArray:
        """``A`` as an array."""
        return np.asarray(self.A, dtype=float)

    @property
    def center(self) -> FloatArray:
        """``c`` as an array."""
        return np.asarray(self.c, dtype=float)

    def to_w(self, states: FloatArray) -> FloatArray:
        """``(n, 3)`` states [m, m, rad] in the frame's w."""
        out = np.linalg.solve(self.matrix, (np.asarray(states, dtype=float) - self.center).T).T
        return np.asarray(out, dtype=np.float64)

    def to_s(self, w: FloatArray) -> FloatArray:
        """``(n, 3)`` points of w as states [m, m, rad]."""
        return np.asarray(w, dtype=float) @ self.matrix.T + self.center

    def exact(self) -> tuple[list[list[Fraction]], list[Fraction]]:
        """``A`` and ``c`` as exact rationals."""
        return [[to_rational(float(v)) for v in row] for row in self.A], [to_rational(float(v)) for v in self.c]

    def exact_inverse(self) -> list[list[Fraction]]:
        """``A^-1`` exactly (A is upper block-triangular as above)."""
        (rx, sx, _), (_, hy, _), (_, sp, rp) = self.exact()[0]
        z = Fraction(0)
        return [[1 / rx, -sx / (rx * hy), z], [z, 1 / hy, z], [z, -sp / (rp * hy), 1 / rp]]

    def s_polys(self) -> list[RP]:
        """The state coordinates as exact polynomials of w."""
        a, c = self.exact()
        return [sum((_var(i) * a[j][i] for i in range(3) if a[j][i]), RP.constant(c[j], 3)) for j in range(3)]

    def to_dict(self) -> dict[str, list]:
        """JSON-ready ``{"A", "c"}``."""
        return {"A": [list(r) for r in self.A], "c": list(self.c)}

    @classmethod
    def from_dict(cls, d: dict) -> Frame:
        """Inverse of :meth:`to_dict`."""
        return cls(tuple(tuple(float(v) for v in r) for r in d["A"]), tuple(float(v) for v in d["c"]))


def substitute(p: Polynomial | RP, lin: list[RP]) -> RP:
    """``p(lin[0], lin[1], lin[2])`` exactly."""
    pr = p if isinstance(p, RP) else RP.from_polynomial(p)
    powers: list[dict[int, RP]] = [{0: RP.constant(1, 3)} for _ in range(3)]

    def power(j: int, e: int) -> RP:
        if e not in powers[j]:
            powers[j][e] = power(j, e - 1) * lin[j]
        return powers[j][e]

    out = RP.zero(3)
    for exps, coef in pr.terms.items():
        term = RP.constant(coef, 3)
        for j, e in enumerate(exps):
            if e:
                term = term * power(j, e)
        out = out + term
    return out


def frame_map(src: Frame, dst: Frame) -> list[RP]:
    """``w_dst`` as exact affine polynomials of ``w_src`` (the same state)."""
    s = src.s_polys()
    inv = dst.exact_inverse()
    c = dst.exact()[1]
    return [sum(((s[i] - c[i]) * inv[j][i] for i in range(3) if inv[j][i]), RP.zero(3)) for j in range(3)]


@dataclass(frozen=True)
class Slab:
    """One slab of a chain: its tube's frame, the local psi' model and its band.

    ``model``: psi' [rad/s] as a polynomial in the frame's w. ``band`` [rad/s]: the
    trusted method's bound on |psi' true - model| (largest error on held-out samples of
    the tube); 0 for the paper method (the certificate is about the model).
    """

    frame: Frame
    model: Polynomial
    band: float = 0.0
    band_samples: int = 0


def slab_edges(scenario: Scenario, length: float) -> list[float]:
    """The y [m] of the slab faces: X0's bottom, X0's top + L, then every L m, the domain's top.

    Every edge is a multiple of :data:`QUANTUM` (the first rounded down, the others to the
    nearest, the last up), so consecutive slabs meet exactly.
    """
    ini, dom = scenario.initial_set, scenario.domain
    first = float(np.floor(ini.y[0] / QUANTUM) * QUANTUM)
    last = float(np.ceil(dom.y[1] / QUANTUM) * QUANTUM)
    edges = [first] + [_q(float(v)) for v in np.arange(ini.y[1] + length, dom.y[1], length)] + [last]
    edges = [e for i, e in enumerate(edges) if i == 0 or e > edges[i - 1]]
    if len(edges) > 2 and edges[-1] - edges[-2] < 0.5 * length:
        edges.pop(-2)
    return edges


def chain_faults(scenario: Scenario, frames: tuple[Frame, ...], piece: tuple[FloatArray, FloatArray],
                 more: Sequence[tuple[FloatArray, FloatArray]] = ()) -> list[str]:
    """What would break the chain argument in the frames' shape, checked exactly (empty: none).

    The piece is a box inside the domain (a piece of X0, or a seed beside it when the
    certified set is grown) and inside slab 0's tube, and so is each box of ``more`` (a
    joined piece's further boxes); each slab ends exactly where the next
    one starts; every tube's headings lie in [-HEADING_LIMIT, HEADING_LIMIT] rad. Where
    the piece lies does not matter to the chain argument (its cells are invariant
    whatever the piece).
    """
    out: list[str] = []
    dom = scenario.domain
    a0, c0 = frames[0].exact()
    inv = frames[0].exact_inverse()
    for i, box in enumerate((piece, *more)):
        lo, hi = (np.asarray(p, dtype=float) for p in box)
        which = "the piece" if not more else f"box {i} of the piece"
        if not (lo.shape == hi.shape == (3,) and np.all(lo >= dom.lower) and np.all(hi <= dom.upper)
                and np.all(lo < hi)):
            out.append(f"{which} is not a box inside the domain")
            continue
        for corner in piece_corners((lo, hi)):
            w = [sum(((to_rational(float(corner[m])) - c0[m]) * inv[j][m] for m in range(3)), Fraction(0))
                 for j in range(3)]
            if any(abs(v) > 1 for v in w):
                out.append(f"{which} is not inside slab 0's tube")
                break
    for k, fr in enumerate(frames):
        a, c = fr.exact()
        r = abs(a[2][1]) + abs(a[2][2])
        if not (c[2] - r >= -to_rational(HEADING_LIMIT) and c[2] + r <= to_rational(HEADING_LIMIT)):
            out.append(f"slab {k}: the tube's headings leave [-{HEADING_LIMIT}, {HEADING_LIMIT}] rad")
        if k + 1 < len(frames):
            an, cn = frames[k + 1].exact()
            if c[1] + a[1][1] != cn[1] - an[1][1]:
                out.append(f"slab {k}: the next slab does not start where this one ends")
    return out


def _propagate(scenario: Scenario, starts: FloatArray, y_top: float, dt: float = 0.01) -> tuple[FloatArray, FloatArray]:
    """True-loop RK4 runs from ``starts`` until y >= y_top or the domain's x range is left.

    Returns the states passed (``(m, 3)``) and the crossing states at ``y = y_top``.
    """
    cur = np.asarray(starts, dtype=float).copy()
    seen, cross = [cur.copy()], []
    dom = scenario.domain
    steps = int(math.ceil(4 * (dom.y[1] - dom.y[0]) / (scenario.aircraft.speed * dt))) + 10
    for _ in range(steps):
        if not len(cur):
            break
        nxt = _rk4_step(scenario, cur, dt)
        done = nxt[:, 1] >= y_top
        if np.any(done):
            a, b = cur[done], nxt[done]
            cross.append(a + ((y_top - a[:, 1]) / (b[:, 1] - a[:, 1]))[:, None] * (b - a))
        out = (nxt[:, 0] < dom.x[0]) | (nxt[:, 0] > dom.x[1])
        keep = ~done & ~out
        seen.append(nxt[keep])
        cur = nxt[keep]
    return np.concatenate(seen), (np.concatenate(cross) if cross else np.zeros((0, 3)))


def _fit_frame(states: FloatArray, a: float, b: float, margin: tuple[float, float]) -> Frame:
    cy, hy = (a + b) / 2, (b - a) / 2
    t = (states[:, 1] - cy) / hy
    design = np.column_stack([np.ones_like(t), t])
    cx = np.linalg.lstsq(design, states[:, 0], rcond=None)[0]
    cp = np.linalg.lstsq(design, states[:, 2], rcond=None)[0]
    rx = float(np.max(np.abs(states[:, 0] - design @ cx))) + margin[0]
    rp = float(np.max(np.abs(states[:, 2] - design @ cp))) + margin[1]
    return Frame(((_up(rx), _q(cx[1]), 0.0), (0.0, hy, 0.0), (0.0, _q(cp[1]), _up(rp))), (_q(cx[0]), cy, _q(cp[0])))


def piece_corners(piece: tuple[FloatArray, FloatArray]) -> FloatArray:
    """The 8 corners ``(8, 3)`` of the box ``(lower, upper)``."""
    lo, hi = piece
    return np.array(np.meshgrid(*[[lo[j], hi[j]] for j in range(3)], indexing="ij")).reshape(3, -1).T


def _starts(boxes: Sequence[tuple[FloatArray, FloatArray]], runs: int,
            rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """Uniform starts of a union of disjoint boxes (``runs``, shared by volume, at least 10 each); their corners."""
    arr = [(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)) for lo, hi in boxes]
    corners = np.concatenate([piece_corners(b) for b in arr])
    if len(arr) == 1:
        return np.concatenate([rng.uniform(arr[0][0], arr[0][1], size=(runs, 3)), corners]), corners
    vols = np.array([float(np.prod(hi - lo)) for lo, hi in arr])
    per = [max(int(round(runs * v / vols.sum())), 10) for v in vols]
    return np.concatenate([rng.uniform(lo, hi, size=(n, 3)) for (lo, hi), n in zip(arr, per, strict=True)]
                          + [corners]), corners


def slab_states(scenario: Scenario, piece: tuple[FloatArray, FloatArray], length: float, runs: int,
                rng: np.random.Generator,
                more: Sequence[tuple[FloatArray, FloatArray]] = ()) -> Iterator[tuple[float, float, FloatArray]]:
    """Per slab: its faces' y [m] and the true-loop states ``(m, 3)`` in it.

    The runs start from ``runs`` uniform states of ``piece`` and its 8 corners (slab 0 also
    holds the corners themselves); with ``more`` (a joined piece's further boxes), from
    the union: the runs shared by volume, and every box's corners. Stops at the first slab
    with fewer than 10 states, or after the last slab any run reaches (every run has left
    the domain's x range).
    """
    cur, corners = _starts((piece, *more), runs, rng)
    edges = slab_edges(scenario, length)
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        seen, cross = _propagate(scenario, cur, b)
        st = np.concatenate([seen, cur] + ([corners] if k == 0 else []))
        st = st[(st[:, 1] >= a - 1e-9) & (st[:, 1] <= b + 1e-9)]
        if len(st) < 10:
            return
        yield a, b, st
        if not len(cross):
            return
        cur = cross


TUBE_SHAPES = ("fitted", "faces", "joined")
"""The tube shapes of :func:`plan_frames`."""


def hold_faces(frames: Sequence[Frame]) -> tuple[Frame, ...]:
    """Widen each tube (r_x, r_psi) until its lower face holds the upper face of the tube below.

    On the face y_k between slabs k-1 and k, the tube below spans ``x_c(y_k) +- r_x`` and
    ``psi_c(y_k) +- r_psi`` with its own centre lines, the tube above its own; each width of
    tube k grows (in multiples of :data:`QUANTUM`, so exactly) to the larger distance from
    its centre to the ends of tube k-1's interval. The hand-over then never asks a
    certified set to leave part of the face below: a sublevel set cannot shrink along x,
    where flight is neutral (docs/results.md, "Tubes that hold the face below").
    """
    out = list(frames[:1])
    for f in frames[1:]:
        below, a = out[-1].matrix, f.matrix
        cb, c = out[-1].center, f.center
        widths = []
        for row in (0, 2):  # x, psi: centre and half-width on the shared face (t = +1 below, -1 above)
            mid_below, mid = cb[row] + below[row, 1], c[row] - a[row, 1]
            need = max(abs(mid_below - below[row, row] - mid), abs(mid_below + below[row, row] - mid))
            widths.append(max(float(a[row, row]), float(np.ceil(need / QUANTUM - 1e-9) * QUANTUM)))
        out.append(Frame(((widths[0], f.A[0][1], 0.0), f.A[1], (0.0, f.A[2][1], widths[1])), f.c))
    return tuple(out)


def _joined_frames(data: Sequence[tuple[float, float, FloatArray]], margin: tuple[float, float]) -> tuple[Frame, ...]:
    """Tubes whose centre lines x_c(y), psi_c(y) are one continuous piecewise-linear function of y.

    ``data``: per slab, its faces' y [m] and its runs' states ``(m, 3)`` [m, m, rad]
    (:func:`slab_states`); ``margin``: added to the widths [m, rad].

    The centre line's values at the slab faces (multiples of 2 :data:`QUANTUM`, so every
    slab's centre and slope are multiples of QUANTUM and consecutive slabs meet exactly)
    are fitted by least squares to every slab's states at once, each slab weighted equally;
    each width is the runs' largest distance from it plus ``margin``. Then
    :func:`hold_faces` adds no mismatch of centres: it only keeps the widths from shrinking.
    """
    n = len(data)
    rows, xs, psis = [], [], []
    for k, (a, b, st) in enumerate(data):
        t = (st[:, 1] - (a + b) / 2) / ((b - a) / 2)
        hat = np.zeros((len(st), n + 1))
        hat[:, k], hat[:, k + 1] = (1 - t) / 2, (1 + t) / 2
        w = 1.0 / math.sqrt(len(st))
        rows.append(w * hat)
        xs.append(w * st[:, 0])
        psis.append(w * st[:, 2])
    design, step = np.concatenate(rows), 2 * QUANTUM
    mx, mp = (np.round(np.linalg.lstsq(design, np.concatenate(v), rcond=None)[0] / step) * step for v in (xs, psis))
    out = []
    for k, (a, b, st) in enumerate(data):
        cy, hy = (a + b) / 2, (b - a) / 2
        t = (st[:, 1] - cy) / hy
        cx, sx = (mx[k] + mx[k + 1]) / 2, (mx[k + 1] - mx[k]) / 2  # exact: halves of multiples of 1/32
        cp, sp = (mp[k] + mp[k + 1]) / 2, (mp[k + 1] - mp[k]) / 2
        rx = float(np.max(np.abs(st[:, 0] - cx - sx * t))) + margin[0]
        rp = float(np.max(np.abs(st[:, 2] - cp - sp * t))) + margin[1]
        out.append(Frame(((_up(rx), float(sx), 0.0), (0.0, hy, 0.0), (0.0, float(sp), _up(rp))),
                         (float(cx), cy, float(cp))))
    return tuple(out)


def _up(v: float) -> float:
    """``v`` rounded up to a positive multiple of :data:`QUANTUM`."""
    return max(float(np.ceil(v / QUANTUM) * QUANTUM), QUANTUM)


def plan_tubes(scenario: Scenario, piece: tuple[FloatArray, FloatArray], length: float,
               margin: tuple[float, float], runs: int, rng: np.random.Generator,
               shapes: Sequence[str] = TUBE_SHAPES,
               more: Sequence[tuple[FloatArray, FloatArray]] = ()) -> dict[str, tuple[Frame, ...]]:
    """The tubes of each of ``shapes``, all shaped by the same true-loop runs (:func:`plan_frames`).

    ``length``: slab length [m]; ``margin``: widths beyond the runs [m, rad]; ``runs``: uniform
    starts of ``piece`` (plus its corners). The draws from ``rng`` are those of :func:`slab_states`
    alone, whatever the shapes. ``more``: a joined piece's further boxes (:func:`slab_states`).
    """
    bad = [s for s in shapes if s not in TUBE_SHAPES]
    if bad:
        raise ValueError(f"tube shape must be one of {TUBE_SHAPES}, got {bad[0]!r}")
    data = list(slab_states(scenario, piece, length, runs, rng, more))
    fitted = tuple(_fit_frame(st, a, b, margin) for a, b, st in data)
    build = {"fitted": lambda: fitted, "faces": lambda: hold_faces(fitted),
             "joined": lambda: hold_faces(_joined_frames(data, margin)) if data else ()}
    return {s: build[s]() for s in shapes}


def plan_frames(scenario: Scenario, piece: tuple[FloatArray, FloatArray], length: float,
                margin: tuple[float, float], runs: int, rng: np.random.Generator,
                shape: str = "fitted", more: Sequence[tuple[FloatArray, FloatArray]] = ()) -> tuple[Frame, ...]:
    """One frame per slab, fitted to true-loop runs from ``runs`` uniform starts of ``piece`` and its corners.

    The chain ends early where every run has left the domain's x range (:func:`slab_states`).
    ``shape``: ``"fitted"``, each tube the runs' box in its slab plus ``margin``; ``"faces"``,
    those tubes widened by :func:`hold_faces`; ``"joined"``, tubes whose centre lines are
    continuous across the faces and whose widths never shrink (:func:`_joined_frames`), so
    that each lower face holds the face below with nothing added for a mismatch of centres.
    ``more``: a joined piece's further boxes (:func:`slab_states`).
    """
    return plan_tubes(scenario, piece, length, margin, runs, rng, (shape,), more)[shape]


def tube_samples(scenario: Scenario, frame: Frame, n: int, rng: np.random.Generator,
                 collar: float) -> tuple[FloatArray, FloatArray]:
    """Up to ``n`` uniform points of the tube inside the domain's x range and outside the grown obstacles: (w, s)."""
    dom = scenario.domain
    got_w, got_s, count = [], [], 0
    for _ in range(20):
        w = rng.uniform(-1, 1, size=(4 * n, 3))
        s = frame.to_s(w)
        keep = (s[:, 0] >= dom.x[0]) & (s[:, 0] <= dom.x[1])
        for poly in scenario.polygons:
            keep &= distance_to_polygon(s[:, :2], poly) > collar
        got_w.append(w[keep])
        got_s.append(s[keep])
        count += int(keep.sum())
        if count >= n:
            break
    return np.concatenate(got_w)[:n], np.concatenate(got_s)[:n]


def fit_slab(scenario: Scenario, frame: Frame, degree: int, samples: int, collar: float,
             rng: np.random.Generator, band: bool) -> Slab:
    """Least-squares psi' model of ``degree`` on the tube, and its band on as many held-out samples.

    The band is the largest |error| on the held-out samples: with confidence 0.95, at least
    a fraction ``1 - ln(20) / samples`` of the tube (outside the grown obstacles) has a
    smaller error, the statement of the global trusted method's band.
    """
    w, s = tube_samples(scenario, frame, samples, rng, collar)
    wt, st = tube_samples(scenario, frame, samples, rng, collar)
    mons = monomial_exponents(3, degree)
    coef = np.linalg.lstsq(vandermonde(w, mons), closed_loop_field(scenario, s)[:, 2], rcond=None)[0]
    model = Polynomial(mons, np.asarray(coef, dtype=np.float64))
    err = float(np.max(np.abs(model.evaluate(wt) - closed_loop_field(scenario, st)[:, 2]))) if len(wt) else math.inf
    return Slab(frame, model, err if band else 0.0, len(wt) if band else 0)


def slab_field(scenario: Scenario, slab: Slab, trig_degrees: tuple[int, int]) -> tuple[tuple[Polynomial, ...],
                                                                                     tuple[float, ...]]:
    """The w rates (binary64 polynomials) and their disturbance bounds (interpolation, band, rounding)."""
    fr = slab.frame
    v = scenario.aircraft.speed
    p_lo, p_hi = heading_range(fr)
    pc, ph = (p_lo + p_hi) / 2, (p_hi - p_lo) / 2
    sin_p, sin_e = trig_interpolant("sin", pc, ph, int(trig_degrees[0]))
    cos_p, cos_e = trig_interpolant("cos", pc, ph, int(trig_degrees[1]))
    s = fr.s_polys()
    zp = [RP.zero(3), RP.zero(3), (s[2] - to_rational(pc)) * (1 / to_rational(ph))]
    rates_s = [substitute(sin_p, zp) * to_rational(-v), substitute(cos_p, zp) * to_rational(v),
               RP.from_polynomial(slab.model)]
    inv = fr.exact_inverse()
    rates = tuple(to_polynomial(sum((rates_s[i] * inv[j][i] for i in range(3) if inv[j][i]), RP.zero(3)))
                  for j in range(3))
    err = np.array([v * sin_e, v * cos_e, slab.band])
    bounds = np.abs(np.array([[float(x) for x in row] for row in inv])) @ err
    return rates, tuple(float(b) * (1 + 1e-12) + ROUNDING_SLACK for b in bounds)


def _near(scenario: Scenario, frame: Frame, index: int, collar: float) -> bool:
    """Whether obstacle ``index`` grown by the collar may meet the tube (vertex-based bound, generous)."""
    corners = frame.to_s(piece_corners((np.full(3, -1.0), np.full(3, 1.0))))[:, :2]
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    v = np.asarray(scenario.obstacles[index].vertices, dtype=float)
    grow = collar + scenario.obstacles[index].position_uncertainty + 1e-6
    return bool(np.all(v.max(axis=0) + grow >= lo) and np.all(v.min(axis=0) - grow <= hi))


def slab_sets(scenario: Scenario, frames: tuple[Frame, ...], k: int, piece: tuple[FloatArray, FloatArray] | None,
              collar: float, more: Sequence[tuple[FloatArray, FloatArray]] = ()) -> dict[str, object]:
    """The exact sets of slab ``k`` (see the module docstring), all in slab k's w.

    Keys: ``"initial"`` (slab 0: the piece; else None), ``"more_initial"`` (slab 0: a
    list with the set of each box of ``more``, a joined piece's further boxes; else
    empty), ``"unsafe"`` (a list of
    pieces, each a list of set polynomials), ``"domain"`` (the tube), ``"handover"`` (the
    top face inside the next tube, or None for the last slab) and ``"next"`` (``w_{k+1}``
    as polynomials of ``w_k``, or None). ``"labels"``: a name per unsafe piece.
    """
    fr, dom = frames[k], scenario.domain
    s = fr.s_polys()
    xdom = [s[0] - to_rational(dom.x[0]), to_rational(dom.x[1]) - s[0]]
    unsafe = [_face(0, -1) + [_unit(1), _unit(2)] + xdom, _face(0, 1) + [_unit(1), _unit(2)] + xdom,
              _face(2, -1) + [_unit(0), _unit(1)] + xdom, _face(2, 1) + [_unit(0), _unit(1)] + xdom]
    labels = ["face u=-1", "face u=+1", "face v=-1", "face v=+1"]
    nxt = handover = None
    a_ex, c_ex = fr.exact()
    if k + 1 == len(frames) and c_ex[1] + a_ex[1][1] < to_rational(float(dom.y[1])):
        unsafe.append(_face(1, 1) + [_unit(0), _unit(2)] + xdom)
        labels.append("top face (the chain ends below the domain's top)")
    if k + 1 < len(frames):
        nxt = frame_map(fr, frames[k + 1])
        top = _face(1, 1) + [_unit(0), _unit(2)]
        for j, name in ((0, "u"), (2, "v")):
            unsafe.append(top + [nxt[j] - 1] + xdom)
            unsafe.append(top + [-nxt[j] - 1] + xdom)
            labels += [f"top outside next {name}>1", f"top outside next {name}<-1"]
        handover = top + [_unit_of(nxt[0]), _unit_of(nxt[2])]
    for i, ob in enumerate(scenario.obstacles):
        if not _near(scenario, fr, i, collar):
            continue
        ex = exact_obstacle_sets(scenario, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), i, collar=collar)
        edges = ex["unsafe"][:len(ob.vertices)]
        unsafe.append([substitute(g, s) for g in edges] + [_unit(0), _unit(1), _unit(2)])
        labels.append(f"obstacle {i}")
    def box_set(box: tuple[FloatArray, FloatArray]) -> list[RP]:
        lo, hi = box
        return [(s[j] - to_rational(float(lo[j]))) * (to_rational(float(hi[j])) - s[j]) for j in range(3)]

    first = k == 0 and piece is not None
    return {"initial": box_set(piece) if first else None,  # type: ignore[arg-type]
            "more_initial": [box_set(b) for b in more] if first else [], "unsafe": unsafe, "labels": labels,
            "domain": [_unit(0), _unit(1), _unit(2)], "handover": handover, "next": nxt}


def _unit_of(p: RP) -> RP:
    return RP.constant(1, 3) - p * p


INITIAL_MARGIN = 0.0
"""``B_0 <= -INITIAL_MARGIN`` on the piece. A positive margin (1e-3, 1e-2) made Clarabel stop on
numerical errors in the toy chain of the tests, so it is 0; the barriers written in z are
rounded upwards by a tiny bound, and the file checker re-tests X0's coverage on fresh samples."""

HEADING_LIMIT = 1.5
"""Every tube's heading range must lie in [-HEADING_LIMIT, HEADING_LIMIT] rad (so y' > 0: y is a clock)."""


def heading_range(frame: Frame) -> tuple[float, float]:
    """The tube's psi range [rad] (over the corners of the cube)."""
    corners = frame.to_s(piece_corners((np.full(3, -1.0), np.full(3, 1.0))))
    return float(corners[:, 2].min()), float(corners[:, 2].max())


def slab_problem(scenario: Scenario, slab: Slab, sets: dict[str, object], degree: int,
                 trig_degrees: tuple[int, int], gram_margin: float) -> BarrierProblem:
    """Slab k's conditions as a :class:`~uavcert.problem.BarrierProblem` (binary64 sets; initial only for slab 0).

    Raises ValueError when the tube's heading range leaves [-1.5, 1.5] rad: there y' > 0
    (no trajectory leaves a slab through its bottom) is not guaranteed.
    """
    lo, hi = heading_range(slab.frame)
    if lo < -HEADING_LIMIT or hi > HEADING_LIMIT:
        raise ValueError(f"tube heading range [{lo:.2f}, {hi:.2f}] rad leaves [-{HEADING_LIMIT}, {HEADING_LIMIT}]")
    rates, dist = slab_field(scenario, slab, trig_degrees)
    fl = lambda ps: tuple(to_polynomial(g) for g in ps)  # noqa: E731
    unsafe = sets["unsafe"]
    assert isinstance(unsafe, list)
    initial = sets["initial"]
    more = sets.get("more_initial") or []
    assert isinstance(more, list)
    return BarrierProblem(variables=("u", "t", "v"), field=rates, initial=fl(initial) if initial else (),
                          extra_initial=tuple(fl(m) for m in more),
                          unsafe=fl(unsafe[0]), extra_unsafe=tuple(fl(u) for u in unsafe[1:]),
                          domain=(fl(sets["domain"]),), degree=degree, disturbance=dist,  # type: ignore[arg-type]
                          gram_margin=gram_margin, initial_margin=INITIAL_MARGIN)


def handover_target(barrier: Polynomial | RP, next_barrier: Polynomial | RP, nxt: list[RP]) -> RP:
    """``B_k - B_{k+1}(w_{k+1}(w_k))`` exactly, in slab k's w."""
    b = barrier if isinstance(barrier, RP) else RP.from_polynomial(barrier)
    return b - substitute(next_barrier, nxt)
