"""Slab certificates on forests: the sampled LP test with the true field (issue 16, item 7).

Measures whether region certificates made of local pieces could exist, before any SOS
program is built. For each forest (the built-in ``forest3`` and a fixed list of
``random_forest(k, seed)``):

1. The true loop (``simulate``, ``exit_through_heading=False``, recorded) runs from
   ``--starts`` states of X0. Each run gets a *passing class*: per obstacle left / right /
   missed, read as in ``obstruction.split_sides`` (the crossing of the line through the
   obstacle's centroid across the goal direction). Collided runs are counted and left out;
   a forest is *straddled* when some obstacle is passed on both sides by runs that all
   cross its line. Classes with fewer than ``--min-runs`` runs are ignored.
2. Per class, the flight is cut into slabs in y of length L (``--lengths``), from the top
   of X0 to the top of the domain; slab 1 also contains X0 (it starts at X0's bottom).
   Each slab has a tube W_k in (x, psi) around the class's run states in the slab:
   design A (``box``) one axis-aligned box grown by the margin (0.5 m, 0.2 rad); design B
   (``shaped``) one such box per 0.5 m of y (a y-dependent box). Tubes are clipped to the
   domain's x range (leaving the domain is a safe exit). Slabs the class's runs never
   reach (they left the domain sideways) are not counted.
3. Per slab, design and degree d (``--degrees``), an LP over the coefficients (in [-1, 1])
   of a degree-d polynomial B in the normalised coordinates of the slab's box: maximise t
   s.t. B <= -t on the entry samples (slab 1: the class's starts in X0; slab k: the runs'
   states where they cross the slab's lower face, a sampled stand-in for the hand-over),
   B >= t on samples in a thin shell just outside the tube (0.1 m, 0.04 rad; the
   "leaving sideways" unsafe set, inside the domain) and on obstacle samples inside the
   slab's box, and grad B . f <= 0 on ``--tube-samples`` states of the tube (outside the
   obstacles), f the TRUE ray-casting field (``closed_loop_field``). scipy's HiGHS.
   t* > 1e-7: feasible on the samples. A chain stops at its first failing slab.
4. Prints per forest the classes and, per design / degree / slab length, the slabs passed
   before the first failure over the slabs to the top (per class), the fraction of the
   class's y-range covered by the passing prefix (worst class), the smallest t* met, and
   the time. ``--merge-classes`` is the control without the split of X0. The last column
   is the mean time per slab LP over a baseline LP of the same size solved in the same
   process (slab 1, design A, the same samples, the constant field (0, v, 0)). Where a
   chain breaks, ``passed/total@y`` gives the lower y [m] of the failing slab, with ``o``
   when obstacle samples lie in its box. Degree 6 starts where degree 4 failed: its basis
   contains degree 4's, so the slabs degree 4 passed pass (t* at least degree 4's).

This is a necessary test on samples, not a certificate: the samples can miss violations,
and the hand-over uses the true runs' crossing states instead of a certified exit set, so
it is optimistic.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_slabs.py [--quick] [--markdown]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, field

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402
from scipy.optimize import linprog  # noqa: E402

from uavcert.forests import random_forest  # noqa: E402
from uavcert.obstruction import initial_samples  # noqa: E402
from uavcert.polynomial import gradient_vandermonde, monomial_exponents, vandermonde  # noqa: E402
from uavcert.scenario import Scenario, load_scenario  # noqa: E402
from uavcert.simulate import Outcome, SimulateOptions, closed_loop_field, in_any_obstacle, simulate  # noqa: E402

FloatArray = NDArray[np.float64]

FORESTS = [(3, 1), (3, 2), (4, 2), (4, 5), (4, 7), (5, 3), (5, 4), (6, 4), (6, 8), (6, 9)]
QUICK = [(3, 1), (5, 3)]
MARGIN = np.array([0.5, 0.2])  # tube margin in (x [m], psi [rad])
SHELL = np.array([0.1, 0.04])  # thickness of the "leaving sideways" shell
SUB = 0.5  # y-length [m] of the shaped tube's pieces
FEASIBLE = 1e-7
METHOD = "highs"


@dataclass
class Chain:
    """One class's chain of slabs for one design, degree and slab length."""

    passed: int = 0
    total: int = 0
    covered: float = 0.0  # fraction of the class's y-range covered by the passing prefix
    ts: list[float] = field(default_factory=list)  # t* per slab tried (skipped ones: the lower degree's)
    seconds: float = 0.0
    broke: str = ""  # where the first failing slab lies: its lower y [m], "o" if obstacles are in its box
    lp_seconds: list[float] = field(default_factory=list)


