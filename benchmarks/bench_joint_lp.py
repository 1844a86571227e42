"""Joint slab barriers in one LP: the sampled "measure first" test (issue 16, item 7 follow-up).

Question: a *sequential* chain of slab barriers (each B_k chosen alone, then its zero
sublevel set on the exit face handed to the next slab) breaks after a few slabs, because
each B_k is chosen greedily and its sublevel set on the exit face is loose. Does choosing
ALL slabs' barriers together in ONE linear program pass to the top of the domain?

Per forest (built-in ``forest3`` and ``random_forest(k, seed)`` for a fixed list):

1. The true loop (``simulate``, ``exit_through_heading=False``, recorded) runs from
   ``--starts`` uniform states of X0 plus X0's 8 corners. Runs get a passing class
   (``bench_slabs.classify`` / ``side_key``); the largest class is kept.
2. The flight is cut into slabs in y: slab 0 = [X0's y lower, X0's y upper + L], then
   slabs of length L up to the top the class's runs reach (the domain top, or where they
   all left sideways). Slab k has a *sheared tube*: center lines x_c(y), psi_c(y) fitted
   (least squares, linear in y) to the class's run states in the slab; half-widths
   rx = max |x - x_c| + 0.2 m, rp = max |psi - psi_c| + 0.06 rad; local coordinates
   w = (u, t, v) in [-1, 1]^3 with x = x_c(y) + rx u, y = c_y + h_y t, psi = psi_c(y) + rp v.
3. ONE LP over the coefficients (each in [-1, 1]) of all B_k, each of degree d in its own
   w. Maximise t subject to, on samples:
     B_0 <= -t on the class's starts;
     B_k >= t on the 4 sideways faces of tube k (u = +-1, v = +-1; parts outside the
       domain's x range skipped: leaving the x-y box is a safe exit) and on obstacle
       samples in tube k (obstacles grown by a ``--collar`` m collar);
     dB_k/dt <= 0 on ``--tube-samples`` states of tube k outside the grown obstacles, TRUE
       field (``closed_loop_field``), each row normalised;
     hand-over on samples of tube k's top face (t = 1): inside tube k+1
       B_{k+1}(w_{k+1}(s)) - B_k(w_k(s)) <= 0; outside tube k+1: B_k >= t.
       The last slab's top face is free (the domain top, or beyond the runs).
   scipy HiGHS on scipy.sparse matrices, ``--lp-time-limit`` s per LP (a timed-out LP counts
   as failing; the table then shows ">=" before the joint count and "timeout" for t*).
   t* > 1e-7: feasible on the samples. When the full LP fails, the longest feasible
   *prefix* (slabs 0..K, slab K's top face only constrained outside tube K+1, as in
   the sequential chain) is found by bisection: "passes K+1".
4. Controls on the same samples:
     optimistic: each slab alone, entry = the runs' crossing states of its lower face,
       no hand-over (prefix of passing slabs, and all slabs passing);
     sequential: slab 0 alone (max t), B_0 fixed; slab k's entry = its lower face samples
       (= tube k-1's top-face samples inside tube k) where B_{k-1} <= 0, B_k <= -t there;
       top-face samples outside tube k+1: B_k >= t. Stops at the first infeasible slab.
   "fill" is the mean fraction of the top-face samples (inside the domain) with B_k <= 0 of
   the passing slabs: how loose the hand-over sets are (sequential vs joint).

This is a necessary test on samples, not a certificate.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_joint_lp.py [--quick]
      [--degrees 4 6] [--lengths 2 4] [--only forest3 4:7] [--tube-samples 3000]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from numpy.typing import NDArray  # noqa: E402
from scipy.optimize import linprog  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_slabs import classify, crossings, side_key  # noqa: E402

from uavcert.forests import random_forest  # noqa: E402
from uavcert.geometry import distance_to_polygon  # noqa: E402
from uavcert.polynomial import gradient_vandermonde, monomial_exponents, vandermonde  # noqa: E402
from uavcert.scenario import Scenario, load_scenario  # noqa: E402
from uavcert.simulate import Outcome, SimulateOptions, closed_loop_field, simulate  # noqa: E402

FloatArray = NDArray[np.float64]

FORESTS = [(3, 1), (3, 2), (4, 2), (4, 5), (4, 7), (5, 3), (5, 4), (6, 4), (6, 8), (6, 9)]
MARGIN_X, MARGIN_PSI = 0.2, 0.06
FEASIBLE = 1e-7
TIMEOUTS = [0]  # LPs that hit the time limit so far
LP_TIME_LIMIT = 150.0  # seconds per LP (--lp-time-limit); a timed-out LP counts as failing


# ----------------------------------------------------------------------------- tubes


@dataclass
class Tube:
    """Sheared tube of one slab: x = xa + xb y + rx u, y = cy + hy t, psi = pa + pb y + rp v."""

    y0: float
    y1: float
    xa: float
    xb: float
    pa: float
    pb: float
    rx: float
    rp: float

    @property
    def cy(self) -> float:
        return (self.y0 + self.y1) / 2

    @property
    def hy(self) -> float:
        return (self.y1 - self.y0) / 2

    def to_w(self, s: FloatArray) -> FloatArray:
        y = s[:, 1]
        return np.stack([(s[:, 0] - self.xa - self.xb * y) / self.rx, (y - self.cy) / self.hy,
                         (s[:, 2] - self.pa - self.pb * y) / self.rp], axis=1)

    def to_s(self, w: FloatArray) -> FloatArray:
        y = self.cy + self.hy * w[:, 1]
        return np.stack([self.xa + self.xb * y + self.rx * w[:, 0], y,
                         self.pa + self.pb * y + self.rp * w[:, 2]], axis=1)

    def w_rate(self, f: FloatArray) -> FloatArray:
        """dw/dt for the state rate f (the map is affine)."""
        return np.stack([(f[:, 0] - self.xb * f[:, 1]) / self.rx, f[:, 1] / self.hy,
                         (f[:, 2] - self.pb * f[:, 1]) / self.rp], axis=1)

    def contains(self, s: FloatArray, tol: float = 1e-9) -> NDArray[np.bool_]:
        return np.all(np.abs(self.to_w(s)) <= 1 + tol, axis=1)


def fit_tube(states: FloatArray, y0: float, y1: float) -> Tube:
    a = np.stack([np.ones(len(states)), states[:, 1]], axis=1)
    (xa, xb), *_ = np.linalg.lstsq(a, states[:, 0], rcond=None)
    (pa, pb), *_ = np.linalg.lstsq(a, states[:, 2], rcond=None)
    rx = float(np.max(np.abs(states[:, 0] - xa - xb * states[:, 1]))) + MARGIN_X
    rp = float(np.max(np.abs(states[:, 2] - pa - pb * states[:, 1]))) + MARGIN_PSI
    return Tube(y0, y1, float(xa), float(xb), float(pa), float(pb), rx, rp)


# ----------------------------------------------------------------------------- samples


@dataclass
class SlabSamples:
    tube: Tube
    cross: FloatArray  # run crossing states of the lower face (slab 0: the class's starts)
    unsafe: FloatArray  # sideways faces + grown-obstacle samples (states)
    n_obstacle: int
    deriv: FloatArray  # states for dB/dt <= 0
    field: FloatArray  # true field there
    top: FloatArray  # top-face samples (states), inside the domain's x range


def grown_obstacle(sc: Scenario, s: FloatArray, collar: float) -> NDArray[np.bool_]:
    out = np.zeros(len(s), dtype=bool)
    for poly in sc.polygons:
        out |= distance_to_polygon(s[:, :2], poly) <= collar
    return out


def slab_samples(sc: Scenario, tube: Tube, cross: FloatArray, args, rng: np.random.Generator) -> SlabSamples:
    xd = sc.domain.x
    in_dom = lambda s: (s[:, 0] >= xd[0]) & (s[:, 0] <= xd[1])  # noqa: E731
    n_face = args.face_samples
    faces = []
    for axis in (0, 2):
        for sign in (-1.0, 1.0):
            w = rng.uniform(-1, 1, size=(n_face, 3))
            w[:, axis] = sign
            faces.append(tube.to_s(w))
    faces = np.concatenate(faces)
    faces = faces[in_dom(faces)]
    cand = tube.to_s(rng.uniform(-1, 1, size=(40 * args.tube_samples, 3)))
    cand = cand[in_dom(cand)]
    grown = grown_obstacle(sc, cand, args.collar)
    obst = cand[grown][: args.obstacle_samples]
    deriv = cand[~grown][: args.tube_samples]
    w = rng.uniform(-1, 1, size=(args.top_samples, 3))
    w[:, 1] = 1.0
    top = tube.to_s(w)
    top = top[in_dom(top)]
    return SlabSamples(tube, cross, np.concatenate([faces, obst]), len(obst), deriv,
                       closed_loop_field(sc, deriv), top)


# ----------------------------------------------------------------------------- LP rows


class Rows:
    """Sparse LP rows ``A x <= 0`` over x = (c_0, ..., c_{K-1}, t)."""

    def __init__(self, n_slabs: int, m: int) -> None:
        self.n, self.m = n_slabs, m
        self.blocks: list[list] = []

    def add(self, parts: dict[int, FloatArray], tcoef: float) -> None:
        n = next(iter(parts.values())).shape[0]
        if n == 0:
            return
        row: list = [None] * self.n
        for k, mat in parts.items():
            row[k] = sp.csr_matrix(mat)
        row.append(sp.csr_matrix(np.full((n, 1), tcoef)) if tcoef else sp.csr_matrix((n, 1)))
        self.blocks.append(row)

    def solve(self) -> tuple[float, FloatArray, float, tuple[int, int, int]]:
        # every column block needs one entry per block-column for bmat: pad with an empty row
        pad = [sp.csr_matrix((0, self.m)) for _ in range(self.n)] + [sp.csr_matrix((0, 1))]
        a = sp.bmat(self.blocks + [pad], format="csr")
        nv = self.n * self.m + 1
        cost = np.zeros(nv)
        cost[-1] = -1.0
        bounds = [(-1.0, 1.0)] * (nv - 1) + [(None, 1.0)]
        t0 = time.perf_counter()
        res = linprog(cost, A_ub=a, b_ub=np.zeros(a.shape[0]), bounds=bounds, method="highs",
                      options={"time_limit": LP_TIME_LIMIT})
        if res.status == 1:
            TIMEOUTS[0] += 1
            print(f"#   LP {a.shape[0]}x{nv} hit the {LP_TIME_LIMIT:.0f} s limit (counted infeasible)", flush=True)
        sec = time.perf_counter() - t0
        t = float(-res.fun) if res.status == 0 else float("-inf")
        x = res.x if res.status == 0 else np.zeros(nv)
        return t, x, sec, (a.shape[0], nv, a.nnz)


def deriv_rows(ss: SlabSamples, mons) -> FloatArray:
    tb = ss.tube
    grads = gradient_vandermonde(tb.to_w(ss.deriv), mons)
    wr = tb.w_rate(ss.field)
    vd = sum(g * wr[:, j:j + 1] for j, g in enumerate(grads))
    return vd / np.maximum(np.linalg.norm(vd, axis=1, keepdims=True), 1e-12)


def common_rows(rows: Rows, k: int, ss: SlabSamples, mons, kk: int | None = None) -> None:
    """Sideways faces, obstacles and derivative of slab k (column block kk, default k)."""
    kk = k if kk is None else kk
    rows.add({kk: -vandermonde(ss.tube.to_w(ss.unsafe), mons)}, 1.0)
    rows.add({kk: deriv_rows(ss, mons)}, 0.0)


def joint_lp(slabs: list[SlabSamples], starts: FloatArray, mons, last: int | None = None):
    """The joint LP over slabs 0..last; slab ``last``'s top constrained outside tube last+1 only."""
    last = len(slabs) - 1 if last is None else last
    rows = Rows(last + 1, len(mons))
    rows.add({0: vandermonde(slabs[0].tube.to_w(starts), mons)}, 1.0)
    for k in range(last + 1):
        ss = slabs[k]
        common_rows(rows, k, ss, mons)
        if k + 1 < len(slabs):
            nxt = slabs[k + 1].tube
            inside = nxt.contains(ss.top)
            vk_out = vandermonde(ss.tube.to_w(ss.top[~inside]), mons)
            rows.add({k: -vk_out}, 1.0)
            if k < last:
                p = ss.top[inside]
                rows.add({k: -vandermonde(ss.tube.to_w(p), mons), k + 1: vandermonde(nxt.to_w(p), mons)}, 0.0)
    return rows.solve()


