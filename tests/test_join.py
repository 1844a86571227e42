"""Joined pieces: touching boxes of one passing class chained as one (``CellOptions.join``).

Known answers: which boxes touch, their groups and their union's volume are worked out by
hand; each box of a joined piece gets its own initial set, exact in rationals, positive
inside that box and negative beside it; a box outside slab 0's tube is named. On the free
toy (no obstacle, every state safe) an L-shaped union of three quarters of X0 must be
proved as one chain that certifies every sampled state of each quarter; without the
identity of one box's initial condition the exact proof must fail, and a region file
whose box was moved must fail ``uavcert check``.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from uavcert.cells import CellOptions, ChainResult, Piece
from uavcert.polynomial import Polynomial
from uavcert.scenario import load_scenario, scenario_from_dict

TOY = CellOptions.paper(slab_length=4.0, degree=4, runs=60, samples=600, true_loop=200, coverage_samples=2000,
                        strips=2, min_runs=10)

# three quarters of X0 (x in [-1, 1] m, psi in [-0.1, 0.1] rad, y in [-10, -8] m), an L in (x, psi)
A = Piece((-1.0, -10.0, -0.1), (0.0, -8.0, 0.0), "L", 30)
B = Piece((0.0, -10.0, -0.1), (1.0, -8.0, 0.0), "L", 20)
C = Piece((-1.0, -10.0, 0.0), (0.0, -8.0, 0.1), "L", 10)


def _free():
    d = load_scenario("forest3").to_dict()
    d.update(name="toy", obstacles=[])
    d["domain"].update(y=[-12.0, -2.0], x=[-12.0, 12.0])
    return scenario_from_dict(d, source="toy.toml")


def test_touching_by_hand():
    from uavcert.pieces import touching

    unit = ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    assert touching(unit, ((1.0, 0.0, 0.0), (2.0, 1.0, 1.0)))  # a shared face
    assert touching(unit, ((1.0, 0.5, 0.5), (2.0, 3.0, 3.0)))  # part of a face
    assert touching(unit, ((0.5, 0.5, 0.5), (2.0, 2.0, 2.0)))  # overlapping
    assert not touching(unit, ((1.0, 1.0, 0.0), (2.0, 2.0, 1.0)))  # an edge only
    assert not touching(unit, ((1.0, 1.0, 1.0), (2.0, 2.0, 2.0)))  # a corner only
    assert not touching(unit, ((1.5, 0.0, 0.0), (2.0, 1.0, 1.0)))  # apart


def test_first_overlap_by_hand():
    """Boxes that share a face do not overlap; the first pair that shares a volume is named."""
    from uavcert.cells import first_overlap

    boxes = [(A.lower, A.upper), (B.lower, B.upper), (C.lower, C.upper)]  # an L: faces shared only
    assert first_overlap(boxes) is None
    assert first_overlap([*boxes, ((-0.5, -9.0, -0.05), (0.5, -8.5, 0.05))]) == (0, 3)


def test_joined_piece_by_hand():
    """The L of A, B, C: bounding box X0, volume 3 x 0.2 m^2 rad, the largest box first; its split gives them back."""
    from uavcert.pieces import joined

    j = joined([C, B, A])
    assert (j.lower, j.upper) == ((-1.0, -10.0, -0.1), (1.0, -8.0, 0.1))
    assert j.parts == ((A.lower, A.upper), (C.lower, C.upper), (B.lower, B.upper))  # equal volumes: by lower corner
    assert (j.side, j.runs) == ("L", 60)
    assert j.volume == pytest.approx(0.6)  # 3 quarters of 2 m x 2 m x 0.2 rad
    # the missing quarter x in [0, 1], psi in [0, 0.1] lies in the bounding box but not in the piece
    assert j.overlap(np.array([0.0, -10.0, 0.0]), np.array([1.0, -8.0, 0.1])) == 0.0
    assert j.overlap(np.array([-0.5, -10.0, -0.05]), np.array([0.5, -8.0, 0.05])) == pytest.approx(3 * 0.5 * 2 * 0.05)
    assert [(p.lower, p.upper, p.side) for p in j.split()] == [(p.lower, p.upper, "L") for p in (A, C, B)]
    assert [p.runs for p in j.split()] == [20, 20, 20]  # 60 runs shared by volume
    assert all(p.within(j) for p in j.split()) and not j.within(j)
    assert A.boxes[0][0].tolist() == list(A.lower) and len(j.boxes) == 3 and A.split() == (A,)
    # the fourth quarter lies in the bounding box but in none of the boxes: not a cell of the joined piece
    fourth = Piece((0.0, -10.0, 0.0), (1.0, -8.0, 0.1), "R", 10)
    assert not fourth.within(j) and fourth.within(Piece(j.lower, j.upper))
    with pytest.raises(ValueError, match="overlap"):
        joined([A, Piece((-0.5, -10.0, -0.1), (0.5, -8.0, 0.0), "L", 10)])


def test_join_classes_joins_touching_boxes_of_one_class_where_posed(monkeypatch):
    """A, B, C (class L) touch; D (class R) touches A but is of another class; E (class L) is apart. With every
    union posable: the L of A, B, C, then D and E alone. Where the union cannot be posed its boxes stay."""
    import uavcert.pieces as pieces

    D = Piece((-2.0, -10.0, -0.1), (-1.0, -8.0, 0.1), "R", 10)
    E = Piece((3.0, -10.0, -0.1), (4.0, -8.0, 0.1), "L", 10)
    asked: list[Piece] = []

    def posed(job):
        asked.append(job[1])
        assert job[2].tubes == TOY.tubes[:1]  # posed with the first shape, the one its chain will use
        return ok

    monkeypatch.setattr(pieces, "_posed_job", posed)
    ok = True
    out = pieces.join_classes(_free(), [A, D, B, E, C], TOY)
    assert len(asked) == 1 and asked[0] == pieces.joined([C, B, A])
    assert out == (pieces.joined([A, B, C]), D, E)  # the joined piece where its first box was
    ok, asked[:] = False, []
    assert pieces.join_classes(_free(), [A, D, B, E, C], TOY) == (A, D, B, E, C) and len(asked) == 1


def test_each_box_of_a_joined_piece_gets_its_own_initial_set():
    """slab_sets: an initial set per box, each >= 0 exactly at its box's centre and < 0 at the other boxes' centres."""
    from uavcert.pieces import joined
    from uavcert.tubes import chain_faults, plan_frames, slab_sets

    sc = _free()
    j = joined([A, B, C])
    first, *more = j.boxes
    frames = plan_frames(sc, first, TOY.slab_length, TOY.margin, TOY.runs, np.random.default_rng(0), "joined", more)
    assert chain_faults(sc, frames, first, more) == []
    st = slab_sets(sc, frames, 0, first, TOY.collar, more)
    sets = [st["initial"], *st["more_initial"]]
    assert len(sets) == 3 and slab_sets(sc, frames, 1, first, TOY.collar, more)["more_initial"] == []
    for i in range(len(j.boxes)):
        for k, (olo, ohi) in enumerate(j.boxes):
            w = frames[0].to_w(((olo + ohi) / 2)[None, :])[0]
            vals = [float(g.to_polynomial().evaluate(w[None, :])[0]) for g in sets[i]]
            assert (min(vals) > 0) == (i == k)
    far = (np.array([8.0, -10.0, 0.0]), np.array([9.0, -8.0, 0.1]))
    assert "box 3 of the piece is not inside slab 0's tube" in chain_faults(sc, frames, first, [*more, far])


def test_a_failed_joined_piece_is_chained_box_by_box_then_cut(monkeypatch):
    """cut_failed: the joined piece's boxes first (no cut), then the 2 x 2 cells of a box not proved (cut 1)."""
    from uavcert.pieces import joined, quarters
    from uavcert.region import cut_failed

    seen: list[Piece] = []
    proved = {(B.lower, B.upper), (C.lower, C.upper)}

    def run(fn, jobs):
        seen.extend(p for _, p, _ in jobs)
        return [ChainResult(p, (None,), "solved", barriers=(Polynomial.from_terms({(0, 0, 0): -1.0}),), proved=True)
                if (p.lower, p.upper) in proved else ChainResult(p, (), "infeasible") for _, p, _ in jobs]

    j = joined([A, B, C])
    said: list[str] = []
    out = cut_failed(_free(), (ChainResult(j, (), "infeasible"),), TOY, run, said.append)
    a = j.split()[0]
    assert seen == [*j.split(), *quarters(a)] and len(out) == 7
    assert [m for m in said if not m.startswith("chain ")] == [
        "3 boxes of the 1 joined piece not proved, chained one by one",
        "cut 1: 4 cells (2 x 2 in x and psi) of the 1 chain not proved"]
    seen.clear()
    assert len(cut_failed(_free(), (ChainResult(j, (), "infeasible"),), TOY.updated(cut_depth=None), run,
                          said.append)) == 3 and seen == list(j.split())


