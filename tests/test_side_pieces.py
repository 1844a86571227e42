"""Pieces of the passing classes no piece has, cut from the boxes left out (:func:`uavcert.pieces.side_pieces`)."""

from __future__ import annotations

import types

import numpy as np
import pytest

import uavcert.pieces as pieces
from uavcert.cells import CellOptions, Piece

X0 = ((0.0, -10.0, -0.1), (1.0, -8.0, 0.1))
OPTS = CellOptions.paper(min_runs=40, side_cells=2)


def vol(box) -> float:
    return float(np.prod(np.subtract(box[1], box[0])))


def overlap(a, b) -> float:
    return float(np.prod(np.clip(np.minimum(a[1], b[1]) - np.maximum(a[0], b[0]), 0.0, None)))


def wedge(monkeypatch, calls: list | None = None) -> None:
    """A stand-in true loop with two obstacles: obstacle 0 is passed on the right iff x >= 0.75 m and
    y <= -9.5 m (a wedge of X0 pure only in cells that also cut y), obstacle 1 always on the left."""

    def split_sides(scenario, starts):
        if calls is not None:
            calls.append(len(starts))
        right = (starts[:, 0] >= 0.75) & (starts[:, 1] <= -9.5)
        side = np.column_stack([np.where(right, 1, -1), -np.ones(len(starts), dtype=int)]).astype(np.int8)
        return types.SimpleNamespace(side=side, crash=None, collided=np.zeros(len(starts), dtype=bool))

    monkeypatch.setattr(pieces, "split_sides", split_sides)
    monkeypatch.setattr(pieces, "_tube_width", lambda sc, p, o: 1.0)


def test_octants_by_hand():
    got = pieces.octants(((0.0, 0.0, 0.0), (2.0, 4.0, 1.0)))
    assert len(got) == 8 and len(set(got)) == 8
    assert ((0.0, 0.0, 0.0), (1.0, 2.0, 0.5)) in got and ((1.0, 2.0, 0.5), (2.0, 4.0, 1.0)) in got
    assert ((1.0, 0.0, 0.5), (2.0, 2.0, 1.0)) in got
    assert all(vol(b) == pytest.approx(1.0) for b in got)
    assert all(overlap(a, b) == 0 for i, a in enumerate(got) for b in got[i + 1:])


