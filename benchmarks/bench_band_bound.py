"""How much could a better psi' band give the trusted default on the corridor? An upper bound.

Runs the default `verify` (trusted, alternation) on the corridor with the collar and the
psi' error band changed: the band is multiplied by a factor after the fit (0 takes the
model as exact outside the collar). A factor below 1 is UNSOUND: the certificates of those
runs are not claims about the true loop; they only bound what any band, however shaped,
could certify with barriers of this form. Prints the certified fraction, the tightness,
the true-loop collisions (500 runs from each certified set) and the time as a ratio to the
default (1.5 m, factor 1) run first in the same process.

Run:  python benchmarks/bench_band_bound.py [--runs 1.5:1,1.0:0,0.5:0,1.0:0.4]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from uavcert import load_scenario, pipeline, stages  # noqa: E402
from uavcert.campaign import process_map  # noqa: E402
from uavcert.options import VerifyOptions  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", default="1.5:1,1.0:0,0.5:0,1.0:0.4", help="collar [m]:band factor, comma-separated")
    ap.add_argument("--true-loop", type=int, default=500)
    args = ap.parse_args()
    real_fit = stages.fit_closed_loop
    factor = 1.0

    def scaled_fit(*a, **k):  # noqa: ANN002, ANN003, ANN202 - the fit's own signature
        model, report = real_fit(*a, **k)
        d = list(model.disturbance)
        if d:
            d[2] *= factor  # the psi' band; the trig interpolation bounds stay
        return dataclasses.replace(model, disturbance=tuple(d)), report

    stages.fit_closed_loop = scaled_fit  # type: ignore[assignment]
    scenario = load_scenario("corridor")
    base = None
    print(f"{'collar [m]':>10s} {'band x':>6s} {'status':>9s} {'certified':>9s} {'tightness':>9s} "
          f"{'collar-safe':>11s} {'collisions':>10s} {'time [s]':>8s} {'x default':>9s}")
    for run in args.runs.split(","):
        collar, factor = (float(v) for v in run.split(":"))
        t0 = time.perf_counter()
        v = pipeline.verify(scenario, VerifyOptions.trusted(collar=collar, true_loop_samples=args.true_loop),
                            mapper=process_map())
        sec = time.perf_counter() - t0
        base = base or sec
        print(f"{collar:10.2f} {factor:6.2f} {v.status.value.split(':')[0]:>9s} {v.certified_fraction:9.3f} "
              f"{v.tightness or 0:9.3f} {v.collar_safe_fraction or 0:11.3f} "
              f"{v.true_loop.collisions:>4d} / {v.true_loop.n:<3d} {sec:8.1f} {sec / base:9.2f}", flush=True)


if __name__ == "__main__":
    main()