def test_covered_volume_counts_a_joined_piece_by_its_boxes():
    """A proved L of three quarters and a proved fourth quarter inside its bounding box: disjoint, 0.8 in all."""
    from uavcert.pieces import joined
    from uavcert.region import _covered

    def ok(p):
        return ChainResult(p, (None,), "solved", barriers=(Polynomial.from_terms({(0, 0, 0): -1.0}),), proved=True)

    fourth = Piece((0.0, -10.0, 0.0), (1.0, -8.0, 0.1), "L", 10)
    lo, hi = np.array([-1.0, -10.0, -0.1]), np.array([1.0, -8.0, 0.1])
    assert _covered((ok(joined([A, B, C])), ok(fourth)), lo, hi) == pytest.approx(0.8)
    with pytest.raises(RuntimeError, match="overlap"):
        _covered((ok(joined([A, B, C])), ok(A)), lo, hi)


def test_a_joined_piece_is_chained_with_the_first_shape_only(monkeypatch):
    """Its chain stubbed infeasible: no other shape is tried (its boxes get them, chained after it)."""
    import uavcert.chainpiece as chainpiece
    import uavcert.region as region
    from uavcert.pieces import joined

    monkeypatch.setattr(chainpiece, "solve_chain", lambda *a, **k: chainpiece.ChainSolution(status="infeasible",
                                                                                           solver="s"))
    ch = region.certify_piece((_free(), joined([A, B, C]), TOY))
    assert (ch.tubes, ch.earlier, ch.certified) == (TOY.tubes[0], (), False)
    box = region.certify_piece((_free(), A, TOY))
    assert box.tubes == TOY.tubes[-1] and len(box.earlier) == len(TOY.tubes) - 1  # a box tries every shape


