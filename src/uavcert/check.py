"""Checks after the solve, in numpy only: the solver's answer is re-verified, not trusted.

For an SOS identity ``target - sum_k lambda_k g_k = b^T G b`` (see
:class:`~uavcert.problem.SosCertificate`) the check recomputes ``target`` itself from the
barrier and the problem, forms the coefficient residual

    r = target - sum_k lambda_k g_k - b^T G b,

and asks whether ``r`` can be absorbed into ``G`` without losing positive
semidefiniteness. Spreading each residual coefficient ``r_a`` evenly over the ``N_a``
ordered Gram entries ``(i, j)`` with ``b_i b_j = z^a`` gives a symmetric ``E`` with
``b^T (G + E) b = b^T G b + r`` and ``||E||_F^2 = sum_a r_a^2 / N_a``. So if

    lambda_min(G) > ||E||_F + rounding allowance,

then ``G + E`` is positive definite and the identity holds with an SOS right-hand side:
the condition is proved up to the floating-point rounding of this check itself;
:mod:`uavcert.exact` closes that last gap with the same projection done in rational
arithmetic and an exact LDL^T test. A residual on a monomial
that no Gram entry can carry fails the check outright.

The same test is applied to every multiplier ``lambda_k = b_k^T G_k b_k`` and to the
model denominator ``q``. Dense random samples of each set are also checked (necessary
conditions only: they catch gross errors, they prove nothing).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.polynomial import Polynomial
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus, SosCertificate

__all__ = [
    "GramCheck",
    "BarrierCheck",
    "gram_polynomial",
    "check_gram_identity",
    "barrier_targets",
    "check_barrier",
    "check_positive",
    "ROUNDING_ALLOWANCE",
]

FloatArray = NDArray[np.float64]

ROUNDING_ALLOWANCE = 1e-13
"""Relative allowance for rounding in the eigenvalue computation: the check requires
``lambda_min(G) > ||E||_F + ROUNDING_ALLOWANCE * b * max(1, ||G||_F)``."""


@dataclass(frozen=True)
class GramCheck:
    """Result of one Gram-matrix identity check.

    Attributes
    ----------
    name
        What was checked, e.g. ``"derivative[0]"`` or ``"initial.multiplier[2]"``.
    ok
        Whether the identity is proved (see the module docstring).
    min_eigenvalue
        Smallest eigenvalue of the stored Gram matrix.
    residual_bound
        ``||E||_F``, the Frobenius norm needed to absorb the coefficient residual
        (inf if a residual monomial has no Gram entry).
    max_residual
        Largest absolute coefficient of the residual.
    size
        Size of the Gram matrix.
    """

    name: str
    ok: bool
    min_eigenvalue: float
    residual_bound: float
    max_residual: float
    size: int

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {
            "name": self.name,
            "ok": self.ok,
            "min_eigenvalue": self.min_eigenvalue,
            "residual_bound": self.residual_bound,
            "max_residual": self.max_residual,
            "size": self.size,
        }


def gram_polynomial(gram: FloatArray, basis: NDArray[np.int64]) -> Polynomial:
    """The polynomial ``b^T G b`` for a symmetric Gram matrix ``G`` over exponent rows ``b``.

    Examples
    --------
    >>> gram_polynomial(np.array([[1.0, 0.5], [0.5, 2.0]]), np.array([[0], [1]])).terms()
    {(0,): 1.0, (1,): 1.0, (2,): 2.0}
    """
    g = np.asarray(gram, dtype=float)
    b = np.asarray(basis, dtype=np.int64)
    n = b.shape[0]
    mons = (b[:, None, :] + b[None, :, :]).reshape(n * n, b.shape[1])
    return Polynomial(mons, g.reshape(-1)).simplified()


def check_gram_identity(
    name: str, lhs: Polynomial, gram: FloatArray, basis: NDArray[np.int64]
) -> GramCheck:
    """Check that ``lhs`` equals ``b^T G b`` for a positive definite ``G`` (module docstring).

    Examples
    --------
    ``1 + 2z + 2z^2 = [1 z] [[1, 1], [1, 2]] [1 z]^T`` with a positive definite Gram:

    >>> lhs = Polynomial.from_terms({(0,): 1.0, (1,): 2.0, (2,): 2.0})
    >>> check_gram_identity("t", lhs, np.array([[1.0, 1.0], [1.0, 2.0]]), np.array([[0], [1]])).ok
    True
    >>> bad = Polynomial.from_terms({(0,): 1.0, (1,): 2.0, (2,): 0.5})   # not SOS
    >>> check_gram_identity("t", bad, np.array([[1.0, 1.0], [1.0, 2.0]]), np.array([[0], [1]])).ok
    False
    """
    g = np.asarray(gram, dtype=float)
    b = np.asarray(basis, dtype=np.int64)
    size = int(b.shape[0])
    if g.shape != (size, size) or not np.all(np.isfinite(g)):
        return GramCheck(name, False, float("nan"), float("inf"), float("inf"), size)
    g = 0.5 * (g + g.T)
    residual = (lhs - gram_polynomial(g, b)).terms()
    pair_count: dict[tuple[int, ...], int] = {}
    for row in (b[:, None, :] + b[None, :, :]).reshape(size * size, b.shape[1]).tolist():
        key = tuple(row)
        pair_count[key] = pair_count.get(key, 0) + 1
    bound_sq = 0.0
    max_res = 0.0
    for mono, r in residual.items():
        if r == 0.0:
            continue
        max_res = max(max_res, abs(r))
        n_pairs = pair_count.get(mono, 0)
        if n_pairs == 0:
            bound_sq = float("inf")
            continue
        bound_sq += r * r / n_pairs
    bound = float(np.sqrt(bound_sq))
    min_eig = float(np.linalg.eigvalsh(g)[0]) if size else float("inf")
    allowance = ROUNDING_ALLOWANCE * size * max(1.0, float(np.linalg.norm(g)))
    ok = bool(np.isfinite(bound) and min_eig > bound + allowance)
    return GramCheck(name, ok, min_eig, bound, max_res, size)


def barrier_targets(problem: BarrierProblem, barrier: Polynomial) -> dict[str, Polynomial]:
    """The polynomial that each condition requires to be nonnegative on its set.

    ``initial``: ``-B - initial_margin``; ``unsafe``: ``B - unsafe_margin``;
    ``derivative``: ``-(grad B . (p + q w)) - derivative_rate * B * q + L B q`` (q = 1 without a
    denominator; ``w`` the disturbance indeterminates, if any; L the problem's
    ``derivative_multiplier``, 0 if None).
    Computed here from the problem, independently of the solver's program.
    """
    return {
        "initial": -barrier - problem.initial_margin,
        "unsafe": barrier - problem.unsafe_margin,
        # In the variables z, then one w_j per disturbed rate (see BarrierProblem.derivative_target).
        "derivative": problem.derivative_target(barrier),
        "lower": barrier + 1.0,
    }


def _sets_for(problem: BarrierProblem, cert: SosCertificate) -> tuple[Polynomial, ...]:
    if cert.condition == "initial":
        return tuple(problem.initial)
    if cert.condition == "unsafe":
        return tuple(problem.unsafe)
    if cert.condition == "derivative":
        return problem.derivative_sets(cert.piece)
    if cert.condition == "lower":
        return problem.lower_sets()
    raise ValueError(f"unknown condition {cert.condition!r}")


@dataclass(frozen=True)
class BarrierCheck:
    """All checks of one barrier after its solve.

    Attributes
    ----------
    ok
        Every identity proved and every sample check passed.
    reasons
        Why not, in words (empty when ``ok``).
    grams
        One :class:`GramCheck` per identity and per multiplier.
    samples
        Sample checks: name -> {"n", "worst", "ok"}.
    """

    ok: bool
    reasons: tuple[str, ...]
    grams: tuple[GramCheck, ...]
    samples: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {
            "ok": self.ok,
            "reasons": list(self.reasons),
            "gram": [g.to_dict() for g in self.grams],
            "samples": self.samples,
        }


def check_barrier(
    solution: BarrierSolution,
    samples: dict[str, FloatArray] | None = None,
) -> BarrierCheck:
    """Re-verify a barrier search result independently of the solver.

    Parameters
    ----------
    solution
        What :func:`uavcert.barrier.search_barrier` returned.
    samples
        Optional points of each set (keys ``"initial"``, ``"unsafe"``, ``"domain"``) for
        the sample checks: ``B <= 0`` on the initial set, ``B > 0`` on the unsafe set and
        ``dB/dt <= -rate * B`` on the domain (with ``q > 0`` required there too).

    Returns
    -------
    BarrierCheck
    """
    problem = solution.problem
    if solution.status is not SearchStatus.FOUND or solution.barrier is None:
        return BarrierCheck(False, (f"no candidate to check: {solution.status.value}",), ())
    barrier = solution.barrier
    targets = barrier_targets(problem, barrier)
    reasons: list[str] = []
    grams: list[GramCheck] = []
    needed = set(problem.conditions())
    seen: set[tuple[str, int]] = set()
    for cert in solution.sos:
        label = cert.condition if cert.condition != "derivative" else f"derivative[{cert.piece}]"
        seen.add((cert.condition, cert.piece))
        sets = _sets_for(problem, cert)
        if len(cert.multipliers) != len(sets):
            reasons.append(f"{label}: {len(cert.multipliers)} multipliers for {len(sets)} set polynomials")
            continue
        lhs = targets[cert.condition]
        for m, g in zip(cert.multipliers, sets, strict=True):
            lhs = lhs - m * g
        main = check_gram_identity(label, lhs, cert.gram, cert.basis)
        grams.append(main)
        if not main.ok:
            reasons.append(
                f"{label}: Gram matrix not proved positive (min eigenvalue {main.min_eigenvalue:.3g}, "
                f"residual needs {main.residual_bound:.3g})"
            )
        for idx, (m, mg, mb) in enumerate(
            zip(cert.multipliers, cert.multiplier_grams, cert.multiplier_bases, strict=True)
        ):
            chk = check_gram_identity(f"{label}.multiplier[{idx}]", m, mg, mb)
            grams.append(chk)
            if not chk.ok:
                reasons.append(f"{chk.name}: multiplier not proved SOS (min eigenvalue {chk.min_eigenvalue:.3g})")
    for cond, piece in sorted(needed - seen):
        reasons.append(f"{cond}[{piece}]: no SOS identity supplied")

    sample_report: dict[str, dict[str, Any]] = {}
    if samples:
        b_at = barrier.evaluate
        if "initial" in samples and len(samples["initial"]):
            worst = float(np.max(b_at(samples["initial"])))
            sample_report["initial"] = {"n": len(samples["initial"]), "worst_max_B": worst, "ok": worst <= 0.0}
        if "unsafe" in samples and len(samples["unsafe"]):
            worst = float(np.min(b_at(samples["unsafe"])))
            sample_report["unsafe"] = {"n": len(samples["unsafe"]), "worst_min_B": worst, "ok": worst > 0.0}
        if "domain" in samples and len(samples["domain"]):
            z = samples["domain"]
            grad = barrier.gradient(z)
            p = np.stack([pj.evaluate(z) for pj in problem.field], axis=1)
            q = problem.denominator.evaluate(z) if problem.denominator is not None else np.ones(len(z))
            with np.errstate(divide="ignore", invalid="ignore"):
                bdot = np.einsum("nk,nk->n", grad, p) / q
            slack = bdot + problem.derivative_rate * b_at(z)
            if problem.derivative_multiplier is not None:
                slack = slack - problem.derivative_multiplier.evaluate(z) * b_at(z)
            worst = float(np.max(slack))
            ok = bool(np.all(q > 0) and worst <= 1e-9 * max(1.0, float(np.max(np.abs(bdot)))))
            sample_report["derivative"] = {"n": len(z), "worst_dBdt_plus_rate_B": worst, "min_q": float(np.min(q)),
                                           "ok": ok}
        for key, rep in sample_report.items():
            if not rep["ok"]:
                reasons.append(f"{key}: violated on sampled points ({rep})")
    return BarrierCheck(not reasons, tuple(reasons), tuple(grams), sample_report)


def check_positive(
    name: str,
    poly: Polynomial,
    gram: FloatArray,
    basis: NDArray[np.int64],
    samples: FloatArray | None = None,
) -> tuple[GramCheck, dict[str, Any]]:
    """Check that ``poly`` is strictly positive everywhere, as for the model denominator q.

    If the Gram identity is proved and the basis contains the constant monomial, then
    ``poly(z) >= (lambda_min(G) - ||E||_F) * |b(z)|^2 >= lambda_min(G) - ||E||_F > 0``.
    Returns the Gram check and a sample report ``{"n", "min", "ok", "lower_bound"}``.
    """
    chk = check_gram_identity(name, poly, gram, basis)
    has_constant = bool(np.any(np.all(np.asarray(basis) == 0, axis=1)))
    lower = chk.min_eigenvalue - chk.residual_bound if chk.ok and has_constant else float("-inf")
    report: dict[str, Any] = {"lower_bound": lower, "ok": bool(chk.ok and has_constant and lower > 0)}
    if samples is not None and len(samples):
        vals = poly.evaluate(samples)
        report.update(n=len(samples), min=float(np.min(vals)))
        report["ok"] = bool(report["ok"] and np.min(vals) > 0)
    return chk, report
