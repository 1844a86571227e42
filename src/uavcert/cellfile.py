"""The ``uavcert.certificate/2`` file of a region answer: write, read, and decide membership.

:func:`write_region_certificate` writes a :class:`~uavcert.cells.RegionVerification` as
FORMATS section 3.1 lays out: one *cell* per slab of every certified chain, each a list of
region polynomials ``g(z) >= 0`` (the tube ``|w_j| <= 1`` as six linear inequalities and
the domain's x-y box) and one barrier ``B(z) <= 0`` (the slab's B_k), all in the
normalised ``z = (s - center) / half_width``. Under ``proof`` the file keeps what the
checker (:mod:`uavcert.cellcheck`) needs to re-prove every chain from the scenario: the
pieces, the options, every frame, model, band, barrier (in w, the solver's floats) and
SOS identity with its exact Gram matrices.

Rounding (soundness): B_k and the tube are exact polynomials of z with rational
coefficients; the file holds binary64 numbers. Every stored tube polynomial is shifted
*down* and every stored barrier *up* by a bound on its rounding error over the tube's z
bounding box (:func:`z_bounds`), so the stored cell is a subset of the proved one; the
checker proves both inequalities exactly (:func:`box_slack`). docs/format-additions.md,
"Format /2: region certificates", lists every key. No solver is imported here.
"""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.cells import ChainResult, Piece, RegionVerification
from uavcert.certificate import _finite, _sos_dict, read_json_bounded
from uavcert.errors import CertificateError
from uavcert.polynomial import Normalization, Polynomial
from uavcert.rational import RationalPolynomial, gram_to_json, to_rational
from uavcert.scenario import Scenario
from uavcert.tubes import Frame, slab_field, substitute

__all__ = ["FORMAT", "STATUSES", "OPTION_KEYS", "leading_format", "region_certificate_dict", "write_region_certificate",
           "read_region_certificate", "certified_states", "cell_id", "w_of_z", "z_bounds", "box_slack",
           "exact_tube_region", "exact_barrier_z", "stored_below", "stored_above", "sos_label"]

FORMAT = "uavcert.certificate/2"
STATUSES = ("verified", "partial", "failed")
OPTION_KEYS = ("method", "slab_length", "degree", "model_degree", "margin", "collar", "trig_degrees", "gram_margin")
"""``proof.options``: the settings that define the conditions (those of :class:`~uavcert.cells.CellOptions`)."""

RP = RationalPolynomial


def cell_id(piece: int, slab: int) -> str:
    """The id of slab ``slab`` of the chain of piece ``piece``."""
    return f"piece{piece}-slab{slab}"


def sos_label(condition: str, piece: int) -> str:
    """The key of an identity in :attr:`~uavcert.cells.ChainResult.exact_grams` (``initial[0]``, ``handover``)."""
    return condition if condition in ("derivative", "handover") else f"{condition}[{piece}]"


def normalization_of(scenario: Scenario) -> Normalization:
    """The domain box's normalisation (as in format /1)."""
    return Normalization(center=scenario.domain.center, half_width=scenario.domain.half_width)


# ----------------------------------------------------------------------------- exact z forms

def w_of_z(frame: Frame, nz: Normalization) -> list[RP]:
    """The frame's w as exact affine polynomials of z: ``w = A^-1 (center + half_width * z - c)``."""
    inv = frame.exact_inverse()
    c = frame.exact()[1]
    s = [RP.variable(i, 3) * to_rational(float(nz.half_width[i])) + (to_rational(float(nz.center[i])) - c[i])
         for i in range(3)]
    return [sum((s[i] * inv[j][i] for i in range(3) if inv[j][i]), RP.zero(3)) for j in range(3)]


def z_bounds(frame: Frame, nz: Normalization) -> list[Fraction]:
    """``Z_j = max |z_j|`` over the tube's bounding box, exactly."""
    a, c = frame.exact()
    out = []
    for j in range(3):
        r = sum((abs(a[j][i]) for i in range(3)), Fraction(0))
        h, m = to_rational(float(nz.half_width[j])), to_rational(float(nz.center[j]))
        out.append(max(abs((c[j] - r - m) / h), abs((c[j] + r - m) / h)))
    return out