def forests(quick: bool, only: list[str] | None) -> list[Scenario]:
    if only:
        out = []
        for name in only:
            if ":" in name:
                k, s = name.split(":")
                out.append(random_forest(int(k), seed=int(s)))
            else:
                out.append(load_scenario(name))
        return out
    pairs = QUICK if quick else FORESTS
    return [load_scenario("forest3")] + [random_forest(k, seed=s) for k, s in pairs]


def classify(sc: Scenario, trajs: FloatArray, outcome: NDArray[np.int8]) -> NDArray[np.int8]:
    """``(n, K)`` side per run and obstacle: -1 left, +1 right, 0 missed (as ``split_sides``)."""
    g = sc.controller.goal_heading
    d = np.array([-np.sin(g), np.cos(g)])
    e = np.array([np.cos(g), np.sin(g)])
    side = np.zeros((len(trajs), len(sc.obstacles)), dtype=np.int8)
    for k, o in enumerate(sc.obstacles):
        c = np.asarray(o.vertices, dtype=float).mean(axis=0)
        for i, tr in enumerate(trajs):
            if outcome[i] == Outcome.COLLIDED:
                continue
            t = tr[np.isfinite(tr[:, 0]), :2]
            a = (t - c) @ d
            cross = np.nonzero((a[:-1] < 0) & (a[1:] >= 0))[0]
            if len(cross):
                side[i, k] = -1 if float((t[cross[0] + 1] - c) @ e) < 0 else 1
    return side


def crossings(trajs: list[FloatArray], y: float) -> FloatArray:
    """States where the runs first cross y upwards (linear interpolation), ``(m, 3)``."""
    out = []
    for t in trajs:
        j = np.nonzero((t[:-1, 1] < y) & (t[1:, 1] >= y))[0]
        if len(j):
            a, b = t[j[0]], t[j[0] + 1]
            w = (y - a[1]) / (b[1] - a[1])
            out.append(a + w * (b - a))
    return np.array(out).reshape(-1, 3)


def tube_boxes(states: FloatArray, y0: float, y1: float, design: str, xdom: tuple[float, float]) -> FloatArray:
    """Tube pieces ``(p, 2, 3)``: rows lower / upper corner (x, y, psi), grown, x clipped."""
    edges = [y0, y1] if design == "box" else list(np.arange(y0, y1, SUB)) + [y1]
    boxes = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        s = states[(states[:, 1] >= a) & (states[:, 1] <= b)]
        if len(s) == 0:
            continue
        lo = np.array([max(s[:, 0].min() - MARGIN[0], xdom[0]), a, s[:, 2].min() - MARGIN[1]])
        hi = np.array([min(s[:, 0].max() + MARGIN[0], xdom[1]), b, s[:, 2].max() + MARGIN[1]])
        boxes.append(np.stack([lo, hi]))
    return np.array(boxes).reshape(-1, 2, 3)


def in_tube(p: FloatArray, boxes: FloatArray, grow: FloatArray | None = None) -> NDArray[np.bool_]:
    """Whether states lie in the union of boxes (grown by ``grow`` in (x, y, psi))."""
    g = np.zeros(3) if grow is None else grow
    inside = np.zeros(len(p), dtype=bool)
    for lo, hi in boxes:
        inside |= np.all((p >= lo - g) & (p <= hi + g), axis=1)
    return inside


