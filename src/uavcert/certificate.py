"""The ``uavcert.certificate/1`` JSON file (FORMATS.md section 3): write, read, re-check.

The file holds the scenario, the normalisation, the barriers and the model exactly as
FORMATS.md specifies, plus, under ``proof``, what an independent re-check needs: the
options that define the SOS conditions (margins, degrees) and every Gram matrix with its
monomial basis and every multiplier. :func:`check_certificate` rebuilds the conditions
from the scenario in the file (not from stored sets) and re-runs :mod:`uavcert.check`.

Next to each float Gram matrix the file stores the exact proof of :mod:`uavcert.exact`
(``gram_exact``, ``multiplier_grams_exact``, and ``proof.q.gram_exact``): the rounded and
exactly projected rational Gram matrix, as upper-triangle rows, each entry a JSON number
where it is a binary64 value and a string ``"p/q"`` otherwise (FORMATS.md section 3).
:func:`check_certificate` checks these as they are, in rational arithmetic: every
identity must hold exactly with the stored matrices, and each must be positive definite
(exact LDL^T). A file without them is checked by rounding and projecting its float Gram
matrices instead.

With ``guard_heading`` the file also holds the two heading-guard barriers (top-level
``guards``, ``{"guard": "psi_max" | "psi_min", "monomials", "coefficients"}``) and their
proofs (``proof.guards``); the certified set is then ``{max over barriers and guards <= 0}``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.check import ROUNDING_ALLOWANCE, BarrierCheck, check_barrier, check_positive
from uavcert.errors import CertificateError, ScenarioError
from uavcert.exact import METHOD, ExactBarrierCheck, ExactCheck, exact_check_barrier, exact_check_positive
from uavcert.model import FitOptions, RationalModel
from uavcert.pipeline import (
    Verification,
    VerifyOptions,
    barrier_sets,
    certified_mask,
    heading_problem,
    obstacle_problem,
    sample_barrier_sets,
)
from uavcert.polynomial import Normalization, Polynomial
from uavcert.problem import BarrierSolution, SearchStatus, SosCertificate
from uavcert.rational import ARITHMETIC, DENOMINATOR_BITS, gram_from_json, gram_to_json
from uavcert.scenario import scenario_from_dict

__all__ = ["FORMAT", "certificate_dict", "write_certificate", "read_certificate", "check_certificate", "FileCheck"]

FORMAT = "uavcert.certificate/1"

_PROOF_OPTIONS = ("barrier_degree", "multiplier_degree", "unsafe_margin", "initial_margin", "gram_margin")
# Options that shape the conditions as well; files written before they existed lack them
# and mean these defaults.
_SET_OPTIONS: dict[str, Any] = {
    "derivative_region": "box", "collar": 0.0, "robust": False, "guard_heading": False, "heading_slab": 0.05,
    "volume_objective": False, "guard_region": "box",
}
_GUARDS = {-1: "psi_max", -2: "psi_min"}
_GUARD_INDEX = {v: k for k, v in _GUARDS.items()}


def _matrix(a: np.ndarray) -> list[list[float]]:
    return np.asarray(a, dtype=float).tolist()


def _label(c: SosCertificate) -> str:
    return c.condition if c.condition != "derivative" else f"derivative[{c.piece}]"


def _exact_json(chk: ExactCheck | None) -> list[list[float | str]] | None:
    return gram_to_json(chk.gram) if chk is not None and chk.ok and chk.gram is not None else None


def _sos_dict(c: SosCertificate, exact: dict[str, ExactCheck] | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {
        "condition": c.condition,
        "piece": c.piece,
        "gram": _matrix(c.gram),
        "basis": np.asarray(c.basis).tolist(),
        "multipliers": [m.to_dict() for m in c.multipliers],
        "multiplier_grams": [_matrix(g) for g in c.multiplier_grams],
        "multiplier_bases": [np.asarray(b).tolist() for b in c.multiplier_bases],
    }
    if exact is not None:
        label = _label(c)
        out["gram_exact"] = _exact_json(exact.get(label))
        out["multiplier_grams_exact"] = [
            _exact_json(exact.get(f"{label}.multiplier[{k}]")) for k in range(len(c.multipliers))
        ]
    return out


def _proof_sos(solution: Any, opts: Any) -> tuple[SosCertificate, ...]:
    """The SOS identities the file's proof needs.

    The alternation's B-steps also bound B below (``"lower"``, the surrogate's side
    condition); that is no part of the safety claim and is written only where
    ``proof.options.volume_objective`` asks for it.
    """
    keep_lower = bool(getattr(opts, "volume_objective", False))
    return tuple(c for c in solution.sos if c.condition != "lower" or keep_lower)


def _multiplier_entry(solution: Any) -> dict[str, Any]:
    """``{"derivative_multiplier": L}`` where the barrier was proved with ``dB/dt <= L B`` (else empty)."""
    mult = solution.problem.derivative_multiplier
    return {} if mult is None else {"derivative_multiplier": mult.to_dict()}


def _set_options(opts: Any) -> dict[str, Any]:
    return {k: getattr(opts, k, d) for k, d in _SET_OPTIONS.items()}


def _exact_results(v: Verification) -> tuple[dict[int, ExactBarrierCheck], ExactCheck]:
    """The exact checks of a verification: ``v.exact`` where the pipeline supplies it, else run here.

    ``v.exact`` (optional) maps barrier index (obstacle ``>= 0``, heading guard ``-1`` /
    ``-2``) -> :class:`~uavcert.exact.ExactBarrierCheck` and ``"q"`` ->
    :class:`~uavcert.exact.ExactCheck`.
    """
    given = getattr(v, "exact", None)
    nz = v.model.normalization
    obstacles: dict[int, ExactBarrierCheck] = {}
    q_chk: ExactCheck | None = None
    if isinstance(given, dict):
        q_chk = given.get("q")
        obstacles = {k: c for k, c in given.items() if isinstance(k, int) and isinstance(c, ExactBarrierCheck)}
    if not isinstance(q_chk, ExactCheck):
        q_chk = exact_check_positive(v.model.q, v.model.q_gram, v.model.q_basis)
    for r in tuple(v.obstacles) + tuple(getattr(v, "guards", ())):
        if r.obstacle not in obstacles and r.solution.barrier is not None:
            sets = barrier_sets(v.scenario, nz, r.obstacle, v.options)
            obstacles[r.obstacle] = exact_check_barrier(r.solution, sets)
    return obstacles, q_chk


def _exact_summary(obstacles: dict[int, ExactBarrierCheck], q_chk: ExactCheck | None, mode: str) -> dict[str, Any]:
    seconds = sum(c.seconds for c in obstacles.values()) + (q_chk.seconds if q_chk is not None else 0.0)
    return {
        "ok": bool(obstacles) and all(c.ok for c in obstacles.values()) and q_chk is not None and q_chk.ok,
        "method": METHOD,
        "mode": mode,
        "rounding": f"nearest multiple of 2^-{DENOMINATOR_BITS}" if mode == "projected" else "none (stored)",
        "denominator_bits": DENOMINATOR_BITS if mode == "projected" else None,
        "arithmetic": ARITHMETIC,
        "seconds": seconds,
        "q": None if q_chk is None else q_chk.to_dict(),
        "obstacles": [{"obstacle": i, **c.to_dict()} for i, c in sorted(obstacles.items()) if i >= 0],
        "guards": [{"guard": _GUARDS[i], **c.to_dict()} for i, c in sorted(obstacles.items()) if i in _GUARDS],
    }


def _meaning(opts: VerifyOptions, band: float | None) -> str:
    """What the certificate promises, in words, for the options it was made with."""
    where = "the x-y box of the domain" if opts.guard_heading else "the domain box (x, y and psi)"
    sets = "max over barriers and heading guards" if opts.guard_heading else "max_i B_i(z(s))"
    keep = f"stays at least {opts.collar:g} m clear of every obstacle" if opts.collar else "does not enter an obstacle"
    if opts.robust:
        return (
            f"for every state with {sets} <= 0, every trajectory of every field dz_j/dt = p_j/q + w_j with "
            f"|w_j| <= model.disturbance[j] {keep} before it leaves {where}; the true ray-casting loop is covered "
            f"if its psi' stays within the band (+-{band:.3g} rad/s, see model.how) and its x', y' are the exact "
            "kinematics (covered by proved bounds); see true_loop for simulations of the true loop"
        )
    return (
        f"for every state with {sets} <= 0 the trajectory of the FITTED model {keep} before it leaves {where}; "
        "the true ray-casting loop is only approximated by the model: see true_loop"
    )


def _model_dict(v: Verification) -> dict[str, Any]:
    """The ``model`` entry; a disturbance band is written only where the proof used it."""
    d = v.model.to_dict()
    if not v.options.robust and "disturbance" in d:
        d.pop("disturbance")
        d["note"] = "dz/dt = p(z)/q(z), in the normalized variables z"
    return d


def _initial_set_dict(v: Verification) -> dict[str, Any] | None:
    """``checks.initial_set``: the true loop's runs from sampled initial states (None if not run).

    A collision here is a counterexample for the true loop. It fails a trusted certificate;
    the paper method's certificate is about the fitted model, so there it is only recorded.
    """
    split = getattr(v, "split", None)
    if split is None:
        return None
    search = getattr(v, "split_search", None)
    return {
        **split.to_dict(),
        "bisection": None if search is None else search.to_dict(),
        "note": "true ray-casting closed loop simulated from states sampled uniformly in the initial set: per "
                "obstacle how many runs passed it on the left or right of its centroid or missed its line, their "
                "smallest distance [m], the first colliding start (a counterexample for the true loop), and the "
                "bisection between starts that pass a straddled obstacle on opposite sides",
    }


def certificate_dict(v: Verification) -> dict[str, Any]:
    """The certificate of a :class:`~uavcert.pipeline.Verification` as a JSON-ready dict."""
    barriers = []
    proofs = []
    exact, exact_q = _exact_results(v)
    for r in v.obstacles:
        b = r.solution.barrier
        if b is None or not r.check.ok:
            continue
        barriers.append({"obstacle": r.obstacle, **b.to_dict()})
        ex = exact[r.obstacle].by_name() if r.obstacle in exact else {}
        proofs.append({"obstacle": r.obstacle, **_multiplier_entry(r.solution),
                       "sos": [_sos_dict(c, ex) for c in _proof_sos(r.solution, v.options)]})
    guards = tuple(getattr(v, "guards", ()))
    guard_entries = []
    guard_proofs = []
    for r in guards:
        b = r.solution.barrier
        if b is None or not r.check.ok or r.obstacle not in _GUARDS:
            continue
        guard_entries.append({"guard": _GUARDS[r.obstacle], **b.to_dict()})
        ex = exact[r.obstacle].by_name() if r.obstacle in exact else {}
        guard_proofs.append({"guard": _GUARDS[r.obstacle], **_multiplier_entry(r.solution),
                             "sos": [_sos_dict(c, ex) for c in _proof_sos(r.solution, v.options)]})
    q_gram, q_report = v.q_check
    checks: dict[str, Any] = {
        "summary": v.status.value,
        "reasons": list(v.reasons),
        "criterion": (
            "each SOS identity target - sum(multiplier*set) = b^T G b is accepted when "
            f"lambda_min(G) > ||E||_F + {ROUNDING_ALLOWANCE:g}*size*max(1,||G||_F), "
            "E absorbing the coefficient residual"
        ),
        "q": {"gram": q_gram.to_dict(), **q_report},
        "exact": _exact_summary(exact, exact_q, "projected"),
        "obstacles": [
            {"obstacle": r.obstacle, "certified": r.check.ok, "solver_status": r.solution.solver_status,
             "search": r.solution.status.name, "seconds": r.solution.seconds, **r.check.to_dict()}
            for r in v.obstacles
        ],
        "guards": [
            {"guard": _GUARDS.get(r.obstacle, str(r.obstacle)), "certified": r.check.ok,
             "solver_status": r.solution.solver_status, "search": r.solution.status.name,
             "seconds": r.solution.seconds, **r.check.to_dict()}
            for r in guards
        ],
        "certified_fraction": v.certified_fraction,
        "certified_interval": list(v.certified_interval),
        "empirical_safe_fraction": None if v.safe is None else v.safe.fraction,
        "empirical_safe_interval": None if v.safe is None else list(v.safe.interval),
        "tightness": v.tightness,
        "empirical_collar_safe_fraction": v.collar_safe_fraction,
        "collar_tightness": v.collar_tightness,
        "true_loop": v.true_loop,
        "initial_set": _initial_set_dict(v),
        "fit": {
            "rms": v.fit_report.rms.tolist(),
            "max_abs": v.fit_report.max_abs.tolist(),
            "signal_rms": v.fit_report.signal_rms.tolist(),
            "bands": v.fit_report.bands,
            "q_min_sampled": v.fit_report.q_min_sampled,
        },
        "seconds": v.seconds,
        "meaning": _meaning(v.options, v.model.info.get("psi_rate_band")),
    }
    opts = v.options
    out: dict[str, Any] = {
        "format": FORMAT,
        "scenario": v.scenario.to_dict(),
        "variables": ["x", "y", "psi"],
        "normalization": v.model.normalization.to_dict(),
        "barriers": barriers,
        "model": _model_dict(v),
        "status": "verified" if v.verified else "failed",
        "checks": checks,
        "solver": {
            "name": v.obstacles[0].solution.solver if v.obstacles else (opts.solver or "clarabel"),
            "seconds": float(sum(r.solution.seconds for r in v.obstacles)),
        },
        "proof": {
            "options": {**{k: getattr(opts, k) for k in _PROOF_OPTIONS}, **_set_options(opts)},
            "q": {"gram": _matrix(v.model.q_gram), "basis": np.asarray(v.model.q_basis).tolist(),
                  "gram_exact": _exact_json(exact_q)},
            "barriers": proofs,
            "exact": {
                "method": METHOD,
                "denominator_bits": DENOMINATOR_BITS,
                "storage": (
                    "gram_exact / multiplier_grams_exact / q.gram_exact: the projected rational Gram matrices "
                    "(the exact proofs), as upper-triangle rows; numbers are exact binary64 values, strings "
                    "'p/q' other rationals; null where the exact check failed"
                ),
            },
        },
    }
    if guards:
        out["guards"] = guard_entries
        out["proof"]["guards"] = guard_proofs
    return out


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
    exact
        Per barrier entry: the exact (rational) check, :class:`~uavcert.exact.ExactBarrierCheck`.
    exact_q
        The exact check of q > 0 (None if it could not be run).
    exact_seconds
        Time of the exact checks [s].
    exact_mode
        ``"stored"``: the file's exact Gram matrices were checked as they are;
        ``"projected"``: the file has none, its float Gram matrices were rounded and projected.
    guards
        Per heading-guard entry (``-1``: psi_max, ``-2``: psi_min): the float check; their
        exact checks are in ``exact`` under the same keys.
    conditions
        One line on what was re-proved, read from ``proof.options`` (degree, where the
        derivative condition holds, collar, band, guards).
    """

    ok: bool
    reasons: tuple[str, ...]
    obstacles: dict[int, BarrierCheck]
    stated_status: str
    seconds: float
    exact: dict[int, ExactBarrierCheck] = field(default_factory=dict)
    exact_q: ExactCheck | None = None
    exact_seconds: float = 0.0
    exact_mode: str = "projected"
    guards: dict[int, BarrierCheck] = field(default_factory=dict)
    conditions: str = ""

    def summary_lines(self) -> list[str]:
        """The conditions' shape, one line per obstacle and one for q: float and exact verdicts, with times."""
        lines = [self.conditions] if self.conditions else []
        if self.exact_q is not None:
            ex = "proved exactly" if self.exact_q.ok else f"NOT proved exactly ({self.exact_q.reason})"
            lines.append(f"q > 0: {ex} ({self.exact_q.seconds:.2f} s)")
        for idx in sorted(set(self.obstacles) | set(self.guards) | set(self.exact), key=lambda i: (i < 0, abs(i))):
            fl = self.obstacles.get(idx) if idx >= 0 else self.guards.get(idx)
            fl_txt = "float check " + ("proved" if fl is not None and fl.ok else "NOT proved")
            e = self.exact.get(idx)
            if e is None:
                ex_txt = "exact check not run"
            elif e.ok:
                ex_txt = f"exact check ok ({len(e.checks)} identities, {e.seconds:.2f} s)"
            else:
                ex_txt = f"exact check FAILED ({'; '.join(e.reasons)[:200]})"
            what = f"obstacle {idx}" if idx >= 0 else f"heading guard {_GUARDS.get(idx, idx)}"
            lines.append(f"{what}: {fl_txt}; {ex_txt}")
        lines.append(f"exact checks ({self.exact_mode}, {ARITHMETIC}): {self.exact_seconds:.2f} s")
        return lines


