"""The ``uavcert.certificate/1`` JSON file (FORMATS.md section 3): write, read, re-check.

The file holds the scenario, the normalisation, the barriers and the model exactly as
FORMATS.md specifies, plus, under ``proof``, what an independent re-check needs: the
options that define the SOS conditions (margins, degrees) and every Gram matrix with its
monomial basis and every multiplier. :func:`check_certificate` rebuilds the conditions
from the scenario in the file (not from stored sets) and re-runs :mod:`uavcert.check`.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.barrier import BarrierSolution, SearchStatus, SosCertificate
from uavcert.check import BarrierCheck, check_barrier, check_positive
from uavcert.errors import CertificateError, ScenarioError
from uavcert.fit import FitOptions, RationalModel
from uavcert.pipeline import Verification, VerifyOptions, certified_mask, obstacle_problem, sample_obstacle_sets
from uavcert.polynomial import Normalization, Polynomial
from uavcert.scenario import scenario_from_dict

__all__ = ["FORMAT", "certificate_dict", "write_certificate", "read_certificate", "check_certificate", "FileCheck"]

FORMAT = "uavcert.certificate/1"

_PROOF_OPTIONS = ("barrier_degree", "multiplier_degree", "unsafe_margin", "initial_margin", "gram_margin")


def _matrix(a: np.ndarray) -> list[list[float]]:
    return np.asarray(a, dtype=float).tolist()


def _sos_dict(c: SosCertificate) -> dict[str, Any]:
    return {
        "condition": c.condition,
        "piece": c.piece,
        "gram": _matrix(c.gram),
        "basis": np.asarray(c.basis).tolist(),
        "multipliers": [m.to_dict() for m in c.multipliers],
        "multiplier_grams": [_matrix(g) for g in c.multiplier_grams],
        "multiplier_bases": [np.asarray(b).tolist() for b in c.multiplier_bases],
    }


def certificate_dict(v: Verification) -> dict[str, Any]:
    """The certificate of a :class:`~uavcert.pipeline.Verification` as a JSON-ready dict."""
    barriers = []
    proofs = []
    for r in v.obstacles:
        b = r.solution.barrier
        if b is None or not r.check.ok:
            continue
        barriers.append({"obstacle": r.obstacle, **b.to_dict()})
        proofs.append({"obstacle": r.obstacle, "sos": [_sos_dict(c) for c in r.solution.sos]})
    q_gram, q_report = v.q_check
    checks: dict[str, Any] = {
        "summary": v.status.value,
        "reasons": list(v.reasons),
        "criterion": (
            "each SOS identity target - sum(multiplier*set) = b^T G b is accepted when "
            "lambda_min(G) > ||E||_F + 1e-10*size*max(1,||G||_F), E absorbing the coefficient residual"
        ),
        "q": {"gram": q_gram.to_dict(), **q_report},
        "obstacles": [
            {"obstacle": r.obstacle, "certified": r.check.ok, "solver_status": r.solution.solver_status,
             "search": r.solution.status.name, "seconds": r.solution.seconds, **r.check.to_dict()}
            for r in v.obstacles
        ],
        "certified_fraction": v.certified_fraction,
        "certified_interval": list(v.certified_interval),
        "empirical_safe_fraction": None if v.safe is None else v.safe.fraction,
        "empirical_safe_interval": None if v.safe is None else list(v.safe.interval),
        "tightness": v.tightness,
        "true_loop": v.true_loop,
        "fit": {
            "rms": v.fit_report.rms.tolist(),
            "max_abs": v.fit_report.max_abs.tolist(),
            "signal_rms": v.fit_report.signal_rms.tolist(),
            "bands": v.fit_report.bands,
            "q_min_sampled": v.fit_report.q_min_sampled,
        },
        "seconds": v.seconds,
        "meaning": (
            "for every state of the domain box with max_i B_i(z(s)) <= 0 the trajectory of the FITTED model "
            "does not enter an obstacle before leaving the domain box (x, y and psi); the true ray-casting loop "
            "is only approximated by the model: see true_loop"
        ),
    }
    opts = v.options
    return {
        "format": FORMAT,
        "scenario": v.scenario.to_dict(),
        "variables": ["x", "y", "psi"],
        "normalization": v.model.normalization.to_dict(),
        "barriers": barriers,
        "model": v.model.to_dict(),
        "status": "verified" if v.verified else "failed",
        "checks": checks,
        "solver": {
            "name": v.obstacles[0].solution.solver if v.obstacles else (opts.solver or "clarabel"),
            "seconds": float(sum(r.solution.seconds for r in v.obstacles)),
        },
        "proof": {
            "options": {k: getattr(opts, k) for k in _PROOF_OPTIONS},
            "q": {"gram": _matrix(v.model.q_gram), "basis": np.asarray(v.model.q_basis).tolist()},
            "barriers": proofs,
        },
    }


def _finite(obj: Any) -> Any:
    """Replace non-finite floats (not JSON) by strings "inf" / "-inf" / "nan"."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return _finite(obj.item())
    return obj