def draw(rng: np.random.Generator, lo: FloatArray, hi: FloatArray, keep, n: int, tries: int = 8) -> FloatArray:
    """Up to ``n`` uniform states of the box [lo, hi] with ``keep(states)`` true (rejection)."""
    got: list[FloatArray] = []
    count = 0
    for _ in range(tries):
        c = rng.uniform(lo, hi, size=(50_000, 3))
        c = c[keep(c)]
        got.append(c)
        count += len(c)
        if count >= n:
            break
    return np.concatenate(got)[:n]


@dataclass
class SlabSets:
    lo: FloatArray
    hi: FloatArray
    entry: FloatArray
    unsafe: FloatArray
    tube: FloatArray
    field: FloatArray
    n_obstacle: int


def slab_sets(sc: Scenario, boxes: FloatArray, entry: FloatArray, n_tube: int, rng: np.random.Generator) -> SlabSets:
    """Sample the slab's sets: entry (given), shell + obstacles (unsafe), tube (with the true field)."""
    dom = sc.domain
    grow = np.array([SHELL[0], 0.0, SHELL[1]])
    lo = boxes[:, 0].min(axis=0) - grow
    hi = boxes[:, 1].max(axis=0) + grow
    inside_dom = lambda p: (p[:, 0] >= dom.x[0]) & (p[:, 0] <= dom.x[1])  # noqa: E731
    shell = draw(rng, lo, hi, lambda p: inside_dom(p) & ~in_tube(p, boxes) & in_tube(p, boxes, np.array(
        [SHELL[0], SHELL[0], SHELL[1]])) & ~in_any_obstacle(sc, p), 1500)
    obst = draw(rng, lo, hi, lambda p: in_any_obstacle(sc, p), 1000, tries=2)
    tube = draw(rng, lo, hi, lambda p: in_tube(p, boxes) & ~in_any_obstacle(sc, p), n_tube)
    return SlabSets(lo, hi, entry, np.concatenate([shell, obst]), tube, closed_loop_field(sc, tube), len(obst))


def slab_lp(sets: SlabSets, degree: int, f: FloatArray | None = None) -> tuple[float, float]:
    """(t*, seconds) of the sampled LP; ``f`` replaces the true field (the baseline)."""
    c = (sets.lo + sets.hi) / 2
    h = np.maximum((sets.hi - sets.lo) / 2, 1e-9)
    mons = monomial_exponents(3, degree)
    z = lambda p: (p - c) / h  # noqa: E731
    ve = vandermonde(z(sets.entry), mons)
    vu = vandermonde(z(sets.unsafe), mons)
    field_ = sets.field if f is None else f
    grads = gradient_vandermonde(z(sets.tube), mons)
    vd = sum(g * (field_[:, j:j + 1] / h[j]) for j, g in enumerate(grads))
    vd = vd / np.maximum(np.linalg.norm(vd, axis=1, keepdims=True), 1e-12)
    m = len(mons)
    a_ub = np.vstack([
        np.hstack([ve, np.ones((len(ve), 1))]),
        np.hstack([-vu, np.ones((len(vu), 1))]),
        np.hstack([vd, np.zeros((len(vd), 1))]),
    ])
    cost = np.zeros(m + 1)
    cost[-1] = -1.0
    bounds = [(-1.0, 1.0)] * m + [(None, 1.0)]
    t0 = time.perf_counter()
    res = linprog(cost, A_ub=a_ub, b_ub=np.zeros(len(a_ub)), bounds=bounds, method=METHOD)
    sec = time.perf_counter() - t0
    return (float(-res.fun) if res.status == 0 else float("-inf")), sec