def box_slack(d: RP, bounds: list[Fraction]) -> Fraction:
    """A lower bound of ``d`` on the box ``|z_j| <= bounds[j]``: its constant minus ``sum |c_e| prod Z^e``."""
    out = Fraction(0)
    for e, coef in d.terms.items():
        if not any(e):
            out += coef
        else:
            size = Fraction(1)
            for zj, ej in zip(bounds, e, strict=True):
                size *= zj**ej
            out -= abs(coef) * size
    return out


def exact_tube_region(frame: Frame, nz: Normalization) -> list[RP]:
    """The tube as ``[1 - w_0, 1 + w_0, 1 - w_1, 1 + w_1, 1 - w_2, 1 + w_2]`` in z, exactly."""
    one = RP.constant(1, 3)
    return [p for wj in w_of_z(frame, nz) for p in (one - wj, one + wj)]


def domain_box_region() -> list[RP]:
    """The domain's x-y box in z: ``1 - z_x, 1 + z_x, 1 - z_y, 1 + z_y`` (exact in binary64)."""
    one = RP.constant(1, 3)
    return [one - RP.variable(0, 3), one + RP.variable(0, 3), one - RP.variable(1, 3), one + RP.variable(1, 3)]


def exact_barrier_z(barrier: Polynomial, frame: Frame, nz: Normalization) -> RP:
    """``B(w(z))`` exactly (B's binary64 coefficients taken exactly)."""
    return substitute(barrier, w_of_z(frame, nz))


def _nearest(p: RP) -> dict[tuple[int, ...], float]:
    return {e: float(c) for e, c in sorted(p.terms.items())}


def _to_poly(terms: dict[tuple[int, ...], float]) -> Polynomial:
    keys = [e for e in sorted(terms) if terms[e] != 0.0] or [(0, 0, 0)]
    return Polynomial(np.array(keys, dtype=np.int64).reshape(-1, 3), np.array([terms.get(e, 0.0) for e in keys]))


def _shift_constant(terms: dict[tuple[int, ...], float], amount: Fraction, up: bool) -> None:
    """Move the constant term by at least ``amount`` (rational, >= 0) up or down, strictly."""
    key = (0, 0, 0)
    old = to_rational(terms.get(key, 0.0))
    target = old + amount if up else old - amount
    v = float(target)
    if up and to_rational(v) <= target:
        v = math.nextafter(v, math.inf)
    if not up and to_rational(v) >= target:
        v = math.nextafter(v, -math.inf)
    terms[key] = v


def stored_below(exact: RP, bounds: list[Fraction]) -> Polynomial:
    """Binary64 ``g`` with ``exact - g > 0`` on the box ``|z| <= bounds`` (proved by :func:`box_slack`)."""
    terms = _nearest(exact)
    slack = box_slack(exact - RP.from_polynomial(_to_poly(terms)), bounds)
    if slack <= 0:
        _shift_constant(terms, -slack, up=False)
    return _to_poly(terms)


def stored_above(exact: RP, bounds: list[Fraction]) -> Polynomial:
    """Binary64 ``B`` with ``B - exact >= 0`` on the box ``|z| <= bounds``."""
    terms = _nearest(exact)
    slack = box_slack(RP.from_polynomial(_to_poly(terms)) - exact, bounds)
    if slack < 0:
        _shift_constant(terms, -slack, up=True)
    return _to_poly(terms)


# ----------------------------------------------------------------------------- writing

