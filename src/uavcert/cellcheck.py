"""Re-check a ``uavcert.certificate/2`` region file from the file alone (``uavcert check``).

:func:`check_region_certificate` trusts no summary in the file. It validates the scenario,
rebuilds every slab's sets and conditions from the scenario and ``proof`` (frames,
models, bands, options: :func:`uavcert.tubes.slab_sets`, :func:`uavcert.tubes.slab_problem`;
never from stored sets) and re-proves every identity of every chain exactly with the
stored rational Gram matrices (:func:`uavcert.chainproof.prove_chain`). It checks the
chain's geometry (slab 0 holds its piece; slabs follow one another; every heading of a
tube keeps y' > 0; a last slab below the domain's top has its whole top face unsafe, in
:func:`uavcert.tubes.slab_sets`), that
every stored cell is a subset of a proved one (exact, :func:`uavcert.cellfile.box_slack`)
and that every proved slab has its cell. For the trusted method each slab's psi' band is
re-tested on fresh true-loop samples of its tube (a Binomial test, as
:func:`uavcert.rederive.band_test`). The X0 coverage is re-estimated with
:func:`uavcert.cellfile.certified_states` on fresh samples, and the status is checked:
``verified`` needs the proved pieces (boxes) to cover X0 exactly. No solver is imported.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import BrokenExecutor
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.cellfile import (
    OPTION_KEYS,
    box_slack,
    cell_id,
    certified_states,
    domain_box_region,
    exact_barrier_z,
    exact_tube_region,
    read_region_certificate,
    sos_label,
    z_bounds,
)
from uavcert.cells import METHODS, CellOptions, Mapper, first_overlap
from uavcert.chainproof import prove_chain
from uavcert.errors import CertificateError
from uavcert.polynomial import Normalization, Polynomial
from uavcert.problem import SosCertificate
from uavcert.rational import RationalPolynomial, gram_from_json, to_rational
from uavcert.recheck import MAX_GRAM, MAX_RATIONAL, _file_scenario, _poly, sos_entry
from uavcert.rederive import BAND_ALPHA, BAND_MAX_EPS, BAND_SAMPLES, binomial_threshold
from uavcert.scenario import Scenario
from uavcert.simulate import closed_loop_field
from uavcert.tubes import Frame, Slab, chain_faults, slab_problem, slab_sets, tube_samples

__all__ = ["RegionCheck", "check_region_certificate", "MAX_SLABS", "GRAM_AGREEMENT"]

MAX_SLABS = 200
"""Most slabs of one chain (and chains of one file)."""
GRAM_AGREEMENT = 1e-6
"""A float Gram matrix must agree with its stored exact one to this, relative to max(1, its largest entry)."""
BAND_CONFIDENCE = 0.95
"""Confidence of a slab's band claim: max error on ``band_samples`` held-out samples (as the global method)."""


@dataclass(frozen=True)
class RegionCheck:
    """Result of re-checking a region file: ``ok`` when every check passed; ``verified`` also needs that status."""

    ok: bool
    reasons: tuple[str, ...]
    stated_status: str
    seconds: float
    chains: int = 0
    slabs: int = 0
    cells: int = 0
    coverage: float = float("nan")
    exact_seconds: float = 0.0
    derived: tuple[str, ...] = ()
    seed: int = 0

    @property
    def verified(self) -> bool:
        """The file says verified and every check passed (the proved pieces cover X0)."""
        return self.ok and self.stated_status == "verified"

    def summary_lines(self) -> list[str]:
        """What was re-proved and re-derived, one line each."""
        return [f"{self.chains} chains, {self.slabs} slabs re-proved exactly ({self.exact_seconds:.2f} s of exact "
                f"proofs, summed over the chains); "
                f"{self.cells} cells checked against them", *self.derived]


def _num(v: Any, name: str, where: str, lo: float = -math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= lo):
        raise CertificateError(name, where, f"must be a finite number >= {lo:g}")
    return float(v)


def _int(v: Any, name: str, where: str, lo: int = 0) -> int:
    if type(v) is not int or v < lo:
        raise CertificateError(name, where, f"must be an integer >= {lo}")
    return v


