"""What the chain benchmarks share: forest names (a built-in, or ``K:SEED`` for ``random_forest(K, seed=SEED)``),
the ``--margin`` option of the tubes and the first piece of X0."""

from __future__ import annotations

import argparse
from typing import Any

from uavcert.cells import CellOptions, Piece
from uavcert.forests import random_forest
from uavcert.region import passing_pieces, split_unposed
from uavcert.scenario import Scenario, load_scenario

FITTED = ("fitted",)
"""``CellOptions(tubes=FITTED)``: the tube shape of the chain benchmarks whose tables were measured before the
faces tubes (docs/results.md, "Tubes that hold the face below"); they reproduce those tables."""


def scenario(name: str) -> Scenario:
    """``"forest3"`` -> the built-in; ``"4:7"`` -> the random forest of 4 obstacles, seed 7."""
    if ":" in name:
        k, s = name.split(":")
        return random_forest(int(k), seed=int(s))
    return load_scenario(name)


def add_margin(ap: argparse.ArgumentParser) -> None:
    """``--margin M RAD``: the tube margins across the flight [m] and in heading [rad]."""
    ap.add_argument("--margin", nargs=2, type=float, default=None, metavar=("M", "RAD"),
                    help="tube margins across the flight [m] and in heading [rad] (default the preset's)")


def margin(args: argparse.Namespace) -> dict[str, Any]:
    """``{"margin": (m, rad)}`` for ``CellOptions`` when ``--margin`` was given, else ``{}``."""
    return {"margin": tuple(args.margin)} if args.margin else {}


def first_piece(sc: Scenario, opts: CellOptions) -> Piece | None:
    """The largest piece ``verify_region`` chains (``passing_pieces``, then ``split_unposed``); None: no piece."""
    pieces, _ = split_unposed(sc, passing_pieces(sc, opts)[0], opts)
    return pieces[0] if pieces else None


def print_ratios(what: str, best: dict[str, float]) -> None:
    """A markdown table of best times [s], each as a ratio to the first (the baseline run in the same process)."""
    base = next(iter(best.values()))
    print(f"| {what} | time [s] | x baseline |\n|---|---|---|")
    for name, t in best.items():
        print(f"| {name} | {t:.2f} | {t / base:.2f} |")


def region_answer(r: Any) -> tuple[Any, ...]:
    """What two runs of ``verify_region`` must agree on: status, coverage, safe fraction, the chains in order with
    their answers, the true-loop counts and the boxes left out."""
    return (r.status, r.coverage, r.safe_fraction, [(c.piece, c.certified) for c in r.chains], r.true_loop_runs,
            r.true_loop_collisions, r.dropped)