def _poly(d: Any, where: str, name: str, n_vars: int = 3) -> Polynomial:
    try:
        p = Polynomial.from_dict(d)
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateError(name, where, f"not a polynomial ({exc})") from None
    if p.monomials.shape[0] and p.monomials.shape[1] != n_vars:
        raise CertificateError(name, where, f"monomials must have {n_vars} exponents, got {p.monomials.shape[1]}")
    if p.monomials.shape[0] == 0:
        p = Polynomial.zero(n_vars)
    if not np.all(np.isfinite(p.coefficients)):
        raise CertificateError(name, where, "coefficients must be finite numbers")
    return p


def _square(rows: Any) -> np.ndarray:
    """A stored Gram matrix; ``[]`` is the 0 x 0 one of a multiplier left out (an empty basis)."""
    g = np.array(rows, dtype=float)
    return g.reshape(0, 0) if g.size == 0 else g


def _sos_from_file(sos: Any, name: str, where: str, n_deriv: int) -> tuple[SosCertificate, ...]:
    """The SOS certificates of one proof entry; derivative conditions live in ``n_deriv`` variables."""
    if not isinstance(sos, list):
        raise CertificateError(name, where, "sos must be a list")
    out = []
    try:
        for j, c in enumerate(sos):
            n = n_deriv if c["condition"] == "derivative" else 3
            at = f"{where}.sos[{j}]"
            out.append(SosCertificate(
                condition=c["condition"],
                piece=int(c["piece"]),
                multipliers=tuple(_poly(m, f"{at}.multipliers[{k}]", name, n) for k, m in enumerate(c["multipliers"])),
                multiplier_grams=tuple(_square(g) for g in c["multiplier_grams"]),
                multiplier_bases=tuple(np.array(b, dtype=np.int64).reshape(-1, n) for b in c["multiplier_bases"]),
                gram=_square(c["gram"]),
                basis=np.array(c["basis"], dtype=np.int64).reshape(-1, n),
            ))
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateError(name, where, f"malformed ({exc})") from None
    return tuple(out)