def write_certificate(v: Verification, path: str | Path) -> Path:
    """Write ``certificate.json`` (parent folders are created)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(_finite(certificate_dict(v)), indent=1, allow_nan=False), encoding="utf-8")
    return out


def read_certificate(path: str | Path) -> dict[str, Any]:
    """Read a certificate file; raise CertificateError if it is not one."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CertificateError(str(path), "", "no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CertificateError(str(path), "", f"not a readable JSON file ({exc})") from None
    if not isinstance(data, dict):
        raise CertificateError(p.name, "", "not a JSON object")
    if data.get("format") != FORMAT:
        raise CertificateError(p.name, "format", f"expected {FORMAT!r}, got {data.get('format')!r}")
    for key in ("scenario", "normalization", "barriers", "model", "status"):
        if key not in data:
            raise CertificateError(p.name, key, "missing")
    return data


@dataclass(frozen=True)
class FileCheck:
    """Result of re-checking a certificate file.

    Attributes
    ----------
    ok
        Every obstacle has a barrier, every SOS identity and q > 0 were proved again.
    reasons
        Why not.
    obstacles
        Per barrier entry: the :class:`~uavcert.check.BarrierCheck`.
    stated_status
        The status written in the file.
    seconds
        Time of the re-check [s].
    """

    ok: bool
    reasons: tuple[str, ...]
    obstacles: dict[int, BarrierCheck]
    stated_status: str
    seconds: float


def _poly(d: Any, where: str, name: str) -> Polynomial:
    try:
        p = Polynomial.from_dict(d)
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateError(name, where, f"not a polynomial ({exc})") from None
    if p.monomials.shape[0] and p.monomials.shape[1] != 3:
        raise CertificateError(name, where, f"monomials must have 3 exponents, got {p.monomials.shape[1]}")
    if p.monomials.shape[0] == 0:
        p = Polynomial.zero(3)
    if not np.all(np.isfinite(p.coefficients)):
        raise CertificateError(name, where, "coefficients must be finite numbers")
    return p


