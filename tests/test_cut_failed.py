"""Cutting pieces whose chain is not proved (``CellOptions.cut_depth``, :func:`uavcert.region.cut_failed`).

Known answers: the 2 x 2 cells of a box are its quarters (by hand); on the free toy (no
obstacle, every state safe) a piece made to fail must come back as four proved cells that
certify all of X0, so the status is ``verified`` again; stand-in chains count the cuts
without any solver.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavcert.cells import CellOptions, ChainResult, Piece
from uavcert.polynomial import Polynomial
from uavcert.scenario import load_scenario, scenario_from_dict

TOY = CellOptions.paper(slab_length=4.0, degree=4, runs=60, samples=600, true_loop=200, coverage_samples=2000,
                        strips=2, min_runs=10)
PIECE = Piece((-1.0, -10.0, -0.1), (1.0, -8.0, 0.1), "LR", 40)


def _free():
    d = load_scenario("forest3").to_dict()
    d.update(name="toy", obstacles=[])
    d["domain"].update(y=[-12.0, -2.0], x=[-12.0, 12.0])
    return scenario_from_dict(d, source="toy.toml")


def test_quarters_by_hand():
    from uavcert.pieces import quarters

    cells = quarters(PIECE)
    assert [(c.lower, c.upper) for c in cells] == [
        ((-1.0, -10.0, -0.1), (0.0, -8.0, 0.0)), ((-1.0, -10.0, 0.0), (0.0, -8.0, 0.1)),
        ((0.0, -10.0, -0.1), (1.0, -8.0, 0.0)), ((0.0, -10.0, 0.0), (1.0, -8.0, 0.1))]
    assert all(c.side == "LR" and c.runs == 10 for c in cells)
    assert sum(c.volume for c in cells) == pytest.approx(PIECE.volume)
    assert all(c.within(PIECE) for c in cells) and not PIECE.within(PIECE) and not PIECE.within(cells[0])


B = Polynomial.from_terms({(0, 0, 0): -1.0})  # a stand-in barrier: a chain counts as proved with it


def _proved(p: Piece, slabs: int = 2) -> ChainResult:
    return ChainResult(p, (None,) * slabs, "solved", barriers=(B,) * slabs, proved=True)


def _stand_in(certified=(), no_tube=()):
    """A ``run`` mapper: chains of the pieces in ``certified`` are proved, those in ``no_tube`` have no tube,
    the others are infeasible; it records the pieces it chains."""
    seen: list[Piece] = []

    def run(fn, jobs):
        out = []
        for _, p, _ in jobs:
            seen.append(p)
            status = "no tube: every run left the domain at once" if p in no_tube else "infeasible"
            out.append(_proved(p) if p in certified else ChainResult(p, (), status))
        return out

    return run, seen


def test_cuts_go_as_deep_as_asked_and_skip_pieces_without_a_tube():
    from uavcert.pieces import quarters
    from uavcert.region import NO_TUBE, cut_failed

    sc = _free()
    said: list[str] = []
    parent = (ChainResult(PIECE, (), "infeasible"),)
    run, seen = _stand_in()
    out = cut_failed(sc, parent, TOY.updated(cut_depth=2), run, said.append)
    assert len(out) == 4 + 16 and seen == [c.piece for c in out]
    assert said[0] == "cut 1: 4 cells (2 x 2 in x and psi) of the 1 chain not proved"
    assert said[5] == "cut 2: 16 cells (2 x 2 in x and psi) of the 4 chains not proved"
    assert sum(c.piece.volume for c in out[4:]) == pytest.approx(PIECE.volume)
    assert cut_failed(sc, parent, TOY.updated(cut_depth=None), run, said.append) == ()
    assert cut_failed(sc, (ChainResult(PIECE, (), NO_TUBE),), TOY, run, said.append) == ()
    # depth 2 with one cell proved and one without a tube: only the other two are cut again
    q = quarters(PIECE)
    run, seen = _stand_in(certified=(q[0],), no_tube=(q[1],))
    out = cut_failed(sc, parent, TOY.updated(cut_depth=2), run, said.append)
    assert [c.piece for c in out[4:]] == [*quarters(q[2]), *quarters(q[3])]
    assert [c.certified for c in out[:4]] == [True, False, False, False]


def test_cuts_keep_the_proved_chains_within_the_file_limit(monkeypatch):
    """GROWTH_MAX_SLABS = 7 with a proved chain of 2 slabs beside: room for (7 - 2) // 2 = 2 cells of 2 slabs."""
    import uavcert.region as region
    from uavcert.tubes import slab_edges

    sc = _free()
    assert len(slab_edges(sc, TOY.slab_length)) - 1 == 2  # y from -10 to -4 to -2 m
    monkeypatch.setattr(region, "GROWTH_MAX_SLABS", 7)
    run, seen = _stand_in()
    said: list[str] = []
    other = _proved(Piece((1.0, -10.0, -0.1), (2.0, -8.0, 0.1), "LR", 10))
    out = region.cut_failed(sc, (ChainResult(PIECE, (), "infeasible"), other), TOY, run, said.append)
    assert len(out) == 2 and len(seen) == 2
    assert said[0] == "cut 1: 2 cells (2 x 2 in x and psi) of the 1 chain not proved; 2 more would outgrow the file"
    monkeypatch.setattr(region, "MAX_CHAINS", 1)  # the one proved chain fills the file
    said.clear()
    assert region.cut_failed(sc, (ChainResult(PIECE, (), "infeasible"), other), TOY, run, said.append) == ()
    assert said == ["cut 1: 0 cells (2 x 2 in x and psi) of the 1 chain not proved; 4 more would outgrow the file"]


