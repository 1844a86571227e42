"""Reading a large certificate file: the bounds test of its JSON tree, with and without the fast pass.

``uavcert check`` bounds every leaf of the file (``uavcert.certificate.validate_tree``).
The baseline keeps the path of every leaf as it walks (``_name_first_fault``, the test
before 2026-12-18); ``validate_tree`` now walks without paths first and names a field
only when that pass fails. Both run on the same parsed tree, alternately, best of
``--repeats``; the file must pass both.

Run:  PYTHONPATH=src python benchmarks/bench_read.py f3s/certificate.json [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from _common import print_ratios

from uavcert.certificate import _Literal, _name_first_fault, _parse_int, validate_tree


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file", help="a certificate file (format /1 or /2)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    text = Path(args.file).read_text(encoding="utf-8")
    t0 = time.perf_counter()
    data = json.loads(text, parse_int=_parse_int, parse_constant=_Literal)
    parse = time.perf_counter() - t0
    runs = [("paths kept for every leaf (baseline)", _name_first_fault), ("fast pass first", validate_tree)]
    best = {name: float("inf") for name, _ in runs}
    for _ in range(args.repeats):
        for name, fn in runs:
            t0 = time.perf_counter()
            fn(data, Path(args.file).name)
            best[name] = min(best[name], time.perf_counter() - t0)
    print(f"{args.file}: {len(text) / 2**20:.0f} MiB, json.loads {parse:.1f} s")
    print_ratios("bounds test", best)


if __name__ == "__main__":
    main()