def single_lp(ss: SlabSamples, entry: FloatArray, mons, nxt: Tube | None):
    rows = Rows(1, len(mons))
    if len(entry):
        rows.add({0: vandermonde(ss.tube.to_w(entry), mons)}, 1.0)
    common_rows(rows, 0, ss, mons)
    if nxt is not None:
        out = ss.top[~nxt.contains(ss.top)]
        if len(out):
            rows.add({0: -vandermonde(ss.tube.to_w(out), mons)}, 1.0)
    return rows.solve()


def fill(ss: SlabSamples, c: FloatArray, mons) -> float:
    if len(ss.top) == 0:
        return float("nan")
    return float(np.mean(vandermonde(ss.tube.to_w(ss.top), mons) @ c <= 0))


# ----------------------------------------------------------------------------- per forest


@dataclass
class Result:
    forest: str
    cls: str
    n_runs: int
    degree: int
    length: float
    n_slabs: int
    t_joint: float
    joint_passed: int
    lp_size: tuple[int, int, int]
    lp_seconds: float
    bisect_seconds: float
    joint_fill: float
    seq_passed: int
    seq_fill: float
    seq_seconds: float
    opt_prefix: int
    opt_all: int
    y_edges: list[float]
    rx: list[float]
    timed_out: int = 0  # joint LPs (full or prefix) that hit the time limit


