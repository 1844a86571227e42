"""What a certificate's proof assumes, re-derived from its embedded scenario (for :mod:`uavcert.recheck`).

The exact kinematics are rebuilt from the scenario's speed (:func:`rederive_kinematics`);
the psi' error band is re-tested on fresh samples of the true closed loop
(:func:`band_test`, a Binomial test: statistical, see docs/method.md); the file's status,
recorded true-loop collisions and certified fraction are checked against what they must
be (:func:`summary_failures`, :func:`fraction_failure`). No solver is imported.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from uavcert.errors import CertificateError
from uavcert.model import RationalModel
from uavcert.polynomial import Polynomial
from uavcert.samples import sample_field, trig_interpolant
from uavcert.scenario import Scenario

__all__ = [
    "BAND_ALPHA",
    "BAND_MAX_EPS",
    "BAND_SAMPLES",
    "KINEMATICS_RTOL",
    "MAX_TRIG_DEGREE",
    "band_test",
    "binomial_threshold",
    "fraction_failure",
    "rederive_kinematics",
    "summary_failures",
]


KINEMATICS_RTOL = 1e-9
"""Relative tolerance of the re-derived kinematics numerators p[0], p[1] and their bounds (docs/method.md)."""
MAX_TRIG_DEGREE = 12
"""Highest degree of the sin / cos interpolants a file may use."""
BAND_SAMPLES = 4000
"""Fresh samples of the free domain on which the psi' band is re-tested."""
BAND_ALPHA = 1e-3
"""Level of the band test: a true claim is rejected with probability at most this."""
BAND_MAX_EPS = 0.01
"""A band claimed for less than 1 - this fraction of the domain covers too little to certify anything."""
VOLUME_FILE_SAMPLES = 5000
"""Fewest Monte Carlo points assumed behind a file's certified fraction (the interval allows for its error)."""


def _l1(p: Polynomial) -> float:
    return float(np.sum(np.abs(p.coefficients)))


def rederive_kinematics(
    scenario: Scenario, model: RationalModel, q_lower: float
) -> tuple[list[str], list[str]]:
    """Re-derive x', y' of a robust model from the scenario's speed and the stored q; (failures, notes).

    ``p[0]`` must be ``q * S * (-v / h_x)`` and ``p[1]`` ``q * C * (v / h_y)``, with S, C the
    Chebyshev interpolants of sin and cos (their degrees read off ``deg p - deg q``), up to
    a mismatch ``e`` of at most :data:`KINEMATICS_RTOL` times ``|q|_1 |S|_1 v / h`` in l1 norm;
    and ``model.disturbance[j]`` must cover ``v err / h_j + |e|_1 / q_lower`` (the
    interpolation bound plus what the mismatch can add to ``p_j / q`` on [-1, 1]^3).
    """
    failures: list[str] = []
    notes: list[str] = []
    nz, v = model.normalization, scenario.aircraft.speed
    c_psi, h_psi = float(nz.center[2]), float(nz.half_width[2])
    if len(model.disturbance) != 3:
        return ["robust certificate without model.disturbance (3 bounds): the kinematics are not covered"], notes
    for j, (func, sign) in enumerate((("sin", -1.0), ("cos", 1.0))):
        rate = ("x'", "y'")[j]
        degree = model.p[j].degree - model.q.degree
        if not 0 <= degree <= MAX_TRIG_DEGREE or model.q.degree < 0:
            failures.append(f"model.p[{j}] is not q times a {func} interpolant of degree 0..{MAX_TRIG_DEGREE} "
                            f"(degree of p[{j}] minus degree of q is {degree})")
            continue
        interp, err = trig_interpolant(func, c_psi, h_psi, degree)
        scale = sign * v / float(nz.half_width[j])
        expected = model.q * interp * scale
        mismatch = _l1(model.p[j] - expected)
        size = _l1(model.q) * _l1(interp) * abs(scale)
        if not mismatch <= KINEMATICS_RTOL * size:
            failures.append(f"model.p[{j}] is not the exact kinematics {rate} = {'-' if sign < 0 else ''}v {func}(psi) "
                            f"of the scenario (speed {v:g} m/s): l1 mismatch {mismatch:.3g}, allowed "
                            f"{KINEMATICS_RTOL * size:.3g}")
            continue
        need = abs(scale) * err + (mismatch / q_lower if q_lower > 0 else math.inf)
        have = model.disturbance[j]
        if not have >= need * (1 - KINEMATICS_RTOL):
            failures.append(f"model.disturbance[{j}] = {have:.6g} is below the re-derived bound {need:.6g} of the "
                            f"{func} interpolant (degree {degree})")
            continue
        notes.append(f"{rate}: re-derived as {func} interpolant (degree {degree}, error <= {err:.2g}) times q, "
                     f"bound {need:.3g} <= disturbance[{j}] (a rate in z [1/s]: v error / half-width)")
    return failures, notes


def _stated_claim(model_d: dict[str, Any]) -> tuple[int, float]:
    """The held-out sample size and confidence that ``model.how.psi_rate_band_how`` states (defaults 20000, 0.95)."""
    how = model_d.get("how")
    text = how.get("psi_rate_band_how") if isinstance(how, dict) else None
    n, conf = 20000, 0.95
    if isinstance(text, str):
        m = re.search(r"over (\d{1,9}) held-out", text)
        c = re.search(r"confidence (0\.\d{1,9})", text)
        n = int(m.group(1)) if m else n
        conf = float(c.group(1)) if c else conf
    return n, conf