def _cell_model(scenario: Scenario, chain: ChainResult, k: int, trig_degrees: tuple[int, int],
                nz: Normalization) -> dict[str, Any]:
    """The slab's field as the SOS program used it, in z (informational: the proof lives in w)."""
    slab = chain.slabs[k]
    rates, dist = slab_field(scenario, slab, trig_degrees)
    a = slab.frame.exact()[0]
    wz = w_of_z(slab.frame, nz)
    rates_z = [substitute(r, wz) for r in rates]
    p = []
    for j in range(3):
        sj = sum((rates_z[i] * a[j][i] for i in range(3) if a[j][i]), RP.zero(3))
        p.append(_to_poly(_nearest(sj * (1 / to_rational(float(nz.half_width[j]))))).to_dict())
    return {"p": p, "q": {"monomials": [[0, 0, 0]], "coefficients": [1.0]},
            "w_disturbance": [float(d) for d in dist],
            "note": "dz/dt = p(z)/q(z) as used in this cell's SOS program, rounded to binary64: x', y' the Chebyshev "
                    "interpolants of -v sin(psi), v cos(psi) over the tube's heading range, psi' the slab's fitted "
                    "model; the proof (in the slab's w, under proof.chains) adds the interpolation errors, the band "
                    "and a rounding bound as disturbances of the w rates (w_disturbance)"}


def _cell(scenario: Scenario, chain: ChainResult, i: int, k: int, trig: tuple[int, int],
          nz: Normalization) -> dict[str, Any]:
    frame = chain.slabs[k].frame
    bounds = z_bounds(frame, nz)
    region = [stored_below(g, bounds).to_dict() for g in exact_tube_region(frame, nz)]
    region += [RP.to_polynomial(g).to_dict() for g in domain_box_region()]
    barrier = stored_above(exact_barrier_z(chain.barriers[k], frame, nz), bounds)
    return {"id": cell_id(i, k), "region": region,
            "barriers": [{"obstacle": None, "role": "funnel", **barrier.to_dict()}],
            "model": _cell_model(scenario, chain, k, trig, nz)}


def _grams_json(chain: ChainResult, k: int, label: str) -> list | None:
    g = chain.exact_grams.get((k, label))
    return None if g is None else gram_to_json(g)


def _slab_proof(chain: ChainResult, k: int) -> dict[str, Any]:
    slab = chain.slabs[k]
    conds = []
    for c in chain.certificates[k]:
        label = sos_label(c.condition, c.piece)
        d = _sos_dict(c)
        d["gram_exact"] = _grams_json(chain, k, label)
        d["multiplier_grams_exact"] = [_grams_json(chain, k, f"{label}.multiplier[{j}]")
                                       for j in range(len(c.multipliers))]
        conds.append(d)
    return {"frame": slab.frame.to_dict(), "model": slab.model.to_dict(), "band": float(slab.band),
            "band_samples": int(slab.band_samples), "barrier": chain.barriers[k].to_dict(), "conditions": conds}


def _piece_dict(p: Piece) -> dict[str, Any]:
    """A chain's piece in the file: its box and class; a joined piece adds its boxes as ``parts`` ([lower, upper])."""
    d: dict[str, Any] = {"lower": list(p.lower), "upper": list(p.upper), "side": p.side}
    if p.parts:
        d["parts"] = [[list(lo), list(hi)] for lo, hi in p.parts]
    return d


