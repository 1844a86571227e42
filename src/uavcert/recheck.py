"""Re-check a certificate file from the file alone: ``uavcert check``.

:func:`check_certificate` validates the file's scenario again, rebuilds every SOS
condition from it and the stored ``proof.options`` (not from stored sets), and checks
every stored Gram matrix against them: in floating point (:mod:`uavcert.check`, with
sample checks) and exactly (:mod:`uavcert.exact`: every identity must hold exactly with
the stored rational Gram matrices, and each must be positive definite by an exact
LDL^T; a file without them is checked by rounding and projecting its float matrices).

It trusts no summary in the file. What the proof assumes is re-derived from the embedded
scenario: the exact kinematics of a robust model (:func:`uavcert.rederive.rederive_kinematics`) and, by a
statistical test on fresh samples of the true loop, its psi' band (:func:`uavcert.rederive.band_test`).
The status, the recorded true-loop collisions and the certified fraction are checked
against what they must be (:mod:`uavcert.rederive`). What is
read is bounded (:data:`MAX_TERMS`, :data:`MAX_DEGREE`, :data:`MAX_GRAM`,
:data:`MAX_GRAM_WORK`, and the reader's limits in :mod:`uavcert.certificate`); a file
beyond them, or one that breaks the arithmetic, is a one-line
:class:`~uavcert.errors.CertificateError`. docs/method.md ("What uavcert check
re-derives") gives the numbers. Nothing here imports a solver.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.certificate import PROOF_OPTIONS, SET_OPTIONS, exact_label, read_certificate
from uavcert.check import BarrierCheck, check_barrier, check_positive
from uavcert.errors import CertificateError, ScenarioError
from uavcert.exact import ExactBarrierCheck, ExactCheck, exact_check_barrier, exact_check_positive
from uavcert.model import RationalModel
from uavcert.options import VerifyOptions
from uavcert.polynomial import Normalization, Polynomial
from uavcert.problem import BarrierSolution, SearchStatus, SosCertificate
from uavcert.programs import barrier_problem, barrier_sets, sample_barrier_sets
from uavcert.rational import ARITHMETIC, gram_from_json
from uavcert.rederive import band_test, fraction_failure, rederive_kinematics, summary_failures
from uavcert.results import FACES, BarrierId, certified_mask
from uavcert.scenario import Scenario, scenario_from_dict

__all__ = [
    "FileCheck",
    "check_certificate",
]


@dataclass(frozen=True)
class FileCheck:
    """Result of re-checking a certificate file.

    Attributes
    ----------
    ok
        Every obstacle has a barrier, every SOS identity and q > 0 were proved again, the
        re-derived assumptions (kinematics, band) and the file's records (status,
        collisions, certified fraction) hold.
    reasons
        Why not.
    obstacles
        Per barrier entry: the :class:`~uavcert.check.BarrierCheck`.
    stated_status
        The status written in the file.
    seconds
        Time of the re-check [s].
    exact
        Per barrier (:class:`~uavcert.results.BarrierId`): the exact (rational) check.
    exact_q
        The exact check of q > 0 (None if it could not be run).
    exact_seconds
        Time of the exact checks [s].
    exact_mode
        ``"stored"``: the file's exact Gram matrices were checked as they are;
        ``"projected"``: the file has none, its float Gram matrices were rounded and projected.
    guards
        Per heading-guard entry (``"psi_max"``, ``"psi_min"``): the float check.
    conditions
        One line on what was re-proved, read from ``proof.options`` (degree, where the
        derivative condition holds, collar, band, guards).
    derived
        One line per quantity re-derived rather than read: the kinematics, the psi' band
        test (statistical), the certified fraction.
    band_seed
        Seed of the fresh samples of the band test (robust files; rerun with it to reproduce).
    """

    ok: bool
    reasons: tuple[str, ...]
    obstacles: dict[int, BarrierCheck]
    stated_status: str
    seconds: float
    exact: dict[BarrierId, ExactBarrierCheck] = field(default_factory=dict)
    exact_q: ExactCheck | None = None
    exact_seconds: float = 0.0
    exact_mode: str = "projected"
    guards: dict[str, BarrierCheck] = field(default_factory=dict)
    conditions: str = ""
    derived: tuple[str, ...] = ()
    band_seed: int | None = None

    def summary_lines(self) -> list[str]:
        """The conditions' shape, one line per obstacle and one for q: float and exact verdicts, with times."""
        lines = [self.conditions] if self.conditions else []
        lines += list(self.derived)
        if self.exact_q is not None:
            ex = "proved exactly" if self.exact_q.ok else f"NOT proved exactly ({self.exact_q.reason})"
            lines.append(f"q > 0: {ex} ({self.exact_q.seconds:.2f} s)")
        ids = ({BarrierId.of_obstacle(i) for i in self.obstacles} | {BarrierId.of_face(f) for f in self.guards}
               | set(self.exact))
        for bid in sorted(ids, key=lambda b: (b.is_guard, abs(b.index))):
            fl = self.guards.get(str(bid.face)) if bid.is_guard else self.obstacles.get(int(bid.index))
            fl_txt = "float check " + ("proved" if fl is not None and fl.ok else "NOT proved")
            e = self.exact.get(bid)
            if e is None:
                ex_txt = "exact check not run"
            elif e.ok:
                ex_txt = f"exact check ok ({len(e.checks)} identities, {e.seconds:.2f} s)"
            else:
                ex_txt = f"exact check FAILED ({'; '.join(e.reasons)[:200]})"
            lines.append(f"{bid.label}: {fl_txt}; {ex_txt}")
        lines.append(f"exact checks ({self.exact_mode}, {ARITHMETIC}): {self.exact_seconds:.2f} s")
        return lines