def check_certificate(path: str | Path, samples: int = 20000, seed: int = 0) -> FileCheck:
    """Re-run the independent checks of a certificate file from the file alone.

    The scenario in the file is validated again, the SOS conditions are rebuilt from it
    and the stored options, and every stored Gram matrix is checked against them: in
    floating point (:mod:`uavcert.check`, with sample checks) and exactly
    (:mod:`uavcert.exact`; the stored exact Gram matrices as they are, or, in a file
    without them, the float ones rounded and projected).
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
    try:
        disturbance = tuple(float(d) for d in model_d.get("disturbance", []))
        if disturbance and (len(disturbance) != 3 or not all(math.isfinite(d) and d >= 0 for d in disturbance)):
            raise ValueError("need 3 finite bounds >= 0")
    except (TypeError, ValueError) as exc:
        raise CertificateError(name, "model.disturbance", str(exc)) from None
    proof = data.get("proof")
    if not isinstance(proof, dict):
        raise CertificateError(name, "proof", "missing: nothing to re-check (Gram matrices are needed)")
    po = proof.get("options", {})
    try:
        so = {k: po.get(k, d) for k, d in _SET_OPTIONS.items()}
        vopts = VerifyOptions(fit=FitOptions(), **{k: po[k] for k in _PROOF_OPTIONS}, **so)
        q_gram = np.array(proof["q"]["gram"], dtype=float)
        q_basis = np.array(proof["q"]["basis"], dtype=np.int64)
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateError(name, "proof", f"incomplete ({exc})") from None
    if any(disturbance) and not vopts.robust:
        reasons.append("model.disturbance is given but proof.options.robust is false: the band was not proved")
    model = RationalModel(p=p, q=q, q_gram=q_gram, q_basis=q_basis, normalization=nz, disturbance=disturbance)
    rng = np.random.default_rng(seed)
    q_chk, q_rep = check_positive("q", q, q_gram, q_basis, rng.uniform(-1, 1, size=(samples, 3)))
    if not q_rep["ok"]:
        reasons.append(f"q > 0 not proved (lower bound {q_rep['lower_bound']:.3g})")
    stored = _has_exact(proof)
    mode = "stored" if stored else "projected"
    q_exact_gram = _exact_gram(proof["q"].get("gram_exact"), name, "proof.q.gram_exact") if stored else None
    exact_q = exact_check_positive(q, q_gram, q_basis, exact_gram=q_exact_gram)
    if not exact_q.ok:
        reasons.append(f"q > 0 not proved exactly: {exact_q.reason}")
    exact_results: dict[int, ExactBarrierCheck] = {}

    def one(idx: int, label: str, barrier: Polynomial, entry: dict[str, Any], where: str) -> bool:
        """Float and exact checks of one barrier; True if both pass."""
        if idx >= 0:
            problem = obstacle_problem(scenario, model, idx, vopts)
        else:
            problem = heading_problem(scenario, model, 1 if idx == -1 else -1, vopts)
        if "derivative_multiplier" in entry:
            mult = _poly(entry["derivative_multiplier"], f"{where}.derivative_multiplier", name)
            problem = dataclasses.replace(problem, derivative_multiplier=mult)
        pts = sample_barrier_sets(scenario, nz, idx, samples, rng, problem)
        sos = _sos_from_file(entry.get("sos"), name, where, len(problem.derivative_variables))
        known = set(problem.conditions())
        for j, c in enumerate(sos):
            if (c.condition, c.piece) not in known:
                raise CertificateError(name, f"{where}.sos[{j}]",
                                       f"condition {c.condition!r} piece {c.piece} is not a condition of this problem")
        solution = BarrierSolution(
            status=SearchStatus.FOUND, problem=problem, barrier=barrier, sos=sos,
            solver="(file)", solver_status="(file)", seconds=0.0,
        )
        chk = check_barrier(solution, pts)
        (results if idx >= 0 else guard_results)[idx] = chk
        grams = _exact_grams(entry["sos"], name, where) if stored else None
        ex = exact_check_barrier(solution, barrier_sets(scenario, nz, idx, vopts), exact_grams=grams)
        exact_results[idx] = ex
        if not chk.ok:
            reasons.append(f"{label}: " + "; ".join(chk.reasons))
        if not ex.ok:
            reasons.append(f"{label}: exact check failed: " + "; ".join(ex.reasons))
        return chk.ok and ex.ok

    proofs = {b.get("obstacle"): b for b in proof.get("barriers", []) if isinstance(b, dict)}
    results: dict[int, BarrierCheck] = {}
    guard_results: dict[int, BarrierCheck] = {}
    barriers: list[Polynomial | None] = [None] * len(scenario.obstacles)
    for j, entry in enumerate(data["barriers"]):
        idx = entry.get("obstacle") if isinstance(entry, dict) else None
        if not isinstance(idx, int) or not 0 <= idx < len(scenario.obstacles):
            raise CertificateError(name, f"barriers[{j}].obstacle", "not an obstacle index of the scenario")
        barrier = _poly(entry, f"barriers[{j}]", name)
        if idx not in proofs:
            reasons.append(f"obstacle {idx}: no proof data")
            continue
        if one(idx, f"obstacle {idx}", barrier, proofs[idx], f"proof.barriers[{idx}]"):
            barriers[idx] = barrier
    for i in range(len(scenario.obstacles)):
        if i not in results:
            reasons.append(f"obstacle {i}: no barrier in the file")

    guard_barriers: list[Polynomial | None] = []
    guard_proofs = {g.get("guard"): g for g in proof.get("guards", []) if isinstance(g, dict)}
    file_guards = data.get("guards", [])
    if not isinstance(file_guards, list):
        raise CertificateError(name, "guards", "must be a list")
    for j, entry in enumerate(file_guards):
        gname = entry.get("guard") if isinstance(entry, dict) else None
        if gname not in _GUARD_INDEX:
            raise CertificateError(name, f"guards[{j}].guard", "must be 'psi_max' or 'psi_min'")
        barrier = _poly(entry, f"guards[{j}]", name)
        if gname not in guard_proofs:
            reasons.append(f"heading guard {gname}: no proof data")
            guard_barriers.append(None)
            continue
        ok = one(_GUARD_INDEX[gname], f"heading guard {gname}", barrier, guard_proofs[gname], f"proof.guards[{gname}]")
        guard_barriers.append(barrier if ok else None)
    if so["guard_heading"]:
        for gname, gidx in _GUARD_INDEX.items():
            if gidx not in guard_results:
                reasons.append(f"heading guard {gname}: no barrier in the file")
    init = scenario.initial_set.sample(rng, samples)
    every = barriers + guard_barriers
    if all(b is not None for b in every) and not np.all(certified_mask(every, nz, init)):
        reasons.append("some sampled initial states are outside the certified set")
    return FileCheck(
        ok=not reasons,
        reasons=tuple(reasons),
        obstacles=results,
        stated_status=str(data["status"]),
        seconds=time.perf_counter() - t0,
        exact=exact_results,
        exact_q=exact_q,
        exact_seconds=exact_q.seconds + sum(e.seconds for e in exact_results.values()),
        exact_mode=mode,
        guards=guard_results,
        conditions=_conditions_text(vopts, disturbance),
    )


def _conditions_text(opts: VerifyOptions, disturbance: tuple[float, ...]) -> str:
    """One line on the shape of the re-proved conditions, from ``proof.options``."""
    region = "outside each (grown) obstacle" if opts.derivative_region == "outside" else "on the whole domain box"
    parts = [f"barrier degree {opts.barrier_degree}", f"dB/dt condition {region}"]
    if opts.collar:
        parts.append(f"collar {opts.collar:g} m")
    if opts.robust and any(disturbance):
        parts.append("for every field within model.disturbance")
    if opts.guard_heading:
        where = ", their dB/dt condition outside the grown obstacles" if opts.guard_region == "outside" else ""
        parts.append(f"heading guards (slab {opts.heading_slab:g}{where})")
    return "conditions: " + ", ".join(parts)


def _has_exact(proof: dict[str, Any]) -> bool:
    """Whether the file stores exact proofs (then all of them must be there)."""
    q = proof.get("q")
    if isinstance(q, dict) and "gram_exact" in q:
        return True
    entries = list(proof.get("barriers", [])) + list(proof.get("guards", []))
    return any(
        isinstance(c, dict) and "gram_exact" in c
        for b in entries if isinstance(b, dict)
        for c in b.get("sos", []) if isinstance(c, dict)
    )


def _exact_gram(rows: Any, name: str, where: str) -> list[list[Fraction]] | None:
    if rows is None:
        return None
    try:
        return gram_from_json(rows)
    except ValueError as exc:
        raise CertificateError(name, where, str(exc)) from None


def _exact_grams(sos: list[dict[str, Any]], name: str, at: str) -> dict[str, list[list[Fraction]]]:
    """Stored exact Gram matrices by check name; absent (null) ones are left out, so they fail."""
    out: dict[str, list[list[Fraction]]] = {}
    for j, c in enumerate(sos):
        cert = SosCertificate(condition=c["condition"], piece=int(c["piece"]), multipliers=(), multiplier_grams=(),
                              multiplier_bases=(), gram=np.zeros((0, 0)), basis=np.zeros((0, 3), dtype=np.int64))
        label = _label(cert)
        where = f"{at}.sos[{j}]"
        g = _exact_gram(c.get("gram_exact"), name, where + ".gram_exact")
        if g is not None:
            out[label] = g
        mults = c.get("multiplier_grams_exact") or []
        if not isinstance(mults, list):
            raise CertificateError(name, where + ".multiplier_grams_exact", "must be a list")
        for k, rows in enumerate(mults):
            gk = _exact_gram(rows, name, f"{where}.multiplier_grams_exact[{k}]")
            if gk is not None:
                out[f"{label}.multiplier[{k}]"] = gk
    return out
