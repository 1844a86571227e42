"""The ``uavcert.certificate/1`` JSON file: write and read.

The file holds the scenario, the normalisation, the barriers and the model (the
certificate format of docs/format-additions.md), plus, under ``proof``, what an
independent re-check needs: the options that define the SOS conditions (margins,
degrees; the flat names of :data:`uavcert.options.FLAT_KEYS`) and every Gram matrix with
its monomial basis and every multiplier. :func:`uavcert.recheck.check_certificate`
rebuilds the conditions from the scenario in the file (not from stored sets).

Next to each float Gram matrix the file stores the exact proof of :mod:`uavcert.exact`
(``gram_exact``, ``multiplier_grams_exact``, and ``proof.q.gram_exact``): the rounded and
exactly projected rational Gram matrix, as upper-triangle rows, each entry a JSON number
where it is a binary64 value and a string ``"p/q"`` otherwise.

With heading guards the file also holds the two guard barriers (top-level ``guards``,
``{"guard": "psi_max" | "psi_min", "monomials", "coefficients"}``) and their proofs
(``proof.guards``); the certified set is then ``{max over barriers and guards <= 0}``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.check import ROUNDING_ALLOWANCE
from uavcert.errors import CertificateError
from uavcert.exact import METHOD, ExactBarrierCheck, ExactCheck, exact_check_barrier, exact_check_positive
from uavcert.options import VerifyOptions
from uavcert.problem import SosCertificate
from uavcert.programs import barrier_sets
from uavcert.rational import ARITHMETIC, DENOMINATOR_BITS, gram_to_json
from uavcert.results import BarrierId, ObstacleResult, Verification

__all__ = ["FORMAT", "PROOF_OPTIONS", "SET_OPTIONS", "STATUSES", "certificate_dict", "exact_label",
           "read_certificate", "read_json_bounded", "validate_tree", "write_certificate"]

FORMAT = "uavcert.certificate/1"

PROOF_OPTIONS = ("barrier_degree", "multiplier_degree", "unsafe_margin", "initial_margin", "gram_margin")
# Options that shape the conditions as well; files written before they existed lack them
# and mean these defaults.
SET_OPTIONS: dict[str, Any] = {
    "derivative_region": "box", "collar": 0.0, "robust": False, "guard_heading": False, "heading_slab": 0.05,
    "volume_objective": False, "guard_region": "box",
}


def _matrix(a: np.ndarray) -> list[list[float]]:
    return np.asarray(a, dtype=float).tolist()


def exact_label(c: SosCertificate) -> str:
    """The name of an SOS identity's exact check: its condition, ``derivative[piece]`` for a derivative piece."""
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
        label = exact_label(c)
        out["gram_exact"] = _exact_json(exact.get(label))
        out["multiplier_grams_exact"] = [
            _exact_json(exact.get(f"{label}.multiplier[{k}]")) for k in range(len(c.multipliers))
        ]
    return out


def _proof_sos(solution: Any, opts: VerifyOptions) -> tuple[SosCertificate, ...]:
    """The SOS identities the file's proof needs.

    The alternation's B-steps also bound B below (``"lower"``, the surrogate's side
    condition); that is no part of the safety claim and is written only where
    ``proof.options.volume_objective`` asks for it.
    """
    keep_lower = opts.barrier.volume_objective
    return tuple(c for c in solution.sos if c.condition != "lower" or keep_lower)


def _multiplier_entry(solution: Any) -> dict[str, Any]:
    """``{"derivative_multiplier": L}`` where the barrier was proved with ``dB/dt <= L B`` (else empty)."""
    mult = solution.problem.derivative_multiplier
    return {} if mult is None else {"derivative_multiplier": mult.to_dict()}


def _proof_options(opts: VerifyOptions) -> dict[str, Any]:
    """``proof.options``: the settings that shape the SOS conditions, under their flat names."""
    flat = opts.flat()
    return {k: flat[k] for k in (*PROOF_OPTIONS, *SET_OPTIONS)}