def test_the_wedge_is_found_two_cuts_deep_and_the_rest_stays_left_out(monkeypatch):
    """X0's box is mixed. Cut 1: the octant x in [0.5, 1], y in [-10, -9] holds the R runs (and L ones);
    cut 2: its octants x in [0.75, 1], y in [-10, -9.5] are pure RL (a class that disagrees with the
    piece's LL on obstacle 0), in each psi quarter; nothing else is. The first two are chosen, from the
    first cut's octant psi in [-0.1, 0]."""
    wedge(monkeypatch)
    have = [Piece((0.0, -10.0, 0.1), (1.0, -8.0, 0.2), "LL", 40)]  # a piece beside the box
    new, rest = pieces.side_pieces(None, [X0], have, OPTS)
    assert sorted((p.lower, p.upper) for p in new) == [((0.75, -10.0, -0.1), (1.0, -9.5, -0.05)),
                                                       ((0.75, -10.0, -0.05), (1.0, -9.5, 0.0))]
    assert all(p.side == "RL" and p.runs == 40 for p in new)
    boxes = [(p.lower, p.upper) for p in new] + list(rest)
    assert len(rest) == 6 + 1 + 6  # the first cut's pure octants, its other mixed one, the second cut's others
    assert sum(vol(b) for b in boxes) == pytest.approx(vol(X0))
    assert all(overlap(a, b) == pytest.approx(0) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    one, rest1 = pieces.side_pieces(None, [X0], have, OPTS.updated(side_cells=1))
    assert len(one) == 1 and len(rest1) == 14


def test_no_new_class_costs_one_cut_and_leaves_the_boxes(monkeypatch):
    """With pieces of classes RL and LL already, no run is of a new class: the box is cut once (8
    octants classified, their runs in one batch), nothing is chosen and the box stays left out whole. Off:
    nothing is run."""
    calls: list = []
    wedge(monkeypatch, calls)
    have = [Piece((0.0, -10.0, 0.1), (1.0, -8.0, 0.2), "RL", 40), Piece((0.0, -10.0, 0.2), (1.0, -8.0, 0.3), "LL", 40)]
    assert pieces.side_pieces(None, [X0], have, OPTS) == ((), (X0,))
    assert calls == [8 * (40 + 8)]
    calls.clear()
    for off in (0, None):
        assert pieces.side_pieces(None, [X0], [], OPTS.updated(side_cells=off)) == ((), (X0,))
    assert calls == []


def test_a_missed_obstacle_agrees_with_either_side(monkeypatch):
    """A piece of class -L (obstacle 0 missed) agrees with RL and LL, so neither is new; with a piece
    of class R- (obstacle 1 missed), RL is not new but LL is."""
    wedge(monkeypatch)
    assert pieces.side_pieces(None, [X0], [Piece(X0[0], X0[1], "-L", 40)], OPTS)[0] == ()
    # with a piece R-, the L runs are new: the octants of X0 away from the wedge are pure LL
    new, _ = pieces.side_pieces(None, [X0], [Piece(X0[0], X0[1], "R-", 40)], OPTS.updated(side_cells=16))
    # the octants of cut 1 that are pure LL: those with x <= 0.5 or y >= -9 (6 of 8); none of cut 2 is
    # (each touches the wedge's closed faces x = 0.75 or y = -9.5 with a corner)
    assert len(new) == 6 and all(p.side == "LL" for p in new)
    assert all(vol((p.lower, p.upper)) == pytest.approx(vol(X0) / 8) for p in new)


def test_with_no_piece_every_class_is_new_and_most_caps_them_all(monkeypatch):
    """No piece at all: LL (cut 1, 6 candidates) and RL (cut 2, 4) are both new, 2 cells each; ``most``
    caps the total (the classes in sorted order: LL first)."""
    wedge(monkeypatch)
    new, rest = pieces.side_pieces(None, [X0], [], OPTS)
    assert sorted(p.side for p in new) == ["LL", "LL", "RL", "RL"]
    assert sum(vol(b) for b in rest) + sum(p.volume for p in new) == pytest.approx(vol(X0))
    capped, _ = pieces.side_pieces(None, [X0], [], OPTS, most=3)
    assert [p.side for p in capped] == ["LL", "LL", "RL"]
    assert pieces.side_pieces(None, [X0], [], OPTS, most=0)[0] == ()


def test_within_a_cut_the_narrowest_tubes_win_whatever_the_rounding_of_volumes(monkeypatch):
    """A grid cell of forest3's X0 (x [0, 0.25] m, psi [-0.1, -0.05] rad, from linspace): its second cut's
    octants have volumes that differ in the last bits. Wedge: R iff x >= 0.125 m and y <= -9.5 m, so the
    candidates are the 8 octants x in [0.125, 0.25], y in [-10, -9.5] (halves in x, quarters in psi).
    Stand-in width: the octant's volume, so the narrowest is the one of least rounded volume (a ranking by
    volume would put it last)."""
    box = ((0.0, -10.0, -0.1), (0.25, -8.0, -0.05))

    def split_sides(scenario, starts):
        right = (starts[:, 0] >= 0.125) & (starts[:, 1] <= -9.5)
        side = np.column_stack([np.where(right, 1, -1), -np.ones(len(starts), dtype=int)]).astype(np.int8)
        return types.SimpleNamespace(side=side, crash=None, collided=np.zeros(len(starts), dtype=bool))

    monkeypatch.setattr(pieces, "split_sides", split_sides)
    monkeypatch.setattr(pieces, "_tube_width", lambda sc, p, o: p.volume)
    cands = [c for o in pieces.octants(box) for c in pieces.octants(o) if c[0][0] >= 0.125 and c[1][1] <= -9.5]
    assert len(cands) == 8 and len({vol(c) for c in cands}) > 1  # the rounding this test is about
    want = min(cands, key=vol)
    new, _ = pieces.side_pieces(None, [box], [Piece(box[0], box[1], "LL", 40)], OPTS.updated(side_cells=1))
    assert [(p.lower, p.upper) for p in new] == [want]


def test_unposable_candidates_are_skipped_and_the_narrowest_tubes_come_first(monkeypatch):
    """Only candidates whose tubes can be posed become pieces; among them the narrowest tubes first.

    Stand-in widths: not posed below psi = 0; above, 2 m for psi in [0, 0.05] and 1 m above it."""
    wedge(monkeypatch)
    monkeypatch.setattr(pieces, "_tube_width", lambda sc, p, o: None if p.lower[2] < 0 else
                        2.0 if p.lower[2] < 0.05 - 1e-9 else 1.0)
    new, rest = pieces.side_pieces(None, [X0], [Piece(X0[0], X0[1], "LL", 40)], OPTS.updated(side_cells=1))
    assert [(p.lower, p.upper) for p in new] == [((0.75, -10.0, 0.05), (1.0, -9.5, 0.1))]
    assert len(rest) == 6 + 1 + 7
    new2, _ = pieces.side_pieces(None, [X0], [Piece(X0[0], X0[1], "LL", 40)], OPTS.updated(side_cells=16))
    assert [p.lower[2] for p in new2] == [0.05, 0.0]  # both posable ones, the narrower first


@pytest.mark.slow
def test_forest3_straddled_gets_a_proved_chain_on_the_right_of_obstacle_0(tmp_path):
    """The real thing: forest3-straddled's pieces all pass obstacle 0 on the left. side_pieces finds
    cells of class R-- in the boxes left out, and true-loop runs from the first (a fresh draw) all pass
    obstacle 0 on the right. That cell's own tubes leave the guarded headings (measured, docs/results.md),
    so, as verify_region would, its 2 x 2 cells are chained (two processes): one is proved, and its file
    is re-proved from the file alone (about 6 minutes)."""
    from uavcert.campaign import process_map
    from uavcert.cellcheck import check_region_certificate
    from uavcert.cellfile import write_region_certificate
    from uavcert.cells import ChainResult, RegionVerification
    from uavcert.obstruction import split_sides
    from uavcert.region import cut_failed
    from uavcert.scenario import load_scenario

    sc = load_scenario("forest3-straddled")
    opts = CellOptions.paper()
    found, dropped = pieces.passing_pieces(sc, opts)
    found, _ = pieces.split_unposed(sc, found, opts)
    assert found and all(p.side[0] == "L" for p in found)
    new, rest = pieces.side_pieces(sc, dropped, found, opts)
    assert new and all(p.side == "R--" for p in new) and len(new) <= opts.side_cells
    assert sum(vol(b) for b in rest) + sum(p.volume for p in new) == pytest.approx(sum(vol(b) for b in dropped))
    starts = np.random.default_rng(5).uniform(new[0].lower, new[0].upper, size=(200, 3))
    assert set(split_sides(sc, starts).side[:, 0].tolist()) == {1}
    cells = cut_failed(sc, (ChainResult(new[0], (), "not posed"),), opts, process_map(2), lambda msg: None)
    proved = [c for c in cells if c.certified]
    assert len(cells) == 4 and proved, [c.why() for c in cells]
    r = RegionVerification(sc, opts, (proved[0],), rest, "partial", 0.0, (0.0, 0.0), 1, proved[0].piece.volume,
                           1.0, 0.0, 0, 0, 1.0)
    res = check_region_certificate(write_region_certificate(r, tmp_path / "certificate.json"), samples=3000)
    assert res.ok and res.chains == 1 and res.stated_status == "partial" and res.coverage > 0, res.reasons


def test_the_summary_shows_a_side_piece_y_range_and_the_classes_proved():
    """A side piece's line names its y range (a piece over X0's whole y range does not); the classes of the
    proved chains are listed; with side cells off and boxes left out, the next steps name --side-cells."""
    from uavcert.cells import ChainResult, RegionVerification
    from uavcert.polynomial import Polynomial
    from uavcert.scenario import load_scenario

    sc = load_scenario("forest3")  # X0: x [-1, 1] m, y [-10, -8] m, psi [-0.1, 0.1] rad
    b = Polynomial.from_terms({(0, 0, 0): -1.0})
    whole = Piece((-1.0, -10.0, -0.1), (0.0, -8.0, 0.1), "L--", 40)
    side = Piece((0.5, -10.0, -0.1), (1.0, -9.5, 0.0), "R--", 40)
    failed = Piece((0.0, -10.0, -0.1), (0.5, -8.0, 0.1), "LR-", 40)
    chains = tuple(ChainResult(p, (None,), "solved", barriers=(b,), proved=True) for p in (whole, side))
    chains += (ChainResult(failed, (), "no tube: every run left the domain at once"),)
    left = ((0.5, -9.5, -0.1), (1.0, -8.0, 0.1))

    def answer(opts):
        return RegionVerification(sc, opts, chains, (left,), "partial", 0.6, (0.5, 0.7), 10, 0.6, 1.0, 0.0, 0, 0, 1.0)

    lines = answer(OPTS).summary_lines()
    (w,) = [s for s in lines if "class L--" in s]
    (r,) = [s for s in lines if "class R--" in s]
    assert "y [" not in w and "y [-10.00, -9.50] m" in r
    assert any(s.endswith("(per obstacle L left, R right, - missed): L--, R--") for s in lines)
    assert not any("--side-cells" in s for s in answer(OPTS).next_steps())
    assert any("--side-cells 2 chains" in s for s in answer(OPTS.updated(side_cells=0)).next_steps())