def check_certificate(path: str | Path, samples: int = 20000, seed: int = 0) -> FileCheck:
    """Re-run the independent checks of a certificate file from the file alone.

    The scenario in the file is validated again, the SOS conditions are rebuilt from it
    and the stored options, and every stored Gram matrix is checked against them.
    """
    t0 = time.perf_counter()
    name = Path(path).name
    data = read_certificate(path)
    try:
        scenario = scenario_from_dict(data["scenario"], source=f"{name}: scenario")
    except ScenarioError as exc:
        raise CertificateError(name, "scenario", str(exc)) from None
    reasons: list[str] = []
    nz_d = data["normalization"]
    try:
        nz = Normalization(center=np.array(nz_d["center"], float), half_width=np.array(nz_d["half_width"], float))
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateError(name, "normalization", str(exc)) from None
    if not (np.allclose(nz.center, scenario.domain.center, rtol=0, atol=0)
            and np.allclose(nz.half_width, scenario.domain.half_width, rtol=0, atol=0)):
        reasons.append("normalization does not match the scenario's domain box")
    model_d = data["model"]
    if not isinstance(model_d.get("p"), list) or len(model_d["p"]) != 3:
        raise CertificateError(name, "model.p", "must have 3 entries")
    p = tuple(_poly(pj, f"model.p[{j}]", name) for j, pj in enumerate(model_d["p"]))
    q = _poly(model_d.get("q"), "model.q", name)
    proof = data.get("proof")
    if not isinstance(proof, dict):
        raise CertificateError(name, "proof", "missing: nothing to re-check (Gram matrices are needed)")
    po = proof.get("options", {})
    try:
        vopts = VerifyOptions(fit=FitOptions(), **{k: po[k] for k in _PROOF_OPTIONS})
        q_gram = np.array(proof["q"]["gram"], dtype=float)
        q_basis = np.array(proof["q"]["basis"], dtype=np.int64)
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateError(name, "proof", f"incomplete ({exc})") from None
    model = RationalModel(p=p, q=q, q_gram=q_gram, q_basis=q_basis, normalization=nz)
    rng = np.random.default_rng(seed)
    q_chk, q_rep = check_positive("q", q, q_gram, q_basis, rng.uniform(-1, 1, size=(samples, 3)))
    if not q_rep["ok"]:
        reasons.append(f"q > 0 not proved (lower bound {q_rep['lower_bound']:.3g})")

    proofs = {b.get("obstacle"): b for b in proof.get("barriers", []) if isinstance(b, dict)}
    results: dict[int, BarrierCheck] = {}
    barriers: list[Polynomial | None] = [None] * len(scenario.obstacles)
    for j, entry in enumerate(data["barriers"]):
        idx = entry.get("obstacle") if isinstance(entry, dict) else None
        if not isinstance(idx, int) or not 0 <= idx < len(scenario.obstacles):
            raise CertificateError(name, f"barriers[{j}].obstacle", "not an obstacle index of the scenario")
        barrier = _poly(entry, f"barriers[{j}]", name)
        if idx not in proofs:
            reasons.append(f"obstacle {idx}: no proof data")
            continue
        try:
            sos = tuple(
                SosCertificate(
                    condition=c["condition"],
                    piece=int(c["piece"]),
                    multipliers=tuple(_poly(m, f"proof.barriers[{idx}].multipliers", name) for m in c["multipliers"]),
                    multiplier_grams=tuple(np.array(g, dtype=float) for g in c["multiplier_grams"]),
                    multiplier_bases=tuple(np.array(b, dtype=np.int64).reshape(-1, 3) for b in c["multiplier_bases"]),
                    gram=np.array(c["gram"], dtype=float),
                    basis=np.array(c["basis"], dtype=np.int64).reshape(-1, 3),
                )
                for c in proofs[idx]["sos"]
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CertificateError(name, f"proof.barriers[{idx}]", f"malformed ({exc})") from None
        problem = obstacle_problem(scenario, model, idx, vopts)
        solution = BarrierSolution(
            status=SearchStatus.FOUND, problem=problem, barrier=barrier, sos=sos,
            solver="(file)", solver_status="(file)", seconds=0.0,
        )
        chk = check_barrier(solution, sample_obstacle_sets(scenario, nz, idx, samples, rng))
        results[idx] = chk
        if chk.ok:
            barriers[idx] = barrier
        else:
            reasons.append(f"obstacle {idx}: " + "; ".join(chk.reasons))
    for i in range(len(scenario.obstacles)):
        if i not in results:
            reasons.append(f"obstacle {i}: no barrier in the file")
    init = scenario.initial_set.sample(rng, samples)
    if all(b is not None for b in barriers) and not np.all(certified_mask(barriers, nz, init)):
        reasons.append("some sampled initial states are outside the certified set")
    return FileCheck(
        ok=not reasons,
        reasons=tuple(reasons),
        obstacles=results,
        stated_status=str(data["status"]),
        seconds=time.perf_counter() - t0,
    )