_CONDITIONS = ("initial", "unsafe", "derivative", "lower")

MAX_TERMS = 20_000
"""Most terms of one polynomial in a file (a degree-8 polynomial in 6 variables has 3,003)."""
MAX_DEGREE = 24
"""Highest total degree of a polynomial or a basis monomial in a file."""
MAX_GRAM = 150
"""Most rows of one Gram matrix in a file (a genuine degree-4 corridor proof has at most 54)."""
MAX_GRAM_WORK = 5e7
"""Largest sum of ``rows^3`` over a file's Gram matrices (the corridor's: 7e5); bounds the exact checks' time."""
MAX_RATIONAL = 2_000
"""Longest exact rational ``"p/q"`` of a stored exact Gram matrix [characters]."""


def _exponents(rows: Any, name: str, where: str, n_vars: int, limit: int) -> np.ndarray:
    """A ``(k, n_vars)`` array of exponents in ``[0, MAX_DEGREE]`` with total degree ``<= MAX_DEGREE``."""
    if not isinstance(rows, list) or len(rows) > limit:
        raise CertificateError(name, where, f"must be a list of at most {limit} monomials")
    if not all(isinstance(r, list) and len(r) == n_vars and all(type(e) is int for e in r) for r in rows):
        raise CertificateError(name, where, f"each monomial must be {n_vars} integer exponents")
    e = np.array(rows, dtype=np.int64).reshape(-1, n_vars)
    if e.size and (e.min() < 0 or e.sum(axis=1).max() > MAX_DEGREE):
        raise CertificateError(name, where, f"exponents must be >= 0 with total degree <= {MAX_DEGREE}")
    return e


def _numbers(values: Any, name: str, where: str, count: int) -> np.ndarray:
    """``count`` finite JSON numbers (the reader already bounded their size)."""
    if not isinstance(values, list) or len(values) != count:
        raise CertificateError(name, where, f"must be a list of {count} numbers")
    if not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in values):
        raise CertificateError(name, where, "must be finite numbers")
    out = np.array(values, dtype=float)
    if not np.all(np.isfinite(out)):
        raise CertificateError(name, where, "must be finite numbers")
    return out


