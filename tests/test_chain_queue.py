"""Chains solved as soon as a worker is free (:func:`uavcert.region._chain_tree`, :func:`uavcert.cells.queue_of`).

The known answer is the one of the rounds (X0's pieces in one map, then each round of
cuts, :func:`uavcert.region.cut_failed`): a queue that hands the jobs out in any other
order must give the same chains, in the same order, also where the region file's limits
decide which cuts count. The process queue is checked by timing only where the gap is
wide (a job of 0.05 s against one of 2 s).
"""

from __future__ import annotations

import time

import pytest

from uavcert import region
from uavcert.campaign import process_imap
from uavcert.cells import CellOptions, ChainResult, Piece, in_process, queue_of
from uavcert.pieces import quarters
from uavcert.polynomial import Polynomial
from uavcert.scenario import load_scenario

P1 = Piece((-1.0, -10.0, -0.1), (0.0, -8.0, 0.1), "LR", 40)  # forest3's X0 is [-1, 1] x [-10, -8] x [-0.1, 0.1]
P2 = Piece((0.0, -10.0, -0.1), (1.0, -8.0, 0.1), "LR", 40)
OPTS = CellOptions.paper(side_cells=None, cut_depth=1)
B = Polynomial.from_terms({(0, 0, 0): -1.0})  # a stand-in barrier: a chain counts as proved with it


def _nap(job: tuple[str, float]) -> str:
    time.sleep(job[1])
    return job[0]


def test_rounds_of_a_plain_mapper_map_what_each_round_makes():
    maps: list[list[int]] = []

    def mapper(fn, jobs):
        maps.append(list(jobs))
        return [fn(j) for j in jobs]

    out = list(queue_of(mapper)(lambda n: n * n, [3, 1], lambda job, r: [job - 1] * (job > 1)))
    assert maps == [[3, 1], [2], [1]]
    assert out == [(3, 9), (1, 1), (2, 4), (1, 1)]
    workers = process_imap(2)
    assert queue_of(workers) == workers.queue, "a mapper's own queue"


def test_the_process_queue_starts_a_made_job_before_a_slow_one_ends():
    """Two workers: the slow job (2 s) is still running when the fast one's follow-up (0.05 s) is done."""
    follow = lambda job, r: [("made", 0.05)] if r == "fast" else []  # noqa: E731
    order = [r for _, r in process_imap(2).queue(_nap, [("slow", 2.0), ("fast", 0.05)], follow)]
    assert order == ["fast", "made", "slow"]
    one = [r for _, r in process_imap(1).queue(_nap, [("slow", 0.01), ("fast", 0.0)], follow)]
    assert one == ["slow", "fast", "made"], "one worker: first in, first out"


class _LastFirst:
    """A mapper whose queue hands out the newest job first (another order than the rounds')."""

    def __init__(self) -> None:
        self.maps: list[list] = []

    def __call__(self, fn, jobs):
        self.maps.append([j[1] for j in jobs])
        return [fn(j) for j in jobs]

    def queue(self, fn, jobs, follow):
        todo = list(jobs)
        while todo:
            job = todo.pop()
            result = fn(job)
            todo += follow(job, result)
            yield job, result


@pytest.fixture
def stand_in_chains(monkeypatch):
    """X0's two pieces fail; P1's third cell fails; every other cell is proved."""
    failing = {P1, P2, quarters(P1)[2]}
    solved: list[Piece] = []

    def chain(job, mapper=None):
        solved.append(job[1])
        if job[1] in failing:
            return ChainResult(job[1], (), "infeasible")
        return ChainResult(job[1], (None,) * 2, "solved", barriers=(B,) * 2, proved=True)

    monkeypatch.setattr(region, "certify_piece", chain)
    return solved


@pytest.mark.parametrize("most", [200, 6, 3])
def test_any_order_gives_the_rounds_answer(stand_in_chains, monkeypatch, most):
    """The newest-first queue solves P2 (and its cells) before P1; the answer must be the rounds' for any room.

    MAX_CHAINS = 6: the rounds' cut round holds P1's four cells, then P2's first two (room for 6 proved chains);
    the queue cut P2 ahead (4 cells in a room of 6), and P1's cells waited (4 + 4 cells in a room of 6 - 4 proved).
    MAX_CHAINS = 3: nothing is cut ahead (4 cells in a room of 3); the rounds chain P1's first three cells.
    """
    monkeypatch.setattr(region, "MAX_CHAINS", most)
    sc = load_scenario("forest3")
    said: list[str] = []
    rounds, _ = region._chain_pieces(sc, [P1, P2], [], OPTS, in_process, lambda m: None)
    stand_in_chains.clear()
    other = _LastFirst()
    chains, _ = region._chain_pieces(sc, [P1, P2], [], OPTS, other, said.append)
    q1, q2 = list(quarters(P1)), list(quarters(P2))
    want, late, unused = {200: ([P1, P2, *q1, *q2], [], 0), 6: ([P1, P2, *q1, *q2[:2]], [q1], 2),
                          3: ([P1, P2, *q1[:3]], [q1[:3]], 0)}[most]
    assert [c.piece for c in rounds] == want
    assert [(c.piece, c.certified) for c in chains] == [(c.piece, c.certified) for c in rounds]
    assert other.maps == late, "the cells that waited are chained in the rounds, in one map"
    ahead = [P2, *q2[::-1], P1] if most != 3 else [P2, P1]
    if most == 200:
        ahead = [P2, *q2[::-1], P1, *q1[::-1]]
    assert stand_in_chains == ahead + [p for m in late for p in m], "newest first, then the cells that waited"
    waited = [m for m in said if m.endswith("waited for the region file's room")]
    assert waited == ([f"{len(late[0])} more chains of the cuts' next round, which waited for the region file's room"]
                      if late else [])
    assert any(m.startswith(f"{unused} chains were solved ahead") for m in said) == bool(unused), said
