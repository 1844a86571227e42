"""Can any certificate hold for the trusted chain's inclusion? An adversary inside the psi' band (issue 16).

A necessary test, cheaper than any SOS program and independent of the barrier's form. The
trusted chain of a piece claims that *every* trajectory of the inclusion

    x' = -v sin psi,  y' = v cos psi,  psi' = m_k(w) + e,  |e| <= scale * band_k

(m_k the slab's cubic psi' model, band_k its measured band, w the slab's tube coordinates)
that starts in the piece stays in the chain of tubes and away from every obstacle grown by
the collar until it leaves the domain's x-y box. One trajectory of the inclusion that
leaves a tube sideways (where x is still inside the domain), enters a grown obstacle, or
reaches the top of a last tube that ends below the domain's top refutes the claim for
that scale: no barrier of any degree or form certifies it. The adversary plays
bang-bang ``e = sigma * scale * band_k`` with five feedback policies (sigma = +1, -1,
the sign that pushes the heading offset v outward, the sign that pushes the cross
offset u outward, and a random telegraph switching every 0.1 s on average), RK4 with
dt = 0.005 s, from 300 uniform starts of the piece and its 8 corners. The kinematics
are exact (the certificate's Chebyshev interpolation error would only widen the
inclusion, so every escape found here is an escape there too).

Printed per forest (trusted preset, first piece, the tubes and models of
``region.certify_piece``): the largest band, then for each scale the fraction of starts
from which some policy escapes, the smallest scale with an escape, and at the largest
scale the fraction of starts from which a trajectory enters a grown obstacle (inside the
tubes, where the models hold; the other escapes leave the tubes sideways). Scale 0 is
the model's own flow (an escape there means the tubes are wrong for the model, not the
band). The last column is the time over the first scale's pass in the same process.

``--reach-tubes ROUNDS`` asks whether tubes shaped to the inclusion could hold it: each
round refits every slab's tube (same y range, same margins) to the true runs and the
states that the inclusion at x1 reaches (constant bands, or with ``--pointwise`` the
pointwise one; trajectories not stopped at the tubes, each slab's model used beyond its
tube), refits the models and their errors, and runs the confined adversary again. A row
per round: the tubes' largest half-widths and heading range, the largest band, the
escapes and those into a grown obstacle; "diverged" where the reach is not finite (a
cubic model used far beyond its tube grows without bound).

``--pointwise`` replaces each slab's constant band by the model's own error at the state,
``|psi'_true(s) - m_k(w)|``: the tightest state-dependent band there is. Any band that a
certificate could use (a polynomial envelope >= the error) contains this inclusion, so an
escape here refutes every state-dependent band too.

``--envelope DEG`` replaces it by a polynomial envelope ``delta_k(w)`` of degree DEG per
slab, the band a certificate could carry (:func:`fit_envelope`: the LP envelope of least
mean above the errors on fresh tube samples, raised by its largest held-out excess, so
it makes the constant band's statistical statement). ``--model-degree`` changes the
degree of the slab models (the trusted preset's 3).

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_band_adversary.py [--only forest3 3:2]
        [--scales 0 0.01 0.02 0.03 0.05 0.1 0.25 1] [--margin 0.6 0.2] [--pointwise | --envelope DEG]
        [--model-degree 3]
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import FITTED, add_margin, first_piece, margin, scenario  # noqa: E402
from scipy.optimize import linprog  # noqa: E402

from uavcert.cells import CellOptions  # noqa: E402
from uavcert.geometry import distance_to_polygon  # noqa: E402
from uavcert.polynomial import (  # noqa: E402
    Polynomial,  # noqa: E402
    monomial_exponents,
    vandermonde,
)
from uavcert.region import plan_piece  # noqa: E402
from uavcert.scenario import Scenario  # noqa: E402
from uavcert.simulate import closed_loop_field  # noqa: E402
from uavcert.tubes import (  # noqa: E402
    Slab,
    _fit_frame,
    _propagate,
    fit_slab,
    heading_range,
    piece_corners,
    tube_samples,
)

FloatArray = np.ndarray
POLICIES = ("+", "-", "v out", "u out", "telegraph")
DT = 0.005


def _slab_of(slabs: list[Slab], y: FloatArray) -> FloatArray:
    """Index of the slab whose y range holds each y (the last one beyond its top)."""
    tops = np.array([s.frame.c[1] + s.frame.A[1][1] for s in slabs])
    return np.minimum(np.searchsorted(tops, y, side="left"), len(slabs) - 1)


def _local(slabs: list[Slab], s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Each state's slab index and its coordinates w in that slab's frame."""
    k = _slab_of(slabs, s[:, 1])
    w = np.empty_like(s)
    for j in np.unique(k):
        w[k == j] = slabs[j].frame.to_w(s[k == j])
    return k, w


