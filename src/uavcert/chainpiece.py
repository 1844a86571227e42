"""One piece's chain certificate: its tubes, a psi' model (and band) per slab, the joint SOS program and its proof.

:func:`certify_piece` is the job :mod:`uavcert.region` runs for every piece (in parallel):
tubes from the piece's true-loop runs (:func:`uavcert.tubes.plan_tubes`), a psi' model per
slab (:func:`uavcert.tubes.fit_slab`), the joint program of all slabs
(:func:`uavcert.chain.solve_chain`) and its exact proof
(:func:`uavcert.chainproof.prove_chain`); a chain not proved is tried again with the next
tube shape of ``CellOptions.tubes``. :func:`plan_piece` shows a benchmark the chain that is
solved first.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from uavcert.cells import CellOptions, ChainResult, Mapper, Piece
from uavcert.chain import ChainSolution, solve_chain
from uavcert.chainproof import ChainProof, prove_chain
from uavcert.scenario import Scenario
from uavcert.tubes import Frame, Slab, chain_faults, fit_slab, plan_frames, plan_tubes, slab_problem, slab_sets

__all__ = ["plan_piece", "certify_piece", "NO_TUBE"]

FloatArray = NDArray[np.float64]


def plan_piece(scenario: Scenario, box: tuple[FloatArray, FloatArray], opts: CellOptions,
               shape: str | None = None) -> tuple[tuple[Frame, ...], tuple[Slab, ...]]:
    """The tubes of a piece ``box`` (of X0 or a seed) and each slab's psi' model (and band, for the trusted method).

    One box: a joined piece's chain (:attr:`~uavcert.cells.Piece.parts`) is planned by :func:`certify_piece`.

    ``shape``: the tube shape (None: the first of ``opts.tubes``). The draws (seed
    ``opts.seed``) are those of :func:`certify_piece`, so a benchmark that calls this sees
    the chain that ``verify_region`` solves first.
    """
    frames, rng = _tubes(scenario, box, opts, shape or opts.tubes[0])
    return frames, _models(scenario, frames, opts, rng)


def _tubes(scenario: Scenario, box: tuple[FloatArray, FloatArray], opts: CellOptions,
           shape: str) -> tuple[tuple[Frame, ...], np.random.Generator]:
    """:func:`plan_piece`'s tubes, and its generator as the models' fits go on to draw from it."""
    rng = np.random.default_rng([opts.seed, 11])
    return plan_frames(scenario, box, opts.slab_length, opts.margin, opts.runs, rng, shape), rng


def _models(scenario: Scenario, frames: Sequence[Frame], opts: CellOptions, rng: np.random.Generator) -> tuple[
        Slab, ...]:
    """:func:`plan_piece`'s psi' model (and band) per tube, drawn from ``rng`` after the tubes."""
    return tuple(fit_slab(scenario, f, opts.model_degree, opts.samples, opts.collar, rng, opts.method == "trusted")
                 for f in frames)


def _solve_and_prove(problems: list, sets: list[dict], mapper: Mapper | None = None) -> tuple[
        ChainSolution, ChainProof | None, float]:
    """:func:`solve_chain`, then :func:`prove_chain`; a refused weakened answer is solved again.

    The proof's slabs go through ``mapper`` (None: here). Weakened: "almost solved", or
    solved without iterative refinement. The new solve starts at the ladder's next rung.
    Returns the last solution, its proof (None without a solution) and the seconds of all
    solves.
    """
    def prove(s: ChainSolution) -> ChainProof | None:
        return prove_chain(problems, sets, s.barriers, s.certificates, mapper=mapper) if s.found else None

    sol = solve_chain(problems, sets)
    spent = sol.seconds
    proof = prove(sol)
    while proof is not None and not proof.ok and (sol.near or not sol.refined):
        before = sol.solver
        sol = solve_chain(problems, sets, start=sol.rung + 1)
        sol = dataclasses.replace(sol, solver=f"{before}, refused by the exact proof; then {sol.solver}")
        spent += sol.seconds
        proof = prove(sol)
    return sol, proof, spent


def certify_piece(job: tuple[Scenario, Piece, CellOptions], mapper: Mapper | None = None) -> ChainResult:
    """Tubes, local models, the joint program and its exact proof for one piece (a picklable job).

    Each tube shape of ``opts.tubes`` in turn, until a chain is proved; the answer is the
    last chain tried, with the seconds of all and why the earlier shapes failed. Every
    shape is shaped by the same true-loop runs, drawn once (:func:`uavcert.tubes.plan_tubes`),
    and each shape's models draw from the generator as it was after the runs, so each
    chain is the one :func:`plan_piece` plans for its shape. A joined piece (``piece.parts``) is chained with the
    first shape only (:func:`uavcert.pieces.join_classes`).
    ``mapper``: how the proof's slabs are run (:func:`uavcert.chainproof.prove_chain`); None: in this process.
    """
    scenario, piece, opts = job
    if piece.parts:  # a joined piece: the first shape only (its boxes get every shape if it fails)
        opts = dataclasses.replace(opts, tubes=opts.tubes[:1])
    t0 = time.perf_counter()
    after_runs = np.random.default_rng([opts.seed, 11])
    first, *more = piece.boxes
    tubes = plan_tubes(scenario, first, opts.slab_length, opts.margin, opts.runs, after_runs, opts.tubes, more=more)
    earlier: list[str] = []
    solve = proof = 0.0
    for shape in opts.tubes:
        final = shape == opts.tubes[-1]
        ch = _certify_with(scenario, piece, opts, shape, (tubes[shape], copy.deepcopy(after_runs)), mapper, final)
        solve, proof = solve + ch.solve_seconds, proof + ch.proof_seconds
        if ch.certified or final or ch.status == NO_TUBE:  # no tube at all: no shape helps
            break
        earlier.append(f"{shape} tubes: {ch.why()}")
    return dataclasses.replace(ch, seconds=time.perf_counter() - t0, solve_seconds=solve, proof_seconds=proof,
                               earlier=tuple(earlier))


NO_TUBE = "no tube: every run left the domain at once"
"""The status of a piece whose runs all leave the domain's x range at once (every tube shape alike)."""