def run_chain(sc: Scenario, trajs: list[FloatArray], starts: FloatArray, design: str, length: float,
              degree: int, n_tube: int, cache: dict, lower: Chain | None = None) -> Chain:
    """Slabs from X0 up; stop at the first failing slab.

    ``lower``: the chain of a lower degree. Its basis is a subset of this one's (same
    coefficient bounds), so every slab it passed passes here with t* at least its value;
    those slabs are counted without solving again.
    """
    t_start = time.perf_counter()
    ini, dom = sc.initial_set, sc.domain
    states = np.concatenate(trajs)
    top = min(dom.y[1], float(states[:, 1].max()))
    y_edges = [ini.y[0]] + list(np.arange(ini.y[1] + length, top, length)) + [top]
    if y_edges[-2] >= top - 1e-9:
        y_edges.pop(-1)
    ch = Chain(total=len(y_edges) - 1)
    span = top - ini.y[0]
    skip = lower.passed if lower is not None else 0
    if skip:
        ch.passed, ch.covered, ch.ts = skip, lower.covered, lower.ts[:skip]
    for k, (a, b) in enumerate(zip(y_edges[:-1], y_edges[1:], strict=True)):
        if k < skip:
            continue
        key = (design, length, k)
        if key not in cache:
            seg = np.concatenate([states[(states[:, 1] >= a) & (states[:, 1] <= b)],
                                  crossings(trajs, a) if k else starts, crossings(trajs, b)])
            boxes = tube_boxes(seg, a, b, design, dom.x)
            entry = starts if k == 0 else crossings(trajs, a)
            cache[key] = slab_sets(sc, boxes, entry, n_tube, np.random.default_rng(1000 + k))
        t, sec = slab_lp(cache[key], degree)
        ch.lp_seconds.append(sec)
        ch.ts.append(t)
        if t <= FEASIBLE:
            ch.broke = f"{a:.0f}" + ("o" if cache[key].n_obstacle else "")
            break
        ch.passed += 1
        ch.covered = (b - ini.y[0]) / span
    ch.seconds = time.perf_counter() - t_start
    return ch


def side_key(row: NDArray[np.int8]) -> str:
    return "".join("LMR"[int(v) + 1] if v else "-" for v in row)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="forest3 and 2 random forests")
    ap.add_argument("--starts", type=int, default=300, help="states of X0 per forest")
    ap.add_argument("--tube-samples", type=int, default=3000, help="derivative samples per slab")
    ap.add_argument("--lengths", type=float, nargs="+", default=[1.0, 2.0, 4.0], help="slab lengths L [m]")
    ap.add_argument("--degrees", type=int, nargs="+", default=[4, 6])
    ap.add_argument("--designs", nargs="+", default=["box", "shaped"], choices=["box", "shaped"])
    ap.add_argument("--min-runs", type=int, default=20, help="smallest class kept")
    ap.add_argument("--markdown", action="store_true", help="print markdown tables")
    ap.add_argument("--only", nargs="+", help="these forests instead: forest3 and/or K:SEED pairs")
    ap.add_argument("--merge-classes", action="store_true",
                    help="control: all non-colliding runs in one class (no split of X0)")
    ap.add_argument("--no-header", action="store_true", help="markdown rows only (to join runs)")
    args = ap.parse_args()
    summary = []
    rows = []
    for sc in forests(args.quick, args.only):
        t_forest = time.perf_counter()
        starts = initial_samples(sc, args.starts, 0)
        rec = simulate(sc, starts, SimulateOptions(exit_through_heading=False, record=True))
        assert rec.trajectories is not None
        side = classify(sc, rec.trajectories, rec.outcome)
        ok = rec.outcome != Outcome.COLLIDED
        straddled = [k for k in range(len(sc.obstacles))
                     if np.all(side[ok, k] != 0) and np.any(side[ok, k] == -1) and np.any(side[ok, k] == 1)]
        keys = ["all" if args.merge_classes else side_key(r) for r in side]
        classes = {}
        for key in sorted(set(keys[i] for i in range(len(keys)) if ok[i])):
            idx = [i for i in range(len(keys)) if ok[i] and keys[i] == key]
            if len(idx) >= args.min_runs:
                classes[key] = idx
        n_coll = int(np.sum(~ok))
        caches = {key: {} for key in classes}
        base_ratio = []
        for design in args.designs:
            done: dict[tuple[str, float], Chain] = {}
            for degree in sorted(args.degrees):
                cells = []
                for length in args.lengths:
                    chains = []
                    for key, idx in classes.items():
                        trajs = [rec.trajectories[i][np.isfinite(rec.trajectories[i][:, 0])] for i in idx]
                        ch = run_chain(sc, trajs, starts[idx], design, length, degree, args.tube_samples,
                                       caches[key], done.get((key, length)))
                        done[(key, length)] = ch
                        chains.append(ch)
                    cells.append(chains)
                rows.append((sc.name, design, degree, cells))
        # baseline: slab 1, design A, the same samples, the constant field (0, v, 0)
        for key in classes:
            for degree in args.degrees:
                for length in args.lengths:
                    sets = caches[key].get(("box", length, 0)) or caches[key].get(("shaped", length, 0))
                    if sets is None:
                        continue
                    const = np.tile([0.0, sc.aircraft.speed, 0.0], (len(sets.tube), 1))
                    _, sec_b = slab_lp(sets, degree, const)
                    _, sec_t = slab_lp(sets, degree)
                    base_ratio.append(sec_t / sec_b)
            break
        summary.append((sc.name, len(sc.obstacles), straddled, n_coll,
                        {k: len(v) for k, v in classes.items()}, len(set(keys)),
                        float(np.mean(base_ratio)) if base_ratio else float("nan"),
                        time.perf_counter() - t_forest))
        print(f"# {sc.name}: done in {summary[-1][-1]:.1f} s", flush=True)
    report(summary, rows, args)


