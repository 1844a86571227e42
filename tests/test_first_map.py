"""The side-cell search beside X0's chains (:func:`uavcert.region._chain_pieces`) and the true-loop runs in one map.

Stand-ins replace the search and the chains, so the tests count what goes where without a
solver: the search is the first job of the chains' first map and runs there on one core,
its cells joined among themselves there too; they are chained after X0's pieces; with no
piece of X0 or no search, the old paths. The true-loop counts are checked against :func:`simulate` called
directly on the same states (collisions counted by hand from its outcomes).
"""

from __future__ import annotations

import numpy as np
import pytest

from uavcert import region
from uavcert.cells import CellOptions, ChainResult, Piece, in_process
from uavcert.polynomial import Polynomial
from uavcert.scenario import load_scenario
from uavcert.simulate import Outcome, SimulateOptions, simulate

OPTS = CellOptions.paper(side_cells=2, join=True, cut_depth=None)
P1 = Piece((-1.0, -10.0, -0.1), (0.0, -8.0, 0.0), "LR", 40)  # X0 of forest3 is [-1, 1] x [-10, -8] x [-0.1, 0.1]
P2 = Piece((0.0, -10.0, -0.1), (1.0, -8.0, 0.0), "RR", 40)
S1 = Piece((0.5, -10.0, 0.0), (1.0, -9.0, 0.1), "RL", 10)
S2 = Piece((0.5, -9.0, 0.0), (1.0, -8.0, 0.1), "RL", 10)
LEFT = (((-1.0, -10.0, 0.0), (1.0, -8.0, 0.1)),)
REST = (((-1.0, -10.0, 0.0), (0.5, -8.0, 0.1)),)


@pytest.fixture
def stand_ins(monkeypatch):
    """Stand-in search (two RL cells), chains (every piece infeasible) and joins (touching RL cells: one piece);
    returns the log of what each was called with."""
    log: dict[str, list] = {"maps": [], "search": [], "chained": [], "joined": [], "join_runs": []}

    def search(scenario, left_out, pieces, opts, run, most):
        log["search"].append((tuple(left_out), tuple(pieces), run, most))
        return (S1, S2), REST

    def chain(job, mapper=None):
        log["chained"].append(job[1])
        if job[1].parts:  # the joined side cells: proved, so nothing is cut
            return ChainResult(job[1], (None,), "solved", barriers=(Polynomial.from_terms({(0, 0, 0): -1.0}),),
                               proved=True)
        return ChainResult(job[1], (), "infeasible")

    def join(scenario, pieces, opts, run):
        log["joined"].append(tuple(pieces))
        log["join_runs"].append(run)
        return [Piece(S1.lower, S2.upper, "RL", 20, parts=((S1.lower, S1.upper), (S2.lower, S2.upper)))]

    monkeypatch.setattr(region, "side_pieces", search)
    monkeypatch.setattr(region, "certify_piece", chain)
    monkeypatch.setattr(region, "join_classes", join)

    def mapper(fn, jobs):
        log["maps"].append((fn, list(jobs)))
        return [fn(j) for j in jobs]

    return log, mapper


def test_the_search_is_the_first_job_beside_the_chains_and_its_cells_come_after(stand_ins):
    log, mapper = stand_ins
    sc = load_scenario("forest3")
    said: list[str] = []
    chains, left = region._chain_pieces(sc, [P1, P2], list(LEFT), OPTS, mapper, said.append)
    fn, jobs = log["maps"][0]
    assert fn is region._chain_or_side and len(jobs) == 3
    assert jobs[0] == (sc, LEFT, (P1, P2), OPTS, region._room(sc, (), OPTS) - 2)
    assert [j[1] for j in jobs[1:]] == [P1, P2]
    (l_out, have, run, most), = log["search"]
    assert run is in_process, "the search runs inside its job, on one core"
    assert have == (P1, P2) and l_out == LEFT and most == region._room(sc, (), OPTS) - 2
    assert log["joined"] == [(S1, S2)], "the side cells are joined among themselves, not with X0's pieces"
    assert log["join_runs"] == [in_process], "joined inside the search's job"
    assert [j[1] for j in log["maps"][1][1]] == [chains[2].piece], "the side chain: the next round"
    assert [c.piece.side for c in chains] == ["LR", "RR", "RL"] and chains[2].piece.parts
    assert left == REST
    assert any("2 cells of class RL that no piece has, chained after X0's pieces; 1 box of those left out still "
               "left out" in m for m in said)
    assert [m.split(" (")[0] for m in said if "/" in m.split(" (")[0]] == ["chain 1/2", "chain 2/2", "side chain 1/1"]