def _poly(d: Any, where: str, name: str, n_vars: int = 3) -> Polynomial:
    """A polynomial entry ``{"monomials", "coefficients"}``, bounded by MAX_TERMS and MAX_DEGREE."""
    if not isinstance(d, dict):
        raise CertificateError(name, where, "not a polynomial (an object with monomials and coefficients)")
    mons = _exponents(d.get("monomials"), name, f"{where}.monomials", n_vars, MAX_TERMS)
    coef = _numbers(d.get("coefficients"), name, f"{where}.coefficients", mons.shape[0])
    return Polynomial(mons, coef) if mons.shape[0] else Polynomial.zero(n_vars)


def _square(rows: Any, name: str = "", where: str = "") -> np.ndarray:
    """A stored Gram matrix; ``[]`` is the 0 x 0 one of a multiplier left out (an empty basis)."""
    if not isinstance(rows, list) or len(rows) > MAX_GRAM:
        raise CertificateError(name, where, f"must be a square matrix of at most {MAX_GRAM} rows")
    n = len(rows)
    flat = [x for r in rows if isinstance(r, list) and len(r) == n for x in r]
    if len(flat) != n * n:
        raise CertificateError(name, where, "must be a square matrix (a list of equally long rows)")
    return _numbers(flat, name, where, n * n).reshape(n, n)


def _gram_work(proof: dict[str, Any], name: str) -> None:
    """Refuse a file whose Gram matrices would take the exact checks too long (before any is read)."""
    def rows(g: Any) -> int:
        return len(g) if isinstance(g, list) else 0

    q = proof.get("q")
    work = rows(q.get("gram")) ** 3 if isinstance(q, dict) else 0
    for key in ("barriers", "guards"):
        entries = proof.get(key, [])
        for b in entries if isinstance(entries, list) else []:
            sos = b.get("sos", []) if isinstance(b, dict) else []
            for c in sos if isinstance(sos, list) else []:
                if isinstance(c, dict):
                    grams = c.get("multiplier_grams")
                    grams = grams if isinstance(grams, list) else []
                    work += rows(c.get("gram")) ** 3 + sum(rows(g) ** 3 for g in grams)
    if work > MAX_GRAM_WORK:
        raise CertificateError(name, "proof", f"Gram matrices too large in total (sum of rows^3 = {work:.3g}, "
                                              f"at most {MAX_GRAM_WORK:g})")


def sos_entry(c: Any, name: str, at: str, n_deriv: int, conditions: tuple[str, ...]) -> SosCertificate:
    """One stored SOS identity, bounded: ``condition`` in ``conditions``; derivatives in ``n_deriv`` variables."""
    if not isinstance(c, dict) or c.get("condition") not in conditions or type(c.get("piece")) is not int:
        raise CertificateError(name, at, "malformed (needs a known condition and an integer piece)")
    n = n_deriv if c["condition"] == "derivative" else 3
    mults, grams, bases = (c.get(k) for k in ("multipliers", "multiplier_grams", "multiplier_bases"))
    if not (isinstance(mults, list) and isinstance(grams, list) and isinstance(bases, list)
            and len(mults) == len(grams) == len(bases) <= MAX_GRAM):
        raise CertificateError(name, at, "multipliers, multiplier_grams, multiplier_bases: lists of one length")
    cert = SosCertificate(
        condition=c["condition"],
        piece=c["piece"],
        multipliers=tuple(_poly(m, f"{at}.multipliers[{k}]", name, n) for k, m in enumerate(mults)),
        multiplier_grams=tuple(_square(g, name, f"{at}.multiplier_grams[{k}]") for k, g in enumerate(grams)),
        multiplier_bases=tuple(_exponents(b, name, f"{at}.multiplier_bases[{k}]", n, MAX_GRAM)
                               for k, b in enumerate(bases)),
        gram=_square(c.get("gram"), name, f"{at}.gram"),
        basis=_exponents(c.get("basis"), name, f"{at}.basis", n, MAX_GRAM),
    )
    if cert.gram.shape[0] != cert.basis.shape[0] or any(
            g.shape[0] != b.shape[0] for g, b in zip(cert.multiplier_grams, cert.multiplier_bases, strict=True)):
        raise CertificateError(name, at, "a Gram matrix and its basis differ in size")
    return cert


