"""``uavcert check`` of a region file: its chains re-proved in one process against a pool of workers.

The file is re-checked alternately in this process (``mapper=map``, the baseline: the
check before ``--workers``) and with ``process_imap(N)`` for each N of ``--workers``,
best of ``--repeats``; every run must give the same reasons, slabs and coverage. The
file is any region certificate, for example the one of

    uavcert verify forest3-straddled --cells --method paper --out f3s

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_check.py f3s/certificate.json [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from _common import print_ratios  # noqa: E402

from uavcert.campaign import process_imap  # noqa: E402
from uavcert.cellcheck import check_region_certificate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file", help="a uavcert.certificate/2 file")
    ap.add_argument("--workers", type=int, nargs="+", default=[2])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    runs = [("one process (baseline)", map), *((f"{n} worker processes", process_imap(n)) for n in args.workers)]
    best = {name: float("inf") for name, _ in runs}
    answers = {}
    for _ in range(args.repeats):
        for name, mapper in runs:
            t0 = time.perf_counter()
            res = check_region_certificate(args.file, seed=args.seed, mapper=mapper)
            best[name] = min(best[name], time.perf_counter() - t0)
            answers[name] = (res.ok, res.reasons, res.slabs, res.coverage)
    base = answers[runs[0][0]]
    assert all(a == base for a in answers.values()), "the answers differ"
    ok, _, slabs, coverage = base
    print(f"{args.file}: {'every check passed' if ok else 'a check failed'}; {slabs} slabs, coverage {coverage:.3f}")
    print_ratios("re-proved in", best)


if __name__ == "__main__":
    main()
