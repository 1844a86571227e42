"""The exact proof of a chain certificate (no pydrake): every SOS identity of every slab, in rationals.

:func:`prove_chain` rebuilds each identity's target from the slab's
:class:`~uavcert.problem.BarrierProblem` and the exact sets of
:func:`uavcert.tubes.slab_sets` (the hand-over target with
:func:`uavcert.tubes.handover_target`) and checks it with
:func:`uavcert.exact.exact_check_identity`: the float Gram matrices rounded and projected
onto the identity's affine space, then an exact LDL^T; or, given the stored exact Gram
matrices, those as they are. Both :func:`uavcert.chainpiece.certify_piece` (after the solver)
and the file checker use it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from uavcert.exact import ExactCheck, exact_barrier_targets, exact_check_identity, exact_derivative_sets
from uavcert.polynomial import Polynomial
from uavcert.problem import BarrierProblem, SosCertificate
from uavcert.rational import RationalPolynomial
from uavcert.tubes import handover_target

__all__ = ["ChainProof", "prove_chain", "prove_slab"]


@dataclass(frozen=True)
class ChainProof:
    """The exact proof of a chain: ``ok`` when every identity of every slab holds exactly."""

    ok: bool
    reasons: tuple[str, ...] = ()
    checks: tuple[tuple[ExactCheck, ...], ...] = ()
    seconds: float = 0.0
    grams: dict[tuple[int, str], Any] = field(default_factory=dict)


def _label(c: SosCertificate) -> str:
    return c.condition if c.condition in ("derivative", "handover") else f"{c.condition}[{c.piece}]"


SlabJob = tuple[int, BarrierProblem, dict, Any, Any, tuple[SosCertificate, ...], dict[str, Any] | None]
"""One slab's proof: (k, problem, sets, B_k, B_k+1 or None, its certificates, its stored exact Gram matrices)."""


def prove_slab(job: SlabJob) -> tuple[tuple[ExactCheck, ...], list[str], dict[str, Any]]:
    """Every identity of one slab (a picklable job of :func:`prove_chain`): its checks, its reasons, its exact Grams."""
    k, problem, st, barrier, next_barrier, certs, stored = job
    targets = exact_barrier_targets(problem, barrier)
    needed = {f"unsafe[{i}]" for i in range(len(st["unsafe"]))} | {"derivative"}
    if k == 0:
        needed |= {f"initial[{i}]" for i in range(1 + len(st.get("more_initial") or []))}
    if st["handover"] is not None:
        needed.add("handover")
    seen: set[str] = set()
    checks, reasons, grams = [], [], {}
    for cert in certs:
        label = _label(cert)
        if label not in needed or label in seen:
            reasons.append(f"slab {k}: {label}: not a condition of this slab, or given twice")
            continue
        seen.add(label)
        if cert.condition == "initial":
            lhs, cset = targets["initial"], st["initial"] if cert.piece == 0 else st["more_initial"][cert.piece - 1]
        elif cert.condition == "unsafe":
            lhs, cset = targets["unsafe"], st["unsafe"][cert.piece]
        elif cert.condition == "derivative":
            lhs, cset = targets["derivative"], exact_derivative_sets(problem, st["domain"])
        else:
            lhs, cset = handover_target(barrier, next_barrier, st["next"]), st["handover"]
        if len(cert.multipliers) != len(cset):
            reasons.append(f"slab {k}: {label}: {len(cert.multipliers)} multipliers for {len(cset)} sets")
            continue
        mults = [RationalPolynomial.from_polynomial(m) for m in cert.multipliers]
        # the identity itself, then each multiplier's own SOS proof
        parts: list[tuple[str, RationalPolynomial, Sequence[RationalPolynomial], Any, Any, Any]] = [
            (label, lhs, mults, cset, cert.gram, cert.basis)]
        parts += [(f"{label}.multiplier[{j}]", m, (), (), mg, mb) for j, (m, mg, mb) in
                  enumerate(zip(mults, cert.multiplier_grams, cert.multiplier_bases, strict=True))]
        for key, target, ms, sets_, gram, basis in parts:
            chk = exact_check_identity(target, ms, sets_, gram, basis, name=f"slab {k} {key}",
                                       exact_gram=None if stored is None else stored.get(key))
            checks.append(chk)
            if chk.ok and chk.gram is not None:
                grams[key] = chk.gram
            if not chk.ok:
                why = chk.reason if key == label else f"multiplier not proved SOS: {chk.reason}"
                reasons.append(f"slab {k}: {key}: {why}")
    reasons += [f"slab {k}: {missing}: no SOS identity supplied" for missing in sorted(needed - seen)]
    return tuple(checks), reasons, grams


def prove_chain(problems: list[BarrierProblem], sets: list[dict],
                barriers: tuple[Polynomial | RationalPolynomial, ...],
                certificates: tuple[tuple[SosCertificate, ...], ...],
                exact_grams: dict[tuple[int, str], Any] | None = None,
                mapper: Callable[[Callable[[SlabJob], Any], Sequence[SlabJob]], Iterable[Any]] | None = None,
                ) -> ChainProof:
    """Check every identity of every slab exactly, with the exact sets of ``sets``.

    Each slab needs: slab 0 ``initial[0]`` (and ``initial[i]`` for each further box of a
    joined piece, ``sets[0]["more_initial"]``); every ``unsafe[i]`` of its pieces;
    ``derivative``; ``handover`` unless it is the last slab. ``exact_grams`` (by ``(slab,
    label)``, with ``label.multiplier[j]`` for multipliers): stored exact proofs, checked
    as they are; without them the float Gram matrices are rounded and projected.
    ``mapper(fn, jobs)``: how the slabs' proofs (:func:`prove_slab`, independent of one
    another) are run; it must yield the results in the jobs' order, as
    :func:`uavcert.campaign.process_imap` does; None: one after the other here.
    """
    t0 = time.perf_counter()
    if len(barriers) != len(problems) or len(certificates) != len(problems) or len(sets) != len(problems):
        why = (f"{len(barriers)} barriers, {len(certificates)} proofs and {len(sets)} sets for {len(problems)} "
               "slabs")
        return ChainProof(False, (why,))
    n = len(problems)
    jobs: list[SlabJob] = [
        (k, problems[k], sets[k], barriers[k], barriers[k + 1] if k + 1 < n else None, certificates[k],
         None if exact_grams is None else {label: g for (j, label), g in exact_grams.items() if j == k})
        for k in range(n)]
    run = mapper or (lambda fn, items: map(fn, items))
    reasons: list[str] = []
    all_checks = []
    grams: dict[tuple[int, str], Any] = {}
    for k, (checks, why, slab_grams) in enumerate(run(prove_slab, jobs)):
        all_checks.append(checks)
        reasons += why
        grams.update({(k, label): g for label, g in slab_grams.items()})
    return ChainProof(not reasons, tuple(reasons), tuple(all_checks), time.perf_counter() - t0, grams)
