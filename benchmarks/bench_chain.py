"""A sequential SOS chain of slab barriers on forests: how far does it get? (issue 16)

The sound version of the sampled slab test (``bench_slabs.py``): real SOS programs with
hand-over by set containment, solved slab after slab. For each forest and each piece of
the initial set X0 (``--pieces``: the whole X0 and a small piece in its centre):

1. The flight is cut into slabs in y (slab 0 from X0's bottom to X0's top + L, then L
   metres each, to the domain's top). Slab k has a *sheared tube* W_k: centre lines
   x_c(y), psi_c(y) fitted (least squares, linear in y) to true-loop states in the slab,
   half-widths the largest residual plus a margin (0.2 m, 0.06 rad); local coordinates
   w = (u, t, v) in [-1, 1]^3 with x = x_c(y) + r_x u, y = c_y + h_y t, psi = psi_c(y) +
   r_psi v (an affine frame with dyadic entries, so every set is exact in rationals).
   The states come from runs of the true loop from 300 starts of the piece (and its
   corners), and from 300 states of the certified entry set of the slab, run through it.
2. A local model of psi' (a polynomial of degree ``--model-degree`` in w, least squares on
   3,000 true-field samples of W_k outside the obstacles grown by the 1.5 m collar) and
   its band (largest |error| on 3,000 held-out samples, the trusted method's statistic).
   Kinematics are exact: sin and cos as Chebyshev interpolants over the tube's psi range
   with rigorous error bounds, as disturbances. ``paper``: the certificate is about the
   model (band 0); ``trusted``: psi' may be anywhere in model +- band.
3. The SOS program of slab k (``uavcert.problem.BarrierProblem``, degree ``--degree``,
   Clarabel): B_k <= 0 on the entry set (slab 0: the piece of X0; slab k: the states of
   the face t = -1 where B_{k-1} <= 0, B_{k-1} rewritten exactly in slab k's frame);
   B_k >= 1 on the tube's four sideways faces (inside the domain's x range: leaving the
   x-y box is a safe exit) and on every grown obstacle that meets the tube; dB_k/dt <= 0
   on the tube for the field with its disturbances. With ``--exit-ellipse RHO`` also
   B_k >= 1 on the part of the top face outside an ellipse in (x, psi) around the
   crossing states of the runs from the piece, scaled by RHO (a tightness constraint on
   the exit set). A chain stops at its first slab without a solution (no exact proof is
   run here: this measures where the chain breaks, not what it proves).

Prints per forest, piece, method: slabs passed / slabs to the top, the y [m] reached, the
tube half-widths r_x [m] and r_psi [rad] of the first and the last slab tried, the largest
band [rad/s], the fraction of the exit face that the last certified slab lets through,
and the time. The last column is the time per slab over the time of slab 0's program with
the constant field (0, v, 0) solved in the same process (the baseline).

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_chain.py [--quick] [--markdown]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, field

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from uavcert.barrier import search_barrier  # noqa: E402
from uavcert.forests import random_forest  # noqa: E402
from uavcert.geometry import distance_to_polygon  # noqa: E402
from uavcert.polynomial import Polynomial, monomial_exponents, vandermonde  # noqa: E402
from uavcert.problem import BarrierProblem, SearchStatus  # noqa: E402
from uavcert.rational import RationalPolynomial, to_polynomial, to_rational  # noqa: E402
from uavcert.samples import trig_interpolant  # noqa: E402
from uavcert.scenario import Scenario, load_scenario  # noqa: E402
from uavcert.sets import exact_obstacle_sets  # noqa: E402
from uavcert.simulate import _rk4_step, closed_loop_field  # noqa: E402

FORESTS = ["forest3", "forest3-straddled", "3:1", "3:2", "4:2", "4:5", "4:7", "5:3", "5:4", "6:4", "6:8", "6:9"]
QUICK = ["forest3", "4:7", "3:2"]
Q = 1 / 64  # frame entries are multiples of Q (exact binary fractions)
COLLAR = 1.5


def dyadic(x: float) -> float:
    return float(np.round(x / Q) * Q)


class Frame:
    """s = A w + c, A rows: x = c0 + A00 u + A01 t ; y = c1 + A11 t ; psi = c2 + A21 t + A22 v."""

    def __init__(self, A, c):
        self.A = np.array(A, float)
        self.c = np.array(c, float)
        self.Ai = np.linalg.inv(self.A)
        self.Aq = [[to_rational(float(a)) for a in row] for row in self.A]
        self.cq = [to_rational(float(a)) for a in self.c]

    def to_w(self, s):
        return (np.asarray(s) - self.c) @ self.Ai.T

    def to_s(self, w):
        return np.asarray(w) @ self.A.T + self.c

    def s_polys(self):
        """s_j as RationalPolynomials in w."""
        W = [RationalPolynomial.variable(i, 3) for i in range(3)]
        out = []
        for j in range(3):
            p = RationalPolynomial.constant(self.cq[j], 3)
            for i in range(3):
                if self.Aq[j][i]:
                    p = p + W[i] * self.Aq[j][i]
            out.append(p)
        return out

    def inv_exact(self):
        # exact inverse of A (3x3 rationals) via adjugate
        a = self.Aq
        det = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
               + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
        cof = [[None] * 3 for _ in range(3)]
        for i in range(3):
            for j in range(3):
                m = [[a[r][cc] for cc in range(3) if cc != j] for r in range(3) if r != i]
                cof[i][j] = (-1) ** (i + j) * (m[0][0] * m[1][1] - m[0][1] * m[1][0])
        return [[cof[j][i] / det for j in range(3)] for i in range(3)]


def subst(p, lin):
    """p(lin[0], lin[1], lin[2]) with lin RationalPolynomials."""
    k = 3
    out = RationalPolynomial.zero(k)
    cache = [{0: RationalPolynomial.constant(1, k)} for _ in range(k)]

    def power(j, e):
        if e not in cache[j]:
            cache[j][e] = power(j, e - 1) * lin[j]
        return cache[j][e]
    pr = p if isinstance(p, RationalPolynomial) else RationalPolynomial.from_polynomial(p)
    for exps, coef in pr.terms.items():
        term = RationalPolynomial.constant(coef, k)
        for j, e in enumerate(exps):
            if e:
                term = term * power(j, e)
        out = out + term
    return out


def reframe(B, f_from, f_to):
    """B(w_from) as a polynomial of w_to, exactly."""
    s = f_to.s_polys()
    Ai = f_from.inv_exact()
    lin = []
    for j in range(3):
        p = RationalPolynomial.zero(3)
        for i in range(3):
            if Ai[j][i]:
                p = p + (s[i] - f_from.cq[i]) * Ai[j][i]
        lin.append(p)
    return subst(B, lin)


def var(i):
    return RationalPolynomial.variable(i, 3)


def one():
    return RationalPolynomial.constant(1, 3)


def unit(i):
    return one() - var(i) * var(i)


def face(i, val):
    return [var(i) - val, RationalPolynomial.constant(val, 3) - var(i)]


def propagate(sc, pts, y_top):
    cur = pts.copy()
    alive = np.ones(len(cur), dtype=bool)
    seen = [cur.copy()]
    cross = []
    dom = sc.domain
    for _ in range(3000):
        prev = cur[alive]
        nxt = _rk4_step(sc, prev, 0.01)
        done = nxt[:, 1] >= y_top
        if np.any(done):
            a, b = prev[done], nxt[done]
            w = ((y_top - a[:, 1]) / (b[:, 1] - a[:, 1]))[:, None]
            cross.append(a + w * (b - a))
        out = (nxt[:, 0] < dom.x[0]) | (nxt[:, 0] > dom.x[1])
        seen.append(nxt[~done & ~out])
        idx = np.nonzero(alive)[0]
        cur[idx] = nxt
        alive[idx[done | out]] = False
        if not alive.any():
            break
    return np.concatenate(seen), (np.concatenate(cross) if cross else np.zeros((0, 3)))


def make_frame(states, a, b, margin):
    cy, hy = (a + b) / 2, (b - a) / 2
    t = (states[:, 1] - cy) / hy
    X = np.column_stack([np.ones_like(t), t])
    cx = np.linalg.lstsq(X, states[:, 0], rcond=None)[0]
    cp = np.linalg.lstsq(X, states[:, 2], rcond=None)[0]
    rx = np.max(np.abs(states[:, 0] - X @ cx)) + margin[0]
    rp = np.max(np.abs(states[:, 2] - X @ cp)) + margin[2]
    A = [[dyadic(rx) or Q, dyadic(cx[1]), 0.0], [0.0, hy, 0.0], [0.0, dyadic(cp[1]), dyadic(rp) or Q]]
    c = [dyadic(cx[0]), cy, dyadic(cp[0])]
    return Frame(A, c)


def cube_samples(rng, n):
    return rng.uniform(-1, 1, size=(n, 3))


def fit_band(sc, fr, deg, collar, rng, n=3000):
    dom = sc.domain

    def draw(m):
        w = cube_samples(rng, 4 * m)
        s = fr.to_s(w)
        keep = (s[:, 0] >= dom.x[0]) & (s[:, 0] <= dom.x[1])
        d = np.full(len(s), np.inf)
        for poly in sc.polygons:
            d = np.minimum(d, distance_to_polygon(s[:, :2], poly))
        keep &= d > collar
        return w[keep][:m], s[keep][:m]
    w, s = draw(n)
    wt, st = draw(n)
    mons = monomial_exponents(3, deg)
    coef, *_ = np.linalg.lstsq(vandermonde(w, mons), closed_loop_field(sc, s)[:, 2], rcond=None)
    err = vandermonde(wt, mons) @ coef - closed_loop_field(sc, st)[:, 2]
    return Polynomial(mons, coef), float(np.max(np.abs(err)))


def field_polys(sc, fr, model, band):
    """w' = A^-1 s' with s' = (-v sinP, v cosP, m) and the disturbance bounds of w'."""
    v = sc.aircraft.speed
    corners = fr.to_s(np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T)
    plo, phi = corners[:, 2].min(), corners[:, 2].max()
    pc, ph = (plo + phi) / 2, (phi - plo) / 2
    sin_p, sin_e = trig_interpolant("sin", pc, ph, 3)
    cos_p, cos_e = trig_interpolant("cos", pc, ph, 2)
    # z_psi = (psi(w) - pc)/ph
    s = fr.s_polys()
    zp = (s[2] - to_rational(pc)) * (1 / to_rational(ph))
    lin = [RationalPolynomial.zero(3), RationalPolynomial.zero(3), zp]
    sinw, cosw = subst(sin_p, lin), subst(cos_p, lin)
    sdot = [sinw * to_rational(-v), cosw * to_rational(v), RationalPolynomial.from_polynomial(model)]
    Ai = fr.inv_exact()
    wdot = []
    for j in range(3):
        p = RationalPolynomial.zero(3)
        for i in range(3):
            if Ai[j][i]:
                p = p + sdot[i] * Ai[j][i]
        wdot.append(to_polynomial(p))
    e = np.array([v * sin_e, v * cos_e, band])
    dist = tuple(float(x) for x in np.abs(fr.Ai) @ e)
    return tuple(wdot), dist


def ellipse_piece(pts, fr, rho, delta):
    q = pts[:, [0, 2]]
    mu = q.mean(0)
    S = np.cov(q.T) + np.diag([delta[0] ** 2, delta[2] ** 2])
    Si = np.linalg.inv(S)
    r2 = float(np.max(np.einsum("ni,ij,nj->n", q - mu, Si, q - mu)))
    A = Si / (rho ** 2 * r2)
    s = fr.s_polys()
    ex = s[0] - to_rational(float(mu[0]))
    ep = s[2] - to_rational(float(mu[1]))
    g = (ex * ex * to_rational(float(A[0, 0])) + ex * ep * to_rational(float(2 * A[0, 1]))
         + ep * ep * to_rational(float(A[1, 1])) - 1)
    return g, (mu, A)


def in_ellipse(pts, ell):
    mu, A = ell
    q = pts[:, [0, 2]] - mu
    return np.einsum("ni,ij,nj->n", q, A, q) <= 1




@dataclass
class Chain:
    passed: int = 0
    total: int = 0
    y_reached: float = float("nan")
    rx: list[float] = field(default_factory=list)
    rp: list[float] = field(default_factory=list)
    bands: list[float] = field(default_factory=list)
    exit_fraction: float = float("nan")
    seconds: list[float] = field(default_factory=list)
    baseline: float = float("nan")


def slab_edges(sc: Scenario, length: float) -> list[float]:
    ini, dom = sc.initial_set, sc.domain
    edges = [ini.y[0]] + list(np.arange(ini.y[1] + length, dom.y[1], length)) + [dom.y[1]]
    if edges[-1] - edges[-2] < 0.5 * length:
        edges.pop(-2)
    return edges


def slab_problem(sc, fr, entry, unsafe, model, band, degree, constant_field=False) -> BarrierProblem:
    if constant_field:
        v = sc.aircraft.speed
        f = [to_polynomial(RationalPolynomial.constant(to_rational(float(fr.Ai[j, 1] * v)), 3)) for j in range(3)]
        field_, dist = tuple(f), ()
    else:
        field_, dist = field_polys(sc, fr, model, band)
    fl = lambda ps: tuple(to_polynomial(q) for q in ps)  # noqa: E731
    return BarrierProblem(variables=("u", "t", "v"), field=field_, initial=fl(entry), unsafe=fl(unsafe[0]),
                          extra_unsafe=tuple(fl(u) for u in unsafe[1:]),
                          domain=((to_polynomial(unit(0)), to_polynomial(unit(1)), to_polynomial(unit(2))),),
                          degree=degree, disturbance=dist)


def obstacle_pieces(sc, fr, s, rng):
    out = []
    probe = fr.to_s(cube_samples(rng, 20000))
    for i, ob in enumerate(sc.obstacles):
        d = distance_to_polygon(probe[:, :2], sc.polygons[i])
        if not np.any(d <= COLLAR + 0.5):
            continue
        ex = exact_obstacle_sets(sc, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), i, collar=COLLAR)
        out.append([subst(g, s) for g in ex["unsafe"][:len(ob.vertices)]] + [unit(0), unit(1), unit(2)])
    return out


def run_chain(sc: Scenario, piece: tuple[np.ndarray, np.ndarray], method: str, length: float, degree: int,
              model_degree: int, rho: float | None, margin=(0.2, 0.0, 0.06), delta=(0.05, 0.0, 0.02)) -> Chain:
    dom = sc.domain
    rng = np.random.default_rng(0)
    p_lo, p_hi = piece
    edges = slab_edges(sc, length)
    ch = Chain(total=len(edges) - 1)
    corners = np.array(np.meshgrid(*[[p_lo[j], p_hi[j]] for j in range(3)], indexing="ij")).reshape(3, -1).T
    runs = np.concatenate([rng.uniform(p_lo, p_hi, size=(300, 3)), corners])
    entry_pts = runs.copy()
    prev = None
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        t0 = time.perf_counter()
        seen_r, cross_r = propagate(sc, runs, b)
        seen_e, _ = propagate(sc, entry_pts, b)
        states = np.concatenate([seen_r, seen_e, runs, entry_pts] + ([corners] if k == 0 else []))
        states = states[(states[:, 1] >= a - 1e-9) & (states[:, 1] <= b + 1e-9)]
        fr = make_frame(states, a, b, margin)
        s = fr.s_polys()
        if k == 0:
            entry = [(s[j] - to_rational(float(p_lo[j]))) * (to_rational(float(p_hi[j])) - s[j]) for j in range(3)]
        else:
            entry = [-reframe(prev[1], prev[0], fr)] + face(1, -1) + [unit(0), unit(2)]
        xdom = [s[0] - to_rational(dom.x[0]), to_rational(dom.x[1]) - s[0]]
        unsafe = [face(0, -1) + [unit(1), unit(2)] + xdom, face(0, 1) + [unit(1), unit(2)] + xdom,
                  face(2, -1) + [unit(0), unit(1)] + xdom, face(2, 1) + [unit(0), unit(1)] + xdom]
        last = b >= dom.y[1]
        if rho is not None and not last and len(cross_r) > 3:
            g, _ = ellipse_piece(cross_r, fr, rho, delta)
            unsafe.append(face(1, 1) + [g, unit(0), unit(2)] + xdom)
        unsafe += obstacle_pieces(sc, fr, s, rng)
        model, band = fit_band(sc, fr, model_degree, COLLAR, rng)
        if method == "paper":
            band = 0.0
        prob = slab_problem(sc, fr, entry, unsafe, model, band, degree)
        if k == 0:
            tb = time.perf_counter()
            search_barrier(slab_problem(sc, fr, entry, unsafe, model, band, degree, constant_field=True))
            ch.baseline = time.perf_counter() - tb
        sol = search_barrier(prob)
        ch.seconds.append(time.perf_counter() - t0)
        ch.rx.append(float(fr.A[0, 0]))
        ch.rp.append(float(fr.A[2, 2]))
        ch.bands.append(band)
        if sol.status is not SearchStatus.FOUND or sol.barrier is None:
            ch.y_reached = a
            return ch
        ch.passed += 1
        ch.y_reached = b
        if last:
            return ch
        wf = np.column_stack([rng.uniform(-1, 1, 40000), np.ones(40000), rng.uniform(-1, 1, 40000)])
        ok = sol.barrier.evaluate(wf) <= 0
        ch.exit_fraction = float(ok.mean())
        if not ok.any():
            return ch
        entry_pts = fr.to_s(wf[ok][:300])
        runs = cross_r
        prev = (fr, sol.barrier)
    return ch


def scenario(name: str) -> Scenario:
    if ":" in name:
        k, seed = name.split(":")
        return random_forest(int(k), seed=int(seed))
    return load_scenario(name)


def pieces(sc: Scenario, which: list[str]) -> list[tuple[str, tuple[np.ndarray, np.ndarray]]]:
    ini = sc.initial_set
    lo, hi = ini.lower.copy(), ini.upper.copy()
    c = (lo + hi) / 2
    out = []
    for w in which:
        if w == "whole":
            out.append(("whole", (lo, hi)))
        else:  # "small": 1/8 of the x width and 1/8 of the psi width, centred
            h = (hi - lo) / 16
            small = (np.array([c[0] - h[0], lo[1], c[2] - h[2]]), np.array([c[0] + h[0], hi[1], c[2] + h[2]]))
            out.append(("small", small))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    ap.add_argument("--only", nargs="+", help="forests: built-in names or K:SEED")
    ap.add_argument("--methods", nargs="+", default=["paper", "trusted"], choices=["paper", "trusted"])
    ap.add_argument("--pieces", nargs="+", default=["whole", "small"], choices=["whole", "small"])
    ap.add_argument("--length", type=float, default=2.0, help="slab length L [m]")
    ap.add_argument("--degree", type=int, default=6, help="degree of each slab barrier")
    ap.add_argument("--model-degree", type=int, default=3, help="degree of the local psi' model")
    ap.add_argument("--exit-ellipse", type=float, default=None, metavar="RHO",
                    help="also require the exit set inside the runs' ellipse scaled by RHO")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    names = args.only or (QUICK if args.quick else FORESTS)
    if args.markdown:
        print("| forest | piece | method | slabs passed | y reached [m] | r_x first / last [m] | "
              "r_psi first / last [rad] | largest band [rad/s] | exit face let through | s per slab "
              "| per slab / baseline |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        sc = scenario(name)
        for pname, pc in pieces(sc, args.pieces):
            for method in args.methods:
                ch = run_chain(sc, pc, method, args.length, args.degree, args.model_degree, args.exit_ellipse)
                per = float(np.mean(ch.seconds)) if ch.seconds else float("nan")
                row = (sc.name, pname, method, f"{ch.passed}/{ch.total}", f"{ch.y_reached:.0f}",
                       f"{ch.rx[0]:.2f} / {ch.rx[-1]:.2f}", f"{ch.rp[0]:.3f} / {ch.rp[-1]:.3f}",
                       f"{max(ch.bands):.2f}", f"{ch.exit_fraction:.2f}", f"{per:.1f}", f"{per / ch.baseline:.2f}")
                print(("| " + " | ".join(row) + " |") if args.markdown else "  ".join(row), flush=True)


if __name__ == "__main__":
    main()