def _rates(sc: Scenario, slabs: list[Slab], s: FloatArray, sigma: FloatArray, scale: float,
           pointwise: bool, envelopes: list[Polynomial] | None = None) -> FloatArray:
    """The inclusion's rates [m/s, m/s, rad/s] for the adversary's signs ``sigma``.

    The band: each slab's constant, its envelope ``max(delta_k(w), 0)`` (``envelopes``), or
    the model's |error| at the state (``pointwise``).
    """
    v = sc.aircraft.speed
    out = np.empty_like(s)
    out[:, 0], out[:, 1] = -v * np.sin(s[:, 2]), v * np.cos(s[:, 2])
    k, w = _local(slabs, s)
    true = closed_loop_field(sc, s)[:, 2] if pointwise else None
    for j in np.unique(k):
        m = k == j
        model = slabs[j].model.evaluate(w[m])
        if true is not None:
            band = np.abs(true[m] - model)
        elif envelopes is not None:
            band = np.maximum(envelopes[j].evaluate(w[m]), 0.0)
        else:
            band = slabs[j].band
        out[m, 2] = model + sigma[m] * scale * band
    return out


def escapes(sc: Scenario, slabs: list[Slab], starts: FloatArray, scale: float, collar: float,
            rng: np.random.Generator, pointwise: bool = False, record: list | None = None,
            confine: bool = True, envelopes: list[Polynomial] | None = None) -> tuple[FloatArray, FloatArray]:
    """Per start, whether some policy's trajectory of the inclusion escapes, and whether one enters a grown obstacle.

    ``starts``: ``(n, 3)`` states [m, m, rad]; ``collar`` [m]. A trajectory that becomes
    non-finite or is still flying when the step limit runs out counts as an escape.

    ``record``: every 4th step's states are appended to it; ``confine=False``: leaving a
    tube does not end a trajectory (each slab's model is used beyond its tube), for the
    reach of the inclusion.
    """
    n, p = len(starts), len(POLICIES)
    s = np.repeat(starts, p, axis=0)
    pol = np.tile(np.arange(p), n)
    tele = rng.choice([-1.0, 1.0], size=len(s))
    alive = np.ones(len(s), dtype=bool)
    bad = np.zeros(len(s), dtype=bool)
    crash = np.zeros(len(s), dtype=bool)
    top, dom = slabs[-1].frame.c[1] + slabs[-1].frame.A[1][1], sc.domain
    for step in range(int(4 * (dom.y[1] - dom.y[0]) / (sc.aircraft.speed * DT)) + 10):
        idx = np.flatnonzero(alive)
        if not len(idx):
            break
        cur = s[idx]
        if record is not None and step % 4 == 0:
            record.append(cur.copy())
        _, w = _local(slabs, cur)
        flip = rng.random(len(idx)) < DT / 0.1
        tele[idx[flip]] *= -1
        pi = pol[idx]
        sigma = np.select([pi == 0, pi == 1, pi == 2, pi == 3],
                          [np.ones(len(idx)), -np.ones(len(idx)), np.sign(w[:, 2]) + (w[:, 2] == 0),
                           -np.sign(w[:, 0]) - (w[:, 0] == 0)], tele[idx])
        inside_x = (cur[:, 0] >= dom.x[0]) & (cur[:, 0] <= dom.x[1])
        out_tube = inside_x & ((np.abs(w[:, 0]) > 1) | (np.abs(w[:, 2]) > 1)) & confine
        hit = np.zeros(len(idx), dtype=bool)
        for poly in sc.polygons:
            hit |= distance_to_polygon(cur[:, :2], poly) < collar
        ended = cur[:, 1] >= top
        lost = ~np.all(np.isfinite(cur), axis=1)  # a state that is not finite is no safe exit
        crash[idx] |= hit
        bad[idx] |= out_tube | hit | lost | (ended & inside_x & (top < dom.y[1] - 1e-9))
        done = out_tube | hit | ended | ~inside_x | lost
        alive[idx[done]] = False
        live = ~done
        c, sg = cur[live], sigma[live]
        k1 = _rates(sc, slabs, c, sg, scale, pointwise, envelopes)
        k2 = _rates(sc, slabs, c + 0.5 * DT * k1, sg, scale, pointwise, envelopes)
        k3 = _rates(sc, slabs, c + 0.5 * DT * k2, sg, scale, pointwise, envelopes)
        k4 = _rates(sc, slabs, c + DT * k3, sg, scale, pointwise, envelopes)
        s[idx[live]] = c + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    bad |= alive  # still flying when the step limit ran out: not shown safe
    return bad.reshape(n, p).any(axis=1), crash.reshape(n, p).any(axis=1)