def region_certificate_dict(r: RegionVerification) -> dict[str, Any]:
    """The ``uavcert.certificate/2`` file of a region answer, as a JSON-ready dict."""
    sc, o = r.scenario, r.options
    nz = normalization_of(sc)
    trig = (int(o.trig_degrees[0]), int(o.trig_degrees[1]))
    cells, chains = [], []
    for i, ch in enumerate(r.chains):
        if not ch.certified:
            continue
        cells += [_cell(sc, ch, i, k, trig, nz) for k in range(len(ch.slabs))]
        chains.append({"index": i, "piece": _piece_dict(ch.piece),
                       "slabs": [_slab_proof(ch, k) for k in range(len(ch.slabs))]})
    lo, hi = r.coverage_interval
    checks = {
        "initial_set_coverage": {"value": r.coverage, "interval": [lo, hi], "samples": r.coverage_samples},
        "covered_volume": r.covered_volume,
        "empirical_safe_fraction": r.safe_fraction,
        "domain_fraction": r.domain_fraction,
        "true_loop": {"runs": r.true_loop_runs, "collisions": r.true_loop_collisions},
        "chains": [{"index": i, "piece": _piece_dict(ch.piece),
                    "slabs": len(ch.slabs), "certified": ch.certified, "why": ch.why(), "seconds": ch.seconds,
                    "solve_seconds": ch.solve_seconds, "proof_seconds": ch.proof_seconds, "tubes": ch.tubes,
                    "earlier": list(ch.earlier)}
                   for i, ch in enumerate(r.chains)],
        "left_out": [list(d) for d in r.dropped],
        "reasons": list(r.reasons),
        "seconds": r.seconds,
    }
    return {
        "format": FORMAT,
        "scenario": sc.to_dict(),
        "variables": ["x", "y", "psi"],
        "normalization": nz.to_dict(),
        "status": r.status,
        "checks": checks,
        "solver": {"name": next((c.solver for c in r.chains if c.solver), "clarabel"),
                   "seconds": float(sum(c.solve_seconds for c in r.chains))},
        "barriers": [],
        "model": {"note": "the models are per cell (certified_set.cells[*].model); the proof's, in each slab's w, "
                          "under proof.chains[*].slabs[*].model"},
        "certified_set": {"cells": cells},
        "proof": {
            "method": "chain",
            "options": {k: (list(getattr(o, k)) if isinstance(getattr(o, k), tuple) else getattr(o, k))
                        for k in OPTION_KEYS + ("tubes",)},
            "chains": chains,
            "rounding": "each cell's tube polynomials are the exact ones rounded to binary64 and shifted down, its "
                        "barrier shifted up, by a bound on the rounding error over the tube's z bounding box: the "
                        "stored cell is a subset of the proved one",
            "exact": "gram_exact / multiplier_grams_exact: the exact rational Gram matrices of every identity, "
                     "upper-triangle rows; numbers are exact binary64 values, strings 'p/q' other rationals",
        },
    }