def _exact_results(v: Verification) -> tuple[dict[BarrierId, ExactBarrierCheck], ExactCheck]:
    """The exact checks of a verification: ``v.exact`` and ``v.exact_q`` where given, else run here."""
    nz = v.model.normalization
    checks = dict(v.exact)
    q_chk = v.exact_q if v.exact_q is not None else exact_check_positive(v.model.q, v.model.q_gram, v.model.q_basis)
    for r in v.obstacles + v.guards:
        if r.id not in checks and r.solution.barrier is not None:
            checks[r.id] = exact_check_barrier(r.solution, barrier_sets(v.scenario, nz, r.id, v.options))
    return checks, q_chk


def _exact_summary(checks: dict[BarrierId, ExactBarrierCheck], q_chk: ExactCheck | None, mode: str) -> dict[str, Any]:
    seconds = sum(c.seconds for c in checks.values()) + (q_chk.seconds if q_chk is not None else 0.0)
    ordered = sorted(checks.items(), key=lambda item: item[0].index)
    return {
        "ok": bool(checks) and all(c.ok for c in checks.values()) and q_chk is not None and q_chk.ok,
        "method": METHOD,
        "mode": mode,
        "rounding": f"nearest multiple of 2^-{DENOMINATOR_BITS}" if mode == "projected" else "none (stored)",
        "denominator_bits": DENOMINATOR_BITS if mode == "projected" else None,
        "arithmetic": ARITHMETIC,
        "seconds": seconds,
        "q": None if q_chk is None else q_chk.to_dict(),
        "obstacles": [{"obstacle": i.obstacle, **c.to_dict()} for i, c in ordered if not i.is_guard],
        "guards": [{"guard": i.face, **c.to_dict()} for i, c in ordered if i.is_guard],
    }


def _meaning(opts: VerifyOptions, band: float | None) -> str:
    """What the certificate promises, in words, for the options it was made with."""
    guarded = opts.guards is not None
    where = "the x-y box of the domain" if guarded else "the domain box (x, y and psi)"
    sets = "max over barriers and heading guards" if guarded else "max_i B_i(z(s))"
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


def _search_dict(r: ObstacleResult) -> dict[str, Any]:
    """One barrier's entry of ``checks.obstacles`` / ``checks.guards``: its search and float check."""
    key = {"guard": r.id.face} if r.id.is_guard else {"obstacle": r.id.obstacle}
    return {**key, "certified": r.check.ok, "solver_status": r.solution.solver_status,
            "search": r.solution.status.name, "seconds": r.solution.seconds, **r.check.to_dict()}