def _options(proof: dict[str, Any], name: str) -> dict[str, Any]:
    po = proof.get("options")
    if not isinstance(po, dict) or any(k not in po for k in OPTION_KEYS):
        raise CertificateError(name, "proof.options", f"must give {', '.join(OPTION_KEYS)}")
    if po["method"] not in METHODS:
        raise CertificateError(name, "proof.options.method", f"must be one of {METHODS}")
    trig = po["trig_degrees"]
    if not (isinstance(trig, list) and len(trig) == 2):
        raise CertificateError(name, "proof.options.trig_degrees", "must be two integers")
    opts = {"method": po["method"], "degree": _int(po["degree"], name, "proof.options.degree", 1),
            "collar": _num(po["collar"], name, "proof.options.collar", 0.0),
            "trig_degrees": tuple(_int(t, name, "proof.options.trig_degrees", 0) for t in trig),
            "gram_margin": _num(po["gram_margin"], name, "proof.options.gram_margin", 0.0)}
    try:  # the bounds uavcert verify keeps to (a degree of 99 would build programs without end)
        CellOptions(**opts)
    except ValueError as exc:
        raise CertificateError(name, "proof.options", str(exc)) from None
    return opts


def _exact_gram(rows: Any, name: str, where: str) -> list[list[Fraction]] | None:
    if rows is None:
        return None
    if not isinstance(rows, list) or len(rows) > MAX_GRAM or any(
            isinstance(r, list) and any(isinstance(v, str) and len(v) > MAX_RATIONAL for v in r) for r in rows):
        raise CertificateError(name, where, f"must be upper-triangle rows (at most {MAX_GRAM}) of short rationals")
    try:
        return gram_from_json(rows)
    except ValueError as exc:
        raise CertificateError(name, where, str(exc)) from None


def _agree(g: np.ndarray, exact: list[list[Fraction]] | None) -> bool:
    if exact is None:
        return True
    e = np.array([[float(v) for v in row] for row in exact]).reshape(g.shape) if len(exact) == g.shape[0] else None
    scale = GRAM_AGREEMENT * max(1.0, float(np.abs(g).max(initial=0)))
    return e is not None and bool(np.max(np.abs(g - e), initial=0.0) <= scale)


def _conditions(conds: Any, name: str, at: str, k: int, n_deriv: int, grams: dict[tuple[int, str], Any],
                reasons: list[str]) -> tuple[SosCertificate, ...]:
    """One slab's SOS identities; their exact Gram matrices go to ``grams`` under ``(k, label)``."""
    if not isinstance(conds, list) or len(conds) > 4 * MAX_SLABS:
        raise CertificateError(name, at, "must be a list of SOS identities")
    out = []
    for j, c in enumerate(conds):
        w = f"{at}[{j}]"
        cert = sos_entry(c, name, w, n_deriv, ("initial", "unsafe", "derivative", "handover"))
        label = sos_label(cert.condition, cert.piece)
        ex = _exact_gram(c.get("gram_exact"), name, f"{w}.gram_exact")
        mex = c.get("multiplier_grams_exact") or []
        if not isinstance(mex, list) or len(mex) > len(cert.multipliers):
            raise CertificateError(name, f"{w}.multiplier_grams_exact", "must be a list, one per multiplier")
        pairs = [(label, ex, cert.gram)] + [
            (f"{label}.multiplier[{i}]", _exact_gram(r, name, f"{w}.multiplier_grams_exact[{i}]"),
             cert.multiplier_grams[i]) for i, r in enumerate(mex)]
        for key, g, fl in pairs:
            if g is not None:
                grams[(k, key)] = g
                if not _agree(fl, g):
                    reasons.append(f"{w}: {key}: the float Gram matrix differs from the exact one")
        out.append(cert)
    return tuple(out)


def _frame(d: Any, name: str, where: str) -> Frame:
    try:
        if not (isinstance(d, dict) and isinstance(d.get("A"), list) and isinstance(d.get("c"), list)):
            raise ValueError("must be {A, c}")
        for row in [*d["A"], d["c"]]:
            if not isinstance(row, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                    for v in row):
                raise ValueError("entries must be numbers")
        return Frame.from_dict(d)
    except (TypeError, ValueError, KeyError) as exc:
        raise CertificateError(name, where, f"not a frame ({exc})") from None