def _sos_from_file(sos: Any, name: str, where: str, n_deriv: int) -> tuple[SosCertificate, ...]:
    """The SOS certificates of one proof entry; derivative conditions live in ``n_deriv`` variables."""
    if not isinstance(sos, list):
        raise CertificateError(name, where, "sos must be a list")
    return tuple(sos_entry(c, name, f"{where}.sos[{j}]", n_deriv, _CONDITIONS) for j, c in enumerate(sos))


def _file_scenario(data: dict[str, Any], name: str, reasons: list[str]) -> tuple[Scenario, Normalization]:
    """The file's scenario, validated again, and its normalisation (which must be the domain box's)."""
    try:
        scenario = scenario_from_dict(data["scenario"], source=f"{name}: scenario")
    except ScenarioError as exc:
        raise CertificateError(name, "scenario", str(exc)) from None
    nz_d = data["normalization"]
    nz = Normalization(center=_numbers(nz_d.get("center"), name, "normalization.center", 3),
                       half_width=_numbers(nz_d.get("half_width"), name, "normalization.half_width", 3))
    if not (np.allclose(nz.center, scenario.domain.center, rtol=0, atol=0)
            and np.allclose(nz.half_width, scenario.domain.half_width, rtol=0, atol=0)):
        reasons.append("normalization does not match the scenario's domain box")
    return scenario, nz


def _file_model(
    data: dict[str, Any], name: str, nz: Normalization, reasons: list[str]
) -> tuple[RationalModel, VerifyOptions, dict[str, Any]]:
    """The file's model p/q with its band, the options that shape the conditions, and ``proof``."""
    model_d = data["model"]
    if not isinstance(model_d.get("p"), list) or len(model_d["p"]) != 3:
        raise CertificateError(name, "model.p", "must have 3 entries")
    p = tuple(_poly(pj, f"model.p[{j}]", name) for j, pj in enumerate(model_d["p"]))
    q = _poly(model_d.get("q"), "model.q", name)
    try:
        dist_d = model_d.get("disturbance", [])
        if not isinstance(dist_d, list) or any(isinstance(d, bool) or not isinstance(d, (int, float)) for d in dist_d):
            raise ValueError("must be a list of numbers")
        disturbance = tuple(float(d) for d in dist_d)
        if disturbance and (len(disturbance) != 3 or not all(math.isfinite(d) and d >= 0 for d in disturbance)):
            raise ValueError("need 3 finite bounds >= 0")
    except (TypeError, ValueError) as exc:
        raise CertificateError(name, "model.disturbance", str(exc)) from None
    proof = data.get("proof")
    if not isinstance(proof, dict):
        raise CertificateError(name, "proof", "missing: nothing to re-check (Gram matrices are needed)")
    _gram_work(proof, name)
    po = proof.get("options", {})
    if not isinstance(po, dict):
        raise CertificateError(name, "proof.options", "must be an object")
    try:
        so = {k: po.get(k, d) for k, d in SET_OPTIONS.items()}
        vopts = VerifyOptions.paper(**{k: po[k] for k in PROOF_OPTIONS}, **so)
        q_gram = _square(proof["q"]["gram"], name, "proof.q.gram")
        q_basis = _exponents(proof["q"]["basis"], name, "proof.q.basis", 3, MAX_GRAM)
        if q_gram.shape[0] != q_basis.shape[0]:
            raise ValueError("proof.q: the Gram matrix and its basis differ in size")
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateError(name, "proof", f"incomplete ({exc})") from None
    if any(disturbance) and not vopts.robust:
        reasons.append("model.disturbance is given but proof.options.robust is false: the band was not proved")
    model = RationalModel(p=p, q=q, q_gram=q_gram, q_basis=q_basis, normalization=nz, disturbance=disturbance)
    return model, vopts, proof