def fit_envelope(w: FloatArray, err: FloatArray, w_held: FloatArray, err_held: FloatArray,
                 degree: int) -> tuple[Polynomial, int]:
    """A polynomial ``delta(w)`` of ``degree`` above the errors ``err`` [rad/s] at ``w``, raised to hold out-of-sample.

    The LP ``min sum_i delta(w_i)`` subject to ``delta(w_i) >= |err_i|`` (the envelope
    with the least mean over the tube's samples), then its constant term raised by the
    largest excess ``|err_j| - delta(w_j)`` on the held-out samples (if positive). So
    ``|error| <= delta`` on every held-out sample, and with confidence 0.95 on at least a
    fraction ``1 - ln(20) / len(w_held)`` of the tube: the statement of the constant band
    (degree 0 gives the largest error over both sets). Returns the envelope and the
    number of held-out samples behind it.
    """
    mons = monomial_exponents(3, degree)
    vand = vandermonde(w, mons)
    res = linprog(vand.mean(axis=0), A_ub=-vand, b_ub=-np.abs(err), bounds=[(None, None)] * len(mons),
                  method="highs")
    coef = np.asarray(res.x, dtype=np.float64) if res.status == 0 else np.zeros(len(mons))
    if res.status != 0:
        coef[0] = float(np.max(np.abs(err))) if len(err) else 0.0
    env = Polynomial(mons, coef)
    excess = float(np.max(np.abs(err_held) - env.evaluate(w_held))) if len(w_held) else math.inf
    if excess > 0:
        coef = coef.copy()
        coef[0] += excess * (1 + 1e-9)
        env = Polynomial(mons, coef)
    return env, len(w_held)


def slab_envelopes(sc: Scenario, slabs: list[Slab], opts: CellOptions, degree: int) -> tuple[list[Polynomial],
                                                                                        float, float]:
    """Each slab's error envelope of ``degree`` (:func:`fit_envelope`, fresh samples of its tube).

    Also returns the largest mean envelope over the slabs (means on the fitting samples)
    and the largest constant band [rad/s].
    """
    rng = np.random.default_rng([opts.seed, 37])
    out, env_mean, band_mean = [], 0.0, 0.0
    for sl in slabs:
        w, st = tube_samples(sc, sl.frame, opts.samples, rng, opts.collar)
        wt, stt = tube_samples(sc, sl.frame, opts.samples, rng, opts.collar)
        err = closed_loop_field(sc, st)[:, 2] - sl.model.evaluate(w)
        errt = closed_loop_field(sc, stt)[:, 2] - sl.model.evaluate(wt)
        env, _ = fit_envelope(w, err, wt, errt, degree)
        out.append(env)
        env_mean = max(env_mean, float(np.mean(np.maximum(env.evaluate(w), 0.0))))
        band_mean = max(band_mean, sl.band)
    return out, env_mean, band_mean


