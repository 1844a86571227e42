"""The command line's argument types and limits: each checks one value and says, in one line, why it is refused.

Used by :mod:`uavcert.cli` as argparse ``type=`` functions; the limits are in
docs/format-additions.md, "Limits".
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from uavcert.cells import LIMITS as CELL_LIMITS
from uavcert.options import COUNT_LIMIT, SEED_LIMIT
from uavcert.scenario import LIMITS
from uavcert.solvers import SOLVERS

COUNT_LIMITS = {
    "samples": COUNT_LIMIT,  # --n, --samples, --true-loop, --safe-samples
    "trajectories": 10_000,  # simulate --trajectories
    "obstacles": int(LIMITS["obstacles"]),  # scenario random --obstacles
    "seed": SEED_LIMIT,  # every --seed
    "degree": 20,  # --degree, --p-degree, --q-degree
    "rounds": 100,  # --refine, --alternate
    "workers": 1024,  # --workers
    "psi_slices": 100,  # headings in --psi-slices
    "grow_rounds": 32,  # verify --cells --grow-domain
    "cut_depth": int(CELL_LIMITS["cut_depth"][1]),  # verify --cells --cut-failed
    "side_cells": int(CELL_LIMITS["side_cells"][1]),  # verify --cells --side-cells
}
"""The largest value of each counted argument (docs/format-additions.md, "Limits")."""

DT_RANGE = (1e-5, 1.0)
"""simulate --dt must lie in this range [s]."""

COLLAR_MAX = 1e6
"""verify --collar must lie in [0, COLLAR_MAX] [m]."""


def _whole(text: str, lowest: int, limit: str) -> int:
    """``text`` as a whole number in ``[lowest, COUNT_LIMITS[limit]]``."""
    if len(text) > 30:  # int() of a million digits is slow; nothing allowed is this long
        raise argparse.ArgumentTypeError(f"must be <= {COUNT_LIMITS[limit]}, got a {len(text)}-character number")
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < lowest:
        raise argparse.ArgumentTypeError(f"must be >= {lowest}, got {value}")
    if value > COUNT_LIMITS[limit]:
        raise argparse.ArgumentTypeError(f"must be <= {COUNT_LIMITS[limit]}, got {value}")
    return value


def _count(limit: str, lowest: int = 1) -> Any:
    """An argparse type: a whole number in ``[lowest, COUNT_LIMITS[limit]]``."""

    def parse(text: str) -> int:
        return _whole(text, lowest, limit)

    parse.__name__ = f"{limit} count"
    return parse


def _even_degree(text: str) -> int:
    """``--degree``: an even whole number in ``[2, COUNT_LIMITS["degree"]]`` (an SOS barrier's degree)."""
    value = _whole(text, 2, "degree")
    if value % 2:
        raise argparse.ArgumentTypeError(f"must be even, got {value}")
    return value


def _positive_int(text: str) -> int:
    return _whole(text, 1, "samples")


def _headings(text: str) -> tuple[float, ...]:
    """``"0,0.3,-0.3"`` -> ``(0.0, 0.3, -0.3)`` [rad]: finite numbers, at least one."""
    try:
        values = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated headings in rad, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"headings must be finite numbers [rad], got {text!r}")
    if len(values) > COUNT_LIMITS["psi_slices"]:
        raise argparse.ArgumentTypeError(f"at most {COUNT_LIMITS['psi_slices']} headings, got {len(values)}")
    return values


def _nonneg_int(text: str) -> int:
    return _whole(text, 0, "samples")


def _dt(text: str) -> float:
    """The RK4 step [s]: a number in :data:`DT_RANGE`."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    if not DT_RANGE[0] <= value <= DT_RANGE[1]:
        raise argparse.ArgumentTypeError(f"must be in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s, got {text}")
    return value


def _metres(text: str, lo: float, hi: float) -> float:
    """``text`` as a finite length [m] in ``[lo, hi]``."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise argparse.ArgumentTypeError(f"must be a number in [{lo:g}, {hi:g}] m, got {text}")
    return value


def _collar(text: str) -> float:
    """The collar [m]: a finite number in ``[0, COLLAR_MAX]``."""
    return _metres(text, 0.0, COLLAR_MAX)


def _solver(text: str) -> str:
    """A solver name of :data:`uavcert.solvers.SOLVERS` that is usable here (a licence, if it needs one).

    Availability is asked of pydrake (``available()`` and ``enabled()``, no solve), only when
    ``--solver`` is given.
    """
    if text not in SOLVERS:
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(SOLVERS)})")
    from uavcert._sos import available_solvers

    usable = available_solvers()
    if text not in usable:
        raise argparse.ArgumentTypeError(
            f"solver {text!r} is not available here (not built in, or no licence); available: {', '.join(usable)}")
    return text


def _slab_length(text: str) -> float:
    """The slab length [m] of ``verify --cells``: in ``uavcert.cells.LIMITS["slab_length"]``."""
    return _metres(text, *CELL_LIMITS["slab_length"])