@dataclass
class _Recheck:
    """What re-checking one file's barriers needs, and what it found so far."""

    name: str
    scenario: Scenario
    model: RationalModel
    options: VerifyOptions
    rng: np.random.Generator
    samples: int
    stored: bool
    reasons: list[str]
    stage: list[str] = field(default_factory=lambda: ["barriers"])
    floats: dict[BarrierId, BarrierCheck] = field(default_factory=dict)
    exact: dict[BarrierId, ExactBarrierCheck] = field(default_factory=dict)

    def barrier(self, bid: BarrierId, barrier: Polynomial, entry: dict[str, Any], where: str) -> bool:
        """Float and exact checks of one barrier against its conditions rebuilt from the scenario; True if both pass."""
        name, nz = self.name, self.model.normalization
        self.stage[0] = where
        problem = barrier_problem(self.scenario, self.model, bid, self.options)
        if "derivative_multiplier" in entry:
            mult = _poly(entry["derivative_multiplier"], f"{where}.derivative_multiplier", name)
            problem = dataclasses.replace(problem, derivative_multiplier=mult)
        pts = sample_barrier_sets(self.scenario, nz, bid, self.samples, self.rng, problem)
        sos = _sos_from_file(entry.get("sos"), name, where, len(problem.derivative_variables))
        known = set(problem.conditions())
        for j, c in enumerate(sos):
            if (c.condition, c.piece) not in known:
                raise CertificateError(name, f"{where}.sos[{j}]",
                                       f"condition {c.condition!r} piece {c.piece} is not a condition of this problem")
        solution = BarrierSolution(status=SearchStatus.FOUND, problem=problem, barrier=barrier, sos=sos,
                                   solver="(file)", solver_status="(file)", seconds=0.0)
        chk = self.floats[bid] = check_barrier(solution, pts)
        grams = _exact_grams(entry["sos"], name, where) if self.stored else None
        ex = self.exact[bid] = exact_check_barrier(solution, barrier_sets(self.scenario, nz, bid, self.options),
                                                   exact_grams=grams)
        if not chk.ok:
            self.reasons.append(f"{bid.label}: " + "; ".join(chk.reasons))
        if not ex.ok:
            self.reasons.append(f"{bid.label}: exact check failed: " + "; ".join(ex.reasons))
        return chk.ok and ex.ok

    def obstacles(self, data: dict[str, Any], proof: dict[str, Any]) -> list[Polynomial | None]:
        """Every obstacle's barrier entry checked; the proved barriers (None where missing or failed)."""
        n = len(self.scenario.obstacles)
        proofs = {b.get("obstacle"): b for b in proof.get("barriers", []) if isinstance(b, dict)}
        barriers: list[Polynomial | None] = [None] * n
        for j, entry in enumerate(data["barriers"]):
            idx = entry.get("obstacle") if isinstance(entry, dict) else None
            if not isinstance(idx, int) or not 0 <= idx < n:
                raise CertificateError(self.name, f"barriers[{j}].obstacle", "not an obstacle index of the scenario")
            barrier = _poly(entry, f"barriers[{j}]", self.name)
            if idx not in proofs:
                self.reasons.append(f"obstacle {idx}: no proof data")
                continue
            if self.barrier(BarrierId.of_obstacle(idx), barrier, proofs[idx], f"proof.barriers[{idx}]"):
                barriers[idx] = barrier
        self.reasons += [f"obstacle {i}: no barrier in the file" for i in range(n)
                         if BarrierId.of_obstacle(i) not in self.floats]
        return barriers

    def guards(self, data: dict[str, Any], proof: dict[str, Any]) -> list[Polynomial | None]:
        """Every heading-guard entry checked; the proved guards (None where failed)."""
        out: list[Polynomial | None] = []
        guard_proofs = {g.get("guard"): g for g in proof.get("guards", []) if isinstance(g, dict)}
        file_guards = data.get("guards", [])
        if not isinstance(file_guards, list):
            raise CertificateError(self.name, "guards", "must be a list")
        for j, entry in enumerate(file_guards):
            face = entry.get("guard") if isinstance(entry, dict) else None
            if face not in FACES:
                raise CertificateError(self.name, f"guards[{j}].guard", "must be 'psi_max' or 'psi_min'")
            barrier = _poly(entry, f"guards[{j}]", self.name)
            if face not in guard_proofs:
                self.reasons.append(f"heading guard {face}: no proof data")
                out.append(None)
                continue
            ok = self.barrier(BarrierId.of_face(face), barrier, guard_proofs[face], f"proof.guards[{face}]")
            out.append(barrier if ok else None)
        if self.options.guards is not None:
            self.reasons += [f"heading guard {face}: no barrier in the file" for face in FACES
                             if BarrierId.of_face(face) not in self.floats]
        return out


