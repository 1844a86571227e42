"""The grid cells' and the octants' true-loop runs in one batch give each cell's answer of its own runs.

Reference: :func:`split_sides` called on each cell's runs alone (the path before the runs
were batched), on forest3-straddled, with cells that are pure, mixed (the split line of
obstacle 0 runs through X0) and crashing (a box around obstacle 0).
"""

from __future__ import annotations

import numpy as np

from uavcert import pieces
from uavcert.obstruction import split_sides
from uavcert.scenario import load_scenario


def _alone(sc, starts):
    res = split_sides(sc, starts)
    sides = pieces._sides(res.side)
    return sides if res.crash is None and all(len(x) <= 1 for x in sides) else None


def test_batched_cells_agree_with_each_cell_alone():
    sc = load_scenario("forest3-straddled")
    rng = np.random.default_rng(3)
    ini = sc.initial_set
    c0 = np.asarray(sc.obstacles[0].vertices, dtype=float).mean(axis=0)
    xe = np.linspace(ini.lower[0], ini.upper[0], 6)
    pe = np.linspace(ini.lower[2], ini.upper[2], 5)
    boxes = [((xe[i], ini.lower[1], pe[j]), (xe[i + 1], ini.upper[1], pe[j + 1])) for i in range(5) for j in range(4)]
    boxes.append(((c0[0] - 0.5, c0[1] - 0.5, -0.1), (c0[0] + 0.5, c0[1] + 0.5, 0.1)))
    cells = [rng.uniform(lo, hi, size=(12, 3)) for lo, hi in boxes]
    batched = pieces._cells_sides((sc, cells))
    alone = [_alone(sc, c) for c in cells]
    assert batched == alone
    assert batched[-1] is None and split_sides(sc, cells[-1]).crash is not None, "the box on obstacle 0 crashes"
    assert any(b is None for b in batched[:-1]) and any(b is not None for b in batched), "mixed and pure cells"
    assert pieces._cells_sides((sc, [])) == []


def test_batched_octants_agree_with_each_octant_alone():
    sc = load_scenario("forest3-straddled")
    ini = sc.initial_set
    box = (tuple(ini.lower), tuple(ini.upper))
    got = pieces._octant_keys((sc, box, 6, (0, 19, 0, 0)))
    rng = np.random.default_rng([0, 19, 0, 0])
    want = []
    for lo, hi in pieces.octants(box):
        starts = np.concatenate([rng.uniform(lo, hi, size=(6, 3)), pieces.piece_corners((np.array(lo), np.array(hi)))])
        res = split_sides(sc, starts)
        sides = pieces._sides(res.side)
        keys = [pieces._key(pieces._sides(res.side[i:i + 1])) for i in range(len(starts))]
        pure = res.crash is None and all(len(x) <= 1 for x in sides)
        want.append((pieces._key(sides) if pure else None, keys))
    assert got == want
    assert len({k for _, ks in got for k in ks}) > 1, "runs of more than one class: the octants differ"