def _certify_with(scenario: Scenario, piece: Piece, opts: CellOptions, shape: str,
                  planned: tuple[tuple[Frame, ...], np.random.Generator], mapper: Mapper | None,
                  final: bool = True) -> ChainResult:
    """:func:`certify_piece` with the tubes of one shape (``planned``: them, and the generator for the models).

    Not ``final`` (a shape tried before another), tubes that cannot be posed end it before
    the models are fitted: only its reason is kept.
    """
    t0 = time.perf_counter()
    box, *more = piece.boxes
    frames, rng = planned
    if not frames:
        return ChainResult(piece, (), NO_TUBE, seconds=time.perf_counter() - t0, tubes=shape)
    faults = chain_faults(scenario, frames, box, more=more)
    if faults and not final:
        return ChainResult(piece, (), "not posed: " + "; ".join(faults), seconds=time.perf_counter() - t0,
                           tubes=shape)
    slabs = _models(scenario, frames, opts, rng)
    if faults:
        return ChainResult(piece, slabs, "not posed: " + "; ".join(faults), seconds=time.perf_counter() - t0,
                           tubes=shape)
    sets = [slab_sets(scenario, frames, k, box, opts.collar, more=more) for k in range(len(frames))]
    try:
        problems = [slab_problem(scenario, slabs[k], sets[k], opts.degree, opts.trig_degrees, opts.gram_margin)
                    for k in range(len(frames))]
    except ValueError as exc:
        return ChainResult(piece, slabs, f"not posed: {exc}", seconds=time.perf_counter() - t0, tubes=shape)
    sol, proof, spent = _solve_and_prove(problems, sets, mapper)
    if proof is None:
        return ChainResult(piece, slabs, sol.status, solver=sol.solver, seconds=time.perf_counter() - t0,
                           solve_seconds=spent, tubes=shape)
    return ChainResult(piece, slabs, sol.status, sol.barriers, sol.certificates, proof.ok, proof.reasons,
                       proof.grams, sol.solver, time.perf_counter() - t0, spent, proof.seconds, tubes=shape)