def reach_tubes(sc: Scenario, opts: CellOptions, slabs: list[Slab], starts: FloatArray, rounds: int,
                pointwise: bool) -> None:
    """Tubes refitted to the reach of the inclusion at x1, ``rounds`` times; a row per round."""
    true_seen, _ = _propagate(sc, starts, sc.domain.y[1])
    for it in range(1, rounds + 1):
        reach: list = []
        escapes(sc, slabs, starts, 1.0, opts.collar, np.random.default_rng([opts.seed, 31]), pointwise, reach, False)
        states = np.concatenate(reach + [true_seen])
        frames = []
        for sl in slabs:
            a, b = sl.frame.c[1] - sl.frame.A[1][1], sl.frame.c[1] + sl.frame.A[1][1]
            part = states[(states[:, 1] >= a) & (states[:, 1] <= b)]
            if not np.all(np.isfinite(states)) or not len(part) or np.max(np.abs(part[:, 2])) > np.pi:
                print(f"| {sc.name} | {it} | diverged | - | - | - | - | - |", flush=True)
                return
            frames.append(_fit_frame(part, a, b, opts.margin))
        rng = np.random.default_rng([opts.seed, 11, it])
        slabs = [fit_slab(sc, f, opts.model_degree, opts.samples, opts.collar, rng, True) for f in frames]
        bad, crash = escapes(sc, slabs, starts, 1.0, opts.collar, np.random.default_rng([opts.seed, 31]), pointwise)
        heads = [heading_range(f) for f in frames]
        print(f"| {sc.name} | {it} | {max(f.A[0][0] for f in frames):.2f} | {max(f.A[2][2] for f in frames):.2f} | "
              f"[{min(h[0] for h in heads):.2f}, {max(h[1] for h in heads):.2f}] | "
              f"{max(s.band for s in slabs):.2f} | {np.mean(bad):.2f} | {np.mean(crash):.2f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["forest3", "3:2", "4:2", "4:7", "5:4", "6:4", "6:9"])
    ap.add_argument("--scales", nargs="+", type=float, default=[0.0, 0.01, 0.02, 0.03, 0.05, 0.1, 0.25, 1.0])
    ap.add_argument("--starts", type=int, default=300)
    band = ap.add_mutually_exclusive_group()
    band.add_argument("--pointwise", action="store_true",
                      help="the band at each state is the model's own |error| there (the tightest state-dependent "
                           "band)")
    band.add_argument("--envelope", type=int, default=None, metavar="DEG",
                      help="the band at each state is the slab's fitted error envelope of this degree in w")
    ap.add_argument("--reach-tubes", type=int, default=0, metavar="ROUNDS",
                    help="instead: refit the tubes to the reach of the inclusion (x1) this many rounds")
    ap.add_argument("--model-degree", type=int, default=CellOptions.model_degree,
                    help="degree of each slab's psi' model (the trusted preset's: %(default)s)")
    add_margin(ap)
    args = ap.parse_args()
    if args.envelope is not None and args.reach_tubes:
        ap.error("--envelope does not apply with --reach-tubes (constant or --pointwise bands only)")
    args.scales = sorted(args.scales)
    opts = CellOptions.trusted(model_degree=args.model_degree, tubes=FITTED, **margin(args))
    print(f"tube margins {opts.margin[0]:g} m, {opts.margin[1]:g} rad; collar {opts.collar:g} m; "
          f"psi' models of degree {opts.model_degree}; "
          f"policies {', '.join(POLICIES)}")
    print("band: " + ("the pointwise |error| of the model (state-dependent)" if args.pointwise else
                      f"each slab's error envelope of degree {args.envelope} in w" if args.envelope is not None else
                      "each slab's constant band"))
    if args.reach_tubes:
        print("| forest | round | largest r_x [m] | largest r_psi [rad] | headings [rad] | largest band [rad/s] | "
              "escapes (x1) | into an obstacle |")
        print("|---|---|---|---|---|---|---|---|")
    else:
        head = " | ".join(f"x{c:g}" for c in args.scales)
        print(f"| forest | slabs | largest band [rad/s] | {head} | first scale with an escape | "
              "into an obstacle at the largest scale | time / scale 0 |")
        print("|---|---|---|" + "---|" * len(args.scales) + "---|---|---|")
    for name in args.only:
        sc = scenario(name)
        piece = first_piece(sc, opts)
        if piece is None:
            print(f"| {sc.name} | - | - |" + " - |" * len(args.scales) + " no piece | - |", flush=True)
            continue
        box = piece.box
        _, slabs = plan_piece(sc, box, opts)
        lo, hi = (np.asarray(b, dtype=float) for b in box)
        draw = np.random.default_rng([opts.seed, 29])
        starts = np.concatenate([draw.uniform(lo, hi, size=(args.starts, 3)), piece_corners((lo, hi))])
        if args.reach_tubes:
            reach_tubes(sc, opts, slabs, starts, args.reach_tubes, args.pointwise)
            continue
        envs, label = None, f"{max(s.band for s in slabs):.2f}"
        if args.envelope is not None:
            envs, env_mean, band_max = slab_envelopes(sc, list(slabs), opts, args.envelope)
            label = f"{band_max:.2f} (largest mean envelope {env_mean:.2f})"
        cells, first, base = [], "none", float("nan")
        for scale in args.scales:
            t0 = time.perf_counter()
            bad, crash = escapes(sc, list(slabs), starts, scale, opts.collar, np.random.default_rng([opts.seed, 31]),
                                 args.pointwise, envelopes=envs)
            sec = time.perf_counter() - t0
            base = sec if np.isnan(base) else base
            cells.append(f"{np.mean(bad):.2f}")
            if bad.any() and first == "none":
                first = f"{scale:g}"
        into = f"{np.mean(crash):.2f}"
        print(f"| {sc.name} | {len(slabs)} | {label} | {' | '.join(cells)} | {first} | "
              f"{into} | {sec / base:.2f} |", flush=True)


if __name__ == "__main__":
    main()