def test_without_pieces_the_search_maps_its_own_jobs(stand_ins):
    log, mapper = stand_ins
    sc = load_scenario("forest3")
    chains, _ = region._chain_pieces(sc, [], list(LEFT), OPTS, mapper, lambda m: None)
    assert log["search"][0][2] is mapper and log["join_runs"] == [mapper]
    assert [c.piece.side for c in chains] == ["RL"]
    assert all(fn is not region._chain_or_side for fn, _ in log["maps"])


def test_without_pieces_the_side_chains_are_counted_among_themselves(stand_ins):
    """No piece of X0 and no joining: the two side cells' chains are named side chain 1/2 and 2/2."""
    log, mapper = stand_ins
    said: list[str] = []
    chains, _ = region._chain_pieces(load_scenario("forest3"), [], list(LEFT), OPTS.updated(join=False), mapper,
                                     said.append)
    assert [c.piece for c in chains] == [S1, S2] and log["joined"] == []
    assert [m.split(" (")[0] for m in said if m.startswith("side chain")] == ["side chain 1/2", "side chain 2/2"]


def test_without_side_cells_or_boxes_left_out_no_search(stand_ins):
    log, mapper = stand_ins
    sc = load_scenario("forest3")
    for opts, left_out in ((CellOptions.paper(side_cells=None, cut_depth=None), list(LEFT)), (OPTS, [])):
        log["search"].clear()
        chains, left = region._chain_pieces(sc, [P1, P2], left_out, opts, mapper, lambda m: None)
        assert log["search"] == [] and [c.piece for c in chains] == [P1, P2] and left == tuple(left_out)


def test_verify_region_joins_x0_first_searches_beside_and_keeps_the_boxes_in_order(stand_ins, monkeypatch):
    """The wiring in :func:`region.verify_region`: X0's pieces joined before the search, the side cells after
    it; the boxes left out are the search's, then those the halvings left out."""
    log, mapper = stand_ins
    more = (((-1.0, -10.0, 0.1), (-0.5, -8.0, 0.2)),)
    monkeypatch.setattr(region, "passing_pieces", lambda sc, opts, run=None: ([P1, P2], list(LEFT)))
    monkeypatch.setattr(region, "split_unposed", lambda sc, pieces, opts, run=None: (list(pieces), more))
    monkeypatch.setattr(region, "join_classes", lambda sc, pieces, opts, run: log["joined"].append(tuple(pieces))
                        or list(pieces))
    sc = load_scenario("forest3")
    opts = CellOptions.paper(side_cells=2, cut_depth=None, coverage_samples=50, true_loop=10)
    said: list[str] = []
    r = region.verify_region(sc, opts, mapper=mapper, progress=said.append)
    assert log["joined"] == [(P1, P2), (S1, S2)]
    assert log["maps"][0][0] is region._chain_or_side
    assert [c.piece for c in r.chains] == [P1, P2, S1, S2] and r.dropped == REST + more
    assert r.status == "failed" and r.true_loop_runs == 0
    assert any(m.startswith("side chain 2/2 (class RL, 6.2% of X0") for m in said), said


def test_true_loop_counts_match_simulate_run_directly():
    """The safe fraction and the bad runs of :func:`region._true_loops` against one direct batch each."""
    sc = load_scenario("forest3")
    rng = np.random.default_rng(4)
    x0 = sc.domain.sample(rng, 41)  # from the domain: some collide, some come closer than the collar
    starts = sc.domain.sample(rng, 37)
    collar = 2.0
    safe, n, bad = region._true_loops(sc, x0, starts, collar, in_process)
    a = simulate(sc, x0, SimulateOptions(exit_through_heading=False, track_clearance=True))
    b = simulate(sc, starts, SimulateOptions(exit_through_heading=False, track_clearance=True))
    collided = a.outcome == Outcome.COLLIDED
    assert 0 < collided.sum() < np.sum(collided | (a.clearance < collar)), "the states must tell the two apart"
    assert safe == float(np.mean(~collided)), "collisions only, and the same rounding as the mean"
    want_bad = int(np.sum((b.outcome == Outcome.COLLIDED) | (b.clearance < collar)))
    assert n == 37 and bad == want_bad and 0 < bad < 37
    safe0, n0, bad0 = region._true_loops(sc, x0[:0], starts[:0], collar, in_process)
    assert np.isnan(safe0) and (n0, bad0) == (0, 0)