def slab_edges(sc: Scenario, top: float, length: float) -> list[float]:
    ini = sc.initial_set
    e = [ini.y[0]] + list(np.arange(ini.y[1] + length, top - 1e-9, length)) + [top]
    return [float(v) for v in e]


def run_forest(sc: Scenario, args) -> list[Result]:
    rng = np.random.default_rng(0)
    ini = sc.initial_set
    corners = np.array([[a, b, c] for a in ini.x for b in ini.y for c in ini.psi], dtype=float)
    starts = np.concatenate([ini.sample(rng, args.starts), corners])
    rec = simulate(sc, starts, SimulateOptions(exit_through_heading=False, record=True))
    side = classify(sc, rec.trajectories, rec.outcome)
    ok = rec.outcome != Outcome.COLLIDED
    keys = [side_key(r) for r in side]
    counts: dict[str, int] = {}
    for i in np.nonzero(ok)[0]:
        counts[keys[i]] = counts.get(keys[i], 0) + 1
    cls = max(counts, key=counts.get)
    idx = [i for i in range(len(keys)) if ok[i] and keys[i] == cls]
    trajs = [rec.trajectories[i][np.isfinite(rec.trajectories[i][:, 0])] for i in idx]
    states = np.concatenate(trajs)
    cstarts = starts[idx]
    top = min(sc.domain.y[1], float(states[:, 1].max()))
    clear = min((float(distance_to_polygon(states[:, :2], poly).min()) for poly in sc.polygons), default=np.inf)
    print(f"# {sc.name}: class {cls} {len(idx)} runs, top {top:.1f}, min run clearance {clear:.2f} m", flush=True)
    out = []
    for length in args.lengths:
        edges = slab_edges(sc, top, length)
        slabs = []
        for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            lower = cstarts if k == 0 else crossings(trajs, a)
            seg = np.concatenate([states[(states[:, 1] >= a) & (states[:, 1] <= b)], lower, crossings(trajs, b)])
            tube = fit_tube(seg, a, b)
            slabs.append(slab_samples(sc, tube, lower, args, np.random.default_rng(1000 + k)))
        for degree in args.degrees:
            mons = monomial_exponents(3, degree)
            m = len(mons)
            timeouts0 = TIMEOUTS[0]
            t, x, sec, size = joint_lp(slabs, cstarts, mons)
            passed, tb = len(slabs), time.perf_counter()
            if t <= FEASIBLE:  # bisection: the longest feasible prefix
                lo, hi = -1, len(slabs) - 1  # lo feasible (empty prefix), hi infeasible
                while hi - lo > 1:
                    mid = (lo + hi) // 2
                    if joint_lp(slabs, cstarts, mons, last=mid)[0] > FEASIBLE:
                        lo = mid
                    else:
                        hi = mid
                passed = lo + 1
            bsec = time.perf_counter() - tb
            timed_out = TIMEOUTS[0] - timeouts0  # > 0: "passes" is a lower bound
            jfill = float(np.nanmean([fill(slabs[k], x[k * m:(k + 1) * m], mons) for k in range(len(slabs) - 1)]
                                     )) if t > FEASIBLE and len(slabs) > 1 else float("nan")
            # sequential chain
            ts = time.perf_counter()
            entry, seq, fills = cstarts, 0, []
            for k, ss in enumerate(slabs):
                nxt = slabs[k + 1].tube if k + 1 < len(slabs) else None
                tk, xk, _, _ = single_lp(ss, entry, mons, nxt)
                if tk <= FEASIBLE:
                    break
                seq += 1
                c = xk[:m]
                if nxt is not None:
                    fills.append(fill(ss, c, mons))
                    p = ss.top[nxt.contains(ss.top)]
                    entry = p[vandermonde(ss.tube.to_w(p), mons) @ c <= 0]
            ssec = time.perf_counter() - ts
            # optimistic control: each slab alone, entry = the runs' crossing states
            opt_ok = [single_lp(ss, ss.cross, mons, None)[0] > FEASIBLE for ss in slabs]
            opt_prefix = next((k for k, v in enumerate(opt_ok) if not v), len(slabs))
            out.append(Result(sc.name, f"{cls} ({len(idx)}/{len(starts)})", len(idx), degree, length, len(slabs),
                              t, passed, size, sec, bsec, jfill, seq, float(np.mean(fills)) if fills else float("nan"),
                              ssec, opt_prefix, int(sum(opt_ok)), edges, [s.tube.rx for s in slabs], timed_out))
            r = out[-1]
            print(f"# {sc.name} d={degree} L={length:g}: joint t*={t:.2e} passes {passed}/{len(slabs)} "
                  f"LP {size[0]}x{size[1]} nnz={size[2]} {sec:.1f}s (+bisect {bsec:.0f}s); sequential "
                  f"{seq}/{len(slabs)} ({ssec:.0f}s); optimistic {opt_prefix} prefix, {sum(opt_ok)} all", flush=True)
            del r
    return out


