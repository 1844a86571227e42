"""Closed-loop vector-field evaluations per second on forest3 (101 rays), one core.

Prints the library's batched kernel next to two baselines run in the same process:
a straightforward per-state loop (numpy over rays x edges, one state at a time) and
a batched pure-numpy Cyrus-Beck version. Ratios are against the per-state loop.

Run:  python benchmarks/bench_field.py [--n 200000]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from uavcert.controller import reactive_yaw_rate  # noqa: E402
from uavcert.scenario import load_scenario  # noqa: E402
from uavcert.sensing import pack_obstacles, ray_directions  # noqa: E402
from uavcert.simulate import closed_loop_field  # noqa: E402


def numpy_ranges(scenario, states):
    """Cyrus-Beck in numpy over (states, rays, edges), obstacle by obstacle."""
    dirs = ray_directions(scenario, states)  # (n, r, 2)
    out = np.full(dirs.shape[:2], np.inf)
    o = states[:, None, :2]
    for poly in scenario.polygons:
        num = poly.offsets[None, None, :] - np.einsum("nrk,ek->nre", np.broadcast_to(o, dirs.shape), poly.normals)
        den = np.einsum("nrk,ek->nre", dirs, poly.normals)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        t_in = np.maximum(np.max(np.where(den < 0, t, -np.inf), axis=2), 0.0)
        t_out = np.minimum(np.min(np.where(den > 0, t, np.inf), axis=2), scenario.sensor.max_range)
        bad = np.any((den == 0) & (num < 0), axis=2)
        hit = (t_in <= t_out) & ~bad
        out = np.minimum(out, np.where(hit, t_in, np.inf))
    return out


def field_from_ranges(scenario, states, ranges):
    v = scenario.aircraft.speed
    u = reactive_yaw_rate(states, ranges, scenario.controller, scenario.sensor)
    return np.stack([-v * np.sin(states[:, 2]), v * np.cos(states[:, 2]), u], axis=1)


def per_state_loop(scenario, states):
    return np.concatenate([field_from_ranges(scenario, s[None], numpy_ranges(scenario, s[None])) for s in states])


def batched_numpy(scenario, states, chunk=2048):
    return np.concatenate(
        [field_from_ranges(scenario, states[a : a + chunk], numpy_ranges(scenario, states[a : a + chunk]))
         for a in range(0, len(states), chunk)]
    )


def rate(fn, scenario, states, repeats=3):
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn(scenario, states)
        best = min(best, time.perf_counter() - t)
    return len(states) / best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--n-loop", type=int, default=2_000)
    args = ap.parse_args()
    s = load_scenario("forest3")
    pack_obstacles(s)
    states = s.domain.sample(np.random.default_rng(0), args.n)
    ref = batched_numpy(s, states[:5000])
    got = closed_loop_field(s, states[:5000])
    assert np.allclose(ref, got, atol=1e-9), "kernel and numpy reference disagree"
    r_loop = rate(per_state_loop, s, states[: args.n_loop], repeats=1)
    r_numpy = rate(batched_numpy, s, states[: args.n // 4], repeats=1)
    r_kernel = rate(closed_loop_field, s, states)
    print(f"forest3, {s.sensor.rays} rays, {sum(len(p.offsets) for p in s.polygons)} edges, one core")
    print(f"{'method':34s} {'evals/s':>12s} {'ratio':>8s}")
    for name, r in (("per-state loop (baseline)", r_loop), ("batched numpy", r_numpy),
                    ("uavcert.closed_loop_field", r_kernel)):
        print(f"{name:34s} {r:12.3g} {r / r_loop:8.1f}x")
    print(f"target 2e5 evals/s: {'met' if r_kernel >= 2e5 else 'NOT met'}")


if __name__ == "__main__":
    main()