def report(summary, rows, args) -> None:
    md = args.markdown
    print()
    if md and not args.no_header:
        print("| forest | K | straddled | collided | classes kept (runs; per obstacle L left, R right, - missed) "
              "| classes in all | LP true / const field | time [s] |")
        print("|---|---|---|---|---|---|---|---|")
    for name, k, st, nc, cl, ncl, ratio, sec in summary:
        cls = ", ".join(f"{key} ({n})" for key, n in cl.items()) or "none"
        sts = "obst. " + ",".join(map(str, st)) if st else "no"
        if md:
            print(f"| {name} | {k} | {sts} | {nc} | {cls} | {ncl} | {ratio:.2f} | {sec:.0f} |")
        else:
            print(f"{name:14s} K={k} straddled={sts} collided={nc} classes={cls} (of {ncl}) "
                  f"LP true/const={ratio:.2f} {sec:.0f} s")
    print()
    heads = [f"L = {length:g} m" for length in args.lengths]
    if md and not args.no_header:
        print("| forest | design | d | " + " | ".join(heads) + " | min t* | time [s] |")
        print("|---|---|---|" + "---|" * len(heads) + "---|---|")
    for name, design, degree, cells in rows:
        parts = []
        tmin, sec = float("inf"), 0.0
        for chains in cells:
            if not chains:
                parts.append("-")
                continue
            pt = " ".join(f"{c.passed}/{c.total}" + (f"@{c.broke}" if c.broke else "") for c in chains)
            cov = min(c.covered for c in chains)
            parts.append(f"{pt} ({cov:.0%})")
            tmin = min([tmin] + [t for c in chains for t in c.ts])
            sec += sum(c.seconds for c in chains)
        if md:
            print(f"| {name} | {design} | {degree} | " + " | ".join(parts) + f" | {tmin:.1e} | {sec:.0f} |")
        else:
            print(f"{name:14s} {design:6s} d={degree} " + "  ".join(f"{h}: {p:18s}" for h, p in zip(heads, parts,
                  strict=True)) + f" t*min={tmin:.1e} {sec:.0f} s")


if __name__ == "__main__":
    main()
