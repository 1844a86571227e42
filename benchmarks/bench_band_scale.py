"""How small must the trusted psi' bands be? The trusted joint program with every band scaled (issue 16).

A diagnostic, not a certificate: for the first piece of a forest under the trusted preset
(collar 1.5 m, slabs of 2 m, degree 6, cubic psi' models), the slab bands measured by
``fit_slab`` are multiplied by ``scale`` before the joint SOS program of the chain is
solved (``uavcert.chain.solve_chain``), and a solution is proved exactly
(``uavcert.chainproof.prove_chain``). Scale 1 is the trusted method as it runs; scale 0
keeps everything of the trusted reading except the band (the collar, the tubes, the
models); the scales in between bound the band the chain tolerates. Only scale 1 would
be a claim about the true loop. Printed per scale: the largest band, the solver's
status, whether the exact proof passed, and the solve time over the solve at scale 0
in the same process.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_band_scale.py [--only forest3]
        [--scales 0 0.1 0.25 0.5] [--margin 0.3 0.1]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from _common import FITTED, add_margin, margin, scenario  # noqa: E402

from uavcert.cells import CellOptions  # noqa: E402
from uavcert.chain import solve_chain  # noqa: E402
from uavcert.chainproof import prove_chain  # noqa: E402
from uavcert.region import passing_pieces, plan_piece  # noqa: E402
from uavcert.tubes import chain_faults, slab_problem, slab_sets  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["forest3"])
    ap.add_argument("--scales", nargs="+", type=float, default=[0.0, 0.1, 0.25, 0.5])
    add_margin(ap)
    args = ap.parse_args()
    opts = CellOptions.trusted(tubes=FITTED, **margin(args))
    print(f"tube margins {opts.margin[0]:g} m, {opts.margin[1]:g} rad")
    print("| forest | band scale | largest band [rad/s] | joint program | exact proof | solve [s] | solve / scale 0 |")
    print("|---|---|---|---|---|---|---|")
    for name in args.only:
        sc = scenario(name)
        pieces, _ = passing_pieces(sc, opts)
        if not pieces:
            print(f"| {sc.name} | - | - | no piece | - | - | - |")
            continue
        box = pieces[0].box
        frames, slabs = plan_piece(sc, box, opts)
        faults = chain_faults(sc, frames, box)
        if faults:
            print(f"| {sc.name} | - | - | not posed: {faults[0]} | - | - | - |")
            continue
        sets = [slab_sets(sc, frames, k, box, opts.collar) for k in range(len(frames))]
        base = float("nan")
        for scale in args.scales:
            scaled = [dataclasses.replace(s, band=s.band * scale) for s in slabs]
            probs = [slab_problem(sc, scaled[k], sets[k], opts.degree, opts.trig_degrees, opts.gram_margin)
                     for k in range(len(frames))]
            t0 = time.perf_counter()
            sol = solve_chain(probs, sets)
            seconds = time.perf_counter() - t0
            base = seconds if scale == 0 else base
            proved = prove_chain(probs, sets, sol.barriers, sol.certificates).ok if sol.found else None
            print(f"| {sc.name} | {scale:g} | {max(s.band for s in scaled):.3f} | {sol.status} | "
                  f"{'-' if proved is None else ('proved' if proved else 'failed')} | {seconds:.0f} | "
                  f"{seconds / base:.2f} |", flush=True)


if __name__ == "__main__":
    main()