def write_region_certificate(r: RegionVerification, path: str | Path) -> Path:
    """Write the region answer's ``uavcert.certificate/2`` file (parent folders are created)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    # compact: a chain of 19 slabs is about 10 MB (20 MB indented), mostly exact Gram matrices
    text = json.dumps(_finite(region_certificate_dict(r)), separators=(",", ":"), allow_nan=False)
    out.write_text(text, encoding="utf-8")
    return out


# ----------------------------------------------------------------------------- reading

_LEADING_FORMAT = re.compile(rb'\A\s*\{\s*"format"\s*:\s*"([A-Za-z0-9._/-]{1,64})"')


def leading_format(path: str | Path) -> str | None:
    """The ``format`` of a JSON file whose first key it is (as uavcert writes them), from its first bytes; else None.

    Lets ``uavcert check`` pick the checker without parsing a large file twice; None (also
    for a file that cannot be opened) means: read the whole file to find out. The checker
    then reads the file itself and refuses a format other than its own (so a file that
    names two formats, the first key and a later duplicate, fails with a one-line error).
    """
    try:
        with open(path, "rb") as f:
            m = _LEADING_FORMAT.match(f.read(256))
    except OSError:
        return None
    return m.group(1).decode() if m else None


def read_region_certificate(path: str | Path) -> dict[str, Any]:
    """Read a ``uavcert.certificate/2`` file; one-line CertificateError (file, field) if it is not one."""
    name = Path(path).name
    data = read_json_bounded(path, REGION_MAX_FILE_BYTES)
    if data.get("format") != FORMAT:
        raise CertificateError(name, "format", f"expected {FORMAT!r}, got {data.get('format')!r}")
    for key, kind in (("scenario", dict), ("normalization", dict), ("variables", list), ("status", str),
                      ("certified_set", dict), ("proof", dict), ("checks", dict)):
        if key not in data:
            raise CertificateError(name, key, "missing")
        if not isinstance(data[key], kind):
            raise CertificateError(name, key, f"must be a JSON {kind.__name__}")
    if data["status"] not in STATUSES:
        raise CertificateError(name, "status", f"must be one of {', '.join(STATUSES)}; got {data['status']!r}")
    if data["variables"] != ["x", "y", "psi"]:
        raise CertificateError(name, "variables", "only ['x', 'y', 'psi'] is supported")
    cells = data["certified_set"].get("cells")
    if not isinstance(cells, list):
        raise CertificateError(name, "certified_set.cells", "must be a list")
    for i, c in enumerate(cells):
        if not isinstance(c, dict) or not isinstance(c.get("id"), str):
            raise CertificateError(name, f"certified_set.cells[{i}]", "must be an object with a string id")
        for key in ("region", "barriers"):
            if not isinstance(c.get(key), list):
                raise CertificateError(name, f"certified_set.cells[{i}].{key}", "must be a list")
            for j, p in enumerate(c[key]):
                _check_poly(p, name, f"certified_set.cells[{i}].{key}[{j}]")
    for key in ("center", "half_width"):
        v = data["normalization"].get(key)
        if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                            for x in v)):
            raise CertificateError(name, f"normalization.{key}", "must be 3 numbers")
    if not all(h > 0 for h in data["normalization"]["half_width"]):
        raise CertificateError(name, "normalization.half_width", "must be > 0")
    return data


MAX_TERMS = 20_000

REGION_MAX_FILE_BYTES = 256 * 2**20
"""Largest /2 file read (a region of 6 chains of 19 slabs is about 60 MB)."""
MAX_DEGREE = 24


def _check_poly(p: Any, name: str, where: str) -> None:
    if not isinstance(p, dict):
        raise CertificateError(name, where, "not a polynomial (an object with monomials and coefficients)")
    mons, coefs = p.get("monomials"), p.get("coefficients")
    if not (isinstance(mons, list) and isinstance(coefs, list) and len(mons) == len(coefs) <= MAX_TERMS):
        raise CertificateError(name, where, f"monomials and coefficients: lists of one length (<= {MAX_TERMS})")
    if not all(isinstance(m, list) and len(m) == 3 and all(type(e) is int and 0 <= e <= MAX_DEGREE for e in m)
               and sum(m) <= MAX_DEGREE for m in mons):
        raise CertificateError(name, where + ".monomials", f"each must be 3 integer exponents, degree <= {MAX_DEGREE}")
    if not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in coefs):
        raise CertificateError(name, where + ".coefficients", "must be numbers")


def _evaluate(p: dict[str, Any], z: NDArray[np.float64]) -> NDArray[np.float64]:
    mons = np.asarray(p["monomials"], dtype=np.int64).reshape(-1, 3)
    coef = np.asarray(p["coefficients"], dtype=float)
    if not len(coef):
        return np.zeros(len(z))
    return np.prod(z[:, None, :] ** mons[None, :, :], axis=2) @ coef


def certified_states(data: dict[str, Any], states: Any) -> NDArray[np.bool_]:
    """Which states ``(n, 3)`` [m, m, rad] the file certifies (FORMATS 3.1; numpy only).

    A state is certified when some cell has ``g(z) >= 0`` for every region polynomial and
    ``B(z) <= 0`` for every barrier. A ``/1`` file is one cell: the domain box and its
    barriers (and heading guards, where it has them).
    """
    s = np.asarray(states, dtype=float).reshape(-1, 3)
    nz = data["normalization"]
    z = (s - np.asarray(nz["center"], dtype=float)) / np.asarray(nz["half_width"], dtype=float)
    if data.get("format") == "uavcert.certificate/1":
        box = [{"monomials": [[0, 0, 0], list(e)], "coefficients": [1.0, sign]}
               for e in np.eye(3, dtype=int).tolist() for sign in (-1.0, 1.0)]
        cells = [{"region": box, "barriers": list(data.get("barriers", [])) + list(data.get("guards", []))}]
    else:
        cells = data["certified_set"]["cells"]
    out = np.zeros(len(s), dtype=bool)
    with np.errstate(all="ignore"):
        for cell in cells:
            inside = ~out
            for g in cell["region"]:
                if not inside.any():
                    break
                inside[inside] = _evaluate(g, z[inside]) >= 0
            for b in cell["barriers"]:
                if not inside.any():
                    break
                inside[inside] = _evaluate(b, z[inside]) <= 0
            out |= inside
    return out
