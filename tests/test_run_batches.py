"""The grid cells' and the octants' true-loop runs in one batch give each cell's answer of its own runs.

Reference: :func:`split_sides` called on each cell's runs alone (the path before the runs
were batched), on forest3-straddled, with cells that are pure, mixed (the split line of
obstacle 0 runs through X0) and crashing (a box around obstacle 0).
"""

from __future__ import annotations

import types

import numpy as np
import pytest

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


def _stand_in(monkeypatch, calls):
    """A stand-in ``split_sides``: obstacle 0 passed on the right iff x >= 0, obstacle 1 on the left; a run from
    y > 0 collides. Records each batch's size."""

    def split_sides(scenario, starts):
        calls.append(len(starts))
        side = np.column_stack([np.where(starts[:, 0] >= 0, 1, -1), -np.ones(len(starts))]).astype(np.int8)
        return types.SimpleNamespace(side=side, crash=None, collided=starts[:, 1] > 0)

    monkeypatch.setattr(pieces, "split_sides", split_sides)


def _cell(n, x, y=-5.0):
    return np.column_stack([np.full(n, x), np.full(n, y), np.zeros(n)])


@pytest.mark.parametrize("most", [1, 4, 2048])
def test_a_crash_or_a_mix_stays_in_its_own_cell_whatever_the_batches(monkeypatch, most):
    """Cells of 3, 1 and 5 runs around a crashing one and a mixed one, in batches of at most ``most`` runs."""
    calls: list[int] = []
    _stand_in(monkeypatch, calls)
    monkeypatch.setattr(pieces, "RUN_BATCH_MOST", most)
    mixed = np.concatenate([_cell(2, -1.0), _cell(2, 1.0)])
    cells = [_cell(3, 1.0), _cell(1, 1.0, y=1.0), _cell(5, -1.0), mixed, _cell(2, 1.0)]
    got = pieces._cells_sides((None, cells))
    assert got == [[{1}, {-1}], None, [{-1}, {-1}], None, [{1}, {-1}]]
    assert sum(calls) == 15 and all(c <= max(most, 5) for c in calls)
    assert len(calls) == {1: 5, 4: 4, 2048: 1}[most]  # 4: [3, 1], [5], [4], [2]


def test_one_crashing_octant_leaves_its_neighbours_pure(monkeypatch):
    """Box y in [-2, 2]: the octants above y = 0 crash (class None), those below are pure, each with its own
    runs' keys; all eight in one simulation."""
    calls: list[int] = []
    _stand_in(monkeypatch, calls)
    got = pieces._octant_keys((None, ((0.5, -2.0, -0.1), (1.5, 2.0, 0.1)), 4, (0,)))
    lows = [lo for lo, _ in pieces.octants(((0.5, -2.0, -0.1), (1.5, 2.0, 0.1)))]
    assert calls == [8 * (4 + 8)]
    for lo, (key, keys) in zip(lows, got, strict=True):
        assert key == (None if lo[1] >= 0 else "RL") and len(keys) == 12 and set(keys) == {"RL"}