def where(r: Result, passed: int) -> str:
    if passed >= r.n_slabs:
        return "top"
    return f"y={r.y_edges[passed]:.0f}"


def main() -> None:
    global MARGIN_X, MARGIN_PSI, LP_TIME_LIMIT
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="forest3 and 4:7 only, d = 4, L = 4")
    ap.add_argument("--only", nargs="+", help="forests: forest3 and/or K:SEED")
    ap.add_argument("--degrees", type=int, nargs="+", default=[4, 6])
    ap.add_argument("--lengths", type=float, nargs="+", default=[2.0, 4.0])
    ap.add_argument("--starts", type=int, default=300)
    ap.add_argument("--tube-samples", type=int, default=3000)
    ap.add_argument("--face-samples", type=int, default=300, help="per sideways face")
    ap.add_argument("--obstacle-samples", type=int, default=800)
    ap.add_argument("--top-samples", type=int, default=800)
    ap.add_argument("--collar", type=float, default=1.5, help="obstacle collar [m]")
    ap.add_argument("--margin", type=float, nargs=2, default=[MARGIN_X, MARGIN_PSI],
                    help="tube margins (x [m], psi [rad])")
    ap.add_argument("--lp-time-limit", type=float, default=LP_TIME_LIMIT)
    args = ap.parse_args()
    MARGIN_X, MARGIN_PSI = args.margin
    LP_TIME_LIMIT = args.lp_time_limit
    if args.quick:
        args.degrees, args.lengths = [4], [4.0]
        names = args.only or ["forest3", "4:7"]
    else:
        names = args.only or ["forest3"] + [f"{k}:{s}" for k, s in FORESTS]
    results = []
    for name in names:
        if ":" in name:
            k, s = name.split(":")
            sc = random_forest(int(k), seed=int(s))
        else:
            sc = load_scenario(name)
        results += run_forest(sc, args)
    print()
    print("| forest | class (runs) | d | L | slabs | joint t* | joint passes | LP rows x vars (nnz) | LP [s] "
          "| sequential passes | optimistic prefix / all | fill seq / joint | rx [m] first..last |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        lb = ">=" if r.timed_out else ""
        tj = "timeout" if r.t_joint == -np.inf else f"{r.t_joint:.1e}"
        print(f"| {r.forest} | {r.cls} | {r.degree} | {r.length:g} | {r.n_slabs} | {tj} "
              f"| {lb}{r.joint_passed} ({where(r, r.joint_passed)}) | {r.lp_size[0]} x {r.lp_size[1]} ({r.lp_size[2]}) "
              f"| {r.lp_seconds:.1f} | {r.seq_passed} ({where(r, r.seq_passed)}) | {r.opt_prefix} / {r.opt_all} "
              f"| {r.seq_fill:.2f} / {r.joint_fill:.2f} | {r.rx[0]:.1f}..{r.rx[-1]:.1f} |")


if __name__ == "__main__":
    main()