@pytest.fixture(scope="module")
def cut_free():
    """The free toy with X0's chain made to fail once: the four cells of X0's piece are chained for real."""
    import uavcert.region as region

    sc = _free()
    real = region.certify_piece
    ini = sc.initial_set

    def fail_x0(job, mapper=None):
        _, p, _ = job
        if p.volume == pytest.approx(ini.volume):
            return ChainResult(p, (), "infeasible", solver="stand-in")
        return real(job, mapper)

    mp = pytest.MonkeyPatch()
    mp.setattr(region, "certify_piece", fail_x0)
    said: list[str] = []
    try:
        r = region.verify_region(sc, TOY, progress=said.append)
    finally:
        mp.undo()
    return sc, r, said


def test_a_failed_piece_is_certified_by_its_four_cells(cut_free):
    """No obstacle: every cell must be proved, the cells hold X0's whole volume and certify every sampled state."""
    sc, r, said = cut_free
    ini = sc.initial_set
    assert len(r.chains) == 5 and not r.chains[0].certified
    assert all(c.certified and c.piece.within(r.chains[0].piece) for c in r.chains[1:])
    assert (r.status, r.covered_volume) == ("verified", pytest.approx(1.0))
    rng = np.random.default_rng(5)
    assert r.certified_mask(rng.uniform(ini.lower, ini.upper, size=(2000, 3))).all()
    lines = [m for m in said if "chain " in m.split(" (")[0]]
    assert lines[0].endswith("(infeasible; stand-in) (0 s); cut 1: its 4 cells (2 x 2 in x and psi) chained"), said
    assert [m.split(" (")[0] for m in lines] == ["chain 1/1", *(f"cut chain {i}/4" for i in range(1, 5))]
    lines = r.summary_lines()
    assert sum(line.startswith("  piece ") for line in lines) == 1
    assert sum(line.startswith("  cell ") for line in lines) == 4


def test_the_cut_cells_file_is_reproved(cut_free, tmp_path):
    """The region file of the cut answer: ``uavcert check`` re-proves its 4 chains from the file alone."""
    from uavcert.cellcheck import check_region_certificate
    from uavcert.cellfile import write_region_certificate

    sc, r, _ = cut_free
    res = check_region_certificate(write_region_certificate(r, tmp_path / "certificate.json"), samples=3000, seed=1)
    assert res.verified and res.chains == 4, res.reasons


def test_next_steps_suggest_cuts_only_where_they_are_off():
    """A failed chain: the next steps name --cut-failed 1 with cuts off, one more cut with cuts on (up to 3);
    nothing about cuts or infeasible chains where the failed piece's cells were all proved, and no cut for a chain
    without a tube."""
    import dataclasses

    from uavcert.cells import RegionVerification
    from uavcert.pieces import quarters

    sc = _free()
    chain = ChainResult(PIECE, (), "infeasible", solver="stand-in")

    def answer(opts):
        return RegionVerification(sc, opts, (chain,), (), "failed", 0.0, (0.0, 0.0), 10, 0.0, 1.0, 0.0, 0, 0, 1.0)

    cut = RegionVerification(sc, TOY, (chain, *(_proved(q) for q in quarters(PIECE))), ((PIECE.lower, PIECE.upper),),
                             "partial", 0.5, (0.4, 0.6), 10, 0.5, 1.0, 0.0, 0, 0, 1.0)
    assert cut.next_steps() and not any("--cut-failed" in s or "infeasible" in s for s in cut.next_steps())
    no_tube = answer(TOY.updated(cut_depth=None))
    no_tube = dataclasses.replace(no_tube, chains=(ChainResult(PIECE, (), "no tube: every run left the domain"),))
    assert not any("--cut-failed" in s for s in no_tube.next_steps())
    off = answer(dataclasses.replace(TOY, cut_depth=None)).next_steps()
    assert any("--cut-failed 1 chains" in s for s in off)
    assert any("--cut-failed 2 cuts them again" in s for s in answer(TOY).next_steps())
    assert not any("--cut-failed" in s for s in answer(TOY.updated(cut_depth=3)).next_steps())  # the deepest


def test_covered_volume_sums_disjoint_proved_pieces_and_refuses_overlaps():
    """Four proved quarters of X0 hold 0.8 m^2 rad (X0's volume by hand: 2 m x 2 m x 0.2 rad); the parent, not
    proved, adds nothing; a proved piece over a proved quarter would count twice and is refused."""
    from uavcert.pieces import quarters
    from uavcert.region import _covered

    lo, hi = np.array(PIECE.lower), np.array(PIECE.upper)
    chains = (ChainResult(PIECE, (), "infeasible"), *(_proved(q) for q in quarters(PIECE)))
    assert _covered(chains, lo, hi) == pytest.approx(0.8)
    assert _covered(chains[:2], lo, hi) == pytest.approx(0.2)
    with pytest.raises(RuntimeError, match="overlap"):
        _covered((*chains, _proved(PIECE)), lo, hi)
