"""The general engine on published barrier benchmarks: status, degree, form, time and a soundness check.

For each system, :func:`uavcert.find_barrier` is run at degree 2, 4, 6 in turn (the
first that verifies is kept; the default forms ``dB/dt <= 0``, then ``-rate B``). A
verified barrier is then checked independently of the SOS machinery:

* B <= 0 on random samples of every initial piece, B > 0 on samples of every unsafe piece;
* trajectories (``scipy.integrate.solve_ivp``) from samples of the initial set and of the
  certified set {B <= 0} in the domain never enter an unsafe piece while they stay in the
  domain.

Run:  OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_engine.py [--markdown]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from uavcert.engine import BarrierResult, find_barrier
from uavcert.parse import parse_polynomial


def _disc(cx: float, cy: float, r: float) -> list[str]:
    return [f"{r * r!r} - (x - {cx!r})^2 - (y - {cy!r})^2"]


def _rect(x0: float, x1: float, y0: float, y1: float) -> list[str]:
    return [f"x - {x0!r}", f"{x1!r} - x", f"y - {y0!r}", f"{y1!r} - y"]


def _ball(center: list[float], r: float, names: list[str]) -> list[str]:
    return [f"{r * r!r} - (" + " + ".join(f"({v} - {c!r})^2" for v, c in zip(names, center, strict=True)) + ")"]


@dataclass
class System:
    name: str
    source: str
    f: list[Any]
    variables: list[str]
    initial: list[list[str]]
    unsafe: list[list[str]]
    domain: list[str] | None
    bounds: list[tuple[float, float]]
    published_degree: int | None = None  # degree of a published polynomial barrier, if any
    peer: str = "-"
    options: dict[str, Any] = field(default_factory=dict)
    horizon: float = 20.0


X4 = ["x0", "x1", "x2", "x3"]
X6 = ["x0", "x1", "x2", "x3", "x4", "x5"]

SYSTEMS = [
    # Prajna & Jadbabaie, "Safety verification of hybrid systems using barrier
    # certificates", HSCC 2004, Example 1 (also Prajna, Jadbabaie & Pappas, IEEE TAC 2007):
    # a degree-4 polynomial barrier is published there.
    System("PJ04 Ex.1", "Prajna & Jadbabaie, HSCC 2004, Ex. 1", ["x2", "-x1 + x1^3/3 - x2"], ["x1", "x2"],
           [["0.25 - (x1 - 1.5)^2 - x2^2"]], [["0.16 - (x1 + 1)^2 - (x2 + 1)^2"]], ["9 - x1^2", "9 - x2^2"],
           [(-3, 3), (-3, 3)], published_degree=4),
    # FOSSIL 2.0 "Barr1" (Edwards, Peruffo & Abate, HSCC 2024; from Zhao et al., "Synthesizing
    # barrier certificates using neural networks", HSCC 2020; the Darboux example of Zeng et
    # al., EMSOFT 2016). oxford-oxcav/fossil experiments/benchmarks/benchmarks_bc.py barr_1.
    System("FOSSIL Barr1", "Zhao et al. HSCC 2020 / FOSSIL 2.0", ["y + 2*x*y", "-x - y^2 + 2*x^2"], ["x", "y"],
           [_rect(0, 1, 1, 2)], [["-x - y^2"]], ["4 - x^2", "4 - y^2"], [(-2, 2), (-2, 2)],
           peer="FOSSIL 2.0: 1.6-13 s"),
    # FOSSIL 2.0 "Barr3": the PJ04 field on [-3, 2.5] x [-2, 1] with X0 and Xu each a union
    # of a disc and two rectangles (benchmarks_bc.py barr_3).
    System("FOSSIL Barr3", "Zhao et al. HSCC 2020 / FOSSIL 2.0", ["y", "-x - y + x^3/3"], ["x", "y"],
           [_disc(1.5, 0, 0.5), _rect(-1.8, -1.2, -0.1, 0.1), _rect(-1.4, -1.2, -0.5, 0.1)],
           [_disc(-1, -1, 0.4), _rect(0.4, 0.6, 0.1, 0.5), _rect(0.4, 0.8, 0.1, 0.3)],
           ["(x + 3)*(2.5 - x)", "(y + 2)*(1 - y)"], [(-3, 2.5), (-2, 1)], peer="FOSSIL 2.0: 13-85 s"),
    # FOSSIL "lokta-volterra" (experiments/benchmarks/barrier/lokta-volterra.py, models.py
    # LoktaVolterra): x' = 0.6 x - x y, y' = -0.6 y + x y on [0, 0.7]^2; a centre at
    # (0.6, 0.6) inside the initial disc: an equilibrium in the domain.
    System("Lotka-Volterra", "FOSSIL benchmarks (lokta-volterra)", ["0.6*x - x*y", "-0.6*y + x*y"], ["x", "y"],
           [_disc(0.6, 0.6, 0.01)], [_disc(0.2, 0.2, 0.1)], ["x*(0.7 - x)", "y*(0.7 - y)"], [(0, 0.7), (0, 0.7)]),
    # FOSSIL "vanderpol" (barrier/vanderpol.py, models.py VanDerPol): the Van der Pol
    # oscillator in reversed time (mu = 0.5), stable origin inside X0, Xu the annulus
    # 2.5 <= |x| <= 3 (FOSSIL's Torus([0, 0], 3, 2.5)), domain [-3, 3]^2.
    System("Van der Pol (rev.)", "FOSSIL benchmarks (vanderpol)", ["y", "-0.5*(1 - x^2)*y - x"], ["x", "y"],
           [_disc(0, 0, 0.5)], [["x^2 + y^2 - 6.25", "9 - x^2 - y^2"]], ["9 - x^2", "9 - y^2"], [(-3, 3), (-3, 3)]),
    # FOSSIL "hi_ord_4" (benchmarks_bc.py hi_ord_4, models.py HighOrd4): a stiff linear
    # 4-state chain; ball domain of radius 2, X0 ball (1,1,1,1) r 0.5, Xu ball (-2,...) r 0.4.
    System("FOSSIL hi-ord 4", "FOSSIL benchmarks (hi_ord_4)",
           ["x1", "x2", "x3", "-3980*x3 - 4180*x2 - 2400*x1 - 576*x0"], X4,
           [_ball([1] * 4, 0.5, X4)], [_ball([-2] * 4, 0.4, X4)], _ball([0] * 4, 2, X4), [(-2, 2)] * 4,
           horizon=5.0),
    # FOSSIL "hi_ord_6" (models.py HighOrd6), same sets in 6 states.
    System("FOSSIL hi-ord 6", "FOSSIL benchmarks (hi_ord_6)",
           ["x1", "x2", "x3", "x4", "x5", "-800*x5 - 2273*x4 - 3980*x3 - 4180*x2 - 2400*x1 - 576*x0"], X6,
           [_ball([1] * 6, 0.5, X6)], [_ball([-2] * 6, 0.4, X6)], _ball([0] * 6, 2, X6), [(-2, 2)] * 6,
           horizon=5.0),
    # The PJ04 field with an uncertain damping a in [0.8, 1.2] (x2' = -x1 + x1^3/3 - a x2):
    # a variant (not a published instance) for the parameter option; B depends on a.
    System("PJ04 Ex.1, a in [0.8, 1.2]", "variant of PJ04 Ex. 1 (parameter)", ["x2", "-x1 + x1^3/3 - a*x2"],
           ["x1", "x2"], [["0.25 - (x1 - 1.5)^2 - x2^2"]], [["0.16 - (x1 + 1)^2 - (x2 + 1)^2"]],
           ["9 - x1^2", "9 - x2^2"], [(-3, 3), (-3, 3)], options={"parameters": {"a": (0.8, 1.2)}}),
    # A classic unbounded one: a stable focus on all of R^2 (equilibrium at the origin,
    # domain None); Xu the half plane x >= 2. Textbook (e.g. Khalil, Nonlinear Systems).
    System("stable focus on R^2", "textbook linear focus", ["-x + y", "-x - y"], ["x", "y"],
           [_disc(0, 0, 0.5)], [["x - 2"]], None, [(-5, 5), (-5, 5)]),
]


def _pendulum() -> System:
    # The damped pendulum x' = y, y' = -sin(x) - y (e.g. Khalil, Nonlinear Systems, Ex. 1.2.1
    # with unit constants), certified with sin(x), cos(x) recast as states on the unit circle.
    import sympy

    x, y = sympy.symbols("x y")
    return System("damped pendulum (sin recast)", "textbook (Khalil)", [y, -sympy.sin(x) - y], ["x", "y"],
                  [_disc(0, 0, 0.25)], [["y - 2"]], ["4 - x^2", "9 - y^2"], [(-2, 2), (-3, 3)],
                  options={"recast_trig": True})


SYSTEMS.append(_pendulum())

# FOSSIL 2.0 "Barr2" (x' = exp(-x) + y - 1, y' = -sin(x)^2): not polynomial; the engine
# must refuse it with a message naming the term.
NON_POLYNOMIAL = ("FOSSIL Barr2", "Zhao et al. HSCC 2020 / FOSSIL 2.0")


def _sample(pieces: list[list[str]], names: list[str], bounds: np.ndarray, n: int,
            rng: np.random.Generator) -> np.ndarray:
    out = []
    for piece in pieces:
        polys = [parse_polynomial(g, tuple(names)) for g in piece]
        got = np.zeros((0, bounds.shape[0]))
        for _ in range(200):
            cand = rng.uniform(bounds[:, 0], bounds[:, 1], size=(20 * n, bounds.shape[0]))
            ok = np.all([p.evaluate(cand) >= 0 for p in polys], axis=0)
            got = np.concatenate([got, cand[ok]])
            if len(got) >= n:
                break
        out.append(got[:n])
    return np.concatenate(out)


def _inside(pieces: list[list[str]], names: list[str]) -> Callable[[np.ndarray], bool]:
    polys = [[parse_polynomial(g, tuple(names)) for g in pc] for pc in pieces]
    return lambda z: any(all(p.evaluate(z[None, :])[0] >= 0 for p in pc) for pc in polys)


def soundness(sys_: System, res: BarrierResult, rng: np.random.Generator) -> tuple[bool, str]:
    """Independent check of a verified barrier: signs on samples, and simulated trajectories."""
    assert res.barrier is not None
    par = sys_.options.get("parameters", {})
    names = list(sys_.variables) + list(par)
    bounds = np.array(list(sys_.bounds) + list(par.values()), dtype=float)
    dom = [sys_.domain] if sys_.domain is not None else [[]]
    in_dom = _inside(dom, names)
    in_unsafe = _inside(sys_.unsafe, names)
    k = len(names)
    lift: Callable[[np.ndarray], np.ndarray] = lambda z: z  # noqa: E731
    if sys_.options.get("recast_trig"):
        import sympy

        syms = sympy.symbols(names)
        real = sympy.lambdify(syms, list(sys_.f), "numpy")
        trig = [(names.index(v[4:]), np.sin if v.startswith("sin_") else np.cos) for v in res.variables[k:]]

        def lift(z: np.ndarray) -> np.ndarray:
            z = np.atleast_2d(z)
            return np.column_stack([z] + [fn(z[:, j]) for j, fn in trig])

        def rhs(_t: float, z: np.ndarray) -> np.ndarray:
            return np.array(real(*z), dtype=float)
    else:
        field = [parse_polynomial(e, tuple(names)) for e in sys_.f] + [parse_polynomial("0", tuple(names))] * len(par)

        def rhs(_t: float, z: np.ndarray) -> np.ndarray:
            return np.array([p.evaluate(z.reshape(1, k))[0] for p in field])

    def b_at(z: np.ndarray) -> np.ndarray:
        return res.evaluate(lift(z))

    x0 = _sample(sys_.initial, names, bounds, 400, rng)
    xu = _sample(sys_.unsafe, names, bounds, 400, rng)
    if np.any(b_at(x0) > 0):
        return False, "B > 0 on a sample of X0"
    if len(xu) and np.any(b_at(xu) <= 0):
        return False, "B <= 0 on a sample of Xu"
    # Starts: X0 samples and samples of {B <= 0} in the domain.
    box = rng.uniform(bounds[:, 0], bounds[:, 1], size=(4000, len(names)))
    cert = box[(b_at(box) <= 0) & np.array([in_dom(z) for z in box])]
    starts = np.concatenate([x0[:15], cert[:15]])

    for z0 in starts:
        sol = solve_ivp(rhs, (0.0, sys_.horizon), z0, method="LSODA", max_step=0.05, rtol=1e-8, atol=1e-10)
        for z in sol.y.T:
            if not in_dom(z):
                break
            if in_unsafe(z):
                return False, f"trajectory from {np.round(z0, 3)} reaches Xu"
    return True, f"{len(x0)}/{len(xu)} samples, {len(starts)} trajectories"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    times = []
    for s in SYSTEMS:
        t0 = time.perf_counter()
        res = None
        tried = []
        for deg in (2, 4, 6):
            res = find_barrier(s.f, s.variables, initial=s.initial, unsafe=s.unsafe, domain=s.domain, degree=deg,
                               sample_bounds=s.bounds, **s.options)
            tried.append(f"{deg}: {res.status.name}")
            if res.verified:
                break
        secs = time.perf_counter() - t0
        times.append(secs)
        assert res is not None
        if res.verified:
            ok, why = soundness(s, res, rng)
            deg_s, form, sound = str(res.solution.problem.degree), str(res.form), ("yes" if ok else "NO: ") + (
                "" if ok else why)
        else:
            deg_s, form, sound = "-", "-", "n/a"
        pub = str(s.published_degree) if s.published_degree else "-"
        rows.append((s.name, s.source, pub, res.status.name, deg_s, form, f"{secs:.2f}", s.peer, sound,
                     "; ".join(tried)))
    try:
        import sympy

        x, y = sympy.symbols("x y")
        find_barrier([sympy.exp(-x) + y - 1, -sympy.sin(x) ** 2], [x, y], initial=[x], unsafe=[y], degree=2)
        refused = "NOT refused"
    except ValueError as exc:
        refused = f"refused: {str(exc)[:60]}..."
    rows.append((NON_POLYNOMIAL[0], NON_POLYNOMIAL[1], "-", refused, "-", "-", "-", "FOSSIL 2.0 (NN)", "n/a", ""))
    head = ("system", "source", "published deg", "status", "degree", "form", "time [s]", "peer", "sound", "tried")
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in rows:
            print("| " + " | ".join(r) + " |")
    else:
        for r in rows:
            print("  ".join(r))
    print(f"median time {statistics.median(times):.2f} s, total {sum(times):.1f} s over {len(times)} systems")


if __name__ == "__main__":
    main()
