"""Closed-loop vector-field evaluations per second on forest3 (101 rays), one core.

Prints the library's batched kernel next to three baselines run in the same process:
a straightforward per-state loop (numpy over rays x edges, one state at a time), a
batched pure-numpy Cyrus-Beck version, and the library's field with the range weight
computed on every ray as before 2026-12-17 (bit for bit the same field). Ratios are
against the per-state loop.

Run:  python benchmarks/bench_field.py [--n 200000]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from uavcert import controller  # noqa: E402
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


def dense_range_weight(ranges, c3):
    """The range weight as uavcert computed it before 2026-12-17: on every ray, hit or not."""
    r = np.asarray(ranges, dtype=float)
    hit = np.isfinite(r)
    rho = np.where(hit, r, 0.0) / c3
    return np.where(hit, (1.0 - rho) ** 2 / (1.0 + rho**3), 0.0)


def with_dense_weight(scenario, states):
    """:func:`closed_loop_field` with :func:`dense_range_weight` in place of the library's."""
    lean = controller.range_weight
    controller.range_weight = dense_range_weight
    try:
        return closed_loop_field(scenario, states)
    finally:
        controller.range_weight = lean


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
    r_dense = rate(with_dense_weight, s, states)
    assert np.array_equal(with_dense_weight(s, states[:5000]), got), "the two range weights disagree"
    print(f"forest3, {s.sensor.rays} rays, {sum(len(p.offsets) for p in s.polygons)} edges, one core")
    print(f"{'method':34s} {'evals/s':>12s} {'ratio':>8s}")
    for name, r in (("per-state loop (baseline)", r_loop), ("batched numpy", r_numpy),
                    ("closed_loop_field, dense weight", r_dense), ("uavcert.closed_loop_field", r_kernel)):
        print(f"{name:34s} {r:12.3g} {r / r_loop:8.1f}x")
    print(f"target 2e5 evals/s: {'met' if r_kernel >= 2e5 else 'NOT met'}")


if __name__ == "__main__":
    main()