def _checks_dict(v: Verification, exact: dict[BarrierId, ExactBarrierCheck], exact_q: ExactCheck) -> dict[str, Any]:
    """``checks``: what was checked after the solve, the fractions, the true loop's runs and the fit's errors."""
    return {
        "summary": v.status.value,
        "reasons": list(v.reasons),
        "criterion": (
            "each SOS identity target - sum(multiplier*set) = b^T G b is accepted when "
            f"lambda_min(G) > ||E||_F + {ROUNDING_ALLOWANCE:g}*size*max(1,||G||_F), "
            "E absorbing the coefficient residual"
        ),
        "q": v.q_check.to_dict(),
        "exact": _exact_summary(exact, exact_q, "projected"),
        "obstacles": [_search_dict(r) for r in v.obstacles],
        "guards": [_search_dict(r) for r in v.guards],
        "certified_fraction": v.certified_fraction,
        "certified_interval": list(v.certified_interval),
        "empirical_safe_fraction": None if v.safe is None else v.safe.fraction,
        "empirical_safe_interval": None if v.safe is None else list(v.safe.interval),
        "tightness": v.tightness,
        "empirical_collar_safe_fraction": v.collar_safe_fraction,
        "collar_tightness": v.collar_tightness,
        "true_loop": v.true_loop.to_dict(),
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


def certificate_dict(v: Verification) -> dict[str, Any]:
    """The certificate of a :class:`~uavcert.results.Verification` as a JSON-ready dict."""
    exact, exact_q = _exact_results(v)
    entries: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    proofs: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    for r in v.obstacles + v.guards:
        b = r.solution.barrier
        if b is None or not r.check.ok:
            continue
        key = {"guard": r.id.face} if r.id.is_guard else {"obstacle": r.id.obstacle}
        entries[r.id.is_guard].append({**key, **b.to_dict()})
        ex = exact[r.id].by_name() if r.id in exact else {}
        proofs[r.id.is_guard].append({**key, **_multiplier_entry(r.solution),
                                      "sos": [_sos_dict(c, ex) for c in _proof_sos(r.solution, v.options)]})
    checks = _checks_dict(v, exact, exact_q)
    opts = v.options
    out: dict[str, Any] = {
        "format": FORMAT,
        "scenario": v.scenario.to_dict(),
        "variables": ["x", "y", "psi"],
        "normalization": v.model.normalization.to_dict(),
        "barriers": entries[False],
        "model": _model_dict(v),
        "status": "verified" if v.verified else "failed",
        "checks": checks,
        "solver": {
            "name": v.obstacles[0].solution.solver if v.obstacles else (opts.solver or "clarabel"),
            "seconds": float(sum(r.solution.seconds for r in v.obstacles)),
        },
        "proof": {
            "options": _proof_options(opts),
            "q": {"gram": _matrix(v.model.q_gram), "basis": np.asarray(v.model.q_basis).tolist(),
                  "gram_exact": _exact_json(exact_q)},
            "barriers": proofs[False],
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
    if v.guards:
        out["guards"] = entries[True]
        out["proof"]["guards"] = proofs[True]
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


MAX_FILE_BYTES = 64 * 2**20
"""Largest certificate file :func:`read_certificate` reads [bytes] (the corridor's is about 1.5 MB)."""
MAX_DEPTH = 32
"""Deepest nesting of lists and objects in a certificate file (a genuine one nests 8 deep)."""
MAX_MAGNITUDE = 1e30
"""Largest absolute value of any number in a certificate file."""
MAX_INT_DIGITS = 24
"""Longest integer literal in a certificate file [digits]."""
MAX_STRING = 100_000
"""Longest string in a certificate file [characters] (exact rationals, notes)."""
STATUSES = ("verified", "failed")
"""The values of ``status`` that format ``uavcert.certificate/1`` allows."""


class _Literal:
    """A JSON literal that is no finite number (``NaN``, ``Infinity``, an over-long integer), kept to be named."""

    def __init__(self, text: str) -> None:
        self.text = text


def _parse_int(text: str) -> int | _Literal:
    return _Literal(text) if len(text.lstrip("-")) > MAX_INT_DIGITS else int(text)


def _bad_leaf(v: Any) -> str | None:
    """Why a leaf of a certificate is unacceptable, or None."""
    if isinstance(v, _Literal):
        if v.text.lstrip("-").isdigit():
            return f"integer literal longer than {MAX_INT_DIGITS} digits"
        return f"not a finite number: {v.text}"
    if isinstance(v, float) and not (math.isfinite(v) and abs(v) <= MAX_MAGNITUDE):
        return f"number out of range (|x| <= {MAX_MAGNITUDE:g}): {v!r}"
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > MAX_MAGNITUDE:
        return f"number out of range (|x| <= {MAX_MAGNITUDE:g}): {v}"
    if isinstance(v, str) and len(v) > MAX_STRING:
        return f"string longer than {MAX_STRING} characters"
    return None


def _field(path: tuple[str | int, ...]) -> str:
    return "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in path).lstrip(".")


def _tree_ok(data: Any) -> bool:
    """Whether :func:`validate_tree` passes, without naming anything (a pass over the floats, several times faster)."""
    stack: list[tuple[int, Any]] = [(0, data)]
    while stack:
        depth, v = stack.pop()
        if isinstance(v, dict):
            v = list(v.values())
        if isinstance(v, list):
            if v and depth >= MAX_DEPTH:  # its items lie deeper than MAX_DEPTH
                return False
            for x in v:
                if type(x) is float:
                    if not abs(x) <= MAX_MAGNITUDE:  # also NaN
                        return False
                elif isinstance(x, (dict, list)):
                    stack.append((depth + 1, x))
                elif _bad_leaf(x) is not None:
                    return False
        elif _bad_leaf(v) is not None:
            return False
    return True


def validate_tree(data: Any, name: str) -> None:
    """Every leaf a finite number of bounded size, a bounded string, a bool or null; nesting bounded.

    Raises CertificateError naming the first offending field (iterative: no recursion).
    """
    if not _tree_ok(data):
        _name_first_fault(data, name)
        raise CertificateError(name, "", "out of bounds")  # the two passes disagree: fail closed


def _name_first_fault(data: Any, name: str) -> None:
    """Raise CertificateError at the first offending field of ``data`` (keeping every path: slow on large files)."""
    stack: list[tuple[tuple[str | int, ...], Any]] = [((), data)]
    while stack:
        path, v = stack.pop()
        if len(path) > MAX_DEPTH:
            raise CertificateError(name, _field(path[:MAX_DEPTH]), f"nested deeper than {MAX_DEPTH} levels")
        if isinstance(v, dict):
            stack.extend(((*path, str(k)), x) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend(((*path, i), x) for i, x in enumerate(v))
        else:
            why = _bad_leaf(v)
            if why is not None:
                raise CertificateError(name, _field(path), why)


def read_json_bounded(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> dict[str, Any]:
    """A certificate file's JSON object, bounded (size, depth, numbers, strings; see :func:`read_certificate`)."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise CertificateError(p.name, "", f"file larger than {max_bytes} bytes ({size})")
        data = json.loads(p.read_text(encoding="utf-8"), parse_int=_parse_int, parse_constant=_Literal)
    except FileNotFoundError:
        raise CertificateError(str(path), "", "no such file") from None
    except RecursionError:
        raise CertificateError(p.name, "", f"nested too deep (more than {MAX_DEPTH} levels allowed)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # json.JSONDecodeError is a ValueError
        raise CertificateError(str(path), "", f"not a readable JSON file ({exc})") from None
    if not isinstance(data, dict):
        raise CertificateError(p.name, "", "not a JSON object")
    validate_tree(data, p.name)
    return data


def read_certificate(path: str | Path) -> dict[str, Any]:
    """Read a certificate file; raise CertificateError if it is not one.

    Bounded: a file over :data:`MAX_FILE_BYTES`, nested deeper than :data:`MAX_DEPTH`, with
    a number that is not finite or exceeds :data:`MAX_MAGNITUDE` (``NaN`` / ``Infinity``
    literals, ``1e400``, over-long integers) or an over-long string is rejected with the
    field named; so is a ``status`` outside :data:`STATUSES`.
    """
    p = Path(path)
    data = read_json_bounded(p)
    if data.get("format") != FORMAT:
        raise CertificateError(p.name, "format", f"expected {FORMAT!r}, got {data.get('format')!r}")
    for key in ("scenario", "normalization", "barriers", "model", "status"):
        if key not in data:
            raise CertificateError(p.name, key, "missing")
    if data["status"] not in STATUSES:
        raise CertificateError(p.name, "status", f"must be one of {', '.join(STATUSES)}; got {data['status']!r}")
    for key, kind in (("scenario", dict), ("normalization", dict), ("barriers", list), ("model", dict),
                      ("proof", dict), ("checks", dict), ("guards", list)):
        if key in data and not isinstance(data[key], kind):
            raise CertificateError(p.name, key, f"must be a JSON {'object' if kind is dict else 'array'}")
    return data