# ----------------------------------------------------------------------------- what the checker re-derives

def check_certificate(
    path: str | Path, samples: int = 20000, seed: int = 0, band_seed: int | None = None
) -> FileCheck:
    """Re-run the independent checks of a certificate file from the file alone.

    The scenario in the file is validated again, the SOS conditions are rebuilt from it
    and the stored options, and every stored Gram matrix is checked against them: in
    floating point (:mod:`uavcert.check`, with sample checks) and exactly
    (:mod:`uavcert.exact`; the stored exact Gram matrices as they are, or, in a file
    without them, the float ones rounded and projected). What the proof assumes is
    re-derived too, never read (:mod:`uavcert.rederive`): for a robust file the exact
    kinematics and, statistically, the psi' band (on fresh samples drawn with ``band_seed``;
    None draws a fresh seed, recorded in the result); the file's status, its recorded
    true-loop collisions and its certified fraction (re-estimated on ``samples`` points)
    are checked against what they must be.

    Raises
    ------
    CertificateError
        The file is malformed or a value is out of bounds (one line naming the field).
    """
    name = Path(path).name
    stage = ["(file)"]
    try:
        with np.errstate(all="ignore"):
            return _check(path, name, samples, seed, band_seed, stage)
    except CertificateError:
        raise
    except (ArithmeticError, ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError,
            MemoryError) as exc:
        raise CertificateError(name, stage[0], f"cannot be checked ({type(exc).__name__}: {str(exc)[:200]})") from None