@pytest.fixture(scope="module")
def l_chain():
    """The L of A, B, C on the free toy, chained for real."""
    from uavcert.pieces import joined
    from uavcert.region import certify_piece

    sc = _free()
    return sc, certify_piece((sc, joined([A, B, C]), TOY))


def test_a_joined_chain_certifies_every_box(l_chain):
    """No obstacle: the one chain must be proved and certify every sampled state of each box (not the fourth
    quarter: nothing asks for it); without box 2's initial identity the exact proof must fail."""
    from uavcert.chainproof import prove_chain
    from uavcert.tubes import slab_problem, slab_sets

    sc, ch = l_chain
    assert ch.certified, ch.why()
    rng = np.random.default_rng(3)
    for lo, hi in ch.piece.boxes:
        assert ch.mask(sc, rng.uniform(lo, hi, size=(500, 3))).all()
    labels = [(c.condition, c.piece) for c in ch.certificates[0] if c.condition == "initial"]
    assert labels == [("initial", 0), ("initial", 1), ("initial", 2)]
    frames = tuple(s.frame for s in ch.slabs)
    first, *more = ch.piece.boxes
    sets = [slab_sets(sc, frames, k, first, TOY.collar, more) for k in range(len(frames))]
    probs = [slab_problem(sc, ch.slabs[k], sets[k], TOY.degree, TOY.trig_degrees, TOY.gram_margin)
             for k in range(len(frames))]
    assert prove_chain(probs, sets, ch.barriers, ch.certificates).ok
    drop = tuple(c for c in ch.certificates[0] if (c.condition, c.piece) != ("initial", 2))
    pr = prove_chain(probs, sets, ch.barriers, (drop, *ch.certificates[1:]))
    assert not pr.ok and "slab 0: initial[2]: no SOS identity supplied" in pr.reasons


def test_a_joined_region_file_checks_and_a_moved_box_fails(l_chain, tmp_path):
    """The region file of the L: ``uavcert check`` re-proves it (partial: the fourth quarter is not a proved box, so a
    file that says verified fails);
    moving box 1 (C's upper x from 0 to 0.5 m, the bounding box unchanged) breaks its initial identity."""
    from uavcert.cellcheck import check_region_certificate
    from uavcert.cellfile import write_region_certificate
    from uavcert.cells import RegionVerification

    sc, ch = l_chain
    from uavcert.simulate import wilson_interval

    x0 = sc.initial_set.sample(np.random.default_rng(4), 2000)
    inside = ch.mask(sc, x0)
    r = RegionVerification(sc, TOY, (ch,), (), "partial", float(inside.mean()),
                           wilson_interval(int(inside.sum()), len(x0)), len(x0), 0.75, 1.0, 0.001, 0, 0, 1.0)
    path = write_region_certificate(r, tmp_path / "certificate.json")
    data = json.loads(path.read_text())
    parts = data["proof"]["chains"][0]["piece"]["parts"]
    assert parts == [[list(lo), list(hi)] for lo, hi in ch.piece.parts]
    res = check_region_certificate(path, samples=3000, seed=1)
    assert res.ok and not res.verified and res.chains == 1, res.reasons
    # the barrier may hold more than the boxes, but only the boxes are proved: three quarters of X0, not verified
    data["status"] = "verified"
    path.write_text(json.dumps(data))
    res = check_region_certificate(path, samples=3000, seed=1)
    assert "status verified, but the proved pieces do not cover X0" in res.reasons, res.reasons
    data["status"] = "partial"
    parts[1][1][0] = 0.5
    path.write_text(json.dumps(data))
    res = check_region_certificate(path, samples=3000, seed=1)
    assert not res.ok and any("initial[1]" in why for why in res.reasons), res.reasons
    assert dataclasses.replace(ch.piece, parts=()).volume == pytest.approx(0.8)