def _box(lower: Any, upper: Any, name: str, at: str) -> tuple[np.ndarray, np.ndarray]:
    """A box ``(lower, upper)`` of 3 finite numbers each, read from the file."""
    if not isinstance(lower, list) or not isinstance(upper, list) or len(lower) != 3 or len(upper) != 3:
        raise CertificateError(name, at, "lower and upper must be 3 numbers each")
    return (np.array([_num(v, name, f"{at}.lower") for v in lower]),
            np.array([_num(v, name, f"{at}.upper") for v in upper]))


MAX_PARTS = 64
"""Most boxes of one joined piece (``proof.chains[*].piece.parts``)."""


def _parts(parts: Any, box: tuple[np.ndarray, np.ndarray], name: str, at: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """A chain's piece as boxes: its ``parts`` ([lower, upper] each, bounded by ``lower``/``upper``), or its box."""
    if parts is None:
        return [box]
    if not isinstance(parts, list) or not 2 <= len(parts) <= MAX_PARTS:
        raise CertificateError(name, at, f"must be a list of 2 to {MAX_PARTS} boxes [lower, upper]")
    out = []
    for j, b in enumerate(parts):
        if not isinstance(b, list) or len(b) != 2:
            raise CertificateError(name, f"{at}[{j}]", "must be [lower, upper]")
        out.append(_box(b[0], b[1], name, f"{at}[{j}]"))
    lo, hi = np.min([b[0] for b in out], axis=0), np.max([b[1] for b in out], axis=0)
    if not (np.array_equal(lo, box[0]) and np.array_equal(hi, box[1])):
        raise CertificateError(name, at.removesuffix(".parts"), "lower and upper must be the bounding box of its parts")
    return out


def _geometry(scenario: Scenario, frames: list[Frame], boxes: list[tuple[np.ndarray, np.ndarray]],
              i: int) -> list[str]:
    """The chain's shape the certificate's meaning rests on (exact): :func:`uavcert.tubes.chain_faults`.

    A joined piece's boxes must not overlap (the status counts their volume once each).
    """
    out = [f"chain {i}: {f}" for f in chain_faults(scenario, tuple(frames), boxes[0], boxes[1:])]
    pair = first_overlap(boxes)
    if pair is not None:
        out.append(f"chain {i}: box {pair[0]} of the piece overlaps another of its boxes")
    a0, c0 = frames[0].exact()
    if c0[1] - a0[1][1] < to_rational(float(scenario.domain.y[0])):
        out.append(f"chain {i}: slab 0 starts below the domain")
    if any(o.position_uncertainty > 0 for o in scenario.obstacles):
        out.append("the scenario has uncertain obstacles, which region certificates do not support")
    return out


def _band(scenario: Scenario, slab: Slab, collar: float, rng: np.random.Generator, where: str) -> tuple[list[str], str]:
    """The trusted method's band claim of one slab, on fresh true-loop samples of its tube."""
    if slab.band_samples < 1:
        return [f"{where}: no held-out samples behind the band"], ""
    eps = math.log(1.0 / (1.0 - BAND_CONFIDENCE)) / slab.band_samples
    if eps > BAND_MAX_EPS:
        return [f"{where}: the band rests on {slab.band_samples} held-out samples, too few"], ""
    w, s = tube_samples(scenario, slab.frame, BAND_SAMPLES, rng, collar)
    if len(w) < BAND_SAMPLES // 2:
        return [f"{where}: the tube could not be sampled ({len(w)} states)"], ""
    err = np.abs(slab.model.evaluate(w) - closed_loop_field(scenario, s)[:, 2])
    exceed, k = int(np.sum(~(err <= slab.band))), binomial_threshold(len(w), eps, BAND_ALPHA)
    note = f"{where}: band +-{slab.band:.3g} rad/s: {exceed} of {len(w)} fresh states beyond it (at most {k} allowed)"
    return ([f"{where}: psi' band refuted ({exceed} of {len(w)} beyond it, at most {k} allowed)"] if exceed > k
            else []), note


def _cell_reasons(cell: dict[str, Any], frame: Frame, barrier: Polynomial, nz: Normalization, name: str,
                  where: str) -> list[str]:
    """The stored cell must be inside the proved one: the exact inequalities of the module docstring."""
    bounds = z_bounds(frame, nz)
    exact = exact_tube_region(frame, nz) + domain_box_region()
    region = [RationalPolynomial.from_polynomial(_poly(g, f"{where}.region[{j}]", name))
              for j, g in enumerate(cell["region"])]
    if len(region) != len(exact):
        return [f"{where}: {len(region)} region polynomials, expected {len(exact)} (6 tube faces and the x-y box)"]
    out = []
    centre = [(to_rational(float(frame.c[j])) - to_rational(float(nz.center[j])))
              / to_rational(float(nz.half_width[j])) for j in range(3)]
    for j, (g, e) in enumerate(zip(region, exact, strict=True)):
        if g.degree > 1:
            # only an affine g with g <= e on the bounding box and g >= 0 at the centre is inside the tube
            out.append(f"{where}.region[{j}]: degree {g.degree}; region polynomials must be affine")
            continue
        slack = box_slack(e - g, bounds)
        if not (slack > 0 if j < 6 else slack >= 0):
            out.append(f"{where}.region[{j}]: not below the proved set's polynomial on the tube "
                       f"(slack {float(slack):.3g})")
        elif j < 6 and g.evaluate(centre) < 0:
            out.append(f"{where}.region[{j}]: excludes the tube's centre")
    bars = cell["barriers"]
    if len(bars) != 1 or not isinstance(bars[0], dict) or bars[0].get("role") != "funnel":
        return [*out, f"{where}.barriers: must be the one funnel barrier of its slab"]
    stored = RationalPolynomial.from_polynomial(_poly(bars[0], f"{where}.barriers[0]", name))
    slack = box_slack(stored - exact_barrier_z(barrier, frame, nz), bounds)
    if slack < 0:
        out.append(f"{where}.barriers[0]: below the proved barrier on the tube (slack {float(slack):.3g})")
    return out


def _covers(boxes: list[tuple[np.ndarray, np.ndarray]], lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether the union of ``boxes`` covers the box [lo, hi] (exact: a grid of their faces)."""
    if not boxes:
        return False
    cuts = [sorted({lo[j], hi[j], *(min(max(b[j], lo[j]), hi[j]) for bx in boxes for b in bx)}) for j in range(3)]
    for cell in np.array(np.meshgrid(*[[(a + b) / 2 for a, b in zip(c[:-1], c[1:], strict=True)] for c in cuts],
                                     indexing="ij")).reshape(3, -1).T:
        if not any(np.all(cell >= bl) and np.all(cell <= bh) for bl, bh in boxes):
            return False
    return True


def check_region_certificate(path: str | Path, samples: int = 20000, seed: int = 0, mapper: Mapper | None = None,
                             progress: Callable[[str], None] | None = None) -> RegionCheck:
    """Re-check a region file from the file alone; see the module docstring.

    Each chain is re-proved by one call of ``mapper`` (default: the built-in ``map``, in this
    process); a process pool re-proves chains side by side with the same answer, since each
    chain's band re-test draws from its own seed (``[seed, 2, chain]``). ``progress`` gets a
    line per re-proved chain, in the file's order.

    Raises
    ------
    CertificateError
        The file is malformed (one line naming the file and the field).
    """
    name = Path(path).name
    try:
        with np.errstate(all="ignore"):
            return _check(path, name, samples, seed, mapper or map, progress or (lambda msg: None))
    except CertificateError:
        raise
    except (ArithmeticError, ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError,
            MemoryError) as exc:
        raise CertificateError(name, "proof", f"cannot be checked ({type(exc).__name__}: {str(exc)[:200]})") from None
    except BrokenExecutor:
        raise CertificateError(name, "proof", "cannot be checked: a worker process died (out of memory?); try "
                               "--workers 1") from None


def _chain_job(job: tuple) -> tuple[list[str], list[str], set[str], list | None, int, float]:
    """:func:`_chain` of one ``(chain, index, scenario, normalization, options, cells, seed, name)``."""
    ch, ci, scenario, nz, opts, cells, seed, name = job
    with np.errstate(all="ignore"):
        return _chain(ch, ci, scenario, nz, opts, cells, np.random.default_rng([seed, 2, ci]), name)


def _chain_cells(ch: Any, cells: dict[str, Any]) -> dict[str, Any]:
    """The cells whose ids name the chain's piece (all a chain can back; a worker gets only these)."""
    index = ch.get("index") if isinstance(ch, dict) else None
    if isinstance(index, bool) or not isinstance(index, int):
        return {}
    prefix = cell_id(index, 0).removesuffix("0")
    return {cid: c for cid, c in cells.items() if cid.startswith(prefix)}


def _chain(ch: Any, ci: int, scenario: Scenario, nz: Normalization, opts: dict[str, Any], cells: dict[str, Any],
           rng: np.random.Generator, name: str) -> tuple[list[str], list[str], set[str], list | None, int, float]:
    """Re-prove one stored chain: (reasons, notes, cell ids it backs, its piece's boxes if proved, slabs, seconds)."""
    at = f"proof.chains[{ci}]"
    if not isinstance(ch, dict) or not isinstance(ch.get("slabs"), list) or not 1 <= len(ch["slabs"]) <= MAX_SLABS:
        raise CertificateError(name, at, "must be an object with 1 to 200 slabs")
    index = _int(ch.get("index"), name, f"{at}.index")
    pd = ch.get("piece")
    if not isinstance(pd, dict):
        raise CertificateError(name, f"{at}.piece", "must be an object")
    box = _box(pd.get("lower"), pd.get("upper"), name, f"{at}.piece")
    boxes = _parts(pd.get("parts"), box, name, f"{at}.piece.parts")
    slabs, barriers = [], []
    for k, sd in enumerate(ch["slabs"]):
        w = f"{at}.slabs[{k}]"
        if not isinstance(sd, dict):
            raise CertificateError(name, w, "must be an object")
        slabs.append(Slab(_frame(sd.get("frame"), name, f"{w}.frame"), _poly(sd.get("model"), f"{w}.model", name),
                          _num(sd.get("band"), name, f"{w}.band", 0.0),
                          _int(sd.get("band_samples"), name, f"{w}.band_samples")))
        barriers.append(_poly(sd.get("barrier"), f"{w}.barrier", name))
    frames = tuple(s.frame for s in slabs)
    reasons = _geometry(scenario, list(frames), boxes, ci)
    derived: list[str] = []
    sets = [slab_sets(scenario, frames, k, boxes[0], opts["collar"], boxes[1:]) for k in range(len(frames))]
    problems = [slab_problem(scenario, slabs[k], sets[k], opts["degree"], opts["trig_degrees"],  # type: ignore[arg-type]
                             opts["gram_margin"]) for k in range(len(frames))]
    grams: dict[tuple[int, str], Any] = {}
    certs = tuple(_conditions(sd.get("conditions"), name, f"{at}.slabs[{k}].conditions", k,
                              len(problems[k].derivative_variables), grams, reasons)
                  for k, sd in enumerate(ch["slabs"]))
    pr = prove_chain(problems, sets, tuple(barriers), certs, exact_grams=grams)
    ok = pr.ok and not reasons
    reasons += [f"chain {ci}: {r}" for r in pr.reasons]
    if opts["method"] == "trusted":
        for k, slab in enumerate(slabs):
            fails, note = _band(scenario, slab, opts["collar"], rng, f"chain {ci} slab {k}")
            reasons += fails
            derived += [note] if note else []
            ok = ok and not fails
    backed: set[str] = set()
    for k in range(len(slabs)):
        cid = cell_id(index, k)
        if cid not in cells:
            reasons.append(f"certified_set: no cell {cid} for a proved slab")
            continue
        j, cell = cells[cid]
        cr = _cell_reasons(cell, frames[k], barriers[k], nz, name, f"certified_set.cells[{j}]")
        reasons += cr
        if ok and not cr:
            backed.add(cid)
    return reasons, derived, backed, (boxes if ok else None), len(slabs), pr.seconds


def _coverage_and_status(data: dict[str, Any], scenario: Scenario, proved_boxes: list, opts: dict[str, Any],
                         samples: int, seed: int, rng: np.random.Generator, name: str) -> tuple[list[str], str, float]:
    """The stated coverage against a fresh estimate, and the status against the proved pieces."""
    reasons: list[str] = []
    checks = data["checks"]
    cov = checks.get("initial_set_coverage")
    if not isinstance(cov, dict) or not isinstance(cov.get("interval"), list) or len(cov["interval"]) != 2:
        raise CertificateError(name, "checks.initial_set_coverage", "must be {value, interval: [lo, hi], samples}")
    value = _num(cov.get("value"), name, "checks.initial_set_coverage.value", 0.0)
    lo, hi = (_num(v, name, "checks.initial_set_coverage.interval", 0.0) for v in cov["interval"])
    n_file = _int(cov.get("samples"), name, "checks.initial_set_coverage.samples", 1)
    if not (lo <= value <= hi <= 1):
        reasons.append("checks.initial_set_coverage: the value is not inside its interval in [0, 1]")
    x0 = scenario.initial_set.sample(rng, samples)
    inside = certified_states(data, x0)
    est = float(np.mean(inside))
    sd = math.sqrt(max(est * (1 - est), 1e-4))
    tol = 0.005 + 5 * sd * (1 / math.sqrt(samples) + 1 / math.sqrt(n_file))
    note = (f"X0 coverage re-estimated: {est:.4f} ({samples} fresh samples, seed {seed}); the file states "
            f"{value:.4f} (allowed +-{tol:.3f})")
    if abs(value - est) > tol:
        reasons.append(f"checks.initial_set_coverage.value = {value:.4g} is not the file's: re-estimated {est:.4f} "
                       f"(allowed +-{tol:.3f})")
    status = data["status"]
    covered = _covers(proved_boxes, scenario.initial_set.lower, scenario.initial_set.upper)
    if status == "verified":
        if not covered:
            reasons.append("status verified, but the proved pieces do not cover X0")
        elif not np.all(inside):
            reasons.append(f"status verified, but {int(np.sum(~inside))} sampled X0 states are outside every cell")
    elif status == "partial":
        if not proved_boxes or est <= 0:
            reasons.append("status partial, but no part of X0 is certified")
    else:
        reasons.append("status failed: the file certifies nothing")
    loop = checks.get("true_loop")
    bad = loop.get("collisions") if isinstance(loop, dict) else None
    if opts["method"] == "trusted" and (not isinstance(bad, int) or bad != 0):
        reasons.append(f"checks.true_loop.collisions = {bad!r}: the trusted method needs 0 colliding true-loop runs")
    return reasons, note, est


def _check(path: str | Path, name: str, samples: int, seed: int, mapper: Mapper,
           say: Callable[[str], None]) -> RegionCheck:
    t0 = time.perf_counter()
    data = read_region_certificate(path)
    reasons: list[str] = []
    derived: list[str] = []
    scenario, nz = _file_scenario(data, name, reasons)
    proof = data["proof"]
    opts = _options(proof, name)
    rng = np.random.default_rng([seed, 2])
    chains = proof.get("chains")
    if not isinstance(chains, list) or len(chains) > MAX_SLABS:
        raise CertificateError(name, "proof.chains", "must be a list")
    cells = {c["id"]: (j, c) for j, c in enumerate(data["certified_set"]["cells"])}
    if len(cells) != len(data["certified_set"]["cells"]):
        reasons.append("certified_set: two cells share an id")
    backed: set[str] = set()
    proved_boxes = []
    n_slabs, exact_s = 0, 0.0
    jobs = [(ch, ci, scenario, nz, opts, _chain_cells(ch, cells), seed, name) for ci, ch in enumerate(chains)]
    for ci, (why, notes, ids, box, n, sec) in enumerate(mapper(_chain_job, jobs)):
        say(f"chain {ci + 1}/{len(chains)}: {n} slabs, {'proved' if box is not None else 'not proved'} "
            f"({sec:.1f} s exact)")
        reasons += why
        derived += notes
        backed |= ids
        n_slabs += n
        exact_s += sec
        if box is not None:
            proved_boxes += box
    reasons += [f"certified_set: cell {cid} is not a slab of a proved chain" for cid in cells if cid not in backed]
    derived.append(f"{len(chains)} chains re-proved from the scenario ({n_slabs} slabs, exact, stored Gram matrices)")
    why, note, est = _coverage_and_status(data, scenario, proved_boxes, opts, samples, seed, rng, name)
    reasons += why
    derived.append(note)
    return RegionCheck(not reasons, tuple(reasons), str(data["status"]), time.perf_counter() - t0, len(chains),
                       n_slabs, len(cells), est, exact_s, tuple(derived), seed)
