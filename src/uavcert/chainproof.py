"""The exact proof of a chain certificate (no solver: the checker :mod:`uavcert.cellcheck` uses it).

Moved out of :mod:`uavcert.chain` (which imports pydrake) so that re-checking a region
certificate from its file needs no solver; :mod:`uavcert.chain` re-exports both names.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from uavcert.exact import ExactCheck, exact_barrier_targets, exact_check_identity, exact_derivative_sets
from uavcert.polynomial import Polynomial
from uavcert.problem import BarrierProblem, SosCertificate
from uavcert.rational import RationalPolynomial
from uavcert.tubes import handover_target

__all__ = ["ChainProof", "prove_chain"]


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


def prove_chain(problems: list[BarrierProblem], sets: list[dict], barriers: tuple[Polynomial | RationalPolynomial, ...],
                certificates: tuple[tuple[SosCertificate, ...], ...],
                exact_grams: dict[tuple[int, str], list] | None = None) -> ChainProof:
    """Check every identity of every slab exactly, with the exact sets of ``sets``.

    Each slab needs: slab 0 ``initial[0]``; every ``unsafe[i]`` of its pieces;
    ``derivative``; ``handover`` unless it is the last slab. ``exact_grams`` (by ``(slab,
    label)``, with ``label.multiplier[j]`` for multipliers): stored exact proofs, checked
    as they are; without them the float Gram matrices are rounded and projected.
    """
    t0 = time.perf_counter()
    reasons: list[str] = []
    all_checks = []
    grams: dict[tuple[int, str], Any] = {}
    if len(barriers) != len(problems) or len(certificates) != len(problems):
        why = f"{len(barriers)} barriers and {len(certificates)} proofs for {len(problems)} slabs"
        return ChainProof(False, (why,))
    for k, (problem, st) in enumerate(zip(problems, sets, strict=True)):
        targets = exact_barrier_targets(problem, barriers[k])
        n_unsafe = len(st["unsafe"])
        needed = {f"unsafe[{i}]" for i in range(n_unsafe)} | {"derivative"}
        if k == 0:
            needed.add("initial[0]")
        if st["handover"] is not None:
            needed.add("handover")
        seen: set[str] = set()
        checks = []
        for cert in certificates[k]:
            label = _label(cert)
            if label not in needed or label in seen:
                reasons.append(f"slab {k}: {label}: not a condition of this slab, or given twice")
                continue
            seen.add(label)
            if cert.condition == "initial":
                lhs, cset = targets["initial"], st["initial"]
            elif cert.condition == "unsafe":
                lhs, cset = targets["unsafe"], st["unsafe"][cert.piece]
            elif cert.condition == "derivative":
                lhs, cset = targets["derivative"], exact_derivative_sets(problem, st["domain"])
            else:
                lhs, cset = handover_target(barriers[k], barriers[k + 1], st["next"]), st["handover"]
            if len(cert.multipliers) != len(cset):
                reasons.append(f"slab {k}: {label}: {len(cert.multipliers)} multipliers for {len(cset)} sets")
                continue
            mults = [RationalPolynomial.from_polynomial(m) for m in cert.multipliers]
            stored = (exact_grams or {}).get((k, label)) if exact_grams is not None else None
            chk = exact_check_identity(lhs, mults, cset, cert.gram, cert.basis, name=f"slab {k} {label}",
                                       exact_gram=stored)
            checks.append(chk)
            if chk.ok and chk.gram is not None:
                grams[(k, label)] = chk.gram
            if not chk.ok:
                reasons.append(f"slab {k}: {label}: {chk.reason}")
            for j, (m, mg, mb) in enumerate(zip(mults, cert.multiplier_grams, cert.multiplier_bases, strict=True)):
                key = f"{label}.multiplier[{j}]"
                mstored = (exact_grams or {}).get((k, key)) if exact_grams is not None else None
                mchk = exact_check_identity(m, (), (), mg, mb, name=f"slab {k} {key}", exact_gram=mstored)
                checks.append(mchk)
                if mchk.ok and mchk.gram is not None:
                    grams[(k, key)] = mchk.gram
                if not mchk.ok:
                    reasons.append(f"slab {k}: {key}: multiplier not proved SOS: {mchk.reason}")
        for missing in sorted(needed - seen):
            reasons.append(f"slab {k}: {missing}: no SOS identity supplied")
        all_checks.append(tuple(checks))
    return ChainProof(not reasons, tuple(reasons), tuple(all_checks), time.perf_counter() - t0, grams)