def binomial_threshold(m: int, eps: float, alpha: float) -> int:
    """Smallest k with ``P(Binomial(m, eps) > k) <= alpha``.

    >>> binomial_threshold(4000, 3.0 / 6000, 1e-3)
    8
    """
    if eps <= 0:
        return 0
    if eps >= 1:
        return m
    log_p, log_q = math.log(eps), math.log1p(-eps)
    cdf = 0.0
    for k in range(m + 1):
        cdf += math.exp(math.lgamma(m + 1) - math.lgamma(k + 1) - math.lgamma(m - k + 1) + k * log_p + (m - k) * log_q)
        if 1.0 - cdf <= alpha:
            return k
    return m


def band_test(
    scenario: Scenario, model: RationalModel, model_d: dict[str, Any], collar: float, seed: int,
    m: int = BAND_SAMPLES,
) -> tuple[list[str], str]:
    """Re-test the psi' band on ``m`` fresh samples of the free domain outside the collar; (failures, note).

    The file claims: with confidence ``conf``, the error ``|psi'_true - psi'_model|`` exceeds
    the band on at most a fraction ``eps = ln(1 / (1 - conf)) / n`` of that domain (n its
    held-out samples). The count X of fresh samples beyond the band is then at most
    Binomial(m, eps); the band fails when X exceeds :func:`binomial_threshold` at level
    :data:`BAND_ALPHA`. Statistical: see docs/method.md.
    """
    n, conf = _stated_claim(model_d)
    eps = math.log(1.0 / (1.0 - conf)) / n
    band = model.disturbance[2] * float(model.normalization.half_width[2])
    if eps > BAND_MAX_EPS:
        return [f"the psi' band is claimed for only a fraction {1 - eps:.4f} of the domain "
                f"(needs >= {1 - BAND_MAX_EPS:g})"], ""
    try:
        states, true = sample_field(scenario, m, seed, collar)
    except ValueError:  # nothing free to sample
        states, true = np.zeros((0, 3)), np.zeros((0, 3))
    err = np.abs(model.field(states)[:, 2] - true[:, 2]) if len(states) else np.zeros(0)
    exceed, drawn = int(np.sum(~(err <= band))), int(states.shape[0])  # NaN counts as beyond the band
    if drawn < m // 2:
        return [f"the free domain outside the {collar:g} m collar could not be sampled ({drawn} of {m} states)"], ""
    k = binomial_threshold(drawn, eps, BAND_ALPHA)
    note = (f"psi' band +-{band:.4g} rad/s re-tested (statistical) on {drawn} fresh states (seed {seed}): "
            f"{exceed} beyond it, "
            f"at most {k} allowed (claim: fraction >= {1 - eps:.6f} within it; Binomial test at level {BAND_ALPHA:g})")
    if exceed > k:
        return [f"psi' band refuted: {exceed} of {drawn} fresh states of the free domain have a larger error than "
                f"+-{band:.4g} rad/s ({exceed / drawn:.1%}; the claim allows at most {k})"], note
    return [], note


def _number(d: Any, key: str, name: str, where: str) -> float | None:
    """A number field that may be absent, null or ``"nan"`` (None then); anything else is an error."""
    v = d.get(key) if isinstance(d, dict) else None
    if v is None or v == "nan":
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CertificateError(name, f"{where}.{key}", f"must be a number, got {type(v).__name__}")
    return float(v)


def summary_failures(data: dict[str, Any], name: str, robust: bool, n_obstacles: int) -> list[str]:
    """What the file's own status and records rule out, whatever its proofs say."""
    out = []
    status = data["status"]
    if status != "verified":
        out.append(f"the file's status is {status!r}: a certificate that verify did not call verified is not one")
    if n_obstacles == 0:
        out.append("the scenario has no obstacles: nothing to certify")
    checks = data.get("checks", {})
    if not isinstance(checks, dict):
        raise CertificateError(name, "checks", "must be an object")
    loop = checks.get("true_loop")
    collisions = _number(loop, "collisions", name, "checks.true_loop")
    if collisions is not None and (collisions < 0 or collisions != int(collisions)):
        raise CertificateError(name, "checks.true_loop.collisions", "must be a count >= 0")
    if robust and collisions:
        out.append(f"checks.true_loop records {int(collisions)} colliding true-loop runs from the certified set: "
                   "the band assumption is refuted")
    init = checks.get("initial_set")
    search = init.get("bisection") if isinstance(init, dict) else None
    if robust and isinstance(init, dict) and (
            init.get("collision") is not None or (isinstance(search, dict) and search.get("collision") is not None)):
        out.append("checks.initial_set records a colliding start of the initial set: no certificate of the true "
                   "loop exists")
    return out


def fraction_failure(data: dict[str, Any], name: str, estimate: float, n: int) -> tuple[list[str], str]:
    """The stated ``checks.certified_fraction`` against the re-estimate from ``n`` points; (failures, note)."""
    stated = _number(data.get("checks"), "certified_fraction", name, "checks")
    sd = math.sqrt(max(estimate * (1 - estimate), 1e-4))
    tol = 0.01 + 5 * sd * (1 / math.sqrt(n) + 1 / math.sqrt(VOLUME_FILE_SAMPLES))
    note = f"certified fraction re-estimated: {estimate:.4f} ({n} points)"
    if stated is None:
        return [], note + "; the file states none"
    note += f"; the file states {stated:.4f} (allowed within +-{tol:.3f})"
    if not abs(stated - estimate) <= tol:
        return [f"checks.certified_fraction = {stated:.4g} is not the certified set's: re-estimated {estimate:.4f} "
                f"from {n} points (allowed +-{tol:.3f})"], note
    return [], note