def _check(path: str | Path, name: str, samples: int, seed: int, band_seed: int | None, stage: list[str]) -> FileCheck:
    """The body of :func:`check_certificate`; ``stage[0]`` names the field being checked."""
    t0 = time.perf_counter()
    data = read_certificate(path)
    reasons: list[str] = []
    stage[0] = "scenario"
    scenario, nz = _file_scenario(data, name, reasons)
    stage[0] = "model"
    model, vopts, proof = _file_model(data, name, nz, reasons)
    reasons += summary_failures(data, name, vopts.robust, len(scenario.obstacles))
    stage[0] = "proof.q"
    rng = np.random.default_rng(seed)
    q_chk, q_rep = check_positive("q", model.q, model.q_gram, model.q_basis, rng.uniform(-1, 1, size=(samples, 3)))
    if not q_rep["ok"]:
        reasons.append(f"q > 0 not proved (lower bound {q_rep['lower_bound']:.3g})")
    stored = _has_exact(proof)
    q_exact_gram = _exact_gram(proof["q"].get("gram_exact"), name, "proof.q.gram_exact") if stored else None
    exact_q = exact_check_positive(model.q, model.q_gram, model.q_basis, exact_gram=q_exact_gram)
    if not exact_q.ok:
        reasons.append(f"q > 0 not proved exactly: {exact_q.reason}")
    derived: list[str] = []
    if band_seed is None:
        band_seed = int(np.random.SeedSequence().entropy % 2**63)  # type: ignore[operator]
    if vopts.robust:
        stage[0] = "model.p"
        fails, notes = rederive_kinematics(scenario, model, float(q_rep["lower_bound"]) if q_rep["ok"] else 0.0)
        reasons += fails
        derived += notes
        if len(model.disturbance) == 3 and scenario.obstacles:
            stage[0] = "model.disturbance"
            fails, note = band_test(scenario, model, data["model"], vopts.collar, band_seed)
            reasons += fails
            derived += [note] if note else []
    else:
        derived.append("paper method: the certificate is about the fitted model p/q, which is not compared with "
                       "the true loop (no kinematics or band to re-derive)")
    stage[0] = "barriers"
    run = _Recheck(name, scenario, model, vopts, rng, samples, stored, reasons, stage)
    every = run.obstacles(data, proof) + run.guards(data, proof)
    stage[0] = "checks.certified_fraction"
    if every and all(b is not None for b in every):
        init = scenario.initial_set.sample(rng, samples)
        if not np.all(certified_mask(every, nz, init)):
            reasons.append("some sampled initial states are outside the certified set")
        estimate = float(np.mean(certified_mask(every, nz, scenario.domain.sample(rng, samples))))
        fails, note = fraction_failure(data, name, estimate, samples)
        reasons += fails
        derived.append(note)
    return FileCheck(
        ok=not reasons,
        reasons=tuple(reasons),
        obstacles={int(b.index): c for b, c in run.floats.items() if not b.is_guard},
        stated_status=str(data["status"]),
        seconds=time.perf_counter() - t0,
        exact=run.exact,
        exact_q=exact_q,
        exact_seconds=exact_q.seconds + sum(e.seconds for e in run.exact.values()),
        exact_mode="stored" if stored else "projected",
        guards={str(b.face): c for b, c in run.floats.items() if b.is_guard},
        conditions=_conditions_text(vopts, model.disturbance),
        derived=tuple(derived),
        band_seed=band_seed if vopts.robust else None,
    )


def _conditions_text(opts: VerifyOptions, disturbance: tuple[float, ...]) -> str:
    """One line on the shape of the re-proved conditions, from ``proof.options``."""
    region = "outside each (grown) obstacle" if opts.barrier.region == "outside" else "on the whole domain box"
    parts = [f"barrier degree {opts.barrier.degree}", f"dB/dt condition {region}"]
    if opts.collar:
        parts.append(f"collar {opts.collar:g} m")
    if opts.robust and any(disturbance):
        parts.append("for every field within model.disturbance")
    if opts.guards is not None:
        where = ", their dB/dt condition outside the grown obstacles" if opts.guards.region == "outside" else ""
        parts.append(f"heading guards (slab {opts.guards.slab:g}{where})")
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
    if not isinstance(rows, list) or len(rows) > MAX_GRAM:
        raise CertificateError(name, where, f"must be the upper-triangle rows of at most {MAX_GRAM} x {MAX_GRAM}")
    if any(isinstance(r, list) and any(isinstance(v, str) and len(v) > MAX_RATIONAL for v in r) for r in rows):
        raise CertificateError(name, where, f"an exact rational longer than {MAX_RATIONAL} characters")
    try:
        return gram_from_json(rows)
    except ValueError as exc:
        raise CertificateError(name, where, str(exc)) from None


def _exact_grams(sos: list[dict[str, Any]], name: str, at: str) -> dict[str, list[list[Fraction]]]:
    """Stored exact Gram matrices by check name; absent (null) ones are left out, so they fail."""
    out: dict[str, list[list[Fraction]]] = {}
    for j, c in enumerate(sos):
        cert = SosCertificate(condition=c["condition"], piece=c["piece"], multipliers=(), multiplier_grams=(),
                              multiplier_bases=(), gram=np.zeros((0, 0)), basis=np.zeros((0, 3), dtype=np.int64))
        label = exact_label(cert)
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
